//! The `dfac` command: parse the CLI, load the scenario, run, report, map errors to exit codes.
//!
//! Exit codes (`dfac::exit`): 0 success; 1 the run completed but a required TABLE 1 cell failed
//! (closed loop); 2 bad input (scenario, flags); 3 a run-time failure (I/O, model); 4 a PIL peer
//! failure (the other process died, refused the connection or broke the lockstep); 128 + n
//! stopped by signal n. A call site gives the default; the kind of the root cause decides.

#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};

use std::time::Duration;

use dfac::exit;
use dfac::results::{self, Staging, TargetError};
use dfac::runner::{self, RunOptions};
use dfac::scenario::{Overrides, Scenario, DEFAULT_TOML};
use dfac::telemetry::TelemetryFormat;
use dfac_ipc::transport::Wait;
use dfac_sim::config::SolarPreset;

#[derive(Parser)]
#[command(
    name = "dfac",
    version,
    about = "GOCE drag-free and attitude control: fine model, DFAC, report"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Args)]
struct ScenarioArgs {
    /// Scenario file (TOML) merged over the embedded default.
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// Simulated duration, s (overrides run.duration_s).
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Seed of every random stream (overrides run.seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Solar activity preset: low, mean (the default scenario's), high or extreme (both
    /// outside the ITA envelope at the default's 255 km); overrides plant.atmosphere.solar
    /// and any explicit F10.7 / Ap of the scenario.
    #[arg(long, value_name = "PRESET", value_parser = solar_preset)]
    solar: Option<SolarPreset>,
    /// Attitude actuators: mta-design (the paper's MTAs, judged against TABLE 1) or as-flown
    /// (magnetic torquers, judged against the as-flown table); overrides run.mode.
    #[arg(long, value_name = "MODE")]
    mode: Option<dfac::scenario::Spacecraft>,
    /// Thermospheric wind model: off, hwm93 or hwm14 (hwm14 needs
    /// plant.wind.hwm14_data_dir); overrides plant.wind.model. `--wind off` shows the wind's
    /// share of a run.
    #[arg(long, value_name = "MODEL", value_parser = |s: &str| s.parse::<dfac_sim::config::WindModelName>())]
    wind: Option<dfac_sim::config::WindModelName>,
    /// Aerodynamic model: panels (free-molecular flat panels) or box (constant Cd at a fixed
    /// centre of pressure, for comparison); overrides plant.aero.model.
    #[arg(long, value_name = "MODEL", value_parser = |s: &str| s.parse::<dfac_sim::config::AeroModelName>())]
    aero: Option<dfac_sim::config::AeroModelName>,
}

/// The telemetry file of a run (`run`, `pil` and its plant process).
#[derive(clap::Args, Clone, Copy)]
struct TelemetryArgs {
    /// Write every N-th frame to the telemetry file (10 = once per simulated second, 14 MB of
    /// CSV for a 6 h run; 1 = every frame); 0 writes none. The report always analyses every
    /// frame.
    #[arg(long, value_name = "N", default_value_t = 10)]
    telemetry_every: u64,
    /// Format of the telemetry file: csv (telemetry.csv) or parquet (telemetry.parquet, the
    /// same columns, typed).
    #[arg(long, value_name = "FORMAT", value_enum, default_value_t = TelemetryFormat::Csv)]
    telemetry_format: TelemetryFormat,
}

/// Wall-clock set-up of one PIL process (given by `dfac pil --wall-clock`).
#[derive(clap::Args, Clone)]
struct WallArgs {
    /// Wall-clock PIL: frame 0's release on CLOCK_MONOTONIC, ns (the same for plant and
    /// controller); without it the run is lockstep.
    #[arg(long, value_name = "NS")]
    epoch_ns: Option<u64>,
    #[command(flatten)]
    timing: WallTiming,
    /// Run the executive thread at SCHED_FIFO with this priority (1..=99).
    #[arg(long, value_name = "P")]
    fifo: Option<i32>,
    /// Pin the executive thread to this CPU.
    #[arg(long, value_name = "C")]
    cpu: Option<usize>,
    #[command(flatten)]
    faults: Faults,
}

/// Fault injection in a wall-clock PIL run.
#[derive(clap::Args, Clone)]
struct Faults {
    /// Wall clock: the plant does not publish sensor frames FIRST..LAST (inclusive), a lost
    /// link.
    #[arg(long, value_name = "FIRST..LAST", value_parser = frame_range)]
    drop_sensor_frames: Option<[u64; 2]>,
    /// Wall clock: the plant wakes MS late at frame FRAME (as if preempted).
    #[arg(long, value_name = "FRAME:MS", value_parser = frame_ms)]
    late_plant: Option<[u64; 2]>,
    /// Wall clock: the controller's DFAC task TASK busy-waits MS more milliseconds, in every
    /// release or only in the release of frame FRAME (repeatable, at most four); e.g.
    /// `ml3_correction:150` (preempted by the 10 Hz chain: no 10 Hz deadline is missed).
    #[arg(long, value_name = "TASK:MS[@FRAME]", value_parser = dfac::flight::parse_overrun)]
    overrun: Vec<dfac::flight::Overrun>,
}

/// Longest spin before blocking, us: beyond it the peer's death would go unnoticed for as long,
/// at 100 % of a core (the liveness check runs between spin and block).
const MAX_SPIN_US: u64 = 10_000;
/// Longest injected plant delay, ms (a minute: far beyond any frame deadline).
const MAX_LATE_MS: u64 = 60_000;
/// Longest monitor wait for a plant to appear, s (a day).
const MAX_WAIT_S: f64 = 86_400.0;
/// Longest wall-clock start delay, ms (an hour).
const MAX_START_DELAY_MS: u64 = 3_600_000;

/// A run id: 1 to 64 ASCII letters, digits, '-', '_' or '.', not starting with '.' or '-'
/// (it names the run's iceoryx2 services and nodes, and is stored in its root).
fn run_id(s: &str) -> Result<String, String> {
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

fn frame_ms(s: &str) -> Result<[u64; 2], String> {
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

fn frame_range(s: &str) -> Result<[u64; 2], String> {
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
#[derive(clap::Args, Clone)]
struct LinkArgs {
    /// Run identifier shared by plant and controller (iceoryx2 service prefix).
    #[arg(long, value_parser = run_id)]
    run_id: String,
    /// Busy-poll this long before blocking on the peer's event, microseconds (0 = block at
    /// once: ~12x slower lockstep here, but kinder when several runs share the cores).
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u64).range(0..=MAX_SPIN_US))]
    spin_us: u64,
    /// Set by `dfac pil`: its pid; this process is sent SIGTERM when that process ends
    /// (PR_SET_PDEATHSIG), so a killed `dfac pil` leaves no orphans.
    #[arg(long, hide = true, value_name = "PID")]
    parent_pid: Option<u32>,
}

/// Frame timing of a wall-clock PIL run.
#[derive(clap::Args, Clone, Copy)]
struct WallTiming {
    /// Wall-clock PIL: wall period of a frame, ms (100 = real time; shorter runs faster).
    #[arg(long, value_name = "MS", default_value_t = 100.0)]
    period_ms: f64,
    /// Wall-clock PIL: controller release after the plant's, ms (default: half the period).
    #[arg(long, value_name = "MS")]
    offset_ms: Option<f64>,
    /// Wall-clock PIL: lock all memory (mlockall) in each process.
    #[arg(long)]
    mlock: bool,
}

impl WallTiming {
    /// (period, offset) in ns, checked.
    fn ns(&self) -> Result<(u64, u64), Failure> {
        let bad = |m: String| Failure(exit::INPUT, anyhow::anyhow!(m));
        if !(self.period_ms.is_finite() && self.period_ms >= 1.0 && self.period_ms <= 10_000.0) {
            return Err(bad(format!(
                "--period-ms {}: must be within 1..=10000 ms",
                self.period_ms
            )));
        }
        let offset = self.offset_ms.unwrap_or(self.period_ms / 2.0);
        if !(offset.is_finite() && offset >= 0.0 && offset < self.period_ms) {
            return Err(bad(format!(
                "--offset-ms {offset}: must be >= 0 and below the period ({} ms)",
                self.period_ms
            )));
        }
        Ok(((self.period_ms * 1e6) as u64, (offset * 1e6) as u64))
    }
}

impl WallArgs {
    fn wall_clock(&self) -> Result<Option<dfac::pil::WallClock>, Failure> {
        let Some(epoch_ns) = self.epoch_ns else {
            return Ok(None);
        };
        let (period_ns, offset_ns) = self.timing.ns()?;
        Ok(Some(dfac::pil::WallClock {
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

#[derive(Subcommand)]
enum Command {
    /// Run a scenario in one process (plant and controller in lockstep) and write a results folder.
    Run {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Open loop: ITA held at the orbit-mean drag, MTAs idle (plant characterisation);
        /// without it the DFAC closes the loop and the exit status says whether TABLE 1 is met.
        #[arg(long)]
        open_loop: bool,
        /// Results folder (default: runs/<name>-seed<seed>-<UTC time>, with -2, -3, ... when
        /// taken); refused when not empty unless --force.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Replace a results folder that is not empty (or a file or link where it goes): the
        /// new results are written beside it and swapped in at the end.
        #[arg(long)]
        force: bool,
        #[command(flatten)]
        telemetry: TelemetryArgs,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Run the flight software on the rate-monotonic executive with the wall clock and write
    /// timing evidence (release latency, execution times, pWCET, schedulability).
    Timing(dfac::timing::TimingArgs),
    /// Instructions per DFAC task on its nominal and worst inputs, counted by callgrind, and
    /// checked against a budget file (exit 1 when a task exceeds its budget).
    Wcet(dfac::wcet::WcetArgs),
    /// The instruction probe `dfac wcet` runs under callgrind.
    #[command(hide = true)]
    WcetProbe {
        /// Recorded sensor frames.
        #[arg(long)]
        sensors: std::path::PathBuf,
        /// Search candidates per task.
        #[arg(long, default_value_t = 100)]
        search: usize,
    },
    /// The plant process of a processor-in-the-loop run (started by `dfac pil`).
    Plant {
        #[command(flatten)]
        wall: WallArgs,
        #[command(flatten)]
        scenario: ScenarioArgs,
        #[command(flatten)]
        link: LinkArgs,
        /// Results folder, written in place (created if missing; files in it are replaced,
        /// symbolic links refused).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Set by `dfac pil`: --out is its temporary folder, renamed when both processes end;
        /// do not print it as the results folder.
        #[arg(long, hide = true)]
        staged: bool,
        #[command(flatten)]
        telemetry: TelemetryArgs,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
    },
    /// The controller process of a processor-in-the-loop run (started by `dfac pil`).
    Controller {
        #[command(flatten)]
        wall: WallArgs,
        #[command(flatten)]
        scenario: ScenarioArgs,
        #[command(flatten)]
        link: LinkArgs,
        /// Folder for controller.json.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Record every sensor frame received and command sent into this log (for `dfac replay`).
        #[arg(long, value_name = "FILE")]
        record: Option<PathBuf>,
    },
    /// Re-run the DFAC on a recorded log and compare its commands with the recorded ones, bit
    /// for bit (exit 0 identical, 1 different, 2 a corrupted or truncated log).
    Replay {
        /// The log (`sensors.log` of a PIL run).
        log: PathBuf,
    },
    /// Processor-in-the-loop: plant and controller as two processes over iceoryx2, in
    /// lockstep (default) or each on its own wall-clock executive (--wall-clock).
    Pil {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Wall clock: each process on its own executive on CLOCK_MONOTONIC at --period-ms,
        /// the controller released --offset-ms after the plant.
        #[arg(long)]
        wall_clock: bool,
        #[command(flatten)]
        timing: WallTiming,
        /// Wall clock: time from now to frame 0, ms (both processes start and connect in it;
        /// at most an hour).
        #[arg(long, value_name = "MS", default_value_t = 1000,
              value_parser = clap::value_parser!(u64).range(0..=MAX_START_DELAY_MS))]
        start_delay_ms: u64,
        /// Wall clock: SCHED_FIFO priority of both executive threads (1..=99).
        #[arg(long, value_name = "P")]
        fifo: Option<i32>,
        /// Wall clock: pin the plant's executive thread to this CPU.
        #[arg(long, value_name = "C")]
        plant_cpu: Option<usize>,
        /// Wall clock: pin the controller's executive thread to this CPU.
        #[arg(long, value_name = "C")]
        controller_cpu: Option<usize>,
        #[command(flatten)]
        faults: Faults,
        /// Run identifier (iceoryx2 service prefix; `dfac monitor --run-id` attaches to it);
        /// default: a fresh one, printed at start.
        #[arg(long, value_parser = run_id)]
        run_id: Option<String>,
        /// Busy-poll this long before blocking on the peer's event, microseconds (0 = block at
        /// once: ~12x slower lockstep here, but kinder when several runs share the cores).
        #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u64).range(0..=MAX_SPIN_US))]
        spin_us: u64,
        /// Results folder (default: runs/<name>-seed<seed>-<UTC time>, with -2, -3, ... when
        /// taken); refused when not empty unless --force.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Replace a results folder that is not empty (or a file or link where it goes): the
        /// new results are written beside it and swapped in at the end.
        #[arg(long)]
        force: bool,
        #[command(flatten)]
        telemetry: TelemetryArgs,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Attach to a running PIL run's live telemetry and print it until the plant ends.
    Monitor {
        /// The run (printed by `dfac pil`, or given to it with --run-id).
        #[arg(long, value_parser = run_id)]
        run_id: String,
        /// Print every N-th frame (10 = once per simulated second).
        #[arg(long, value_name = "N", default_value_t = 10)]
        every: u64,
        /// Wait at most this long for the plant to appear, s.
        #[arg(long, value_name = "S", default_value_t = 30.0)]
        wait_s: f64,
    },
    /// Monte Carlo campaign: dispersed and gridded runs on all cores, resumable, sharded.
    Campaign(dfac_campaign::CampaignArgs),
    /// Print or check scenarios.
    Scenario {
        /// Write the embedded default scenario to stdout.
        #[arg(long)]
        print_default: bool,
        /// Validate a scenario (merged over the default) and print it resolved.
        #[arg(long, value_name = "FILE")]
        check: Option<PathBuf>,
    },
}

/// A line on stdout; a full disk or a closed pipe is an error (exit 3), not a panic.
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($t)*)
            .map_err(|e| Failure(exit::RUNTIME, anyhow::Error::new(e).context("writing to stdout")))?
    }};
}

/// Text on stdout without a newline, as [`say`].
macro_rules! say_raw {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        write!(std::io::stdout().lock(), $($t)*)
            .map_err(|e| Failure(exit::RUNTIME, anyhow::Error::new(e).context("writing to stdout")))?
    }};
}

/// An error with the exit code of its call site, used when no cause in its chain has a kind
/// of its own (`dfac::exit::code`).
struct Failure(u8, anyhow::Error);

/// Termination requests (SIGINT, SIGTERM, SIGHUP) stop the run at a frame boundary instead of
/// killing it (`dfac_ipc::process`); a PIL child also ends with its parent.
fn stop_on_signals(parent: Option<u32>) -> Result<(), Failure> {
    let r = match parent {
        Some(p) => dfac_ipc::process::die_with_parent(p),
        None => dfac_ipc::process::handle_termination(),
    };
    r.context("installing the signal handlers")
        .map_err(|e| Failure(exit::RUNTIME, e))
}

fn load(args: &ScenarioArgs) -> Result<Scenario, Failure> {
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
                .map_err(|e| Failure(exit::INPUT, e))?,
            p.display().to_string(),
        )),
        None => None,
    };
    Scenario::load(
        text.as_ref().map(|(t, n)| (t.as_str(), n.as_str())),
        &overrides,
    )
    .map_err(|e| {
        Failure(
            exit::INPUT,
            anyhow::Error::new(e).context("invalid scenario"),
        )
    })
}

fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Scenario {
            print_default,
            check,
        } => {
            if let Some(p) = check {
                let s = load(&ScenarioArgs {
                    scenario: Some(p),
                    duration: None,
                    seed: None,
                    solar: None,
                    mode: None,
                    wind: None,
                    aero: None,
                })?;
                say_raw!("{}", s.to_toml());
            } else if print_default {
                say_raw!("{DEFAULT_TOML}");
            } else {
                return Err(Failure(
                    exit::INPUT,
                    anyhow::anyhow!("dfac scenario: give --print-default or --check FILE"),
                ));
            }
            Ok(())
        }
        Command::Campaign(args) => {
            stop_on_signals(None)?;
            dfac_campaign::main(args).map_err(|f| Failure(f.code, f.error))
        }
        Command::Timing(args) => {
            args.validate().map_err(|e| Failure(exit::INPUT, e))?;
            dfac::timing::run(&args).map_err(|e| Failure(exit::RUNTIME, e))
        }
        Command::Wcet(args) => match dfac::wcet::run(&args) {
            Ok(true) => Ok(()),
            Ok(false) => Err(Failure(
                exit::REQUIREMENT,
                anyhow::anyhow!("instruction budgets or worst inputs failed (see FAIL lines)"),
            )),
            Err(e) => Err(Failure(exit::RUNTIME, e)),
        },
        Command::WcetProbe { sensors, search } => {
            dfac::wcet::probe::probe(&sensors, search).map_err(|e| Failure(exit::RUNTIME, e))
        }
        Command::Run {
            scenario,
            open_loop,
            out,
            force,
            telemetry,
            quiet,
        } => {
            stop_on_signals(None)?;
            let scn = load(&scenario)?;
            let mode = if open_loop { Mode::Open } else { Mode::Closed };
            let place = Place::Staged(stage(&scn, out, force)?);
            simulate(&scn, place, telemetry, quiet, mode)
        }
        Command::Plant {
            wall,
            scenario,
            link:
                LinkArgs {
                    run_id,
                    spin_us,
                    parent_pid,
                },
            out,
            staged,
            telemetry,
            quiet,
        } => {
            stop_on_signals(parent_pid)?;
            let scn = load(&scenario)?;
            let mode = match wall.wall_clock()? {
                Some(wc) => Mode::WallClock(run_id, wc),
                None => Mode::Remote(run_id, wait(spin_us)),
            };
            // Given a folder (by `dfac pil`, or by hand), the plant writes there in place.
            let place = match out {
                Some(dir) => Place::Direct {
                    dir,
                    announce: !staged,
                },
                None => Place::Staged(stage(&scn, None, false)?),
            };
            simulate(&scn, place, telemetry, quiet, mode)
        }
        Command::Replay { log } => {
            // Whatever fails here is the log's (unreadable, corrupt, truncated): bad input.
            let r = dfac::replay::replay(&log).map_err(|e| {
                Failure(
                    exit::INPUT,
                    e.context(exit::BadInput(format!("replaying {}", log.display()))),
                )
            })?;
            say!(
                "dfac replay {}: {} frames compared",
                log.display(),
                r.frames
            );
            if let Some((frame, what)) = &r.first_difference {
                return Err(Failure(
                    exit::REQUIREMENT,
                    anyhow::anyhow!("first difference at frame {frame}: {what}"),
                ));
            }
            if let Some((offset, what)) = r.defect {
                return Err(Failure(
                    exit::INPUT,
                    anyhow::anyhow!(
                        "{}: byte offset {offset}: {what} (the {} frames before it match)",
                        log.display(),
                        r.frames
                    ),
                ));
            }
            say!("  commands bit-identical to the recorded ones");
            Ok(())
        }
        Command::Controller {
            wall,
            scenario,
            link:
                LinkArgs {
                    run_id,
                    spin_us,
                    parent_pid,
                },
            out,
            record,
        } => {
            stop_on_signals(parent_pid)?;
            dfac::flight::check_overruns(&wall.faults.overrun, &dfac::flight::dfac_task_names())
                .map_err(|m| Failure(exit::INPUT, anyhow::anyhow!(m)))?;
            let scn = load(&scenario)?;
            let r = match wall.wall_clock()? {
                Some(wc) => dfac::pil::controller(&scn, &run_id, &wc, record.as_deref()),
                None => {
                    dfac::pil::lockstep_controller(&scn, &run_id, wait(spin_us), record.as_deref())
                }
            }
            .map_err(|e| {
                // The plant's folder (`dfac pil`'s): marked by the process that failed.
                let code = dfac::exit::code(&e, exit::LINK);
                match out
                    .as_deref()
                    .map(|d| results::mark_incomplete(d, &format!("controller: {e:#}"), code))
                {
                    Some(Err(m)) => Failure(
                        code,
                        e.context(format!("(marking the folder incomplete failed too: {m})")),
                    ),
                    _ => Failure(code, e),
                }
            })?;
            say!(
                "dfac controller: {} frames answered, command hash {}",
                r.frames,
                r.command_hash
            );
            if let Some(l) = &r.link {
                let c = &l.sensors;
                say!(
                    "  sensor frames fresh {}, stale {}, missing {}, gap frames {}; safe-mode frames {}",
                    c.fresh, c.stale, c.missing, c.gap_frames, l.safe
                );
            }
            if let Some(dir) = out {
                let io = |e: anyhow::Error| Failure(exit::RUNTIME, e);
                std::fs::create_dir_all(&dir)
                    .with_context(|| format!("creating {}", dir.display()))
                    .map_err(io)?;
                results::write(
                    &dir.join("controller.json"),
                    serde_json::to_string_pretty(&r).unwrap_or_default() + "\n",
                )
                .context("writing controller.json")
                .map_err(io)?;
                r.write_csv(&dir.join("controller.csv")).map_err(io)?;
            }
            Ok(())
        }
        Command::Pil {
            scenario,
            wall_clock,
            timing,
            start_delay_ms,
            fifo,
            plant_cpu,
            controller_cpu,
            faults,
            run_id,
            spin_us,
            out,
            force,
            telemetry,
            quiet,
        } => {
            stop_on_signals(None)?;
            let wall = if wall_clock {
                timing.ns()?;
                dfac::flight::check_overruns(&faults.overrun, &dfac::flight::dfac_task_names())
                    .map_err(|m| Failure(exit::INPUT, anyhow::anyhow!(m)))?;
                Some(PilWall {
                    timing,
                    start_delay_ms,
                    fifo,
                    plant_cpu,
                    controller_cpu,
                    faults,
                })
            } else {
                None
            };
            pil(
                &scenario,
                spin_us,
                wall,
                run_id,
                OutArgs { out, force },
                telemetry,
                quiet,
            )
        }
        Command::Monitor {
            run_id,
            every,
            wait_s,
        } => {
            if !(wait_s.is_finite() && (0.0..=MAX_WAIT_S).contains(&wait_s)) {
                return Err(Failure(
                    exit::INPUT,
                    anyhow::anyhow!("--wait-s {wait_s}: must be in [0, {MAX_WAIT_S}] s"),
                ));
            }
            let w = dfac::monitor::watch(
                &run_id,
                every,
                Duration::from_secs_f64(wait_s),
                &mut std::io::stdout().lock(),
            )
            .map_err(|e| Failure(exit::LINK, e))?;
            eprintln!(
                "dfac monitor: {} frames received, {} lost, last frame {}",
                w.frames,
                w.lost,
                w.last.map_or("-".into(), |f| f.to_string())
            );
            Ok(())
        }
    }
}

/// Spin budget to a wait policy: block with a 50 ms deadline between liveness checks.
fn wait(spin_us: u64) -> Wait {
    Wait {
        spin: Duration::from_micros(spin_us),
        deadline: Duration::from_millis(50),
    }
}

enum Mode {
    Open,
    Closed,
    Remote(String, Wait),
    WallClock(String, dfac::pil::WallClock),
}

/// `dfac pil --wall-clock` settings.
struct PilWall {
    timing: WallTiming,
    start_delay_ms: u64,
    fifo: Option<i32>,
    plant_cpu: Option<usize>,
    controller_cpu: Option<usize>,
    faults: Faults,
}

/// `--out` and `--force` of `dfac pil`.
struct OutArgs {
    out: Option<PathBuf>,
    force: bool,
}

/// Where a run writes its results.
enum Place {
    /// Into a temporary folder renamed into place when the results are complete.
    Staged(Staging),
    /// Into `dir` itself (a PIL child given `--out`); `announce`: print it as the results
    /// folder (not when it is `dfac pil`'s temporary folder).
    Direct { dir: PathBuf, announce: bool },
}

/// The results folder of a `run` or `pil` (or a plant without `--out`): a given `--out` is
/// checked first (exit 2 when refused); the temporary folder is created beside it.
fn stage(scn: &Scenario, out: Option<PathBuf>, force: bool) -> Result<Staging, Failure> {
    let (target, unique) = match out {
        Some(p) => {
            results::check_target(&p, force).map_err(|e| match e {
                TargetError::Refused(e) => Failure(exit::INPUT, e),
                TargetError::Io(e) => Failure(exit::RUNTIME, e),
            })?;
            (p, false)
        }
        None => (runner::default_out_dir(scn), true),
    };
    Staging::begin(target, unique, force).map_err(|e| Failure(exit::RUNTIME, e))
}

/// `e` (exit code `code` unless its kind says otherwise), its folder marked incomplete
/// (`INCOMPLETE`, with the reason), saying where the partial results of a failed run are.
fn kept(place: &Place, e: anyhow::Error, code: u8) -> Failure {
    let code = dfac::exit::code(&e, code);
    let dir = match place {
        Place::Staged(s) => s.dir(),
        Place::Direct { dir, .. } => dir.as_path(),
    };
    let e = match results::mark_incomplete(dir, &format!("{e:#}"), code) {
        Ok(()) => e,
        Err(m) => e.context(format!(
            "(marking {} incomplete failed too: {m})",
            dir.display()
        )),
    };
    let e = match place {
        Place::Staged(s) => e.context(format!(
            "the run did not complete; its partial results are kept in {} (not renamed to {})",
            s.dir().display(),
            s.target().display()
        )),
        Place::Direct { .. } => e,
    };
    Failure(code, e)
}

/// Run the plant with a law in this process (or answered by a controller process), write the
/// results folder, print the summary; exit 1 when TABLE 1 is not met in closed loop.
fn simulate(
    scn: &Scenario,
    place: Place,
    telemetry: TelemetryArgs,
    quiet: bool,
    mode: Mode,
) -> Result<(), Failure> {
    let out_dir = match &place {
        Place::Staged(s) => s.dir().to_path_buf(),
        Place::Direct { dir, .. } => {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("creating results folder {}", dir.display()))
                .map_err(|e| Failure(exit::RUNTIME, e))?;
            dir.clone()
        }
    };
    let fail = |code: u8| {
        let place = &place;
        move |e: anyhow::Error| kept(place, e, code)
    };
    results::write(&out_dir.join("scenario.toml"), scn.to_toml())
        .with_context(|| format!("writing {}", out_dir.join("scenario.toml").display()))
        .map_err(fail(3))?;
    let opts = RunOptions {
        out_dir: out_dir.clone(),
        telemetry_every: telemetry.telemetry_every,
        telemetry_format: telemetry.telemetry_format,
        progress: !quiet,
    };
    let (outcome, mode) = match mode {
        Mode::Open => (
            runner::open_loop(scn, &opts).map_err(fail(3))?,
            dfac::report::RunKind::OpenLoop,
        ),
        Mode::Closed => (
            runner::closed_loop(scn, &opts).map_err(fail(3))?,
            dfac::report::RunKind::ClosedLoop,
        ),
        Mode::Remote(run_id, w) => (
            runner::pil_plant(scn, &opts, &run_id, w).map_err(fail(4))?,
            dfac::report::RunKind::PilLockstep,
        ),
        Mode::WallClock(run_id, wc) => (
            dfac::pil::plant(scn, &opts, &run_id, &wc).map_err(fail(4))?,
            dfac::report::RunKind::PilWallClock,
        ),
    };
    let summary = dfac::report::write(scn, &outcome, &out_dir, mode).map_err(fail(3))?;
    // One rule for a stop: requested before the results are complete (the report included),
    // the run is stopped and its folder marked incomplete; after, the run is complete and
    // exits by its verdict.
    if let Err(i) = dfac_ipc::process::check() {
        return Err(kept(
            &place,
            anyhow::Error::new(i).context("writing the report"),
            3,
        ));
    }
    // Complete (TABLE 1 met or not): into place.
    let (out_dir, announce) = match place {
        Place::Staged(s) => (s.commit().map_err(|e| Failure(exit::RUNTIME, e))?, true),
        Place::Direct { dir, announce } => (dir, announce),
    };
    say!(
        "dfac ({mode}): {} ({} frames, {:.1} h simulated) in {:.2} s wall, x{:.0} real time",
        summary.scenario,
        summary.frames,
        summary.sim_time_s / 3600.0,
        summary.wall_time_s,
        summary.real_time_factor
    );
    say!(
        "  along-track drag {:.2} mN mean ({:.2}..{:.2}); Welch nperseg {} x {} segments (F0: {} x {})",
        summary.drag.mean_mn,
        summary.drag.min_mn,
        summary.drag.max_mn,
        summary.welch.nperseg,
        summary.welch.segments,
        summary.welch_f0.nperseg,
        summary.welch_f0.segments
    );
    say!("  {}", summary.air.line());
    say!("  command hash {}", summary.command_hash);
    if let Some(l) = &summary.pil_link {
        let c = &l.commands;
        say!(
            "  commands fresh {}, stale {}, missing {}, repeated {}, gap frames {}; end to end p50 {:.3} ms, max {:.3} ms",
            c.fresh,
            c.stale,
            c.missing,
            c.repeated,
            c.gap_frames,
            l.end_to_end.p50_ns as f64 / 1e6,
            l.end_to_end.max_ns as f64 / 1e6
        );
    }
    let closed = mode.closed();
    say_raw!("{}", summary.envelope.terminal(summary.solar));
    if closed {
        say_raw!("{}", dfac::report::terminal_table(&summary));
    }
    if announce {
        say!("  results in {}", out_dir.display());
    }
    if closed && !summary.table1_pass {
        let cause = if summary.envelope.model.inside {
            String::new()
        } else {
            let mta = match summary.envelope.mta_force_dropped_share {
                Some(x) if x > 0.0 => format!(
                    "; the MTAs short of the lateral force demanded in {:.1} %",
                    100.0 * x
                ),
                _ => String::new(),
            };
            format!(
                "; cause: the environment is outside the actuator envelope (ITA demand above {:.0} mN in {:.1} % of the frames{mta})",
                summary.envelope.model.ita_range_n[1] * 1e3,
                100.0 * summary.envelope.above_share()
            )
        };
        return Err(Failure(
            exit::REQUIREMENT,
            anyhow::anyhow!(
                "{} not met: {} failing cells{cause} (see report.md)",
                summary.requirements.name(),
                summary.table1_failures
            ),
        ));
    }
    Ok(())
}

/// `dfac pil`: start a controller and a plant process on a fresh run id, stream their output,
/// reap both; the plant writes the results folder, the controller its `controller.json` in it.
fn pil(
    scenario: &ScenarioArgs,
    spin_us: u64,
    wall: Option<PilWall>,
    run_id: Option<String>,
    OutArgs { out, force }: OutArgs,
    telemetry: TelemetryArgs,
    quiet: bool,
) -> Result<(), Failure> {
    let scn = load(scenario)?;
    // Both children write into one temporary folder, renamed when both have ended.
    let staging = stage(&scn, out, force)?;
    let out_dir = staging.dir().to_path_buf();
    let partial = format!(
        "the partial results are kept in {} (not renamed to {})",
        out_dir.display(),
        staging.target().display()
    );
    let exe = std::env::current_exe()
        .context("locating the dfac executable")
        .map_err(|e| Failure(exit::RUNTIME, e))?;
    let run_id =
        run_id.unwrap_or_else(|| format!("{}-{}", std::process::id(), dfac::results::utc_stamp()));
    // The run's private iceoryx2 folder, made here and given to both children: held until
    // they have ended, then removed with whatever a killed child left in it.
    if dfac_ipc::transport::run_config(&run_id).is_some() {
        let _ = std::fs::remove_dir(&out_dir);
        return Err(Failure(
            exit::INPUT,
            anyhow::anyhow!("--run-id {run_id}: another live run of this user has this id"),
        ));
    }
    let ipc = dfac_ipc::transport::RunDir::create(&run_id)
        .with_context(|| format!("making run {run_id}'s iceoryx2 folder"))
        .map_err(|e| {
            let _ = std::fs::remove_dir(&out_dir);
            Failure(exit::LINK, e)
        })?;
    eprintln!("dfac pil: run id {run_id} (watch it live: dfac monitor --run-id {run_id})");
    let mut common: Vec<String> = Vec::new();
    if let Some(f) = &scenario.scenario {
        common.extend(["--scenario".into(), f.display().to_string()]);
    }
    if let Some(d) = scenario.duration {
        common.extend(["--duration".into(), d.to_string()]);
    }
    if let Some(s) = scenario.seed {
        common.extend(["--seed".into(), s.to_string()]);
    }
    if let Some(s) = scenario.solar {
        common.extend(["--solar".into(), s.name().to_string()]);
    }
    if let Some(m) = scenario.mode {
        common.extend(["--mode".into(), m.name().to_string()]);
    }
    if let Some(w) = scenario.wind {
        common.extend(["--wind".into(), w.name().to_string()]);
    }
    if let Some(a) = scenario.aero {
        common.extend(["--aero".into(), a.name().to_string()]);
    }
    // Wall clock: one epoch on CLOCK_MONOTONIC for both (the clock is host-wide).
    let epoch = dfac_ipc::transport::mono_ns()
        + wall
            .as_ref()
            .map_or(0, |w| w.start_delay_ms.saturating_mul(1_000_000));
    let wall_args = |cpu: Option<usize>| -> Vec<String> {
        let Some(w) = &wall else {
            return Vec::new();
        };
        let mut a = vec![
            "--epoch-ns".into(),
            epoch.to_string(),
            "--period-ms".into(),
            w.timing.period_ms.to_string(),
        ];
        if let Some(o) = w.timing.offset_ms {
            a.extend(["--offset-ms".into(), o.to_string()]);
        }
        if w.timing.mlock {
            a.push("--mlock".into());
        }
        if let Some(p) = w.fifo {
            a.extend(["--fifo".into(), p.to_string()]);
        }
        if let Some(c) = cpu {
            a.extend(["--cpu".into(), c.to_string()]);
        }
        a
    };
    let mut controller_wall = wall_args(wall.as_ref().and_then(|w| w.controller_cpu));
    let mut plant_wall = wall_args(wall.as_ref().and_then(|w| w.plant_cpu));
    let parent = std::process::id().to_string();
    let spawn = |role: &str, extra: &[String]| {
        use std::os::unix::process::CommandExt as _;
        std::process::Command::new(&exe)
            .arg(role)
            .args(["--run-id", &run_id, "--spin-us", &spin_us.to_string()])
            .args(["--parent-pid", &parent])
            .args(&common)
            .args(extra)
            .env(dfac_ipc::transport::ROOT_ENV, ipc.path())
            // Their own process group: a terminal's Ctrl-C reaches this process only, which
            // forwards it once (a second one would take the default action in a child).
            .process_group(0)
            .spawn()
            .with_context(|| format!("starting the {role} process"))
            .map_err(|e| Failure(exit::RUNTIME, e))
    };
    controller_wall.extend([
        "--out".into(),
        out_dir.display().to_string(),
        "--record".into(),
        out_dir.join("sensors.log").display().to_string(),
    ]);
    for o in wall.as_ref().map_or(&[][..], |w| &w.faults.overrun[..]) {
        let at = o.frame.map_or(String::new(), |f| format!("@{f}"));
        controller_wall.extend(["--overrun".into(), format!("{}:{}{at}", o.task, o.ms)]);
    }
    let mut controller = spawn("controller", &controller_wall).inspect_err(|_| {
        // Nothing is written yet.
        let _ = std::fs::remove_dir(&out_dir);
    })?;
    if let Some([a, b]) = wall.as_ref().and_then(|w| w.faults.drop_sensor_frames) {
        plant_wall.extend(["--drop-sensor-frames".into(), format!("{a}..{b}")]);
    }
    if let Some([f, ms]) = wall.as_ref().and_then(|w| w.faults.late_plant) {
        plant_wall.extend(["--late-plant".into(), format!("{f}:{ms}")]);
    }
    plant_wall.extend([
        "--out".into(),
        out_dir.display().to_string(),
        "--staged".into(),
        "--telemetry-every".into(),
        telemetry.telemetry_every.to_string(),
        "--telemetry-format".into(),
        telemetry.telemetry_format.name().into(),
    ]);
    if quiet {
        plant_wall.push("--quiet".into());
    }
    let io = |e: anyhow::Error| Failure(exit::RUNTIME, e.context(partial.clone()));
    let mut plant = spawn("plant", &plant_wall)
        .map_err(|Failure(c, e)| Failure(c, e.context(partial.clone())))?;
    let period_ms = wall.as_ref().map_or(0.0, |w| w.timing.period_ms);
    let end = supervise(&mut plant, &mut controller, period_ms)
        .context("waiting for the PIL processes")
        .map_err(io)?;
    // Both children have ended: whatever a killed one left of the run's iceoryx2 resources
    // goes with the folder (unless a monitor still holds it; it removes it when it leaves).
    drop(ipc);
    let (p, c) = (end.plant, end.controller);
    let failed = end.stopped.is_some() || !matches!((p.code(), c.code()), (Some(0 | 1), Some(0)));
    if failed {
        let what = format!(
            "PIL processes ended with plant {}, controller {}",
            status(p),
            status(c)
        );
        let (code, e) = match end.stopped {
            Some(i) => (i.exit_code(), anyhow::Error::new(i).context(what)),
            None => {
                // A child's own input or I/O failure or its re-entry decides (the first to
                // fail, else the other's); a link failure (4) is the other child's reaction to
                // it: both can end within one 10 ms poll, e.g. the plant's next send finding
                // the controller gone after its disk filled (seen in CI).
                let own = |s: Option<std::process::ExitStatus>| {
                    s.and_then(|s| s.code()).filter(|c| matches!(c, 2 | 3 | 5))
                };
                let code = own(end.first_failed)
                    .or(own(Some(p)))
                    .or(own(Some(c)))
                    .map_or(exit::LINK, |c| c as u8);
                (code, anyhow::anyhow!("{what} (see their messages above)"))
            }
        };
        let e = match results::mark_incomplete(&out_dir, &format!("dfac pil: {e:#}"), code) {
            Ok(()) => e,
            Err(m) => e.context(format!("(marking the folder incomplete failed too: {m})")),
        };
        return Err(Failure(code, e.context(partial)));
    }
    // Complete (TABLE 1 met or not): one report, the controller's part appended to the
    // plant's, and the folder into place; unless a stop came first (see `simulate`).
    merge_controller_report(&out_dir).map_err(io)?;
    if let Some(i) = dfac_ipc::process::termination() {
        let e = anyhow::Error::new(i).context("assembling the report");
        let _ = results::mark_incomplete(&out_dir, &format!("dfac pil: {e:#}"), i.exit_code());
        return Err(Failure(i.exit_code(), e.context(partial)));
    }
    let out_dir = staging.commit().map_err(|e| Failure(exit::RUNTIME, e))?;
    say!("  results in {}", out_dir.display());
    match p.code() {
        Some(0) => Ok(()),
        _ => Err(Failure(
            exit::REQUIREMENT,
            anyhow::anyhow!(
                "requirements not met (see {})",
                out_dir.join("report.md").display()
            ),
        )),
    }
}

/// How the two PIL children ended.
struct Ended {
    plant: std::process::ExitStatus,
    controller: std::process::ExitStatus,
    /// The termination request this process received (and forwarded), if any.
    stopped: Option<dfac_ipc::process::Interrupted>,
    /// The status of the child that failed first, if one did.
    first_failed: Option<std::process::ExitStatus>,
}

/// `exit 3`, `killed by signal 9`.
fn status(s: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt as _;
    match (s.code(), s.signal()) {
        (Some(c), _) => format!("exit {c}"),
        (None, Some(sig)) => format!("killed by signal {sig}"),
        _ => format!("{s}"),
    }
}

/// Wait for both children of `dfac pil`. A termination request to this process is forwarded
/// to both at once; when one child fails, the other is sent SIGTERM at once (not left to
/// find out by a connect or receive time-out). A child still running a grace time after
/// being told is killed. Polled every 10 ms (this process has nothing else to do).
fn supervise(
    plant: &mut std::process::Child,
    controller: &mut std::process::Child,
    period_ms: f64,
) -> std::io::Result<Ended> {
    use dfac_ipc::process::{send_signal, termination};
    // A told child stops at its next frame boundary (at most one wall-clock period away) and
    // writes its partial results; 10 s is far beyond what writing them takes here.
    let grace = Duration::from_secs(10) + Duration::from_secs_f64(2e-3 * period_ms);
    let plant_failed = |s: &std::process::ExitStatus| !matches!(s.code(), Some(0 | 1));
    let controller_failed = |s: &std::process::ExitStatus| s.code() != Some(0);
    let (mut ps, mut cs) = (None, None);
    let mut stopped = None;
    let mut first_failed = None;
    let mut told: Option<std::time::Instant> = None;
    let mut killed = false;
    loop {
        if ps.is_none() {
            ps = plant.try_wait()?;
        }
        if cs.is_none() {
            cs = controller.try_wait()?;
        }
        if let (Some(p), Some(c)) = (ps, cs) {
            return Ok(Ended {
                plant: p,
                controller: c,
                stopped,
                first_failed,
            });
        }
        let signal = if told.is_some() {
            None
        } else if let Some(i) = termination() {
            stopped = Some(i);
            Some(i.signal)
        } else {
            first_failed = ps.filter(plant_failed).or(cs.filter(controller_failed));
            first_failed.map(|_| libc::SIGTERM)
        };
        if let Some(sig) = signal {
            for (child, done) in [(&*plant, ps), (&*controller, cs)] {
                if done.is_none() {
                    // A child that has just exited (not reaped yet) cannot be signalled: fine.
                    let _ = send_signal(child.id(), sig);
                }
            }
            told = Some(std::time::Instant::now());
        }
        if !killed && told.is_some_and(|t| t.elapsed() > grace) {
            killed = true;
            for (child, done) in [(&mut *plant, ps), (&mut *controller, cs)] {
                if done.is_none() {
                    eprintln!(
                        "dfac pil: pid {} still running {grace:?} after being told to stop: killed",
                        child.id()
                    );
                    let _ = child.kill();
                }
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Append the controller's `controller.json` to the plant's `report.md`.
fn merge_controller_report(dir: &std::path::Path) -> anyhow::Result<()> {
    let path = dir.join("controller.json");
    let text =
        results::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let c: dfac::pil::ControllerOutcome =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let report = dir.join("report.md");
    let mut md = results::read_to_string(&report)
        .with_context(|| format!("reading {}", report.display()))?;
    md.push_str(&dfac::pil::controller_section(&c));
    results::write(&report, md).with_context(|| format!("writing {}", report.display()))
}

fn main() -> ExitCode {
    let flushed = |r: Result<(), Failure>| {
        use std::io::Write as _;
        r.and_then(|()| {
            std::io::stdout().flush().map_err(|e| {
                Failure(
                    exit::RUNTIME,
                    anyhow::Error::new(e).context("writing to stdout"),
                )
            })
        })
    };
    match flushed(run(Cli::parse())) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure(code, e)) => {
            eprintln!("dfac: error: {e:#}");
            // What failed after a termination request is a consequence of the stop, unless it
            // is the process's own input or I/O failure (`exit::on_exit`); a complete run's
            // verdict (1: its results are in place) stays its verdict.
            let code = if code == exit::REQUIREMENT {
                code
            } else {
                exit::on_exit(&e, code, dfac_ipc::process::termination())
            };
            ExitCode::from(code)
        }
    }
}
