//! `dfac pil`, the parent of a processor-in-the-loop run: it starts a controller and a plant
//! process (`dfac controller ...`, `dfac plant ...`, their arguments rebuilt from its own by
//! [`child_args`]), supervises them ([`crate::pil::supervisor`], whose state machine decides)
//! and gives the run's exit code; the plant writes the results folder, to which the
//! controller's section is appended.

use std::path::{Path, PathBuf};

use anyhow::Context as _;

use crate::cli::args::{
    load, run_id, stop_on_signals, Faults, ScenarioArgs, TelemetryArgs, WallTiming, MAX_SPIN_US,
    MAX_START_DELAY_MS,
};
use crate::cli::run::stage;
use crate::cli::say;
use crate::exit::{self, Failure};
use crate::pil::supervisor::{supervise, Verdict};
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

/// Append the controller's `controller.json` to the plant's `report.md`.
fn merge_controller_report(dir: &Path) -> anyhow::Result<()> {
    let path = dir.join("controller.json");
    let text =
        results::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let c: crate::pil::ControllerOutcome =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let report = dir.join("report.md");
    let mut md = results::read_to_string(&report)
        .with_context(|| format!("reading {}", report.display()))?;
    md.push_str(&crate::pil::controller_section(&c));
    results::write(&report, md).with_context(|| format!("writing {}", report.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::args::{LinkArgs, WallArgs};
    use crate::cli::controller::ControllerArgs;
    use crate::cli::run::PlantArgs;
    use clap::Parser as _;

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
