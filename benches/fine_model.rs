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
    use dfac_sim::config::{AeroModelName, WindModelName};
    let base = Scenario::default_scenario().plant;
    let mut exact = base.clone();
    exact.atmosphere.update_interval_s = 0.0;
    exact.magnetic.update_interval_s = 0.0;
    exact.wind.update_interval_s = 0.0;
    exact.aero.update_interval_s = 0.0;
    // The air off: the box model without wind, the fine model's frame before the air came in.
    let mut calm_box = base.clone();
    calm_box.aero.model = AeroModelName::Box;
    calm_box.wind.model = WindModelName::Off;
    let mut panels_calm = base.clone();
    panels_calm.wind.model = WindModelName::Off;
    let mut g = c.benchmark_group("frame");
    for (name, cfg) in [
        ("air off (box, no wind)", &calm_box),
        (
            "default (panels, HWM93; density and wind every 5 s, field and panels every 2 s)",
            &base,
        ),
        ("panels, no wind", &panels_calm),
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
                |_, st| dfac_sim::dynamics::Loads {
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
    // The air's parts, per call: the panel model with its Jacobian (every 2 s by default) and
    // HWM93 (every 1 s), at the warmed plant's point.
    let hwm93 = dfac_sim::wind::hwm93::Hwm93::new().unwrap();
    let point = dfac_sim::wind::WindPoint {
        doy: 305,
        ut_s: 10.0,
        alt_km: h / 1e3,
        lat_deg: lat.to_degrees(),
        lon_deg: lon.to_degrees(),
        f107: 150.0,
        f107a: 150.0,
        ap: 15.0,
    };
    g.bench_function("HWM93 wind (one call)", |b| {
        use dfac_sim::wind::WindModel;
        b.iter(|| black_box(hwm93.wind(black_box(&point))))
    });
    let (_, gas) = p.atmosphere().sample(lat, lon, h, 305, 10.0);
    let panels = p.panel_model().expect("the default has panels");
    let u = -nalgebra::Vector3::new(1.0, 0.01, -0.002).normalize();
    g.bench_function("panel model with its Jacobian (one call)", |b| {
        b.iter(|| black_box(panels.linearised(black_box(&u), 7800.0, &gas)))
    });
    g.bench_function("panel model coefficients (one call)", |b| {
        b.iter(|| black_box(panels.coefficients(black_box(&u), 7800.0, &gas)))
    });
    let _ = v;
    g.finish();
}

criterion_group!(benches, frame, components);
criterion_main!(benches);
