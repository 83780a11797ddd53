//! Budget violations are flagged per release, counted, and their log events throttled.

use crate::burn;
use dfac_executive::telemetry::{self, Event};
use dfac_executive::{Config, Executive, Lockstep, TaskSpec, TaskTable};
use std::time::Duration;

#[test]
fn budget_violations_are_flagged_counted_and_logged_throttled() {
    let _wall = crate::wall_clock();
    let mut heavy = |_: u64, _: &mut ()| burn(200_000);
    let mut light = |_: u64, _: &mut ()| {};
    let table = TaskTable::<(), 2>::builder()
        .task(
            TaskSpec::new("heavy", 2).budget(Duration::from_micros(50)),
            &mut heavy,
        )
        .task(
            TaskSpec::new("light", 1).budget(Duration::from_secs(1)),
            &mut light,
        )
        .build()
        .unwrap();
    let (tx, rx) = telemetry::channel(64);
    let config = Config {
        log_every: 4,
        ..Config::default()
    };
    let mut exec = Executive::new(table, Lockstep::new(), config).with_telemetry(tx);
    for k in 0..16u64 {
        let o = exec.run_frame(&mut ());
        assert_eq!(o.budget_violations, u32::from(k % 2 == 0), "frame {k}");
    }
    let ev = exec.evidence();
    // Priority order: light (period 1) first, heavy second.
    assert_eq!(
        (ev.tasks[0].releases, ev.tasks[0].budget_violations),
        (16, 0)
    );
    assert_eq!(
        (ev.tasks[1].releases, ev.tasks[1].budget_violations),
        (8, 8)
    );
    assert_eq!(exec.counters().budget_violations, 8);
    // Events in frames 0, 4, 8, 12 (one per 4 frames); the ones in 2, 6, 10, 14 suppressed.
    let mut got = Vec::new();
    while let Some(e) = rx.try_recv() {
        if let Event::Budget {
            frame,
            task,
            suppressed,
            budget_ns,
            ..
        } = e
        {
            assert_eq!((task, budget_ns), ("heavy", 50_000));
            got.push((frame, suppressed));
        }
    }
    assert_eq!(got, [(0, 0), (4, 1), (8, 1), (12, 1)]);
    assert_eq!(exec.counters().log_suppressed, 4);
}
