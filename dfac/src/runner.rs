//! Runners: the fine model and a control law in one process, in lockstep, frame by frame,
//! collecting telemetry for the report. The law is the DFAC (closed loop) or the open-loop law
//! (ITA held at the orbit-mean drag, MTAs idle); either runs as a task of the rate-monotonic
//! executive on its lockstep clock (the plant's frame releases it), the same executive and
//! tasks that `dfac timing` runs on the wall clock: there is no second task loop.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};

use dfac_executive::{Config, CpuTime, Executive, Lockstep, TaskSpec, TaskTable, TimingReport};
use dfac_ipc::transport::{Link, PlantSide, Wait};
use dfac_ipc::{CommandFrame, SensorFrame, TruthFrame};
use dfac_sim::Plant;
use dfac_tasks::open_loop::OpenLoop;
use dfac_tasks::DfacTasks;

use crate::scenario::Scenario;
use crate::telemetry::{Columns, Hashes, TelemetryFormat, TelemetryWriter};

/// How to run, beyond the scenario.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Results folder (created).
    pub out_dir: PathBuf,
    /// Write every n-th frame to the telemetry file (0 = none).
    pub telemetry_every: u64,
    /// Its format: `telemetry.csv` or `telemetry.parquet`.
    pub telemetry_format: TelemetryFormat,
    /// Show a progress bar on stderr (hidden anyway when stderr is not a terminal).
    pub progress: bool,
}

/// What a run produced, before the report.
#[derive(Debug)]
pub struct RunOutcome {
    /// Frames simulated after frame 0.
    pub frames: u64,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Wall time of the simulation loop, s.
    pub wall_time_s: f64,
    /// Open-loop ITA thrust, N.
    pub ita_thrust_n: f64,
    /// SHA-256 of the command stream.
    pub command_hash: String,
    /// SHA-256 of the sensor and truth streams.
    pub telemetry_hash: String,
    /// Columns for the report.
    pub columns: Columns,
    /// DFAC counters (closed loop).
    pub counters: Option<DfacCounters>,
    /// The executive's timing evidence of the control task (host execution times; lockstep
    /// releases, so release latency is zero by construction), or of the plant task in a
    /// wall-clock PIL run.
    pub timing: TimingReport,
    /// The plant's view of the link in a wall-clock PIL run.
    pub link: Option<crate::link::PlantLink>,
}

/// The executive of a lockstep run: one control task at period 1 on the lockstep clock. Wall
/// time per task only: thread CPU time costs a system call per task (~0.2 us here), which
/// would dominate a DFAC frame; `dfac timing` measures it.
fn lockstep_executive<'a, T: dfac_executive::Task<Bus> + 'a>(
    name: &'static str,
    task: &'a mut T,
) -> anyhow::Result<Executive<'a, Bus, Lockstep, 1>> {
    let table = TaskTable::<Bus, 1>::builder()
        .task(TaskSpec::new(name, 1), task)
        .build()
        .context("building the task table")?;
    let config = Config {
        cpu_time: CpuTime::Off,
        ..Config::default()
    };
    let mut exec = Executive::new(table, Lockstep::new(), config);
    exec.start();
    Ok(exec)
}

/// What the executive's task reads and writes at frame boundaries.
struct Bus {
    sensors: SensorFrame,
    truth: TruthFrame,
    command: CommandFrame,
    error: Option<anyhow::Error>,
}

/// The DFAC's hygiene and saturation counters, for `summary.json` (serialisable through the
/// `serde` feature of `dfac-tasks`).
pub use dfac_tasks::dfac::Counters as DfacCounters;

/// The control law a run closes around the plant when it is not the DFAC's task set in this
/// process (which runs on its own executive, see [`closed_loop`]).
pub enum Law {
    /// Open loop.
    Open(OpenLoop),
    /// The DFAC in another process (processor-in-the-loop), reached over iceoryx2.
    Remote(Box<PlantSide>, Wait),
}

/// How long a lockstep side waits for a live peer before giving up.
pub const GIVE_UP: Duration = Duration::from_secs(30);

impl Law {
    /// The command for sensor frame `s` (`t`: its truth, published as live telemetry when the
    /// law is remote).
    fn step(&mut self, s: &SensorFrame, t: &TruthFrame) -> anyhow::Result<CommandFrame> {
        Ok(match self {
            Law::Open(l) => l.step(s),
            Law::Remote(side, wait) => {
                side.publish_telemetry(t, 0)
                    .map_err(|e| anyhow::Error::new(e).context("publishing telemetry"))?;
                side.send(s)?;
                let c = side.receive(wait, GIVE_UP)?;
                anyhow::ensure!(
                    c.frame == s.frame,
                    "command frame {} answers sensor frame {} (gap or repeat)",
                    c.frame,
                    s.frame
                );
                c
            }
        })
    }
}

fn progress_bar(frames: u64, enabled: bool) -> ProgressBar {
    if !enabled {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(frames);
    pb.set_style(
        ProgressStyle::with_template("{spinner} sim {msg} [{bar:40}] {percent:>3}%  eta {eta}")
            .expect("static template")
            .progress_chars("=> "),
    );
    pb
}

/// Run the scenario open loop, writing telemetry into `opts.out_dir`.
pub fn open_loop(scn: &Scenario, opts: &RunOptions) -> anyhow::Result<RunOutcome> {
    run(scn, opts, Mode::Open)
}

/// Run the scenario closed loop with the DFAC.
pub fn closed_loop(scn: &Scenario, opts: &RunOptions) -> anyhow::Result<RunOutcome> {
    run(scn, opts, Mode::Closed)
}

/// The plant process of a lockstep processor-in-the-loop run: the DFAC answers from the
/// controller process of run `run_id`.
pub fn pil_plant(
    scn: &Scenario,
    opts: &RunOptions,
    run_id: &str,
    wait: Wait,
) -> anyhow::Result<RunOutcome> {
    run(scn, opts, Mode::Remote(run_id, wait))
}

enum Mode<'a> {
    Open,
    Closed,
    Remote(&'a str, Wait),
}

fn run(scn: &Scenario, opts: &RunOptions, mode: Mode) -> anyhow::Result<RunOutcome> {
    let mut plant = Plant::new(&scn.plant, scn.run.seed).context("building the fine model")?;
    let ita_thrust_n = plant.orbit_mean_drag();
    let law = match mode {
        Mode::Closed => {
            // The DFAC's task set on the lockstep executive: the plant's frame releases it.
            let cfg = scn.dfac_config().context("configuring the DFAC")?;
            let mut tasks = DfacTasks::new(&cfg).context("building the DFAC")?;
            let mut view = dfac_tasks::Bus::default();
            let (out, timing) = {
                let mut wired = crate::flight::wire(&mut tasks);
                let mut exec =
                    crate::flight::lockstep(crate::flight::table(&mut wired, &mut view)?);
                let mut bus = dfac_tasks::Bus::default();
                let out = plant_loop(&mut plant, scn, opts, |s, _t| {
                    Ok(crate::flight::step(&mut exec, &mut bus, s))
                })?;
                (out, exec.report())
            };
            return Ok(out.finish(ita_thrust_n, timing, Some(tasks.counters())));
        }
        Mode::Open => Law::Open(OpenLoop::new(ita_thrust_n)),
        Mode::Remote(run_id, wait) => {
            let side = PlantSide::plant(run_id, Link::Lockstep)
                .context("opening the plant's iceoryx2 services")?;
            side.connect(GIVE_UP)
                .context("waiting for the controller process")?;
            Law::Remote(Box::new(side), wait)
        }
    };
    let mut law = law;
    let mut bus = Bus {
        sensors: SensorFrame::default(),
        truth: TruthFrame::default(),
        command: CommandFrame::default(),
        error: None,
    };
    let mut control = |_frame: u64, b: &mut Bus| match law.step(&b.sensors, &b.truth) {
        Ok(c) => b.command = c,
        Err(e) => b.error = Some(e),
    };
    let task_name = if matches!(mode, Mode::Open) {
        "open_loop"
    } else {
        "dfac_remote"
    };
    let mut exec = lockstep_executive(task_name, &mut control)?;
    let out = plant_loop(&mut plant, scn, opts, |s, t| {
        bus.sensors = *s;
        bus.truth = *t;
        exec.run_frame(&mut bus);
        match bus.error.take() {
            Some(e) => Err(e),
            None => Ok(bus.command),
        }
    })?;
    let timing = exec.report();
    Ok(out.finish(ita_thrust_n, timing, None))
}

/// What the plant loop produced.
struct LoopOut {
    frames: u64,
    wall_time_s: f64,
    command_hash: String,
    telemetry_hash: String,
    columns: Columns,
}

impl LoopOut {
    fn finish(
        self,
        ita_thrust_n: f64,
        timing: TimingReport,
        counters: Option<DfacCounters>,
    ) -> RunOutcome {
        RunOutcome {
            timing,
            counters,
            frames: self.frames,
            sim_time_s: self.frames as f64 * dfac_ipc::FRAME_PERIOD_S,
            wall_time_s: self.wall_time_s,
            ita_thrust_n,
            command_hash: self.command_hash,
            telemetry_hash: self.telemetry_hash,
            columns: self.columns,
            link: None,
        }
    }
}

/// The plant frame by frame, each answered by `law` (sensor frame and truth in, command
/// out), with hashes, report columns, telemetry.csv and the progress bar.
fn plant_loop(
    plant: &mut Plant,
    scn: &Scenario,
    opts: &RunOptions,
    mut law: impl FnMut(&SensorFrame, &TruthFrame) -> anyhow::Result<CommandFrame>,
) -> anyhow::Result<LoopOut> {
    let n = scn.frames();
    let mut columns = Columns::with_capacity(n as usize);
    let mut hashes = Hashes::for_mode(scn.run.mode);
    let file = opts.telemetry_format.file_name();
    let mut csv = match opts.telemetry_every {
        0 => None,
        every => Some(TelemetryWriter::create(
            &opts.out_dir,
            every,
            opts.telemetry_format,
        )?),
    };
    let pb = progress_bar(n, opts.progress);
    let (mut s, mut t) = plant.initial();
    hashes.telemetry(&s, &t);
    let start = Instant::now();
    let mut stopped = None;
    for i in 0..n {
        // A termination request stops the run at this frame boundary (one relaxed load).
        if let Err(e) = dfac_ipc::process::check() {
            stopped = Some(anyhow::Error::new(e).context(format!("frame {i}")));
            break;
        }
        let cmd = match law(&s, &t) {
            Ok(c) => c,
            Err(e) => {
                // A blocking wait ended by the termination signal (EINTR) is the stop.
                let e = match dfac_ipc::process::check() {
                    Err(stop) => e.context(stop),
                    Ok(()) => e,
                };
                stopped = Some(e.context(format!("frame {i}")));
                break;
            }
        };
        hashes.command(&cmd);
        (s, t) = plant.step(&cmd);
        if let Err(e) = plant.check_state() {
            stopped = Some(anyhow::Error::new(e).context("the fine model"));
            break;
        }
        hashes.telemetry(&s, &t);
        columns.push(&s, &t);
        if let Some(w) = csv.as_mut() {
            if let Err(e) = w.row(&s, &cmd, &t) {
                stopped = Some(anyhow::Error::new(e).context(format!("writing {file}")));
                csv = None; // its writer is broken: nothing more to flush
                break;
            }
        }
        if i % 600 == 0 {
            pb.set_position(i);
            pb.set_message(format!("{:.2} h", t.time / 3600.0));
        }
    }
    if let Some(e) = stopped {
        pb.finish_and_clear();
        // The frames done stay in telemetry.csv, flushed, for the partial results.
        if let Some(w) = csv {
            if let Err(f) = w.finish() {
                return Err(e.context(format!("(flushing {file} failed too: {f})")));
            }
        }
        return Err(e);
    }
    let wall_time_s = start.elapsed().as_secs_f64();
    pb.finish_and_clear();
    if let Some(w) = csv {
        w.finish().with_context(|| format!("flushing {file}"))?;
    }
    let (command_hash, telemetry_hash) = hashes.finish();
    Ok(LoopOut {
        frames: n,
        wall_time_s,
        command_hash,
        telemetry_hash,
        columns,
    })
}

/// A default results folder: `runs/<name>-seed<seed>-<UTC yyyymmddThhmmss>`.
pub fn default_out_dir(scn: &Scenario) -> PathBuf {
    Path::new("runs").join(format!(
        "{}-seed{}-{}",
        scn.run.name,
        scn.run.seed,
        crate::results::utc_stamp()
    ))
}
