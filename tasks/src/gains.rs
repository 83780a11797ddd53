//! Gains from eigenvalue sets (paper section V.C) and the closed-loop matrices that verify them.
//!
//! Every loop here is a chain of integrators in `s = z - 1`: the closed-loop characteristic
//! polynomial is `s^n + c_1 s^(n-1) + ... + c_n`, where `c_k` are the elementary symmetric
//! polynomials of `lambda = 1 - gamma` (gamma the requested eigenvalues), so each gain follows by
//! matching coefficients. [`Gains::new`] then rebuilds each loop's closed-loop matrix from the
//! gains, computes its eigenvalues, and refuses any set outside the unit disk (the internal
//! stability condition of section V.C).

use nalgebra::SMatrix;

/// Which loop a set belongs to (for errors and reports).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Loop {
    /// ML1, linear axes (eq. 27-30).
    Ml1Linear,
    /// ML1, angular axes.
    Ml1Angular,
    /// ML2 attitude observer (eq. 31-33).
    Ml2,
    /// ML3 orbit observer.
    Ml3,
    /// Attitude control law (eq. 26).
    Attitude,
    /// ML2 during acquisition.
    AcquisitionMl2,
    /// Attitude law during acquisition.
    AcquisitionAttitude,
}

impl Loop {
    /// Scenario key of the loop's eigenvalue set.
    pub fn key(self) -> &'static str {
        match self {
            Loop::Ml1Linear => "dfac.ml1_linear_eigenvalues",
            Loop::Ml1Angular => "dfac.ml1_angular_eigenvalues",
            Loop::Ml2 => "dfac.ml2_eigenvalues",
            Loop::Ml3 => "dfac.ml3_eigenvalues",
            Loop::Attitude => "dfac.attitude_eigenvalues",
            Loop::AcquisitionMl2 => "dfac.acquisition.ml2_eigenvalues",
            Loop::AcquisitionAttitude => "dfac.acquisition.attitude_eigenvalues",
        }
    }
}

/// A refused eigenvalue set.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GainError {
    /// A requested eigenvalue is not real, finite and inside the open unit disk.
    #[error("{}: eigenvalue {value} must be finite, real and inside the unit disk (|z| < 1)", .which.key())]
    Requested {
        /// The loop.
        which: Loop,
        /// The value.
        value: f64,
    },
    /// The closed loop built from the gains has an eigenvalue on or outside the unit circle.
    #[error("{}: closed-loop eigenvalue modulus {modulus} >= 1 (unstable)", .which.key())]
    Unstable {
        /// The loop.
        which: Loop,
        /// Largest modulus found.
        modulus: f64,
    },
}

/// `[c_1, ..., c_N]` of `prod_k (s + lambda_k)`, `lambda_k = 1 - gamma_k`.
pub fn chain_poly<const N: usize>(gammas: &[f64; N]) -> [f64; N] {
    let mut c = [0.0; N];
    // Multiply out one root at a time: c holds coefficients of s^(k-1), s^(k-2), ...
    for (k, g) in gammas.iter().enumerate() {
        let lam = 1.0 - g;
        for j in (1..=k).rev() {
            c[j] += lam * c[j - 1];
        }
        c[0] += lam;
    }
    c
}

/// ML1 gains (l0, l1, l2) of one axis: `det = (s + 1 + l0) s^2 + l1 s + l2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ml1Gains {
    /// Gain of w0 (the white component).
    pub l0: f64,
    /// Gain of w1 (first drift).
    pub l1: f64,
    /// Gain of w2 (second drift).
    pub l2: f64,
}

impl Ml1Gains {
    /// From three eigenvalues.
    pub fn from_eigenvalues(g: &[f64; 3]) -> Self {
        let c = chain_poly(g);
        Self {
            l0: c[0] - 1.0,
            l1: c[1],
            l2: c[2],
        }
    }

    /// Closed-loop matrix of the noise estimator's error (A - L C, state x0, x1, x2).
    pub fn closed_loop(&self) -> SMatrix<f64, 3, 3> {
        SMatrix::<f64, 3, 3>::new(-self.l0, 1.0, 0.0, -self.l1, 1.0, 1.0, -self.l2, 0.0, 1.0)
    }
}

/// ML2 gains of one attitude axis: w0 = a0 e, w1 = a1 e, w2 = a2 e + b2 eta, with
/// eta = e / (z - (1 - beta)) (eq. 32; four non-zero gains and the pole 1 - beta).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ml2Gains {
    /// Gain of e into w0.
    pub a0: f64,
    /// Gain of e into w1.
    pub a1: f64,
    /// Gain of e into w2.
    pub a2: f64,
    /// Gain of eta into w2.
    pub b2: f64,
    /// 1 - open-loop eigenvalue of the dynamic ML.
    pub beta: f64,
}

impl Ml2Gains {
    /// From five eigenvalues and the frame period `t`: `det = s^5 + beta s^4 + T^2 (a0 s^3 +
    /// (a0 beta + a1) s^2 + (a1 beta + a2) s + (a2 beta + b2))`, solved top-down.
    pub fn from_eigenvalues(g: &[f64; 5], t: f64) -> Self {
        let c = chain_poly(g);
        let t2 = t * t;
        let beta = c[0];
        let a0 = c[1] / t2;
        let a1 = c[2] / t2 - a0 * beta;
        let a2 = c[3] / t2 - a1 * beta;
        let b2 = c[4] / t2 - a2 * beta;
        Self {
            a0,
            a1,
            a2,
            b2,
            beta,
        }
    }

    /// Error dynamics of (q, rate, x1, x2, eta).
    pub fn closed_loop(&self, t: f64) -> SMatrix<f64, 5, 5> {
        SMatrix::<f64, 5, 5>::from_row_slice(&[
            1.0,
            t,
            0.0,
            0.0,
            0.0, //
            -t * self.a0,
            1.0,
            t,
            0.0,
            0.0, //
            -self.a1,
            0.0,
            1.0,
            1.0,
            0.0, //
            -self.a2,
            0.0,
            0.0,
            1.0,
            -self.b2, //
            1.0,
            0.0,
            0.0,
            0.0,
            1.0 - self.beta,
        ])
    }
}

/// ML3 gains of one J2000 axis at the GPS period `T3`: w0 = l0r e_r + l0v e_v, w1 = l1r e_r,
/// w2 = l2r e_r.
///
/// The orbit is propagated continuously between fixes (acceleration x1 held over T3), so the
/// error recursion per fix is `M = P C`: correction `C` (v += T3 w0, x1 += x2 + w1,
/// x2 += w2) then exact propagation `P` (r += T3 v + T3^2/2 x1, v += T3 x1). Its
/// characteristic polynomial (derived symbolically) is, with `a = T3 l0v / 2`,
///
/// ```text
/// s^4 + (T3^2 (l0r + l1r/2) + T3 l0v) s^3 + T3^2 (l0r + 3 l1r/2 + l2r/2 - a l1r) s^2
///     + T3^2 (l1r + 3 l2r/2 - a (l1r + l2r)) s + T3^2 l2r (1 - a)
/// ```
///
/// linear in (l0r, l1r, l2r) for a given l0v, which a secant iteration on the s^3
/// coefficient finds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ml3Gains {
    /// Position error into w0.
    pub l0r: f64,
    /// Velocity error into w0.
    pub l0v: f64,
    /// Position error into w1.
    pub l1r: f64,
    /// Position error into w2.
    pub l2r: f64,
}

impl Ml3Gains {
    /// The three position gains that match c2..c4 for a given l0v.
    fn given_l0v(c: &[f64; 4], t3: f64, l0v: f64) -> Self {
        let t2 = t3 * t3;
        let a = t3 * l0v / 2.0;
        let l2r = c[3] / (t2 * (1.0 - a));
        let l1r = (c[2] / t2 - l2r * (1.5 - a)) / (1.0 - a);
        let l0r = c[1] / t2 - 1.5 * l1r - 0.5 * l2r + a * l1r;
        Self { l0r, l0v, l1r, l2r }
    }

    /// From four eigenvalues at period `t3` (secant iteration, fixed 60 steps at most).
    pub fn from_eigenvalues(g: &[f64; 4], t3: f64) -> Self {
        let c = chain_poly(g);
        let resid = |l0v: f64| {
            let s = Self::given_l0v(&c, t3, l0v);
            t3 * t3 * (s.l0r + 0.5 * s.l1r) + t3 * l0v - c[0]
        };
        let (mut x0, mut x1) = (c[0] / t3, 0.9 * c[0] / t3);
        let (mut f0, mut f1) = (resid(x0), resid(x1));
        for _ in 0..60 {
            if f1 == 0.0 || f1 == f0 {
                break;
            }
            let x2 = x1 - f1 * (x1 - x0) / (f1 - f0);
            (x0, f0) = (x1, f1);
            x1 = x2;
            f1 = resid(x1);
        }
        Self::given_l0v(&c, t3, x1)
    }

    /// Error recursion M = P C of (r, v, x1, x2) per fix.
    pub fn closed_loop(&self, t3: f64) -> SMatrix<f64, 4, 4> {
        let c = SMatrix::<f64, 4, 4>::from_row_slice(&[
            1.0,
            0.0,
            0.0,
            0.0, //
            -t3 * self.l0r,
            1.0 - t3 * self.l0v,
            0.0,
            0.0, //
            -self.l1r,
            0.0,
            1.0,
            1.0, //
            -self.l2r,
            0.0,
            0.0,
            1.0,
        ]);
        let p = SMatrix::<f64, 4, 4>::from_row_slice(&[
            1.0,
            t3,
            0.5 * t3 * t3,
            0.0, //
            0.0,
            1.0,
            t3,
            0.0, //
            0.0,
            0.0,
            1.0,
            0.0, //
            0.0,
            0.0,
            0.0,
            1.0,
        ]);
        p * c
    }
}

/// Attitude control gains of eq. 26: C_q = -K1 q - K2 dw - d_q.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttitudeGains {
    /// Attitude gain, 1/s^2.
    pub k1: f64,
    /// Rate gain, 1/s.
    pub k2: f64,
}

impl AttitudeGains {
    /// From two eigenvalues: `det = s^2 + T K2 s + T^2 K1`.
    pub fn from_eigenvalues(g: &[f64; 2], t: f64) -> Self {
        let c = chain_poly(g);
        Self {
            k2: c[0] / t,
            k1: c[1] / (t * t),
        }
    }

    /// Closed loop of (q, rate).
    pub fn closed_loop(&self, t: f64) -> SMatrix<f64, 2, 2> {
        SMatrix::<f64, 2, 2>::new(1.0, t, -t * self.k1, 1.0 - t * self.k2)
    }
}

/// Eigenvalue sets of every loop (real, inside the unit disk).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EigenvalueSets {
    /// ML1 linear axes.
    pub ml1_linear: [f64; 3],
    /// ML1 angular axes.
    pub ml1_angular: [f64; 3],
    /// ML2 attitude observer.
    pub ml2: [f64; 5],
    /// ML3 orbit observer (at the GPS period).
    pub ml3: [f64; 4],
    /// Attitude control.
    pub attitude: [f64; 2],
}

/// All gains, built only from a verified eigenvalue set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gains {
    /// ML1 linear.
    pub ml1_linear: Ml1Gains,
    /// ML1 angular.
    pub ml1_angular: Ml1Gains,
    /// ML2.
    pub ml2: Ml2Gains,
    /// ML3.
    pub ml3: Ml3Gains,
    /// Attitude control.
    pub attitude: AttitudeGains,
    /// Largest closed-loop eigenvalue modulus found over all loops.
    pub max_modulus: f64,
}

/// Eigenvalues of a closed-loop matrix M, computed as `1 + eig(M - I)`: the loops' eigenvalues
/// cluster just inside 1, where QR on M itself loses ~1e-7 to the cancellation against the unit
/// diagonal, while on `M - I` (the `s = z - 1` domain of the design) it keeps ~1e-15.
macro_rules! closed_loop_eigenvalues {
    ($m:expr) => {{
        let mut d = $m;
        for k in 0..d.nrows() {
            d[(k, k)] -= 1.0;
        }
        d.complex_eigenvalues()
            .map(|c| nalgebra::Complex::new(c.re + 1.0, c.im))
    }};
}

/// Largest closed-loop eigenvalue modulus.
macro_rules! spectral_radius {
    ($m:expr) => {
        closed_loop_eigenvalues!($m)
            .iter()
            .map(|c| libm::hypot(c.re, c.im))
            .fold(0.0, f64::max)
    };
}

fn check<const N: usize>(which: Loop, g: &[f64; N]) -> Result<(), GainError> {
    for &value in g {
        if !(value.is_finite() && value.abs() < 1.0) {
            return Err(GainError::Requested { which, value });
        }
    }
    Ok(())
}

fn stable(which: Loop, modulus: f64) -> Result<f64, GainError> {
    if modulus.is_finite() && modulus < 1.0 {
        Ok(modulus)
    } else {
        Err(GainError::Unstable { which, modulus })
    }
}

/// ML2 gains of a set, refused unless the set is valid and the error loop stable.
pub fn ml2_checked(which: Loop, e: &[f64; 5], t: f64) -> Result<Ml2Gains, GainError> {
    check(which, e)?;
    let g = Ml2Gains::from_eigenvalues(e, t);
    stable(which, spectral_radius!(g.closed_loop(t)))?;
    Ok(g)
}

/// Attitude-law gains of a set, refused unless the set is valid and the loop stable.
pub fn attitude_checked(which: Loop, e: &[f64; 2], t: f64) -> Result<AttitudeGains, GainError> {
    check(which, e)?;
    let g = AttitudeGains::from_eigenvalues(e, t);
    stable(which, spectral_radius!(g.closed_loop(t)))?;
    Ok(g)
}

impl Gains {
    /// Gains for frame period `t` and GPS period `t3`, refused unless every closed loop is
    /// stable.
    pub fn new(e: &EigenvalueSets, t: f64, t3: f64) -> Result<Self, GainError> {
        check(Loop::Ml1Linear, &e.ml1_linear)?;
        check(Loop::Ml1Angular, &e.ml1_angular)?;
        check(Loop::Ml2, &e.ml2)?;
        check(Loop::Ml3, &e.ml3)?;
        check(Loop::Attitude, &e.attitude)?;
        let g = Self {
            ml1_linear: Ml1Gains::from_eigenvalues(&e.ml1_linear),
            ml1_angular: Ml1Gains::from_eigenvalues(&e.ml1_angular),
            ml2: Ml2Gains::from_eigenvalues(&e.ml2, t),
            ml3: Ml3Gains::from_eigenvalues(&e.ml3, t3),
            attitude: AttitudeGains::from_eigenvalues(&e.attitude, t),
            max_modulus: 0.0,
        };
        let m = [
            stable(
                Loop::Ml1Linear,
                spectral_radius!(g.ml1_linear.closed_loop()),
            )?,
            stable(
                Loop::Ml1Angular,
                spectral_radius!(g.ml1_angular.closed_loop()),
            )?,
            stable(Loop::Ml2, spectral_radius!(g.ml2.closed_loop(t)))?,
            stable(Loop::Ml3, spectral_radius!(g.ml3.closed_loop(t3)))?,
            stable(Loop::Attitude, spectral_radius!(g.attitude.closed_loop(t)))?,
        ];
        Ok(Self {
            max_modulus: m.iter().cloned().fold(0.0, f64::max),
            ..g
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sorted real parts and max |imag| of eigenvalues.
    fn eig<const N: usize>(ev: &[nalgebra::Complex<f64>]) -> ([f64; N], f64) {
        let mut re = [0.0; N];
        let mut im: f64 = 0.0;
        for (k, c) in ev.iter().enumerate() {
            re[k] = c.re;
            im = im.max(c.im.abs());
        }
        re.sort_by(|a, b| a.partial_cmp(b).unwrap());
        (re, im)
    }

    fn check_set<const N: usize>(ev: &[nalgebra::Complex<f64>], want: &[f64; N]) {
        let (re, im) = eig::<N>(ev);
        let mut w = *want;
        w.sort_by(|a, b| a.partial_cmp(b).unwrap());
        // Distinct, well-separated eigenvalues: the QR eigen-solver is accurate to ~1e-13 on
        // these O(1) matrices, so 1e-9 is the issue's tolerance with margin.
        for k in 0..N {
            assert!(
                (re[k] - w[k]).abs() < 1e-9,
                "eigenvalue {} vs {} (all {re:?})",
                re[k],
                w[k]
            );
        }
        assert!(im < 1e-9, "spurious imaginary part {im}");
    }

    #[test]
    fn gains_reproduce_their_eigenvalue_sets() {
        let t = 0.1;
        let ml1 = [0.5, 0.55, 0.6];
        check_set(
            closed_loop_eigenvalues!(Ml1Gains::from_eigenvalues(&ml1).closed_loop()).as_slice(),
            &ml1,
        );
        let ml1b = [0.2, 0.7, -0.3];
        check_set(
            closed_loop_eigenvalues!(Ml1Gains::from_eigenvalues(&ml1b).closed_loop()).as_slice(),
            &ml1b,
        );
        let ml2 = [0.995, 0.99, 0.985, 0.98, 0.97];
        check_set(
            closed_loop_eigenvalues!(Ml2Gains::from_eigenvalues(&ml2, t).closed_loop(t)).as_slice(),
            &ml2,
        );
        let ml3 = [0.97, 0.975, 0.98, 0.985];
        check_set(
            closed_loop_eigenvalues!(Ml3Gains::from_eigenvalues(&ml3, 1.0).closed_loop(1.0))
                .as_slice(),
            &ml3,
        );
        // The default scenario's sets: clustered just inside 1.
        let ml2d = [0.99975, 0.9997, 0.99965, 0.9996, 0.99955];
        check_set(
            closed_loop_eigenvalues!(Ml2Gains::from_eigenvalues(&ml2d, t).closed_loop(t))
                .as_slice(),
            &ml2d,
        );
        let att = [0.999, 0.998];
        check_set(
            closed_loop_eigenvalues!(AttitudeGains::from_eigenvalues(&att, t).closed_loop(t))
                .as_slice(),
            &att,
        );
    }

    #[test]
    fn triple_pole_gives_the_closed_form() {
        // Coefficient matching: a triple pole lambda gives 3 lambda, 3 lambda^2, lambda^3 (here l0 is
        // offset by the one-sample delay state: 1 + l0 = 3 lambda).
        let g = Ml1Gains::from_eigenvalues(&[0.6; 3]);
        let l = 0.4f64;
        assert!((g.l0 - (3.0 * l - 1.0)).abs() < 1e-15);
        assert!((g.l1 - 3.0 * l * l).abs() < 1e-15);
        assert!((g.l2 - l * l * l).abs() < 1e-15);
    }

    #[test]
    fn unstable_or_bad_sets_are_refused_with_the_key() {
        let ok = EigenvalueSets {
            ml1_linear: [0.5, 0.55, 0.6],
            ml1_angular: [0.5, 0.55, 0.6],
            ml2: [0.995, 0.99, 0.985, 0.98, 0.97],
            ml3: [0.97, 0.975, 0.98, 0.985],
            attitude: [0.999, 0.998],
        };
        let g = Gains::new(&ok, 0.1, 1.0).unwrap();
        assert!(g.max_modulus < 1.0 && g.max_modulus > 0.99);
        let mut bad = ok;
        bad.ml2[2] = 1.02;
        let e = Gains::new(&bad, 0.1, 1.0).unwrap_err();
        assert_eq!(
            e,
            GainError::Requested {
                which: Loop::Ml2,
                value: 1.02
            }
        );
        let s = format!("{e}");
        assert!(s.contains("dfac.ml2_eigenvalues") && s.contains("1.02"));
        let mut nan = ok;
        nan.attitude[0] = f64::NAN;
        assert!(matches!(
            Gains::new(&nan, 0.1, 1.0),
            Err(GainError::Requested {
                which: Loop::Attitude,
                ..
            })
        ));
    }
}
