//! The plant process of a wall-clock PIL run: the fine model on its own executive, the
//! command selection of [`CommandPolicy`] at each release.

use std::path::Path;
use std::time::Duration;

use anyhow::Context;

use dfac_executive::evidence::NsHistogram;
use dfac_executive::report::Distribution;
use dfac_executive::rt;
use dfac_executive::{Executive, Monotonic, OverrunPolicy, TaskSpec, TaskTable};
use dfac_ipc::transport::{mono_ns, Link, PeerState, PlantSide};
use dfac_ipc::{CommandFrame, SensorFrame, TruthFrame, FRAME_PERIOD_S};
use dfac_sim::Plant;

use super::policy::{CommandPolicy, CommandState};
use super::{LinkCounters, PlantLink, WallClock, HIST_MAX_NS, WATCH_EVERY};
use crate::driver::{step_plant, PlantFrames};
use crate::runner::{RunOptions, RunOutcome, GIVE_UP};
use crate::scenario::Scenario;
use crate::telemetry::TelemetryWriter;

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
    let mut commands = CommandPolicy::default();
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
            let sel = commands.select(due, &d, &mut counters);
            st.state = sel.state;
            if let Some(r) = sel.apply {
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
            let (s, t) = match step_plant(&mut plant, &held) {
                Ok(st) => st,
                Err(e) => {
                    *error = Some(anyhow::Error::new(e).context("the fine model"));
                    return;
                }
            };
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
    let config = wc.config(
        OverrunPolicy::CatchUp { max: u32::MAX },
        Some(Duration::from_nanos(wc.offset_ns.max(1))),
    )?;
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
    // The MBPTA only for a run that completes: a run that lost its controller ends in the
    // error without it, as soon as its partial files are written.
    let (mut timing, mbpta) = exec.report_deferred();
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
    mbpta.complete(&mut timing);
    // Hashes and columns after the run, off the real-time path.
    let mut out = PlantFrames::new(scn, n, &s0, &t0);
    for (s, c, t) in &frames {
        out.record(c, s, t);
    }
    let (command_hash, telemetry_hash, columns) = out.finish();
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

/// The telemetry file (every `opts.telemetry_every`-th frame) and link.csv of the frames done.
fn write_plant_files(
    opts: &RunOptions,
    frames: &[(SensorFrame, CommandFrame, TruthFrame)],
    stamps: &[FrameStamps],
    latency: &[u64],
) -> anyhow::Result<()> {
    if opts.telemetry_every > 0 {
        let file = opts.telemetry_format.file_name();
        let mut w =
            TelemetryWriter::create(&opts.out_dir, opts.telemetry_every, opts.telemetry_format)?;
        for (s, c, t) in frames {
            w.row(s, c, t).with_context(|| format!("writing {file}"))?;
        }
        w.finish().with_context(|| format!("flushing {file}"))?;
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
