//! The command line of `dfac timing`: the arguments, their validation and the default folder.

use std::path::{Path, PathBuf};

use anyhow::bail;
use serde::Serialize;

/// Which task set the executive runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskSet {
    /// The DFAC flight software on a recorded sensor stream, with health and telemetry tasks.
    Dfac,
    /// Six CPU-burning tasks at periods 1, 1, 2, 2, 4, 4 frames.
    Synthetic,
}

/// The inputs the DFAC's tasks run on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Inputs {
    /// A closed-loop run of the default scenario, recorded in lockstep.
    Nominal,
    /// Each task's worst-case release (`dfac wcet`'s worst inputs), every release.
    Worst,
}

/// The hybrid wake's guard.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HybridWake {
    /// Measured before the run.
    Auto,
    /// Given, us.
    GuardUs(f64),
}

/// `auto` or a guard in us in (0, 100000].
pub fn parse_hybrid(s: &str) -> Result<HybridWake, String> {
    if s == "auto" {
        return Ok(HybridWake::Auto);
    }
    match s.parse::<f64>() {
        Ok(us) if us.is_finite() && us > 0.0 && us <= 100_000.0 => Ok(HybridWake::GuardUs(us)),
        _ => Err(format!(
            "{s:?}: expected auto or a guard in us in (0, 100000]"
        )),
    }
}

/// `dfac timing` arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct TimingArgs {
    /// Frames (releases) to run.
    #[arg(long, value_name = "N", default_value_t = 600)]
    pub frames: u64,
    /// Base frame period, ms (100 is the flight frame; 1 for jitter studies); 0.01 to 10000.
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
    /// Write the schedule of the first 200 frames, and of the frame with the largest response
    /// wherever it came, as a Chrome/Perfetto trace-event JSON file (open it in
    /// ui.perfetto.dev or chrome://tracing); `schedule.svg` beside `timing.md` is written
    /// either way.
    #[arg(long, value_name = "FILE")]
    pub trace: Option<PathBuf>,
    /// Inject an overrun: task TASK busy-waits MS more milliseconds on the wall clock, in
    /// every release or only in the release of frame FRAME (repeatable, at most four).
    #[arg(long, value_name = "TASK:MS[@FRAME]", value_parser = crate::flight::parse_overrun)]
    pub overrun: Vec<crate::flight::Overrun>,
    /// Inputs of the `dfac` task set: the recorded closed-loop stream, or each task's worst
    /// input every release (the commands are then not the DFAC's and are not compared).
    #[arg(long, value_enum, default_value_t = Inputs::Nominal)]
    pub inputs: Inputs,
    /// Run a co-runner on the other CPUs (threads pinned away from `--cpu`, CPU 0 when not
    /// given): `cpu` an integer loop, `cache` a walk over a buffer the size of the last-level
    /// cache, `memory` copies over 256 MiB. The task set runs twice, quiet then with it, and
    /// the report sets every task's high-water mark beside the quiet run's.
    #[arg(long, value_enum, value_name = "KIND")]
    pub interference: Option<super::interference::Interference>,
    /// Hybrid wake: sleep until the release minus a guard, then spin on the clock to the
    /// release. `auto` measures the guard first (200 sleeps in the real-time set-up: their
    /// wake-up p99 plus 20 us); a number gives it in us. The spin's CPU time is reported.
    #[arg(long, value_name = "auto|US", value_parser = parse_hybrid)]
    pub hybrid_wake: Option<HybridWake>,
    /// With `--hybrid-wake`: in the guard before each release, prefetch the frame's working
    /// set (the objects of the tasks it releases and the bus; data, not code) so the first
    /// task after the idle period does not pay its cache misses. Reported in the summary.
    #[arg(long, requires = "hybrid_wake")]
    pub prewarm: bool,
    /// Run the LET tasks inline after the 10 Hz chain (the cyclic mode, as on a target
    /// without threads) instead of on their own preemptible threads.
    #[arg(long)]
    pub cyclic: bool,
}

/// The most frames one timing run takes: the run keeps a release latency per frame (8 bytes,
/// allocated before it starts, so its loop never allocates), 80 MB here; 10^7 frames are 11.6
/// days at the flight frame and 2.8 h at 1 ms.
pub const MAX_FRAMES: u64 = 10_000_000;

impl TimingArgs {
    /// Refuse arguments the run cannot use (bad input, before anything runs).
    pub fn validate(&self) -> anyhow::Result<()> {
        if !(1..=MAX_FRAMES).contains(&self.frames) {
            bail!("--frames {}: must be in [1, {MAX_FRAMES}]", self.frames);
        }
        let known: Vec<&str> = match self.tasks {
            TaskSet::Dfac => crate::flight::dfac_task_names()
                .into_iter()
                .chain(super::HARNESS_TASKS)
                .collect(),
            TaskSet::Synthetic => super::synthetic::SYNTHETIC.iter().map(|t| t.0).collect(),
        };
        crate::flight::check_overruns(&self.overrun, &known).map_err(|m| anyhow::anyhow!(m))?;
        crate::cli::period::period_ns(self.period_ms).map_err(anyhow::Error::msg)?;
        if let Some(p) = self.priority {
            if !(1..=99).contains(&p) {
                bail!("--priority = {p}: must be in [1, 99]");
            }
        }
        Ok(())
    }
}

/// `runs/timing-<UTC yyyymmddThhmmss>`.
pub fn default_out_dir() -> PathBuf {
    Path::new("runs").join(format!("timing-{}", crate::results::utc_stamp()))
}
