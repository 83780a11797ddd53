//! `dfac timing`: the flight software on the rate-monotonic executive with the wall clock.
//!
//! The executive ([`dfac_executive`]) runs `--frames` frames at `--period-ms` on
//! `CLOCK_MONOTONIC` (absolute `clock_nanosleep` releases), optionally at SCHED_FIFO
//! `--priority`, pinned to `--cpu`, with `--mlock`. Two task sets:
//!
//! * `dfac` (default): the DFAC flight software, driven by a sensor stream recorded before the
//!   timed run from an in-process lockstep run of the fine model closed by the DFAC (default
//!   scenario). The `Dfac` API has a single `step`, so it is one task at period 1; `health`
//!   (period 10) checks the command of the frame, and `telemetry` (period 10) sends a compact
//!   record through a bounded queue to a logger thread. Because the DFAC is deterministic, the
//!   commands of the timed run must equal those of the recording frame for frame (until a
//!   skipped frame, if any, changes its input sequence); the report says whether they did.
//! * `synthetic`: six tasks burning fixed numbers of iterations of an integer recurrence,
//!   calibrated at start-up to about 5..50 us, at periods 1, 1, 2, 2, 4, 4 frames.
//!
//! The real-time loop allocates nothing: the executive's evidence buffers, the recorded stream,
//! the command and latency buffers and the queues are all sized before the first frame; the
//! tasks only index and copy. Everything else (recording, calibration, analysis, files) happens
//! before or after, at the default scheduling policy.
//!
//! Results folder (default `runs/timing-<UTC time>`): `timing.json` (the executive's
//! [`TimingReport`] with the real-time set-up, the arguments, the machine), `timing.md` (the
//! tables of [`dfac_executive::markdown::timing_section`]), `release_latency.svg` and `release_latency.csv` (a 1 us bin
//! histogram of the release latency; bins are truncated to whole microseconds as cyclictest
//! does), `release_latency_frames.csv` (every scheduled release's latency in ns, in release
//! order, for exact pooled quantiles; a release skipped by the overrun policy is counted at its
//! lateness, see [`ExactLatency`]), `telemetry.csv` (the records
//! of the `telemetry` task) and `events.log` (the executive's overrun and budget events).

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context};
use serde::Serialize;

use dfac_executive::rt::{self, RtConfig, RtOutcome, RtReport};
use dfac_executive::telemetry::{self, TelemetryRx};
use dfac_executive::{
    Config, CpuTime, Executive, FramePeriod, Monotonic, OverrunPolicy, Preemption, Task, TaskError,
    TaskSpec, TaskTable, TimingReport,
};
use dfac_ipc::{CommandFrame, SensorFrame};

use crate::report::svg::{MaskShape, Plot, Scale, Series};
use crate::scenario::Scenario;

/// Capacity of every task table built here.
const CAPACITY: usize = crate::flight::CAPACITY;
/// Longest sensor stream recorded; longer runs replay it cyclically (~37 MB of frames).
const RECORD_CAP: usize = 200_000;
/// Capacity of the telemetry record queue.
const TM_QUEUE: usize = 4096;
/// Frames of the schedule kept for the trace and the Gantt chart.
const TRACE_FRAMES: u64 = 200;

/// Which task set the executive runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskSet {
    /// The DFAC flight software on a recorded sensor stream, with health and telemetry tasks.
    Dfac,
    /// Six CPU-burning tasks at periods 1, 1, 2, 2, 4, 4 frames.
    Synthetic,
}

/// `dfac timing` arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct TimingArgs {
    /// Frames (releases) to run.
    #[arg(long, value_name = "N", default_value_t = 600)]
    pub frames: u64,
    /// Base frame period, ms (100 is the flight frame; 1 for jitter studies).
    #[arg(long, value_name = "MS", default_value_t = 100.0)]
    pub period_ms: f64,
    /// Run the executive thread at SCHED_FIFO with this priority (1..=99).
    #[arg(long, value_name = "P")]
    pub priority: Option<i32>,
    /// Pin the executive thread to this CPU.
    #[arg(long, value_name = "C")]
    pub cpu: Option<usize>,
    /// Lock all memory (mlockall current and future).
    #[arg(long)]
    pub mlock: bool,
    /// Hold /dev/cpu_dma_latency at this many us during the run, as cyclictest does (it
    /// writes 0 unless given --laptop): it keeps the CPUs out of deep idle states. Negative:
    /// leave it alone.
    #[arg(
        long,
        value_name = "US",
        default_value_t = 0,
        allow_negative_numbers = true
    )]
    pub cpu_dma_latency: i32,
    /// Task set.
    #[arg(long, value_enum, default_value_t = TaskSet::Dfac)]
    pub tasks: TaskSet,
    /// Results folder (default: `runs/timing-<UTC time>`).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print only the results folder.
    #[arg(long, short)]
    pub quiet: bool,
    /// Write the schedule of the first 200 frames as a Chrome/Perfetto trace-event JSON file
    /// (open it in ui.perfetto.dev or chrome://tracing); `schedule.svg` beside `timing.md`
    /// is written either way.
    #[arg(long, value_name = "FILE")]
    pub trace: Option<PathBuf>,
    /// Inject an overrun: task TASK busy-waits MS more milliseconds on the wall clock, in
    /// every release or only in the release of frame FRAME (repeatable, at most four).
    #[arg(long, value_name = "TASK:MS[@FRAME]", value_parser = crate::flight::parse_overrun)]
    pub overrun: Vec<crate::flight::Overrun>,
    /// Run the LET tasks inline after the 10 Hz chain (the cyclic mode, as on a target
    /// without threads) instead of on their own preemptible threads.
    #[arg(long)]
    pub cyclic: bool,
}

/// The arguments as recorded in `timing.json`.
#[derive(Clone, Debug, Serialize)]
pub struct ArgsRecord {
    /// Frames requested.
    pub frames: u64,
    /// Period, ms.
    pub period_ms: f64,
    /// SCHED_FIFO priority requested.
    pub priority: Option<i32>,
    /// CPU requested.
    pub cpu: Option<usize>,
    /// mlockall requested.
    pub mlock: bool,
    /// /dev/cpu_dma_latency requested, us (negative: not touched).
    pub cpu_dma_latency: i32,
    /// Task set.
    pub tasks: TaskSet,
    /// Results folder.
    pub out: String,
}

/// The machine, as far as timing depends on it.
#[derive(Clone, Debug, Serialize)]
pub struct Machine {
    /// `uname -r` (from /proc/sys/kernel/osrelease).
    pub kernel: String,
    /// The first `model name` of /proc/cpuinfo.
    pub cpu_model: String,
    /// CPUs available to this process.
    pub nproc: usize,
    /// Preemption model, from /sys/kernel/realtime and /proc/sys/kernel/version.
    pub preempt: String,
}

/// Exact quantiles of the release latency over every scheduled release of the run (ns).
///
/// A frame that runs contributes its release latency (actual start - scheduled release). A
/// release that the `Skip` overrun policy dropped (the executive was still busy with an earlier
/// frame when it fell due) is not left out: it contributes its real lateness, the time the
/// executive could first have started it (the end of the overrunning frame, its release +
/// response) minus its own scheduled release. So every one of the `--frames` scheduled releases
/// is one sample (`scripts/jitter-vs-cyclictest.sh` counts the releases cyclictest skips after
/// a late wake-up the same way).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct ExactLatency {
    /// Samples: scheduled releases, run or skipped (`--frames`).
    pub count: usize,
    /// Of `count`, the releases skipped by the overrun policy, counted at their lateness.
    pub skipped_counted: u64,
    /// Minimum.
    pub min_ns: u64,
    /// Median (nearest rank).
    pub p50_ns: u64,
    /// 99th percentile (nearest rank).
    pub p99_ns: u64,
    /// 99.9th percentile (nearest rank).
    pub p999_ns: u64,
    /// Maximum.
    pub max_ns: u64,
    /// Mean.
    pub mean_ns: f64,
}

/// The DFAC replay check: the timed run's commands against the lockstep recording.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Replay {
    /// Frames of the recorded stream.
    pub recorded_frames: usize,
    /// Wall time of the recording (plant + DFAC in lockstep), s.
    pub recording_s: f64,
    /// Frames whose command was compared (run, within the recording, before any skip).
    pub compared: u64,
    /// Every compared command was bit-identical to the recording's.
    pub identical: bool,
    /// First frame whose command differed.
    pub first_mismatch: Option<u64>,
    /// Frames whose command failed the `health` task's checks (stale or non-finite).
    pub health_bad_commands: u64,
    /// OR of the health flags the DFAC raised in the frames the `health` task saw.
    pub health_flags_seen: u32,
}

/// The synthetic task set's calibration.
#[derive(Clone, Debug, Serialize)]
pub struct Calibration {
    /// Measured cost of one burn iteration, ns.
    pub ns_per_iteration: f64,
    /// Per task: name, period in frames, target us, iterations.
    pub tasks: Vec<(String, u32, f64, u64)>,
}

/// Telemetry out of the real-time thread.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct TelemetryStats {
    /// Records the `telemetry` task sent.
    pub records_sent: u64,
    /// Records dropped because the queue was full.
    pub records_dropped: u64,
    /// Records the logger wrote.
    pub records_logged: u64,
    /// Executive events (overrun, budget) the logger received.
    pub executive_events: u64,
}

/// Everything `timing.json` holds.
#[derive(Clone, Debug, Serialize)]
pub struct TimingFile {
    /// The command line.
    pub command: String,
    /// The arguments.
    pub args: ArgsRecord,
    /// The machine.
    pub machine: Machine,
    /// Exact release-latency quantiles (the report's are HdrHistogram, 3 digits).
    pub release_latency_exact: ExactLatency,
    /// DFAC replay check (task set `dfac`).
    pub replay: Option<Replay>,
    /// Calibration (task set `synthetic`).
    pub calibration: Option<Calibration>,
    /// Telemetry counters.
    pub telemetry: TelemetryStats,
    /// Wall time of the timed run, s.
    pub wall_s: f64,
    /// What became of the /dev/cpu_dma_latency request.
    pub cpu_dma_latency: RtOutcome,
    /// The executive's report, with `rt` set.
    pub report: TimingReport,
}

/// A compact telemetry record (Copy, fixed size).
#[derive(Clone, Copy, Debug, Default)]
struct TmRecord {
    frame: u64,
    sim_time: f64,
    ita_thrust: f64,
    mta_total: f64,
    mode: u32,
    health: u32,
}

// ---------------------------------------------------------------------------------------------
// DFAC task set.

/// Feeds the recorded sensor frames, restamped to the executive's frame (the recording is
/// replayed cyclically when the run is longer: the DFAC's time base must stay continuous).
struct FeedTask<'s> {
    sensors: &'s [SensorFrame],
}

impl Task<dfac_tasks::Bus> for FeedTask<'_> {
    #[inline]
    fn run(&mut self, frame: u64, bus: &mut dfac_tasks::Bus) -> Result<(), TaskError> {
        let n = self.sensors.len() as u64;
        let mut s = self.sensors[(frame % n) as usize];
        let shift = (frame - frame % n) as f64 * dfac_ipc::FRAME_PERIOD_S;
        s.frame = frame;
        s.time += shift;
        s.gps_time += shift;
        bus.sensors = s;
        Ok(())
    }
}

/// Keeps the command of each recorded frame, as the timed run computed it.
struct CaptureTask<'s> {
    commands: &'s mut [CommandFrame],
}

impl Task<dfac_tasks::Bus> for CaptureTask<'_> {
    #[inline]
    fn run(&mut self, frame: u64, bus: &mut dfac_tasks::Bus) -> Result<(), TaskError> {
        if let Some(c) = self.commands.get_mut(frame as usize) {
            *c = bus.command;
        }
        Ok(())
    }
}

struct HealthTask {
    bad: u64,
    seen: u32,
}

impl Task<dfac_tasks::Bus> for HealthTask {
    #[inline]
    fn run(&mut self, frame: u64, bus: &mut dfac_tasks::Bus) -> Result<(), TaskError> {
        let c = &bus.command;
        // The command must answer this frame's sensor frame and be finite.
        let finite = c.ita_thrust.is_finite() && c.mta_thrust.iter().all(|m| m.is_finite());
        if c.frame != frame || !finite {
            self.bad += 1;
        }
        self.seen |= c.health;
        Ok(())
    }
}

struct TelemetryTask {
    tx: SyncSender<TmRecord>,
    sent: u64,
    dropped: u64,
}

impl Task<dfac_tasks::Bus> for TelemetryTask {
    #[inline]
    fn run(&mut self, frame: u64, bus: &mut dfac_tasks::Bus) -> Result<(), TaskError> {
        let c = &bus.command;
        let rec = TmRecord {
            frame,
            sim_time: c.time,
            ita_thrust: c.ita_thrust,
            mta_total: c.mta_thrust.iter().sum(),
            mode: c.mode,
            health: c.health,
        };
        match self.tx.try_send(rec) {
            Ok(()) => self.sent += 1,
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => self.dropped += 1,
        }
        Ok(())
    }
}

/// Records `n` sensor frames (and the DFAC's commands) of a lockstep closed-loop run.
fn record(n: usize) -> anyhow::Result<(Vec<SensorFrame>, Vec<CommandFrame>)> {
    let scn = Scenario::default_scenario();
    let mut plant =
        dfac_sim::Plant::new(&scn.plant, scn.run.seed).context("building the fine model")?;
    let cfg = scn.dfac_config().context("configuring the DFAC")?;
    let mut tasks =
        dfac_tasks::DfacTasks::new(&cfg).map_err(|e| anyhow!("building the DFAC: {e}"))?;
    let mut view = dfac_tasks::Bus::default();
    let mut wired = crate::flight::wire(&mut tasks);
    let mut exec = crate::flight::lockstep(crate::flight::table(&mut wired, &mut view)?);
    let mut bus = dfac_tasks::Bus::default();
    let mut sensors = Vec::with_capacity(n);
    let mut commands = Vec::with_capacity(n);
    let (mut s, _) = plant.initial();
    for i in 0..n {
        sensors.push(s);
        let cmd = crate::flight::step(&mut exec, &mut bus, &s);
        commands.push(cmd);
        if i + 1 < n {
            s = plant.step(&cmd).0;
        }
    }
    Ok((sensors, commands))
}

// ---------------------------------------------------------------------------------------------
// Synthetic task set.

/// Names, periods (frames) and target execution times (us) of the synthetic set.
const SYNTHETIC: [(&str, u32, f64); 6] = [
    ("syn1", 1, 5.0),
    ("syn2", 1, 10.0),
    ("syn3", 2, 20.0),
    ("syn4", 2, 15.0),
    ("syn5", 4, 50.0),
    ("syn6", 4, 30.0),
];

/// A fixed number of iterations of a 64-bit LCG: deterministic work, no memory traffic.
#[inline(never)]
fn burn(iterations: u64, seed: u64) -> u64 {
    let mut x = seed;
    for _ in 0..iterations {
        x = x
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        x = std::hint::black_box(x);
    }
    x
}

struct Burner {
    iterations: u64,
    sink: u64,
}

impl Task<u64> for Burner {
    #[inline]
    fn run(&mut self, frame: u64, bus: &mut u64) -> Result<(), TaskError> {
        self.sink = burn(self.iterations, self.sink ^ frame);
        *bus ^= self.sink;
        Ok(())
    }
}

/// ns per burn iteration: the fastest of several timed batches.
fn calibrate() -> f64 {
    let n = 200_000;
    let mut best = f64::INFINITY;
    let mut sink = 0u64;
    for _ in 0..15 {
        let t = Instant::now();
        sink ^= burn(n, sink);
        best = best.min(t.elapsed().as_nanos() as f64 / n as f64);
    }
    std::hint::black_box(sink);
    best.max(0.01)
}

// ---------------------------------------------------------------------------------------------
// The run.

struct Timed {
    trace: Option<dfac_executive::trace::Trace>,
    report: TimingReport,
    /// One release latency per scheduled release, in release order (see [`ExactLatency`]).
    latencies: Vec<u64>,
    /// Of `latencies`, the releases skipped by the overrun policy.
    skipped_counted: u64,
    wall_s: f64,
    events: u64,
    records: u64,
    dma: RtOutcome,
}

/// What the logger thread writes: the executive's events, and the telemetry records with
/// their queue (task set `dfac`).
struct LogFiles {
    events: PathBuf,
    telemetry: Option<(PathBuf, Receiver<TmRecord>)>,
}

/// Writes `us` (a binary i32) to /dev/cpu_dma_latency and keeps the file open: the PM QoS
/// request lasts as long as the descriptor (what cyclictest does).
fn hold_cpu_dma_latency(us: i32) -> (Option<std::fs::File>, RtOutcome) {
    if us < 0 {
        return (None, RtOutcome::NotRequested);
    }
    let refused = |e: std::io::Error| RtOutcome::Refused {
        errno: e.raw_os_error().unwrap_or(0),
        reason: e.to_string(),
    };
    match std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")
    {
        Ok(mut f) => match f.write_all(&us.to_ne_bytes()) {
            Ok(()) => (Some(f), RtOutcome::Applied),
            Err(e) => (None, refused(e)),
        },
        Err(e) => (None, refused(e)),
    }
}

/// Runs the executive for `frames` releases on the wall clock; returns its report.
#[allow(clippy::too_many_arguments)]
fn drive<B: Send>(
    table: TaskTable<'_, B, CAPACITY>,
    frames: u64,
    period: Duration,
    rt_config: &RtConfig,
    bus: &mut B,
    logs: LogFiles,
    dma_latency_us: i32,
    overruns: &[crate::flight::Overrun],
    cyclic: bool,
) -> anyhow::Result<(Timed, RtReport)> {
    let samples = usize::try_from(frames)
        .unwrap_or(usize::MAX)
        .clamp(1024, 1 << 20);
    let config = Config {
        period: FramePeriod::new(period).map_err(|e| anyhow!("{e}"))?,
        overrun: OverrunPolicy::Skip,
        cpu_time: CpuTime::PerTask,
        samples_per_task: samples,
        trace_frames: TRACE_FRAMES,
        chain_deadline: Some(period.mul_f64(crate::flight::CHAIN_DEADLINE_FRACTION)),
        ..Config::default()
    };
    // The logger thread is started before the real-time set-up so that it keeps the default
    // policy and affinity (threads inherit both from their creator).
    let (tx, rx) = telemetry::channel(1024);
    let stop = Arc::new(AtomicBool::new(false));
    let logger = spawn_logger(rx, logs, stop.clone())?;
    // One sample per scheduled release (frames 0..frames, run or skipped): sized here, so the
    // loop below never allocates.
    let mut latencies: Vec<u64> = Vec::with_capacity(usize::try_from(frames)? + 1);
    let mut skipped_counted = 0u64;
    let period_ns = u64::try_from(period.as_nanos()).unwrap_or(u64::MAX).max(1);
    let (_dma_hold, dma) = hold_cpu_dma_latency(dma_latency_us);
    if let RtOutcome::Refused { reason, .. } = &dma {
        eprintln!("dfac timing: /dev/cpu_dma_latency {dma_latency_us} us refused: {reason}; CPUs may enter deep idle states");
    }
    let mut exec = Executive::new(table, Monotonic::new(), config).with_telemetry(tx);
    for o in overruns {
        exec.inject(&o.task, Duration::from_secs_f64(o.ms * 1e-3), o.frame)
            .map_err(|e| anyhow!("--overrun {}: {e}", o.task))?;
    }
    let rt_report = rt::apply(rt_config);
    let t = Instant::now();
    let preemption = Preemption {
        dispatcher_priority: rt_config.fifo_priority,
        cpu: rt_config.cpu,
    };
    let mut body = |exec: &mut Executive<'_, B, Monotonic, CAPACITY>| {
        exec.start();
        while exec.next_frame() < frames {
            let o = exec.run_frame(bus);
            if latencies.len() < latencies.capacity() {
                latencies.push(o.latency_ns()); // within capacity: no allocation
            }
            // The releases the Skip policy dropped after this frame (those that fell due while
            // it ran), within the run: each is late by the time from its scheduled release to
            // the end of this frame, the earliest the executive could have started it. (Zero
            // if it fell due between the end of the last task and the executive's own overrun
            // check.)
            let end = o.release_ns + o.response_ns;
            let last = (o.frame + o.skipped_after).min(frames - 1);
            for j in o.frame + 1..=last {
                if latencies.len() < latencies.capacity() {
                    latencies.push(end.saturating_sub(j * period_ns)); // no allocation
                    skipped_counted += 1;
                }
            }
        }
    };
    let let_rt = if cyclic {
        body(&mut exec);
        Vec::new()
    } else {
        exec.run_preemptive(preemption, body).1
    };
    let wall_s = t.elapsed().as_secs_f64();
    for r in &let_rt {
        for line in r.refusals() {
            eprintln!("executive (LET thread): {line}");
        }
    }
    drop(_dma_hold);
    if rt_config.fifo_priority.is_some() {
        rt::reset_policy();
    }
    stop.store(true, Ordering::Release);
    let (events, records) = logger
        .join()
        .map_err(|_| anyhow!("logger thread panicked"))??;
    let min_releases = exec
        .evidence()
        .tasks
        .iter()
        .map(|t| t.samples.total())
        .min()
        .unwrap_or(0);
    let block = usize::try_from(min_releases / 20)
        .unwrap_or(100)
        .clamp(1, 100);
    let mut report = exec.report(block);
    report.rt = Some(rt_report.clone());
    let trace = exec.take_trace();
    Ok((
        Timed {
            report,
            latencies,
            skipped_counted,
            wall_s,
            events,
            records,
            dma,
            trace,
        },
        rt_report,
    ))
}

impl TimingArgs {
    /// Refuse arguments the run cannot use (bad input, before anything runs).
    pub fn validate(&self) -> anyhow::Result<()> {
        if self.frames == 0 {
            bail!("--frames must be >= 1");
        }
        if !(self.period_ms.is_finite() && self.period_ms >= 0.01 && self.period_ms <= 60_000.0) {
            bail!("--period-ms = {}: must be in [0.01, 60000]", self.period_ms);
        }
        if let Some(p) = self.priority {
            if !(1..=99).contains(&p) {
                bail!("--priority = {p}: must be in [1, 99]");
            }
        }
        Ok(())
    }
}

/// `dfac timing`: validate, run, write the results folder.
pub fn run(args: &TimingArgs) -> anyhow::Result<()> {
    args.validate()?;
    let period = Duration::from_nanos((args.period_ms * 1e6).round() as u64);
    let out = args.out.clone().unwrap_or_else(default_out_dir);
    std::fs::create_dir_all(&out)
        .with_context(|| format!("creating results folder {}", out.display()))?;
    let rt_config = RtConfig {
        fifo_priority: args.priority,
        lock_memory: args.mlock,
        cpu: args.cpu,
    };
    let events_path = out.join("events.log");

    let (timed, rt_report, replay, calibration, tm) = match args.tasks {
        TaskSet::Dfac => {
            let n = usize::try_from(args.frames)?.min(RECORD_CAP);
            let t = Instant::now();
            let (sensors, recorded) = record(n)?;
            let recording_s = t.elapsed().as_secs_f64();
            let scn = Scenario::default_scenario();
            let cfg = scn.dfac_config().context("configuring the DFAC")?;
            let mut tasks =
                dfac_tasks::DfacTasks::new(&cfg).map_err(|e| anyhow!("building the DFAC: {e}"))?;
            let sentinel = CommandFrame {
                frame: u64::MAX,
                ..CommandFrame::default()
            };
            let mut commands = vec![sentinel; n];
            let (tm_tx, tm_rx) = mpsc::sync_channel::<TmRecord>(TM_QUEUE);
            let mut feed = FeedTask { sensors: &sensors };
            let mut capture = CaptureTask {
                commands: &mut commands,
            };
            let mut health = HealthTask { bad: 0, seen: 0 };
            let mut tm_task = TelemetryTask {
                tx: tm_tx,
                sent: 0,
                dropped: 0,
            };
            let frac = |f: f64| period.mul_f64(f);
            let mut view = dfac_tasks::Bus::default();
            let mut wired = crate::flight::wire(&mut tasks);
            let builder = TaskTable::<dfac_tasks::Bus, CAPACITY>::builder().task(
                TaskSpec::new("sensor_input", 1).budget(frac(0.01)),
                &mut feed,
            );
            let table = crate::flight::declare(builder, &mut wired, &mut view)
                .task(TaskSpec::new("capture", 1).budget(frac(0.01)), &mut capture)
                .task(TaskSpec::new("health", 10).budget(frac(0.02)), &mut health)
                .task(
                    TaskSpec::new("telemetry", 10).budget(frac(0.02)),
                    &mut tm_task,
                )
                .build()?;
            let mut bus = dfac_tasks::Bus::default();
            let (timed, rt_report) = drive(
                table,
                args.frames,
                period,
                &rt_config,
                &mut bus,
                LogFiles {
                    events: events_path,
                    telemetry: Some((out.join("telemetry.csv"), tm_rx)),
                },
                args.cpu_dma_latency,
                &args.overrun,
                args.cyclic,
            )?;
            drop(wired);
            let TelemetryTask { sent, dropped, .. } = tm_task;
            let mut compared = 0;
            let mut first_mismatch = None;
            for (k, (got, want)) in commands.iter().zip(&recorded).enumerate() {
                if got.frame == u64::MAX {
                    break; // not run (skipped): the DFAC's input sequence differs from here
                }
                compared += 1;
                if got != want {
                    first_mismatch = Some(k as u64);
                    break;
                }
            }
            let replay = Replay {
                recorded_frames: n,
                recording_s,
                compared,
                identical: first_mismatch.is_none(),
                first_mismatch,
                health_bad_commands: health.bad,
                health_flags_seen: health.seen,
            };
            let tm = TelemetryStats {
                records_sent: sent,
                records_dropped: dropped,
                records_logged: timed.records,
                executive_events: timed.events,
            };
            (timed, rt_report, Some(replay), None, tm)
        }
        TaskSet::Synthetic => {
            let ns_per_iteration = calibrate();
            let mut burners: Vec<Burner> = SYNTHETIC
                .iter()
                .map(|&(_, _, us)| Burner {
                    iterations: (us * 1e3 / ns_per_iteration).round().max(1.0) as u64,
                    sink: 1,
                })
                .collect();
            let calibration = Calibration {
                ns_per_iteration,
                tasks: SYNTHETIC
                    .iter()
                    .zip(&burners)
                    .map(|(&(name, p, us), b)| (name.to_string(), p, us, b.iterations))
                    .collect(),
            };
            let mut builder = TaskTable::<u64, CAPACITY>::builder();
            for (&(name, p, us), b) in SYNTHETIC.iter().zip(burners.iter_mut()) {
                let spec = TaskSpec::new(name, p).budget(Duration::from_nanos((us * 2e3) as u64));
                builder = builder.task(spec, b);
            }
            let table = builder.build()?;
            let mut bus = 0u64;
            let (timed, rt_report) = drive(
                table,
                args.frames,
                period,
                &rt_config,
                &mut bus,
                LogFiles {
                    events: events_path,
                    telemetry: None,
                },
                args.cpu_dma_latency,
                &args.overrun,
                args.cyclic,
            )?;
            std::hint::black_box(bus);
            let tm = TelemetryStats {
                executive_events: timed.events,
                ..TelemetryStats::default()
            };
            (timed, rt_report, None, Some(calibration), tm)
        }
    };

    let file = TimingFile {
        command: std::env::args().collect::<Vec<_>>().join(" "),
        args: ArgsRecord {
            frames: args.frames,
            period_ms: args.period_ms,
            priority: args.priority,
            cpu: args.cpu,
            mlock: args.mlock,
            cpu_dma_latency: args.cpu_dma_latency,
            tasks: args.tasks,
            out: out.display().to_string(),
        },
        machine: machine(),
        release_latency_exact: ExactLatency {
            skipped_counted: timed.skipped_counted,
            ..exact(&timed.latencies)
        },
        replay,
        calibration,
        telemetry: tm,
        wall_s: timed.wall_s,
        cpu_dma_latency: timed.dma.clone(),
        report: timed.report,
    };
    if let Some(trace) = &timed.trace {
        crate::results::write(&out.join("schedule.svg"), trace.to_gantt_svg(20))
            .context("writing schedule.svg")?;
        if let Some(path) = &args.trace {
            let f = crate::results::create_file(path)
                .with_context(|| format!("creating {}", path.display()))?;
            trace
                .write_perfetto_json(std::io::BufWriter::new(f))
                .with_context(|| format!("writing {}", path.display()))?;
        }
    }
    let json = serde_json::to_string_pretty(&file).context("serialising timing.json")?;
    crate::results::write(&out.join("timing.json"), json + "\n").context("writing timing.json")?;
    crate::results::write(&out.join("timing.md"), markdown(&file)).context("writing timing.md")?;
    write_histogram(&out, &timed.latencies, &file.report)?;

    // A full disk or a closed pipe on stdout is an error, not a panic.
    use std::io::Write as _;
    let mut o = std::io::stdout().lock();
    if args.quiet {
        writeln!(o, "{}", out.display())
    } else {
        write!(o, "{}", summary(&file, &rt_report))
            .and_then(|()| writeln!(o, "  results in {}", out.display()))
    }
    .and_then(|()| o.flush())
    .context("writing to stdout")
}

/// One logger thread for both queues (the executive's events and the telemetry records),
/// polling every 10 ms so that it wakes rarely and the real-time sender never has to wake it.
/// Returns (events, records) written.
fn spawn_logger(
    events: TelemetryRx,
    files: LogFiles,
    stop: Arc<AtomicBool>,
) -> anyhow::Result<std::thread::JoinHandle<anyhow::Result<(u64, u64)>>> {
    let create = |p: &Path| {
        crate::results::create_file(p)
            .map(std::io::BufWriter::new)
            .with_context(|| format!("creating {}", p.display()))
    };
    let mut ev_w = create(&files.events)?;
    let (mut tm_w, records) = match files.telemetry {
        Some((p, rx)) => (Some(create(&p)?), Some(rx)),
        None => (None, None),
    };
    std::thread::Builder::new()
        .name("timing-logger".into())
        .spawn(move || {
            if let Some(w) = tm_w.as_mut() {
                writeln!(w, "frame,sim_time_s,ita_thrust_mN,mta_total_mN,mode,health")?;
            }
            let (mut n_ev, mut n_tm) = (0u64, 0u64);
            loop {
                let stopping = stop.load(Ordering::Acquire);
                while let Some(e) = events.try_recv() {
                    writeln!(ev_w, "{e}")?;
                    n_ev += 1;
                }
                if let (Some(rx), Some(w)) = (records.as_ref(), tm_w.as_mut()) {
                    while let Ok(r) = rx.try_recv() {
                        writeln!(
                            w,
                            "{},{:.1},{:.6},{:.6},{},{:#x}",
                            r.frame,
                            r.sim_time,
                            r.ita_thrust * 1e3,
                            r.mta_total * 1e3,
                            r.mode,
                            r.health
                        )?;
                        n_tm += 1;
                    }
                }
                if stopping {
                    break;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            ev_w.flush()?;
            if let Some(w) = tm_w.as_mut() {
                w.flush()?;
            }
            Ok((n_ev, n_tm))
        })
        .context("spawning the logger thread")
}

// ---------------------------------------------------------------------------------------------
// Results.

fn exact(lat: &[u64]) -> ExactLatency {
    if lat.is_empty() {
        return ExactLatency::default();
    }
    let mut s = lat.to_vec();
    s.sort_unstable();
    let q = |p: f64| s[((p * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1];
    ExactLatency {
        count: s.len(),
        skipped_counted: 0,
        min_ns: s[0],
        p50_ns: q(0.5),
        p99_ns: q(0.99),
        p999_ns: q(0.999),
        max_ns: s[s.len() - 1],
        mean_ns: s.iter().map(|&v| v as f64).sum::<f64>() / s.len() as f64,
    }
}

/// 1 us bins, truncated as cyclictest's histogram: bin i counts latencies in [i, i+1) us.
fn bins(lat: &[u64]) -> Vec<u64> {
    let max = lat.iter().copied().max().unwrap_or(0) / 1000;
    let mut b = vec![0u64; max as usize + 1];
    for &v in lat {
        b[(v / 1000) as usize] += 1;
    }
    b
}

fn write_histogram(out: &Path, lat: &[u64], report: &TimingReport) -> anyhow::Result<()> {
    let b = bins(lat);
    let mut csv = String::from("bin_lo_us,bin_hi_us,count\n");
    for (i, c) in b.iter().enumerate() {
        let _ = writeln!(csv, "{},{},{}", i, i + 1, c);
    }
    crate::results::write(&out.join("release_latency.csv"), csv)
        .context("writing release_latency.csv")?;
    let mut raw = String::with_capacity(lat.len() * 8 + 16);
    raw.push_str("latency_ns\n");
    for v in lat {
        let _ = writeln!(raw, "{v}");
    }
    crate::results::write(&out.join("release_latency_frames.csv"), raw)
        .context("writing release_latency_frames.csv")?;
    // One bar per non-empty bin, from a base of 0.5 (a log axis cannot show zero); a NaN
    // point lifts the pen between bars.
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for (i, &c) in b.iter().enumerate().filter(|(_, &c)| c > 0) {
        let (lo, hi, c) = (i as f64, (i + 1) as f64, c as f64);
        xs.extend([lo, lo, hi, hi, hi]);
        ys.extend([0.5, c, c, 0.5, f64::NAN]);
    }
    let peak = b.iter().copied().max().unwrap_or(1).max(1) as f64;
    let r = &report.release_latency;
    let us = |ns: u64| ns as f64 / 1e3;
    let marker =
        |name: String, x: f64, shape| Series::mask(name, vec![x, x], vec![1.0, peak], shape);
    let plot = Plot::new(
        format!(
            "Release latency, {} frames at {} ms",
            lat.len(),
            report.frame_period_ns as f64 / 1e6
        ),
        "release latency (actual start - scheduled release), us (1 us bins)",
        "frames per bin",
    )
    .scales(Scale::Linear, Scale::Log10)
    .with_series(Series::line("release latency", xs, ys))
    .with_series(marker(
        format!("median {:.1} us", us(r.p50_ns)),
        us(r.p50_ns),
        MaskShape::Piecewise,
    ))
    .with_series(marker(
        format!("p99 {:.1} us", us(r.p99_ns)),
        us(r.p99_ns),
        MaskShape::Piecewise,
    ));
    plot.save(out.join("release_latency.svg"), crate::report::write_file)
        .context("writing release_latency.svg")
}

fn machine() -> Machine {
    let read = |p: &str| std::fs::read_to_string(p).unwrap_or_default();
    let kernel = read("/proc/sys/kernel/osrelease").trim().to_string();
    let cpu_model = read("/proc/cpuinfo")
        .lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split_once(':'))
        .map(|(_, v)| v.trim().to_string())
        .unwrap_or_else(|| "unknown".into());
    let version = read("/proc/sys/kernel/version");
    let rt = read("/sys/kernel/realtime").trim() == "1" || version.contains("PREEMPT_RT");
    let preempt = if rt {
        "PREEMPT_RT"
    } else if version.contains("PREEMPT_DYNAMIC") {
        "PREEMPT_DYNAMIC (not PREEMPT_RT)"
    } else if version.contains("PREEMPT") {
        "PREEMPT (not PREEMPT_RT)"
    } else {
        "not PREEMPT_RT"
    }
    .to_string();
    Machine {
        kernel,
        cpu_model,
        nproc: std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
        preempt,
    }
}

use dfac_executive::markdown::{outcome, timing_section, us};

fn markdown(f: &TimingFile) -> String {
    let mut s = String::new();
    let m = &f.machine;
    let _ = writeln!(s, "# dfac timing\n");
    let _ = writeln!(s, "`{}`\n", f.command);
    let _ = writeln!(
        s,
        "Machine: {} CPU(s), {}, kernel {} ({}). Task set `{:?}`, {} frames at {} ms, {:.1} s wall.\n",
        m.nproc,
        m.cpu_model,
        m.kernel,
        m.preempt,
        f.args.tasks,
        f.args.frames,
        f.args.period_ms,
        f.wall_s
    );
    let e = &f.release_latency_exact;
    let _ = writeln!(
        s,
        "Release latency, exact over {} scheduled releases (us): min {}, p50 {}, p99 {}, p99.9 \
         {}, max {}, mean {:.2}. Histogram: `release_latency.svg` / `.csv`. The schedule \
         of the first 20 frames: `schedule.svg` (one lane per rate group; `--trace FILE` writes \
         the first 200 for ui.perfetto.dev).\n\n\
         Every scheduled release is one sample: {} frames ran (actual start - scheduled \
         release) and {} releases were skipped by the overrun policy, each counted at its \
         lateness, the end of the overrunning frame (its release + response) minus the skipped \
         release's scheduled time. The executive's release-latency row below counts the frames \
         that ran only.\n",
        e.count,
        us(e.min_ns),
        us(e.p50_ns),
        us(e.p99_ns),
        us(e.p999_ns),
        us(e.max_ns),
        e.mean_ns / 1e3,
        (e.count as u64).saturating_sub(e.skipped_counted),
        e.skipped_counted
    );
    let _ = writeln!(
        s,
        "/dev/cpu_dma_latency {} us: {}.\n",
        f.args.cpu_dma_latency,
        outcome(&f.cpu_dma_latency)
    );
    if let Some(r) = &f.replay {
        let _ = writeln!(
            s,
            "DFAC replay: {} recorded frames (lockstep plant + DFAC, {:.2} s); {} commands \
             compared, {}; health task: {} bad commands, DFAC health flags seen {:#x}.\n",
            r.recorded_frames,
            r.recording_s,
            r.compared,
            if r.identical {
                "all bit-identical to the recording".to_string()
            } else {
                format!(
                    "first difference at frame {}",
                    r.first_mismatch.unwrap_or(0)
                )
            },
            r.health_bad_commands,
            r.health_flags_seen
        );
        let t = &f.telemetry;
        let _ = writeln!(
            s,
            "Telemetry: {} records sent, {} dropped (queue full), {} logged.\n",
            t.records_sent, t.records_dropped, t.records_logged
        );
    }
    if let Some(c) = &f.calibration {
        let _ = writeln!(
            s,
            "Synthetic burn calibrated at {:.3} ns per iteration.\n",
            c.ns_per_iteration
        );
    }
    s.push_str(&timing_section(&f.report));
    s
}

fn summary(f: &TimingFile, rt: &RtReport) -> String {
    let r = &f.report;
    let c = &r.counters;
    let mut s = String::new();
    let _ =
        writeln!(
        s,
        "dfac timing: {:?} tasks, {} frames at {} ms in {:.1} s wall ({} CPU(s), {}, kernel {})",
        f.args.tasks, c.frames, f.args.period_ms, f.wall_s, f.machine.nproc, f.machine.cpu_model,
        f.machine.kernel
    );
    let _ = writeln!(
        s,
        "  rt: SCHED_FIFO {}, mlockall {}, affinity {}, cpu_dma_latency {}",
        outcome(&rt.fifo),
        outcome(&rt.mlockall),
        outcome(&rt.affinity),
        outcome(&f.cpu_dma_latency)
    );
    let e = &f.release_latency_exact;
    let _ = writeln!(
        s,
        "  release latency us: min {} p50 {} p99 {} p99.9 {} max {}",
        us(e.min_ns),
        us(e.p50_ns),
        us(e.p99_ns),
        us(e.p999_ns),
        us(e.max_ns)
    );
    let _ = writeln!(
        s,
        "  response time us: p50 {} p99 {} max {}",
        us(r.response.p50_ns),
        us(r.response.p99_ns),
        us(r.response.max_ns)
    );
    let _ = writeln!(
        s,
        "  overruns {} skipped {} late {} budget violations {}",
        c.overruns, c.skipped, c.late, c.budget_violations
    );
    for t in &r.tasks {
        let d = &t.exec_wall;
        let p9 = t
            .pwcet
            .as_ref()
            .and_then(|p| p.points.last())
            .map_or("-".into(), |p| format!("{:.2}", p.ns / 1e3));
        let _ = writeln!(
            s,
            "  {:<10} T={:<3} n={:<7} exec us p50 {} p99 {} max {}  pWCET(1e-9) {}",
            t.name,
            t.period_frames,
            t.releases,
            us(d.p50_ns),
            us(d.p99_ns),
            us(d.max_ns),
            p9
        );
    }
    let a = &r.rta_measured;
    let _ = writeln!(
        s,
        "  RTA (measured max): U {:.4} (Liu-Layland {:.4}), {}",
        a.utilisation,
        a.liu_layland_bound,
        if a.schedulable {
            "schedulable"
        } else {
            "NOT schedulable"
        }
    );
    if let Some(r) = &f.replay {
        let _ = writeln!(
            s,
            "  DFAC replay: {} commands compared, {}",
            r.compared,
            if r.identical {
                "bit-identical to lockstep"
            } else {
                "DIFFERENT from lockstep"
            }
        );
    }
    s
}

/// `runs/timing-<UTC yyyymmddThhmmss>`.
pub fn default_out_dir() -> PathBuf {
    Path::new("runs").join(format!("timing-{}", crate::results::utc_stamp()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_truncate_to_whole_microseconds() {
        assert_eq!(bins(&[0, 999, 1000, 2999]), [2, 1, 1]);
    }

    #[test]
    fn exact_quantiles_nearest_rank() {
        let v: Vec<u64> = (1..=100).collect();
        let e = exact(&v);
        assert_eq!((e.min_ns, e.p50_ns, e.p99_ns, e.max_ns), (1, 50, 99, 100));
    }

    #[test]
    fn synthetic_run_writes_every_file() {
        let dir = std::env::temp_dir().join(format!("dfac-timing-test-{}", std::process::id()));
        let args = TimingArgs {
            frames: 60,
            period_ms: 1.0,
            priority: None,
            cpu: None,
            mlock: false,
            cpu_dma_latency: -1,
            tasks: TaskSet::Synthetic,
            out: Some(dir.clone()),
            quiet: true,
            trace: None,
            overrun: Vec::new(),
            cyclic: false,
        };
        run(&args).unwrap();
        for f in [
            "timing.json",
            "timing.md",
            "release_latency.svg",
            "release_latency.csv",
        ] {
            assert!(dir.join(f).exists(), "{f}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
