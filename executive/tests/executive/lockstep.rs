//! A lockstep run is exactly periodic and deterministic.

use dfac_executive::{Config, Executive, FramePeriod, Lockstep, TaskSpec, TaskTable};
use std::time::Duration;

type Log = Vec<(u64, &'static str)>;

fn record(name: &'static str) -> impl FnMut(u64, &mut Log) {
    move |frame, log: &mut Log| log.push((frame, name))
}

/// Runs 16 frames at 10 ms; returns the task log and each frame's (release, start).
fn run() -> (Log, Vec<(u64, u64)>) {
    let (mut hk, mut fast, mut mid) = (record("hk"), record("fast"), record("mid"));
    let table = TaskTable::<Log, 4>::builder()
        .task(TaskSpec::new("hk", 4).offset(3), &mut hk)
        .task(TaskSpec::new("fast", 1), &mut fast)
        .task(TaskSpec::new("mid", 2).offset(1), &mut mid)
        .build()
        .unwrap();
    let config = Config {
        period: FramePeriod::new(Duration::from_millis(10)).unwrap(),
        ..Config::default()
    };
    let mut exec = Executive::new(table, Lockstep::new(), config);
    let mut log = Log::new();
    let times = (0..16)
        .map(|_| {
            let o = exec.run_frame(&mut log);
            (o.release_ns, o.start_ns)
        })
        .collect();
    let c = exec.counters();
    assert_eq!((c.frames, c.overruns, c.skipped, c.late), (16, 0, 0, 0));
    assert_eq!(exec.evidence().latency.histogram().max(), 0);
    (log, times)
}

#[test]
fn lockstep_is_exactly_periodic_in_priority_order_and_deterministic() {
    let (log, times) = run();
    for (k, &(release, start)) in times.iter().enumerate() {
        assert_eq!(release, k as u64 * 10_000_000, "frame {k}");
        assert_eq!(start, release, "frame {k} starts at its release");
    }
    let mut expected = Log::new();
    for k in 0..16 {
        expected.push((k, "fast"));
        if k % 2 == 1 {
            expected.push((k, "mid"));
        }
        if k % 4 == 3 {
            expected.push((k, "hk"));
        }
    }
    assert_eq!(log, expected);
    assert_eq!(run(), (log, times), "a second run is identical");
}
