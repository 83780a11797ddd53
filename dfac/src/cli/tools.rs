//! The commands around a run: `dfac replay`, `dfac monitor` and `dfac scenario`.

use std::path::PathBuf;
use std::time::Duration;

use super::args::{load, run_id, ScenarioArgs, MAX_WAIT_S};
use super::{say, say_raw};
use crate::exit::{self, Failure};
use crate::scenario::DEFAULT_TOML;

/// `dfac replay`.
#[derive(clap::Args, Debug)]
pub struct ReplayArgs {
    /// The log (`sensors.log` of a PIL run).
    pub log: PathBuf,
}

/// `dfac monitor`.
#[derive(clap::Args, Debug)]
pub struct MonitorArgs {
    /// The run (printed by `dfac pil`, or given to it with --run-id).
    #[arg(long, value_parser = run_id)]
    pub run_id: String,
    /// Print every N-th frame (10 = once per simulated second).
    #[arg(long, value_name = "N", default_value_t = 10)]
    pub every: u64,
    /// Wait at most this long for the plant to appear, s.
    #[arg(long, value_name = "S", default_value_t = 30.0)]
    pub wait_s: f64,
}

/// `dfac scenario`.
#[derive(clap::Args, Debug)]
pub struct ScenarioCommandArgs {
    /// Write the embedded default scenario to stdout.
    #[arg(long)]
    pub print_default: bool,
    /// Validate a scenario (merged over the default) and print it resolved.
    #[arg(long, value_name = "FILE")]
    pub check: Option<PathBuf>,
}

/// Re-run the DFAC on a log: exit 0 identical, 1 a command differs, 2 the log is corrupt.
pub fn replay(args: ReplayArgs) -> Result<(), Failure> {
    let log = args.log;
    // Whatever fails here is the log's (unreadable, corrupt, truncated): bad input.
    let r = crate::replay::replay(&log).map_err(|e| {
        Failure::new(
            exit::INPUT,
            e.context(exit::BadInput(format!("replaying {}", log.display()))),
        )
    })?;
    say!(
        "dfac replay {}: {} frames compared",
        log.display(),
        r.frames
    );
    if let Some((frame, what)) = &r.first_difference {
        return Err(Failure::new(
            exit::REQUIREMENT,
            anyhow::anyhow!("first difference at frame {frame}: {what}"),
        ));
    }
    if let Some((offset, what)) = r.defect {
        return Err(Failure::new(
            exit::INPUT,
            anyhow::anyhow!(
                "{}: byte offset {offset}: {what} (the {} frames before it match)",
                log.display(),
                r.frames
            ),
        ));
    }
    say!("  commands bit-identical to the recorded ones");
    Ok(())
}

/// Print a running PIL run's live telemetry until its plant ends.
pub fn monitor(args: MonitorArgs) -> Result<(), Failure> {
    let MonitorArgs {
        run_id,
        every,
        wait_s,
    } = args;
    if !(wait_s.is_finite() && (0.0..=MAX_WAIT_S).contains(&wait_s)) {
        return Err(Failure::input(format!(
            "--wait-s {wait_s}: must be in [0, {MAX_WAIT_S}] s"
        )));
    }
    let w = crate::monitor::watch(
        &run_id,
        every,
        Duration::from_secs_f64(wait_s),
        &mut std::io::stdout().lock(),
    )
    .map_err(|e| Failure::new(exit::LINK, e))?;
    eprintln!(
        "dfac monitor: {} frames received, {} lost, last frame {}",
        w.frames,
        w.lost,
        w.last.map_or("-".into(), |f| f.to_string())
    );
    Ok(())
}

/// Print the default scenario, or a scenario resolved over it.
pub fn scenario(args: ScenarioCommandArgs) -> Result<(), Failure> {
    if let Some(p) = args.check {
        let s = load(&ScenarioArgs {
            scenario: Some(p),
            ..ScenarioArgs::default()
        })?;
        say_raw!("{}", s.to_toml());
    } else if args.print_default {
        say_raw!("{DEFAULT_TOML}");
    } else {
        return Err(Failure::input(
            "dfac scenario: give --print-default or --check FILE",
        ));
    }
    Ok(())
}
