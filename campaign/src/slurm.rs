//! `dfac campaign slurm FILE --array N`: the campaign as a Slurm job array of N shards
//! (`--shard $SLURM_ARRAY_TASK_ID/N`, each into its own folder, resumable when requeued) and
//! a merge job that starts when every array task has succeeded (`afterok`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;

use super::{input, runtime, say, spec, Failure};

/// `dfac campaign slurm`.
#[derive(clap::Args, Debug)]
pub struct SlurmArgs {
    /// The campaign file.
    pub file: PathBuf,
    /// Shards: array tasks 0..N-1.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub array: u64,
    /// Slurm partition.
    #[arg(long, value_name = "P")]
    pub partition: Option<String>,
    /// Time limit of one array task (Slurm's format, e.g. 02:00:00).
    #[arg(long, value_name = "T")]
    pub time: Option<String>,
    /// CPUs per array task (its worker threads).
    #[arg(long, value_name = "C", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=4096))]
    pub cpus_per_task: u32,
    /// Slurm account.
    #[arg(long, value_name = "A")]
    pub account: Option<String>,
    /// Folder of the shards, the merged result and the scripts (default:
    /// runs/campaign-NAME-slurm); must be on a file system every node sees.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// Shell single-quoting: every value a generated script passes to a command (any text but
/// NUL, which no argument can hold, newlines included).
fn q(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Whether `v` can go into an `#SBATCH` line as it is: sbatch reads those lines itself, with
/// its own word splitting and no shell quoting, so only plain characters are safe there.
fn plain(v: &str) -> bool {
    !v.is_empty()
        && v.chars()
            .all(|c| c.is_ascii_alphanumeric() || "._:,+=@/-%".contains(c))
}

fn absolute(p: &Path) -> std::io::Result<PathBuf> {
    if p.is_absolute() {
        Ok(p.to_path_buf())
    } else {
        Ok(std::env::current_dir()?.join(p))
    }
}

/// A Slurm option value for an `#SBATCH` line: plain characters only (letters, digits and
/// `._:,+=@/-%`), anything else refused (exit 2) rather than written where it cannot be quoted.
fn option(name: &str, v: &str) -> Result<String, Failure> {
    if !plain(v) {
        return Err(input(anyhow::anyhow!(
            "--{name} {v:?}: must be a plain Slurm value (letters, digits and ._:,+=@/-% only; \
             it goes into an #SBATCH line, which cannot be quoted)"
        )));
    }
    Ok(v.to_string())
}

/// Write `array.sbatch`, `merge.sbatch` and `submit.sh` into `<out>/slurm/`.
pub fn write(a: &SlurmArgs) -> Result<(), Failure> {
    let c = spec::load_file(&a.file, true).map_err(input)?;
    let n = a.array;
    if n > c.meta.total {
        return Err(input(anyhow::anyhow!(
            "--array {n}: more shards than the campaign's {} runs",
            c.meta.total
        )));
    }
    let io = |e: std::io::Error| runtime(anyhow::Error::new(e).context("resolving paths"));
    let file = absolute(&a.file).map_err(io)?;
    let out = absolute(
        &a.out
            .clone()
            .unwrap_or_else(|| Path::new("runs").join(format!("campaign-{}-slurm", c.meta.name))),
    )
    .map_err(io)?;
    let exe = std::env::current_exe()
        .context("locating the dfac executable")
        .map_err(runtime)?;
    let scripts = out.join("slurm");
    std::fs::create_dir_all(out.join("logs"))
        .and_then(|()| std::fs::create_dir_all(&scripts))
        .with_context(|| format!("creating {}", scripts.display()))
        .map_err(runtime)?;
    let name = &c.meta.name;
    let mut common = String::new();
    if let Some(p) = &a.partition {
        let _ = writeln!(common, "#SBATCH --partition={}", option("partition", p)?);
    }
    if let Some(acc) = &a.account {
        let _ = writeln!(common, "#SBATCH --account={}", option("account", acc)?);
    }
    let (exe_s, file_s, out_s) = (
        exe.display().to_string(),
        file.display().to_string(),
        out.display().to_string(),
    );
    let mut array = String::new();
    let _ = writeln!(array, "#!/bin/bash");
    let _ = writeln!(array, "# dfac campaign {name}: shard $SLURM_ARRAY_TASK_ID of {n} (written by `dfac campaign slurm`).");
    let _ = writeln!(array, "#SBATCH --job-name=dfac-{name}");
    let _ = writeln!(array, "#SBATCH --array=0-{}", n - 1);
    let _ = writeln!(array, "#SBATCH --cpus-per-task={}", a.cpus_per_task);
    let _ = writeln!(array, "#SBATCH --requeue");
    if let Some(t) = &a.time {
        let _ = writeln!(array, "#SBATCH --time={}", option("time", t)?);
    }
    // The log paths hold --out, which may be any path: given quoted on sbatch's command line
    // by submit.sh, and also here when plain (for an sbatch by hand).
    let array_log = format!("{out_s}/logs/shard-%a.out");
    let merge_log = format!("{out_s}/logs/merge.out");
    if plain(&array_log) {
        let _ = writeln!(array, "#SBATCH --output={array_log}");
    }
    array.push_str(&common);
    let _ = writeln!(array, "set -euo pipefail");
    let _ = writeln!(
        array,
        "# A requeued or resubmitted task resumes its shard's folder; finished runs are not run again."
    );
    let _ = writeln!(
        array,
        "exec {} campaign {} --shard \"$SLURM_ARRAY_TASK_ID/{n}\" --out {}\"$SLURM_ARRAY_TASK_ID\" --jobs \"${{SLURM_CPUS_PER_TASK:-1}}\" --quiet",
        q(&exe_s),
        q(&file_s),
        q(&format!("{out_s}/shard-"))
    );
    let mut merge = String::new();
    let _ = writeln!(merge, "#!/bin/bash");
    let _ = writeln!(
        merge,
        "# dfac campaign {name}: merge the {n} shards (after all of them succeeded)."
    );
    let _ = writeln!(merge, "#SBATCH --job-name=dfac-{name}-merge");
    let _ = writeln!(merge, "#SBATCH --cpus-per-task=1");
    if plain(&merge_log) {
        let _ = writeln!(merge, "#SBATCH --output={merge_log}");
    }
    merge.push_str(&common);
    let _ = writeln!(merge, "set -euo pipefail");
    let shards: Vec<String> = (0..n).map(|i| q(&format!("{out_s}/shard-{i}"))).collect();
    let _ = writeln!(
        merge,
        "exec {} campaign merge {} --out {}",
        q(&exe_s),
        shards.join(" "),
        q(&format!("{out_s}/merged"))
    );
    let mut submit = String::new();
    let _ = writeln!(submit, "#!/bin/bash");
    let _ = writeln!(
        submit,
        "# Submit the array and the merge job that depends on it."
    );
    let _ = writeln!(submit, "set -euo pipefail");
    let _ = writeln!(
        submit,
        "array=$(sbatch --parsable --output={} {})",
        q(&array_log),
        q(&scripts.join("array.sbatch").display().to_string())
    );
    let _ = writeln!(
        submit,
        "merge=$(sbatch --parsable --output={} --kill-on-invalid-dep=yes --dependency=afterok:\"${{array%%;*}}\" {})",
        q(&merge_log),
        q(&scripts.join("merge.sbatch").display().to_string())
    );
    let _ = writeln!(
        submit,
        "printf '%s\\n' \"dfac campaign {name}: array job $array, merge job $merge; results in \"{}",
        q(&format!("{out_s}/merged"))
    );
    for (f, text) in [
        ("array.sbatch", &array),
        ("merge.sbatch", &merge),
        ("submit.sh", &submit),
    ] {
        let p = scripts.join(f);
        dfac::results::write(&p, text)
            .with_context(|| format!("writing {}", p.display()))
            .map_err(runtime)?;
        use std::os::unix::fs::PermissionsExt as _;
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755))
            .with_context(|| format!("chmod {}", p.display()))
            .map_err(runtime)?;
    }
    say(&format!(
        "dfac campaign slurm: {name}: {} runs in {n} array tasks of {} CPUs\n  scripts in {}\n  submit with: {}",
        c.meta.total,
        a.cpus_per_task,
        scripts.display(),
        scripts.join("submit.sh").display()
    ))
}
