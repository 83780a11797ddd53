//! The flags several commands share, their value parsers, and loading the scenario they name.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context as _;

use dfac_ipc::transport::Wait;
use dfac_sim::config::{AeroModelName, SolarPreset, WindModelName};

use crate::exit::{self, Failure};
use crate::results;
use crate::scenario::{Overrides, Scenario, Spacecraft};
use crate::telemetry::TelemetryFormat;

/// The scenario of a run and its command-line overrides.
#[derive(clap::Args, Clone, Debug, Default, PartialEq)]
pub struct ScenarioArgs {
    /// Scenario file (TOML) merged over the embedded default.
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// Simulated duration, s (overrides run.duration_s).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Seed of every random stream (overrides run.seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Solar activity preset: low, mean (the default scenario's), high or extreme (both
    /// outside the ITA envelope at the default's 255 km); overrides plant.atmosphere.solar
    /// and any explicit F10.7 / Ap of the scenario.
    #[arg(long, value_name = "PRESET", value_parser = solar_preset)]
    pub solar: Option<SolarPreset>,
    /// Attitude actuators: mta-design (the paper's MTAs, judged against TABLE 1) or as-flown
    /// (magnetic torquers, judged against the as-flown table); overrides run.mode.
    #[arg(long, value_name = "MODE")]
    pub mode: Option<Spacecraft>,
    /// Thermospheric wind model: off, hwm93 or hwm14 (hwm14 needs
    /// plant.wind.hwm14_data_dir); overrides plant.wind.model. `--wind off` shows the wind's
    /// share of a run.
    #[arg(long, value_name = "MODEL", value_parser = |s: &str| s.parse::<WindModelName>())]
    pub wind: Option<WindModelName>,
    /// Aerodynamic model: panels (free-molecular flat panels) or box (constant Cd at a fixed
    /// centre of pressure, for comparison); overrides plant.aero.model.
    #[arg(long, value_name = "MODEL", value_parser = |s: &str| s.parse::<AeroModelName>())]
    pub aero: Option<AeroModelName>,
}

/// The telemetry file of a run (`run`, `pil` and its plant process).
#[derive(clap::Args, Clone, Copy, Debug, PartialEq)]
pub struct TelemetryArgs {
    /// Write every N-th frame to the telemetry file (10 = once per simulated second, 14 MB of
    /// CSV for a 6 h run; 1 = every frame); 0 writes none. The report always analyses every
    /// frame.
    #[arg(long, value_name = "N", default_value_t = 10)]
    pub telemetry_every: u64,
    /// Format of the telemetry file: csv (telemetry.csv) or parquet (telemetry.parquet, the
    /// same columns, typed).
    #[arg(long, value_name = "FORMAT", value_enum, default_value_t = TelemetryFormat::Csv)]
    pub telemetry_format: TelemetryFormat,
}

/// Wall-clock set-up of one PIL process (given by `dfac pil --wall-clock`).
#[derive(clap::Args, Clone, Debug, PartialEq)]
pub struct WallArgs {
    /// Wall-clock PIL: frame 0's release on CLOCK_MONOTONIC, ns (the same for plant and
    /// controller); without it the run is lockstep.
    #[arg(long, value_name = "NS")]
    pub epoch_ns: Option<u64>,
    #[allow(missing_docs)]
    #[command(flatten)]
    pub timing: WallTiming,
    /// Run the executive thread at SCHED_FIFO with this priority (1..=99).
    #[arg(long, value_name = "P")]
    pub fifo: Option<i32>,
    /// Pin the executive thread to this CPU.
    #[arg(long, value_name = "C")]
    pub cpu: Option<usize>,
    #[allow(missing_docs)]
    #[command(flatten)]
    pub faults: Faults,
}

/// Fault injection in a wall-clock PIL run.
#[derive(clap::Args, Clone, Debug, Default, PartialEq)]
pub struct Faults {
    /// Wall clock: the plant does not publish sensor frames FIRST..LAST (inclusive), a lost
    /// link.
    #[arg(long, value_name = "FIRST..LAST", value_parser = frame_range)]
    pub drop_sensor_frames: Option<[u64; 2]>,
    /// Wall clock: the plant wakes MS late at frame FRAME (as if preempted).
    #[arg(long, value_name = "FRAME:MS", value_parser = frame_ms)]
    pub late_plant: Option<[u64; 2]>,
    /// Wall clock: the controller's DFAC task TASK busy-waits MS more milliseconds, in every
    /// release or only in the release of frame FRAME (repeatable, at most four); e.g.
    /// `ml3_correction:150` (preempted by the 10 Hz chain: no 10 Hz deadline is missed).
    #[arg(long, value_name = "TASK:MS[@FRAME]", value_parser = crate::flight::parse_overrun)]
    pub overrun: Vec<crate::flight::Overrun>,
}

/// Longest spin before blocking, us: beyond it the peer's death would go unnoticed for as long,
/// at 100 % of a core (the liveness check runs between spin and block).
pub const MAX_SPIN_US: u64 = 10_000;
/// Longest injected plant delay, ms (a minute: far beyond any frame deadline).
pub const MAX_LATE_MS: u64 = 60_000;
/// Longest monitor wait for a plant to appear, s (a day).
pub const MAX_WAIT_S: f64 = 86_400.0;
/// Longest wall-clock start delay, ms (an hour).
pub const MAX_START_DELAY_MS: u64 = 3_600_000;

/// A run id: 1 to 64 ASCII letters, digits, '-', '_' or '.', not starting with '.' or '-'
/// (it names the run's iceoryx2 services and nodes, and is stored in its root).
pub fn run_id(s: &str) -> Result<String, String> {
    let max = dfac_ipc::transport::MAX_RUN_ID;
    let ok = |c: char| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.');
    if s.is_empty() || s.len() > max || !s.chars().all(ok) || s.starts_with(['.', '-']) {
        return Err(format!(
            "{s:?}: must be 1 to {max} ASCII letters, digits, '-', '_' or '.', not starting \
             with '.' or '-' ({} characters given)",
            s.chars().count()
        ));
    }
    Ok(s.to_string())
}

fn solar_preset(s: &str) -> Result<SolarPreset, String> {
    s.parse()
}

/// `FRAME:MS` of `--late-plant`.
pub fn frame_ms(s: &str) -> Result<[u64; 2], String> {
    let bad = || {
        format!(
            "{s:?}: expected FRAME:MS, a frame number and a delay in ms (at most {MAX_LATE_MS})"
        )
    };
    let (a, b) = s.split_once(':').ok_or_else(bad)?;
    let ms: u64 = b.trim().parse().map_err(|_| bad())?;
    if ms > MAX_LATE_MS {
        return Err(bad());
    }
    Ok([a.trim().parse().map_err(|_| bad())?, ms])
}

/// `FIRST..LAST` of `--drop-sensor-frames`.
pub fn frame_range(s: &str) -> Result<[u64; 2], String> {
    let bad = || format!("{s:?}: expected FIRST..LAST, frame numbers with FIRST <= LAST");
    let (a, b) = s.split_once("..").ok_or_else(bad)?;
    let (a, b): (u64, u64) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    if a > b {
        return Err(bad());
    }
    Ok([a, b])
}

/// How one PIL process finds its peer.
#[derive(clap::Args, Clone, Debug, PartialEq)]
pub struct LinkArgs {
    /// Run identifier shared by plant and controller (iceoryx2 service prefix).
    #[arg(long, value_parser = run_id)]
    pub run_id: String,
    /// Busy-poll this long before blocking on the peer's event, microseconds (0 = block at
    /// once: ~12x slower lockstep here, but kinder when several runs share the cores).
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u64).range(0..=MAX_SPIN_US))]
    pub spin_us: u64,
    /// Set by `dfac pil`: its pid; this process is sent SIGTERM when that process ends
    /// (PR_SET_PDEATHSIG), so a killed `dfac pil` leaves no orphans.
    #[arg(long, hide = true, value_name = "PID")]
    pub parent_pid: Option<u32>,
}

/// Frame timing of a wall-clock PIL run.
#[derive(clap::Args, Clone, Copy, Debug, PartialEq)]
pub struct WallTiming {
    /// Wall-clock PIL: wall period of a frame, ms (100 = real time; shorter runs faster).
    #[arg(long, value_name = "MS", default_value_t = 100.0)]
    pub period_ms: f64,
    /// Wall-clock PIL: controller release after the plant's, ms (default: half the period).
    #[arg(long, value_name = "MS")]
    pub offset_ms: Option<f64>,
    /// Wall-clock PIL: lock all memory (mlockall) in each process.
    #[arg(long)]
    pub mlock: bool,
}

impl WallTiming {
    /// (period, offset) in ns, checked ([`super::period`]).
    pub fn ns(&self) -> Result<(u64, u64), Failure> {
        super::period::period_offset_ns(self.period_ms, self.offset_ms).map_err(Failure::input)
    }
}

impl WallArgs {
    /// The wall clock of this process; None: the run is lockstep (no `--epoch-ns`).
    pub fn wall_clock(&self) -> Result<Option<crate::pil::WallClock>, Failure> {
        let Some(epoch_ns) = self.epoch_ns else {
            return Ok(None);
        };
        let (period_ns, offset_ns) = self.timing.ns()?;
        Ok(Some(crate::pil::WallClock {
            epoch_ns,
            period_ns,
            offset_ns,
            rt: dfac_executive::rt::RtConfig {
                fifo_priority: self.fifo,
                lock_memory: self.timing.mlock,
                cpu: self.cpu,
            },
            drop_sensor_frames: self.faults.drop_sensor_frames,
            late_plant: self.faults.late_plant,
            overrun: self.faults.overrun.clone(),
        }))
    }
}

/// Termination requests (SIGINT, SIGTERM, SIGHUP) stop the run at a frame boundary instead of
/// killing it (`dfac_ipc::process`); a PIL child also ends with its parent.
pub fn stop_on_signals(parent: Option<u32>) -> Result<(), Failure> {
    let r = match parent {
        Some(p) => dfac_ipc::process::die_with_parent(p),
        None => dfac_ipc::process::handle_termination(),
    };
    r.context("installing the signal handlers")
        .map_err(Failure::runtime)
}

/// The scenario the flags name: the file (bad input when unreadable) merged over the default,
/// with the overrides.
pub fn load(args: &ScenarioArgs) -> Result<Scenario, Failure> {
    let overrides = Overrides {
        duration_s: args.duration,
        seed: args.seed,
        solar: args.solar,
        mode: args.mode,
        wind: args.wind,
        aero: args.aero,
    };
    let text = match &args.scenario {
        Some(p) => Some((
            results::read_input(p, results::MAX_INPUT_BYTES, false)
                .context(exit::BadInput(format!("reading scenario {}", p.display())))
                .map_err(|e| Failure::new(exit::INPUT, e))?,
            p.display().to_string(),
        )),
        None => None,
    };
    Scenario::load(
        text.as_ref().map(|(t, n)| (t.as_str(), n.as_str())),
        &overrides,
    )
    .map_err(|e| {
        Failure::new(
            exit::INPUT,
            anyhow::Error::new(e).context("invalid scenario"),
        )
    })
}

/// Spin budget to a wait policy: block with a 50 ms deadline between liveness checks.
pub fn wait(spin_us: u64) -> Wait {
    Wait {
        spin: Duration::from_micros(spin_us),
        deadline: Duration::from_millis(50),
    }
}
