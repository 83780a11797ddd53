//! The pass rate's exact (Clopper-Pearson) confidence interval, from the regularized
//! incomplete beta function and its inverse.
//!
//! `I_x(a, b)` is evaluated by its continued fraction (modified Lentz's method), on the side
//! of `x = (a + 1) / (a + b + 2)` where it converges fast, with the symmetry
//! `I_x(a, b) = 1 - I_{1-x}(b, a)` on the other. The quantile is found by bisection, which
//! cannot fail on a monotone function and reaches the double-precision grid in at most 200
//! halvings. Only `libm` is used (pure Rust), so the numbers are the same on every machine.

/// ln B(a, b).
fn ln_beta(a: f64, b: f64) -> f64 {
    libm::lgamma(a) + libm::lgamma(b) - libm::lgamma(a + b)
}

/// Keeps a Lentz denominator away from zero.
fn nonzero(v: f64) -> f64 {
    const TINY: f64 = 1e-300;
    if v.abs() < TINY {
        TINY
    } else {
        v
    }
}

/// The continued fraction of `I_x(a, b)` (without its prefactor), converging fast for
/// `x < (a + 1) / (a + b + 2)`.
fn beta_fraction(a: f64, b: f64, x: f64) -> f64 {
    const EPS: f64 = 1e-16;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 / nonzero(1.0 - qab * x / qap);
    let mut h = d;
    for m in 1..=10_000 {
        let m = f64::from(m);
        let m2 = 2.0 * m;
        // Even step of the fraction.
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 / nonzero(1.0 + aa * d);
        c = nonzero(1.0 + aa / c);
        h *= d * c;
        // Odd step.
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 / nonzero(1.0 + aa * d);
        c = nonzero(1.0 + aa / c);
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < EPS {
            break;
        }
    }
    h
}

/// The regularized incomplete beta function `I_x(a, b)` for `a, b > 0`, `x` in [0, 1]
/// (clamped); NaN for non-positive or non-finite `a`, `b`.
pub fn inc_beta(a: f64, b: f64, x: f64) -> f64 {
    if !(a > 0.0 && b > 0.0 && a.is_finite() && b.is_finite()) || x.is_nan() {
        return f64::NAN;
    }
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let front = libm::exp(a * libm::log(x) + b * libm::log1p(-x) - ln_beta(a, b));
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_fraction(a, b, x) / a
    } else {
        1.0 - front * beta_fraction(b, a, 1.0 - x) / b
    }
}

/// The `p`-quantile of the Beta(a, b) distribution: the `x` with `I_x(a, b) = p`.
pub fn beta_quantile(p: f64, a: f64, b: f64) -> f64 {
    if p <= 0.0 {
        return 0.0;
    }
    if p >= 1.0 {
        return 1.0;
    }
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if inc_beta(a, b, mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The exact two-sided `confidence` (e.g. 0.95) Clopper-Pearson interval of a binomial
/// proportion with `k` successes in `n` trials; `(0, 1)` for `n = 0`.
pub fn clopper_pearson(k: u64, n: u64, confidence: f64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let k = k.min(n);
    let alpha = 1.0 - confidence;
    let (kf, nf) = (k as f64, n as f64);
    let lo = if k == 0 {
        0.0
    } else {
        beta_quantile(alpha / 2.0, kf, nf - kf + 1.0)
    };
    let hi = if k == n {
        1.0
    } else {
        beta_quantile(1.0 - alpha / 2.0, kf + 1.0, nf - kf)
    };
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    /// Integer parameters have a closed form: I_x(a, b) = P(Binomial(a + b - 1, x) >= a).
    fn binomial_tail(a: u64, b: u64, x: f64) -> f64 {
        let n = a + b - 1;
        let mut s = 0.0;
        for j in a..=n {
            let mut c = 1.0;
            for i in 0..j {
                c = c * (n - i) as f64 / (i + 1) as f64;
            }
            s += c * x.powi(j as i32) * (1.0 - x).powi((n - j) as i32);
        }
        s
    }

    #[test]
    fn incomplete_beta_matches_known_values() {
        // I_0.5(2, 3) = 11/16.
        assert!(close(inc_beta(2.0, 3.0, 0.5), 0.6875, 1e-14));
        // I_x(1, 1) = x; I_x(a, 1) = x^a; I_x(1, b) = 1 - (1 - x)^b.
        assert!(close(inc_beta(1.0, 1.0, 0.3), 0.3, 1e-15));
        assert!(close(inc_beta(3.5, 1.0, 0.7), 0.7f64.powf(3.5), 1e-14));
        assert!(close(inc_beta(1.0, 4.0, 0.2), 1.0 - 0.8f64.powi(4), 1e-14));
        // I_0.5(a, a) = 1/2 by symmetry.
        assert!(close(inc_beta(7.3, 7.3, 0.5), 0.5, 1e-13));
        for (a, b, x) in [(5, 96, 0.02), (95, 6, 0.9), (30, 40, 0.45), (1, 100, 0.01)] {
            let want = binomial_tail(a, b, x);
            let got = inc_beta(a as f64, b as f64, x);
            assert!(
                close(got, want, 1e-12),
                "I_{x}({a},{b}) = {got}, want {want}"
            );
        }
        assert!(inc_beta(0.0, 1.0, 0.5).is_nan());
        assert_eq!(inc_beta(2.0, 2.0, -1.0), 0.0);
        assert_eq!(inc_beta(2.0, 2.0, 2.0), 1.0);
    }

    #[test]
    fn quantile_inverts_the_incomplete_beta() {
        for (p, a, b) in [
            (0.025, 95.0, 6.0),
            (0.975, 96.0, 5.0),
            (0.5, 2.0, 3.0),
            (1e-6, 1.0, 50.0),
        ] {
            let x = beta_quantile(p, a, b);
            assert!(
                close(inc_beta(a, b, x), p, 1e-12),
                "p {p} a {a} b {b}: x {x}"
            );
        }
    }

    #[test]
    fn clopper_pearson_matches_known_intervals() {
        // 95 of 100: 0.8871651 .. 0.9835681 (checked with an exact rational binomial sum:
        // P(X >= 95 | p = lo) = P(X <= 95 | p = hi) = 0.025).
        let (lo, hi) = clopper_pearson(95, 100, 0.95);
        assert!(
            close(lo, 0.887_165_1, 1e-7) && close(hi, 0.983_568_1, 1e-7),
            "{lo} {hi}"
        );
        assert!(close(binomial_tail(95, 6, lo), 0.025, 1e-12));
        assert!(close(1.0 - binomial_tail(96, 5, hi), 0.025, 1e-12));
        // All pass, none pass: (alpha/2)^(1/n) closed forms.
        let (lo, hi) = clopper_pearson(10, 10, 0.95);
        assert!(close(lo, 0.025f64.powf(0.1), 1e-12) && hi == 1.0, "{lo}");
        let (lo, hi) = clopper_pearson(0, 20, 0.95);
        assert!(
            lo == 0.0 && close(hi, 1.0 - 0.025f64.powf(0.05), 1e-12),
            "{hi}"
        );
        // 5 of 10: 0.187086 .. 0.812914 (symmetric).
        let (lo, hi) = clopper_pearson(5, 10, 0.95);
        assert!(
            close(lo, 0.187_086_3, 1e-6) && close(lo + hi, 1.0, 1e-12),
            "{lo} {hi}"
        );
        assert_eq!(clopper_pearson(0, 0, 0.95), (0.0, 1.0));
    }
}
