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
