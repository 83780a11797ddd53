//! The frame driver: where a frame happens. The plant side steps the fine model under a
//! command with its state check ([`step_plant`]) and accumulates the run's outputs
//! ([`PlantFrames`]: hashes, report columns); [`fly`] is the lockstep plant loop around them
//! (stop flag, telemetry file, progress); a [`Law`] answers each sensor frame with a command
//! frame. The laws: the DFAC in this process ([`crate::flight::Dfac`]), the DFAC in another
//! process ([`Remote`]), the open-loop law ([`dfac_tasks::open_loop::OpenLoop`]) and the
//! commands of a log ([`Recorded`]). `dfac run`, the lockstep PIL plant and campaigns fly the
//! plant with [`fly`]; the wall-clock PIL plant calls [`step_plant`] in its own release and
//! records the frames into [`PlantFrames`] after the run (no hashing on its real-time path);
//! the PIL controllers and `dfac replay` answer frames with the in-process law.
use std::time::{Duration, Instant};

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};

use dfac_executive::{CpuTime, Executive, Lockstep, TaskSpec, TaskTable, TimingReport};
use dfac_ipc::transport::{Link, PlantSide, Wait};
use dfac_ipc::{CommandFrame, SensorFrame, TruthFrame};
use dfac_sim::Plant;
use dfac_tasks::open_loop::OpenLoop;

use crate::scenario::Scenario;
use crate::telemetry::{Columns, Hashes, TelemetryFormat, TelemetryWriter};

/// How long a lockstep side waits for a live peer before giving up.
pub const GIVE_UP: Duration = Duration::from_secs(30);

/// What answers a sensor frame with a command frame.
pub trait Law {
    /// Sees frame k's truth before [`Law::answer`] is asked for its command (a remote law
    /// publishes it as live telemetry).
    fn observe(&mut self, _truth: &TruthFrame) -> anyhow::Result<()> {
        Ok(())
    }

    /// The command for sensor frame `s` (held over `[t_k, t_k+1)`).
    fn answer(&mut self, s: &SensorFrame) -> anyhow::Result<CommandFrame>;
}

impl Law for crate::flight::Dfac<'_, '_> {
    #[inline]
    fn answer(&mut self, s: &SensorFrame) -> anyhow::Result<CommandFrame> {
        Ok(self.step(s))
    }
}

/// The DFAC in another process (processor-in-the-loop), reached over iceoryx2 in lockstep.
pub struct Remote {
    side: PlantSide,
    wait: Wait,
}

impl Remote {
    /// Opens the plant's services of run `run_id` and waits for the controller.
    pub fn connect(run_id: &str, wait: Wait) -> anyhow::Result<Self> {
        let side = PlantSide::plant(run_id, Link::Lockstep)
            .context("opening the plant's iceoryx2 services")?;
        side.connect(GIVE_UP)
            .context("waiting for the controller process")?;
        Ok(Self { side, wait })
    }
}

/// The commands of a log, frame by frame: re-flies the plant under a recorded command stream
/// (a frame the log does not hold is an error).
pub struct Recorded<'a> {
    commands: &'a [CommandFrame],
}

impl<'a> Recorded<'a> {
    /// Answers sensor frame k with `commands[k]`.
    pub fn new(commands: &'a [CommandFrame]) -> Self {
        Self { commands }
    }
}

impl Law for Recorded<'_> {
    fn answer(&mut self, s: &SensorFrame) -> anyhow::Result<CommandFrame> {
        let c = usize::try_from(s.frame)
            .ok()
            .and_then(|k| self.commands.get(k))
            .with_context(|| {
                format!(
                    "sensor frame {}: the log holds {} commands",
                    s.frame,
                    self.commands.len()
                )
            })?;
        anyhow::ensure!(
            c.frame == s.frame,
            "the log's command {} stands where frame {} is due",
            c.frame,
            s.frame
        );
        Ok(*c)
    }
}

/// What a law that is not the DFAC's task set answers with, run as the one task of a lockstep
/// executive (so every run's report has the control task's timing).
trait Inner {
    fn observe(&mut self, truth: &TruthFrame) -> anyhow::Result<()>;
    fn answer(&mut self, s: &SensorFrame) -> anyhow::Result<CommandFrame>;
}

impl Inner for OpenLoop {
    fn observe(&mut self, _: &TruthFrame) -> anyhow::Result<()> {
        Ok(())
    }
    fn answer(&mut self, s: &SensorFrame) -> anyhow::Result<CommandFrame> {
        Ok(self.step(s))
    }
}

impl Inner for Remote {
    fn observe(&mut self, truth: &TruthFrame) -> anyhow::Result<()> {
        self.side
            .publish_telemetry(truth, 0)
            .map_err(|e| anyhow::Error::new(e).context("publishing telemetry"))
    }
    fn answer(&mut self, s: &SensorFrame) -> anyhow::Result<CommandFrame> {
        self.side.send(s)?;
        let c = self.side.receive(&self.wait, GIVE_UP)?;
        anyhow::ensure!(
            c.frame == s.frame,
            "command frame {} answers sensor frame {} (gap or repeat)",
            c.frame,
            s.frame
        );
        Ok(c)
    }
}

/// What the single task reads and writes at frame boundaries.
struct Slot {
    sensors: SensorFrame,
    truth: TruthFrame,
    command: CommandFrame,
    error: Option<anyhow::Error>,
}

/// A law on its lockstep executive (see [`with_open_loop`], [`with_remote`]).
pub struct Scheduled<'a> {
    exec: Executive<'a, Slot, Lockstep, 1>,
    slot: Slot,
}

impl Law for Scheduled<'_> {
    fn observe(&mut self, truth: &TruthFrame) -> anyhow::Result<()> {
        self.slot.truth = *truth;
        Ok(())
    }

    fn answer(&mut self, s: &SensorFrame) -> anyhow::Result<CommandFrame> {
        self.slot.sensors = *s;
        self.exec.run_frame(&mut self.slot);
        match self.slot.error.take() {
            Some(e) => Err(e),
            None => Ok(self.slot.command),
        }
    }
}

impl Scheduled<'_> {
    /// The timing evidence of its executive.
    pub fn report(&self) -> TimingReport {
        self.exec.report()
    }
}

/// Runs `body` with `law` as task `name` of a lockstep executive of the flight frame: the
/// configuration of [`crate::flight::config`], wall time per task only, and no chain deadline
/// (the open-loop law and a remote DFAC are not the flight chain: the frame is their deadline).
fn with_scheduled<L: Inner, R>(
    name: &'static str,
    mut law: L,
    body: impl FnOnce(&mut Scheduled<'_>) -> anyhow::Result<R>,
) -> anyhow::Result<R> {
    let mut control = |_frame: u64, b: &mut Slot| match law
        .observe(&b.truth)
        .and_then(|()| law.answer(&b.sensors))
    {
        Ok(c) => b.command = c,
        Err(e) => b.error = Some(e),
    };
    let table = TaskTable::<Slot, 1>::builder()
        .task(TaskSpec::new(name, 1), &mut control)
        .build()
        .context("building the task table")?;
    let config = dfac_executive::Config {
        cpu_time: CpuTime::Off,
        chain_deadline: None,
        ..crate::flight::config(crate::flight::FLIGHT_PERIOD)?
    };
    let mut exec = Executive::new(table, Lockstep::new(), config);
    exec.start();
    let mut s = Scheduled {
        exec,
        slot: Slot {
            sensors: SensorFrame::default(),
            truth: TruthFrame::default(),
            command: CommandFrame::default(),
            error: None,
        },
    };
    body(&mut s)
}

/// Runs `body` with the open-loop law (ITA held at `ita_thrust_n`, MTAs idle) on its executive.
pub fn with_open_loop<R>(
    ita_thrust_n: f64,
    body: impl FnOnce(&mut Scheduled<'_>) -> anyhow::Result<R>,
) -> anyhow::Result<R> {
    with_scheduled("open_loop", OpenLoop::new(ita_thrust_n), body)
}

/// Runs `body` with the remote DFAC on its executive.
pub fn with_remote<R>(
    remote: Remote,
    body: impl FnOnce(&mut Scheduled<'_>) -> anyhow::Result<R>,
) -> anyhow::Result<R> {
    with_scheduled("dfac_remote", remote, body)
}

/// Applies `cmd` over the next frame and checks the state: the one place a run steps the plant.
#[inline]
pub fn step_plant(
    plant: &mut Plant,
    cmd: &CommandFrame,
) -> Result<(SensorFrame, TruthFrame), dfac_sim::SimError> {
    let (s, t) = plant.step(cmd);
    plant.check_state()?;
    Ok((s, t))
}

/// The plant's side of a run's outputs, accumulated in the order every command hashes them
/// (frame 0's sensors and truth; then per frame the command, the next sensors and truth): the
/// hashes and the report's columns.
pub struct PlantFrames {
    hashes: Hashes,
    columns: Columns,
}

impl PlantFrames {
    /// Starts with frame 0 (`s0`, `t0`), room for `n` frames.
    pub fn new(scn: &Scenario, n: u64, s0: &SensorFrame, t0: &TruthFrame) -> Self {
        let mut hashes = Hashes::for_mode(scn.run.mode);
        hashes.telemetry(s0, t0);
        Self {
            hashes,
            columns: Columns::with_capacity(usize::try_from(n).unwrap_or(0)),
        }
    }

    /// Records a frame: `cmd` applied, giving `s` and `t`.
    #[inline]
    pub fn record(&mut self, cmd: &CommandFrame, s: &SensorFrame, t: &TruthFrame) {
        self.hashes.command(cmd);
        self.hashes.telemetry(s, t);
        self.columns.push(s, t);
    }

    /// The command and telemetry hashes and the report's columns.
    pub fn finish(self) -> (String, String, Columns) {
        let (c, t) = self.hashes.finish();
        (c, t, self.columns)
    }
}

/// How to run, beyond the scenario: the results folder, the telemetry file, the progress bar.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Results folder (created).
    pub out_dir: std::path::PathBuf,
    /// Write every n-th frame to the telemetry file (0 = none).
    pub telemetry_every: u64,
    /// Its format: `telemetry.csv` or `telemetry.parquet`.
    pub telemetry_format: TelemetryFormat,
    /// A progress bar on stderr (hidden anyway when stderr is not a terminal).
    pub progress: bool,
}

/// What [`fly`] produced.
pub struct Flown {
    /// Frames simulated after frame 0.
    pub frames: u64,
    /// Wall time of the loop, s.
    pub wall_time_s: f64,
    /// SHA-256 of the command stream.
    pub command_hash: String,
    /// SHA-256 of the sensor and truth streams.
    pub telemetry_hash: String,
    /// Columns for the report.
    pub columns: Columns,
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

/// The lockstep plant loop: the scenario's frames, each answered by `law`, with hashes,
/// report columns, the telemetry file and the progress bar. A termination request stops it at
/// a frame boundary; the frames done stay in the telemetry file, flushed.
pub fn fly(
    plant: &mut Plant,
    scn: &Scenario,
    out: &RunOptions,
    law: &mut dyn Law,
) -> anyhow::Result<Flown> {
    let n = scn.frames();
    let file = out.telemetry_format.file_name();
    let mut telemetry = match out.telemetry_every {
        0 => None,
        every => Some(TelemetryWriter::create(
            &out.out_dir,
            every,
            out.telemetry_format,
        )?),
    };
    let pb = progress_bar(n, out.progress);
    let (mut s, mut t) = plant.initial();
    let mut frames = PlantFrames::new(scn, n, &s, &t);
    let start = Instant::now();
    let mut stopped = None;
    for i in 0..n {
        // A termination request stops the run at this frame boundary (one relaxed load).
        if let Err(e) = dfac_ipc::process::check() {
            stopped = Some(anyhow::Error::new(e).context(format!("frame {i}")));
            break;
        }
        let cmd = match law.observe(&t).and_then(|()| law.answer(&s)) {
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
        (s, t) = match step_plant(plant, &cmd) {
            Ok(st) => st,
            Err(e) => {
                stopped = Some(anyhow::Error::new(e).context("the fine model"));
                break;
            }
        };
        frames.record(&cmd, &s, &t);
        if let Some(w) = telemetry.as_mut() {
            if let Err(e) = w.row(&s, &cmd, &t) {
                stopped = Some(anyhow::Error::new(e).context(format!("writing {file}")));
                telemetry = None; // its writer is broken: nothing more to flush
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
        if let Some(w) = telemetry {
            if let Err(f) = w.finish() {
                return Err(e.context(format!("(flushing {file} failed too: {f})")));
            }
        }
        return Err(e);
    }
    let wall_time_s = start.elapsed().as_secs_f64();
    pb.finish_and_clear();
    if let Some(w) = telemetry {
        w.finish().with_context(|| format!("flushing {file}"))?;
    }
    let (command_hash, telemetry_hash, columns) = frames.finish();
    Ok(Flown {
        frames: n,
        wall_time_s,
        command_hash,
        telemetry_hash,
        columns,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Overrides;

    /// Keeps the commands another law answered with.
    struct Keep<'l, L: ?Sized> {
        law: &'l mut L,
        commands: Vec<CommandFrame>,
    }

    impl<L: Law + ?Sized> Law for Keep<'_, L> {
        fn observe(&mut self, truth: &TruthFrame) -> anyhow::Result<()> {
            self.law.observe(truth)
        }
        fn answer(&mut self, s: &SensorFrame) -> anyhow::Result<CommandFrame> {
            let c = self.law.answer(s)?;
            self.commands.push(c);
            Ok(c)
        }
    }

    /// The plant is a pure function of the scenario and the command stream: the DFAC's
    /// commands, flown again from the record, give the same hashes; a record one frame short
    /// stops the run at that frame, naming it.
    #[test]
    fn a_recorded_command_stream_re_flies_the_plant_bit_for_bit() {
        let scn = Scenario::load(
            None,
            &Overrides {
                duration_s: Some(20.0),
                ..Default::default()
            },
        )
        .unwrap();
        let opts = RunOptions {
            out_dir: std::env::temp_dir(), // telemetry_every 0: nothing is written
            telemetry_every: 0,
            telemetry_format: TelemetryFormat::Csv,
            progress: false,
        };
        let plant = || Plant::new(&scn.plant, scn.run.seed).unwrap();
        let cfg = scn.dfac_config().unwrap();
        let ((first, commands), _) = crate::flight::with_dfac(&cfg, |d| {
            let mut keep = Keep {
                law: d,
                commands: Vec::new(),
            };
            let f = fly(&mut plant(), &scn, &opts, &mut keep).unwrap();
            (f, keep.commands)
        })
        .unwrap();
        assert_eq!(commands.len(), 200);
        let again = fly(&mut plant(), &scn, &opts, &mut Recorded::new(&commands)).unwrap();
        assert_eq!(again.command_hash, first.command_hash);
        assert_eq!(again.telemetry_hash, first.telemetry_hash);
        let e = fly(
            &mut plant(),
            &scn,
            &opts,
            &mut Recorded::new(&commands[..150]),
        )
        .err()
        .unwrap();
        let e = format!("{e:#}");
        assert!(
            e.contains("frame 150") && e.contains("holds 150 commands"),
            "{e}"
        );
        // A frame number out of place is refused, not applied.
        let mut shifted = commands.clone();
        shifted[7].frame = 8;
        let e = fly(&mut plant(), &scn, &opts, &mut Recorded::new(&shifted))
            .err()
            .unwrap();
        assert!(
            format!("{e:#}").contains("command 8 stands where frame 7"),
            "{e:#}"
        );
    }
}
