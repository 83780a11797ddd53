//! Magnetic attitude actuation, as flown (paper section III.C: the MTAs were abandoned for
//! magnetic torquers).
//!
//! A dipole m in the field B gives the torque m x B, always normal to B: of a demanded torque
//! tau_d only a torque in the plane normal to the measured field can be delivered. Which one:
//! the plain projection tau_d - (tau_d . b) b (b = B / |B|) is the closest torque, but what it
//! leaves out becomes an angular-acceleration error J^-1 b (tau_d . b), mostly about roll, whose
//! inertia is 16 times below pitch and yaw: a pitch or yaw demand leaks into roll 16-fold
//! whenever the field has a pitch or yaw component. The law here is the closest angular
//! acceleration instead: with u = J^-1 tau_d the demanded acceleration, it minimises
//! |J^-1 tau - u| over the torques tau normal to B, which gives
//!
//! tau = tau_d - (B . tau_d) J^2 B / (B^T J^2 B)
//!
//! (the error is then along J B: it goes where the inertia is, not to roll; with J = I this is
//! the projection). The least dipole that makes it is
//!
//! m = B x tau / |B|^2,  so that  m x B = tau  (tau . B = 0),
//!
//! with m normal to B (no dipole spent along the field, where it makes no torque). The demand
//! along the field, tau_d . b, is what the magnetic mode cannot do at that instant (returned
//! for tests and analysis); the embedded models see only the torque actually commanded, so no
//! state winds up on it. Over the orbit the field turns in body axes (about twice per revolution on
//! GOCE's near-polar orbit), so each axis is reachable most of the time: near the magnetic
//! equator the field lies along track (roll is lost), over the poles it is radial (yaw is lost).
//!
//! Saturation scales the whole dipole (its direction, hence the torque's, is kept), and the
//! command is quantised to the rods' resolution inside their range, as the electronics apply
//! it.

/// The torquers as the flight software knows them (interface limits from `[plant]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TorquerLimits {
    /// Dipole range of each rod, +-A m^2.
    pub max_dipole: f64,
    /// Command resolution, A m^2 (0 = continuous).
    pub resolution: f64,
    /// Largest angular acceleration the attitude law may demand per axis, rad/s^2 (a tuning
    /// of the as-flown law, `[dfac.magnetic]`).
    pub max_accel: f64,
}

/// Smallest field the law divides by, T. The Earth's field at LEO is 18-65 uT; the hygiene
/// refuses readings below 1 uT, so this only guards a caller that skipped it.
const B_MIN: f64 = 1e-7;

/// One frame's magnetic command.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MagneticCommand {
    /// Dipole per rod (body x, y, z), A m^2: within the range, on the resolution grid.
    pub dipole: [f64; 3],
    /// The torque that dipole makes in the measured field, m x B, N m.
    pub torque: [f64; 3],
    /// Demanded torque along the field, which no dipole can give, N m.
    pub along_field: f64,
    /// The dipole was scaled down to the range (1 = not saturated).
    pub scale: f64,
    /// The inputs were unusable (non-finite, or no field): the command is zero.
    pub refused: bool,
}

/// The command for demanded torque `tau_d` (N m, body axes) in measured field `b` (T, body
/// axes), for principal inertias `inertia` (kg m^2; the weights of the acceleration fit).
/// Never panics, never returns a non-finite value or a dipole outside the range.
pub fn command(
    tau_d: &[f64; 3],
    inertia: &[f64; 3],
    b: &[f64; 3],
    lim: &TorquerLimits,
) -> MagneticCommand {
    let max = lim.max_dipole;
    let b2 = b[0] * b[0] + b[1] * b[1] + b[2] * b[2];
    let usable = tau_d
        .iter()
        .chain(b.iter())
        .chain(inertia.iter())
        .all(|x| x.is_finite())
        && inertia.iter().all(|&j| j > 0.0)
        && b2.is_finite()
        && b2 >= B_MIN * B_MIN
        && max.is_finite()
        && max > 0.0;
    if !usable {
        return MagneticCommand {
            scale: 1.0,
            refused: true,
            ..Default::default()
        };
    }
    let b_tau = tau_d[0] * b[0] + tau_d[1] * b[1] + tau_d[2] * b[2];
    let along_field = b_tau / libm::sqrt(b2);
    // J^2 B and B^T J^2 B, scaled by the largest inertia so that nothing overflows.
    let jmax = inertia.iter().fold(0.0f64, |a, &j| a.max(j));
    let jb: [f64; 3] = core::array::from_fn(|k| {
        let j = inertia[k] / jmax;
        j * j * b[k]
    });
    let bjb = jb[0] * b[0] + jb[1] * b[1] + jb[2] * b[2];
    let k = b_tau / bjb;
    let tau: [f64; 3] = core::array::from_fn(|i| tau_d[i] - k * jb[i]);
    let c = cross(b, &tau);
    if !(c.iter().all(|x| x.is_finite()) && along_field.is_finite() && bjb > 0.0) {
        // Inputs of no physical size (|B| far above any field) overflowed.
        return MagneticCommand {
            scale: 1.0,
            refused: true,
            ..Default::default()
        };
    }
    let peak = |v: &[f64; 3]| v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    let mut m = c.map(|x| x / b2);
    let scale = if m.iter().all(|x| x.is_finite()) {
        let p = peak(&m);
        if p > max {
            max / p
        } else {
            1.0
        }
    } else {
        // m overflowed (a huge demand in a weak field): saturate along the finite B x tau.
        m = c;
        max / peak(&c)
    };
    for x in m.iter_mut() {
        *x *= scale;
        // Rounding may leave a component a few ulp outside the range.
        *x = x.clamp(-max, max);
    }
    if lim.resolution > 0.0 && lim.resolution.is_finite() {
        let r = lim.resolution;
        let (lo, hi) = (libm::ceil(-max / r), libm::floor(max / r));
        for x in m.iter_mut() {
            *x = libm::round(*x / r).clamp(lo, hi) * r;
        }
    }
    MagneticCommand {
        dipole: m,
        torque: cross(&m, b),
        along_field,
        scale,
        refused: false,
    }
}

#[inline]
fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const LIM: TorquerLimits = TorquerLimits {
        max_dipole: 400.0,
        resolution: 0.0,
        max_accel: 1e-6,
    };

    fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    }

    const GOCE: [f64; 3] = [173.8, 2823.9, 2796.6];
    const ISO: [f64; 3] = [1.0, 1.0, 1.0];

    #[test]
    fn with_equal_inertias_the_command_is_the_projection_normal_to_the_field() {
        let b = [2.1e-5, -1.3e-5, 3.4e-5];
        let tau = [3e-5, -8e-5, 5e-5];
        let c = command(&tau, &ISO, &b, &LIM);
        assert!(!c.refused && c.scale == 1.0);
        let nb = libm::sqrt(dot(&b, &b));
        let bh = b.map(|x| x / nb);
        let along = dot(&tau, &bh);
        // Delivered = demand less its part along B. The tolerance: a few ulp of |tau| (the
        // identity (B x tau) x B / |B|^2 = tau - (tau.b) b holds exactly in real arithmetic).
        for k in 0..3 {
            let want = tau[k] - along * bh[k];
            assert!(
                (c.torque[k] - want).abs() < 1e-18,
                "{k}: {} {want}",
                c.torque[k]
            );
        }
        assert!((c.along_field - along).abs() < 1e-18);
        // No dipole along the field: m . b is round-off of |m| (~1 A m^2 here).
        assert!(dot(&c.dipole, &bh).abs() < 1e-12 * 400.0);
    }

    #[test]
    fn the_acceleration_fit_beats_the_projection_and_keeps_roll_clear() {
        // A pitch demand in a field mostly along track (near the magnetic equator).
        let b = [2.8e-5, 0.3e-5, 0.9e-5];
        let tau = [0.0, 1e-4, 0.0];
        let u = [0.0, 1e-4 / GOCE[1], 0.0];
        let acc = |t: &[f64; 3]| core::array::from_fn::<f64, 3, _>(|k| t[k] / GOCE[k]);
        let err = |a: [f64; 3]| libm::sqrt((0..3).map(|k| (a[k] - u[k]).powi(2)).sum::<f64>());
        let fit = command(&tau, &GOCE, &b, &LIM);
        let proj = command(&tau, &ISO, &b, &LIM);
        let (e_fit, e_proj) = (err(acc(&fit.torque)), err(acc(&proj.torque)));
        assert!(e_fit < e_proj, "{e_fit} vs {e_proj}");
        // The projection's roll leak is the larger part of its error; the fit's is small.
        let roll = |t: &[f64; 3]| (t[0] / GOCE[0]).abs();
        assert!(roll(&proj.torque) > 5.0 * roll(&fit.torque));
        assert!(dot(&fit.torque, &b).abs() < 1e-12 * 1e-4 * 3e-5);
    }

    #[test]
    fn a_demand_along_the_field_gives_no_torque_and_is_reported() {
        let b = [0.0, 0.0, 4e-5];
        let c = command(&[0.0, 0.0, 1e-4], &GOCE, &b, &LIM);
        assert_eq!(c.dipole, [0.0; 3]);
        assert_eq!(c.torque, [0.0; 3]);
        assert!((c.along_field - 1e-4).abs() < 1e-20);
    }

    #[test]
    fn saturation_scales_the_dipole_and_keeps_its_direction() {
        let b = [3e-5, 0.0, 0.0];
        // Demand about z of 0.1 N m needs m_y = -0.1 / 3e-5 = -3333 A m^2: 8.3x the range.
        let c = command(&[0.0, 0.0, 0.1], &GOCE, &b, &LIM);
        assert!((c.scale - 400.0 / (0.1 / 3e-5)).abs() < 1e-12);
        assert_eq!(c.dipole[1], -400.0);
        assert_eq!((c.dipole[0], c.dipole[2]), (0.0, 0.0));
    }

    #[test]
    fn garbage_field_is_refused_with_a_zero_command() {
        for b in [
            [f64::NAN, 0.0, 3e-5],
            [0.0, 0.0, 0.0],
            [1e-9, 0.0, 0.0],
            [f64::INFINITY, 0.0, 0.0],
        ] {
            let c = command(&[1e-4, 0.0, 0.0], &GOCE, &b, &LIM);
            assert!(c.refused, "{b:?}");
            assert_eq!(c.dipole, [0.0; 3]);
        }
    }

    #[test]
    fn quantised_command_stays_on_the_grid_and_in_range() {
        let lim = TorquerLimits {
            max_dipole: 400.0,
            resolution: 0.2,
            ..LIM
        };
        let c = command(&[1e-4, -2e-4, 3e-5], &GOCE, &[2e-5, 1e-5, -3e-5], &lim);
        for m in c.dipole {
            let steps = m / 0.2;
            // On the grid to the rounding of one multiply.
            assert!((steps - steps.round()).abs() < 1e-9, "{m}");
            assert!(m.abs() <= 400.0);
        }
    }

    fn any_f64() -> impl Strategy<Value = f64> {
        prop_oneof![
            any::<f64>(),
            -1e3..1e3f64,
            -1e-3..1e-3f64,
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(0.0),
            Just(f64::MAX),
            Just(f64::MIN_POSITIVE),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(4096))]

        /// Never beyond the range, never a NaN, whatever the demand, field and limits.
        #[test]
        fn never_beyond_the_range_never_nan(
            tau in prop::array::uniform3(any_f64()),
            b in prop::array::uniform3(any_f64()),
            max in prop_oneof![Just(400.0), Just(50.0), 1e-3..1e4f64],
            res in prop_oneof![Just(0.0), Just(0.2), 0.0..10.0f64],
            j in prop::array::uniform3(any_f64()),
        ) {
            let lim = TorquerLimits { max_dipole: max, resolution: res, max_accel: 1e-6 };
            let c = command(&tau, &j, &b, &lim);
            for m in c.dipole {
                prop_assert!(m.is_finite() && m.abs() <= max, "{m} > {max}");
            }
            prop_assert!(c.scale.is_finite() && c.scale > 0.0 && c.scale <= 1.0);
        }

        /// In the physical range the delivered torque is normal to the measured field and is
        /// the law's torque tau_d - (B.tau_d) J^2 B / (B^T J^2 B) times the saturation scale.
        #[test]
        fn torque_normal_to_the_measured_field(
            tau in prop::array::uniform3(-1e-2..1e-2f64),
            b in prop::array::uniform3(-6e-5..6e-5f64),
        ) {
            let nb = libm::sqrt(dot(&b, &b));
            prop_assume!(nb > 1e-6);
            let c = command(&tau, &GOCE, &b, &LIM);
            prop_assert!(!c.refused);
            let bh = b.map(|x| x / nb);
            // Bounds: round-off of the cross products and of the fit, relative to the torques
            // involved; the fit's torque can exceed |tau_d| by the inertia ratio (16).
            let nt = libm::sqrt(dot(&tau, &tau)).max(1e-30) * 16.0;
            prop_assert!(dot(&c.torque, &bh).abs() <= 1e-12 * nt);
            let jb: [f64; 3] = core::array::from_fn(|k| GOCE[k] * GOCE[k] * b[k]);
            let k = dot(&b, &tau) / dot(&b, &jb);
            for i in 0..3 {
                let want = c.scale * (tau[i] - k * jb[i]);
                prop_assert!((c.torque[i] - want).abs() <= 1e-12 * nt);
            }
        }
    }
}
