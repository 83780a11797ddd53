//! Acquisition: the attitude loops (ML2, eq. 31-33, and the attitude law, eq. 26) start on a
//! fast eigenvalue set and hand over to the fine-pointing sets on a fixed timeline.
//!
//! Why: at start-up ML2 does not know the angular gradiometer bias b (a random constant per
//! axis). The drag-free angular loop zeroes the *measured* angular acceleration, so the true one
//! is -b and integrates into attitude until ML2's drift state d_q has learned it. At the
//! fine-pointing bandwidth (~1 mHz) that takes ~3000 s and q swings by ~0.1 rad, far outside
//! eq. 12's small-angle premise. A set ~10x faster learns d_q in tens of seconds; the excursion
//! scales as b / omega^2, so it falls by ~100x.
//!
//! Handover. Switching one ML2 from the fast to the fine gains is not bumpless: the fast
//! loop's states carry its own, larger, noise (d_q ~4e-7 rad/s^2 and its drift x2 from the
//! 100 urad boresight star-tracker noise), and the fine loop turns a d_q error into ~7e4 s^2
//! times it of attitude (a staged or continuous blend of the gains fares no better: with five
//! poles clustered near z = 1 the time-varying loop is not stable unless it varies over many
//! fine time constants). So the fine ML2 runs beside the fast one as a shadow observer:
//!
//! 1. from ML2's start (first star-tracker fix with the LORF reference ready) to `seed_s`, the
//!    fast ML2 and attitude law control; over the last `bias_window_s` of it the fast ML2's
//!    d_q output (x1 + w0) is averaged: by the embedded model's own update that mean equals
//!    the change of its rate estimate over the window minus the known inputs, i.e. the mean
//!    angular acceleration the commands did not explain, which is the bias;
//! 2. at `seed_s` the fine ML2 is started from the fast ML2's attitude and rate and that mean
//!    d_q (x2 = eta = 0), and runs on the same measurements and commands: its estimation error
//!    does not depend on which ML2 controls (separation), so it converges undisturbed;
//! 3. at `handover_s` the fine ML2 (its whole state) and the fine attitude gains take over.
//!
//! The rule is a fixed time from ML2's start, not a convergence test: for these linear loops
//! the settling time does not depend on the bias's size, and a test on the noisy ML2 output
//! error would make the switch instant depend on the noise. Both sets' gains are checked at
//! start-up.

use crate::gains::{attitude_checked, ml2_checked, AttitudeGains, GainError, Loop, Ml2Gains};
use crate::ml2::Ml2Axis;

/// Acquisition tuning: its eigenvalue sets and the handover timeline.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AcquisitionSets {
    /// ML2 set during acquisition (5).
    pub ml2: [f64; 5],
    /// Attitude-law set during acquisition (2).
    pub attitude: [f64; 2],
    /// Averaging window of the fast d_q before `seed_s`, s.
    pub bias_window_s: f64,
    /// Time from ML2's start at which the fine ML2 is seeded, s.
    pub seed_s: f64,
    /// Time from ML2's start at which the fine ML2 and attitude law take over, s.
    pub handover_s: f64,
}

/// Why the acquisition could not be built.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum AcquisitionError {
    /// An acquisition eigenvalue set is refused.
    #[error(transparent)]
    Gains(#[from] GainError),
    /// The timeline is out of order or range.
    #[error("dfac.acquisition.{name} = {value}: {expected}")]
    Timing {
        /// Key within `dfac.acquisition`.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
}

/// Where the acquisition stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// The fast ML2 and attitude law control; the fine ML2 is not started yet.
    Fast,
    /// The fast loops still control; the fine ML2 runs beside them.
    Shadow,
    /// Fine pointing: the acquisition is over.
    Fine,
}

/// The acquisition state: fast gains, the timeline in frames from ML2's start, the bias
/// average and the shadow fine ML2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Acquisition {
    ml2: Ml2Gains,
    attitude: AttitudeGains,
    fine_ml2: Ml2Gains,
    t: f64,
    window_start: u64,
    seed: u64,
    handover: u64,
    frames: u64,
    sum: [f64; 3],
    n: u32,
    bias: Option<[f64; 3]>,
    shadow: Option<[Ml2Axis; 3]>,
    phase: Phase,
}

impl Acquisition {
    /// From the acquisition sets, the fine ML2 gains (already checked) and frame period `t`.
    pub fn new(a: &AcquisitionSets, fine_ml2: Ml2Gains, t: f64) -> Result<Self, AcquisitionError> {
        let timing = |name, value: f64, expected| AcquisitionError::Timing {
            name,
            value,
            expected,
        };
        // At most a day: far beyond any useful acquisition, and frame counts stay exact.
        if !(a.handover_s.is_finite() && a.handover_s <= 86_400.0) {
            return Err(timing("handover_s", a.handover_s, "must be <= 86400 s"));
        }
        if !(a.seed_s.is_finite() && a.seed_s < a.handover_s) {
            return Err(timing("seed_s", a.seed_s, "must be < handover_s"));
        }
        if !(a.bias_window_s.is_finite() && a.bias_window_s > 0.0 && a.bias_window_s <= a.seed_s) {
            return Err(timing(
                "bias_window_s",
                a.bias_window_s,
                "must be > 0 and <= seed_s",
            ));
        }
        let frames = |s: f64| libm::round(s / t) as u64;
        let seed = frames(a.seed_s);
        // Saturating: a degenerate (tiny) frame period must not overflow.
        let handover = frames(a.handover_s).max(seed.saturating_add(1));
        let window_start = seed.saturating_sub(frames(a.bias_window_s).max(1));
        Ok(Self {
            ml2: ml2_checked(Loop::AcquisitionMl2, &a.ml2, t)?,
            attitude: attitude_checked(Loop::AcquisitionAttitude, &a.attitude, t)?,
            fine_ml2,
            t,
            window_start,
            seed,
            handover,
            frames: 0,
            sum: [0.0; 3],
            n: 0,
            bias: None,
            shadow: None,
            phase: Phase::Fast,
        })
    }

    /// The fast ML2 gains.
    pub fn ml2_gains(&self) -> Ml2Gains {
        self.ml2
    }

    /// The fast attitude-law gains.
    pub fn attitude_gains(&self) -> AttitudeGains {
        self.attitude
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The bias estimate (mean fast d_q per axis) the fine ML2 was seeded with.
    pub fn bias(&self) -> Option<[f64; 3]> {
        self.bias
    }

    /// Start of a frame after ML2's first: advance the timeline. Returns the fine ML2 at the
    /// handover frame (the caller replaces its ML2 with it and takes the fine attitude gains);
    /// it exists then, as the handover frame is after the seed frame and both count the same
    /// frames.
    pub fn next_frame(&mut self) -> Option<[Ml2Axis; 3]> {
        if self.phase == Phase::Fine {
            return None;
        }
        self.frames = self.frames.saturating_add(1);
        if self.frames < self.handover {
            return None;
        }
        self.phase = Phase::Fine;
        self.shadow.take()
    }

    /// After the controlling (fast) ML2's measurement law, with its d_q outputs and this
    /// frame's attitude measurement: average, seed the fine ML2, run its measurement law.
    pub fn measured(&mut self, fast: &[Ml2Axis; 3], d_q: [f64; 3], y: Option<[f64; 3]>) {
        if self.phase == Phase::Fine {
            return;
        }
        if (self.window_start..self.seed).contains(&self.frames) {
            for (s, d) in self.sum.iter_mut().zip(d_q) {
                *s += d;
            }
            self.n = self.n.saturating_add(1);
        }
        if self.frames == self.seed && self.shadow.is_none() {
            let n = f64::from(self.n.max(1));
            let bias = self.sum.map(|s| s / n);
            self.bias = Some(bias);
            self.shadow = Some(core::array::from_fn(|c| {
                Ml2Axis::seeded(
                    self.fine_ml2,
                    self.t,
                    fast[c].attitude(),
                    fast[c].rate(),
                    bias[c],
                )
            }));
            self.phase = Phase::Shadow;
        }
        if let Some(sh) = self.shadow.as_mut() {
            for (c, axis) in sh.iter_mut().enumerate() {
                axis.measure(y.map(|y| y[c]));
            }
        }
    }

    /// Embedded-model update of the shadow fine ML2 with the same inputs as the fast one.
    pub fn update(&mut self, u: [f64; 3], k: [f64; 3]) {
        if let Some(sh) = self.shadow.as_mut() {
            for (c, axis) in sh.iter_mut().enumerate() {
                axis.update(u[c], k[c]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FINE_ML2: [f64; 5] = [0.9995, 0.99945, 0.9994, 0.99935, 0.9993];

    fn sets() -> AcquisitionSets {
        AcquisitionSets {
            ml2: [0.995, 0.9945, 0.994, 0.9935, 0.993],
            attitude: [0.994, 0.992],
            bias_window_s: 300.0,
            seed_s: 600.0,
            handover_s: 2400.0,
        }
    }

    fn acq() -> Acquisition {
        Acquisition::new(&sets(), Ml2Gains::from_eigenvalues(&FINE_ML2, 0.1), 0.1).unwrap()
    }

    /// A double integrator driven by the attitude law plus a constant disturbance `d`,
    /// measured without noise, through the whole acquisition.
    #[test]
    fn learns_the_bias_seeds_the_fine_ml2_and_hands_over_on_time() {
        let t = 0.1;
        let d = [-1e-6, 1.5e-6, -2e-6];
        let mut a = acq();
        let fine_k = AttitudeGains::from_eigenvalues(&[0.9994, 0.9992], t);
        let mut k = a.attitude_gains();
        let mut ml2: [Ml2Axis; 3] = core::array::from_fn(|_| Ml2Axis::new(a.ml2_gains(), t, 0.0));
        let (mut q, mut r) = ([0.0f64; 3], [0.0f64; 3]);
        let mut worst: f64 = 0.0;
        let mut handover = None;
        for i in 0..40_000u64 {
            if i > 0 {
                if let Some(fine) = a.next_frame() {
                    ml2 = fine;
                    k = fine_k;
                    handover = Some(i);
                }
            }
            let mut dq = [0.0; 3];
            for c in 0..3 {
                dq[c] = ml2[c].measure(Some(q[c]));
            }
            a.measured(&ml2, dq, Some(q));
            let u: [f64; 3] = core::array::from_fn(|c| {
                -k.k1 * ml2[c].attitude() - k.k2 * ml2[c].rate() - ml2[c].drift()
            });
            for c in 0..3 {
                ml2[c].update(u[c], 0.0);
                q[c] += t * r[c];
                r[c] += t * (u[c] + d[c]);
                worst = worst.max(q[c].abs());
            }
            a.update(u, [0.0; 3]);
            if i == 6_000 {
                assert_eq!(a.phase(), Phase::Shadow);
                let b = a.bias().unwrap();
                for c in 0..3 {
                    assert!((b[c] - d[c]).abs() < 1e-9, "bias {b:?}");
                }
            }
        }
        assert_eq!(handover, Some(24_000));
        assert_eq!(a.phase(), Phase::Fine);
        // The fast loops hold the excursion to ~0.7 mrad per 1e-6 rad/s^2 (b / omega^2).
        assert!(worst < 1.5e-3, "max |q| {worst:e}");
        // The seeded fine ML2 took over converged: d_q is the disturbance, q a few nrad.
        for c in 0..3 {
            assert!((ml2[c].drift() - d[c]).abs() < 1e-12);
            assert!(q[c].abs() < 1e-8, "q {q:?}");
        }
        assert!(a.next_frame().is_none());
    }

    #[test]
    fn bad_sets_and_timelines_are_refused_with_the_key() {
        let fine = Ml2Gains::from_eigenvalues(&FINE_ML2, 0.1);
        let mut bad = sets();
        bad.ml2[1] = 1.0;
        let e = Acquisition::new(&bad, fine, 0.1).unwrap_err();
        assert!(format!("{e}").contains("dfac.acquisition.ml2_eigenvalues"));
        let mut bad = sets();
        bad.attitude[0] = f64::NAN;
        let e = Acquisition::new(&bad, fine, 0.1).unwrap_err();
        assert!(format!("{e}").contains("dfac.acquisition.attitude_eigenvalues"));
        for (f, key) in [
            (
                AcquisitionSets {
                    handover_s: f64::INFINITY,
                    ..sets()
                },
                "handover_s",
            ),
            (
                AcquisitionSets {
                    seed_s: 2400.0,
                    ..sets()
                },
                "seed_s",
            ),
            (
                AcquisitionSets {
                    bias_window_s: 0.0,
                    ..sets()
                },
                "bias_window_s",
            ),
            (
                AcquisitionSets {
                    bias_window_s: 700.0,
                    ..sets()
                },
                "bias_window_s",
            ),
        ] {
            let e = Acquisition::new(&f, fine, 0.1).unwrap_err();
            let m = format!("{e}");
            assert!(m.contains(&format!("dfac.acquisition.{key}")), "{m}");
        }
    }
}
