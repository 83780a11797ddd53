//! The timed run: the executive on the wall clock for `--frames` releases with the real-time
//! set-up, one release-latency sample per scheduled release, and the logger thread.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Receiver;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context};

use dfac_executive::rt::{self, RtConfig, RtOutcome, RtReport};
use dfac_executive::telemetry::{self, TelemetryRx};
use dfac_executive::{
    Config, CpuTime, Executive, Monotonic, OverrunPolicy, Preemption, TaskTable, TimingReport,
};

use super::dfac_set::TmRecord;
use super::CAPACITY;

/// Frames of the schedule kept for the trace and the Gantt chart.
const TRACE_FRAMES: u64 = 200;

pub(super) struct Timed {
    pub(super) trace: Option<dfac_executive::trace::Trace>,
    pub(super) report: TimingReport,
    /// One release latency per scheduled release, in release order (see [`super::ExactLatency`]).
    pub(super) latencies: Vec<u64>,
    /// Of `latencies`, the releases skipped by the overrun policy.
    pub(super) skipped_counted: u64,
    pub(super) wall_s: f64,
    pub(super) events: u64,
    pub(super) records: u64,
    pub(super) dma: RtOutcome,
    pub(super) hybrid: Option<super::records::HybridRecord>,
}

/// What the logger thread writes: the executive's events, and the telemetry records with
/// their queue (task set `dfac`).
pub(super) struct LogFiles {
    pub(super) events: PathBuf,
    pub(super) telemetry: Option<(PathBuf, Receiver<TmRecord>)>,
}

/// Writes `us` (a binary i32) to /dev/cpu_dma_latency and keeps the file open: the PM QoS
/// request lasts as long as the descriptor (what cyclictest does).
pub(super) fn hold_cpu_dma_latency(us: i32) -> (Option<std::fs::File>, RtOutcome) {
    if us < 0 {
        return (None, RtOutcome::NotRequested);
    }
    let refused = |e: std::io::Error| RtOutcome::Refused {
        errno: e.raw_os_error().unwrap_or(0),
        reason: e.to_string(),
    };
    match std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")
    {
        Ok(mut f) => match f.write_all(&us.to_ne_bytes()) {
            Ok(()) => (Some(f), RtOutcome::Applied),
            Err(e) => (None, refused(e)),
        },
        Err(e) => (None, refused(e)),
    }
}

/// Runs the executive for `frames` releases on the wall clock; returns its report.
#[allow(clippy::too_many_arguments)]
pub(super) fn drive<B: Send>(
    table: TaskTable<'_, B, CAPACITY>,
    frames: u64,
    period: Duration,
    rt_config: &RtConfig,
    bus: &mut B,
    logs: LogFiles,
    dma_latency_us: i32,
    overruns: &[crate::flight::Overrun],
    cyclic: bool,
    hybrid: Option<super::HybridWake>,
    prewarm: bool,
) -> anyhow::Result<(Timed, RtReport)> {
    let samples = usize::try_from(frames)
        .unwrap_or(usize::MAX)
        .clamp(1024, 1 << 20);
    let config = Config {
        overrun: OverrunPolicy::Skip,
        cpu_time: CpuTime::PerTask,
        samples_per_task: samples,
        trace_frames: TRACE_FRAMES,
        ..crate::flight::config(period)?
    };
    // The logger thread is started before the real-time set-up so that it keeps the default
    // policy and affinity (threads inherit both from their creator).
    let (tx, rx) = telemetry::channel(1024);
    let stop = Arc::new(AtomicBool::new(false));
    let logger = spawn_logger(rx, logs, stop.clone())?;
    // One sample per scheduled release (frames 0..frames, run or skipped): sized here, so the
    // loop below never allocates.
    let mut latencies: Vec<u64> = Vec::with_capacity(usize::try_from(frames)? + 1);
    let mut skipped_counted = 0u64;
    let period_ns = u64::try_from(period.as_nanos()).unwrap_or(u64::MAX).max(1);
    let (_dma_hold, dma) = hold_cpu_dma_latency(dma_latency_us);
    if let RtOutcome::Refused { reason, .. } = &dma {
        eprintln!("dfac timing: /dev/cpu_dma_latency {dma_latency_us} us refused: {reason}; CPUs may enter deep idle states");
    }
    // The real-time set-up first: the hybrid wake's guard is measured in it (and mlockall's
    // future pages then cover the executive's buffers too).
    let rt_report = rt::apply(rt_config);
    let (guard_ns, calibrated_p99_ns) = match hybrid {
        None => (0, None),
        Some(super::HybridWake::GuardUs(us)) => ((us * 1e3).round() as u64, None),
        Some(super::HybridWake::Auto) => {
            let (g, p99) = dfac_executive::clock::calibrate_guard(200, period_ns.min(2_000_000));
            (g, Some(p99))
        }
    };
    let clock = Monotonic::new().with_guard(guard_ns);
    let mut exec = Executive::new(table, clock, config).with_telemetry(tx);
    if prewarm {
        exec = exec.with_prewarm();
    }
    for o in overruns {
        exec.inject(&o.task, Duration::from_secs_f64(o.ms * 1e-3), o.frame)
            .map_err(|e| anyhow!("--overrun {}: {e}", o.task))?;
    }
    let t = Instant::now();
    let preemption = Preemption {
        dispatcher_priority: rt_config.fifo_priority,
        cpu: rt_config.cpu,
    };
    let mut body = |exec: &mut Executive<'_, B, Monotonic, CAPACITY>| {
        exec.start();
        while exec.next_frame() < frames {
            let o = exec.run_frame(bus);
            if latencies.len() < latencies.capacity() {
                latencies.push(o.latency_ns()); // within capacity: no allocation
            }
            // The releases the Skip policy dropped after this frame (those that fell due while
            // it ran), within the run: each is late by the time from its scheduled release to
            // the end of this frame, the earliest the executive could have started it. (Zero
            // if it fell due between the end of the last task and the executive's own overrun
            // check.)
            let end = o.release_ns + o.response_ns;
            let last = (o.frame + o.skipped_after).min(frames - 1);
            for j in o.frame + 1..=last {
                if latencies.len() < latencies.capacity() {
                    latencies.push(end.saturating_sub(j * period_ns)); // no allocation
                    skipped_counted += 1;
                }
            }
        }
    };
    let let_rt = if cyclic {
        body(&mut exec);
        Vec::new()
    } else {
        exec.run_preemptive(preemption, body).1
    };
    let wall_s = t.elapsed().as_secs_f64();
    for r in &let_rt {
        for line in r.refusals() {
            eprintln!("executive (LET thread): {line}");
        }
    }
    drop(_dma_hold);
    if rt_config.fifo_priority.is_some() {
        rt::reset_policy();
    }
    stop.store(true, Ordering::Release);
    let (events, records) = logger
        .join()
        .map_err(|_| anyhow!("logger thread panicked"))??;
    let hybrid = hybrid.map(|_| {
        let spin = exec.clock().spin();
        super::records::HybridRecord {
            guard_ns,
            calibrated_p99_ns,
            spin,
            spin_mean_ns: spin.spin_ns as f64 / spin.waits.max(1) as f64,
            spin_cpu_share: spin.spin_ns as f64 / (wall_s * 1e9).max(1.0),
            prewarm: exec.prewarm(),
        }
    });
    let mut report = exec.report();
    report.rt = Some(rt_report.clone());
    let trace = exec.take_trace();
    Ok((
        Timed {
            report,
            latencies,
            skipped_counted,
            wall_s,
            events,
            records,
            dma,
            trace,
            hybrid,
        },
        rt_report,
    ))
}

/// One logger thread for both queues (the executive's events and the telemetry records),
/// polling every 10 ms so that it wakes rarely and the real-time sender never has to wake it.
/// Returns (events, records) written.
pub(super) fn spawn_logger(
    events: TelemetryRx,
    files: LogFiles,
    stop: Arc<AtomicBool>,
) -> anyhow::Result<std::thread::JoinHandle<anyhow::Result<(u64, u64)>>> {
    let create = |p: &Path| {
        crate::results::create_file(p)
            .map(std::io::BufWriter::new)
            .with_context(|| format!("creating {}", p.display()))
    };
    let mut ev_w = create(&files.events)?;
    let (mut tm_w, records) = match files.telemetry {
        Some((p, rx)) => (Some(create(&p)?), Some(rx)),
        None => (None, None),
    };
    std::thread::Builder::new()
        .name("timing-logger".into())
        .spawn(move || {
            if let Some(w) = tm_w.as_mut() {
                writeln!(w, "frame,sim_time_s,ita_thrust_mN,mta_total_mN,mode,health")?;
            }
            let (mut n_ev, mut n_tm) = (0u64, 0u64);
            loop {
                let stopping = stop.load(Ordering::Acquire);
                while let Some(e) = events.try_recv() {
                    writeln!(ev_w, "{e}")?;
                    n_ev += 1;
                }
                if let (Some(rx), Some(w)) = (records.as_ref(), tm_w.as_mut()) {
                    while let Ok(r) = rx.try_recv() {
                        writeln!(
                            w,
                            "{},{:.1},{:.6},{:.6},{},{:#x}",
                            r.frame,
                            r.sim_time,
                            r.ita_thrust * 1e3,
                            r.mta_total * 1e3,
                            r.mode,
                            r.health
                        )?;
                        n_tm += 1;
                    }
                }
                if stopping {
                    break;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            ev_w.flush()?;
            if let Some(w) = tm_w.as_mut() {
                w.flush()?;
            }
            Ok((n_ev, n_tm))
        })
        .context("spawning the logger thread")
}
