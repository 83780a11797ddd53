//! Discrete-time noise processes at the frame rate, with their exact one-sided PSDs.
//!
//! Shapes are specified as root PSDs (the paper's "PSD"). Each process states the exact PSD of
//! the discrete sequence it generates, which the tests check on long series:
//! - white: `S(f) = sigma sqrt(2T)`;
//! - random walk `x_i = x_{i-1} + s w_i`: `S(f) = s sqrt(2T) / (2 sin(pi f T))`, i.e. 1/f;
//! - second difference of white `s (w_i - 2 w_{i-1} + w_{i-2})`: `S(f) = s sqrt(2T) (2 sin(pi f T))^2`,
//!   i.e. f^2 below a few Hz (at Nyquist it is 0.41 of the continuous f^2 law);
//! - first-order Gauss-Markov, exact discretisation of `tau x' = -x + w`.

use std::f64::consts::PI;

use crate::rng::{Gauss, Streams};

/// Spectrum of one gradiometer axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GradiometerSpec {
    /// Flat root-PSD level in the MBW, units/rtHz.
    pub s0: f64,
    /// 1/f corner, Hz.
    pub f_lo: f64,
    /// f^2 corner, Hz.
    pub f_hi: f64,
    /// Sample period, s.
    pub t: f64,
    /// Std of the random constant bias.
    pub bias_sigma: f64,
}

/// Gradiometer noise of one axis (eq. 9): flat level `s0` in the MBW, drift (random walk) with
/// a 1/f root PSD that equals `s0` at `f_lo`, and an f^2 component that equals `s0` at `f_hi`:
/// `S(f) ~ s0 sqrt(1 + (f_lo/f)^2 + (f/f_hi)^4)`; plus a random constant bias.
#[derive(Clone, Debug)]
pub struct GradiometerAxis {
    white_sigma: f64,
    walk_sigma: f64,
    diff_sigma: f64,
    bias: f64,
    walk: f64,
    w1: f64,
    w2: f64,
    g_white: Gauss,
    g_walk: Gauss,
    g_diff: Gauss,
}

impl GradiometerAxis {
    /// An axis of the given spectrum; its four independent streams (bias, high-frequency,
    /// white, drift) are `<streams_prefix>.bias`, `.hf`, `.white`, `.drift`.
    pub fn new(spec: &GradiometerSpec, streams: &Streams, streams_prefix: &str) -> Self {
        let g = |p: &str| streams.gauss(&format!("{streams_prefix}.{p}"));
        let (mut g_bias, mut g_diff, g_white, g_walk) =
            (g("bias"), g("hf"), g("white"), g("drift"));
        let GradiometerSpec {
            s0,
            f_lo,
            f_hi,
            t,
            bias_sigma,
        } = *spec;
        let root2t = (2.0 * t).sqrt();
        // Random walk: s sqrt(2T)/(2 pi f T) = s0 f_lo/f at low f  =>  s = s0 f_lo 2 pi T / sqrt(2T).
        let walk_sigma = s0 * f_lo * 2.0 * PI * t / root2t;
        // Second difference: s sqrt(2T) (2 pi f T)^2 = s0 (f/f_hi)^2  =>  s = s0 / (sqrt(2T) (2 pi T f_hi)^2).
        let diff_sigma = s0 / (root2t * (2.0 * PI * t * f_hi).powi(2));
        // Prime the differencer so the first outputs are already stationary.
        let w1 = g_diff.sample();
        let w2 = g_diff.sample();
        Self {
            white_sigma: s0 / root2t,
            walk_sigma,
            diff_sigma,
            bias: bias_sigma * g_bias.sample(),
            walk: 0.0,
            w1,
            w2,
            g_white,
            g_walk,
            g_diff,
        }
    }

    /// The random constant bias drawn for this axis.
    pub fn bias(&self) -> f64 {
        self.bias
    }

    /// Next error sample: bias + drift (b_h of eq. 9) + white + f^2 (v_h of eq. 9).
    #[inline]
    pub fn sample(&mut self) -> f64 {
        self.walk += self.walk_sigma * self.g_walk.sample();
        let w = self.g_diff.sample();
        let hf = self.diff_sigma * (w - 2.0 * self.w1 + self.w2);
        self.w2 = self.w1;
        self.w1 = w;
        self.bias + self.walk + self.white_sigma * self.g_white.sample() + hf
    }

    /// Exact one-sided root PSD of [`Self::sample`] minus its bias at frequency `f` (Hz, > 0).
    pub fn root_psd(&self, f: f64, t: f64) -> f64 {
        let two_t = 2.0 * t;
        let s = 2.0 * (PI * f * t).sin();
        let walk = self.walk_sigma.powi(2) * two_t / (s * s);
        let white = self.white_sigma.powi(2) * two_t;
        let diff = self.diff_sigma.powi(2) * two_t * s.powi(4);
        (walk + white + diff).sqrt()
    }
}

/// First-order Gauss-Markov process with std `sigma` and correlation time `tau`, started in
/// its stationary distribution.
#[derive(Clone, Debug)]
pub struct GaussMarkov {
    phi: f64,
    drive: f64,
    x: f64,
    g: Gauss,
}

impl GaussMarkov {
    /// Process sampled every `t` seconds.
    pub fn new(sigma: f64, tau: f64, t: f64, mut g: Gauss) -> Self {
        let phi = (-t / tau).exp();
        let x = sigma * g.sample();
        Self {
            phi,
            drive: sigma * (1.0 - phi * phi).sqrt(),
            x,
            g,
        }
    }

    /// Current value.
    pub fn value(&self) -> f64 {
        self.x
    }

    /// Advance one sample and return the new value.
    #[inline]
    pub fn sample(&mut self) -> f64 {
        self.x = self.phi * self.x + self.drive * self.g.sample();
        self.x
    }
}

/// White noise of a given root PSD (units/rtHz) at sample period `t`: std `S / sqrt(2T)`.
#[derive(Clone, Debug)]
pub struct White {
    sigma: f64,
    g: Gauss,
}

impl White {
    /// From a one-sided root PSD level.
    pub fn from_root_psd(root_psd: f64, t: f64, g: Gauss) -> Self {
        Self::from_sigma(root_psd / (2.0 * t).sqrt(), g)
    }

    /// From a per-sample standard deviation.
    pub fn from_sigma(sigma: f64, g: Gauss) -> Self {
        Self { sigma, g }
    }

    /// Next sample.
    #[inline]
    pub fn sample(&mut self) -> f64 {
        self.sigma * self.g.sample()
    }
}
