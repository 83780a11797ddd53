//! Gravity: spherical harmonics (eq. 5's g) and the gravity-gradient torque.
//!
//! The field is satkit's (its coefficient set, its Montenbruck & Gill recursion) without the
//! centrifugal term, which is what an inertial integration wants; the rotation to J2000 is ours
//! (see `earth`). On a CPU with FMA satkit evaluates through fused multiply-adds; there
//! [`Harmonics`] performs the same operations in the same order, so gives the same bits
//! (tested on every degree), but skips what satkit computes and discards: the Legendre rows
//! n + 2 to n + 3, zero-filled 74x74 tables, the per-call dispatch and index arithmetic.

use nalgebra::{Matrix3, Vector3};
use satkit::earthgravity::{ensure_loaded, Gravity as Model, GravityModel};

use crate::config::{GravityConfig, GravityModelName};
use crate::SimError;

/// A loaded spherical-harmonic model truncated at a degree and order.
#[derive(Clone)]
pub struct Gravity {
    model: &'static Model,
    degree: usize,
    order: usize,
    /// Satkit's tables laid out for the evaluation; used only where FMA was detected.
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

    /// Whether [`Self::accel_ef`] runs the own evaluator (FMA detected) rather than satkit's.
    pub fn own_evaluator(&self) -> bool {
        self.fast.is_some()
    }
}

fn fma_detected() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// One term (n, m), m >= 1, of the sums, with the recursion factors of Legendre column m + 1
/// at row n + 1 (which the same pass computes).
#[derive(Clone, Copy, Debug)]
struct Term {
    c: f64,
    s: f64,
    /// (n - m + 2)(n - m + 1).
    f21: f64,
    /// n - m + 1.
    f1: f64,
    d1: f64,
    d2: f64,
}

/// A zonal term (n, 0): C_n0, (n + 1) C_n0 and column 1's factors at row n + 1.
#[derive(Clone, Copy, Debug)]
struct Zonal {
    c: f64,
    nc: f64,
    d1: f64,
    d2: f64,
}

/// Two Legendre columns, V and W, indexed by row.
#[derive(Clone, Copy)]
struct Cols<const L: usize> {
    v: [f64; L],
    w: [f64; L],
}

/// Satkit's coefficients and divisors, per order in the order the sums visit them.
#[derive(Clone, Debug)]
struct Harmonics {
    degree: usize,
    gm: f64,
    radius: f64,
    /// Column 0's factors (d1, d2) at rows 1..=degree + 1.
    col0: Vec<(f64, f64)>,
    zonal: Vec<Zonal>,
    /// Orders 1..=order, each n = m..=degree; `start[m - 1]` is where order m begins.
    terms: Vec<Term>,
    start: Vec<usize>,
    /// Diagonal divisors d1(k, k), k = 0..=order + 1.
    diag: Vec<f64>,
}

impl Harmonics {
    fn new(model: &Model, degree: usize, order: usize) -> Self {
        // satkit's clamps (no-ops for the built-in tables and the validated config).
        let degree = degree.clamp(1, model.coeffs.nrows().saturating_sub(1));
        let order = order.min(degree);
        let d1 = |n: usize, m: usize| model.divisor_table[(n, m)];
        let d2 = |n: usize, m: usize| model.divisor_table2[(n, m)];
        let c = |n: usize, m: usize| model.coeffs[(n, m)];
        let col0 = (1..=degree + 1)
            .map(|n| (d1(n, 0), if n == 1 { 0.0 } else { d2(n, 0) }))
            .collect();
        // Column k + 1's factors at row n + 1 for the pass of order k, term n.
        let next = |n: usize, k: usize| {
            if n == k {
                (d1(k + 1, k + 1), 0.0)
            } else if n == k + 1 {
                // The first row below the diagonal: satkit's d1 z V without a d2 term.
                (d1(n + 1, k + 1), 0.0)
            } else {
                (d1(n + 1, k + 1), d2(n + 1, k + 1))
            }
        };
        let zonal = (0..=degree)
            .map(|n| {
                let (a, b) = next(n, 0);
                Zonal {
                    c: c(n, 0),
                    nc: (n + 1) as f64 * c(n, 0),
                    d1: a,
                    d2: b,
                }
            })
            .collect();
        let mut terms = Vec::new();
        let mut start = Vec::new();
        for m in 1..=order {
            start.push(terms.len());
            for n in m..=degree {
                let (a, b) = next(n, m);
                terms.push(Term {
                    c: c(n, m),
                    s: c(m - 1, n),
                    f21: (n - m + 2) as f64 * (n - m + 1) as f64,
                    f1: (n - m + 1) as f64,
                    d1: a,
                    d2: b,
                });
            }
        }
        start.push(terms.len());
        Self {
            degree,
            gm: model.gravity_constant,
            radius: model.radius,
            col0,
            zonal,
            terms,
            start,
            diag: (0..=order + 1).map(|k| d1(k, k)).collect(),
        }
    }

    /// Acceleration, Earth-fixed, m/s^2; only built where FMA was detected.
    #[inline]
    fn accel_detected(&self, p: [f64; 3]) -> [f64; 3] {
        #[cfg(target_arch = "x86_64")]
        {
            #[allow(unsafe_code)]
            // SAFETY: `Harmonics` is built only when `fma_detected()` found FMA on this CPU
            // (`Gravity::new`), the one requirement of the target-feature function.
            unsafe {
                self.accel_fma(p)
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            unreachable!("FMA is detected only on x86_64: {p:?}")
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "fma")]
    fn accel_fma(&self, p: [f64; 3]) -> [f64; 3] {
        // The Legendre columns' length (rows 0..=degree + 1), fixed so they live on the stack.
        match self.degree {
            0..=10 => self.accel_l::<12>(p),
            11..=22 => self.accel_l::<24>(p),
            _ => self.accel_l::<72>(p),
        }
    }

    /// Satkit's `compute_legendre` and `accel_from_legendre_t` merged: the pass of order m
    /// reads columns m - 1, m and m + 1 at rows m + 1..=degree + 1 and computes column m + 1
    /// as it goes, into the buffer of column m - 1 (each entry is read before it is replaced).
    /// Every product, fused multiply-add and sum is satkit's, in satkit's order.
    #[inline(always)]
    fn accel_l<const L: usize>(&self, p: [f64; 3]) -> [f64; 3] {
        let n_max = self.degree;
        let top = n_max + 1;
        assert!(top < L);
        let r = self.radius;
        let rsq = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
        let scale = r / rsq;
        let (xf, yf, zf) = (p[0] * scale, p[1] * scale, p[2] * scale);
        let rf = r * scale;

        let mut a = Cols {
            v: [0.0; L],
            w: [0.0; L],
        };
        let mut b = a;
        // Column 0 into `b`. Each column's first row below the diagonal is d1 z V_diag; the
        // general step with d2 = 0 and a +0 "row before" computes d1 z V_diag - (-0), which
        // is the same bits (x + (-0) = x for every x, zeros included).
        let v00 = r / rsq.sqrt();
        b.v[0] = v00;
        b.w[0] = 0.0;
        {
            let (mut v1, mut w1, mut v2, mut w2) = (v00, 0.0, 0.0, 0.0);
            for ((&(d1, d2), bv), bw) in self
                .col0
                .iter()
                .zip(&mut b.v[1..=top])
                .zip(&mut b.w[1..=top])
            {
                let d = d1 * zf;
                let d2 = d2 * rf;
                let v = d.mul_add(v1, -(d2 * v2));
                let w = d.mul_add(w1, -(d2 * w2));
                *bv = v;
                *bw = w;
                (v2, v1, w2, w1) = (v1, v, w1, w);
            }
        }

        let (mut ax, mut ay, mut az) = (0.0, 0.0, 0.0);
        // Order 0: column 1 into `a`, from its diagonal at row 1.
        {
            let (cur, nxt) = (&b, &mut a);
            let (mut v1, mut w1) = diagonal(self.diag[1], xf, yf, cur.v[0], cur.w[0]);
            let (mut v2, mut w2) = (0.0, 0.0);
            let t = &self.zonal[0];
            ax -= t.c * v1;
            ay -= t.c * w1;
            az -= t.nc * cur.v[1];
            nxt.v[1] = v1;
            nxt.w[1] = w1;
            for (((t, nv), nw), cv) in self.zonal[1..]
                .iter()
                .zip(&mut nxt.v[2..=top])
                .zip(&mut nxt.w[2..=top])
                .zip(&cur.v[2..=top])
            {
                let d = t.d1 * zf;
                let d2 = t.d2 * rf;
                let v = d.mul_add(v1, -(d2 * v2));
                let w = d.mul_add(w1, -(d2 * w2));
                (v2, v1, w2, w1) = (v1, v, w1, w);
                ax -= t.c * v;
                ay -= t.c * w;
                az -= t.nc * *cv;
                *nv = v;
                *nw = w;
            }
        }

        // Orders 1..=order: `prev` holds column m - 1, `cur` column m.
        let (mut prev, mut cur) = (&mut b, &mut a);
        for (m, span) in self.start.windows(2).enumerate() {
            let m = m + 1;
            let terms = &self.terms[span[0]..span[1]];
            let rows = m + 1..=top;
            let (pv, pw) = (&mut prev.v[rows.clone()], &mut prev.w[rows.clone()]);
            let (cv, cw) = (&cur.v[rows.clone()], &cur.w[rows]);
            let (mut v1, mut w1) = diagonal(self.diag[m + 1], xf, yf, cur.v[m], cur.w[m]);
            let (mut v2, mut w2) = (0.0, 0.0);
            let mut acc =
                |t: &Term, pv: &mut f64, pw: &mut f64, cv: f64, cw: f64, nv: f64, nw: f64| {
                    let (c, s, f21) = (t.c, t.s, t.f21);
                    ax += 0.5 * f21.mul_add(c.mul_add(*pv, s * *pw), (-c).mul_add(nv, -(s * nw)));
                    ay += 0.5 * f21.mul_add((-c).mul_add(*pw, s * *pv), (-c).mul_add(nw, s * nv));
                    az -= t.f1 * c.mul_add(cv, s * cw);
                    *pv = nv;
                    *pw = nw;
                };
            acc(&terms[0], &mut pv[0], &mut pw[0], cv[0], cw[0], v1, w1);
            for ((((t, pv), pw), cv), cw) in terms[1..]
                .iter()
                .zip(&mut pv[1..])
                .zip(&mut pw[1..])
                .zip(&cv[1..])
                .zip(&cw[1..])
            {
                let d = t.d1 * zf;
                let d2 = t.d2 * rf;
                let v = d.mul_add(v1, -(d2 * v2));
                let w = d.mul_add(w1, -(d2 * w2));
                (v2, v1, w2, w1) = (v1, v, w1, w);
                acc(t, pv, pw, *cv, *cw, v, w);
            }
            core::mem::swap(&mut prev, &mut cur);
        }
        let g = self.gm;
        [ax * g / r / r, ay * g / r / r, az * g / r / r]
    }
}

/// A Legendre column's diagonal entry (V, W) from the previous diagonal's and its divisor.
#[inline(always)]
fn diagonal(dd: f64, xf: f64, yf: f64, v: f64, w: f64) -> (f64, f64) {
    (dd * xf.mul_add(v, -(yf * w)), dd * xf.mul_add(w, yf * v))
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
