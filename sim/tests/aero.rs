//! The air: Sentman's plate against independent reference vectors, the panel model's limits, the
//! wind's frame, and the environment caches against exact evaluation.

use dfac_sim::aero::panels::{Gas, Panel, PanelModel};
use dfac_sim::aero::sentman::{plate_force, Stream, AMU};
use dfac_sim::wind::{WindModel, WindPoint};
use dfac_sim::{Plant, PlantConfig};
use nalgebra::Vector3;

fn default_config() -> PlantConfig {
    let text = include_str!("../../scenarios/default.toml");
    let table: toml::Table = toml::from_str(text).expect("default scenario parses");
    table["plant"].clone().try_into().expect("plant section")
}

#[test]
fn sentman_plate_matches_independent_reference_vectors() {
    // tools/refgen/sentman_vectors.py: Doornbos's (2012) drag and lift coefficients written
    // independently in Python (standard library), over speed 2..12 km/s, ambient 300..2000 K,
    // masses 1..40 u (speed ratio 0.7..40), wall 100..1000 K, accommodation 0..1, incidence
    // 0..90 deg: 9,000 vectors.
    let text = include_str!("data/sentman_vectors.csv");
    let mut n = 0;
    let mut worst = 0.0f64;
    for line in text.lines().skip(1) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let [speed, temp, mass, wall, alpha, inc, cd, cl] = v[..] else {
            panic!("bad row {line}");
        };
        let st = Stream::new(speed, temp, mass * AMU, wall, alpha);
        let d = inc.to_radians();
        let n_plate = Vector3::z();
        // Gas moving at incidence d from the inward normal: gamma = -u.n = cos d.
        let u = Vector3::new(d.sin(), 0.0, -d.cos());
        let f = plate_force(&st, &u, &n_plate);
        let gamma = -u.dot(&n_plate);
        let perp = n_plate + gamma * u;
        let cl_ours = if perp.norm() > 0.0 {
            f.dot(&(-perp.normalize()))
        } else {
            0.0
        };
        // Both sides compute in f64 with the same constants; erf against erfc and the order of
        // operations differ by a few ulps: 1e-9 relative leaves a wide margin (the bound).
        for (ours, reference) in [(f.dot(&u), cd), (cl_ours, cl)] {
            let err = (ours - reference).abs() / reference.abs().max(1e-6);
            worst = worst.max(err);
            assert!(err < 1e-9, "{line}: {ours} vs {reference}");
        }
        n += 1;
    }
    assert_eq!(n, 9000);
    eprintln!("sentman vectors: {n}, worst relative error {worst:e}");
}

fn oxygen() -> Gas {
    let mut w = [0.0; 8];
    w[1] = 1.0;
    Gas {
        temp_k: 1000.0,
        mass_fractions: w,
    }
}

/// A thin plate (both sides) of 1 m^2 with normal `n` at the centre of mass.
fn thin_plate(n: Vector3<f64>) -> PanelModel {
    let side = |n: Vector3<f64>| Panel {
        name: "plate".into(),
        area_m2: 1.0,
        normal: n,
        centroid_m: Vector3::zeros(),
    };
    PanelModel::new("p", vec![side(n), side(-n)], 0.93, 300.0).unwrap()
}

#[test]
fn a_thin_plate_parallel_to_the_flow_feels_shear_only_at_the_textbook_value() {
    // Each side has the gas's thermal pressure and the re-emission recoil on it; on a thin plate
    // parallel to the flow they cancel, and what is left is the two sides' shear along the
    // flow, 2 / (s sqrt(pi)) (Schaaf & Chambre 1958; diffuse: full tangential accommodation).
    let m = thin_plate(Vector3::z());
    let u = -Vector3::x();
    let c = m.coefficients(&u, 7700.0, &oxygen());
    let s = Stream::new(7700.0, 1000.0, 16.0 * AMU, 300.0, 0.93).s;
    let shear = 2.0 / (s * std::f64::consts::PI.sqrt());
    assert!((c.force.dot(&u) - shear).abs() < 1e-15, "{}", c.force);
    assert!(
        c.force.y.abs() < 1e-18 && c.force.z.abs() < 1e-18,
        "{}",
        c.force
    );
}

#[test]
fn a_thin_plate_normal_to_the_flow_has_the_textbook_drag() {
    // Head on, s ~ 8.5: the windward side's 2 + 1/s^2 + sqrt(pi) V_r/V_i (Sentman's flat plate;
    // the hyperthermal limit is 2 + sqrt(pi) V_r/V_i); the lee side sees exp(-s^2) ~ 1e-31.
    let m = thin_plate(Vector3::x());
    let u = -Vector3::x();
    let c = m.coefficients(&u, 7700.0, &oxygen());
    let st = Stream::new(7700.0, 1000.0, 16.0 * AMU, 300.0, 0.93);
    let cd = 2.0 + 1.0 / (st.s * st.s) + std::f64::consts::PI.sqrt() * st.r;
    assert!((c.force.dot(&u) - cd).abs() < 1e-14, "{} {cd}", c.force);
    assert!(c.force.y == 0.0 && c.force.z == 0.0);
}

/// A wind of fixed local components: north, east.
struct Fixed([f64; 2]);

impl WindModel for Fixed {
    fn wind(&self, _: &WindPoint) -> [f64; 2] {
        self.0
    }
}

#[test]
fn the_wind_turned_into_j2000_points_north_and_east_at_the_sub_satellite_point() {
    let mut cfg = default_config();
    cfg.orbit.argument_of_latitude_deg = 50.0; // ~49.7 deg latitude: geodetic != geocentric
    for (ne, want_north) in [([100.0, 0.0], true), ([0.0, 100.0], false)] {
        let p = Plant::with_wind_model(&cfg, 1, Box::new(Fixed(ne))).unwrap();
        let r = p.state().r;
        let w = p.wind_exact(0.0, &r);
        // Earth-fixed: the same rotation the plant uses, from the epoch's GMST.
        let theta = p.epoch().gmst(0.0);
        let r_ef = dfac_sim::earth::r_earth(theta).transpose() * r;
        let w_ef = dfac_sim::earth::r_earth(theta).transpose() * w;
        let (lat, lon, _) = dfac_sim::earth::geodetic(&r_ef);
        let up = Vector3::new(lat.cos() * lon.cos(), lat.cos() * lon.sin(), lat.sin());
        let north = Vector3::new(-lat.sin() * lon.cos(), -lat.sin() * lon.sin(), lat.cos());
        let east = Vector3::new(-lon.sin(), lon.cos(), 0.0);
        let want = if want_north { north } else { east } * 100.0;
        assert!((w_ef - want).norm() < 1e-10, "{w_ef} vs {want}");
        // Horizontal on the ellipsoid, not on the sphere: at ~50 deg the geocentric vertical
        // differs by ~0.19 deg, which would put ~0.3 m/s of a north wind into it.
        assert!(w_ef.dot(&up).abs() < 1e-10);
        let geocentric_up = r_ef.normalize();
        if want_north {
            assert!(
                w_ef.dot(&geocentric_up).abs() > 0.1,
                "{}",
                w_ef.dot(&geocentric_up)
            );
        }
    }
}

#[test]
fn the_truth_frame_reports_the_wind_in_local_north_and_east() {
    let mut p =
        Plant::with_wind_model(&default_config(), 1, Box::new(Fixed([30.0, -70.0]))).unwrap();
    let (_, t0) = p.initial();
    assert!((t0.wind_ne[0] - 30.0).abs() < 1e-9 && (t0.wind_ne[1] + 70.0).abs() < 1e-9);
    let cmd = dfac_ipc::CommandFrame::default();
    let mut worst = 0.0f64;
    for _ in 0..100 {
        let (_, t) = p.step(&cmd);
        worst = worst
            .max((t.wind_ne[0] - 30.0).abs())
            .max((t.wind_ne[1] + 70.0).abs());
    }
    // Sampled each 1 s and extrapolated linearly in J2000 axes: the local frame turns at the
    // orbit rate (1.2e-3 rad/s), so the error is second order, ~(1.2e-3 * 1 s)^2 * 76 m/s.
    assert!(worst < 1e-3, "{worst}");
}

/// Largest difference per frame between two plants of the same seed, in acceleration units:
/// (aerodynamic force / mass, m/s^2; torque / smallest principal inertia, rad/s^2).
fn aero_difference(a: &PlantConfig, b: &PlantConfig, frames: u64) -> (f64, f64) {
    let mut pa = Plant::new(a, 5).unwrap();
    let mut pb = Plant::new(b, 5).unwrap();
    pa.initial();
    pb.initial();
    let ita = pa.orbit_mean_drag();
    let cmd = |i: u64| dfac_ipc::CommandFrame {
        frame: i,
        time: i as f64 * 0.1,
        ita_thrust: ita,
        ..Default::default()
    };
    let (mut df, mut dt) = (0.0f64, 0.0f64);
    let (m, j) = (a.spacecraft.mass_kg, a.spacecraft.inertia_kgm2[0]);
    for i in 0..frames {
        let (_, ta) = pa.step(&cmd(i));
        let (_, tb) = pb.step(&cmd(i));
        for k in 0..3 {
            df = df.max((ta.aero_force[k] - tb.aero_force[k]).abs() / m);
            dt = dt.max((ta.aero_torque[k] - tb.aero_torque[k]).abs() / j);
            // The frame means the dynamics integrate (what the DFAC sees) likewise.
            df = df.max((ta.accel_lorf[k] - tb.accel_lorf[k]).abs());
            dt = dt.max((ta.omega_dot[k] - tb.omega_dot[k]).abs());
        }
    }
    (df, dt)
}

#[test]
fn panel_linearisation_error_far_below_requirements() {
    // The panel coefficients evaluated exactly every 2 s (the default) and used in between as
    // their tangent in the flow direction, extrapolated in time, against the full model at
    // every RK stage; everything else identical (same seed, same caches). 10 min open loop, so
    // the attitude drifts freely and the flow direction moves more than under control.
    // Measured (largest force difference over the run): 1 s 3.6e-12, 2 s 1.6e-11, 3 s 3.8e-11
    // m/s^2; 2 s keeps a factor 5 to the bound.
    let cached = default_config();
    let mut exact = default_config();
    exact.aero.update_interval_s = 0.0;
    let (df, dt) = aero_difference(&cached, &exact, 6000);
    // TABLE 1's tightest bounds are 0.025 um/s^2/rtHz and 0.025 urad/s^2/rtHz in the MBW, ~8e-9
    // RMS over that 0.1 Hz band: a worst-case error 100 times below cannot move a cell by 1 %.
    assert!(df < 8e-11, "force difference {df:e} m/s^2");
    assert!(dt < 8e-11, "torque difference {dt:e} rad/s^2");
    eprintln!("panel linearisation: {df:e} m/s^2, {dt:e} rad/s^2");
}

#[test]
fn wind_cache_error_far_below_requirements() {
    // HWM93 evaluated every 5 s (the default) and extrapolated in J2000 axes by the parabola
    // through the last three samples (plant.integrator.cache_order 2), against an evaluation at
    // every RK stage; the panels exact in both, so only the wind differs. The wind changes over
    // a few hundred km (tens of seconds): measured, quadratic 5 s gives 1.8e-11 m/s^2 and
    // 2.9e-11 rad/s^2, 10 s 1.4e-10 (beyond the bound); linear 1 s 1.3e-11, 2 s 5.3e-11.
    let mut cached = default_config();
    cached.aero.update_interval_s = 0.0;
    let mut exact = cached.clone();
    exact.wind.update_interval_s = 0.0;
    let (df, dt) = aero_difference(&cached, &exact, 6000);
    // The same bound as the density's: 100 times below TABLE 1's tightest band RMS.
    assert!(df < 8e-11, "force difference {df:e} m/s^2");
    assert!(dt < 8e-11, "torque difference {dt:e} rad/s^2");
    eprintln!("wind cache: {df:e} m/s^2, {dt:e} rad/s^2");
}
