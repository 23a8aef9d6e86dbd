//! Robot description: platform, cables with their swivel pulleys, mobile bases.

use nalgebra::{Matrix3, Vector3};

use super::pose::PlanarPose;

/// Swivel pulley of a cable exit [UACDPR Fig. 1]: the cable enters
/// the groove at D along the swivel axis k, the pulley of radius r swivels
/// about k; i, j, k is a right-handed orthonormal frame. Radius 0 is the
/// point model (the cable leaves from D itself).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pulley {
    pub d: Vector3<f64>,
    pub i: Vector3<f64>,
    pub j: Vector3<f64>,
    pub k: Vector3<f64>,
    pub radius: f64,
}

impl Pulley {
    /// The same pulley seen from the inertial frame when it is mounted on a
    /// base at `base` (its numbers are then in the base frame).
    pub fn on_base(&self, base: &PlanarPose) -> Self {
        Self {
            d: base.transform_point(&self.d),
            i: base.transform_vector(&self.i),
            j: base.transform_vector(&self.j),
            k: base.transform_vector(&self.k),
            radius: self.radius,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Cable {
    pub id: u32,
    /// Anchor A on the EE, in the platform frame (P a'_i).
    pub anchor: Vector3<f64>,
    /// Exit pulley; in the frame of `base` when the cable leaves from a base.
    pub pulley: Pulley,
    /// Index into `Robot::bases` of the base that carries this cable's winch.
    pub base: Option<usize>,
    pub tension_min: f64,
    pub tension_max: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Platform {
    pub mass: f64,
    /// P -> G in the platform frame (P s').
    pub com: Vector3<f64>,
    /// Inertia about G in platform axes.
    pub inertia: Matrix3<f64>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Base {
    pub id: u32,
    /// Nominal (parked) pose.
    pub pose: PlanarPose,
    pub mass: f64,
    /// Half extents of the wheel footprint along the base x and y axes [m]:
    /// the support polygon for the tipping check.
    pub footprint: [f64; 2],
}

/// Generalized coordinates of the EE, by name, for underactuated statics.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Coordinate {
    X,
    Y,
    Z,
    Roll,
    Pitch,
    Yaw,
}

impl Coordinate {
    pub const ALL: [Coordinate; 6] = [
        Self::X,
        Self::Y,
        Self::Z,
        Self::Roll,
        Self::Pitch,
        Self::Yaw,
    ];

    pub fn index(self) -> usize {
        self as usize
    }

    pub fn name(self) -> &'static str {
        ["x", "y", "z", "roll", "pitch", "yaw"][self.index()]
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == s)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    pub name: String,
    /// Magnitude of gravity [m/s^2], acting along -z.
    pub gravity: f64,
    pub platform: Platform,
    pub cables: Vec<Cable>,
    pub bases: Vec<Base>,
    /// For underactuated robots (fewer than 6 cables): the coordinates whose
    /// equilibrium rows define the model tensions [UACDPR Eqs. 11-12].
    pub controlled: Vec<Coordinate>,
    /// The winches' drum and encoder, for hardware that counts (optional).
    pub winch: Option<Winch>,
    /// How fast the winches reel, for the path check (`winch.max_speed`,
    /// `winch.max_accel`).
    pub winch_limits: WinchLimits,
    /// The least distance between two cables' segments a path may bring
    /// them to [m] (`clearance`).
    pub clearance: f64,
}

/// The winches' reeling limits [m/s, m/s^2].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WinchLimits {
    pub max_speed: f64,
    pub max_accel: f64,
}

impl Default for WinchLimits {
    /// 0.5 m/s, the base's default `max_winch_speed` (it refuses faster
    /// commands), and 2 m/s^2.
    fn default() -> Self {
        Self {
            max_speed: 0.5,
            max_accel: 2.0,
        }
    }
}

/// The default `clearance` [m]: a cable's diameter (1 mm braided line).
pub const DEFAULT_CLEARANCE: f64 = 0.001;

/// A winch: cable paid out per encoder count = 2 pi r / (counts per drum
/// revolution).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Winch {
    /// Drum radius to the cable's centre line [m].
    pub drum_radius: f64,
    /// Encoder counts per drum revolution (motor counts x gear ratio).
    pub counts_per_rev: f64,
}

impl Winch {
    pub fn counts_per_metre(&self) -> f64 {
        self.counts_per_rev / (std::f64::consts::TAU * self.drum_radius)
    }
}

impl Robot {
    pub fn cable_count(&self) -> usize {
        self.cables.len()
    }

    pub fn is_underactuated(&self) -> bool {
        self.cables.len() < 6
    }

    pub fn nominal_base_poses(&self) -> Vec<PlanarPose> {
        self.bases.iter().map(|b| b.pose).collect()
    }

    /// Exit pulleys in the inertial frame, with the bases at `base_poses`
    /// (one per base, in the order of `bases`).
    pub fn world_pulleys_into(&self, base_poses: &[PlanarPose], out: &mut Vec<Pulley>) {
        out.clear();
        out.extend(self.cables.iter().map(|c| match c.base {
            Some(b) => c.pulley.on_base(&base_poses[b]),
            None => c.pulley,
        }));
    }

    pub fn world_pulleys(&self, base_poses: &[PlanarPose]) -> Vec<Pulley> {
        let mut out = Vec::with_capacity(self.cables.len());
        self.world_pulleys_into(base_poses, &mut out);
        out
    }

    pub fn tension_min(&self) -> Vec<f64> {
        self.cables.iter().map(|c| c.tension_min).collect()
    }

    pub fn tension_max(&self) -> Vec<f64> {
        self.cables.iter().map(|c| c.tension_max).collect()
    }
}
