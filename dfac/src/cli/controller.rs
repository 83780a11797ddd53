//! `dfac controller`, the controller process of a PIL run: the DFAC answering a plant process
//! over the link, in lockstep or on the wall clock.

use std::path::PathBuf;

use anyhow::Context as _;

use super::args::{load, stop_on_signals, wait, LinkArgs, ScenarioArgs, WallArgs};
use super::say;
use crate::exit::{self, Failure};
use crate::results;

/// `dfac controller`.
#[derive(clap::Args, Debug, PartialEq)]
pub struct ControllerArgs {
    #[allow(missing_docs)]
    #[command(flatten)]
    pub wall: WallArgs,
    #[allow(missing_docs)]
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    #[allow(missing_docs)]
    #[command(flatten)]
    pub link: LinkArgs,
    /// Folder for controller.json.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Record every sensor frame received and command sent into this log (for `dfac replay`).
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
}

/// Run the controller, print what it answered and write `controller.json` / `.csv` to `--out`.
pub fn controller(args: ControllerArgs) -> Result<(), Failure> {
    let ControllerArgs {
        wall,
        scenario,
        link: LinkArgs {
            run_id,
            spin_us,
            parent_pid,
        },
        out,
        record,
    } = args;
    stop_on_signals(parent_pid)?;
    crate::flight::check_overruns(&wall.faults.overrun, &crate::flight::dfac_task_names())
        .map_err(Failure::input)?;
    let scn = load(&scenario)?;
    let r = match wall.wall_clock()? {
        Some(wc) => crate::pil::controller(&scn, &run_id, &wc, record.as_deref()),
        None => crate::pil::lockstep_controller(&scn, &run_id, wait(spin_us), record.as_deref()),
    }
    .map_err(|e| {
        // The plant's folder (`dfac pil`'s): marked by the process that failed.
        let code = exit::code(&e, exit::LINK);
        match out
            .as_deref()
            .map(|d| results::mark_incomplete(d, &format!("controller: {e:#}"), code))
        {
            Some(Err(m)) => Failure::new(
                code,
                e.context(format!("(marking the folder incomplete failed too: {m})")),
            ),
            _ => Failure::new(code, e),
        }
    })?;
    say!(
        "dfac controller: {} frames answered, command hash {}",
        r.frames,
        r.command_hash
    );
    if let Some(l) = &r.link {
        let c = &l.sensors;
        say!(
            "  sensor frames fresh {}, stale {}, missing {}, gap frames {}; safe-mode frames {}",
            c.fresh,
            c.stale,
            c.missing,
            c.gap_frames,
            l.safe
        );
    }
    if let Some(dir) = out {
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("creating {}", dir.display()))
            .map_err(Failure::runtime)?;
        results::write(
            &dir.join("controller.json"),
            serde_json::to_string_pretty(&r).unwrap_or_default() + "\n",
        )
        .context("writing controller.json")
        .map_err(Failure::runtime)?;
        r.write_csv(&dir.join("controller.csv"))
            .map_err(Failure::runtime)?;
    }
    Ok(())
}
