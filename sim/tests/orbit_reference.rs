//! The integrator and the gravity stages against an independent reference: one revolution of
//! a GOCE-like orbit from `tools/refgen/orbit_reference.py` (the DOP853 tableau in extended
//! precision, its own spherical-harmonic field from the published JGM3 file; converged to
//! ~1 nm). The Rust side flies the plant's RK4 at the plant's 0.1 s step through
//! `Gravity::accel_stage`, the call the plant makes, for both `plant.gravity.stages` settings.

use dfac_sim::config::{GravityConfig, GravityModelName, GravityStages};
use dfac_sim::dynamics::{rk4_step_carried, Carry, Inertia, Loads, State};
use dfac_sim::earth::r_earth;
use dfac_sim::gravity::{Gravity, StageMemo};
use nalgebra::{UnitQuaternion, Vector3};
use serde_json::Value;

fn reference() -> Value {
    serde_json::from_str(include_str!("data/orbit_reference.json")).unwrap()
}

fn vec3(v: &Value) -> Vector3<f64> {
    let a: Vec<f64> = serde_json::from_value(v.clone()).unwrap();
    Vector3::new(a[0], a[1], a[2])
}

fn gravity(degree: usize, order: usize) -> Gravity {
    Gravity::new(&GravityConfig {
        model: GravityModelName::JGM3,
        degree,
        order,
        stages: GravityStages::Every,
        boundary_every: 1,
    })
    .unwrap()
}

/// What one propagation gives: the position error against the reference at each sample, m,
/// and the largest difference between the stage's field and the whole field there, m/s^2.
struct Flown {
    errors_m: Vec<f64>,
    max_force_error: f64,
}

/// `boundary_every`: `plant.gravity.boundary_every` (with `predicted`).
fn fly(reference: &Value, case: &str, stages: GravityStages, boundary_every: u32) -> Flown {
    let c = &reference["cases"][case];
    let g = gravity(
        c["degree"].as_u64().unwrap() as usize,
        c["order"].as_u64().unwrap() as usize,
    );
    let f = |k: &str| reference[k].as_f64().unwrap();
    let (theta0, w_e, h) = (f("theta0"), f("earth_rate"), f("step_s"));
    let drag = c["drag"].as_bool().unwrap().then(|| {
        let d = &reference["drag"];
        let g = |k: &str| d[k].as_f64().unwrap();
        (g("b_m2_kg"), g("rho0_kg_m3"), g("r_ref_m"), g("h_scale_m"))
    });
    let steps = reference["steps"].as_u64().unwrap();
    let every = reference["sample_every"].as_u64().unwrap();
    let expected: Vec<Vector3<f64>> = c["states"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| vec3(&Value::from(s.as_array().unwrap()[..3].to_vec())))
        .collect();
    let inertia = Inertia::new(&[173.8, 2823.9, 2796.6, 20.1, -1.8, -1.1]).unwrap();
    let mut s = State {
        r: vec3(&reference["r0"]),
        v: vec3(&reference["v0"]),
        q: UnitQuaternion::identity(),
        w: Vector3::zeros(),
    };
    let mut memo = StageMemo::new(boundary_every);
    let mut carry = Carry::default();
    let mut out = Flown {
        errors_m: Vec::new(),
        max_force_error: 0.0f64,
    };
    for i in 0..steps {
        let t0 = i as f64 * h;
        s = rk4_step_carried(&s, &mut carry, h, &inertia, |stage, st| {
            let re = r_earth(theta0 + w_e * (t0 + stage.offset));
            let r_ef = re.transpose() * st.r;
            let a_ef = g.accel_stage(stages, &mut memo, stage.index, &r_ef);
            out.max_force_error = out.max_force_error.max((a_ef - g.accel_ef(&r_ef)).norm());
            let mut accel = re * a_ef;
            if let Some((b, rho0, r_ref, scale)) = drag {
                let v_rel = st.v - Vector3::new(-w_e * st.r.y, w_e * st.r.x, 0.0);
                let rho = rho0 * (-(st.r.norm() - r_ref) / scale).exp();
                accel -= 0.5 * b * rho * v_rel.norm() * v_rel;
            }
            Loads {
                accel,
                torque: Vector3::zeros(),
            }
        });
        if (i + 1) % every == 0 || i + 1 == steps {
            let k = out.errors_m.len();
            out.errors_m.push((s.r - expected[k]).norm());
        }
    }
    assert_eq!(out.errors_m.len(), expected.len());
    out
}

#[test]
fn the_field_is_the_references_field() {
    let r = reference();
    let (j2, g10) = (gravity(2, 0), gravity(10, 10));
    assert_eq!(j2.mu(), r["gm"].as_f64().unwrap());
    for p in r["field_points"].as_array().unwrap() {
        let x = vec3(&p["r_ef"]);
        // Float64 evaluation of a ~9 m/s^2 sum: round-off ~1e-15 m/s^2; 100 times that.
        for (got, want) in [
            (j2.accel_ef(&x), vec3(&p["j2"])),
            (j2.central_j2_ef(&x), vec3(&p["j2"])),
            (g10.central_j2_ef(&x), vec3(&p["j2"])),
            (g10.accel_ef(&x), vec3(&p["jgm3_10x10"])),
        ] {
            assert!((got - want).norm() < 1e-13, "{got:?} vs {want:?} at {x:?}");
        }
    }
}

/// The `plant.gravity.stages` settings with their `boundary_every`: the exact setting, reuse,
/// and predicted with stage 4 evaluated every step, every 2nd, and every 4th (the default and
/// the longest the scenario takes: at 8, 70x70 is 1.7 um off).
const SETTINGS: [(GravityStages, u32); 5] = [
    (GravityStages::Every, 1),
    (GravityStages::Reuse, 1),
    (GravityStages::Predicted, 1),
    (GravityStages::Predicted, 2),
    (
        GravityStages::Predicted,
        dfac_sim::gravity::MAX_BOUNDARY_EVERY,
    ),
];

#[test]
fn one_revolution_is_within_a_micrometre_of_the_reference() {
    let r = reference();
    for case in ["j2", "jgm3_10x10", "j2_drag"] {
        for (stages, k) in SETTINGS {
            let flown = fly(&r, case, stages, k);
            let worst = flown.errors_m.iter().cloned().fold(0.0, f64::max);
            eprintln!(
                "{case} {stages:?} boundary_every {k}: position error {:.3} um after one revolution, worst {:.3} \
                 um at the 900 s samples; largest stage force error {:.2e} m/s^2",
                flown.errors_m.last().unwrap() * 1e6,
                worst * 1e6,
                flown.max_force_error
            );
            // The bound: 1 um after one revolution (the reference is good to ~1 nm).
            assert!(
                worst < 1e-6,
                "{case} {stages:?} {k}: {:?} m",
                flown.errors_m
            );
            match stages {
                GravityStages::Every => assert_eq!(flown.max_force_error, 0.0),
                // Stage 1 takes the last stage 4's rest from ~1e-6 m: |grad| (~4e-10 1/s^2)
                // x 1e-6 m, plus the closed-form J2's round-off against the series (1e-15).
                GravityStages::Reuse => assert!(flown.max_force_error < 1e-14),
                // Stages 2 and 3 off the cubic (1e-17) and a first-order step of 1 cm with a
                // derivative up to 1.6 s old: ~2 % of ~5e-12 m/s^2 (DERIVATIVE_REFRESH); stage 4
                // between evaluations off the cubic, below (4 h)^4 |d4/dt4| ~ 1e-16 m/s^2.
                // Measured 6.2e-14 / 9.0e-14 / 1.1e-13 at boundary_every 1 / 2 / 4 (10x10).
                GravityStages::Predicted => assert!(flown.max_force_error < 2e-13),
            }
        }
    }
}

#[test]
fn the_stage_approximations_hold_at_degree_70() {
    // No external reference at 70x70 (the Python field is too slow there): the approximations
    // against the exact setting of the same Rust field, one revolution. The rest's gradient is
    // ~10 times degree 10's and its along-track scale ~7 times shorter (r / (n v) ~ 12 s).
    let r = reference();
    let g = gravity(70, 70);
    let f = |k: &str| r[k].as_f64().unwrap();
    let (theta0, w_e, h) = (f("theta0"), f("earth_rate"), f("step_s"));
    let inertia = Inertia::new(&[173.8, 2823.9, 2796.6, 20.1, -1.8, -1.1]).unwrap();
    let fly = |stages: GravityStages, k: u32| {
        let mut s = State {
            r: vec3(&r["r0"]),
            v: vec3(&r["v0"]),
            q: UnitQuaternion::identity(),
            w: Vector3::zeros(),
        };
        let (mut memo, mut carry, mut worst) = (StageMemo::new(k), Carry::default(), 0.0f64);
        for i in 0..r["steps"].as_u64().unwrap() {
            let t0 = i as f64 * h;
            s = rk4_step_carried(&s, &mut carry, h, &inertia, |stage, st| {
                let re = r_earth(theta0 + w_e * (t0 + stage.offset));
                let r_ef = re.transpose() * st.r;
                let a = g.accel_stage(stages, &mut memo, stage.index, &r_ef);
                worst = worst.max((a - g.accel_ef(&r_ef)).norm());
                Loads {
                    accel: re * a,
                    torque: Vector3::zeros(),
                }
            });
        }
        (s.r, worst)
    };
    let (exact, _) = fly(GravityStages::Every, 1);
    for (stages, k) in &SETTINGS[1..] {
        let (got, force) = fly(*stages, *k);
        let d = (got - exact).norm();
        eprintln!(
            "70x70 {stages:?} boundary_every {k}: {:.3} um from every, force error {force:.2e} m/s^2",
            d * 1e6
        );
        // The same 1 um bound as against the reference at 10x10, and the plant's force bound
        // (100 times below TABLE 1's tightest band RMS, tests/fine_model.rs). Measured: the
        // cubic at stage 4 is 2.1e-11 m/s^2 off at boundary_every 4 (the rest's d4/dt4 at
        // 70x70 is ~1.5e-9 m/s^6), 0.08 um after the revolution; at 8 it would be 1.7 um.
        assert!(d < 1e-6, "{stages:?} {k}: {d:e} m");
        assert!(force < 8e-11, "{stages:?} {k}: {force:e} m/s^2");
    }
}
