//! The DFAC's task set on the executive: the one place where the schedule table of
//! `dfac_tasks::dfac::schedule` becomes a task table and an executive configuration, for every
//! command that runs the DFAC (`run`, `pil` controller in lockstep and on the wall clock,
//! `replay`, `timing`, `wcet`): [`config`] (period and chain deadline), [`declare`] /
//! [`table`] (the rows), [`Dfac`] / [`with_dfac`] (the set on its lockstep executive).

use std::time::Duration;

use anyhow::Context;
use dfac_executive::{
    Config, CpuTime, Executive, FramePeriod, LetIo, Lockstep, OnError, Task, TaskError, TaskSpec,
    TaskTable,
};
use dfac_ipc::{CommandFrame, SensorFrame};
use dfac_tasks::dfac::{Fault, Ml3CorrectionTask, OnFault, TaskDecl, N_TASKS};
use dfac_tasks::{Bus, DfacTask, DfacTasks};

/// The 10 Hz chain's constrained deadline as a fraction of the frame: the command must be
/// out within 20 ms of the release at the flight frame. The embedded model holds each command
/// over its frame (the one-sample delay of eq. 16); a command 0.2 T late shifts that hold by a
/// phase of 0.2 x 360 deg x f T, 0.7 deg at the 0.1 Hz measurement bandwidth.
pub const CHAIN_DEADLINE_FRACTION: f64 = 0.2;

/// Capacity of the task tables built here: the DFAC's tasks and a few of the caller's.
pub const CAPACITY: usize = 20;

/// A DFAC task as an executive task (a `Fault` becomes a `TaskError`).
pub struct Adapter<'a, T: ?Sized>(&'a mut T);

impl<T: DfacTask + ?Sized> Task<Bus> for Adapter<'_, T> {
    #[inline]
    fn run(&mut self, frame: u64, bus: &mut Bus) -> Result<(), TaskError> {
        self.0
            .run(frame, bus)
            .map_err(|Fault(what)| TaskError(what))
    }
}

/// The DFAC's tasks with their schedule rows, ready to be put in a table.
pub struct Wired<'a> {
    chain: Vec<(TaskDecl, Adapter<'a, dyn DfacTask + 'a>)>,
    correction: (TaskDecl, Adapter<'a, Ml3CorrectionTask>),
}

/// Borrows the tasks for a table.
pub fn wire(tasks: &mut DfacTasks) -> Wired<'_> {
    let (chain, (d, c)) = tasks.table();
    Wired {
        chain: chain.into_iter().map(|(d, t)| (d, Adapter(t))).collect(),
        correction: (d, Adapter(c)),
    }
}

/// The executive's spec of a schedule row.
pub fn spec(d: &TaskDecl) -> TaskSpec {
    TaskSpec::new(d.name, d.period)
        .offset(d.offset)
        .budget(Duration::from_nanos(d.budget_ns))
        .on_error(match d.on_fault {
            OnFault::Skip => OnError::Skip,
            OnFault::SafeMode => OnError::SafeMode,
        })
}

/// The LET correction's inputs and outputs.
pub const LET_IO: LetIo<Bus> = LetIo {
    sample: Bus::sample,
    publish: Bus::publish,
};

/// A builder with the DFAC's tasks declared (the caller may add its own before building:
/// rate-monotonic order puts them after the 10 Hz chain only if their period is longer;
/// declared before, a period-1 task of the caller runs first).
pub fn declare<'b>(
    mut b: dfac_executive::task::TableBuilder<'b, Bus, CAPACITY>,
    w: &'b mut Wired<'_>,
    view: &'b mut Bus,
) -> dfac_executive::task::TableBuilder<'b, Bus, CAPACITY> {
    for (d, t) in w.chain.iter_mut() {
        b = b.task(spec(d), t);
    }
    let (d, t) = &mut w.correction;
    b.let_task(spec(d), t, view, LET_IO)
}

/// The DFAC's task table alone.
pub fn table<'b>(
    w: &'b mut Wired<'_>,
    view: &'b mut Bus,
) -> anyhow::Result<TaskTable<'b, Bus, CAPACITY>> {
    declare(TaskTable::builder(), w, view)
        .build()
        .context("building the DFAC's task table")
}

/// The configuration of every executive that runs the flight software, or a process of a
/// run beside it: the frame period and the 10 Hz chain's constrained deadline
/// ([`CHAIN_DEADLINE_FRACTION`] of it). The callers set only what their clock decides (CPU
/// time, overrun policy, evidence sizes) on top.
pub fn config(period: Duration) -> anyhow::Result<Config> {
    Ok(Config {
        period: FramePeriod::new(period).map_err(|e| anyhow::anyhow!("frame period: {e:?}"))?,
        chain_deadline: Some(period.mul_f64(CHAIN_DEADLINE_FRACTION)),
        ..Config::default()
    })
}

/// The flight frame, s: the period of a lockstep executive (the plant's frame releases it).
pub const FLIGHT_PERIOD: Duration = Duration::from_millis(100);

/// The DFAC's task set on its lockstep executive: the flight software as every command runs it
/// (released by the plant's frame in `run`, by the link in a PIL controller, by the log in
/// `replay`). Wall time per task only: thread CPU time costs a system call per task (~0.2 us
/// here, comparable to a DFAC task); `dfac timing` measures it.
pub struct Dfac<'e, 'a> {
    exec: &'e mut Executive<'a, Bus, Lockstep, CAPACITY>,
    bus: &'e mut Bus,
}

impl<'a> Dfac<'_, 'a> {
    /// One DFAC frame: the sensor frame in, the command out (the safe-mode command once a
    /// task's fault latched safe mode).
    #[inline]
    pub fn step(&mut self, s: &SensorFrame) -> CommandFrame {
        self.bus.sensors = *s;
        let o = self.exec.run_frame(self.bus);
        if o.safe_mode {
            self.bus.safe
        } else {
            self.bus.command
        }
    }

    /// The safe-mode command of frame `frame` at time `time` (ITA at the last good thrust,
    /// MTAs zero), for a controller that lost its plant or a replayed safe-mode record.
    pub fn safe(&self, frame: u64, time: f64) -> CommandFrame {
        dfac_tasks::dfac::safe_command(&self.bus.command, frame, time)
    }

    /// Injects an overrun (`--overrun`).
    pub fn inject(&mut self, o: &Overrun) -> anyhow::Result<()> {
        self.exec
            .inject(&o.task, Duration::from_secs_f64(o.ms * 1e-3), o.frame)
            .map_err(|e| anyhow::anyhow!("--overrun {}: {e}", o.task))
    }

    /// Runs `body` with the LET correction on a thread of its own, below `preemption`'s
    /// dispatcher priority (see [`Executive::run_preemptive`]).
    pub fn run_preemptive<R>(
        &mut self,
        preemption: dfac_executive::Preemption,
        body: impl FnOnce(&mut Dfac<'_, 'a>) -> R,
    ) -> (R, Vec<dfac_executive::rt::RtReport>) {
        let Dfac { exec, bus } = self;
        exec.run_preemptive(preemption, |exec| body(&mut Dfac { exec, bus }))
    }

    /// Its timing evidence so far.
    pub fn report(&self) -> dfac_executive::TimingReport {
        self.exec.report()
    }

    /// Its timing evidence so far, the MBPTA still to run
    /// ([`dfac_executive::PendingMbpta::complete`]).
    pub fn report_deferred(&self) -> (dfac_executive::TimingReport, dfac_executive::PendingMbpta) {
        self.exec.report_deferred()
    }
}

/// Runs `body` with a fresh DFAC (its task set on a lockstep executive of the flight frame),
/// and gives back the result and the tasks (for their counters and states) afterwards.
pub fn with_dfac<R>(
    cfg: &dfac_tasks::DfacConfig,
    body: impl FnOnce(&mut Dfac<'_, '_>) -> R,
) -> anyhow::Result<(R, DfacTasks)> {
    with_dfac_at(cfg, FLIGHT_PERIOD, body)
}

/// [`with_dfac`] on an executive of frame period `period` (a wall-clock PIL controller's: its
/// chain deadline is then the run's).
pub fn with_dfac_at<R>(
    cfg: &dfac_tasks::DfacConfig,
    period: Duration,
    body: impl FnOnce(&mut Dfac<'_, '_>) -> R,
) -> anyhow::Result<(R, DfacTasks)> {
    let mut tasks = DfacTasks::new(cfg).context("building the DFAC")?;
    let r = with_tasks(&mut tasks, period, body)?;
    Ok((r, tasks))
}

/// [`with_dfac_at`] on tasks of the caller's (a benchmark's copy of a task set's state).
pub fn with_tasks<R>(
    tasks: &mut DfacTasks,
    period: Duration,
    body: impl FnOnce(&mut Dfac<'_, '_>) -> R,
) -> anyhow::Result<R> {
    let mut view = Bus::default();
    let config = Config {
        cpu_time: CpuTime::Off,
        ..config(period)?
    };
    let mut wired = wire(tasks);
    let mut exec = Executive::new(table(&mut wired, &mut view)?, Lockstep::new(), config);
    exec.start();
    let mut bus = Bus::default();
    Ok(body(&mut Dfac {
        exec: &mut exec,
        bus: &mut bus,
    }))
}

/// An overrun to inject (`--overrun`).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Overrun {
    /// Task name.
    pub task: String,
    /// Extra wall time, ms.
    pub ms: f64,
    /// Only in this frame's release.
    pub frame: Option<u64>,
}

/// The most overruns one run may inject (the executive keeps four).
pub const MAX_OVERRUNS: usize = 4;

/// The DFAC's task names, in schedule order (what `--overrun` may name in a PIL controller).
pub fn dfac_task_names() -> [&'static str; N_TASKS] {
    use dfac_tasks::dfac::names as n;
    [
        n::HYGIENE,
        n::ML3_PROPAGATION,
        n::ML1[0],
        n::ML1[1],
        n::ML1[2],
        n::ML1[3],
        n::ML1[4],
        n::ML1[5],
        n::ML2,
        n::ATTITUDE_LAW,
        n::DRAG_FREE_LAW,
        n::ALLOCATION,
        n::OUTPUT,
        n::ML3_CORRECTION,
    ]
}

/// Check the `--overrun` arguments of a run whose executive has the tasks `known`: at most
/// [`MAX_OVERRUNS`], each naming one of them (bad input, refused before anything runs).
pub fn check_overruns(overruns: &[Overrun], known: &[&str]) -> Result<(), String> {
    if overruns.len() > MAX_OVERRUNS {
        return Err(format!(
            "--overrun given {} times: at most {MAX_OVERRUNS}",
            overruns.len()
        ));
    }
    for o in overruns {
        if !known.contains(&o.task.as_str()) {
            return Err(format!(
                "--overrun {}:{}: no task {:?} (the tasks are {})",
                o.task,
                o.ms,
                o.task,
                known.join(", ")
            ));
        }
    }
    Ok(())
}

/// Parses `TASK:MS[@FRAME]`.
pub fn parse_overrun(s: &str) -> Result<Overrun, String> {
    let (task, rest) = s
        .split_once(':')
        .ok_or_else(|| format!("--overrun {s:?}: expected TASK:MS[@FRAME]"))?;
    let (ms, frame) = match rest.split_once('@') {
        Some((m, f)) => (
            m,
            Some(
                f.parse::<u64>()
                    .map_err(|e| format!("--overrun {s:?}: FRAME {f:?}: {e}"))?,
            ),
        ),
        None => (rest, None),
    };
    let ms: f64 = ms
        .parse()
        .map_err(|e| format!("--overrun {s:?}: MS {ms:?}: {e}"))?;
    if !(ms.is_finite() && ms > 0.0 && ms <= 60_000.0) {
        return Err(format!("--overrun {s:?}: MS = {ms} must be in (0, 60000]"));
    }
    if task.is_empty() {
        return Err(format!("--overrun {s:?}: TASK is empty"));
    }
    Ok(Overrun {
        task: task.to_string(),
        ms,
        frame,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrun_arguments_parse_or_name_the_part() {
        assert_eq!(
            parse_overrun("ml3_correction:150@23").unwrap(),
            Overrun {
                task: "ml3_correction".into(),
                ms: 150.0,
                frame: Some(23)
            }
        );
        assert_eq!(parse_overrun("ml2:0.5").unwrap().frame, None);
        for (bad, part) in [
            ("ml2", "expected TASK:MS[@FRAME]"),
            ("ml2:x", "MS \"x\""),
            ("ml2:-1", "must be in (0, 60000]"),
            ("ml2:nan", "must be in (0, 60000]"),
            ("ml2:1@y", "FRAME \"y\""),
            (":1", "TASK is empty"),
        ] {
            let e = parse_overrun(bad).unwrap_err();
            assert!(e.contains(part), "{bad}: {e}");
        }
    }

    #[test]
    fn overruns_name_known_tasks_and_are_at_most_four() {
        let names = dfac_task_names();
        // The names are the schedule's, in its order (the default scenario's DFAC; a test
        // may reach the scenario module, the module itself does not).
        let cfg = crate::scenario::Scenario::default_scenario()
            .dfac_config()
            .unwrap();
        let tasks = DfacTasks::new(&cfg).unwrap();
        let rows: Vec<&str> = tasks.schedule().iter().map(|d| d.name).collect();
        assert_eq!(rows, names);
        let o = |t: &str| parse_overrun(&format!("{t}:1")).unwrap();
        check_overruns(&[o("ml2"), o("ml3_correction")], &names).unwrap();
        let e = check_overruns(&[o("x")], &names).unwrap_err();
        assert!(e.contains("no task \"x\"") && e.contains("ml2"), "{e}");
        let e = check_overruns(&[o("ml2"), o("ml2"), o("ml2"), o("ml2"), o("ml2")], &names)
            .unwrap_err();
        assert!(e.contains("5 times: at most 4"), "{e}");
    }
}
