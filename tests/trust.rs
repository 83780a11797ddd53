//! A second local user against PIL runs (docs/trust-model.md): it can neither reach a run's
//! iceoryx2 resources nor make a run fail, however it squats the names it sees.
//!
//! Needs root (CI runs as root): it creates the system user `dfac-other` if absent and runs
//! commands as that user with `setpriv`. It poisons iceoryx2's default locations and fills
//! `/dev/shm` with decoys, so it runs in a private mount namespace (`unshare --mount`) with its
//! own empty `/tmp` and `/dev/shm`: other processes of the machine see nothing of it. Without
//! root, `useradd`, `setpriv` or `unshare` it prints SKIPPED and returns: a skip, not a pass.
//!
//! Every attack is checked to have been refused by the system (`Permission denied` or
//! `Operation not permitted`) on a target that exists before and after it, unchanged: an
//! attempt that found nothing there (the file had gone) is not counted as refused.

use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const OTHER: &str = "dfac-other";
const INNER: &str = "DFAC_TRUST_INNER";
const TEST: &str = "another_local_user_can_neither_reach_nor_block_a_run";
/// Tries of each looped attack.
const TRIES: usize = 20;

fn euid() -> u32 {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() }
}

fn have(tool: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {tool}")])
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

fn id_of(flag: &str) -> Option<u32> {
    let o = Command::new("id").args([flag, OTHER]).output().ok()?;
    String::from_utf8_lossy(&o.stdout).trim().parse().ok()
}

/// Why this test cannot run here, if it cannot (creating the user on the way).
fn skip_reason() -> Option<String> {
    if euid() != 0 {
        return Some(format!("not root (euid {})", euid()));
    }
    for tool in ["setpriv", "unshare", "mount"] {
        if !have(tool) {
            return Some(format!("`{tool}` is not available"));
        }
    }
    if id_of("-u").is_none() {
        if !have("useradd") {
            return Some(format!(
                "user {OTHER} is absent and `useradd` is not available"
            ));
        }
        let o = Command::new("useradd")
            .args(["--system", "--no-create-home", "--shell", "/bin/sh", OTHER])
            .output()
            .ok()?;
        if !o.status.success() && id_of("-u").is_none() {
            return Some(format!(
                "useradd {OTHER} failed: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            ));
        }
    }
    None
}

/// `sh -c script` as the other user (no supplementary groups).
fn other_cmd(script: &str) -> Command {
    let (uid, gid) = (id_of("-u").unwrap(), id_of("-g").unwrap());
    let mut c = Command::new("setpriv");
    c.args([
        &format!("--reuid={uid}"),
        &format!("--regid={gid}"),
        "--clear-groups",
        "--",
        "sh",
        "-c",
        script,
    ]);
    c
}

/// Run `script` as the other user.
fn as_other(script: &str) -> Output {
    other_cmd(script).output().unwrap()
}

/// What identifies a file's content and place: inode, size, modification time.
fn stamp(p: &Path) -> Option<(u64, u64, i64, i64)> {
    std::fs::symlink_metadata(p)
        .ok()
        .map(|m| (m.ino(), m.size(), m.mtime(), m.mtime_nsec()))
}

/// The other user's attempt `script` on `target`, `TRIES` times: each must be refused by the
/// system (not fail for want of a target), and `target` must be there, unchanged, before and
/// after each. Returns the system's message.
fn refused(what: &str, script: &str, target: &Path) -> String {
    let mut said = String::new();
    for k in 0..TRIES {
        let before = stamp(target).unwrap_or_else(|| {
            panic!(
                "{what}: the target {} is not there (try {k})",
                target.display()
            )
        });
        let o = as_other(script);
        let err = String::from_utf8_lossy(&o.stderr).trim().to_string();
        assert!(!o.status.success(), "{OTHER} could {what} ({script})");
        assert!(
            err.contains("Permission denied") || err.contains("Operation not permitted"),
            "{what}: not a refusal but {err:?} (try {k})"
        );
        let after = stamp(target);
        // A data segment's bytes change as the run goes; its place and size do not.
        let unchanged = |a: (u64, u64, i64, i64), b: (u64, u64, i64, i64)| {
            a.0 == b.0 && (a.1 == b.1 || target.is_dir())
        };
        assert!(
            after.is_some_and(|a| unchanged(before, a)),
            "{what}: {} changed or went ({before:?} -> {after:?})",
            target.display()
        );
        said = err;
    }
    println!("  {OTHER}: {what}: refused {TRIES} of {TRIES}: {said}");
    said
}

fn ls(path: &str) -> String {
    let o = Command::new("ls").args(["-la", path]).output().unwrap();
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// This user's run roots in /dev/shm.
fn our_roots() -> Vec<PathBuf> {
    let prefix = format!("dfac-{}-", euid());
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| {
            e.file_name().to_string_lossy().starts_with(&prefix)
                && e.metadata().is_ok_and(|m| m.uid() == euid())
        })
        .map(|e| e.path())
        .collect()
}

/// The dfac binary the inner run uses (a copy outside /tmp and /dev/shm, see `inner`).
static DFAC: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();

fn dfac_path() -> PathBuf {
    DFAC.get()
        .cloned()
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_dfac")))
}

fn dfac() -> Command {
    Command::new(dfac_path())
}

/// Removes the copied binary's folder when the inner run ends, passed or not.
struct Copied(PathBuf);

impl Drop for Copied {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Stops the other user's background loop when dropped (passed or not).
struct Squatter(Child, PathBuf);

impl Drop for Squatter {
    fn drop(&mut self) {
        let _ = std::fs::write(&self.1, "stop");
        let _ = self.0.wait();
    }
}

#[test]
fn another_local_user_can_neither_reach_nor_block_a_run() {
    if std::env::var_os(INNER).is_some() {
        return inner();
    }
    if let Some(why) = skip_reason() {
        println!("SKIPPED (not a pass): {TEST}: {why}");
        eprintln!("SKIPPED (not a pass): {TEST}: {why}");
        return;
    }
    // The same test again, in a private mount namespace.
    let o = Command::new("unshare")
        .args(["--mount", "--propagation", "private", "--"])
        .arg(std::env::current_exe().unwrap())
        .args(["--exact", TEST, "--nocapture", "--test-threads=1"])
        .env(INNER, "1")
        .output()
        .unwrap();
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    if !o.status.success() && err.contains("unshare failed") {
        println!("SKIPPED (not a pass): {TEST}: no private mount namespace here: {err}");
        return;
    }
    println!("{out}");
    eprintln!("{err}");
    assert!(o.status.success(), "inner run failed:\n{out}\n{err}");
    assert!(out.contains("trust: all checks passed"), "{out}");
}

fn mount_private(dir: &str) {
    let s = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "mode=1777", "tmpfs", dir])
        .status()
        .unwrap();
    assert!(s.success(), "mount tmpfs on {dir}");
}

/// A lockstep PIL run of `duration` s on run id `run`, results in `out`.
fn pil(run: &str, duration: &str, out: &Path) -> Child {
    dfac()
        .args([
            "pil",
            "--duration",
            duration,
            "--quiet",
            "--run-id",
            run,
            "--out",
        ])
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn wait_ok(child: Child, what: &str) -> Output {
    let o = child.wait_with_output().unwrap();
    // A short run from the default start is all transient: TABLE 1 not met (exit 1), run
    // complete.
    assert!(
        matches!(o.status.code(), Some(0 | 1)),
        "{what} failed ({:?}): {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn inner() {
    // The private /tmp and /dev/shm hide whatever lies under them, the checkout and its
    // target/ included when they are there (a CI clone in /tmp): run a copy of the binary
    // kept in /var/tmp, outside both.
    let keep = Path::new("/var/tmp").join(format!("dfac-trust-{}", std::process::id()));
    std::fs::create_dir_all(&keep).unwrap();
    let _copied = Copied(keep.clone());
    std::fs::copy(env!("CARGO_BIN_EXE_dfac"), keep.join("dfac")).unwrap();
    DFAC.set(keep.join("dfac")).unwrap();
    mount_private("/tmp");
    mount_private("/dev/shm");
    let me = euid();
    let results = Path::new("/tmp/trust-results");
    std::fs::create_dir_all(results).unwrap();

    // 1. The other user poisons iceoryx2's default locations: a world-writable root with
    //    its registry folders, and empty world-writable node counters under the default
    //    prefix (an emptied counter made every node creation on the defaults loop for ever).
    let o = as_other(
        "mkdir -p /tmp/iceoryx2/nodes /tmp/iceoryx2/services && chmod -R 777 /tmp/iceoryx2 \
         && for n in iox2_node.0_10_0.global_mgmt \
            iox2_9204dd183d1c4d8e1ff592a30766ffa6765aa8b5_node.0_10_0.global_mgmt; do \
            : > /dev/shm/$n && chmod 666 /dev/shm/$n; done",
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // 2. Squatting: a loop of the other user, running through everything below, plants
    //    files and folders under every name this user's runs show or might use: decoy roots
    //    (this user's name pattern, a `run` file naming each run id, mode 0700, a symbolic
    //    link to a real root, a FIFO as `run`), files under the old `/dev/shm` prefix, the
    //    old per-user folder, a file under the prefix of every old-style name it sees (what
    //    made every run of the old layout fail), and files inside every real root it sees
    //    (refused: 0700). It logs anything that worked. (`true`, not `:` or `exec`, takes the
    //    redirections: a failed redirection of a special built-in would end the loop's shell.)
    let att = Path::new("/tmp/att");
    std::fs::create_dir_all(att).unwrap();
    std::fs::set_permissions(att, std::os::unix::fs::PermissionsExt::from_mode(0o777)).unwrap();
    let ids: Vec<String> = (0..TRIES)
        .map(|k| format!("sq{}-{k}", std::process::id()))
        .chain(["race".to_string()])
        .collect();
    let script = format!(
        "ids='{ids}'; n=0
         mkdir -p /tmp/dfac-{me} /tmp/dfac-{me}/x 2>/dev/null; chmod 777 /tmp/dfac-{me}
         while [ ! -e /tmp/att/stop ]; do
           n=$((n+1))
           for id in $ids; do
             d=/dev/shm/dfac-{me}-decoy$id
             mkdir -p $d 2>/dev/null && printf %s $id > $d/run && chmod 700 $d
             mkdir -p /dev/shm/dfac-{me}-open$id 2>/dev/null && printf %s $id > /dev/shm/dfac-{me}-open$id/run
             chmod 777 /dev/shm/dfac-{me}-open$id /dev/shm/dfac-{me}-open$id/run 2>/dev/null
             [ -e /dev/shm/dfac-{me}-fifo$id ] || {{ mkdir -p /dev/shm/dfac-{me}-fifo$id; mkfifo /dev/shm/dfac-{me}-fifo$id/run; }}
           done
           true > /dev/shm/dfac{me}_squat_$n 2>/dev/null; rm -f /dev/shm/dfac{me}_squat_$((n-50))
           for f in /dev/shm/dfac{me}_*_*; do
             [ -e \"$f\" ] || continue
             pre=$(basename \"$f\" | cut -d_ -f1-2)
             true > /dev/shm/${{pre}}_planted 2>/dev/null
           done
           for d in /dev/shm/dfac-{me}-*; do
             case $d in *decoy*|*open*|*fifo*|*link*) continue;; esac
             [ -d \"$d\" ] || continue
             ln -sfn \"$d\" /dev/shm/dfac-{me}-link$n 2>/dev/null
             ls \"$d\" >/dev/null 2>&1 && echo \"LISTED $d\" >> /tmp/att/won
             true > \"$d/planted\" 2>/dev/null && echo \"PLANTED $d\" >> /tmp/att/won
             true > \"$d/d_node.0_10_0.global_mgmt\" 2>/dev/null && echo \"COUNTER $d\" >> /tmp/att/won
             true 3<> \"$d/lock\" 2>/dev/null && echo \"OPENED $d/lock\" >> /tmp/att/won
             echo x >> /tmp/att/tries
           done
           rm -f /dev/shm/dfac-{me}-link$((n-20))
         done",
        ids = ids.join(" "),
    );
    let squatter = Squatter(
        other_cmd(&script)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
        att.join("stop"),
    );
    let t0 = Instant::now();
    while !Path::new(&format!("/dev/shm/dfac-{me}-fifo{}/run", ids[TRIES])).exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "the squatter did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    println!(
        "planted by {OTHER} before the runs:\n{}",
        ls("/dev/shm")
            .lines()
            .take(12)
            .collect::<Vec<_>>()
            .join("\n")
    );

    // 3. TRIES short PIL runs, one after the other, each on a run id the squatter has made
    //    decoys for: every one completes.
    let t0 = Instant::now();
    for id in &ids[..TRIES] {
        let out = results.join(id);
        wait_ok(
            pil(id, "60", &out),
            &format!("PIL run {id} among the squats"),
        );
        assert!(out.join("controller.json").is_file());
    }
    println!(
        "{TRIES} of {TRIES} PIL runs completed among {OTHER}'s squats in {:?}",
        t0.elapsed()
    );

    // 4. One long run: attack its root, race for its node counter while monitors attach.
    let run = &ids[TRIES];
    let mut long = pil(run, "86400", &results.join("long"));
    let t0 = Instant::now();
    let root = loop {
        // Set up when its plant publishes telemetry (a monitor sees it).
        if let Some(r) = our_roots().into_iter().next() {
            if let Ok(m) = dfac_ipc::transport::Monitor::open(run, "probe") {
                if m.plant_connected() {
                    break r;
                }
            }
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the run did not set up"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    println!(
        "run {run}'s root, as root:\n{}{}",
        ls("/dev/shm"),
        ls(root.to_str().unwrap())
    );
    let file = |suffix: &str| {
        std::fs::read_dir(&root)
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .find(|p| p.to_string_lossy().ends_with(suffix))
            .unwrap_or_else(|| panic!("no *{suffix} in {}", root.display()))
    };
    let counter = file(".global_mgmt");
    let data = file(".data");
    let (r, c, d) = (
        root.display().to_string(),
        counter.display().to_string(),
        data.display().to_string(),
    );
    println!("attacks by {OTHER} on run {run}:");
    refused("list the run's root", &format!("ls {r}"), &root);
    refused("create a file in the root", &format!(": > {r}/x"), &root);
    refused("rename the root", &format!("mv {r} {r}.x"), &root);
    refused("remove the root", &format!("rm -r {r}"), &root);
    refused(
        "empty the node counter",
        &format!("truncate -s 0 {c}"),
        &counter,
    );
    refused("open the node counter", &format!("exec 3<> {c}"), &counter);
    refused(
        "read a data segment",
        &format!("cat {d} > /dev/null"),
        &data,
    );
    refused("remove a data segment", &format!("rm {d}"), &data);
    refused(
        "read the run file",
        &format!("cat {r}/run"),
        &root.join("run"),
    );
    // The race the old layout lost (its node counter was world-writable for a moment after
    // every node creation): a tight loop of the other user opening the counter for writing
    // while TRIES monitors attach, each one a node creation; every monitor attaches and gets
    // frames, the loop never opens it.
    let race = other_cmd(&format!(
        "while [ ! -e /tmp/att/race-stop ]; do \
           if true 3<> {c}; then echo OPENED >> /tmp/att/race-won; fi; \
           echo x >> /tmp/att/race-tries; \
         done 2>/dev/null"
    ))
    .stdout(Stdio::null())
    .stderr(Stdio::null())
    .spawn()
    .unwrap();
    for k in 0..TRIES {
        let m = dfac_ipc::transport::Monitor::open(run, &format!("race{k}"))
            .unwrap_or_else(|e| panic!("monitor {k} among the race: {e}"));
        let t = Instant::now();
        while m.try_next().unwrap().is_none() {
            assert!(
                t.elapsed() < Duration::from_secs(10),
                "monitor {k}: no frame"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    std::fs::write(att.join("race-stop"), "stop").unwrap();
    let mut race = race;
    race.wait().unwrap();
    let tries = std::fs::read_to_string(att.join("race-tries")).unwrap_or_default();
    assert!(
        !att.join("race-won").exists(),
        "{OTHER} opened the node counter"
    );
    assert!(
        tries.lines().count() >= TRIES,
        "the race loop ran only {} times",
        tries.lines().count()
    );
    println!(
        "  {OTHER}: open the node counter while {TRIES} monitors attach: 0 of {} tries won, \
         {TRIES} of {TRIES} monitors attached",
        tries.lines().count()
    );
    // The other user's monitor finds nothing (it looks for its own roots only).
    let o = other_cmd(&format!(
        "{} monitor --run-id {run} --wait-s 1",
        dfac_path().display()
    ))
    .output()
    .unwrap();
    assert!(!o.status.success());
    println!(
        "  {OTHER}: dfac monitor --run-id {run}: {}",
        String::from_utf8_lossy(&o.stderr).trim()
    );
    // The root is still this user's only.
    let m = std::fs::symlink_metadata(&root).unwrap();
    assert_eq!((m.uid(), m.mode() & 0o7777), (me, 0o700));
    // Stop the long run: it ends at a frame boundary, its folder marked incomplete.
    let pid = long.id() as libc::pid_t;
    // SAFETY: kill(2) with plain integers, to our child.
    let killed = unsafe { libc::kill(pid, libc::SIGTERM) };
    assert_eq!(killed, 0);
    let status = long.wait().unwrap();
    assert_eq!(status.code(), Some(143));

    // 5. Nothing of the runs is left; the squatter's files are its own, left alone; it never
    //    listed, planted or opened anything in a root.
    drop(squatter);
    let tries = std::fs::read_to_string(att.join("tries")).unwrap_or_default();
    assert!(
        !att.join("won").exists(),
        "{OTHER} reached a root: {}",
        std::fs::read_to_string(att.join("won")).unwrap_or_default()
    );
    assert!(!tries.is_empty(), "the squatter never met a root");
    println!(
        "  {OTHER}: list, plant in or open a root it saw: 0 of {} tries won",
        tries.lines().count()
    );
    assert!(
        our_roots().is_empty(),
        "left in /dev/shm: {:?}",
        our_roots()
    );
    assert!(Path::new(&format!("/dev/shm/dfac-{me}-decoy{run}/run")).exists());
    assert!(Path::new("/dev/shm/iox2_node.0_10_0.global_mgmt").exists());

    // 6. A results folder another user made where --out points, in a sticky folder, cannot
    //    be replaced by the final rename: refused at the start (exit 2), not after the run.
    //    Here this user makes it and the other user runs dfac.
    let sticky = Path::new("/tmp/sticky");
    std::fs::create_dir_all(sticky.join("theirs")).unwrap();
    std::fs::set_permissions(sticky, std::os::unix::fs::PermissionsExt::from_mode(0o1777)).unwrap();
    let t = Instant::now();
    let o = other_cmd(&format!(
        "cd /tmp/sticky && {} run --duration 600 --quiet --out /tmp/sticky/theirs",
        dfac_path().display()
    ))
    .output()
    .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    println!(
        "  {OTHER}: dfac run --out /tmp/sticky/theirs (root's, empty): exit {:?} after {:?}: {}",
        o.status.code(),
        t.elapsed(),
        err.trim()
    );
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--out /tmp/sticky/theirs"), "{err}");
    let left: Vec<_> = std::fs::read_dir(sticky)
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    assert_eq!(left.len(), 1, "{left:?}");
    println!("trust: all checks passed");
}
