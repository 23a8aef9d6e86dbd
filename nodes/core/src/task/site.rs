//! Where the bases drive: the floor their footprints must stay on and the
//! obstacles (vertical convex prisms standing on it) that footprints and
//! cables must keep off. Pure geometry for the reconfiguration planner.

use nalgebra::Vector3;

use crate::model::{PlanarPose, Robot};

/// A task file's `floor` and `obstacles`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Site {
    /// Where the bases' footprints may go (None: anywhere).
    pub floor: Option<Floor>,
    pub obstacles: Vec<Obstacle>,
}

/// An axis-aligned box on the ground [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Floor {
    pub min: [f64; 2],
    pub max: [f64; 2],
}

/// A vertical prism: a convex polygon on the ground (counter-clockwise or
/// clockwise), `height` tall [m].
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    pub polygon: Vec<[f64; 2]>,
    pub height: f64,
}

/// A base's footprint at `pose`: its rectangle's corners, counter-clockwise.
pub fn footprint(half: [f64; 2], pose: &PlanarPose) -> [[f64; 2]; 4] {
    let (s, c) = pose.yaw.sin_cos();
    [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)].map(|(a, b)| {
        let (x, y) = (a * half[0], b * half[1]);
        [pose.x + c * x - s * y, pose.y + s * x + c * y]
    })
}

/// What a base's footprint runs into.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Block {
    /// It would leave the floor.
    Floor,
    /// It would enter this obstacle (its index in the site's list).
    Obstacle(usize),
}

impl std::fmt::Display for Block {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Floor => write!(f, "the floor's edge"),
            Self::Obstacle(k) => write!(f, "obstacle {k}"),
        }
    }
}

impl Site {
    /// What the footprint of half-sizes `half` at `pose` runs into, if
    /// anything: off the floor, or into an obstacle.
    pub fn blocks(&self, half: [f64; 2], pose: &PlanarPose) -> Option<Block> {
        let print = footprint(half, pose);
        if self.floor.is_some_and(|f| f.inside(&print) < 0.0) {
            return Some(Block::Floor);
        }
        (self.obstacles.iter())
            .position(|o| overlap(&print, &o.polygon))
            .map(Block::Obstacle)
    }

    /// The first obstacle the segment from `a` to `b` passes through.
    pub fn obstacle_on(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> Option<usize> {
        (self.obstacles.iter()).position(|o| segment_hits_prism(a, b, &o.polygon, o.height))
    }
}

impl Floor {
    /// How far `points` stay inside (negative: out by that much).
    pub fn inside(&self, points: &[[f64; 2]]) -> f64 {
        points
            .iter()
            .map(|p| {
                (p[0] - self.min[0])
                    .min(self.max[0] - p[0])
                    .min(p[1] - self.min[1])
                    .min(self.max[1] - p[1])
            })
            .fold(f64::INFINITY, f64::min)
    }
}

/// Two convex polygons overlap (separating axes: none of either's edges
/// separates them).
pub fn overlap(a: &[[f64; 2]], b: &[[f64; 2]]) -> bool {
    let separates = |p: &[[f64; 2]], q: &[[f64; 2]]| {
        (0..p.len()).any(|i| {
            let (u, v) = (p[i], p[(i + 1) % p.len()]);
            let n = [v[1] - u[1], u[0] - v[0]];
            let proj = |w: &[f64; 2]| n[0] * (w[0] - u[0]) + n[1] * (w[1] - u[1]);
            let (pmin, pmax) = minmax(p.iter().map(proj));
            let (qmin, qmax) = minmax(q.iter().map(proj));
            pmax < qmin || qmax < pmin
        })
    };
    !(separates(a, b) || separates(b, a))
}

fn minmax(v: impl Iterator<Item = f64>) -> (f64, f64) {
    v.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
        (lo.min(x), hi.max(x))
    })
}

/// A convex polygon's corners in counter-clockwise order (the half-plane
/// clipping below needs it); None if it is not convex or has no area.
pub fn counter_clockwise(polygon: &[[f64; 2]]) -> Option<Vec<[f64; 2]>> {
    let n = polygon.len();
    if n < 3 {
        return None;
    }
    let cross = |i: usize| {
        let (a, b, c) = (polygon[i], polygon[(i + 1) % n], polygon[(i + 2) % n]);
        (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
    };
    let turns: Vec<f64> = (0..n).map(cross).collect();
    if turns.iter().all(|&t| t > 1e-12) {
        Some(polygon.to_vec())
    } else if turns.iter().all(|&t| t < -1e-12) {
        Some(polygon.iter().rev().copied().collect())
    } else {
        None
    }
}

/// The segment from `a` to `b` passes through the prism of the
/// counter-clockwise convex `polygon` from the ground to `height`: the
/// segment clipped by z in [0, height] and by each edge's half-plane
/// (Cyrus-Beck) keeps a part.
pub fn segment_hits_prism(
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    polygon: &[[f64; 2]],
    height: f64,
) -> bool {
    let d = b - a;
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    // Keeps the part of [lo, hi] where a constraint value0 + slope t <= 0
    // holds; false once nothing is left.
    let mut keep = |value0: f64, slope: f64| {
        if slope.abs() < 1e-15 {
            return value0 <= 0.0;
        }
        let t = -value0 / slope;
        if slope > 0.0 {
            hi = hi.min(t);
        } else {
            lo = lo.max(t);
        }
        lo <= hi
    };
    if !(keep(-a.z, -d.z) && keep(a.z - height, d.z)) {
        return false;
    }
    let n = polygon.len();
    for i in 0..n {
        let (u, v) = (polygon[i], polygon[(i + 1) % n]);
        // Outward normal of a counter-clockwise edge: (dy, -dx).
        let normal = [v[1] - u[1], u[0] - v[0]];
        let value0 = normal[0] * (a.x - u[0]) + normal[1] * (a.y - u[1]);
        let slope = normal[0] * d.x + normal[1] * d.y;
        if !keep(value0, slope) {
            return false;
        }
    }
    true
}

/// A base's body for the cables of the others: its footprint up to its
/// highest pulley.
pub fn base_height(robot: &Robot, base: usize) -> f64 {
    robot
        .cables
        .iter()
        .filter(|c| c.base == Some(base))
        .map(|c| c.pulley.d.z)
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn footprints_overlap_and_segments_hit_prisms_as_drawn() {
        let square = footprint([0.5, 0.5], &PlanarPose::new(0.0, 0.0, 0.0));
        let turned = footprint([0.5, 0.5], &PlanarPose::new(1.2, 0.0, 0.785));
        // 0.5 + 0.707 > 1.2: the diamond's corner reaches in.
        assert!(overlap(&square, &turned));
        let away = footprint([0.5, 0.5], &PlanarPose::new(1.3, 0.0, 0.785));
        assert!(!overlap(&square, &away));
        let ccw = counter_clockwise(&[[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]]).unwrap();
        assert_eq!(ccw[..2], [[1.0, 0.0], [1.0, 1.0]]);
        assert!(counter_clockwise(&[[0.0, 0.0], [1.0, 0.0], [0.2, 0.2], [0.0, 1.0]]).is_none());
        let v = |x, y, z| Vector3::new(x, y, z);
        // Over it, through it, beside it, through its top at 1 m.
        assert!(!segment_hits_prism(
            &v(-1.0, 0.5, 1.5),
            &v(2.0, 0.5, 1.5),
            &ccw,
            1.0
        ));
        assert!(segment_hits_prism(
            &v(-1.0, 0.5, 0.5),
            &v(2.0, 0.5, 0.5),
            &ccw,
            1.0
        ));
        assert!(!segment_hits_prism(
            &v(-1.0, 1.5, 0.5),
            &v(2.0, 1.5, 0.5),
            &ccw,
            1.0
        ));
        assert!(segment_hits_prism(
            &v(0.5, 0.5, 2.0),
            &v(0.5, 0.5, 0.9),
            &ccw,
            1.0
        ));
        let floor = Floor {
            min: [-1.0, -1.0],
            max: [1.0, 1.0],
        };
        assert!((floor.inside(&square) - 0.5).abs() < 1e-12);
        assert!(floor.inside(&away) < 0.0);
    }
}
