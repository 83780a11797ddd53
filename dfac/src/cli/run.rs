//! `dfac run` and `dfac plant`: fly the plant against a command source, write the results
//! folder, print the summary and decide the verdict.

use std::path::PathBuf;

use anyhow::Context as _;

use dfac_ipc::transport::Wait;

use super::args::{load, stop_on_signals, wait, LinkArgs, ScenarioArgs, TelemetryArgs, WallArgs};
use super::{say, say_raw};
use crate::exit::{self, Failure};
use crate::report::RunKind;
use crate::results::{self, Staging, TargetError};
use crate::runner::{self, RunOptions};
use crate::scenario::Scenario;

/// `dfac run`.
// The field docs are the --help text, shown as written (`<name>` is not HTML there).
#[allow(rustdoc::invalid_html_tags)]
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    #[allow(missing_docs)]
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Open loop: ITA held at the orbit-mean drag, MTAs idle (plant characterisation);
    /// without it the DFAC closes the loop and the exit status says whether TABLE 1 is met.
    #[arg(long)]
    pub open_loop: bool,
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

/// `dfac plant`, the plant process of a PIL run.
#[derive(clap::Args, Debug, PartialEq)]
pub struct PlantArgs {
    #[allow(missing_docs)]
    #[command(flatten)]
    pub wall: WallArgs,
    #[allow(missing_docs)]
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    #[allow(missing_docs)]
    #[command(flatten)]
    pub link: LinkArgs,
    /// Results folder, written in place (created if missing; files in it are replaced,
    /// symbolic links refused).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Set by `dfac pil`: --out is its temporary folder, renamed when both processes end;
    /// do not print it as the results folder.
    #[arg(long, hide = true)]
    pub staged: bool,
    #[allow(missing_docs)]
    #[command(flatten)]
    pub telemetry: TelemetryArgs,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// What commands the plant: a law in this process, or a controller process over the link in
/// lockstep or on the wall clock.
enum CommandSource {
    OpenLoop,
    ClosedLoop,
    Lockstep(String, Wait),
    WallClock(String, crate::pil::WallClock),
}

/// Where a run writes its results.
enum Place {
    /// Into a temporary folder renamed into place when the results are complete.
    Staged(Staging),
    /// Into `dir` itself (a PIL child given `--out`); `announce`: print it as the results
    /// folder (not when it is `dfac pil`'s temporary folder).
    Direct { dir: PathBuf, announce: bool },
}

/// `dfac run`: plant and DFAC (or the open-loop law) in lockstep in this process.
pub fn run(args: RunArgs) -> Result<(), Failure> {
    stop_on_signals(None)?;
    let scn = load(&args.scenario)?;
    let source = if args.open_loop {
        CommandSource::OpenLoop
    } else {
        CommandSource::ClosedLoop
    };
    let place = Place::Staged(stage(&scn, args.out, args.force)?);
    simulate(&scn, place, args.telemetry, args.quiet, source)
}

/// `dfac plant`: the plant answered by a controller process.
pub fn plant(args: PlantArgs) -> Result<(), Failure> {
    let LinkArgs {
        run_id,
        spin_us,
        parent_pid,
    } = args.link;
    stop_on_signals(parent_pid)?;
    let scn = load(&args.scenario)?;
    let source = match args.wall.wall_clock()? {
        Some(wc) => CommandSource::WallClock(run_id, wc),
        None => CommandSource::Lockstep(run_id, wait(spin_us)),
    };
    // Given a folder (by `dfac pil`, or by hand), the plant writes there in place.
    let place = match args.out {
        Some(dir) => Place::Direct {
            dir,
            announce: !args.staged,
        },
        None => Place::Staged(stage(&scn, None, false)?),
    };
    simulate(&scn, place, args.telemetry, args.quiet, source)
}

/// The results folder of a `run` or `pil` (or a plant without `--out`): a given `--out` is
/// checked first (exit 2 when refused); the temporary folder is created beside it.
pub fn stage(scn: &Scenario, out: Option<PathBuf>, force: bool) -> Result<Staging, Failure> {
    let (target, unique) = match out {
        Some(p) => {
            results::check_target(&p, force).map_err(|e| match e {
                TargetError::Refused(e) => Failure::new(exit::INPUT, e),
                TargetError::Io(e) => Failure::runtime(e),
            })?;
            (p, false)
        }
        None => (runner::default_out_dir(scn), true),
    };
    Staging::begin(target, unique, force).map_err(Failure::runtime)
}

/// `e` (exit code `code` unless its kind says otherwise), its folder marked incomplete
/// (`INCOMPLETE`, with the reason), saying where the partial results of a failed run are.
fn kept(place: &Place, e: anyhow::Error, code: u8) -> Failure {
    let code = exit::code(&e, code);
    let dir = match place {
        Place::Staged(s) => s.dir(),
        Place::Direct { dir, .. } => dir.as_path(),
    };
    let e = match results::mark_incomplete(dir, &format!("{e:#}"), code) {
        Ok(()) => e,
        Err(m) => e.context(format!(
            "(marking {} incomplete failed too: {m})",
            dir.display()
        )),
    };
    let e = match place {
        Place::Staged(s) => e.context(format!(
            "the run did not complete; its partial results are kept in {} (not renamed to {})",
            s.dir().display(),
            s.target().display()
        )),
        Place::Direct { .. } => e,
    };
    Failure::new(code, e)
}

/// Run the plant with a law in this process (or answered by a controller process), write the
/// results folder, print the summary; exit 1 when TABLE 1 is not met in closed loop.
fn simulate(
    scn: &Scenario,
    place: Place,
    telemetry: TelemetryArgs,
    quiet: bool,
    source: CommandSource,
) -> Result<(), Failure> {
    let out_dir = match &place {
        Place::Staged(s) => s.dir().to_path_buf(),
        Place::Direct { dir, .. } => {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("creating results folder {}", dir.display()))
                .map_err(Failure::runtime)?;
            dir.clone()
        }
    };
    let fail = |code: u8| {
        let place = &place;
        move |e: anyhow::Error| kept(place, e, code)
    };
    results::write(&out_dir.join("scenario.toml"), scn.to_toml())
        .with_context(|| format!("writing {}", out_dir.join("scenario.toml").display()))
        .map_err(fail(exit::RUNTIME))?;
    let opts = RunOptions {
        out_dir: out_dir.clone(),
        telemetry_every: telemetry.telemetry_every,
        telemetry_format: telemetry.telemetry_format,
        progress: !quiet,
    };
    let (outcome, kind) = match source {
        CommandSource::OpenLoop => (
            runner::open_loop(scn, &opts).map_err(fail(exit::RUNTIME))?,
            RunKind::OpenLoop,
        ),
        CommandSource::ClosedLoop => (
            runner::closed_loop(scn, &opts).map_err(fail(exit::RUNTIME))?,
            RunKind::ClosedLoop,
        ),
        CommandSource::Lockstep(run_id, w) => (
            runner::pil_plant(scn, &opts, &run_id, w).map_err(fail(exit::LINK))?,
            RunKind::PilLockstep,
        ),
        CommandSource::WallClock(run_id, wc) => (
            crate::pil::plant(scn, &opts, &run_id, &wc).map_err(fail(exit::LINK))?,
            RunKind::PilWallClock,
        ),
    };
    let summary =
        crate::report::write(scn, &outcome, &out_dir, kind).map_err(fail(exit::RUNTIME))?;
    // One rule for a stop: requested before the results are complete (the report included),
    // the run is stopped and its folder marked incomplete; after, the run is complete and
    // exits by its verdict.
    if let Err(i) = dfac_ipc::process::check() {
        return Err(kept(
            &place,
            anyhow::Error::new(i).context("writing the report"),
            exit::RUNTIME,
        ));
    }
    // Complete (TABLE 1 met or not): into place.
    let (out_dir, announce) = match place {
        Place::Staged(s) => (s.commit().map_err(Failure::runtime)?, true),
        Place::Direct { dir, announce } => (dir, announce),
    };
    say!(
        "dfac ({kind}): {} ({} frames, {:.1} h simulated) in {:.2} s wall, x{:.0} real time",
        summary.scenario,
        summary.frames,
        summary.sim_time_s / 3600.0,
        summary.wall_time_s,
        summary.real_time_factor
    );
    say!(
        "  along-track drag {:.2} mN mean ({:.2}..{:.2}); Welch nperseg {} x {} segments (F0: {} x {})",
        summary.drag.mean_mn,
        summary.drag.min_mn,
        summary.drag.max_mn,
        summary.welch.nperseg,
        summary.welch.segments,
        summary.welch_f0.nperseg,
        summary.welch_f0.segments
    );
    say!("  {}", summary.air.line());
    say!("  command hash {}", summary.command_hash);
    if let Some(l) = &summary.pil_link {
        let c = &l.commands;
        say!(
            "  commands fresh {}, stale {}, missing {}, repeated {}, gap frames {}; end to end p50 {:.3} ms, max {:.3} ms",
            c.fresh,
            c.stale,
            c.missing,
            c.repeated,
            c.gap_frames,
            l.end_to_end.p50_ns as f64 / 1e6,
            l.end_to_end.max_ns as f64 / 1e6
        );
    }
    let closed = kind.closed();
    say_raw!("{}", summary.envelope.terminal(summary.solar));
    if closed {
        say_raw!("{}", crate::report::terminal_table(&summary));
    }
    if announce {
        say!("  results in {}", out_dir.display());
    }
    if closed && !summary.table1_pass {
        let cause = if summary.envelope.model.inside {
            String::new()
        } else {
            let mta = match summary.envelope.mta_force_dropped_share {
                Some(x) if x > 0.0 => format!(
                    "; the MTAs short of the lateral force demanded in {:.1} %",
                    100.0 * x
                ),
                _ => String::new(),
            };
            format!(
                "; cause: the environment is outside the actuator envelope (ITA demand above {:.0} mN in {:.1} % of the frames{mta})",
                summary.envelope.model.ita_range_n[1] * 1e3,
                100.0 * summary.envelope.above_share()
            )
        };
        return Err(Failure::new(
            exit::REQUIREMENT,
            anyhow::anyhow!(
                "{} not met: {} failing cells{cause} (see report.md)",
                summary.requirements.name(),
                summary.table1_failures
            ),
        ));
    }
    Ok(())
}
