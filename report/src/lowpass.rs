//! Band RMS of a whole series by a brick-wall low-pass: the TABLE 1 F0 RMS (f <= 5 mHz, mean
//! included).
//!
//! A Welch estimate cannot measure F0's RMS: its segments (3277 s by default) are shorter than
//! the orbit (about 5370 s), so the orbital line lies below its first bin, the per-segment mean
//! removal takes most of it away and the Hann window spreads the rest into DC, which the band
//! sum leaves out. The F0 RMS is therefore computed directly over the whole analysed span:
//!
//! * one real FFT `X_k` of the `N` samples, no window, no detrend;
//! * `rms^2 = (|X_0|^2 + 2 sum_{0 < f_k <= f_hi, k < N/2} |X_k|^2 + [|X_{N/2}|^2]) / N^2`, with
//!   `f_k = k fs / N`; the Nyquist term (even `N` only) is counted once, and only if
//!   `fs / 2 <= f_hi`.
//!
//! By Parseval this is exactly the mean square of the series passed through an ideal low-pass
//! whose response is 1 on the DFT bins `f_k <= f_hi` and 0 elsewhere, the series being taken as
//! one period of a periodic signal. `|X_0|^2 / N^2` is the squared mean, so a constant offset
//! (such as a bias left in `a`) counts, as F0 (which contains DC) requires. The price of not
//! windowing is the leakage of the rectangular span: a line between bins spreads with side
//! lobes falling as `1/k`, and the jump from the last sample back to the first acts as a step;
//! both move power across the band edge only in proportion to `1 / (bins between the content
//! and the edge)`, a few 1e-4 of a line's power for the orbital line of a run of a day (0.19 mHz
//! against a 5 mHz edge, 400 bins apart).
//!
//! Cost: one FFT of length `N` per series (any `N`: `realfft` handles every length in
//! `O(N log N)`), with the plan and buffers kept for series of the same length.

use std::sync::Arc;

use realfft::num_complex::Complex;
use realfft::{RealFftPlanner, RealToComplex};

use super::psd::PsdError;

/// What [`LowPassRms`] computes, for `summary.json` and `report.md`.
pub const METHOD: &str =
    "brick-wall low-pass of the whole analysed span: one real FFT, no window, no detrend; \
rms^2 = (|X_0|^2 + 2 sum_{0 < f_k <= f_hi} |X_k|^2) / N^2 (mean included; a Nyquist bin once)";

/// A planned brick-wall band-RMS estimator for series of one length.
pub struct LowPassRms {
    fs: f64,
    fft: Arc<dyn RealToComplex<f64>>,
    input: Vec<f64>,
    spectrum: Vec<Complex<f64>>,
    scratch: Vec<Complex<f64>>,
}

impl std::fmt::Debug for LowPassRms {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LowPassRms")
            .field("fs", &self.fs)
            .field("len", &self.input.len())
            .finish_non_exhaustive()
    }
}

impl LowPassRms {
    /// Plan for series of `len` samples at `fs` Hz.
    ///
    /// # Errors
    ///
    /// [`PsdError::InvalidFs`] for a non-finite or non-positive `fs`,
    /// [`PsdError::SeriesTooShort`] for `len == 0`.
    pub fn new(fs: f64, len: usize) -> Result<Self, PsdError> {
        if !(fs.is_finite() && fs > 0.0) {
            return Err(PsdError::InvalidFs { fs });
        }
        if len == 0 {
            return Err(PsdError::SeriesTooShort { len, nperseg: 1 });
        }
        let fft = RealFftPlanner::<f64>::new().plan_fft_forward(len);
        Ok(Self {
            fs,
            input: fft.make_input_vec(),
            spectrum: fft.make_output_vec(),
            scratch: fft.make_scratch_vec(),
            fft,
        })
    }

    /// Series length this estimator was planned for.
    pub fn len(&self) -> usize {
        self.input.len()
    }

    /// Always false: a plan has at least one sample.
    pub fn is_empty(&self) -> bool {
        self.input.is_empty()
    }

    /// Frequency resolution `fs / N`, Hz.
    pub fn df(&self) -> f64 {
        self.fs / self.len() as f64
    }

    /// Index of the highest bin with `f_k <= f_hi` (0 if only DC; negative `f_hi` also gives
    /// 0, the mean always being part of the band). A bin within 1e-9 of a bin width of the
    /// edge counts as inside: the edge is inclusive, and `f_hi / df` for a round `f_hi` (5 mHz
    /// over a span of a whole number of 200 s, e.g. 828000 samples at 10 Hz) lands exactly on
    /// an integer that rounding must not push either way.
    pub fn last_bin(&self, f_hi: f64) -> usize {
        let k = (f_hi / self.df() + 1e-9).floor();
        if k > 0.0 {
            (k as usize).min(self.len() / 2)
        } else {
            0
        }
    }

    /// RMS of `x` over `0 <= f <= f_hi`, mean included; see the [module documentation](self).
    ///
    /// # Errors
    ///
    /// [`PsdError::LengthMismatch`] if `x.len()` is not the planned length,
    /// [`PsdError::NonFiniteSample`] for the first NaN or infinite sample.
    pub fn rms(&mut self, x: &[f64], f_hi: f64) -> Result<f64, PsdError> {
        let n = self.len();
        if x.len() != n {
            return Err(PsdError::LengthMismatch {
                len: x.len(),
                planned: n,
            });
        }
        if let Some((index, &value)) = x.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(PsdError::NonFiniteSample { index, value });
        }
        // The transform uses its input as scratch, so copy the series in each time.
        self.input.copy_from_slice(x);
        self.fft
            .process_with_scratch(&mut self.input, &mut self.spectrum, &mut self.scratch)
            .map_err(|e| PsdError::Fft {
                reason: e.to_string(),
            })?;
        let last = self.last_bin(f_hi);
        let mut sum = self.spectrum[0].norm_sqr();
        for (k, c) in self.spectrum.iter().enumerate().take(last + 1).skip(1) {
            // Every bin but DC and (even N) Nyquist stands for itself and its mirror image.
            let mirrored = !(n.is_multiple_of(2) && k == n / 2);
            sum += if mirrored { 2.0 } else { 1.0 } * c.norm_sqr();
        }
        let nf = n as f64;
        Ok((sum / (nf * nf)).sqrt())
    }
}

/// One-shot band RMS of `x` over `0 <= f <= f_hi` (see [`LowPassRms`]).
///
/// # Errors
///
/// As [`LowPassRms::new`] and [`LowPassRms::rms`].
pub fn lowpass_rms(x: &[f64], fs: f64, f_hi: f64) -> Result<f64, PsdError> {
    LowPassRms::new(fs, x.len())?.rms(x, f_hi)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::psd::{welch, WelchConfig};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::PI;

    fn gaussian(rng: &mut ChaCha8Rng, len: usize, sigma: f64) -> Vec<f64> {
        (0..len)
            .map(|_| {
                let u1: f64 = 1.0 - rng.random::<f64>();
                let u2: f64 = rng.random::<f64>();
                sigma * (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
            })
            .collect()
    }

    /// Independent transcription of the definition: a direct DFT of the in-band bins only
    /// (O(N K), no FFT library), the twiddles from a table indexed by the exact integer phase
    /// `k i mod N`.
    fn direct_band_ms(x: &[f64], fs: f64, f_hi: f64) -> f64 {
        let n = x.len();
        let table: Vec<(f64, f64)> = (0..n)
            .map(|j| {
                let ph = -2.0 * PI * j as f64 / n as f64;
                (ph.cos(), ph.sin())
            })
            .collect();
        let mut ms = 0.0;
        let mut k = 0;
        while k <= n / 2 && k as f64 * fs / n as f64 <= f_hi * (1.0 + 1e-12) {
            let (mut re, mut im) = (0.0, 0.0);
            let mut j = 0;
            for &v in x {
                let (c, s) = table[j];
                re += v * c;
                im += v * s;
                j += k;
                if j >= n {
                    j -= n;
                }
            }
            let w = if k == 0 || (n.is_multiple_of(2) && k == n / 2) {
                1.0
            } else {
                2.0
            };
            ms += w * (re * re + im * im) / (n * n) as f64;
            k += 1;
        }
        ms
    }

    #[test]
    fn matches_a_direct_dft_for_every_length_kind_and_edge() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        // Even, odd and prime lengths; edges below the first bin, between bins, on a bin, at and
        // beyond Nyquist (even N: the Nyquist bin once; odd N: no Nyquist bin).
        for &n in &[64usize, 63, 97, 1000] {
            let x: Vec<f64> = gaussian(&mut rng, n, 1.0).iter().map(|v| v + 0.7).collect();
            let fs = 10.0;
            let df = fs / n as f64;
            for f_hi in [0.0, 0.3 * df, 3.5 * df, 7.0 * df, fs / 2.0, fs] {
                let ours = lowpass_rms(&x, fs, f_hi).unwrap();
                let want = direct_band_ms(&x, fs, f_hi).sqrt();
                assert!(
                    (ours - want).abs() <= 1e-12 * want,
                    "n={n} f_hi={f_hi}: {ours} vs {want}"
                );
            }
            // The whole band is the plain RMS (Parseval), mean included.
            let rms = (x.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
            let all = lowpass_rms(&x, fs, fs / 2.0).unwrap();
            assert!((all - rms).abs() <= 1e-12 * rms, "n={n}: {all} vs {rms}");
            // DC only is the mean's magnitude.
            let mean = x.iter().sum::<f64>() / n as f64;
            let dc = lowpass_rms(&x, fs, 0.0).unwrap();
            assert!((dc - mean.abs()).abs() <= 1e-12 * mean.abs(), "n={n}");
        }
    }

    #[test]
    fn an_edge_landing_on_a_bin_is_inclusive() {
        // 828000 samples at 10 Hz (the analysed span of a day's run): 5 mHz is bin 414 exactly.
        let p = LowPassRms::new(10.0, 828_000).unwrap();
        assert_eq!(p.last_bin(0.005), 414);
        assert_eq!(p.last_bin(0.005 - 0.5 * p.df()), 413);
        assert_eq!(p.last_bin(-1.0), 0);
        assert_eq!(p.last_bin(1e9), 414_000);
    }

    /// The F0 RMS of mean + orbital line + white noise + a line above 5 mHz, against its
    /// analytic value and an independent direct DFT; and the old Welch-bin method, which
    /// under-reads it.
    #[test]
    fn orbital_line_is_measured_where_the_welch_bins_miss_it() {
        let fs = 10.0;
        let f_orb = 1.0 / 5370.0;
        // 15 orbits exactly: every orbital-line term is bin-centred (bin 15), so its sample mean
        // is 0 and its sample mean square A^2/2 to rounding, and the deterministic part of the
        // expectation below is exact rather than asymptotic.
        let n = 15 * 53_700;
        let (mean, amp, phase, sigma) = (2.0, 3.0, 0.4, 2.0);
        // The out-of-band line: 12.3 mHz, between bins (990.765 cycles over the span) so that
        // it leaks; it carries B^2/2 = 8, as much as the wanted band, and must stay out.
        let (b_amp, f_b) = (4.0, 0.0123);
        let noise = gaussian(&mut ChaCha8Rng::seed_from_u64(5370), n, sigma);
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 / fs;
                mean + amp * (2.0 * PI * f_orb * t + phase).sin()
                    + b_amp * (2.0 * PI * f_b * t).cos()
                    + noise[i]
            })
            .collect();

        let ours = lowpass_rms(&x, fs, 0.005).unwrap();

        // Expectation: mean^2 + A^2/2 + the white noise's in-band share. With K = 402 positive
        // bins in band (5 mHz x 80550 s = 402.75), the in-band white mean square is
        // sigma^2 (2K + 1) / N (DC once, every other bin with its mirror).
        let k = 402.0;
        assert_eq!(LowPassRms::new(fs, n).unwrap().last_bin(0.005), 402);
        let nf = n as f64;
        let expect_ms = mean * mean + amp * amp / 2.0 + sigma * sigma * (2.0 * k + 1.0) / nf;
        // Scatter of the estimate (Gaussian noise W_k, E|W_k|^2 = N sigma^2, independent bins):
        // the cross terms with the mean (2 mean W_0 / N) and with the line (4 Re(S W*) / N^2,
        // |S| = N A / 2) have variances 4 mean^2 sigma^2 / N and 2 A^2 sigma^2 / N; the noise's
        // own power terms add (2 + 4K) sigma^4 / N^2. Their sum is sd = 0.013 here, 0.15 % of
        // the mean square of 8.5.
        let var = (4.0 * mean * mean * sigma * sigma + 2.0 * amp * amp * sigma * sigma) / nf
            + (2.0 + 4.0 * k) * sigma.powi(4) / (nf * nf);
        // The 12.3 mHz line leaks into the band through the span's rectangular window: its DFT
        // is L_k = (B/2) (D(nu - k) + D(-nu - k)) with |D(d)| = |sin(pi d)| / |sin(pi d / N)|
        // and nu = 990.765 cycles over the span. It changes the band's mean square by at most
        // sum_k w_k (2 |M_k| |L_k| + |L_k|^2) / N^2, M being the in-band lines (the mean at
        // k = 0, |M_0| = N mean; the orbital line at k = 15, |M_15| = N A / 2), w_k = 1 at DC
        // and 2 elsewhere: 0.0093 here.
        let nu = f_b * nf / fs;
        let dirichlet = |d: f64| (PI * d).sin().abs() / (PI * d / nf).sin().abs();
        let leak: f64 = (0..=k as usize)
            .map(|j| {
                let l = b_amp / 2.0 * (dirichlet(nu - j as f64) + dirichlet(nu + j as f64));
                let (w, m) = match j {
                    0 => (1.0, nf * mean),
                    15 => (2.0, nf * amp / 2.0),
                    _ => (2.0, 0.0),
                };
                w * (2.0 * m * l + l * l) / (nf * nf)
            })
            .sum();
        // 5 sd (a 1-in-1.7-million miss for a Gaussian) plus the leakage bound: 0.074 in mean
        // square (this seed's draw is 0.7 sd off), 0.45 % in RMS; letting in the 8 of
        // out-of-band line power (or the 4 of white noise above 5 mHz) would be a 39 % (21 %)
        // error in RMS.
        let tol = 5.0 * var.sqrt() + leak;
        assert!(
            (ours * ours - expect_ms).abs() <= tol,
            "F0 mean square {}, expected {expect_ms} +- {tol}",
            ours * ours
        );

        // The same quantity by a direct DFT of the in-band bins, no FFT: equal to rounding
        // (sums of 805500 terms of size ~10 lose about 1e-13 relative).
        let direct = direct_band_ms(&x, fs, 0.005).sqrt();
        assert!(
            (ours - direct).abs() <= 1e-10 * direct,
            "FFT {ours} vs direct DFT {direct}"
        );

        // The old method: the mean plus the F0 bins of the 32768-sample Welch estimate. The
        // orbital line sits at 0.61 of its first bin: each 3277 s segment holds 0.61 of an
        // orbit, the per-segment mean removal takes a large part of the line away and the Hann
        // window puts part of the rest into DC, which the band sum excludes. It keeps well
        // under 80 % of the line's A^2/2 = 4.5 (measured: 34 %), so the F0 RMS reads low by
        // over 10 % (measured: 19.5 %), far beyond the 0.45 % tolerance above.
        let psd = welch(&x, &WelchConfig::new(fs, 32_768, 16_384)).unwrap();
        let span_mean = x.iter().sum::<f64>() / nf;
        let old = (span_mean * span_mean + psd.band_rms(f64::MIN_POSITIVE, 0.005).powi(2)).sqrt();
        let line_share = (old * old - span_mean * span_mean) / (amp * amp / 2.0);
        assert!(line_share < 0.8, "old method kept {line_share} of the line");
        assert!(
            old < 0.9 * ours,
            "old Welch-bin F0 RMS {old} vs direct {ours}"
        );
    }

    #[test]
    fn errors_are_reported() {
        assert!(matches!(
            LowPassRms::new(0.0, 8),
            Err(PsdError::InvalidFs { .. })
        ));
        assert!(matches!(
            LowPassRms::new(1.0, 0),
            Err(PsdError::SeriesTooShort { .. })
        ));
        let mut p = LowPassRms::new(1.0, 8).unwrap();
        assert!(matches!(
            p.rms(&[0.0; 7], 0.1),
            Err(PsdError::LengthMismatch { len: 7, planned: 8 })
        ));
        let mut x = [1.0; 8];
        x[3] = f64::NAN;
        assert!(matches!(
            p.rms(&x, 0.1),
            Err(PsdError::NonFiniteSample { index: 3, .. })
        ));
        // The plan is reusable and gives the same answer again.
        let y: Vec<f64> = (0..8).map(|i| i as f64).collect();
        assert_eq!(p.rms(&y, 0.3).unwrap(), p.rms(&y, 0.3).unwrap());
    }
}
