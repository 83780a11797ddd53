//! `timing.md` and the terminal summary.

use std::fmt::Write as _;

use dfac_executive::rt::RtReport;

use super::TimingFile;
use dfac_executive::markdown::{outcome, timing_section, us};

pub(super) fn markdown(f: &TimingFile) -> String {
    let mut s = String::new();
    let m = &f.machine;
    let _ = writeln!(s, "# dfac timing\n");
    let _ = writeln!(s, "`{}`\n", f.command);
    let _ = writeln!(
        s,
        "Machine: {} CPU(s), {}, kernel {} ({}). Task set `{:?}` on {:?} inputs, {} frames at {} ms, {:.1} s wall.\n",
        m.nproc,
        m.cpu_model,
        m.kernel,
        m.preempt,
        f.args.tasks,
        f.args.inputs,
        f.args.frames,
        f.args.period_ms,
        f.wall_s
    );
    if f.args.inputs == super::Inputs::Worst {
        let _ = writeln!(
            s,
            "Worst inputs: every task re-runs its worst-case release (`dfac wcet`'s worst \
             inputs) each frame on copies of its state and inputs; `worst_restore` is the \
             largest of those copies alone, which each task's time includes. The commands are \
             not the DFAC's and are not compared.\n"
        );
    }
    let e = &f.release_latency_exact;
    let _ = writeln!(
        s,
        "Release latency, exact over {} scheduled releases (us): min {}, p50 {}, p99 {}, p99.9 \
         {}, max {}, mean {:.2}. Histogram: `release_latency.svg` / `.csv`. The schedule \
         of the first 20 frames: `schedule.svg` (one lane per rate group; `--trace FILE` writes \
         the first 200 for ui.perfetto.dev).\n\n\
         Every scheduled release is one sample: {} frames ran (actual start - scheduled \
         release) and {} releases were skipped by the overrun policy, each counted at its \
         lateness, the end of the overrunning frame (its release + response) minus the skipped \
         release's scheduled time. The executive's release-latency row below counts the frames \
         that ran only.\n",
        e.count,
        us(e.min_ns),
        us(e.p50_ns),
        us(e.p99_ns),
        us(e.p999_ns),
        us(e.max_ns),
        e.mean_ns / 1e3,
        (e.count as u64).saturating_sub(e.skipped_counted),
        e.skipped_counted
    );
    if let Some(h) = &f.hybrid_wake {
        let _ = writeln!(
            s,
            "Hybrid wake: sleep to {} us before each release, then spin{}; {} of {} waits \
             spun (the others woke after the release), spin mean {} us, max {} us, {:.2} % of \
             one CPU over the run.\n",
            us(h.guard_ns),
            h.calibrated_p99_ns.map_or(String::new(), |p| format!(
                " (guard measured: wake-up p99 {} us + 20 us)",
                us(p)
            )),
            h.spin.waits - h.spin.late_wakes,
            h.spin.waits,
            format_args!("{:.2}", h.spin_mean_ns / 1e3),
            us(h.spin.max_spin_ns),
            h.spin_cpu_share * 100.0
        );
        if let Some(p) = &h.prewarm {
            let _ = writeln!(
                s,
                "Prewarm: in the guard, {} of {} frames had the objects of their released \
                 tasks and the bus prefetched (up to {} bytes; data only, not code); the \
                 others woke too late to.\n",
                p.frames,
                p.frames + p.missed,
                p.max_bytes
            );
        }
    }
    if let Some(w) = &f.report.worst_frame {
        let _ = writeln!(
            s,
            "Worst frame: {} (release latency {} us, response {} us); `--trace FILE` holds \
             its slices beside the first 200 frames' (an instant `worst response` marks it).\n",
            w.frame,
            us(w.latency_ns),
            us(w.response_ns)
        );
    }
    let _ = writeln!(
        s,
        "/dev/cpu_dma_latency {} us: {}.\n",
        f.args.cpu_dma_latency,
        outcome(&f.cpu_dma_latency)
    );
    if let Some(r) = &f.replay {
        let _ = writeln!(
            s,
            "DFAC replay: {} recorded frames (lockstep plant + DFAC, {:.2} s); {} commands \
             compared, {}; health task: {} bad commands, DFAC health flags seen {:#x}.\n",
            r.recorded_frames,
            r.recording_s,
            r.compared,
            if r.identical {
                "all bit-identical to the recording".to_string()
            } else {
                format!(
                    "first difference at frame {}",
                    r.first_mismatch.unwrap_or(0)
                )
            },
            r.health_bad_commands,
            r.health_flags_seen
        );
        let t = &f.telemetry;
        let _ = writeln!(
            s,
            "Telemetry: {} records sent, {} dropped (queue full), {} logged.\n",
            t.records_sent, t.records_dropped, t.records_logged
        );
    }
    if let Some(c) = &f.calibration {
        let _ = writeln!(
            s,
            "Synthetic burn calibrated at {:.3} ns per iteration.\n",
            c.ns_per_iteration
        );
    }
    if let Some(i) = &f.interference {
        let _ = writeln!(
            s,
            "### Interference: `{:?}` co-runner on CPU(s) {}\n\nThe same run twice in one \
             invocation: quiet first, then with the co-runner (the tables below are the loaded \
             run's). Frame response max {} us quiet, {} us loaded; release latency p99 {} us, \
             {} us.\n\n| task | quiet p99 us | loaded p99 us | quiet max us | loaded max us | \
             max ratio |\n|---|---|---|---|---|---|",
            i.kind,
            i.work
                .per_cpu
                .iter()
                .map(|(c, _)| c.to_string())
                .collect::<Vec<_>>()
                .join(", "),
            us(i.response_max_ns.0),
            us(i.response_max_ns.1),
            us(i.release_p99_ns.0),
            us(i.release_p99_ns.1)
        );
        for t in &i.tasks {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {:.2} |",
                t.task,
                us(t.quiet_p99_ns),
                us(t.loaded_p99_ns),
                us(t.quiet_max_ns),
                us(t.loaded_max_ns),
                t.ratio_max
            );
        }
        s.push('\n');
    }
    s.push_str(&timing_section(&f.report));
    s
}

pub(super) fn summary(f: &TimingFile, rt: &RtReport) -> String {
    let r = &f.report;
    let c = &r.counters;
    let mut s = String::new();
    let _ =
        writeln!(
        s,
        "dfac timing: {:?} tasks ({:?} inputs), {} frames at {} ms in {:.1} s wall ({} CPU(s), {}, kernel {})",
        f.args.tasks, f.args.inputs, c.frames, f.args.period_ms, f.wall_s, f.machine.nproc, f.machine.cpu_model,
        f.machine.kernel
    );
    let _ = writeln!(
        s,
        "  rt: SCHED_FIFO {}, mlockall {}, affinity {}, cpu_dma_latency {}",
        outcome(&rt.fifo),
        outcome(&rt.mlockall),
        outcome(&rt.affinity),
        outcome(&f.cpu_dma_latency)
    );
    if let Some(h) = &f.hybrid_wake {
        let _ = writeln!(
            s,
            "  hybrid wake: guard {} us, spin {:.2} % of one CPU, {} late wakes of {}",
            us(h.guard_ns),
            h.spin_cpu_share * 100.0,
            h.spin.late_wakes,
            h.spin.waits
        );
        if let Some(p) = &h.prewarm {
            let _ = writeln!(
                s,
                "  prewarm: {} of {} frames prefetched before the release, up to {} bytes",
                p.frames,
                p.frames + p.missed,
                p.max_bytes
            );
        }
    }
    let e = &f.release_latency_exact;
    let _ = writeln!(
        s,
        "  release latency us: min {} p50 {} p99 {} p99.9 {} max {}",
        us(e.min_ns),
        us(e.p50_ns),
        us(e.p99_ns),
        us(e.p999_ns),
        us(e.max_ns)
    );
    let _ = writeln!(
        s,
        "  response time us: p50 {} p99 {} max {}{}",
        us(r.response.p50_ns),
        us(r.response.p99_ns),
        us(r.response.max_ns),
        r.worst_frame
            .map_or(String::new(), |w| format!(" (worst frame {})", w.frame))
    );
    let _ = writeln!(
        s,
        "  overruns {} skipped {} late {} budget violations {}",
        c.overruns, c.skipped, c.late, c.budget_violations
    );
    for t in &r.tasks {
        let d = &t.exec_wall;
        // The same words as timing.md and timing.json: a number only when every MBPTA test
        // passed, else the test that failed.
        let p9 = match (&t.pwcet, &t.pwcet_unavailable) {
            (Some(p), _) => p.points.last().map_or("-".into(), |p| {
                format!(
                    "{:.2}{}",
                    p.ns / 1e3,
                    if p.at_observed_max { "*" } else { "" }
                )
            }),
            (None, why) => why.as_deref().map_or("no pWCET".into(), |w| {
                w.split(": ").take(2).collect::<Vec<_>>().join(": ")
            }),
        };
        let _ = writeln!(
            s,
            "  {:<15} T={:<3} n={:<7} exec us p50 {} p99 {} max {}  pWCET(1e-9) {}",
            t.name,
            t.period_frames,
            t.releases,
            us(d.p50_ns),
            us(d.p99_ns),
            us(d.max_ns),
            p9
        );
    }
    if let Some(i) = &f.interference {
        let worst = i
            .tasks
            .iter()
            .max_by(|a, b| a.ratio_max.total_cmp(&b.ratio_max));
        let _ = writeln!(
            s,
            "  interference {:?}: frame response max {} -> {} us{}",
            i.kind,
            us(i.response_max_ns.0),
            us(i.response_max_ns.1),
            worst.map_or(String::new(), |w| format!(
                ", largest task ratio {:.2} ({})",
                w.ratio_max, w.task
            ))
        );
    }
    let a = &r.rta_measured;
    let _ = writeln!(
        s,
        "  RTA (measured max): U {:.4} (Liu-Layland {:.4}), {}",
        a.utilisation,
        a.liu_layland_bound,
        if a.schedulable {
            "schedulable"
        } else {
            "NOT schedulable"
        }
    );
    if let Some(r) = &f.replay {
        let _ = writeln!(
            s,
            "  DFAC replay: {} commands compared, {}",
            r.compared,
            if r.identical {
                "bit-identical to lockstep"
            } else {
                "DIFFERENT from lockstep"
            }
        );
    }
    s
}
