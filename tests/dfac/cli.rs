use super::common::temp_dir;
use std::process::Command;

fn dfac(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_dfac"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn open_loop_run_writes_results_folder() {
    let dir = temp_dir("run");
    let out = dir.join("r");
    let o = dfac(&[
        "run",
        "--open-loop",
        "--duration",
        "1200",
        "--seed",
        "3",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "scenario.toml",
        "telemetry.csv",
        "summary.json",
        "report.md",
        "fig1_drag_time.svg",
        "fig1_drag_time.csv",
        "fig1_drag_psd.svg",
        "fig1_drag_psd.csv",
        "fig2_gradiometer_linear.svg",
        "fig2_gradiometer_linear.csv",
        "fig2_gradiometer_angular.svg",
        "fig2_gradiometer_angular.csv",
        "fig4_a.svg",
        "fig4_a.csv",
        "fig5_q.svg",
        "fig5_delta_omega.svg",
        "fig5_omega_dot.svg",
        "timing.json",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["seed"], 3);
    assert_eq!(s["frames"], 12_000);
    assert_eq!(s["sim_time_s"], 1200.0);
    // 1200 s minus the 600 s transient = 6000 samples: the segment falls to 4096.
    assert_eq!(s["welch"]["nperseg"], 4096);
    assert_eq!(s["welch"]["noverlap"], 2048);
    // The F0 estimate falls to the same power of two; the F0 RMS spans all 6000 samples.
    assert_eq!(s["welch_f0"]["nperseg"], 4096);
    assert_eq!(s["welch_f0"]["segments"], 1);
    assert_eq!(s["f0_rms"]["samples"], 6000);
    assert_eq!(s["f0_rms"]["bins"], 3, "5 mHz x 600 s = 3 bins besides DC");
    assert!(s["f0_rms"]["method"]
        .as_str()
        .unwrap()
        .starts_with("brick-wall"));
    assert!(s["real_time_factor"].as_f64().unwrap() > 1.0);
    assert_eq!(s["command_hash"].as_str().unwrap().len(), 64);
    assert!(!s["table1"].as_array().unwrap().is_empty());
    // Every listed file exists.
    for f in s["files"].as_array().unwrap() {
        assert!(
            out.join(f.as_str().unwrap()).is_file(),
            "listed but missing: {f}"
        );
    }
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("timing.json")).unwrap()).unwrap();
    assert_eq!(t["counters"]["frames"], 12_000);
    let csv = std::fs::read_to_string(out.join("telemetry.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        1_201,
        "header + one row per 10 frames (the default, 1 Hz)"
    );
    // The resolved scenario reloads to the same run.
    let again = dfac(&[
        "scenario",
        "--check",
        out.join("scenario.toml").to_str().unwrap(),
    ]);
    assert!(again.status.success());
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn bad_scenario_exits_2_naming_the_key() {
    let dir = temp_dir("bad");
    let f = dir.join("bad.toml");
    std::fs::write(&f, "[plant.spacecraft]\nmass_kg = -1.0\n").unwrap();
    let o = dfac(&[
        "run",
        "--open-loop",
        "--scenario",
        f.to_str().unwrap(),
        "--out",
        dir.join("r").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("plant.spacecraft.mass_kg") && err.contains("-1"),
        "{err}"
    );
    assert!(
        !dir.join("r").exists(),
        "nothing is written for a refused scenario"
    );
    let o = dfac(&[
        "run",
        "--open-loop",
        "--scenario",
        dir.join("missing.toml").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.toml"));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn inputs_the_run_cannot_use_are_refused_up_front_with_exit_2() {
    // Each was accepted once and then panicked (exit 101) or failed late (exit 3).
    for (args, key) in [
        (&["--duration", "0.1"][..], "run.duration_s"),
        (&["--seed", "18446744073709551615"][..], "run.seed"),
        (&["--solar", "worst"][..], "extreme"),
    ] {
        let dir = temp_dir("refused");
        let mut a = vec!["run", "--quiet", "--out", dir.to_str().unwrap()];
        a.extend_from_slice(args);
        let o = dfac(&a);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(key), "{args:?}: {err}");
        std::fs::remove_dir_all(dir).ok();
    }
    // Bounds on the flags that once panicked, hung or spun unchecked.
    for (args, key) in [
        (
            &["monitor", "--run-id", "x", "--wait-s", "1e300"][..],
            "--wait-s",
        ),
        (
            &[
                "pil",
                "--wall-clock",
                "--late-plant",
                "5:18446744073709551615",
            ][..],
            "--late-plant",
        ),
        (&["pil", "--spin-us", "100000000"][..], "--spin-us"),
        (&["timing", "--frames", "0"][..], "--frames"),
        (&["timing", "--priority", "500"][..], "--priority"),
    ] {
        let o = dfac(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(key), "{args:?}: {err}");
    }
}

/// Bad input is exit 2 naming the argument, not a run-time (3) or link (4) failure: each of
/// these was 3 or 4 (or aborted allocating 8 TB), found by the second probe.
#[test]
fn bad_arguments_are_exit_2_naming_the_argument() {
    let long = "a".repeat(150);
    let five: Vec<&str> = ["ml2:1"; 5]
        .iter()
        .flat_map(|o| ["--overrun", *o])
        .collect();
    let mut fifth = vec!["timing", "--frames", "10"];
    fifth.extend(&five);
    let mut pil_fifth = vec!["pil", "--wall-clock", "--duration", "10"];
    pil_fifth.extend(&five);
    for (args, key) in [
        (
            vec!["pil", "--duration", "10", "--run-id", &long],
            "--run-id",
        ),
        (
            vec!["pil", "--duration", "10", "--run-id", "r\u{e9}sum\u{e9}"],
            "--run-id",
        ),
        (vec!["monitor", "--run-id", "a/b"], "--run-id"),
        (
            vec!["timing", "--frames", "1000000000000"],
            "--frames 1000000000000",
        ),
        (
            vec!["timing", "--frames", "10", "--overrun", "x:1"],
            "--overrun x:1",
        ),
        (fifth, "at most 4"),
        (
            vec![
                "pil",
                "--wall-clock",
                "--duration",
                "10",
                "--overrun",
                "x:1",
            ],
            "--overrun x:1",
        ),
        (pil_fifth, "at most 4"),
        (
            vec![
                "pil",
                "--wall-clock",
                "--start-delay-ms",
                "18446744073709551615",
            ],
            "--start-delay-ms",
        ),
        // One range for every --period-ms (dfac::cli::period), named with the value given.
        (
            vec!["timing", "--frames", "10", "--period-ms", "20000"],
            "--period-ms 20000: must be in [0.01, 10000] ms",
        ),
        (
            vec![
                "pil",
                "--wall-clock",
                "--duration",
                "10",
                "--period-ms",
                "0.001",
            ],
            "--period-ms 0.001: must be in [0.01, 10000] ms",
        ),
        (
            vec![
                "plant",
                "--run-id",
                "r",
                "--epoch-ns",
                "1",
                "--period-ms",
                "nan",
            ],
            "--period-ms NaN: must be in [0.01, 10000] ms",
        ),
        (
            vec![
                "pil",
                "--wall-clock",
                "--period-ms",
                "2",
                "--offset-ms",
                "2",
            ],
            "--offset-ms 2: must be >= 0 and below the period (2 ms)",
        ),
    ] {
        let t = std::time::Instant::now();
        let o = dfac(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(key), "{args:?}: {err}");
        // Refused before anything runs.
        assert!(t.elapsed() < std::time::Duration::from_secs(10), "{args:?}");
    }
    // The overruns a run can use still run: a harness task of `timing` and a DFAC task.
    let dir = temp_dir("overrun-ok");
    let o = dfac(&[
        "timing",
        "--frames",
        "20",
        "--period-ms",
        "10",
        "--overrun",
        "capture:0.1",
        "--overrun",
        "ml2:0.1@3",
        "--quiet",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_dir_all(dir).ok();
}

/// A scenario that is a device, a FIFO or a folder is refused at once (exit 2): it was read
/// until memory ran out, or blocked for ever deaf to SIGTERM.
#[test]
fn a_scenario_that_is_not_a_regular_file_is_refused_at_once() {
    let dir = temp_dir("not-regular");
    let fifo = dir.join("fifo.toml");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let fifo = fifo.to_str().unwrap().to_string();
    let folder = dir.to_str().unwrap().to_string();
    for (args, what) in [
        (vec!["run", "--scenario", "/dev/zero"], "a device"),
        (vec!["scenario", "--check", "/dev/zero"], "a device"),
        (vec!["run", "--scenario", &fifo], "a FIFO"),
        (vec!["scenario", "--check", &fifo], "a FIFO"),
        (vec!["pil", "--scenario", &fifo], "a FIFO"),
        (vec!["run", "--scenario", &folder], "a folder"),
        (vec!["replay", &fifo], "a FIFO"),
    ] {
        let t = std::time::Instant::now();
        let o = dfac(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(what) && err.contains("not a regular file"),
            "{args:?}: {err}"
        );
        assert!(t.elapsed() < std::time::Duration::from_secs(10), "{args:?}");
    }
    // A scenario too large to be one is refused without reading it all.
    let big = dir.join("big.toml");
    let f = std::fs::File::create(&big).unwrap();
    f.set_len(64 << 20).unwrap();
    let o = dfac(&["scenario", "--check", big.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("larger than"));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_full_stdout_is_reported_with_exit_3_not_a_panic() {
    // /dev/full: every write fails with ENOSPC, as a full disk would.
    let full = || {
        std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap()
    };
    let dir = temp_dir("full");
    for args in [
        vec!["scenario", "--print-default"],
        vec!["run", "--open-loop", "--duration", "10", "--quiet", "--out"],
    ] {
        let mut c = Command::new(env!("CARGO_BIN_EXE_dfac"));
        c.args(&args);
        if args[0] == "run" {
            c.arg(dir.join("r"));
        }
        let o = c.stdout(full()).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(3), "{args:?}: {err}");
        assert!(
            err.contains("writing to stdout") && !err.contains("panicked"),
            "{err}"
        );
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn print_default_is_the_embedded_file() {
    let o = dfac(&["scenario", "--print-default"]);
    assert!(o.status.success());
    assert_eq!(
        String::from_utf8(o.stdout).unwrap(),
        dfac::scenario::DEFAULT_TOML
    );
}

#[test]
fn mode_as_flown_on_the_command_line_selects_the_torquers_and_the_as_flown_table() {
    let dir = temp_dir("mode");
    let out = dir.join("r");
    let o = dfac(&[
        "run",
        "--mode",
        "as-flown",
        "--duration",
        "1200",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    // 1200 s is all transient for the attitude: the table is not met (exit 1), run complete.
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("as-flown table not met"), "{err}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["requirements"], "as-flown");
    let scn = std::fs::read_to_string(out.join("scenario.toml")).unwrap();
    assert!(scn.contains("mode = \"as-flown\""), "{scn}");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("Judged against the as-flown table"),
        "{report}"
    );
    // The torquers are commanded: some telemetry row has a non-zero dipole.
    let csv = std::fs::read_to_string(out.join("telemetry.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "mtq_y_am2").unwrap();
    assert!(csv
        .lines()
        .skip(1)
        .any(|l| l.split(',').nth(col).unwrap().parse::<f64>().unwrap() != 0.0));
    std::fs::remove_dir_all(dir).ok();
}
