//! The DFAC as a task set (paper sections IV-V): plain structs, each with its own inputs and
//! outputs on the [`Bus`], declared with their rate in one table ([`schedule`]).
//!
//! The 10 Hz chain, in precedence order (ARCHITECTURE.md data flow): input hygiene -> ML3
//! propagation and the LORF reference -> ML1, one task per gradiometer axis (6) -> ML2 (three
//! attitude axes, with the acquisition) -> attitude law (eq. 26) -> drag-free law (eq. 25, the
//! ITA) -> MTA allocation -> command output. The ML3 GPS correction is a task of period 10
//! frames with logical execution time: it reads the latest accepted fix at its release and
//! its corrected state becomes visible at its deadline (its next release), where the
//! propagation adopts it (see [`crate::ml3::Ml3Correction`]).
//!
//! Embedded-model feedback crosses frames: the allocation publishes what was actually
//! commanded ([`Applied`]); ML1 and ML2 update their models with it at the start of the next
//! frame, before their measurement law. That is the same sequence of operations as "measure,
//! command, update" in one frame, so no state is read twice or skipped.
//!
//! No heap, no panics on any input: every measurement is checked (finite, in range) and a
//! rejected one is replaced by the model's prediction for that frame, counted and flagged. A
//! task that cannot produce its output returns a [`Fault`]; the executive applies the task's
//! declared [`OnFault`] policy.

use nalgebra::{Matrix3, SMatrix, UnitQuaternion, Vector3};

use crate::acquisition::{Acquisition, AcquisitionError, AcquisitionSets, Phase};
use crate::allocation::{Allocation, AllocationError, Allocator, Demand};
use crate::gains::{AttitudeGains, EigenvalueSets, GainError, Gains};
use crate::magnetic::TorquerLimits;
use crate::ml1::Ml1Axis;
use crate::ml2::Ml2Axis;
use crate::ml3::{lorf, Correction, Fix, Ml3Correction, Ml3Propagation, Pv};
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
    /// As flown: the magnetometer reading was rejected (non-finite, or outside 1 uT..1 mT).
    pub const FIELD_REJECTED: u32 = 1 << 14;
    /// As flown: the torquer dipole was scaled down to the rods' range.
    pub const MTQ_SATURATED: u32 = 1 << 15;
    /// As flown: no usable field for longer than the hold time: the torquers are off.
    pub const MTQ_NO_FIELD: u32 = 1 << 16;
}

/// Nominal spacecraft and actuator data the flight software is built with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nominal {
    /// Frame period T, s.
    pub t: f64,
    /// GPS output period, s (the ML3 step).
    pub gps_period: f64,
    /// GPS delivery latency, s (the receiver's interface: where in the GPS period the fix
    /// arrives, which sets the ML3 correction's release offset).
    pub gps_latency: f64,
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
    /// As flown: the magnetic torquers replace the MTAs (`None`: the paper's MTA design).
    pub torquers: Option<TorquerLimits>,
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
    /// The ML3 correction's period does not fit its ring of states.
    #[error("ML3 correction period {0} frames: with the GPS latency it must fit in the ring of 64 frame states")]
    CorrectionPeriod(u32),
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
    /// As flown: magnetometer readings rejected.
    #[cfg_attr(feature = "serde", serde(default))]
    pub field_rejected: u32,
    /// As flown: frames with the torquer dipole scaled to the range.
    #[cfg_attr(feature = "serde", serde(default))]
    pub mtq_saturated: u32,
    /// As flown: frames with the torquers off for want of a field.
    #[cfg_attr(feature = "serde", serde(default))]
    pub mtq_no_field: u32,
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
/// Plausible magnetometer magnitudes, T (the field at LEO is 18-65 uT).
const FIELD_MIN: f64 = 1e-6;
const FIELD_MAX: f64 = 1e-3;
/// How long the torquers keep using the last accepted field, frames (10 s: the field turns in
/// body axes by ~1.3 deg in that time at twice the orbit rate).
const FIELD_HOLD_FRAMES: u32 = 100;

/// What a task returns when it cannot produce its output in this release (static text: no
/// allocation). The executive counts it and applies the task's [`OnFault`] policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fault(pub &'static str);

/// The declared reaction to a task's [`Fault`] (carried out by the executive).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OnFault {
    /// The release's output is not published; consumers see the previous one, which they
    /// recognise as old (e.g. the ML3 correction's frame stamp).
    Skip,
    /// Safe mode from this frame: the caller commands [`Bus::safe`].
    SafeMode,
}

/// One row of the schedule table: what the executive needs to run a task.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TaskDecl {
    /// Task name (the evidence, the report and `--overrun` use it).
    pub name: &'static str,
    /// Period in frames.
    pub period: u32,
    /// Release offset in frames (`< period`).
    pub offset: u32,
    /// Execution-time budget, ns (from this host's measured maxima with margin: see
    /// BENCHMARKS.md; a violation is counted, not fatal).
    pub budget_ns: u64,
    /// Reaction to a fault.
    pub on_fault: OnFault,
    /// Logical execution time: inputs sampled at the release ([`Bus::sample`]), outputs
    /// published at the next release ([`Bus::publish`]); may be preempted by faster tasks.
    /// Otherwise the task runs in the 10 Hz chain in precedence order on the live bus.
    pub let_io: bool,
}

/// Task names, as in the schedule table.
pub mod names {
    /// Input hygiene.
    pub const HYGIENE: &str = "hygiene";
    /// ML3 propagation and the LORF reference (10 Hz).
    pub const ML3_PROPAGATION: &str = "ml3_propagation";
    /// ML1 per gradiometer axis: linear x, y, z then angular x, y, z.
    pub const ML1: [&str; 6] = [
        "ml1_lin_x",
        "ml1_lin_y",
        "ml1_lin_z",
        "ml1_ang_x",
        "ml1_ang_y",
        "ml1_ang_z",
    ];
    /// ML2, three attitude axes, with the acquisition.
    pub const ML2: &str = "ml2";
    /// Attitude law, eq. 26.
    pub const ATTITUDE_LAW: &str = "attitude_law";
    /// Drag-free law, eq. 25 (the ITA command).
    pub const DRAG_FREE_LAW: &str = "drag_free_law";
    /// MTA allocation.
    pub const ALLOCATION: &str = "allocation";
    /// Command output.
    pub const OUTPUT: &str = "output";
    /// ML3 GPS correction (1 Hz, LET).
    pub const ML3_CORRECTION: &str = "ml3_correction";
}

/// Number of tasks of the DFAC.
pub const N_TASKS: usize = 14;

/// The accepted measurements of this frame (input hygiene -> ML1, ML2).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Measurements {
    /// Gradiometer linear acceleration, m/s^2 (`None`: absent or rejected).
    pub grad_linear: Option<[f64; 3]>,
    /// Gradiometer angular acceleration, rad/s^2.
    pub grad_angular: Option<[f64; 3]>,
    /// Star-tracker attitude, J2000 to body.
    pub stu: Option<UnitQuaternion<f64>>,
    /// As flown: the magnetometer's field, body axes, T.
    pub field: Option<[f64; 3]>,
}

/// The LORF reference of this frame (ML3 propagation -> ML2, attitude law).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference {
    /// LORF-to-J2000 matrix.
    pub r_o: Matrix3<f64>,
    /// LORF rotation rate about j_O, rad/s.
    pub w_l: f64,
    /// Its derivative, rad/s^2.
    pub w_l_dot: f64,
}

/// ML2's estimates after its measurement law (ML2 -> attitude law, allocation, output).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AttitudeEstimate {
    /// ML2 is running (a reference and a first attitude measurement were there).
    pub active: bool,
    /// Predicted attitude per axis, rad.
    pub q: [f64; 3],
    /// Predicted rate with respect to LORF, rad/s.
    pub rate: [f64; 3],
    /// Drift state of d_q, rad/s^2.
    pub drift: [f64; 3],
    /// Known inputs of the rate chains (orbit-rate coupling, LORF acceleration), rad/s^2.
    pub kin: [f64; 3],
    /// The fine attitude-law gains are in force (no acquisition, or after the handover).
    pub fine: bool,
    /// Acquisition: the fast loops control.
    pub acquiring: bool,
    /// Acquisition: the fine ML2 runs in the shadow.
    pub shadow: bool,
}

/// The ITA command of this frame (drag-free law -> allocation, output).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ItaCommand {
    /// Thrust, N, as the actuator applies it (range, slew, resolution).
    pub thrust: f64,
}

/// What was actually commanded, in the embedded model's units (allocation -> ML1, ML2 of the
/// next frame).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Applied {
    /// Linear acceleration per axis, m/s^2.
    pub linear: [f64; 3],
    /// Angular acceleration per axis, rad/s^2.
    pub angular: [f64; 3],
    /// Attitude-chain input per axis: the delivered angular acceleration plus what the
    /// drag-free loop cancelled, rad/s^2.
    pub attitude: [f64; 3],
    /// The known inputs ML2 used this frame.
    pub kin: [f64; 3],
}

/// The health words, one per task that raises flags ([`health`]). Each task overwrites its
/// own word in every release; the output task publishes their OR (with its own mode flags),
/// so no task reads or clears another's flags.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Health {
    /// Input hygiene: rejected, missing and switched measurements, the GPS timeout.
    pub hygiene: u32,
    /// ML3 propagation: the reference is not ready.
    pub ml3_propagation: u32,
    /// Drag-free law: ITA range and slew limits.
    pub drag_free: u32,
    /// Allocation: MTA force dropped, torque scaled; as flown, torquer saturation and no
    /// field.
    pub allocation: u32,
}

impl Health {
    /// The OR of every task's word: the frame's flags as the command carries them (before
    /// the output task's mode flags).
    #[inline]
    pub fn merged(&self) -> u32 {
        let Self {
            hygiene,
            ml3_propagation,
            drag_free,
            allocation,
        } = *self;
        hygiene | ml3_propagation | drag_free | allocation
    }
}

/// What the ML3 correction (the LET task) reads: sampled from the bus into its view at its
/// release, so a fix the hygiene latches later in its period is not seen before the next.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CorrectionInput {
    /// The latest accepted GPS fix (the hygiene's latch).
    pub fix: Option<Fix>,
}

impl CorrectionInput {
    /// The inputs as they are on `bus` (the live bus at the release, the view in the run).
    #[inline]
    pub fn of(bus: &Bus) -> Self {
        Self { fix: bus.fix }
    }
}

/// What the ML3 correction writes: published from its view to the bus at its deadline (its
/// next release), as one struct, so nothing else of the view ever reaches the bus.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CorrectionOutput {
    /// The corrected state for a frame (`None`: no correction in that release).
    pub correction: Option<Correction>,
}

/// The channels between the DFAC tasks, grouped by the one task that writes them. Each task's
/// `run` destructures the bus into shared references to what it reads and mutable ones to its
/// own outputs (the only place it touches the bus), so the borrow checker keeps one writer
/// per field. The caller writes `sensors` before a frame and reads `command` (or `safe`)
/// after it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Bus {
    /// External input: this frame's sensor frame.
    pub sensors: SensorFrame,
    /// Hygiene: accepted measurements.
    pub measurements: Measurements,
    /// Hygiene: the latest accepted GPS fix (a latch; read by the ML3 correction at release).
    pub fix: Option<Fix>,
    /// ML3 correction (published at its deadline).
    pub ml3_correction: CorrectionOutput,
    /// ML3 propagation: the LORF reference (`None` until a first correction).
    pub reference: Option<Reference>,
    /// ML1 (one element per axis task): linear disturbance estimates for the coming frame,
    /// m/s^2.
    pub d_linear: [f64; 3],
    /// ML1 (one element per axis task): angular disturbance estimates, rad/s^2.
    pub d_angular: [f64; 3],
    /// ML2: attitude estimates.
    pub attitude: AttitudeEstimate,
    /// Attitude law: commanded attitude acceleration C_q per axis, rad/s^2.
    pub c_q: [f64; 3],
    /// Drag-free law: the ITA command.
    pub ita: ItaCommand,
    /// Allocation: MTA thrusts, N.
    pub mta: [f64; N_MTA],
    /// Allocation (as flown): torquer dipoles, A m^2.
    pub mtq: [f64; 3],
    /// Allocation: what was applied (`None` before the first frame's allocation).
    pub applied: Option<Applied>,
    /// Health flags of this frame, one word per task (each writes only its own).
    pub health: Health,
    /// Output: this frame's command.
    pub command: CommandFrame,
    /// Output: the safe-mode command for this frame (ITA held at the last good thrust, MTAs
    /// zero), for the caller when a task's fault calls for safe mode.
    pub safe: CommandFrame,
}

impl Bus {
    /// LET input of the DFAC's one LET task, the ML3 correction ([`CorrectionInput`]), copied
    /// into its view at its release.
    pub fn sample(view: &mut Bus, published: &Bus) {
        // Destructured whole: a field added to the inputs does not compile until placed here.
        let CorrectionInput { fix } = CorrectionInput::of(published);
        view.fix = fix;
    }

    /// LET output of the ML3 correction ([`CorrectionOutput`]), copied from its view at its
    /// deadline.
    pub fn publish(published: &mut Bus, view: &Bus) {
        published.ml3_correction = view.ml3_correction;
    }
}

/// A DFAC task: one release on the bus (or on its LET view). The DFAC's implementations
/// only destructure the bus and hand their own outputs, mutably, to the task's step.
pub trait DfacTask {
    /// Runs release `frame`.
    fn run(&mut self, frame: u64, bus: &mut Bus) -> Result<(), Fault>;
}

/// Input hygiene: every measurement checked (finite, in range, GPS latency), the accepted
/// ones on the bus, the rejected ones counted and flagged.
#[derive(Clone, Debug)]
pub struct Hygiene {
    t: f64,
    /// As flown: the magnetometer is read.
    magnetic: bool,
    last_gps_frame: Option<u64>,
    stu_unit: Option<u32>,
    counters: Counters,
}

impl DfacTask for Hygiene {
    fn run(&mut self, frame: u64, bus: &mut Bus) -> Result<(), Fault> {
        let Bus {
            sensors,
            measurements,
            fix,
            health,
            ..
        } = bus;
        self.step(frame, sensors, measurements, fix, &mut health.hygiene);
        Ok(())
    }
}

impl Hygiene {
    fn step(
        &mut self,
        frame: u64,
        s: &SensorFrame,
        measurements: &mut Measurements,
        latch: &mut Option<Fix>,
        word: &mut u32,
    ) {
        // The executive's frame is the DFAC's time base: the sensor frame's own number is
        // data (it is echoed in the command), never trusted as a time.
        let mut health = 0u32;
        let grad_linear = if s.valid & sensor_valid::GRAD_LINEAR != 0 {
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
        let grad_angular = if s.valid & sensor_valid::GRAD_ANGULAR != 0 {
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
        if s.valid & sensor_valid::GPS != 0 {
            let r = Vector3::from(s.gps_position);
            let v = Vector3::from(s.gps_velocity);
            let lag = (s.time - s.gps_time) / self.t;
            let ok = r.iter().chain(v.iter()).all(|x| x.is_finite())
                && (R_MIN..=R_MAX).contains(&r.norm())
                && (V_MIN..=V_MAX).contains(&v.norm())
                && lag.is_finite()
                && lag > -0.5
                && lag < (crate::ml3::HISTORY as f64 - 0.5)
                && libm::round(lag) as u64 <= frame;
            if ok {
                *latch = Some(Fix {
                    arrived: frame,
                    tag: frame - libm::round(lag) as u64,
                    pv: Pv { r, v },
                });
                self.last_gps_frame = Some(frame);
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
        // The field only matters to the torquers: the MTA design ignores the magnetometer (its
        // frames carry none), so its commands and health do not depend on it.
        let field = if self.magnetic && s.valid & sensor_valid::MAGNETOMETER != 0 {
            let b = s.magnetometer;
            let n2 = b.iter().map(|x| x * x).sum::<f64>();
            if b.iter().all(|x| x.is_finite())
                && (FIELD_MIN * FIELD_MIN..=FIELD_MAX * FIELD_MAX).contains(&n2)
            {
                Some(b)
            } else {
                health |= health::FIELD_REJECTED;
                self.counters.field_rejected += 1;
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
        if self
            .last_gps_frame
            .is_some_and(|f| frame.saturating_sub(f) > GPS_TIMEOUT_FRAMES)
        {
            health |= health::GPS_LOST;
        }
        *measurements = Measurements {
            grad_linear,
            grad_angular,
            stu,
            field,
        };
        *word = health;
    }
}

/// ML3 at 10 Hz: the propagated orbit and the LORF reference (eq. 2, 4).
#[derive(Clone, Debug)]
pub struct Ml3PropagationTask {
    ml3: Ml3Propagation,
}

impl Ml3PropagationTask {
    /// The estimator (for tests and telemetry).
    pub fn estimator(&self) -> &Ml3Propagation {
        &self.ml3
    }
}

impl DfacTask for Ml3PropagationTask {
    fn run(&mut self, frame: u64, bus: &mut Bus) -> Result<(), Fault> {
        let Bus {
            ml3_correction,
            reference,
            health,
            ..
        } = bus;
        self.step(
            frame,
            ml3_correction,
            reference,
            &mut health.ml3_propagation,
        );
        Ok(())
    }
}

impl Ml3PropagationTask {
    fn step(
        &mut self,
        frame: u64,
        published: &CorrectionOutput,
        reference: &mut Option<Reference>,
        word: &mut u32,
    ) {
        self.ml3.step(frame, published.correction);
        let (r, v) = self.ml3.state();
        // LORF and its rotation rate about j_O, the turn rate of the velocity direction
        // w_L = (v x a) . j_O / v^2 (on a slightly eccentric orbit this differs from omega_O of
        // eq. 4 at 1 and 2 cycles per orbit), and its derivative
        // (v x a_dot) . j_O / v^2 - 2 w_L (v . a) / v^2 with a_dot = (da/dr) v from a central
        // difference of the on-board gravity along v: the reference generator's known inputs to
        // the attitude chains, smooth (no steps at GPS corrections).
        *reference = self.ml3.ready().then(|| {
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
            Reference { r_o, w_l, w_l_dot }
        });
        *word = if reference.is_none() {
            health::REFERENCE_NOT_READY
        } else {
            0
        };
    }
}

/// ML3 at 1 Hz: the GPS correction, a LET task (see [`Ml3Correction`]).
#[derive(Clone, Debug)]
pub struct Ml3CorrectionTask {
    ml3: Ml3Correction,
}

impl DfacTask for Ml3CorrectionTask {
    /// Runs on the task's LET view: it reads only what [`Bus::sample`] put there and writes
    /// only what [`Bus::publish`] takes.
    fn run(&mut self, frame: u64, view: &mut Bus) -> Result<(), Fault> {
        let input = CorrectionInput::of(view);
        self.release(frame, &input, &mut view.ml3_correction)
    }
}

impl Ml3CorrectionTask {
    fn release(
        &mut self,
        frame: u64,
        input: &CorrectionInput,
        out: &mut CorrectionOutput,
    ) -> Result<(), Fault> {
        match self.ml3.release(frame, input.fix) {
            Ok(c) => {
                out.correction = c;
                Ok(())
            }
            Err(_) => {
                out.correction = None;
                Err(Fault(
                    "GPS fix older than the ML3 correction's ring of states",
                ))
            }
        }
    }
}

/// ML1 of one gradiometer axis (eq. 27-30): the model update with the previous frame's
/// applied command, then the measurement law on this frame's measurement.
#[derive(Clone, Copy, Debug)]
pub struct Ml1Task {
    axis: Ml1Axis,
    angular: bool,
    c: usize,
}

impl DfacTask for Ml1Task {
    fn run(&mut self, _frame: u64, bus: &mut Bus) -> Result<(), Fault> {
        let Bus {
            applied,
            measurements,
            d_linear,
            d_angular,
            ..
        } = bus;
        // Its own axis's element only.
        let estimate = if self.angular {
            &mut d_angular[self.c]
        } else {
            &mut d_linear[self.c]
        };
        self.step(applied, measurements, estimate);
        Ok(())
    }
}

impl Ml1Task {
    fn step(&mut self, applied: &Option<Applied>, m: &Measurements, estimate: &mut f64) {
        let c = self.c;
        if let Some(a) = applied {
            self.axis.update(if self.angular {
                a.angular[c]
            } else {
                a.linear[c]
            });
        }
        *estimate = if self.angular {
            self.axis.measure(m.grad_angular.map(|g| g[c]))
        } else {
            self.axis.measure(m.grad_linear.map(|g| g[c]))
        };
    }
}

/// ML2 (eq. 31-33) on three attitude axes, with the acquisition timeline.
#[derive(Clone, Debug)]
pub struct Ml2Task {
    t: f64,
    fine_gains: crate::gains::Ml2Gains,
    ml2: Option<[Ml2Axis; 3]>,
    acquisition: Option<Acquisition>,
}

impl Ml2Task {
    /// The acquisition (`None` if the scenario starts on the fine sets).
    pub fn acquisition(&self) -> Option<&Acquisition> {
        self.acquisition.as_ref()
    }
}

impl DfacTask for Ml2Task {
    fn run(&mut self, _frame: u64, bus: &mut Bus) -> Result<(), Fault> {
        let Bus {
            applied,
            reference,
            measurements,
            attitude,
            ..
        } = bus;
        self.step(applied, reference, measurements, attitude);
        Ok(())
    }
}

impl Ml2Task {
    fn step(
        &mut self,
        applied: &Option<Applied>,
        reference: &Option<Reference>,
        measurements: &Measurements,
        attitude: &mut AttitudeEstimate,
    ) {
        // Embedded-model update with what the previous frame applied, and its known inputs.
        if let (Some(ml2), Some(a)) = (self.ml2.as_mut(), applied) {
            for (c, axis) in ml2.iter_mut().enumerate() {
                axis.update(a.attitude[c], a.kin[c]);
            }
            if let Some(acq) = self.acquisition.as_mut() {
                acq.update(a.attitude, a.kin);
            }
        }
        let mut est = AttitudeEstimate::default();
        if let Some(rf) = *reference {
            let y_q = measurements.stu.map(|q| {
                let m: Matrix3<f64> = rf.r_o.transpose() * q.to_rotation_matrix().into_inner();
                euler_zyx(&m)
            });
            if self.ml2.is_none() {
                if let Some(q0) = y_q {
                    let g = self
                        .acquisition
                        .as_ref()
                        .map_or(self.fine_gains, |a| a.ml2_gains());
                    let t = self.t;
                    self.ml2 = Some(core::array::from_fn(|c| Ml2Axis::new(g, t, q0[c])));
                }
            } else if let Some(acq) = self.acquisition.as_mut() {
                // The fixed acquisition timeline from ML2's start: at the handover the shadow
                // fine ML2, converged, replaces the fast one (see `acquisition`).
                if let Some(fine) = acq.next_frame() {
                    self.ml2 = Some(fine);
                }
            }
            if let Some(ml2) = self.ml2.as_mut() {
                // Known inputs of the rate chains (Delta omega_dot = omega_dot - Omega x
                // Delta omega - omega_O_dot j): roll-yaw coupling at orbit rate and the LORF's
                // own pitch acceleration on a slightly eccentric orbit.
                let (rx, rz) = (ml2[0].rate(), ml2[2].rate());
                est.kin = [-rf.w_l * rz, -rf.w_l_dot, rf.w_l * rx];
                est.active = true;
                let mut d_q = [0.0; 3];
                for c in 0..3 {
                    d_q[c] = ml2[c].measure(y_q.map(|y| y[c]));
                    est.q[c] = ml2[c].attitude();
                    est.rate[c] = ml2[c].rate();
                    est.drift[c] = ml2[c].drift();
                }
                if let Some(acq) = self.acquisition.as_mut() {
                    acq.measured(ml2, d_q, y_q);
                }
            }
        }
        let phase = self.acquisition.as_ref().map(|a| a.phase());
        est.acquiring = phase.is_some_and(|p| p != Phase::Fine);
        est.shadow = phase == Some(Phase::Shadow);
        est.fine = !est.acquiring;
        *attitude = est;
    }
}

/// The attitude law (eq. 26) on ML2's estimates.
#[derive(Clone, Copy, Debug)]
pub struct AttitudeLawTask {
    fine: AttitudeGains,
    acquisition: AttitudeGains,
}

impl DfacTask for AttitudeLawTask {
    fn run(&mut self, _frame: u64, bus: &mut Bus) -> Result<(), Fault> {
        let Bus { attitude, c_q, .. } = bus;
        self.step(attitude, c_q);
        Ok(())
    }
}

impl AttitudeLawTask {
    fn step(&self, e: &AttitudeEstimate, c_q: &mut [f64; 3]) {
        let k = if e.fine { self.fine } else { self.acquisition };
        *c_q = if e.active {
            // eq. 26 with the drift state of d_q (its white part w0 carries the raw
            // star-tracker noise, which would reach the MBW through C_q), and the known
            // inputs cancelled like the estimated disturbance.
            core::array::from_fn(|c| -k.k1 * e.q[c] - k.k2 * e.rate[c] - e.drift[c] - e.kin[c])
        } else {
            [0.0; 3]
        };
    }
}

/// The drag-free law along track (eq. 25): the ITA command for B_tx u_t = -d_lx m.
#[derive(Clone, Debug)]
pub struct DragFreeTask {
    nominal: Nominal,
    ita_last: Option<f64>,
    counters: Counters,
}

impl DragFreeTask {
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
}

impl DfacTask for DragFreeTask {
    fn run(&mut self, _frame: u64, bus: &mut Bus) -> Result<(), Fault> {
        let Bus {
            d_linear,
            ita,
            health,
            ..
        } = bus;
        self.step(d_linear, ita, &mut health.drag_free);
        Ok(())
    }
}

impl DragFreeTask {
    fn step(&mut self, d_linear: &[f64; 3], ita: &mut ItaCommand, word: &mut u32) {
        let n = self.nominal;
        let demand_t = -d_linear[0] * n.mass / n.b_ita[0];
        let (u_t, saturated, slewed) = self.ita_command(demand_t);
        *word = 0;
        if saturated {
            *word |= health::ITA_SATURATED;
            self.counters.ita_saturated += 1;
            if demand_t > n.ita_range[1] {
                self.counters.ita_above_range += 1;
            }
        }
        if slewed {
            *word |= health::ITA_SLEW_LIMITED;
            self.counters.ita_slew_limited += 1;
        }
        *ita = ItaCommand { thrust: u_t };
    }
}

/// The MTA allocation of the lateral forces and the torques, less the ITA's known coupling,
/// and the applied accelerations for the embedded models.
#[derive(Clone, Debug)]
pub struct AllocationTask {
    nominal: Nominal,
    alloc: Allocator,
    counters: Counters,
    /// As flown: the last accepted field and the frames since it was measured.
    field: Option<([f64; 3], u32)>,
}

/// What the allocation reads.
struct AllocationIn<'a> {
    d_linear: &'a [f64; 3],
    d_angular: &'a [f64; 3],
    c_q: &'a [f64; 3],
    ita: &'a ItaCommand,
    attitude: &'a AttitudeEstimate,
    measurements: &'a Measurements,
}

/// What the allocation writes.
struct AllocationOut<'a> {
    mta: &'a mut [f64; N_MTA],
    mtq: &'a mut [f64; 3],
    applied: &'a mut Option<Applied>,
    health: &'a mut u32,
}

impl AllocationTask {
    /// As flown: the attitude law's demand (eq. 26, on ML2's estimates) fitted in the plane
    /// normal to the measured field, closest in angular acceleration
    /// ([`crate::magnetic::command`]); no lateral force (the lateral COM motion is free) and no
    /// angular drag-free cancellation: the torquers cannot follow the MBW disturbance along the
    /// field, and what they cannot give would leak into the other axes. The disturbance torques
    /// are ML2's drift state, which sees the true angular acceleration, so the aerodynamic
    /// weathercock torque of the aft centre of pressure is part of the plant the loop rides on,
    /// not an input it cancels at 10 Hz; along the field, where no dipole acts, it is what holds
    /// the attitude.
    fn magnetic(&mut self, lim: TorquerLimits, i: &AllocationIn<'_>, o: AllocationOut<'_>) {
        let n = self.nominal;
        let b_t = n.b_ita;
        let (c_q, u_t) = (*i.c_q, i.ita.thrust);
        // The attitude law's demand, limited per axis: an error the field lets no dipole correct
        // at this instant would otherwise grow a demand that the fit spreads over the other
        // axes (along J B).
        let cmax = lim.max_accel;
        let tau =
            core::array::from_fn(|c| c_q[c].clamp(-cmax, cmax) * n.inertia[c] - b_t[3 + c] * u_t);
        self.field = match (i.measurements.field, self.field) {
            (Some(b), _) => Some((b, 0)),
            (None, Some((b, age))) if age < FIELD_HOLD_FRAMES => Some((b, age + 1)),
            _ => None,
        };
        *o.health = 0;
        let cmd = match self.field {
            Some((b, _)) => crate::magnetic::command(&tau, &n.inertia, &b, &lim),
            None => {
                *o.health |= health::MTQ_NO_FIELD;
                self.counters.mtq_no_field += 1;
                crate::magnetic::MagneticCommand::default()
            }
        };
        if cmd.scale < 1.0 {
            *o.health |= health::MTQ_SATURATED;
            self.counters.mtq_saturated += 1;
        }
        let linear = core::array::from_fn(|c| b_t[c] * u_t / n.mass);
        let angular: [f64; 3] =
            core::array::from_fn(|c| (cmd.torque[c] + b_t[3 + c] * u_t) / n.inertia[c]);
        *o.applied = Some(Applied {
            linear,
            angular,
            attitude: angular,
            kin: i.attitude.kin,
        });
        *o.mta = [0.0; N_MTA];
        *o.mtq = cmd.dipole;
    }

    fn step(&mut self, i: &AllocationIn<'_>, o: AllocationOut<'_>) {
        if let Some(lim) = self.nominal.torquers {
            self.magnetic(lim, i, o);
            return;
        }
        let n = self.nominal;
        let b_t = n.b_ita;
        let (d_lin, d_ang, c_q, u_t) = (*i.d_linear, *i.d_angular, *i.c_q, i.ita.thrust);
        // Forces and torques with the nominal mass and inertia; the MTAs take the rest, less
        // the ITA's known coupling -B_t,yz u_t, -B_ta u_t.
        let demand = Demand::new(
            -d_lin[1] * n.mass - b_t[1] * u_t,
            -d_lin[2] * n.mass - b_t[2] * u_t,
            (c_q[0] - d_ang[0]) * n.inertia[0] - b_t[3] * u_t,
            (c_q[1] - d_ang[1]) * n.inertia[1] - b_t[4] * u_t,
            (c_q[2] - d_ang[2]) * n.inertia[2] - b_t[5] * u_t,
        );
        let a: Allocation = self.alloc.allocate(&demand);
        *o.health = 0;
        if a.force_scale < 1.0 {
            *o.health |= health::MTA_FORCE_DROPPED;
            self.counters.mta_force_dropped += 1;
        }
        if a.torque_scale < 1.0 {
            *o.health |= health::MTA_TORQUE_SCALED;
            self.counters.mta_torque_scaled += 1;
        }
        let u_m = SMatrix::<f64, N_MTA, 1>::from_column_slice(&a.thrust);
        let w = self.alloc.matrix() * u_m;
        let linear = [
            b_t[0] * u_t / n.mass,
            (w[0] + b_t[1] * u_t) / n.mass,
            (w[1] + b_t[2] * u_t) / n.mass,
        ];
        let angular = [
            (w[2] + b_t[3] * u_t) / n.inertia[0],
            (w[3] + b_t[4] * u_t) / n.inertia[1],
            (w[4] + b_t[5] * u_t) / n.inertia[2],
        ];
        // The attitude chain is driven by the commanded attitude acceleration actually
        // delivered (what drag-free cancels, d_ang, is not attitude acceleration), plus the
        // known inputs ML2 used.
        *o.applied = Some(Applied {
            linear,
            angular,
            attitude: core::array::from_fn(|c| angular[c] + d_ang[c]),
            kin: i.attitude.kin,
        });
        *o.mta = a.thrust;
    }
}

impl DfacTask for AllocationTask {
    fn run(&mut self, _frame: u64, bus: &mut Bus) -> Result<(), Fault> {
        let Bus {
            measurements,
            d_linear,
            d_angular,
            attitude,
            c_q,
            ita,
            mta,
            mtq,
            applied,
            health,
            ..
        } = bus;
        let i = AllocationIn {
            d_linear,
            d_angular,
            c_q,
            ita,
            attitude,
            measurements,
        };
        let o = AllocationOut {
            mta,
            mtq,
            applied,
            health: &mut health.allocation,
        };
        self.step(&i, o);
        Ok(())
    }
}

/// The command output: the frame's command with its mode and health (the OR of the tasks'
/// words), and the safe-mode command beside it. A non-finite command (it cannot happen:
/// defence) is a fault.
#[derive(Clone, Debug)]
pub struct OutputTask {
    last_good: CommandFrame,
    counters: Counters,
}

/// What the output task reads.
struct OutputIn<'a> {
    sensors: &'a SensorFrame,
    health: &'a Health,
    attitude: &'a AttitudeEstimate,
    ita: &'a ItaCommand,
    mta: &'a [f64; N_MTA],
    mtq: &'a [f64; 3],
}

impl OutputTask {
    fn step(
        &mut self,
        i: &OutputIn<'_>,
        command: &mut CommandFrame,
        safe: &mut CommandFrame,
    ) -> Result<(), Fault> {
        let s = i.sensors;
        let mut health = i.health.merged();
        let mode = if i.attitude.acquiring {
            health |= health::ACQUISITION;
            if i.attitude.shadow {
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
            ita_thrust: i.ita.thrust,
            mta_thrust: *i.mta,
            mode,
            health,
            mtq_dipole: *i.mtq,
        };
        let finite = cmd.ita_thrust.is_finite()
            && cmd.mta_thrust.iter().all(|x| x.is_finite())
            && cmd.mtq_dipole.iter().all(|x| x.is_finite());
        if finite {
            self.last_good = cmd;
        }
        *safe = safe_command(&self.last_good, s.frame, s.time);
        if finite {
            *command = cmd;
            Ok(())
        } else {
            Err(Fault("non-finite command"))
        }
    }
}

impl DfacTask for OutputTask {
    fn run(&mut self, _frame: u64, bus: &mut Bus) -> Result<(), Fault> {
        let Bus {
            sensors,
            attitude,
            ita,
            mta,
            mtq,
            health,
            command,
            safe,
            ..
        } = bus;
        let i = OutputIn {
            sensors,
            health,
            attitude,
            ita,
            mta,
            mtq,
        };
        self.step(&i, command, safe)
    }
}

/// The safe-mode command for frame `frame` at `time`: the ITA holds its last good thrust
/// (the drag is still there: switching it off would decay the orbit), the MTAs are zero (no
/// attitude control without measurements; as flown, the torquers are off).
pub fn safe_command(last_good: &CommandFrame, frame: u64, time: f64) -> CommandFrame {
    CommandFrame {
        frame,
        time,
        ita_thrust: last_good.ita_thrust,
        mta_thrust: [0.0; N_MTA],
        mode: mode::SAFE,
        health: 0,
        mtq_dipole: [0.0; 3],
    }
}

/// The DFAC's tasks, built and checked from one configuration.
#[derive(Clone, Debug)]
pub struct DfacTasks {
    gains: Gains,
    nominal: Nominal,
    /// Input hygiene.
    pub hygiene: Hygiene,
    /// ML3 propagation and LORF reference.
    pub ml3_propagation: Ml3PropagationTask,
    /// ML1, linear x, y, z then angular x, y, z.
    pub ml1: [Ml1Task; 6],
    /// ML2 and the acquisition.
    pub ml2: Ml2Task,
    /// Attitude law.
    pub attitude_law: AttitudeLawTask,
    /// Drag-free law.
    pub drag_free: DragFreeTask,
    /// MTA allocation.
    pub allocation: AllocationTask,
    /// Command output.
    pub output: OutputTask,
    /// ML3 GPS correction (LET).
    pub ml3_correction: Ml3CorrectionTask,
}

impl DfacTasks {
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
        if let Some(q) = n.torquers {
            positive("torquers.max_dipole", q.max_dipole)?;
            positive("torquers.max_accel", q.max_accel)?;
            if !(q.resolution.is_finite() && q.resolution >= 0.0 && q.resolution <= q.max_dipole) {
                return Err(DfacError::Nominal {
                    name: "torquers.resolution (must be in [0, max_dipole])",
                    value: q.resolution,
                });
            }
        }
        if !(n.gps_latency.is_finite() && n.gps_latency >= 0.0 && n.gps_latency < n.gps_period) {
            return Err(DfacError::Nominal {
                name: "gps_latency (must be >= 0 and < gps_period)",
                value: n.gps_latency,
            });
        }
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
        let acq_attitude = acquisition
            .as_ref()
            .map_or(gains.attitude, |a| a.attitude_gains());
        let (period, _) = correction_release(&n);
        let ml3_correction = Ml3Correction::new(gains.ml3, n.t, n.gps_period, period)
            .map_err(|_| DfacError::CorrectionPeriod(period))?;
        let ml1 = core::array::from_fn(|i| Ml1Task {
            axis: Ml1Axis::new(if i < 3 {
                gains.ml1_linear
            } else {
                gains.ml1_angular
            }),
            angular: i >= 3,
            c: i % 3,
        });
        Ok(Self {
            gains,
            nominal: n,
            hygiene: Hygiene {
                t: n.t,
                magnetic: n.torquers.is_some(),
                last_gps_frame: None,
                stu_unit: None,
                counters: Counters::default(),
            },
            ml3_propagation: Ml3PropagationTask {
                ml3: Ml3Propagation::new(n.t),
            },
            ml1,
            ml2: Ml2Task {
                t: n.t,
                fine_gains: gains.ml2,
                ml2: None,
                acquisition,
            },
            attitude_law: AttitudeLawTask {
                fine: gains.attitude,
                acquisition: acq_attitude,
            },
            drag_free: DragFreeTask {
                nominal: n,
                ita_last: None,
                counters: Counters::default(),
            },
            allocation: AllocationTask {
                nominal: n,
                alloc,
                counters: Counters::default(),
                field: None,
            },
            output: OutputTask {
                last_good: CommandFrame::default(),
                counters: Counters::default(),
            },
            ml3_correction: Ml3CorrectionTask {
                ml3: ml3_correction,
            },
        })
    }

    /// The gains in use.
    pub fn gains(&self) -> &Gains {
        &self.gains
    }

    /// The acquisition (`None` if the scenario starts on the fine sets).
    pub fn acquisition(&self) -> Option<&Acquisition> {
        self.ml2.acquisition()
    }

    /// Hygiene and saturation counters, gathered from the tasks that keep them.
    pub fn counters(&self) -> Counters {
        let (h, d, a, o) = (
            &self.hygiene.counters,
            &self.drag_free.counters,
            &self.allocation.counters,
            &self.output.counters,
        );
        Counters {
            grad_linear_rejected: h.grad_linear_rejected,
            grad_angular_rejected: h.grad_angular_rejected,
            gps_rejected: h.gps_rejected,
            stu_rejected: h.stu_rejected,
            stu_missing: h.stu_missing,
            ita_saturated: d.ita_saturated,
            ita_above_range: d.ita_above_range,
            ita_slew_limited: d.ita_slew_limited,
            mta_force_dropped: a.mta_force_dropped,
            mta_torque_scaled: a.mta_torque_scaled,
            acquisition: o.acquisition,
            field_rejected: h.field_rejected,
            mtq_saturated: a.mtq_saturated,
            mtq_no_field: a.mtq_no_field,
        }
    }

    /// The schedule table: every task with its period, offset, budget and fault policy, in
    /// precedence order (the 10 Hz chain, then the LET correction).
    pub fn schedule(&self) -> [TaskDecl; N_TASKS] {
        schedule(&self.nominal)
    }

    /// The tasks with their rows of the schedule table, in the table's order: the 10 Hz
    /// chain, then the LET correction (separately: it is the one that may run on a thread of
    /// its own).
    #[allow(clippy::type_complexity)]
    pub fn table(
        &mut self,
    ) -> (
        [(TaskDecl, &mut dyn DfacTask); N_TASKS - 1],
        (TaskDecl, &mut Ml3CorrectionTask),
    ) {
        let s = self.schedule();
        let [l0, l1, l2, a0, a1, a2] = &mut self.ml1;
        (
            [
                (s[0], &mut self.hygiene as &mut dyn DfacTask),
                (s[1], &mut self.ml3_propagation),
                (s[2], l0),
                (s[3], l1),
                (s[4], l2),
                (s[5], a0),
                (s[6], a1),
                (s[7], a2),
                (s[8], &mut self.ml2),
                (s[9], &mut self.attitude_law),
                (s[10], &mut self.drag_free),
                (s[11], &mut self.allocation),
                (s[12], &mut self.output),
            ],
            (s[13], &mut self.ml3_correction),
        )
    }
}

/// The ML3 correction's period (the GPS period in frames) and offset: one frame after the
/// receiver delivers its fix (its latency in frames), so the fix the hygiene accepted is on
/// the bus at the release.
pub fn correction_release(n: &Nominal) -> (u32, u32) {
    let frames = |s: f64| libm::round(s / n.t).clamp(1.0, 1e6) as u32;
    let period = frames(n.gps_period);
    let latency = libm::round(n.gps_latency / n.t).clamp(0.0, 1e6) as u32;
    (period, (latency + 1) % period)
}

/// The nominal data a task set was built with.
pub fn nominal_of(t: &DfacTasks) -> Nominal {
    t.nominal
}

/// The DFAC's schedule table for nominal data `n` (see [`DfacTasks::schedule`]).
pub fn schedule(n: &Nominal) -> [TaskDecl; N_TASKS] {
    let chain = |name: &'static str, budget_us: u64| TaskDecl {
        name,
        period: 1,
        offset: 0,
        budget_ns: budget_us * 1_000,
        on_fault: OnFault::Skip,
        let_io: false,
    };
    let (period, offset) = correction_release(n);
    // Budgets: about 5-10 times the p99 measured on the development host with thread CPU
    // time on (BENCHMARKS.md, "The DFAC task set"), so that a violation flags an anomaly,
    // not the shared VM's noise; the chain's sum (270 us) is 0.3 % of the 100 ms frame.
    [
        chain(names::HYGIENE, 30),
        chain(names::ML3_PROPAGATION, 50),
        chain(names::ML1[0], 10),
        chain(names::ML1[1], 10),
        chain(names::ML1[2], 10),
        chain(names::ML1[3], 10),
        chain(names::ML1[4], 10),
        chain(names::ML1[5], 10),
        chain(names::ML2, 50),
        chain(names::ATTITUDE_LAW, 10),
        chain(names::DRAG_FREE_LAW, 10),
        chain(names::ALLOCATION, 50),
        TaskDecl {
            on_fault: OnFault::SafeMode,
            ..chain(names::OUTPUT, 10)
        },
        TaskDecl {
            name: names::ML3_CORRECTION,
            period,
            offset,
            // ~1 us per release here (13 RK4 steps); at most ~35 steps whatever the input: a
            // fix at the largest accepted latency, and (the ring is kept current through a GPS
            // outage, a period per release) no catch-up over an outage.
            budget_ns: 500_000,
            on_fault: OnFault::Skip,
            let_io: true,
        },
    ]
}

/// Euler angles (roll, pitch, yaw) of R = Z(q_z) Y(q_y) X(q_x), eq. 3.
#[inline]
pub fn euler_zyx(r: &Matrix3<f64>) -> [f64; 3] {
    let qy = libm::asin((-r[(2, 0)]).clamp(-1.0, 1.0));
    let qx = libm::atan2(r[(2, 1)], r[(2, 2)]);
    let qz = libm::atan2(r[(1, 0)], r[(0, 0)]);
    [qx, qy, qz]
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gains::EigenvalueSets;

    const R: f64 = 6.63e6; // m: 255 km altitude
    const V: f64 = 7.754e3; // m/s: circular speed there

    /// The default scenario's fine-pointing sets and design values (the MTA design, or the
    /// torquers as flown).
    fn config(torquers: Option<TorquerLimits>) -> DfacConfig {
        DfacConfig {
            eigenvalues: EigenvalueSets {
                ml1_linear: [0.0, 0.7, 0.75],
                ml1_angular: [0.0, 0.985, 0.99],
                ml2: [0.9995, 0.99945, 0.9994, 0.99935, 0.9993],
                ml3: [0.97, 0.975, 0.98, 0.985],
                attitude: [0.9994, 0.9992],
            },
            acquisition: None,
            nominal: Nominal {
                t: 0.1,
                gps_period: 1.0,
                gps_latency: 0.2,
                mass: 1050.0,
                inertia: [173.8, 2823.9, 2796.6],
                b_ita: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                b_mta: crate::allocation::tests::two_rings(),
                mta_max: 1.5e-3,
                ita_range: [1e-3, 20e-3],
                ita_slew: 2.5e-3,
                ita_resolution: 12e-6,
                torquers,
            },
        }
    }

    /// A sensor frame with every measurement valid and in range: a GPS fix sampled `lag`
    /// frames ago on a circular equatorial orbit, the body on the J2000 axes.
    fn sensors(frame: u64, lag: u64) -> SensorFrame {
        let t = frame as f64 * 0.1;
        let tag = (frame - lag) as f64 * 0.1;
        let w = V / R;
        let (s, c) = (libm::sin(w * tag), libm::cos(w * tag));
        SensorFrame {
            frame,
            time: t,
            valid: sensor_valid::GRAD_LINEAR
                | sensor_valid::GRAD_ANGULAR
                | sensor_valid::GPS
                | sensor_valid::STU,
            stu_unit: 0,
            grad_linear: [-1e-5, 2e-7, -3e-7],
            grad_angular: [1e-8, -2e-8, 3e-8],
            gps_position: [R * c, R * s, 0.0],
            gps_velocity: [-V * s, V * c, 0.0],
            gps_time: tag,
            stu_quaternion: [1.0, 0.0, 0.0, 0.0],
            magnetometer: [0.0; 3],
        }
    }

    /// A bus whose every task output holds a value no task writes, so that a write shows.
    fn poisoned() -> Bus {
        let cmd = CommandFrame {
            frame: 77,
            time: 7.7,
            ita_thrust: 1.0,
            mta_thrust: [1.0; N_MTA],
            mode: 99,
            health: u32::MAX,
            mtq_dipole: [1.0; 3],
        };
        Bus {
            sensors: SensorFrame::default(),
            measurements: Measurements {
                grad_linear: Some([1.0; 3]),
                grad_angular: Some([1.0; 3]),
                stu: None,
                field: Some([1.0; 3]),
            },
            fix: None,
            ml3_correction: CorrectionOutput::default(),
            reference: Some(Reference {
                r_o: Matrix3::identity(),
                w_l: 1.0,
                w_l_dot: 1.0,
            }),
            d_linear: [1.0; 3],
            d_angular: [1.0; 3],
            attitude: AttitudeEstimate {
                active: true,
                q: [1.0; 3],
                ..AttitudeEstimate::default()
            },
            c_q: [1.0; 3],
            ita: ItaCommand { thrust: 1.0 },
            mta: [1.0; N_MTA],
            mtq: [1.0; 3],
            applied: Some(Applied {
                linear: [1e-6; 3],
                angular: [1e-9; 3],
                attitude: [1e-9; 3],
                kin: [0.0; 3],
            }),
            health: Health {
                hygiene: u32::MAX,
                ml3_propagation: u32::MAX,
                drag_free: u32::MAX,
                allocation: u32::MAX,
            },
            command: cmd,
            safe: cmd,
        }
    }

    /// The fields (and health words, and ML1 elements) that differ between `a` and `b`.
    /// Destructured whole: a field added to the bus does not compile until it is listed.
    fn changed(a: &Bus, b: &Bus) -> Vec<&'static str> {
        let Bus {
            sensors,
            measurements,
            fix,
            ml3_correction,
            reference,
            d_linear,
            d_angular,
            attitude,
            c_q,
            ita,
            mta,
            mtq,
            applied,
            health,
            command,
            safe,
        } = a;
        let Health {
            hygiene,
            ml3_propagation,
            drag_free,
            allocation,
        } = health;
        let mut out = Vec::new();
        let mut check = |name: &'static str, same: bool| {
            if !same {
                out.push(name);
            }
        };
        check("sensors", *sensors == b.sensors);
        check("measurements", *measurements == b.measurements);
        check("fix", *fix == b.fix);
        check("ml3_correction", *ml3_correction == b.ml3_correction);
        check("reference", *reference == b.reference);
        const LIN: [&str; 3] = ["d_linear[0]", "d_linear[1]", "d_linear[2]"];
        const ANG: [&str; 3] = ["d_angular[0]", "d_angular[1]", "d_angular[2]"];
        for c in 0..3 {
            check(LIN[c], d_linear[c] == b.d_linear[c]);
            check(ANG[c], d_angular[c] == b.d_angular[c]);
        }
        check("attitude", *attitude == b.attitude);
        check("c_q", *c_q == b.c_q);
        check("ita", *ita == b.ita);
        check("mta", *mta == b.mta);
        check("mtq", *mtq == b.mtq);
        check("applied", *applied == b.applied);
        check("health.hygiene", *hygiene == b.health.hygiene);
        check(
            "health.ml3_propagation",
            *ml3_propagation == b.health.ml3_propagation,
        );
        check("health.drag_free", *drag_free == b.health.drag_free);
        check("health.allocation", *allocation == b.health.allocation);
        check("command", *command == b.command);
        check("safe", *safe == b.safe);
        out
    }

    /// What each task may write (its own outputs), in the schedule table's order.
    const OWNED: [&[&str]; N_TASKS] = [
        &["measurements", "fix", "health.hygiene"],
        &["reference", "health.ml3_propagation"],
        &["d_linear[0]"],
        &["d_linear[1]"],
        &["d_linear[2]"],
        &["d_angular[0]"],
        &["d_angular[1]"],
        &["d_angular[2]"],
        &["attitude"],
        &["c_q"],
        &["ita", "health.drag_free"],
        &["mta", "mtq", "applied", "health.allocation"],
        &["command", "safe"],
        &["ml3_correction"],
    ];
    const ALLOCATION: usize = 11;

    /// Runs the 10 Hz chain on `bus` for `frame`, checking that each task wrote only its own
    /// outputs; gives back what each one changed, in the table's order.
    fn chain(tasks: &mut DfacTasks, frame: u64, bus: &mut Bus) -> Vec<Vec<&'static str>> {
        let (chain, _) = tasks.table();
        let mut writes = Vec::new();
        for (i, (decl, task)) in chain.into_iter().enumerate() {
            let before = *bus;
            task.run(frame, bus).unwrap();
            let w = changed(&before, bus);
            for f in &w {
                assert!(
                    OWNED[i].contains(f),
                    "{} wrote {f}, not one of its outputs {:?}",
                    decl.name,
                    OWNED[i]
                );
            }
            writes.push(w);
        }
        writes
    }

    #[test]
    fn a_frame_through_the_set_has_each_output_written_by_its_task_only() {
        let mut tasks = DfacTasks::new(&config(None)).unwrap();
        assert_eq!(tasks.schedule()[ALLOCATION].name, names::ALLOCATION);
        let mut bus = poisoned();
        bus.sensors = sensors(0, 0);
        let writes = chain(&mut tasks, 0, &mut bus);
        // Every output is overwritten in the frame (the MTA design leaves the torquers alone,
        // and the fix is a latch the hygiene writes when a GPS fix is accepted, as here).
        for (i, w) in writes.iter().enumerate() {
            let must: Vec<&str> = OWNED[i].iter().copied().filter(|f| *f != "mtq").collect();
            assert_eq!(w, &must, "task {i}");
        }
        let s = bus.sensors;
        // Hygiene: all accepted, unchanged; its word clear.
        assert_eq!(
            bus.measurements,
            Measurements {
                grad_linear: Some(s.grad_linear),
                grad_angular: Some(s.grad_angular),
                stu: Some(UnitQuaternion::identity()),
                field: None,
            }
        );
        assert_eq!(
            bus.fix,
            Some(Fix {
                arrived: 0,
                tag: 0,
                pv: Pv {
                    r: Vector3::from(s.gps_position),
                    v: Vector3::from(s.gps_velocity),
                },
            })
        );
        assert_eq!(bus.health.hygiene, 0);
        // No correction yet: no reference, ML2 and the attitude law idle.
        assert_eq!(bus.reference, None);
        assert_eq!(bus.health.ml3_propagation, health::REFERENCE_NOT_READY);
        assert_eq!(
            bus.attitude,
            AttitudeEstimate {
                fine: true,
                ..AttitudeEstimate::default()
            }
        );
        assert_eq!(bus.c_q, [0.0; 3]);
        // The ITA on its range and resolution grid, the MTAs within their limits.
        let u = bus.ita.thrust;
        assert!((1e-3..=20e-3).contains(&u), "{u}");
        // A whole number of 12 uN steps, to the round-off of q * r (a few ulp of q ~ 1e3).
        let q = u / 12e-6;
        assert!((q - libm::round(q)).abs() < 1e-9, "{q}");
        assert!(bus.mta.iter().all(|x| (0.0..=1.5e-3).contains(x)));
        // The command: the tasks' outputs, the OR of the words, the frame's number and time.
        let c = bus.command;
        assert_eq!(
            c,
            CommandFrame {
                frame: 0,
                time: 0.0,
                ita_thrust: u,
                mta_thrust: bus.mta,
                mode: mode::DFAC,
                health: bus.health.merged(),
                mtq_dipole: bus.mtq,
            }
        );
        assert!(c.health & health::REFERENCE_NOT_READY != 0);
        assert_eq!(bus.safe, safe_command(&c, 0, 0.0));
    }

    #[test]
    fn as_flown_the_allocation_writes_the_torquers_and_zero_mtas() {
        let lim = TorquerLimits {
            max_dipole: 400.0,
            resolution: 0.2,
            max_accel: 1e-6,
        };
        let mut tasks = DfacTasks::new(&config(Some(lim))).unwrap();
        let mut bus = poisoned();
        bus.sensors = sensors(0, 0);
        bus.sensors.valid |= sensor_valid::MAGNETOMETER;
        bus.sensors.magnetometer = [2.1e-5, -1.3e-5, 3.4e-5];
        let writes = chain(&mut tasks, 0, &mut bus);
        assert_eq!(writes[ALLOCATION], OWNED[ALLOCATION]);
        assert_eq!(bus.mta, [0.0; N_MTA]);
        // The attitude law is idle (no reference): no torque asked, no dipole, no flag.
        assert_eq!(bus.mtq, [0.0; 3]);
        assert_eq!(bus.health.allocation, 0);
        assert_eq!(bus.command.mtq_dipole, bus.mtq);
    }

    #[test]
    fn the_output_publishes_the_or_of_the_task_words_with_its_mode_flags() {
        let words = Health {
            hygiene: health::STU_MISSING | health::GPS_REJECTED,
            ml3_propagation: health::REFERENCE_NOT_READY,
            drag_free: health::ITA_SATURATED,
            allocation: health::MTA_FORCE_DROPPED,
        };
        let or = health::STU_MISSING
            | health::GPS_REJECTED
            | health::REFERENCE_NOT_READY
            | health::ITA_SATURATED
            | health::MTA_FORCE_DROPPED;
        assert_eq!(words.merged(), or);
        // Each word on its own reaches the command (no word is dropped by the merge).
        for w in [
            Health {
                hygiene: 1,
                ..Health::default()
            },
            Health {
                ml3_propagation: 2,
                ..Health::default()
            },
            Health {
                drag_free: 4,
                ..Health::default()
            },
            Health {
                allocation: 8,
                ..Health::default()
            },
        ] {
            assert_ne!(w.merged(), 0, "{w:?}");
        }
        let mut tasks = DfacTasks::new(&config(None)).unwrap();
        for (acquiring, shadow, mode, extra) in [
            (false, false, mode::DFAC, 0),
            (true, false, mode::ACQUISITION, health::ACQUISITION),
            (
                true,
                true,
                mode::ACQUISITION,
                health::ACQUISITION | health::FINE_SHADOW,
            ),
        ] {
            let mut bus = Bus {
                health: words,
                attitude: AttitudeEstimate {
                    acquiring,
                    shadow,
                    ..AttitudeEstimate::default()
                },
                ..Bus::default()
            };
            let before = bus;
            tasks.output.run(0, &mut bus).unwrap();
            assert_eq!(bus.command.health, or | extra);
            assert_eq!(bus.command.mode, mode);
            // The output reads the words, it does not clear them.
            assert_eq!(changed(&before, &bus), ["command", "safe"]);
        }
    }

    #[test]
    fn each_task_overwrites_its_own_health_word_every_frame() {
        let mut tasks = DfacTasks::new(&config(None)).unwrap();
        // Frame 0: no star tracker, a linear measurement out of range (1 m/s^2), no
        // correction yet.
        let mut s = sensors(0, 0);
        s.valid &= !sensor_valid::STU;
        s.grad_linear[1] = 1.0;
        let mut bus = Bus {
            sensors: s,
            ..Bus::default()
        };
        chain(&mut tasks, 0, &mut bus);
        assert_eq!(
            bus.health.hygiene,
            health::STU_MISSING | health::GRAD_LINEAR_REJECTED
        );
        assert_eq!(bus.health.ml3_propagation, health::REFERENCE_NOT_READY);
        // No drag measured yet: the ITA demand is below its range.
        assert!(bus.health.drag_free & health::ITA_SATURATED != 0);
        assert_eq!(
            bus.health.drag_free & !(health::ITA_SATURATED | health::ITA_SLEW_LIMITED),
            0
        );
        assert_eq!(
            bus.health.allocation & !(health::MTA_FORCE_DROPPED | health::MTA_TORQUE_SCALED),
            0
        );
        assert_eq!(bus.command.health, bus.health.merged());
        // Frame 1, every measurement good: the hygiene's word is clear again (overwritten, not
        // accumulated), the others keep only what is still true.
        bus.sensors = sensors(1, 1);
        chain(&mut tasks, 1, &mut bus);
        assert_eq!(bus.health.hygiene, 0);
        assert_eq!(bus.health.ml3_propagation, health::REFERENCE_NOT_READY);
        assert_eq!(bus.command.health, bus.health.merged());
        assert_eq!(
            bus.command.health & (health::STU_MISSING | health::GRAD_LINEAR_REJECTED),
            0
        );
    }

    #[test]
    fn the_let_view_samples_the_fix_and_publishes_the_correction_only() {
        let mut tasks = DfacTasks::new(&config(None)).unwrap();
        let mut bus = poisoned();
        bus.sensors = sensors(0, 0);
        chain(&mut tasks, 0, &mut bus);
        assert!(bus.fix.is_some());
        // Sample: the view gets the fix and nothing else.
        let mut view = Bus::default();
        Bus::sample(&mut view, &bus);
        assert_eq!(
            view,
            Bus {
                fix: bus.fix,
                ..Bus::default()
            }
        );
        assert_eq!(CorrectionInput::of(&view), CorrectionInput::of(&bus));
        // The name is not what routes the copy: the types are.
        let mut other = Bus::default();
        Bus::sample(&mut other, &bus);
        assert_eq!(other, view);
        // The release on the view writes its output and nothing else: the first fix starts
        // the ring, the correction is for the deadline (release + period).
        let (_, (decl, corr)) = tasks.table();
        let release = u64::from(decl.offset);
        let before = view;
        corr.run(release, &mut view).unwrap();
        assert_eq!(changed(&before, &view), ["ml3_correction"]);
        let c = view.ml3_correction.correction.unwrap();
        assert_eq!(c.frame, release + u64::from(decl.period));
        // Publish: the bus gets the correction and nothing else of the view (whose other
        // fields are poisoned here to show it).
        let mut view = Bus {
            ml3_correction: view.ml3_correction,
            ..poisoned()
        };
        view.fix = None;
        let before = bus;
        Bus::publish(&mut bus, &view);
        assert_eq!(
            bus,
            Bus {
                ml3_correction: view.ml3_correction,
                ..before
            }
        );
    }

    #[test]
    fn frames_through_the_set_and_its_let_boundary_reach_the_reference_at_the_deadline() {
        let mut tasks = DfacTasks::new(&config(None)).unwrap();
        let (mut bus, mut view) = (Bus::default(), Bus::default());
        let (period, offset) = correction_release(&tasks.nominal);
        assert_eq!((period, offset), (10, 3)); // 1 s GPS period, 0.2 s latency, at 10 Hz
        for k in 0..30u64 {
            let released = k % u64::from(period) == u64::from(offset);
            if released {
                Bus::publish(&mut bus, &view);
                Bus::sample(&mut view, &bus);
            }
            // A fix every second, delivered 2 frames after it was sampled.
            bus.sensors = sensors(k, 2.min(k));
            if k % 10 != 2 {
                bus.sensors.valid &= !sensor_valid::GPS;
            }
            chain(&mut tasks, k, &mut bus);
            if released {
                let (_, (_, corr)) = tasks.table();
                corr.run(k, &mut view).unwrap();
            }
            // The first correction (released at frame 3 with the fix of frame 2) becomes
            // visible at its deadline, frame 13, and the propagation adopts it there.
            let ready = k >= 13;
            assert_eq!(bus.reference.is_some(), ready, "frame {k}");
            assert_eq!(
                bus.command.health & health::REFERENCE_NOT_READY == 0,
                ready,
                "frame {k}"
            );
            assert_eq!(bus.command.health, bus.health.merged(), "frame {k}");
            assert_eq!(bus.command.mode, mode::DFAC);
        }
        // With a reference and a star-tracker attitude, ML2 runs and the attitude law acts.
        assert!(bus.attitude.active);
        assert!(bus.c_q.iter().any(|x| *x != 0.0));
    }
}
