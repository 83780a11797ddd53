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
    sample: |view, bus| view.x = bus.x,
    publish: |bus, view| bus.y = view.y,
};

/// Runs `frames` frames of a fast writer/reader and a slow (period 10, offset 3) task that
/// burns `burn_ns` and outputs 1000 + its sampled x; returns what the reader saw per frame.
fn run<C: Clock>(
    clock: C,
    period: Duration,
    preemptive: Option<Preemption>,
    burn_ns: u64,
    frames: u64,
) -> (Vec<(u64, u64)>, dfac_executive::Counters) {
    let _wall = crate::wall_clock();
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
            let o = e.run_frame(&mut bus);
            seen.push((o.frame, bus.seen));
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

/// What LET defines, for the frames that ran (a loaded host may skip some on the wall
/// clock): a job is released at a run frame r = 3 (mod 10) and samples x as the last run
/// frame before r wrote it; its output is published at its deadline r + 10 if that frame
/// runs (otherwise it is dropped: never published late). The reader, before the writer, sees
/// what the latest publication left.
fn expected(ran: &[u64]) -> Vec<(u64, u64)> {
    let mut y = 0;
    let mut job: Option<(u64, u64)> = None; // (deadline, output)
    let mut last_x = 0;
    let mut out = Vec::new();
    for &k in ran {
        if let Some((d, v)) = job {
            if d == k {
                y = v;
            }
            if d <= k {
                job = None;
            }
        }
        if k % 10 == 3 && job.is_none() {
            job = Some((k + 10, 1000 + last_x));
        }
        out.push((k, y));
        last_x = k;
    }
    out
}

#[test]
fn let_data_flow_is_the_same_cyclic_preemptive_lockstep_and_wall_clock() {
    let frames = 60;
    let all: Vec<u64> = (0..frames).collect();
    let want = expected(&all);
    // Frame 3's job sampled x = 2 and is seen from 13 on, frame 13's (x = 12) from 23 on.
    assert_eq!((want[12].1, want[13].1, want[23].1), (0, 1002, 1012));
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
    // Wall clock, 5 ms frames, a 3 ms job: preempted or in parallel, it meets its 50 ms
    // deadline on any host not stalled for 47 ms; frames a loaded host skipped are left out
    // of the expectation, which follows the same rules.
    let (wall, c) = run(
        Monotonic::new(),
        Duration::from_millis(5),
        Some(Preemption::default()),
        3_000_000,
        frames,
    );
    assert_eq!(c.deadline_misses, 0, "{c:?}");
    let ran: Vec<u64> = wall.iter().map(|w| w.0).collect();
    assert_eq!(wall, expected(&ran));
}

#[test]
fn a_job_past_its_deadline_is_counted_not_published_and_slips_the_next_release() {
    // 5 ms frames, period 10 (50 ms): the job released at 3 takes 125 ms (to frame 28), so
    // it misses its deadline at 13 and the releases of 13 and 23 slip; its output never
    // appears. (A frame a loaded host skips is not a release: the assertion counts both.)
    let (seen, c) = run(
        Monotonic::new(),
        Duration::from_millis(5),
        Some(Preemption::default()),
        125_000_000,
        30,
    );
    assert_eq!(c.deadline_misses, 1, "{c:?}");
    let ran: Vec<u64> = seen.iter().map(|s| s.0).collect();
    let slips_possible = [13, 23].iter().filter(|f| ran.contains(f)).count() as u64;
    assert_eq!(c.cycle_slips, slips_possible, "{c:?}");
    assert!(
        seen.iter().all(|&(_, y)| y == 0),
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
#[cfg(target_os = "linux")]
fn a_long_let_job_is_preempted_and_the_fast_frames_keep_their_deadlines() {
    let _wall = crate::wall_clock();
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

/// Start and stop hooks (as copper-rs' `CuTask`): called once each; a failed start under the
/// safe-mode policy latches safe mode from frame 0.
#[test]
fn start_and_stop_hooks_run_once_and_a_failed_start_follows_the_policy() {
    struct Hooked {
        starts: u32,
        stops: u32,
        runs: u32,
        fail: bool,
    }
    impl dfac_executive::Task<Bus> for Hooked {
        fn run(&mut self, _: u64, _: &mut Bus) -> Result<(), TaskError> {
            self.runs += 1;
            Ok(())
        }
        fn start(&mut self) -> Result<(), TaskError> {
            self.starts += 1;
            if self.fail {
                Err(TaskError("device not found"))
            } else {
                Ok(())
            }
        }
        fn stop(&mut self) {
            self.stops += 1;
        }
    }
    let (mut a, mut b) = (
        Hooked {
            starts: 0,
            stops: 0,
            runs: 0,
            fail: false,
        },
        Hooked {
            starts: 0,
            stops: 0,
            runs: 0,
            fail: true,
        },
    );
    let mut view = Bus::default();
    {
        let table = TaskTable::<Bus, 2>::builder()
            .task(TaskSpec::new("ok", 1), &mut a)
            .let_task(
                TaskSpec::new("bad", 2).on_error(OnError::SafeMode),
                &mut b,
                &mut view,
                IO,
            )
            .build()
            .unwrap();
        let mut exec = Executive::new(table, Lockstep::new(), Config::default());
        let mut bus = Bus::default();
        let o = exec.run_frame(&mut bus);
        assert!(
            o.safe_mode,
            "a failed start under SafeMode latches safe mode at frame 0"
        );
        exec.run_frame(&mut bus);
        exec.stop();
        assert_eq!(exec.counters().task_errors, 1);
        assert_eq!(
            exec.evidence().tasks[1].last_error,
            Some("device not found")
        );
    }
    assert_eq!((a.starts, a.runs, a.stops), (1, 2, 1));
    assert_eq!((b.starts, b.runs, b.stops), (1, 1, 1));
}
