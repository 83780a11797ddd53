//! The frame loop: release, run the released tasks in priority order, measure, apply the
//! overrun policy; LET tasks sampled at their release and published at their deadline.
//!
//! Frame `k` is released at `k * T` after start. At the boundary the executive first handles
//! the LET tasks (see [`crate::task`]): it publishes the output of every LET job whose deadline
//! is `k` (if it finished in time and without error), counts a deadline miss for one that did
//! not, and samples the inputs of those released at `k`. Then the direct tasks run to
//! completion one after the other in rate-monotonic order on the caller's bus. The LET jobs
//! released at `k` run on their views: after the direct tasks in the same thread
//! ([`Executive::run_frame`], the cyclic mode, also for targets without threads), or each on
//! its own lower-priority thread ([`Executive::run_preemptive`]), where the next 10 Hz release
//! preempts them. Both modes give the same data flow, so the same commands, whenever every
//! job meets its deadline; in lockstep the preemptive mode waits for a job at its deadline (the
//! deadline is logical), so lockstep is deterministic in both. Around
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

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use crossbeam_queue::ArrayQueue;

use crate::clock::{mono_ns, thread_cpu_ns, Clock, ClockKind};
use crate::evidence::{Counters, Evidence};
use crate::rt::{self, RtConfig, RtReport};
use crate::task::{OnError, Task, TaskError, TaskTable};
use crate::telemetry::{Event, TelemetryTx};
use crate::trace::{
    GroupInfo, MissKind, Missed, Release, Slice, SliceOutcome, Trace, TraceRecorder,
};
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
    /// Record a schedule trace of the first this many frames; 0 = none (default).
    pub trace_frames: u64,
    /// Constrained deadline of the dispatcher's frame (the direct tasks' chain), from the
    /// release, for the response-time analysis (default: the frame period).
    pub chain_deadline: Option<Duration>,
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
            trace_frames: 0,
            chain_deadline: None,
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
    /// Task releases of this frame that returned an error.
    pub errors: u32,
    /// Safe mode is latched (this frame or earlier, by a task error under
    /// [`OnError::SafeMode`]): the caller commands its safe state.
    pub safe_mode: bool,
    /// LET deadline misses found at this frame's boundary.
    pub deadline_misses: u32,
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

/// An overrun injected into a task (`--overrun TASK:MS[@FRAME]`): after its release's own
/// work, the task busy-waits `extra_ns` on the wall clock, in every release or only in the
/// release of frame `at`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Injection {
    /// The task's name.
    pub task: &'static str,
    /// Extra execution time, ns.
    pub extra_ns: u64,
    /// Only the release of this frame (`None`: every release).
    pub at: Option<u64>,
}

/// No task of that name in the table.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("no task `{name}` in the task table (tasks: {known})")]
pub struct UnknownTask {
    /// The name asked for.
    pub name: String,
    /// The table's names, comma-separated.
    pub known: String,
}

/// Where the preemptive mode runs its LET threads.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Preemption {
    /// SCHED_FIFO priority of the dispatcher (set by the caller, e.g. with [`rt::apply`]);
    /// LET task `j` in rate-monotonic order gets `dispatcher - 1 - j`. `None`: the default
    /// policy for all (no preemption guarantee: the OS shares the CPUs).
    pub dispatcher_priority: Option<i32>,
    /// Pin every LET thread to this CPU (pin the dispatcher there too, to make preemption
    /// the only way the LET job and the fast tasks share time).
    pub cpu: Option<usize>,
}

/// One LET job: its view travels to the worker thread and back.
struct Job<'a, B: ?Sized> {
    frame: u64,
    view: &'a mut B,
    spin_ns: u64,
    result: Result<(), TaskError>,
    start: u64,
    end: u64,
    cpu_ns: Option<u64>,
}

struct Mailbox<'a, B: ?Sized> {
    to_worker: ArrayQueue<Job<'a, B>>,
    to_dispatcher: ArrayQueue<Job<'a, B>>,
    stop: AtomicBool,
}

/// A finished job, waiting for its deadline.
struct Done {
    frame: u64,
    ok: bool,
}

#[derive(Default)]
struct LetState {
    /// Release frame of the job out (running or finished, not yet collected).
    outstanding: Option<u64>,
    /// Its deadline miss was counted.
    missed: bool,
    /// Collected and waiting for its deadline to be published.
    done: Option<Done>,
    /// Released in this frame, to run inline after the direct tasks (cyclic mode).
    inline: bool,
}

/// A rate-monotonic executive over a fixed task table and a clock: direct tasks cyclic, LET
/// tasks inline ([`Self::run_frame`]) or preemptive ([`Self::run_preemptive`]).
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
    lets: heapless::Vec<LetState, N>,
    workers: Option<Vec<(Arc<Mailbox<'a, B>>, std::thread::Thread)>>,
    injections: heapless::Vec<Injection, 4>,
    trace: Option<TraceRecorder>,
    origin: u64,
    priorities: heapless::Vec<i32, N>,
    worst: Option<WorstFrame>,
    worst_trace: Option<WorstTrace>,
    prewarm: Option<Prewarm>,
}

/// The working set's prefetch in the hybrid wake's guard ([`Executive::with_prewarm`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Prewarm {
    /// Frames whose working set was prefetched before the release.
    pub frames: u64,
    /// Frames that had no time left before the release (not prefetched).
    pub missed: u64,
    /// Largest working set prefetched in one frame, bytes (the released tasks' objects and
    /// the bus; not what they point to, and not their code).
    pub max_bytes: u64,
}

/// The frame with the largest response so far.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct WorstFrame {
    /// Frame index.
    pub frame: u64,
    /// Scheduled release, ns since start.
    pub release_ns: u64,
    /// Release latency, ns.
    pub latency_ns: u64,
    /// Response time (end of the last direct task - scheduled release), ns.
    pub response_ns: u64,
}

/// The slices of the worst frame after the trace's first frames, kept in buffers allocated at
/// start-up: the frame being run, the worst so far (swapped, never copied into new memory),
/// and the LET slices that overlap it.
struct WorstTrace {
    current: Vec<Slice>,
    best: Vec<Slice>,
    best_release: Option<Release>,
    best_span: (u64, u64),
    lets: Vec<Slice>,
    cap: usize,
}

/// LET slices kept beside the worst frame.
const WORST_LET_SLICES: usize = 8;

/// The extra wall time injected into `task`'s release of `frame`, ns.
#[inline]
fn injected(injections: &[Injection], task: &'static str, frame: u64) -> u64 {
    injections
        .iter()
        .filter(|j| j.task == task && j.at.is_none_or(|a| a == frame))
        .map(|j| j.extra_ns)
        .sum()
}

#[inline]
fn spin_until(t: u64) -> u64 {
    loop {
        let now = mono_ns();
        if now >= t {
            return now;
        }
        core::hint::spin_loop();
    }
}

impl<'a, B: ?Sized, C: Clock, const N: usize> Executive<'a, B, C, N> {
    /// Builds the executive and allocates all its evidence buffers.
    pub fn new(table: TaskTable<'a, B, N>, clock: C, config: Config) -> Self {
        let ns = |d: Duration| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
        let budgets = table.specs().map(|s| ns(s.budget_time())).collect();
        let n_let = table.lets.len();
        let evidence = Evidence::new(
            table.len(),
            n_let,
            ns(config.histogram_max),
            config.samples_per_task,
            config.cpu_time == CpuTime::PerTask,
        );
        let trace = (config.trace_frames > 0).then(|| {
            let per_frame = table.len() as u64 + 2;
            let slices = (config.trace_frames * per_frame).min(1 << 20) as usize;
            TraceRecorder::new(slices, slices)
        });
        let worst_trace = (config.trace_frames > 0).then(|| {
            let cap = table.len() + 2;
            WorstTrace {
                current: Vec::with_capacity(cap),
                best: Vec::with_capacity(cap),
                best_release: None,
                best_span: (0, 0),
                lets: Vec::with_capacity(WORST_LET_SLICES),
                cap,
            }
        });
        Self {
            lets: (0..n_let).map(|_| LetState::default()).collect(),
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
            workers: None,
            injections: heapless::Vec::new(),
            trace,
            origin: 0,
            priorities: (0..n_let + 1).map(|_| 0).collect(),
            worst: None,
            worst_trace,
            prewarm: None,
        }
    }

    /// Prefetches the working set of each frame before its release: with a clock that wakes
    /// early (the hybrid wake's guard, [`Clock::wake_early`]), the objects of the tasks
    /// released in the frame and the bus are brought into the cache in the guard's time, so
    /// the first task after a long idle does not pay their misses (data only: the code is
    /// not prefetched). On other clocks nothing happens.
    pub fn with_prewarm(mut self) -> Self {
        self.prewarm = Some(Prewarm::default());
        self
    }

    /// What the prefetch did, if on.
    pub fn prewarm(&self) -> Option<Prewarm> {
        self.prewarm
    }

    /// Prefetches frame `k`'s working set (see [`Self::with_prewarm`]).
    fn warm(&mut self, k: u64, bus: &B) {
        let mut bytes = crate::prefetch::object(bus);
        for e in self.table.entries.iter() {
            if e.spec.released(k) {
                bytes += crate::prefetch::object(&*e.task);
            }
        }
        if let Some(p) = self.prewarm.as_mut() {
            p.frames += 1;
            p.max_bytes = p.max_bytes.max(bytes as u64);
        }
    }

    /// Sends overrun, budget and frame events to `tx` (without it they are not produced).
    pub fn with_telemetry(mut self, tx: TelemetryTx) -> Self {
        self.log.tx = Some(tx);
        self
    }

    /// Injects an overrun into the task named `task` (at most four injections).
    pub fn inject(
        &mut self,
        task: &str,
        extra: Duration,
        at: Option<u64>,
    ) -> Result<(), UnknownTask> {
        let Some(name) = self.table.specs().map(|s| s.name()).find(|n| *n == task) else {
            let known: Vec<&str> = self.table.specs().map(|s| s.name()).collect();
            return Err(UnknownTask {
                name: task.to_string(),
                known: known.join(", "),
            });
        };
        let extra_ns = u64::try_from(extra.as_nanos()).unwrap_or(u64::MAX);
        self.injections
            .push(Injection {
                task: name,
                extra_ns,
                at,
            })
            .map_err(|_| UnknownTask {
                name: format!("{task} (a fifth injection)"),
                known: "at most four injections".into(),
            })
    }

    /// Starts every task ([`Task::start`]; a failure is counted under its policy: safe mode
    /// from frame 0 for [`OnError::SafeMode`]) and sets time zero (frame 0 is released at
    /// once). Implied by the first frame.
    pub fn start(&mut self) {
        let direct = self.table.entries.len();
        for i in 0..self.table.len() {
            let (spec, result) = if i < direct {
                let e = &mut self.table.entries[i];
                (e.spec, e.task.start())
            } else {
                let e = &mut self.table.lets[i - direct];
                (e.spec, e.task.as_deref_mut().map_or(Ok(()), |t| t.start()))
            };
            if let Err(e) = result {
                let ev = &mut self.evidence;
                ev.tasks[i].errors += 1;
                ev.tasks[i].last_error = Some(e.0);
                ev.counters.task_errors += 1;
                if spec.error_policy() == OnError::SafeMode {
                    ev.counters.safe_mode_from.get_or_insert(0);
                }
            }
        }
        self.clock.start();
        self.origin = self.clock.origin_mono().unwrap_or_else(mono_ns);
        self.started = true;
    }

    /// Stops every task ([`Task::stop`]), in priority order; call it after the last frame.
    pub fn stop(&mut self) {
        for e in self.table.entries.iter_mut() {
            e.task.stop();
        }
        for e in self.table.lets.iter_mut() {
            if let Some(t) = e.task.as_deref_mut() {
                t.stop();
            }
        }
    }

    /// Runs releases until `releases` more frame indices have passed (run or skipped).
    pub fn run_for(&mut self, releases: u64, bus: &mut B) {
        let end = self.next + releases;
        while self.next < end {
            self.run_frame(bus);
        }
    }

    /// Records a finished LET job's evidence; returns whether it met its deadline.
    fn collect(&mut self, j: usize, job: &Job<'a, B>) -> bool {
        let i = self.table.direct_len() + j;
        let spec = self.table.lets[j].spec;
        let p = self.period_ns;
        let release = self.origin + job.frame * p;
        let deadline = release + u64::from(spec.period()) * p;
        let lockstep = self.clock.kind() == ClockKind::Lockstep;
        let exec = job.end.saturating_sub(job.start);
        let ev = &mut self.evidence;
        let te = &mut ev.tasks[i];
        te.wall.record(exec);
        te.samples.push(exec);
        te.releases += 1;
        if let (Some(h), Some(c)) = (&mut te.cpu, job.cpu_ns) {
            h.record(c);
        }
        let over = exec > self.budgets[i];
        if over {
            te.budget_violations += 1;
            ev.counters.budget_violations += 1;
        }
        if let Err(e) = job.result {
            te.errors += 1;
            te.last_error = Some(e.0);
            ev.counters.task_errors += 1;
        }
        let g = &mut ev.groups[j];
        // In lockstep a job starts at its release and meets its deadline by definition
        // (simulated time); its execution time is real.
        let (latency, response) = if lockstep {
            (0, exec)
        } else {
            (
                job.start.saturating_sub(release),
                job.end.saturating_sub(release),
            )
        };
        g.latency.record(latency);
        g.response.record(response);
        let on_time = lockstep || job.end <= deadline;
        if let Some(w) = self.worst_trace.as_mut() {
            let (a, b) = (
                job.start.saturating_sub(self.origin),
                job.end.saturating_sub(self.origin),
            );
            if w.best_release.is_some()
                && a < w.best_span.1
                && b > w.best_span.0
                && w.lets.len() < WORST_LET_SLICES
            {
                w.lets.push(Slice {
                    task: spec.name(),
                    group: (j + 1) as u8,
                    frame: job.frame,
                    start_ns: a,
                    end_ns: b,
                    outcome: SliceOutcome::Ok,
                }); // within capacity: no allocation
            }
        }
        if let Some(t) = &mut self.trace {
            let outcome = if job.result.is_err() {
                SliceOutcome::Error
            } else if !on_time {
                SliceOutcome::DeadlineMiss
            } else if over {
                SliceOutcome::OverBudget
            } else {
                SliceOutcome::Ok
            };
            t.slice(Slice {
                task: spec.name(),
                group: (j + 1) as u8,
                frame: job.frame,
                start_ns: job.start.saturating_sub(self.origin),
                end_ns: job.end.saturating_sub(self.origin),
                outcome,
            });
        }
        if job.result.is_err() && spec.error_policy() == OnError::SafeMode {
            ev.counters
                .safe_mode_from
                .get_or_insert(job.frame + u64::from(spec.period()));
        }
        on_time
    }

    /// The LET boundary of frame `k`: collect, publish, count misses, sample and release.
    fn let_boundary(&mut self, k: u64, bus: &mut B) -> u32 {
        let mut misses = 0;
        let lockstep = self.clock.kind() == ClockKind::Lockstep;
        for j in 0..self.lets.len() {
            let spec = self.table.lets[j].spec;
            let period = u64::from(spec.period());
            // A worker's finished job comes back with the view; in lockstep the deadline is
            // logical, so wait for it there.
            if let Some(workers) = &self.workers {
                let mb = Arc::clone(&workers[j].0);
                loop {
                    if let Some(job) = mb.to_dispatcher.pop() {
                        let on_time = self.collect(j, &job);
                        let st = &mut self.lets[j];
                        st.outstanding = None;
                        st.done = Some(Done {
                            frame: job.frame,
                            ok: on_time && job.result.is_ok() && !st.missed,
                        });
                        self.table.lets[j].view = Some(job.view);
                        break;
                    }
                    let due = self.lets[j].outstanding.is_some_and(|r| r + period <= k);
                    if !(lockstep && due) {
                        break;
                    }
                    std::thread::yield_now();
                }
            }
            let st = &mut self.lets[j];
            if let Some(d) = st.done.take() {
                if d.frame + period <= k {
                    if d.ok && d.frame + period == k {
                        let e = &mut self.table.lets[j];
                        if let Some(view) = e.view.as_deref() {
                            (e.io.publish)(bus, view);
                        }
                    }
                } else {
                    st.done = Some(d);
                }
            }
            if let Some(r) = st.outstanding {
                if r + period <= k && !st.missed {
                    st.missed = true;
                    misses += 1;
                    self.evidence.groups[j].deadline_misses += 1;
                    self.evidence.counters.deadline_misses += 1;
                    if let Some(t) = &mut self.trace {
                        t.missed(Missed {
                            group: (j + 1) as u8,
                            frame: r,
                            at_ns: k * self.period_ns,
                            kind: MissKind::Deadline,
                        });
                    }
                }
            }
            if spec.released(k) {
                let free = self.lets[j].outstanding.is_none();
                let e = &mut self.table.lets[j];
                match (free, e.view.take()) {
                    (true, Some(view)) => {
                        (e.io.sample)(view, bus);
                        let st = &mut self.lets[j];
                        st.outstanding = Some(k);
                        st.missed = false;
                        self.evidence.groups[j].releases += 1;
                        if let Some(t) = &mut self.trace {
                            t.release(Release {
                                group: (j + 1) as u8,
                                frame: k,
                                release_ns: k * self.period_ns,
                                start_ns: k * self.period_ns,
                            });
                        }
                        match &self.workers {
                            Some(w) => {
                                let job = Job {
                                    frame: k,
                                    view,
                                    spin_ns: injected(&self.injections, spec.name(), k),
                                    result: Ok(()),
                                    start: 0,
                                    end: 0,
                                    cpu_ns: None,
                                };
                                // Cannot be full: one job per LET task is ever out.
                                let _ = w[j].0.to_worker.push(job);
                                w[j].1.unpark();
                            }
                            None => {
                                e.view = Some(view);
                                st.inline = true;
                            }
                        }
                    }
                    (_, view) => {
                        // The previous job still holds the view (or runs): a cycle slip.
                        e.view = view;
                        self.evidence.groups[j].cycle_slips += 1;
                        self.evidence.counters.cycle_slips += 1;
                        if let Some(t) = &mut self.trace {
                            t.missed(Missed {
                                group: (j + 1) as u8,
                                frame: k,
                                at_ns: k * self.period_ns,
                                kind: MissKind::CycleSlip,
                            });
                        }
                    }
                }
            }
        }
        misses
    }

    /// Runs the LET jobs released in this frame in the dispatcher's thread (cyclic mode).
    fn run_inline(&mut self, k: u64) {
        let cpu = self.config.cpu_time == CpuTime::PerTask;
        for j in 0..self.lets.len() {
            if !core::mem::take(&mut self.lets[j].inline) {
                continue;
            }
            let name = self.table.lets[j].spec.name();
            let spin = injected(&self.injections, name, k);
            let e = &mut self.table.lets[j];
            let (Some(task), Some(view)) = (e.task.as_deref_mut(), e.view.take()) else {
                continue;
            };
            let c0 = if cpu { Some(thread_cpu_ns()) } else { None };
            let start = mono_ns();
            let result = task.run(k, view);
            let mut end = mono_ns();
            if spin > 0 {
                end = spin_until(end + spin);
            }
            let cpu_ns = c0.map(|c| thread_cpu_ns().saturating_sub(c));
            let job = Job {
                frame: k,
                view,
                spin_ns: spin,
                result,
                start,
                end,
                cpu_ns,
            };
            let on_time = self.collect(j, &job);
            let st = &mut self.lets[j];
            st.outstanding = None;
            st.done = Some(Done {
                frame: k,
                ok: on_time && job.result.is_ok(),
            });
            self.table.lets[j].view = Some(job.view);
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
        if self.prewarm.is_some() {
            if self.clock.wake_early(release) {
                self.warm(k, bus);
            } else if let Some(p) = self.prewarm.as_mut() {
                p.missed += 1;
            }
        }
        let start = self.clock.wait_until(release).max(release);
        let cpu = self.config.cpu_time == CpuTime::PerTask;
        let t_start = mono_ns();
        let deadline_misses = if self.lets.is_empty() {
            0
        } else {
            self.let_boundary(k, bus)
        };
        let mut t = mono_ns();
        let mut c = if cpu { thread_cpu_ns() } else { 0 };
        let (mut ran, mut over, mut errors) = (0u32, 0u32, 0u32);
        let tracing = self
            .trace
            .as_ref()
            .is_some_and(|_| k < self.config.trace_frames);
        // After the trace's first frames, this frame's slices go to the worst-frame buffer
        // (kept if it turns out the worst so far).
        let tail = !tracing && self.worst_trace.is_some();
        if let Some(w) = self.worst_trace.as_mut() {
            w.current.clear();
        }
        if tracing {
            if let Some(tr) = &mut self.trace {
                tr.release(Release {
                    group: 0,
                    frame: k,
                    release_ns: release,
                    start_ns: t_start.saturating_sub(self.origin),
                });
            }
        }
        for i in 0..self.table.entries.len() {
            let spec = self.table.entries[i].spec;
            if !spec.released(k) {
                continue;
            }
            let spin = if self.injections.is_empty() {
                0
            } else {
                injected(&self.injections, spec.name(), k)
            };
            let result = self.table.entries[i].task.run(k, bus);
            let mut t1 = mono_ns();
            if spin > 0 {
                t1 = spin_until(t1 + spin);
            }
            let exec = t1 - t;
            let t0 = t;
            t = t1;
            let ev = &mut self.evidence;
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
            let violated = exec > budget;
            if let Err(e) = result {
                errors += 1;
                te.errors += 1;
                te.last_error = Some(e.0);
                ev.counters.task_errors += 1;
                if spec.error_policy() == OnError::SafeMode {
                    ev.counters.safe_mode_from.get_or_insert(k);
                }
            }
            if violated {
                te.budget_violations += 1;
                ev.counters.budget_violations += 1;
                over += 1;
                let task = spec.name();
                self.log
                    .throttled(k, &mut ev.counters, |suppressed| Event::Budget {
                        frame: k,
                        task,
                        exec_ns: exec,
                        budget_ns: budget,
                        suppressed,
                    });
            }
            if tracing || tail {
                let slice = Slice {
                    task: spec.name(),
                    group: 0,
                    frame: k,
                    start_ns: t0.saturating_sub(self.origin),
                    end_ns: t1.saturating_sub(self.origin),
                    outcome: if result.is_err() {
                        SliceOutcome::Error
                    } else if violated {
                        SliceOutcome::OverBudget
                    } else {
                        SliceOutcome::Ok
                    },
                };
                if tracing {
                    if let Some(tr) = &mut self.trace {
                        tr.slice(slice);
                    }
                } else if let Some(w) = self.worst_trace.as_mut() {
                    if w.current.len() < w.cap {
                        w.current.push(slice); // within capacity: no allocation
                    }
                }
            }
        }
        let ev = &mut self.evidence;
        let latency = start - release;
        let response = latency + (t - t_start);
        ev.latency.record(latency);
        ev.response.record(response);
        ev.counters.frames += 1;
        if self.worst.is_none_or(|w| response > w.response_ns) {
            self.worst = Some(WorstFrame {
                frame: k,
                release_ns: release,
                latency_ns: latency,
                response_ns: response,
            });
            if let (true, Some(w)) = (tail, self.worst_trace.as_mut()) {
                core::mem::swap(&mut w.current, &mut w.best);
                w.best_release = Some(Release {
                    group: 0,
                    frame: k,
                    release_ns: release,
                    start_ns: t_start.saturating_sub(self.origin),
                });
                w.best_span = (
                    t_start.saturating_sub(self.origin),
                    t.saturating_sub(self.origin),
                );
                w.lets.clear();
            }
        }
        if late {
            ev.counters.late += 1;
        }
        if self.workers.is_none() && !self.lets.is_empty() {
            self.run_inline(k);
        }
        let ev = &mut self.evidence;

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
            errors,
            safe_mode: ev.counters.safe_mode_from.is_some_and(|f| f <= k),
            deadline_misses,
        }
    }

    /// Runs `body` (which calls [`Self::run_frame`]) with every LET task on its own thread:
    /// SCHED_FIFO below the dispatcher by rate-monotonic rank where `preemption` asks and the
    /// OS allows (the report of each thread's set-up is returned), pinned where asked. The
    /// threads and their queues are created here, before the first frame; at the end every
    /// outstanding job is waited for and collected.
    pub fn run_preemptive<R>(
        &mut self,
        preemption: Preemption,
        body: impl FnOnce(&mut Self) -> R,
    ) -> (R, Vec<RtReport>)
    where
        B: Send,
    {
        let n = self.lets.len();
        if n == 0 {
            return (body(self), Vec::new());
        }
        let mailboxes: Vec<Arc<Mailbox<'a, B>>> = (0..n)
            .map(|_| {
                Arc::new(Mailbox {
                    to_worker: ArrayQueue::new(1),
                    to_dispatcher: ArrayQueue::new(1),
                    stop: AtomicBool::new(false),
                })
            })
            .collect();
        let tasks: Vec<&'a mut (dyn Task<B> + Send)> = self
            .table
            .lets
            .iter_mut()
            .map(|e| e.task.take().expect("LET task present between runs"))
            .collect();
        let cpu = self.config.cpu_time == CpuTime::PerTask;
        if let Some(pr) = preemption.dispatcher_priority {
            self.priorities[0] = pr;
        }
        let (out, reports, returned) = std::thread::scope(|s| {
            let (rtx, rrx) = std::sync::mpsc::channel::<RtReport>();
            let mut handles = Vec::with_capacity(n);
            for (j, task) in tasks.into_iter().enumerate() {
                let mb = Arc::clone(&mailboxes[j]);
                let rt_cfg = RtConfig {
                    fifo_priority: preemption
                        .dispatcher_priority
                        .map(|p| (p - 1 - j as i32).max(1)),
                    lock_memory: false,
                    cpu: preemption.cpu,
                };
                self.priorities[j + 1] = rt_cfg.fifo_priority.unwrap_or(0);
                let rtx = rtx.clone();
                let h = std::thread::Builder::new()
                    .name(format!("let-{j}"))
                    .spawn_scoped(s, move || {
                        let _ = rtx.send(rt::apply_quiet(&rt_cfg));
                        worker(task, &mb, cpu)
                    })
                    .expect("spawning a LET thread");
                handles.push(h);
            }
            drop(rtx);
            let reports: Vec<RtReport> = rrx.iter().take(n).collect();
            self.workers = Some(
                handles
                    .iter()
                    .zip(&mailboxes)
                    .map(|(h, m)| (Arc::clone(m), h.thread().clone()))
                    .collect(),
            );
            // Stops the workers when the body returns or unwinds (a panic in it must not
            // leave the scope waiting for threads that wait for jobs).
            let stop = StopOnDrop(
                mailboxes
                    .iter()
                    .zip(&handles)
                    .map(|(m, h)| (Arc::clone(m), h.thread().clone()))
                    .collect(),
            );
            let out = body(self);
            drop(stop);
            let returned: Vec<&'a mut (dyn Task<B> + Send)> = handles
                .into_iter()
                .map(|h| h.join().expect("a LET thread panicked"))
                .collect();
            (out, reports, returned)
        });
        // Collect what the workers finished after the last frame (their views come back).
        for (j, task) in returned.into_iter().enumerate() {
            self.table.lets[j].task = Some(task);
            while let Some(job) = mailboxes[j].to_dispatcher.pop() {
                self.collect(j, &job);
                self.lets[j].outstanding = None;
                self.table.lets[j].view = Some(job.view);
            }
        }
        self.workers = None;
        (out, reports)
    }

    /// Takes the schedule trace recorded so far (`None` unless [`Config::trace_frames`] > 0,
    /// or once taken).
    pub fn take_trace(&mut self) -> Option<Trace> {
        let t = self.trace.take()?;
        let mut groups = vec![GroupInfo {
            name: "frame (direct tasks)",
            period_frames: 1,
            priority: self.priorities.first().copied().unwrap_or(0),
            thread: "dispatcher",
        }];
        for (j, e) in self.table.lets.iter().enumerate() {
            let priority = self.priorities.get(j + 1).copied().unwrap_or(0);
            groups.push(GroupInfo {
                name: e.spec.name(),
                period_frames: e.spec.period(),
                priority,
                thread: "let",
            });
        }
        let mut parts = vec![t];
        let mut worst_frame = None;
        if let (Some(w), Some(wf)) = (self.worst_trace.as_ref(), self.worst) {
            worst_frame = Some(wf.frame);
            if wf.frame >= self.config.trace_frames {
                // The worst frame came after the first frames: its slices and release, and the
                // LET slices overlapping it that the main recorder does not hold.
                let held: Vec<(u8, u64, u64)> = parts[0]
                    .slices()
                    .iter()
                    .map(|s| (s.group, s.frame, s.start_ns))
                    .collect();
                let mut extra = TraceRecorder::new(w.best.len() + w.lets.len(), 1);
                for s in w.best.iter().chain(
                    w.lets
                        .iter()
                        .filter(|s| !held.contains(&(s.group, s.frame, s.start_ns))),
                ) {
                    extra.slice(*s);
                }
                if let Some(r) = w.best_release {
                    extra.release(r);
                }
                parts.push(extra);
            }
        }
        let mut trace = Trace::from_parts(groups, self.period_ns, parts);
        trace.worst_frame = worst_frame;
        Some(trace)
    }

    /// The frame with the largest response so far (its index, release, latency, response).
    pub fn worst_frame(&self) -> Option<WorstFrame> {
        self.worst
    }

    /// The SCHED_FIFO priorities: dispatcher, then each LET task (0 = default policy).
    pub fn priorities(&self) -> &[i32] {
        &self.priorities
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

/// Sets every worker's stop flag and wakes it, on drop.
struct StopOnDrop<'a, B: ?Sized>(Vec<(Arc<Mailbox<'a, B>>, std::thread::Thread)>);

impl<B: ?Sized> Drop for StopOnDrop<'_, B> {
    fn drop(&mut self) {
        for (m, t) in &self.0 {
            m.stop.store(true, Ordering::Release);
            t.unpark();
        }
    }
}

/// A LET thread: park until a job comes, run it on its view, send it back.
fn worker<'a, B: ?Sized>(
    task: &'a mut (dyn Task<B> + Send),
    mb: &Mailbox<'a, B>,
    cpu: bool,
) -> &'a mut (dyn Task<B> + Send) {
    loop {
        if let Some(mut job) = mb.to_worker.pop() {
            let c0 = if cpu { Some(thread_cpu_ns()) } else { None };
            job.start = mono_ns();
            job.result = task.run(job.frame, job.view);
            let mut end = mono_ns();
            if job.spin_ns > 0 {
                end = spin_until(end + job.spin_ns);
            }
            job.end = end;
            job.cpu_ns = c0.map(|c| thread_cpu_ns().saturating_sub(c));
            // Cannot be full: the dispatcher sends one job at a time.
            let _ = mb.to_dispatcher.push(job);
        } else if mb.stop.load(Ordering::Acquire) {
            return task;
        } else {
            std::thread::park();
        }
    }
}
