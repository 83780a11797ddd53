//! The DFAC: one frame from a [`SensorFrame`] to a [`CommandFrame`] (paper sections IV-V).
//!
//! Order within the frame (ARCHITECTURE.md data flow): input hygiene -> ML3 orbit and LORF
//! reference -> ML1 (six gradiometer axes) -> ML2 (three attitude axes) -> attitude law
//! (eq. 26) -> drag-free law (eq. 25) -> MTA allocation -> embedded-model updates with the
//! commands actually applied.
//!
//! No heap, no panics on any input: every measurement is checked (finite, in range) and a
//! rejected one is replaced by the model's prediction for that frame, counted and flagged.

use nalgebra::{Matrix3, SMatrix, UnitQuaternion, Vector3};

use crate::acquisition::{Acquisition, AcquisitionError, AcquisitionSets, Phase};
use crate::allocation::{AllocationError, Allocator, Demand};
use crate::gains::{AttitudeGains, EigenvalueSets, GainError, Gains};
use crate::ml1::Ml1Axis;
use crate::ml2::Ml2Axis;
use crate::ml3::{lorf, Ml3};
use dfac_ipc::{mode, sensor_valid, CommandFrame, SensorFrame, N_MTA};

/// Health flags of [`CommandFrame::health`].
pub mod health {
    /// Gradiometer linear measurement rejected (non-finite or out of range).
    pub const GRAD_LINEAR_REJECTED: u32 = 1 << 0;
    /// Gradiometer angular measurement rejected.
    pub const GRAD_ANGULAR_REJECTED: u32 = 1 << 1;
    /// GPS fix rejected.
    pub const GPS_REJECTED: u32 = 1 << 2;
    /// Star-tracker quaternion rejected.
    pub const STU_REJECTED: u32 = 1 << 3;
    /// No star-tracker quaternion this frame (outage, switch): attitude on prediction.
    pub const STU_MISSING: u32 = 1 << 4;
    /// No GPS fix for longer than the GPS timeout: LORF on prediction.
    pub const GPS_LOST: u32 = 1 << 5;
    /// The LORF reference is not initialised yet (no GPS fix so far): attitude law idle.
    pub const REFERENCE_NOT_READY: u32 = 1 << 6;
    /// The ITA demand was outside the thrust range: the command is at a range limit.
    pub const ITA_SATURATED: u32 = 1 << 7;
    /// Part of the lateral force demand was dropped by the MTA allocation.
    pub const MTA_FORCE_DROPPED: u32 = 1 << 8;
    /// The torque demand was scaled down by the MTA allocation.
    pub const MTA_TORQUE_SCALED: u32 = 1 << 9;
    /// The active star tracker changed in this frame.
    pub const STU_SWITCHED: u32 = 1 << 10;
    /// The ITA command was slew-rate limited.
    pub const ITA_SLEW_LIMITED: u32 = 1 << 11;
    /// Acquisition: the attitude loops are on their fast sets (the frame's mode is
    /// `ACQUISITION` from frame 0 to the handover to fine pointing).
    pub const ACQUISITION: u32 = 1 << 12;
    /// Acquisition: the fine ML2 runs beside the fast loops, seeded with their bias estimate.
    pub const FINE_SHADOW: u32 = 1 << 13;
}

/// Nominal spacecraft and actuator data the flight software is built with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nominal {
    /// Frame period T, s.
    pub t: f64,
    /// GPS output period, s (the ML3 step).
    pub gps_period: f64,
    /// Mass, kg.
    pub mass: f64,
    /// Principal inertias (the embedded model uses the diagonal), kg m^2.
    pub inertia: [f64; 3],
    /// B_t of eq. 24 in force/torque units: (F_x, F_y, F_z, C_x, C_y, C_z) per unit ITA
    /// command (the believed scale factor, direction and lever arm).
    pub b_ita: [f64; 6],
    /// B_m: (F_y, F_z, C_x, C_y, C_z) per unit command of each MTA (geometry times scale).
    pub b_mta: SMatrix<f64, 5, N_MTA>,
    /// Maximum MTA thrust, N.
    pub mta_max: f64,
    /// ITA range, N.
    pub ita_range: [f64; 2],
    /// ITA slew limit, N/s.
    pub ita_slew: f64,
    /// ITA resolution, N (0 = continuous).
    pub ita_resolution: f64,
}

/// Everything needed to build the DFAC.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DfacConfig {
    /// Eigenvalue sets of every loop (the ML2 and attitude sets are those of fine pointing).
    pub eigenvalues: EigenvalueSets,
    /// Start-up on fast attitude loops and the handover to fine pointing (`None`: the fine
    /// sets from the start).
    pub acquisition: Option<AcquisitionSets>,
    /// Nominal data.
    pub nominal: Nominal,
}

/// Why a DFAC could not be built.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DfacError {
    /// An eigenvalue set is refused.
    #[error(transparent)]
    Gains(#[from] GainError),
    /// The MTA geometry is unusable.
    #[error(transparent)]
    Allocation(#[from] AllocationError),
    /// The acquisition schedule is refused.
    #[error(transparent)]
    Acquisition(#[from] AcquisitionError),
    /// A nominal parameter is not finite and positive.
    #[error("dfac nominal parameter {name} = {value} must be finite and > 0")]
    Nominal {
        /// Parameter name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
}

/// Counters of the input hygiene and saturations (never reset during a run).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Counters {
    /// Frames whose gradiometer linear measurement was rejected.
    pub grad_linear_rejected: u32,
    /// Frames whose gradiometer angular measurement was rejected.
    pub grad_angular_rejected: u32,
    /// GPS fixes rejected.
    pub gps_rejected: u32,
    /// Star-tracker quaternions rejected.
    pub stu_rejected: u32,
    /// Frames without a star-tracker quaternion.
    pub stu_missing: u32,
    /// Frames with the ITA demand outside its range (either end).
    pub ita_saturated: u32,
    /// Frames with the ITA demand above its maximum: drag the thruster cannot compensate.
    pub ita_above_range: u32,
    /// Frames with the ITA command slew-limited.
    pub ita_slew_limited: u32,
    /// Frames with lateral force dropped.
    pub mta_force_dropped: u32,
    /// Frames with torque scaled.
    pub mta_torque_scaled: u32,
    /// Frames in acquisition mode (fast attitude loops in control), from frame 0.
    #[cfg_attr(feature = "serde", serde(default))]
    pub acquisition: u32,
}

// Plausibility limits of the measurements (far outside anything the plant produces).
const MAX_LINEAR: f64 = 1e-3; // m/s^2 (drag/mass is ~1e-5)
const MAX_ANGULAR: f64 = 1e-2; // rad/s^2
const R_MIN: f64 = 6.4e6; // m
const R_MAX: f64 = 8.0e6;
const V_MIN: f64 = 6.0e3; // m/s
const V_MAX: f64 = 9.0e3;
/// GPS silence after which the reference is flagged as lost, frames (30 s at 10 Hz).
const GPS_TIMEOUT_FRAMES: u64 = 300;

/// The DFAC flight software state.
#[derive(Clone, Debug)]
pub struct Dfac {
    nominal: Nominal,
    gains: Gains,
    alloc: Allocator,
    ml1_lin: [Ml1Axis; 3],
    ml1_ang: [Ml1Axis; 3],
    ml2: Option<[Ml2Axis; 3]>,
    /// Start-up on fast attitude loops (`None`: fine pointing from the start).
    acquisition: Option<Acquisition>,
    /// Attitude-law gains in force.
    attitude: AttitudeGains,
    ml3: Ml3,
    ita_last: Option<f64>,
    /// Last command, returned as-is if ever a non-finite value appears (it cannot: defence).
    last_good: CommandFrame,
    last_gps_frame: Option<u64>,
    stu_unit: Option<u32>,
    counters: Counters,
}

fn positive(name: &'static str, value: f64) -> Result<(), DfacError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(DfacError::Nominal { name, value })
    }
}

#[inline]
fn finite3(v: &[f64; 3], max: f64) -> bool {
    v.iter().all(|x| x.is_finite() && x.abs() <= max)
}

impl Dfac {
    /// Build from a configuration: gains from eigenvalues (checked), allocator (checked).
    pub fn new(cfg: &DfacConfig) -> Result<Self, DfacError> {
        let n = cfg.nominal;
        positive("t", n.t)?;
        positive("gps_period", n.gps_period)?;
        positive("mass", n.mass)?;
        for i in n.inertia {
            positive("inertia", i)?;
        }
        positive("ita_range[1]", n.ita_range[1])?;
        // The ITA must push along track: B_tx > 0 (a believed tilt below 90 deg).
        positive("b_ita[0]", n.b_ita[0])?;
        if !n.b_ita.iter().all(|x| x.is_finite()) {
            return Err(DfacError::Nominal {
                name: "b_ita",
                value: f64::NAN,
            });
        }
        positive("ita_slew", n.ita_slew)?;
        // ita_command quantises inside the range: it must hold a resolution step.
        if n.ita_resolution > 0.0 {
            let r = n.ita_resolution;
            if libm::floor(n.ita_range[1] / r) < libm::ceil(n.ita_range[0] / r) {
                return Err(DfacError::Nominal {
                    name: "ita_range (narrower than one resolution step)",
                    value: n.ita_range[1] - n.ita_range[0],
                });
            }
        }
        let gains = Gains::new(&cfg.eigenvalues, n.t, n.gps_period)?;
        let alloc = Allocator::new(n.b_mta, n.mta_max)?;
        let acquisition = match &cfg.acquisition {
            Some(a) => Some(Acquisition::new(a, gains.ml2, n.t)?),
            None => None,
        };
        let attitude = acquisition
            .as_ref()
            .map_or(gains.attitude, |a| a.attitude_gains());
        Ok(Self {
            nominal: n,
            gains,
            alloc,
            ml1_lin: [Ml1Axis::new(gains.ml1_linear); 3],
            ml1_ang: [Ml1Axis::new(gains.ml1_angular); 3],
            ml2: None,
            acquisition,
            attitude,
            ml3: Ml3::new(gains.ml3, n.t, n.gps_period),
            ita_last: None,
            last_good: CommandFrame::default(),
            last_gps_frame: None,
            stu_unit: None,
            counters: Counters::default(),
        })
    }

    /// The gains in use.
    pub fn gains(&self) -> &Gains {
        &self.gains
    }

    /// Hygiene and saturation counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The acquisition (`None` if the scenario starts on the fine sets).
    pub fn acquisition(&self) -> Option<&Acquisition> {
        self.acquisition.as_ref()
    }

    /// Still acquiring (fast attitude loops in control)?
    fn acquiring(&self) -> bool {
        self.acquisition
            .as_ref()
            .is_some_and(|a| a.phase() != Phase::Fine)
    }

    /// The orbit estimator (for tests and telemetry).
    pub fn ml3(&self) -> &Ml3 {
        &self.ml3
    }

    /// ITA command for an along-track force demand `f` (N): range, slew and resolution as
    /// the actuator will apply them, so the embedded model sees the applied thrust.
    /// Returns (command, saturated, slew-limited).
    #[inline]
    fn ita_command(&mut self, f: f64) -> (f64, bool, bool) {
        let n = &self.nominal;
        let [lo, hi] = n.ita_range;
        let ranged = f.clamp(lo, hi);
        let mut u = ranged;
        if let Some(last) = self.ita_last {
            let s = n.ita_slew * n.t;
            u = u.clamp(last - s, last + s);
        }
        let slewed = u != ranged;
        if n.ita_resolution > 0.0 {
            // Nearest step that stays inside the range (the range ends need not be steps).
            let r = n.ita_resolution;
            let q = libm::round(u / r).clamp(libm::ceil(lo / r), libm::floor(hi / r));
            u = q * r;
        }
        self.ita_last = Some(u);
        (u, ranged != f, slewed)
    }

    /// The safe-mode command for frame `frame` at `time`: the ITA holds its last good thrust
    /// (the drag is still there: switching it off would decay the orbit), the MTAs are zero
    /// (no attitude control without measurements). Does not change the estimator state.
    pub fn safe_command(&self, frame: u64, time: f64) -> CommandFrame {
        CommandFrame {
            frame,
            time,
            ita_thrust: self.last_good.ita_thrust,
            mta_thrust: [0.0; N_MTA],
            mode: mode::SAFE,
            health: 0,
        }
    }

    /// One frame.
    pub fn step(&mut self, s: &SensorFrame) -> CommandFrame {
        let mut health = 0u32;
        let t = self.nominal.t;

        // Input hygiene.
        let grad_lin = if s.valid & sensor_valid::GRAD_LINEAR != 0 {
            if finite3(&s.grad_linear, MAX_LINEAR) {
                Some(s.grad_linear)
            } else {
                health |= health::GRAD_LINEAR_REJECTED;
                self.counters.grad_linear_rejected += 1;
                None
            }
        } else {
            None
        };
        let grad_ang = if s.valid & sensor_valid::GRAD_ANGULAR != 0 {
            if finite3(&s.grad_angular, MAX_ANGULAR) {
                Some(s.grad_angular)
            } else {
                health |= health::GRAD_ANGULAR_REJECTED;
                self.counters.grad_angular_rejected += 1;
                None
            }
        } else {
            None
        };
        let mut fix = None;
        if s.valid & sensor_valid::GPS != 0 {
            let r = Vector3::from(s.gps_position);
            let v = Vector3::from(s.gps_velocity);
            let lag = (s.time - s.gps_time) / t;
            let ok = r.iter().chain(v.iter()).all(|x| x.is_finite())
                && (R_MIN..=R_MAX).contains(&r.norm())
                && (V_MIN..=V_MAX).contains(&v.norm())
                && lag.is_finite()
                && lag > -0.5
                && lag < (crate::ml3::HISTORY as f64 - 0.5);
            if ok {
                let tag = s.frame.saturating_sub(libm::round(lag) as u64);
                fix = Some((tag, r, v));
            } else {
                health |= health::GPS_REJECTED;
                self.counters.gps_rejected += 1;
            }
        }
        let stu = if s.valid & sensor_valid::STU != 0 {
            let q = s.stu_quaternion;
            let n2 = q.iter().map(|x| x * x).sum::<f64>();
            if q.iter().all(|x| x.is_finite()) && (n2 - 1.0).abs() < 1e-6 {
                Some(UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
                    q[0], q[1], q[2], q[3],
                )))
            } else {
                health |= health::STU_REJECTED;
                self.counters.stu_rejected += 1;
                None
            }
        } else {
            None
        };
        if stu.is_none() {
            health |= health::STU_MISSING;
            self.counters.stu_missing += 1;
        }
        if self.stu_unit.is_some_and(|u| u != s.stu_unit) {
            health |= health::STU_SWITCHED;
        }
        self.stu_unit = Some(s.stu_unit);

        // ML3 and the LORF reference.
        if self.ml3.step(s.frame, fix).is_err() {
            health |= health::GPS_REJECTED;
            self.counters.gps_rejected += 1;
        } else if fix.is_some() {
            self.last_gps_frame = Some(s.frame);
        }
        if self
            .last_gps_frame
            .is_some_and(|f| s.frame.saturating_sub(f) > GPS_TIMEOUT_FRAMES)
        {
            health |= health::GPS_LOST;
        }
        let (r, v) = self.ml3.state();
        // LORF and its rotation rate about j_O, the turn rate of the velocity direction
        // w_L = (v x a) . j_O / v^2 (on a slightly eccentric orbit this differs from omega_O of
        // eq. 4 at 1 and 2 cycles per orbit), and its derivative
        // (v x a_dot) . j_O / v^2 - 2 w_L (v . a) / v^2 with a_dot = (da/dr) v from a central
        // difference of the on-board gravity along v: the reference generator's known inputs to
        // the attitude chains, smooth (no steps at GPS corrections).
        let reference = self.ml3.ready().then(|| {
            let r_o = lorf(&r, &v);
            let j = r_o.column(1).into_owned();
            let a = crate::ml3::gravity_j2(&r) + self.ml3.gravity_residual();
            let h = 1.0; // s: gravity changes by ~1e-3 of itself, far above round-off
            let a_dot = (crate::ml3::gravity_j2(&(r + v * h))
                - crate::ml3::gravity_j2(&(r - v * h)))
                / (2.0 * h);
            let v2 = v.norm_squared();
            let w_l = v.cross(&a).dot(&j) / v2;
            let w_l_dot = v.cross(&a_dot).dot(&j) / v2 - 2.0 * w_l * v.dot(&a) / v2;
            (r_o, w_l, w_l_dot)
        });

        // ML1: disturbance estimates for the coming frame.
        let mut d_lin = [0.0; 3];
        let mut d_ang = [0.0; 3];
        for c in 0..3 {
            d_lin[c] = self.ml1_lin[c].measure(grad_lin.map(|g| g[c]));
            d_ang[c] = self.ml1_ang[c].measure(grad_ang.map(|g| g[c]));
        }

        // ML2 and the attitude law (eq. 23, 26).
        let mut c_q = [0.0; 3];
        let mut kin = [0.0; 3];
        if let Some((r_o, w_o, w_o_dot)) = reference {
            let y_q = stu.map(|q| {
                let m: Matrix3<f64> = r_o.transpose() * q.to_rotation_matrix().into_inner();
                euler_zyx(&m)
            });
            if self.ml2.is_none() {
                if let Some(q0) = y_q {
                    let g = self
                        .acquisition
                        .as_ref()
                        .map_or(self.gains.ml2, |a| a.ml2_gains());
                    self.ml2 = Some(core::array::from_fn(|c| Ml2Axis::new(g, t, q0[c])));
                }
            } else if let Some(acq) = self.acquisition.as_mut() {
                // The fixed acquisition timeline from ML2's start: at the handover the shadow
                // fine ML2, converged, replaces the fast one (see `acquisition`).
                if let Some(fine) = acq.next_frame() {
                    self.ml2 = Some(fine);
                    self.attitude = self.gains.attitude;
                }
            }
            if let Some(ml2) = self.ml2.as_mut() {
                // Known inputs of the rate chains (Delta omega_dot = omega_dot - Omega x
                // Delta omega - omega_O_dot j): roll-yaw coupling at orbit rate and the LORF's
                // own pitch acceleration on a slightly eccentric orbit.
                let (rx, rz) = (ml2[0].rate(), ml2[2].rate());
                kin = [-w_o * rz, -w_o_dot, w_o * rx];
                let k = self.attitude;
                let mut d_q = [0.0; 3];
                for c in 0..3 {
                    // eq. 26 with the drift state of d_q (its white part w0 carries the raw
                    // star-tracker noise, which would reach the MBW through C_q), and the known
                    // inputs cancelled like the estimated disturbance.
                    d_q[c] = ml2[c].measure(y_q.map(|y| y[c]));
                    c_q[c] =
                        -k.k1 * ml2[c].attitude() - k.k2 * ml2[c].rate() - ml2[c].drift() - kin[c];
                }
                if let Some(acq) = self.acquisition.as_mut() {
                    acq.measured(ml2, d_q, y_q);
                }
            }
        } else {
            health |= health::REFERENCE_NOT_READY;
        }

        // Drag-free law (eq. 25), forces and torques with the nominal mass and inertia: the ITA
        // command for the along-track force, B_tx u_t = -d_lx m.
        let n = self.nominal;
        let b_t = n.b_ita;
        let demand_t = -d_lin[0] * n.mass / b_t[0];
        let (u_t, saturated, slewed) = self.ita_command(demand_t);
        if saturated {
            health |= health::ITA_SATURATED;
            self.counters.ita_saturated += 1;
            if demand_t > n.ita_range[1] {
                self.counters.ita_above_range += 1;
            }
        }
        if slewed {
            health |= health::ITA_SLEW_LIMITED;
            self.counters.ita_slew_limited += 1;
        }
        // The MTAs take the rest, less the ITA's known coupling -B_t,yz u_t, -B_ta u_t.
        let demand = Demand::new(
            -d_lin[1] * n.mass - b_t[1] * u_t,
            -d_lin[2] * n.mass - b_t[2] * u_t,
            (c_q[0] - d_ang[0]) * n.inertia[0] - b_t[3] * u_t,
            (c_q[1] - d_ang[1]) * n.inertia[1] - b_t[4] * u_t,
            (c_q[2] - d_ang[2]) * n.inertia[2] - b_t[5] * u_t,
        );
        let a = self.alloc.allocate(&demand);
        if a.force_scale < 1.0 {
            health |= health::MTA_FORCE_DROPPED;
            self.counters.mta_force_dropped += 1;
        }
        if a.torque_scale < 1.0 {
            health |= health::MTA_TORQUE_SCALED;
            self.counters.mta_torque_scaled += 1;
        }

        // Embedded-model updates with what is actually commanded.
        let u_m = SMatrix::<f64, N_MTA, 1>::from_column_slice(&a.thrust);
        let w = self.alloc.matrix() * u_m;
        let applied_lin = [
            b_t[0] * u_t / n.mass,
            (w[0] + b_t[1] * u_t) / n.mass,
            (w[1] + b_t[2] * u_t) / n.mass,
        ];
        let applied_ang = [
            (w[2] + b_t[3] * u_t) / n.inertia[0],
            (w[3] + b_t[4] * u_t) / n.inertia[1],
            (w[4] + b_t[5] * u_t) / n.inertia[2],
        ];
        for c in 0..3 {
            self.ml1_lin[c].update(applied_lin[c]);
            self.ml1_ang[c].update(applied_ang[c]);
        }
        if let Some(ml2) = self.ml2.as_mut() {
            // The attitude chain is driven by the commanded attitude acceleration actually
            // delivered (what drag-free cancels, d_ang, is not attitude acceleration), plus the
            // known inputs computed above.
            let u: [f64; 3] = core::array::from_fn(|c| applied_ang[c] + d_ang[c]);
            for c in 0..3 {
                ml2[c].update(u[c], kin[c]);
            }
            if let Some(acq) = self.acquisition.as_mut() {
                acq.update(u, kin);
            }
        }

        let mode = if self.acquiring() {
            health |= health::ACQUISITION;
            if self.acquisition.as_ref().map(|a| a.phase()) == Some(Phase::Shadow) {
                health |= health::FINE_SHADOW;
            }
            self.counters.acquisition = self.counters.acquisition.saturating_add(1);
            mode::ACQUISITION
        } else {
            mode::DFAC
        };
        let cmd = CommandFrame {
            frame: s.frame,
            time: s.time,
            ita_thrust: u_t,
            mta_thrust: a.thrust,
            mode,
            health,
        };
        let finite = cmd.ita_thrust.is_finite() && cmd.mta_thrust.iter().all(|x| x.is_finite());
        if finite {
            self.last_good = cmd;
            cmd
        } else {
            CommandFrame {
                frame: s.frame,
                time: s.time,
                mode: mode::SAFE,
                mta_thrust: [0.0; N_MTA],
                ..self.last_good
            }
        }
    }
}

/// Euler angles (roll, pitch, yaw) of R = Z(q_z) Y(q_y) X(q_x), eq. 3.
#[inline]
pub fn euler_zyx(r: &Matrix3<f64>) -> [f64; 3] {
    let qy = libm::asin((-r[(2, 0)]).clamp(-1.0, 1.0));
    let qx = libm::atan2(r[(2, 1)], r[(2, 2)]);
    let qz = libm::atan2(r[(1, 0)], r[(0, 0)]);
    [qx, qy, qz]
}
