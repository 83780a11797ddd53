//! Gravity: spherical harmonics (eq. 5's g) and the gravity-gradient torque.
//!
//! The field is satkit's (its coefficient set, its Montenbruck & Gill recursion) without the
//! centrifugal term, which is what an inertial integration wants; the rotation to J2000 is ours
//! (see `earth`). On a CPU with FMA satkit evaluates through fused multiply-adds; where AVX and
//! FMA are detected, `Harmonics` performs the same operations in the same order, so gives the
//! same bits (`tests/gravity_bits.rs`, every degree), but skips what satkit computes and never
//! reads: the Legendre rows degree + 2 and + 3, zero-filled 74x74 tables, the per-call dispatch
//! and bounds-checked index arithmetic.

use nalgebra::{Matrix3, Vector3};
use satkit::earthgravity::{ensure_loaded, Gravity as Model, GravityModel};

use crate::config::{GravityConfig, GravityModelName, GravityStages};
use crate::SimError;

/// A loaded spherical-harmonic model truncated at a degree and order.
#[derive(Clone)]
pub struct Gravity {
    model: &'static Model,
    degree: usize,
    order: usize,
    /// Satkit's tables laid out for the own evaluator; built only where AVX and FMA were detected.
    fast: Option<Harmonics>,
}

impl std::fmt::Debug for Gravity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Gravity({} {}x{})",
            self.model.name, self.degree, self.order
        )
    }
}

impl Gravity {
    /// Load the compiled-in coefficients (no file or network access for JGM3/EGM96).
    pub fn new(cfg: &GravityConfig) -> Result<Self, SimError> {
        let which = match cfg.model {
            GravityModelName::JGM3 => GravityModel::JGM3,
            GravityModelName::EGM96 => GravityModel::EGM96,
        };
        let model = ensure_loaded(which).map_err(|e| SimError::Gravity {
            model: format!("{which}"),
            reason: e.to_string(),
        })?;
        let fast = fma_detected().then(|| Harmonics::new(model, cfg.degree, cfg.order));
        Ok(Self {
            model,
            degree: cfg.degree,
            order: cfg.order,
            fast,
        })
    }

    /// Gravitational parameter GM of the model, m^3/s^2.
    pub fn mu(&self) -> f64 {
        self.model.gravity_constant
    }

    /// Gravity acceleration at an Earth-fixed position, Earth-fixed axes, m/s^2.
    #[inline]
    pub fn accel_ef(&self, r_ef: &Vector3<f64>) -> Vector3<f64> {
        let a = match &self.fast {
            Some(h) => h.accel_detected([r_ef.x, r_ef.y, r_ef.z]),
            None => self.accel_satkit(r_ef),
        };
        Vector3::new(a[0], a[1], a[2])
    }

    /// The same through satkit's own evaluator (the reference of the bit-identity test).
    pub fn accel_satkit(&self, r_ef: &Vector3<f64>) -> [f64; 3] {
        let p = satkit::mathtypes::Vector3::from_array([r_ef.x, r_ef.y, r_ef.z]);
        let a = self.model.accel(&p, self.degree, self.order);
        [a[0], a[1], a[2]]
    }

    /// The central term and J2 alone in closed form, Earth-fixed axes, m/s^2: the gradient of
    /// mu/r (1 + C20 (R/r)^2 P2(z/r)) with satkit's unnormalised C20 = -J2.
    #[inline]
    pub fn central_j2_ef(&self, r_ef: &Vector3<f64>) -> Vector3<f64> {
        let m = self.model;
        let r2 = r_ef.norm_squared();
        let r = r2.sqrt();
        let mu_r3 = m.gravity_constant / (r2 * r);
        // -(3/2) J2 (R/r)^2 = (3/2) C20 R^2 / r^2.
        let k = 1.5 * m.coeffs[(2, 0)] * m.radius * m.radius / r2;
        let zz = 5.0 * r_ef.z * r_ef.z / r2;
        let xy = -mu_r3 * (1.0 - k * (1.0 - zz));
        Vector3::new(
            xy * r_ef.x,
            xy * r_ef.y,
            -mu_r3 * (1.0 - k * (3.0 - zz)) * r_ef.z,
        )
    }

    /// The field at RK4 stage `stage` (0..4) of a step at Earth-fixed `r_ef`, as
    /// `plant.gravity.stages` asks (see [`GravityStages`]): the whole field, or the central term
    /// and J2 plus the rest of the field, evaluated or taken from `memo`.
    #[inline]
    pub fn accel_stage(
        &self,
        stages: GravityStages,
        memo: &mut StageMemo,
        stage: usize,
        r_ef: &Vector3<f64>,
    ) -> Vector3<f64> {
        if stages == GravityStages::Every {
            memo.evaluations = memo.evaluations.wrapping_add(1);
            return self.accel_ef(r_ef);
        }
        let low = self.central_j2_ef(r_ef);
        let rest = |memo: &mut StageMemo| {
            memo.evaluations = memo.evaluations.wrapping_add(1);
            self.accel_ef(r_ef) - low
        };
        let predicting = stages == GravityStages::Predicted;
        let value = match stage {
            // The last step's fourth stage, when this is where it was (a first step, or a
            // state set from outside, is farther: it evaluates and the history restarts).
            0 => {
                if (r_ef - memo.last.0).norm_squared() < REUSE_RADIUS_M * REUSE_RADIUS_M {
                    memo.last.1
                } else {
                    let v = rest(memo);
                    memo.history = [v; 4];
                    memo.history_len = 1;
                    memo.sparse_len = 0;
                    memo.push_sparse(v);
                    v
                }
            }
            // Stage 2 at mid-step, half a stage 2 -> 3 displacement inside the trajectory.
            1 if predicting => {
                memo.since_refresh += 1;
                memo.predicting = memo.history_len >= 4 && memo.since_refresh < DERIVATIVE_REFRESH;
                if memo.predicting {
                    midpoint(&memo.history) - memo.derivative.1 * 0.5
                } else {
                    rest(memo)
                }
            }
            // Stage 3: stage 2's rest plus the derivative along their displacement.
            2 if predicting => {
                let d = r_ef - memo.second.0;
                let (dr, da) = memo.derivative;
                // The displacement's share along the measured one; about 1 from step to step.
                let k = d.dot(&dr) / dr.norm_squared();
                if memo.predicting && (0.5..2.0).contains(&k) {
                    memo.second.1 + da * k
                } else if memo.predicting {
                    rest(memo)
                } else {
                    let v = rest(memo);
                    memo.derivative = (d, v - memo.second.1);
                    memo.since_refresh = 0;
                    v
                }
            }
            // Stage 4, between the evaluations `boundary_every` apart: the cubic through the
            // last four of them (at 1, every step evaluates).
            3 if predicting => {
                memo.since_sparse += 1;
                if memo.sparse_len >= 4 && memo.since_sparse < memo.boundary_every {
                    beyond(
                        &memo.sparse,
                        memo.since_sparse as f64 / memo.boundary_every as f64,
                    )
                } else {
                    let v = rest(memo);
                    if memo.since_sparse >= memo.boundary_every {
                        memo.push_sparse(v);
                    }
                    v
                }
            }
            _ => rest(memo),
        };
        match stage {
            1 => memo.second = (*r_ef, value),
            3 => {
                memo.last = (*r_ef, value);
                memo.history = [memo.history[1], memo.history[2], memo.history[3], value];
                memo.history_len = (memo.history_len + 1).min(4);
            }
            _ => {}
        }
        low + value
    }

    /// Whether [`Self::accel_ef`] runs the own evaluator (AVX and FMA detected), not satkit's.
    pub fn own_evaluator(&self) -> bool {
        self.fast.is_some()
    }
}

/// How far (m) a step's first stage may be from the last step's fourth for the rest of the
/// field to be reused there: RK4 puts it h^3 |dg/dt| / 12 ~ 1e-6 m away; 1e-4 m at the rest's
/// gradient (~4e-10 1/s^2 at degree 10, below 1e-8 at degree 70) is a force error below
/// 1e-12 m/s^2.
pub const REUSE_RADIUS_M: f64 = 1e-4;

/// Steps between exact evaluations of stages 2 and 3 under [`GravityStages::Predicted`], which
/// measure the rest's change along their displacement. That change moves on the rest's scale,
/// ~r / (n v) ~ 90 s at degree 10, so by ~2 % over 1.6 s; stages 2 and 3 take it with opposite
/// signs and equal RK4 weights, so the position update keeps only its second-order remainder
/// (measured: 6e-14 m/s^2 at a stage, orbit 0.006 um after a revolution at 16 steps, 0.005 um at
/// 4; test orbit_reference).
pub const DERIVATIVE_REFRESH: u32 = 16;

/// The cubic through the rest at the last four step boundaries, half a step beyond the last:
/// Lagrange's weights for nodes -3, -2, -1, 0 at 1/2. Its error is 0.27 h^4 |d4/dt4| ~ 1e-17
/// m/s^2 at degree 10 (the rest varies on ~90 s along the orbit); its round-off, 6 ulp.
#[inline]
fn midpoint(h: &[Vector3<f64>; 4]) -> Vector3<f64> {
    h[0] * -0.3125 + h[1] * 1.3125 + h[2] * -2.1875 + h[3] * 2.1875
}

/// The cubic through the rest at four evaluations `k` steps apart (oldest first), `x k` steps
/// beyond the last (0 < x < 1): Lagrange's weights for nodes -3, -2, -1, 0 at x. Its error is
/// below (k h)^4 |d4/dt4| (the node polynomial over 4! is at most 1 there): ~1e-16 m/s^2 at
/// degree 10 and k h = 0.4 s (the rest varies on ~90 s along the orbit), 2e-11 at degree 70
/// (on ~12 s; test orbit_reference).
#[inline]
fn beyond(e: &[Vector3<f64>; 4], x: f64) -> Vector3<f64> {
    let (a, b, c, d) = (x + 3.0, x + 2.0, x + 1.0, x);
    e[0] * (-b * c * d / 6.0)
        + e[1] * (a * c * d / 2.0)
        + e[2] * (-a * b * d / 2.0)
        + e[3] * (a * b * c / 6.0)
}

/// The longest `plant.gravity.boundary_every`, for every degree the scenario takes: at 4 steps
/// a 70x70 orbit stays 0.08 um from the exact setting's after a revolution (stage force error
/// 2.1e-11 m/s^2); at 8 it is 1.7 um off (test orbit_reference).
pub const MAX_BOUNDARY_EVERY: u32 = 4;

/// The rest of the field (beyond the central term and J2) at the stages that keep it, for
/// [`Gravity::accel_stage`].
#[derive(Clone, Copy, Debug)]
pub struct StageMemo {
    /// Position and rest at the last step's fourth stage.
    last: (Vector3<f64>, Vector3<f64>),
    /// Position and rest at this step's second stage.
    second: (Vector3<f64>, Vector3<f64>),
    /// The last exact stage 3: its displacement from stage 2 and the rest's change over it.
    derivative: (Vector3<f64>, Vector3<f64>),
    since_refresh: u32,
    /// The rest at the last four step boundaries, oldest first, and how many are of this run
    /// of consecutive steps.
    history: [Vector3<f64>; 4],
    history_len: usize,
    /// Whether this step predicts stages 2 and 3.
    predicting: bool,
    /// Steps between evaluations of the rest at stage 4 (`predicted`; 1: every step).
    boundary_every: u32,
    /// The rest at the last four of those evaluations, oldest first, how many are of this run
    /// of consecutive steps, and the steps since the last.
    sparse: [Vector3<f64>; 4],
    sparse_len: usize,
    since_sparse: u32,
    /// Whole-field evaluations made through the memo (for frame costs).
    pub evaluations: u32,
}

impl Default for StageMemo {
    /// Stage 4 evaluated at every step.
    fn default() -> Self {
        Self::new(1)
    }
}

impl StageMemo {
    /// A memo whose `predicted` setting evaluates the rest at stage 4 every `boundary_every`
    /// steps (1..=[`MAX_BOUNDARY_EVERY`], validated by the scenario) and takes it in between
    /// from the cubic through the last four evaluations.
    pub fn new(boundary_every: u32) -> Self {
        let nan = Vector3::repeat(f64::NAN);
        Self {
            boundary_every: boundary_every.max(1),
            sparse: [nan; 4],
            sparse_len: 0,
            since_sparse: 0,
            last: (nan, nan),
            second: (nan, nan),
            derivative: (nan, nan),
            since_refresh: DERIVATIVE_REFRESH,
            history: [nan; 4],
            history_len: 0,
            predicting: false,
            evaluations: 0,
        }
    }

    /// Record an evaluation of the rest at a step boundary as the newest of the four.
    fn push_sparse(&mut self, v: Vector3<f64>) {
        if self.sparse_len == 0 {
            self.sparse = [v; 4];
        } else {
            self.sparse = [self.sparse[1], self.sparse[2], self.sparse[3], v];
        }
        self.sparse_len = (self.sparse_len + 1).min(4);
        self.since_sparse = 0;
    }
}

fn fma_detected() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(target_arch = "x86_64")]
use harmonics::Harmonics;

/// Stands in where AVX and FMA cannot be detected: never built.
#[cfg(not(target_arch = "x86_64"))]
#[derive(Clone, Debug)]
struct Harmonics;

#[cfg(not(target_arch = "x86_64"))]
impl Harmonics {
    fn new(_: &Model, _: usize, _: usize) -> Self {
        unreachable!("FMA is detected only on x86_64")
    }

    fn accel_detected(&self, _: [f64; 3]) -> [f64; 3] {
        unreachable!("FMA is detected only on x86_64")
    }
}

#[cfg(target_arch = "x86_64")]
mod harmonics {
    //! The evaluator. V and W of one Legendre row sit in the two lanes of an `__m128d`, so a
    //! lane operation is satkit's scalar one on V or on W (IEEE operations lane by lane: the
    //! same bits), and the x and y sums share a register the same way.

    use core::arch::x86_64::{
        __m128d, __m256d, _mm256_castpd256_pd128, _mm256_extractf128_pd, _mm256_fmadd_pd,
        _mm256_mul_pd, _mm256_permute_pd, _mm256_set1_pd, _mm256_set_m128d, _mm256_set_pd,
        _mm_add_pd, _mm_cvtsd_f64, _mm_fmadd_pd, _mm_fmsub_pd, _mm_mul_pd, _mm_mul_sd, _mm_set1_pd,
        _mm_set_pd, _mm_set_sd, _mm_setzero_pd, _mm_shuffle_pd, _mm_sub_pd, _mm_sub_sd,
        _mm_unpackhi_pd, _mm_xor_pd,
    };
    use std::sync::OnceLock;

    use super::Model;

    /// One term (n, m), m >= 1, of the sums, with the divisors of Legendre column m + 1 at
    /// row n + 1 (which the same pass computes).
    #[derive(Clone, Copy, Debug)]
    struct Term {
        c: f64,
        /// -C (exact), so that no lane needs a negation.
        neg_c: f64,
        s: f64,
        /// (n - m + 2)(n - m + 1).
        f21: f64,
        /// n - m + 1.
        f1: f64,
        /// d1, d2 (d2 = 0 on the first row below the diagonal, see `Step`).
        d1: f64,
        d2: f64,
    }

    /// Two consecutive terms (n, m) and (n + 1, m) in the lanes of a 256-bit register, [term
    /// n's pair, term n + 1's pair], with the same lane meanings as [`term`]'s.
    #[derive(Clone, Copy, Debug)]
    struct Wide {
        cc: __m256d,
        ss: __m256d,
        ncc: __m256d,
        ns: __m256d,
        f21: __m256d,
        f1: __m256d,
        /// The two rows' divisors (as `Term`'s).
        d1a: f64,
        d2a: f64,
        d1b: f64,
        d2b: f64,
    }

    /// A zonal term (n, 0): C, (n + 1) C and column 1's divisors at row n + 1.
    #[derive(Clone, Copy, Debug)]
    struct Zonal {
        c: f64,
        nc: f64,
        d1: f64,
        d2: f64,
    }

    /// Satkit's coefficients and divisors, in the order the sums visit them.
    #[derive(Clone, Debug)]
    pub(super) struct Harmonics {
        degree: usize,
        order: usize,
        gm: f64,
        radius: f64,
        /// Column 0's divisors (d1, d2) at rows 1..=degree + 1.
        col0: Vec<(f64, f64)>,
        zonal: Vec<Zonal>,
        /// Orders 1..=order in turn, each n = m..=degree.
        terms: Vec<Term>,
        /// Diagonal divisors d1(k, k), k = 0..=order + 1.
        diag: Vec<f64>,
        /// Each order's terms in pairs (an odd one last stays in `terms`), built at the first
        /// evaluation: vector constants need the target-feature context.
        wide: OnceLock<Vec<Wide>>,
    }

    impl Harmonics {
        pub(super) fn new(model: &Model, degree: usize, order: usize) -> Self {
            // satkit's clamps (no-ops for the built-in tables and the validated config).
            let degree = degree.clamp(1, model.coeffs.nrows().saturating_sub(1));
            let order = order.min(degree);
            let d1 = |n: usize, m: usize| model.divisor_table[(n, m)];
            let d2 = |n: usize, m: usize| model.divisor_table2[(n, m)];
            let c = |n: usize, m: usize| model.coeffs[(n, m)];
            // Column k's divisors at row n > k. Satkit's first row below the diagonal is
            // d1 z V_diag, which `Step` computes as d1 z V_diag - 0 * (+0): x + (-0) = x for
            // every x, zeros included, so the same bits.
            let rec = |n: usize, k: usize| (d1(n, k), if n == k + 1 { 0.0 } else { d2(n, k) });
            let zonal = (0..=degree)
                .map(|n| {
                    // n = 0 is column 1's diagonal, computed apart.
                    let (a, b) = if n == 0 { (0.0, 0.0) } else { rec(n + 1, 1) };
                    Zonal {
                        c: c(n, 0),
                        nc: (n + 1) as f64 * c(n, 0),
                        d1: a,
                        d2: b,
                    }
                })
                .collect();
            let mut terms = Vec::new();
            for m in 1..=order {
                for n in m..=degree {
                    let (a, b) = if n == m {
                        (0.0, 0.0)
                    } else {
                        rec(n + 1, m + 1)
                    };
                    let f1 = (n - m + 1) as f64;
                    terms.push(Term {
                        c: c(n, m),
                        neg_c: -c(n, m),
                        s: c(m - 1, n),
                        f21: (n - m + 2) as f64 * f1,
                        f1,
                        d1: a,
                        d2: b,
                    });
                }
            }
            Self {
                degree,
                order,
                gm: model.gravity_constant,
                radius: model.radius,
                col0: (1..=degree + 1).map(|n| rec(n, 0)).collect(),
                zonal,
                terms,
                diag: (0..=order + 1).map(|k| d1(k, k)).collect(),
                wide: OnceLock::new(),
            }
        }

        #[target_feature(enable = "avx,fma")]
        fn build_wide(&self) -> Vec<Wide> {
            let mut out = Vec::new();
            let mut rest = &self.terms[..];
            for m in 1..=self.order {
                let (terms, tail) = rest.split_at(self.degree + 1 - m);
                rest = tail;
                for w in terms.chunks_exact(2) {
                    let (a, b) = (&w[0], &w[1]);
                    out.push(Wide {
                        cc: _mm256_set_pd(-b.c, b.c, -a.c, a.c),
                        ss: _mm256_set_pd(b.s, b.s, a.s, a.s),
                        ncc: _mm256_set_pd(b.neg_c, b.neg_c, a.neg_c, a.neg_c),
                        ns: _mm256_set_pd(b.s, -b.s, a.s, -a.s),
                        f21: _mm256_set_pd(b.f21, b.f21, a.f21, a.f21),
                        f1: _mm256_set_pd(b.f1, b.f1, a.f1, a.f1),
                        d1a: a.d1,
                        d2a: a.d2,
                        d1b: b.d1,
                        d2b: b.d2,
                    });
                }
            }
            out
        }

        /// Acceleration, Earth-fixed, m/s^2 (the type exists only where AVX and FMA were detected).
        #[inline]
        pub(super) fn accel_detected(&self, p: [f64; 3]) -> [f64; 3] {
            #[allow(unsafe_code)]
            // SAFETY: `Harmonics` is built only when `fma_detected()` found AVX and FMA on this CPU
            // (`Gravity::new`), the one requirement of the target-feature function.
            unsafe {
                self.accel_fma(p)
            }
        }

        #[target_feature(enable = "avx,fma")]
        fn accel_fma(&self, p: [f64; 3]) -> [f64; 3] {
            // The columns' length (rows 0..=degree + 1), fixed so they live on the stack.
            match self.degree {
                0..=10 => self.accel_l::<12>(p),
                11..=22 => self.accel_l::<24>(p),
                _ => self.accel_l::<72>(p),
            }
        }

        /// Satkit's `compute_legendre` and `accel_from_legendre_t` merged: the pass of order
        /// m reads columns m - 1, m and m + 1 at rows m + 1..=degree + 1 and computes column
        /// m + 1 as it goes, into the buffer of column m - 1 (each entry is read before it is
        /// replaced). Every product, fused multiply-add and sum is satkit's, in its order;
        /// the rows satkit adds beyond degree + 1, which its sums never read, are skipped.
        #[target_feature(enable = "avx,fma")]
        #[inline]
        fn accel_l<const L: usize>(&self, p: [f64; 3]) -> [f64; 3] {
            let top = self.degree + 1;
            assert!(top < L && self.order < top);
            let r = self.radius;
            let rsq = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
            let scale = r / rsq;
            let (xf, yf, zf) = (
                splat(p[0] * scale),
                splat(p[1] * scale),
                splat(p[2] * scale),
            );
            let rf = splat(r * scale);

            let mut a = [_mm_setzero_pd(); L];
            let mut b = a;
            // Column 0 into `b`.
            b[0] = _mm_set_pd(0.0, r / rsq.sqrt());
            {
                let mut st = Step::new(b[0]);
                for (&(d1, d2), out) in self.col0.iter().zip(&mut b[1..=top]) {
                    *out = st.next(d1, d2, zf, rf);
                }
            }

            let mut xy = _mm_setzero_pd();
            let mut z = _mm_setzero_pd();
            // Order 0: column 1 into `a`, from its diagonal at row 1:
            // x -= C V1, y -= C W1, z -= (n + 1) C V0.
            {
                let (cur, nxt) = (&b, &mut a);
                let d = diagonal(self.diag[1], xf, yf, cur[0]);
                let mut st = Step::new(d);
                let t = &self.zonal[0];
                xy = _mm_sub_pd(xy, _mm_mul_pd(splat(t.c), d));
                z = _mm_sub_sd(z, _mm_mul_sd(_mm_set_sd(t.nc), cur[1]));
                nxt[1] = d;
                for ((t, out), c) in self.zonal[1..]
                    .iter()
                    .zip(&mut nxt[2..=top])
                    .zip(&cur[2..=top])
                {
                    let n = st.next(t.d1, t.d2, zf, rf);
                    xy = _mm_sub_pd(xy, _mm_mul_pd(splat(t.c), n));
                    z = _mm_sub_sd(z, _mm_mul_sd(_mm_set_sd(t.nc), *c));
                    *out = n;
                }
            }

            // Orders 1..=order: `prev` holds column m - 1, `cur` column m. Terms go two at a
            // time (`pair`), an odd one last alone (`term`): the sums still take them in order.
            let wide = match self.wide.get() {
                Some(w) => w,
                None => {
                    let _ = self.wide.set(self.build_wide());
                    self.wide.get().expect("just set")
                }
            };
            let (mut prev, mut cur) = (&mut b, &mut a);
            let (mut rest, mut rest_wide) = (&self.terms[..], &wide[..]);
            for m in 1..=self.order {
                let k = top - m;
                let (terms, tail) = rest.split_at(k);
                rest = tail;
                let (pairs, tail) = rest_wide.split_at(k / 2);
                rest_wide = tail;
                let d = diagonal(self.diag[m + 1], xf, yf, cur[m]);
                let pv = &mut prev[m + 1..=top];
                let cv = &cur[m + 1..=top];
                let mut st = Step::new(d);
                let mut pc = pv.chunks_exact_mut(2).zip(cv.chunks_exact(2));
                if let (Some(w), Some((p, c))) = (pairs.first(), pc.next()) {
                    // Rows m + 1 (the diagonal) and m + 2.
                    let nb = st.next(w.d1b, w.d2b, zf, rf);
                    pair(w, p, c, d, nb, &mut xy, &mut z);
                    for (w, (p, c)) in pairs[1..].iter().zip(pc) {
                        let na = st.next(w.d1a, w.d2a, zf, rf);
                        let nb = st.next(w.d1b, w.d2b, zf, rf);
                        pair(w, p, c, na, nb, &mut xy, &mut z);
                    }
                }
                if k % 2 == 1 {
                    let t = &terms[k - 1];
                    let n = if k == 1 {
                        d
                    } else {
                        st.next(t.d1, t.d2, zf, rf)
                    };
                    term(t, &mut pv[k - 1], cv[k - 1], n, &mut xy, &mut z);
                }
                core::mem::swap(&mut prev, &mut cur);
            }
            let g = self.gm;
            let ax = _mm_cvtsd_f64(xy);
            let ay = _mm_cvtsd_f64(_mm_unpackhi_pd(xy, xy));
            let az = _mm_cvtsd_f64(z);
            [ax * g / r / r, ay * g / r / r, az * g / r / r]
        }
    }

    #[target_feature(enable = "avx,fma")]
    #[inline]
    fn splat(x: f64) -> __m128d {
        _mm_set1_pd(x)
    }

    /// [V, W] swapped to [W, V].
    #[target_feature(enable = "avx,fma")]
    #[inline]
    fn swap(x: __m128d) -> __m128d {
        _mm_shuffle_pd::<1>(x, x)
    }

    /// [a, b] with the sign of lane 0 (`LO`) or lane 1 flipped: an exact negation.
    #[target_feature(enable = "avx,fma")]
    #[inline]
    fn flip<const LO: bool>(x: __m128d) -> __m128d {
        let m = if LO {
            _mm_set_pd(0.0, -0.0)
        } else {
            _mm_set_pd(-0.0, 0.0)
        };
        _mm_xor_pd(x, m)
    }

    /// A column's diagonal [V, W] from the previous diagonal's and its divisor `dd`:
    /// dd fma(x, V, -(y W)), dd fma(x, W, y V).
    #[target_feature(enable = "avx,fma")]
    #[inline]
    fn diagonal(dd: f64, xf: __m128d, yf: __m128d, prev: __m128d) -> __m128d {
        // y [-W, V]: y (-W) = -(y W) exactly.
        let s = _mm_mul_pd(yf, flip::<true>(swap(prev)));
        _mm_mul_pd(splat(dd), _mm_fmadd_pd(xf, prev, s))
    }

    /// One term's contributions, with P = column m - 1 (replaced by N), C = column m and N =
    /// column m + 1 at the term's row; satkit's
    /// x += 0.5 fma(f21, fma(c, Pv, s Pw), fma(-c, Nv, -(s Nw))),
    /// y += 0.5 fma(f21, fma(-c, Pw, s Pv), fma(-c, Nw, s Nv)),
    /// z -= f1 fma(c, Cv, s Cw).
    #[target_feature(enable = "avx,fma")]
    #[inline]
    fn term(t: &Term, p: &mut __m128d, c: __m128d, n: __m128d, xy: &mut __m128d, z: &mut __m128d) {
        let c1 = splat(t.c);
        let cc = flip::<false>(c1); // [c, -c]
        let ss = splat(t.s);
        let ns = flip::<true>(ss); // [-s, s]: (-s) Nw = -(s Nw) exactly
        let inner1 = _mm_fmadd_pd(cc, *p, _mm_mul_pd(ss, swap(*p)));
        let inner2 = _mm_fmadd_pd(splat(t.neg_c), n, _mm_mul_pd(ns, swap(n)));
        let sum = _mm_fmadd_pd(splat(t.f21), inner1, inner2);
        *xy = _mm_add_pd(*xy, _mm_mul_pd(splat(0.5), sum));
        // Lane 0 only: fma(c, Cv, s Cw).
        let zc = _mm_fmadd_pd(c1, c, _mm_mul_pd(ss, swap(c)));
        *z = _mm_sub_sd(*z, _mm_mul_sd(_mm_set_sd(t.f1), zc));
        *p = n;
    }

    /// Two consecutive terms as [`term`] does them, in 256-bit lanes; the x, y and z sums take
    /// term n's contribution, then term n + 1's.
    #[target_feature(enable = "avx,fma")]
    #[inline]
    fn pair(
        w: &Wide,
        p: &mut [__m128d],
        c: &[__m128d],
        na: __m128d,
        nb: __m128d,
        xy: &mut __m128d,
        z: &mut __m128d,
    ) {
        let p4 = _mm256_set_m128d(p[1], p[0]);
        let c4 = _mm256_set_m128d(c[1], c[0]);
        let n4 = _mm256_set_m128d(nb, na);
        let sw = |x| _mm256_permute_pd::<0b0101>(x);
        let inner1 = _mm256_fmadd_pd(w.cc, p4, _mm256_mul_pd(w.ss, sw(p4)));
        let inner2 = _mm256_fmadd_pd(w.ncc, n4, _mm256_mul_pd(w.ns, sw(n4)));
        let sum = _mm256_fmadd_pd(w.f21, inner1, inner2);
        let h = _mm256_mul_pd(_mm256_set1_pd(0.5), sum);
        *xy = _mm_add_pd(*xy, _mm256_castpd256_pd128(h));
        *xy = _mm_add_pd(*xy, _mm256_extractf128_pd::<1>(h));
        let zc = _mm256_mul_pd(w.f1, _mm256_fmadd_pd(w.cc, c4, _mm256_mul_pd(w.ss, sw(c4))));
        *z = _mm_sub_sd(*z, _mm256_castpd256_pd128(zc));
        *z = _mm_sub_sd(*z, _mm256_extractf128_pd::<1>(zc));
        p[0] = na;
        p[1] = nb;
    }

    /// The recursion down one column from its diagonal:
    /// [V, W]_n = fma(d1 z, [V, W]_(n-1), -(d2 r [V, W]_(n-2))).
    struct Step {
        v1: __m128d,
        v2: __m128d,
    }

    impl Step {
        #[target_feature(enable = "avx,fma")]
        #[inline]
        fn new(diag: __m128d) -> Self {
            Self {
                v1: diag,
                v2: _mm_setzero_pd(),
            }
        }

        #[target_feature(enable = "avx,fma")]
        #[inline]
        fn next(&mut self, d1: f64, d2: f64, zf: __m128d, rf: __m128d) -> __m128d {
            let d = _mm_mul_pd(splat(d1), zf);
            let e = _mm_mul_pd(splat(d2), rf);
            let n = _mm_fmsub_pd(d, self.v1, _mm_mul_pd(e, self.v2));
            self.v2 = self.v1;
            self.v1 = n;
            n
        }
    }
}

/// Gravity-gradient torque 3 mu / r^5 (r_b x J r_b), body axes, for the COM position `r_b` in
/// body axes (point-mass field; J2 corrections are 1e-3 of it).
#[inline]
pub fn gravity_gradient_torque(
    mu: f64,
    r_b: &Vector3<f64>,
    inertia: &Matrix3<f64>,
) -> Vector3<f64> {
    let r2 = r_b.norm_squared();
    let k = 3.0 * mu / (r2 * r2 * r2.sqrt());
    k * r_b.cross(&(inertia * r_b))
}
