//! Runners: the fine model and a control law in one process, in lockstep, frame by frame, on
//! the frame driver ([`crate::driver::fly`]), collecting telemetry for the report. The law is
//! the DFAC (closed loop: its task set on the lockstep executive, the same executive and tasks
//! that `dfac timing` runs on the wall clock), the open-loop law (ITA held at the orbit-mean
//! drag, MTAs idle) or the DFAC of a PIL controller process.

use std::path::{Path, PathBuf};

use anyhow::Context;

use dfac_executive::TimingReport;
use dfac_ipc::transport::Wait;
use dfac_sim::Plant;

use crate::driver::{self, Law};
use crate::scenario::Scenario;
use crate::telemetry::Columns;

pub use crate::driver::{RunOptions, GIVE_UP};

/// What a run produced, before the report.
#[derive(Debug)]
pub struct RunOutcome {
    /// Frames simulated after frame 0.
    pub frames: u64,
    /// Simulated time, s.
    pub sim_time_s: f64,
    /// Wall time of the simulation loop, s.
    pub wall_time_s: f64,
    /// Open-loop ITA thrust, N.
    pub ita_thrust_n: f64,
    /// SHA-256 of the command stream.
    pub command_hash: String,
    /// SHA-256 of the sensor and truth streams.
    pub telemetry_hash: String,
    /// Columns for the report.
    pub columns: Columns,
    /// DFAC counters (closed loop).
    pub counters: Option<DfacCounters>,
    /// The executive's timing evidence of the control task (host execution times; lockstep
    /// releases, so release latency is zero by construction), or of the plant task in a
    /// wall-clock PIL run.
    pub timing: TimingReport,
    /// The plant's view of the link in a wall-clock PIL run.
    pub link: Option<crate::link::PlantLink>,
}

/// The DFAC's hygiene and saturation counters, for `summary.json` (serialisable through the
/// `serde` feature of `dfac-tasks`).
pub use dfac_tasks::dfac::Counters as DfacCounters;

/// Which law closes the loop of a one-process run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Control<'a> {
    /// Open loop: ITA held at the orbit-mean drag, MTAs idle.
    OpenLoop,
    /// The DFAC's task set in this process.
    Dfac,
    /// The DFAC of the PIL controller process of run `run_id`, in lockstep.
    Remote(&'a str, Wait),
}

/// Run the scenario open loop, writing telemetry into `opts.out_dir`.
pub fn open_loop(scn: &Scenario, opts: &RunOptions) -> anyhow::Result<RunOutcome> {
    run(scn, opts, Control::OpenLoop)
}

/// Run the scenario closed loop with the DFAC.
pub fn closed_loop(scn: &Scenario, opts: &RunOptions) -> anyhow::Result<RunOutcome> {
    run(scn, opts, Control::Dfac)
}

/// [`closed_loop`] with the executive's MBPTA not yet run: `timing` has no pWCET until the
/// returned samples complete it ([`dfac_executive::PendingMbpta::complete`]; a campaign does
/// so for the runs whose folders it keeps).
pub fn closed_loop_deferred(
    scn: &Scenario,
    opts: &RunOptions,
) -> anyhow::Result<(RunOutcome, dfac_executive::PendingMbpta)> {
    let (outcome, mbpta) = fly_under(scn, opts, Control::Dfac, true)?;
    Ok((outcome, mbpta.unwrap_or_default()))
}

/// The plant process of a lockstep processor-in-the-loop run: the DFAC answers from the
/// controller process of run `run_id`.
pub fn pil_plant(
    scn: &Scenario,
    opts: &RunOptions,
    run_id: &str,
    wait: Wait,
) -> anyhow::Result<RunOutcome> {
    run(scn, opts, Control::Remote(run_id, wait))
}

/// Flies the scenario's plant under `control`.
pub fn run(scn: &Scenario, opts: &RunOptions, control: Control) -> anyhow::Result<RunOutcome> {
    Ok(fly_under(scn, opts, control, false)?.0)
}

/// [`run`], with the DFAC executive's MBPTA left to the caller when `defer_mbpta`.
fn fly_under(
    scn: &Scenario,
    opts: &RunOptions,
    control: Control,
    defer_mbpta: bool,
) -> anyhow::Result<(RunOutcome, Option<dfac_executive::PendingMbpta>)> {
    let mut plant = Plant::new(&scn.plant, scn.run.seed).context("building the fine model")?;
    let ita_thrust_n = plant.orbit_mean_drag();
    let mut fly = |law: &mut dyn Law| driver::fly(&mut plant, scn, opts, law);
    let mut pending = None;
    let ((flown, timing), counters) = match control {
        Control::Dfac => {
            let cfg = scn.dfac_config().context("configuring the DFAC")?;
            let (r, tasks) = crate::flight::with_dfac(&cfg, |d| {
                let flown = fly(d)?;
                let (mut timing, mbpta) = d.report_deferred();
                if defer_mbpta {
                    pending = Some(mbpta);
                } else {
                    mbpta.complete(&mut timing);
                }
                Ok::<_, anyhow::Error>((flown, timing))
            })?;
            (r?, Some(tasks.counters()))
        }
        Control::OpenLoop => (
            driver::with_open_loop(ita_thrust_n, |l| Ok((fly(l)?, l.report())))?,
            None,
        ),
        Control::Remote(run_id, wait) => {
            let remote = driver::Remote::connect(run_id, wait)?;
            (
                driver::with_remote(remote, |l| Ok((fly(l)?, l.report())))?,
                None,
            )
        }
    };
    let outcome = RunOutcome {
        frames: flown.frames,
        sim_time_s: flown.frames as f64 * dfac_ipc::FRAME_PERIOD_S,
        wall_time_s: flown.wall_time_s,
        ita_thrust_n,
        command_hash: flown.command_hash,
        telemetry_hash: flown.telemetry_hash,
        columns: flown.columns,
        counters,
        timing,
        link: None,
    };
    Ok((outcome, pending))
}

/// A default results folder: `runs/<name>-seed<seed>-<UTC yyyymmddThhmmss>`.
pub fn default_out_dir(scn: &Scenario) -> PathBuf {
    Path::new("runs").join(format!(
        "{}-seed{}-{}",
        scn.run.name,
        scn.run.seed,
        crate::results::utc_stamp()
    ))
}
