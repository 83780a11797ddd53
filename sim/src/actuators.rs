//! Actuators of eq. 8: the ion thruster assembly (ITA) and eight micro-thrusters (MTA).
//!
//! MTA geometry (our design; the paper's MTAs never flew): two rings of four thrusters at
//! x = +-arm, radius rho, azimuths 0, 90, 180, 270 deg about x. Each thrust points radially
//! inward, canted by `cant` towards the tangential direction, positive sense on the front ring
//! and negative on the rear. Inward radial thrusts give lateral force and (through the arm)
//! pitch and yaw; the cant gives roll. By symmetry equal thrusts on all eight cancel exactly, so
//! the all-ones vector spans part of the null space of B_m: a strictly positive null-space
//! vector, which with rank 5 makes every wrench reachable with non-negative thrusts.

use nalgebra::{SMatrix, Vector3};

use crate::config::{ItaConfig, MtaConfig};
use crate::noise::White;
use crate::rng::Streams;
use dfac_ipc::{FRAME_PERIOD_S, N_MTA};

/// One thruster: where it acts and which way it pushes (body axes, unit vector).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Thruster {
    /// Point of application, m.
    pub position: Vector3<f64>,
    /// Unit direction of the force on the spacecraft.
    pub direction: Vector3<f64>,
}

impl Thruster {
    /// Torque about the COM per newton of thrust.
    pub fn torque_per_newton(&self) -> Vector3<f64> {
        self.position.cross(&self.direction)
    }
}

/// The eight MTAs.
#[derive(Clone, Debug)]
pub struct MtaGeometry {
    /// Thrusters, front ring first (azimuth 0, 90, 180, 270 deg), then rear.
    pub thrusters: [Thruster; N_MTA],
}

impl MtaGeometry {
    /// The two-ring design from its scenario parameters.
    pub fn new(cfg: &MtaConfig) -> Self {
        Self::design(cfg.arm_m, cfg.radius_m, cfg.cant_deg)
    }

    /// The two-ring design: rings at x = +-`arm` (m), radius `radius` (m), cant in degrees.
    pub fn design(arm: f64, radius: f64, cant_deg: f64) -> Self {
        let cant = cant_deg.to_radians();
        let mut thrusters = [Thruster {
            position: Vector3::zeros(),
            direction: Vector3::x(),
        }; N_MTA];
        for (k, t) in thrusters.iter_mut().enumerate() {
            let (x, sense) = if k < 4 { (arm, 1.0) } else { (-arm, -1.0) };
            let az = (k % 4) as f64 * std::f64::consts::FRAC_PI_2;
            let (s, c) = az.sin_cos();
            let e_r = Vector3::new(0.0, c, s);
            let e_t = Vector3::new(0.0, -s, c);
            t.position = Vector3::new(x, 0.0, 0.0) + radius * e_r;
            t.direction = -cant.cos() * e_r + sense * cant.sin() * e_t;
        }
        Self { thrusters }
    }

    /// Each unit's thrust direction tilted by `deg` about an axis normal to it, the axis's
    /// direction in that plane drawn from the stream `mta.<k>.misalignment`.
    pub fn misaligned(mut self, deg: f64, streams: &Streams) -> Self {
        for (k, t) in self.thrusters.iter_mut().enumerate() {
            let mut g = streams.gauss(&format!("mta.{k}.misalignment"));
            let d = t.direction;
            let e1 = d
                .cross(&Vector3::x())
                .try_normalize(1e-9)
                .unwrap_or(Vector3::y());
            let e2 = d.cross(&e1);
            let (a, b) = (g.sample(), g.sample());
            let axis = nalgebra::Unit::new_normalize(a * e1 + b * e2);
            t.direction = nalgebra::Rotation3::from_axis_angle(&axis, deg.to_radians()) * d;
        }
        self
    }

    /// B_m of eq. 24-25 in force/torque units: rows (F_y, F_z, C_x, C_y, C_z) per newton of
    /// each thruster.
    pub fn wrench_matrix(&self) -> SMatrix<f64, 5, N_MTA> {
        let mut b = SMatrix::<f64, 5, N_MTA>::zeros();
        for (k, t) in self.thrusters.iter().enumerate() {
            let c = t.torque_per_newton();
            b.set_column(
                k,
                &nalgebra::Vector5::new(t.direction.y, t.direction.z, c.x, c.y, c.z),
            );
        }
        b
    }
}

/// A first-order thrust response, applied exactly in the mean over each frame: for a target
/// `u` held over the frame from the level `x`, the frame delivers the impulse of
/// `u + (x - u) exp(-t / tau)`, i.e. the mean `u + (x - u) k`, `k = tau / T (1 - exp(-T / tau))`,
/// and ends at `u + (x - u) exp(-T / tau)`. The shape inside the 0.1 s frame is below what any
/// sensor resolves (the gradiometer integrates over the frame), so the frame mean is what
/// the dynamics are driven with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lag {
    decay: f64,
    mean_share: f64,
}

impl Lag {
    /// Time constant `tau`, s (0 = instantaneous).
    pub fn new(tau: f64) -> Self {
        if tau > 0.0 {
            let decay = (-FRAME_PERIOD_S / tau).exp();
            Self {
                decay,
                mean_share: tau / FRAME_PERIOD_S * (1.0 - decay),
            }
        } else {
            Self {
                decay: 0.0,
                mean_share: 0.0,
            }
        }
    }

    /// Frame mean for target `u` from level `x`; `x` becomes the level at the frame end.
    #[inline]
    pub fn frame(&self, x: &mut f64, u: f64) -> f64 {
        let mean = u + (*x - u) * self.mean_share;
        *x = u + (*x - u) * self.decay;
        mean
    }
}

/// The ITA: range, resolution, slew limit, noise and a misaligned, offset thrust line.
#[derive(Clone, Debug)]
pub struct Ita {
    min: f64,
    max: f64,
    resolution: f64,
    slew_per_frame: f64,
    /// Geometry of the thrust line.
    pub thruster: Thruster,
    noise: White,
    /// Last limited command (before noise), for the slew limit.
    last: Option<f64>,
    scale: f64,
    lag: Lag,
    /// Thrust level at the end of the last frame (the lag's state).
    level: Option<f64>,
}

impl Ita {
    /// From scenario parameters; `streams` supplies the noise.
    pub fn new(cfg: &ItaConfig, streams: &Streams) -> Self {
        let tilt = cfg.misalignment_deg.to_radians();
        let az = cfg.misalignment_azimuth_deg.to_radians();
        let direction = Vector3::new(tilt.cos(), tilt.sin() * az.cos(), tilt.sin() * az.sin());
        Self {
            min: cfg.thrust_range_mn[0] * 1e-3,
            max: cfg.thrust_range_mn[1] * 1e-3,
            resolution: cfg.resolution_un * 1e-6,
            slew_per_frame: cfg.slew_mn_s * 1e-3 * FRAME_PERIOD_S,
            thruster: Thruster {
                position: Vector3::from(cfg.position_m),
                direction,
            },
            noise: White::from_root_psd(
                cfg.noise_un_rthz * 1e-6,
                FRAME_PERIOD_S,
                streams.gauss("ita.noise"),
            ),
            last: None,
            scale: cfg.scale_factor,
            lag: Lag::new(cfg.time_constant_s),
            level: None,
        }
    }

    /// Mean thrust delivered over the next frame for command `u` (N): slew-limited from the
    /// last command, clamped to the range, quantised to the resolution (the electronics),
    /// times the scale factor, plus noise, through the first-order response (from the first
    /// command's level at start). A non-finite command holds the last one.
    pub fn deliver(&mut self, u: f64) -> f64 {
        let target = self.target(u);
        let level = self.level.get_or_insert(target);
        self.lag.frame(level, target)
    }

    fn target(&mut self, u: f64) -> f64 {
        let mut u = if u.is_finite() {
            u
        } else {
            self.last.unwrap_or(self.min)
        };
        if let Some(last) = self.last {
            u = u.clamp(last - self.slew_per_frame, last + self.slew_per_frame);
        }
        u = u.clamp(self.min, self.max);
        if self.resolution > 0.0 {
            // Nearest step inside the range (the range ends need not be steps).
            let r = self.resolution;
            u = (u / r)
                .round()
                .clamp((self.min / r).ceil(), (self.max / r).floor())
                * r;
        }
        self.last = Some(u);
        (self.scale * u + self.noise.sample()).max(0.0)
    }
}

/// The eight MTAs with their limits and noise.
#[derive(Clone, Debug)]
pub struct Mta {
    /// Geometry (the design, each unit misaligned).
    pub geometry: MtaGeometry,
    max: f64,
    noise: [White; N_MTA],
    scale: [f64; N_MTA],
    lag: Lag,
    level: [f64; N_MTA],
}

impl Mta {
    /// From scenario parameters.
    pub fn new(cfg: &MtaConfig, streams: &Streams) -> Self {
        let noise = core::array::from_fn(|k| {
            White::from_root_psd(
                cfg.noise_un_rthz * 1e-6,
                FRAME_PERIOD_S,
                streams.gauss(&format!("mta.{k}.noise")),
            )
        });
        Self {
            geometry: MtaGeometry::new(cfg).misaligned(cfg.misalignment_deg, streams),
            max: cfg.max_thrust_mn * 1e-3,
            noise,
            scale: cfg.scale_factors,
            lag: Lag::new(cfg.time_constant_s),
            level: [0.0; N_MTA],
        }
    }

    /// Mean thrusts delivered over the next frame for commands `u` (N): clamped to [0, max],
    /// times each unit's scale factor, plus noise, never negative (unidirectional), through
    /// the first-order response (from zero at start). Non-finite commands deliver zero.
    pub fn deliver(&mut self, u: &[f64; N_MTA]) -> [f64; N_MTA] {
        core::array::from_fn(|k| {
            let c = if u[k].is_finite() {
                u[k].clamp(0.0, self.max)
            } else {
                0.0
            };
            let n = self.noise[k].sample();
            let target = if c > 0.0 {
                (self.scale[k] * c + n).max(0.0)
            } else {
                0.0
            };
            self.lag.frame(&mut self.level[k], target)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mta_cfg() -> MtaConfig {
        MtaConfig {
            max_thrust_mn: 1.5,
            noise_un_rthz: 1.0,
            arm_m: 2.5,
            radius_m: 0.5,
            cant_deg: 20.0,
            scale_factors: [1.0; N_MTA],
            misalignment_deg: 0.0,
            time_constant_s: 0.0,
        }
    }

    #[test]
    fn mta_wrench_matrix_rank5_with_positive_null_vector() {
        let b = MtaGeometry::new(&mta_cfg()).wrench_matrix();
        let sv = b.svd(false, false).singular_values;
        let smax = sv.max();
        // Rank 5: every singular value well above round-off of a matrix with entries O(1).
        assert!(sv.iter().all(|&s| s > 1e-3 * smax), "{sv}");
        // The all-ones thrust vector is in the null space: B 1 = 0 to round-off.
        let ones = SMatrix::<f64, N_MTA, 1>::repeat(1.0);
        assert!((b * ones).norm() < 1e-12, "{}", b * ones);
    }

    /// The T5 range, resolution and slew, no noise, no lag, unit scale factor.
    fn ita_cfg() -> ItaConfig {
        ItaConfig {
            thrust_range_mn: [1.0, 20.0],
            resolution_un: 12.0,
            slew_mn_s: 2.5,
            noise_un_rthz: 0.0,
            misalignment_deg: 0.2,
            misalignment_azimuth_deg: 0.0,
            position_m: [-2.6, 0.005, 0.0],
            scale_factor: 1.0,
            time_constant_s: 0.0,
        }
    }

    #[test]
    fn ita_limits_slew_quantisation() {
        let cfg = ita_cfg();
        let mut ita = Ita::new(&cfg, &Streams::new(1));
        // Below range: clamped to min, then to the nearest step inside the range (1 mN is not a
        // multiple of 12 uN: 84 steps = 1.008 mN).
        assert!((ita.deliver(0.0) - 84.0 * 12e-6).abs() < 1e-15);
        // Slew 2.5 mN/s over 0.1 s allows +0.25 mN per frame.
        let u = ita.deliver(10e-3);
        assert!((u - 1.258e-3).abs() < 6e-6, "{u}"); // 1.008 + 0.25 mN, to half a step
        assert_eq!((u / 12e-6).round() * 12e-6, u);
        for _ in 0..200 {
            ita.deliver(30e-3);
        }
        // The largest step inside the range: 1666 x 12 uN = 19.992 mN.
        assert!((ita.deliver(30e-3) - 1666.0 * 12e-6).abs() < 1e-15);
        assert!((ita.deliver(f64::NAN) - 1666.0 * 12e-6).abs() < 1e-15);
        assert!((ita.thruster.direction.norm() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn scale_factors_scale_the_delivered_thrust() {
        let mut ita_cfg = ItaConfig {
            resolution_un: 0.0,
            scale_factor: 0.98,
            ..ita_cfg()
        };
        let mut ita = Ita::new(&ita_cfg, &Streams::new(1));
        assert!((ita.deliver(5e-3) - 0.98 * 5e-3).abs() < 1e-18);
        // The range limits the command, not the thrust: 20 mN commanded gives 19.6 mN.
        ita_cfg.slew_mn_s = 1000.0;
        let mut ita = Ita::new(&ita_cfg, &Streams::new(1));
        ita.deliver(19.9e-3);
        assert!((ita.deliver(30e-3) - 0.98 * 20e-3).abs() < 1e-15);
        let mut cfg = mta_cfg();
        cfg.noise_un_rthz = 0.0;
        cfg.scale_factors = [1.02, 0.98, 1.0, 1.0, 1.0, 1.0, 1.0, 0.5];
        let mut mta = Mta::new(&cfg, &Streams::new(1));
        let d = mta.deliver(&[1e-3; N_MTA]);
        for (k, (d, sf)) in d.iter().zip(cfg.scale_factors).enumerate() {
            assert!((d - sf * 1e-3).abs() < 1e-18, "{k}: {d}");
        }
    }

    #[test]
    fn lag_delivers_the_exact_frame_impulse_and_converges() {
        // Integrate u + (x - u) exp(-t / tau) over the frame by a fine midpoint rule: the
        // mean must match to the rule's error (~(dt / tau)^2 / 24 of the step, < 1e-9).
        let tau = 0.03;
        let lag = Lag::new(tau);
        let (mut x, u) = (2.0, 5.0);
        let n = 100_000;
        let dt = FRAME_PERIOD_S / n as f64;
        let fine: f64 = (0..n)
            .map(|i| u + (x - u) * (-(i as f64 + 0.5) * dt / tau).exp())
            .sum::<f64>()
            / n as f64;
        let mean = lag.frame(&mut x, u);
        assert!((mean - fine).abs() < 1e-9, "{mean} vs {fine}");
        assert!((x - (u + (2.0 - u) * (-FRAME_PERIOD_S / tau).exp())).abs() < 1e-15);
        // Held, it settles on the target; tau = 0 is the ideal zero-order hold.
        for _ in 0..20 {
            lag.frame(&mut x, u);
        }
        assert!((x - u).abs() < 1e-12);
        let mut y = 1.0;
        assert_eq!(Lag::new(0.0).frame(&mut y, 3.0), 3.0);
    }

    #[test]
    fn misalignment_tilts_every_unit_by_the_angle_and_keeps_rank() {
        let design = MtaGeometry::new(&mta_cfg());
        let tilted = MtaGeometry::new(&mta_cfg()).misaligned(0.5, &Streams::new(3));
        for (a, b) in design.thrusters.iter().zip(&tilted.thrusters) {
            let angle = a.direction.angle(&b.direction).to_degrees();
            assert!((angle - 0.5).abs() < 1e-9, "{angle}");
            assert!((b.direction.norm() - 1.0).abs() < 1e-12);
        }
        let sv = tilted.wrench_matrix().svd(false, false).singular_values;
        assert!(sv.iter().all(|&s| s > 1e-3 * sv.max()), "{sv}");
    }
}

/// Three magnetic torquers along body x, y, z (as-flown mode): each rod's dipole is its
/// command saturated at the range and quantised to the resolution, plus a constant residual
/// magnetisation. Their torque is m x B (the plant computes it with the field of each RK stage).
#[derive(Clone, Debug)]
pub struct Torquers {
    max: f64,
    resolution: f64,
    residual: [f64; 3],
}

impl Torquers {
    /// From scenario parameters; the residual of rod k from the stream `mtq.<k>.residual`.
    pub fn new(cfg: &crate::config::TorquerConfig, streams: &Streams) -> Self {
        let residual = core::array::from_fn(|k| {
            let u = streams.uniform(&format!("mtq.{k}.residual"));
            cfg.residual_fraction * cfg.max_dipole_am2 * (2.0 * u - 1.0)
        });
        Self {
            max: cfg.max_dipole_am2,
            resolution: cfg.resolution_am2,
            residual,
        }
    }

    /// The residual dipole of each rod, A m^2.
    pub fn residual(&self) -> [f64; 3] {
        self.residual
    }

    /// The dipole the rods produce for command `u` (A m^2): a non-finite command is a zero
    /// current (the rod keeps only its residual).
    pub fn deliver(&self, u: &[f64; 3]) -> Vector3<f64> {
        Vector3::from(core::array::from_fn::<f64, 3, _>(|k| {
            let c = if u[k].is_finite() {
                u[k].clamp(-self.max, self.max)
            } else {
                0.0
            };
            let c = if self.resolution > 0.0 {
                let r = self.resolution;
                (c / r)
                    .round()
                    .clamp((-self.max / r).ceil(), (self.max / r).floor())
                    * r
            } else {
                c
            };
            c + self.residual[k]
        }))
    }
}
