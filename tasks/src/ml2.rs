//! ML2 (eq. 31-33): the first-order dynamic measurement law of one attitude axis, estimating
//! the angular gradiometer drift d_q from the star-tracker attitude.
//!
//! Embedded model (eq. 17-18 restricted to one Euler axis): `q(i+1) = q + T r`,
//! `r(i+1) = r + T (u + d_q + k)`, `d_q = w0 + x1`, `x1(i+1) = x1 + x2 + w1`,
//! `x2(i+1) = x2 + w2`; `r` is the rate with respect to LORF (Delta omega), `u` the commanded
//! attitude acceleration C_q, `k` the known kinematic coupling at orbit rate. The ML:
//! `w0 = a0 e`, `w1 = a1 e`, `w2 = a2 e + b2 eta`, `eta(i+1) = (1 - beta) eta + e`.

use crate::gains::Ml2Gains;

/// State of one attitude axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ml2Axis {
    gains: Ml2Gains,
    t: f64,
    q: f64,
    r: f64,
    x1: f64,
    x2: f64,
    eta: f64,
    e: f64,
    w: [f64; 3],
}

impl Ml2Axis {
    /// Axis at `q0` (rad) with zero rate and drift.
    pub const fn new(gains: Ml2Gains, t: f64, q0: f64) -> Self {
        Self {
            gains,
            t,
            q: q0,
            r: 0.0,
            x1: 0.0,
            x2: 0.0,
            eta: 0.0,
            e: 0.0,
            w: [0.0; 3],
        }
    }

    /// Axis at attitude `q0`, rate `r0` and drift `d0` with x2 = eta = 0 (the fine ML2 seeded
    /// from the acquisition's estimates, see [`crate::acquisition`]).
    pub const fn seeded(gains: Ml2Gains, t: f64, q0: f64, r0: f64, d0: f64) -> Self {
        Self {
            r: r0,
            x1: d0,
            ..Self::new(gains, t, q0)
        }
    }

    /// Predicted attitude q_hat(i).
    pub fn attitude(&self) -> f64 {
        self.q
    }

    /// Predicted rate Delta omega_hat(i).
    pub fn rate(&self) -> f64 {
        self.r
    }

    /// Drift estimate x1 (the D^(2) state of d_q, without this frame's white estimate w0).
    pub fn drift(&self) -> f64 {
        self.x1
    }

    /// Measurement law for frame i (`None` = no attitude measurement: prediction only).
    /// Returns the drift estimate d_q_hat(i).
    #[inline]
    pub fn measure(&mut self, y: Option<f64>) -> f64 {
        self.e = match y {
            Some(y) => y - self.q,
            None => 0.0,
        };
        let g = &self.gains;
        self.w = [
            g.a0 * self.e,
            g.a1 * self.e,
            g.a2 * self.e + g.b2 * self.eta,
        ];
        self.x1 + self.w[0]
    }

    /// Embedded-model update with the applied attitude acceleration `u` and known input `k`.
    #[inline]
    pub fn update(&mut self, u: f64, k: f64) {
        let d = self.x1 + self.w[0];
        self.q += self.t * self.r;
        self.r += self.t * (u + d + k);
        self.x1 += self.x2 + self.w[1];
        self.x2 += self.w[2];
        self.eta = (1.0 - self.gains.beta) * self.eta + self.e;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gains::AttitudeGains;

    #[test]
    fn estimates_a_constant_drift_and_holds_attitude() {
        // The plant's true angular acceleration is C_q + d with d = -1e-6 rad/s^2 (the
        // gradiometer bias the drag-free loop leaves); measured attitude = truth.
        let t = 0.1;
        let g = Ml2Gains::from_eigenvalues(&[0.995, 0.99, 0.985, 0.98, 0.97], t);
        let k = AttitudeGains::from_eigenvalues(&[0.99, 0.985], t);
        let mut ax = Ml2Axis::new(g, t, 0.0);
        let (mut q, mut r) = (0.0f64, 0.0f64);
        let d = -1e-6;
        let mut dq = 0.0;
        for _ in 0..20_000 {
            ax.measure(Some(q));
            dq = ax.drift();
            let c = -k.k1 * ax.attitude() - k.k2 * ax.rate() - dq;
            ax.update(c, 0.0);
            q += t * r;
            r += t * (c + d);
        }
        // Converged: the drift is estimated (d_q = d), attitude and rate regulated to zero.
        assert!((dq - d).abs() < 1e-12, "d_q {dq:e}");
        assert!(q.abs() < 1e-10 && r.abs() < 1e-11, "q {q:e} r {r:e}");
    }
}
