//! Robot description files (`params/robots/*.yaml`): parsing and validation.
//! Pure: takes the text and the name to quote in messages, reads no file.
//!
//! ```yaml
//! name: uacdpr_irma4u
//! gravity: 9.81                  # optional, m/s^2 along -z
//! platform: {mass: 12.992, com: [0, 0, 0.173], inertia: [ixx, iyy, izz]}
//! tension: {min: 20, max: 150}   # default bounds of every cable [N]
//! controlled: [x, y, z, yaw]     # underactuated only: imposed equilibrium rows
//! bases:                         # optional mobile bases
//!   - {id: 1, pose: [x, y, yaw], mass: 10, footprint: [0.2, 0.15]}
//! cables:
//!   - id: 1
//!     anchor: [0.075, -0.075, 0.266]   # platform frame
//!     base: 1                          # optional: pulley numbers in that base's frame
//!     pulley: {d: [..], i: [..], j: [..], k: [..], radius: 0.03}
//!     tension: {min: .., max: ..}      # optional override
//! winch: {drum_radius: 0.01, counts_per_rev: 4096,  # optional: for hardware
//!         max_speed: 0.5, max_accel: 2.0}           # optional: the path check's
//! clearance: 0.001               # optional: least distance between cables [m]
//! ```

use std::collections::HashMap;

use nalgebra::{Matrix3, Vector3};

use super::pose::PlanarPose;
use super::robot::{
    Base, Cable, Coordinate, DEFAULT_CLEARANCE, Platform, Pulley, Robot, Winch, WinchLimits,
};
use crate::error::ParamsError;
use crate::yaml::{Document, Map, Node};

const FRAME_TOL: f64 = 1e-6;

/// Parses and validates a robot description.
pub fn parse_robot(text: &str, origin: &str) -> Result<Robot, ParamsError> {
    let doc = Document::parse(text, origin)?;
    let root = doc.root().map_of(&[
        "name",
        "gravity",
        "platform",
        "tension",
        "controlled",
        "bases",
        "cables",
        "winch",
        "clearance",
    ])?;

    let name = root.req("name")?.str()?.to_string();
    let gravity = match root.opt("gravity") {
        Some(g) => g.positive_f64()?,
        None => 9.81,
    };
    let platform = parse_platform(&root.req("platform")?)?;
    let default_bounds = match root.opt("tension") {
        Some(t) => Some(parse_bounds(&t)?),
        None => None,
    };

    let mut bases = Vec::new();
    let mut base_index: HashMap<u32, usize> = HashMap::new();
    if let Some(list) = root.opt("bases") {
        for node in list.seq()? {
            let base = parse_base(&node)?;
            if base_index.insert(base.id, bases.len()).is_some() {
                return Err(node.error(format!("duplicate base id {}", base.id)));
            }
            bases.push(base);
        }
    }

    let cables_node = root.req("cables")?;
    let mut cables = Vec::new();
    let mut seen: HashMap<u32, usize> = HashMap::new();
    for node in cables_node.seq()? {
        let cable = parse_cable(&node, default_bounds, &base_index)?;
        if let Some(first) = seen.insert(cable.id, node.line()) {
            return Err(node.error(format!(
                "duplicate cable id {} (first used on line {first})",
                cable.id
            )));
        }
        cables.push(cable);
    }
    if cables.is_empty() {
        return Err(cables_node.error("a robot needs at least one cable"));
    }

    let controlled = match root.opt("controlled") {
        Some(node) if cables.len() >= 6 => {
            return Err(node.error(format!(
                "`controlled` is for underactuated robots (fewer than 6 cables); this one has {}: remove it",
                cables.len()
            )));
        }
        Some(node) => {
            let mut out = Vec::new();
            for item in node.seq()? {
                let s = item.str()?;
                let c = Coordinate::parse(s).ok_or_else(|| {
                    item.error(format!(
                        "unknown coordinate `{s}` (x, y, z, roll, pitch, yaw)"
                    ))
                })?;
                if out.contains(&c) {
                    return Err(item.error(format!("coordinate `{s}` listed twice")));
                }
                out.push(c);
            }
            if out.len() != cables.len() {
                return Err(node.error(format!(
                    "an underactuated robot imposes one equilibrium row per cable: {} coordinates for {} cables",
                    out.len(),
                    cables.len()
                )));
            }
            out
        }
        None if cables.len() < 6 => {
            return Err(root.node().error(format!(
                "missing field `controlled`: a robot with {} cables (< 6) must name the {} coordinates whose equilibrium it imposes",
                cables.len(),
                cables.len()
            )));
        }
        None => Vec::new(),
    };

    let (winch, winch_limits) = parse_winch(root.opt("winch"))?;
    let clearance = match root.opt("clearance") {
        Some(c) => c.non_negative_f64()?,
        None => DEFAULT_CLEARANCE,
    };

    Ok(Robot {
        name,
        gravity,
        platform,
        cables,
        bases,
        controlled,
        winch,
        winch_limits,
        clearance,
    })
}

/// `winch`: the drum and encoder (hardware), and the reeling limits (the
/// path check; defaults without them).
fn parse_winch(node: Option<Node>) -> Result<(Option<Winch>, WinchLimits), ParamsError> {
    let Some(node) = node else {
        return Ok((None, WinchLimits::default()));
    };
    let w = node.map_of(&["drum_radius", "counts_per_rev", "max_speed", "max_accel"])?;
    let d = WinchLimits::default();
    let limit = |key: &str, default: f64| w.opt(key).map_or(Ok(default), |v| v.positive_f64());
    let limits = WinchLimits {
        max_speed: limit("max_speed", d.max_speed)?,
        max_accel: limit("max_accel", d.max_accel)?,
    };
    let winch = Winch {
        drum_radius: w.req("drum_radius")?.positive_f64()?,
        counts_per_rev: w.req("counts_per_rev")?.positive_f64()?,
    };
    Ok((Some(winch), limits))
}

fn parse_platform(node: &Node) -> Result<Platform, ParamsError> {
    let m = node.map_of(&["mass", "com", "inertia"])?;
    let mass = m.req("mass")?.positive_f64()?;
    let com = m.req("com")?.vector3()?;
    let inertia = match m.opt("inertia") {
        Some(n) => parse_inertia(&n)?,
        None => Matrix3::zeros(),
    };
    Ok(Platform { mass, com, inertia })
}

/// `[ixx, iyy, izz]` or `[ixx, iyy, izz, ixy, ixz, iyz]`, positive definite.
fn parse_inertia(node: &Node) -> Result<Matrix3<f64>, ParamsError> {
    let items = node.seq()?;
    let v: Vec<f64> = items.iter().map(Node::f64).collect::<Result<_, _>>()?;
    let i = match v.len() {
        3 => Matrix3::from_diagonal(&Vector3::new(v[0], v[1], v[2])),
        6 => Matrix3::new(v[0], v[3], v[4], v[3], v[1], v[5], v[4], v[5], v[2]),
        n => return Err(node.error(format!("expected 3 or 6 numbers, found {n}"))),
    };
    if i.cholesky().is_none() {
        return Err(node.error("inertia must be positive definite"));
    }
    Ok(i)
}

fn parse_bounds(node: &Node) -> Result<(f64, f64), ParamsError> {
    let m = node.map_of(&["min", "max"])?;
    let lo_node = m.req("min")?;
    let lo = lo_node.non_negative_f64()?;
    let hi_node = m.req("max")?;
    let hi = hi_node.positive_f64()?;
    if hi <= lo {
        return Err(hi_node.error(format!("max ({hi}) must exceed min ({lo})")));
    }
    Ok((lo, hi))
}

fn parse_base(node: &Node) -> Result<Base, ParamsError> {
    let m = node.map_of(&["id", "pose", "mass", "footprint"])?;
    let id = m.req("id")?.u32()?;
    let [x, y, yaw] = m.req("pose")?.f64_array::<3>()?;
    let mass = m.req("mass")?.positive_f64()?;
    let fp_node = m.req("footprint")?;
    let footprint = fp_node.f64_array::<2>()?;
    if footprint.iter().any(|&h| h <= 0.0) {
        return Err(fp_node.error(format!("half extents must be positive (got {footprint:?})")));
    }
    Ok(Base {
        id,
        pose: PlanarPose::new(x, y, yaw),
        mass,
        footprint,
    })
}

fn parse_cable(
    node: &Node,
    default_bounds: Option<(f64, f64)>,
    base_index: &HashMap<u32, usize>,
) -> Result<Cable, ParamsError> {
    let m = node.map_of(&["id", "anchor", "pulley", "base", "tension"])?;
    let id = m.req("id")?.u32()?;
    let anchor = m.req("anchor")?.vector3()?;
    let pulley = parse_pulley(&m, "pulley")?;
    let base = match m.opt("base") {
        Some(b) => {
            let bid = b.u32()?;
            Some(
                *base_index
                    .get(&bid)
                    .ok_or_else(|| b.error(format!("no base with id {bid}")))?,
            )
        }
        None => None,
    };
    let (tension_min, tension_max) = match m.opt("tension") {
        Some(t) => parse_bounds(&t)?,
        None => default_bounds.ok_or_else(|| {
            node.error(format!(
                "cable {id}: no `tension` bounds, and the file has no top-level `tension` default"
            ))
        })?,
    };
    Ok(Cable {
        id,
        anchor,
        pulley,
        base,
        tension_min,
        tension_max,
    })
}

fn parse_pulley(parent: &Map, key: &str) -> Result<Pulley, ParamsError> {
    let node = parent.req(key)?;
    let m = node.map_of(&["d", "i", "j", "k", "radius"])?;
    let d = m.req("d")?.vector3()?;
    let mut axes = [Vector3::zeros(); 3];
    for (axis, name) in axes.iter_mut().zip(["i", "j", "k"]) {
        let n = m.req(name)?;
        *axis = n.vector3()?;
        let norm = axis.norm();
        if (norm - 1.0).abs() > FRAME_TOL {
            return Err(n.error(format!("{name} is not a unit vector (norm {norm:.6})")));
        }
    }
    let [i, j, k] = axes;
    for (a, b, name) in [(i, j, "i.j"), (j, k, "j.k"), (i, k, "i.k")] {
        let dot = a.dot(&b);
        if dot.abs() > FRAME_TOL {
            return Err(node.error(format!(
                "pulley frame is not orthonormal: {name} = {dot:.6}"
            )));
        }
    }
    if (i.cross(&j) - k).norm() > FRAME_TOL {
        return Err(node.error("pulley frame is left-handed: i x j must equal k"));
    }
    let radius = m.req("radius")?.non_negative_f64()?;
    Ok(Pulley { d, i, j, k, radius })
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "\
name: tiny
platform:
  mass: 2.0
  com: [0, 0, 0.1]
tension: {min: 1, max: 100}
controlled: [x, y, z]
cables:
  - id: 1
    anchor: [0.1, 0, 0]
    pulley: {d: [1, 0, 2], i: [0, 0, -1], j: [0, 1, 0], k: [1, 0, 0], radius: 0.02}
  - id: 2
    anchor: [-0.1, 0, 0]
    pulley: {d: [-1, 0, 2], i: [0, 0, -1], j: [0, 1, 0], k: [1, 0, 0], radius: 0.02}
  - id: 3
    anchor: [0, 0.1, 0]
    pulley: {d: [0, 1, 2], i: [0, 0, -1], j: [0, 1, 0], k: [1, 0, 0], radius: 0.0}
";

    fn err(text: &str) -> ParamsError {
        parse_robot(text, "robot.yaml").expect_err("must be rejected")
    }

    #[test]
    fn parses_a_valid_file() {
        let r = parse_robot(GOOD, "robot.yaml").unwrap();
        assert_eq!(r.cables.len(), 3);
        assert_eq!(r.cables[2].pulley.radius, 0.0);
        assert_eq!(r.cables[0].tension_max, 100.0);
        assert_eq!(
            r.controlled,
            vec![Coordinate::X, Coordinate::Y, Coordinate::Z]
        );
    }

    #[test]
    fn negative_radius_names_line_and_field() {
        let e = err(&GOOD.replace("radius: 0.0}", "radius: -0.03}"));
        assert_eq!(
            (e.line, e.field.as_str()),
            (16, "cables[2].pulley.radius"),
            "{e}"
        );
        assert!(e.message.contains("-0.03"), "{e}");
        assert!(e.to_string().starts_with("robot.yaml:16:"), "{e}");
    }

    #[test]
    fn non_orthonormal_frame() {
        let e = err(&GOOD.replacen(
            "k: [1, 0, 0], radius: 0.02",
            "k: [0.93, 0, 0], radius: 0.02",
            1,
        ));
        assert_eq!(
            (e.line, e.field.as_str()),
            (10, "cables[0].pulley.k"),
            "{e}"
        );
        assert!(e.message.contains("norm 0.93"), "{e}");
        let e = err(&GOOD.replacen("j: [0, 1, 0]", "j: [0, 0, 1]", 1));
        assert!(e.message.contains("orthonormal"), "{e}");
        let e = err(&GOOD.replacen("k: [1, 0, 0]", "k: [-1, 0, 0]", 1));
        assert!(e.message.contains("left-handed"), "{e}");
    }

    #[test]
    fn missing_anchor() {
        let e = err(&GOOD.replace("    anchor: [0, 0.1, 0]\n", ""));
        assert_eq!((e.line, e.field.as_str()), (14, "cables[2].anchor"), "{e}");
        assert!(e.message.contains("missing field `anchor`"), "{e}");
    }

    #[test]
    fn zero_mass() {
        let e = err(&GOOD.replace("mass: 2.0", "mass: 0"));
        assert_eq!((e.line, e.field.as_str()), (3, "platform.mass"), "{e}");
    }

    #[test]
    fn duplicate_ids() {
        let e = err(&GOOD.replace("id: 3", "id: 1"));
        assert_eq!(e.line, 14, "{e}");
        assert!(
            e.message
                .contains("duplicate cable id 1 (first used on line 8)"),
            "{e}"
        );
    }

    #[test]
    fn unknown_keys() {
        let e = err(&GOOD.replace("  com: [0, 0, 0.1]", "  com: [0, 0, 0.1]\n  colour: red"));
        assert_eq!((e.line, e.field.as_str()), (5, "platform.colour"), "{e}");
        assert!(e.message.contains("unknown key `colour`"), "{e}");
    }

    #[test]
    fn a_misspelt_required_key_is_unknown_not_missing() {
        let e = err(&GOOD.replace("controlled:", "controled:"));
        assert_eq!((e.line, e.field.as_str()), (6, "controled"), "{e}");
        assert!(
            e.message
                .contains("unknown key `controled` (expected one of: name, gravity"),
            "{e}"
        );
    }

    #[test]
    fn controlled_rows_only_for_underactuated_robots() {
        let mut text = GOOD.to_string();
        for id in 4..=6 {
            text += &format!(
                "  - id: {id}\n    anchor: [0, 0, 0.1]\n    pulley: {{d: [0, 0, 2], i: [0, 0, -1], j: [0, 1, 0], k: [1, 0, 0], radius: 0.0}}\n"
            );
        }
        let e = err(&text);
        assert!(
            e.message
                .contains("`controlled` is for underactuated robots"),
            "{e}"
        );
        assert_eq!(e.line, 6);
    }

    #[test]
    fn type_and_syntax_errors() {
        let e = err(&GOOD.replace("com: [0, 0, 0.1]", "com: [0, 0]"));
        assert!(e.message.contains("expected 3 numbers, found 2"), "{e}");
        let e = err(&GOOD.replace("mass: 2.0", "mass: heavy"));
        assert!(
            e.message.contains("expected a number, found a string"),
            "{e}"
        );
        let e = err("name: [unclosed\n");
        assert!(e.message.starts_with("YAML syntax"), "{e}");
    }

    #[test]
    fn underactuated_needs_controlled_rows() {
        let e = err(&GOOD.replace("controlled: [x, y, z]\n", ""));
        assert!(e.message.contains("missing field `controlled`"), "{e}");
        let e = err(&GOOD.replace("controlled: [x, y, z]", "controlled: [x, y]"));
        assert!(e.message.contains("2 coordinates for 3 cables"), "{e}");
    }

    #[test]
    fn bounds_and_bases() {
        let e = err(&GOOD.replace("tension: {min: 1, max: 100}", "tension: {min: 10, max: 5}"));
        assert!(e.message.contains("must exceed min"), "{e}");
        let e = err(&GOOD.replacen(
            "    anchor: [0.1, 0, 0]\n",
            "    anchor: [0.1, 0, 0]\n    base: 7\n",
            1,
        ));
        assert!(e.message.contains("no base with id 7"), "{e}");
    }
}
