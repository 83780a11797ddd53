//! `dfac pil`, the parent of a processor-in-the-loop run: it starts a controller and a plant
//! process (`dfac controller ...`, `dfac plant ...`, their arguments rebuilt from its own),
//! supervises them and decides the run's exit code. The decisions are a pure state machine,
//! [`Supervisor`] and [`Ended::verdict`] (no processes or clocks; the tests below have a row
//! per rule); [`pil`] does the I/O around them.
//!
//! The rules:
//! * a plant ending with 0 or 1 (TABLE 1 met or not) or a controller ending with 0 is a
//!   complete side; any other status (an exit code, or killed by a signal) is a failure;
//! * at the first poll that sees a termination request, it is forwarded once to every child
//!   still running; else at the first that sees a failure, SIGTERM goes to the other child
//!   (it need not wait for a connect or receive time-out to find out); after either, later
//!   requests and failures change nothing;
//! * a child still running a grace time after being told is killed, once;
//! * both ended: complete when no request came and both are complete; else failed, with the
//!   request's code (128 + n), or the first own input, I/O or re-entry failure (2, 3 or 5) of
//!   the child that failed first, else of the plant, else of the controller, or else 4 (a link
//!   failure is the other child's reaction to the first one's end).

use std::os::unix::process::ExitStatusExt as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context as _;

use dfac_ipc::process::Interrupted;

use crate::cli::args::{
    load, run_id, stop_on_signals, Faults, ScenarioArgs, TelemetryArgs, WallTiming, MAX_SPIN_US,
    MAX_START_DELAY_MS,
};
use crate::cli::run::stage;
use crate::cli::say;
use crate::exit::{self, Failure};
use crate::results;

/// `dfac pil`.
// The field docs are the --help text, shown as written (`<name>` is not HTML there).
#[allow(rustdoc::invalid_html_tags)]
#[derive(clap::Args, Clone, Debug, PartialEq)]
pub struct PilArgs {
    #[allow(missing_docs)]
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Wall clock: each process on its own executive on CLOCK_MONOTONIC at --period-ms,
    /// the controller released --offset-ms after the plant.
    #[arg(long)]
    pub wall_clock: bool,
    #[allow(missing_docs)]
    #[command(flatten)]
    pub timing: WallTiming,
    /// Wall clock: time from now to frame 0, ms (both processes start and connect in it;
    /// at most an hour).
    #[arg(long, value_name = "MS", default_value_t = 1000,
          value_parser = clap::value_parser!(u64).range(0..=MAX_START_DELAY_MS))]
    pub start_delay_ms: u64,
    /// Wall clock: SCHED_FIFO priority of both executive threads (1..=99).
    #[arg(long, value_name = "P")]
    pub fifo: Option<i32>,
    /// Wall clock: pin the plant's executive thread to this CPU.
    #[arg(long, value_name = "C")]
    pub plant_cpu: Option<usize>,
    /// Wall clock: pin the controller's executive thread to this CPU.
    #[arg(long, value_name = "C")]
    pub controller_cpu: Option<usize>,
    #[allow(missing_docs)]
    #[command(flatten)]
    pub faults: Faults,
    /// Run identifier (iceoryx2 service prefix; `dfac monitor --run-id` attaches to it);
    /// default: a fresh one, printed at start.
    #[arg(long, value_parser = run_id)]
    pub run_id: Option<String>,
    /// Busy-poll this long before blocking on the peer's event, microseconds (0 = block at
    /// once: ~12x slower lockstep here, but kinder when several runs share the cores).
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u64).range(0..=MAX_SPIN_US))]
    pub spin_us: u64,
    /// Results folder (default: runs/<name>-seed<seed>-<UTC time>, with -2, -3, ... when
    /// taken); refused when not empty unless --force.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Replace a results folder that is not empty (or a file or link where it goes): the
    /// new results are written beside it and swapped in at the end.
    #[arg(long)]
    pub force: bool,
    #[allow(missing_docs)]
    #[command(flatten)]
    pub telemetry: TelemetryArgs,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// One of the two children.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Child {
    /// `dfac plant`: writes the results folder.
    Plant,
    /// `dfac controller`: writes `controller.json` and the log into it.
    Controller,
}

/// How a child ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// It exited with this code.
    Code(i32),
    /// A signal killed it.
    Signal(i32),
}

impl Status {
    /// The status of a reaped child (one that neither exited nor was killed cannot be reaped;
    /// it would read as signal 0).
    pub fn of(s: std::process::ExitStatus) -> Self {
        s.code()
            .map_or(Self::Signal(s.signal().unwrap_or(0)), Self::Code)
    }

    fn code(self) -> Option<i32> {
        match self {
            Self::Code(c) => Some(c),
            Self::Signal(_) => None,
        }
    }

    /// Not how a complete side ends: the plant exits 0 or 1 (its verdict), the controller 0.
    fn failed(self, child: Child) -> bool {
        match child {
            Child::Plant => !matches!(self.code(), Some(0 | 1)),
            Child::Controller => self.code() != Some(0),
        }
    }
}

impl std::fmt::Display for Status {
    /// `exit 3`, `killed by signal 9`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Code(c) => write!(f, "exit {c}"),
            Self::Signal(s) => write!(f, "killed by signal {s}"),
        }
    }
}

/// What the supervisor learns. One poll feeds the children that ended, then a pending
/// termination request, then the tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Event {
    /// A child was reaped.
    Ended(Child, Status),
    /// A termination request to this process is pending.
    Terminate(Interrupted),
    /// The poll's end, this long after supervision began.
    Tick(Duration),
}

/// What the supervisor does.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Action {
    /// Send this signal to these children (still running).
    Signal(i32, Vec<Child>),
    /// Kill these children: still running [`Supervisor::grace`] after being told.
    Kill(Vec<Child>),
    /// Both have ended: stop polling.
    Done(Ended),
}

/// How the two children ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ended {
    /// The plant's status.
    pub plant: Status,
    /// The controller's status.
    pub controller: Status,
    /// The termination request this process received (and forwarded), if any.
    pub stopped: Option<Interrupted>,
    /// The status of the child that failed first, if one did while the other ran.
    pub first_failed: Option<Status>,
}

/// The run's outcome from how its children ended.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Both complete: the results are assembled; `met`: the plant found TABLE 1 met.
    Complete {
        /// The plant exited 0.
        met: bool,
    },
    /// Failed or stopped: the exit code and what happened.
    Failed {
        /// Exit code.
        code: u8,
        /// "PIL processes ended with plant ..., controller ...".
        what: String,
        /// The termination request, when one stopped the run.
        stopped: Option<Interrupted>,
    },
}

impl Ended {
    /// The exit code and message of the run (the module's last rule).
    pub fn verdict(&self) -> Verdict {
        let (p, c) = (self.plant, self.controller);
        if self.stopped.is_none() && !p.failed(Child::Plant) && !c.failed(Child::Controller) {
            return Verdict::Complete {
                met: p == Status::Code(0),
            };
        }
        let what = format!("PIL processes ended with plant {p}, controller {c}");
        let code = match self.stopped {
            Some(i) => i.exit_code(),
            None => {
                // A child's own input or I/O failure or its re-entry decides (the first to
                // fail, else the other's); a link failure (4) is the other child's reaction to
                // it: both can end within one 10 ms poll, e.g. the plant's next send finding
                // the controller gone after its disk filled (seen in CI).
                let own = |s: Option<Status>| {
                    s.and_then(Status::code)
                        .filter(|c| matches!(c, 2 | 3 | 5))
                        .map(|c| c as u8)
                };
                own(self.first_failed)
                    .or(own(Some(p)))
                    .or(own(Some(c)))
                    .unwrap_or(exit::LINK)
            }
        };
        Verdict::Failed {
            code,
            what,
            stopped: self.stopped,
        }
    }
}

/// The supervision of both children as a state machine (see the module's rules).
#[derive(Clone, Debug)]
pub struct Supervisor {
    grace: Duration,
    plant: Option<Status>,
    controller: Option<Status>,
    /// A termination request seen in this poll, acted on at its tick.
    request: Option<Interrupted>,
    stopped: Option<Interrupted>,
    first_failed: Option<Status>,
    /// When the children were told to stop.
    told: Option<Duration>,
    killed: bool,
}

impl Supervisor {
    /// A supervisor of a run with frames of `period_ms` on the wall clock (0 in lockstep).
    pub fn new(period_ms: f64) -> Self {
        // A told child stops at its next frame boundary (at most one wall-clock period away)
        // and writes its partial results; 10 s is far beyond what writing them takes here.
        let grace = Duration::from_secs(10) + Duration::from_secs_f64(2e-3 * period_ms);
        Self {
            grace,
            plant: None,
            controller: None,
            request: None,
            stopped: None,
            first_failed: None,
            told: None,
            killed: false,
        }
    }

    /// How long a told child has before it is killed.
    pub fn grace(&self) -> Duration {
        self.grace
    }

    /// Whether `child` has been reaped.
    pub fn has_ended(&self, child: Child) -> bool {
        self.status(child).is_some()
    }

    fn status(&self, child: Child) -> Option<Status> {
        match child {
            Child::Plant => self.plant,
            Child::Controller => self.controller,
        }
    }

    fn running(&self) -> Vec<Child> {
        [Child::Plant, Child::Controller]
            .into_iter()
            .filter(|&c| !self.has_ended(c))
            .collect()
    }

    /// The action `event` calls for, if any.
    pub fn on(&mut self, event: Event) -> Option<Action> {
        match event {
            Event::Ended(child, status) => {
                let slot = match child {
                    Child::Plant => &mut self.plant,
                    Child::Controller => &mut self.controller,
                };
                slot.get_or_insert(status);
                let (plant, controller) = (self.plant?, self.controller?);
                Some(Action::Done(Ended {
                    plant,
                    controller,
                    stopped: self.stopped,
                    first_failed: self.first_failed,
                }))
            }
            Event::Terminate(i) => {
                if self.told.is_none() {
                    self.request = Some(i);
                }
                None
            }
            Event::Tick(now) => {
                if self.plant.is_some() && self.controller.is_some() {
                    return None;
                }
                if self.told.is_none() {
                    let signal = if let Some(i) = self.request.take() {
                        self.stopped = Some(i);
                        Some(i.signal)
                    } else {
                        self.first_failed = self
                            .plant
                            .filter(|s| s.failed(Child::Plant))
                            .or(self.controller.filter(|s| s.failed(Child::Controller)));
                        self.first_failed.map(|_| libc::SIGTERM)
                    };
                    if let Some(sig) = signal {
                        self.told = Some(now);
                        return Some(Action::Signal(sig, self.running()));
                    }
                }
                match self.told {
                    Some(t) if !self.killed && now.saturating_sub(t) > self.grace => {
                        self.killed = true;
                        Some(Action::Kill(self.running()))
                    }
                    _ => None,
                }
            }
        }
    }
}

/// The command lines of the two children (without the executable).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChildArgs {
    /// `controller --run-id ...`.
    pub controller: Vec<String>,
    /// `plant --run-id ...`.
    pub plant: Vec<String>,
}

/// What `dfac pil` passes on: the children's arguments from its own, the run id, its pid, the
/// wall-clock epoch (on `CLOCK_MONOTONIC`, ns) and the results folder they share.
pub fn child_args(
    a: &PilArgs,
    run_id: &str,
    parent: u32,
    epoch_ns: u64,
    out_dir: &Path,
) -> ChildArgs {
    let s = &a.scenario;
    let mut common: Vec<String> = Vec::new();
    if let Some(f) = &s.scenario {
        common.extend(["--scenario".into(), f.display().to_string()]);
    }
    if let Some(d) = s.duration {
        common.extend(["--duration".into(), d.to_string()]);
    }
    if let Some(s) = s.seed {
        common.extend(["--seed".into(), s.to_string()]);
    }
    if let Some(s) = s.solar {
        common.extend(["--solar".into(), s.name().to_string()]);
    }
    if let Some(m) = s.mode {
        common.extend(["--mode".into(), m.name().to_string()]);
    }
    if let Some(w) = s.wind {
        common.extend(["--wind".into(), w.name().to_string()]);
    }
    if let Some(x) = s.aero {
        common.extend(["--aero".into(), x.name().to_string()]);
    }
    let wall_args = |cpu: Option<usize>| -> Vec<String> {
        if !a.wall_clock {
            return Vec::new();
        }
        let mut v = vec![
            "--epoch-ns".into(),
            epoch_ns.to_string(),
            "--period-ms".into(),
            a.timing.period_ms.to_string(),
        ];
        if let Some(o) = a.timing.offset_ms {
            v.extend(["--offset-ms".into(), o.to_string()]);
        }
        if a.timing.mlock {
            v.push("--mlock".into());
        }
        if let Some(p) = a.fifo {
            v.extend(["--fifo".into(), p.to_string()]);
        }
        if let Some(c) = cpu {
            v.extend(["--cpu".into(), c.to_string()]);
        }
        v
    };
    let head = |role: &str| -> Vec<String> {
        let mut v: Vec<String> = [role, "--run-id", run_id, "--spin-us"]
            .map(String::from)
            .into();
        v.extend([
            a.spin_us.to_string(),
            "--parent-pid".into(),
            parent.to_string(),
        ]);
        v.extend(common.iter().cloned());
        v
    };
    let mut controller = head("controller");
    controller.extend(wall_args(a.controller_cpu));
    controller.extend([
        "--out".into(),
        out_dir.display().to_string(),
        "--record".into(),
        out_dir.join("sensors.log").display().to_string(),
    ]);
    let mut plant = head("plant");
    plant.extend(wall_args(a.plant_cpu));
    if a.wall_clock {
        for o in &a.faults.overrun {
            let at = o.frame.map_or(String::new(), |f| format!("@{f}"));
            controller.extend(["--overrun".into(), format!("{}:{}{at}", o.task, o.ms)]);
        }
        if let Some([x, y]) = a.faults.drop_sensor_frames {
            plant.extend(["--drop-sensor-frames".into(), format!("{x}..{y}")]);
        }
        if let Some([f, ms]) = a.faults.late_plant {
            plant.extend(["--late-plant".into(), format!("{f}:{ms}")]);
        }
    }
    plant.extend([
        "--out".into(),
        out_dir.display().to_string(),
        "--staged".into(),
        "--telemetry-every".into(),
        a.telemetry.telemetry_every.to_string(),
        "--telemetry-format".into(),
        a.telemetry.telemetry_format.name().into(),
    ]);
    if a.quiet {
        plant.push("--quiet".into());
    }
    ChildArgs { controller, plant }
}

/// `dfac pil`: start a controller and a plant process on a fresh run id, stream their output,
/// reap both; the plant writes the results folder, the controller its `controller.json` in it.
pub fn pil(a: PilArgs) -> Result<(), Failure> {
    stop_on_signals(None)?;
    if a.wall_clock {
        a.timing.ns()?;
        crate::flight::check_overruns(&a.faults.overrun, &crate::flight::dfac_task_names())
            .map_err(Failure::input)?;
    }
    let scn = load(&a.scenario)?;
    // Both children write into one temporary folder, renamed when both have ended.
    let staging = stage(&scn, a.out.clone(), a.force)?;
    let out_dir = staging.dir().to_path_buf();
    let partial = format!(
        "the partial results are kept in {} (not renamed to {})",
        out_dir.display(),
        staging.target().display()
    );
    let exe = std::env::current_exe()
        .context("locating the dfac executable")
        .map_err(Failure::runtime)?;
    let run_id = a
        .run_id
        .clone()
        .unwrap_or_else(|| format!("{}-{}", std::process::id(), results::utc_stamp()));
    // The run's private iceoryx2 folder, made here and given to both children: held until
    // they have ended, then removed with whatever a killed child left in it.
    if dfac_ipc::transport::run_config(&run_id).is_some() {
        let _ = std::fs::remove_dir(&out_dir);
        return Err(Failure::input(format!(
            "--run-id {run_id}: another live run of this user has this id"
        )));
    }
    let ipc = dfac_ipc::transport::RunDir::create(&run_id)
        .with_context(|| format!("making run {run_id}'s iceoryx2 folder"))
        .map_err(|e| {
            let _ = std::fs::remove_dir(&out_dir);
            Failure::new(exit::LINK, e)
        })?;
    eprintln!("dfac pil: run id {run_id} (watch it live: dfac monitor --run-id {run_id})");
    // Wall clock: one epoch on CLOCK_MONOTONIC for both (the clock is host-wide).
    let delay_ms = if a.wall_clock { a.start_delay_ms } else { 0 };
    let epoch = dfac_ipc::transport::mono_ns() + delay_ms.saturating_mul(1_000_000);
    let args = child_args(&a, &run_id, std::process::id(), epoch, &out_dir);
    let spawn = |role: &str, args: &[String]| {
        use std::os::unix::process::CommandExt as _;
        std::process::Command::new(&exe)
            .args(args)
            .env(dfac_ipc::transport::ROOT_ENV, ipc.path())
            // Their own process group: a terminal's Ctrl-C reaches this process only, which
            // forwards it once (a second one would take the default action in a child).
            .process_group(0)
            .spawn()
            .with_context(|| format!("starting the {role} process"))
            .map_err(Failure::runtime)
    };
    let mut controller = spawn("controller", &args.controller).inspect_err(|_| {
        // Nothing is written yet.
        let _ = std::fs::remove_dir(&out_dir);
    })?;
    let io = |e: anyhow::Error| Failure::runtime(e.context(partial.clone()));
    let mut plant = spawn("plant", &args.plant)
        .map_err(|f| Failure::new(f.code, f.error.context(partial.clone())))?;
    let period_ms = if a.wall_clock {
        a.timing.period_ms
    } else {
        0.0
    };
    let end = supervise(&mut plant, &mut controller, period_ms)
        .context("waiting for the PIL processes")
        .map_err(io)?;
    // Both children have ended: whatever a killed one left of the run's iceoryx2 resources
    // goes with the folder (unless a monitor still holds it; it removes it when it leaves).
    drop(ipc);
    let met = match end.verdict() {
        Verdict::Complete { met } => met,
        Verdict::Failed {
            code,
            what,
            stopped,
        } => {
            let e = match stopped {
                Some(i) => anyhow::Error::new(i).context(what),
                None => anyhow::anyhow!("{what} (see their messages above)"),
            };
            let e = match results::mark_incomplete(&out_dir, &format!("dfac pil: {e:#}"), code) {
                Ok(()) => e,
                Err(m) => e.context(format!("(marking the folder incomplete failed too: {m})")),
            };
            return Err(Failure::new(code, e.context(partial)));
        }
    };
    // Complete (TABLE 1 met or not): one report, the controller's part appended to the
    // plant's, and the folder into place; unless a stop came first (see `cli::run`).
    merge_controller_report(&out_dir).map_err(io)?;
    if let Some(i) = dfac_ipc::process::termination() {
        let e = anyhow::Error::new(i).context("assembling the report");
        let _ = results::mark_incomplete(&out_dir, &format!("dfac pil: {e:#}"), i.exit_code());
        return Err(Failure::new(i.exit_code(), e.context(partial)));
    }
    let out_dir = staging.commit().map_err(Failure::runtime)?;
    say!("  results in {}", out_dir.display());
    if met {
        Ok(())
    } else {
        Err(Failure::new(
            exit::REQUIREMENT,
            anyhow::anyhow!(
                "requirements not met (see {})",
                out_dir.join("report.md").display()
            ),
        ))
    }
}

/// Wait for both children of `dfac pil`, doing what [`Supervisor`] decides. Polled every
/// 10 ms (this process has nothing else to do).
fn supervise(
    plant: &mut std::process::Child,
    controller: &mut std::process::Child,
    period_ms: f64,
) -> std::io::Result<Ended> {
    let mut m = Supervisor::new(period_ms);
    let start = Instant::now();
    loop {
        for (which, child) in [
            (Child::Plant, &mut *plant),
            (Child::Controller, &mut *controller),
        ] {
            if m.has_ended(which) {
                continue;
            }
            if let Some(s) = child.try_wait()? {
                if let Some(Action::Done(end)) = m.on(Event::Ended(which, Status::of(s))) {
                    return Ok(end);
                }
            }
        }
        if let Some(i) = dfac_ipc::process::termination() {
            m.on(Event::Terminate(i));
        }
        match m.on(Event::Tick(start.elapsed())) {
            Some(Action::Signal(sig, to)) => {
                for c in to {
                    let child = if c == Child::Plant {
                        &*plant
                    } else {
                        &*controller
                    };
                    // Not reaped yet, so the pid is still this child's; one that has just
                    // exited cannot be signalled: fine.
                    let _ = dfac_ipc::process::send_signal(child.id(), sig);
                }
            }
            Some(Action::Kill(to)) => {
                for c in to {
                    let child = if c == Child::Plant {
                        &mut *plant
                    } else {
                        &mut *controller
                    };
                    eprintln!(
                        "dfac pil: pid {} still running {:?} after being told to stop: killed",
                        child.id(),
                        m.grace()
                    );
                    let _ = child.kill();
                }
            }
            Some(Action::Done(_)) | None => {}
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Append the controller's `controller.json` to the plant's `report.md`.
fn merge_controller_report(dir: &Path) -> anyhow::Result<()> {
    let path = dir.join("controller.json");
    let text =
        results::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let c: super::ControllerOutcome =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let report = dir.join("report.md");
    let mut md = results::read_to_string(&report)
        .with_context(|| format!("reading {}", report.display()))?;
    md.push_str(&super::controller_section(&c));
    results::write(&report, md).with_context(|| format!("writing {}", report.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::args::{LinkArgs, WallArgs};
    use crate::cli::controller::ControllerArgs;
    use crate::cli::run::PlantArgs;
    use clap::Parser as _;

    const P: Child = Child::Plant;
    const C: Child = Child::Controller;
    const INT: Interrupted = Interrupted {
        signal: libc::SIGINT,
    };
    const TERM: Interrupted = Interrupted {
        signal: libc::SIGTERM,
    };

    fn ended(c: Child, code: i32) -> Event {
        Event::Ended(c, Status::Code(code))
    }
    fn tick(ms: u64) -> Event {
        Event::Tick(Duration::from_millis(ms))
    }
    fn done(p: Status, c: Status, stopped: Option<Interrupted>, first: Option<Status>) -> Action {
        Action::Done(Ended {
            plant: p,
            controller: c,
            stopped,
            first_failed: first,
        })
    }

    /// One row per rule of the module doc: the events of a run in order, the action each
    /// calls for.
    #[test]
    fn supervision_rules() {
        use Status::{Code, Signal};
        let term = libc::SIGTERM;
        type Row = (&'static str, Vec<Event>, Vec<Option<Action>>);
        #[rustfmt::skip]
        let rows: Vec<Row> = vec![
            ("both complete: done",
             vec![ended(P, 0), tick(10), ended(C, 0)],
             vec![None, None, Some(done(Code(0), Code(0), None, None))]),
            ("a plant ending 1 (TABLE 1 not met) is complete: the controller is not told",
             vec![ended(P, 1), tick(10), tick(20_000)], vec![None, None, None]),
            ("a controller ending 0 first is complete",
             vec![ended(C, 0), tick(10)], vec![None, None]),
            ("the plant fails: SIGTERM to the controller at once",
             vec![ended(P, 3), tick(10), ended(C, 143)],
             vec![None, Some(Action::Signal(term, vec![C])), Some(done(Code(3), Code(143), None, Some(Code(3))))]),
            ("the controller fails: SIGTERM to the plant",
             vec![ended(C, 4), tick(10)], vec![None, Some(Action::Signal(term, vec![P]))]),
            ("killed by a signal is a failure",
             vec![Event::Ended(C, Signal(9)), tick(10)], vec![None, Some(Action::Signal(term, vec![P]))]),
            ("a termination request is forwarded to both",
             vec![Event::Terminate(INT), tick(10), ended(P, 130), ended(C, 130)],
             vec![None, Some(Action::Signal(libc::SIGINT, vec![P, C])), None, Some(done(Code(130), Code(130), Some(INT), None))]),
            ("a request and a failure in one poll: the request decides",
             vec![ended(P, 3), Event::Terminate(INT), tick(10), ended(C, 130)],
             vec![None, None, Some(Action::Signal(libc::SIGINT, vec![C])), Some(done(Code(3), Code(130), Some(INT), None))]),
            ("told once: a later request changes nothing",
             vec![ended(P, 3), tick(10), Event::Terminate(TERM), tick(20), ended(C, 143)],
             vec![None, Some(Action::Signal(term, vec![C])), None, None, Some(done(Code(3), Code(143), None, Some(Code(3))))]),
            ("still running after the grace: killed, once",
             vec![Event::Terminate(TERM), tick(0), tick(10_000), tick(10_001), tick(30_000)],
             vec![None, Some(Action::Signal(term, vec![P, C])), None, Some(Action::Kill(vec![P, C])), None]),
            ("only the child still running is killed",
             vec![ended(C, 2), tick(5), tick(10_006)],
             vec![None, Some(Action::Signal(term, vec![P])), Some(Action::Kill(vec![P]))]),
            ("both ended in one poll: no signal, no first failure",
             vec![ended(P, 3), ended(C, 4)],
             vec![None, Some(done(Code(3), Code(4), None, None))]),
            ("no request, no failure: nothing until both end",
             vec![tick(10), tick(60_000)], vec![None, None]),
        ];
        for (name, events, want) in rows {
            let mut m = Supervisor::new(0.0);
            let got: Vec<Option<Action>> = events.into_iter().map(|e| m.on(e)).collect();
            assert_eq!(got, want, "{name}");
        }
    }

    #[test]
    fn the_grace_covers_one_wall_clock_period_twice() {
        assert_eq!(Supervisor::new(0.0).grace(), Duration::from_secs(10));
        assert_eq!(Supervisor::new(1000.0).grace(), Duration::from_secs(12));
    }

    /// The exit code of every way the two can end.
    #[test]
    fn verdict_rules() {
        use Status::{Code, Signal};
        type Row = (
            &'static str,
            Status,
            Status,
            Option<Interrupted>,
            Option<Status>,
            Result<bool, u8>,
        );
        #[rustfmt::skip]
        let rows: &[Row] = &[
            ("complete, met", Code(0), Code(0), None, None, Ok(true)),
            ("complete, not met", Code(1), Code(0), None, None, Ok(false)),
            ("stopped, though both ended well", Code(0), Code(0), Some(TERM), None, Err(143)),
            ("stopped", Code(130), Code(130), Some(INT), None, Err(130)),
            ("the first failure's own code", Code(3), Code(4), None, Some(Code(3)), Err(3)),
            ("the first failed with a link failure: the other's own code", Code(4), Code(3), None, Some(Code(4)), Err(3)),
            ("the controller failed first: its code over the plant's", Code(3), Code(2), None, Some(Code(2)), Err(2)),
            ("the plant's own code before the controller's", Code(5), Code(2), None, None, Err(5)),
            ("re-entry", Code(5), Code(4), None, Some(Code(5)), Err(5)),
            ("no own failure: a link failure", Code(4), Signal(9), None, Some(Signal(9)), Err(4)),
            ("both killed", Signal(9), Signal(9), None, None, Err(4)),
            ("a controller failing after a complete plant", Code(0), Code(4), None, Some(Code(4)), Err(4)),
            ("a plant exit 1 with a failed controller", Code(1), Code(3), None, Some(Code(3)), Err(3)),
        ];
        for &(name, p, c, stopped, first, want) in rows {
            let e = Ended {
                plant: p,
                controller: c,
                stopped,
                first_failed: first,
            };
            let got = match e.verdict() {
                Verdict::Complete { met } => Ok(met),
                Verdict::Failed {
                    code,
                    what,
                    stopped: s,
                } => {
                    assert_eq!(s, stopped, "{name}");
                    assert_eq!(
                        what,
                        format!("PIL processes ended with plant {p}, controller {c}"),
                        "{name}"
                    );
                    Err(code)
                }
            };
            assert_eq!(got, want, "{name}");
        }
    }

    #[test]
    fn status_text() {
        use std::os::unix::process::ExitStatusExt as _;
        let exited = Status::of(std::process::ExitStatus::from_raw(3 << 8));
        let killed = Status::of(std::process::ExitStatus::from_raw(libc::SIGKILL));
        assert_eq!(
            (exited, exited.to_string()),
            (Status::Code(3), "exit 3".into())
        );
        assert_eq!(
            (killed, killed.to_string()),
            (Status::Signal(9), "killed by signal 9".into())
        );
    }

    #[derive(clap::Parser)]
    struct Dfac {
        #[command(subcommand)]
        command: Cmd,
    }

    #[derive(clap::Subcommand)]
    #[allow(clippy::large_enum_variant)]
    enum Cmd {
        Pil(PilArgs),
        Plant(PlantArgs),
        Controller(ControllerArgs),
    }

    fn pil(args: &[&str]) -> PilArgs {
        match Dfac::try_parse_from(["dfac", "pil"].iter().chain(args)) {
            Ok(Dfac {
                command: Cmd::Pil(a),
            }) => a,
            Ok(_) => panic!("not pil"),
            Err(e) => panic!("{e}"),
        }
    }

    /// The children's command lines through the parser they are given to.
    fn children(a: &PilArgs) -> (PlantArgs, ControllerArgs) {
        let c = child_args(a, "run-1", 42, 123_456, Path::new("/tmp/out dir"));
        let parse = |v: &[String]| {
            Dfac::try_parse_from(std::iter::once("dfac").chain(v.iter().map(String::as_str)))
                .unwrap_or_else(|e| panic!("{v:?}: {e}"))
                .command
        };
        match (parse(&c.plant), parse(&c.controller)) {
            (Cmd::Plant(p), Cmd::Controller(c)) => (p, c),
            _ => panic!("roles: {c:?}"),
        }
    }

    #[test]
    fn the_children_get_what_pil_was_given() {
        let a = pil(&[
            "--wall-clock",
            "--scenario",
            "s.toml",
            "--duration",
            "12.5",
            "--seed",
            "7",
            "--solar",
            "high",
            "--mode",
            "as-flown",
            "--wind",
            "off",
            "--aero",
            "box",
            "--period-ms",
            "0.25",
            "--offset-ms",
            "0.1",
            "--mlock",
            "--fifo",
            "80",
            "--plant-cpu",
            "1",
            "--controller-cpu",
            "2",
            "--drop-sensor-frames",
            "5..9",
            "--late-plant",
            "3:40",
            "--overrun",
            "ml2:0.5@3",
            "--overrun",
            "capture:1",
            "--spin-us",
            "0",
            "--telemetry-every",
            "3",
            "--telemetry-format",
            "parquet",
            "--quiet",
            "--run-id",
            "ignored",
            "--start-delay-ms",
            "5",
        ]);
        let (p, c) = children(&a);
        let link = LinkArgs {
            run_id: "run-1".into(),
            spin_us: 0,
            parent_pid: Some(42),
        };
        let wall = |cpu, faults| WallArgs {
            epoch_ns: Some(123_456),
            timing: a.timing,
            fifo: Some(80),
            cpu: Some(cpu),
            faults,
        };
        let out = PathBuf::from("/tmp/out dir");
        assert_eq!(
            p,
            PlantArgs {
                wall: wall(
                    1,
                    Faults {
                        drop_sensor_frames: Some([5, 9]),
                        late_plant: Some([3, 40]),
                        overrun: Vec::new(),
                    }
                ),
                scenario: a.scenario.clone(),
                link: link.clone(),
                out: Some(out.clone()),
                staged: true,
                telemetry: a.telemetry,
                quiet: true,
            }
        );
        assert_eq!(
            c,
            ControllerArgs {
                wall: wall(
                    2,
                    Faults {
                        overrun: a.faults.overrun.clone(),
                        ..Faults::default()
                    }
                ),
                scenario: a.scenario.clone(),
                link,
                out: Some(out.clone()),
                record: Some(out.join("sensors.log")),
            }
        );
        assert_eq!(a.faults.overrun.len(), 2);
        assert_eq!(a.scenario.duration, Some(12.5));
    }

    #[test]
    fn lockstep_children_get_no_wall_clock_or_faults() {
        let a = pil(&["--late-plant", "3:40", "--fifo", "80", "--period-ms", "20"]);
        let (p, c) = children(&a);
        let lockstep = |w: &WallArgs| {
            w.epoch_ns.is_none()
                && w.fifo.is_none()
                && w.cpu.is_none()
                && w.timing.period_ms == 100.0
        };
        assert!(lockstep(&p.wall) && lockstep(&c.wall), "{p:?} {c:?}");
        assert_eq!(
            (p.wall.faults.clone(), c.wall.faults.clone()),
            (Faults::default(), Faults::default())
        );
        assert_eq!(p.scenario, ScenarioArgs::default());
        assert!(!p.quiet && p.staged);
        assert_eq!(p.link.spin_us, 50);
    }

    #[test]
    fn a_bad_period_names_the_flag_and_the_value() {
        for (period, offset, want) in [
            (
                "0.001",
                None,
                "--period-ms 0.001: must be in [0.01, 10000] ms",
            ),
            (
                "20000",
                None,
                "--period-ms 20000: must be in [0.01, 10000] ms",
            ),
            (
                "10",
                Some("10"),
                "--offset-ms 10: must be >= 0 and below the period (10 ms)",
            ),
        ] {
            let mut args = vec!["--wall-clock", "--period-ms", period];
            if let Some(o) = offset {
                args.extend(["--offset-ms", o]);
            }
            let e = pil(&args).timing.ns().unwrap_err();
            assert_eq!(
                (e.code, e.error.to_string()),
                (exit::INPUT, want.to_string())
            );
        }
    }
}
