//! The as-flown mode (issue 11): the ITA along track and three magnetic torquers, no MTAs, on
//! the same fine model, judged against the as-flown table.

use dfac::report::table1::{Band, Requirements, Variable};
use dfac::scenario::Overrides;

const AS_FLOWN: &str = include_str!("../../scenarios/as-flown.toml");

#[test]
fn as_flown_three_hours_stay_bounded_with_drag_free_along_track() {
    let overrides = Overrides {
        duration_s: Some(3.0 * 3600.0),
        ..Default::default()
    };
    let (out, s) = super::closed_loop::run_scenario(Some(AS_FLOWN), &overrides, "as-flown-3h");
    assert_eq!(s.requirements, Requirements::AsFlown);
    // The lateral a rows are not required as flown: no a cell of the y or z axis.
    assert!(s
        .table1
        .iter()
        .all(|c| c.variable != Variable::A || c.axis == 0));
    // 3 variables x 3 axes in F0 and F1, omega_dot in F2, a along track in F0, F1, F2.
    assert_eq!(s.table1.len(), 3 * 3 * 2 + 3 + 3, "{:?}", s.table1.len());
    // Drag-free along track is the ITA's, unchanged: its MBW and F2 cells are met.
    for c in s.table1.iter().filter(|c| c.variable == Variable::A) {
        if c.band != Band::F0 {
            assert!(c.pass, "a x {:?}: {:e} > {:e}", c.band, c.measured, c.bound);
        }
    }
    // The attitude stays bounded, where the unstable designs tried first reached 0.2-3 rad in
    // the same 3 h. Yaw has torque only near the magnetic equator (docs/as-flown.md), so
    // there it weathervanes into the relative wind: the co-rotating air's cross-track part
    // turns it by up to ~0.06 rad over the equator, HWM93's winds by up to ~0.045 rad more, on
    // top of the magnetic loop's tens of mrad (yaw per latitude bin: BENCHMARKS.md).
    let skip = (2700.0 / dfac_ipc::FRAME_PERIOD_S) as usize;
    for (k, q) in out.columns.q.iter().enumerate() {
        let peak = q[skip..].iter().fold(0.0f64, |a, x| a.max(x.abs()));
        assert!(peak < 0.15, "axis {k}: |q| up to {peak} rad");
    }
    let c = out.counters.unwrap();
    // The magnetometer is read every frame: never a frame without a field.
    assert_eq!((c.field_rejected, c.mtq_no_field), (0, 0), "{c:?}");
    // No MTA is fitted, so none is saturated or commanded.
    assert_eq!((c.mta_force_dropped, c.mta_torque_scaled), (0, 0));
}

#[test]
fn as_flown_is_deterministic_and_differs_from_the_mta_design() {
    let overrides = Overrides {
        duration_s: Some(600.0),
        ..Default::default()
    };
    let a = super::closed_loop::run_scenario(Some(AS_FLOWN), &overrides, "as-flown-a").0;
    let b = super::closed_loop::run_scenario(Some(AS_FLOWN), &overrides, "as-flown-b").0;
    assert_eq!(a.command_hash, b.command_hash);
    assert_eq!(a.telemetry_hash, b.telemetry_hash);
    let mta = super::closed_loop::run_scenario(None, &overrides, "as-flown-mta").0;
    assert_ne!(a.command_hash, mta.command_hash);
}
