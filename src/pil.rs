//! Wall-clock processor-in-the-loop: the plant and the controller each on their own
//! rate-monotonic executive on `CLOCK_MONOTONIC`, against one epoch, exchanging frames over the
//! iceoryx2 wall-clock link (newest frame wins, see `dfac_ipc::transport::Link`).
//!
//! Time line of frame k (period T, default 100 ms = real time; controller offset default T/2):
//!
//! * plant release `epoch + k T`: take the newest command; apply it over `[t_{k-1}, t_k]`
//!   (zero-order hold), step the fine model, publish sensor frame k stamped with the release
//!   wake-up (the sample instant);
//! * controller release `epoch + k T + offset`: take the newest sensor frame, step the DFAC,
//!   publish command k stamped with the sample instant it answers.
//!
//! When every frame is on time this is the lockstep order exactly (command k answers sensor
//! frame k and is applied over `[t_k, t_{k+1}]`), so the command stream equals `dfac run`'s bit
//! for bit. Off-nominal frames follow fixed policies, each counted:
//!
//! Controller (sensor frame k due at its release k):
//! * **fresh** (frame k arrived): the DFAC steps on it ([`Kind::Measured`]).
//! * **missing** (nothing new) or **stale** (only frames older than k arrived; they are
//!   discarded: their instant has passed): the DFAC steps on an empty frame k, no valid
//!   measurement, so the embedded model predicts ([`Kind::Predicted`]); time stays in step.
//! * **ahead** (a frame newer than k: the controller woke late): the DFAC steps through every
//!   frame number up to the newest, on the frames received (the link holds two) and
//!   predicted on the others; only the newest frame's command is sent.
//! * **gap**: frames between the last one taken and the newest were overwritten (the link
//!   keeps two) or released past (the controller overran): counted in frames; the DFAC steps
//!   predicted through the skipped frame numbers so its time base never slips.
//! * **safe mode**: after [`SAFE_AFTER`] frames in a row without a fresh frame, or at once when
//!   the liveness watch reports the plant dead, the controller latches safe mode (ITA at its
//!   last good thrust, MTAs zero, `mode::SAFE`) for the rest of the run; a dead or vanished
//!   plant then ends the run with an error (exit 4).
//!
//! Plant (command k-1 due at its release k):
//! * **fresh** (command k-1 arrived, now or kept from the release before): applied. A plant
//!   that woke late finds command k-1 together with k in the link (it holds two) and still
//!   applies k-1 over its own interval, keeping k for the next release.
//! * **stale** (only commands older than k-1 arrived, i.e. late): the newest of them is
//!   applied, counted.
//! * **ahead** (only a command newer than k-1): it is kept for its own interval, never
//!   applied early; the last applied command is held.
//! * **missing** (nothing new) or **repeat** (a frame number already applied): the last
//!   applied command is held (zero-order hold), counted.
//! * A dead or vanished controller before the last frame ends the run with an error.
//!
//! Nothing of ours on either real-time path does I/O or allocates: frames and per-frame stamps
//! go to buffers sized at start, the controller's log to a [`BackgroundRecorder`] thread,
//! liveness comes from a [`dfac_ipc::transport::PeerWatch`] thread; files are written after
//! the run. iceoryx2 0.10.0 allocates one small block per published sample (upstream issue
//! eclipse-iceoryx/iceoryx2#101); `tests/alloc_free.rs` counts both.

use std::path::Path;
use std::time::Duration;

use anyhow::Context;
use serde::{Deserialize, Serialize};

use dfac_executive::evidence::NsHistogram;
use dfac_executive::report::Distribution;
use dfac_executive::rt;
use dfac_executive::{
    Config, CpuTime, Executive, Monotonic, OverrunPolicy, Preemption, TaskSpec, TaskTable,
    TimingReport,
};
use dfac_ipc::transport::{mono_ns, ControllerSide, Link, PeerState, PlantSide, Received, Wait};
use dfac_ipc::{CommandFrame, SensorFrame, TruthFrame, FRAME_PERIOD_S};
use dfac_sim::Plant;
use dfac_tasks::DfacTasks;

use crate::link::{counters_row, COUNTERS_HEADER};
pub use crate::link::{link_section, LinkCounters, PlantLink, WallClock};
use crate::replay::{BackgroundRecorder, Kind, Record};
use crate::runner::{DfacCounters, RunOptions, RunOutcome, GIVE_UP};
use crate::scenario::Scenario;
use crate::telemetry::{Columns, CsvWriter, Hashes};

/// Frames in a row without a fresh sensor frame after which the controller enters safe mode
/// (three frames, the detection window of a dead peer).
pub const SAFE_AFTER: u32 = 3;

/// How often the liveness watch polls the node registry.
pub const WATCH_EVERY: Duration = Duration::from_millis(10);

/// Upper bound of the latency histograms (10 s: far above any frame).
const HIST_MAX_NS: u64 = 10_000_000_000;

impl WallClock {
    fn check(&self) -> anyhow::Result<()> {
        anyhow::ensure!(self.period_ns > 0, "wall-clock period must be > 0 (got 0)");
        anyhow::ensure!(
            self.offset_ns < self.period_ns,
            "controller offset {} ns must be below the period {} ns",
            self.offset_ns,
            self.period_ns
        );
        Ok(())
    }

    fn config(&self, overrun: OverrunPolicy) -> anyhow::Result<Config> {
        let period = dfac_executive::FramePeriod::new(Duration::from_nanos(self.period_ns))
            .map_err(|e| anyhow::anyhow!("wall-clock period: {e:?}"))?;
        Ok(Config {
            period,
            overrun,
            cpu_time: CpuTime::PerTask,
            ..Config::default()
        })
    }

    /// Err when this side is ready only after its first release.
    fn ready_before(&self, first_release_ns: u64, who: &str) -> anyhow::Result<()> {
        let now = mono_ns();
        anyhow::ensure!(
            now < first_release_ns,
            "the {who} was ready {:.1} ms after its first release (epoch + offset): give a \
             longer start-up delay",
            (now - first_release_ns) as f64 / 1e6
        );
        Ok(())
    }
}

/// How the plant found the command due at a release (one [`LinkCounters`] field each).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
enum CommandState {
    /// The due command, applied.
    Fresh,
    /// Only older ones, the newest applied late.
    Stale,
    /// Nothing usable (nothing new, or only repeats): the last command held.
    #[default]
    Missing,
    /// Only a newer one, kept for its own interval; the last command held.
    Ahead,
}

impl CommandState {
    fn name(self) -> &'static str {
        match self {
            Self::Fresh => "fresh",
            Self::Stale => "stale",
            Self::Missing => "missing",
            Self::Ahead => "ahead",
        }
    }
}

/// Per-frame stamps of the plant, written to `link.csv` after the run.
#[derive(Clone, Copy, Debug, Default)]
struct FrameStamps {
    /// How command k-1 was found.
    state: CommandState,
    /// Command frame applied.
    applied: u64,
    sample_to_command_ns: u64,
    end_to_end_ns: u64,
}

/// The plant process of a wall-clock PIL run.
pub fn plant(
    scn: &Scenario,
    opts: &RunOptions,
    run_id: &str,
    wc: &WallClock,
) -> anyhow::Result<RunOutcome> {
    wc.check()?;
    let mut plant = Plant::new(&scn.plant, scn.run.seed).context("building the fine model")?;
    let ita_thrust_n = plant.orbit_mean_drag();
    let side = PlantSide::plant(run_id, Link::WallClock)
        .context("opening the plant's iceoryx2 services")?;
    side.connect(GIVE_UP)
        .context("waiting for the controller process")?;
    let watch = side
        .watch(WATCH_EVERY)
        .context("starting the liveness watch")?;
    let n = scn.frames();
    let (s0, t0) = plant.initial();
    // Everything the loop writes, allocated now.
    let mut frames: Vec<(SensorFrame, CommandFrame, TruthFrame)> = Vec::with_capacity(n as usize);
    let mut stamps: Vec<FrameStamps> = Vec::with_capacity(n as usize);
    let mut e2e = NsHistogram::new(HIST_MAX_NS);
    let mut s2c = NsHistogram::new(HIST_MAX_NS);
    let mut s2p = NsHistogram::new(HIST_MAX_NS);
    let mut counters = LinkCounters::default();
    let mut held = CommandFrame::default();
    let mut pending: Option<Received<CommandFrame>> = None;
    let mut last_seen: Option<u64> = None;
    let mut error: Option<anyhow::Error> = None;

    let mut task = |k: u64, error: &mut Option<anyhow::Error>| {
        if error.is_some() || k > n {
            return;
        }
        if let Err(e) = dfac_ipc::process::check() {
            *error = Some(anyhow::Error::new(e).context(format!("release {k}")));
            return;
        }
        if let Some([_, ms]) = wc.late_plant.filter(|[f, _]| *f == k) {
            std::thread::sleep(Duration::from_millis(ms)); // fault injection only
        }
        let woke = mono_ns();
        if k > 0 {
            let due = k - 1;
            let mut st = FrameStamps::default();
            let d = match side.drain() {
                Ok(d) => d,
                Err(e) => {
                    *error = Some(anyhow::Error::new(e).context(format!("frame {k}")));
                    return;
                }
            };
            counters.superseded += u64::from(d.superseded);
            // Candidates in arrival order: one kept from the last release (it was ahead, so
            // not older than due), then what arrived since. Frames already seen are repeats;
            // every candidate is newer than anything applied.
            let mut cands: [Option<Received<CommandFrame>>; 3] = [pending.take(), None, None];
            for (slot, r) in [d.previous, d.newest].into_iter().enumerate() {
                let Some(r) = r else { continue };
                let f = r.frame.frame;
                if last_seen.is_some_and(|l| f <= l) {
                    counters.repeated += 1;
                    continue;
                }
                counters.gap_frames += f - last_seen.map_or(0, |l| l + 1);
                last_seen = Some(f);
                cands[slot + 1] = Some(r);
            }
            let on_time = cands
                .iter()
                .flatten()
                .find(|c| c.frame.frame == due)
                .copied();
            let late = cands
                .iter()
                .flatten()
                .rev()
                .find(|c| c.frame.frame < due)
                .copied();
            pending = cands
                .iter()
                .flatten()
                .filter(|c| c.frame.frame > due)
                .min_by_key(|c| c.frame.frame)
                .copied();
            let apply = if on_time.is_some() {
                st.state = CommandState::Fresh;
                on_time
            } else if late.is_some() {
                st.state = CommandState::Stale;
                late
            } else {
                if pending.is_some() {
                    st.state = CommandState::Ahead;
                }
                None
            };
            if let Some(r) = apply {
                held = r.frame;
                // A command answered on a prediction has no sample instant (origin 0).
                let o = r.stamp.origin_ns;
                if o != 0 {
                    st.sample_to_command_ns = r.stamp.sent_ns.saturating_sub(o);
                    st.end_to_end_ns = woke.saturating_sub(o);
                    s2c.record(st.sample_to_command_ns);
                    e2e.record(st.end_to_end_ns);
                }
            }
            match st.state {
                CommandState::Fresh => counters.fresh += 1,
                CommandState::Stale => counters.stale += 1,
                CommandState::Ahead => counters.ahead += 1,
                CommandState::Missing => counters.missing += 1,
            }
            if st.state == CommandState::Missing
                && !matches!(watch.state(), PeerState::Alive | PeerState::Unknown)
            {
                *error = Some(
                    anyhow::Error::new(side.gone(watch.state()))
                        .context(format!("command {due} due at frame {k}")),
                );
                return;
            }
            st.applied = held.frame;
            let (s, t) = plant.step(&held);
            if let Err(e) = plant.check_state() {
                *error = Some(anyhow::Error::new(e).context("the fine model"));
                return;
            }
            frames.push((s, held, t));
            stamps.push(st);
        }
        if k == n {
            return;
        }
        // Frame k: its truth to the monitors (a dropped sensor frame is a link fault; the
        // truth is still published), its sensors to the controller.
        let (sensors, truth) = frames.last().map_or((&s0, &t0), |f| (&f.0, &f.2));
        if let Err(e) = side.publish_telemetry(truth, woke) {
            *error = Some(anyhow::Error::new(e).context(format!("telemetry frame {k}")));
            return;
        }
        let dropped = wc
            .drop_sensor_frames
            .is_some_and(|[a, b]| (a..=b).contains(&k));
        if !dropped {
            if let Err(e) = side.send_from(sensors, woke) {
                *error = Some(anyhow::Error::new(e).context(format!("sensor frame {k}")));
                return;
            }
            s2p.record(mono_ns() - woke);
        }
    };
    let table = TaskTable::<Option<anyhow::Error>, 1>::builder()
        .task(TaskSpec::new("plant", 1), &mut task)
        .build()
        .context("building the task table")?;
    // Every frame of simulated time must be computed: a late frame runs late, never skipped.
    let config = wc.config(OverrunPolicy::CatchUp { max: u32::MAX })?;
    let rt_report = rt::apply(&wc.rt);
    let mut exec = Executive::new(table, Monotonic::at_epoch(wc.epoch_ns), config);
    wc.ready_before(wc.epoch_ns, "plant")?;
    // Release latency per frame k, for link.csv (allocated now, n + 1 releases).
    let mut latency: Vec<u64> = Vec::with_capacity(n as usize + 1);
    while exec.next_frame() <= n {
        let o = exec.run_frame(&mut error);
        latency.push(o.latency_ns());
        if error.is_some() {
            break;
        }
    }
    // From frame 0's release (the start-up delay before the epoch is not the run's).
    let wall_time_s = mono_ns().saturating_sub(wc.epoch_ns) as f64 / 1e9;
    let mut timing = exec.report(50);
    timing.rt = Some(rt_report);
    drop(exec);
    rt::reset_policy();
    drop(watch);
    // After the run (also one that stopped: the frames done are kept): CSVs.
    let files = write_plant_files(opts, &frames, &stamps, &latency);
    if let Some(e) = error {
        return Err(match files {
            Ok(()) => e,
            Err(f) => e.context(format!("(writing the partial results failed too: {f:#})")),
        });
    }
    files?;
    let mut hashes = Hashes::default();
    let mut columns = Columns::with_capacity(frames.len());
    hashes.telemetry(&s0, &t0);
    for (s, c, t) in &frames {
        hashes.command(c);
        hashes.telemetry(s, t);
        columns.push(s, t);
    }
    let (command_hash, telemetry_hash) = hashes.finish();
    Ok(RunOutcome {
        frames: n,
        sim_time_s: n as f64 * FRAME_PERIOD_S,
        wall_time_s,
        ita_thrust_n,
        command_hash,
        telemetry_hash,
        columns,
        counters: None,
        timing,
        link: Some(PlantLink {
            wall_clock: wc.clone(),
            commands: counters,
            end_to_end: Distribution::of(&e2e),
            sample_to_command: Distribution::of(&s2c),
            sample_to_publish: Distribution::of(&s2p),
        }),
    })
}

/// telemetry.csv (every `opts.telemetry_every`-th frame) and link.csv of the frames done.
fn write_plant_files(
    opts: &RunOptions,
    frames: &[(SensorFrame, CommandFrame, TruthFrame)],
    stamps: &[FrameStamps],
    latency: &[u64],
) -> anyhow::Result<()> {
    if opts.telemetry_every > 0 {
        let path = opts.out_dir.join("telemetry.csv");
        let mut w = CsvWriter::create(&path, opts.telemetry_every)
            .with_context(|| format!("creating {}", path.display()))?;
        for (s, c, t) in frames {
            w.row(s, c, t).context("writing telemetry.csv")?;
        }
        w.finish().context("flushing telemetry.csv")?;
    }
    write_link_csv(&opts.out_dir.join("link.csv"), stamps, latency)
}

fn write_link_csv(path: &Path, stamps: &[FrameStamps], latency: &[u64]) -> anyhow::Result<()> {
    use std::io::Write;
    let f = crate::results::create_file(path)
        .with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    writeln!(
        w,
        "frame,command_state,command_applied,sample_to_command_ns,end_to_end_ns,plant_release_latency_ns"
    )?;
    // Row k: the plant's release k (stamps[k - 1]; latency[k]).
    for (i, s) in stamps.iter().enumerate() {
        writeln!(
            w,
            "{},{},{},{},{},{}",
            i + 1,
            s.state.name(),
            s.applied,
            s.sample_to_command_ns,
            s.end_to_end_ns,
            latency.get(i + 1).copied().unwrap_or(0)
        )?;
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))
}

/// What the controller of a wall-clock run did.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ControllerLink {
    /// Sensor frames due at the controller's releases.
    pub sensors: LinkCounters,
    /// Frames answered by kind.
    pub measured: u64,
    /// Frames the DFAC stepped on predicted (empty) inputs.
    pub predicted: u64,
    /// Frames answered in safe mode.
    pub safe: u64,
    /// First safe-mode frame, if any.
    pub safe_from_frame: Option<u64>,
    /// Sensor sample to the controller taking the frame at its release.
    pub sensor_age: Distribution,
    /// Log records dropped (recorder queue full): the log replays completely only at 0.
    pub records_dropped: u64,
}

/// What the controller process of a PIL run did (lockstep or wall clock); its
/// `controller.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ControllerOutcome {
    /// Frames answered.
    pub frames: u64,
    /// SHA-256 of the command stream it sent.
    pub command_hash: String,
    /// Its executive's timing evidence (lockstep: the DFAC's task set; wall clock: the link
    /// release, whose DFAC steps are in `dfac_tasks`).
    pub timing: TimingReport,
    /// Wall clock: the DFAC's task set, stepped inside the link release on its own
    /// (lockstep-released, cyclic) executive, one step per frame number.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dfac_tasks: Option<TimingReport>,
    /// DFAC counters.
    #[serde(rename = "dfac_counters")]
    pub counters: DfacCounters,
    /// Wall-clock link statistics (None in lockstep).
    pub link: Option<ControllerLink>,
    /// Wall clock: (release, its latency in ns) per executive frame, for `controller.csv`.
    #[serde(skip)]
    pub release_latency: Vec<(u64, u64)>,
}

impl ControllerOutcome {
    /// Write the per-release latencies as CSV (nothing in lockstep).
    pub fn write_csv(&self, path: &Path) -> anyhow::Result<()> {
        use std::io::Write;
        if self.release_latency.is_empty() {
            return Ok(());
        }
        let f = crate::results::create_file(path)
            .with_context(|| format!("creating {}", path.display()))?;
        let mut w = std::io::BufWriter::new(f);
        writeln!(w, "release,controller_release_latency_ns")?;
        for (k, l) in &self.release_latency {
            writeln!(w, "{k},{l}")?;
        }
        w.flush()
            .with_context(|| format!("writing {}", path.display()))
    }
}

/// The controller process of a lockstep PIL run `run_id`: the DFAC on the executive (lockstep
/// clock, released by each sensor frame), answering `scn.frames()` frames.
///
/// With `record`, every sensor frame received and the command sent are written to that log
/// (see `replay`); in lockstep the file is written between frames, off any deadline.
pub fn lockstep_controller(
    scn: &Scenario,
    run_id: &str,
    wait: Wait,
    record: Option<&Path>,
) -> anyhow::Result<ControllerOutcome> {
    let mut recorder = match record {
        Some(p) => Some(crate::replay::Recorder::create(p, &scn.to_toml())?),
        None => None,
    };
    let cfg = scn.dfac_config().context("configuring the DFAC")?;
    let mut tasks = DfacTasks::new(&cfg).context("building the DFAC")?;
    let side = ControllerSide::controller(run_id, Link::Lockstep)
        .context("opening the controller's iceoryx2 services")?;
    side.connect(GIVE_UP)
        .context("waiting for the plant process")?;
    let mut view = dfac_tasks::Bus::default();
    let mut wired = crate::flight::wire(&mut tasks);
    let mut exec = crate::flight::lockstep(crate::flight::table(&mut wired, &mut view)?);
    let mut bus = dfac_tasks::Bus::default();
    let mut hashes = Hashes::default();
    let n = scn.frames();
    let mut lost: Option<(u64, dfac_ipc::transport::TransportError)> = None;
    let mut stopped: Option<anyhow::Error> = None;
    for i in 0..n {
        if let Err(e) = dfac_ipc::process::check() {
            stopped = Some(anyhow::Error::new(e).context(format!("before sensor frame {i}")));
            break;
        }
        let s = match side.receive(&wait, GIVE_UP) {
            Ok(s) => s,
            Err(e @ dfac_ipc::transport::TransportError::PeerGone { .. }) => {
                lost = Some((i, e));
                break;
            }
            Err(e) => {
                // A blocking wait ended by the termination signal (EINTR): the stop, not a
                // link failure.
                let e = match dfac_ipc::process::check() {
                    Err(stop) => anyhow::Error::new(e).context(stop),
                    Ok(()) => anyhow::Error::new(e),
                };
                stopped = Some(e.context(format!("waiting for sensor frame {i}")));
                break;
            }
        };
        anyhow::ensure!(
            s.frame == i,
            "sensor frame {} received where {i} was due (gap or repeat)",
            s.frame
        );
        let c = crate::flight::step(&mut exec, &mut bus, &s);
        hashes.command(&c);
        side.send(&c)
            .with_context(|| format!("sending command frame {i}"))?;
        if let Some(r) = recorder.as_mut() {
            r.record(&s, &c)?;
        }
    }
    let timing = exec.report(50);
    drop(exec);
    drop(wired);
    if let Some((i, e)) = lost {
        // The plant is gone: safe mode (ITA at its last good thrust, MTAs zero), sent in case
        // anything still listens, recorded, and the run ends with the reason.
        let safe =
            dfac_tasks::dfac::safe_command(&bus.command, i, i as f64 * dfac_ipc::FRAME_PERIOD_S);
        let _ = side.send(&safe);
        if let Some(mut r) = recorder {
            r.write(&crate::replay::Record {
                kind: crate::replay::Kind::Safe,
                sensors: SensorFrame {
                    frame: i,
                    time: safe.time,
                    ..SensorFrame::default()
                },
                command: safe,
            })?;
            r.finish()?;
        }
        let e = match dfac_ipc::process::check() {
            // Stopped together with its plant: the stop is the reason.
            Err(stop) => anyhow::Error::new(e).context(stop),
            Ok(()) => anyhow::Error::new(e),
        };
        return Err(e.context(format!(
            "safe mode from frame {i} (ITA held at {:.3} mN, MTAs zero)",
            safe.ita_thrust * 1e3
        )));
    }
    if let Some(r) = recorder {
        // Stopped: the frames answered so far stay a complete, replayable log.
        r.finish()?;
    }
    if let Some(e) = stopped {
        return Err(e);
    }
    let (command_hash, _) = hashes.finish();
    Ok(ControllerOutcome {
        frames: n,
        command_hash,
        timing,
        counters: tasks.counters(),
        dfac_tasks: None,
        link: None,
        release_latency: Vec::new(),
    })
}

/// The controller process of a wall-clock PIL run: the DFAC on its own executive, released
/// `offset` after the plant, answering frames `0..scn.frames()`.
pub fn controller(
    scn: &Scenario,
    run_id: &str,
    wc: &WallClock,
    record: Option<&Path>,
) -> anyhow::Result<ControllerOutcome> {
    wc.check()?;
    let mut recorder = match record {
        Some(p) => Some(BackgroundRecorder::create(p, &scn.to_toml())?),
        None => None,
    };
    let cfg = scn.dfac_config().context("configuring the DFAC")?;
    let mut tasks = DfacTasks::new(&cfg).context("building the DFAC")?;
    let mut view = dfac_tasks::Bus::default();
    let mut wired = crate::flight::wire(&mut tasks);
    // The DFAC's task set is stepped once per frame number inside the link release (a late
    // release catches up with predicted steps), so it runs on an executive released by those
    // steps, cyclic: its LET correction runs inline after the 10 Hz chain.
    let mut dfac = crate::flight::lockstep(crate::flight::table(&mut wired, &mut view)?);
    let mut dbus = dfac_tasks::Bus::default();
    let side = ControllerSide::controller(run_id, Link::WallClock)
        .context("opening the controller's iceoryx2 services")?;
    side.connect(GIVE_UP)
        .context("waiting for the plant process")?;
    let watch = side
        .watch(WATCH_EVERY)
        .context("starting the liveness watch")?;
    let n = scn.frames();
    let mut commands: Vec<CommandFrame> = Vec::with_capacity(n as usize);
    let mut age = NsHistogram::new(HIST_MAX_NS);
    let mut link = ControllerLink {
        sensors: LinkCounters::default(),
        measured: 0,
        predicted: 0,
        safe: 0,
        safe_from_frame: None,
        sensor_age: Distribution::default(),
        records_dropped: 0,
    };
    // The last frame number the DFAC stepped on (None before frame 0).
    let mut stepped: Option<u64> = None;
    let mut last_taken: Option<u64> = None;
    let mut without_fresh = 0u32;
    let mut stu_unit = 0u32;
    let mut error: Option<anyhow::Error> = None;

    for o in &wc.overrun {
        dfac.inject(&o.task, Duration::from_secs_f64(o.ms * 1e-3), o.frame)
            .map_err(|e| anyhow::anyhow!("--overrun {}: {e}", o.task))?;
    }
    // The LET correction on its own thread one priority below this one (the link release
    // and the 10 Hz chain), so an overrunning correction is preempted by the next release.
    let preemption = Preemption {
        dispatcher_priority: wc.rt.fifo_priority,
        cpu: wc.rt.cpu,
    };
    let (body, let_rt) = dfac.run_preemptive(
        preemption,
        |dfac| -> anyhow::Result<(TimingReport, Vec<(u64, u64)>)> {
            let mut task = |k: u64, error: &mut Option<anyhow::Error>| {
                if error.is_some() || k >= n {
                    return;
                }
                if let Err(e) = dfac_ipc::process::check() {
                    *error = Some(anyhow::Error::new(e).context(format!("release {k}")));
                    return;
                }
                let d = match side.drain() {
                    Ok(d) => d,
                    Err(e) => {
                        *error = Some(anyhow::Error::new(e).context(format!("frame {k}")));
                        return;
                    }
                };
                // What arrived since the last release, in order; frames already taken are repeats.
                let mut got: [Option<Received<SensorFrame>>; 2] = [None, None];
                for (slot, r) in [d.previous, d.newest].into_iter().enumerate() {
                    let Some(r) = r else { continue };
                    let f = r.frame.frame;
                    if last_taken.is_some_and(|l| f <= l) {
                        link.sensors.repeated += 1;
                        continue;
                    }
                    link.sensors.gap_frames += f - last_taken.map_or(0, |l| l + 1);
                    last_taken = Some(f);
                    got[slot] = Some(r);
                }
                let newest = got.iter().flatten().map(|r| r.frame.frame).max();
                // Answer up to the newest frame number known (k, or later if this release is late);
                // never a frame already answered.
                let first = stepped.map_or(0, |s| s + 1);
                let target = newest.map_or(k, |f| f.max(k));
                if target < first {
                    return; // frame k was answered at an earlier, late-running release
                }
                link.sensors.superseded += u64::from(d.superseded);
                let frame_of = |j: u64| got.iter().flatten().find(|r| r.frame.frame == j).copied();
                if let Some(r) = frame_of(k) {
                    link.sensors.fresh += 1;
                    age.record(r.taken_ns.saturating_sub(r.stamp.origin_ns));
                } else if newest.is_some_and(|f| f > k) {
                    link.sensors.ahead += 1;
                } else if newest.is_some() {
                    link.sensors.stale += 1;
                } else {
                    link.sensors.missing += 1;
                }
                let measured_any = (first..=target).any(|j| frame_of(j).is_some());
                without_fresh = if measured_any { 0 } else { without_fresh + 1 };
                let peer = watch.state();
                let peer_lost = !matches!(peer, PeerState::Alive | PeerState::Unknown);
                if link.safe_from_frame.is_none() && (without_fresh >= SAFE_AFTER || peer_lost) {
                    link.safe_from_frame = Some(target);
                }
                let empty = |frame: u64, stu_unit: u32| SensorFrame {
                    frame,
                    time: frame as f64 * FRAME_PERIOD_S,
                    stu_unit,
                    ..SensorFrame::default()
                };
                let mut push = |kind: Kind, s: SensorFrame, c: CommandFrame| {
                    if let Some(r) = recorder.as_mut() {
                        r.push(Record {
                            kind,
                            sensors: s,
                            command: c,
                        });
                    }
                };
                let (command, origin) = if link.safe_from_frame.is_some() {
                    let c = dfac_tasks::dfac::safe_command(
                        &dbus.command,
                        target,
                        target as f64 * FRAME_PERIOD_S,
                    );
                    link.safe += 1;
                    push(Kind::Safe, empty(target, stu_unit), c);
                    (c, 0)
                } else {
                    // Every frame number from the last answered to the target, so the DFAC's time
                    // base never slips: on the frame received, or predicted on an empty one. Only
                    // the target's command is sent (the others' instants have passed).
                    let mut last = (CommandFrame::default(), 0);
                    for j in first..=target {
                        let (s, kind, origin) = match frame_of(j) {
                            Some(r) => {
                                stu_unit = r.frame.stu_unit;
                                (r.frame, Kind::Measured, r.stamp.origin_ns)
                            }
                            None => (empty(j, stu_unit), Kind::Predicted, 0),
                        };
                        let c = crate::flight::step(&mut *dfac, &mut dbus, &s);
                        match kind {
                            Kind::Measured => link.measured += 1,
                            _ => link.predicted += 1,
                        }
                        push(kind, s, c);
                        last = (c, origin);
                    }
                    last
                };
                stepped = Some(target);
                commands.push(command);
                let sent = side.send_from(&command, origin);
                if peer_lost {
                    *error = Some(anyhow::Error::new(side.gone(peer)).context(format!(
                        "safe mode from frame {} (ITA held at {:.3} mN, MTAs zero)",
                        link.safe_from_frame.unwrap_or(target),
                        command.ita_thrust * 1e3
                    )));
                } else if let Err(e) = sent {
                    *error = Some(anyhow::Error::new(e).context(format!("command frame {target}")));
                }
            };
            let table = TaskTable::<Option<anyhow::Error>, 1>::builder()
                .task(TaskSpec::new("dfac", 1), &mut task)
                .build()
                .context("building the task table")?;
            // A frame that overruns drops the passed releases; the next release catches the DFAC's
            // time base up with predicted steps (counted as gap frames).
            let config = wc.config(OverrunPolicy::Skip)?;
            let rt_report = rt::apply(&wc.rt);
            let first = wc.epoch_ns + wc.offset_ns;
            let mut exec = Executive::new(table, Monotonic::at_epoch(first), config);
            wc.ready_before(first, "controller")?;
            let mut release_latency: Vec<(u64, u64)> = Vec::with_capacity(n as usize);
            while exec.next_frame() < n {
                let o = exec.run_frame(&mut error);
                release_latency.push((o.frame, o.latency_ns()));
                if error.is_some() {
                    break;
                }
            }
            let mut timing = exec.report(50);
            timing.rt = Some(rt_report);
            drop(exec);
            Ok((timing, release_latency))
        },
    );
    for r in &let_rt {
        for line in r.refusals() {
            eprintln!("controller (LET thread): {line}");
        }
    }
    let (timing, release_latency) = body?;
    let dfac_timing = dfac.report(50);
    drop(dfac);
    drop(wired);
    rt::reset_policy();
    drop(watch);
    if let Some(r) = recorder {
        link.records_dropped = r.finish()?;
    }
    if let Some(e) = error {
        return Err(e);
    }
    link.sensor_age = Distribution::of(&age);
    let mut hashes = Hashes::default();
    for c in &commands {
        hashes.command(c);
    }
    let (command_hash, _) = hashes.finish();
    Ok(ControllerOutcome {
        frames: commands.len() as u64,
        command_hash,
        timing,
        counters: tasks.counters(),
        dfac_tasks: Some(dfac_timing),
        link: Some(link),
        release_latency,
    })
}

/// The report section of the controller process (its `controller.json`), appended to the
/// plant's `report.md` by `dfac pil`.
pub fn controller_section(c: &ControllerOutcome) -> String {
    let mut s = String::from("\n## Controller process\n\n");
    s.push_str(&format!(
        "{} frames answered, command hash `{}`.\n\n",
        c.frames, c.command_hash
    ));
    if let Some(l) = &c.link {
        s.push_str(COUNTERS_HEADER);
        s.push_str(&counters_row("sensor frames at the controller", &l.sensors));
        s.push_str(&format!(
            "\nDFAC steps on measured frames {}, on predicted frames {}; safe-mode frames {}{}; \
             log records dropped {}.\n\n",
            l.measured,
            l.predicted,
            l.safe,
            l.safe_from_frame
                .map_or(String::new(), |f| format!(" (from frame {f})")),
            l.records_dropped
        ));
        s.push_str("| us | count | min | p50 | p99 | p99.99 | max | mean |\n|---|---|---|---|---|---|---|---|\n");
        s.push_str(&dfac_executive::markdown::dist_row(
            "sensor sample to taken at release",
            &l.sensor_age,
        ));
    }
    let title = match c.timing.clock {
        dfac_executive::ClockKind::Lockstep => "lockstep clock, host execution times",
        dfac_executive::ClockKind::Monotonic => "wall clock",
    };
    s.push_str(&format!("\n### Timing (controller executive, {title})\n\n"));
    s.push_str(&dfac_executive::markdown::timing_section(&c.timing));
    if let Some(t) = &c.dfac_tasks {
        s.push_str(
            "\n### The DFAC's task set in the controller (stepped in the link release, host \
             execution times)\n\n",
        );
        s.push_str(&dfac_executive::markdown::timing_section(t));
    }
    s
}
