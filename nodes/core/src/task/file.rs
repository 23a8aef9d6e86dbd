//! Task files: a lab's path for the EE, as YAML or CSV (docs/TASKS.md).
//!
//! ```yaml
//! frame: world
//! margin: 0.2            # N: tensions planned inside [T_min + margin, T_max - margin]
//! limits: {speed: 0.05, accel: 0.2, angular_speed: 0.3, angular_accel: 1.0}
//! poses:                 # all untimed (the planner times them) ...
//!   - [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]
//!   - [0.1, 0.0, 0.5, 0.0, 0.0, 0.0]
//! # ... or all timed: - {t: 2.0, pose: [x, y, z, roll, pitch, yaw]}
//! ```
//!
//! CSV: a header `t,x,y,z,roll,pitch,yaw`, then one timed pose a line (the
//! limits and margin at their defaults). Pure: text in, task or a located
//! error out.

use crate::error::ParamsError;
use crate::yaml::{Document, Node};

/// The EE's limits along a task [m/s, m/s^2, rad/s, rad/s^2].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub speed: f64,
    pub accel: f64,
    pub angular_speed: f64,
    pub angular_accel: f64,
}

impl Default for Limits {
    /// The task format's documented defaults: a slow, careful EE.
    fn default() -> Self {
        Self {
            speed: 0.05,
            accel: 0.2,
            angular_speed: 0.3,
            angular_accel: 1.0,
        }
    }
}

/// A pose [x, y, z, roll, pitch, yaw] (R = Rx Ry Rz), in the world frame.
pub type Zeta = [f64; 6];

/// The poses of a task: untimed (the planner times them) or timed [s from
/// the task's start].
#[derive(Debug, Clone, PartialEq)]
pub enum Poses {
    Untimed(Vec<Zeta>),
    Timed(Vec<(f64, Zeta)>),
}

impl Poses {
    pub fn len(&self) -> usize {
        match self {
            Self::Untimed(p) => p.len(),
            Self::Timed(p) => p.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn first(&self) -> Option<&Zeta> {
        match self {
            Self::Untimed(p) => p.first(),
            Self::Timed(p) => p.first().map(|(_, z)| z),
        }
    }

    pub fn last(&self) -> Option<&Zeta> {
        match self {
            Self::Untimed(p) => p.last(),
            Self::Timed(p) => p.last().map(|(_, z)| z),
        }
    }
}

/// The distance between the positions of two poses [m] (their
/// orientations aside): how far the EE ended from where a task or a move
/// was to take it.
pub fn position_distance(a: &Zeta, b: &Zeta) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[derive(Debug, Clone, PartialEq)]
pub struct Task {
    /// Tensions are planned inside [T_min + margin, T_max - margin] [N].
    pub margin: f64,
    pub limits: Limits,
    pub poses: Poses,
    /// `reconfigure: true`: the bases may move the workspace with the task,
    /// on this floor, around these obstacles (`task::reconfigure`); None:
    /// they stay where they are.
    pub reconfigure: Option<super::site::Site>,
    /// A task whose fleet stands held longer than this [s] aborts: the EE
    /// and the bases stop where they stand (None: it waits and resumes).
    pub hold_timeout: Option<f64>,
}

/// The only frame a task may be given in (the master's fixed frame).
pub const FRAME: &str = "world";

/// A task file's text; `origin` names it in errors. YAML, or CSV when its
/// first line is the CSV header.
pub fn parse_task(text: &str, origin: &str) -> Result<Task, ParamsError> {
    if text.trim_start().starts_with("t,") {
        return parse_csv(text, origin);
    }
    let doc = Document::parse(text, origin)?;
    let root = doc.root().map_of(&[
        "frame",
        "margin",
        "limits",
        "poses",
        "reconfigure",
        "floor",
        "obstacles",
        "hold_timeout",
    ])?;
    if let Some(f) = root.opt("frame")
        && f.str()? != FRAME
    {
        return Err(f.error(format!(
            "a task is given in `{FRAME}` (the master's fixed frame), not `{}`",
            f.str()?
        )));
    }
    let margin = match root.opt("margin") {
        Some(m) => m.non_negative_f64()?,
        None => 0.0,
    };
    let limits = match root.opt("limits") {
        Some(l) => parse_limits(&l)?,
        None => Limits::default(),
    };
    let poses_node = root.req("poses")?;
    let poses = parse_poses(&poses_node)?;
    check_poses(&poses, |k| poses_node.error(k))?;
    let hold_timeout = match root.opt("hold_timeout") {
        Some(h) if h.non_negative_f64()? > 0.0 => Some(h.non_negative_f64()?),
        Some(h) => return Err(h.error("a hold timeout is a positive time [s]")),
        None => None,
    };
    Ok(Task {
        margin,
        limits,
        poses,
        reconfigure: parse_site(&root)?,
        hold_timeout,
    })
}

/// `reconfigure`, `floor` and `obstacles` (the last two only with the
/// first true).
fn parse_site(root: &crate::yaml::Map) -> Result<Option<super::site::Site>, ParamsError> {
    let on = match root.opt("reconfigure") {
        Some(r) => r.bool()?,
        None => false,
    };
    if !on {
        if let Some(n) = root.opt("floor").or_else(|| root.opt("obstacles")) {
            return Err(n.error("a floor and obstacles are for `reconfigure: true`"));
        }
        return Ok(None);
    }
    site_from(root).map(Some)
}

/// `floor` and `obstacles` of `root` (a task file's, or a scenario's
/// `site`, which the simulator keeps its bases and cables off).
pub fn site_from(root: &crate::yaml::Map) -> Result<super::site::Site, ParamsError> {
    use super::site::{Floor, Obstacle, Site, counter_clockwise};
    let floor = match root.opt("floor") {
        Some(f) => {
            let m = f.map_of(&["min", "max"])?;
            let (min, max) = (
                m.req("min")?.f64_array::<2>()?,
                m.req("max")?.f64_array::<2>()?,
            );
            if !(min[0] < max[0] && min[1] < max[1]) {
                return Err(f.error(format!("min {min:?} must be below max {max:?}")));
            }
            Some(Floor { min, max })
        }
        None => None,
    };
    let mut obstacles = Vec::new();
    if let Some(list) = root.opt("obstacles") {
        for o in list.seq()? {
            let m = o.map_of(&["polygon", "height"])?;
            let corners = m.req("polygon")?;
            let polygon: Vec<[f64; 2]> = (corners.seq()?.iter())
                .map(|c| c.f64_array::<2>())
                .collect::<Result<_, _>>()?;
            let polygon = counter_clockwise(&polygon).ok_or_else(|| {
                corners.error("an obstacle's polygon: at least 3 corners, convex, in order")
            })?;
            let height = m.req("height")?.positive_f64()?;
            obstacles.push(Obstacle { polygon, height });
        }
    }
    Ok(Site { floor, obstacles })
}

fn parse_limits(node: &Node) -> Result<Limits, ParamsError> {
    let m = node.map_of(&["speed", "accel", "angular_speed", "angular_accel"])?;
    let d = Limits::default();
    let read = |key: &str, default: f64| match m.opt(key) {
        Some(v) => v.positive_f64(),
        None => Ok(default),
    };
    Ok(Limits {
        speed: read("speed", d.speed)?,
        accel: read("accel", d.accel)?,
        angular_speed: read("angular_speed", d.angular_speed)?,
        angular_accel: read("angular_accel", d.angular_accel)?,
    })
}

/// All untimed (`[x, ..]`) or all timed (`{t, pose}`), never mixed.
fn parse_poses(node: &Node) -> Result<Poses, ParamsError> {
    let items = node.seq()?;
    let Some(first) = items.first() else {
        return Err(node.error("a task needs at least 2 poses, found none"));
    };
    if !first.is_map() {
        let poses = items
            .iter()
            .map(|i| match i.is_map() {
                true => Err(i.error("all poses untimed or all timed: this one is timed")),
                false => i.f64_array::<6>(),
            })
            .collect::<Result<_, _>>()?;
        return Ok(Poses::Untimed(poses));
    }
    let mut timed = Vec::with_capacity(items.len());
    for i in &items {
        if !i.is_map() {
            return Err(i.error("all poses untimed or all timed: this one is untimed"));
        }
        let m = i.map_of(&["t", "pose"])?;
        let t = m.req("t")?;
        let (at, pose) = (t.non_negative_f64()?, m.req("pose")?.f64_array::<6>()?);
        if let Some(&(prev, _)) = timed.last()
            && at <= prev
        {
            return Err(t.error(format!("times must increase: {at} s after {prev} s")));
        }
        timed.push((at, pose));
    }
    Ok(Poses::Timed(timed))
}

/// At least two poses.
fn check_poses(poses: &Poses, error: impl Fn(String) -> ParamsError) -> Result<(), ParamsError> {
    if poses.len() < 2 {
        return Err(error(format!(
            "a task needs at least 2 poses, found {}",
            poses.len()
        )));
    }
    Ok(())
}

/// `t,x,y,z,roll,pitch,yaw` then timed poses.
fn parse_csv(text: &str, origin: &str) -> Result<Task, ParamsError> {
    let at = |line: usize, field: &str, message: String| ParamsError {
        file: origin.to_string(),
        line,
        column: 1,
        field: field.to_string(),
        message,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let header: Vec<String> = match lines.next() {
        Some((_, h)) => h.split(',').map(|s| s.trim().to_string()).collect(),
        None => Vec::new(),
    };
    const HEADER: [&str; 7] = ["t", "x", "y", "z", "roll", "pitch", "yaw"];
    if header != HEADER {
        return Err(at(
            1,
            "header",
            format!("expected the header {}", HEADER.join(",")),
        ));
    }
    let mut timed: Vec<(f64, Zeta)> = Vec::new();
    for (k, line) in lines {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != 7 {
            let found = cells.len();
            return Err(at(k + 1, "", format!("expected 7 values, found {found}")));
        }
        let mut v = [0.0; 7];
        for (j, (cell, out)) in cells.iter().zip(&mut v).enumerate() {
            *out = cell
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    at(
                        k + 1,
                        HEADER[j],
                        format!("expected a finite number, found `{cell}`"),
                    )
                })?;
        }
        if let Some(&(prev, _)) = timed.last()
            && v[0] <= prev
        {
            return Err(at(
                k + 1,
                "t",
                format!("times must increase: {} s after {prev} s", v[0]),
            ));
        }
        timed.push((v[0], [v[1], v[2], v[3], v[4], v[5], v[6]]));
    }
    let poses = Poses::Timed(timed);
    check_poses(&poses, |m| at(1, "poses", m))?;
    Ok(Task {
        margin: 0.0,
        limits: Limits::default(),
        poses,
        reconfigure: None,
        hold_timeout: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn untimed_and_timed_yaml_and_csv_parse() {
        let t = parse_task(
            "frame: world\nmargin: 0.2\nlimits: {speed: 0.1}\nposes:\n  - [0, 0, 0.5, 0, 0, 0]\n  - [0.1, 0, 0.5, 0, 0, 0]\n",
            "a.yaml",
        )
        .unwrap();
        assert_eq!(t.margin, 0.2);
        assert_eq!(t.limits.speed, 0.1);
        assert_eq!(t.limits.accel, Limits::default().accel);
        assert_eq!(t.poses.len(), 2);
        let t = parse_task(
            "poses:\n  - {t: 0, pose: [0, 0, 0.5, 0, 0, 0]}\n  - {t: 2.5, pose: [0.1, 0, 0.5, 0, 0, 0.1]}\n",
            "b.yaml",
        )
        .unwrap();
        assert_eq!(
            t.poses,
            Poses::Timed(vec![
                (0.0, [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]),
                (2.5, [0.1, 0.0, 0.5, 0.0, 0.0, 0.1])
            ])
        );
        let c = parse_task(
            "t,x,y,z,roll,pitch,yaw\n0,0,0,0.5,0,0,0\n1.5,0.1,0,0.5,0,0,0\n",
            "c.csv",
        )
        .unwrap();
        assert_eq!(c.poses.len(), 2);
    }

    #[test]
    fn bad_tasks_are_refused_with_file_line_and_field() {
        let bad = |text: &str| parse_task(text, "t.yaml").unwrap_err();
        let e = bad("frame: base_1\nposes: [[0,0,0.5,0,0,0],[0,0,0.5,0,0,0]]\n");
        assert!(e.message.contains("not `base_1`"), "{e}");
        assert_eq!((e.line, e.field.as_str()), (1, "frame"));
        let e = bad("poses:\n  - [0, 0, .nan, 0, 0, 0]\n  - [0, 0, 0.5, 0, 0, 0]\n");
        assert!(e.message.contains("finite"), "{e}");
        assert_eq!(e.line, 2);
        let e = bad("poses:\n  - [0, 0, 0.5, 0, 0, 0]\n");
        assert!(e.message.contains("at least 2 poses, found 1"), "{e}");
        let e = bad(
            "poses:\n  - {t: 1, pose: [0, 0, 0.5, 0, 0, 0]}\n  - {t: 1, pose: [0, 0, 0.5, 0, 0, 0]}\n",
        );
        assert!(e.message.contains("times must increase"), "{e}");
        assert_eq!(e.line, 3);
        let e = bad("poses:\n  - {t: 0, pose: [0, 0, 0.5, 0, 0, 0]}\n  - [0, 0, 0.5, 0, 0, 0]\n");
        assert!(e.message.contains("all timed"), "{e}");
        let e = bad("poses:\n  - [0, 0, 0.5, 0, 0]\n  - [0, 0, 0.5, 0, 0, 0]\n");
        assert!(e.message.contains("expected 6 numbers"), "{e}");
        let e = bad("limits: {speed: -1}\nposes: [[0,0,0.5,0,0,0],[0,0,0.5,0,0,0]]\n");
        assert!(e.message.contains("positive"), "{e}");
        let e = bad("hold_timeout: 0\nposes: [[0,0,0.5,0,0,0],[0,0,0.5,0,0,0]]\n");
        assert!(e.message.contains("positive time"), "{e}");
        assert_eq!((e.line, e.field.as_str()), (1, "hold_timeout"));
        let ok = "hold_timeout: 2.5\nposes: [[0,0,0.5,0,0,0],[0,0,0.5,0,0,0]]\n";
        assert_eq!(parse_task(ok, "t.yaml").unwrap().hold_timeout, Some(2.5));
        let e = bad("speed: 1\nposes: [[0,0,0.5,0,0,0],[0,0,0.5,0,0,0]]\n");
        assert!(e.message.contains("unknown key `speed`"), "{e}");
        let e = parse_task(
            "t,x,y,z,roll,pitch,yaw\n0,0,0,0.5,0,0,0\n0,0,0,nan,0,0,0\n",
            "c.csv",
        )
        .unwrap_err();
        assert_eq!((e.line, e.field.as_str()), (3, "z"));
        let e = parse_task(
            "t,x,y,z,roll,pitch,yaw\n1,0,0,0.5,0,0,0\n0.5,0,0,0.5,0,0,0\n",
            "c.csv",
        )
        .unwrap_err();
        assert!(e.message.contains("times must increase"), "{e}");
    }

    #[test]
    fn a_site_comes_with_reconfigure_and_its_errors_are_located() {
        let text = "reconfigure: true\nfloor: {min: [-3, -3], max: [5, 3]}\nobstacles:\n  - {polygon: [[1, -0.2], [1, 0.2], [1.4, 0.2], [1.4, -0.2]], height: 2}\nposes:\n  - [0, 0, 0.5, 0, 0, 0]\n  - [1, 0, 0.5, 0, 0, 0]\n";
        let site = parse_task(text, "t.yaml").unwrap().reconfigure.unwrap();
        assert_eq!(site.floor.unwrap().max, [5.0, 3.0]);
        // Clockwise as given: stored counter-clockwise.
        assert_eq!(site.obstacles[0].polygon[..2], [[1.4, -0.2], [1.4, 0.2]]);
        let plain = text.replace("reconfigure: true\n", "");
        let e = parse_task(&plain, "t.yaml").unwrap_err();
        assert_eq!((e.line, e.field.as_str()), (1, "floor"), "{e}");
        let dented = text.replace("[1.4, 0.2], [1.4, -0.2]", "[1.1, 0.0], [1.4, -0.2]");
        let e = parse_task(&dented, "t.yaml").unwrap_err();
        assert!(e.message.contains("convex"), "{e}");
        assert_eq!(e.line, 4, "{e}");
        let upside = text.replace("min: [-3, -3], max: [5, 3]", "min: [5, -3], max: [-3, 3]");
        assert!(parse_task(&upside, "t.yaml").is_err());
    }
}
