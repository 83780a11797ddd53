//! `dfac wcet`: instructions per DFAC task on its nominal and worst inputs, counted by
//! callgrind (deterministic for one build, unlike time), checked against committed budgets.
//!
//! The command records a closed-loop run of the default scenario (natively: the plant does not
//! run under valgrind), then runs `dfac wcet-probe` on it under `valgrind --tool=callgrind
//! --zero-before=*::dfac_probe --dump-after=*::dfac_probe`: the probe runs each case
//! ([`cases`]: one release of one task on a copy of its state and inputs) inside
//! [`probe::dfac_probe`], so each dump holds one release's instructions. Per task it reports
//! the largest count over the nominal window, the largest over its worst inputs, and the
//! largest over the random search, which must not exceed the worst (else the documented worst
//! input is not the worst, and the command says which candidate beat it). With `--budgets
//! FILE` every count is checked against its budget; `--bless FILE` writes the counts with 20 %
//! headroom as the new budgets.

pub mod cases;
pub mod probe;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{anyhow, bail, Context};
use serde::{Deserialize, Serialize};

use cases::{Kind, RECORD_FRAMES};

/// Headroom of the budgets `--bless` writes over the measured counts.
pub const HEADROOM: f64 = 0.20;

/// `dfac wcet` arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct WcetArgs {
    /// Check every count against this budget file (exit 1 when one is exceeded).
    #[arg(long, value_name = "FILE")]
    pub budgets: Option<PathBuf>,
    /// Write the counts as a budget file (each count plus 20 %).
    #[arg(long, value_name = "FILE")]
    pub bless: Option<PathBuf>,
    /// Random candidates per data-dependent task in the search for a worse input.
    #[arg(long, value_name = "N", default_value_t = 100)]
    pub search: usize,
    /// Results folder (default: `runs/wcet-<UTC time>`).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// One task's counts.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct TaskCount {
    /// Largest count over the nominal window.
    pub nominal: u64,
    /// Largest count over the worst inputs.
    pub worst: u64,
    /// Which worst input gave it.
    pub worst_input: String,
    /// Candidates of the search.
    pub searched: usize,
    /// Largest count of the search.
    pub search_max: u64,
    /// Which candidate gave it.
    pub search_input: String,
}

/// What `instructions.json` holds.
#[derive(Clone, Debug, Serialize)]
pub struct Counts {
    /// The build: `release`, or `debug assertions` (the test profile).
    pub build: String,
    /// valgrind's version.
    pub valgrind: String,
    /// Per task (name, `@as_flown` for the as-flown variants).
    pub tasks: BTreeMap<String, TaskCount>,
    /// The 10 Hz chain's sum (MTA design), nominal and worst.
    pub chain_sum: (u64, u64),
    /// The chain plus the correction (a frame with a correction release), nominal and worst.
    pub frame_sum: (u64, u64),
}

/// One budget row.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Budget {
    /// Measured nominal count when blessed.
    pub nominal: u64,
    /// Measured worst count when blessed.
    pub worst: u64,
    /// Nominal budget.
    pub nominal_budget: u64,
    /// Worst budget.
    pub worst_budget: u64,
}

/// The budget file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Budgets {
    /// How the counts were measured.
    pub measured_with: String,
    /// Per task.
    pub tasks: BTreeMap<String, Budget>,
}

/// The build this binary is.
pub fn build() -> &'static str {
    if cfg!(debug_assertions) {
        "debug assertions (the test profile, opt-level 3)"
    } else {
        "release"
    }
}

/// valgrind's version, or `None` when it is not on the PATH.
pub fn valgrind_version() -> Option<String> {
    let o = Command::new("valgrind").arg("--version").output().ok()?;
    o.status
        .success()
        .then(|| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

/// `runs/wcet-<UTC yyyymmddThhmmss>`.
pub fn default_out_dir() -> PathBuf {
    Path::new("runs").join(format!("wcet-{}", crate::results::utc_stamp()))
}

/// One manifest row: task, kind, label.
type Row = (String, Kind, String);

/// The instruction count of one callgrind dump (its `summary:` or `totals:` line).
fn dump_total(path: &Path) -> anyhow::Result<u64> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    text.lines()
        .find_map(|l| {
            l.strip_prefix("summary:")
                .or_else(|| l.strip_prefix("totals:"))
        })
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .ok_or_else(|| anyhow!("{}: no summary line", path.display()))
}

/// Counts every case under callgrind; returns (manifest rows, counts) in case order.
fn measure(out: &Path, search: usize) -> anyhow::Result<(Vec<Row>, Vec<u64>)> {
    let (frames, _) = cases::record(RECORD_FRAMES)?;
    let sensors = out.join("sensors.bin");
    probe::write_frames(&sensors, &frames)?;
    let dumps = out.join("callgrind");
    std::fs::create_dir_all(&dumps).with_context(|| format!("creating {}", dumps.display()))?;
    let exe = std::env::current_exe().context("finding this executable")?;
    let o = Command::new("valgrind")
        .arg("--tool=callgrind")
        .arg(format!(
            "--callgrind-out-file={}",
            dumps.join("cg.out").display()
        ))
        .args([
            "--zero-before=*::dfac_probe",
            "--dump-after=*::dfac_probe",
            "--dump-instr=no",
            "--dump-line=no",
        ])
        .arg(&exe)
        .arg("wcet-probe")
        .arg("--sensors")
        .arg(&sensors)
        .arg("--search")
        .arg(search.to_string())
        .output()
        .context("running valgrind")?;
    if !o.status.success() {
        bail!(
            "valgrind {} wcet-probe failed ({}): {}",
            exe.display(),
            o.status,
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let manifest: Vec<Row> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.splitn(4, '\t').collect();
            let kind = match f.get(2) {
                Some(&"nominal") => Kind::Nominal,
                Some(&"worst") => Kind::Worst,
                _ => Kind::Search,
            };
            (
                f.get(1).unwrap_or(&"").to_string(),
                kind,
                f.get(3).unwrap_or(&"").to_string(),
            )
        })
        .collect();
    // Dump i + 1 is case i (callgrind numbers its dumps from 1; the last is the exit's).
    let counts = (0..manifest.len())
        .map(|i| dump_total(&dumps.join(format!("cg.out.{}", i + 1))))
        .collect::<anyhow::Result<Vec<u64>>>()?;
    let _ = std::fs::remove_dir_all(&dumps);
    let _ = std::fs::remove_file(&sensors);
    Ok((manifest, counts))
}

/// Per task: the nominal, worst and search maxima.
fn aggregate(manifest: &[Row], counts: &[u64]) -> BTreeMap<String, TaskCount> {
    let mut tasks: BTreeMap<String, TaskCount> = BTreeMap::new();
    for ((task, kind, label), &n) in manifest.iter().zip(counts) {
        let t = tasks.entry(task.clone()).or_default();
        match kind {
            Kind::Nominal => t.nominal = t.nominal.max(n),
            Kind::Worst => {
                if n > t.worst {
                    t.worst = n;
                    t.worst_input = label.clone();
                }
            }
            Kind::Search => {
                t.searched += 1;
                if n > t.search_max {
                    t.search_max = n;
                    t.search_input = label.clone();
                }
            }
        }
    }
    tasks
}

/// Checks `counts` against `budgets`: one line per violation.
pub fn violations(counts: &BTreeMap<String, TaskCount>, budgets: &Budgets) -> Vec<String> {
    let mut v = Vec::new();
    for (name, b) in &budgets.tasks {
        let Some(c) = counts.get(name) else {
            v.push(format!("task {name}: in the budgets but not measured"));
            continue;
        };
        if c.nominal > b.nominal_budget {
            v.push(format!(
                "task {name}: nominal input {} instructions, over its budget of {} (blessed at {})",
                c.nominal, b.nominal_budget, b.nominal
            ));
        }
        if c.worst > b.worst_budget {
            v.push(format!(
                "task {name}: worst input {} instructions, over its budget of {} (blessed at {})",
                c.worst, b.worst_budget, b.worst
            ));
        }
    }
    for name in counts.keys().filter(|n| !budgets.tasks.contains_key(*n)) {
        v.push(format!("task {name}: measured but has no budget"));
    }
    v
}

/// The search must not beat the documented worst input.
pub fn search_beats_worst(counts: &BTreeMap<String, TaskCount>) -> Vec<String> {
    counts
        .iter()
        .filter(|(_, c)| c.searched > 0 && c.search_max > c.worst)
        .map(|(n, c)| {
            format!(
                "task {n}: the search found {} instructions ({}) above the worst input's {} ({})",
                c.search_max, c.search_input, c.worst, c.worst_input
            )
        })
        .collect()
}

/// The table for people.
fn markdown(c: &Counts) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Instructions per release (callgrind, {}; {})\n",
        c.build, c.valgrind
    );
    s.push_str("| task | nominal | worst | worst / nominal | worst input | search: candidates, max |\n|---|---|---|---|---|---|\n");
    for (name, t) in &c.tasks {
        let _ = writeln!(
            s,
            "| {name} | {} | {} | {:.2} | {} | {} |",
            t.nominal,
            t.worst,
            t.worst as f64 / t.nominal.max(1) as f64,
            t.worst_input,
            if t.searched > 0 {
                format!("{}, {}", t.searched, t.search_max)
            } else {
                "- (no data-dependent branch)".into()
            }
        );
    }
    let _ = writeln!(
        s,
        "| 10 Hz chain (13 tasks, MTA design) | {} | {} | {:.2} | each task's worst | |",
        c.chain_sum.0,
        c.chain_sum.1,
        c.chain_sum.1 as f64 / c.chain_sum.0.max(1) as f64
    );
    let _ = writeln!(
        s,
        "| frame with a correction release | {} | {} | {:.2} | | |",
        c.frame_sum.0,
        c.frame_sum.1,
        c.frame_sum.1 as f64 / c.frame_sum.0.max(1) as f64
    );
    s
}

/// `dfac wcet`; `Ok(false)` when a budget is exceeded or the search beat a worst input.
pub fn run(args: &WcetArgs) -> anyhow::Result<bool> {
    let Some(valgrind) = valgrind_version() else {
        bail!("valgrind not found (Debian: apt-get install valgrind): no instruction counts");
    };
    let out = args.out.clone().unwrap_or_else(default_out_dir);
    std::fs::create_dir_all(&out)
        .with_context(|| format!("creating results folder {}", out.display()))?;
    let (manifest, counts) = measure(&out, args.search)?;
    let tasks = aggregate(&manifest, &counts);
    let chain: Vec<&str> = cases::task_names()[..13].to_vec();
    let sum = |f: &dyn Fn(&TaskCount) -> u64, names: &[&str]| -> u64 {
        names.iter().filter_map(|n| tasks.get(*n)).map(f).sum()
    };
    let chain_sum = (sum(&|t| t.nominal, &chain), sum(&|t| t.worst, &chain));
    let corr = tasks
        .get(dfac_tasks::dfac::names::ML3_CORRECTION)
        .cloned()
        .unwrap_or_default();
    let c = Counts {
        build: build().into(),
        valgrind,
        frame_sum: (chain_sum.0 + corr.nominal, chain_sum.1 + corr.worst),
        chain_sum,
        tasks,
    };
    let json = serde_json::to_string_pretty(&c).context("serialising instructions.json")?;
    crate::results::write(&out.join("instructions.json"), json + "\n")
        .context("writing instructions.json")?;
    let md = markdown(&c);
    crate::results::write(&out.join("instructions.md"), &md).context("writing instructions.md")?;
    print!("{md}");
    let mut bad = search_beats_worst(&c.tasks);
    if let Some(p) = &args.budgets {
        let text =
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        let b: Budgets =
            toml::from_str(&text).with_context(|| format!("parsing {}", p.display()))?;
        if !b.measured_with.contains(build()) {
            eprintln!(
                "dfac wcet: warning: {} was measured with {}, this is {}",
                p.display(),
                b.measured_with,
                build()
            );
        }
        bad.extend(violations(&c.tasks, &b));
    }
    if let Some(p) = &args.bless {
        let up = |n: u64| (n as f64 * (1.0 + HEADROOM)).ceil() as u64;
        let b = Budgets {
            measured_with: format!("{}, {}", build(), c.valgrind),
            tasks: c
                .tasks
                .iter()
                .map(|(n, t)| {
                    (
                        n.clone(),
                        Budget {
                            nominal: t.nominal,
                            worst: t.worst,
                            nominal_budget: up(t.nominal),
                            worst_budget: up(t.worst),
                        },
                    )
                })
                .collect(),
        };
        let text = format!(
            "# Instruction budgets of the DFAC's tasks (callgrind; a count plus {:.0} % headroom), \
             checked by tests/dfac/instructions.rs.\n# Written by `dfac wcet --bless FILE`; \
             re-bless only with the reason in the commit message.\n{}",
            HEADROOM * 100.0,
            toml::to_string(&b).context("serialising the budgets")?
        );
        crate::results::write(p, text).with_context(|| format!("writing {}", p.display()))?;
        println!("budgets written to {}", p.display());
    }
    for line in &bad {
        println!("FAIL: {line}");
    }
    println!("results in {}", out.display());
    Ok(bad.is_empty())
}
