//! The frame loop: release, run the released tasks in priority order, measure, apply the
//! overrun policy.
//!
//! Frame `k` is released at `k * T` after start. Its released tasks run to completion one after
//! the other in rate-monotonic order (a cyclic executive: no preemption inside a frame). Around
//! each task the loop reads `CLOCK_MONOTONIC` (and, with [`CpuTime::PerTask`], the thread CPU
//! clock); timestamps are chained (the end of one task is the start of the next), so a task's
//! time includes the executive's few tens of ns of dispatch and measurement. Nothing on this
//! path allocates, formats or blocks: evidence goes into buffers sized in [`Executive::new`],
//! log events into the bounded telemetry queue.
//!
//! A frame *overruns* when, at its end, the next release has already passed. The policy then
//! decides: [`OverrunPolicy::Skip`] drops every passed release and waits for the next future
//! one; [`OverrunPolicy::CatchUp`] runs the passed frames late, back to back, at most `max` in a
//! row, then skips the rest (cFS SCH style). Every overrun, skipped and late frame is counted;
//! only the log events are throttled (one per `log_every` frames).

use core::time::Duration;

use crate::clock::{mono_ns, thread_cpu_ns, Clock};
use crate::evidence::{Counters, Evidence};
use crate::task::TaskTable;
use crate::telemetry::{Event, TelemetryTx};
use crate::FramePeriod;

/// What to do when a frame overruns into the next release.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OverrunPolicy {
    /// Drop the passed releases; resume at the next release still in the future.
    Skip,
    /// Run passed frames late, back to back, at most `max` consecutively; then skip.
    CatchUp {
        /// The cap on consecutive late frames.
        max: u32,
    },
}

/// Whether thread CPU time is measured per task (a system call per task, ~0.2 us here).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CpuTime {
    /// `CLOCK_THREAD_CPUTIME_ID` around every task.
    PerTask,
    /// Wall time only.
    Off,
}

/// Executive configuration (plain data: any combination is valid).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Config {
    /// Base frame period (100 ms by default).
    pub period: FramePeriod,
    /// Overrun policy (default: skip).
    pub overrun: OverrunPolicy,
    /// Thread CPU time measurement (default: per task).
    pub cpu_time: CpuTime,
    /// Upper bound of every histogram; larger values are clamped and counted (default 10 s).
    pub histogram_max: Duration,
    /// Raw execution-time samples kept per task for the pWCET (default 65 536).
    pub samples_per_task: usize,
    /// At most one overrun or budget log event per this many frames (default 100).
    pub log_every: u64,
    /// Send a `Frame` telemetry event every this many frames; 0 = never (default).
    pub telemetry_every: u64,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            period: FramePeriod::default(),
            overrun: OverrunPolicy::Skip,
            cpu_time: CpuTime::PerTask,
            histogram_max: Duration::from_secs(10),
            samples_per_task: 1 << 16,
            log_every: 100,
            telemetry_every: 0,
        }
    }
}

/// What happened in one frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameOutcome {
    /// Frame index.
    pub frame: u64,
    /// Scheduled release, ns since start.
    pub release_ns: u64,
    /// Actual start, ns since start (clock time base).
    pub start_ns: u64,
    /// Response time: end of the last task - scheduled release, ns.
    pub response_ns: u64,
    /// Tasks run.
    pub tasks_run: u32,
    /// Tasks over budget.
    pub budget_violations: u32,
    /// The next release had passed at the end of this frame.
    pub overrun: bool,
    /// This frame ran late (catch-up).
    pub late: bool,
    /// Releases dropped after this frame.
    pub skipped_after: u64,
}

impl FrameOutcome {
    /// Release latency, ns.
    pub fn latency_ns(&self) -> u64 {
        self.start_ns - self.release_ns
    }
}

struct Log {
    tx: Option<TelemetryTx>,
    every: u64,
    last: Option<u64>,
    suppressed: u64,
}

impl Log {
    /// Sends a throttled log event built from the suppressed count.
    #[inline]
    fn throttled(&mut self, frame: u64, c: &mut Counters, make: impl FnOnce(u64) -> Event) {
        if self.tx.is_none() {
            return;
        }
        if matches!(self.last, Some(l) if frame - l < self.every) {
            self.suppressed += 1;
            c.log_suppressed += 1;
            return;
        }
        self.last = Some(frame);
        let event = make(self.suppressed);
        self.suppressed = 0;
        self.send(event, c);
    }

    #[inline]
    fn send(&mut self, event: Event, c: &mut Counters) {
        if let Some(tx) = &self.tx {
            if tx.try_send(event).is_err() {
                c.telemetry_dropped += 1;
            }
        }
    }
}

/// A rate-monotonic cyclic executive over a fixed task table and a clock.
pub struct Executive<'a, B: ?Sized, C: Clock, const N: usize> {
    table: TaskTable<'a, B, N>,
    budgets: heapless::Vec<u64, N>,
    clock: C,
    config: Config,
    period_ns: u64,
    evidence: Evidence,
    log: Log,
    started: bool,
    next: u64,
    late_next: bool,
    consecutive_late: u32,
}

impl<'a, B: ?Sized, C: Clock, const N: usize> Executive<'a, B, C, N> {
    /// Builds the executive and allocates all its evidence buffers.
    pub fn new(table: TaskTable<'a, B, N>, clock: C, config: Config) -> Self {
        let ns = |d: Duration| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
        let budgets = table.specs().map(|s| ns(s.budget_time())).collect();
        let evidence = Evidence::new(
            table.len(),
            ns(config.histogram_max),
            config.samples_per_task,
            config.cpu_time == CpuTime::PerTask,
        );
        Self {
            table,
            budgets,
            clock,
            period_ns: ns(config.period.get()).max(1),
            evidence,
            log: Log {
                tx: None,
                every: config.log_every.max(1),
                last: None,
                suppressed: 0,
            },
            config,
            started: false,
            next: 0,
            late_next: false,
            consecutive_late: 0,
        }
    }

    /// Sends overrun, budget and frame events to `tx` (without it they are not produced).
    pub fn with_telemetry(mut self, tx: TelemetryTx) -> Self {
        self.log.tx = Some(tx);
        self
    }

    /// Sets time zero (frame 0 is released at once); implied by the first frame.
    pub fn start(&mut self) {
        self.clock.start();
        self.started = true;
    }

    /// Runs releases until `releases` more frame indices have passed (run or skipped).
    pub fn run_for(&mut self, releases: u64, bus: &mut B) {
        let end = self.next + releases;
        while self.next < end {
            self.run_frame(bus);
        }
    }

    /// Waits for the next release, runs its tasks and applies the overrun policy.
    pub fn run_frame(&mut self, bus: &mut B) -> FrameOutcome {
        if !self.started {
            self.start();
        }
        let k = self.next;
        let p = self.period_ns;
        let release = k * p;
        let late = self.late_next;
        let start = self.clock.wait_until(release).max(release);
        let cpu = self.config.cpu_time == CpuTime::PerTask;
        let t_start = mono_ns();
        let mut t = t_start;
        let mut c = if cpu { thread_cpu_ns() } else { 0 };
        let (mut ran, mut over) = (0u32, 0u32);
        let ev = &mut self.evidence;
        for (i, e) in self.table.entries.iter_mut().enumerate() {
            if !e.spec.released(k) {
                continue;
            }
            e.task.run(k, bus);
            let t1 = mono_ns();
            let exec = t1 - t;
            t = t1;
            let te = &mut ev.tasks[i];
            te.wall.record(exec);
            te.samples.push(exec);
            te.releases += 1;
            if let Some(h) = &mut te.cpu {
                let c1 = thread_cpu_ns();
                h.record(c1.saturating_sub(c));
                c = c1;
            }
            ran += 1;
            let budget = self.budgets[i];
            if exec > budget {
                te.budget_violations += 1;
                ev.counters.budget_violations += 1;
                over += 1;
                let task = e.spec.name();
                self.log
                    .throttled(k, &mut ev.counters, |suppressed| Event::Budget {
                        frame: k,
                        task,
                        exec_ns: exec,
                        budget_ns: budget,
                        suppressed,
                    });
            }
        }
        let latency = start - release;
        let response = latency + (t - t_start);
        ev.latency.record(latency);
        ev.response.record(response);
        ev.counters.frames += 1;
        if late {
            ev.counters.late += 1;
        }

        let end = self.clock.now();
        let overrun = end > (k + 1) * p;
        let mut skipped = 0;
        self.late_next = false;
        self.next = k + 1;
        if overrun {
            ev.counters.overruns += 1;
            let catch_up = match self.config.overrun {
                OverrunPolicy::CatchUp { max } => self.consecutive_late < max,
                OverrunPolicy::Skip => false,
            };
            if catch_up {
                self.consecutive_late += 1;
                self.late_next = true;
            } else {
                self.consecutive_late = 0;
                let resume = end / p + 1; // first release strictly in the future
                skipped = resume - (k + 1);
                self.next = resume;
            }
            ev.counters.skipped += skipped;
            self.log
                .throttled(k, &mut ev.counters, |suppressed| Event::Overrun {
                    frame: k,
                    response_ns: response,
                    skipped,
                    suppressed,
                });
        } else {
            self.consecutive_late = 0;
        }
        let every = self.config.telemetry_every;
        if every > 0 && k.is_multiple_of(every) {
            let frame = Event::Frame {
                frame: k,
                latency_ns: latency,
                response_ns: response,
            };
            self.log.send(frame, &mut ev.counters);
        }
        FrameOutcome {
            frame: k,
            release_ns: release,
            start_ns: start,
            response_ns: response,
            tasks_run: ran,
            budget_violations: over,
            overrun,
            late,
            skipped_after: skipped,
        }
    }

    /// The index of the next frame to run.
    pub fn next_frame(&self) -> u64 {
        self.next
    }
    /// The evidence so far.
    pub fn evidence(&self) -> &Evidence {
        &self.evidence
    }
    /// The counters so far.
    pub fn counters(&self) -> Counters {
        self.evidence.counters
    }
    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }
    /// The task table.
    pub fn table(&self) -> &TaskTable<'a, B, N> {
        &self.table
    }
    /// The clock.
    pub fn clock(&self) -> &C {
        &self.clock
    }
}
