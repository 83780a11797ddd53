//! The `dfac` command: parse the CLI, dispatch to the command (`dfac::cli`, `dfac::pil`), map
//! its failure to the exit code.
//!
//! Exit codes (`dfac::exit`): 0 success; 1 the run completed but a required TABLE 1 cell failed
//! (closed loop); 2 bad input (scenario, flags); 3 a run-time failure (I/O, model); 4 a PIL peer
//! failure (the other process died, refused the connection or broke the lockstep); 128 + n
//! stopped by signal n. A call site gives the default; the kind of the root cause decides.

#![forbid(unsafe_code)]

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use dfac::cli::controller::ControllerArgs;
use dfac::cli::pil::PilArgs;
use dfac::cli::run::{PlantArgs, RunArgs};
use dfac::cli::tools::{MonitorArgs, ReplayArgs, ScenarioCommandArgs};
use dfac::exit::{self, Failure};

#[derive(Parser)]
#[command(
    name = "dfac",
    version,
    about = "GOCE drag-free and attitude control: fine model, DFAC, report"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario in one process (plant and controller in lockstep) and write a results folder.
    Run(RunArgs),
    /// Run the flight software on the rate-monotonic executive with the wall clock and write
    /// timing evidence (release latency, execution times, pWCET, schedulability).
    Timing(dfac::timing::TimingArgs),
    /// Instructions per DFAC task on its nominal and worst inputs, counted by callgrind, and
    /// checked against a budget file (exit 1 when a task exceeds its budget).
    Wcet(dfac::wcet::WcetArgs),
    /// The instruction probe `dfac wcet` runs under callgrind.
    #[command(hide = true)]
    WcetProbe {
        /// Recorded sensor frames.
        #[arg(long)]
        sensors: std::path::PathBuf,
        /// Search candidates per task.
        #[arg(long, default_value_t = 100)]
        search: usize,
    },
    /// The plant process of a processor-in-the-loop run (started by `dfac pil`).
    Plant(PlantArgs),
    /// The controller process of a processor-in-the-loop run (started by `dfac pil`).
    Controller(ControllerArgs),
    /// Re-run the DFAC on a recorded log and compare its commands with the recorded ones, bit
    /// for bit (exit 0 identical, 1 different, 2 a corrupted or truncated log).
    Replay(ReplayArgs),
    /// Processor-in-the-loop: plant and controller as two processes over iceoryx2, in
    /// lockstep (default) or each on its own wall-clock executive (--wall-clock).
    Pil(PilArgs),
    /// Attach to a running PIL run's live telemetry and print it until the plant ends.
    Monitor(MonitorArgs),
    /// Monte Carlo campaign: dispersed and gridded runs on all cores, resumable, sharded.
    Campaign(dfac_campaign::CampaignArgs),
    /// Print or check scenarios.
    Scenario(ScenarioCommandArgs),
}

fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Scenario(args) => dfac::cli::tools::scenario(args),
        Command::Campaign(args) => {
            dfac::cli::args::stop_on_signals(None)?;
            dfac_campaign::main(args)
        }
        Command::Timing(args) => {
            args.validate().map_err(|e| Failure::new(exit::INPUT, e))?;
            dfac::timing::run(&args).map_err(Failure::runtime)
        }
        Command::Wcet(args) => match dfac::wcet::run(&args) {
            Ok(true) => Ok(()),
            Ok(false) => Err(Failure::new(
                exit::REQUIREMENT,
                anyhow::anyhow!("instruction budgets or worst inputs failed (see FAIL lines)"),
            )),
            Err(e) => Err(Failure::runtime(e)),
        },
        Command::WcetProbe { sensors, search } => {
            dfac::wcet::probe::probe(&sensors, search).map_err(Failure::runtime)
        }
        Command::Run(args) => dfac::cli::run::run(args),
        Command::Plant(args) => dfac::cli::run::plant(args),
        Command::Controller(args) => dfac::cli::controller::controller(args),
        Command::Replay(args) => dfac::cli::tools::replay(args),
        Command::Pil(args) => dfac::cli::pil::pil(args),
        Command::Monitor(args) => dfac::cli::tools::monitor(args),
    }
}

fn main() -> ExitCode {
    let flushed = |r: Result<(), Failure>| {
        use std::io::Write as _;
        r.and_then(|()| {
            std::io::stdout()
                .flush()
                .map_err(|e| Failure::runtime(anyhow::Error::new(e).context("writing to stdout")))
        })
    };
    match flushed(run(Cli::parse())) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure { code, error: e }) => {
            eprintln!("dfac: error: {e:#}");
            // What failed after a termination request is a consequence of the stop, unless it
            // is the process's own input or I/O failure (`exit::on_exit`); a complete run's
            // verdict (1: its results are in place) stays its verdict.
            let code = if code == exit::REQUIREMENT {
                code
            } else {
                exit::on_exit(&e, code, dfac_ipc::process::termination())
            };
            ExitCode::from(code)
        }
    }
}
