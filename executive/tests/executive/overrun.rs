//! An injected overrun on the wall clock is detected, counted and handled by each policy.
//!
//! At a 1 ms period, the task burns 2.5 ms of wall time in the first frame it runs from frame 5
//! on (frame b), so when frame b ends the releases of frames b + 1 and b + 2 have both passed,
//! whatever the load (a loaded machine only makes things later). Not frame 5 itself: on a loaded
//! machine an earlier preemption can make the executive skip frame 5 before any burn. The
//! assertions are on structure and lower bounds, never on speed.

use crate::burn;
use dfac_executive::telemetry::{self, Event};
use dfac_executive::{
    Config, Executive, FrameOutcome, FramePeriod, Monotonic, OverrunPolicy, TaskSpec, TaskTable,
};
use std::time::Duration;

const BURN_FRAME: u64 = 5;

/// The frames run, the counters, the telemetry events and the frame that burned.
type Ran = (Vec<FrameOutcome>, dfac_executive::Counters, Vec<Event>, u64);

fn run(policy: OverrunPolicy) -> Ran {
    let _wall = crate::wall_clock();
    let burned = std::cell::Cell::new(None);
    let mut task = |frame: u64, _: &mut ()| {
        if frame >= BURN_FRAME && burned.get().is_none() {
            burned.set(Some(frame));
            burn(2_500_000);
        }
    };
    let table = TaskTable::<(), 1>::builder()
        .task(TaskSpec::new("burner", 1), &mut task)
        .build()
        .unwrap();
    let config = Config {
        period: FramePeriod::new(Duration::from_millis(1)).unwrap(),
        overrun: policy,
        log_every: 1_000,
        ..Config::default()
    };
    let (tx, rx) = telemetry::channel(64);
    let mut exec = Executive::new(table, Monotonic::new(), config).with_telemetry(tx);
    let mut out = Vec::new();
    while exec.next_frame() < 20 {
        out.push(exec.run_frame(&mut ()));
    }
    let c = exec.counters();
    // Every release index is accounted for: run or skipped.
    assert_eq!(c.frames + c.skipped, exec.next_frame());
    assert_eq!(c.frames, out.len() as u64);
    assert!(c.overruns >= 1);
    let events = std::iter::from_fn(|| rx.try_recv()).collect();
    drop(exec);
    let b = burned.get().expect("a frame from 5 on ran and burned");
    (out, c, events, b)
}

fn frame(out: &[FrameOutcome], k: u64) -> Option<&FrameOutcome> {
    out.iter().find(|o| o.frame == k)
}

#[test]
fn skip_drops_the_passed_releases() {
    let (out, c, _, b) = run(OverrunPolicy::Skip);
    let f5 = frame(&out, b).expect("the burning frame ran");
    assert!(f5.overrun && f5.response_ns >= 2_500_000, "{f5:?}");
    assert!(f5.skipped_after >= 2, "{f5:?}");
    assert!(frame(&out, b + 1).is_none() && frame(&out, b + 2).is_none());
    let next = out.iter().position(|o| o.frame == b).unwrap() + 1;
    assert_eq!(out[next].frame, b + 1 + f5.skipped_after);
    assert_eq!(c.late, 0, "skip never runs a frame late");
    assert!(c.skipped >= 2);
}

#[test]
fn catch_up_runs_the_passed_frames_late() {
    let (out, c, events, b) = run(OverrunPolicy::CatchUp { max: 10 });
    let f5 = frame(&out, b).unwrap();
    assert!(f5.overrun && f5.skipped_after == 0, "{f5:?}");
    for k in [b + 1, b + 2] {
        let f = frame(&out, k).expect("caught up");
        assert!(f.late, "{f:?}");
        assert!(f.latency_ns() > 0);
    }
    // Frame b + 1 ends after frame b + 2's release: two overruns at least, one log event.
    assert!(c.overruns >= 2 && c.late >= 2, "{c:?}");
    let overrun_events = events
        .iter()
        .filter(|e| matches!(e, Event::Overrun { .. }))
        .count();
    assert_eq!(overrun_events, 1, "log throttled to one per 1000 frames");
    assert_eq!(
        c.log_suppressed,
        c.overruns - 1,
        "counters are not throttled"
    );
}

#[test]
fn catch_up_is_capped() {
    let (out, c, _, b) = run(OverrunPolicy::CatchUp { max: 1 });
    let f6 = frame(&out, b + 1).expect("one frame caught up");
    assert!(f6.late && f6.overrun && f6.skipped_after >= 1, "{f6:?}");
    assert!(frame(&out, b + 2).is_none(), "the cap skips the rest");
    assert!(
        out.windows(2).all(|w| !(w[0].late && w[1].late)),
        "never more than 1 late frame in a row"
    );
    assert!(c.skipped >= 1 && c.late >= 1);
}
