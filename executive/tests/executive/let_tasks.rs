//! LET tasks: the data flow Giotto defines (inputs at the release, outputs at the deadline),
//! the same in the cyclic and the preemptive mode and on either clock; preemption of a long
//! LET job by the fast tasks; error policies; deadline misses and cycle slips.

use crate::burn;
use dfac_executive::{
    Clock, Config, Executive, FramePeriod, LetIo, Lockstep, Monotonic, OnError, Preemption,
    TaskError, TaskSpec, TaskTable,
};
use std::time::Duration;

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Bus {
    /// Written by the fast task every frame.
    x: u64,
    /// The slow task's output, published at its deadline.
    y: u64,
    /// What the fast reader saw of y, per frame.
    seen: u64,
}

const IO: LetIo<Bus> = LetIo {
    sample: |_, view, bus| view.x = bus.x,
    publish: |_, bus, view| bus.y = view.y,
};

/// Runs `frames` frames of a fast writer/reader and a slow (period 10, offset 3) task that
/// burns `burn_ns` and outputs 1000 + its sampled x; returns what the reader saw per frame.
fn run<C: Clock>(
    clock: C,
    period: Duration,
    preemptive: Option<Preemption>,
    burn_ns: u64,
    frames: u64,
) -> (Vec<u64>, dfac_executive::Counters) {
    let mut writer = |k: u64, b: &mut Bus| {
        b.seen = b.y;
        b.x = k;
    };
    let mut slow = |_: u64, v: &mut Bus| {
        burn(burn_ns);
        v.y = 1000 + v.x;
    };
    let mut view = Bus::default();
    let table = TaskTable::<Bus, 2>::builder()
        .task(TaskSpec::new("writer", 1), &mut writer)
        .let_task(
            TaskSpec::new("slow", 10).offset(3),
            &mut slow,
            &mut view,
            IO,
        )
        .build()
        .unwrap();
    let config = Config {
        period: FramePeriod::new(period).unwrap(),
        ..Config::default()
    };
    let mut exec = Executive::new(table, clock, config);
    let mut bus = Bus::default();
    let mut seen = Vec::new();
    let mut body = |e: &mut Executive<'_, Bus, C, 2>| {
        while e.next_frame() < frames {
            e.run_frame(&mut bus);
            seen.push(bus.seen);
        }
    };
    match preemptive {
        Some(p) => {
            exec.run_preemptive(p, body);
        }
        None => body(&mut exec),
    }
    (seen, exec.counters())
}

/// What LET defines: at frame k the reader sees the output of the job released at the
/// latest r = 3 (mod 10) with r + 10 <= k, which sampled x at r's boundary: x = r - 1.
fn expected(frames: u64) -> Vec<u64> {
    (0..frames)
        .map(|k| {
            // The reader runs before the writer: it sees y as published at k's boundary.
            let r = (0..=k).rev().find(|r| r % 10 == 3 && r + 10 <= k);
            r.map_or(0, |r| 1000 + r - 1)
        })
        .collect()
}

#[test]
fn let_data_flow_is_the_same_cyclic_preemptive_lockstep_and_wall_clock() {
    let frames = 60;
    let want = expected(frames);
    let (cyclic, _) = run(Lockstep::new(), Duration::from_millis(100), None, 0, frames);
    assert_eq!(cyclic, want);
    let (pre, _) = run(
        Lockstep::new(),
        Duration::from_millis(100),
        Some(Preemption::default()),
        20_000,
        frames,
    );
    assert_eq!(pre, want);
    // Wall clock, 2 ms frames, a 3 ms job (1.5 frames): preempted or in parallel, it meets
    // its 20 ms deadline on any host that is not stalled for 17 ms.
    let (wall, c) = run(
        Monotonic::new(),
        Duration::from_millis(2),
        Some(Preemption::default()),
        3_000_000,
        frames,
    );
    assert_eq!(c.deadline_misses, 0, "{c:?}");
    assert_eq!(wall, want);
}

#[test]
fn a_job_past_its_deadline_is_counted_not_published_and_slips_the_next_release() {
    // 1 ms frames, period 10: a 25 ms job misses its deadline at 13 and slips the release
    // at 13 and 23; its output never appears.
    let (seen, c) = run(
        Monotonic::new(),
        Duration::from_millis(1),
        Some(Preemption::default()),
        25_000_000,
        30,
    );
    assert!(c.deadline_misses >= 1, "{c:?}");
    assert!(c.cycle_slips >= 2, "{c:?}");
    assert!(
        seen.iter().all(|&y| y == 0),
        "a late output was published: {seen:?}"
    );
}

#[test]
fn errors_follow_the_declared_policy() {
    let mut fails = |k: u64, v: &mut Bus| -> Result<(), TaskError> {
        v.y = 7;
        if k == 3 {
            Err(TaskError("no input"))
        } else {
            Ok(())
        }
    };
    let mut last = |k: u64, b: &mut Bus| -> Result<(), TaskError> {
        b.seen = b.y;
        if k == 25 {
            Err(TaskError("non-finite"))
        } else {
            Ok(())
        }
    };
    let mut view = Bus::default();
    let table = TaskTable::<Bus, 2>::builder()
        .task(
            TaskSpec::new("out", 1).on_error(OnError::SafeMode),
            &mut last,
        )
        .let_task(
            TaskSpec::new("slow", 10).offset(3),
            &mut fails,
            &mut view,
            IO,
        )
        .build()
        .unwrap();
    let mut exec = Executive::new(table, Lockstep::new(), Config::default());
    let mut bus = Bus::default();
    let mut outcomes = Vec::new();
    for _ in 0..30 {
        outcomes.push(exec.run_frame(&mut bus));
        // The failed release at 3 publishes nothing at 13; the one at 13 publishes at 23.
        if (13..23).contains(&outcomes.len()) {
            assert_eq!(bus.y, 0);
        }
    }
    assert_eq!(bus.y, 7);
    let c = exec.counters();
    assert_eq!(c.task_errors, 2);
    assert_eq!(c.safe_mode_from, Some(25));
    assert!(outcomes[..25].iter().all(|o| !o.safe_mode));
    assert!(outcomes[25..].iter().all(|o| o.safe_mode));
    assert_eq!(exec.evidence().tasks[1].last_error, Some("no input"));
}

/// With every thread on one CPU under SCHED_FIFO, a 150 ms LET job at 1 Hz is preempted by
/// the 10 Hz releases: none of the 10 Hz frames overruns, and the job still meets its 1 s
/// deadline. Needs SCHED_FIFO (root or CAP_SYS_NICE); the result says if it was refused.
#[test]
fn a_long_let_job_is_preempted_and_the_fast_frames_keep_their_deadlines() {
    let prio = 60;
    let rt = dfac_executive::rt::apply_quiet(&dfac_executive::rt::RtConfig {
        fifo_priority: Some(prio),
        lock_memory: false,
        cpu: Some(0),
    });
    let fifo = rt.fifo == dfac_executive::rt::RtOutcome::Applied;
    let mut fast = |_: u64, b: &mut Bus| {
        burn(2_000_000);
        b.x += 1;
    };
    let mut slow = |_: u64, v: &mut Bus| {
        burn(150_000_000);
        v.y = v.x;
    };
    let mut view = Bus::default();
    let table = TaskTable::<Bus, 2>::builder()
        .task(TaskSpec::new("fast", 1), &mut fast)
        .let_task(TaskSpec::new("slow", 10), &mut slow, &mut view, IO)
        .build()
        .unwrap();
    let mut exec = Executive::new(table, Monotonic::new(), Config::default());
    let mut bus = Bus::default();
    let pre = Preemption {
        dispatcher_priority: fifo.then_some(prio),
        cpu: Some(0),
    };
    exec.run_preemptive(pre, |e| {
        while e.next_frame() < 25 {
            e.run_frame(&mut bus);
        }
    });
    dfac_executive::rt::reset_policy();
    let c = exec.counters();
    assert!(
        fifo,
        "SCHED_FIFO refused ({:?}): preemption cannot be shown",
        rt.fifo
    );
    assert_eq!(c.overruns, 0, "{c:?}");
    assert_eq!(c.deadline_misses, 0, "{c:?}");
    assert_eq!(bus.y, 10, "the job of frame 10 sampled x after frames 0..9");
    let g = &exec.evidence().groups[0];
    assert_eq!(g.releases, 3);
    // Its response spans several 10 Hz frames: it was preempted, not run inline.
    assert!(g.response.histogram().max() >= 150_000_000);
}
