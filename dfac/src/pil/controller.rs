//! The controller process of a PIL run: the DFAC's task set, lockstep (released by each
//! sensor frame) or on the wall clock with the [`SensorPolicy`] at each release.

use std::path::Path;

use anyhow::Context;
use serde::{Deserialize, Serialize};

use dfac_executive::evidence::NsHistogram;
use dfac_executive::report::Distribution;
use dfac_executive::rt;
use dfac_executive::{
    Executive, Monotonic, OverrunPolicy, Preemption, TaskSpec, TaskTable, TimingReport,
};
use dfac_ipc::transport::{ControllerSide, Link, PeerState, Wait};
use dfac_ipc::{CommandFrame, SensorFrame, FRAME_PERIOD_S};

use super::policy::{SensorPolicy, SensorState};
use super::{LinkCounters, WallClock, HIST_MAX_NS, WATCH_EVERY};
use crate::link::{counters_row, COUNTERS_HEADER};
use crate::replay::{BackgroundRecorder, Kind, Record};
use crate::runner::{DfacCounters, GIVE_UP};
use crate::scenario::Scenario;
use crate::telemetry::Hashes;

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
        Some(p) => Some(
            crate::replay::Recorder::create(p, &scn.to_toml())
                .with_context(|| format!("creating the log {}", p.display()))?,
        ),
        None => None,
    };
    let cfg = scn.dfac_config().context("configuring the DFAC")?;
    let side = ControllerSide::controller(run_id, Link::Lockstep)
        .context("opening the controller's iceoryx2 services")?;
    side.connect(GIVE_UP)
        .context("waiting for the plant process")?;
    let mut hashes = Hashes::for_mode(scn.run.mode);
    let n = scn.frames();
    let mut lost: Option<(u64, dfac_ipc::transport::TransportError, CommandFrame)> = None;
    let mut stopped: Option<anyhow::Error> = None;
    let (answered, tasks) = crate::flight::with_dfac(&cfg, |dfac| -> anyhow::Result<_> {
        for i in 0..n {
            if let Err(e) = dfac_ipc::process::check() {
                stopped = Some(anyhow::Error::new(e).context(format!("before sensor frame {i}")));
                break;
            }
            let s = match side.receive(&wait, GIVE_UP) {
                Ok(s) => s,
                Err(e @ dfac_ipc::transport::TransportError::PeerGone { .. }) => {
                    // Safe mode (ITA at its last good thrust, MTAs zero) from this frame.
                    lost = Some((i, e, dfac.safe(i, i as f64 * dfac_ipc::FRAME_PERIOD_S)));
                    break;
                }
                Err(e) => {
                    // A blocking wait ended by the termination signal (EINTR): the stop, not
                    // a link failure.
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
            let c = dfac.step(&s);
            hashes.command(&c);
            side.send(&c)
                .with_context(|| format!("sending command frame {i}"))?;
            if let Some(r) = recorder.as_mut() {
                r.record(&s, &c)
                    .with_context(|| format!("recording frame {i} in the log"))?;
            }
        }
        // The MBPTA waits: a lost plant gets its safe-mode command first (and no MBPTA at all,
        // the run ends in the error), a complete run gets it below.
        Ok(dfac.report_deferred())
    })?;
    let (mut timing, mbpta) = answered?;
    if let Some((i, e, safe)) = lost {
        // The plant is gone: safe mode, sent in case anything still listens, recorded, and
        // the run ends with the reason.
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
            r.finish().context("finishing the log")?;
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
        r.finish().context("finishing the log")?;
    }
    if let Some(e) = stopped {
        return Err(e);
    }
    let (command_hash, _) = hashes.finish();
    mbpta.complete(&mut timing);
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
        Some(p) => Some(
            BackgroundRecorder::create(p, &scn.to_toml())
                .with_context(|| format!("creating the log {}", p.display()))?,
        ),
        None => None,
    };
    let cfg = scn.dfac_config().context("configuring the DFAC")?;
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
    let mut sensors = SensorPolicy::default();
    let mut stu_unit = 0u32;
    let mut error: Option<anyhow::Error> = None;
    // The DFAC's task set is stepped once per frame number inside the link release (a late
    // release catches up with predicted steps), so it runs on a lockstep executive released by
    // those steps, with the run's period (its chain deadline is the run's): its LET
    // correction on a thread of its own, preempted by the next link release.
    let (r, tasks) = crate::flight::with_dfac_at(&cfg, wc.period(), |dfac| -> anyhow::Result<_> {
        for o in &wc.overrun {
            dfac.inject(o)?;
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
                    let peer = watch.state();
                    let peer_lost = !matches!(peer, PeerState::Alive | PeerState::Unknown);
                    let Some(plan) = sensors.plan(k, &d, peer_lost, &mut link.sensors) else {
                        return; // frame k was answered at an earlier, late-running release
                    };
                    if plan.state == SensorState::Fresh {
                        if let Some(r) = plan.frame(k) {
                            age.record(r.taken_ns.saturating_sub(r.stamp.origin_ns));
                        }
                    }
                    link.safe_from_frame = sensors.safe_from();
                    let (first, target) = (plan.first, plan.target);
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
                    let (command, origin) = if plan.safe {
                        let c = dfac.safe(target, target as f64 * FRAME_PERIOD_S);
                        link.safe += 1;
                        push(Kind::Safe, empty(target, stu_unit), c);
                        (c, 0)
                    } else {
                        // Every frame number from the last answered to the target, so the DFAC's time
                        // base never slips: on the frame received, or predicted on an empty one. Only
                        // the target's command is sent (the others' instants have passed).
                        let mut last = (CommandFrame::default(), 0);
                        for j in first..=target {
                            let (s, kind, origin) = match plan.frame(j) {
                                Some(r) => {
                                    stu_unit = r.frame.stu_unit;
                                    (r.frame, Kind::Measured, r.stamp.origin_ns)
                                }
                                None => (empty(j, stu_unit), Kind::Predicted, 0),
                            };
                            let c = dfac.step(&s);
                            match kind {
                                Kind::Measured => link.measured += 1,
                                _ => link.predicted += 1,
                            }
                            push(kind, s, c);
                            last = (c, origin);
                        }
                        last
                    };
                    commands.push(command);
                    let sent = side.send_from(&command, origin);
                    if peer_lost {
                        *error = Some(anyhow::Error::new(side.gone(peer)).context(format!(
                            "safe mode from frame {} (ITA held at {:.3} mN, MTAs zero)",
                            link.safe_from_frame.unwrap_or(target),
                            command.ita_thrust * 1e3
                        )));
                    } else if let Err(e) = sent {
                        *error =
                            Some(anyhow::Error::new(e).context(format!("command frame {target}")));
                    }
                };
                let table = TaskTable::<Option<anyhow::Error>, 1>::builder()
                    .task(TaskSpec::new("dfac", 1), &mut task)
                    .build()
                    .context("building the task table")?;
                // A frame that overruns drops the passed releases; the next release catches the DFAC's
                // time base up with predicted steps (counted as gap frames).
                let config = wc.config(OverrunPolicy::Skip, None)?;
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
                let mut timing = exec.report();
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
        let dfac_timing = dfac.report();
        Ok((timing, release_latency, dfac_timing))
    })?;
    let (timing, release_latency, dfac_timing) = r?;
    rt::reset_policy();
    drop(watch);
    if let Some(r) = recorder {
        link.records_dropped = r.finish().context("finishing the log")?;
    }
    if let Some(e) = error {
        return Err(e);
    }
    link.sensor_age = Distribution::of(&age);
    let mut hashes = Hashes::for_mode(scn.run.mode);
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
