//! Runners. `open_loop`: the fine model with the ITA held at the orbit-mean drag and the MTAs
//! idle, in lockstep, frame by frame, collecting telemetry for the report.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};

use dfac_sim::Plant;
use dfac_tasks::open_loop::OpenLoop;

use crate::scenario::Scenario;
use crate::telemetry::{Columns, CsvWriter, Hashes};

/// How to run, beyond the scenario.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Results folder (created).
    pub out_dir: PathBuf,
    /// Write every n-th frame to telemetry.csv (0 = no CSV).
    pub telemetry_every: u64,
    /// Show a progress bar on stderr (hidden anyway when stderr is not a terminal).
    pub progress: bool,
}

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
}

fn progress_bar(frames: u64, enabled: bool) -> ProgressBar {
    if !enabled {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(frames);
    pb.set_style(
        ProgressStyle::with_template("{spinner} sim {msg} [{bar:40}] {percent:>3}%  eta {eta}")
            .expect("static template")
            .progress_chars("=> "),
    );
    pb
}

/// Run the scenario open loop, writing telemetry into `opts.out_dir`.
pub fn open_loop(scn: &Scenario, opts: &RunOptions) -> anyhow::Result<RunOutcome> {
    let mut plant = Plant::new(&scn.plant, scn.run.seed).context("building the fine model")?;
    let ita_thrust_n = plant.orbit_mean_drag();
    let mut law = OpenLoop::new(ita_thrust_n);
    let n = scn.frames();
    let mut columns = Columns::with_capacity(n as usize);
    let mut hashes = Hashes::default();
    let mut csv = match opts.telemetry_every {
        0 => None,
        every => Some(
            CsvWriter::create(&opts.out_dir.join("telemetry.csv"), every).with_context(|| {
                format!("creating {}", opts.out_dir.join("telemetry.csv").display())
            })?,
        ),
    };
    let pb = progress_bar(n, opts.progress);
    let start = Instant::now();
    let (mut sensors, truth) = plant.initial();
    hashes.telemetry(&sensors, &truth);
    for i in 0..n {
        let cmd = law.step(&sensors);
        hashes.command(&cmd);
        let (s, t) = plant.step(&cmd);
        hashes.telemetry(&s, &t);
        columns.push(&s, &t);
        if let Some(w) = csv.as_mut() {
            w.row(&s, &cmd, &t).context("writing telemetry.csv")?;
        }
        sensors = s;
        if i % 600 == 0 {
            pb.set_position(i);
            pb.set_message(format!("{:.2} h", t.time / 3600.0));
        }
    }
    let wall_time_s = start.elapsed().as_secs_f64();
    pb.finish_and_clear();
    if let Some(w) = csv {
        w.finish().context("flushing telemetry.csv")?;
    }
    let (command_hash, telemetry_hash) = hashes.finish();
    Ok(RunOutcome {
        frames: n,
        sim_time_s: n as f64 * dfac_ipc::FRAME_PERIOD_S,
        wall_time_s,
        ita_thrust_n,
        command_hash,
        telemetry_hash,
        columns,
    })
}

/// A default results folder: `runs/<name>-seed<seed>-<UTC yyyymmddThhmmss>`.
pub fn default_out_dir(scn: &Scenario) -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (days, sod) = ((secs / 86_400) as i64, secs % 86_400);
    // Civil date from days since 1970 (Hinnant).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    Path::new("runs").join(format!(
        "{}-seed{}-{y:04}{m:02}{d:02}T{:02}{:02}{:02}",
        scn.run.name,
        scn.run.seed,
        sod / 3600,
        sod / 60 % 60,
        sod % 60
    ))
}
