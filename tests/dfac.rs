//! Whole-run tests of the `dfac` tool: noise shapes, runs, determinism, the command line.

mod common {
    use std::path::PathBuf;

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
        assert!(s["real_time_factor"].as_f64().unwrap() > 1.0);
        assert_eq!(s["command_hash"].as_str().unwrap().len(), 64);
        assert!(!s["table1"].as_array().unwrap().is_empty());
        let csv = std::fs::read_to_string(out.join("telemetry.csv")).unwrap();
        assert_eq!(csv.lines().count(), 12_001, "header + one row per frame");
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
    fn print_default_is_the_embedded_file() {
        let o = dfac(&["scenario", "--print-default"]);
        assert!(o.status.success());
        assert_eq!(
            String::from_utf8(o.stdout).unwrap(),
            dfac::scenario::DEFAULT_TOML
        );
    }
}
