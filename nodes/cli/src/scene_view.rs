//! The robot's scene in a report: the recorded /robot_markers (what RViz
//! and Foxglove draw) as SVG frames, one per second of the run, each a top
//! view (x-y) and a side view (x-z), with a slider to step through them.

use std::fmt::Write;
use std::path::Path;

use taut_msgs::{Marker, MarkerArray};

use crate::Failure;

/// The first /robot_markers of each second of `bag` (by log time, from its
/// first message): (seconds since it, markers).
pub fn frames_from_bag(bag: &Path) -> Result<Vec<(f64, MarkerArray)>, Failure> {
    let bad = |e: String| Failure::Compute(format!("{}: {e}", bag.display()));
    let messages = taut_bag::Bag::open(bag)
        .and_then(|b| b.stream_topics(&["/robot_markers"]))
        .map_err(|e| bad(e.to_string()))?;
    let (mut out, mut start, mut next) = (Vec::new(), None, 0.0);
    for m in messages {
        let m = m.map_err(|e| bad(e.to_string()))?;
        let t = m.log_time_ns as f64 * 1e-9;
        let t0 = *start.get_or_insert(t);
        if t - t0 >= next {
            let markers: MarkerArray = taut_bag::cdr::decode(&m.data).map_err(bad)?;
            out.push((t - t0, markers));
            next = (t - t0).floor() + 1.0;
        }
    }
    Ok(out)
}

fn rgb(c: &taut_msgs::ColorRGBA) -> String {
    let v = |x: f32| (x.clamp(0.0, 1.0) * 255.0).round() as u8;
    format!("#{:02x}{:02x}{:02x}", v(c.r), v(c.g), v(c.b))
}

fn yaw(m: &Marker) -> f64 {
    let q = &m.pose.orientation;
    taut_core::node::yaw_of([q.x, q.y, q.z, q.w])
}

/// One view of one frame; `axes` picks the horizontal and vertical
/// coordinates (0 = x, 1 = y, 2 = z), `bounds` their ranges.
fn view(markers: &MarkerArray, axes: (usize, usize), bounds: [[f64; 2]; 2], title: &str) -> String {
    let (w, h) = (420.0, 300.0);
    let pad = 20.0;
    let [[u0, u1], [v0, v1]] = bounds;
    let s = ((w - 2.0 * pad) / (u1 - u0)).min((h - 2.0 * pad) / (v1 - v0));
    let at = |p: [f64; 3]| (pad + (p[axes.0] - u0) * s, h - pad - (p[axes.1] - v0) * s);
    let xyz = |p: &taut_msgs::Point| [p.x, p.y, p.z];
    let mut svg = format!(
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="10"><rect width="{w}" height="{h}" fill="#fafafa" stroke="#ccc"/><text x="6" y="13">{title}</text>"##
    );
    for m in &markers.markers {
        match (m.ns.as_str(), m.r#type) {
            ("bases", Marker::CUBE) if axes == (0, 1) => {
                let (c, sn) = (yaw(m).cos(), yaw(m).sin());
                let (hx, hy) = (m.scale.x / 2.0, m.scale.y / 2.0);
                let corners: Vec<String> = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
                    .iter()
                    .map(|&(a, b)| {
                        let p = [
                            m.pose.position.x + c * a - sn * b,
                            m.pose.position.y + sn * a + c * b,
                            0.0,
                        ];
                        let (x, y) = at(p);
                        format!("{x:.1},{y:.1}")
                    })
                    .collect();
                let _ = write!(
                    svg,
                    r##"<polygon points="{}" fill="#8a8a96" fill-opacity="0.6"/>"##,
                    corners.join(" ")
                );
            }
            ("cables", Marker::LINE_LIST) => {
                for (k, pair) in m.points.chunks(2).enumerate() {
                    let (a, b) = (at(xyz(&pair[0])), at(xyz(&pair[1])));
                    let colour = m
                        .colors
                        .get(2 * k)
                        .map(rgb)
                        .unwrap_or_else(|| "#000".into());
                    let _ = write!(
                        svg,
                        r#"<line class="cable" x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{colour}" stroke-width="2"/>"#,
                        a.0, a.1, b.0, b.1
                    );
                }
            }
            ("pulleys", Marker::SPHERE_LIST) => {
                for p in &m.points {
                    let (x, y) = at(xyz(p));
                    let _ = write!(
                        svg,
                        r##"<circle cx="{x:.1}" cy="{y:.1}" r="3" fill="#555"/>"##
                    );
                }
            }
            ("ee", Marker::CUBE) => {
                let p = xyz(&m.pose.position);
                let size = [m.scale.x, m.scale.y, m.scale.z];
                let (x, y) = at(p);
                let (sw, sh) = (size[axes.0] * s, size[axes.1] * s);
                let _ = write!(
                    svg,
                    r##"<rect x="{:.1}" y="{:.1}" width="{sw:.1}" height="{sh:.1}" fill="#e6801a" fill-opacity="0.8"/>"##,
                    x - sw / 2.0,
                    y - sh / 2.0
                );
            }
            ("tensions", Marker::TEXT_VIEW_FACING) if axes == (0, 1) => {
                let (x, y) = at(xyz(&m.pose.position));
                let _ = write!(
                    svg,
                    r#"<text x="{x:.1}" y="{y:.1}" fill="{}">{}</text>"#,
                    rgb(&m.color),
                    crate::report::escape(&m.text)
                );
            }
            _ => {}
        }
    }
    svg.push_str("</svg>");
    svg
}

/// The frames as HTML: a slider over the seconds of the run, each frame a
/// top and a side view on the same scale for the whole run.
pub fn scene_html(frames: &[(f64, MarkerArray)]) -> String {
    if frames.is_empty() {
        return "<p>No /robot_markers in the bag: no scene.</p>".into();
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for (_, f) in frames {
        for m in &f.markers {
            let points = m.points.iter().map(|p| [p.x, p.y, p.z]).chain([[
                m.pose.position.x,
                m.pose.position.y,
                m.pose.position.z,
            ]]);
            for p in points {
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
        }
    }
    let margin = 0.15;
    let range = |k: usize| [lo[k] - margin, hi[k] + margin];
    let mut html = format!(
        "<h2>The robot, once a second</h2><p>What /robot_markers showed (the cables coloured by tension: blue at T_min, green, yellow at T_max; red outside the band). <input type=\"range\" id=\"scene-t\" min=\"0\" max=\"{}\" value=\"0\" oninput=\"for (const f of document.querySelectorAll('.scene-frame')) f.style.display = f.dataset.k == this.value ? '' : 'none'; document.getElementById('scene-label').textContent = document.querySelector('.scene-frame[data-k=\\'' + this.value + '\\']').dataset.t + ' s'\"> <span id=\"scene-label\">{:.1} s</span></p>",
        frames.len() - 1,
        frames[0].0
    );
    for (k, (t, f)) in frames.iter().enumerate() {
        let _ = write!(
            html,
            "<div class=\"scene-frame\" data-k=\"{k}\" data-t=\"{t:.1}\"{}>{}{}</div>",
            if k == 0 {
                ""
            } else {
                " style=\"display:none\""
            },
            view(
                f,
                (0, 1),
                [range(0), range(1)],
                &format!("top (x-y), t = {t:.1} s")
            ),
            view(
                f,
                (0, 2),
                [range(0), range(2)],
                &format!("side (x-z), t = {t:.1} s")
            ),
        );
    }
    html
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_frame_draws_every_cable_in_both_views() {
        let robot = taut_core::model::parse_robot(
            &std::fs::read_to_string(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../params/robots/mcdpr_4base_8cable.yaml"
            ))
            .unwrap(),
            "mcdpr",
        )
        .unwrap();
        let tensions: Vec<Option<f64>> = (0..8)
            .map(|c| Some(if c == 2 { 7.0 } else { 2.0 }))
            .collect();
        let s = taut_core::node::scene::scene(
            &robot,
            &[0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
            &robot.nominal_base_poses(),
            &tensions,
        );
        let m = taut_ros::convert::markers(&s, taut_core::time::Stamp::ZERO, "world");
        let html = scene_html(&[(0.0, m.clone()), (1.0, m)]);
        assert_eq!(html.matches("class=\"scene-frame\"").count(), 2);
        assert_eq!(html.matches("class=\"cable\"").count(), 2 * 2 * 8);
        // Cable 3 is over T_max: red.
        assert_eq!(html.matches("stroke=\"#ff0000\"").count(), 2 * 2);
        assert!(html.contains("cable 3: 7.00 N"));
        assert_eq!(html.matches("<polygon").count(), 2 * 4);
    }
}
