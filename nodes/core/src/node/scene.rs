//! The robot as a picture: cables from their pulleys to the EE with their
//! tensions, the pulleys, the EE and the bases' footprints, in the world
//! frame. The master publishes it as a visualization_msgs/MarkerArray, and
//! the run report draws the same scene from a bag. Pure.

use crate::model::{EulerConvention, PlanarPose, Pose, Robot};

use super::PoseQ;

#[derive(Debug, Clone, PartialEq)]
pub struct SceneCable {
    pub id: u32,
    /// The exit pulley's centre D and the EE anchor A [m, world].
    pub pulley: [f64; 3],
    pub anchor: [f64; 3],
    /// The latest tension heard [N] (None: not yet).
    pub tension: Option<f64>,
    pub t_min: f64,
    pub t_max: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SceneBase {
    pub id: u32,
    pub pose: PlanarPose,
    /// Half extents of the footprint [m].
    pub footprint: [f64; 2],
}

#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub cables: Vec<SceneCable>,
    pub ee: PoseQ,
    /// Edge lengths of the box around the EE's anchors [m].
    pub ee_size: [f64; 3],
    pub bases: Vec<SceneBase>,
}

/// The scene with the EE at `ee` ([x, y, z, roll, pitch, yaw], R = Rx Ry
/// Rz), the bases at `bases` (robot order; ignored for a fixed frame) and
/// `tensions` per cable (robot order).
pub fn scene(
    robot: &Robot,
    ee: &[f64; 6],
    bases: &[PlanarPose],
    tensions: &[Option<f64>],
) -> Scene {
    let pose = Pose::from_zeta(ee, EulerConvention::Xyz);
    let cables = robot
        .cables
        .iter()
        .enumerate()
        .map(|(c, cable)| {
            let pulley = match cable.base {
                Some(b) => cable.pulley.on_base(&bases[b]).d,
                None => cable.pulley.d,
            };
            let anchor = pose.transform_point(&cable.anchor);
            SceneCable {
                id: cable.id,
                pulley: [pulley.x, pulley.y, pulley.z],
                anchor: [anchor.x, anchor.y, anchor.z],
                tension: tensions.get(c).copied().flatten(),
                t_min: cable.tension_min,
                t_max: cable.tension_max,
            }
        })
        .collect();
    Scene {
        cables,
        ee: PoseQ::from_zeta(ee),
        ee_size: ee_size(robot),
        bases: robot
            .bases
            .iter()
            .zip(bases)
            .map(|(b, p)| SceneBase {
                id: b.id,
                pose: *p,
                footprint: b.footprint,
            })
            .collect(),
    }
}

/// Edge lengths of the box around the EE's anchors [m] (1 cm at least).
pub fn ee_size(robot: &Robot) -> [f64; 3] {
    let mut size = [0.01f64; 3];
    for c in &robot.cables {
        for (k, s) in size.iter_mut().enumerate() {
            *s = s.max(2.0 * c.anchor[k].abs());
        }
    }
    size
}

/// A cable's colour (r, g, b, a in 0-1): blue at T_min through green to
/// yellow at T_max; red outside the band, grey when no tension was heard.
pub fn tension_colour(tension: Option<f64>, t_min: f64, t_max: f64) -> [f32; 4] {
    let Some(t) = tension else {
        return [0.6, 0.6, 0.6, 1.0];
    };
    if !(t_min..=t_max).contains(&t) {
        return [1.0, 0.0, 0.0, 1.0];
    }
    let u = ((t - t_min) / (t_max - t_min).max(1e-9)) as f32;
    if u < 0.5 {
        let s = 2.0 * u;
        [0.0, s, 1.0 - s, 1.0]
    } else {
        let s = 2.0 * u - 1.0;
        [s, 1.0, 0.0, 1.0]
    }
}

/// The robot as URDF for /robot_description: the EE (a box around its
/// anchors, with the platform's mass and inertia) and each base (its
/// footprint) on floating joints from `world`, each pulley (a disc of its
/// radius) fixed where [`super::frames`] puts it, and, where the robot
/// file gives the winches' drum, each drum on its base's deck below its
/// pulley, on a continuous joint `drum_<c>` (the angle the base publishes
/// on `/joint_states`). Link names are the TF frames (`ee`, `base_<i>`,
/// `base_<i>_pulley_<c>`, `base_<i>_drum_<c>`), so RViz's RobotModel
/// places each link by TF (the drums' from robot_state_publisher).
pub fn urdf(robot: &Robot, world: &str, ee: &str) -> String {
    use std::fmt::Write;
    let [sx, sy, sz] = ee_size(robot);
    let p = &robot.platform;
    let i = &p.inertia;
    let mut out = String::new();
    let _ = writeln!(out, "<?xml version=\"1.0\"?>");
    let _ = writeln!(out, "<robot name=\"{}\">", robot.name);
    let _ = writeln!(out, "  <link name=\"{world}\"/>");
    let _ = writeln!(
        out,
        "  <link name=\"{ee}\">\n    <visual><geometry><box size=\"{sx} {sy} {sz}\"/></geometry></visual>\n    <inertial><origin xyz=\"{} {} {}\"/><mass value=\"{}\"/><inertia ixx=\"{}\" ixy=\"{}\" ixz=\"{}\" iyy=\"{}\" iyz=\"{}\" izz=\"{}\"/></inertial>\n  </link>",
        p.com.x,
        p.com.y,
        p.com.z,
        p.mass,
        i[(0, 0)],
        i[(0, 1)],
        i[(0, 2)],
        i[(1, 1)],
        i[(1, 2)],
        i[(2, 2)]
    );
    let _ = writeln!(
        out,
        "  <joint name=\"{ee}_joint\" type=\"floating\"><parent link=\"{world}\"/><child link=\"{ee}\"/></joint>"
    );
    let pulley = |out: &mut String, parent: &str, name: &str, c: &crate::model::Cable| {
        let f = super::frames::pulley(&c.pulley);
        let q = nalgebra::UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
            f.orientation[3],
            f.orientation[0],
            f.orientation[1],
            f.orientation[2],
        ));
        let (r, pi, y) = q.euler_angles();
        let [x, yy, z] = f.position;
        let _ = writeln!(
            out,
            "  <link name=\"{name}\"><visual><origin rpy=\"1.5707963267948966 0 0\"/><geometry><cylinder radius=\"{}\" length=\"0.005\"/></geometry></visual></link>\n  <joint name=\"{name}_joint\" type=\"fixed\"><parent link=\"{parent}\"/><child link=\"{name}\"/><origin xyz=\"{x} {yy} {z}\" rpy=\"{r} {pi} {y}\"/></joint>",
            c.pulley.radius
        );
    };
    for (b, base) in robot.bases.iter().enumerate() {
        let name = format!("base_{}", base.id);
        let [fx, fy] = base.footprint;
        let _ = writeln!(
            out,
            "  <link name=\"{name}\"><visual><origin xyz=\"0 0 0.025\"/><geometry><box size=\"{} {} 0.05\"/></geometry></visual><inertial><mass value=\"{}\"/><inertia ixx=\"0\" ixy=\"0\" ixz=\"0\" iyy=\"0\" iyz=\"0\" izz=\"0\"/></inertial></link>\n  <joint name=\"{name}_joint\" type=\"floating\"><parent link=\"{world}\"/><child link=\"{name}\"/></joint>",
            2.0 * fx,
            2.0 * fy,
            base.mass
        );
        for c in robot.cables.iter().filter(|c| c.base == Some(b)) {
            pulley(&mut out, &name, &format!("{name}_pulley_{}", c.id), c);
            if let Some(w) = &robot.winch {
                drum(&mut out, &name, c, w.drum_radius);
            }
        }
    }
    for c in robot.cables.iter().filter(|c| c.base.is_none()) {
        pulley(&mut out, world, &format!("pulley_{}", c.id), c);
    }
    out.push_str("</robot>\n");
    out
}

/// The URDF's name of cable `id`'s drum joint (on `/joint_states`).
pub fn drum_joint(id: u32) -> String {
    format!("drum_{id}")
}

/// Cable `c`'s winch drum on base link `base`: a cylinder about the
/// base's y axis on its deck (0.05 m) below the pulley.
fn drum(out: &mut String, base: &str, c: &crate::model::Cable, radius: f64) {
    use std::fmt::Write;
    let [x, y, _] = super::frames::pulley(&c.pulley).position;
    let joint = drum_joint(c.id);
    let _ = writeln!(
        out,
        "  <link name=\"{base}_drum_{id}\"><visual><origin rpy=\"1.5707963267948966 0 0\"/><geometry><cylinder radius=\"{radius}\" length=\"0.02\"/></geometry></visual></link>\n  <joint name=\"{joint}\" type=\"continuous\"><parent link=\"{base}\"/><child link=\"{base}_drum_{id}\"/><origin xyz=\"{x} {y} {z}\"/><axis xyz=\"0 1 0\"/></joint>",
        id = c.id,
        z = 0.05 + radius,
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::node::fixtures::mcdpr;

    #[test]
    fn cables_run_from_their_pulleys_on_the_bases_to_the_anchors() {
        let robot = mcdpr();
        let bases = robot.nominal_base_poses();
        let mut tensions = vec![Some(2.0); robot.cables.len()];
        tensions[3] = None;
        let s = scene(&robot, &[0.1, 0.0, 0.5, 0.0, 0.0, 0.0], &bases, &tensions);
        assert_eq!(s.cables.len(), 8);
        // Cable 1: the upper pulley of base 1, 1 m up its mast.
        let c = &s.cables[0];
        let d = robot.cables[0].pulley.on_base(&bases[0]).d;
        assert_eq!(c.pulley, [d.x, d.y, d.z]);
        assert!((c.pulley[2] - 1.0).abs() < 1e-12);
        let a = robot.cables[0].anchor;
        assert_eq!(c.anchor, [0.1 + a.x, a.y, 0.5 + a.z]);
        assert_eq!((c.tension, s.cables[3].tension), (Some(2.0), None));
        assert_eq!(s.ee_size, [0.1, 0.1, 0.1]);
        assert_eq!(s.bases[2].id, 3);
    }

    #[test]
    fn the_urdf_names_every_tf_frame_once() {
        let robot = mcdpr();
        let u = urdf(&robot, "world", "ee");
        assert!(u.starts_with("<?xml") && u.trim_end().ends_with("</robot>"));
        for name in [
            "world",
            "ee",
            "base_1",
            "base_4",
            "base_2_pulley_3",
            "base_4_pulley_8",
        ] {
            assert_eq!(
                u.matches(&format!("<link name=\"{name}\"")).count(),
                1,
                "{name}\n{u}"
            );
        }
        // World, EE, 4 bases, 8 pulleys, 8 drums.
        assert_eq!(u.matches("<link ").count(), 1 + 1 + 4 + 8 + 8);
        assert_eq!(u.matches("<joint ").count(), 1 + 4 + 8 + 8);
        assert_eq!(u.matches("type=\"continuous\"").count(), 8);
        assert!(
            u.contains("<joint name=\"drum_3\" type=\"continuous\"><parent link=\"base_2\"/><child link=\"base_2_drum_3\"/>"),
            "{u}"
        );
        assert!(u.contains("<mass value=\"0.3\"/>"), "{u}");
    }

    #[test]
    fn colours_say_where_a_tension_is_in_its_band() {
        assert_eq!(tension_colour(Some(0.5), 0.5, 5.0), [0.0, 0.0, 1.0, 1.0]);
        assert_eq!(tension_colour(Some(2.75), 0.5, 5.0), [0.0, 1.0, 0.0, 1.0]);
        assert_eq!(tension_colour(Some(5.0), 0.5, 5.0), [1.0, 1.0, 0.0, 1.0]);
        assert_eq!(tension_colour(Some(5.1), 0.5, 5.0), [1.0, 0.0, 0.0, 1.0]);
        assert_eq!(tension_colour(Some(0.2), 0.5, 5.0), [1.0, 0.0, 0.0, 1.0]);
        assert_eq!(tension_colour(None, 0.5, 5.0), [0.6, 0.6, 0.6, 1.0]);
    }
}
