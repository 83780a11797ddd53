//! The inputs every DFAC task is measured on: nominal (fine pointing of a closed-loop run) and
//! worst (the path of most work, found by reading the task's branches), and the random
//! candidates of the search that checks each worst input.
//!
//! A [`Case`] is one release of one task, self-contained: the task's state just before the
//! release (a clone), the bus it reads (or, for the LET correction, its view) and the frame.
//! Running a case never touches the task set it came from, so the instruction probe and
//! `dfac timing --inputs worst` can run the same release again and again.
//!
//! Worst inputs, task by task (the reason in each case's `label`, printed by `dfac wcet`):
//!
//! * `hygiene`: every sensor valid and accepted (the accepted GPS fix builds the fix and its
//!   tag, the accepted quaternion is normalised; a rejection stops a check early), the GPS at
//!   the largest accepted latency, the star tracker switched; as flown also the magnetometer.
//! * `ml3_propagation`: no data-dependent branch beyond "ready": an RK4 step of J2 gravity,
//!   the LORF and the central difference (adopting a correction replaces the step: less
//!   work). A release after k frames skipped by the overrun policy takes k more steps.
//! * `ml1_*`, `attitude_law`, `output`: straight-line arithmetic once running (ML1: the
//!   applied command and a measurement present; the attitude law: ML2 active; output: a finite
//!   command in acquisition with the shadow flags).
//! * `ml2`: the acquisition's handover frame (the fine ML2 replaces the fast one after its
//!   measurement law in the shadow) or its seed frame, with the star-tracker attitude that
//!   takes libm's longest paths in the Euler angles (asin above 0.5, atan2 in its reduced
//!   ranges).
//! * `drag_free_law`: a demand above the ITA's range: clamped, slew-limited and quantised.
//! * `allocation`: a torque demand that does not fit even without force, and a lateral force
//!   that does not fit whole beside the torques' largest fraction: the exact solve, the whole
//!   torque, 24 bisection steps on the torque, the whole force, 24 steps on the force, and the
//!   final solve (52 solves of the least-thrust problem, every bisection probe feasible: the
//!   longest path through each); as flown, a saturating demand in a field
//!   (scaled dipole, quantised to the rods' resolution).
//! * `ml3_correction`: a new fix at the largest latency the hygiene accepts (15 frames),
//!   delivered just after the previous release: its re-propagation from the tag to the
//!   deadline is the longest (35 RK4 steps). Through a GPS outage the ring is kept current a
//!   period per release, so an outage adds no catch-up.

use anyhow::{anyhow, Context};
use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

use dfac_ipc::{sensor_valid, SensorFrame};
use dfac_tasks::acquisition::Phase;
use dfac_tasks::dfac::{
    names, AllocationTask, AttitudeLawTask, DragFreeTask, Fault, Hygiene, Ml1Task, Ml2Task,
    Ml3CorrectionTask, Ml3PropagationTask, OutputTask,
};
use dfac_tasks::ml3::{Fix, Pv};
use dfac_tasks::{Bus, DfacTask, DfacTasks};

use crate::scenario::{Overrides, Scenario, Spacecraft};

/// First frame of the nominal window: 3000 s, fine pointing (the handover is at 2400 s after
/// ML2's start).
pub const NOMINAL_START: usize = 30_000;
/// Frames of the nominal window (every task's nominal count is its largest over them).
pub const NOMINAL_FRAMES: usize = 100;
/// Frames the nominal recording must hold.
pub const RECORD_FRAMES: usize = NOMINAL_START + NOMINAL_FRAMES;

/// Which input a case is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// A release of the nominal window.
    Nominal,
    /// The documented worst input.
    Worst,
    /// A random candidate of the search (must not exceed the worst).
    Search,
}

impl Kind {
    /// The word used in the probe's manifest.
    pub fn word(self) -> &'static str {
        match self {
            Kind::Nominal => "nominal",
            Kind::Worst => "worst",
            Kind::Search => "search",
        }
    }
}

/// One DFAC task's state, by value (cloned from a task set).
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)] // by value on purpose: a clone must not allocate
pub enum OneTask {
    /// Input hygiene.
    Hygiene(Hygiene),
    /// ML3 propagation.
    Ml3Propagation(Ml3PropagationTask),
    /// One ML1 axis.
    Ml1(Ml1Task),
    /// ML2 with the acquisition.
    Ml2(Ml2Task),
    /// Attitude law.
    AttitudeLaw(AttitudeLawTask),
    /// Drag-free law.
    DragFree(DragFreeTask),
    /// Allocation (MTAs or, as flown, torquers).
    Allocation(AllocationTask),
    /// Command output.
    Output(OutputTask),
    /// ML3 correction (LET: it runs on its view).
    Correction(Ml3CorrectionTask),
}

impl OneTask {
    /// The task of index `i` of the schedule table (the 10 Hz chain, then the correction).
    pub fn of(t: &DfacTasks, i: usize) -> Self {
        match i {
            0 => Self::Hygiene(t.hygiene.clone()),
            1 => Self::Ml3Propagation(t.ml3_propagation.clone()),
            2..=7 => Self::Ml1(t.ml1[i - 2]),
            8 => Self::Ml2(t.ml2.clone()),
            9 => Self::AttitudeLaw(t.attitude_law),
            10 => Self::DragFree(t.drag_free.clone()),
            11 => Self::Allocation(t.allocation.clone()),
            12 => Self::Output(t.output.clone()),
            _ => Self::Correction(t.ml3_correction.clone()),
        }
    }
}

impl DfacTask for OneTask {
    #[inline]
    fn run(&mut self, frame: u64, bus: &mut Bus) -> Result<(), Fault> {
        match self {
            Self::Hygiene(t) => t.run(frame, bus),
            Self::Ml3Propagation(t) => t.run(frame, bus),
            Self::Ml1(t) => t.run(frame, bus),
            Self::Ml2(t) => t.run(frame, bus),
            Self::AttitudeLaw(t) => t.run(frame, bus),
            Self::DragFree(t) => t.run(frame, bus),
            Self::Allocation(t) => t.run(frame, bus),
            Self::Output(t) => t.run(frame, bus),
            Self::Correction(t) => t.run(frame, bus),
        }
    }
}

/// One release of one task, self-contained.
#[derive(Clone, Debug)]
pub struct Case {
    /// The task's name; `@as_flown` for the as-flown variant of a task whose code differs.
    pub task: String,
    /// Nominal, worst or search.
    pub kind: Kind,
    /// What the input is.
    pub label: String,
    /// The release's frame.
    pub frame: u64,
    /// The task's state before the release.
    pub state: OneTask,
    /// The bus (the correction: its view) before the release.
    pub bus: Bus,
}

impl Case {
    /// Runs the release on copies (the case is unchanged).
    #[inline]
    pub fn run_copy(&self, state: &mut OneTask, bus: &mut Bus) -> Result<(), Fault> {
        state.clone_from(&self.state);
        *bus = self.bus;
        state.run(self.frame, bus)
    }
}

/// Names of the schedule table's tasks, in order.
pub fn task_names() -> [&'static str; dfac_tasks::dfac::N_TASKS] {
    let n = names::ML1;
    [
        names::HYGIENE,
        names::ML3_PROPAGATION,
        n[0],
        n[1],
        n[2],
        n[3],
        n[4],
        n[5],
        names::ML2,
        names::ATTITUDE_LAW,
        names::DRAG_FREE_LAW,
        names::ALLOCATION,
        names::OUTPUT,
        names::ML3_CORRECTION,
    ]
}

/// Uniform in [0, 1) from 53 random bits.
fn unit(rng: &mut ChaCha8Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// `+-10^[lo, hi]`, log-uniform magnitude, random sign.
fn signed_log(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    let m = 10f64.powf(lo + (hi - lo) * unit(rng));
    if rng.next_u64() & 1 == 0 {
        m
    } else {
        -m
    }
}

/// A uniformly random unit quaternion (Shoemake).
fn random_quaternion(rng: &mut ChaCha8Rng) -> [f64; 4] {
    let (u1, u2, u3) = (unit(rng), unit(rng), unit(rng));
    let tau = 2.0 * core::f64::consts::PI;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    [
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
        b * (tau * u3).cos(),
    ]
}

/// ML2's costliest attitude class (roll, pitch, yaw from the LORF, rad): atan2 in its
/// [11/16, 19/16) range of |y/x| with x < 0 for roll and yaw, asin above 0.5 for pitch
/// (measured: `dfac wcet`'s grid of every class).
pub fn ml2_worst() -> (f64, f64, f64) {
    let angle = f64::atan2(0.55, -1.0);
    (angle, -(0.8f64).asin(), angle)
}

/// The star-tracker quaternion whose attitude from the LORF of `bus`'s reference is (roll,
/// pitch, yaw), as ML2 reads it (`euler_zyx` of `r_o^T R(q)`).
fn attitude(bus: &Bus, roll: f64, pitch: f64, yaw: f64) -> Option<nalgebra::UnitQuaternion<f64>> {
    let rf = bus.reference?;
    let body = nalgebra::Rotation3::from_euler_angles(roll, pitch, yaw);
    let r = nalgebra::Rotation3::from_matrix_unchecked(rf.r_o * body.into_inner());
    Some(nalgebra::UnitQuaternion::from_rotation_matrix(&r))
}

/// Records `n` sensor frames (and the DFAC's commands) of a lockstep closed-loop run.
pub fn record(n: usize) -> anyhow::Result<(Vec<SensorFrame>, Vec<dfac_ipc::CommandFrame>)> {
    let scn = Scenario::default_scenario();
    let mut plant =
        dfac_sim::Plant::new(&scn.plant, scn.run.seed).context("building the fine model")?;
    let cfg = scn.dfac_config().context("configuring the DFAC")?;
    let mut sensors = Vec::with_capacity(n);
    let mut commands = Vec::with_capacity(n);
    crate::flight::with_dfac(&cfg, |dfac| {
        let (mut s, _) = plant.initial();
        for i in 0..n {
            sensors.push(s);
            let cmd = dfac.step(&s);
            commands.push(cmd);
            if i + 1 < n {
                s = plant.step(&cmd).0;
            }
        }
    })?;
    Ok((sensors, commands))
}

/// The DFAC configuration of a mode.
pub fn config(mode: Spacecraft) -> anyhow::Result<dfac_tasks::DfacConfig> {
    let scn = Scenario::load(
        None,
        &Overrides {
            mode: Some(mode),
            ..Default::default()
        },
    )
    .context("loading the default scenario")?;
    scn.dfac_config().context("configuring the DFAC")
}

/// The cases: `frames` (a closed-loop recording of the default scenario, at least
/// [`RECORD_FRAMES`]) replayed through a fresh task set, every task's release taken at the
/// nominal window, the acquisition's seed and handover, and the worst inputs built on them;
/// `search` random candidates per data-dependent task.
pub fn cases(frames: &[SensorFrame], search: usize) -> anyhow::Result<Vec<Case>> {
    if frames.len() < RECORD_FRAMES {
        return Err(anyhow!(
            "{} recorded frames, {RECORD_FRAMES} needed",
            frames.len()
        ));
    }
    let cfg = config(Spacecraft::MtaDesign)?;
    let mut tasks = DfacTasks::new(&cfg).map_err(|e| anyhow!("building the DFAC: {e}"))?;
    let decl = tasks.schedule();
    let corr = decl[13];
    let names = task_names();
    let mut out = Vec::new();
    let mut bus = Bus::default();
    let mut view = Bus::default();
    let mut pending = false;
    // Snapshots for the worst cases: (task state, bus) before the task at frame F, the
    // ML2 seed and handover releases, a shadow frame for the output.
    let mut at_f: Vec<Option<(OneTask, Bus)>> = vec![None; 13];
    let mut ml2_phase: Vec<(u64, &'static str, OneTask, Bus)> = Vec::new();
    let mut shadow_output: Option<(u64, OneTask, Bus)> = None;
    let mut correction_f: Option<(u64, OneTask, Bus)> = None;
    let mut last_gps: Option<SensorFrame> = None;
    let nominal = NOMINAL_START..RECORD_FRAMES;
    for (k, s) in frames[..RECORD_FRAMES].iter().enumerate() {
        let frame = k as u64;
        let released = frame % u64::from(corr.period) == u64::from(corr.offset);
        if released {
            if pending {
                Bus::publish(&mut bus, &view);
            }
            Bus::sample(&mut view, &bus);
            pending = true;
        }
        bus.sensors = *s;
        if s.valid & sensor_valid::GPS != 0 {
            last_gps = Some(*s);
        }
        let phase = |t: &DfacTasks| t.acquisition().map(|a| a.phase());
        // The chain task by task: a task's state is cloned before its release where a case
        // needs it.
        for i in 0..13 {
            let keep_nominal = nominal.contains(&k);
            let keep_f = k == NOMINAL_START;
            let keep_ml2 = i == 8
                && tasks
                    .acquisition()
                    .is_some_and(|a| a.phase() != Phase::Fine);
            let keep_out =
                i == 12 && shadow_output.is_none() && phase(&tasks) == Some(Phase::Shadow);
            let pre = (keep_nominal || keep_f || keep_ml2 || keep_out)
                .then(|| (OneTask::of(&tasks, i), bus));
            let before = phase(&tasks);
            {
                let (chain, _) = tasks.table();
                let (_, t) = chain.into_iter().nth(i).expect("13 chain tasks");
                let _ = t.run(frame, &mut bus);
            }
            if let Some((state, b)) = pre {
                if keep_nominal {
                    out.push(Case {
                        task: names[i].to_string(),
                        kind: Kind::Nominal,
                        label: format!("fine pointing, frame {k}"),
                        frame,
                        state: state.clone(),
                        bus: b,
                    });
                }
                if keep_f {
                    at_f[i] = Some((state.clone(), b));
                }
                if keep_ml2 && phase(&tasks) != before {
                    let what = match phase(&tasks) {
                        Some(Phase::Shadow) => "seed",
                        _ => "handover",
                    };
                    ml2_phase.push((frame, what, state.clone(), b));
                }
                if keep_out {
                    shadow_output = Some((frame, state, b));
                }
            }
        }
        if released {
            let keep = nominal.contains(&k) || (correction_f.is_none() && k >= NOMINAL_START);
            let pre = keep.then(|| (OneTask::of(&tasks, 13), view));
            let (_, (_, c)) = tasks.table();
            let _ = c.run(frame, &mut view);
            if let Some((state, v)) = pre {
                if nominal.contains(&k) {
                    out.push(Case {
                        task: names[13].to_string(),
                        kind: Kind::Nominal,
                        label: format!("fine pointing, release at frame {k}"),
                        frame,
                        state: state.clone(),
                        bus: v,
                    });
                }
                if correction_f.is_none() {
                    correction_f = Some((frame, state, v));
                }
            }
        }
    }
    let f = NOMINAL_START as u64;
    let get = |i: usize| {
        at_f[i]
            .clone()
            .ok_or_else(|| anyhow!("no state of task {i} at {f}"))
    };
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let case = |i: usize, kind: Kind, label: String, frame: u64, state: OneTask, bus: Bus| Case {
        task: names[i].to_string(),
        kind,
        label,
        frame,
        state,
        bus,
    };

    // hygiene: every sensor valid and accepted, GPS at the largest accepted latency.
    let gps = last_gps.ok_or_else(|| anyhow!("no GPS fix in the recording"))?;
    let all_valid = |b: &mut Bus, lag_frames: f64| {
        let s = &mut b.sensors;
        s.valid = sensor_valid::GRAD_LINEAR
            | sensor_valid::GRAD_ANGULAR
            | sensor_valid::GPS
            | sensor_valid::STU
            | sensor_valid::MAGNETOMETER;
        s.gps_position = gps.gps_position;
        s.gps_velocity = gps.gps_velocity;
        s.gps_time = s.time - lag_frames * cfg.nominal.t;
        s.stu_unit ^= 1;
        s.magnetometer = [2.1e-5, -1.3e-5, 3.4e-5];
    };
    let (hs, hb) = get(0)?;
    let mut b = hb;
    all_valid(&mut b, 15.0);
    out.push(case(
        0,
        Kind::Worst,
        "every sensor valid and accepted, GPS latency 15 frames, star tracker switched".into(),
        f,
        hs.clone(),
        b,
    ));
    let candidate = |rng: &mut ChaCha8Rng| {
        let mut b = hb;
        all_valid(&mut b, (unit(rng) * 15.4).floor());
        let s = &mut b.sensors;
        s.valid = (rng.next_u64() as u32) & 0x1f;
        // Each sensor: accepted, or rejected by one of its checks.
        let r = rng.next_u64();
        if r & 1 != 0 {
            s.grad_linear[0] = if r & 2 != 0 { f64::NAN } else { 1.0 };
        }
        if r & 4 != 0 {
            s.grad_angular[2] = if r & 8 != 0 { f64::INFINITY } else { 1.0 };
        }
        if r & 16 != 0 {
            s.gps_position[0] *= if r & 32 != 0 { 2.0 } else { f64::NAN };
        }
        if r & 64 != 0 {
            s.stu_quaternion[1] += if r & 128 != 0 { 0.1 } else { f64::NAN };
        }
        if r & 256 != 0 {
            s.gps_time = s.time - 40.0 * cfg.nominal.t;
        }
        if r & 512 != 0 {
            s.stu_quaternion = random_quaternion(rng);
        }
        if r & 1024 != 0 {
            s.magnetometer[1] = if r & 2048 != 0 { f64::NAN } else { 1.0 };
        }
        let label = format!("valid {:#x}, rejections {:#x}", s.valid, r & 0xfff);
        (b, label)
    };
    for _ in 0..search {
        let (b, label) = candidate(&mut rng);
        out.push(case(0, Kind::Search, label, f, hs.clone(), b));
    }

    // The data-independent tasks: their worst input is the frame-F release.
    for (i, why) in [
        (
            1,
            "ready, no correction adopted (an RK4 step, the LORF, the central difference)",
        ),
        (2, "applied command and measurement present"),
        (3, "applied command and measurement present"),
        (4, "applied command and measurement present"),
        (5, "applied command and measurement present"),
        (6, "applied command and measurement present"),
        (7, "applied command and measurement present"),
        (9, "ML2 active (eq. 26 on three axes)"),
    ] {
        let (s, b) = get(i)?;
        out.push(case(i, Kind::Worst, format!("{why}, frame {f}"), f, s, b));
    }

    // ml2: seed and handover frames, the recorded and the worst attitude; search: random
    // attitudes there.
    if ml2_phase.len() < 2 {
        return Err(anyhow!(
            "the recording does not reach the acquisition's handover"
        ));
    }
    for (frame, what, state, b) in &ml2_phase {
        out.push(case(
            8,
            Kind::Worst,
            format!("acquisition {what} frame {frame}, recorded attitude"),
            *frame,
            state.clone(),
            *b,
        ));
        if *what == "handover" {
            // The Euler angles' libm paths: every class of atan2 for roll and yaw (|y/x| in
            // each of its five reduction ranges, each quadrant) and of asin for pitch (|x|
            // below 0.5, below 0.975, above): 1200 attitudes.
            let ratios = [0.2, 0.55, 0.9, 1.8, 5.0];
            let quadrant = [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)];
            let angles: Vec<f64> = ratios
                .iter()
                .flat_map(|t| quadrant.iter().map(move |(sy, sx)| f64::atan2(sy * t, *sx)))
                .collect();
            for &roll in &angles {
                for pitch in [0.3f64, 0.8, 0.99].map(|v| -v.asin()) {
                    for &yaw in &angles {
                        let mut w = *b;
                        if let Some(q) = attitude(&w, roll, pitch, yaw) {
                            w.measurements.stu = Some(q);
                            out.push(case(8, Kind::Worst, format!("acquisition handover frame {frame}, attitude roll {roll:.2} pitch {pitch:.2} yaw {yaw:.2} rad"), *frame, state.clone(), w));
                        }
                    }
                }
            }
        }
        if *what == "handover" {
            // Last of ml2's worst cases (the one `dfac timing --inputs worst` runs): the grid's
            // costliest attitude (`dfac wcet`'s table names it).
            let (roll, pitch, yaw) = ml2_worst();
            let mut w = *b;
            if let Some(q) = attitude(&w, roll, pitch, yaw) {
                w.measurements.stu = Some(q);
                out.push(case(8, Kind::Worst, format!("acquisition handover frame {frame}, attitude roll {roll:.2} pitch {pitch:.2} yaw {yaw:.2} rad (the costliest class)"), *frame, state.clone(), w));
            }
        }
        for _ in 0..search / 2 {
            let mut w = *b;
            let q = random_quaternion(&mut rng);
            let uq = nalgebra::UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
                q[0], q[1], q[2], q[3],
            ));
            w.measurements.stu = Some(uq);
            let e = w.reference.map_or([f64::NAN; 3], |rf| {
                dfac_tasks::dfac::euler_zyx(
                    &(rf.r_o.transpose() * uq.to_rotation_matrix().into_inner()),
                )
            });
            out.push(case(
                8,
                Kind::Search,
                format!(
                    "{what} frame {frame}, attitude roll {:.2} pitch {:.2} yaw {:.2} rad",
                    e[0], e[1], e[2]
                ),
                *frame,
                state.clone(),
                w,
            ));
        }
    }

    // drag_free_law: a demand above the ITA range.
    let (ds, db) = get(10)?;
    let mut b = db;
    b.d_linear[0] = -1.0; // m/s^2: thousands of N demanded
    out.push(case(
        10,
        Kind::Worst,
        "demand above the ITA range: clamped, slew-limited, quantised".into(),
        f,
        ds.clone(),
        b,
    ));
    for _ in 0..search {
        let mut b = db;
        b.d_linear[0] = signed_log(&mut rng, -9.0, 0.0);
        out.push(case(
            10,
            Kind::Search,
            format!("d_x {:.3e}", b.d_linear[0]),
            f,
            ds.clone(),
            b,
        ));
    }

    // allocation: a roll torque demand just beyond what the MTAs can give, and a lateral force
    // just beyond what fits beside the torques' largest fraction: the exact solve, the whole
    // torque and the whole force fail, and every one of the 24 + 24 bisection probes is
    // feasible (each boundary within 1e-8 of the demand, above the last probe's 1 - 2^-24); a
    // feasible solve is the longest path through the solver.
    let (a_s, ab) = get(11)?;
    let alloc = dfac_tasks::allocation::Allocator::new(cfg.nominal.b_mta, cfg.nominal.mta_max)
        .map_err(|e| anyhow!("allocator: {e}"))?;
    let n = cfg.nominal;
    let worst = |k: f64, lateral: f64| {
        let mut b = ab;
        b.c_q = [-k, 0.0, 0.0];
        b.d_angular = [0.0; 3];
        b.d_linear[1] = lateral;
        b.d_linear[2] = lateral;
        b
    };
    // The demand as the task forms it, its force scaled by `fs` and its torques by `ts`.
    let demand = |b: &Bus, fs: f64, ts: f64| {
        let (d_lin, c_q, d_ang, u_t, bt) = (b.d_linear, b.c_q, b.d_angular, b.ita.thrust, n.b_ita);
        dfac_tasks::allocation::Demand::new(
            (-d_lin[1] * n.mass - bt[1] * u_t) * fs,
            (-d_lin[2] * n.mass - bt[2] * u_t) * fs,
            ((c_q[0] - d_ang[0]) * n.inertia[0] - bt[3] * u_t) * ts,
            ((c_q[1] - d_ang[1]) * n.inertia[1] - bt[4] * u_t) * ts,
            ((c_q[2] - d_ang[2]) * n.inertia[2] - bt[5] * u_t) * ts,
        )
    };
    let fits = |b: &Bus, fs: f64, ts: f64| alloc.solve_exact(&demand(b, fs, ts)).is_some();
    // Largest x in [0, 1] with ok(x), to 200 halvings (ok(0) holds, ok(1) must not).
    let boundary = |ok: &dyn Fn(f64) -> bool, what: &str| -> anyhow::Result<f64> {
        if ok(1.0) {
            return Err(anyhow!(
                "{what} 1 fits the MTAs: the worst case needs another bound"
            ));
        }
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if ok(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Ok(hi * (1.0 + 1e-8))
    };
    let roll = boundary(
        &|k| fits(&worst(k, 0.0), 0.0, 1.0),
        "a roll demand (rad/s^2) of",
    )?;
    // The torques' fraction the task will deliver (its bisection: independent of the force).
    let ts = alloc
        .allocate(&demand(&worst(roll, 0.0), 0.0, 1.0))
        .torque_scale;
    let lateral = boundary(
        &|l| fits(&worst(roll, l), 1.0, ts),
        "a lateral acceleration (m/s^2) of",
    )?;
    let b = worst(roll, lateral);
    out.push(case(11, Kind::Worst, format!("roll demand {:.6e} rad/s^2 and lateral {:.3e} m/s^2, each 1e-8 beyond what fits: 52 solves, 49 feasible", b.c_q[0], lateral), f, a_s.clone(), b));
    for _ in 0..search {
        let mut b = ab;
        for c in 0..3 {
            b.c_q[c] = signed_log(&mut rng, -9.0, -3.0);
            b.d_angular[c] = signed_log(&mut rng, -10.0, -5.0);
        }
        b.d_linear[1] = signed_log(&mut rng, -8.0, -2.0);
        b.d_linear[2] = signed_log(&mut rng, -8.0, -2.0);
        out.push(case(
            11,
            Kind::Search,
            format!(
                "c_q {:.1e} {:.1e} {:.1e}, lateral {:.1e} {:.1e}",
                b.c_q[0], b.c_q[1], b.c_q[2], b.d_linear[1], b.d_linear[2]
            ),
            f,
            a_s.clone(),
            b,
        ));
    }

    // output: a frame of the shadow phase (acquisition flags).
    let (frame, s, b) = shadow_output.ok_or_else(|| anyhow!("no shadow frame recorded"))?;
    out.push(case(
        12,
        Kind::Worst,
        format!("finite command in acquisition, shadow flags, frame {frame}"),
        frame,
        s,
        b,
    ));

    // ml3_correction: a new fix tagged at the oldest state the ring holds, the previous fix's
    // tag (a later tag re-propagates fewer frames, an earlier one is refused as too old).
    let (rf, cs, cv) = correction_f.ok_or_else(|| anyhow!("no correction release recorded"))?;
    let fix = |arrived: u64, lag: u64| Fix {
        arrived,
        tag: arrived - lag,
        pv: Pv {
            r: nalgebra::Vector3::from(gps.gps_position),
            v: nalgebra::Vector3::from(gps.gps_velocity),
        },
    };
    let period = u64::from(corr.period);
    let latched = cv
        .fix
        .ok_or_else(|| anyhow!("no fix at the correction's release {rf}"))?;
    let lag = latched.arrived - (latched.tag - period);
    let mut v = cv;
    v.fix = Some(fix(latched.arrived, lag));
    out.push(case(13, Kind::Worst, format!("new fix tagged at the ring's oldest state (latency {lag} frames): re-propagation over {} frames", rf + period - (latched.tag - period)), rf, cs.clone(), v));
    for _ in 0..search / 2 {
        let mut v = cv;
        let arrived = rf - 1 - rng.next_u64() % period;
        v.fix = Some(fix(arrived, rng.next_u64() % 16));
        out.push(case(
            13,
            Kind::Search,
            format!("fix arrived {arrived}, tag {}", v.fix.map_or(0, |x| x.tag)),
            rf,
            cs.clone(),
            v,
        ));
    }

    // As flown: hygiene with the magnetometer, the torquer law at saturation.
    let af = config(Spacecraft::AsFlown)?;
    let af_tasks = DfacTasks::new(&af).map_err(|e| anyhow!("building the as-flown DFAC: {e}"))?;
    let hs = OneTask::of(&af_tasks, 0);
    let mut b = hb;
    all_valid(&mut b, 15.0);
    out.push(Case {
        task: format!("{}@as_flown", names[0]),
        kind: Kind::Worst,
        label: "every sensor valid and accepted (magnetometer too), GPS latency 15 frames".into(),
        frame: f,
        state: hs.clone(),
        bus: b,
    });
    let mut nb = hb;
    nb.sensors.valid |= sensor_valid::MAGNETOMETER;
    nb.sensors.magnetometer = [2.1e-5, -1.3e-5, 3.4e-5];
    out.push(Case {
        task: format!("{}@as_flown", names[0]),
        kind: Kind::Nominal,
        label: format!("frame {f} with a magnetometer reading"),
        frame: f,
        state: hs.clone(),
        bus: nb,
    });
    for _ in 0..search {
        let (b, label) = candidate(&mut rng);
        out.push(Case {
            task: format!("{}@as_flown", names[0]),
            kind: Kind::Search,
            label,
            frame: f,
            state: hs.clone(),
            bus: b,
        });
    }
    let al = OneTask::of(&af_tasks, 11);
    let field = |b: &mut Bus, field: [f64; 3]| {
        b.measurements.field = Some(field);
    };
    let mut nb = ab;
    field(&mut nb, [2.1e-5, -1.3e-5, 3.4e-5]);
    out.push(Case {
        task: format!("{}@as_flown", names[11]),
        kind: Kind::Nominal,
        label: format!("frame {f}'s attitude demand in a 42 uT field"),
        frame: f,
        state: al.clone(),
        bus: nb,
    });
    // Saturating and moderate demands in weak and strong fields, every sign combination of
    // field and demand: the law's branches (scaling, the quantisation's rounding per
    // component) take each of their paths somewhere in these 256.
    for (fm, dm) in [(4e-6, 1.0), (4e-6, 2e-6), (3e-5, 1.0), (3e-5, 2e-6)] {
        for fs in 0..8u32 {
            for ds in 0..8u32 {
                let sgn = |bits: u32, i: u32| if bits >> i & 1 == 0 { 1.0 } else { -1.0 };
                let mut wb = ab;
                let fld = [
                    0.75 * fm * sgn(fs, 0),
                    -0.5 * fm * sgn(fs, 1),
                    fm * sgn(fs, 2),
                ];
                field(&mut wb, fld);
                wb.c_q = [
                    dm * sgn(ds, 0),
                    0.7 * dm * sgn(ds, 1),
                    0.4 * dm * sgn(ds, 2),
                ];
                out.push(Case {
                    task: format!("{}@as_flown", names[11]),
                    kind: Kind::Worst,
                    label: format!(
                        "field {:.1e} {:.1e} {:.1e} T, c_q {:.1e} {:.1e} {:.1e}",
                        fld[0], fld[1], fld[2], wb.c_q[0], wb.c_q[1], wb.c_q[2]
                    ),
                    frame: f,
                    state: al.clone(),
                    bus: wb,
                });
            }
        }
    }
    for _ in 0..search {
        let mut b = ab;
        let fld = [
            signed_log(&mut rng, -5.5, -4.0),
            signed_log(&mut rng, -5.5, -4.0),
            signed_log(&mut rng, -5.5, -4.0),
        ];
        field(&mut b, fld);
        for c in 0..3 {
            b.c_q[c] = signed_log(&mut rng, -9.0, 0.0);
        }
        out.push(Case {
            task: format!("{}@as_flown", names[11]),
            kind: Kind::Search,
            label: format!(
                "field {:.1e} {:.1e} {:.1e}, c_q {:.1e} {:.1e} {:.1e}",
                fld[0], fld[1], fld[2], b.c_q[0], b.c_q[1], b.c_q[2]
            ),
            frame: f,
            state: al.clone(),
            bus: b,
        });
    }
    Ok(out)
}

/// One worst case per task of the MTA design's schedule table, in the table's order (the
/// last worst case of each task): what `dfac timing --inputs worst` runs every release.
pub fn worst_cases(frames: &[SensorFrame]) -> anyhow::Result<Vec<Case>> {
    let all = cases(frames, 0)?;
    task_names()
        .iter()
        .map(|n| {
            all.iter()
                .rev()
                .find(|c| c.kind == Kind::Worst && c.task == *n)
                .cloned()
                .ok_or_else(|| anyhow!("no worst case of {n}"))
        })
        .collect()
}

/// A case as an executive task: every release re-runs the case's release on copies of its
/// state and inputs (the copies, a few kB at most, are inside the measured time; the
/// `worst_restore` task of `dfac timing --inputs worst` measures the largest of them alone).
pub struct Replayed {
    /// The case.
    pub case: Case,
    state: OneTask,
}

impl Replayed {
    /// The task for `case`.
    pub fn new(case: Case) -> Self {
        let state = case.state.clone();
        Self { case, state }
    }
}

impl dfac_executive::Task<Bus> for Replayed {
    #[inline]
    fn run(&mut self, _frame: u64, bus: &mut Bus) -> Result<(), dfac_executive::TaskError> {
        self.case
            .run_copy(&mut self.state, bus)
            .map_err(|Fault(what)| dfac_executive::TaskError(what))
    }
}

/// The copies of the largest case (state and bus) without the release: what [`Replayed`] adds
/// to each release.
pub struct Restore {
    /// The case whose copies are made.
    pub case: Case,
    state: OneTask,
}

impl Restore {
    /// The task for `case`.
    pub fn new(case: Case) -> Self {
        let state = case.state.clone();
        Self { case, state }
    }
}

impl dfac_executive::Task<Bus> for Restore {
    #[inline]
    fn run(&mut self, _frame: u64, bus: &mut Bus) -> Result<(), dfac_executive::TaskError> {
        self.state.clone_from(&self.case.state);
        *bus = self.case.bus;
        std::hint::black_box(&mut self.state);
        Ok(())
    }
}
