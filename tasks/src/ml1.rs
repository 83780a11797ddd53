//! ML1 (eq. 27-30): the static noise estimator of one gradiometer axis and its embedded model.
//!
//! Embedded model of one axis (eq. 16, 19): `y0(i+1) = u(i) + d(i)` (the gradiometer's
//! one-sample delay), `d = w0 + x1`, `x1(i+1) = x1 + x2 + w1`, `x2(i+1) = x2 + w2` (class
//! D^(2)). The measurement law estimates the driving noise from the output error,
//! `w = L e`, `e = y - y0_hat`.

use crate::gains::Ml1Gains;

/// State of one axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ml1Axis {
    gains: Ml1Gains,
    /// Predicted measurement for the current frame.
    y0: f64,
    x1: f64,
    x2: f64,
    /// Last output error.
    e: f64,
    /// Noise estimates of this frame.
    w: [f64; 3],
}

impl Ml1Axis {
    /// Axis at rest.
    pub const fn new(gains: Ml1Gains) -> Self {
        Self {
            gains,
            y0: 0.0,
            x1: 0.0,
            x2: 0.0,
            e: 0.0,
            w: [0.0; 3],
        }
    }

    /// Measurement law for frame i: `y = Some(measurement)`, or `None` to run on prediction.
    /// Returns the disturbance estimate d_hat(i) = x1 + w0 acting over the coming frame.
    #[inline]
    pub fn measure(&mut self, y: Option<f64>) -> f64 {
        self.e = match y {
            Some(y) => y - self.y0,
            None => 0.0,
        };
        let g = &self.gains;
        self.w = [g.l0 * self.e, g.l1 * self.e, g.l2 * self.e];
        self.x1 + self.w[0]
    }

    /// Embedded-model update with the command `u` actually applied over the coming frame
    /// (after limits and allocation), in the axis' acceleration units.
    #[inline]
    pub fn update(&mut self, u: f64) {
        self.y0 = u + self.x1 + self.w[0];
        self.x1 += self.x2 + self.w[1];
        self.x2 += self.w[2];
    }

    /// Output error of the last measurement.
    pub fn error(&self) -> f64 {
        self.e
    }

    /// Disturbance estimate `x1` (the drift part of d).
    pub fn drift(&self) -> f64 {
        self.x1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Close the drag-free loop of one axis around the EM itself with disturbance `d(i)`;
    /// returns the residual acceleration a(i+1) = u(i) + d(i) per frame.
    fn run(d: impl Fn(usize) -> f64, n: usize) -> [f64; 2] {
        let mut ax = Ml1Axis::new(Ml1Gains::from_eigenvalues(&[0.5, 0.55, 0.6]));
        let mut y = 0.0;
        let mut worst_late: f64 = 0.0;
        let mut last = 0.0;
        for i in 0..n {
            let dh = ax.measure(Some(y));
            let u = -dh;
            ax.update(u);
            y = u + d(i);
            if i > n / 2 {
                worst_late = worst_late.max(y.abs());
            }
            last = y;
        }
        [worst_late, last]
    }

    #[test]
    fn tracks_each_disturbance_class() {
        // D^(2) contains steps and ramps exactly: the residual converges to zero (round-off).
        let [w, _] = run(|_| 1e-5, 400);
        assert!(w < 1e-18, "step residual {w:e}");
        let [w, _] = run(|i| 1e-7 * i as f64, 400);
        assert!(w < 1e-15, "ramp residual {w:e}");
        // A parabola is outside D^(2) (it needs a third integrator): the residual settles at
        // the final value 2c / l2 of the sensitivity, l2 = 0.5 * 0.45 * 0.4 = 0.09.
        let [_, last] = run(|i| 1e-9 * (i * i) as f64, 600);
        assert!(
            (last - 2e-9 / 0.09).abs() < 1e-15,
            "parabola residual {last:e}"
        );
        // A slow sinusoid (drag at orbit frequency, 0.18 mHz, 1e-5 m/s^2): the sensitivity at
        // s = j 2 pi f T is |s|^2 / l2 ~ (1.1e-4)^2 / 0.06 = 2e-7, so the residual is ~2e-12.
        let [w, _] = run(
            |i| 1e-5 * (2.0 * core::f64::consts::PI * 1.8e-4 * 0.1 * i as f64).sin(),
            40_000,
        );
        assert!(w < 1e-11, "orbital residual {w:e}");
    }
}
