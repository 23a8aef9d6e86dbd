use thiserror::Error;

/// A params or description file that cannot be used, located precisely.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamsError {
    pub file: String,
    pub line: usize,
    pub column: usize,
    /// Dotted path of the offending field, e.g. `cables[2].pulley.radius`.
    pub field: String,
    pub message: String,
}

impl std::fmt::Display for ParamsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}:{}: ", self.file, self.line, self.column)?;
        if !self.field.is_empty() {
            write!(f, "{}: ", self.field)?;
        }
        f.write_str(&self.message)
    }
}

impl std::error::Error for ParamsError {}

/// Errors of the core maths: every message carries the data that explains it.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    #[error(transparent)]
    Params(#[from] ParamsError),
    #[error("expected {expected} {what}, got {got}")]
    WrongSize {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("{what} is not finite ({value})")]
    NotFinite { what: String, value: f64 },
    #[error(
        "cable {cable}: anchor is inside the pulley (distance {distance:.6} m to the pulley centre, radius {radius} m)"
    )]
    InsidePulley {
        cable: u32,
        distance: f64,
        radius: f64,
    },
    #[error(
        "matrix is rank deficient or ill-conditioned (reciprocal condition estimate {rcond:.3e})"
    )]
    Singular { rcond: f64 },
    #[error("cable {cable}: tension bounds [{min}, {max}] are not finite or min exceeds max")]
    BadBounds { cable: usize, min: f64, max: f64 },
    #[error("{problem} did not converge in {iterations} iterations (residual norm {residual:.3e})")]
    NoConvergence {
        problem: &'static str,
        iterations: usize,
        residual: f64,
    },
    #[error("QP solver failed: {0}")]
    Qp(String),
    /// The simulator refused or failed (message from the simulator).
    #[error("simulator: {0}")]
    Simulation(String),
    /// A calibration data set that cannot determine the unknowns.
    #[error("{0}")]
    NotEnoughData(String),
    /// A calibration sample whose arrays do not fit the robot.
    #[error("sample at t = {t} s: {got} {what} for {expected} cables")]
    SampleSize {
        t: f64,
        what: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("sample at t = {t} s has a value that is not finite")]
    SampleNotFinite { t: f64 },
    /// Fewer measurement poses than the unknowns need.
    #[error(
        "`{set}` with {poses} measurement poses gives {equations} equations for {unknowns} unknowns: each pose adds {per} equations and 6 unknowns and the initial pose 6 more, so at least {needed} poses are needed"
    )]
    TooFewPoses {
        set: &'static str,
        poses: usize,
        equations: usize,
        unknowns: usize,
        per: usize,
        needed: usize,
    },
    /// Directions of the unknowns the data cannot see (rank-deficient Jacobian).
    #[error("unobservable: {what} (reciprocal condition {rcond:.2e})")]
    Unobservable { what: String, rcond: f64 },
}
