//! Cost of one fine-model frame (100 ms simulated: gravity 10x10, NRLMSISE-00, IGRF, all
//! sensors) and of its components, side by side in one invocation.
//!
//! `cargo bench --bench fine_model`; figures go to BENCHMARKS.md.
#![forbid(unsafe_code)]

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use std::hint::black_box;

use dfac::scenario::Scenario;
use dfac_ipc::{mode, CommandFrame, N_MTA};
use dfac_sim::noise::{GradiometerAxis, GradiometerSpec};
use dfac_sim::rng::Streams;
use dfac_sim::{Plant, PlantConfig};

fn cmd(i: u64) -> CommandFrame {
    CommandFrame {
        frame: i,
        time: i as f64 * 0.1,
        ita_thrust: 12e-3,
        mta_thrust: [0.1e-3; N_MTA],
        mode: mode::OPEN_LOOP,
        health: 0,
        mtq_dipole: [0.0; 3],
    }
}

fn warmed(cfg: &PlantConfig) -> Plant {
    let mut p = Plant::new(cfg, 1).unwrap();
    p.initial();
    for i in 0..100 {
        p.step(&cmd(i));
    }
    p
}

fn frame(c: &mut Criterion) {
    let base = Scenario::default_scenario().plant;
    let mut exact = base.clone();
    exact.atmosphere.update_interval_s = 0.0;
    exact.magnetic.update_interval_s = 0.0;
    let mut g = c.benchmark_group("frame");
    for (name, cfg) in [
        ("default (env every 1 s)", &base),
        ("environment every RK stage", &exact),
    ] {
        let mut p = warmed(cfg);
        let mut i = 100;
        g.bench_function(name, |b| {
            b.iter(|| {
                i += 1;
                black_box(p.step(&cmd(i)))
            })
        });
    }
    g.finish();
}

fn components(c: &mut Criterion) {
    let p = warmed(&Scenario::default_scenario().plant);
    let r = p.state().r;
    let v = p.state().v;
    let r_ef = dfac_sim::earth::r_earth(p.epoch().gmst(10.0)).transpose() * r;
    let (lat, lon, h) = dfac_sim::earth::geodetic(&r_ef);
    let mut g = c.benchmark_group("component");
    g.bench_function("gravity JGM3 10x10 (one call)", |b| {
        b.iter(|| black_box(p.gravity().accel_ef(black_box(&r_ef))))
    });
    g.bench_function("NRLMSISE-00 density (one call)", |b| {
        b.iter(|| black_box(p.atmosphere().density(black_box(lat), lon, h, 305, 10.0)))
    });
    g.bench_function("IGRF-14 degree 13 (one call)", |b| {
        b.iter(|| black_box(p.igrf().field_ef(black_box(&r_ef), 0.0)))
    });
    g.bench_function("geodetic conversion", |b| {
        b.iter(|| black_box(dfac_sim::earth::geodetic(black_box(&r_ef))))
    });
    let inertia =
        dfac_sim::dynamics::Inertia::new(&[173.8, 2823.9, 2796.6, 20.1, -1.8, -1.1]).unwrap();
    let s = *p.state();
    let mu = p.gravity().mu();
    g.bench_function("RK4 step, point-mass loads (integration only)", |b| {
        b.iter(|| {
            black_box(dfac_sim::dynamics::rk4_step(
                black_box(&s),
                0.1,
                &inertia,
                |_, st, _| dfac_sim::dynamics::Loads {
                    accel: -mu * st.r / st.r.norm().powi(3),
                    torque: nalgebra::Vector3::zeros(),
                },
            ))
        })
    });
    let spec = GradiometerSpec {
        s0: 1e-10,
        f_lo: 0.005,
        f_hi: 0.1,
        t: 0.1,
        bias_sigma: 0.0,
    };
    let streams = Streams::new(1);
    g.bench_function("gradiometer, 6 axes", |b| {
        b.iter_batched_ref(
            || {
                core::array::from_fn::<_, 6, _>(|k| {
                    GradiometerAxis::new(&spec, &streams, &format!("b{k}"))
                })
            },
            |axes| {
                let mut s = 0.0;
                for a in axes.iter_mut() {
                    s += a.sample();
                }
                black_box(s)
            },
            BatchSize::LargeInput,
        )
    });
    let _ = v;
    g.finish();
}

criterion_group!(benches, frame, components);
criterion_main!(benches);
