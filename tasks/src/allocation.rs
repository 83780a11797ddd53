//! MTA allocation (eq. 25): five demands (F_y, F_z, C_x, C_y, C_z) on eight unidirectional
//! thrusters, each within [0, max], with the least total (average) thrust.
//!
//! The general solution is `u = B^+ d + alpha 1 + beta_f n_f + beta_r n_r`: the null space of
//! the two-ring geometry (see `dfac-sim` actuators) is spanned by the all-ones vector and by
//! one "opposite pairs minus crossed pairs" vector per ring, which sum to zero. The total
//! thrust is therefore `sum(B^+ d) + 8 alpha`, and the least-thrust problem (a linear program)
//! reduces to the smallest alpha for which each ring's pairs fit in [0, max]: a closed form,
//! exact and of fixed cost. The structure is verified when the allocator is built.
//!
//! Saturation: when the demand cannot be met, the lateral forces are dropped first (lateral
//! drag-free is the least critical; the paper's magnetic mode leaves it free), by the largest
//! fraction that still fits (bisection, fixed 24 steps); if torques alone do not fit they are
//! scaled down to their largest fraction that fits, and then the largest fraction of the force
//! that fits beside them is delivered. Both are reported.

use nalgebra::{SMatrix, SVector};

use dfac_ipc::N_MTA;

/// Demand vector (F_y, F_z, C_x, C_y, C_z), N and N m.
pub type Demand = SVector<f64, 5>;

/// Result of one allocation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Allocation {
    /// Thrusts, N, each in [0, max].
    pub thrust: [f64; N_MTA],
    /// Fraction of the lateral forces delivered (1 = all).
    pub force_scale: f64,
    /// Fraction of the torques delivered (1 = all).
    pub torque_scale: f64,
}

/// The geometry does not have the two-ring null space this allocator relies on.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum AllocationError {
    /// `|B n|` of the named null vector is not zero.
    #[error("MTA geometry: null vector {which} gives |B n| = {residual:e}, expected 0 (two-ring design)")]
    NullSpace {
        /// 0 = all ones, 1 = front ring pairs, 2 = rear ring pairs.
        which: usize,
        /// The residual.
        residual: f64,
    },
    /// B is not of rank 5.
    #[error("MTA geometry: B_m is rank deficient (smallest singular value {0:e})")]
    Rank(f64),
    /// Non-positive or non-finite maximum thrust.
    #[error("MTA maximum thrust {0} must be finite and > 0")]
    MaxThrust(f64),
}

/// The allocator.
#[derive(Clone, Copy, Debug)]
pub struct Allocator {
    b: SMatrix<f64, 5, N_MTA>,
    pinv: SMatrix<f64, N_MTA, 5>,
    max: f64,
}

/// Index of ring `ring` (0 front, 1 rear), pair A (az 0, 180) or B (az 90, 270).
const PAIRS: [[[usize; 2]; 2]; 2] = [[[0, 2], [1, 3]], [[4, 6], [5, 7]]];

impl Allocator {
    /// From B_m (rows F_y, F_z, C_x, C_y, C_z per newton of each thruster) and the maximum
    /// thrust of a unit.
    pub fn new(b: SMatrix<f64, 5, N_MTA>, max: f64) -> Result<Self, AllocationError> {
        if !(max.is_finite() && max > 0.0) {
            return Err(AllocationError::MaxThrust(max));
        }
        let scale = b.abs().max();
        let mut nulls = [
            SVector::<f64, N_MTA>::repeat(1.0),
            SVector::zeros(),
            SVector::zeros(),
        ];
        for ring in 0..2 {
            for &k in &PAIRS[ring][0] {
                nulls[1 + ring][k] = 1.0;
            }
            for &k in &PAIRS[ring][1] {
                nulls[1 + ring][k] = -1.0;
            }
        }
        for (which, n) in nulls.iter().enumerate() {
            let residual = (b * n).norm();
            if residual.is_nan() || residual > 1e-12 * scale {
                return Err(AllocationError::NullSpace { which, residual });
            }
        }
        let svd = b.svd(true, true);
        let smin = svd.singular_values.min();
        if smin.is_nan() || smin <= 1e-9 * scale {
            return Err(AllocationError::Rank(smin));
        }
        let pinv = svd
            .pseudo_inverse(1e-12 * scale)
            .map_err(|_| AllocationError::Rank(smin))?;
        Ok(Self { b, pinv, max })
    }

    /// B_m.
    pub fn matrix(&self) -> &SMatrix<f64, 5, N_MTA> {
        &self.b
    }

    /// Maximum thrust per unit, N.
    pub fn max_thrust(&self) -> f64 {
        self.max
    }

    /// Least-thrust solution of `B u = d`, or `None` if no u in [0, max]^8 meets it.
    #[inline]
    pub fn solve_exact(&self, d: &Demand) -> Option<[f64; N_MTA]> {
        let up = self.pinv * d;
        if !up.iter().all(|x| x.is_finite()) {
            return None;
        }
        // Round-off of B^+ d and of the sums below, scaled to the problem: a demand exactly on
        // the feasibility boundary (a thruster exactly at 0 or max) must not be refused for
        // it; the clamp at the end removes the excess.
        let tol = 1e-12 * self.max.max(up.amax());
        // Per ring: alpha + beta in [-mA, max - MA], alpha - beta in [-mB, max - MB].
        let mut lo = f64::NEG_INFINITY;
        let mut hi = f64::INFINITY;
        let mut ext = [[0.0f64; 4]; 2];
        for (ring, pairs) in PAIRS.iter().enumerate() {
            let [a, bb] = pairs;
            let (m_a, mx_a) = (up[a[0]].min(up[a[1]]), up[a[0]].max(up[a[1]]));
            let (m_b, mx_b) = (up[bb[0]].min(up[bb[1]]), up[bb[0]].max(up[bb[1]]));
            if mx_a - m_a > self.max + tol || mx_b - m_b > self.max + tol {
                return None;
            }
            lo = lo.max(-(m_a + m_b) / 2.0);
            hi = hi.min((2.0 * self.max - mx_a - mx_b) / 2.0);
            ext[ring] = [m_a, mx_a, m_b, mx_b];
        }
        if lo > hi + tol {
            return None;
        }
        let alpha = lo.min(hi);
        let mut u = [0.0; N_MTA];
        for (ring, pairs) in PAIRS.iter().enumerate() {
            let [m_a, mx_a, m_b, mx_b] = ext[ring];
            // beta range from both pairs; take the midpoint (balances headroom).
            let b_lo = (-m_a - alpha).max(alpha + mx_b - self.max);
            let b_hi = (self.max - mx_a - alpha).min(alpha + m_b);
            let beta = 0.5 * (b_lo + b_hi);
            for &k in &pairs[0] {
                u[k] = up[k] + alpha + beta;
            }
            for &k in &pairs[1] {
                u[k] = up[k] + alpha - beta;
            }
        }
        for x in u.iter_mut() {
            // Remove round-off just outside the box; exact solutions are unchanged.
            *x = x.clamp(0.0, self.max);
        }
        Some(u)
    }

    /// Allocate `d`, dropping lateral force first and then torque when it does not fit.
    pub fn allocate(&self, d: &Demand) -> Allocation {
        if let Some(thrust) = self.solve_exact(d) {
            return Allocation {
                thrust,
                force_scale: 1.0,
                torque_scale: 1.0,
            };
        }
        let with =
            |fs: f64, ts: f64| Demand::new(d[0] * fs, d[1] * fs, d[2] * ts, d[3] * ts, d[4] * ts);
        // Zero demand is always feasible (all thrusters off), so both bisections are bracketed.
        // The whole fraction is tried first: the bisection alone never tests 1 and would
        // deliver 1 - 2^-24 of a demand that fits whole.
        let bisect = |f: &dyn Fn(f64) -> Demand| {
            if self.solve_exact(&f(1.0)).is_some() {
                return 1.0;
            }
            let (mut ok, mut bad) = (0.0, 1.0);
            for _ in 0..24 {
                let mid = 0.5 * (ok + bad);
                if self.solve_exact(&f(mid)).is_some() {
                    ok = mid;
                } else {
                    bad = mid;
                }
            }
            ok
        };
        // Torques first: all of them if they fit alone, else their largest fraction; then the
        // largest fraction of the lateral force that still fits beside them.
        let ts = bisect(&|k| with(0.0, k));
        let fs = bisect(&|k| with(k, ts));
        let thrust = self.solve_exact(&with(fs, ts)).unwrap_or([0.0; N_MTA]);
        Allocation {
            thrust,
            force_scale: fs,
            torque_scale: ts,
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nalgebra::Vector3;
    use proptest::prelude::*;

    /// The design's maximum thrust per unit, N.
    const MAX: f64 = 1.5e-3;

    /// B_m of a two-ring design like the default scenario's (rings at x = +-2.5 m, radius
    /// 0.5 m, cant 20 deg), built here from its geometry with exact azimuth unit vectors:
    /// columns (F_y, F_z, C_x, C_y, C_z) per newton, front ring (azimuth 0, 90, 180, 270 deg)
    /// then rear.
    pub(crate) fn two_rings() -> SMatrix<f64, 5, N_MTA> {
        let (arm, rho, cant) = (2.5, 0.5, 20f64.to_radians());
        let (sin_az, cos_az) = ([0.0, 1.0, 0.0, -1.0], [1.0, 0.0, -1.0, 0.0]);
        let mut b = SMatrix::<f64, 5, N_MTA>::zeros();
        for k in 0..N_MTA {
            let (x, sense) = if k < 4 { (arm, 1.0) } else { (-arm, -1.0) };
            let (s, c) = (sin_az[k % 4], cos_az[k % 4]);
            let e_r = Vector3::new(0.0, c, s);
            let e_t = Vector3::new(0.0, -s, c);
            let p = Vector3::new(x, 0.0, 0.0) + e_r * rho;
            // Radially inward, canted towards the tangent (opposite senses on the two rings).
            let d = e_r * -libm::cos(cant) + e_t * (sense * libm::sin(cant));
            let t = p.cross(&d);
            b.set_column(k, &SVector::<f64, 5>::new(d.y, d.z, t.x, t.y, t.z));
        }
        b
    }

    fn allocator() -> Allocator {
        Allocator::new(two_rings(), MAX).unwrap()
    }

    /// The wrench the thrusts `u` give.
    fn wrench(a: &Allocator, u: &[f64; N_MTA]) -> Demand {
        a.matrix() * SVector::<f64, N_MTA>::from_column_slice(u)
    }

    /// How far `solve_exact` may move a thrust for `d`: it accepts thrusts up to
    /// 1e-12 max(max, |B^+ d|) outside [0, max] (round-off on the feasibility boundary, where
    /// every saturated allocation ends) and clamps them into the box.
    fn shift(a: &Allocator, d: &Demand) -> f64 {
        1e-12 * a.max.max((a.pinv * d).amax())
    }

    /// Wrench tolerance for the delivered demand `d`, N and N m: the clamp's shift times the
    /// largest row sum of |B|. The round-off of B^+ d and of the null-space shifts is below
    /// (3e-17 measured inside the envelope, 6e-16 with a clamp active: under this bound,
    /// 2e-14 here); a missed or wrongly scaled component would be off by 1e-9 of the demand at
    /// least (the smallest tested component is 5e-5).
    fn tol(a: &Allocator, d: &Demand) -> f64 {
        let rows = a.matrix().abs() * SVector::<f64, N_MTA>::repeat(1.0);
        rows.amax() * shift(a, d)
    }

    fn within_limits(u: &[f64; N_MTA]) -> bool {
        u.iter().all(|&x| (0.0..=MAX).contains(&x))
    }

    fn assert_wrench(a: &Allocator, u: &[f64; N_MTA], want: &Demand) {
        let got = wrench(a, u);
        let tol = tol(a, want);
        for i in 0..5 {
            assert!(
                (got[i] - want[i]).abs() <= tol,
                "component {i}: delivered {:e}, wanted {:e} (tolerance {tol:e})",
                got[i],
                want[i],
            );
        }
    }

    #[test]
    fn a_demand_inside_the_envelope_is_met_exactly_with_the_least_thrust() {
        let a = allocator();
        let d = Demand::new(2e-4, -1e-4, 5e-5, 4e-4, -3e-4);
        let r = a.allocate(&d);
        assert_eq!((r.force_scale, r.torque_scale), (1.0, 1.0));
        assert!(within_limits(&r.thrust), "{:?}", r.thrust);
        assert_wrench(&a, &r.thrust, &d);
        // Least thrust: at the smallest alpha a ring's smallest pair-A and pair-B thrusts sum
        // to zero, so both are zero (to the clamp's shift, 1.5e-15 N); one more alpha than
        // needed would lift every thrust above it.
        let min = r.thrust.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(min.abs() <= shift(&a, &d), "smallest thrust {min:e}");
    }

    #[test]
    fn a_saturating_lateral_demand_drops_force_first_and_keeps_the_torques() {
        let a = allocator();
        // 5 mN lateral: beyond what eight 1.5 mN units give sideways; small torques.
        let d = Demand::new(5e-3, 0.0, 5e-5, 4e-4, -3e-4);
        assert!(a.solve_exact(&d).is_none());
        let r = a.allocate(&d);
        assert_eq!(r.torque_scale, 1.0);
        assert!(
            r.force_scale > 0.0 && r.force_scale < 1.0,
            "{}",
            r.force_scale
        );
        assert!(within_limits(&r.thrust), "{:?}", r.thrust);
        let fs = r.force_scale;
        assert_wrench(
            &a,
            &r.thrust,
            &Demand::new(d[0] * fs, 0.0, d[2], d[3], d[4]),
        );
        // The largest fraction that fits, to the bisection's 2^-24 step: one step more does
        // not fit (the feasible fractions are an interval from 0, the set being convex).
        let more = fs + libm::ldexp(1.0, -24);
        assert!(a
            .solve_exact(&Demand::new(d[0] * more, 0.0, d[2], d[3], d[4]))
            .is_none());
    }

    #[test]
    fn torques_beyond_reach_are_scaled_to_the_largest_fraction_that_fits() {
        let a = allocator();
        // 1 N m of roll: the cant's lever gives ~0.34 m per newton, 4 units per sense.
        let d = Demand::new(1e-4, 0.0, 1.0, 0.0, 0.0);
        let r = a.allocate(&d);
        assert!(
            r.torque_scale > 0.0 && r.torque_scale < 1.0,
            "{}",
            r.torque_scale
        );
        assert!(within_limits(&r.thrust), "{:?}", r.thrust);
        let (fs, ts) = (r.force_scale, r.torque_scale);
        assert_wrench(&a, &r.thrust, &Demand::new(d[0] * fs, 0.0, ts, 0.0, 0.0));
        let more = ts + libm::ldexp(1.0, -24);
        assert!(a
            .solve_exact(&Demand::new(0.0, 0.0, more, 0.0, 0.0))
            .is_none());
    }

    #[test]
    fn a_geometry_or_a_limit_the_closed_form_does_not_hold_for_is_refused() {
        let mut b = two_rings();
        b[(0, 1)] += 0.1; // unit 1 pushes harder sideways: all-ones is no longer null
        assert!(matches!(
            Allocator::new(b, MAX),
            Err(AllocationError::NullSpace { which: 0, .. })
        ));
        for max in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                Allocator::new(two_rings(), max),
                Err(AllocationError::MaxThrust(_))
            ));
        }
    }

    proptest! {
        /// Whatever the demand: thrusts within [0, max], the fractions in [0, 1], and the
        /// delivered wrench is the demand with those fractions applied.
        #[test]
        fn any_demand_gives_thrusts_within_limits_and_the_scaled_wrench(
            f in proptest::array::uniform2(-1e-2f64..1e-2),
            c in proptest::array::uniform3(-1e-2f64..1e-2),
        ) {
            let a = allocator();
            let d = Demand::new(f[0], f[1], c[0], c[1], c[2]);
            let r = a.allocate(&d);
            prop_assert!(within_limits(&r.thrust), "{:?}", r.thrust);
            prop_assert!((0.0..=1.0).contains(&r.force_scale));
            prop_assert!((0.0..=1.0).contains(&r.torque_scale));
            if a.solve_exact(&d).is_some() {
                prop_assert_eq!((r.force_scale, r.torque_scale), (1.0, 1.0));
            }
            let (fs, ts) = (r.force_scale, r.torque_scale);
            let want = Demand::new(f[0] * fs, f[1] * fs, c[0] * ts, c[1] * ts, c[2] * ts);
            let got = wrench(&a, &r.thrust);
            let tol = tol(&a, &want);
            for i in 0..5 {
                prop_assert!((got[i] - want[i]).abs() <= tol, "{i}: {got:?} {want:?}");
            }
        }
    }
}
