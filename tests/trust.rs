//! A second local user against a PIL run (README, "Trust model").
//!
//! Needs root (CI runs as root): it creates the system user `dfac-other` if absent and runs
//! commands as that user with `setpriv`. It poisons iceoryx2's default locations, so it runs
//! in a private mount namespace (`unshare --mount`) with its own empty `/tmp` and `/dev/shm`:
//! other processes of the machine, which may use those defaults, see nothing of it. Without
//! root, `useradd`, `setpriv` or `unshare` it prints SKIPPED and returns: a skip, not a pass.

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const OTHER: &str = "dfac-other";
const INNER: &str = "DFAC_TRUST_INNER";
const TEST: &str = "another_local_user_can_neither_reach_nor_block_a_run";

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

/// Run `script` with `sh -c` as the other user (no supplementary groups).
fn as_other(script: &str) -> Output {
    let (uid, gid) = (id_of("-u").unwrap(), id_of("-g").unwrap());
    Command::new("setpriv")
        .args([
            &format!("--reuid={uid}"),
            &format!("--regid={gid}"),
            "--clear-groups",
            "--",
            "sh",
            "-c",
            script,
        ])
        .output()
        .unwrap()
}

/// The other user's attempt `script` must fail; returns what the system said.
fn refused_quietly(what: &str, script: &str) -> String {
    let o = as_other(script);
    assert!(!o.status.success(), "{OTHER} could {what} ({script})");
    String::from_utf8_lossy(&o.stderr).trim().to_string()
}

/// [`refused_quietly`], printing what the system said.
fn refused(what: &str, script: &str) {
    println!(
        "  {OTHER}: {what}: refused: {}",
        refused_quietly(what, script)
    );
}

fn ls(path: &str) -> String {
    let o = Command::new("ls").args(["-la", path]).output().unwrap();
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn our_shm_files() -> Vec<String> {
    let prefix = format!("dfac{}_", euid());
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&prefix))
        .collect()
}

/// The dfac binary the inner run uses (a copy outside /tmp and /dev/shm, see `inner`).
static DFAC: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();

fn dfac() -> Command {
    Command::new(
        DFAC.get()
            .map_or(Path::new(env!("CARGO_BIN_EXE_dfac")), |p| p.as_path()),
    )
}

/// Removes the copied binary's folder when the inner run ends, passed or not.
struct Copied(std::path::PathBuf);

impl Drop for Copied {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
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
    println!(
        "poisoned by {OTHER}:\n{}{}",
        ls("/tmp/iceoryx2"),
        ls("/dev/shm")
    );

    // 2. A lockstep PIL run on its own run id; attack its resources while it runs.
    let run = format!("trust-{}", std::process::id());
    let out = Path::new("/tmp/trust-results");
    std::fs::create_dir_all(out).unwrap();
    let started = Instant::now();
    let pil = dfac()
        .args([
            "pil",
            "--duration",
            "3000",
            "--quiet",
            "--run-id",
            &run,
            "--out",
        ])
        .arg(out.join("pil"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let base = format!("/tmp/dfac-{me}");
    let root = format!("{base}/{run}");
    // Up to 20 s for both processes to be set up (a loaded 2-core CI machine).
    while !(Path::new(&format!("{root}/prefix")).exists() && our_shm_files().len() >= 8) {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "the run did not set up its root"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(200));
    println!("while the run is on, as root:\n{}{}", ls(&base), ls(&root));
    println!("{}", ls("/dev/shm"));
    let files = our_shm_files();
    println!("attacks by {OTHER} on run {run}:");
    refused("list the per-user folder", &format!("ls {base}"));
    refused("list the run's root", &format!("ls {root}"));
    refused(
        "create a file in the run's root",
        &format!("touch {root}/x"),
    );
    refused(
        "rename the per-user folder",
        &format!("mv {base} /tmp/stolen"),
    );
    refused("remove the per-user folder", &format!("rm -r {base}"));
    refused(
        "rename a node folder",
        &format!("mv {root}/nodes {root}/gone"),
    );
    for (i, f) in files.iter().enumerate() {
        let p = format!("/dev/shm/{f}");
        let said = [
            refused_quietly(&format!("truncate {f}"), &format!("truncate -s 0 {p}")),
            refused_quietly(&format!("read {f}"), &format!("cat {p} > /dev/null")),
            refused_quietly(&format!("rename {f}"), &format!("mv {p} {p}.x")),
            refused_quietly(&format!("remove {f}"), &format!("rm -f {p}")),
        ];
        println!("  {OTHER}: truncate, read, rename, remove {f}: refused");
        if i == 0 {
            for s in said {
                println!("    {s}");
            }
        }
    }
    // A file the other user plants under the run's prefix (learnt from the listing) is
    // refused by the next process that sets up on the run (a monitor attaching), at once;
    // the running plant and controller go on.
    let prefix = files[0].split('_').take(2).collect::<Vec<_>>().join("_") + "_";
    let planted = format!("/dev/shm/{prefix}planted");
    let o = as_other(&format!(": > {planted} && chmod 666 {planted}"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t = Instant::now();
    let o = dfac()
        .args(["monitor", "--run-id", &run, "--every", "1000"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    println!(
        "dfac monitor --run-id {run} with {planted} planted by {OTHER}: exit {:?} after {:?}\n  {}",
        o.status.code(),
        t.elapsed(),
        err.trim()
    );
    assert!(
        !o.status.success() && err.contains("refusing") && err.contains("planted"),
        "{err}"
    );
    assert!(
        t.elapsed() < Duration::from_secs(5),
        "took {:?}",
        t.elapsed()
    );
    // Every file of the run in /dev/shm is this user's and closed to everyone else.
    for f in &files {
        let m = std::fs::metadata(format!("/dev/shm/{f}")).unwrap();
        use std::os::unix::fs::{MetadataExt, PermissionsExt};
        assert_eq!(m.uid(), me, "{f}");
        assert_eq!(m.permissions().mode() & 0o077, 0, "{f} open to others");
    }
    let o = pil.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    // 3000 s from the default start is all transient: TABLE 1 not met (exit 1), run complete.
    assert!(
        matches!(o.status.code(), Some(0 | 1)),
        "the PIL run failed: {err}"
    );
    assert!(out.join("pil").join("controller.json").is_file(), "{err}");
    println!(
        "PIL run {run} completed in {:?} (exit {:?})",
        started.elapsed(),
        o.status.code()
    );

    // 3. The run removed its own resources and nothing of the other user's.
    assert!(!Path::new(&root).exists(), "{root} left behind");
    // All but the other user's planted file, which is not this run's to remove.
    let left: Vec<_> = our_shm_files()
        .into_iter()
        .filter(|f| !planted.ends_with(f.as_str()))
        .collect();
    assert!(left.is_empty(), "left in /dev/shm: {left:?}");
    assert!(Path::new("/dev/shm/iox2_node.0_10_0.global_mgmt").exists());
    println!("after the run:\n{}{}", ls(&base), ls("/dev/shm"));

    // 4. A per-user folder the other user made first (or a symlink there) is refused with a
    //    clear error, at once, not waited on.
    for (tmp, make) in [
        ("/tmp/evil-dir", format!("mkdir -p /tmp/evil-dir/dfac-{me}")),
        (
            "/tmp/evil-link",
            format!("mkdir -p /tmp/evil-link /tmp/evil-target && ln -s /tmp/evil-target /tmp/evil-link/dfac-{me}"),
        ),
    ] {
        let o = as_other(&make);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let t = Instant::now();
        let o = dfac()
            .args(["pil", "--duration", "10", "--quiet", "--run-id", "refused", "--out"])
            .arg(out.join(format!("refused{}", tmp.len())))
            .env("TMPDIR", tmp)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        println!("with TMPDIR={tmp} made by {OTHER}: exit {:?} after {:?}", o.status.code(), t.elapsed());
        let line = err.lines().find(|l| l.contains("refusing")).unwrap_or("");
        println!("  {line}");
        assert!(!o.status.success(), "{err}");
        assert!(
            err.contains("refusing") && (err.contains("belongs to uid") || err.contains("symbolic link")),
            "{err}"
        );
        assert!(t.elapsed() < Duration::from_secs(10), "took {:?}", t.elapsed());
    }
    println!("trust: all checks passed");
}
