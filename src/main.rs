//! The `dfac` command: parse the CLI, load the scenario, run, report, map errors to exit codes.
//!
//! Exit codes: 0 success; 1 the run completed but a required TABLE 1 cell failed (closed loop);
//! 2 bad input (scenario, flags); 3 a run-time failure (I/O, model).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};

use dfac::runner::{self, RunOptions};
use dfac::scenario::{Overrides, Scenario, DEFAULT_TOML};
use dfac_sim::config::SolarPreset;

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

#[derive(Clone, Copy, ValueEnum)]
enum Solar {
    Low,
    Mean,
    Worst,
}

#[derive(clap::Args)]
struct ScenarioArgs {
    /// Scenario file (TOML) merged over the embedded default.
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// Simulated duration, s (overrides run.duration_s).
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Seed of every random stream (overrides run.seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Solar activity preset (overrides plant.atmosphere.solar).
    #[arg(long, value_enum)]
    solar: Option<Solar>,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario in one process (plant and controller in lockstep) and write a results folder.
    Run {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// Open loop: ITA held at the orbit-mean drag, MTAs idle (plant characterisation);
        /// without it the DFAC closes the loop and the exit status says whether TABLE 1 is met.
        #[arg(long)]
        open_loop: bool,
        /// Results folder (default: runs/<name>-seed<seed>-<UTC time>).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Write every N-th frame to telemetry.csv; 0 writes none.
        #[arg(long, value_name = "N", default_value_t = 1)]
        telemetry_every: u64,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Run the flight software on the rate-monotonic executive with the wall clock and write
    /// timing evidence (release latency, execution times, pWCET, schedulability).
    Timing(dfac::timing::TimingArgs),
    /// Print or check scenarios.
    Scenario {
        /// Write the embedded default scenario to stdout.
        #[arg(long)]
        print_default: bool,
        /// Validate a scenario (merged over the default) and print it resolved.
        #[arg(long, value_name = "FILE")]
        check: Option<PathBuf>,
    },
}

/// An error with its exit code.
struct Failure(u8, anyhow::Error);

fn load(args: &ScenarioArgs) -> Result<Scenario, Failure> {
    let overrides = Overrides {
        duration_s: args.duration,
        seed: args.seed,
        solar: args.solar.map(|s| match s {
            Solar::Low => SolarPreset::Low,
            Solar::Mean => SolarPreset::Mean,
            Solar::Worst => SolarPreset::Worst,
        }),
    };
    let text = match &args.scenario {
        Some(p) => Some((
            std::fs::read_to_string(p)
                .with_context(|| format!("reading scenario {}", p.display()))
                .map_err(|e| Failure(2, e))?,
            p.display().to_string(),
        )),
        None => None,
    };
    Scenario::load(
        text.as_ref().map(|(t, n)| (t.as_str(), n.as_str())),
        &overrides,
    )
    .map_err(|e| Failure(2, anyhow::Error::new(e).context("invalid scenario")))
}

fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Scenario {
            print_default,
            check,
        } => {
            if let Some(p) = check {
                let s = load(&ScenarioArgs {
                    scenario: Some(p),
                    duration: None,
                    seed: None,
                    solar: None,
                })?;
                print!("{}", s.to_toml());
            } else if print_default {
                print!("{DEFAULT_TOML}");
            } else {
                return Err(Failure(
                    2,
                    anyhow::anyhow!("dfac scenario: give --print-default or --check FILE"),
                ));
            }
            Ok(())
        }
        Command::Timing(args) => dfac::timing::run(&args).map_err(|e| Failure(3, e)),
        Command::Run {
            scenario,
            open_loop,
            out,
            telemetry_every,
            quiet,
        } => {
            let scn = load(&scenario)?;
            let out_dir = out.unwrap_or_else(|| runner::default_out_dir(&scn));
            let io = |e: anyhow::Error| Failure(3, e);
            std::fs::create_dir_all(&out_dir)
                .with_context(|| format!("creating results folder {}", out_dir.display()))
                .map_err(io)?;
            std::fs::write(out_dir.join("scenario.toml"), scn.to_toml())
                .context("writing scenario.toml")
                .map_err(io)?;
            let opts = RunOptions {
                out_dir: out_dir.clone(),
                telemetry_every,
                progress: !quiet,
            };
            let (outcome, mode) = if open_loop {
                (runner::open_loop(&scn, &opts).map_err(io)?, "open_loop")
            } else {
                (runner::closed_loop(&scn, &opts).map_err(io)?, "closed_loop")
            };
            let summary = dfac::report::write(&scn, &outcome, &out_dir, mode).map_err(io)?;
            println!(
                "dfac run ({mode}): {} ({} frames, {:.1} h simulated) in {:.2} s wall, x{:.0} real time",
                summary.scenario,
                summary.frames,
                summary.sim_time_s / 3600.0,
                summary.wall_time_s,
                summary.real_time_factor
            );
            println!(
                "  along-track drag {:.2} mN mean ({:.2}..{:.2}); Welch nperseg {} x {} segments",
                summary.drag.mean_mn,
                summary.drag.min_mn,
                summary.drag.max_mn,
                summary.welch.nperseg,
                summary.welch.segments
            );
            println!("  command hash {}", summary.command_hash);
            if mode == "closed_loop" {
                print!("{}", dfac::report::terminal_table(&summary));
            }
            println!("  results in {}", out_dir.display());
            if mode == "closed_loop" && !summary.table1_pass {
                return Err(Failure(
                    1,
                    anyhow::anyhow!(
                        "TABLE 1 not met: {} failing cells (see report.md)",
                        summary.table1_failures
                    ),
                ));
            }
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure(code, e)) => {
            eprintln!("dfac: error: {e:#}");
            ExitCode::from(code)
        }
    }
}
