//! ML3: the orbit estimator and LORF reference generator (eq. 2, 4, 17, 22).
//!
//! Embedded model per J2000 axis at the GPS period T3: `r(k+1) = r + T3 v`,
//! `v(k+1) = v + T3 (g(r) + x1 + w0)`, `x1(k+1) = x1 + x2 + w1`, `x2(k+1) = x2 + w2`, with
//! `g` the on-board gravity (point mass + J2, a known input) and `x1` the unmodelled gravity
//! d_r (class D^(2)). Static ML from the two measurements per axis (section V.B):
//! `w0 = l0r e_r + l0v e_v`, `w1 = l1r e_r`, `w2 = l2r e_r`.
//!
//! Rate and latency: between fixes the estimate is propagated every frame (RK4, step T).
//! A fix tagged `t_k` that arrives `n` frames late is compared with the estimate stored for
//! `t_k`; the correction is applied there and the state re-propagated `n` frames to now.

use nalgebra::{Matrix3, Vector3};

use crate::gains::Ml3Gains;

/// On-board Earth model (JGM-3 values): GM, m^3/s^2.
pub const MU: f64 = 3.986_004_415e14;
/// Reference radius, m.
pub const R_E: f64 = 6_378_136.3;
/// Second zonal harmonic.
pub const J2: f64 = 1.082_626_68e-3;
/// Ring of past frame states kept for latency compensation (latency must be shorter).
pub const HISTORY: usize = 16;

/// Point mass + J2 gravity in J2000 (uniform rotation about z leaves J2 unchanged).
#[inline]
pub fn gravity_j2(r: &Vector3<f64>) -> Vector3<f64> {
    let r2 = r.norm_squared();
    let rn = libm::sqrt(r2);
    let k = -MU / (r2 * rn);
    let zr2 = r.z * r.z / r2;
    let c = 1.5 * J2 * R_E * R_E / r2;
    Vector3::new(
        k * r.x * (1.0 + c * (1.0 - 5.0 * zr2)),
        k * r.y * (1.0 + c * (1.0 - 5.0 * zr2)),
        k * r.z * (1.0 + c * (3.0 - 5.0 * zr2)),
    )
}

/// LORF of eq. 2 as the LORF-to-J2000 matrix `[i_O j_O k_O]`.
#[inline]
pub fn lorf(r: &Vector3<f64>, v: &Vector3<f64>) -> Matrix3<f64> {
    let i = v / libm::sqrt(v.norm_squared());
    let h = r.cross(v);
    let j = h / libm::sqrt(h.norm_squared());
    let k = i.cross(&j);
    Matrix3::from_columns(&[i, j, k])
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Pv {
    r: Vector3<f64>,
    v: Vector3<f64>,
}

/// The orbit estimator.
#[derive(Clone, Debug)]
pub struct Ml3 {
    gains: Ml3Gains,
    t: f64,
    t3: f64,
    x1: Vector3<f64>,
    x2: Vector3<f64>,
    now: Pv,
    frame: u64,
    history: [Pv; HISTORY],
    ready: bool,
}

/// Why a GPS fix was not used.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FixRejected {
    /// Its latency (in frames) is negative or longer than the history.
    Latency,
}

impl Ml3 {
    /// Estimator with frame period `t` and GPS period `t3`, not yet initialised.
    pub fn new(gains: Ml3Gains, t: f64, t3: f64) -> Self {
        let z = Pv {
            r: Vector3::zeros(),
            v: Vector3::zeros(),
        };
        Self {
            gains,
            t,
            t3,
            x1: Vector3::zeros(),
            x2: Vector3::zeros(),
            now: z,
            frame: 0,
            history: [z; HISTORY],
            ready: false,
        }
    }

    /// True once a first fix has initialised the state.
    pub fn ready(&self) -> bool {
        self.ready
    }

    /// Current position and velocity estimates.
    pub fn state(&self) -> (Vector3<f64>, Vector3<f64>) {
        (self.now.r, self.now.v)
    }

    /// Unmodelled-gravity estimate d_r (x1), m/s^2.
    pub fn gravity_residual(&self) -> Vector3<f64> {
        self.x1
    }

    #[inline]
    fn rk4(&self, s: &Pv) -> Pv {
        let h = self.t;
        let acc = |r: &Vector3<f64>| gravity_j2(r) + self.x1;
        let (r1, v1) = (s.v, acc(&s.r));
        let (r2, v2) = (s.v + v1 * (0.5 * h), acc(&(s.r + r1 * (0.5 * h))));
        let (r3, v3) = (s.v + v2 * (0.5 * h), acc(&(s.r + r2 * (0.5 * h))));
        let (r4, v4) = (s.v + v3 * h, acc(&(s.r + r3 * h)));
        Pv {
            r: s.r + (r1 + (r2 + r3) * 2.0 + r4) * (h / 6.0),
            v: s.v + (v1 + (v2 + v3) * 2.0 + v4) * (h / 6.0),
        }
    }

    /// Frame `frame`: propagate from the previous frame (if initialised) and process a fix
    /// `(tag_frame, position, velocity)` if one arrived.
    pub fn step(
        &mut self,
        frame: u64,
        fix: Option<(u64, Vector3<f64>, Vector3<f64>)>,
    ) -> Result<(), FixRejected> {
        if self.ready && frame > self.frame {
            for _ in self.frame..frame {
                self.now = self.rk4(&self.now);
                self.frame += 1;
                self.history[(self.frame % HISTORY as u64) as usize] = self.now;
            }
        }
        let Some((tag, yr, yv)) = fix else {
            return Ok(());
        };
        if tag > frame || frame - tag >= HISTORY as u64 {
            return Err(FixRejected::Latency);
        }
        let lag = frame - tag;
        let mut s = if self.ready {
            let at_tag = self.history[(tag % HISTORY as u64) as usize];
            let (er, ev) = (yr - at_tag.r, yv - at_tag.v);
            let g = &self.gains;
            let w0 = er * g.l0r + ev * g.l0v;
            self.x1 += self.x2 + er * g.l1r;
            self.x2 += er * g.l2r;
            Pv {
                r: at_tag.r,
                v: at_tag.v + w0 * self.t3,
            }
        } else {
            self.ready = true;
            Pv { r: yr, v: yv }
        };
        self.history[(tag % HISTORY as u64) as usize] = s;
        for k in 1..=lag {
            s = self.rk4(&s);
            self.history[((tag + k) % HISTORY as u64) as usize] = s;
        }
        self.now = s;
        self.frame = frame;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gains::Ml3Gains;

    #[test]
    fn j2_gravity_magnitude_and_direction() {
        let r = Vector3::new(6_628e3, 0.0, 0.0);
        let g = gravity_j2(&r);
        // Equator: |g| = mu/r^2 (1 + 1.5 J2 (R/r)^2) = 9.0733 * 1.0015.
        let expect = MU / (r.x * r.x) * (1.0 + 1.5 * J2 * (R_E / r.x).powi(2));
        assert!((g.norm() - expect).abs() < 1e-12 && g.x < 0.0);
    }

    /// Truth: J2 orbit plus a constant unmodelled acceleration (class D^(2)); fixes at 1 Hz,
    /// 2 frames late, with uniform noise of std `sr` (m) and `sv` (m/s). Returns the errors
    /// of position, velocity, LORF (matrix norm) and unmodelled acceleration after 2000 s.
    fn track(sr: f64, sv: f64) -> (f64, f64, f64, f64) {
        let t = 0.1;
        let g = Ml3Gains::from_eigenvalues(&[0.97, 0.975, 0.98, 0.985], 1.0);
        let mut est = Ml3::new(g, t, 1.0);
        let extra = Vector3::new(2e-5, -1e-5, 5e-6);
        let mut truth = Pv {
            r: Vector3::new(6_628e3, 0.0, 0.0),
            v: Vector3::new(0.0, -900.0, 7_700.0),
        };
        let prop = |s: &Pv| {
            let h = t;
            let acc = |r: &Vector3<f64>| gravity_j2(r) + extra;
            let (r1, v1) = (s.v, acc(&s.r));
            let (r2, v2) = (s.v + v1 * (0.5 * h), acc(&(s.r + r1 * (0.5 * h))));
            let (r3, v3) = (s.v + v2 * (0.5 * h), acc(&(s.r + r2 * (0.5 * h))));
            let (r4, v4) = (s.v + v3 * h, acc(&(s.r + r3 * h)));
            Pv {
                r: s.r + (r1 + (r2 + r3) * 2.0 + r4) * (h / 6.0),
                v: s.v + (v1 + (v2 + v3) * 2.0 + v4) * (h / 6.0),
            }
        };
        let mut past = [truth; HISTORY];
        let mut seed = 1u64;
        let mut noise = |s: f64| {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            s * (((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0) * 3f64.sqrt()
        };
        for i in 0..20_000u64 {
            past[(i % HISTORY as u64) as usize] = truth;
            let fix = (i % 10 == 2).then(|| {
                let tag = i - 2;
                let p = past[(tag % HISTORY as u64) as usize];
                let n = Vector3::new(noise(sr), noise(sr), noise(sr));
                let m = Vector3::new(noise(sv), noise(sv), noise(sv));
                (tag, p.r + n, p.v + m)
            });
            est.step(i, fix).unwrap();
            truth = prop(&truth);
        }
        let (r, v) = est.state();
        let tr = past[(19_999 % HISTORY as u64) as usize];
        (
            (r - tr.r).norm(),
            (v - tr.v).norm(),
            (lorf(&r, &v) - lorf(&tr.r, &tr.v)).norm(),
            (est.gravity_residual() - extra).norm(),
        )
    }

    #[test]
    fn learns_unmodelled_acceleration_exactly_without_noise() {
        let (dr, dv, _, dx) = track(0.0, 0.0);
        // A constant is in D^(2): all errors converge (eigenvalues <= 0.985 over 2000 fixes).
        assert!(dr < 1e-6 && dv < 1e-8 && dx < 1e-10, "{dr:e} {dv:e} {dx:e}");
    }

    #[test]
    fn tracks_the_orbit_from_noisy_late_fixes() {
        let (dr, dv, de, _) = track(2.0, 0.02);
        // Bandwidth ~4 mHz on 2 m / 2 cm/s noise at 1 Hz: errors of ~1 m and ~1 cm/s;
        // allow 5 m and 5 cm/s. The LORF direction error is what the attitude sees: 2e-5 is
        // 20 times below TABLE 1's 370 urad attitude RMS.
        assert!(dr < 5.0, "position error {dr}");
        assert!(dv < 0.05, "velocity error {dv}");
        assert!(de < 2e-5, "LORF error {de:e}");
    }
}
