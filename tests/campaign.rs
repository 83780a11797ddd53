//! Whole-campaign tests of `dfac campaign`: tiny campaigns of 600 s runs (each ~0.2 s here).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn dfac() -> Command {
    Command::new(env!("CARGO_BIN_EXE_dfac"))
}

/// A fresh scratch folder for one test.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dfac-campaign-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(dir: &Path, args: &[&str]) -> Output {
    let out = dfac().current_dir(dir).args(args).output().unwrap();
    eprintln!(
        "dfac {}: {:?}\n{}{}",
        args.join(" "),
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

const HEAD: &str = "[campaign]\nname = \"tiny\"\nseed = 11\nduration_s = 600.0\nretain_worst = 2\nretain_failing = false\n";

/// A grid of two altitudes, three runs per cell, two dispersions (one per vector component).
fn grid_campaign() -> String {
    format!(
        "{HEAD}runs = 3\n\
         [[grid]]\nkey = \"plant.orbit.altitude_km\"\nvalues = [245.0, 265.0]\n\
         [[dispersion]]\nkey = \"plant.spacecraft.mass_kg\"\ndist = \"normal\"\nsigma = 5.0\n\
         [[dispersion]]\nkey = \"plant.ita.scale_factor\"\ndist = \"uniform\"\nmin = 0.97\nmax = 1.0\n"
    )
}

/// Rows by index, without their wall times (the fields that are not reproducible; the digest
/// leaves them out too). A complete run has both, its loop's shorter than the whole run's.
fn rows(dir: &Path) -> BTreeMap<u64, serde_json::Value> {
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(dir.join("rows")).unwrap() {
        let p = e.unwrap().path();
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        let o = v.as_object_mut().unwrap();
        let whole = o.remove("wall_time_s").unwrap().as_f64().unwrap();
        if let Some(l) = o.remove("loop_wall_time_s") {
            let l = l.as_f64().unwrap();
            assert!(l > 0.0 && l < whole, "loop {l} s of a {whole} s run");
        }
        out.insert(v["index"].as_u64().unwrap(), v);
    }
    out
}

/// results.csv without its two wall-time columns (the last two).
fn csv_without_wall_time(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("results.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = head.iter().position(|c| *c == "loop_wall_time_s").unwrap();
    assert_eq!(
        &head[k..],
        ["loop_wall_time_s", "wall_time_s"],
        "the wall times are the last columns"
    );
    let strip = |l: &str| l.rsplitn(3, ',').nth(2).unwrap().to_string();
    std::iter::once(head[..k].join(","))
        .chain(lines.map(strip))
        .collect()
}

fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    v.sort();
    v
}

#[test]
fn local_run_and_three_merged_shards_agree_and_rerun_reproduces_a_hash() {
    let d = scratch("shards");
    std::fs::write(d.join("c.toml"), grid_campaign()).unwrap();
    assert!(run(
        &d,
        &["campaign", "c.toml", "--out", "local", "--jobs", "2", "--quiet"]
    )
    .status
    .success());
    for i in 0..3 {
        let shard = format!("{i}/3");
        let out = format!("shard-{i}");
        assert!(run(
            &d,
            &["campaign", "c.toml", "--shard", &shard, "--out", &out, "--jobs", "1", "--quiet"]
        )
        .status
        .success());
        // A shard holds its own indices only.
        let r = rows(&d.join(&out));
        assert_eq!(r.keys().copied().collect::<Vec<_>>(), vec![i, i + 3]);
    }
    // Two shards of three are not the campaign: refused, naming what is missing.
    let out = run(
        &d,
        &[
            "campaign", "merge", "shard-0", "shard-1", "--out", "partial",
        ],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("2 of 6 runs missing"));
    assert!(!d.join("partial").exists());
    assert!(run(
        &d,
        &["campaign", "merge", "shard-0", "shard-1", "shard-2", "--out", "merged"]
    )
    .status
    .success());
    let (local, merged) = (d.join("local"), d.join("merged"));
    let (a, b) = (rows(&local), rows(&merged));
    assert_eq!(a.len(), 6);
    assert_eq!(a, b, "per-run rows (hashes, margins, dispersed values)");
    let hashes: std::collections::BTreeSet<_> = a
        .values()
        .map(|r| r["command_hash"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(hashes.len(), 6, "every run differs");
    assert_eq!(
        std::fs::read_to_string(local.join("campaign.md")).unwrap(),
        std::fs::read_to_string(merged.join("campaign.md")).unwrap()
    );
    assert_eq!(
        csv_without_wall_time(&local),
        csv_without_wall_time(&merged)
    );
    assert_eq!(
        listing(&local.join("figures")),
        listing(&merged.join("figures"))
    );
    for f in listing(&local.join("figures")) {
        assert_eq!(
            std::fs::read(local.join("figures").join(&f)).unwrap(),
            std::fs::read(merged.join("figures").join(&f)).unwrap(),
            "{f}"
        );
    }
    assert!(listing(&local.join("figures")).contains(&"scatter_plant_orbit_altitude_km.svg".into()));
    // Retention: the 2 worst runs' folders, the same ones in both.
    assert_eq!(listing(&local.join("runs")).len(), 2);
    assert_eq!(listing(&local.join("runs")), listing(&merged.join("runs")));
    // A kept folder's timing.json has the executive's MBPTA, which a campaign runs for the
    // kept runs only: every task has a pWCET or the reason it has none, never "not run yet".
    for run_dir in listing(&local.join("runs")) {
        let t: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(local.join("runs").join(&run_dir).join("timing.json"))
                .unwrap(),
        )
        .unwrap();
        let tasks = t["tasks"].as_array().unwrap();
        assert_eq!(tasks.len(), 14);
        for task in tasks {
            assert!(
                !task["mbpta_tests"].as_array().unwrap().is_empty()
                    && task["pwcet_unavailable"] != "MBPTA not run yet",
                "{run_dir}: {task}"
            );
        }
    }
    // The Parquet table has a row per run.
    {
        use parquet::file::reader::{FileReader, SerializedFileReader};
        let f = std::fs::File::open(local.join("results.parquet")).unwrap();
        let r = SerializedFileReader::new(f).unwrap();
        assert_eq!(r.metadata().file_metadata().num_rows(), 6);
        let schema = r.metadata().file_metadata().schema_descr();
        assert!(schema
            .columns()
            .iter()
            .any(|c| c.name() == "a_x_F1_margin_db"));
        assert!(schema
            .columns()
            .iter()
            .any(|c| c.name() == "plant.spacecraft.mass_kg"));
    }
    // Rerun of one index: its full folder, the same command hash.
    let out = run(
        &d,
        &[
            "campaign",
            "rerun",
            "c.toml",
            "--index",
            "4",
            "--out",
            "rerun4",
            "--telemetry-every",
            "0",
            "--quiet",
        ],
    );
    assert!(matches!(out.status.code(), Some(0 | 1)), "{:?}", out.status);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("rerun4/summary.json")).unwrap())
            .unwrap();
    assert_eq!(s["command_hash"], a[&4]["command_hash"]);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_keys_and_values_are_refused_before_any_run() {
    let d = scratch("refused");
    for (body, key, what) in [
        (
            "[[dispersion]]\nkey = \"plant.spacecraft.colour\"\ndist = \"uniform\"\nmin = 1.0\nmax = 2.0\n",
            "plant.spacecraft",
            "colour",
        ),
        (
            "[[dispersion]]\nkey = \"plant.orbit.altitude_km\"\ndist = \"uniform\"\nmin = 100.0\nmax = 300.0\n",
            "plant.orbit.altitude_km",
            "[150, 1000]",
        ),
        (
            "[[grid]]\nkey = \"plant.atmosphere.ap\"\nvalues = [15.0, -3.0]\n",
            "plant.atmosphere.ap",
            "-3",
        ),
        (
            "[[dispersion]]\nkey = \"plant.mta.scale_factors[8]\"\ndist = \"normal\"\nsigma = 0.01\n",
            "plant.mta.scale_factors[8]",
            "out of range",
        ),
    ] {
        std::fs::write(d.join("c.toml"), format!("{HEAD}runs = 2\n{body}")).unwrap();
        let out = run(&d, &["campaign", "c.toml", "--out", "o", "--quiet"]);
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(key) && err.contains(what), "{err}");
        assert!(!d.join("o").exists(), "nothing is started");
    }
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_resumed_campaign_does_not_rerun_finished_indices() {
    let d = scratch("resume");
    std::fs::write(d.join("c.toml"), format!("{HEAD}runs = 5\n")).unwrap();
    assert!(run(
        &d,
        &[
            "campaign",
            "c.toml",
            "--out",
            "o",
            "--jobs",
            "2",
            "--max-runs",
            "2",
            "--quiet"
        ]
    )
    .status
    .success());
    let first: BTreeMap<String, Vec<u8>> = listing(&d.join("o/rows"))
        .into_iter()
        .map(|f| {
            let b = std::fs::read(d.join("o/rows").join(&f)).unwrap();
            (f, b)
        })
        .collect();
    assert_eq!(first.len(), 2);
    assert!(
        !d.join("o/campaign.md").exists(),
        "not summarised before it is complete"
    );
    let out = run(&d, &["campaign", "c.toml", "--out", "o", "--jobs", "2"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("2 of 5 runs done, 3 to run"));
    assert!(String::from_utf8_lossy(&out.stdout).contains("3 in this invocation"));
    assert_eq!(listing(&d.join("o/rows")).len(), 5);
    // The finished rows are untouched (their wall times would differ if run again).
    for (f, b) in &first {
        assert_eq!(&std::fs::read(d.join("o/rows").join(f)).unwrap(), b, "{f}");
    }
    // A changed campaign file is refused in the same folder.
    std::fs::write(d.join("c.toml"), format!("{HEAD}runs = 6\n")).unwrap();
    let out = run(&d, &["campaign", "c.toml", "--out", "o", "--quiet"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("fingerprint"));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn failing_runs_are_recorded_and_the_campaign_completes() {
    let d = scratch("faults");
    std::fs::write(
        d.join("c.toml"),
        format!("{HEAD}runs = 4\n[inject]\npanic = [1]\nerror = [2]\n")
            .replace("retain_failing = false", "retain_failing = true"),
    )
    .unwrap();
    let out = run(
        &d,
        &["campaign", "c.toml", "--out", "o", "--jobs", "2", "--quiet"],
    );
    assert!(out.status.success());
    let r = rows(&d.join("o"));
    assert_eq!(r.len(), 4);
    assert_eq!(r[&1]["status"], "panic");
    assert_eq!(r[&1]["exit_code"], 101);
    assert!(r[&1]["message"]
        .as_str()
        .unwrap()
        .contains("injected panic"));
    assert_eq!(r[&2]["status"], "error");
    assert!(r[&0]["command_hash"].is_string() && r[&3]["command_hash"].is_string());
    let md = std::fs::read_to_string(d.join("o/campaign.md")).unwrap();
    assert!(
        md.contains("Runs that did not complete") && md.contains("injected error"),
        "{md}"
    );
    // Failing runs keep a folder: the error's with its scenario and message.
    assert!(d.join("o/runs/0000002/error.txt").is_file());
    assert!(d.join("o/runs/0000002/scenario.toml").is_file());
    let csv = std::fs::read_to_string(d.join("o/results.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_stopped_campaign_keeps_its_finished_runs_and_resumes() {
    let d = scratch("sigint");
    std::fs::write(d.join("c.toml"), format!("{HEAD}runs = 40\n")).unwrap();
    let child = dfac()
        .current_dir(&d)
        .args(["campaign", "c.toml", "--out", "o", "--jobs", "1", "--quiet"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while t0.elapsed() < std::time::Duration::from_secs(60) {
        if std::fs::read_dir(d.join("o/rows")).is_ok_and(|e| e.count() >= 2) {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    dfac_ipc::process::send_signal(child.id(), libc::SIGINT).unwrap();
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let done = listing(&d.join("o/rows")).len();
    assert!((2..40).contains(&done), "{done}");
    let out = run(
        &d,
        &["campaign", "c.toml", "--out", "o", "--jobs", "2", "--quiet"],
    );
    assert!(out.status.success());
    assert_eq!(listing(&d.join("o/rows")).len(), 40);
    let _ = std::fs::remove_dir_all(&d);
}

/// What a shard folder claims is checked by `merge` against what it holds: an edited row, a
/// row copied to an index that never ran or beyond the total, an edited total, a symbolic link
/// as a run folder, a file as `--out` are refused (exit 2) naming the file, before anything is
/// written.
#[test]
fn merge_checks_every_row_and_total_and_follows_no_link() {
    let d = scratch("tamper");
    std::fs::write(
        d.join("c.toml"),
        format!("{HEAD}runs = 4\n").replace("retain_worst = 2", "retain_worst = 4"),
    )
    .unwrap();
    for i in 0..2 {
        let (shard, out) = (format!("{i}/2"), format!("s{i}"));
        let args = [
            "campaign", "c.toml", "--shard", &shard, "--out", &out, "--quiet",
        ];
        assert!(run(&d, &args).status.success());
    }
    // Untouched, the shards merge.
    assert!(run(&d, &["campaign", "merge", "s0", "s1", "--out", "m"])
        .status
        .success());
    let refused = |name: &str, what: &str, tamper: &dyn Fn(&Path)| {
        let t = d.join(name);
        let _ = std::fs::remove_dir_all(&t);
        assert!(Command::new("cp")
            .args(["-a", "s0"])
            .arg(&t)
            .current_dir(&d)
            .status()
            .unwrap()
            .success());
        tamper(&t);
        let out = run(
            &d,
            &["campaign", "merge", name, "s1", "--out", "merged-bad"],
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(what), "{name}: {err}");
        assert!(
            !d.join("merged-bad").exists(),
            "{name}: something was written"
        );
    };
    let edit = |p: &Path, f: &dyn Fn(&mut serde_json::Value)| {
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
        f(&mut v);
        std::fs::write(p, serde_json::to_string(&v).unwrap()).unwrap();
    };
    refused("fail-to-pass", "0000000.json", &|t| {
        edit(&t.join("rows/0000000.json"), &|v| {
            v["status"] = "pass".into();
            v["metrics"]["table1_pass"] = true.into();
            v["exit_code"] = 0.into();
        })
    });
    refused("copied", "0000006.json", &|t| {
        // Run 0's row given as run 6's (beyond the total of 4 too) and as run 2's, edited
        // to say so.
        let text = std::fs::read_to_string(t.join("rows/0000000.json")).unwrap();
        std::fs::write(t.join("rows/0000006.json"), text).unwrap();
    });
    refused("renumbered", "0000002.json", &|t| {
        std::fs::rename(t.join("rows/0000002.json"), t.join("rows/gone")).unwrap();
        std::fs::copy(t.join("rows/0000000.json"), t.join("rows/0000002.json")).unwrap();
        edit(&t.join("rows/0000002.json"), &|v| v["index"] = 2.into());
    });
    refused("beyond", "beyond the campaign's 4 runs", &|t| {
        std::fs::copy(t.join("rows/0000000.json"), t.join("rows/0000008.json")).unwrap();
        edit(&t.join("rows/0000008.json"), &|v| v["index"] = 8.into());
    });
    refused("total", "total 2 (held: 4)", &|t| {
        edit(&t.join("campaign.json"), &|v| v["meta"]["total"] = 2.into());
    });
    refused("fifo-row", "a FIFO, not a regular file", &|t| {
        assert!(Command::new("mkfifo")
            .arg(t.join("rows/0000004.json"))
            .status()
            .unwrap()
            .success());
    });
    refused("linked", "not a folder (a link is never followed)", &|t| {
        let r = t.join("runs/0000000");
        let _ = std::fs::remove_dir_all(&r);
        std::os::unix::fs::symlink("/etc", &r).unwrap();
    });
    // A file as --out.
    std::fs::write(d.join("a-file"), "x").unwrap();
    let out = run(&d, &["campaign", "merge", "s0", "s1", "--out", "a-file"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--out a-file"));
    assert_eq!(std::fs::read_to_string(d.join("a-file")).unwrap(), "x");
    // A resume checks its rows the same way.
    edit(&d.join("s0/rows/0000002.json"), &|v| v["seed"] = 1.into());
    let out = run(
        &d,
        &[
            "campaign", "c.toml", "--shard", "0/2", "--out", "s0", "--quiet",
        ],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("0000002.json"));
    let _ = std::fs::remove_dir_all(&d);
}

/// Inputs that are not what they should be are bad input (exit 2), naming the argument:
/// a folder or a FIFO as the campaign file or its base scenario, a missing base scenario, a
/// file as `--out`; a FIFO or a device is refused before anything is read (it never blocks).
#[test]
fn unusable_campaign_inputs_are_bad_input() {
    let d = scratch("inputs");
    std::fs::create_dir_all(d.join("a-dir")).unwrap();
    assert!(Command::new("mkfifo")
        .arg(d.join("a-fifo"))
        .status()
        .unwrap()
        .success());
    std::fs::write(d.join("a-file"), "x").unwrap();
    std::fs::write(d.join("c.toml"), format!("{HEAD}runs = 1\n")).unwrap();
    for (base, what) in [
        ("missing.toml", "missing.toml"),
        ("a-dir", "a folder, not a regular file"),
        ("a-fifo", "a FIFO, not a regular file"),
        ("/dev/zero", "a device, not a regular file"),
    ] {
        std::fs::write(
            d.join("b.toml"),
            format!("{HEAD}runs = 1\nscenario = \"{base}\"\n"),
        )
        .unwrap();
        let t = std::time::Instant::now();
        let out = run(&d, &["campaign", "b.toml", "--out", "o", "--quiet"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{base}: {err}");
        assert!(err.contains(what), "{base}: {err}");
        assert!(t.elapsed() < std::time::Duration::from_secs(20), "{base}");
    }
    for (file, what) in [
        ("a-dir", "a folder, not a regular file"),
        ("a-fifo", "a FIFO, not a regular file"),
        ("/dev/zero", "a device, not a regular file"),
    ] {
        let out = run(&d, &["campaign", file, "--out", "o", "--quiet"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{file}: {err}");
        assert!(err.contains(what), "{file}: {err}");
    }
    let out = run(&d, &["campaign", "c.toml", "--out", "a-file", "--quiet"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--out a-file"), "{err}");
    assert!(!d.join("o").exists());
    let _ = std::fs::remove_dir_all(&d);
}

/// `campaign slurm` quotes every value it puts into the generated shell scripts, and refuses
/// what it cannot quote (an `#SBATCH` value that is not plain): running `submit.sh` (with a
/// stand-in `sbatch` that records its arguments) and `array.sbatch` for one task executes
/// nothing from `--out`, and the shard lands at the literal path.
#[test]
fn slurm_scripts_quote_every_value() {
    let d = scratch("slurm");
    std::fs::write(d.join("c.toml"), format!("{HEAD}runs = 2\n")).unwrap();
    let out = "x$(touch pwned1)`touch pwned2` 'q'\ny; touch pwned3";
    let r = run(
        &d,
        &["campaign", "slurm", "c.toml", "--array", "2", "--out", out],
    );
    assert!(r.status.success());
    let scripts = d.join(out).join("slurm");
    // A stand-in sbatch: records each argument on a line of its own, prints a job id.
    let bin = d.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    std::fs::write(
        bin.join("sbatch"),
        "#!/bin/sh\nfor a in \"$@\"; do printf '%s\\n---\\n' \"$a\" >> \"$SBATCH_LOG\"; done\necho 42\n",
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt as _;
    std::fs::set_permissions(bin.join("sbatch"), std::fs::Permissions::from_mode(0o755)).unwrap();
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap());
    let s = Command::new("bash")
        .arg(scripts.join("submit.sh"))
        .current_dir(&d)
        .env("PATH", &path)
        .env("SBATCH_LOG", d.join("sbatch.log"))
        .output()
        .unwrap();
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    let log = std::fs::read_to_string(d.join("sbatch.log")).unwrap();
    let abs = d.join(out).display().to_string();
    assert!(
        log.contains(&format!("--output={abs}/logs/shard-%a.out\n---")),
        "{log}"
    );
    assert!(String::from_utf8_lossy(&s.stdout).contains(&format!("results in {abs}/merged")));
    // One array task, as Slurm would run it.
    let a = Command::new("bash")
        .arg(scripts.join("array.sbatch"))
        .current_dir(&d)
        .env("SLURM_ARRAY_TASK_ID", "1")
        .output()
        .unwrap();
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
    assert!(d.join(out).join("shard-1").join("rows").is_dir());
    for p in ["pwned1", "pwned2", "pwned3"] {
        assert!(!d.join(p).exists(), "{p}: a value of --out was executed");
    }
    // #SBATCH values cannot be quoted: anything but plain characters is refused.
    for (flag, v) in [
        ("--time", "1:00 $(touch pwned4)"),
        ("--partition", "debug\n#SBATCH --wrap=x"),
        ("--account", "a'b"),
    ] {
        let r = run(
            &d,
            &[
                "campaign", "slurm", "c.toml", "--array", "2", "--out", "o2", flag, v,
            ],
        );
        assert_eq!(r.status.code(), Some(2), "{flag} {v:?}");
        assert!(String::from_utf8_lossy(&r.stderr).contains(flag));
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// Two `dfac campaign` on one folder: the second is refused at the start (exit 2), naming the
/// holder; the first goes on undisturbed. Once the first has ended the folder is free.
#[test]
fn a_campaign_folder_in_use_is_refused_naming_its_holder() {
    let d = scratch("locked");
    std::fs::write(d.join("c.toml"), format!("{HEAD}runs = 12\n")).unwrap();
    let first = dfac()
        .current_dir(&d)
        .args(["campaign", "c.toml", "--out", "o", "--jobs", "1", "--quiet"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while !d.join("o/campaign.json").exists() {
        assert!(t0.elapsed() < std::time::Duration::from_secs(60));
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    for args in [
        &["campaign", "c.toml", "--out", "o", "--quiet"][..],
        &["campaign", "merge", "elsewhere", "--out", "o"][..],
    ] {
        let second = run(&d, args);
        let err = String::from_utf8_lossy(&second.stderr);
        assert_eq!(second.status.code(), Some(2), "{err}");
        assert!(
            err.contains("in use by another dfac campaign")
                && err.contains(&format!("pid {}", first.id())),
            "{err}"
        );
    }
    let out = first.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(listing(&d.join("o/rows")).len(), 12);
    // Free again: a resume finds everything done.
    assert!(run(&d, &["campaign", "c.toml", "--out", "o", "--quiet"])
        .status
        .success());
    let _ = std::fs::remove_dir_all(&d);
}

/// A campaign of 10^7 runs (the most accepted) starts at once: its values are checked per
/// distinct value and its normal draws in one pass, not by building 10^7 scenarios (53 min);
/// `--max-runs 1` runs one, and SIGINT during the checks stops it at once (exit 130).
#[test]
fn a_huge_campaign_starts_at_once_and_stops_on_request() {
    let d = scratch("huge");
    std::fs::write(
        d.join("c.toml"),
        format!(
            "{HEAD}runs = 10000000\n[[dispersion]]\nkey = \"plant.ita.scale_factor\"\ndist = \"normal\"\nmean = 0.99\nsigma = 0.01\n"
        ),
    )
    .unwrap();
    let t0 = std::time::Instant::now();
    let out = run(
        &d,
        &[
            "campaign",
            "c.toml",
            "--out",
            "o",
            "--max-runs",
            "1",
            "--quiet",
        ],
    );
    assert!(out.status.success());
    assert_eq!(listing(&d.join("o/rows")).len(), 1);
    // Seconds here (the draws of 10^7 runs, 10^4 scenarios, one 600 s run); a loaded CI
    // machine gets ten times that.
    assert!(
        t0.elapsed() < std::time::Duration::from_secs(180),
        "{:?}",
        t0.elapsed()
    );
    let child = dfac()
        .current_dir(&d)
        .args(["campaign", "c.toml", "--out", "p", "--quiet"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Well after the handlers are installed (the first thing it does), well before the
    // checks end (seconds).
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let t1 = std::time::Instant::now();
    dfac_ipc::process::send_signal(child.id(), libc::SIGINT).unwrap();
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        t1.elapsed() < std::time::Duration::from_secs(20),
        "{:?}",
        t1.elapsed()
    );
    let _ = std::fs::remove_dir_all(&d);
}
