//! Whole-model tests of the fine model: physics, environment, sensors, determinism.
#![forbid(unsafe_code)]

mod common {
    use dfac_sim::PlantConfig;

    /// The `[plant]` table of the embedded default scenario.
    pub fn default_config() -> PlantConfig {
        let text = include_str!("../../scenarios/default.toml");
        let table: toml::Table = toml::from_str(text).expect("default scenario parses");
        table["plant"]
            .clone()
            .try_into()
            .expect("plant section deserialises")
    }
}

mod orbit {
    use dfac_sim::config::{GravityConfig, GravityModelName, GravityStages};
    use dfac_sim::dynamics::{rk4_step, Inertia, Loads, State};
    use dfac_sim::gravity::Gravity;
    use nalgebra::{UnitQuaternion, Vector3};

    const MU: f64 = 3.986_004_415e14; // JGM3 GM, m^3/s^2
    const R_E: f64 = 6_378_136.3; // JGM3 reference radius, m
    const J2: f64 = 1.082_626_68e-3; // JGM3: -sqrt(5) * C20_normalised

    fn circular(a: f64, inc: f64) -> State {
        let v = (MU / a).sqrt();
        State {
            r: Vector3::new(a, 0.0, 0.0),
            v: Vector3::new(0.0, v * inc.cos(), v * inc.sin()),
            q: UnitQuaternion::identity(),
            w: Vector3::zeros(),
        }
    }

    fn inertia() -> Inertia {
        Inertia::new(&[1.0, 1.0, 1.0, 0.0, 0.0, 0.0]).unwrap()
    }

    #[test]
    fn two_body_conserves_energy_and_angular_momentum_over_a_day() {
        let mut s = circular(R_E + 250e3, 96.7f64.to_radians());
        // Make it slightly eccentric so the test is not trivially symmetric.
        s.v *= 1.001;
        let energy = |s: &State| 0.5 * s.v.norm_squared() - MU / s.r.norm();
        let (e0, h0) = (energy(&s), s.r.cross(&s.v));
        let j = inertia();
        let h = 0.1;
        for _ in 0..864_000 {
            s = rk4_step(&s, h, &j, |_, st| Loads {
                accel: -MU * st.r / st.r.norm().powi(3),
                torque: Vector3::zeros(),
            });
        }
        let de = ((energy(&s) - e0) / e0).abs();
        let dh = (s.r.cross(&s.v) - h0).norm() / h0.norm();
        // RK4 truncation per step ~ (n h)^5 = (1.2e-4)^5, negligible; what remains is f64
        // round-off accumulated over 8.64e5 steps (~ sqrt(N) * 1e-16 ~ 1e-13, with margin).
        assert!(de < 1e-11, "relative energy drift {de:e}");
        assert!(dh < 1e-11, "relative angular momentum drift {dh:e}");
    }

    #[test]
    fn j2_node_precesses_at_sun_synchronous_rate() {
        let a = R_E + 250e3;
        let n = (MU / (a * a * a)).sqrt();
        // Sun-synchronous: node rate = 360 deg per tropical year = 1.99106e-7 rad/s.
        let target = std::f64::consts::TAU / (365.242_19 * 86_400.0);
        let cos_i = -target / (1.5 * n * J2 * (R_E / a).powi(2));
        let inc = cos_i.acos();
        let grav = Gravity::new(&GravityConfig {
            model: GravityModelName::JGM3,
            degree: 2,
            order: 0,
            stages: GravityStages::Every,
            boundary_every: 1,
        })
        .unwrap();
        // Zonal field only: axisymmetric, so Earth rotation does not matter (ITRF = J2000).
        let mut s = circular(a, inc);
        let j = inertia();
        let node = |s: &State| {
            let h = s.r.cross(&s.v);
            h.x.atan2(-h.y)
        };
        let (mut ts, mut nodes) = (Vec::new(), Vec::new());
        let h = 1.0;
        let mut unwrap = 0.0;
        let mut last = node(&s);
        for k in 0..=86_400 {
            if k % 60 == 0 {
                let mut o = node(&s);
                if o - last < -std::f64::consts::PI {
                    unwrap += std::f64::consts::TAU;
                }
                last = o;
                o += unwrap;
                ts.push(k as f64);
                nodes.push(o);
            }
            s = rk4_step(&s, h, &j, |_, st| Loads {
                accel: grav.accel_ef(&st.r),
                torque: Vector3::zeros(),
            });
        }
        // Least-squares slope removes the twice-per-orbit short-period oscillation of the node.
        let m = ts.len() as f64;
        let (tm, om) = (ts.iter().sum::<f64>() / m, nodes.iter().sum::<f64>() / m);
        let num: f64 = ts
            .iter()
            .zip(&nodes)
            .map(|(t, o)| (t - tm) * (o - om))
            .sum();
        let den: f64 = ts.iter().map(|t| (t - tm).powi(2)).sum();
        let rate_deg_day = (num / den).to_degrees() * 86_400.0;
        // First-order secular theory on osculating (not mean) initial elements: the two differ
        // by O(J2 (R/a)^2) ~ 1e-3 in a and so ~0.5 % in the rate; allow 1.5 %.
        let expected = target.to_degrees() * 86_400.0; // 0.98565 deg/day
        assert!(
            ((rate_deg_day - expected) / expected).abs() < 0.015,
            "node rate {rate_deg_day} deg/day vs {expected} at i = {} deg",
            inc.to_degrees()
        );
    }

    #[test]
    fn gravity_magnitude_at_250_km() {
        let g10 = Gravity::new(&GravityConfig {
            model: GravityModelName::JGM3,
            degree: 10,
            order: 10,
            stages: GravityStages::Every,
            boundary_every: 1,
        })
        .unwrap();
        let r = R_E + 250e3;
        for (lat, lon) in [
            (0.0f64, 0.0f64),
            (45.0, 100.0),
            (-80.0, -30.0),
            (89.0, 170.0),
        ] {
            let (la, lo) = (lat.to_radians(), lon.to_radians());
            let p = r * Vector3::new(la.cos() * lo.cos(), la.cos() * lo.sin(), la.sin());
            let g = g10.accel_ef(&p);
            let point = MU / (r * r); // 9.07 m/s^2
                                      // J2 changes |g| by at most 1.5 J2 (R/r)^2 * 2 ~ 0.3 %; higher terms by ~1e-4 m/s^2.
            assert!(
                ((g.norm() - point) / point).abs() < 5e-3,
                "|g| = {} at {lat},{lon}",
                g.norm()
            );
            // Points down to within the J2 deflection (~0.2 deg).
            assert!(g.normalize().dot(&-p.normalize()) > (0.3f64).to_radians().cos());
        }
    }
}

mod attitude {
    use dfac_sim::dynamics::{rk4_step, Inertia, Loads, State};
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn torque_free_body_conserves_angular_momentum_and_energy() {
        let j = Inertia::new(&[173.8, 2823.9, 2796.6, 20.1, -1.8, -1.1]).unwrap();
        let mut s = State {
            r: Vector3::zeros(),
            v: Vector3::zeros(),
            q: UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
            w: Vector3::new(0.01, 2e-3, -3e-3),
        };
        let h_in = |s: &State| s.q * (j.j * s.w);
        let energy = |s: &State| 0.5 * s.w.dot(&(j.j * s.w));
        let (h0, e0) = (h_in(&s), energy(&s));
        for _ in 0..36_000 {
            s = rk4_step(&s, 0.1, &j, |_, _| Loads {
                accel: Vector3::zeros(),
                torque: Vector3::zeros(),
            });
        }
        let dh = (h_in(&s) - h0).norm() / h0.norm();
        let de = ((energy(&s) - e0) / e0).abs();
        // RK4 global error ~ (|w| h)^4 |w| t = (1e-3)^4 * 36 ~ 4e-11 for 1 h at 0.01 rad/s, plus
        // quaternion renormalisation round-off; 1e-9 leaves margin for the tensor's coupling.
        assert!(dh < 1e-9, "relative |H| drift {dh:e}");
        assert!(de < 1e-9, "relative energy drift {de:e}");
        assert!((s.q.quaternion().norm() - 1.0).abs() < 1e-15);
    }
}

mod igrf {
    use dfac_sim::magnetic::Igrf;

    fn days_since_1970(decimal_year: f64) -> f64 {
        // The conversion the reference generator used (igrf_vectors.README.txt).
        let y = decimal_year.floor() as i32;
        let leap = (y % 4 == 0 && y % 100 != 0) || y % 400 == 0;
        let len = if leap { 366.0 } else { 365.0 };
        let jan1 = (1970..y)
            .map(|k| {
                if (k % 4 == 0 && k % 100 != 0) || k % 400 == 0 {
                    366.0
                } else {
                    365.0
                }
            })
            .sum::<f64>();
        jan1 + (decimal_year - y as f64) * len
    }

    #[test]
    fn matches_ppigrf_on_stored_vectors() {
        let csv = include_str!("data/igrf_vectors.csv");
        let mut worst: f64 = 0.0;
        let mut rows = 0;
        for line in csv.lines().skip(1) {
            let f: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
            let igrf = Igrf::new(13, days_since_1970(f[0])).unwrap();
            let b = igrf.spherical(f[1] * 1e3, f[2].to_radians(), f[3].to_radians(), 0.0);
            for k in 0..3 {
                worst = worst.max((b[k] - f[4 + k]).abs());
            }
            rows += 1;
        }
        assert_eq!(rows, 60);
        // The reference is a double-precision evaluation of the same series; 1e-6 nT is 2e-11 of
        // the field, far below the model's own accuracy and above accumulated round-off.
        assert!(worst < 1e-6, "worst component difference {worst:e} nT");
    }

    #[test]
    fn dipole_strength_and_date_range() {
        let igrf = Igrf::new(1, 14_549.0).unwrap(); // 2009-11-01
                                                    // Equatorial dipole field at the surface, g10 ~ -29,500 nT: |B_theta| ~ |g10|.
        let b = igrf.spherical(6_371_200.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0);
        assert!((b[1].abs() - 29_500.0).abs() < 2_000.0, "{b:?}");
        let e = Igrf::new(13, 20_000.0).unwrap_err().to_string(); // 2024
        assert!(e.contains("plant.epoch"), "{e}");
    }
}

mod plant {
    use super::common::default_config;
    use dfac_ipc::{sensor_valid, AsBytes, CommandFrame, N_MTA};
    use dfac_sim::Plant;

    fn cmd(frame: u64, ita: f64) -> CommandFrame {
        CommandFrame {
            frame,
            time: frame as f64 * 0.1,
            ita_thrust: ita,
            mta_thrust: [0.0; N_MTA],
            mode: 0,
            health: 0,
            mtq_dipole: [0.0; 3],
        }
    }

    #[test]
    fn gps_arrives_at_1_hz_with_its_latency() {
        let mut p = Plant::new(&default_config(), 3).unwrap();
        let (s0, _) = p.initial();
        assert_eq!(s0.valid & sensor_valid::GPS, 0);
        let mut arrivals = Vec::new();
        let mut truth_at = std::collections::HashMap::new();
        truth_at.insert(0u64, *p.state());
        for i in 0..50u64 {
            let (s, _) = p.step(&cmd(i, 5e-3));
            truth_at.insert(s.frame, *p.state());
            if s.valid & sensor_valid::GPS != 0 {
                arrivals.push((s.frame, s.gps_time, s.gps_position));
            }
        }
        // Sampled at whole seconds, delivered 0.2 s (2 frames) later.
        let frames: Vec<u64> = arrivals.iter().map(|a| a.0).collect();
        assert_eq!(frames, vec![2, 12, 22, 32, 42]);
        for (f, tag, pos) in arrivals {
            assert!((tag - (f - 2) as f64 * 0.1).abs() < 1e-12);
            let r = truth_at[&(f - 2)].r;
            let err =
                ((pos[0] - r.x).powi(2) + (pos[1] - r.y).powi(2) + (pos[2] - r.z).powi(2)).sqrt();
            // 2 m per axis: the 3-D error is below 6 sigma-per-axis with overwhelming odds.
            assert!(err < 12.0, "GPS error {err} m");
        }
    }

    #[test]
    fn cold_redundant_star_tracker_switch() {
        let mut cfg = default_config();
        cfg.star_tracker.switch_at_s = 1.0;
        cfg.star_tracker.switch_outage_s = 0.5;
        let mut p = Plant::new(&cfg, 3).unwrap();
        p.initial();
        let mut log = Vec::new();
        for i in 0..25u64 {
            let (s, _) = p.step(&cmd(i, 5e-3));
            log.push((s.frame, s.stu_unit, s.valid & sensor_valid::STU != 0));
        }
        for (f, unit, valid) in log {
            let expect = match f {
                0..=9 => (0, true),    // unit A until t = 1 s
                10..=14 => (1, false), // B warming up for 0.5 s
                _ => (1, true),
            };
            assert_eq!((unit, valid), expect, "frame {f}");
        }
    }

    #[test]
    fn star_tracker_error_is_noise_plus_misalignment() {
        let mut p = Plant::new(&default_config(), 5).unwrap();
        p.initial();
        let mut sq = [0.0f64; 3];
        let n = 2000;
        for i in 0..n {
            let (s, t) = p.step(&cmd(i, 5e-3));
            let qs = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                s.stu_quaternion[0],
                s.stu_quaternion[1],
                s.stu_quaternion[2],
                s.stu_quaternion[3],
            ));
            let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                t.attitude[0],
                t.attitude[1],
                t.attitude[2],
                t.attitude[3],
            ));
            let e = (q.inverse() * qs).scaled_axis();
            for k in 0..3 {
                sq[k] += e[k] * e[k];
            }
        }
        // RMS per axis = sqrt(noise^2 + misalignment^2): 22 urad across, 100 urad about z;
        // the sample RMS of 2000 draws is within ~5 % (1/sqrt(2N) = 1.6 %, plus one random
        // misalignment draw of 10 urad that moves the x/y RMS by up to ~25 %).
        let rms: Vec<f64> = sq.iter().map(|s| (s / n as f64).sqrt() * 1e6).collect();
        assert!(rms[0] > 15.0 && rms[0] < 45.0, "{rms:?}");
        assert!(rms[1] > 15.0 && rms[1] < 45.0, "{rms:?}");
        assert!(rms[2] > 90.0 && rms[2] < 115.0, "{rms:?}");
    }

    fn run_hash(seed: u64, frames: u64) -> Vec<u8> {
        let mut p = Plant::new(&default_config(), seed).unwrap();
        let mut bytes = Vec::new();
        let (s, t) = p.initial();
        bytes.extend_from_slice(s.as_bytes());
        bytes.extend_from_slice(t.as_bytes());
        for i in 0..frames {
            let (s, t) = p.step(&cmd(i, 6e-3));
            bytes.extend_from_slice(s.as_bytes());
            bytes.extend_from_slice(t.as_bytes());
        }
        bytes
    }

    #[test]
    fn same_seed_bit_identical_other_seed_differs() {
        let a = run_hash(11, 300);
        assert_eq!(a, run_hash(11, 300));
        assert_ne!(a, run_hash(12, 300));
    }

    #[test]
    fn environment_cache_error_far_below_requirements() {
        // Same seed: the noise is identical, so differences come from the cached density and
        // gas (5 s), wind (5 s), field (2 s), all three extrapolated quadratically, and panel
        // coefficients (2 s, linear) against evaluating all of them at every RK stage.
        // Measured: 3.7e-11 m/s^2 with the caches at 1 s, linear (the earlier default).
        let mut exact = default_config();
        exact.atmosphere.update_interval_s = 0.0;
        exact.magnetic.update_interval_s = 0.0;
        exact.wind.update_interval_s = 0.0;
        exact.aero.update_interval_s = 0.0;
        let mut pa = Plant::new(&default_config(), 9).unwrap();
        let mut pb = Plant::new(&exact, 9).unwrap();
        pa.initial();
        pb.initial();
        let ita = pa.orbit_mean_drag();
        let (mut da, mut dw) = (0.0f64, 0.0f64);
        for i in 0..6000u64 {
            let (_, ta) = pa.step(&cmd(i, ita));
            let (_, tb) = pb.step(&cmd(i, ita));
            for k in 0..3 {
                da = da.max((ta.accel_lorf[k] - tb.accel_lorf[k]).abs());
                dw = dw.max((ta.omega_dot[k] - tb.omega_dot[k]).abs());
            }
        }
        // TABLE 1's tightest bounds are 0.025 um/s^2/rtHz and 0.025 urad/s^2/rtHz in the MBW,
        // i.e. ~8e-9 m/s^2 RMS over that 0.1 Hz band. A worst-case error 100 times smaller cannot
        // move any cell by more than 1 %.
        assert!(da < 8e-11, "max accel difference {da:e} m/s^2");
        assert!(dw < 8e-11, "max angular accel difference {dw:e} rad/s^2");
        eprintln!("environment caches: {da:e} m/s^2, {dw:e} rad/s^2");
    }

    #[test]
    fn gravity_stages_against_the_exact_setting_in_the_plant() {
        // The default's stage sharing against the whole field at every stage, in the whole
        // plant (attitude, drag, caches, noise of the same seed), 10 min; the cost counts too.
        use dfac_sim::config::GravityStages;
        let mut exact = default_config();
        exact.gravity.stages = GravityStages::Every;
        let mut reuse = default_config();
        reuse.gravity.stages = GravityStages::Reuse;
        let mut every_step = default_config();
        every_step.gravity.boundary_every = 1;
        assert_eq!(default_config().gravity.stages, GravityStages::Predicted);
        assert_eq!(default_config().gravity.boundary_every, 2);
        let mut plants =
            [&default_config(), &reuse, &every_step, &exact].map(|c| Plant::new(c, 9).unwrap());
        let ita = plants[0].orbit_mean_drag();
        let (mut dr, mut da, mut calls) = ([0.0f64; 3], [0.0f64; 3], [0u32; 4]);
        for p in plants.iter_mut() {
            p.initial();
        }
        for i in 0..6000u64 {
            let t = plants.each_mut().map(|p| p.step(&cmd(i, ita)).1);
            for (k, p) in plants.iter().enumerate() {
                calls[k] += p.last_cost().gravity_calls;
            }
            for k in 0..3 {
                for j in 0..3 {
                    dr[k] = dr[k].max((t[k].position[j] - t[3].position[j]).abs());
                    da[k] = da[k].max((t[k].accel_lorf[j] - t[3].accel_lorf[j]).abs());
                }
            }
        }
        eprintln!(
            "gravity stages, 10 min: predicted (2), reuse, predicted (1) {dr:?} m, {da:?} m/s^2, \
             {calls:?}"
        );
        // The orbit test's bounds scaled to 10 min (1e-8 m there after 90 min), and the
        // environment caches' force bound (100 times below TABLE 1's tightest band RMS).
        for k in 0..3 {
            assert!(dr[k] < 1e-8, "position difference {:e} m", dr[k]);
            assert!(da[k] < 8e-11, "accel difference {:e} m/s^2", da[k]);
        }
        // 4 evaluations a step exact; reuse 3 (+1 the first step). Predicted, stage 4 every
        // step: the first step 4, the next two 3 (the history of four boundaries fills), then
        // 1 a step and 2 more at every 16th (steps 18, 34, ..., 5986: 374 of them). Every 2nd
        // step (the default): the same but stage 4 only at steps 1-6 (four evaluations 2 steps
        // apart fill) and then at steps 8, 10, ..., 6000 (2,997).
        assert_eq!(calls[3], 4 * 6000);
        assert_eq!(calls[1], 3 * 6000 + 1);
        assert_eq!(calls[2], 4 + 2 * 3 + 5997 + 2 * 374);
        assert_eq!(calls[0], 4 + 2 * 3 + 3 + 2997 + 2 * 374);
    }
}

mod drag {
    use super::common::default_config;
    use dfac_sim::config::SolarPreset;
    use dfac_sim::Plant;

    /// (min, max, mean) along-track drag in mN along one revolution of the default orbit,
    /// computed independently with pymsis 0.13.0 (NRL's NRLMSISE-00 Fortran, version=0) for
    /// A = 1.1 m^2 and Cd 2.3, 2.6, 3.0 (script: tools/refgen/dragcheck.py). The parameter sheet's
    /// "expected" ranges (worst 6.3..12.8 mN, max/min 1.5..1.8) are not reproduced by NRLMSISE-00
    /// for a 250 km mean-altitude orbit: they correspond to a constant ~265-270 km. These
    /// independent figures replace them (see the closing note of the fine-model issue).
    const PYMSIS: [(SolarPreset, [[f64; 3]; 3]); 4] = [
        (
            SolarPreset::Low,
            [[1.91, 4.53, 3.01], [2.16, 5.13, 3.40], [2.49, 5.91, 3.93]],
        ),
        (
            SolarPreset::Mean,
            [[4.83, 9.57, 6.98], [5.46, 10.81, 7.89], [6.30, 12.48, 9.10]],
        ),
        (
            SolarPreset::High,
            [
                [6.61, 13.43, 9.76],
                [7.47, 15.19, 11.04],
                [8.62, 17.52, 12.74],
            ],
        ),
        (
            SolarPreset::Extreme,
            [
                [8.51, 17.71, 12.86],
                [9.62, 20.02, 14.54],
                [11.10, 23.10, 16.77],
            ],
        ),
    ];

    /// The box model's drag (the reference computation is of a constant Cd A).
    fn stats(solar: SolarPreset, frontal_only: bool) -> (f64, f64, f64) {
        let mut cfg = default_config();
        cfg.atmosphere.solar = solar;
        cfg.orbit.altitude_km = 250.0;
        cfg.aero.model = dfac_sim::config::AeroModelName::Box;
        cfg.wind.model = dfac_sim::config::WindModelName::Off;
        if frontal_only {
            cfg.aero.box_model.areas_m2 = [1.1, 0.0, 0.0];
        }
        let d = Plant::new(&cfg, 1).unwrap().drag_along_initial_orbit(3600);
        let lo = d.iter().cloned().fold(f64::INFINITY, f64::min) * 1e3;
        let hi = d.iter().cloned().fold(0.0, f64::max) * 1e3;
        (lo, hi, d.iter().sum::<f64>() / d.len() as f64 * 1e3)
    }

    #[test]
    fn drag_matches_independent_nrlmsise_along_the_orbit() {
        for (solar, [_, cd26, _]) in PYMSIS {
            let (lo, hi, mean) = stats(solar, true);
            // tobari is within 0.9 % of pymsis; |v_x/v| < 1 with co-rotation
            // trims the frontal projection by < 0.2 %; the reference is rounded to 0.01 mN.
            for (ours, reference) in [(lo, cd26[0]), (hi, cd26[1]), (mean, cd26[2])] {
                assert!(
                    ((ours - reference) / reference).abs() < 0.012,
                    "{solar:?}: {ours} vs {reference} mN"
                );
            }
        }
    }

    #[test]
    fn drag_range_per_solar_preset_within_expected() {
        // With the full attitude-dependent area the cross-wind of the co-rotating atmosphere
        // adds lateral area (up to +11 % at the equator); the range must still lie inside the
        // NRLMSISE-00 span over Cd 2.3..3.0 at A = 1.1 m^2, the parameter sheet's definition.
        for (solar, [cd23, _, cd30]) in PYMSIS {
            let (lo, hi, _) = stats(solar, false);
            assert!(
                lo >= cd23[0] && hi <= cd30[1],
                "{solar:?}: {lo}..{hi} mN outside {}..{}",
                cd23[0],
                cd30[1]
            );
            // Orbit max/min: altitude (239.5..260.5 km geodetic) and latitude drive it to ~2.
            assert!(
                (1.9..2.7).contains(&(hi / lo)),
                "{solar:?}: max/min {}",
                hi / lo
            );
        }
    }
}

mod integrator {
    use super::common::default_config;
    use dfac_ipc::CommandFrame;
    use dfac_sim::Plant;

    #[test]
    fn one_rk4_step_per_frame_is_converged() {
        let mut fine = default_config();
        fine.integrator.substeps = 8;
        let mut a = Plant::new(&default_config(), 2).unwrap();
        let mut b = Plant::new(&fine, 2).unwrap();
        a.initial();
        b.initial();
        let (mut da, mut dw) = (0.0f64, 0.0f64);
        for i in 0..18_000u64 {
            // MTAs firing too, so the attitude is driven.
            let c = CommandFrame {
                frame: i,
                time: i as f64 * 0.1,
                ita_thrust: 12e-3,
                mta_thrust: [0.2e-3, 0.0, 0.1e-3, 0.0, 0.0, 0.3e-3, 0.0, 0.1e-3],
                mode: 0,
                health: 0,
                mtq_dipole: [0.0; 3],
            };
            let (_, ta) = a.step(&c);
            let (_, tb) = b.step(&c);
            for k in 0..3 {
                da = da.max((ta.accel_lorf[k] - tb.accel_lorf[k]).abs());
                dw = dw.max((ta.omega_dot[k] - tb.omega_dot[k]).abs());
            }
        }
        let dr = (a.state().r - b.state().r).norm();
        // 30 min: RK4's error at h = 0.1 s against h = 0.0125 s. Position to well below the
        // GPS noise (2 m); frame-mean accelerations to 100 times below TABLE 1's tightest
        // band RMS (~8e-9), so one step per frame is enough for every requirement.
        assert!(dr < 1e-3, "position difference {dr} m");
        assert!(da < 8e-11, "accel difference {da:e}");
        assert!(dw < 8e-11, "angular accel difference {dw:e}");
    }
}

mod envelope {
    use super::common::default_config;
    use dfac_sim::config::SolarPreset;
    use dfac_sim::envelope::{ita_envelope, MARGIN};
    use dfac_sim::Plant;

    /// The default with the box model, no wind, at 250 km (the references below are of a
    /// constant Cd A along a 250 km circle).
    fn boxed() -> dfac_sim::PlantConfig {
        let mut cfg = calm();
        cfg.aero.model = dfac_sim::config::AeroModelName::Box;
        cfg
    }

    /// The default without wind at 250 km (the panel references below have none).
    fn calm() -> dfac_sim::PlantConfig {
        let mut cfg = default_config();
        cfg.wind.model = dfac_sim::config::WindModelName::Off;
        cfg.orbit.altitude_km = 250.0;
        cfg
    }

    /// Peak along-track drag over a day of the initial orbit at `altitude_km`, N, computed here
    /// from the plant's drag samples (the envelope's own search is not reused).
    fn peak(solar: SolarPreset, altitude_km: f64) -> f64 {
        let mut cfg = default_config();
        cfg.atmosphere.solar = solar;
        cfg.orbit.altitude_km = altitude_km;
        let p = Plant::new(&cfg, 0).unwrap();
        p.drag_over_revolutions(86_400.0 / p.initial_period(), 90)
            .into_iter()
            .fold(0.0, f64::max)
    }

    #[test]
    fn extreme_activity_at_250_km_is_outside_and_the_lowest_altitude_is_the_boundary() {
        let mut cfg = default_config();
        cfg.atmosphere.solar = SolarPreset::Extreme;
        let e = ita_envelope(&cfg).unwrap();
        let limit = (1.0 - MARGIN) * 20e-3;
        assert!(!e.inside, "{e:?}");
        // The drag model's peak exceeds the ITA's 20 mN (22.3 mN).
        assert!(e.drag_range_n[1] > 20e-3, "{e:?}");
        let h = e.lowest_altitude_km.unwrap();
        // The boundary: inside at h, outside 0.2 km below (the search resolves 0.1 km).
        assert!(peak(SolarPreset::Extreme, h) <= limit, "{h} km");
        assert!(peak(SolarPreset::Extreme, h - 0.2) > limit, "{h} km");
        // Above 250 km: panels give ~1.6 times the box's drag (tools/refgen/panel_dragcheck.py:
        // 280.1 km at 250 km's activity without wind).
        assert!((250.0..300.0).contains(&h), "{h} km");
    }

    /// `tools/refgen/dragcheck.py` (c), pymsis 0.13.0 NRLMSISE-00 along the same circle with its
    /// own geometry and bisection: (peak drag at 250 km mN, lowest altitude within 18 mN km).
    const PYMSIS_ENVELOPE: [(SolarPreset, f64, f64); 4] = [
        (SolarPreset::Low, 5.71, 214.7),
        (SolarPreset::Mean, 12.21, 235.3),
        (SolarPreset::High, 17.14, 247.9),
        (SolarPreset::Extreme, 22.54, 260.6),
    ];

    /// `tools/refgen/panel_dragcheck.py` (f): pymsis species and temperature, Sentman's drag and
    /// lift per panel and species written independently, the scenario's panels, no wind: (peak
    /// drag at 250 km mN, lowest altitude within 18 mN km).
    const PYMSIS_PANELS: [(SolarPreset, f64, f64); 4] = [
        (SolarPreset::Low, 7.89, 222.9),
        (SolarPreset::Mean, 17.19, 248.2),
        (SolarPreset::High, 24.55, 263.9),
        (SolarPreset::Extreme, 32.69, 280.1),
    ];

    #[test]
    fn panel_envelope_matches_an_independent_pymsis_sentman_computation() {
        for (solar, peak_mn, lowest_km) in PYMSIS_PANELS {
            let mut cfg = calm();
            cfg.atmosphere.solar = solar;
            let e = ita_envelope(&cfg).unwrap();
            // tobari's density and composition are within 0.9 % of pymsis's; the references
            // are rounded to 0.01 mN and 0.1 km.
            let p = e.drag_range_n[1] * 1e3;
            assert!(((p - peak_mn) / peak_mn).abs() < 0.01, "{solar:?}: {p} mN");
            let h = e.lowest_altitude_km.unwrap();
            assert!((h - lowest_km).abs() < 0.6, "{solar:?}: {h} km");
        }
    }

    #[test]
    fn envelope_matches_an_independent_pymsis_computation() {
        for (solar, peak_mn, lowest_km) in PYMSIS_ENVELOPE {
            let mut cfg = boxed();
            cfg.atmosphere.solar = solar;
            let e = ita_envelope(&cfg).unwrap();
            // tobari is within 0.9 % of pymsis; the references are rounded to 0.01 mN.
            let p = e.drag_range_n[1] * 1e3;
            assert!(((p - peak_mn) / peak_mn).abs() < 0.01, "{solar:?}: {p} mN");
            // A 0.9 % density difference moves the boundary by H * 0.009 ~ 0.4 km (scale
            // height H ~ 40 km); both searches resolve 0.1 km.
            let h = e.lowest_altitude_km.unwrap();
            assert!((h - lowest_km).abs() < 0.6, "{solar:?}: {h} km");
        }
    }

    #[test]
    fn the_default_is_inside_with_margin_and_the_next_preset_is_not() {
        // The design case (scenarios/default.toml): `mean` at 255 km, panels, HWM93 winds.
        let e = ita_envelope(&default_config()).unwrap();
        assert!(e.inside, "{e:?}");
        assert!(e.drag_range_n[1] <= (1.0 - MARGIN) * 20e-3, "{e:?}");
        assert!(e.lowest_altitude_km.unwrap() <= 255.0, "{e:?}");
        // `high` is not inside there (so `mean` is the highest preset that is), and lower
        // activity is inside from a lower altitude.
        let mut cfg = default_config();
        cfg.atmosphere.solar = SolarPreset::High;
        let h = ita_envelope(&cfg).unwrap();
        assert!(!h.inside && h.lowest_altitude_km.unwrap() > 255.0, "{h:?}");
        cfg.atmosphere.solar = SolarPreset::Low;
        let l = ita_envelope(&cfg).unwrap();
        assert!(l.lowest_altitude_km < e.lowest_altitude_km, "{l:?} {e:?}");
    }
}
