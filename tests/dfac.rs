//! Whole-run tests of the `dfac` tool: noise shapes, runs, determinism, the command line.
#![forbid(unsafe_code)]

mod common {
    use std::path::PathBuf;
    use std::sync::{Mutex, MutexGuard};

    /// Tests that measure or depend on wall-clock timing take this lock, so that none of them
    /// runs beside another: the preemption test holds a SCHED_FIFO thread busy on CPU 0 for
    /// 150 ms per second, which would eat the 50 ms slack of a wall-clock PIL run there.
    pub fn wall_clock() -> MutexGuard<'static, ()> {
        static LOCK: Mutex<()> = Mutex::new(());
        LOCK.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A fresh empty folder under the system temp dir.
    pub fn temp_dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("dfac-test-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }
}

mod noise_shapes {
    use dfac::report::psd::{welch, WelchConfig};
    use dfac_sim::noise::{GaussMarkov, GradiometerAxis, GradiometerSpec, White};
    use dfac_sim::rng::Streams;
    use std::f64::consts::PI;

    const T: f64 = 0.1;
    const N: usize = 1 << 21; // 58 h at 10 Hz
    const NPERSEG: usize = 1 << 15; // df = 0.31 mHz

    /// Mean of measured / expected density over the bins of [lo, hi].
    fn band_ratio(x: &[f64], expected: impl Fn(f64) -> f64, lo: f64, hi: f64) -> f64 {
        let p = welch(x, &WelchConfig::new(1.0 / T, NPERSEG, NPERSEG / 2)).unwrap();
        let (mut sum, mut n) = (0.0, 0);
        for (f, d) in p.freqs.iter().zip(&p.density) {
            if *f >= lo && *f <= hi {
                sum += d / expected(*f).powi(2);
                n += 1;
            }
        }
        sum / n as f64
    }

    // Tolerance for a band-mean density ratio: one Welch bin of K = 127 half-overlapping Hann
    // segments has relative std 1.056/sqrt(127) = 9.4 %; neighbouring bins are correlated
    // (about 1.94 bins per independent value), so a band of M bins averages to
    // 9.4 %/sqrt(M/1.94). The narrowest band (F0 from 4 bins up, 13 bins) gives 3.6 %: 12 % is
    // over 3 sigma. F0 starts at the 4th bin so that Hann leakage of the steep 1/f^2 spectrum
    // from the lowest bins stays below 1 %.
    const TOL: f64 = 0.12;
    const BANDS: [(f64, f64, &str); 3] = [
        (4.0 / (NPERSEG as f64 * T), 0.005, "F0"),
        (0.005, 0.1, "F1"),
        (0.1, 5.0, "F2"),
    ];

    #[test]
    fn gradiometer_noise_has_specified_shape_in_each_band() {
        let s = Streams::new(21);
        for (s0, name) in [(1e-10, "linear"), (5e-10, "angular")] {
            let spec = GradiometerSpec {
                s0,
                f_lo: 0.005,
                f_hi: 0.1,
                t: T,
                bias_sigma: 0.0,
            };
            let mut axis = GradiometerAxis::new(&spec, &s, name);
            let x: Vec<f64> = (0..N).map(|_| axis.sample()).collect();
            for (lo, hi, band) in BANDS {
                let r = band_ratio(&x, |f| axis.root_psd(f, T), lo, hi);
                assert!((r - 1.0).abs() < TOL, "{name} {band}: density ratio {r}");
            }
            // The discrete shape is the specified continuous one, s0 sqrt(1 + (f_lo/f)^2 +
            // (f/f_hi)^4), to (sin(pi f T)/(pi f T))^2 = 3.3 % at 1 Hz and better below, so the
            // model is the spec through the control band (at Nyquist the f^2 part is 0.41 of it).
            for f in [0.001, 0.005, 0.02, 0.1, 0.5, 1.0] {
                let spec = s0 * (1.0 + (0.005f64 / f).powi(2) + (f / 0.1f64).powi(4)).sqrt();
                let rel = axis.root_psd(f, T) / spec - 1.0;
                assert!(rel.abs() < 0.035, "{name} at {f} Hz: {rel}");
            }
        }
    }

    #[test]
    fn thruster_white_noise_level() {
        let mut w = White::from_root_psd(10e-6, T, Streams::new(3).gauss("ita"));
        let x: Vec<f64> = (0..N).map(|_| w.sample()).collect();
        for (lo, hi, band) in BANDS {
            let r = band_ratio(&x, |_| 10e-6, lo, hi);
            assert!((r - 1.0).abs() < TOL, "{band}: {r}");
        }
    }

    #[test]
    fn density_variability_is_first_order_gauss_markov() {
        let (sigma, tau) = (0.05, 60.0);
        let mut gm = GaussMarkov::new(sigma, tau, T, Streams::new(4).gauss("gm"));
        let x: Vec<f64> = (0..N).map(|_| gm.sample()).collect();
        // Exact AR(1) density: 2T s^2 (1 - phi^2) / |1 - phi e^{-j 2 pi f T}|^2.
        let phi = (-T / tau).exp();
        let expected = |f: f64| {
            let c = (2.0 * PI * f * T).cos();
            (2.0 * T * sigma * sigma * (1.0 - phi * phi) / (1.0 + phi * phi - 2.0 * phi * c)).sqrt()
        };
        for (lo, hi, band) in BANDS {
            let r = band_ratio(&x, expected, lo, hi);
            assert!((r - 1.0).abs() < TOL, "{band}: {r}");
        }
        let var = x.iter().map(|v| v * v).sum::<f64>() / N as f64;
        // 2^21 samples with correlation 600 samples: ~3500 independent, so the variance is
        // within 3 * sqrt(2/3500) = 7 %.
        assert!(
            (var.sqrt() / sigma - 1.0).abs() < 0.07,
            "std {}",
            var.sqrt()
        );
    }
}

mod runs {
    use super::common::temp_dir;
    use dfac::runner::{open_loop, RunOptions};
    use dfac::scenario::{Overrides, Scenario};

    fn short(seed: u64) -> Scenario {
        Scenario::load(
            None,
            &Overrides {
                duration_s: Some(900.0),
                seed: Some(seed),
                ..Default::default()
            },
        )
        .unwrap()
    }

    #[test]
    fn same_seed_bit_identical_different_seed_differs() {
        let dir = temp_dir("determinism");
        let opts = RunOptions {
            out_dir: dir.clone(),
            telemetry_every: 0,
            progress: false,
        };
        let a = open_loop(&short(7), &opts).unwrap();
        let b = open_loop(&short(7), &opts).unwrap();
        let c = open_loop(&short(8), &opts).unwrap();
        assert_eq!(a.telemetry_hash, b.telemetry_hash);
        assert_eq!(a.command_hash, b.command_hash);
        assert_ne!(
            a.telemetry_hash, c.telemetry_hash,
            "a different seed must give different noise"
        );
        assert_eq!(a.frames, 9000);
        std::fs::remove_dir_all(dir).ok();
    }
}

mod cli {
    use super::common::temp_dir;
    use std::process::Command;

    fn dfac(args: &[&str]) -> std::process::Output {
        Command::new(env!("CARGO_BIN_EXE_dfac"))
            .args(args)
            .output()
            .unwrap()
    }

    #[test]
    fn open_loop_run_writes_results_folder() {
        let dir = temp_dir("run");
        let out = dir.join("r");
        let o = dfac(&[
            "run",
            "--open-loop",
            "--duration",
            "1200",
            "--seed",
            "3",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        for f in [
            "scenario.toml",
            "telemetry.csv",
            "summary.json",
            "report.md",
            "fig1_drag_time.svg",
            "fig1_drag_time.csv",
            "fig1_drag_psd.svg",
            "fig1_drag_psd.csv",
            "fig2_gradiometer_linear.svg",
            "fig2_gradiometer_linear.csv",
            "fig2_gradiometer_angular.svg",
            "fig2_gradiometer_angular.csv",
            "fig4_a.svg",
            "fig4_a.csv",
            "fig5_q.svg",
            "fig5_delta_omega.svg",
            "fig5_omega_dot.svg",
            "timing.json",
        ] {
            assert!(out.join(f).is_file(), "missing {f}");
        }
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(s["seed"], 3);
        assert_eq!(s["frames"], 12_000);
        assert_eq!(s["sim_time_s"], 1200.0);
        // 1200 s minus the 600 s transient = 6000 samples: the segment falls to 4096.
        assert_eq!(s["welch"]["nperseg"], 4096);
        assert_eq!(s["welch"]["noverlap"], 2048);
        // The F0 estimate falls to the same power of two; the F0 RMS spans all 6000 samples.
        assert_eq!(s["welch_f0"]["nperseg"], 4096);
        assert_eq!(s["welch_f0"]["segments"], 1);
        assert_eq!(s["f0_rms"]["samples"], 6000);
        assert_eq!(s["f0_rms"]["bins"], 3, "5 mHz x 600 s = 3 bins besides DC");
        assert!(s["f0_rms"]["method"]
            .as_str()
            .unwrap()
            .starts_with("brick-wall"));
        assert!(s["real_time_factor"].as_f64().unwrap() > 1.0);
        assert_eq!(s["command_hash"].as_str().unwrap().len(), 64);
        assert!(!s["table1"].as_array().unwrap().is_empty());
        // Every listed file exists.
        for f in s["files"].as_array().unwrap() {
            assert!(
                out.join(f.as_str().unwrap()).is_file(),
                "listed but missing: {f}"
            );
        }
        let t: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("timing.json")).unwrap())
                .unwrap();
        assert_eq!(t["counters"]["frames"], 12_000);
        let csv = std::fs::read_to_string(out.join("telemetry.csv")).unwrap();
        assert_eq!(
            csv.lines().count(),
            1_201,
            "header + one row per 10 frames (the default, 1 Hz)"
        );
        // The resolved scenario reloads to the same run.
        let again = dfac(&[
            "scenario",
            "--check",
            out.join("scenario.toml").to_str().unwrap(),
        ]);
        assert!(again.status.success());
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn bad_scenario_exits_2_naming_the_key() {
        let dir = temp_dir("bad");
        let f = dir.join("bad.toml");
        std::fs::write(&f, "[plant.spacecraft]\nmass_kg = -1.0\n").unwrap();
        let o = dfac(&[
            "run",
            "--open-loop",
            "--scenario",
            f.to_str().unwrap(),
            "--out",
            dir.join("r").to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("plant.spacecraft.mass_kg") && err.contains("-1"),
            "{err}"
        );
        assert!(
            !dir.join("r").exists(),
            "nothing is written for a refused scenario"
        );
        let o = dfac(&[
            "run",
            "--open-loop",
            "--scenario",
            dir.join("missing.toml").to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&o.stderr).contains("missing.toml"));
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn inputs_the_run_cannot_use_are_refused_up_front_with_exit_2() {
        // Each was accepted once and then panicked (exit 101) or failed late (exit 3).
        for (args, key) in [
            (&["--duration", "0.1"][..], "run.duration_s"),
            (&["--seed", "18446744073709551615"][..], "run.seed"),
            (&["--solar", "worst"][..], "extreme"),
        ] {
            let dir = temp_dir("refused");
            let mut a = vec!["run", "--quiet", "--out", dir.to_str().unwrap()];
            a.extend_from_slice(args);
            let o = dfac(&a);
            assert_eq!(o.status.code(), Some(2), "{args:?}");
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(err.contains(key), "{args:?}: {err}");
            std::fs::remove_dir_all(dir).ok();
        }
        // Bounds on the flags that once panicked, hung or spun unchecked.
        for (args, key) in [
            (
                &["monitor", "--run-id", "x", "--wait-s", "1e300"][..],
                "--wait-s",
            ),
            (
                &[
                    "pil",
                    "--wall-clock",
                    "--late-plant",
                    "5:18446744073709551615",
                ][..],
                "--late-plant",
            ),
            (&["pil", "--spin-us", "100000000"][..], "--spin-us"),
            (&["timing", "--frames", "0"][..], "--frames"),
            (&["timing", "--priority", "500"][..], "--priority"),
        ] {
            let o = dfac(args);
            assert_eq!(o.status.code(), Some(2), "{args:?}");
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(err.contains(key), "{args:?}: {err}");
        }
    }

    #[test]
    fn a_full_stdout_is_reported_with_exit_3_not_a_panic() {
        // /dev/full: every write fails with ENOSPC, as a full disk would.
        let full = || {
            std::fs::OpenOptions::new()
                .write(true)
                .open("/dev/full")
                .unwrap()
        };
        let dir = temp_dir("full");
        for args in [
            vec!["scenario", "--print-default"],
            vec!["run", "--open-loop", "--duration", "10", "--quiet", "--out"],
        ] {
            let mut c = Command::new(env!("CARGO_BIN_EXE_dfac"));
            c.args(&args);
            if args[0] == "run" {
                c.arg(dir.join("r"));
            }
            let o = c.stdout(full()).output().unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(3), "{args:?}: {err}");
            assert!(
                err.contains("writing to stdout") && !err.contains("panicked"),
                "{err}"
            );
        }
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn print_default_is_the_embedded_file() {
        let o = dfac(&["scenario", "--print-default"]);
        assert!(o.status.success());
        assert_eq!(
            String::from_utf8(o.stdout).unwrap(),
            dfac::scenario::DEFAULT_TOML
        );
    }
}

mod allocation {
    use dfac::scenario::Scenario;
    use dfac_tasks::allocation::{Allocator, Demand};
    use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
    use rand::{Rng, SeedableRng};

    fn allocator() -> Allocator {
        let n = Scenario::default_scenario().dfac_config().unwrap().nominal;
        Allocator::new(n.b_mta, n.mta_max).unwrap()
    }

    /// Brute-force LP: u = B^+ d + N x over the 3-D null space; the optimum of min sum(u)
    /// subject to 0 <= u <= max is at a vertex, where three of the 16 bounds are active:
    /// enumerate all C(16, 3) = 560 triples, keep the feasible ones, take the least sum.
    fn brute_force(b: &SMatrix<f64, 5, 8>, max: f64, d: &Demand) -> Option<f64> {
        let svd = b.svd(true, true);
        let pinv = svd.pseudo_inverse(1e-12).unwrap();
        let up = pinv * d;
        let vt = svd.v_t.unwrap();
        // Null space: rows 5..8 of V^T for the full SVD; nalgebra's thin SVD gives 5 rows, so
        // build the null space from the two-ring vectors instead and orthonormalise (QR).
        let _ = vt;
        let mut n = SMatrix::<f64, 8, 3>::zeros();
        for k in 0..8 {
            n[(k, 0)] = 1.0;
        }
        for (col, base) in [(1, 0), (2, 4)] {
            n[(base, col)] = 1.0;
            n[(base + 2, col)] = 1.0;
            n[(base + 1, col)] = -1.0;
            n[(base + 3, col)] = -1.0;
        }
        assert!((b * n).norm() < 1e-12, "null space");
        let mut best: Option<f64> = None;
        let rows: Vec<(SVector<f64, 3>, f64)> = (0..16)
            .map(|c| {
                let k = c % 8;
                // constraint a . x <= rhs
                let a = n.row(k).transpose();
                if c < 8 {
                    (-a, up[k]) // u_k >= 0  <=>  -N_k x <= up_k
                } else {
                    (a, max - up[k]) // u_k <= max
                }
            })
            .collect();
        for i in 0..16 {
            for j in i + 1..16 {
                for k in j + 1..16 {
                    let m = Matrix3::from_rows(&[
                        rows[i].0.transpose(),
                        rows[j].0.transpose(),
                        rows[k].0.transpose(),
                    ]);
                    let Some(inv) = m.try_inverse() else { continue };
                    let x = inv * Vector3::new(rows[i].1, rows[j].1, rows[k].1);
                    let u = up + n * x;
                    if u.iter().all(|&v| v >= -1e-12 && v <= max + 1e-12) {
                        let s = u.sum();
                        best = Some(best.map_or(s, |b: f64| b.min(s)));
                    }
                }
            }
        }
        best
    }

    #[test]
    fn exact_bounded_and_least_thrust_on_random_demands() {
        let a = allocator();
        let b = *a.matrix();
        let max = a.max_thrust();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (mut feasible, mut infeasible) = (0, 0);
        for _ in 0..400 {
            // Forces up to 3 mN, torques up to 5 mN m: spans feasible and saturating demands.
            let d = Demand::new(
                rng.random_range(-3e-3..3e-3),
                rng.random_range(-3e-3..3e-3),
                rng.random_range(-5e-4..5e-4),
                rng.random_range(-5e-3..5e-3),
                rng.random_range(-5e-3..5e-3),
            );
            let got = a.solve_exact(&d);
            let reference = brute_force(&b, max, &d);
            assert_eq!(
                got.is_some(),
                reference.is_some(),
                "feasibility disagrees for {d:?}"
            );
            let alloc = a.allocate(&d);
            assert!(
                alloc.thrust.iter().all(|&u| (0.0..=max).contains(&u)),
                "bounds {:?}",
                alloc.thrust
            );
            if let (Some(u), Some(best)) = (got, reference) {
                feasible += 1;
                let w = b * SVector::<f64, 8>::from_column_slice(&u);
                // Exact: the wrench equals the demand to round-off (1e-12 relative to demands of
                // ~1e-3 N and N m, summed over 8 thrusters through B^+).
                assert!((w - d).norm() < 1e-14, "residual {:e}", (w - d).norm());
                // Least thrust: equal to the LP optimum to the same round-off.
                let sum: f64 = u.iter().sum();
                assert!((sum - best).abs() < 1e-14, "sum {sum} vs LP {best}");
                assert_eq!(alloc.force_scale, 1.0);
            } else {
                infeasible += 1;
                // Saturated: forces dropped first, so torques are kept whenever they fit alone.
                assert!(alloc.force_scale < 1.0 || alloc.torque_scale < 1.0);
                let w = b * SVector::<f64, 8>::from_column_slice(&alloc.thrust);
                let ts = alloc.torque_scale;
                for k in 2..5 {
                    assert!((w[k] - ts * d[k]).abs() < 1e-12, "torque {k} not as scaled");
                }
            }
        }
        assert!(
            feasible > 50 && infeasible > 50,
            "{feasible} feasible, {infeasible} infeasible"
        );
    }

    #[test]
    fn demands_on_the_feasibility_boundary_are_met() {
        // d = B u* with one or two thrusters of u* exactly at 0 or at max: feasible in exact
        // arithmetic, so the allocation must meet it, at no more thrust than u*.
        let a = allocator();
        let b = *a.matrix();
        let max = a.max_thrust();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for case in 0..2000 {
            let mut u = SVector::<f64, 8>::from_fn(|_, _| rng.random_range(0.0..max));
            for _ in 0..1 + case % 2 {
                u[rng.random_range(0..8)] = if rng.random_bool(0.5) { max } else { 0.0 };
            }
            let d = b * u;
            let got = a
                .solve_exact(&d)
                .unwrap_or_else(|| panic!("case {case}: boundary demand refused: u* = {u:?}"));
            let w = b * SVector::<f64, 8>::from_column_slice(&got);
            // As for interior demands: the wrench to round-off of ~1e-3 N (m) demands.
            assert!(
                (w - d).norm() < 1e-14,
                "case {case}: residual {:e}",
                (w - d).norm()
            );
            let (sum, star): (f64, f64) = (got.iter().sum(), u.sum());
            assert!(sum <= star + 1e-14, "case {case}: {sum} > {star}");
        }
    }

    #[test]
    fn scaled_torques_keep_the_largest_force_fraction_that_fits() {
        // Demands whose torques alone do not fit: after the torque scale, the force fraction
        // must be the LP's largest feasible one at that scale (found here by bisection on the
        // brute-force LP's feasibility, independent of the allocator).
        let a = allocator();
        let b = *a.matrix();
        let max = a.max_thrust();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
        let (mut cases, mut partial) = (0, 0);
        while cases < 150 {
            let d = Demand::new(
                rng.random_range(-3e-3..3e-3),
                rng.random_range(-3e-3..3e-3),
                rng.random_range(-1e-3..1e-3),
                rng.random_range(-8e-3..8e-3),
                rng.random_range(-8e-3..8e-3),
            );
            let torques = Demand::new(0.0, 0.0, d[2], d[3], d[4]);
            if a.solve_exact(&torques).is_some() {
                continue;
            }
            cases += 1;
            let alloc = a.allocate(&d);
            let ts = alloc.torque_scale;
            let with = |fs: f64| Demand::new(d[0] * fs, d[1] * fs, d[2] * ts, d[3] * ts, d[4] * ts);
            let (mut ok, mut bad) = (0.0, 1.0);
            if brute_force(&b, max, &with(1.0)).is_some() {
                ok = 1.0;
            } else {
                for _ in 0..30 {
                    let mid = 0.5 * (ok + bad);
                    if brute_force(&b, max, &with(mid)).is_some() {
                        ok = mid;
                    } else {
                        bad = mid;
                    }
                }
            }
            // Both bisections resolve 2^-24 = 6e-8 of the force, but the torque scale sits
            // within 2^-24 of its own boundary, where the sliver left for the force makes its
            // fraction sensitive to the LP's 1e-12 N feasibility tolerance (seen: 3e-7). 1e-6
            // of the force is < 5 nN, 400 times below the MTA noise per frame (2 uN).
            assert!(
                (alloc.force_scale - ok).abs() < 1e-6,
                "force fraction {} vs LP {ok} at torque scale {ts}",
                alloc.force_scale
            );
            if ok > 1e-3 {
                partial += 1;
            }
            let w = b * SVector::<f64, 8>::from_column_slice(&alloc.thrust);
            let target = with(alloc.force_scale);
            assert!((w - target).norm() < 1e-12, "delivered {w:?} vs {target:?}");
        }
        // Part of the force does fit beside the scaled torques in a good share of the cases
        // (the review found 248 of 598): the test exercises that path.
        assert!(partial > 10, "{partial} of {cases} with a partial force");
    }
}

mod garbage {
    use dfac::scenario::Scenario;
    use dfac_ipc::{mode, SensorFrame};
    use proptest::prelude::*;
    use proptest::test_runner::TestCaseError;

    fn any_f64() -> impl Strategy<Value = f64> {
        prop_oneof![
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(f64::MAX),
            Just(-f64::MAX),
            Just(f64::MIN_POSITIVE),
            Just(0.0),
            -1e9..1e9f64,
            -1e-4..1e-4f64,
            any::<f64>(),
        ]
    }

    fn frame() -> impl Strategy<Value = SensorFrame> {
        (
            any::<u64>(),
            any_f64(),
            any::<u32>(),
            any::<u32>(),
            prop::array::uniform3(any_f64()),
            prop::array::uniform3(any_f64()),
            prop::array::uniform3(any_f64()),
            prop::array::uniform3(any_f64()),
            any_f64(),
            prop::array::uniform4(any_f64()),
        )
            .prop_map(|(frame, time, valid, stu_unit, gl, ga, gp, gv, gt, q)| {
                SensorFrame {
                    frame,
                    time,
                    valid,
                    stu_unit,
                    grad_linear: gl,
                    grad_angular: ga,
                    gps_position: gp,
                    gps_velocity: gv,
                    gps_time: gt,
                    stu_quaternion: q,
                }
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        #[test]
        fn garbage_never_gives_nan_or_out_of_range_commands(frames in prop::collection::vec(frame(), 1..40)) {
            let cfg = Scenario::default_scenario().dfac_config().unwrap();
            let n = cfg.nominal;
            let (r, _) = dfac::flight::with_dfac(&cfg, |step| -> Result<(), TestCaseError> {
                for s in &frames {
                    let c = step(s);
                    prop_assert!(c.ita_thrust.is_finite() && c.ita_thrust >= n.ita_range[0] && c.ita_thrust <= n.ita_range[1]);
                    prop_assert!(c.mta_thrust.iter().all(|u| u.is_finite() && *u >= 0.0 && *u <= n.mta_max));
                    prop_assert!(c.mode == mode::DFAC || c.mode == mode::ACQUISITION || c.mode == mode::SAFE);
                }
                Ok(())
            })
            .unwrap();
            r?;
        }
    }
}

mod closed_loop {
    use dfac::runner::{closed_loop, RunOptions};
    use dfac::scenario::{Overrides, Scenario};
    use dfac_sim::config::SolarPreset;

    use super::common::temp_dir;

    /// A closed-loop run of `hours` with `report` (TOML) over the default scenario, and its
    /// report.
    pub(super) fn run_for(
        hours: f64,
        solar: SolarPreset,
        report: &str,
        name: &str,
    ) -> (dfac::runner::RunOutcome, dfac::report::Summary) {
        run_scenario(
            Some(report),
            &Overrides {
                duration_s: Some(hours * 3600.0),
                solar: Some(solar),
                ..Default::default()
            },
            name,
        )
    }

    /// A closed-loop run of the default scenario (`user` merged over it) with `overrides`,
    /// reported; its folder removed.
    pub(super) fn run_scenario(
        user: Option<&str>,
        overrides: &Overrides,
        name: &str,
    ) -> (dfac::runner::RunOutcome, dfac::report::Summary) {
        let scn = Scenario::load(user.map(|u| (u, "test")), overrides).unwrap();
        let dir = temp_dir(name);
        let opts = RunOptions {
            out_dir: dir.clone(),
            telemetry_every: 0,
            progress: false,
        };
        let out = closed_loop(&scn, &opts).unwrap();
        let s = dfac::report::write(&scn, &out, &dir, "closed_loop").unwrap();
        std::fs::remove_dir_all(dir).ok();
        (out, s)
    }

    fn run(solar: SolarPreset, name: &str) -> (dfac::report::Summary, dfac::runner::DfacCounters) {
        // 3 h: 1 h transient, 2 h analysed in 16384-sample (27 min) half-overlapping segments.
        let text = "[report]\ntransient_s = 3600.0\nwelch_nperseg = 16384\n";
        let (out, s) = run_for(3.0, solar, text, name);
        (s, out.counters.unwrap())
    }

    fn f1_f2(s: &dfac::report::Summary) -> Vec<&dfac::report::table1::Cell> {
        use dfac::report::table1::Band;
        s.table1
            .iter()
            .filter(|c| c.band == Band::F1 || c.band == Band::F2)
            .collect()
    }

    #[test]
    fn table1_f1_f2_met_over_3_hours() {
        // Mean solar activity: the ITA range (20 mN) covers the drag.
        let (s, counters) = run(SolarPreset::Mean, "cl-mean");
        let cells = f1_f2(&s);
        assert_eq!(
            cells.len(),
            18,
            "F1 for all four variables, F2 for a and omega_dot, 3 axes"
        );
        for c in &cells {
            assert!(
                c.pass,
                "{:?} axis {} {:?}: {:e} > {:e}",
                c.variable, c.axis, c.band, c.measured, c.bound
            );
        }
        // Only the first frames, before ML1 has any estimate (demand 0 N, below the 1 mN floor).
        assert!(counters.ita_saturated <= 5, "{counters:?}");
    }

    #[test]
    fn extreme_activity_fails_only_where_the_ita_saturates_and_says_why() {
        // Extreme activity at 250 km: the drag exceeds the ITA's 20 mN for part of each orbit.
        // The along-track F1 cell fails, every failing F1/F2 cell is along track (the axis the
        // saturated ITA drives; at its limits its slews also reach F2), and the ITA demand is
        // above its range for over 5 % of the frames: the report puts the environment outside
        // the actuator envelope and names the altitude where it would be inside.
        use dfac::report::table1::{Band, Variable};
        let (s, counters) = run(SolarPreset::Extreme, "cl-extreme");
        let along_track =
            |c: &&dfac::report::table1::Cell| c.variable == Variable::A && c.axis == 0;
        for c in f1_f2(&s) {
            assert!(
                c.pass || along_track(&c),
                "{:?} axis {} {:?}: {:e} vs {:e}",
                c.variable,
                c.axis,
                c.band,
                c.measured,
                c.bound
            );
        }
        assert!(f1_f2(&s)
            .iter()
            .any(|c| along_track(c) && c.band == Band::F1 && !c.pass));
        assert!(
            counters.ita_above_range as f64 > 0.05 * s.frames as f64,
            "{counters:?}"
        );
        let e = &s.envelope;
        assert!(!e.model.inside && e.run_peak_drag_n > 20e-3, "{e:?}");
        assert_eq!(
            e.demand_above_ita_max_share,
            Some(counters.ita_above_range as f64 / s.frames as f64)
        );
        let h = e.model.lowest_altitude_km.unwrap();
        assert!((250.0..265.0).contains(&h), "{h} km");
        let md = dfac::report::markdown(&s);
        assert!(
            md.contains("outside the actuator envelope") && md.contains(&format!("{h:.1} km")),
            "{md}"
        );
    }
}

/// The report's F0 RMS (a brick-wall low-pass by one FFT of the analysed span) against an
/// independent time-domain computation on a whole run.
mod f0_rms {
    use dfac::report::table1::{Band, Variable};
    use dfac_sim::config::SolarPreset;
    use std::f64::consts::PI;

    const FS: f64 = 10.0;
    /// Half-length of the FIR kernels, taps: 2H + 1 = 160001 taps = 16000 s, shorter than the
    /// 18000 s span (so the circular filter's response on each DFT bin is exactly H(f_k)).
    const H: usize = 80_000;
    /// Output stride: the filtered series is evaluated at every M-th sample (0.05 Hz).
    const M: usize = 200;

    /// A Blackman-windowed sinc low-pass with its -6 dB point at `fc` Hz, normalised to unit DC
    /// gain (so the mean passes exactly); index i is lag i - H.
    fn kernel(fc: f64) -> Vec<f64> {
        let mut g: Vec<f64> = (0..=2 * H)
            .map(|i| {
                let j = i as f64 - H as f64;
                let x = 2.0 * fc / FS * j;
                let sinc = if j == 0.0 {
                    1.0
                } else {
                    (PI * x).sin() / (PI * x)
                };
                let w =
                    0.42 + 0.5 * (PI * j / H as f64).cos() + 0.08 * (2.0 * PI * j / H as f64).cos();
                sinc * w
            })
            .collect();
        let sum: f64 = g.iter().sum();
        g.iter_mut().for_each(|v| *v /= sum);
        g
    }

    /// |H(f)|^2 of a symmetric kernel: (g_0 + 2 sum_j g_j cos(2 pi f j / fs))^2, the cosines by
    /// the Chebyshev recurrence (its rounding grows ~ j eps: 1e-11 over 8 10^4 taps, far below
    /// the ripple and stopband levels it measures).
    fn power_gain(g: &[f64], f: f64) -> f64 {
        let c1 = (2.0 * PI * f / FS).cos();
        let (mut prev, mut cur) = (1.0, c1);
        let mut h = g[H];
        for j in 1..=H {
            h += 2.0 * g[H + j] * cur;
            let next = 2.0 * c1 * cur - prev;
            prev = cur;
            cur = next;
        }
        h * h
    }

    /// Mean square of the circular convolution g * x (the span taken as periodic, as a DFT
    /// does), from every M-th output sample. The dot products run on 8 accumulators so that
    /// they vectorise.
    fn filtered_ms(g: &[f64], x: &[f64]) -> f64 {
        let n = x.len();
        let mut ext = Vec::with_capacity(n + 2 * H);
        ext.extend_from_slice(&x[n - H..]);
        ext.extend_from_slice(x);
        ext.extend_from_slice(&x[..H]);
        let mut sum = 0.0;
        for start in (0..n).step_by(M) {
            let win = &ext[start..start + 2 * H + 1];
            let mut acc = [0.0; 8];
            let (gc, wc) = (g.chunks_exact(8), win.chunks_exact(8));
            let (gr, wr) = (gc.remainder(), wc.remainder());
            for (a, b) in gc.zip(wc) {
                for k in 0..8 {
                    acc[k] += a[k] * b[k];
                }
            }
            let mut y: f64 = acc.iter().sum();
            y += gr.iter().zip(wr).map(|(a, b)| a * b).sum::<f64>();
            sum += y * y;
        }
        sum / (n / M) as f64
    }

    #[test]
    fn f0_rms_matches_a_time_domain_low_pass_in_every_cell() {
        // 6 h, mean solar activity: the 1 h transient out, 5 h = 180000 samples = 3.35 orbits.
        let (out, s) = super::closed_loop::run_for(
            6.0,
            SolarPreset::Mean,
            "[report]\ntransient_s = 3600.0\n",
            "f0-rms",
        );
        let skip = 36_000;
        assert_eq!(s.welch.samples, 180_000);
        assert_eq!(s.f0_rms.samples, 180_000);
        let n = 180_000;
        assert_eq!(n % M, 0, "the output stride divides the span");

        // The truth is bracketed by two FIRs: `lo` (-6 dB at 4.8 mHz) is down to its stopband
        // by 5 mHz, `hi` (-6 dB at 5.2 mHz) still in its passband at 5 mHz (the Blackman
        // transition is 5.5 fs / 160001 = 0.34 mHz wide). The bracket's width is the power the
        // series has between 4.6 and 5.4 mHz; omega_dot, whose spectrum rises towards 5 mHz,
        // needs transitions this narrow (with 50001 taps and -6 dB points at 4.4 and 5.6 mHz
        // its z bracket was 4.5 % wide). With |H|^2 checked below on every DFT
        // bin of the span (the circular filter's response on bin k is exactly H(f_k), the
        // kernel being shorter than the span):
        //   P_lo <= (1 + e_lo) P_F0 + g_lo P_x   and   P_hi >= (1 - e_hi) P_F0,
        // P_F0 the brick-wall (report's) mean square, P_x the whole mean square, e_lo the most
        // |H_lo|^2 exceeds 1 below 5 mHz, g_lo its largest value above, e_hi the most |H_hi|^2
        // falls short of 1 below 5 mHz.
        let g_lo = kernel(0.0048);
        let g_hi = kernel(0.0052);
        let df = FS / n as f64;
        let bins = |lo: f64, hi: f64| {
            let k0 = (lo / df).ceil() as usize;
            let k1 = (hi / df).floor() as usize;
            (k0..=k1).map(move |k| k as f64 * df)
        };
        let in_band = |g: &[f64]| {
            bins(0.0, 0.005)
                .map(|f| power_gain(g, f))
                .collect::<Vec<_>>()
        };
        let e_lo = in_band(&g_lo).iter().fold(0.0_f64, |m, &p| m.max(p - 1.0));
        let e_hi = in_band(&g_hi).iter().fold(0.0_f64, |m, &p| m.max(1.0 - p));
        // Above 5 mHz: every bin up to 35 mHz. Blackman side lobes fall monotonically
        // (18 dB/octave), so beyond 35 mHz they stay below what 25..35 mHz shows (160 side
        // lobes at 1.1 bins each: the bins drift across the lobes, a cycle every 9 lobes, so
        // the largest sampled values reach the envelope; and only bins matter to the filter).
        let stop_lo = bins(0.005 + 0.5 * df, 0.035)
            .map(|f| power_gain(&g_lo, f))
            .fold(0.0_f64, f64::max);
        // Sampling the output every M = 200 samples (0.05 Hz) leaves the mean of y^2 exact for
        // the part u of y below 25 mHz (u^2 lies below 50 mHz); the rest v (above 25 mHz,
        // mean square <= g_far P_x) can move it by at most 2 sqrt(P_y M g_far P_x) + (M + 1)
        // g_far P_x (the subsampled mean of v^2 is at most M times its mean).
        let far = |g: &[f64]| {
            bins(0.025, 0.035)
                .map(|f| power_gain(g, f))
                .fold(0.0_f64, f64::max)
        };
        let (far_lo, far_hi) = (far(&g_lo), far(&g_hi));
        println!(
            "FIR |H|^2: e_lo {e_lo:.2e}, e_hi {e_hi:.2e}, lo stopband {stop_lo:.2e}, far {far_lo:.2e} {far_hi:.2e}"
        );
        assert!(
            e_lo < 1e-3 && e_hi < 1e-3,
            "passband ripple {e_lo:e} {e_hi:e}"
        );
        assert!(stop_lo < 1e-6, "lo stopband {stop_lo:e}");
        assert!(
            far_lo.max(far_hi) < 1e-12,
            "far stopband {far_lo:e} {far_hi:e}"
        );

        let mut checked = 0;
        for var in Variable::ALL {
            let cols = match var {
                Variable::A => &out.columns.a,
                Variable::OmegaDot => &out.columns.omega_dot,
                Variable::DeltaOmega => &out.columns.delta_omega,
                Variable::Q => &out.columns.q,
            };
            for (axis, col) in cols.iter().enumerate() {
                let span = &col[skip..];
                assert_eq!(span.len(), n);
                let cell = s
                    .table1
                    .iter()
                    .find(|c| c.variable == var && c.axis == axis && c.band == Band::F0)
                    .unwrap();
                let report = cell.rms.unwrap().0;
                let p_x = span.iter().map(|v| v * v).sum::<f64>() / n as f64;
                let p_lo = filtered_ms(&g_lo, span);
                let p_hi = filtered_ms(&g_hi, span);
                let alias = |p_y: f64, g_far: f64| {
                    2.0 * (p_y * M as f64 * g_far * p_x).sqrt() + (M + 1) as f64 * g_far * p_x
                };
                let lower = ((p_lo - alias(p_lo, far_lo) - stop_lo * p_x) / (1.0 + e_lo))
                    .max(0.0)
                    .sqrt();
                let upper = ((p_hi + alias(p_hi, far_hi)) / (1.0 - e_hi)).sqrt();
                let mid = 0.5 * (lower + upper);
                println!(
                    "{:>11} {}: report {report:.5e}, FIR bracket [{lower:.5e}, {upper:.5e}] \
                     (width {:.3} %), report / mid - 1 = {:+.4} %",
                    var.name(),
                    axis,
                    100.0 * (upper / lower - 1.0),
                    100.0 * (report / mid - 1.0)
                );
                // The bracket holds the brick-wall value whatever the spectrum in the
                // transitions (4.6..5.4 mHz); it must be narrow enough (2 %) to certify
                // agreement to 1 %.
                assert!(
                    lower <= report && report <= upper,
                    "{var:?} {axis}: report {report:e} outside [{lower:e}, {upper:e}]"
                );
                assert!(
                    upper / lower - 1.0 <= 0.02,
                    "{var:?} {axis}: FIR bracket [{lower:e}, {upper:e}] too wide to judge 1 %"
                );
                assert!(
                    (report / mid - 1.0).abs() <= 0.01,
                    "{var:?} {axis}: report {report:e} vs time-domain {mid:e}"
                );
                checked += 1;
            }
        }
        assert_eq!(checked, 12);
    }
}

/// The default scenario's verdict: the embedded default (250 km, high solar activity, 24 h,
/// knowledge errors on) meets every TABLE 1 cell, F0 included, for seeds 1-5, inside the ITA
/// envelope. This is what `cargo run --release -- run` claims when it exits 0.
mod verdict {
    use dfac::scenario::Overrides;

    fn verdict(seed: u64) -> dfac::report::Summary {
        let overrides = Overrides {
            seed: Some(seed),
            ..Default::default()
        };
        super::closed_loop::run_scenario(None, &overrides, &format!("verdict-{seed}")).1
    }

    #[test]
    fn default_scenario_meets_table1_for_seeds_1_to_5() {
        // Two runs at a time (the machine has two cores); each is a whole 24 h default run.
        let summaries: Vec<_> = [[1, 2], [3, 4], [5, 0]]
            .into_iter()
            .flat_map(|pair| {
                let handles: Vec<_> = pair
                    .into_iter()
                    .filter(|&s| s > 0)
                    .map(|s| std::thread::spawn(move || (s, verdict(s))))
                    .collect();
                handles.into_iter().map(|h| h.join().unwrap())
            })
            .collect();
        assert_eq!(summaries.len(), 5);
        for (seed, s) in &summaries {
            assert_eq!(s.sim_time_s, 86_400.0, "the default is 24 h");
            // 30 cells: 4 variables x 3 axes in F0 and F1, a and omega_dot in F2.
            assert_eq!(s.table1.len(), 30, "seed {seed}");
            for c in &s.table1 {
                assert!(
                    c.pass && c.rms.is_none_or(|r| r.2),
                    "seed {seed}: {:?} axis {} {:?}: {:e} (bound {:e}), rms {:?}",
                    c.variable,
                    c.axis,
                    c.band,
                    c.measured,
                    c.bound,
                    c.rms
                );
            }
            assert!(s.table1_pass, "seed {seed}");
            assert!(s.envelope.model.inside, "seed {seed}: {:?}", s.envelope);
            // Inside the envelope the ITA demand stays in its range, but for the first second: the
            // run starts over the equator at the drag peak (17 mN) with the ITA at its 1 mN floor,
            // and while it slews up at 2.5 mN/s ML1 asks for more than 20 mN for a few frames
            // (seed 2: frames 6-8). At most 10 frames = 1 s, 1.2e-5 of the run.
            let above = s.envelope.demand_above_ita_max_share.unwrap() * s.frames as f64;
            assert!(
                above.round() <= 10.0,
                "seed {seed}: {above} frames above the ITA range"
            );
        }
    }
}

mod regression {
    use dfac::runner::{closed_loop, RunOptions};
    use dfac::scenario::{Overrides, Scenario};

    use super::common::temp_dir;

    const BLESSED: &str = "tests/data/command_hash.txt";

    /// The command stream of a fixed short closed-loop run, hashed. An intended change re-blesses
    /// it: `DFAC_BLESS=1 cargo test --test dfac regression`, then commit the file with the reason.
    #[test]
    fn command_stream_hash_is_blessed() {
        let scn = Scenario::load(
            None,
            &Overrides {
                duration_s: Some(600.0),
                seed: Some(42),
                ..Default::default()
            },
        )
        .unwrap();
        let dir = temp_dir("regression");
        let opts = RunOptions {
            out_dir: dir.clone(),
            telemetry_every: 0,
            progress: false,
        };
        let a = closed_loop(&scn, &opts).unwrap();
        let b = closed_loop(&scn, &opts).unwrap();
        std::fs::remove_dir_all(dir).ok();
        assert_eq!(
            a.command_hash, b.command_hash,
            "two runs in one process differ"
        );
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(BLESSED);
        if std::env::var_os("DFAC_BLESS").is_some() {
            std::fs::write(&path, format!("{}\n", a.command_hash)).unwrap();
        }
        let blessed = std::fs::read_to_string(&path)
            .expect("tests/data/command_hash.txt (bless with DFAC_BLESS=1)");
        assert_eq!(
            a.command_hash,
            blessed.trim(),
            "command stream changed; re-bless if intended"
        );
    }
}

mod faults {
    use dfac::scenario::{Overrides, Scenario};
    use dfac_sim::Plant;
    use dfac_tasks::dfac::health;

    #[test]
    fn gps_outage_and_star_tracker_switch_are_ridden_through() {
        // A 300 s GPS outage at 5000 s and a cold-redundant star-tracker switch at 6000 s (10 s
        // without attitude measurement), mean solar activity.
        let text = "[plant.gps]\noutage_s = [5000.0, 5300.0]\n\
                    [plant.star_tracker]\nswitch_at_s = 6000.0\nswitch_outage_s = 10.0\n\
                    [plant.atmosphere]\nsolar = \"mean\"\n";
        let scn = Scenario::load(Some((text, "faults")), &Overrides::default()).unwrap();
        let mut plant = Plant::new(&scn.plant, 4).unwrap();
        let (mut s, _) = plant.initial();
        let (mut lost, mut missing, mut switched) = (0u32, 0u32, 0u32);
        let mut worst_q: f64 = 0.0;
        let ((), dfac) = dfac::flight::with_dfac(&scn.dfac_config().unwrap(), |step| {
            for i in 0..75_000u64 {
                let c = step(&s);
                lost += u32::from(c.health & health::GPS_LOST != 0);
                missing += u32::from(c.health & health::STU_MISSING != 0);
                switched += u32::from(c.health & health::STU_SWITCHED != 0);
                let (s2, t) = plant.step(&c);
                s = s2;
                if i > 36_000 {
                    worst_q = t.euler.iter().fold(worst_q, |m, q| m.max(q.abs()));
                }
            }
        })
        .unwrap();
        // GPS lost is raised 30 s into the outage and cleared by the first fix after it.
        assert!((2_600..=2_800).contains(&lost), "GPS_LOST frames {lost}");
        // The switch: one frame flags the new unit, 10 s (100 frames) run on prediction.
        assert_eq!(switched, 1);
        assert_eq!(missing, 100);
        assert_eq!(dfac.counters().stu_missing, 100);
        // Attitude stays within 300 urad of LORF through both events, inside TABLE 1's F0 RMS
        // bound of 370 urad (nominal runs stay within ~60 urad; the LORF re-convergence after
        // the outage and the new unit's 10 urad misalignment add transients).
        assert!(worst_q < 300e-6, "max |q| {worst_q:e} rad");
    }
}

mod acquisition {
    use dfac::scenario::{Overrides, Scenario};
    use dfac_ipc::mode;
    use dfac_sim::config::SolarPreset;
    use dfac_sim::Plant;
    use dfac_tasks::acquisition::Phase;
    use dfac_tasks::dfac::health;

    /// One start-up, 3000 s: (max |q| per axis during acquisition, max |q| after the handover,
    /// handover frame, acquisition bias estimate, mean gradiometer angular error over 300-600 s).
    fn start_up(seed: u64, solar: SolarPreset) -> ([f64; 3], f64, u64, [f64; 3], [f64; 3]) {
        let scn = Scenario::load(
            None,
            &Overrides {
                solar: Some(solar),
                ..Default::default()
            },
        )
        .unwrap();
        let mut plant = Plant::new(&scn.plant, seed).unwrap();
        let (mut s, _) = plant.initial();
        let (mut during, mut after) = ([0.0f64; 3], 0.0f64);
        let mut handover = None;
        let mut grad_err = [0.0; 3];
        let ((), dfac) = dfac::flight::with_dfac(&scn.dfac_config().unwrap(), |step| {
            for i in 0..30_000u64 {
                let c = step(&s);
                let acquiring = c.mode == mode::ACQUISITION;
                assert_eq!(acquiring, c.health & health::ACQUISITION != 0);
                if acquiring {
                    assert!(handover.is_none(), "acquisition again at frame {i}");
                } else {
                    assert_eq!(c.mode, mode::DFAC, "frame {i}");
                    handover.get_or_insert(i);
                }
                let (s2, t) = plant.step(&c);
                for k in 0..3 {
                    if acquiring {
                        during[k] = during[k].max(t.euler[k].abs());
                    } else {
                        after = after.max(t.euler[k].abs());
                    }
                    if (3_000..6_000).contains(&i) {
                        grad_err[k] += (s2.grad_angular[k] - t.omega_dot[k]) / 3_000.0;
                    }
                }
                s = s2;
            }
        })
        .unwrap();
        let h = handover.expect("no handover to fine pointing");
        assert_eq!(dfac.counters().acquisition as u64, h);
        let a = dfac.acquisition().unwrap();
        assert_eq!(a.phase(), Phase::Fine);
        (during, after, h, a.bias().unwrap(), grad_err)
    }

    #[test]
    fn excursion_below_10_mrad_and_handover_at_the_scheduled_time() {
        for solar in [SolarPreset::Mean, SolarPreset::High, SolarPreset::Extreme] {
            for seed in 1..=5 {
                let (during, after, h, bias, grad_err) = start_up(seed, solar);
                // The requirement: below 10 mrad on every axis from frame 0 (measured ~1.5 mrad at
                // most), where the fine loops alone swing by ~0.1 rad.
                for (k, q) in during.iter().enumerate() {
                    assert!(*q < 10e-3, "{solar:?} seed {seed} axis {k}: {q:e} rad");
                }
                // The handover is bumpless: the fine loops take over within their own noise.
                assert!(after < 200e-6, "{solar:?} seed {seed}: {after:e} rad after");
                // 2400 s after ML2's start, which waits for the first LORF reference: the fix
                // of frame 2, corrected by the 1 Hz LET task released at 3 and visible at 13.
                assert_eq!(h, 24_013, "handover at frame {h}");
                // The bias learnt is the gradiometer's (the true angular acceleration is minus it).
                for k in 0..3 {
                    assert!(
                        (bias[k] + grad_err[k]).abs() < 2e-8,
                        "{solar:?} seed {seed} axis {k}: {:e} vs {:e}",
                        bias[k],
                        -grad_err[k]
                    );
                }
            }
        }
    }

    #[test]
    fn disabled_acquisition_keeps_the_fine_sets_from_frame_0() {
        let text = "[dfac.acquisition]\nenabled = false\n";
        let scn = Scenario::load(Some((text, "off")), &Overrides::default()).unwrap();
        let mut plant = Plant::new(&scn.plant, 1).unwrap();
        let (mut s, _) = plant.initial();
        let ((), dfac) = dfac::flight::with_dfac(&scn.dfac_config().unwrap(), |step| {
            for _ in 0..100 {
                let c = step(&s);
                assert_eq!(c.mode, mode::DFAC);
                assert_eq!(c.health & (health::ACQUISITION | health::FINE_SHADOW), 0);
                s = plant.step(&c).0;
            }
        })
        .unwrap();
        assert_eq!(dfac.counters().acquisition, 0);
        assert!(dfac.acquisition().is_none());
    }
}

mod pil {
    use super::common::temp_dir;
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};

    fn dfac() -> Command {
        Command::new(env!("CARGO_BIN_EXE_dfac"))
    }

    fn hash(dir: &std::path::Path) -> String {
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        s["command_hash"].as_str().unwrap().to_string()
    }

    #[test]
    fn lockstep_pil_is_bit_identical_to_the_in_process_run_even_two_at_once() {
        let dir = temp_dir("pil");
        // Two PIL pairs at once (different seeds) and the in-process reference of each.
        let start = |seed: &str, name: &str| {
            dfac()
                .args([
                    "pil",
                    "--duration",
                    "300",
                    "--seed",
                    seed,
                    "--quiet",
                    "--out",
                ])
                .arg(dir.join(name))
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        };
        let a = start("5", "pil-a");
        let b = start("6", "pil-b");
        for (seed, name) in [("5", "run-a"), ("6", "run-b")] {
            let o = dfac()
                .args([
                    "run",
                    "--duration",
                    "300",
                    "--seed",
                    seed,
                    "--quiet",
                    "--telemetry-every",
                    "0",
                    "--out",
                ])
                .arg(dir.join(name))
                .output()
                .unwrap();
            // 300 s is all transient: TABLE 1 is not met (exit 1), the run is complete.
            assert_eq!(
                o.status.code(),
                Some(1),
                "{}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        for (child, name) in [(a, "pil-a"), (b, "pil-b")] {
            let o = child.wait_with_output().unwrap();
            assert_eq!(
                o.status.code(),
                Some(1),
                "{name}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            assert!(dir.join(name).join("controller.json").is_file());
        }
        assert_eq!(hash(&dir.join("pil-a")), hash(&dir.join("run-a")));
        assert_eq!(hash(&dir.join("pil-b")), hash(&dir.join("run-b")));
        assert_ne!(hash(&dir.join("pil-a")), hash(&dir.join("pil-b")));
        std::fs::remove_dir_all(dir).ok();
    }

    /// Start a PIL pair on its own run id, SIGKILL `victim` ("plant" or "controller") after
    /// 0.7 s of frames, and assert that the survivor exits 4 naming the dead peer, within
    /// 300 ms (three 100 ms frames): in lockstep one 50 ms deadline plus the registry check;
    /// on the wall clock the 10 ms liveness watch plus at most one frame to the next release.
    /// Returns the folder (with the controller's log when the plant was the victim).
    fn kill_and_watch(victim: &str, wall_clock: bool) -> std::path::PathBuf {
        let mode = if wall_clock { "wall" } else { "lockstep" };
        let dir = temp_dir(&format!("kill-{victim}-{mode}"));
        let run_id = format!("kill{victim}{mode}-{}", std::process::id());
        let lead = Duration::from_millis(if wall_clock { 500 } else { 0 });
        let epoch = (dfac_ipc::transport::mono_ns() + lead.as_nanos() as u64).to_string();
        let start = |role: &str, watched: bool| {
            let mut c = dfac();
            c.args([role, "--run-id", &run_id, "--duration", "21600"]);
            if wall_clock {
                c.args(["--epoch-ns", &epoch]);
            }
            if role == "plant" {
                c.args(["--quiet", "--telemetry-every", "0", "--out"])
                    .arg(dir.join("p"));
            } else {
                c.arg("--record").arg(dir.join("sensors.log"));
            }
            c.stdout(Stdio::null())
                .stderr(if watched {
                    Stdio::piped()
                } else {
                    Stdio::null()
                })
                .spawn()
                .unwrap()
        };
        let survivor_role = if victim == "plant" {
            "controller"
        } else {
            "plant"
        };
        let mut survivor = start(survivor_role, true);
        let mut doomed = start(victim, false);
        std::thread::sleep(lead + Duration::from_millis(700));
        doomed.kill().unwrap(); // SIGKILL
        let killed = Instant::now();
        doomed.wait().unwrap();
        let status = loop {
            if let Some(s) = survivor.try_wait().unwrap() {
                break s;
            }
            assert!(
                killed.elapsed() < Duration::from_secs(10),
                "{survivor_role} did not notice the dead {victim}"
            );
            std::thread::sleep(Duration::from_millis(5));
        };
        let detected = killed.elapsed();
        eprintln!("{mode}: {survivor_role} detected the killed {victim} in {detected:?}");
        let mut err = String::new();
        std::io::Read::read_to_string(survivor.stderr.as_mut().unwrap(), &mut err).unwrap();
        assert_eq!(status.code(), Some(4), "{err}");
        assert!(err.contains(victim) && err.contains("gone"), "{err}");
        assert!(
            detected < Duration::from_millis(300),
            "detected after {detected:?}"
        );
        if victim == "plant" {
            assert!(err.contains("safe mode from frame"), "{err}");
        }
        // The survivor cleaned the dead node's leftovers (iceoryx2 dead-node cleanup): the
        // registry no longer lists it, dead or alive.
        let node = format!("dfac/{run_id}/{victim}");
        assert_eq!(
            dfac_ipc::transport::node_state(&node),
            dfac_ipc::transport::PeerState::Gone,
            "{node} left behind"
        );
        dir
    }

    /// The controller's log ends with the safe-mode command (ITA at the last DFAC thrust, MTAs
    /// zero) and replays exactly.
    fn ends_in_safe_mode(log: &std::path::Path) {
        let log_read = dfac::replay::read(log).unwrap();
        assert!(log_read.defect.is_none(), "{:?}", log_read.defect);
        let (last, before) = match log_read.records.as_slice() {
            [.., b, l] => (l, b),
            r => panic!("only {} records", r.len()),
        };
        assert_eq!(last.kind, dfac::replay::Kind::Safe);
        assert_eq!(last.command.mode, dfac_ipc::mode::SAFE);
        assert_eq!(last.command.mta_thrust, [0.0; dfac_ipc::N_MTA]);
        assert_eq!(last.command.ita_thrust, before.command.ita_thrust);
        assert!(before.command.ita_thrust > 0.0);
        // Killed after ~0.7 s: it was flying, not starting.
        assert!(
            log_read.records.len() >= 5,
            "{} records",
            log_read.records.len()
        );
        let r = dfac::replay::replay(log).unwrap();
        assert!(r.first_difference.is_none(), "{r:?}");
    }

    #[test]
    fn controller_detects_a_killed_plant_and_exits_non_zero() {
        let dir = kill_and_watch("plant", false);
        ends_in_safe_mode(&dir.join("sensors.log"));
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn plant_detects_a_killed_controller_and_exits_non_zero() {
        let dir = kill_and_watch("controller", false);
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn wall_clock_controller_enters_safe_mode_on_a_killed_plant() {
        let _wall = super::common::wall_clock();
        let dir = kill_and_watch("plant", true);
        ends_in_safe_mode(&dir.join("sensors.log"));
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn wall_clock_plant_detects_a_killed_controller() {
        let _wall = super::common::wall_clock();
        let dir = kill_and_watch("controller", true);
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn a_monitor_sees_every_frame_of_a_wall_clock_run_live() {
        let _wall = super::common::wall_clock();
        let dir = temp_dir("monitor");
        let run_id = format!("monitor-{}", std::process::id());
        let pil = dfac()
            .args([
                "pil",
                "--wall-clock",
                "--period-ms",
                "20",
                "--duration",
                "4",
            ])
            .args([
                "--start-delay-ms",
                "500",
                "--quiet",
                "--run-id",
                &run_id,
                "--out",
            ])
            .arg(dir.join("r"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let o = dfac()
            .args([
                "monitor", "--run-id", &run_id, "--every", "1", "--wait-s", "20",
            ])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "{err}");
        // Attached before frame 0 (500 ms start-up), 20 ms frames, a 64-frame buffer read
        // every 20 ms: every frame of the 40, in order, none lost.
        assert!(
            err.contains("40 frames received, 0 lost, last frame 39"),
            "{err}"
        );
        let out = String::from_utf8_lossy(&o.stdout);
        let frames: Vec<u64> = out
            .lines()
            .skip(1)
            .map(|l| l.split('\t').next().unwrap().parse().unwrap())
            .collect();
        assert_eq!(frames, (0..40).collect::<Vec<_>>());
        pil.wait_with_output().unwrap();
        std::fs::remove_dir_all(dir).ok();
    }

    fn summary(dir: &std::path::Path, file: &str) -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join(file)).unwrap()).unwrap()
    }

    /// Wall-clock PIL at 100 ms frames (50 ms controller offset), 60 frames: nominal, a 2-frame
    /// sensor-link loss (the DFAC predicts through it), a 4-frame loss (safe mode from the
    /// third missing frame, latched) and a plant waking 75 ms late once (the controller
    /// predicts that frame; the plant still applies every command over its own interval).
    /// All four at once, with the in-process reference.
    #[test]
    fn wall_clock_pil_matches_lockstep_when_on_time_and_replays_every_fault_exactly() {
        let _wall = super::common::wall_clock();
        let dir = temp_dir("wall");
        let start = |name: &str, fault: Option<[&str; 2]>| {
            let mut c = dfac();
            c.args([
                "pil",
                "--wall-clock",
                "--period-ms",
                "100",
                "--start-delay-ms",
                "500",
                "--duration",
                "6",
                "--quiet",
                "--out",
            ])
            .arg(dir.join(name));
            if let Some(f) = fault {
                c.args(f);
            }
            c.stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        };
        let runs = [
            ("nominal", None),
            ("drop2", Some(["--drop-sensor-frames", "20..21"])),
            ("drop4", Some(["--drop-sensor-frames", "30..33"])),
            ("late", Some(["--late-plant", "20:75"])),
            // The controller's 1 Hz ML3 correction 150 ms longer on the wall clock: a LET task
            // on its own thread, it still publishes at its deadline, so nothing changes.
            ("overrun", Some(["--overrun", "ml3_correction:150"])),
        ];
        let children: Vec<_> = runs.iter().map(|(n, d)| (n, start(n, *d))).collect();
        let o = dfac()
            .args([
                "run",
                "--duration",
                "6",
                "--quiet",
                "--telemetry-every",
                "0",
            ])
            .arg("--out")
            .arg(dir.join("run"))
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(1)); // 6 s: transient only, TABLE 1 not met
        for (name, child) in children {
            let o = child.wait_with_output().unwrap();
            assert_eq!(
                o.status.code(),
                Some(1),
                "{name}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            let r = dfac::replay::replay(&dir.join(name).join("sensors.log")).unwrap();
            assert_eq!(r.frames, 60, "{name}");
            assert!(
                r.first_difference.is_none() && r.defect.is_none(),
                "{name}: {r:?}"
            );
        }
        // Nominal: every frame on time (50 ms of slack per frame), so the command stream is
        // the lockstep one, bit for bit.
        let s = summary(&dir.join("nominal"), "summary.json");
        let link = &s["pil_link"]["commands"];
        assert_eq!(link["fresh"], 60, "{link}");
        assert_eq!(hash(&dir.join("nominal")), hash(&dir.join("run")));
        let e2e = s["pil_link"]["end_to_end"]["p50_ns"].as_u64().unwrap();
        // Applied at the plant's next release: one 100 ms frame after the sample.
        assert!((99_000_000..101_000_000).contains(&e2e), "{e2e}");
        let report = std::fs::read_to_string(dir.join("nominal").join("report.md")).unwrap();
        assert!(
            report.contains("## Wall-clock PIL link") && report.contains("## Controller process")
        );

        // Two frames lost: predicted, then measured again; the plant got every command.
        let c = summary(&dir.join("drop2"), "controller.json");
        let l = &c["link"];
        assert_eq!(
            (l["sensors"]["missing"].as_u64(), l["predicted"].as_u64()),
            (Some(2), Some(2)),
            "{l}"
        );
        assert_eq!(
            (l["measured"].as_u64(), l["safe"].as_u64()),
            (Some(58), Some(0)),
            "{l}"
        );
        assert_ne!(hash(&dir.join("drop2")), hash(&dir.join("run")));
        let log = dfac::replay::read(&dir.join("drop2").join("sensors.log")).unwrap();
        let kinds: Vec<_> = log.records[19..23].iter().map(|r| r.kind).collect();
        use dfac::replay::Kind::{Measured, Predicted};
        assert_eq!(kinds, [Measured, Predicted, Predicted, Measured]);

        // Four frames lost: safe mode from frame 32 (third missing) to the end.
        let c = summary(&dir.join("drop4"), "controller.json");
        let l = &c["link"];
        assert_eq!(l["safe_from_frame"], 32, "{l}");
        assert_eq!(
            (l["predicted"].as_u64(), l["safe"].as_u64()),
            (Some(2), Some(28)),
            "{l}"
        );
        let log = dfac::replay::read(&dir.join("drop4").join("sensors.log")).unwrap();
        let ita = log.records[31].command.ita_thrust;
        for r in &log.records[32..] {
            assert_eq!(r.kind, dfac::replay::Kind::Safe);
            assert_eq!(
                (r.command.ita_thrust, r.command.mta_thrust),
                (ita, [0.0; 8])
            );
        }

        // The plant 75 ms late at frame 20: the controller, released at 50 ms, finds nothing
        // and predicts frame 20; the plant, waking at 75 ms, finds command 19 (due) and 20
        // together, applies 19 and keeps 20 for the next release: no command missed (25 ms
        // of slack on either side).
        let s = summary(&dir.join("late"), "summary.json");
        let link = &s["pil_link"]["commands"];
        assert_eq!(
            (link["fresh"].as_u64(), link["superseded"].as_u64()),
            (Some(60), Some(1)),
            "{link}"
        );
        let c = summary(&dir.join("late"), "controller.json");
        let l = &c["link"];
        assert_eq!(
            (l["sensors"]["missing"].as_u64(), l["predicted"].as_u64()),
            (Some(1), Some(1)),
            "{l}"
        );
        let log = dfac::replay::read(&dir.join("late").join("sensors.log")).unwrap();
        assert_eq!(log.records[20].kind, Predicted);

        // The overrunning correction: every command fresh and the lockstep stream bit for bit;
        // its six releases took > 150 ms each and none missed its 1 s deadline.
        let s = summary(&dir.join("overrun"), "summary.json");
        assert_eq!(s["pil_link"]["commands"]["fresh"], 60);
        assert_eq!(hash(&dir.join("overrun")), hash(&dir.join("run")));
        let c = summary(&dir.join("overrun"), "controller.json");
        let g = &c["dfac_tasks"]["groups"][1];
        assert_eq!(g["name"], "ml3_correction");
        assert_eq!(
            (g["releases"].as_u64(), g["deadline_misses"].as_u64()),
            (Some(6), Some(0)),
            "{g}"
        );
        let t = c["dfac_tasks"]["tasks"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["name"] == "ml3_correction")
            .unwrap();
        // >= 150 ms less the histograms' 3-significant-digit quantisation (0.1 %).
        assert!(
            t["exec_wall"]["min_ns"].as_u64().unwrap() >= 149_850_000,
            "{t}"
        );
        std::fs::remove_dir_all(dir).ok();
    }
}

mod preemption {
    use super::common::temp_dir;
    use std::process::Command;

    /// Overruns the policies must handle, at 20 ms frames (the correction's period is then
    /// 200 ms): the allocation (10 Hz chain) 50 ms longer at frame 40 overruns its frame, which
    /// the Skip policy counts and resolves by dropping the passed releases; the correction
    /// 250 ms longer at its release of frame 3 misses its deadline at 13: its output is not
    /// published (counted), the release of 13 slips because the job still runs, and the
    /// propagation runs on its model until the correction released at 23 is published at 33.
    /// The commands follow the lockstep ones up to frame 12 and differ from 13, where the
    /// skipped correction would have been adopted.
    #[test]
    fn overruns_are_counted_and_handled_by_their_policies() {
        let _wall = super::common::wall_clock();
        let dir = temp_dir("overrun-policies");
        let o = Command::new(env!("CARGO_BIN_EXE_dfac"))
            .args([
                "timing",
                "--period-ms",
                "20",
                "--frames",
                "100",
                "--overrun",
                "allocation:50@40",
                "--overrun",
                "ml3_correction:250@3",
                "--quiet",
                "--out",
            ])
            .arg(dir.join("t"))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let t: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("t/timing.json")).unwrap())
                .unwrap();
        let r = &t["report"];
        let c = &r["counters"];
        assert!(c["overruns"].as_u64().unwrap() >= 1, "{c}");
        // 50 ms past a 20 ms release: at least the two releases inside it are dropped.
        assert!(c["skipped"].as_u64().unwrap() >= 2, "{c}");
        assert_eq!(
            c["frames"].as_u64().unwrap() + c["skipped"].as_u64().unwrap(),
            100
        );
        let corr = &r["groups"][1];
        assert_eq!(corr["deadline_misses"], 1, "{corr}");
        assert!(corr["cycle_slips"].as_u64().unwrap() >= 1, "{corr}");
        assert_eq!(t["replay"]["first_mismatch"], 13, "{}", t["replay"]);
        std::fs::remove_dir_all(dir).ok();
    }

    /// `dfac timing` at the flight frame, SCHED_FIFO 80 and everything on CPU 0, the 1 Hz ML3
    /// correction made 150 ms longer: it is preempted by every 10 Hz release (the trace shows
    /// 10 Hz slices inside its span), no 10 Hz frame misses its 20 ms deadline over 600
    /// frames, no release is skipped, and the commands equal the lockstep run's. Needs
    /// SCHED_FIFO (root or CAP_SYS_NICE), as the CI machine has.
    #[test]
    fn an_overrunning_ml3_correction_is_preempted_and_the_10_hz_chain_keeps_every_deadline() {
        let _wall = super::common::wall_clock();
        let dir = temp_dir("preempt");
        let trace = dir.join("trace.json");
        let o = Command::new(env!("CARGO_BIN_EXE_dfac"))
            .args([
                "timing",
                "--frames",
                "600",
                "--priority",
                "80",
                "--cpu",
                "0",
                "--overrun",
                "ml3_correction:150",
                "--quiet",
                "--trace",
            ])
            .arg(&trace)
            .arg("--out")
            .arg(dir.join("t"))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(
            !stderr.contains("SCHED_FIFO"),
            "real-time set-up refused: {stderr}"
        );
        let t: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("t/timing.json")).unwrap())
                .unwrap();
        let r = &t["report"];
        let c = &r["counters"];
        assert_eq!(
            (
                c["frames"].as_u64(),
                c["overruns"].as_u64(),
                c["skipped"].as_u64()
            ),
            (Some(600), Some(0), Some(0)),
            "{c}"
        );
        let chain = &r["groups"][0];
        let deadline = chain["deadline_ns"].as_u64().unwrap();
        assert_eq!(deadline, 20_000_000);
        assert!(
            chain["response"]["max_ns"].as_u64().unwrap() <= deadline,
            "{chain}"
        );
        let corr = &r["groups"][1];
        assert_eq!(corr["name"], "ml3_correction");
        assert_eq!(
            (
                corr["releases"].as_u64(),
                corr["deadline_misses"].as_u64(),
                corr["cycle_slips"].as_u64()
            ),
            (Some(60), Some(0), Some(0)),
            "{corr}"
        );
        // >= 150 ms less the histograms' 3-significant-digit quantisation (0.1 %).
        assert!(corr["response"]["max_ns"].as_u64().unwrap() >= 149_850_000);
        assert_eq!(t["replay"]["identical"], true, "{}", t["replay"]);
        assert_eq!(t["replay"]["compared"], 600);
        // The trace: a correction slice of >= 150 ms with 10 Hz slices inside it, on another
        // thread (track) of the same CPU: preemption, visible.
        let tr: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&trace).unwrap()).unwrap();
        let ev = tr["traceEvents"].as_array().unwrap();
        let slices: Vec<(&str, u64, f64, f64)> = ev
            .iter()
            .filter(|e| e["ph"] == "X")
            .map(|e| {
                (
                    e["name"].as_str().unwrap(),
                    e["tid"].as_u64().unwrap(),
                    e["ts"].as_f64().unwrap(),
                    e["dur"].as_f64().unwrap(),
                )
            })
            .collect();
        let long = slices
            .iter()
            .find(|s| s.0 == "ml3_correction" && s.3 >= 150_000.0)
            .expect("a 150 ms correction slice in the trace");
        let inside = slices
            .iter()
            .filter(|s| s.0 == "hygiene" && s.1 != long.1 && s.2 > long.2 && s.2 < long.2 + long.3)
            .count();
        assert!(inside >= 1, "no 10 Hz release inside the correction's span");
        assert!(std::fs::read_to_string(dir.join("t/schedule.svg"))
            .unwrap()
            .starts_with("<svg"));
        std::fs::remove_dir_all(dir).ok();
    }
}

mod replay {
    use super::common::temp_dir;
    use dfac::replay::{read, replay, Recorder, RECORD};
    use dfac::scenario::Scenario;
    use std::process::Command;

    #[test]
    fn pil_log_replays_bit_identically_and_defects_name_their_offset() {
        let dir = temp_dir("replay");
        let o = Command::new(env!("CARGO_BIN_EXE_dfac"))
            .args(["pil", "--duration", "120", "--quiet", "--out"])
            .arg(dir.join("r"))
            .output()
            .unwrap();
        assert_eq!(
            o.status.code(),
            Some(1),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        ); // short: transient only
        let log = dir.join("r").join("sensors.log");
        let r = replay(&log).unwrap();
        assert_eq!(r.frames, 1200);
        assert!(r.first_difference.is_none() && r.defect.is_none(), "{r:?}");

        let bytes = std::fs::read(&log).unwrap();
        // 1200 records and the end record.
        let header = bytes.len() - 1201 * RECORD;
        // One flipped bit in record 600: the 600 records before it still replay.
        let mut bad = bytes.clone();
        bad[header + 600 * RECORD + 17] ^= 0x10;
        std::fs::write(dir.join("bad.log"), &bad).unwrap();
        let r = replay(&dir.join("bad.log")).unwrap();
        assert_eq!(r.frames, 600);
        let (off, what) = r.defect.unwrap();
        assert_eq!(off, header + 600 * RECORD);
        assert!(
            what.contains("record 600") && what.contains("checksum"),
            "{what}"
        );
        // Truncated in the middle of the end record, exactly at a record boundary (no end
        // record), and header-only: each a defect at its offset, the records before compared.
        for (cut, frames) in [
            (bytes.len() - 100, 1200),
            (header + 1200 * RECORD, 1200),
            (header + 700 * RECORD, 700),
            (header, 0),
        ] {
            std::fs::write(dir.join("trunc.log"), &bytes[..cut]).unwrap();
            let r = replay(&dir.join("trunc.log")).unwrap();
            assert_eq!(r.frames, frames, "cut at {cut}");
            let (off, what) = r.defect.unwrap();
            assert_eq!(off, header + frames * RECORD, "cut at {cut}");
            assert!(what.contains("truncated"), "{what}");
            let o = Command::new(env!("CARGO_BIN_EXE_dfac"))
                .arg("replay")
                .arg(dir.join("trunc.log"))
                .output()
                .unwrap();
            assert_eq!(o.status.code(), Some(2), "cut at {cut}");
        }
        // Bytes after the end record.
        let mut long = bytes.clone();
        long.extend_from_slice(&bytes[header..header + RECORD]);
        std::fs::write(dir.join("long.log"), &long).unwrap();
        let (off, what) = replay(&dir.join("long.log")).unwrap().defect.unwrap();
        assert_eq!(off, bytes.len());
        assert!(what.contains("after the end record"), "{what}");
        // Every single-bit flip in the header is refused (the checksum covers all of it).
        for byte in (8..header).step_by(7) {
            let mut b = bytes.clone();
            b[byte] ^= 1 << (byte % 8);
            std::fs::write(dir.join("hdr.log"), &b).unwrap();
            assert!(read(&dir.join("hdr.log")).is_err(), "flip at byte {byte}");
        }
        // A damaged magic is refused outright, naming the offset; so is an endless device,
        // after its first 8 bytes.
        std::fs::write(dir.join("magic.log"), b"NOTALOG!").unwrap();
        let e = read(&dir.join("magic.log")).err().unwrap().to_string();
        assert!(e.contains("byte offset 0") && e.contains("magic"), "{e}");
        let e = read(std::path::Path::new("/dev/zero"))
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("magic"), "{e}");
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn a_different_command_is_reported_at_its_frame() {
        // A log whose command 37 differs from what this DFAC computes, as a log recorded with
        // another flight build would.
        let dir = temp_dir("replay-diff");
        let scn = Scenario::default_scenario();
        let mut plant = dfac_sim::Plant::new(&scn.plant, 1).unwrap();
        let path = dir.join("diff.log");
        let mut rec = Recorder::create(&path, &scn.to_toml()).unwrap();
        let (mut s, _) = plant.initial();
        dfac::flight::with_dfac(&scn.dfac_config().unwrap(), |step| {
            for i in 0..50u64 {
                let mut c = step(&s);
                let next = plant.step(&c).0;
                if i == 37 {
                    c.mta_thrust[3] += 1e-12;
                }
                rec.record(&s, &c).unwrap();
                s = next;
            }
        })
        .unwrap();
        rec.finish().unwrap();
        let r = replay(&path).unwrap();
        assert_eq!(r.frames, 50);
        let (frame, what) = r.first_difference.unwrap();
        assert_eq!(frame, 37);
        assert!(what.contains("mta_thrust[3]"), "{what}");
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn a_log_from_before_the_layout_fingerprint_still_reads_and_other_frames_are_refused() {
        // Until the fingerprint covered the frame layout it hashed the text of frames.rs;
        // every v3 log so far carries this value. Same layout, same bytes: it must still read.
        const TEXT_FINGERPRINT: &str = "b349bb7d967cb657";
        assert_ne!(dfac_ipc::FRAMES_FINGERPRINT, TEXT_FINGERPRINT);
        assert!(dfac_ipc::same_frames(TEXT_FINGERPRINT.as_bytes()));
        let dir = temp_dir("replay-legacy");
        let scn = Scenario::default_scenario();
        let mut plant = dfac_sim::Plant::new(&scn.plant, 1).unwrap();
        let path = dir.join("new.log");
        let mut rec = Recorder::create(&path, &scn.to_toml()).unwrap();
        let (mut s, _) = plant.initial();
        dfac::flight::with_dfac(&scn.dfac_config().unwrap(), |step| {
            for _ in 0..20 {
                let c = step(&s);
                rec.record(&s, &c).unwrap();
                s = plant.step(&c).0;
            }
        })
        .unwrap();
        rec.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        // The header as the older build wrote it: its fingerprint, checksum recomputed.
        let with_fingerprint = |fp: &str| {
            let mut b = bytes.clone();
            let fp_len = u32::from_le_bytes(b[20..24].try_into().unwrap()) as usize;
            assert_eq!(fp_len, fp.len());
            b[24..24 + fp_len].copy_from_slice(fp.as_bytes());
            let sc_at = 24 + fp_len;
            let sc_len = u32::from_le_bytes(b[sc_at..sc_at + 4].try_into().unwrap()) as usize;
            let sum_at = sc_at + 4 + sc_len;
            let mut h: u64 = 0xcbf2_9ce4_8422_2325;
            for &x in &b[..sum_at] {
                h ^= u64::from(x);
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
            b[sum_at..sum_at + 8].copy_from_slice(&h.to_le_bytes());
            assert_eq!(b.len() - sum_at - 8, 21 * RECORD);
            b
        };
        assert_eq!(with_fingerprint(dfac_ipc::FRAMES_FINGERPRINT), bytes);
        std::fs::write(dir.join("old.log"), with_fingerprint(TEXT_FINGERPRINT)).unwrap();
        let r = replay(&dir.join("old.log")).unwrap();
        assert_eq!(r.frames, 20);
        assert!(r.first_difference.is_none() && r.defect.is_none(), "{r:?}");
        std::fs::write(dir.join("other.log"), with_fingerprint("0000000000000000")).unwrap();
        let e = read(&dir.join("other.log")).err().unwrap().to_string();
        assert!(e.contains("fingerprint"), "{e}");
        std::fs::remove_dir_all(dir).ok();
    }
}

/// Results folders: refused when not empty, replaced whole with --force, written into a
/// temporary folder renamed at the end, never through a symbolic link, unique default names.
mod results_folders {
    use super::common::temp_dir;
    use std::path::{Path, PathBuf};
    use std::process::{Command, Output, Stdio};

    fn dfac() -> Command {
        Command::new(env!("CARGO_BIN_EXE_dfac"))
    }

    /// A short open-loop run into `out` with `extra` flags.
    fn run(out: &Path, extra: &[&str]) -> Output {
        dfac()
            .args(["run", "--open-loop", "--duration", "60", "--quiet", "--out"])
            .arg(out)
            .args(extra)
            .output()
            .unwrap()
    }

    fn stderr(o: &Output) -> String {
        String::from_utf8_lossy(&o.stderr).into_owned()
    }

    /// Names in `dir`, sorted.
    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    /// No temporary (`.x.partial-*`) or moved-aside (`.x.old-*`) folder is left in `dir`.
    fn assert_nothing_hidden(dir: &Path) {
        let hidden: Vec<String> = names(dir)
            .into_iter()
            .filter(|n| n.starts_with('.'))
            .collect();
        assert!(hidden.is_empty(), "left in {}: {hidden:?}", dir.display());
    }

    fn is_link(p: &Path) -> bool {
        std::fs::symlink_metadata(p)
            .map(|m| m.file_type().is_symlink())
            .unwrap_or(false)
    }

    #[test]
    fn a_non_empty_out_is_refused_with_exit_2_and_left_unchanged() {
        let dir = temp_dir("refuse");
        let out = dir.join("r");
        std::fs::create_dir(&out).unwrap();
        std::fs::write(out.join("notes.txt"), "mine").unwrap();
        let o = run(&out, &[]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let e = stderr(&o);
        assert!(e.contains(&out.display().to_string()), "{e}");
        assert!(e.contains("not empty") && e.contains("--force"), "{e}");
        assert_eq!(names(&out), ["notes.txt"]);
        assert_eq!(
            std::fs::read_to_string(out.join("notes.txt")).unwrap(),
            "mine"
        );
        assert_eq!(names(&dir), ["r"]);
        // A file where the folder goes: refused too, untouched.
        let file = dir.join("f");
        std::fs::write(&file, "a file").unwrap();
        let o = run(&file, &[]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("not a folder"), "{}", stderr(&o));
        assert_eq!(std::fs::read_to_string(&file).unwrap(), "a file");
        // An empty folder is accepted.
        let empty = dir.join("empty");
        std::fs::create_dir(&empty).unwrap();
        let o = run(&empty, &[]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(empty.join("summary.json").is_file());
        assert_nothing_hidden(&dir);
        // `dfac pil` refuses the same way, before starting any process.
        let o = dfac()
            .args(["pil", "--duration", "5", "--quiet", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(!stderr(&o).contains("run id"), "{}", stderr(&o));
        assert_eq!(names(&out), ["notes.txt"]);
        assert_nothing_hidden(&dir);
    }

    #[test]
    fn force_replaces_the_folder_and_leaves_no_stale_file() {
        let dir = temp_dir("force");
        let out = dir.join("r");
        let o = run(&out, &["--seed", "7"]);
        assert!(o.status.success(), "{}", stderr(&o));
        // Stale files of an earlier PIL run and someone's notes.
        for f in ["controller.json", "sensors.log", "notes.txt"] {
            std::fs::write(out.join(f), "stale").unwrap();
        }
        std::fs::create_dir(out.join("sub")).unwrap();
        let o = run(&out, &["--seed", "8", "--force"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(
            stdout.contains(&format!("results in {}", out.display())),
            "{stdout}"
        );
        for f in ["controller.json", "sensors.log", "notes.txt", "sub"] {
            assert!(
                std::fs::symlink_metadata(out.join(f)).is_err(),
                "stale {f} left"
            );
        }
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(s["seed"], 8, "summary.json is the new run's");
        assert!(out.join("report.md").is_file());
        assert_eq!(names(&dir), ["r"]);
    }

    #[test]
    fn a_symbolic_link_in_or_at_out_is_never_followed() {
        let dir = temp_dir("links");
        let victim = dir.join("victim.txt");
        std::fs::write(&victim, "precious").unwrap();
        let out = dir.join("r");
        std::fs::create_dir(&out).unwrap();
        std::os::unix::fs::symlink(&victim, out.join("report.md")).unwrap();
        // Pre-existing folder, no --force: refused, the link and its target untouched.
        let o = run(&out, &[]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(is_link(&out.join("report.md")));
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious");
        // Forced: the folder is replaced, the link goes with it, its target is unchanged.
        let o = run(&out, &["--force"]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious");
        assert!(!is_link(&out.join("report.md")));
        assert!(std::fs::read_to_string(out.join("report.md"))
            .unwrap()
            .contains("TABLE 1"));
        // --out itself a link to a folder: refused; forced, the link is replaced, not the
        // folder it points to.
        let elsewhere = dir.join("elsewhere");
        std::fs::create_dir(&elsewhere).unwrap();
        std::fs::write(elsewhere.join("keep.txt"), "keep").unwrap();
        let link = dir.join("link");
        std::os::unix::fs::symlink(&elsewhere, &link).unwrap();
        let o = run(&link, &[]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("symbolic link"), "{}", stderr(&o));
        let o = run(&link, &["--force"]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(!is_link(&link) && link.join("summary.json").is_file());
        assert_eq!(names(&elsewhere), ["keep.txt"]);
        assert_nothing_hidden(&dir);
    }

    #[test]
    fn pil_children_given_out_by_hand_do_not_follow_links() {
        let dir = temp_dir("child-links");
        let victim = dir.join("victim.txt");
        std::fs::write(&victim, "precious").unwrap();
        let (p, c) = (dir.join("p"), dir.join("c"));
        for d in [&p, &c] {
            std::fs::create_dir(d).unwrap();
        }
        std::os::unix::fs::symlink(&victim, p.join("report.md")).unwrap();
        std::os::unix::fs::symlink(&victim, c.join("controller.json")).unwrap();
        let run_id = format!("links-{}", std::process::id());
        let common = ["--run-id", run_id.as_str(), "--duration", "5"];
        let controller = dfac()
            .arg("controller")
            .args(common)
            .arg("--out")
            .arg(&c)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let plant = dfac()
            .arg("plant")
            .args(common)
            .arg("--quiet")
            .arg("--out")
            .arg(&p)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let (po, co) = (
            plant.wait_with_output().unwrap(),
            controller.wait_with_output().unwrap(),
        );
        assert_eq!(po.status.code(), Some(3), "{}", stderr(&po));
        assert!(stderr(&po).contains("report.md"), "{}", stderr(&po));
        assert_eq!(co.status.code(), Some(3), "{}", stderr(&co));
        assert!(stderr(&co).contains("symbolic link"), "{}", stderr(&co));
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious");
        // The plant wrote the rest where told (in place: no temporary folder).
        assert!(p.join("summary.json").is_file());
        assert_nothing_hidden(&dir);
    }

    /// The folder a run printed (`results in DIR`).
    fn printed(o: &Output) -> PathBuf {
        let s = String::from_utf8_lossy(&o.stdout);
        let line = s
            .lines()
            .find_map(|l| l.trim().strip_prefix("results in "))
            .unwrap_or_else(|| panic!("no results line in {s}"));
        PathBuf::from(line)
    }

    #[test]
    fn two_runs_at_once_without_out_end_in_two_folders() {
        let dir = temp_dir("unique");
        // Start both just after a second boundary, so that their default names collide.
        let s0 = dfac::results::utc_stamp();
        let t0 = std::time::Instant::now();
        while dfac::results::utc_stamp() == s0 && t0.elapsed().as_secs_f64() < 1.5 {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let start = || {
            dfac()
                .args(["run", "--open-loop", "--duration", "60", "--quiet"])
                .current_dir(&dir)
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        };
        let (a, b) = (start(), start());
        let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
        assert!(a.status.success(), "{}", stderr(&a));
        assert!(b.status.success(), "{}", stderr(&b));
        let (fa, fb) = (printed(&a), printed(&b));
        assert_ne!(fa, fb, "both runs claim one folder");
        let runs = dir.join("runs");
        let mut got = names(&runs);
        let mut want: Vec<String> = [&fa, &fb]
            .iter()
            .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        got.sort();
        want.sort();
        assert_eq!(got, want);
        for f in [&fa, &fb] {
            assert!(
                dir.join(f).join("summary.json").is_file(),
                "{}",
                f.display()
            );
        }
        // Same second: the later one took the -2 suffix.
        if want[0].len() + 2 == want[1].len() {
            assert_eq!(want[1], format!("{}-2", want[0]));
        }
        assert!(
            want[0].starts_with("goce-250km-high-24h-seed1-"),
            "{want:?}"
        );
    }

    #[test]
    fn pil_renames_one_folder_after_both_processes_end() {
        let dir = temp_dir("pil-folder");
        let out = dir.join("p");
        let o = dfac()
            .args(["pil", "--duration", "5", "--quiet", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        // 5 s is all transient: TABLE 1 fails (exit 1), which is still a complete run.
        assert!(matches!(o.status.code(), Some(0 | 1)), "{}", stderr(&o));
        assert_eq!(printed(&o), out);
        assert_eq!(names(&dir), ["p"], "a temporary folder is left");
        for f in [
            "controller.json",
            "sensors.log",
            "report.md",
            "summary.json",
        ] {
            assert!(out.join(f).is_file(), "missing {f}");
        }
        let md = std::fs::read_to_string(out.join("report.md")).unwrap();
        assert!(md.contains("## Controller process"), "{md}");
        // Again without --force: refused; with it: replaced.
        let again = |force: bool| {
            let mut c = dfac();
            c.args(["pil", "--duration", "5", "--quiet", "--out"])
                .arg(&out);
            if force {
                c.arg("--force");
            }
            c.output().unwrap()
        };
        let o = again(false);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        std::fs::write(out.join("stale.txt"), "stale").unwrap();
        let o = again(true);
        assert!(matches!(o.status.code(), Some(0 | 1)), "{}", stderr(&o));
        assert!(!out.join("stale.txt").exists());
        assert!(out.join("controller.json").is_file());
        assert_eq!(names(&dir), ["p"]);
    }

    /// The controller process started by the `dfac pil` of pid `parent`, if it runs yet.
    fn controller_of(parent: u32) -> Option<i32> {
        for e in std::fs::read_dir("/proc").ok()?.flatten() {
            let Some(pid) = e.file_name().to_str().and_then(|n| n.parse::<i32>().ok()) else {
                continue;
            };
            let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
                continue;
            };
            // pid (comm) state ppid ...
            let ppid = stat
                .rsplit_once(')')
                .and_then(|(_, rest)| rest.split_whitespace().nth(1))
                .and_then(|p| p.parse::<u32>().ok());
            let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            let first_arg = cmd.split(|b| *b == 0).nth(1).unwrap_or_default();
            if ppid == Some(parent) && first_arg == b"controller" {
                return Some(pid);
            }
        }
        None
    }

    #[test]
    fn a_failed_pil_run_keeps_its_partial_folder_under_the_temporary_name() {
        let dir = temp_dir("pil-partial");
        let out = dir.join("p");
        let mut pil = dfac()
            .args(["pil", "--duration", "20000", "--quiet", "--out"])
            .arg(&out)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let tmp = dir.join(format!(".p.partial-{}", pil.id()));
        // Kill the controller once the plant is writing (its telemetry.csv is created after
        // the link is up).
        let t0 = std::time::Instant::now();
        let victim = loop {
            if let Some(c) = controller_of(pil.id()).filter(|_| tmp.join("telemetry.csv").exists())
            {
                break c;
            }
            if t0.elapsed().as_secs() > 20 {
                let _ = pil.kill();
                panic!("the PIL run did not start");
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        };
        let killed = Command::new("kill")
            .args(["-KILL", &victim.to_string()])
            .status()
            .unwrap();
        assert!(killed.success());
        let o = pil.wait_with_output().unwrap();
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(4), "{e}");
        assert!(
            e.contains(&format!("partial results are kept in {}", tmp.display())),
            "{e}"
        );
        assert!(!out.exists(), "a failed run must not appear complete");
        assert!(tmp.join("scenario.toml").is_file());
        assert!(!tmp.join("report.md").exists());
        let tmp_name = tmp.file_name().unwrap().to_string_lossy().into_owned();
        assert_eq!(names(&dir), [tmp_name]);
    }
}
