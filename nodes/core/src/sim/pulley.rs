//! The exit pulley's friction on a cable, as a stick-slip capstan: the
//! cable runs from the drum over the pulley to the EE. At rest the pulley
//! holds it (Coulomb stick): the drum side's tension T_a can be anywhere in
//! the band [T_b e^(-mu theta), T_b e^(mu theta)] of the EE side's T_b, and
//! the winch's motion only stretches the short drum-side segment. Once T_a
//! leaves the band the cable slips over the pulley, quasi-statically, so
//! that T_a sits on the band's edge (the capstan equation, T_a / T_b =
//! e^(+-mu theta) at slip). Quasi-static: the cable is massless.
//!
//! State: the EE side's unstretched length L. The winch's coordinate q
//! (paid-out length) and L differ by the drum segment's extra stretch:
//! T_a = T_a0 + k_a (L - q), k_a = EA / drum length, T_b = EA (l - L) / L
//! with l the EE side's geometric length.

/// One cable at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capstan {
    /// Axial stiffness EA [N].
    pub ea: f64,
    /// Drum-side segment's stiffness EA / drum length [N/m].
    pub k_drum: f64,
    /// Drum-side tension when L = q [N] (the start's).
    pub t_drum0: f64,
    /// Winch coordinate: paid-out length [m].
    pub q: f64,
    /// EE side's geometric length [m].
    pub l: f64,
    /// mu theta: friction coefficient times wrap angle [rad].
    pub band: f64,
}

impl Capstan {
    /// Drum-side tension for EE-side unstretched length `ll` [N].
    pub fn drum(&self, ll: f64) -> f64 {
        (self.t_drum0 + self.k_drum * (ll - self.q)).max(0.0)
    }

    /// EE-side elastic tension for unstretched length `ll` [N].
    pub fn ee(&self, ll: f64) -> f64 {
        if ll <= 0.0 {
            return f64::INFINITY;
        }
        (self.ea * (self.l - ll) / ll).max(0.0)
    }

    /// The EE side's unstretched length after the pulley slipped as far as
    /// its friction lets it: `ll` while T_a is within the band, else the
    /// length that puts T_a on the band's edge. Returns (length, slipped).
    pub fn slip(&self, ll: f64) -> (f64, bool) {
        let (ta, tb) = (self.drum(ll), self.ee(ll));
        let (up, down) = (self.band.exp(), (-self.band).exp());
        let ratio = if ta > up * tb {
            up
        } else if ta < down * tb {
            down
        } else {
            return (ll, false);
        };
        // g(L) = T_a(L) - r T_b(L) grows with L (T_a grows, T_b falls):
        // bracket its root from `ll`, then bisect.
        let g = |x: f64| self.drum(x) - ratio * self.ee(x);
        let towards = if g(ll) > 0.0 { -1.0 } else { 1.0 };
        let mut step = 1e-7;
        let mut far = ll;
        while (g(far) > 0.0) == (towards < 0.0) && step < 10.0 {
            far = (ll + towards * step).max(1e-9);
            step *= 2.0;
        }
        let (mut lo, mut hi) = if towards < 0.0 { (far, ll) } else { (ll, far) };
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if g(mid) > 0.0 {
                hi = mid;
            } else {
                lo = mid;
            }
            if hi - lo < 1e-13 {
                break;
            }
        }
        (0.5 * (lo + hi), true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1 m cable of EA 1000 N at 3 N, 0.5 m of it on the drum side,
    /// wrapped by pi/2 with mu 0.2: band e^(+-0.314).
    fn cable(q: f64, l: f64) -> Capstan {
        Capstan {
            ea: 1000.0,
            k_drum: 1000.0 / 0.5,
            t_drum0: 3.0,
            q,
            l,
            band: 0.2 * std::f64::consts::FRAC_PI_2,
        }
    }

    #[test]
    fn at_slip_the_tensions_obey_the_capstan_equation() {
        // L0 giving 3 N on the EE side at l = 1 m.
        let l0 = 1000.0 / 1003.0;
        let mut ll = l0;
        // Reel in 5 mm in 10 um steps: the drum side pulls, and once the
        // pulley slips T_a / T_b is e^(mu theta), whatever the step.
        let mut slipped_at = None;
        for k in 1..=500 {
            let c = cable(l0 - 1e-5 * k as f64, 1.0);
            let (next, slipped) = c.slip(ll);
            ll = next;
            if slipped {
                slipped_at.get_or_insert(k);
                let ratio = c.drum(ll) / c.ee(ll);
                assert!((ratio - c.band.exp()).abs() < 1e-9, "{k}: {ratio}");
            }
        }
        // Before it slipped, the drum side had to climb the band:
        // (e^0.314 - 1) 3 N / 2000 N/m = 0.55 mm, i.e. 55 steps.
        let k = slipped_at.unwrap();
        assert!((54..=57).contains(&k), "{k}");
        // Paying out the other way, to 1 mm past the start (both sides still
        // taut): the ratio goes to the band's low edge.
        for k in 1..=500 {
            let c = cable(l0 - 5e-3 + 1.2e-5 * k as f64, 1.0);
            ll = c.slip(ll).0;
        }
        let c = cable(l0 + 1e-3, 1.0);
        assert!(c.ee(ll) > 1.0, "{}", c.ee(ll));
        let ratio = c.drum(ll) / c.ee(ll);
        assert!((ratio - (-c.band).exp()).abs() < 1e-9, "{ratio}");
    }

    #[test]
    fn at_rest_anything_in_the_band_holds() {
        let l0 = 1000.0 / 1003.0;
        // A small winch motion and an EE that moves 0.1 mm: inside the band
        // nothing slips, the EE side keeps its unstretched length, and the
        // drum side alone sees the winch.
        for (dq, dl) in [(1e-4, 0.0), (-1e-4, 0.0), (0.0, 1e-4), (2e-4, -1e-4)] {
            let c = cable(l0 + dq, 1.0 + dl);
            let (ll, slipped) = c.slip(l0);
            assert!(!slipped, "{dq} {dl}");
            assert_eq!(ll, l0);
            let (ta, tb) = (c.drum(ll), c.ee(ll));
            assert!(ta >= tb * (-c.band).exp() && ta <= tb * c.band.exp());
            assert!((ta - (3.0 - 2000.0 * dq)).abs() < 1e-9, "{ta}");
        }
        // Without friction the band is a line: any motion slips at once and
        // both sides carry one tension.
        let c = Capstan {
            band: 0.0,
            ..cable(l0 - 1e-4, 1.0)
        };
        let (ll, slipped) = c.slip(l0);
        assert!(slipped);
        assert!((c.drum(ll) - c.ee(ll)).abs() < 1e-9);
    }
}
