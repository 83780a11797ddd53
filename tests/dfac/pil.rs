use super::common::temp_dir;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn dfac() -> Command {
    Command::new(env!("CARGO_BIN_EXE_dfac"))
}

fn hash(dir: &std::path::Path) -> String {
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    s["command_hash"].as_str().unwrap().to_string()
}

#[test]
fn lockstep_pil_is_bit_identical_to_the_in_process_run_even_two_at_once() {
    let dir = temp_dir("pil");
    // Two PIL pairs at once (different seeds) and the in-process reference of each.
    let start = |seed: &str, name: &str| {
        dfac()
            .args([
                "pil",
                "--duration",
                "300",
                "--seed",
                seed,
                "--quiet",
                "--out",
            ])
            .arg(dir.join(name))
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let a = start("5", "pil-a");
    let b = start("6", "pil-b");
    for (seed, name) in [("5", "run-a"), ("6", "run-b")] {
        let o = dfac()
            .args([
                "run",
                "--duration",
                "300",
                "--seed",
                seed,
                "--quiet",
                "--telemetry-every",
                "0",
                "--out",
            ])
            .arg(dir.join(name))
            .output()
            .unwrap();
        // 300 s is all transient: TABLE 1 is not met (exit 1), the run is complete.
        assert_eq!(
            o.status.code(),
            Some(1),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    for (child, name) in [(a, "pil-a"), (b, "pil-b")] {
        let o = child.wait_with_output().unwrap();
        assert_eq!(
            o.status.code(),
            Some(1),
            "{name}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(dir.join(name).join("controller.json").is_file());
    }
    assert_eq!(hash(&dir.join("pil-a")), hash(&dir.join("run-a")));
    assert_eq!(hash(&dir.join("pil-b")), hash(&dir.join("run-b")));
    assert_ne!(hash(&dir.join("pil-a")), hash(&dir.join("pil-b")));
    std::fs::remove_dir_all(dir).ok();
}

/// Start a PIL pair on its own run id, SIGKILL `victim` ("plant" or "controller") after
/// 0.7 s of frames, and assert that the survivor exits 4 naming the dead peer, within
/// 300 ms (three 100 ms frames): in lockstep one 50 ms deadline plus the registry check;
/// on the wall clock the 10 ms liveness watch plus at most one frame to the next release.
/// Returns the folder (with the controller's log when the plant was the victim).
/// Serialised with every timing-sensitive test in lockstep too: the 300 ms is wall time, and
/// a preemption test's SCHED_FIFO burner beside it took a survivor to 360 ms in CI.
fn kill_and_watch(victim: &str, wall_clock: bool) -> std::path::PathBuf {
    let _wall = super::common::wall_clock();
    let mode = if wall_clock { "wall" } else { "lockstep" };
    let dir = temp_dir(&format!("kill-{victim}-{mode}"));
    let run_id = format!("kill{victim}{mode}-{}", std::process::id());
    let lead = Duration::from_millis(if wall_clock { 500 } else { 0 });
    let epoch = (dfac_ipc::transport::mono_ns() + lead.as_nanos() as u64).to_string();
    let start = |role: &str, watched: bool| {
        let mut c = dfac();
        c.args([role, "--run-id", &run_id, "--duration", "21600"]);
        if wall_clock {
            c.args(["--epoch-ns", &epoch]);
        }
        if role == "plant" {
            c.args(["--quiet", "--telemetry-every", "0", "--out"])
                .arg(dir.join("p"));
        } else {
            c.arg("--record").arg(dir.join("sensors.log"));
        }
        c.stdout(Stdio::null())
            .stderr(if watched {
                Stdio::piped()
            } else {
                Stdio::null()
            })
            .spawn()
            .unwrap()
    };
    let survivor_role = if victim == "plant" {
        "controller"
    } else {
        "plant"
    };
    let mut survivor = start(survivor_role, true);
    let mut doomed = start(victim, false);
    std::thread::sleep(lead + Duration::from_millis(700));
    doomed.kill().unwrap(); // SIGKILL
    let killed = Instant::now();
    doomed.wait().unwrap();
    let status = loop {
        if let Some(s) = survivor.try_wait().unwrap() {
            break s;
        }
        assert!(
            killed.elapsed() < Duration::from_secs(10),
            "{survivor_role} did not notice the dead {victim}"
        );
        std::thread::sleep(Duration::from_millis(5));
    };
    let detected = killed.elapsed();
    eprintln!("{mode}: {survivor_role} detected the killed {victim} in {detected:?}");
    let mut err = String::new();
    std::io::Read::read_to_string(survivor.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(4), "{err}");
    assert!(err.contains(victim) && err.contains("gone"), "{err}");
    assert!(
        detected < Duration::from_millis(300),
        "detected after {detected:?}"
    );
    if victim == "plant" {
        assert!(err.contains("safe mode from frame"), "{err}");
    }
    // The survivor cleaned the dead node's leftovers (iceoryx2 dead-node cleanup): the
    // registry no longer lists it, dead or alive.
    let node = format!("dfac/{run_id}/{victim}");
    assert_eq!(
        dfac_ipc::transport::node_state(&node),
        dfac_ipc::transport::PeerState::Gone,
        "{node} left behind"
    );
    dir
}

/// The controller's log ends with the safe-mode command (ITA at the last DFAC thrust, MTAs
/// zero) and replays exactly.
fn ends_in_safe_mode(log: &std::path::Path) {
    let log_read = dfac::replay::read(log).unwrap();
    assert!(log_read.defect.is_none(), "{:?}", log_read.defect);
    let (last, before) = match log_read.records.as_slice() {
        [.., b, l] => (l, b),
        r => panic!("only {} records", r.len()),
    };
    assert_eq!(last.kind, dfac::replay::Kind::Safe);
    assert_eq!(last.command.mode, dfac_ipc::mode::SAFE);
    assert_eq!(last.command.mta_thrust, [0.0; dfac_ipc::N_MTA]);
    assert_eq!(last.command.ita_thrust, before.command.ita_thrust);
    assert!(before.command.ita_thrust > 0.0);
    // Killed after ~0.7 s: it was flying, not starting.
    assert!(
        log_read.records.len() >= 5,
        "{} records",
        log_read.records.len()
    );
    let r = dfac::replay::replay(log).unwrap();
    assert!(r.first_difference.is_none(), "{r:?}");
}

#[test]
fn controller_detects_a_killed_plant_and_exits_non_zero() {
    let dir = kill_and_watch("plant", false);
    ends_in_safe_mode(&dir.join("sensors.log"));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn plant_detects_a_killed_controller_and_exits_non_zero() {
    let dir = kill_and_watch("controller", false);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn wall_clock_controller_enters_safe_mode_on_a_killed_plant() {
    let dir = kill_and_watch("plant", true);
    ends_in_safe_mode(&dir.join("sensors.log"));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn wall_clock_plant_detects_a_killed_controller() {
    let dir = kill_and_watch("controller", true);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_monitor_sees_every_frame_of_a_wall_clock_run_live() {
    let _wall = super::common::wall_clock();
    let dir = temp_dir("monitor");
    let run_id = format!("monitor-{}", std::process::id());
    let pil = dfac()
        .args([
            "pil",
            "--wall-clock",
            "--period-ms",
            "20",
            "--duration",
            "4",
        ])
        .args([
            "--start-delay-ms",
            "500",
            "--quiet",
            "--run-id",
            &run_id,
            "--out",
        ])
        .arg(dir.join("r"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let o = dfac()
        .args([
            "monitor", "--run-id", &run_id, "--every", "1", "--wait-s", "20",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    // Attached before frame 0 (500 ms start-up), 20 ms frames, a 64-frame buffer read
    // every 20 ms: every frame of the 40, in order, none lost.
    assert!(
        err.contains("40 frames received, 0 lost, last frame 39"),
        "{err}"
    );
    let out = String::from_utf8_lossy(&o.stdout);
    let frames: Vec<u64> = out
        .lines()
        .skip(1)
        .map(|l| l.split('\t').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(frames, (0..40).collect::<Vec<_>>());
    pil.wait_with_output().unwrap();
    std::fs::remove_dir_all(dir).ok();
}

fn summary(dir: &std::path::Path, file: &str) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join(file)).unwrap()).unwrap()
}

/// Wall-clock PIL at 100 ms frames (50 ms controller offset), 60 frames: nominal, a 2-frame
/// sensor-link loss (the DFAC predicts through it), a 4-frame loss (safe mode from the
/// third missing frame, latched) and a plant waking 75 ms late once (the controller
/// predicts that frame; the plant still applies every command over its own interval).
/// All four at once, with the in-process reference.
#[test]
fn wall_clock_pil_matches_lockstep_when_on_time_and_replays_every_fault_exactly() {
    let _wall = super::common::wall_clock();
    let dir = temp_dir("wall");
    let start = |name: &str, fault: Option<[&str; 2]>| {
        let mut c = dfac();
        c.args([
            "pil",
            "--wall-clock",
            "--period-ms",
            "100",
            "--start-delay-ms",
            "500",
            "--duration",
            "6",
            "--quiet",
            "--out",
        ])
        .arg(dir.join(name));
        if let Some(f) = fault {
            c.args(f);
        }
        c.stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let runs = [
        ("nominal", None),
        ("drop2", Some(["--drop-sensor-frames", "20..21"])),
        ("drop4", Some(["--drop-sensor-frames", "30..33"])),
        ("late", Some(["--late-plant", "20:75"])),
        // The controller's 1 Hz ML3 correction 150 ms longer on the wall clock: a LET task
        // on its own thread, it still publishes at its deadline, so nothing changes.
        ("overrun", Some(["--overrun", "ml3_correction:150"])),
    ];
    let children: Vec<_> = runs.iter().map(|(n, d)| (n, start(n, *d))).collect();
    let o = dfac()
        .args([
            "run",
            "--duration",
            "6",
            "--quiet",
            "--telemetry-every",
            "0",
        ])
        .arg("--out")
        .arg(dir.join("run"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1)); // 6 s: transient only, TABLE 1 not met
    for (name, child) in children {
        let o = child.wait_with_output().unwrap();
        assert_eq!(
            o.status.code(),
            Some(1),
            "{name}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let r = dfac::replay::replay(&dir.join(name).join("sensors.log")).unwrap();
        assert_eq!(r.frames, 60, "{name}");
        assert!(
            r.first_difference.is_none() && r.defect.is_none(),
            "{name}: {r:?}"
        );
    }
    // Nominal: every frame on time (50 ms of slack per frame), so the command stream is
    // the lockstep one, bit for bit.
    let s = summary(&dir.join("nominal"), "summary.json");
    let link = &s["pil_link"]["commands"];
    assert_eq!(link["fresh"], 60, "{link}");
    assert_eq!(hash(&dir.join("nominal")), hash(&dir.join("run")));
    let e2e = s["pil_link"]["end_to_end"]["p50_ns"].as_u64().unwrap();
    // Applied at the plant's next release: one 100 ms frame after the sample.
    assert!((99_000_000..101_000_000).contains(&e2e), "{e2e}");
    let report = std::fs::read_to_string(dir.join("nominal").join("report.md")).unwrap();
    assert!(report.contains("## Wall-clock PIL link") && report.contains("## Controller process"));

    // Two frames lost: predicted, then measured again; the plant got every command.
    let c = summary(&dir.join("drop2"), "controller.json");
    let l = &c["link"];
    assert_eq!(
        (l["sensors"]["missing"].as_u64(), l["predicted"].as_u64()),
        (Some(2), Some(2)),
        "{l}"
    );
    assert_eq!(
        (l["measured"].as_u64(), l["safe"].as_u64()),
        (Some(58), Some(0)),
        "{l}"
    );
    assert_ne!(hash(&dir.join("drop2")), hash(&dir.join("run")));
    let log = dfac::replay::read(&dir.join("drop2").join("sensors.log")).unwrap();
    let kinds: Vec<_> = log.records[19..23].iter().map(|r| r.kind).collect();
    use dfac::replay::Kind::{Measured, Predicted};
    assert_eq!(kinds, [Measured, Predicted, Predicted, Measured]);

    // Four frames lost: safe mode from frame 32 (third missing) to the end.
    let c = summary(&dir.join("drop4"), "controller.json");
    let l = &c["link"];
    assert_eq!(l["safe_from_frame"], 32, "{l}");
    assert_eq!(
        (l["predicted"].as_u64(), l["safe"].as_u64()),
        (Some(2), Some(28)),
        "{l}"
    );
    let log = dfac::replay::read(&dir.join("drop4").join("sensors.log")).unwrap();
    let ita = log.records[31].command.ita_thrust;
    for r in &log.records[32..] {
        assert_eq!(r.kind, dfac::replay::Kind::Safe);
        assert_eq!(
            (r.command.ita_thrust, r.command.mta_thrust),
            (ita, [0.0; 8])
        );
    }

    // The plant 75 ms late at frame 20: the controller, released at 50 ms, finds nothing
    // and predicts frame 20; the plant, waking at 75 ms, finds command 19 (due) and 20
    // together, applies 19 and keeps 20 for the next release: no command missed (25 ms
    // of slack on either side).
    let s = summary(&dir.join("late"), "summary.json");
    let link = &s["pil_link"]["commands"];
    assert_eq!(
        (link["fresh"].as_u64(), link["superseded"].as_u64()),
        (Some(60), Some(1)),
        "{link}"
    );
    let c = summary(&dir.join("late"), "controller.json");
    let l = &c["link"];
    assert_eq!(
        (l["sensors"]["missing"].as_u64(), l["predicted"].as_u64()),
        (Some(1), Some(1)),
        "{l}"
    );
    let log = dfac::replay::read(&dir.join("late").join("sensors.log")).unwrap();
    assert_eq!(log.records[20].kind, Predicted);

    // The overrunning correction: every command fresh and the lockstep stream bit for bit;
    // its six releases took > 150 ms each and none missed its 1 s deadline.
    let s = summary(&dir.join("overrun"), "summary.json");
    assert_eq!(s["pil_link"]["commands"]["fresh"], 60);
    assert_eq!(hash(&dir.join("overrun")), hash(&dir.join("run")));
    let c = summary(&dir.join("overrun"), "controller.json");
    let g = &c["dfac_tasks"]["groups"][1];
    assert_eq!(g["name"], "ml3_correction");
    assert_eq!(
        (g["releases"].as_u64(), g["deadline_misses"].as_u64()),
        (Some(6), Some(0)),
        "{g}"
    );
    let t = c["dfac_tasks"]["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["name"] == "ml3_correction")
        .unwrap();
    // >= 150 ms less the histograms' 3-significant-digit quantisation (0.1 %).
    assert!(
        t["exec_wall"]["min_ns"].as_u64().unwrap() >= 149_850_000,
        "{t}"
    );
    std::fs::remove_dir_all(dir).ok();
}

/// Every executive of a wall-clock PIL run has the run's period, not the flight frame's
/// 100 ms: the controller's link release and the DFAC's task set stepped in it judge the
/// 10 Hz chain against 0.2 T of the run's T, the plant's frame against the controller's
/// offset (its sensor frame must be out before the controller takes it).
#[test]
fn wall_clock_pil_executives_have_the_runs_period_and_chain_deadline() {
    let _wall = super::common::wall_clock();
    let dir = temp_dir("wall-period");
    let o = dfac()
        .args([
            "pil",
            "--wall-clock",
            "--period-ms",
            "20",
            "--offset-ms",
            "8",
            "--start-delay-ms",
            "500",
            "--duration",
            "4",
            "--quiet",
            "--telemetry-every",
            "0",
            "--out",
        ])
        .arg(dir.join("run"))
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(1), // 4 s: transient only, TABLE 1 not met
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let c = summary(&dir.join("run"), "controller.json");
    for (name, timing) in [("link release", &c["timing"]), ("DFAC", &c["dfac_tasks"])] {
        assert_eq!(timing["frame_period_ns"], 20_000_000, "{name}");
        // Group 0 is the frame's direct tasks: the chain.
        assert_eq!(timing["groups"][0]["deadline_ns"], 4_000_000, "{name}");
    }
    std::fs::remove_dir_all(dir).ok();
}
