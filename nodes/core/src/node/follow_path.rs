//! The /follow_path action's codec (taut_msgs/action/FollowPath): a goal
//! into a task, the master's task updates into feedback and results. Field
//! copies and the goal's own checks; the planning is the master core's.

use taut_msgs::{FollowPathFeedback, FollowPathGoal, FollowPathResult};

use super::codec::pose_q;
use super::task_run::{TaskRefusal, TaskUpdate};
use crate::task::file::FRAME;
use crate::task::site::{Floor, Obstacle, Site, counter_clockwise};
use crate::task::{Limits, Poses, Task, Zeta};

/// The goal as a task: its frame (empty or the master's), every pose
/// finite, one time per pose (or none: the master times it), a limit of 0
/// taking the task format's default.
pub fn task(goal: &FollowPathGoal) -> Result<Task, String> {
    if !(goal.frame_id.is_empty() || goal.frame_id == FRAME) {
        return Err(format!(
            "a task is given in `{FRAME}` (the master's fixed frame), not `{}`",
            goal.frame_id
        ));
    }
    let poses: Vec<Zeta> = (goal.poses.iter().enumerate())
        .map(|(k, p)| pose_q(p).zeta().ok_or(format!("pose {k} is not finite")))
        .collect::<Result<_, _>>()?;
    let poses = match goal.times.len() {
        0 => Poses::Untimed(poses),
        n if n == poses.len() => Poses::Timed(goal.times.iter().copied().zip(poses).collect()),
        n => return Err(format!("{n} times for {} poses", poses.len())),
    };
    let hold_timeout = match goal.hold_timeout {
        0.0 => None,
        h if h.is_finite() && h > 0.0 => Some(h),
        h => return Err(format!("hold_timeout {h}: a time > 0 [s], or 0 to wait")),
    };
    let d = Limits::default();
    let or = |v: f64, default: f64| if v == 0.0 { default } else { v };
    Ok(Task {
        margin: goal.margin,
        limits: Limits {
            speed: or(goal.speed, d.speed),
            accel: or(goal.accel, d.accel),
            angular_speed: or(goal.angular_speed, d.angular_speed),
            angular_accel: or(goal.angular_accel, d.angular_accel),
        },
        poses,
        reconfigure: goal.reconfigure.then(|| site(goal)).transpose()?,
        hold_timeout,
    })
}

/// The goal's floor and obstacles (`reconfigure`).
fn site(goal: &FollowPathGoal) -> Result<Site, String> {
    let floor = match goal.floor[..] {
        [] => None,
        [x0, y0, x1, y1] if x0 < x1 && y0 < y1 => Some(Floor {
            min: [x0, y0],
            max: [x1, y1],
        }),
        _ => {
            return Err(format!(
                "floor {:?}: x_min, y_min, x_max, y_max",
                goal.floor
            ));
        }
    };
    let mut obstacles = Vec::new();
    let mut rest = &goal.obstacles[..];
    while let [height, n, tail @ ..] = rest {
        let n = *n as usize;
        if !(height.is_finite() && *height > 0.0) || tail.len() < 2 * n {
            return Err(format!(
                "obstacle {}: height, n, then n x, y pairs",
                obstacles.len()
            ));
        }
        let corners: Vec<[f64; 2]> = tail[..2 * n].chunks(2).map(|c| [c[0], c[1]]).collect();
        let polygon = counter_clockwise(&corners).ok_or(format!(
            "obstacle {}: not a convex polygon",
            obstacles.len()
        ))?;
        obstacles.push(Obstacle {
            polygon,
            height: *height,
        });
        rest = &tail[2 * n..];
    }
    if !rest.is_empty() {
        return Err("obstacles: height, n, then n x, y pairs, per obstacle".into());
    }
    Ok(Site { floor, obstacles })
}

/// The flat form of a site for a goal (inverse of `site`): floor, obstacles.
pub fn site_fields(site: &Site) -> (Vec<f64>, Vec<f64>) {
    let floor = site
        .floor
        .map_or(Vec::new(), |f| vec![f.min[0], f.min[1], f.max[0], f.max[1]]);
    let obstacles = (site.obstacles.iter())
        .flat_map(|o| {
            let head = [o.height, o.polygon.len() as f64];
            head.into_iter().chain(o.polygon.iter().flatten().copied())
        })
        .collect();
    (floor, obstacles)
}

/// The result of a refused goal: the reason, and the check's where and
/// what when it was the check's.
pub fn refused(r: &TaskRefusal) -> FollowPathResult {
    let mut out = FollowPathResult {
        result: "refused".into(),
        message: r.to_string(),
        final_error: f64::NAN,
        min_margin: f64::NAN,
        ..Default::default()
    };
    if let TaskRefusal::Plan(p) = r {
        out.refusal_time = p.t;
        out.refusal_pose = p.pose.to_vec();
        out.refusal_quantity = p.quantity.clone();
        out.refusal_cables = p.cables.clone();
        out.refusal_value = p.value;
        out.refusal_limit = p.limit;
    }
    out
}

/// The result of a goal canceled while it was planned: nothing moved.
pub fn canceled_before_start() -> FollowPathResult {
    FollowPathResult {
        result: "canceled".into(),
        message: "canceled before it started: nothing moved".into(),
        final_error: f64::NAN,
        min_margin: f64::NAN,
        ..Default::default()
    }
}

pub fn feedback(u: &TaskUpdate) -> Option<FollowPathFeedback> {
    match *u {
        TaskUpdate::Feedback {
            time,
            pose_index,
            min_margin,
            tracking_error,
        } => Some(FollowPathFeedback {
            time,
            pose_index: pose_index as u32,
            min_margin,
            tracking_error,
        }),
        _ => None,
    }
}

/// The result of a task that ended (`duration`: its checked duration).
pub fn finished(u: &TaskUpdate, duration: f64) -> Option<FollowPathResult> {
    match u {
        TaskUpdate::Feedback { .. } => None,
        TaskUpdate::Finished {
            canceled,
            time,
            min_margin,
            final_error,
            ..
        } => Some(FollowPathResult {
            success: !canceled,
            result: if *canceled { "canceled" } else { "succeeded" }.into(),
            message: match canceled {
                true => format!("canceled: stopped at {time:.2} s of {duration:.2} s"),
                false => format!("done in {duration:.2} s, {final_error:.2e} m from the last pose"),
            },
            duration,
            min_margin: *min_margin,
            final_error: *final_error,
            ..Default::default()
        }),
        TaskUpdate::Aborted(why) => Some(FollowPathResult {
            result: "aborted".into(),
            message: why.clone(),
            duration,
            final_error: f64::NAN,
            min_margin: f64::NAN,
            ..Default::default()
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use taut_msgs::{Point, Pose, Quaternion};

    fn pose(x: f64) -> Pose {
        Pose {
            position: Point { x, y: 0.0, z: 0.5 },
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
        }
    }

    #[test]
    fn goals_become_tasks_and_bad_ones_say_why() {
        let mut goal = FollowPathGoal {
            poses: vec![pose(0.0), pose(0.1)],
            speed: 0.02,
            ..Default::default()
        };
        let t = task(&goal).unwrap();
        assert_eq!(t.limits.speed, 0.02);
        assert_eq!(t.limits.accel, Limits::default().accel);
        assert_eq!(
            t.poses,
            Poses::Untimed(vec![
                [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
                [0.1, 0.0, 0.5, 0.0, 0.0, 0.0]
            ])
        );
        goal.times = vec![0.0, 3.0];
        assert!(matches!(task(&goal).unwrap().poses, Poses::Timed(p) if p[1].0 == 3.0));
        goal.times = vec![0.0];
        assert_eq!(task(&goal).unwrap_err(), "1 times for 2 poses");
        goal.times.clear();
        goal.frame_id = "map".into();
        assert!(task(&goal).unwrap_err().contains("not `map`"));
        goal.frame_id = "world".into();
        goal.poses[1].position.y = f64::NAN;
        assert_eq!(task(&goal).unwrap_err(), "pose 1 is not finite");
        goal.poses[1].position.y = 0.0;
        goal.hold_timeout = -1.0;
        assert!(task(&goal).unwrap_err().contains("hold_timeout -1"));
        goal.hold_timeout = 3.0;
        assert_eq!(task(&goal).unwrap().hold_timeout, Some(3.0));
        goal.hold_timeout = 0.0;
        assert_eq!(task(&goal).unwrap().hold_timeout, None);
        // A reconfiguring goal's site, there and back.
        let site = Site {
            floor: Some(Floor {
                min: [-3.0, -3.0],
                max: [5.0, 3.0],
            }),
            obstacles: vec![Obstacle {
                polygon: vec![[1.0, 0.0], [2.0, 0.0], [2.0, 1.0]],
                height: 2.0,
            }],
        };
        (goal.floor, goal.obstacles) = site_fields(&site);
        goal.reconfigure = true;
        assert_eq!(task(&goal).unwrap().reconfigure, Some(site));
        goal.obstacles.pop();
        assert!(task(&goal).unwrap_err().contains("obstacle"));
    }

    #[test]
    fn a_refusal_by_the_check_carries_where_and_what() {
        let r = TaskRefusal::Plan(crate::task::Refusal {
            t: 1.5,
            pose: [0.6, 0.0, 0.5, 0.0, 0.0, 0.0],
            quantity: "tension".into(),
            cables: vec![3, 4],
            value: 0.1,
            limit: 1.2,
        });
        let out = refused(&r);
        assert_eq!(out.result, "refused");
        assert!(!out.success);
        assert_eq!(
            (out.refusal_time, out.refusal_cables.clone()),
            (1.5, vec![3, 4])
        );
        assert!(out.message.contains("tension"), "{}", out.message);
        let busy = refused(&TaskRefusal::Busy("another task"));
        assert_eq!(busy.message, "another task is running");
        assert!(busy.refusal_quantity.is_empty());
    }
}
