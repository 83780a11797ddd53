//! Your tasks on this executive: a 100 Hz sensor and control law (direct tasks) and a slow
//! 10 Hz estimator with logical execution time, 100 frames of 10 ms on the wall clock in the
//! preemptive mode; prints the report and writes a Perfetto trace and an SVG Gantt chart.
//!
//! `cargo run -p dfac-executive --example let_tasks --release [-- --priority 80]`
//!
//! Runs unprivileged: every thread on the default policy, the estimator's thread simply
//! running beside the dispatcher. With `--priority P` the dispatcher (this thread) asks for
//! SCHED_FIFO `P` and, if the OS grants it (root or CAP_SYS_NICE), the estimator's thread gets
//! `P - 1`, so the 100 Hz releases preempt it (pin both to one CPU, `RtConfig::cpu` and
//! `Preemption::cpu`, to make preemption the only way they share it); if refused, one line
//! says why and the run goes on.

use dfac_executive::clock::mono_ns;
use dfac_executive::rt::{self, RtConfig, RtOutcome};
use dfac_executive::{
    Config, Executive, FramePeriod, LetIo, Monotonic, OnError, Preemption, TaskError, TaskSpec,
    TaskTable,
};
use std::time::Duration;

/// The data the tasks exchange; the estimator works on its own copy (its view).
#[derive(Clone, Copy, Debug, Default)]
struct Bus {
    truth: f64,       // the plant's state, written by the caller before each frame
    measurement: f64, // sensor -> law, estimator
    disturbance: f64, // estimator -> law (published at the estimator's deadline)
    command: f64,     // law -> plant
}

/// The estimator reads the measurement at its release and writes its estimate at its
/// deadline, 10 frames later; in between the bus never sees its half-done work.
const ESTIMATOR_IO: LetIo<Bus> = LetIo {
    sample: |view, bus| view.measurement = bus.measurement,
    publish: |bus, view| bus.disturbance = view.disturbance,
};

const FRAMES: u64 = 100;
const MS: Duration = Duration::from_millis(1);

fn main() -> std::io::Result<()> {
    let mut args = std::env::args().skip(1);
    let priority = match (args.next().as_deref(), args.next()) {
        (Some("--priority"), Some(p)) => Some(p.parse::<i32>().expect("--priority 1..=99")),
        _ => None,
    };
    let fifo = priority.filter(|&p| {
        let asked = RtConfig {
            fifo_priority: Some(p),
            ..RtConfig::default()
        };
        rt::apply(&asked).fifo == RtOutcome::Applied // prints the refusal, if any
    });

    // Sensor: reads the plant; a dropout every 40 frames is a `TaskError` under
    // `OnError::Skip`: counted, and the task leaves the last measurement on the bus.
    let mut sensor = |k: u64, b: &mut Bus| -> Result<(), TaskError> {
        if k % 40 == 39 {
            return Err(TaskError("sensor dropout"));
        }
        b.measurement = b.truth + 0.001 * (k as f64 * 1.7).sin();
        Ok(())
    };
    // Control law: proportional, plus the estimated disturbance as a feed-forward.
    let mut law = |_: u64, b: &mut Bus| b.command = -4.0 * b.measurement - b.disturbance;
    // Estimator: integrates the regulation error at 10 Hz; busy for 15 ms, so each job spans
    // one and a half 10 ms frames, on its own thread, while the frames go on.
    let mut estimator = |_: u64, v: &mut Bus| {
        let t = mono_ns();
        while mono_ns() - t < 15_000_000 {
            std::hint::spin_loop();
        }
        v.disturbance += v.measurement;
    };
    let mut view = Bus::default();
    let table = TaskTable::<Bus, 3>::builder()
        .task(
            TaskSpec::new("sensor", 1)
                .budget(MS)
                .on_error(OnError::Skip),
            &mut sensor,
        )
        .task(TaskSpec::new("law", 1).budget(MS), &mut law)
        .let_task(
            TaskSpec::new("estimator", 10).budget(40 * MS),
            &mut estimator,
            &mut view,
            ESTIMATOR_IO,
        )
        .build()
        .expect("a valid task table");
    let config = Config {
        period: FramePeriod::new(10 * MS).expect("non-zero"),
        trace_frames: FRAMES,
        ..Config::default()
    };
    let mut exec = Executive::new(table, Monotonic::new(), config);
    let mut bus = Bus::default();
    let (mut x, d, dt) = (0.0, 2.0, 0.01); // the plant: x' = -x + u + d, d unknown to the law
    let preemption = Preemption {
        dispatcher_priority: fifo,
        cpu: None,
    };
    exec.run_preemptive(preemption, |e| {
        while e.next_frame() < FRAMES {
            x += dt * (-x + bus.command + d);
            bus.truth = x;
            e.run_frame(&mut bus);
        }
    });
    println!(
        "plant x = {x:.4}, estimated disturbance {:.3} (true {d})",
        bus.disturbance
    );

    // Per task: execution time (wall), errors, pWCET estimate (MBPTA, or why there is none).
    let r = exec.report();
    let us = |ns: u64| ns as f64 / 1e3;
    println!("\ntask       releases errors  p50 us     max us     budget us  pWCET(1e-9)");
    for (t, ev) in r.tasks.iter().zip(&exec.evidence().tasks) {
        let pwcet = match (&t.pwcet, &t.pwcet_unavailable) {
            (Some(p), _) => format!("{:.1} us", p.points.last().map_or(0.0, |p| p.ns) / 1e3),
            (None, why) => why.clone().unwrap_or_default(),
        };
        let (p50, max) = (us(t.exec_wall.p50_ns), us(t.exec_wall.max_ns));
        let budget = t.budget_ns.map_or(f64::INFINITY, us);
        let (name, n, e) = (&t.name, t.releases, ev.errors);
        println!("{name:<10} {n:>8} {e:>6} {p50:>7.1} {max:>10.1} {budget:>13.0}  {pwcet}");
    }
    // Per rate group: the dispatcher's frame, then each LET task on its own thread.
    println!("\nrate group            prio releases misses slips  latency max  response max");
    for g in &r.groups {
        let (lat, resp) = (us(g.release_latency.max_ns), us(g.response.max_ns));
        let (name, prio, n) = (&g.name, g.priority, g.releases);
        let (miss, slip) = (g.deadline_misses, g.cycle_slips);
        println!("{name:<21} {prio:>4} {n:>8} {miss:>6} {slip:>5} {lat:>9.1} us {resp:>10.1} us");
    }
    // Response-time analysis of the groups (worst response of each group's last task, from
    // its release), on the measured maxima and on the budgets.
    for rta in &r.rta_groups {
        let basis = &rta.basis;
        for (name, deadline, tasks) in &rta.groups {
            let (_, _, resp, meets) = tasks.last().expect("a task per group");
            let (resp, d) = (us(*resp), us(*deadline));
            println!("RTA {basis:<12} {name:<9} R {resp:>9.1} us  D {d:>7.0} us  meets: {meets}");
        }
    }
    println!("counters: {:?}", r.counters);

    let dir = std::env::temp_dir().join("dfac-executive-let-tasks");
    std::fs::create_dir_all(&dir)?;
    let trace = exec.take_trace().expect("trace_frames > 0");
    let (json, svg) = (dir.join("trace.json"), dir.join("schedule.svg"));
    std::fs::write(&json, trace.to_perfetto_json())?;
    std::fs::write(&svg, trace.to_gantt_svg(30))?;
    println!(
        "\ntrace (ui.perfetto.dev): {}\nGantt chart (30 frames): {}",
        json.display(),
        svg.display()
    );
    Ok(())
}
