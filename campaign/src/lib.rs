//! Monte Carlo campaigns (`dfac campaign`): many closed-loop runs of one base scenario with
//! dispersed keys and grids, on all cores, resumable, sharded for a cluster, and summarised
//! (pass rate with its exact confidence interval, worst runs, margin plots, heat maps).
//!
//! - [`spec`]: the campaign file and run `i`'s scenario (a pure function of the file and `i`).
//! - [`rows`]: a run's record and the results table (CSV, Parquet).
//! - [`stats`]: the Clopper-Pearson interval.
//! - `summary`, `plots`: `campaign.md` and its SVG figures.
//! - [`slurm`]: the sbatch scripts of a sharded campaign.
//!
//! Worker model: threads of this process, `--jobs` of them (default: every core), each taking
//! the next pending index from a shared counter and running it to the end (simulation,
//! analysis, its row). A run is a pure function of its scenario and owns all its state, so
//! threads share nothing but the counter, the retention ranking and the progress bar; a
//! panic is caught per run (`catch_unwind`) and recorded. Processes would also survive an
//! abort or a memory blow-up of one run, but the code is `forbid(unsafe_code)` and panics
//! are its failure mode, and threads need no second binary launch, no argument passing and
//! no result pipe.
//!
//! Output folder: `campaign.json` (what the campaign is, its fingerprint, the shard),
//! `campaign.toml` (the file), `base-scenario.toml` (resolved), `rows/<index>.json` (written
//! atomically when a run finishes: the record that it is done, read back on resume),
//! `runs/<index>/` (full folders of the failing and the k worst runs), and when every index
//! of the shard is done `results.csv`, `results.parquet`, `campaign.md`, `figures/`.

#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod rows;
pub mod slurm;
pub mod spec;
pub mod stats;

mod plots;
mod summary;

use std::collections::{BTreeMap, BTreeSet};
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::Context;
use serde::{Deserialize, Serialize};

use dfac::report::RunKind;
use dfac::results;
use dfac::runner::{self, RunOptions};
pub use rows::{Metrics, Row, Status};
pub use spec::{Campaign, CampaignError, Case, Meta};

/// A failure with the exit code it maps to: the one the binary maps for every command.
pub use dfac::exit::Failure;

/// Bad input (exit 2) whatever the causes in its chain (a campaign file that is a folder
/// fails with an I/O error, which alone would be a run-time failure).
fn input(e: anyhow::Error) -> Failure {
    // A stop met while checking the input is a stop.
    if let Some(i) = dfac::exit::interrupted(&e) {
        return Failure::new(i.exit_code(), e);
    }
    Failure::new(
        dfac::exit::INPUT,
        anyhow::Error::new(dfac::exit::BadInput(format!("{e:#}"))),
    )
}

fn runtime(e: anyhow::Error) -> Failure {
    let code = dfac::exit::code(&e, dfac::exit::RUNTIME);
    Failure::new(code, e)
}

/// `dfac campaign`.
#[derive(clap::Args, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct CampaignArgs {
    /// `rerun`, `merge` or `slurm`; without one, run the campaign FILE.
    #[command(subcommand)]
    pub action: Option<Action>,
    /// The campaign file (TOML).
    #[arg(value_name = "FILE", required = true)]
    pub file: Option<PathBuf>,
    /// How to run it.
    #[command(flatten)]
    pub run: RunArgs,
}

/// Options of a campaign run.
#[derive(clap::Args, Debug, Clone)]
pub struct RunArgs {
    /// Campaign folder (default: runs/campaign-NAME); an existing one of the same
    /// campaign is resumed, any other non-empty folder refused.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Worker threads (default: every core).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=4096))]
    pub jobs: Option<u64>,
    /// Run only shard I of N (0 <= I < N): the indices i with i % N == I.
    #[arg(long, value_name = "I/N", value_parser = parse_shard)]
    pub shard: Option<[u64; 2]>,
    /// Start at most K runs in this invocation (the rest is left for a resume).
    #[arg(long, value_name = "K")]
    pub max_runs: Option<u64>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `dfac campaign` actions besides running.
#[derive(clap::Subcommand, Debug)]
pub enum Action {
    /// Re-run one index of a campaign with its full results folder (same command hash).
    Rerun {
        /// The campaign file.
        file: PathBuf,
        /// The run index.
        #[arg(long)]
        index: u64,
        /// Results folder (default: runs/CAMPAIGN-runINDEX-UTCTIME).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Replace a results folder that is not empty.
        #[arg(long)]
        force: bool,
        /// Write every N-th frame to telemetry.csv; 0 writes none.
        #[arg(long, value_name = "N", default_value_t = 10)]
        telemetry_every: u64,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Join the folders of a campaign's shards into one result, equal to a local run's.
    Merge {
        /// The shards' campaign folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// The merged campaign folder (new or empty).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// Write the sbatch scripts of the campaign as a Slurm job array plus a dependent merge job.
    Slurm(slurm::SlurmArgs),
}

fn parse_shard(s: &str) -> Result<[u64; 2], String> {
    let bad = || format!("{s:?}: expected I/N with 0 <= I < N (e.g. 0/3)");
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (u64, u64) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok([i, n])
}

/// Run `dfac campaign` (the caller has installed the termination handlers).
pub fn main(args: CampaignArgs) -> Result<(), Failure> {
    match args.action {
        Some(Action::Rerun {
            file,
            index,
            out,
            force,
            telemetry_every,
            quiet,
        }) => rerun(&file, index, out, force, telemetry_every, quiet),
        Some(Action::Merge { dirs, out }) => merge(&dirs, &out),
        Some(Action::Slurm(a)) => slurm::write(&a),
        None => {
            let file = args
                .file
                .ok_or_else(|| input(anyhow::anyhow!("dfac campaign: give FILE")))?;
            run(&file, &args.run).map(|_| ())
        }
    }
}

/// `campaign.json`: what a campaign folder holds.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct State {
    /// The campaign.
    pub meta: Meta,
    /// The shard this folder runs, `[I, N]`; none for a whole campaign or a merge.
    pub shard: Option<[u64; 2]>,
}

fn read_state(dir: &Path) -> anyhow::Result<Option<State>> {
    let p = dir.join("campaign.json");
    match results::read_to_string(&p) {
        Ok(t) => Ok(Some(
            serde_json::from_str(&t).with_context(|| format!("parsing {}", p.display()))?,
        )),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(anyhow::Error::new(e).context(format!("reading {}", p.display()))),
    }
}

/// The lock file of a campaign folder.
const LOCK: &str = "campaign.lock";

/// A campaign folder held by this process: an exclusive `flock` on its `campaign.lock`, which
/// names the holder (pid, start time, command). Released when dropped; a folder this process
/// made and left holding only the lock is removed then.
struct Held {
    _file: std::fs::File,
    dir: PathBuf,
    made: bool,
}

impl Drop for Held {
    fn drop(&mut self) {
        if self.made {
            let only_lock = std::fs::read_dir(&self.dir).is_ok_and(|e| {
                e.flatten()
                    .all(|e| e.file_name() == std::ffi::OsStr::new(LOCK))
            });
            if only_lock {
                let _ = std::fs::remove_file(self.dir.join(LOCK));
                let _ = std::fs::remove_dir(&self.dir);
            }
        }
    }
}

/// Take campaign folder `dir` (made if absent) for this process; another `dfac campaign`
/// (or `merge`) holding it is refused at once (exit 2), named.
fn hold_folder(dir: &Path) -> Result<Held, Failure> {
    use std::io::{Read as _, Seek as _, Write as _};
    use std::os::unix::fs::OpenOptionsExt as _;
    let made = !dir.exists();
    std::fs::create_dir_all(dir)
        .with_context(|| format!("creating {}", dir.display()))
        .map_err(runtime)?;
    let path = dir.join(LOCK);
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .mode(0o644)
        .custom_flags(libc::O_NOFOLLOW)
        .open(&path)
        .with_context(|| format!("opening {}", path.display()))
        .map_err(runtime)?;
    match f.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let mut holder = String::new();
            let _ = f.read_to_string(&mut holder);
            return Err(input(anyhow::anyhow!(
                "{}: in use by another dfac campaign ({}); wait for it to end",
                dir.display(),
                holder.trim()
            )));
        }
        Err(std::fs::TryLockError::Error(e)) => {
            return Err(runtime(
                anyhow::Error::new(e).context(format!("locking {}", path.display())),
            ))
        }
    }
    let me = format!(
        "pid {}, since {} UTC: {}",
        std::process::id(),
        results::utc_stamp(),
        std::env::args().collect::<Vec<_>>().join(" ")
    );
    let _ = f.set_len(0);
    let _ = f.rewind();
    let _ = f.write_all(me.as_bytes());
    Ok(Held {
        _file: f,
        dir: dir.to_path_buf(),
        made,
    })
}

/// A campaign folder must be a folder or absent: a file, a symbolic link or anything else
/// there is refused at the start (exit 2).
fn check_out(dir: &Path) -> Result<(), Failure> {
    match std::fs::symlink_metadata(dir) {
        Ok(m) if m.is_dir() => Ok(()),
        Ok(m) => Err(input(anyhow::anyhow!(
            "--out {}: {}, not a folder",
            dir.display(),
            if m.file_type().is_symlink() {
                "is a symbolic link (never followed)"
            } else {
                "exists and is a file or another non-folder"
            }
        ))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(runtime(
            anyhow::Error::new(e).context(format!("inspecting --out {}", dir.display())),
        )),
    }
}

/// Create a fresh campaign folder (refused when it exists and is not empty).
fn create_folder(dir: &Path, state: &State, text: &str, base: &str) -> Result<(), Failure> {
    if let Ok(entries) = std::fs::read_dir(dir) {
        // Its lock (ours, taken before) does not count.
        if entries
            .flatten()
            .any(|e| e.file_name() != std::ffi::OsStr::new(LOCK))
        {
            return Err(input(anyhow::anyhow!(
                "{}: not empty and not a campaign folder (no campaign.json): refused",
                dir.display()
            )));
        }
    }
    let io = |e: std::io::Error, what: &Path| {
        runtime(anyhow::Error::new(e).context(format!("creating {}", what.display())))
    };
    for d in [dir.to_path_buf(), dir.join("rows"), dir.join("runs")] {
        std::fs::create_dir_all(&d).map_err(|e| io(e, &d))?;
    }
    let json = serde_json::to_string_pretty(state).expect("serialises") + "\n";
    for (name, bytes) in [
        ("campaign.toml", text),
        ("base-scenario.toml", base),
        ("campaign.json", json.as_str()),
    ] {
        let p = dir.join(name);
        results::write(&p, bytes).map_err(|e| io(e, &p))?;
    }
    Ok(())
}

/// The k worst complete runs seen so far, ranked by (worst margin, index).
struct Worst {
    k: usize,
    set: Vec<(f64, u64)>,
}

impl Worst {
    fn new(k: usize) -> Self {
        Self { k, set: Vec::new() }
    }

    /// Offer run `i` with worst margin `w`: whether it is among the k worst now, and the run
    /// it pushed out.
    fn offer(&mut self, w: f64, i: u64) -> (bool, Option<u64>) {
        if self.k == 0 {
            return (false, None);
        }
        let key = (w, i);
        let pos = self
            .set
            .partition_point(|x| x.0.total_cmp(&key.0).then(x.1.cmp(&key.1)).is_lt());
        if pos >= self.k {
            return (false, None);
        }
        self.set.insert(pos, key);
        let out = (self.set.len() > self.k).then(|| self.set.pop().map(|x| x.1));
        (true, out.flatten())
    }
}

/// Whether a run competes for the k worst: a complete run not already kept as failing.
fn ranked(meta: &Meta, r: &Row) -> bool {
    r.metrics.is_some() && !(meta.retain_failing && r.failing())
}

/// The runs whose full folders are kept: failing ones (when retained) and the k worst of the
/// others.
fn retained(meta: &Meta, rows: &BTreeMap<u64, Row>) -> BTreeSet<u64> {
    let mut w = Worst::new(meta.retain_worst);
    let mut keep = BTreeSet::new();
    for r in rows.values() {
        if meta.retain_failing && r.failing() {
            keep.insert(r.index);
        }
        if ranked(meta, r) {
            w.offer(r.worst(), r.index);
        }
    }
    keep.extend(w.set.iter().map(|x| x.1));
    keep
}

/// The folder of run `i` in a campaign folder.
fn run_dir(dir: &Path, i: u64) -> PathBuf {
    dir.join("runs").join(format!("{i:07}"))
}

/// Remove the run folders that are not retained (and temporary ones left by a stop).
fn prune(dir: &Path, keep: &BTreeSet<u64>) -> anyhow::Result<()> {
    let runs = dir.join("runs");
    let Ok(entries) = std::fs::read_dir(&runs) else {
        return Ok(());
    };
    for e in entries {
        let e = e?;
        let name = e.file_name().to_string_lossy().to_string();
        let kept = name.parse::<u64>().is_ok_and(|i| keep.contains(&i));
        if !kept {
            std::fs::remove_dir_all(e.path())
                .with_context(|| format!("removing {}", e.path().display()))?;
        }
    }
    Ok(())
}

/// What a campaign invocation did.
#[derive(Debug)]
pub struct Ran {
    /// The campaign folder.
    pub dir: PathBuf,
    /// Runs started in this invocation.
    pub started: u64,
    /// Indices of the shard still to run.
    pub remaining: u64,
}

/// Run the campaign in `file` (or its shard) into its folder: resume what is there, run the
/// rest on `jobs` threads, and summarise when every index is done.
pub fn run(file: &Path, args: &RunArgs) -> Result<Ran, Failure> {
    let c = spec::load_file(file, true).map_err(input)?;
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(format!("campaign-{}", c.meta.name)));
    check_out(&dir)?;
    let _held = hold_folder(&dir)?;
    let state = State {
        meta: c.meta.clone(),
        shard: args.shard,
    };
    match read_state(&dir).map_err(runtime)? {
        Some(old) => {
            if old.meta.fingerprint != c.meta.fingerprint {
                return Err(input(anyhow::anyhow!(
                    "{}: holds campaign {:?} with fingerprint {}, not this file's {} (the campaign file or its base scenario changed): use another --out",
                    dir.display(),
                    old.meta.name,
                    old.meta.fingerprint,
                    c.meta.fingerprint
                )));
            }
            if old.shard != args.shard {
                return Err(input(anyhow::anyhow!(
                    "{}: holds shard {:?}, not {:?}",
                    dir.display(),
                    old.shard,
                    args.shard
                )));
            }
        }
        None => create_folder(&dir, &state, &c.text, &c.base.to_toml())?,
    }
    let done = rows::read_rows(&dir, &c.meta.fingerprint, c.meta.total).map_err(runtime)?;
    let mine: Vec<u64> = match args.shard {
        Some([i, n]) => (i..c.meta.total).step_by(n as usize).collect(),
        None => (0..c.meta.total).collect(),
    };
    let pending: Vec<u64> = mine
        .iter()
        .copied()
        .filter(|i| !done.contains_key(i))
        .collect();
    let limit = args
        .max_runs
        .map_or(pending.len(), |k| pending.len().min(k as usize));
    let jobs = args
        .jobs
        .map(|j| j as usize)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .min(limit.max(1));
    let quiet = args.quiet;
    if !quiet && !done.is_empty() {
        eprintln!(
            "dfac campaign {}: resuming in {}: {} of {} runs done, {} to run",
            c.meta.name,
            dir.display(),
            mine.len() - pending.len(),
            mine.len(),
            pending.len()
        );
    }
    let mut worst = Worst::new(c.meta.retain_worst);
    let mut failed = 0u64;
    for r in done.values() {
        if ranked(&c.meta, r) {
            worst.offer(r.worst(), r.index);
        }
        failed += u64::from(r.failing());
    }
    let pb = progress(mine.len() as u64, quiet);
    pb.set_position((mine.len() - pending.len()) as u64);
    let shared = Shared {
        c: &c,
        dir: &dir,
        worst: Mutex::new(worst),
        failed: Mutex::new(failed),
        fatal: Mutex::new(None),
        pb,
    };
    shared.message();
    let next = AtomicUsize::new(0);
    // A worker's panic is recorded in its run's row: one line on stderr, not a backtrace.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|info| {
        eprintln!("dfac campaign: a run panicked: {info}");
    }));
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(|| loop {
                if dfac_ipc::process::termination().is_some() || shared.fatal_set() {
                    break;
                }
                let k = next.fetch_add(1, Ordering::Relaxed);
                if k >= limit {
                    break;
                }
                match shared.run_one(pending[k]) {
                    Ok(true) => {}
                    Ok(false) => break, // stopped by a termination request
                    Err(e) => {
                        *shared.fatal.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                        break;
                    }
                }
            });
        }
    });
    std::panic::set_hook(hook);
    shared.pb.finish_and_clear();
    if let Some(e) = shared.fatal.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(runtime(e.context(format!(
            "campaign {} (the finished runs are kept in {}; run the same command to resume)",
            c.meta.name,
            dir.display()
        ))));
    }
    let all = rows::read_rows(&dir, &c.meta.fingerprint, c.meta.total).map_err(runtime)?;
    let started = all.len().saturating_sub(done.len()) as u64;
    let remaining = mine.iter().filter(|i| !all.contains_key(i)).count() as u64;
    if let Some(i) = dfac_ipc::process::termination() {
        return Err(Failure::new(
            i.exit_code(),
            anyhow::Error::new(i).context(format!(
                "campaign {}: {started} runs finished in this invocation, {remaining} remain (run the same command to resume from {})",
                c.meta.name,
                dir.display()
            )),
        ));
    }
    if remaining > 0 {
        if !quiet {
            eprintln!(
                "dfac campaign {}: {started} runs finished, {remaining} remain (--max-runs); run the same command to go on",
                c.meta.name
            );
        }
        return Ok(Ran {
            dir,
            started,
            remaining,
        });
    }
    let mine_rows: BTreeMap<u64, Row> = all
        .into_iter()
        .filter(|(i, _)| match args.shard {
            Some([s, n]) => i % n == s,
            None => true,
        })
        .collect();
    prune(&dir, &retained(&c.meta, &mine_rows)).map_err(runtime)?;
    let s = summary::write(&dir, &c.meta, &mine_rows, args.shard).map_err(runtime)?;
    say(&format!(
        "dfac campaign {}: {} runs{}, {started} in this invocation; {}\n  results in {}",
        c.meta.name,
        mine_rows.len(),
        args.shard
            .map_or(String::new(), |[i, n]| format!(" (shard {i}/{n})")),
        s.line(&c.meta.requirements),
        dir.display()
    ))?;
    Ok(Ran {
        dir,
        started,
        remaining: 0,
    })
}

/// A line on stdout; a closed pipe is an error, not a panic.
fn say(text: &str) -> Result<(), Failure> {
    use std::io::Write as _;
    writeln!(std::io::stdout().lock(), "{text}")
        .map_err(|e| runtime(anyhow::Error::new(e).context("writing to stdout")))
}

fn progress(n: u64, quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new(n);
    pb.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} campaign [{bar:30}] {pos}/{len} runs done, {msg}, elapsed {elapsed}, eta {eta}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    pb
}

/// What the workers share.
struct Shared<'a> {
    c: &'a Campaign,
    dir: &'a Path,
    worst: Mutex<Worst>,
    failed: Mutex<u64>,
    fatal: Mutex<Option<anyhow::Error>>,
    pb: indicatif::ProgressBar,
}

/// What running one case gave.
enum Ended {
    Complete(Box<dfac::report::Analysed>),
    Failed(anyhow::Error),
    Panicked(String),
}

/// Run one case in this thread: the injected faults, the closed loop, its analysis (once; no
/// file written yet).
fn simulate(c: &Campaign, case: &Case, dir: &Path) -> anyhow::Result<dfac::report::Analysed> {
    if c.inject.panic.contains(&case.index) {
        panic!("injected panic in run {} (inject.panic)", case.index);
    }
    if c.inject.error.contains(&case.index) {
        anyhow::bail!("injected error in run {} (inject.error)", case.index);
    }
    let opts = RunOptions {
        out_dir: dir.to_path_buf(),
        telemetry_every: 0,
        telemetry_format: Default::default(),
        progress: false,
    };
    // The executive's MBPTA (the largest part of a run's analysis beyond TABLE 1) only for a
    // run whose folder is kept: no row holds a pWCET.
    let (outcome, mbpta) = runner::closed_loop_deferred(&case.scenario, &opts)?;
    // Analysed once: a kept run's folder is written from this analysis (`keep_folder`).
    dfac::report::analyse(
        &case.scenario,
        &outcome,
        Some(mbpta),
        dir,
        RunKind::ClosedLoop,
    )
}

fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
}

impl Shared<'_> {
    fn fatal_set(&self) -> bool {
        self.fatal
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .is_some()
    }

    fn message(&self) {
        let f = *self.failed.lock().unwrap_or_else(|p| p.into_inner());
        self.pb.set_message(format!("{f} failed"));
    }

    /// Run index `i` and record it; `Ok(false)` when a termination request stopped it (not
    /// recorded: a resume runs it again). `Err` only for a failure to record (I/O).
    fn run_one(&self, i: u64) -> anyhow::Result<bool> {
        let c = self.c;
        let start = Instant::now();
        let case = match c.case(i) {
            Ok(k) => k,
            // Values accepted on their own but not together (checked at the start one by one,
            // `Campaign::load`): this run's error, exit 2, naming the key.
            Err(e) => {
                return self.record_error(i, (0, 0), Vec::new(), anyhow::Error::new(e), start)
            }
        };
        let scratch = run_dir(self.dir, i);
        let ended =
            match std::panic::catch_unwind(AssertUnwindSafe(|| simulate(c, &case, &scratch))) {
                Ok(Ok(a)) => Ended::Complete(Box::new(a)),
                Ok(Err(e)) => Ended::Failed(e),
                Err(p) => Ended::Panicked(panic_message(p.as_ref())),
            };
        let mut row = Row {
            index: i,
            cell: case.cell,
            seed: case.seed,
            params: case.params.clone(),
            status: Status::Error,
            exit_code: dfac::exit::RUNTIME,
            message: None,
            command_hash: None,
            metrics: None,
            loop_wall_time_s: None,
            wall_time_s: 0.0,
            digest: None,
        };
        match ended {
            Ended::Complete(analysed) => {
                let summary = analysed.summary();
                let m = Metrics::of(summary);
                row.status = if m.table1_pass {
                    Status::Pass
                } else {
                    Status::Fail
                };
                row.exit_code = if m.table1_pass {
                    0
                } else {
                    dfac::exit::REQUIREMENT
                };
                row.command_hash = Some(summary.command_hash.clone());
                row.loop_wall_time_s = Some(summary.wall_time_s);
                let kept_failing = c.meta.retain_failing && !m.table1_pass;
                let (worst, evicted) = if kept_failing {
                    (false, None)
                } else {
                    let mut w = self.worst.lock().unwrap_or_else(|p| p.into_inner());
                    w.offer(m.worst_margin_db, i)
                };
                // Pushed out of the k worst (never a failing run kept as such). A folder still
                // being written when its run is pushed out is removed by the final pass.
                if let Some(e) = evicted {
                    let _ = std::fs::remove_dir_all(run_dir(self.dir, e));
                }
                if worst || kept_failing {
                    self.keep_folder(i, |tmp| {
                        results::write(&tmp.join("scenario.toml"), case.scenario.to_toml())?;
                        analysed.write(tmp).map(drop)
                    })?;
                }
                row.metrics = Some(m);
            }
            Ended::Failed(e) => {
                if dfac::exit::interrupted(&e).is_some()
                    || dfac_ipc::process::termination().is_some()
                {
                    return Ok(false);
                }
                return self
                    .record_error(i, (case.cell, case.seed), case.params, e, start)
                    .map(|_| true);
            }
            Ended::Panicked(msg) => {
                row.status = Status::Panic;
                row.exit_code = 101;
                row.message = Some(format!("panic: {msg}"));
                if c.meta.retain_failing {
                    self.keep_folder(i, |tmp| {
                        results::write(&tmp.join("scenario.toml"), case.scenario.to_toml())?;
                        results::write(&tmp.join("error.txt"), format!("panic: {msg}\n"))?;
                        Ok(())
                    })?;
                }
            }
        }
        row.wall_time_s = start.elapsed().as_secs_f64();
        self.finish(&row)?;
        Ok(true)
    }

    fn record_error(
        &self,
        i: u64,
        (cell, seed): (usize, u64),
        params: Vec<(String, f64)>,
        e: anyhow::Error,
        start: Instant,
    ) -> anyhow::Result<bool> {
        let msg = format!("{e:#}");
        if self.c.meta.retain_failing {
            if let Ok(case) = self.c.case(i) {
                self.keep_folder(i, |tmp| {
                    results::write(&tmp.join("scenario.toml"), case.scenario.to_toml())?;
                    results::write(&tmp.join("error.txt"), format!("{msg}\n"))?;
                    Ok(())
                })?;
            }
        }
        let exit_code = dfac::exit::code(&e, dfac::exit::RUNTIME);
        let row = Row {
            index: i,
            cell,
            seed,
            params,
            status: if exit_code == dfac::exit::REENTRY {
                Status::Reentry
            } else {
                Status::Error
            },
            exit_code,
            message: Some(msg),
            command_hash: None,
            metrics: None,
            loop_wall_time_s: None,
            wall_time_s: start.elapsed().as_secs_f64(),
            digest: None,
        };
        self.finish(&row)?;
        Ok(true)
    }

    /// Write run `i`'s folder through a temporary one renamed into place.
    fn keep_folder(
        &self,
        i: u64,
        fill: impl FnOnce(&Path) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let target = run_dir(self.dir, i);
        let tmp = self.dir.join("runs").join(format!(".{i:07}.partial"));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        fill(&tmp).with_context(|| format!("writing {}", tmp.display()))?;
        let _ = std::fs::remove_dir_all(&target);
        std::fs::rename(&tmp, &target)
            .with_context(|| format!("renaming {} to {}", tmp.display(), target.display()))?;
        Ok(())
    }

    /// Record a finished run: its row (the run is done from now on) and the progress.
    fn finish(&self, row: &Row) -> anyhow::Result<()> {
        rows::write_row(self.dir, &self.c.meta.fingerprint, row)?;
        if row.failing() {
            *self.failed.lock().unwrap_or_else(|p| p.into_inner()) += 1;
        }
        self.message();
        self.pb.inc(1);
        Ok(())
    }
}

/// `dfac campaign rerun FILE --index I`: run I with its full results folder.
fn rerun(
    file: &Path,
    index: u64,
    out: Option<PathBuf>,
    force: bool,
    telemetry_every: u64,
    quiet: bool,
) -> Result<(), Failure> {
    let c = spec::load_file(file, false).map_err(input)?;
    let case = c
        .case(index)
        .map_err(|e| input(anyhow::Error::new(e).context("invalid campaign")))?;
    let (target, unique) = match out {
        Some(p) => {
            results::check_target(&p, force).map_err(|e| match e {
                results::TargetError::Refused(e) => input(e),
                results::TargetError::Io(e) => runtime(e),
            })?;
            (p, false)
        }
        None => (
            Path::new("runs").join(format!(
                "{}-run{index}-{}",
                c.meta.name,
                results::utc_stamp()
            )),
            true,
        ),
    };
    let staging = results::Staging::begin(target, unique, force).map_err(runtime)?;
    let dir = staging.dir().to_path_buf();
    let kept = |e: anyhow::Error| {
        let code = dfac::exit::code(&e, dfac::exit::RUNTIME);
        let _ = results::mark_incomplete(&dir, &format!("{e:#}"), code);
        Failure::new(
            code,
            e.context(format!("the partial results are kept in {}", dir.display())),
        )
    };
    results::write(&dir.join("scenario.toml"), case.scenario.to_toml())
        .context("writing scenario.toml")
        .map_err(kept)?;
    if c.inject.panic.contains(&index) || c.inject.error.contains(&index) {
        return Err(kept(anyhow::anyhow!(
            "run {index} is an injected fault of the campaign (inject.panic / inject.error)"
        )));
    }
    let opts = RunOptions {
        out_dir: dir.clone(),
        telemetry_every,
        telemetry_format: Default::default(),
        progress: !quiet,
    };
    let outcome = runner::closed_loop(&case.scenario, &opts).map_err(kept)?;
    let summary =
        dfac::report::write(&case.scenario, &outcome, &dir, RunKind::ClosedLoop).map_err(kept)?;
    // A stop before the results are complete leaves them incomplete (as `dfac run`).
    if let Err(i) = dfac_ipc::process::check() {
        return Err(kept(anyhow::Error::new(i).context("writing the report")));
    }
    let dir = staging.commit().map_err(runtime)?;
    let m = Metrics::of(&summary);
    say(&format!(
        "dfac campaign rerun: run {index} of {} (seed {}): command hash {}\n  {} {} ({} failing cells, worst margin {:.1} dB)\n  results in {}",
        c.meta.name,
        case.scenario.run.seed,
        summary.command_hash,
        summary.requirements.name(),
        if m.table1_pass { "met" } else { "NOT met" },
        m.table1_failures,
        m.worst_margin_db,
        dir.display()
    ))?;
    if !m.table1_pass {
        return Err(Failure::new(
            dfac::exit::REQUIREMENT,
            anyhow::anyhow!("{} not met in run {index}", summary.requirements.name()),
        ));
    }
    Ok(())
}

/// Copy a flat folder (a run folder) file by file; anything but a regular file in it (a
/// symbolic link, a folder) is refused, never followed.
fn copy_folder(from: &Path, to: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(to).with_context(|| format!("creating {}", to.display()))?;
    for e in std::fs::read_dir(from).with_context(|| format!("reading {}", from.display()))? {
        let e = e?;
        if !e.file_type()?.is_file() {
            return Err(anyhow::Error::new(dfac::exit::BadInput(format!(
                "refusing {}: not a regular file (a link is never followed)",
                e.path().display()
            ))));
        }
        let bytes = std::fs::read(e.path())?;
        results::write(&to.join(e.file_name()), bytes)
            .with_context(|| format!("copying {}", e.path().display()))?;
    }
    Ok(())
}

/// Whether a shard holds run `i`'s folder: a real folder (a symbolic link there is refused,
/// never followed).
fn holds_run(d: &Path, i: u64) -> Result<bool, Failure> {
    let p = run_dir(d, i);
    match std::fs::symlink_metadata(&p) {
        Ok(m) if m.is_dir() => Ok(true),
        Ok(_) => Err(input(anyhow::anyhow!(
            "refusing {}: not a folder (a link is never followed)",
            p.display()
        ))),
        Err(_) => Ok(false),
    }
}

/// What a campaign folder claims (`campaign.json`), checked against what it holds (its
/// `campaign.toml` over its `base-scenario.toml`): name, fingerprint, runs, total, grid,
/// dispersions, retention and requirements must agree.
fn checked_state(d: &Path) -> Result<(State, String, String), Failure> {
    let st = read_state(d).map_err(runtime)?.ok_or_else(|| {
        input(anyhow::anyhow!(
            "{}: not a campaign folder (no campaign.json)",
            d.display()
        ))
    })?;
    let read = |name: &str| {
        results::read_to_string(&d.join(name))
            .with_context(|| format!("reading {}", d.join(name).display()))
            .map_err(input)
    };
    let (text, base) = (read("campaign.toml")?, read("base-scenario.toml")?);
    let c = spec::Campaign::from_folder(&d.join("campaign.toml"), &text, &base)
        .map_err(|e| input(anyhow::Error::new(e).context(format!("{}", d.display()))))?;
    let claimed = Meta {
        file: c.meta.file.clone(),
        ..st.meta.clone()
    };
    if claimed != c.meta {
        let mut what = Vec::new();
        let (a, b) = (&st.meta, &c.meta);
        if a.fingerprint != b.fingerprint {
            what.push(format!(
                "fingerprint {} (held: {})",
                a.fingerprint, b.fingerprint
            ));
        }
        if a.total != b.total {
            what.push(format!("total {} (held: {})", a.total, b.total));
        }
        if a.runs_per_cell != b.runs_per_cell {
            what.push(format!(
                "runs {} (held: {})",
                a.runs_per_cell, b.runs_per_cell
            ));
        }
        if what.is_empty() {
            what.push("name, seed, grid, dispersions, retention or requirements".into());
        }
        return Err(input(anyhow::anyhow!(
            "refusing {}: its campaign.json disagrees with its campaign.toml and \
             base-scenario.toml: {}",
            d.display(),
            what.join("; ")
        )));
    }
    if let Some([i, n]) = st.shard {
        if n == 0 || i >= n {
            return Err(input(anyhow::anyhow!(
                "refusing {}: shard {i}/{n} in its campaign.json",
                d.display()
            )));
        }
    }
    Ok((st, text, base))
}

/// `dfac campaign merge DIR... --out OUT`: every folder is checked (its claims against its
/// files, every row's digest, index and total, no links followed) and what is refused named.
fn merge(dirs: &[PathBuf], out: &Path) -> Result<(), Failure> {
    check_out(out)?;
    let _held = hold_folder(out)?;
    let mut meta: Option<Meta> = None;
    let mut all: BTreeMap<u64, Row> = BTreeMap::new();
    let mut holder: BTreeMap<u64, PathBuf> = BTreeMap::new();
    let mut texts: Option<(String, String)> = None;
    for d in dirs {
        let (st, text, base) = checked_state(d)?;
        if let Some(m) = &meta {
            if m.fingerprint != st.meta.fingerprint {
                return Err(input(anyhow::anyhow!(
                    "{}: campaign {:?} fingerprint {} differs from {}'s {}: not shards of one campaign",
                    d.display(),
                    st.meta.name,
                    st.meta.fingerprint,
                    dirs[0].display(),
                    m.fingerprint
                )));
            }
        } else {
            meta = Some(st.meta.clone());
            texts = Some((text, base));
        }
        let rows = rows::read_rows(d, &st.meta.fingerprint, st.meta.total).map_err(runtime)?;
        for (i, r) in rows {
            // A shard's folder holds its own indices only.
            if let Some([s, n]) = st.shard {
                if i % n != s {
                    return Err(input(anyhow::anyhow!(
                        "refusing {}: run {i} is not of its shard {s}/{n}",
                        rows::row_path(d, i).display()
                    )));
                }
            }
            if let Some(old) = all.get(&i) {
                if old.command_hash != r.command_hash || old.status != r.status {
                    return Err(runtime(anyhow::anyhow!(
                        "run {i}: {} and {} disagree ({:?} / {:?}): the runs are not reproducible",
                        holder[&i].display(),
                        d.display(),
                        old.command_hash,
                        r.command_hash
                    )));
                }
                continue;
            }
            if holds_run(d, i)? {
                holder.insert(i, d.clone());
            } else {
                holder.entry(i).or_insert_with(|| d.clone());
            }
            all.insert(i, r);
        }
    }
    let meta = meta.ok_or_else(|| input(anyhow::anyhow!("no campaign folder given")))?;
    let missing: Vec<u64> = (0..meta.total).filter(|i| !all.contains_key(i)).collect();
    if !missing.is_empty() {
        let first: Vec<String> = missing.iter().take(10).map(u64::to_string).collect();
        return Err(input(anyhow::anyhow!(
            "campaign {}: {} of {} runs missing from the folders given (first: {}): run or resume their shards first",
            meta.name,
            missing.len(),
            meta.total,
            first.join(", ")
        )));
    }
    let (text, base) = texts.expect("set with meta");
    let state = State {
        meta: meta.clone(),
        shard: None,
    };
    create_folder(out, &state, &text, &base)?;
    for r in all.values() {
        rows::write_row(out, &meta.fingerprint, r).map_err(runtime)?;
    }
    for i in retained(&meta, &all) {
        let d = &holder[&i];
        if holds_run(d, i)? {
            copy_folder(&run_dir(d, i), &run_dir(out, i)).map_err(runtime)?;
        }
    }
    let s = summary::write(out, &meta, &all, None).map_err(runtime)?;
    say(&format!(
        "dfac campaign merge: {} runs of {} from {} folders; {}\n  results in {}",
        all.len(),
        meta.name,
        dirs.len(),
        s.line(&meta.requirements),
        out.display()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn worst_keeps_the_k_lowest_margins() {
        let mut w = Worst::new(2);
        assert_eq!(w.offer(5.0, 0), (true, None));
        assert_eq!(w.offer(3.0, 1), (true, None));
        assert_eq!(w.offer(4.0, 2), (true, Some(0)));
        assert_eq!(w.offer(9.0, 3), (false, None));
        // Ties are broken by index.
        assert_eq!(w.offer(3.0, 0), (true, Some(2)));
        assert_eq!(w.set, vec![(3.0, 0), (3.0, 1)]);
        assert_eq!(Worst::new(0).offer(1.0, 1), (false, None));
    }

    #[test]
    fn shard_argument() {
        assert_eq!(parse_shard("1/3"), Ok([1, 3]));
        assert!(parse_shard("3/3").is_err() && parse_shard("0/0").is_err());
        assert!(parse_shard("x").is_err());
    }
}
