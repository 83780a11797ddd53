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
//! [`TimingReport`](dfac_executive::TimingReport) with the real-time set-up, the arguments,
//! the machine), `timing.md` (the tables of [`dfac_executive::markdown::timing_section`]),
//! `release_latency.svg` and `release_latency.csv` (a 1 us bin histogram of the release
//! latency; bins are truncated to whole microseconds as cyclictest does),
//! `release_latency_frames.csv` (every scheduled release's latency in ns, in release order, for
//! exact pooled quantiles; a release skipped by the overrun policy is counted at its lateness,
//! see [`ExactLatency`]), `telemetry.csv` (the records of the `telemetry` task) and
//! `events.log` (the executive's overrun and budget events).
//!
//! Modules by concern: `args` (the command line), `records` (what `timing.json` holds),
//! `dfac_set` and `synthetic` (the two task sets, the calibration), `drive` (the timed loop and
//! the logger thread), `latency` (exact quantiles and the histogram files), `machine`,
//! `markdown` (`timing.md`, the terminal summary); this file runs them in order.

mod args;
mod dfac_set;
mod drive;
mod interference;
mod latency;
mod machine;
mod markdown;
mod records;
mod synthetic;

use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context};

use dfac_executive::rt::RtConfig;
use dfac_executive::{TaskSpec, TaskTable};
use dfac_ipc::CommandFrame;

pub use args::{default_out_dir, HybridWake, Inputs, TaskSet, TimingArgs};
pub use records::{
    ArgsRecord, Calibration, ExactLatency, Machine, Replay, TelemetryStats, TimingFile,
};

use crate::scenario::Scenario;
use crate::wcet::cases::record;
use dfac_set::{CaptureTask, FeedTask, HealthTask, TelemetryTask, TmRecord, RECORD_CAP, TM_QUEUE};
use drive::{drive, LogFiles};
use latency::{exact, write_histogram};
use machine::machine;
use markdown::{markdown, summary};
use synthetic::{calibrate, Burner, SYNTHETIC};

/// The DFAC's nominal data of the default scenario (for its schedule table).
fn scn_nominal() -> anyhow::Result<dfac_tasks::Nominal> {
    let cfg = Scenario::default_scenario()
        .dfac_config()
        .context("configuring the DFAC")?;
    Ok(cfg.nominal)
}

/// Capacity of every task table built here.
const CAPACITY: usize = crate::flight::CAPACITY;

/// The tasks the `dfac` task set runs around the DFAC's (what `--overrun` may name besides
/// the DFAC's own).
pub(crate) const HARNESS_TASKS: [&str; 4] = ["sensor_input", "capture", "health", "telemetry"];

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
    // With a co-runner, the same run first without it (the quiet reference), then with it.
    let quiet = match args.interference {
        Some(_) => Some(execute(args, period, &rt_config, &out, "quiet-")?),
        None => None,
    };
    let co = match args.interference {
        Some(kind) => Some(interference::start(kind, args.cpu)?),
        None => None,
    };
    let executed = execute(args, period, &rt_config, &out, "");
    let co_work = co.map(interference::CoRunner::stop);
    let (timed, rt_report, replay, calibration, tm) = executed?;
    let interference = match (args.interference, quiet, co_work) {
        (Some(kind), Some(q), Some(work)) => Some(interference::compare(
            kind,
            work,
            (&q.0.report, &q.0.latencies),
            (&timed.report, &timed.latencies),
        )),
        _ => None,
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
            inputs: args.inputs,
            hybrid_wake: args.hybrid_wake,
            prewarm: args.prewarm,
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
        hybrid_wake: timed.hybrid,
        report: timed.report,
        interference,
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

/// What one timed run gives: the run, the real-time set-up, the replay check, the
/// calibration and the telemetry counters.
type Executed = (
    drive::Timed,
    dfac_executive::rt::RtReport,
    Option<Replay>,
    Option<Calibration>,
    TelemetryStats,
);

/// One timed run of the task set `args` asks for; its log files are named with `prefix`.
fn execute(
    args: &TimingArgs,
    period: Duration,
    rt_config: &RtConfig,
    out: &std::path::Path,
    prefix: &str,
) -> anyhow::Result<Executed> {
    let events_path = out.join(format!("{prefix}events.log"));
    let tm_path = out.join(format!("{prefix}telemetry.csv"));
    Ok(match args.tasks {
        TaskSet::Dfac if args.inputs == Inputs::Worst => {
            // Each task re-runs its worst-case release every frame (`dfac wcet`'s worst
            // inputs), the LET correction on its own thread as in flight.
            let (frames, _) = record(crate::wcet::cases::RECORD_FRAMES)?;
            let cases = crate::wcet::cases::worst_cases(&frames)?;
            let restore = cases
                .iter()
                .max_by_key(|c| core::mem::size_of_val(&c.state))
                .cloned()
                .ok_or_else(|| anyhow!("no worst cases"))?;
            let decls = crate::wcet::cases::task_names();
            let schedule = dfac_tasks::dfac::schedule(&scn_nominal()?);
            let mut chain: Vec<crate::wcet::cases::Replayed> = cases[..13]
                .iter()
                .cloned()
                .map(crate::wcet::cases::Replayed::new)
                .collect();
            let mut corr = crate::wcet::cases::Replayed::new(cases[13].clone());
            let mut restore = crate::wcet::cases::Restore::new(restore);
            let (tm_tx, tm_rx) = mpsc::sync_channel::<TmRecord>(TM_QUEUE);
            let mut health = HealthTask { bad: 0, seen: 0 };
            let mut tm_task = TelemetryTask {
                tx: tm_tx,
                sent: 0,
                dropped: 0,
            };
            let frac = |f: f64| period.mul_f64(f);
            let mut view = dfac_tasks::Bus::default();
            let mut builder = TaskTable::<dfac_tasks::Bus, CAPACITY>::builder().task(
                TaskSpec::new("worst_restore", 1).budget(frac(0.01)),
                &mut restore,
            );
            for (d, t) in schedule[..13].iter().zip(chain.iter_mut()) {
                debug_assert!(decls.contains(&d.name));
                builder = builder.task(crate::flight::spec(d), t);
            }
            let table = builder
                .let_task(
                    crate::flight::spec(&schedule[13]),
                    &mut corr,
                    &mut view,
                    crate::flight::LET_IO,
                )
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
                rt_config,
                &mut bus,
                LogFiles {
                    events: events_path,
                    telemetry: Some((tm_path.clone(), tm_rx)),
                },
                args.cpu_dma_latency,
                &args.overrun,
                args.cyclic,
                args.hybrid_wake,
                args.prewarm,
            )?;
            let TelemetryTask { sent, dropped, .. } = tm_task;
            let tm = TelemetryStats {
                records_sent: sent,
                records_dropped: dropped,
                records_logged: timed.records,
                executive_events: timed.events,
            };
            (timed, rt_report, None, None, tm)
        }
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
            let [input, capture_name, health_name, telemetry] = HARNESS_TASKS;
            let builder = TaskTable::<dfac_tasks::Bus, CAPACITY>::builder()
                .task(TaskSpec::new(input, 1).budget(frac(0.01)), &mut feed);
            let table = crate::flight::declare(builder, &mut wired, &mut view)
                .task(
                    TaskSpec::new(capture_name, 1).budget(frac(0.01)),
                    &mut capture,
                )
                .task(
                    TaskSpec::new(health_name, 10).budget(frac(0.02)),
                    &mut health,
                )
                .task(
                    TaskSpec::new(telemetry, 10).budget(frac(0.02)),
                    &mut tm_task,
                )
                .build()?;
            let mut bus = dfac_tasks::Bus::default();
            let (timed, rt_report) = drive(
                table,
                args.frames,
                period,
                rt_config,
                &mut bus,
                LogFiles {
                    events: events_path,
                    telemetry: Some((tm_path.clone(), tm_rx)),
                },
                args.cpu_dma_latency,
                &args.overrun,
                args.cyclic,
                args.hybrid_wake,
                args.prewarm,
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
                rt_config,
                &mut bus,
                LogFiles {
                    events: events_path,
                    telemetry: None,
                },
                args.cpu_dma_latency,
                &args.overrun,
                args.cyclic,
                args.hybrid_wake,
                args.prewarm,
            )?;
            std::hint::black_box(bus);
            let tm = TelemetryStats {
                executive_events: timed.events,
                ..TelemetryStats::default()
            };
            (timed, rt_report, None, Some(calibration), tm)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
            inputs: Inputs::Nominal,
            interference: None,
            hybrid_wake: None,
            prewarm: false,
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
