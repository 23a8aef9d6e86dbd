//! Time as integer nanoseconds: a [`Stamp`] (a point on a node's clock)
//! and a [`Span`] (the difference of two), as builtin_interfaces/Time and
//! Duration count it (and copper-rs's CuTime). Stamps add, subtract and
//! compare exactly: a drive tick at k / rate is on its tick, where f64 Unix
//! seconds (0.24 us apart today) put it a rounding below and needed a
//! margin. Seconds as f64 exist only at the edges (YAML, JSON, plots) and
//! where a duration enters the maths (a dt, a ramp's fraction).

use std::fmt;
use std::ops::{Add, AddAssign, Mul, Neg, Sub, SubAssign};

const NS_PER_S: f64 = 1e9;

/// A point in time [ns] on a node's clock: Unix time over DDS, the run's
/// time from 0 in process.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Stamp(i64);

/// A signed duration [ns].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Span(i64);

impl Stamp {
    pub const ZERO: Self = Self(0);
    /// Before any clock's time: "never yet".
    pub const MIN: Self = Self(i64::MIN);

    pub const fn from_nanos(ns: i64) -> Self {
        Self(ns)
    }

    pub const fn nanos(self) -> i64 {
        self.0
    }

    /// From seconds (an edge: YAML, a plot's axis), to the nearest ns.
    pub fn from_secs(s: f64) -> Self {
        Self(Span::from_secs(s).0)
    }

    /// In seconds (an edge: JSON, a plot).
    pub fn secs(self) -> f64 {
        Span(self.0).secs()
    }

    /// builtin_interfaces/Time's `sec` and `nanosec` (nanosec in
    /// [0, 1e9), sec floored, as ROS 2 normalizes them).
    pub fn to_ros(self) -> (i32, u32) {
        (
            self.0.div_euclid(1_000_000_000) as i32,
            self.0.rem_euclid(1_000_000_000) as u32,
        )
    }

    pub fn from_ros(sec: i32, nanosec: u32) -> Self {
        Self(sec as i64 * 1_000_000_000 + nanosec as i64)
    }

    /// The time since `earlier`, zero if `earlier` is later.
    pub fn since(self, earlier: Stamp) -> Span {
        Span((self.0 - earlier.0).max(0))
    }
}

impl Span {
    pub const ZERO: Self = Self(0);
    pub const MAX: Self = Self(i64::MAX);

    pub const fn from_nanos(ns: i64) -> Self {
        Self(ns)
    }

    pub const fn from_millis(ms: i64) -> Self {
        Self(ms * 1_000_000)
    }

    pub const fn nanos(self) -> i64 {
        self.0
    }

    /// From seconds (a parameter, a YAML field), to the nearest ns.
    pub fn from_secs(s: f64) -> Self {
        Self((s * NS_PER_S).round() as i64)
    }

    /// In seconds: for the maths (a dt) and the edges.
    pub fn secs(self) -> f64 {
        self.0 as f64 / NS_PER_S
    }

    /// The period of `rate` [Hz], to the nearest ns (at least 1 ns).
    pub fn period(rate: f64) -> Self {
        Self(((NS_PER_S / rate).round() as i64).max(1))
    }

    /// How many whole `period`s fit in this span (floored; periods > 0).
    pub fn ticks(self, period: Span) -> i64 {
        self.0.div_euclid(period.0)
    }

    pub fn abs(self) -> Self {
        Self(self.0.abs())
    }

    pub fn max(self, other: Span) -> Self {
        Self(self.0.max(other.0))
    }

    pub fn min(self, other: Span) -> Self {
        Self(self.0.min(other.0))
    }

    pub fn is_negative(self) -> bool {
        self.0 < 0
    }
}

impl Sub for Stamp {
    type Output = Span;
    fn sub(self, rhs: Stamp) -> Span {
        Span(self.0 - rhs.0)
    }
}

impl Add<Span> for Stamp {
    type Output = Stamp;
    fn add(self, rhs: Span) -> Stamp {
        Stamp(self.0.saturating_add(rhs.0))
    }
}

impl Sub<Span> for Stamp {
    type Output = Stamp;
    fn sub(self, rhs: Span) -> Stamp {
        Stamp(self.0.saturating_sub(rhs.0))
    }
}

impl AddAssign<Span> for Stamp {
    fn add_assign(&mut self, rhs: Span) {
        *self = *self + rhs;
    }
}

impl SubAssign<Span> for Stamp {
    fn sub_assign(&mut self, rhs: Span) {
        *self = *self - rhs;
    }
}

impl Add for Span {
    type Output = Span;
    fn add(self, rhs: Span) -> Span {
        Span(self.0.saturating_add(rhs.0))
    }
}

impl Sub for Span {
    type Output = Span;
    fn sub(self, rhs: Span) -> Span {
        Span(self.0.saturating_sub(rhs.0))
    }
}

impl AddAssign for Span {
    fn add_assign(&mut self, rhs: Span) {
        *self = *self + rhs;
    }
}

impl Neg for Span {
    type Output = Span;
    fn neg(self) -> Span {
        Span(-self.0)
    }
}

impl Mul<i64> for Span {
    type Output = Span;
    fn mul(self, k: i64) -> Span {
        Span(self.0.saturating_mul(k))
    }
}

/// As seconds: JSON is an edge.
impl serde::Serialize for Stamp {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(self.secs())
    }
}

impl serde::Serialize for Span {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(self.secs())
    }
}

impl fmt::Display for Stamp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (s, ns) = self.to_ros();
        write!(f, "{s}.{ns:09} s")
    }
}

impl fmt::Display for Span {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} s", self.secs())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drive_ticks_are_exact_where_f64_seconds_were_not() {
        // 1.7e9 s (a Unix time) + 3 periods of 50 Hz: as f64 seconds the
        // difference is 0.06 minus a rounding, and floor(0.06 * 50) = 2.
        let from = 1.7e9_f64;
        let f64_ticks = ((from + 0.06 - from) * 50.0).floor();
        assert_eq!(f64_ticks, 2.0, "f64 seconds drop a tick here");
        let from = Stamp::from_secs(from);
        let period = Span::period(50.0);
        let now = from + period * 3;
        assert_eq!((now - from).ticks(period), 3);
        assert_eq!(period, Span::from_millis(20));
    }

    #[test]
    fn stamps_go_to_ros_time_and_back() {
        for ns in [
            0,
            1,
            999_999_999,
            1_000_000_000,
            1_700_000_000_123_456_789,
            -1,
        ] {
            let t = Stamp::from_nanos(ns);
            let (s, n) = t.to_ros();
            assert!(n < 1_000_000_000);
            assert_eq!(Stamp::from_ros(s, n), t);
        }
        assert_eq!(Stamp::from_nanos(-1).to_ros(), (-1, 999_999_999));
        assert_eq!(Stamp::from_secs(1.5).to_ros(), (1, 500_000_000));
    }

    #[test]
    fn spans_convert_at_the_edges_and_saturate() {
        assert_eq!(Span::from_secs(0.25).nanos(), 250_000_000);
        assert_eq!(Span::from_secs(0.25).secs(), 0.25);
        assert_eq!(Span::period(500.0), Span::from_millis(2));
        assert_eq!(Span::period(3.0).nanos(), 333_333_333);
        assert_eq!(
            Stamp::ZERO + Span::MAX + Span::MAX,
            Stamp::from_nanos(i64::MAX)
        );
        assert_eq!(Stamp::from_nanos(5).since(Stamp::from_nanos(9)), Span::ZERO);
        assert_eq!(Span::from_nanos(-7).ticks(Span::from_nanos(5)), -2);
        assert_eq!(
            Stamp::from_nanos(1_500_000_000).to_string(),
            "1.500000000 s"
        );
    }
}
