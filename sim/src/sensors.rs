//! Sensors of eq. 9-12: gradiometer, GPS and two cold-redundant star trackers; and the
//! as-flown mode's magnetometer.

use nalgebra::{UnitQuaternion, Vector3};

use crate::config::frames_of;
use crate::config::{GpsConfig, GradiometerConfig, MagnetometerConfig, StarTrackerConfig};
use crate::noise::{GradiometerAxis, GradiometerSpec, White};
use crate::rng::Streams;
use dfac_ipc::FRAME_PERIOD_S;

const AXES: [&str; 3] = ["x", "y", "z"];

/// Six-axis gradiometer (eq. 9): y_h(i) = F_h a_h(i) + v_h(i) + b_h(i). F_h is the mean over
/// the past frame (the one-sample delay of eq. 16 for a zero-order-held command) through the
/// readout low-pass (1 - p) / (1 - p z^-1): the embedded model's z^-1 is then only nominal.
#[derive(Clone, Debug)]
pub struct Gradiometer {
    /// Linear axes x, y, z.
    pub linear: [GradiometerAxis; 3],
    /// Angular axes x, y, z.
    pub angular: [GradiometerAxis; 3],
    /// Readout pole p = exp(-T / tau) (0 = ideal frame mean).
    pole: f64,
    /// Readout filter states (linear x, y, z, angular x, y, z); `None` until the first frame.
    state: Option<[f64; 6]>,
}

impl Gradiometer {
    /// From scenario parameters.
    pub fn new(cfg: &GradiometerConfig, streams: &Streams) -> Self {
        let axis = |kind: &str, c: usize, s0: f64, bias_sigma: f64| {
            let spec = GradiometerSpec {
                s0,
                f_lo: cfg.corner_low_hz,
                f_hi: cfg.corner_high_hz,
                t: FRAME_PERIOD_S,
                bias_sigma,
            };
            GradiometerAxis::new(&spec, streams, &format!("grad.{kind}.{}", AXES[c]))
        };
        let tau = cfg.readout_time_constant_s;
        Self {
            linear: core::array::from_fn(|c| axis("lin", c, cfg.linear_noise, cfg.linear_bias)),
            angular: core::array::from_fn(|c| axis("ang", c, cfg.angular_noise, cfg.angular_bias)),
            pole: if tau > 0.0 {
                (-FRAME_PERIOD_S / tau).exp()
            } else {
                0.0
            },
            state: None,
        }
    }

    /// Measure the frame-mean linear and angular accelerations (body axes). The readout
    /// filter starts settled on the first frame's input.
    pub fn measure(&mut self, a_lin: &Vector3<f64>, a_ang: &Vector3<f64>) -> ([f64; 3], [f64; 3]) {
        let input = [a_lin.x, a_lin.y, a_lin.z, a_ang.x, a_ang.y, a_ang.z];
        let p = self.pole;
        let state = self.state.get_or_insert(input);
        for (s, u) in state.iter_mut().zip(input) {
            *s = p * *s + (1.0 - p) * u;
        }
        let out = *state;
        (
            core::array::from_fn(|c| out[c] + self.linear[c].sample()),
            core::array::from_fn(|c| out[3 + c] + self.angular[c].sample()),
        )
    }
}

/// One GPS fix on its way to the receiver output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GpsFix {
    /// Sim time of sampling (the time tag), s.
    pub time: f64,
    /// Measured position y_r, J2000, m.
    pub position: [f64; 3],
    /// Measured velocity y_v, J2000, m/s.
    pub velocity: [f64; 3],
}

/// GPS receiver (eq. 10): samples every `period` frames, delivers `latency` frames later.
#[derive(Clone, Debug)]
pub struct Gps {
    period: u64,
    latency: u64,
    pending: Option<(u64, GpsFix)>,
    pos_noise: [White; 3],
    vel_noise: [White; 3],
    outage: [f64; 2],
}

impl Gps {
    /// From scenario parameters (already validated).
    pub fn new(cfg: &GpsConfig, streams: &Streams) -> Self {
        let period = frames_of("plant.gps.period_s", cfg.period_s, false).unwrap_or(10);
        let latency = frames_of("plant.gps.latency_s", cfg.latency_s, true).unwrap_or(0);
        Self {
            period,
            latency,
            pending: None,
            pos_noise: core::array::from_fn(|c| {
                White::from_sigma(
                    cfg.position_sigma_m,
                    streams.gauss(&format!("gps.pos.{}", AXES[c])),
                )
            }),
            vel_noise: core::array::from_fn(|c| {
                White::from_sigma(
                    cfg.velocity_sigma_m_s,
                    streams.gauss(&format!("gps.vel.{}", AXES[c])),
                )
            }),
            outage: cfg.outage_s,
        }
    }

    /// Frame `i` with true state (r, v) at t_i: samples when `i` is a multiple of the period,
    /// and returns the fix whose delivery frame is `i`, if any. Latency < period, so at most
    /// one fix is in flight.
    pub fn frame(&mut self, i: u64, r: &Vector3<f64>, v: &Vector3<f64>) -> Option<GpsFix> {
        if i.is_multiple_of(self.period) {
            let fix = GpsFix {
                time: i as f64 * FRAME_PERIOD_S,
                position: core::array::from_fn(|c| r[c] + self.pos_noise[c].sample()),
                velocity: core::array::from_fn(|c| v[c] + self.vel_noise[c].sample()),
            };
            self.pending = Some((i + self.latency, fix));
        }
        let t = i as f64 * FRAME_PERIOD_S;
        let out = t >= self.outage[0] && t < self.outage[1];
        match self.pending {
            Some((due, fix)) if due == i => {
                self.pending = None;
                // The noise is drawn during an outage too, so it changes no later sample.
                (!out).then_some(fix)
            }
            _ => None,
        }
    }
}

/// One star tracker unit: fixed misalignment and white noise (eq. 11).
#[derive(Clone, Debug)]
struct StarTracker {
    misalignment: UnitQuaternion<f64>,
    noise: [White; 3],
}

impl StarTracker {
    fn new(name: &str, sigma_urad: &[f64; 3], mis_urad: f64, streams: &Streams) -> Self {
        let mut m = streams.gauss(&format!("stu.{name}.misalignment"));
        let mis = Vector3::new(m.sample(), m.sample(), m.sample()) * mis_urad * 1e-6;
        Self {
            misalignment: UnitQuaternion::from_scaled_axis(mis),
            noise: core::array::from_fn(|c| {
                White::from_sigma(
                    sigma_urad[c] * 1e-6,
                    streams.gauss(&format!("stu.{name}.noise.{}", AXES[c])),
                )
            }),
        }
    }

    /// Q_S = Q (x) Q_Sv with Q_Sv = misalignment (x) noise (small rotations in body axes).
    fn measure(&mut self, q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
        let n = Vector3::new(
            self.noise[0].sample(),
            self.noise[1].sample(),
            self.noise[2].sample(),
        );
        q * self.misalignment * UnitQuaternion::from_scaled_axis(n)
    }
}

/// Two units in cold redundancy: A active until the switch time, then B after its warm-up.
#[derive(Clone, Debug)]
pub struct StarTrackers {
    units: [StarTracker; 2],
    switch_frame: Option<u64>,
    outage_frames: u64,
}

impl StarTrackers {
    /// From scenario parameters.
    pub fn new(cfg: &StarTrackerConfig, streams: &Streams) -> Self {
        Self {
            units: [
                StarTracker::new("a", &cfg.noise_a_urad, cfg.misalignment_urad, streams),
                StarTracker::new("b", &cfg.noise_b_urad, cfg.misalignment_urad, streams),
            ],
            switch_frame: (cfg.switch_at_s >= 0.0)
                .then(|| (cfg.switch_at_s / FRAME_PERIOD_S).ceil() as u64),
            outage_frames: (cfg.switch_outage_s / FRAME_PERIOD_S).ceil() as u64,
        }
    }

    /// Frame `i`: (active unit, its quaternion if it delivers one). Only the active unit draws
    /// noise, so the inactive unit's stream is untouched until it is switched on.
    pub fn frame(&mut self, i: u64, q: &UnitQuaternion<f64>) -> (u32, Option<UnitQuaternion<f64>>) {
        match self.switch_frame {
            Some(s) if i >= s => {
                if i < s + self.outage_frames {
                    (1, None)
                } else {
                    (1, Some(self.units[1].measure(q)))
                }
            }
            _ => (0, Some(self.units[0].measure(q))),
        }
    }
}

/// Three-axis magnetometer (as-flown mode): B_meas = (I + [e x]) B + bias + noise, all in body
/// axes, with a fixed small misalignment e and a constant bias drawn per run.
#[derive(Clone, Debug)]
pub struct Magnetometer {
    misalignment: Vector3<f64>,
    bias: Vector3<f64>,
    noise: [White; 3],
}

impl Magnetometer {
    /// From scenario parameters (streams `mag.misalignment`, `mag.bias`, `mag.noise.<axis>`).
    pub fn new(cfg: &MagnetometerConfig, streams: &Streams) -> Self {
        let mut m = streams.gauss("mag.misalignment");
        let misalignment =
            Vector3::new(m.sample(), m.sample(), m.sample()) * cfg.misalignment_mrad * 1e-3;
        let mut b = streams.gauss("mag.bias");
        let bias = Vector3::new(b.sample(), b.sample(), b.sample()) * cfg.bias_nt * 1e-9;
        Self {
            misalignment,
            bias,
            noise: core::array::from_fn(|c| {
                White::from_sigma(
                    cfg.noise_nt * 1e-9,
                    streams.gauss(&format!("mag.noise.{}", AXES[c])),
                )
            }),
        }
    }

    /// The reading for the true field `b` (body axes, T).
    pub fn measure(&mut self, b: &Vector3<f64>) -> [f64; 3] {
        let n = Vector3::new(
            self.noise[0].sample(),
            self.noise[1].sample(),
            self.noise[2].sample(),
        );
        (b + self.misalignment.cross(b) + self.bias + n).into()
    }
}
