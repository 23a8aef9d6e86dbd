//! The pages of `taut plan ... --out`: a checked task's tensions, margins
//! and winch speeds along its path, and the workspace as a heat map with
//! the bases and pulleys. Plain HTML with inline SVG (see `report`).

use std::fmt::Write;

use taut_core::model::{EulerConvention, PlanarPose, Robot};
use taut_core::task::reconfigure::{NoPlan, Reconfigured, state_at};
use taut_core::task::site::Site;
use taut_core::task::workspace::Point;
use taut_core::task::{Checker, Outcome, Task, Zeta, bounds, timed_parts};

use crate::report::{Series, escape, line_chart};

/// Sampling step of the page's curves [s] (the check itself samples every
/// control period; a page needs no more than 50 Hz).
const PAGE_STEP: f64 = 0.02;

/// Colours of the cables' curves, in the robot file's order.
const PALETTE: [&str; 8] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf",
];

fn page(title: &str, body: &str) -> String {
    format!(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>{t}</title>\
         <style>body{{font-family:sans-serif;max-width:1000px;margin:auto}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:4px 8px}}</style>\
         </head><body><h1>{t}</h1>{body}</body></html>\n",
        t = escape(title)
    )
}

/// Along the timed path (approach, then the task) up to its end or its
/// refusal: per sample the planned tensions, the least margin to
/// [T_min, T_max] and each winch's speed.
struct Curves {
    time: Vec<f64>,
    tensions: Vec<Vec<f64>>,
    margin: Vec<f64>,
    winch_speed: Vec<Vec<f64>>,
}

fn curves(task: &Task, robot: &Robot, bases: &[PlanarPose], start: &Zeta, until: f64) -> Curves {
    let n = robot.cables.len();
    let (t_min, t_max) = (robot.tension_min(), robot.tension_max());
    let mut checker = Checker::new(robot, bases, EulerConvention::Xyz, task.margin);
    let mut c = Curves {
        time: Vec::new(),
        tensions: vec![Vec::new(); n],
        margin: Vec::new(),
        winch_speed: vec![Vec::new(); n],
    };
    let mut offset = 0.0;
    let mut previous: Option<(f64, Vec<f64>)> = None;
    for part in timed_parts(task, robot, bases, start) {
        let (t0, t1) = part.span();
        let samples = ((t1 - t0) / PAGE_STEP).ceil() as usize;
        for k in 0..=samples {
            let t = (t0 + k as f64 * PAGE_STEP).min(t1);
            let along = offset + t - t0;
            if along > until {
                return c;
            }
            let state = part.state(t);
            let lengths = checker.lengths(&state.pose);
            let tensions = checker.tensions(&state);
            c.time.push(along);
            let mut least = f64::NAN;
            for i in 0..n {
                let f = tensions.as_ref().map_or(f64::NAN, |f| f[i]);
                c.tensions[i].push(f);
                least = least.min((f - t_min[i]).min(t_max[i] - f));
                let speed = match (&previous, &lengths) {
                    (Some((tp, lp)), Some(l)) if along > *tp => (l[i] - lp[i]) / (along - tp),
                    _ => f64::NAN,
                };
                c.winch_speed[i].push(speed);
            }
            c.margin.push(least);
            previous = lengths.map(|l| (along, l));
        }
        offset += t1 - t0;
    }
    c
}

/// The page of `taut plan check --out`.
pub fn check_page(
    name: &str,
    task: &Task,
    robot: &Robot,
    bases: &[PlanarPose],
    start: &Zeta,
    o: &Outcome,
) -> String {
    let until = o.refusal.as_ref().map_or(f64::INFINITY, |r| r.t);
    let c = curves(task, robot, bases, start, until);
    let b = bounds(task, robot);
    let mut body = String::new();
    let verdict = match &o.refusal {
        None => format!("feasible: {:.2} s", o.duration),
        Some(r) => format!("refused: {}", escape(&r.to_string())),
    };
    let _ = write!(
        body,
        "<p><b>{verdict}</b></p><table>\
         <tr><td>least tension margin</td><td>{:.3} N (planned inside [T_min + {m}, T_max - {m}] N)</td></tr>\
         <tr><td>fastest winch</td><td>{:.4} m/s (limit {:.3} m/s)</td></tr>\
         <tr><td>least cable clearance</td><td>{:.4} m (limit {:.4} m)</td></tr>\
         <tr><td>samples checked</td><td>{}</td></tr></table>",
        o.report.min_margin,
        o.report.max_winch_speed,
        b.winch_speed,
        o.report.min_clearance,
        b.clearance,
        o.report.samples,
        m = task.margin,
    );
    let labels: Vec<String> = robot
        .cables
        .iter()
        .map(|c| format!("cable {}", c.id))
        .collect();
    let flat = |v: f64| vec![v; c.time.len()];
    let (lo, hi) = (robot.tension_min()[0], robot.tension_max()[0]);
    body += &chart(
        "Planned tensions",
        "tension [N]",
        &c.time,
        (&labels, &c.tensions),
        &[("T_min, T_max", flat(lo)), ("", flat(hi))],
    );
    body += &chart(
        "Least tension margin",
        "margin [N]",
        &c.time,
        (
            &["least margin".to_string()],
            std::slice::from_ref(&c.margin),
        ),
        &[("task margin", flat(task.margin))],
    );
    body += &chart(
        "Winch speeds",
        "speed [m/s]",
        &c.time,
        (&labels, &c.winch_speed),
        &[
            ("speed limit", flat(b.winch_speed)),
            ("", flat(-b.winch_speed)),
        ],
    );
    page(&format!("taut plan check: {name}"), &body)
}

/// A line chart over `time`: the curves (label, values) in the palette,
/// then the bounds dashed grey.
fn chart(
    title: &str,
    y_label: &str,
    time: &[f64],
    (labels, curves): (&[String], &[Vec<f64>]),
    bounds: &[(&str, Vec<f64>)],
) -> String {
    let lines = labels
        .iter()
        .zip(curves)
        .enumerate()
        .map(|(k, (label, y))| Series {
            label,
            color: PALETTE[k % PALETTE.len()],
            dashed: false,
            x: time,
            y,
        });
    let limits = bounds.iter().map(|(label, y)| Series {
        label,
        color: "#888",
        dashed: true,
        x: time,
        y,
    });
    let series: Vec<Series> = lines.chain(limits).collect();
    line_chart(title, "time along the path [s]", y_label, &series)
}

/// Colour of a capacity margin on a yellow-to-blue ramp up to `top` [N].
fn margin_colour(margin: f64, top: f64) -> String {
    let s = (margin / top.max(1e-9)).clamp(0.0, 1.0);
    let mix = |a: f64, b: f64| (a + (b - a) * s).round() as u8;
    format!(
        "#{:02x}{:02x}{:02x}",
        mix(255.0, 8.0),
        mix(247.0, 69.0),
        mix(188.0, 148.0)
    )
}

/// One heat map: the points at height `z`, top view, with the bases'
/// footprints and the pulleys.
fn heat_map(robot: &Robot, bases: &[PlanarPose], points: &[&Point], step: f64, top: f64) -> String {
    let pulleys = robot.world_pulleys(bases);
    let xs = points
        .iter()
        .map(|p| p.x)
        .chain(pulleys.iter().map(|p| p.d.x));
    let ys = points
        .iter()
        .map(|p| p.y)
        .chain(pulleys.iter().map(|p| p.d.y));
    let range = |v: &mut dyn Iterator<Item = f64>| {
        v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        })
    };
    let (x0, x1) = range(&mut xs.into_iter());
    let (y0, y1) = range(&mut ys.into_iter());
    let pad = 0.25;
    let (x0, x1, y0, y1) = (x0 - pad, x1 + pad, y0 - pad, y1 + pad);
    let (w, h) = (560.0, 560.0 * (y1 - y0) / (x1 - x0));
    let s = w / (x1 - x0);
    let at = |x: f64, y: f64| ((x - x0) * s, (y1 - y) * s);
    let z = points.first().map_or(0.0, |p| p.z);
    let mut svg = format!(
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{:.0}" font-family="sans-serif" font-size="11"><rect width="{w:.0}" height="{h:.0}" fill="#fafafa" stroke="#ccc"/><text x="6" y="14">z = {z:.3} m (top view, x right, y up)</text>"##,
        h + 24.0
    );
    for p in points {
        let fill = match (p.feasible, p.margin.is_finite()) {
            (true, _) => margin_colour(p.margin, top),
            (false, true) => "#d9d9d9".into(),
            (false, false) => "#ffffff".into(),
        };
        let (u, v) = at(p.x - step / 2.0, p.y + step / 2.0);
        let _ = write!(
            svg,
            r#"<rect x="{u:.1}" y="{v:.1}" width="{c:.1}" height="{c:.1}" fill="{fill}"/>"#,
            c = step * s + 0.3
        );
    }
    draw_bases(&mut svg, robot, bases, &pulleys, &at);
    let _ = write!(
        svg,
        r##"<text x="6" y="{:.0}">yellow to blue: capacity margin 0 to {top:.2} N; grey: infeasible; red dots: pulleys</text></svg>"##,
        h + 16.0
    );
    svg
}

/// The bases' footprints (with their ids) and the pulleys, at `at`'s
/// picture coordinates.
fn draw_bases(
    svg: &mut String,
    robot: &Robot,
    bases: &[PlanarPose],
    pulleys: &[taut_core::model::Pulley],
    at: &dyn Fn(f64, f64) -> (f64, f64),
) {
    for (b, base) in robot.bases.iter().zip(bases) {
        let (c, sn) = (base.yaw.cos(), base.yaw.sin());
        let [hx, hy] = b.footprint;
        let corners: Vec<String> = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
            .iter()
            .map(|&(dx, dy)| {
                let (u, v) = at(base.x + c * dx - sn * dy, base.y + sn * dx + c * dy);
                format!("{u:.1},{v:.1}")
            })
            .collect();
        let (u, v) = at(base.x, base.y);
        let _ = write!(
            svg,
            r##"<polygon points="{}" fill="none" stroke="#333" stroke-width="1.5"/><text x="{u:.1}" y="{:.1}" text-anchor="middle">base {}</text>"##,
            corners.join(" "),
            v + 4.0,
            b.id
        );
    }
    for p in pulleys {
        let (u, v) = at(p.d.x, p.d.y);
        let _ = write!(
            svg,
            r##"<circle cx="{u:.1}" cy="{v:.1}" r="3" fill="#d62728"/>"##
        );
    }
}

/// The page of `taut plan workspace --out`: a heat map per height (at
/// most 12; a box's lowest first).
pub fn workspace_page(
    robot: &Robot,
    bases: &[PlanarPose],
    points: &[Point],
    step: f64,
    summary: &str,
) -> String {
    let top = points
        .iter()
        .filter(|p| p.feasible)
        .map(|p| p.margin)
        .fold(0.0, f64::max);
    let mut heights: Vec<f64> = points.iter().map(|p| p.z).collect();
    heights.sort_by(f64::total_cmp);
    heights.dedup();
    let mut body = format!("<p>{}</p>", escape(summary));
    for z in heights.iter().take(12) {
        let layer: Vec<&Point> = points.iter().filter(|p| p.z == *z).collect();
        body += &heat_map(robot, bases, &layer, step, top);
    }
    if heights.len() > 12 {
        let _ = write!(body, "<p>(the first 12 of {} heights)</p>", heights.len());
    }
    page(&format!("taut plan workspace: {}", robot.name), &body)
}

/// The page of `taut plan path --out`: a top view of the bases' and the
/// EE's paths with the floor and the obstacles (the bases drawn at the
/// start and at the end), and the plan's figures, or the refusal.
pub fn reconfigure_page(
    name: &str,
    robot: &Robot,
    bases: &[PlanarPose],
    site: &Site,
    planned: &Result<Reconfigured, NoPlan>,
) -> String {
    let title = format!("taut plan path: {name}");
    let p = match planned {
        Ok(p) => p,
        Err(e) => {
            return page(
                &title,
                &format!("<p>refused: {}</p>", escape(&e.to_string())),
            );
        }
    };
    let r = &p.report;
    let body = format!(
        "<p>{kind}: {d:.2} s, the bases drive {t:.2} m, least tension margin {m:.3} N, least tipping margin {tip:.3} m, cost {c:.1}</p>\
         <p>Top view, x right, y up: the EE's path (black), each base's (colour), the bases at the start and at the end; obstacles grey, the floor dashed green.</p>{svg}",
        kind = p.kind,
        d = r.duration,
        t = r.base_travel,
        m = r.min_margin,
        tip = r.min_tipping_margin,
        c = r.cost,
        svg = top_view(robot, bases, site, p),
    );
    page(&title, &body)
}

/// A picture's scale: world (x, y) to SVG coordinates over a box.
struct View {
    x0: f64,
    y1: f64,
    scale: f64,
}

impl View {
    /// A view 700 px across of everything in `points`, 0.3 m around.
    fn around(points: &[[f64; 2]]) -> (Self, f64, f64) {
        let lo = points
            .iter()
            .fold([f64::INFINITY; 2], |a, p| [a[0].min(p[0]), a[1].min(p[1])]);
        let hi = (points.iter()).fold([f64::NEG_INFINITY; 2], |a, p| {
            [a[0].max(p[0]), a[1].max(p[1])]
        });
        let (x0, y0, x1, y1) = (lo[0] - 0.3, lo[1] - 0.3, hi[0] + 0.3, hi[1] + 0.3);
        let scale = 700.0 / (x1 - x0).max(y1 - y0);
        let view = Self { x0, y1, scale };
        (view, (x1 - x0) * scale, (y1 - y0) * scale)
    }

    fn at(&self, x: f64, y: f64) -> (f64, f64) {
        ((x - self.x0) * self.scale, (self.y1 - y) * self.scale)
    }

    /// SVG points of a polyline or polygon.
    fn points(&self, ps: impl Iterator<Item = (f64, f64)>) -> String {
        ps.map(|(x, y)| {
            let (u, v) = self.at(x, y);
            format!("{u:.1},{v:.1}")
        })
        .collect::<Vec<_>>()
        .join(" ")
    }
}

/// The plan from above: floor, obstacles, the bases' and the EE's paths,
/// the bases at both ends.
fn top_view(robot: &Robot, bases: &[PlanarPose], site: &Site, p: &Reconfigured) -> String {
    let mut xs: Vec<[f64; 2]> = bases.iter().map(|b| [b.x, b.y]).collect();
    xs.extend(p.base_paths.iter().flatten().map(|w| [w.x, w.y]));
    xs.extend(site.floor.iter().flat_map(|f| [f.min, f.max]));
    xs.extend(
        site.obstacles
            .iter()
            .flat_map(|o| o.polygon.iter().copied()),
    );
    let (view, w, h) = View::around(&xs);
    let mut svg = format!(
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" font-family="sans-serif" font-size="11"><rect width="{w:.0}" height="{h:.0}" fill="#fafafa" stroke="#ccc"/>"##
    );
    if let Some(f) = &site.floor {
        let (u, v) = view.at(f.min[0], f.max[1]);
        let (fw, fh) = (
            (f.max[0] - f.min[0]) * view.scale,
            (f.max[1] - f.min[1]) * view.scale,
        );
        let _ = write!(
            svg,
            r##"<rect x="{u:.1}" y="{v:.1}" width="{fw:.1}" height="{fh:.1}" fill="none" stroke="#2ca02c" stroke-dasharray="6 3"/>"##
        );
    }
    for o in &site.obstacles {
        let pts = view.points(o.polygon.iter().map(|c| (c[0], c[1])));
        let _ = write!(
            svg,
            r##"<polygon points="{pts}" fill="#999" fill-opacity="0.6"/>"##
        );
    }
    for (k, (path, b)) in p.base_paths.iter().zip(bases).enumerate() {
        let pts = view.points(std::iter::once((b.x, b.y)).chain(path.iter().map(|w| (w.x, w.y))));
        let colour = PALETTE[2 * k % PALETTE.len()];
        let _ = write!(
            svg,
            r##"<polyline points="{pts}" fill="none" stroke="{colour}" stroke-width="2"/>"##
        );
    }
    let n = (p.report.duration / PAGE_STEP).ceil() as usize;
    let ee = view.points((0..=n).map(|k| {
        let z = state_at(&p.planned, (k as f64 * PAGE_STEP).min(p.report.duration)).pose;
        (z.position.x, z.position.y)
    }));
    let _ = write!(
        svg,
        r##"<polyline points="{ee}" fill="none" stroke="#000" stroke-width="2.5"/>"##
    );
    let end: Vec<PlanarPose> = (p.base_paths.iter().zip(bases))
        .map(|(w, b)| w.last().map_or(*b, |w| PlanarPose::new(w.x, w.y, w.yaw)))
        .collect();
    let at = |x, y| view.at(x, y);
    draw_bases(&mut svg, robot, bases, &robot.world_pulleys(bases), &at);
    draw_bases(&mut svg, robot, &end, &robot.world_pulleys(&end), &at);
    svg + "</svg>"
}
