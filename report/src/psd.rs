//! Welch power spectral density estimation, the yardstick for requirement
//! compliance.
//!
//! GOCE-style requirements are stated as bounds on a root power spectral
//! density over a measurement bandwidth, so the report judges a run by
//! estimating the PSD of its time series. Because that verdict must be
//! reproducible against the reference tools everyone else uses, this module
//! computes **exactly** what
//!
//! ```text
//! scipy.signal.welch(x, fs, window='hann', nperseg=nperseg, noverlap=noverlap,
//!                    nfft=None, detrend='constant', return_onesided=True,
//!                    scaling='density', average='mean')
//! ```
//!
//! returns, and its tests compare against vectors produced by SciPy.
//!
//! # Definition
//!
//! With `N = nperseg`, step `S = nperseg - noverlap` and `n = x.len()`:
//!
//! * The series is cut into `K = (n - noverlap) / S` segments (integer
//!   division), segment `j` being `x[j*S .. j*S + N]`. Trailing samples that
//!   do not fill a whole segment are dropped, as SciPy does (no padding, no
//!   boundary extension).
//! * Each segment has its own mean removed (`detrend='constant'`) and is then
//!   multiplied by the *periodic* Hann window
//!   `w[i] = 0.5 - 0.5 cos(2 pi i / N)` (SciPy's `get_window('hann', N)`,
//!   which is periodic because it is meant for spectral analysis).
//! * `P_j[k] = |FFT(segment_j)[k]|^2 / (fs * sum(w^2))` for
//!   `k = 0 ..= N/2`, at frequencies `f_k = k * fs / N`.
//! * The one-sided density doubles every bin except DC (`k = 0`) and, when
//!   `N` is even, the Nyquist bin (`k = N/2`), which have no mirror image.
//! * The estimate is the arithmetic mean of the `P_j` over the `K` segments
//!   (`average='mean'`).
//!
//! The density is in `unit^2 / Hz` (unit of the input samples). With this
//! normalisation, zero-mean white noise of standard deviation `s` sampled at
//! `fs` has a flat one-sided density `2 s^2 / fs`, i.e. a root PSD of
//! `s * sqrt(2 / fs)`; a sinusoid of amplitude `A` carries power `A^2 / 2`,
//! spread by the Hann window over about three bins (equivalent noise
//! bandwidth 1.5 bins), so its *integrated* density, not its peak bin, is
//! what recovers the amplitude.
//!
//! Unlike SciPy, which silently shrinks `nperseg` when the series is too
//! short, a series shorter than `nperseg` is an error here: a compliance
//! verdict must not quietly change its frequency resolution. Non-finite
//! samples are rejected too (anywhere in the series, including trailing
//! samples that would be dropped), because they mean broken telemetry.

use std::fmt;
use std::sync::Arc;

use realfft::num_complex::Complex;
use realfft::{RealFftPlanner, RealToComplex};

/// Parameters of a Welch estimate; see the [module documentation](self).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WelchConfig {
    /// Sampling frequency of the series in Hz; must be finite and positive.
    pub fs: f64,
    /// Samples per segment (also the FFT length); must be at least 2.
    pub nperseg: usize,
    /// Samples shared by consecutive segments; must be less than `nperseg`.
    pub noverlap: usize,
}

impl WelchConfig {
    /// A configuration with the given sampling frequency, segment length
    /// and overlap (not validated until [`validate`](Self::validate) or
    /// [`Welch::new`]).
    pub const fn new(fs: f64, nperseg: usize, noverlap: usize) -> Self {
        Self {
            fs,
            nperseg,
            noverlap,
        }
    }

    /// Checks that `fs` is finite and positive, `nperseg >= 2` and
    /// `noverlap < nperseg`.
    ///
    /// # Errors
    ///
    /// [`PsdError::InvalidFs`], [`PsdError::NpersegTooSmall`] or
    /// [`PsdError::NoverlapTooLarge`], checked in that order.
    pub fn validate(&self) -> Result<(), PsdError> {
        if !(self.fs.is_finite() && self.fs > 0.0) {
            return Err(PsdError::InvalidFs { fs: self.fs });
        }
        // A length-1 periodic Hann window is [0], whose energy is zero, so
        // the density normalisation would divide by zero.
        if self.nperseg < 2 {
            return Err(PsdError::NpersegTooSmall {
                nperseg: self.nperseg,
            });
        }
        if self.noverlap >= self.nperseg {
            return Err(PsdError::NoverlapTooLarge {
                noverlap: self.noverlap,
                nperseg: self.nperseg,
            });
        }
        Ok(())
    }

    /// Frequency resolution `fs / nperseg` in Hz.
    pub fn df(&self) -> f64 {
        self.fs / self.nperseg as f64
    }

    /// Number of whole segments a series of `len` samples yields
    /// (0 if `len < nperseg`). Assumes a valid configuration.
    pub fn segment_count(&self, len: usize) -> usize {
        if len < self.nperseg || self.noverlap >= self.nperseg {
            return 0;
        }
        (len - self.noverlap) / (self.nperseg - self.noverlap)
    }
}

/// Why a Welch estimate could not be computed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PsdError {
    /// The sampling frequency is NaN, infinite, zero or negative.
    #[error("fs must be finite and positive, got {fs}")]
    InvalidFs {
        /// The rejected sampling frequency.
        fs: f64,
    },
    /// The segment length is 0 or 1.
    #[error("nperseg must be at least 2, got {nperseg}")]
    NpersegTooSmall {
        /// The rejected segment length.
        nperseg: usize,
    },
    /// The overlap is not smaller than the segment length.
    #[error("noverlap ({noverlap}) must be less than nperseg ({nperseg})")]
    NoverlapTooLarge {
        /// The rejected overlap.
        noverlap: usize,
        /// The segment length it was compared with.
        nperseg: usize,
    },
    /// The series holds fewer samples than one segment.
    #[error("series length {len} is shorter than nperseg ({nperseg})")]
    SeriesTooShort {
        /// Length of the rejected series.
        len: usize,
        /// The segment length it was compared with.
        nperseg: usize,
    },
    /// A series' length is not the one the estimator was planned for.
    #[error("series length {len} is not the planned length {planned}")]
    LengthMismatch {
        /// Length of the rejected series.
        len: usize,
        /// The planned length.
        planned: usize,
    },
    /// A sample is NaN or infinite.
    #[error("sample x[{index}] is not finite: {value}")]
    NonFiniteSample {
        /// Position of the first non-finite sample.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The FFT library refused the buffers (an internal error: the buffers
    /// are sized by the plan itself, so this is not expected to happen).
    #[error("FFT failed: {reason}")]
    Fft {
        /// The FFT library's message.
        reason: String,
    },
}

/// A one-sided power spectral density estimate.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Psd {
    /// Bin frequencies in Hz, `k * fs / nperseg` for `k = 0 ..= nperseg/2`.
    pub freqs: Vec<f64>,
    /// One-sided density in `unit^2 / Hz`, one value per entry of `freqs`.
    pub density: Vec<f64>,
    /// Number of segments averaged.
    pub segments: usize,
}

impl Psd {
    /// Root PSD (`sqrt` of every density value), in `unit / sqrt(Hz)`.
    pub fn root(&self) -> Vec<f64> {
        self.density.iter().map(|d| d.sqrt()).collect()
    }

    /// Frequency resolution: spacing of the first two bins, or 0 when there
    /// are fewer than two bins (never the case for an estimate computed by
    /// [`Welch`]).
    pub fn df(&self) -> f64 {
        match self.freqs.as_slice() {
            [f0, f1, ..] => f1 - f0,
            _ => 0.0,
        }
    }

    /// Frequency and value of the largest root PSD over the bins with
    /// `lo <= f <= hi` (bounds inclusive; the DC bin counts if `lo <= 0`).
    /// On ties the lowest frequency wins. `None` if no bin lies in the band
    /// (including when `lo > hi` or a bound is NaN); NaN densities are
    /// ignored.
    pub fn band_max_root(&self, lo: f64, hi: f64) -> Option<(f64, f64)> {
        let mut best: Option<(f64, f64)> = None;
        for (&f, &d) in self.freqs.iter().zip(&self.density) {
            if !(lo <= f && f <= hi) || d.is_nan() {
                continue;
            }
            if best.is_none_or(|(_, b)| d > b) {
                best = Some((f, d));
            }
        }
        best.map(|(f, d)| (f, d.sqrt()))
    }

    /// RMS over a band: `sqrt(sum(density[k]) * df)` over the bins with
    /// `lo <= f_k <= hi` (bounds inclusive), by the rectangle rule.
    ///
    /// The DC bin is always excluded: the per-segment mean removal empties
    /// it of the signal's mean, so what remains there is only Hann leakage
    /// from the lowest bins, and a band RMS is meant to measure fluctuation.
    /// Every other bin counts with its full width `df`; the rectangle rule
    /// (rather than the trapezoid) is what makes the sum over all bins equal
    /// the window-weighted mean square of the detrended segments (Parseval),
    /// since the Nyquist bin is already not doubled. Returns 0 for an empty
    /// band.
    pub fn band_rms(&self, lo: f64, hi: f64) -> f64 {
        let sum: f64 = self
            .freqs
            .iter()
            .zip(&self.density)
            .skip(1)
            .filter(|&(&f, _)| lo <= f && f <= hi)
            .map(|(_, &d)| d)
            .sum();
        (sum * self.df()).sqrt()
    }
}

/// A planned Welch estimator: the FFT plan, the window and all scratch
/// buffers are made once by [`Welch::new`], so many series can be analysed
/// with the same configuration without re-planning or reallocating.
pub struct Welch {
    cfg: WelchConfig,
    fft: Arc<dyn RealToComplex<f64>>,
    window: Vec<f64>,
    /// `1 / (fs * sum(w^2))`.
    scale: f64,
    freqs: Vec<f64>,
    segment: Vec<f64>,
    spectrum: Vec<Complex<f64>>,
    scratch: Vec<Complex<f64>>,
    accum: Vec<f64>,
}

impl fmt::Debug for Welch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Welch")
            .field("cfg", &self.cfg)
            .finish_non_exhaustive()
    }
}

impl Welch {
    /// Validates `cfg` and plans the FFT of length `nperseg`.
    ///
    /// # Errors
    ///
    /// Whatever [`WelchConfig::validate`] reports.
    pub fn new(cfg: WelchConfig) -> Result<Self, PsdError> {
        cfg.validate()?;
        let n = cfg.nperseg;
        let fft = RealFftPlanner::<f64>::new().plan_fft_forward(n);
        let window: Vec<f64> = (0..n)
            .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n as f64).cos())
            .collect();
        let energy: f64 = window.iter().map(|w| w * w).sum();
        let scale = 1.0 / (cfg.fs * energy);
        // Same arithmetic as numpy.fft.rfftfreq(n, d=1/fs): k * (1 / (n * d)).
        let step = 1.0 / (n as f64 * (1.0 / cfg.fs));
        let freqs = (0..=n / 2).map(|k| k as f64 * step).collect();
        Ok(Self {
            cfg,
            segment: fft.make_input_vec(),
            spectrum: fft.make_output_vec(),
            scratch: fft.make_scratch_vec(),
            accum: vec![0.0; n / 2 + 1],
            fft,
            window,
            scale,
            freqs,
        })
    }

    /// The (validated) configuration this estimator was planned for.
    pub fn config(&self) -> &WelchConfig {
        &self.cfg
    }

    /// Welch PSD of `x`; see the [module documentation](self) for the exact
    /// definition.
    ///
    /// # Errors
    ///
    /// [`PsdError::SeriesTooShort`] if `x` has fewer than `nperseg` samples,
    /// [`PsdError::NonFiniteSample`] for the first NaN or infinite sample
    /// anywhere in `x`.
    pub fn psd(&mut self, x: &[f64]) -> Result<Psd, PsdError> {
        let n = self.cfg.nperseg;
        if x.len() < n {
            return Err(PsdError::SeriesTooShort {
                len: x.len(),
                nperseg: n,
            });
        }
        if let Some((index, &value)) = x.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(PsdError::NonFiniteSample { index, value });
        }

        let step = n - self.cfg.noverlap;
        let segments = self.cfg.segment_count(x.len());
        self.accum.fill(0.0);
        for j in 0..segments {
            let seg = &x[j * step..j * step + n];
            let mean = seg.iter().sum::<f64>() / n as f64;
            for ((dst, &v), &w) in self.segment.iter_mut().zip(seg).zip(&self.window) {
                *dst = (v - mean) * w;
            }
            self.fft
                .process_with_scratch(&mut self.segment, &mut self.spectrum, &mut self.scratch)
                .map_err(|e| PsdError::Fft {
                    reason: e.to_string(),
                })?;
            for (acc, c) in self.accum.iter_mut().zip(&self.spectrum) {
                *acc += c.norm_sqr();
            }
        }

        // Bins with a mirror image at negative frequency: all but DC and,
        // for even n, Nyquist.
        let last_doubled = if n.is_multiple_of(2) {
            n / 2 - 1
        } else {
            n / 2
        };
        let norm = self.scale / segments as f64;
        let density = self
            .accum
            .iter()
            .enumerate()
            .map(|(k, &a)| {
                let d = a * norm;
                if (1..=last_doubled).contains(&k) {
                    2.0 * d
                } else {
                    d
                }
            })
            .collect();
        Ok(Psd {
            freqs: self.freqs.clone(),
            density,
            segments,
        })
    }
}

/// One-shot Welch PSD of `x`: plans an estimator for `cfg` and runs it once.
/// Prefer [`Welch`] when analysing many series with one configuration.
///
/// # Errors
///
/// As [`Welch::new`] and [`Welch::psd`].
pub fn welch(x: &[f64], cfg: &WelchConfig) -> Result<Psd, PsdError> {
    Welch::new(*cfg)?.psd(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[derive(serde::Deserialize)]
    struct Reference {
        generator: String,
        cases: Vec<Case>,
    }

    #[derive(serde::Deserialize)]
    struct Case {
        name: String,
        fs: f64,
        nperseg: usize,
        noverlap: usize,
        x: Vec<f64>,
        f: Vec<f64>,
        pxx: Vec<f64>,
        /// Informational in the file; checked when present.
        #[serde(default)]
        n_segments: Option<usize>,
    }

    /// Zero-mean gaussian samples of standard deviation `sigma` (Box-Muller).
    fn gaussian(rng: &mut ChaCha8Rng, len: usize, sigma: f64) -> Vec<f64> {
        (0..len)
            .map(|_| {
                // 1 - u lies in (0, 1], so the logarithm is finite.
                let u1: f64 = 1.0 - rng.random::<f64>();
                let u2: f64 = rng.random::<f64>();
                sigma * (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
            })
            .collect()
    }

    /// Independent, deliberately naive transcription of the definition:
    /// direct O(N^2) DFT per segment, no FFT library, no shared code.
    fn naive_welch(x: &[f64], fs: f64, n: usize, noverlap: usize) -> Vec<f64> {
        use std::f64::consts::PI;
        let step = n - noverlap;
        let k_seg = (x.len() - noverlap) / step;
        let w: Vec<f64> = (0..n)
            .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / n as f64).cos())
            .collect();
        let s2: f64 = w.iter().map(|v| v * v).sum();
        let mut out = vec![0.0; n / 2 + 1];
        for j in 0..k_seg {
            let seg = &x[j * step..j * step + n];
            let mean = seg.iter().sum::<f64>() / n as f64;
            for (k, o) in out.iter_mut().enumerate() {
                let (mut re, mut im) = (0.0, 0.0);
                for (i, (&v, &wi)) in seg.iter().zip(&w).enumerate() {
                    let ph = -2.0 * PI * ((k * i) % n) as f64 / n as f64;
                    re += (v - mean) * wi * ph.cos();
                    im += (v - mean) * wi * ph.sin();
                }
                let mirrored = k != 0 && !(n.is_multiple_of(2) && k == n / 2);
                let factor = if mirrored { 2.0 } else { 1.0 };
                *o += factor * (re * re + im * im) / (fs * s2) / k_seg as f64;
            }
        }
        out
    }

    #[test]
    fn matches_scipy_reference_vectors() {
        let reference: Reference =
            serde_json::from_str(include_str!("../../tests/data/welch_scipy.json"))
                .expect("welch_scipy.json parses");
        assert!(!reference.cases.is_empty(), "no cases in reference file");
        assert!(!reference.generator.is_empty());
        for case in &reference.cases {
            let cfg = WelchConfig::new(case.fs, case.nperseg, case.noverlap);
            let psd = welch(&case.x, &cfg).unwrap_or_else(|e| panic!("{}: {e}", case.name));
            assert_eq!(psd.freqs.len(), case.f.len(), "{}: bin count", case.name);
            assert_eq!(
                psd.density.len(),
                case.pxx.len(),
                "{}: bin count",
                case.name
            );
            assert_eq!(
                psd.segments,
                cfg.segment_count(case.x.len()),
                "{}: segment count",
                case.name
            );
            if let Some(k) = case.n_segments {
                assert_eq!(psd.segments, k, "{}: scipy segment count", case.name);
            }
            for (k, (&ours, &theirs)) in psd.freqs.iter().zip(&case.f).enumerate() {
                assert!(
                    (ours - theirs).abs() <= 1e-12 * case.fs,
                    "{}: f[{k}] = {ours}, scipy {theirs}",
                    case.name
                );
            }
            // Tolerance relative to the case's largest density, not to each
            // bin: bins far below the peak (the DC bin after mean removal,
            // the floor beside a pure tone) hold values that are themselves
            // rounding noise of order 1e-16 * max, so a per-bin relative
            // error there compares two rounding residues and is meaningless.
            let max = case.pxx.iter().fold(0.0_f64, |m, &p| m.max(p.abs()));
            assert!(max > 0.0, "{}: reference PSD is all zero", case.name);
            for (k, (&ours, &theirs)) in psd.density.iter().zip(&case.pxx).enumerate() {
                let err = (ours - theirs).abs() / max;
                assert!(
                    err <= 1e-10,
                    "{}: pxx[{k}] = {ours:e}, scipy {theirs:e} (error {err:e} of max)",
                    case.name
                );
            }
        }
    }

    #[test]
    fn matches_naive_dft_definition() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        // Even and odd segment lengths, with and without overlap, and
        // trailing samples that must be dropped.
        for &(n, noverlap, len) in &[(16, 8, 103), (15, 5, 64), (2, 1, 9), (9, 0, 30), (3, 2, 3)] {
            let x: Vec<f64> = gaussian(&mut rng, len, 1.0)
                .iter()
                .enumerate()
                .map(|(i, v)| v + 3.0 + 0.01 * i as f64)
                .collect();
            let fs = 12.5;
            let psd = welch(&x, &WelchConfig::new(fs, n, noverlap)).unwrap();
            let reference = naive_welch(&x, fs, n, noverlap);
            let max = reference.iter().fold(0.0_f64, |m, &p| m.max(p));
            assert_eq!(psd.density.len(), n / 2 + 1);
            for (k, (a, b)) in psd.density.iter().zip(&reference).enumerate() {
                assert!((a - b).abs() <= 1e-12 * max, "n={n} k={k}: {a} vs {b}");
            }
            for (k, f) in psd.freqs.iter().enumerate() {
                assert!((f - k as f64 * fs / n as f64).abs() <= 1e-12 * fs);
            }
        }
    }

    #[test]
    fn white_noise_root_psd_is_sigma_sqrt_2_over_fs() {
        let (sigma, fs, n, noverlap) = (2.5, 10.0, 256, 128);
        let segments = 400;
        let len = noverlap + segments * (n - noverlap);
        let x = gaussian(&mut ChaCha8Rng::seed_from_u64(42), len, sigma);
        let psd = welch(&x, &WelchConfig::new(fs, n, noverlap)).unwrap();
        assert_eq!(psd.segments, segments);

        // Bins 2 ..= N/2 - 1: the per-segment mean removal only touches bins
        // 0 and 1 (the DFT of the Hann window is zero beyond lag 1), and the
        // Nyquist bin is a real, unmirrored value with twice the variance.
        // In bins 2.. the expected density is exactly 2 sigma^2 / fs.
        let bins = &psd.density[2..n / 2];
        let m = bins.len() as f64;
        let expected = sigma * (2.0 / fs).sqrt();

        // Statistics: each bin is a mean of K scaled chi^2_2 variables, with
        // relative std 1/sqrt(K) (slightly more, factor 1 + 2 rho^2 = 1.056
        // in variance, because 50 %-overlapped Hann segments correlate with
        // rho = 0.167). Adjacent Hann bins correlate too (power correlation
        // (2/3)^2 at lag 1, (1/6)^2 at lag 2), so M bins count as
        // M_eff = M / (1 + 2*4/9 + 2/36) ~ M / 1.94. The relative std of the
        // mean density is therefore sqrt(1.056 * 1.94 / (K M)), and that of
        // the mean root PSD half of it (d sqrt(P) / sqrt(P) = dP / 2P).
        // Averaging sqrt(P) instead of P also biases low by about
        // var_rel / 8 = 1.056 / (8 K) (second-order Taylor term).
        // Multiplying the two correlation factors ignores the cross terms
        // and slightly over-estimates the scatter: over 200 seeds of this
        // very set-up the observed std of the mean root PSD was 0.86 of
        // `rel_std_root`, so the 5-sigma bound below is about 6 observed
        // sigma: no false alarms, yet a wrong scale factor (a missing
        // doubling is 29 %, a window-norm slip 20 % or more) fails loudly.
        let rel_std_density = (1.056 * 1.944 / (segments as f64 * m)).sqrt();
        let rel_std_root = rel_std_density / 2.0;
        let root_bias = 1.056 / (8.0 * segments as f64);

        let mean_root = bins.iter().map(|d| d.sqrt()).sum::<f64>() / m;
        let rel_err_root = mean_root / expected - 1.0;
        assert!(
            (rel_err_root + root_bias).abs() < 5.0 * rel_std_root,
            "mean root PSD {mean_root}, expected {expected}: relative error {rel_err_root:e}, \
             5 sigma = {:e}",
            5.0 * rel_std_root
        );

        let mean_density = bins.iter().sum::<f64>() / m;
        let rel_err_density = mean_density / (expected * expected) - 1.0;
        assert!(
            rel_err_density.abs() < 5.0 * rel_std_density,
            "mean density relative error {rel_err_density:e}, 5 sigma {:e}",
            5.0 * rel_std_density
        );
    }

    #[test]
    fn sinusoid_power_integrates_to_half_amplitude_squared() {
        let (fs, n, noverlap, amp) = (4.0, 512, 256, 3.0);
        let df = fs / n as f64;
        let k0 = 37;
        let f0 = k0 as f64 * df;
        let len = 20 * n + 77;
        let x: Vec<f64> = (0..len)
            .map(|i| 1.5 + amp * (2.0 * std::f64::consts::PI * f0 * i as f64 / fs + 0.3).sin())
            .collect();
        let psd = welch(&x, &WelchConfig::new(fs, n, noverlap)).unwrap();

        let (f_peak, root_peak) = psd.band_max_root(0.0, fs / 2.0).unwrap();
        assert_eq!(f_peak, psd.freqs[k0]);
        assert!((f_peak - f0).abs() < 1e-12);

        // For a bin-centred tone the Hann window puts amplitude ratios
        // 1/2 : 1 : 1/2 into bins k0-1, k0, k0+1 and nothing elsewhere, and
        // the negative-frequency image cannot reach these bins for
        // 2 <= k0 <= N/2 - 2. Hence the power A^2/2 is recovered to rounding
        // error (1e-12 relative is ~1e4 ulps of headroom) by summing the
        // neighbourhood, while the peak bin alone holds only 2/3 of it: the
        // peak density is A^2/2 / (ENBW * df) with ENBW = 1.5 bins, the
        // classic trap of reading amplitude from a PSD peak.
        let power: f64 = psd.density[k0 - 2..=k0 + 2].iter().sum::<f64>() * df;
        let want = amp * amp / 2.0;
        assert!(
            (power / want - 1.0).abs() < 1e-12,
            "power {power}, want {want}"
        );
        let peak_power = root_peak * root_peak * df;
        assert!(
            (peak_power / want - 2.0 / 3.0).abs() < 1e-12,
            "peak {peak_power}"
        );
        let band = psd.band_rms(f0 - 2.0 * df, f0 + 2.0 * df);
        assert!((band - amp / 2f64.sqrt()).abs() < 1e-12 * amp);
        // Outside the three bins there is only rounding noise.
        let max = psd.density[k0];
        for (k, &d) in psd.density.iter().enumerate() {
            if !(k0 - 1..=k0 + 1).contains(&k) {
                assert!(d < 1e-20 * max, "bin {k} holds {d}");
            }
        }
    }

    #[test]
    fn off_bin_sinusoid_power_is_still_recovered_by_integration() {
        // Half-way between bins the peak drops by the Hann scalloping loss
        // (1.42 dB) and leakage widens, but the sidelobes fall as 1/k^3, so
        // integrating +-10 bins still recovers A^2/2; the power left outside
        // plus the overlap with the negative-frequency image is well below
        // 1e-3 of the total.
        let (fs, n, amp) = (1.0, 256, 0.5);
        let df = fs / n as f64;
        let f0 = 40.5 * df;
        let x: Vec<f64> = (0..16 * n)
            .map(|i| amp * (2.0 * std::f64::consts::PI * f0 * i as f64 / fs).cos())
            .collect();
        let psd = welch(&x, &WelchConfig::new(fs, n, n / 2)).unwrap();
        let power = psd.band_rms(f0 - 10.0 * df, f0 + 10.0 * df).powi(2);
        assert!(
            (power / (amp * amp / 2.0) - 1.0).abs() < 1e-3,
            "power {power}"
        );
    }

    #[test]
    fn trailing_samples_are_dropped_and_planner_is_reusable() {
        let cfg = WelchConfig::new(2.0, 64, 48);
        let x = gaussian(&mut ChaCha8Rng::seed_from_u64(1), 48 + 16 * 10, 1.0);
        let mut w = Welch::new(cfg).unwrap();
        let a = w.psd(&x).unwrap();
        assert_eq!(a.segments, 10);
        let mut longer = x.clone();
        longer.extend_from_slice(&[100.0; 15]); // one short of another segment
        let b = w.psd(&longer).unwrap();
        assert_eq!(a, b);
        // Re-use after a different series gives identical output.
        let c = w.psd(&x).unwrap();
        assert_eq!(a, c);
        assert_eq!(a, welch(&x, &cfg).unwrap());
        assert_eq!(a.df(), 2.0 / 64.0);
        assert_eq!(a.freqs.len(), 33);
        assert_eq!(*a.freqs.last().unwrap(), 1.0);
    }

    #[test]
    fn band_helpers() {
        let psd = Psd {
            freqs: vec![0.0, 0.5, 1.0, 1.5, 2.0],
            density: vec![100.0, 4.0, 9.0, 1.0, 16.0],
            segments: 1,
        };
        assert_eq!(psd.df(), 0.5);
        assert_eq!(psd.root(), vec![10.0, 2.0, 3.0, 1.0, 4.0]);
        assert_eq!(psd.band_max_root(0.4, 1.5), Some((1.0, 3.0)));
        assert_eq!(psd.band_max_root(0.0, 2.0), Some((0.0, 10.0)));
        assert_eq!(psd.band_max_root(1.1, 1.4), None);
        assert_eq!(psd.band_max_root(2.0, 1.0), None);
        // DC excluded: (4 + 9 + 1 + 16) * 0.5 = 15.
        assert_eq!(psd.band_rms(0.0, 2.0), 15f64.sqrt());
        // Inclusive bounds.
        assert_eq!(psd.band_rms(0.5, 1.0), (6.5f64).sqrt());
        assert_eq!(psd.band_rms(1.1, 1.4), 0.0);
    }

    #[test]
    fn errors_name_the_offending_field() {
        let msg = |cfg: WelchConfig| Welch::new(cfg).unwrap_err().to_string();
        for fs in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let m = msg(WelchConfig::new(fs, 8, 4));
            assert!(m.contains("fs") && m.contains(&format!("{fs}")), "{m}");
        }
        for nperseg in [0, 1] {
            let m = msg(WelchConfig::new(1.0, nperseg, 0));
            assert!(
                m.contains("nperseg") && m.contains(&nperseg.to_string()),
                "{m}"
            );
        }
        let m = msg(WelchConfig::new(1.0, 8, 8));
        assert!(m.contains("noverlap") && m.contains("(8)"), "{m}");
        assert!(matches!(
            WelchConfig::new(1.0, 8, 9).validate(),
            Err(PsdError::NoverlapTooLarge {
                noverlap: 9,
                nperseg: 8
            })
        ));

        let cfg = WelchConfig::new(1.0, 8, 4);
        let e = welch(&[0.0; 5], &cfg).unwrap_err();
        assert!(matches!(e, PsdError::SeriesTooShort { len: 5, nperseg: 8 }));
        let m = e.to_string();
        assert!(
            m.contains('5') && m.contains("nperseg") && m.contains('8'),
            "{m}"
        );

        let mut x = vec![0.0; 20];
        x[13] = f64::NAN;
        x[17] = f64::INFINITY;
        let e = welch(&x, &cfg).unwrap_err();
        assert!(matches!(e, PsdError::NonFiniteSample { index: 13, .. }));
        let m = e.to_string();
        assert!(m.contains("13") && m.contains("NaN"), "{m}");
        // Non-finite trailing samples (that a segment would not use) are
        // still rejected.
        let mut x = vec![0.0; 11];
        x[10] = f64::NEG_INFINITY;
        let m = welch(&x, &cfg).unwrap_err().to_string();
        assert!(m.contains("x[10]") && m.contains("-inf"), "{m}");
    }

    #[test]
    fn config_round_trips_through_serde() {
        let cfg = WelchConfig::new(10.0, 1024, 512);
        let json = serde_json::to_string(&cfg).unwrap();
        assert_eq!(json, r#"{"fs":10.0,"nperseg":1024,"noverlap":512}"#);
        let back: WelchConfig = serde_json::from_str(&json).unwrap();
        assert_eq!(back, cfg);
        assert_eq!(cfg.df(), 10.0 / 1024.0);
        assert_eq!(cfg.segment_count(1023), 0);
        assert_eq!(cfg.segment_count(1024), 1);
        assert_eq!(cfg.segment_count(512 * 11), 10);
    }
}
