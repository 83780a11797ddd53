use dfac::scenario::Scenario;
use dfac_ipc::{mode, SensorFrame};
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(f64::MAX),
        Just(-f64::MAX),
        Just(f64::MIN_POSITIVE),
        Just(0.0),
        -1e9..1e9f64,
        -1e-4..1e-4f64,
        any::<f64>(),
    ]
}

fn frame() -> impl Strategy<Value = SensorFrame> {
    (
        any::<u64>(),
        any_f64(),
        any::<u32>(),
        any::<u32>(),
        prop::array::uniform3(any_f64()),
        prop::array::uniform3(any_f64()),
        prop::array::uniform3(any_f64()),
        prop::array::uniform3(any_f64()),
        any_f64(),
        prop::array::uniform4(any_f64()),
        prop::array::uniform3(any_f64()),
    )
        .prop_map(
            |(frame, time, valid, stu_unit, gl, ga, gp, gv, gt, q, b)| SensorFrame {
                frame,
                time,
                valid,
                stu_unit,
                grad_linear: gl,
                grad_angular: ga,
                gps_position: gp,
                gps_velocity: gv,
                gps_time: gt,
                stu_quaternion: q,
                magnetometer: b,
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    #[test]
    fn garbage_never_gives_nan_or_out_of_range_commands(
        frames in prop::collection::vec(frame(), 1..40),
        as_flown in any::<bool>(),
    ) {
        let mode = as_flown.then_some(dfac::scenario::Spacecraft::AsFlown);
        let scn = Scenario::load(None, &dfac::scenario::Overrides { mode, ..Default::default() }).unwrap();
        let cfg = scn.dfac_config().unwrap();
        let n = cfg.nominal;
        let max_dipole = n.torquers.map_or(0.0, |t| t.max_dipole);
        let (r, _) = dfac::flight::with_dfac(&cfg, |d| -> Result<(), TestCaseError> {
            for s in &frames {
                let c = d.step(s);
                prop_assert!(c.ita_thrust.is_finite() && c.ita_thrust >= n.ita_range[0] && c.ita_thrust <= n.ita_range[1]);
                prop_assert!(c.mta_thrust.iter().all(|u| u.is_finite() && *u >= 0.0 && *u <= n.mta_max));
                // The MTA design commands no dipole; as flown, none beyond the rods' range.
                prop_assert!(c.mtq_dipole.iter().all(|m| m.is_finite() && m.abs() <= max_dipole), "{:?}", c.mtq_dipole);
                prop_assert!(c.mode == mode::DFAC || c.mode == mode::ACQUISITION || c.mode == mode::SAFE);
            }
            Ok(())
        })
        .unwrap();
        r?;
    }
}
