//! Cost of one DFAC frame (all laws, inputs from a recorded closed-loop run of the default
//! scenario at mean solar activity) and of its parts, side by side in one invocation.
//!
//! `cargo bench --bench dfac`; figures go to BENCHMARKS.md.
#![forbid(unsafe_code)]

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};

use dfac::flight;
use dfac::scenario::{Overrides, Scenario};
use dfac_ipc::SensorFrame;
use dfac_sim::config::SolarPreset;
use dfac_sim::Plant;
use dfac_tasks::allocation::{Allocator, Demand};
use dfac_tasks::gains::Ml1Gains;
use dfac_tasks::ml1::Ml1Axis;
use dfac_tasks::{Bus, DfacTask, DfacTasks};

// Each pass replays a default-scenario run (mean activity) from frame 0 (the executive's
// frame count and the DFAC's must agree) and times only the 6,000 frames after the first hour
// (past the start-up transient, whose MTA saturations cost several times a steady frame).
const WARM: u64 = 36_000;
const REC: u64 = 6_000;

/// A fresh task set, and the first `WARM + REC` sensor frames of a closed-loop run of the
/// default scenario (`user` None) or of a scenario file merged over it.
fn recorded(user: Option<&str>) -> (DfacTasks, Vec<SensorFrame>) {
    let scn = Scenario::load(
        user.map(|u| (u, "bench")),
        &Overrides {
            solar: Some(SolarPreset::Mean),
            ..Default::default()
        },
    )
    .unwrap();
    let mut plant = Plant::new(&scn.plant, scn.run.seed).unwrap();
    let mut tasks = DfacTasks::new(&scn.dfac_config().unwrap()).unwrap();
    let (mut s, _) = plant.initial();
    let mut frames = Vec::with_capacity((WARM + REC) as usize);
    flight::with_tasks(&mut tasks, flight::FLIGHT_PERIOD, |dfac| {
        for _ in 0..WARM + REC {
            frames.push(s);
            let c = dfac.step(&s);
            s = plant.step(&c).0;
        }
    })
    .unwrap();
    let start = DfacTasks::new(&scn.dfac_config().unwrap()).unwrap();
    (start, frames)
}

/// The task set called by hand in the table's order, with the LET correction's sample,
/// release and publish done as the executive does them: the tasks' own time, no executive.
fn by_hand(t: &mut DfacTasks, frames: &[SensorFrame], timed_from: usize) -> (f64, Duration) {
    let (period, offset) = dfac_tasks::dfac::correction_release(&dfac_tasks::dfac::nominal_of(t));
    let (mut bus, mut view) = (Bus::default(), Bus::default());
    let mut pending = false;
    let mut sum = 0.0;
    let mut t0 = Instant::now();
    for (k, s) in frames.iter().enumerate() {
        if k == timed_from {
            t0 = Instant::now();
        }
        let k = k as u64;
        let (chain, (_, corr)) = t.table();
        if k % u64::from(period) == u64::from(offset) {
            if pending {
                Bus::publish(&mut bus, &view);
            }
            Bus::sample(&mut view, &bus);
            pending = true;
        }
        bus.sensors = *s;
        for (_, task) in chain {
            let _ = task.run(k, &mut bus);
        }
        if k % u64::from(period) == u64::from(offset) {
            let _ = corr.run(k, &mut view);
        }
        sum += black_box(bus.command.ita_thrust);
    }
    (sum, t0.elapsed())
}

/// Task `which` of the table (0..13 the 10 Hz chain, 13 the LET correction) timed alone over
/// `releases` of its releases after the warm-up, the whole set run by hand around it,
/// replaying the recording from a fresh copy of the task set each pass. The two
/// clock reads around the task (~2 x 20 ns here) are inside the figure.
fn one_task(start: &DfacTasks, frames: &[SensorFrame], which: usize, releases: u64) -> Duration {
    let mut total = Duration::ZERO;
    let mut done = 0;
    while done < releases {
        let mut t = start.clone();
        let (period, offset) =
            dfac_tasks::dfac::correction_release(&dfac_tasks::dfac::nominal_of(&t));
        let (mut bus, mut view) = (Bus::default(), Bus::default());
        let mut pending = false;
        for (k, s) in frames.iter().enumerate() {
            if done >= releases {
                break;
            }
            let timed = k >= WARM as usize;
            let k = k as u64;
            let (chain, (_, corr)) = t.table();
            let released = k % u64::from(period) == u64::from(offset);
            if released {
                if pending {
                    Bus::publish(&mut bus, &view);
                }
                Bus::sample(&mut view, &bus);
                pending = true;
            }
            bus.sensors = *s;
            for (i, (_, task)) in chain.into_iter().enumerate() {
                if i == which && timed {
                    let t0 = Instant::now();
                    let _ = black_box(task.run(k, black_box(&mut bus)));
                    total += t0.elapsed();
                    done += 1;
                } else {
                    let _ = task.run(k, &mut bus);
                }
            }
            if released {
                if which == 13 && timed {
                    let t0 = Instant::now();
                    let _ = black_box(corr.run(k, black_box(&mut view)));
                    total += t0.elapsed();
                    done += 1;
                } else {
                    let _ = corr.run(k, &mut view);
                }
            }
        }
    }
    total
}

/// The task set on the lockstep executive (wall time per task measured, as in `dfac run`).
fn on_executive(t: &mut DfacTasks, frames: &[SensorFrame], timed_from: usize) -> (f64, Duration) {
    flight::with_tasks(t, flight::FLIGHT_PERIOD, |dfac| {
        let mut sum = 0.0;
        let mut t0 = Instant::now();
        for (k, s) in frames.iter().enumerate() {
            if k == timed_from {
                t0 = Instant::now();
            }
            sum += black_box(dfac.step(s)).ita_thrust;
        }
        (sum, t0.elapsed())
    })
    .unwrap()
}

/// Time `iters` frames after the warm-up, a fresh copy of the task set replaying the recording
/// each pass (the warm-up frames untimed).
fn replay(
    start: &DfacTasks,
    frames: &[SensorFrame],
    iters: u64,
    run: fn(&mut DfacTasks, &[SensorFrame], usize) -> (f64, Duration),
) -> Duration {
    let mut total = Duration::ZERO;
    let mut left = iters;
    while left > 0 {
        let n = left.min(REC) as usize;
        let mut d = start.clone();
        let (sum, t) = run(&mut d, &frames[..WARM as usize + n], WARM as usize);
        black_box(sum);
        total += t;
        left -= n as u64;
    }
    total
}

fn dfac(c: &mut Criterion) {
    let (start, frames) = recorded(None);
    // Same work both ways: the commands by hand equal the executive's (checked once here).
    assert_eq!(
        by_hand(&mut start.clone(), &frames, 0).0.to_bits(),
        on_executive(&mut start.clone(), &frames, 0).0.to_bits()
    );
    let mut g = c.benchmark_group("dfac");
    g.bench_function("task set per frame, by hand (no executive)", |b| {
        b.iter_custom(|n| replay(&start, &frames, n, by_hand))
    });
    g.bench_function("task set per frame, on the lockstep executive", |b| {
        b.iter_custom(|n| replay(&start, &frames, n, on_executive))
    });
    let names: Vec<&str> = start.schedule().iter().map(|d| d.name).collect();
    for (which, name) in names.iter().enumerate() {
        g.bench_function(format!("task {name}"), |b| {
            b.iter_custom(|n| one_task(&start, &frames, which, n))
        });
    }

    let cfg = Scenario::default_scenario().dfac_config().unwrap();
    let alloc = Allocator::new(cfg.nominal.b_mta, cfg.nominal.mta_max).unwrap();
    let demands: Vec<Demand> = (0..64)
        .map(|k| {
            let x = k as f64 / 64.0;
            Demand::new(
                2e-4 * (x - 0.5),
                -1e-4 * x,
                3e-5 * (0.3 - x),
                2e-4 * x,
                -1e-4 * (x - 0.2),
            )
        })
        .collect();
    let mut k = 0;
    g.bench_function("MTA allocation (feasible demands)", |b| {
        b.iter(|| {
            k = (k + 1) % demands.len();
            black_box(alloc.allocate(black_box(&demands[k])))
        })
    });
    let big = Demand::new(5e-3, -5e-3, 1e-3, 1e-2, 1e-2);
    g.bench_function("MTA allocation (saturating demand)", |b| {
        b.iter(|| black_box(alloc.allocate(black_box(&big))))
    });
    let mut axes = [Ml1Axis::new(Ml1Gains::from_eigenvalues(&[0.0, 0.55, 0.6])); 6];
    let mut y = 1e-7;
    g.bench_function("ML1, six axes (measure + update)", |b| {
        b.iter(|| {
            y = -y;
            for a in axes.iter_mut() {
                let d = a.measure(Some(black_box(y)));
                a.update(-d);
            }
        })
    });
    let ml3g = dfac_tasks::gains::Ml3Gains::from_eigenvalues(&cfg.eigenvalues.ml3, 1.0);
    let mut ml3 = dfac_tasks::ml3::Ml3::new(ml3g, 0.1, 1.0);
    let r0 = nalgebra::Vector3::new(6_628e3, 0.0, 0.0);
    let v0 = nalgebra::Vector3::new(0.0, -900.0, 7_700.0);
    ml3.step(0, Some((0, r0, v0))).unwrap();
    let mut f = 0u64;
    g.bench_function("ML3 orbit propagation, one frame (no fix)", |b| {
        b.iter(|| {
            f += 1;
            black_box(ml3.step(black_box(f), None))
        })
    });
    let ml2g = dfac_tasks::gains::Ml2Gains::from_eigenvalues(&cfg.eigenvalues.ml2, 0.1);
    let mut ml2 = [dfac_tasks::ml2::Ml2Axis::new(ml2g, 0.1, 0.0); 3];
    g.bench_function("ML2, three axes (measure + update)", |b| {
        b.iter(|| {
            y = -y;
            for a in ml2.iter_mut() {
                a.measure(Some(black_box(y)));
                let d = a.drift();
                a.update(-d, 0.0);
            }
        })
    });
    g.bench_function(
        "gains from eigenvalues + closed-loop check (start-up)",
        |b| {
            b.iter(|| {
                black_box(dfac_tasks::gains::Gains::new(
                    black_box(&cfg.eigenvalues),
                    0.1,
                    1.0,
                ))
            })
        },
    );
    g.finish();
}

/// The MTA design's frame against the as-flown one (issue 11: within 1.2x), each replaying a
/// run of its own mode, side by side in one group.
fn modes(c: &mut Criterion) {
    let mta = recorded(None);
    let flown = recorded(Some(include_str!("../scenarios/as-flown.toml")));
    let mut g = c.benchmark_group("dfac mode");
    g.bench_function("task set per frame, MTA design", |b| {
        b.iter_custom(|n| replay(&mta.0, &mta.1, n, by_hand))
    });
    g.bench_function("task set per frame, as flown", |b| {
        b.iter_custom(|n| replay(&flown.0, &flown.1, n, by_hand))
    });
    let alloc = start_index(&flown.0, dfac_tasks::dfac::names::ALLOCATION);
    g.bench_function("task allocation, MTA design", |b| {
        b.iter_custom(|n| one_task(&mta.0, &mta.1, alloc, n))
    });
    g.bench_function("task allocation, as flown (torquer law)", |b| {
        b.iter_custom(|n| one_task(&flown.0, &flown.1, alloc, n))
    });
    let lim = dfac_tasks::magnetic::TorquerLimits {
        max_dipole: 400.0,
        resolution: 0.2,
        max_accel: 1e-6,
    };
    let inertia = [173.8, 2823.9, 2796.6];
    let fields: Vec<[f64; 3]> = (0..64)
        .map(|k| {
            let a = k as f64 / 64.0 * std::f64::consts::TAU;
            [3e-5 * a.cos(), 4e-6 * a.sin(), 3.5e-5 * a.sin()]
        })
        .collect();
    let mut k = 0;
    g.bench_function(
        "magnetic command m = B x tau / |B|^2 (acceleration fit)",
        |b| {
            b.iter(|| {
                k = (k + 1) % fields.len();
                black_box(dfac_tasks::magnetic::command(
                    black_box(&[2e-5, -6e-5, 8e-5]),
                    &inertia,
                    black_box(&fields[k]),
                    &lim,
                ))
            })
        },
    );
    g.finish();
}

/// Index of task `name` in the schedule table.
fn start_index(t: &DfacTasks, name: &str) -> usize {
    t.schedule().iter().position(|d| d.name == name).unwrap()
}

criterion_group!(benches, dfac, modes);
criterion_main!(benches);
