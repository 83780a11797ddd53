//! The report's F0 RMS (a brick-wall low-pass by one FFT of the analysed span) against an
//! independent time-domain computation on a whole run.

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
            let w = 0.42 + 0.5 * (PI * j / H as f64).cos() + 0.08 * (2.0 * PI * j / H as f64).cos();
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
