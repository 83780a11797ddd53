//! Where a run's iceoryx2 resources live, and who can reach them.
//!
//! iceoryx2 keeps two kinds of resources: files under its root path (node registry, service
//! configurations, liveness locks, event sockets) and POSIX shared memory in `/dev/shm`
//! (frames, service state, connections, and a node counter that it always makes
//! world-writable). Its defaults (`/tmp/iceoryx2/`, prefix `iox2_`) are shared by every user
//! of the machine. Here every run gets its own:
//!
//! * root `<tmp>/dfac-<uid>/<run>/`: the per-user folder and the per-run folder are 0700 and
//!   owned by this user (created if missing, refused if they are anything else, symlinks
//!   included), so another user cannot list, create, rename or remove anything in them;
//! * prefix `dfac<uid>_<token>_` for every name in `/dev/shm`, where the token is 64 random
//!   bits drawn by whoever created the run folder and kept in it (file `prefix`, 0600): another
//!   user cannot guess the names before they exist, so cannot plant files under them. Before
//!   every setup call (node, service, port), after each node creation and at the end of a
//!   side's setup, every file of this prefix is checked (owned by this user, or the run is
//!   refused) and made 0600 (the node counter included).
//!
//! Every process of the run (plant, controller, monitors) holds a shared `flock` on
//! `<run>/lock` while it uses the root; the last one to let go (its exclusive try-lock
//! succeeds) removes the folder and the run's `/dev/shm` files. Folders of this user's runs
//! whose lock nobody holds (a process killed before it could clean up) are removed the same
//! way by the next run that opens a root.

use std::fs::{self, DirBuilder, File, OpenOptions, TryLockError};
use std::io::{ErrorKind, Read, Write};
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use iceoryx2::prelude::{Config, FileName, SemanticString};

use super::TransportError;

/// Where POSIX shared memory objects appear on Linux (glibc's `shm_open` maps a name to a
/// file here).
pub(crate) const SHM_DIR: &str = "/dev/shm";

/// iceoryx2's `global.creation_timeout`: how long it waits for a service, a port's resources
/// or a shared-memory object that another process is still creating (its default is 1 s). A
/// busy CI machine (2 cores, several test processes) can deschedule the creating peer for a
/// few hundred ms; 2 s stays well above that and is still a short wait for a person.
pub(crate) const CREATION_TIMEOUT: Duration = Duration::from_secs(2);

/// How long opening a run's root waits for the process that creates the run folder to write
/// the prefix (microseconds of work), or for one that is removing a finished run's folder:
/// generous against descheduling, short against a hang.
pub(crate) const ROOT_TIMEOUT: Duration = Duration::from_secs(2);

/// The bound on one iceoryx2 call that can wait (node or service creation): iceoryx2's own
/// creation time-out plus as much again for the file-system work around it. Past it the
/// watchdog tries its one remedy (see [`RunRoot::unstick`]); past twice it the process is
/// aborted with a message, since iceoryx2 offers no way to interrupt the call.
pub(crate) const CALL_BOUND: Duration = Duration::from_secs(4);

fn euid() -> u32 {
    // SAFETY: geteuid has no preconditions, cannot fail and touches no memory of ours.
    unsafe { libc::geteuid() }
}

fn io<'a>(path: &'a Path, op: &'static str) -> impl FnOnce(std::io::Error) -> TransportError + 'a {
    move |source| TransportError::Io {
        path: path.to_path_buf(),
        op,
        source,
    }
}

fn untrusted(path: &Path, problem: String) -> TransportError {
    TransportError::Untrusted {
        path: path.to_path_buf(),
        problem,
    }
}

/// Refuse `dir` unless it is a real directory (not a symlink), owned by this user, mode 0700.
fn check_private_dir(dir: &Path) -> Result<(), TransportError> {
    let m = fs::symlink_metadata(dir).map_err(io(dir, "lstat"))?;
    if m.file_type().is_symlink() {
        return Err(untrusted(dir, "is a symbolic link".into()));
    }
    if !m.is_dir() {
        return Err(untrusted(dir, "is not a directory".into()));
    }
    if m.uid() != euid() {
        return Err(untrusted(
            dir,
            format!(
                "belongs to uid {}, not to this user (uid {})",
                m.uid(),
                euid()
            ),
        ));
    }
    if m.mode() & 0o7777 != 0o700 {
        return Err(untrusted(
            dir,
            format!("has mode {:04o}, not 0700", m.mode() & 0o7777),
        ));
    }
    Ok(())
}

/// Create `dir` 0700 if it is missing, then check it.
fn private_dir(dir: &Path) -> Result<(), TransportError> {
    match DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => {}
        Err(e) if e.kind() == ErrorKind::AlreadyExists => {}
        Err(e) => return Err(io(dir, "mkdir")(e)),
    }
    check_private_dir(dir)
}

/// This user's folder of run roots (not created).
fn user_base() -> PathBuf {
    std::env::temp_dir().join(format!("dfac-{}", euid()))
}

/// The folder name of run `run`: the id itself when it is short and made of safe characters,
/// else 12 hex digits of a hash of it. Short because iceoryx2's event sockets live in the
/// root (see [`SOCKET_PATH_MAX`]).
fn run_folder(run: &str) -> String {
    let safe = |c: char| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.');
    if !run.is_empty() && run.len() <= 16 && run.chars().all(safe) && !run.starts_with('.') {
        run.to_string()
    } else {
        // FNV-1a 64, top 48 bits: a stable name for an id that cannot be used as is (two ids
        // of one user that collide would share a root, which only shares the registry).
        let h = run.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
        });
        format!("h{:012x}", h >> 16)
    }
}

/// The longest path of a Unix socket (`sun_path` is 108 bytes with its NUL).
const SOCKET_PATH_MAX: usize = 107;
/// What iceoryx2 appends to root and prefix for an event socket: a port id (u128, at most
/// 39 decimal digits) and `.event`.
const SOCKET_NAME_TAIL: usize = 39 + ".event".len();

/// The node name `dfac/<run>/<role>` split into its run.
pub(crate) fn run_of_node(node: &str) -> Option<&str> {
    node.strip_prefix("dfac/")?.rsplit_once('/').map(|(r, _)| r)
}

/// 64 random bits as 16 hex digits.
fn token() -> Result<String, TransportError> {
    let urandom = Path::new("/dev/urandom");
    let mut b = [0u8; 8];
    File::open(urandom)
        .and_then(|mut f| f.read_exact(&mut b))
        .map_err(io(urandom, "read"))?;
    Ok(b.iter().map(|x| format!("{x:02x}")).collect())
}

/// Read the run's prefix token from `path` (a regular file of this user, 16 hex digits).
fn read_token(path: &Path) -> Result<Option<String>, TransportError> {
    let mut f = match OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW)
        .open(path)
    {
        Ok(f) => f,
        Err(e) if e.kind() == ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(io(path, "open")(e)),
    };
    let m = f.metadata().map_err(io(path, "fstat"))?;
    if !m.is_file() || m.uid() != euid() {
        return Err(untrusted(
            path,
            format!("is not a regular file of uid {} (uid {})", euid(), m.uid()),
        ));
    }
    let mut s = String::new();
    f.read_to_string(&mut s).map_err(io(path, "read"))?;
    let t = s.trim();
    if t.len() == 16 && t.bytes().all(|c| c.is_ascii_hexdigit()) {
        Ok(Some(t.to_string()))
    } else if t.is_empty() {
        Ok(None)
    } else {
        Err(untrusted(path, format!("holds {t:?}, not a prefix token")))
    }
}

/// Read the run's token, or draw and publish it if this is the first process of the run:
/// written to a file of its own, then hard-linked into place (fails if another process was
/// first, whose token then counts).
fn read_or_make_token(dir: &Path) -> Result<String, TransportError> {
    let path = dir.join("prefix");
    if let Some(t) = read_token(&path)? {
        return Ok(t);
    }
    let t = token()?;
    let tmp = dir.join(format!("prefix.{t}"));
    let mut f = OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(&tmp)
        .map_err(io(&tmp, "create"))?;
    f.write_all(t.as_bytes()).map_err(io(&tmp, "write"))?;
    drop(f);
    let linked = fs::hard_link(&tmp, &path);
    let _ = fs::remove_file(&tmp);
    match linked {
        Ok(()) => Ok(t),
        Err(e) if e.kind() == ErrorKind::AlreadyExists => read_token(&path)?
            .ok_or_else(|| untrusted(&path, "is empty after another process wrote it".into())),
        Err(e) => Err(io(&path, "link")(e)),
    }
}

fn prefix_of(token: &str) -> String {
    format!("dfac{}_{token}_", euid())
}

/// The run's iceoryx2 configuration: iceoryx2's defaults (no search for an `iceoryx2.toml`,
/// so every process of the run sees the same values) with the run's root path and prefix and
/// our creation time-out.
fn config_for(dir: &Path, prefix: &str) -> Result<Config, TransportError> {
    let mut c = Config::default();
    let mut root = dir.as_os_str().as_encoded_bytes().to_vec();
    root.push(b'/');
    if root.len() + prefix.len() + SOCKET_NAME_TAIL > SOCKET_PATH_MAX {
        return Err(TransportError::Name {
            name: dir.display().to_string(),
            reason: format!(
                "too long for iceoryx2's event sockets in it ({} + {} bytes of names > {}): \
                 set TMPDIR to a shorter folder",
                root.len(),
                prefix.len() + SOCKET_NAME_TAIL,
                SOCKET_PATH_MAX
            ),
        });
    }
    let root = iceoryx2::prelude::Path::new(&root).map_err(|e| TransportError::Name {
        name: dir.display().to_string(),
        reason: format!("not usable as iceoryx2 root path: {e:?}"),
    })?;
    c.global.set_root_path(&root);
    c.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| TransportError::Name {
        name: prefix.to_string(),
        reason: format!("not usable as iceoryx2 prefix: {e:?}"),
    })?;
    c.global.creation_timeout = CREATION_TIMEOUT;
    Ok(c)
}

/// One run's iceoryx2 root and prefix, held (shared lock) for as long as this value lives.
pub(crate) struct RunRoot {
    run: String,
    config: Config,
    dir: PathBuf,
    prefix: String,
    lock: File,
}

impl core::fmt::Debug for RunRoot {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("RunRoot")
            .field("run", &self.run)
            .field("dir", &self.dir)
            .field("prefix", &self.prefix)
            .finish()
    }
}

impl RunRoot {
    /// Open (creating if needed) run `run`'s root and hold it.
    pub(crate) fn open(run: &str) -> Result<Self, TransportError> {
        let base = user_base();
        private_dir(&base)?;
        sweep(&base, &run_folder(run));
        let dir = base.join(run_folder(run));
        let start = Instant::now();
        loop {
            match Self::try_open(run, &dir)? {
                Some(r) => return Ok(r),
                None if start.elapsed() < ROOT_TIMEOUT => {
                    std::thread::sleep(Duration::from_millis(1))
                }
                None => {
                    return Err(TransportError::Stalled {
                        run: run.to_string(),
                        what: format!("iceoryx2 root {}", dir.display()),
                        waited_for: "the process removing the previous use of this run's folder"
                            .into(),
                        after: ROOT_TIMEOUT,
                    })
                }
            }
        }
    }

    /// One attempt; `None` when the folder is being removed (try again).
    fn try_open(run: &str, dir: &Path) -> Result<Option<Self>, TransportError> {
        match private_dir(dir) {
            // Removed between the mkdir and the check by the run's last process or a sweep.
            Err(TransportError::Io { source, .. }) if source.kind() == ErrorKind::NotFound => {
                return Ok(None)
            }
            r => r?,
        }
        let lock_path = dir.join("lock");
        let lock = match OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .mode(0o600)
            .custom_flags(libc::O_NOFOLLOW)
            .open(&lock_path)
        {
            Ok(f) => f,
            // Removed between the mkdir and here.
            Err(e) if e.kind() == ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io(&lock_path, "open")(e)),
        };
        match lock.try_lock_shared() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => return Ok(None),
            Err(TryLockError::Error(e)) => return Err(io(&lock_path, "flock")(e)),
        }
        // The lock counts only if it is still the folder's lock (not one unlinked by a
        // process that removed the folder just before).
        let held = lock.metadata().map_err(io(&lock_path, "fstat"))?;
        match fs::symlink_metadata(&lock_path) {
            Ok(m) if m.ino() == held.ino() && m.dev() == held.dev() => {}
            _ => return Ok(None),
        }
        if held.uid() != euid() || !held.is_file() {
            return Err(untrusted(
                &lock_path,
                format!("is not a regular file of uid {}", euid()),
            ));
        }
        let prefix = prefix_of(&read_or_make_token(dir)?);
        let config = config_for(dir, &prefix)?;
        Ok(Some(Self {
            run: run.to_string(),
            config,
            dir: dir.to_path_buf(),
            prefix,
            lock,
        }))
    }

    /// The configuration of run `run` if its root exists, without creating or holding it
    /// (for a look at its node registry).
    pub(crate) fn lookup(run: &str) -> Option<Config> {
        let base = user_base();
        check_private_dir(&base).ok()?;
        let dir = base.join(run_folder(run));
        check_private_dir(&dir).ok()?;
        let token = read_token(&dir.join("prefix")).ok()??;
        config_for(&dir, &prefix_of(&token)).ok()
    }

    /// The run id.
    pub(crate) fn run(&self) -> &str {
        &self.run
    }

    /// The iceoryx2 configuration of this run.
    pub(crate) fn config(&self) -> &Config {
        &self.config
    }

    /// Check every `/dev/shm` file of this run's prefix: one that is not this user's is an
    /// error (someone planted it); one that others may open is made 0600 (iceoryx2 makes its
    /// node counter 0666). Files still being created (0200) are left to their creator.
    pub(crate) fn harden(&self) -> Result<(), TransportError> {
        let shm = Path::new(SHM_DIR);
        let entries = fs::read_dir(shm).map_err(io(shm, "list"))?;
        for e in entries.flatten() {
            if !e
                .file_name()
                .as_encoded_bytes()
                .starts_with(self.prefix.as_bytes())
            {
                continue;
            }
            let path = e.path();
            let m = match fs::symlink_metadata(&path) {
                Ok(m) => m,
                Err(_) => continue, // removed meanwhile by its owner
            };
            if m.uid() != euid() || !m.is_file() {
                return Err(untrusted(
                    &path,
                    format!(
                        "carries run {:?}'s prefix but is not a regular file of this user \
                         (uid {}, it is uid {})",
                        self.run,
                        euid(),
                        m.uid()
                    ),
                ));
            }
            if m.mode() & 0o077 != 0 {
                // fchmod on the file opened without following links: the name checked is the
                // file changed.
                let f = match OpenOptions::new()
                    .read(true)
                    .custom_flags(libc::O_NOFOLLOW)
                    .open(&path)
                {
                    Ok(f) => f,
                    Err(e) if e.kind() == ErrorKind::NotFound => continue,
                    Err(e) => return Err(io(&path, "open")(e)),
                };
                let fm = f.metadata().map_err(io(&path, "fstat"))?;
                if fm.uid() != euid() {
                    return Err(untrusted(&path, format!("belongs to uid {}", fm.uid())));
                }
                f.set_permissions(fs::Permissions::from_mode(fm.mode() & 0o700))
                    .map_err(io(&path, "fchmod"))?;
            }
        }
        Ok(())
    }

    /// The watchdog's remedy for the one unbounded wait known in iceoryx2 0.10: opening a
    /// shared-memory object that has been emptied (size 0 after its initialisation) retries
    /// for ever. The node counter is the only object of a run that was ever world-writable
    /// (for a moment, before [`RunRoot::harden`]), so only it can have been emptied by someone
    /// else: remove it if it is this user's and empty (iceoryx2 then creates a new one).
    /// Returns what was removed.
    pub(crate) fn unstick(&self) -> Option<PathBuf> {
        let entries = fs::read_dir(SHM_DIR).ok()?;
        for e in entries.flatten() {
            let name = e.file_name();
            let name = name.as_encoded_bytes();
            if !name.starts_with(self.prefix.as_bytes()) || !name.ends_with(b".global_mgmt") {
                continue;
            }
            let path = e.path();
            let Ok(m) = fs::symlink_metadata(&path) else {
                continue;
            };
            // 0200: still being created by its creator, not emptied.
            let emptied =
                m.is_file() && m.uid() == euid() && m.len() == 0 && m.mode() & 0o777 != 0o200;
            if emptied && fs::remove_file(&path).is_ok() {
                return Some(path);
            }
        }
        None
    }
}

impl Drop for RunRoot {
    fn drop(&mut self) {
        // Exclusive only if no other process or side of the run holds the root: then its
        // iceoryx2 resources are no one's any more.
        if self.lock.try_lock().is_ok() {
            remove_run(&self.dir, &self.prefix);
        }
    }
}

/// Remove a run's `/dev/shm` files (this user's only) and its folder. The caller holds the
/// run's lock exclusively.
fn remove_run(dir: &Path, prefix: &str) {
    if let Ok(entries) = fs::read_dir(SHM_DIR) {
        for e in entries.flatten() {
            if e.file_name()
                .as_encoded_bytes()
                .starts_with(prefix.as_bytes())
            {
                let path = e.path();
                if fs::symlink_metadata(&path).is_ok_and(|m| m.uid() == euid()) {
                    let _ = fs::remove_file(path);
                }
            }
        }
    }
    // remove_dir_all does not follow symbolic links.
    let _ = fs::remove_dir_all(dir);
}

/// Remove this user's run folders (other than `keep`) whose lock nobody holds: leftovers of
/// processes that were killed or exited without dropping their side.
fn sweep(base: &Path, keep: &str) {
    let Ok(entries) = fs::read_dir(base) else {
        return;
    };
    for e in entries.flatten() {
        if e.file_name().as_encoded_bytes() == keep.as_bytes() {
            continue;
        }
        let dir = e.path();
        if check_private_dir(&dir).is_err() {
            continue;
        }
        // No lock file: the folder is being created right now (or was left empty).
        let Ok(lock) = OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOFOLLOW)
            .open(dir.join("lock"))
        else {
            continue;
        };
        if lock.try_lock().is_err() {
            continue; // in use
        }
        match read_token(&dir.join("prefix")) {
            Ok(Some(t)) => remove_run(&dir, &prefix_of(&t)),
            Ok(None) => {
                let _ = fs::remove_dir_all(&dir);
            }
            Err(_) => {}
        }
    }
}

/// Run `f` (an iceoryx2 call that can wait) under a watchdog: past [`CALL_BOUND`] the
/// watchdog runs `remedy` once, past twice the bound it prints `what` with the run and
/// aborts the process (iceoryx2 cannot be interrupted; a bounded failure is better than a
/// hang). Returns `f`'s value and what the remedy reported, if it ran.
pub(crate) fn bounded<T, R: Send>(
    root: &RunRoot,
    what: &str,
    remedy: impl FnOnce() -> Option<R> + Send,
    f: impl FnOnce() -> T,
) -> (T, Option<R>) {
    let (done, wait) = mpsc::channel::<()>();
    let run = root.run();
    std::thread::scope(|s| {
        let dog = std::thread::Builder::new()
            .name("iox2-watchdog".into())
            .spawn_scoped(s, move || {
                if wait.recv_timeout(CALL_BOUND) != Err(mpsc::RecvTimeoutError::Timeout) {
                    return None;
                }
                let r = remedy();
                if wait.recv_timeout(CALL_BOUND) == Err(mpsc::RecvTimeoutError::Timeout) {
                    eprintln!(
                        "dfac-ipc: run {run:?}: {what} did not return within {:?} (iceoryx2 \
                         kept waiting inside); aborting",
                        2 * CALL_BOUND
                    );
                    std::process::abort();
                }
                r
            });
        // Without a thread for the watchdog (resources exhausted) the call runs unguarded:
        // iceoryx2's own time-outs still apply to all but the emptied-object case.
        let v = f();
        let _ = done.send(());
        let r = dog.ok().and_then(|d| d.join().ok().flatten());
        (v, r)
    })
}
