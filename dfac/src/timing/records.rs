//! What `timing.json` records besides the executive's report: the arguments, the machine,
//! exact latency quantiles, the replay check, the calibration and the telemetry counters.

use serde::Serialize;

use dfac_executive::rt::RtOutcome;
use dfac_executive::TimingReport;

use super::TaskSet;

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
    /// Inputs of the `dfac` task set.
    pub inputs: super::Inputs,
    /// The hybrid wake asked for.
    pub hybrid_wake: Option<super::HybridWake>,
    /// `--prewarm` asked for.
    pub prewarm: bool,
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

/// The hybrid wake of a run.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct HybridRecord {
    /// Guard before each release, ns.
    pub guard_ns: u64,
    /// Measured before the run (`auto`): the sleeps' wake-up p99 it was made from, ns.
    pub calibrated_p99_ns: Option<u64>,
    /// What the spinning cost.
    pub spin: dfac_executive::SpinStats,
    /// Spin per release, mean, ns.
    pub spin_mean_ns: f64,
    /// Spin CPU time as a share of the run's wall time (of one CPU).
    pub spin_cpu_share: f64,
    /// With `--prewarm`: the working set's prefetch in the guard.
    pub prewarm: Option<dfac_executive::Prewarm>,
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
    /// The hybrid wake: its guard and what the spinning cost.
    pub hybrid_wake: Option<HybridRecord>,
    /// The executive's report, with `rt` set.
    pub report: TimingReport,
    /// With `--interference`: the quiet run's high-water marks beside this run's.
    pub interference: Option<super::interference::InterferenceRecord>,
}
