//! Probabilistic WCET *estimate* by extreme value theory (block maxima, Gumbel).
//!
//! The execution-time samples are cut into consecutive blocks of `b` releases; the block maxima
//! are fitted with a Gumbel distribution `G(x) = exp(-exp(-(x - mu) / beta))` by probability-
//! weighted moments (Hosking, Wallis & Wood 1985): with the sorted maxima, `b0` their mean and
//! `b1 = mean((i - 1)/(m - 1) x_(i))`, the second L-moment is `l2 = 2 b1 - b0`, and
//! `beta = l2 / ln 2`, `mu = b0 - gamma beta` (gamma = Euler's constant). PWM is closed-form,
//! always defined, and less biased than MLE on the few hundred maxima a run gives.
//!
//! Goodness of fit, both on the maxima against the fitted G: the Kolmogorov-Smirnov distance
//! with its asymptotic p-value (approximate: the parameters were estimated from the same data,
//! which makes it conservative, i.e. it rejects less often than it should), and the
//! Anderson-Darling statistic modified for estimated Gumbel parameters, `A*^2 = A^2 (1 +
//! 0.2/sqrt(m))`, against Stephens' 5 % critical value 0.757. AD weighs the tails, which is
//! where a pWCET lives; a rejection means the estimate should not be used.
//!
//! The pWCET at exceedance probability `p` per release: a block maximum exceeds `x` with
//! probability `1 - (1 - p)^b`, so `x_p = mu - beta ln(-b ln(1 - p))`. This is a statistical
//! extrapolation valid only if the samples are independent and identically distributed and
//! the run covered the conditions of interest: it is an estimate, not a bound.

/// Euler-Mascheroni constant.
const EULER_GAMMA: f64 = 0.577_215_664_901_532_9;
/// Stephens' 5 % critical value of the modified A^2 for the Gumbel with estimated parameters.
pub const AD_CRITICAL_5PCT: f64 = 0.757;
/// Fewest block maxima accepted for a fit.
pub const MIN_BLOCKS: usize = 10;
/// The exceedance probabilities reported.
pub const EXCEEDANCE: [f64; 7] = [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9];

/// A fitted Gumbel distribution.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Gumbel {
    /// Location mu.
    pub location: f64,
    /// Scale beta (> 0).
    pub scale: f64,
}

impl Gumbel {
    /// CDF.
    pub fn cdf(&self, x: f64) -> f64 {
        (-(-(x - self.location) / self.scale).exp()).exp()
    }

    /// Quantile for probability `q` in (0, 1).
    pub fn quantile(&self, q: f64) -> f64 {
        self.location - self.scale * (-q.ln()).ln()
    }

    /// Fit by probability-weighted moments; `None` for fewer than 2 values or no spread.
    pub fn fit_pwm(x: &[f64]) -> Option<Self> {
        let m = x.len();
        if m < 2 {
            return None;
        }
        let mut s = x.to_vec();
        s.sort_by(f64::total_cmp);
        let b0 = s.iter().sum::<f64>() / m as f64;
        let b1 = s
            .iter()
            .enumerate()
            .map(|(i, v)| i as f64 / (m - 1) as f64 * v)
            .sum::<f64>()
            / m as f64;
        let scale = (2.0 * b1 - b0) / 2f64.ln();
        (scale > 0.0 && scale.is_finite()).then_some(Self {
            location: b0 - EULER_GAMMA * scale,
            scale,
        })
    }
}

/// Kolmogorov-Smirnov distance between the empirical CDF of `x` and `g`.
pub fn ks_statistic(x: &[f64], g: &Gumbel) -> f64 {
    let mut s = x.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len() as f64;
    s.iter()
        .enumerate()
        .map(|(i, &v)| {
            let f = g.cdf(v);
            (f - i as f64 / n).max((i + 1) as f64 / n - f)
        })
        .fold(0.0, f64::max)
}

/// Asymptotic p-value of a KS distance `d` on `n` points (Kolmogorov's series, with
/// Stephens' small-sample factor `sqrt(n) + 0.12 + 0.11/sqrt(n)`).
pub fn ks_p_value(d: f64, n: usize) -> f64 {
    let sn = (n as f64).sqrt();
    let lambda = (sn + 0.12 + 0.11 / sn) * d;
    if lambda < 0.2 {
        return 1.0;
    }
    let mut q = 0.0;
    for k in 1..=100 {
        let k = k as f64;
        let term = (-2.0 * k * k * lambda * lambda).exp();
        q += if k as u64 % 2 == 1 { term } else { -term };
        if term < 1e-16 {
            break;
        }
    }
    (2.0 * q).clamp(0.0, 1.0)
}

/// Anderson-Darling `A*^2 = A^2 (1 + 0.2 / sqrt(n))` of `x` against `g`.
pub fn anderson_darling(x: &[f64], g: &Gumbel) -> f64 {
    let mut s = x.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    let nf = n as f64;
    let clamp = |f: f64| f.clamp(1e-300, 1.0 - 1e-16);
    let sum: f64 = (0..n)
        .map(|i| {
            let lo = clamp(g.cdf(s[i]));
            let hi = clamp(g.cdf(s[n - 1 - i]));
            (2 * i + 1) as f64 * (lo.ln() + (1.0 - hi).ln())
        })
        .sum();
    let a2 = -nf - sum / nf;
    a2 * (1.0 + 0.2 / nf.sqrt())
}

/// Why no estimate could be made.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error, serde::Serialize)]
#[non_exhaustive]
pub enum PwcetError {
    /// Too few samples for `MIN_BLOCKS` blocks.
    #[error("{samples} samples give {blocks} blocks of {block}: at least {MIN_BLOCKS} needed")]
    TooFewBlocks {
        /// Samples available.
        samples: usize,
        /// Block size.
        block: usize,
        /// Blocks formed.
        blocks: usize,
    },
    /// The block maxima have no spread (e.g. simulated time).
    #[error("block maxima have no spread: no Gumbel fit")]
    Degenerate,
}

/// One pWCET value.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PwcetPoint {
    /// Exceedance probability per release.
    pub exceedance: f64,
    /// Execution time estimated to be exceeded with that probability, ns.
    pub ns: f64,
}

/// A pWCET estimate with its fit and goodness of fit.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PwcetEstimate {
    /// Always "estimate (EVT block maxima, Gumbel by PWM)": not a bound.
    pub kind: String,
    /// Releases per block.
    pub block: usize,
    /// Block maxima fitted.
    pub blocks: usize,
    /// The fit to the block maxima, ns.
    pub fit: Gumbel,
    /// KS distance.
    pub ks_d: f64,
    /// KS asymptotic p-value (approximate: parameters estimated).
    pub ks_p: f64,
    /// Modified Anderson-Darling A*^2.
    pub ad_a2: f64,
    /// Stephens' 5 % critical value for A*^2.
    pub ad_critical_5pct: f64,
    /// `ad_a2 > ad_critical_5pct`: the Gumbel is rejected at 5 %.
    pub rejected_5pct: bool,
    /// Largest observed sample, ns.
    pub observed_max: f64,
    /// pWCET at each of [`EXCEEDANCE`].
    pub points: Vec<PwcetPoint>,
}

/// Estimates the pWCET of `samples` (ns) with blocks of `block` releases.
pub fn estimate(samples: &[u64], block: usize) -> Result<PwcetEstimate, PwcetError> {
    let block = block.max(1);
    let blocks = samples.len() / block;
    if blocks < MIN_BLOCKS {
        return Err(PwcetError::TooFewBlocks {
            samples: samples.len(),
            block,
            blocks,
        });
    }
    let maxima: Vec<f64> = samples
        .chunks_exact(block)
        .map(|c| *c.iter().max().expect("non-empty block") as f64)
        .collect();
    let fit = Gumbel::fit_pwm(&maxima).ok_or(PwcetError::Degenerate)?;
    let ks_d = ks_statistic(&maxima, &fit);
    let ad_a2 = anderson_darling(&maxima, &fit);
    let points = EXCEEDANCE
        .iter()
        .map(|&p| PwcetPoint {
            exceedance: p,
            ns: fit.location - fit.scale * (-(block as f64) * (-p).ln_1p()).ln(),
        })
        .collect();
    Ok(PwcetEstimate {
        kind: "estimate (EVT block maxima, Gumbel by PWM)".into(),
        block,
        blocks,
        fit,
        ks_d,
        ks_p: ks_p_value(ks_d, blocks),
        ad_a2,
        ad_critical_5pct: AD_CRITICAL_5PCT,
        rejected_5pct: ad_a2 > AD_CRITICAL_5PCT,
        observed_max: samples.iter().copied().max().unwrap_or(0) as f64,
        points,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Inverse-CDF Gumbel samples.
    fn gumbel(seed: u64, n: usize, mu: f64, beta: f64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let u: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
                mu - beta * (-u.ln()).ln()
            })
            .collect()
    }

    // Tolerances: the PWM estimators of the Gumbel have asymptotic standard deviations
    // sd(mu) = 1.055 beta / sqrt(m) and sd(beta) = 0.897 beta / sqrt(m) (Hosking, Wallis & Wood
    // 1985: variances 1.1128 and 0.8046 beta^2 / m; `pwm_spread_matches_theory` checks these
    // numbers by simulation). Each test allows 4 standard deviations: a correct estimator
    // fails it with probability < 1e-4, and the seeds are fixed, so the tests are not flaky.

    #[test]
    fn pwm_fit_recovers_location_and_scale() {
        let (mu, beta, m) = (1000.0, 50.0, 4000);
        let g = Gumbel::fit_pwm(&gumbel(1, m, mu, beta)).unwrap();
        let sm = (m as f64).sqrt();
        assert!((g.location - mu).abs() < 4.0 * 1.055 * beta / sm, "{g:?}");
        assert!((g.scale - beta).abs() < 4.0 * 0.897 * beta / sm, "{g:?}");
    }

    #[test]
    fn block_maxima_of_gumbel_samples_are_gumbel_shifted_by_beta_ln_b() {
        // Max-stability: the maximum of b iid Gumbel(mu, beta) is Gumbel(mu + beta ln b, beta).
        let (mu, beta, b, m) = (10_000.0, 200.0, 20usize, 1000usize);
        let raw: Vec<u64> = gumbel(2, b * m, mu, beta)
            .iter()
            .map(|x| x.round() as u64)
            .collect();
        let e = estimate(&raw, b).unwrap();
        let sm = (m as f64).sqrt();
        let mu_b = mu + beta * (b as f64).ln();
        assert_eq!(e.blocks, m);
        assert!(
            (e.fit.location - mu_b).abs() < 4.0 * 1.055 * beta / sm,
            "{:?}",
            e.fit
        );
        assert!(
            (e.fit.scale - beta).abs() < 4.0 * 0.897 * beta / sm,
            "{:?}",
            e.fit
        );
        assert!(!e.rejected_5pct, "A*^2 = {}", e.ad_a2);
        assert!(e.ks_p > 0.05, "KS p = {}", e.ks_p);
        // pWCET per release at p: the true value is mu - beta ln(-ln(1 - p)); the estimate
        // is within 2 % of it at 1e-9 (39 beta above mu), and the points increase.
        let truth = mu - beta * (-(-1e-9f64).ln_1p()).ln();
        let at = e.points.last().unwrap().ns;
        assert!((at - truth).abs() < 0.02 * truth, "{at} vs {truth}");
        assert!(e.points.windows(2).all(|w| w[1].ns > w[0].ns));
        assert!(e.kind.starts_with("estimate"));
    }

    #[test]
    fn anderson_darling_rejects_a_bimodal_sample() {
        let mut x = gumbel(3, 500, 100.0, 1.0);
        x.extend(gumbel(4, 500, 150.0, 1.0));
        let g = Gumbel::fit_pwm(&x).unwrap();
        assert!(anderson_darling(&x, &g) > AD_CRITICAL_5PCT);
    }

    #[test]
    fn ks_p_value_known_points() {
        // lambda = 1.358 is the 5 % point of Kolmogorov's distribution; 1.628 the 1 % point.
        let n = 1_000_000;
        let d = |l: f64| l / (n as f64).sqrt();
        assert!((ks_p_value(d(1.358), n) - 0.05).abs() < 0.002);
        assert!((ks_p_value(d(1.628), n) - 0.01).abs() < 0.001);
        assert_eq!(ks_p_value(0.0, n), 1.0);
    }

    #[test]
    fn too_few_or_flat_samples_are_refused() {
        assert_eq!(
            estimate(&[1; 50], 10),
            Err(PwcetError::TooFewBlocks {
                samples: 50,
                block: 10,
                blocks: 5
            })
        );
        assert_eq!(estimate(&[7; 1000], 10), Err(PwcetError::Degenerate));
    }

    #[test]
    fn pwm_spread_matches_theory() {
        // 400 fits of m = 200 maxima: the observed standard deviations of the estimators are
        // within 15 % of the asymptotic values used for the tolerances above.
        let (mu, beta, m, reps) = (0.0, 1.0, 200usize, 400u64);
        let fits: Vec<Gumbel> = (0..reps)
            .map(|s| Gumbel::fit_pwm(&gumbel(100 + s, m, mu, beta)).unwrap())
            .collect();
        let sd = |f: &dyn Fn(&Gumbel) -> f64, truth: f64| {
            (fits.iter().map(|g| (f(g) - truth).powi(2)).sum::<f64>() / reps as f64).sqrt()
        };
        let sm = (m as f64).sqrt();
        let sd_mu = sd(&|g| g.location, mu) * sm;
        let sd_beta = sd(&|g| g.scale, beta) * sm;
        eprintln!("sd(mu) sqrt(m)/beta = {sd_mu:.3}, sd(beta) sqrt(m)/beta = {sd_beta:.3}");
        assert!((sd_mu / 1.055 - 1.0).abs() < 0.15, "{sd_mu}");
        assert!((sd_beta / 0.897 - 1.0).abs() < 0.15, "{sd_beta}");
    }
}
