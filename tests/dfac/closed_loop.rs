use dfac::runner::{closed_loop, RunOptions};
use dfac::scenario::{Overrides, Scenario};
use dfac_sim::config::SolarPreset;

use super::common::temp_dir;

/// A closed-loop run of `hours` with `report` (TOML) over the default scenario, and its
/// report.
pub(super) fn run_for(
    hours: f64,
    solar: SolarPreset,
    report: &str,
    name: &str,
) -> (dfac::runner::RunOutcome, dfac::report::Summary) {
    run_scenario(
        Some(report),
        &Overrides {
            duration_s: Some(hours * 3600.0),
            solar: Some(solar),
            ..Default::default()
        },
        name,
    )
}

/// A closed-loop run of the default scenario (`user` merged over it) with `overrides`,
/// reported; its folder removed.
pub(super) fn run_scenario(
    user: Option<&str>,
    overrides: &Overrides,
    name: &str,
) -> (dfac::runner::RunOutcome, dfac::report::Summary) {
    let scn = Scenario::load(user.map(|u| (u, "test")), overrides).unwrap();
    let dir = temp_dir(name);
    let opts = RunOptions {
        out_dir: dir.clone(),
        telemetry_every: 0,
        telemetry_format: Default::default(),
        progress: false,
    };
    let out = closed_loop(&scn, &opts).unwrap();
    let s = dfac::report::write(&scn, &out, &dir, dfac::report::RunKind::ClosedLoop).unwrap();
    std::fs::remove_dir_all(dir).ok();
    (out, s)
}

fn run(solar: SolarPreset, name: &str) -> (dfac::report::Summary, dfac::runner::DfacCounters) {
    // 3 h: 1 h transient, 2 h analysed in 16384-sample (27 min) half-overlapping segments.
    let text = "[report]\ntransient_s = 3600.0\nwelch_nperseg = 16384\n";
    let (out, s) = run_for(3.0, solar, text, name);
    (s, out.counters.unwrap())
}

fn f1_f2(s: &dfac::report::Summary) -> Vec<&dfac::report::table1::Cell> {
    use dfac::report::table1::Band;
    s.table1
        .iter()
        .filter(|c| c.band == Band::F1 || c.band == Band::F2)
        .collect()
}

#[test]
fn table1_f1_f2_met_over_3_hours() {
    // Mean solar activity: the ITA range (20 mN) covers the drag.
    let (s, counters) = run(SolarPreset::Mean, "cl-mean");
    let cells = f1_f2(&s);
    assert_eq!(
        cells.len(),
        18,
        "F1 for all four variables, F2 for a and omega_dot, 3 axes"
    );
    for c in &cells {
        assert!(
            c.pass,
            "{:?} axis {} {:?}: {:e} > {:e}",
            c.variable, c.axis, c.band, c.measured, c.bound
        );
    }
    // Only the first frames, before ML1 has any estimate (demand 0 N, below the 1 mN floor).
    assert!(counters.ita_saturated <= 5, "{counters:?}");
}

#[test]
fn extreme_activity_fails_only_where_the_ita_saturates_and_says_why() {
    // Extreme activity at 255 km: the drag exceeds the ITA's 20 mN for part of each orbit, and
    // the panels' lateral drag (up to ~4 mN with the winds) the MTAs' lateral force. The
    // along-track F1 cell fails, every failing F1/F2 cell is of the residual acceleration on
    // an axis whose actuator saturated (along track: the ITA, whose slews at its limits also
    // reach F2; laterally: the MTAs, whose allocation drops lateral force first), the ITA
    // demand is above its range for over 5 % of the frames: the report puts the environment
    // outside the actuator envelope and names the altitude where it would be inside.
    use dfac::report::table1::{Band, Variable};
    let (s, counters) = run(SolarPreset::Extreme, "cl-extreme");
    let along_track = |c: &&dfac::report::table1::Cell| c.variable == Variable::A && c.axis == 0;
    let mta_short = counters.mta_force_dropped as f64 / s.frames as f64;
    let lateral = |c: &&dfac::report::table1::Cell| {
        c.variable == Variable::A && c.axis > 0 && mta_short > 0.01
    };
    for c in f1_f2(&s) {
        assert!(
            c.pass || along_track(&c) || lateral(&c),
            "{:?} axis {} {:?}: {:e} vs {:e}",
            c.variable,
            c.axis,
            c.band,
            c.measured,
            c.bound
        );
    }
    assert!(f1_f2(&s)
        .iter()
        .any(|c| along_track(c) && c.band == Band::F1 && !c.pass));
    assert!(
        counters.ita_above_range as f64 > 0.05 * s.frames as f64,
        "{counters:?}"
    );
    let e = &s.envelope;
    assert!(!e.model.inside && e.run_peak_drag_n > 20e-3, "{e:?}");
    assert_eq!(
        e.demand_above_ita_max_share,
        Some(counters.ita_above_range as f64 / s.frames as f64)
    );
    assert_eq!(e.mta_force_dropped_share, Some(mta_short));
    let h = e.model.lowest_altitude_km.unwrap();
    // tools/refgen/panel_dragcheck.py: 280.1 km without wind (HWM93 adds ~1 km).
    assert!((275.0..290.0).contains(&h), "{h} km");
    let md = dfac::report::markdown(&s);
    assert!(
        md.contains("outside the actuator envelope") && md.contains(&format!("{h:.1} km")),
        "{md}"
    );
}
