//! State estimation: the mobile base's planar odometry fusion (EKF).

pub mod ekf;
pub mod wheel_pose;
