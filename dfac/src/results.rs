//! Results folders: written whole or not at all, never through a symbolic link.
//!
//! A run writes into a fresh temporary folder beside its target (same parent,
//! `.<name>.partial-<pid>`), created with `create_dir` so nobody else's files are in it, and
//! renames it into place when the results are complete ([`Staging`]). An interrupted or failed
//! run leaves only that hidden partial folder (or nothing), never a folder that looks complete.
//! Every file is opened with `O_NOFOLLOW` ([`create_file`]): a symbolic link where a result
//! file goes is an error, its target is never written.
//!
//! A target that already holds something is refused before the run ([`check_target`]) unless
//! forced; a forced target is replaced at the end: the old entry is renamed aside
//! (`.<name>.old-<pid>`), the new folder renamed into its place, then the old one deleted
//! (a link is removed itself, never what it points to). Default names are made unique at the
//! rename: `<base>`, then `<base>-2`, `<base>-3`, ... whichever is free when the run ends.

use std::ffi::OsString;
use std::fs::{File, OpenOptions};
use std::io;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use anyhow::Context;

/// Open `path` for writing (created, truncated), refusing to follow a symbolic link in its
/// last component (`O_NOFOLLOW`: the open fails with `ELOOP` and the link's target is left
/// alone).
pub fn create_file(path: &Path) -> io::Result<File> {
    OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .custom_flags(libc::O_NOFOLLOW)
        .open(path)
        .map_err(|e| explain_link(path, e))
}

/// Write `bytes` to `path` as [`create_file`] opens it.
pub fn write(path: &Path, bytes: impl AsRef<[u8]>) -> io::Result<()> {
    use io::Write;
    let mut f = create_file(path)?;
    f.write_all(bytes.as_ref())?;
    f.flush()
}

/// The marker of a results folder whose run did not finish: its name.
pub const INCOMPLETE: &str = "INCOMPLETE";

/// Mark `dir` as the partial results of a run that did not finish: an `INCOMPLETE` file with
/// the reason and the exit code (appended to, when a second process of the run adds its own).
/// Such a folder never gets `summary.json`, and `dfac pil` does not assemble a report from it.
pub fn mark_incomplete(dir: &Path, reason: &str, exit_code: u8) -> io::Result<()> {
    use io::Write;
    let path = dir.join(INCOMPLETE);
    let mut f = OpenOptions::new()
        .append(true)
        .create(true)
        .custom_flags(libc::O_NOFOLLOW)
        .open(path)?;
    writeln!(
        f,
        "incomplete: the run did not finish\nreason: {}\nexit code: {exit_code}\nat: {} UTC",
        reason.replace('\n', " "),
        utc_stamp()
    )?;
    f.flush()
}

/// Read `path` as text without following a symbolic link in its last component: a regular
/// file of at most [`MAX_INPUT_BYTES`] ([`read_input`]).
pub fn read_to_string(path: &Path) -> io::Result<String> {
    read_input(path, MAX_INPUT_BYTES, true)
}

/// The largest text input read whole (a scenario, a campaign file, a row, `campaign.json`):
/// far above any real one (the default scenario is 20 kB), far below what would strain memory.
pub const MAX_INPUT_BYTES: u64 = 4 << 20;

/// Read the text input `path` (a scenario, a campaign file and what a campaign folder holds):
/// it must be a regular file (a FIFO, a device such as `/dev/zero` or a folder is refused at
/// once: opened without blocking, checked before reading) of at most `limit` bytes (more is
/// refused, without reading past the limit). Symbolic links are followed unless `nofollow`.
pub fn read_input(path: &Path, limit: u64, nofollow: bool) -> io::Result<String> {
    use io::Read;
    let f = open_input(path, nofollow)?;
    let m = f.metadata()?;
    let too_big = || {
        io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("{} is larger than {limit} bytes", path.display()),
        )
    };
    if m.len() > limit {
        return Err(too_big());
    }
    let mut s = String::new();
    f.take(limit + 1).read_to_string(&mut s)?;
    if s.len() as u64 > limit {
        return Err(too_big());
    }
    Ok(s)
}

/// Open the input file `path` for reading: a regular file, else refused at once (a FIFO or a
/// device is opened without blocking and refused before anything is read). Symbolic links are
/// followed unless `nofollow`.
pub fn open_input(path: &Path, nofollow: bool) -> io::Result<File> {
    let flags = libc::O_NONBLOCK | if nofollow { libc::O_NOFOLLOW } else { 0 };
    let f = OpenOptions::new()
        .read(true)
        .custom_flags(flags)
        .open(path)
        .map_err(|e| explain_link(path, e))?;
    let m = f.metadata()?;
    if !m.is_file() {
        let ft = m.file_type();
        use std::os::unix::fs::FileTypeExt as _;
        let what = if ft.is_dir() {
            "a folder"
        } else if ft.is_fifo() {
            "a FIFO"
        } else if ft.is_char_device() || ft.is_block_device() {
            "a device"
        } else if ft.is_socket() {
            "a socket"
        } else {
            "not a regular file"
        };
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("{} is {what}, not a regular file", path.display()),
        ));
    }
    Ok(f)
}

fn explain_link(path: &Path, e: io::Error) -> io::Error {
    if e.raw_os_error() == Some(libc::ELOOP) {
        io::Error::new(
            e.kind(),
            format!(
                "{} is a symbolic link; results are never written through one",
                path.display()
            ),
        )
    } else {
        e
    }
}

/// Why a results folder cannot be used.
#[derive(Debug)]
pub enum TargetError {
    /// The path is unusable as given (bad input, exit 2).
    Refused(anyhow::Error),
    /// It could not be inspected (I/O, exit 3).
    Io(anyhow::Error),
}

/// Check a results folder given by hand before the run: it may be absent or an empty folder;
/// anything else (a non-empty folder, a file, a symbolic link) is refused unless `force`.
/// `.`, `..`, `/` and a folder holding the working directory are refused even with `force`.
pub fn check_target(out: &Path, force: bool) -> Result<(), TargetError> {
    let refuse = |why: String| {
        Err(TargetError::Refused(anyhow::anyhow!(
            "--out {}: {why}",
            out.display()
        )))
    };
    if out.file_name().is_none() {
        return refuse("must name a folder (not `.`, `..` or `/`)".into());
    }
    let meta = match std::fs::symlink_metadata(out) {
        Ok(m) => m,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
        Err(e) => {
            return Err(TargetError::Io(
                anyhow::Error::new(e).context(format!("inspecting --out {}", out.display())),
            ))
        }
    };
    if let Some(why) = unreplaceable(out, &meta) {
        return refuse(why);
    }
    let ft = meta.file_type();
    if ft.is_dir() {
        let entries: Vec<OsString> = std::fs::read_dir(out)
            .and_then(|d| d.map(|e| e.map(|e| e.file_name())).collect())
            .map_err(|e| {
                TargetError::Io(
                    anyhow::Error::new(e).context(format!("listing --out {}", out.display())),
                )
            })?;
        if entries.is_empty() {
            return Ok(());
        }
        if !force {
            let mut names: Vec<String> = entries
                .iter()
                .map(|n| n.to_string_lossy().into_owned())
                .collect();
            names.sort();
            let shown = names.iter().take(4).cloned().collect::<Vec<_>>().join(", ");
            let more = if names.len() > 4 { ", ..." } else { "" };
            return refuse(format!(
                "not empty ({} {}: {shown}{more}); give --force to replace it, or another folder",
                names.len(),
                if names.len() == 1 { "entry" } else { "entries" }
            ));
        }
        let (Ok(cwd), Ok(target)) = (std::env::current_dir(), out.canonicalize()) else {
            return Ok(());
        };
        if cwd.starts_with(&target) {
            return refuse("holds the working directory; --force will not replace it".into());
        }
        return Ok(());
    }
    if force {
        return Ok(());
    }
    let what = if ft.is_symlink() {
        "is a symbolic link, not a folder (never followed); --force replaces the link itself"
    } else {
        "exists and is not a folder; --force replaces it"
    };
    refuse(what.into())
}

/// Why the final rename could not replace what is at `out` (`meta`, not followed), if it
/// could not: rename(2) replaces an entry of a sticky folder only for the entry's or the
/// folder's owner (or root), and never a mount point. Checked at the start, so that a folder
/// another user left there is refused before the run, not at its end.
fn unreplaceable(out: &Path, meta: &std::fs::Metadata) -> Option<String> {
    use std::os::unix::fs::MetadataExt as _;
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let pm = std::fs::metadata(parent).ok()?;
    let me = dfac_ipc::process::euid();
    if pm.mode() & 0o1000 != 0 && me != 0 && meta.uid() != me && pm.uid() != me {
        return Some(format!(
            "belongs to uid {} (not to this user, uid {me}) in the sticky folder {}: the \
             final rename could not replace it; have it removed, or give another folder",
            meta.uid(),
            parent.display()
        ));
    }
    if meta.file_type().is_dir() && meta.dev() != pm.dev() {
        return Some(
            "is a mount point: the final rename cannot replace it; give a folder inside it".into(),
        );
    }
    None
}

/// A results folder being written: a fresh temporary folder beside the target, renamed into
/// place by [`Staging::commit`].
#[derive(Debug)]
pub struct Staging {
    target: PathBuf,
    unique: bool,
    force: bool,
    tmp: PathBuf,
}

/// `<parent>/<prefix><name><suffix>`.
fn sibling(path: &Path, prefix: &str, suffix: &str) -> PathBuf {
    let mut n = OsString::from(prefix);
    n.push(path.file_name().unwrap_or_default());
    n.push(suffix);
    path.with_file_name(n)
}

/// Rename errors that mean "something is already there".
fn occupied(e: &io::Error) -> bool {
    matches!(
        e.raw_os_error(),
        Some(libc::ENOTEMPTY | libc::EEXIST | libc::ENOTDIR | libc::EISDIR)
    )
}

impl Staging {
    /// Create the temporary folder for `target` (its parent created if missing). `unique`: a
    /// default name, taken with a `-2`, `-3`, ... suffix when it is already used at the end;
    /// `force`: replace whatever is at `target` at the end.
    pub fn begin(target: PathBuf, unique: bool, force: bool) -> anyhow::Result<Self> {
        anyhow::ensure!(
            target.file_name().is_some(),
            "results folder {}: must name a folder",
            target.display()
        );
        if let Some(parent) = target.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("creating {}", parent.display()))?;
        }
        let pid = std::process::id();
        for k in 1..=1000u32 {
            let suffix = if k == 1 {
                format!(".partial-{pid}")
            } else {
                format!(".partial-{pid}-{k}")
            };
            let tmp = sibling(&target, ".", &suffix);
            match std::fs::create_dir(&tmp) {
                Ok(()) => {
                    return Ok(Self {
                        target,
                        unique,
                        force,
                        tmp,
                    })
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
                Err(e) => {
                    return Err(anyhow::Error::new(e)
                        .context(format!("creating the temporary folder {}", tmp.display())))
                }
            }
        }
        anyhow::bail!("no free temporary folder name beside {}", target.display())
    }

    /// The temporary folder: write the results here.
    pub fn dir(&self) -> &Path {
        &self.tmp
    }

    /// The folder the results go to (a default name may still get a suffix).
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Rename the temporary folder into place; the folder the results are in. On failure the
    /// temporary folder is kept and the error names it.
    pub fn commit(self) -> anyhow::Result<PathBuf> {
        let kept = || format!("the results are kept in {}", self.tmp.display());
        if self.unique {
            for k in 1..=1000u32 {
                let cand = if k == 1 {
                    self.target.clone()
                } else {
                    sibling(&self.target, "", &format!("-{k}"))
                };
                match std::fs::rename(&self.tmp, &cand) {
                    Ok(()) => return Ok(cand),
                    Err(e) if occupied(&e) => continue,
                    Err(e) => {
                        return Err(anyhow::Error::new(e)
                            .context(format!("renaming into {}", cand.display()))
                            .context(kept()))
                    }
                }
            }
            anyhow::bail!("no free name for {}; {}", self.target.display(), kept());
        }
        match std::fs::rename(&self.tmp, &self.target) {
            Ok(()) => return Ok(self.target),
            Err(e) if occupied(&e) && self.force => {}
            Err(e) if occupied(&e) => {
                anyhow::bail!(
                    "{} was filled by someone else during the run ({e}); {}",
                    self.target.display(),
                    kept()
                )
            }
            Err(e) => {
                return Err(anyhow::Error::new(e)
                    .context(format!("renaming into {}", self.target.display()))
                    .context(kept()))
            }
        }
        // Forced: the old entry aside, the new folder in, the old one deleted.
        let pid = std::process::id();
        let aside = (1..=1000u32)
            .map(|k| sibling(&self.target, ".", &format!(".old-{pid}-{k}")))
            .find(|p| std::fs::symlink_metadata(p).is_err())
            .with_context(|| {
                format!(
                    "no free name to move {} aside; {}",
                    self.target.display(),
                    kept()
                )
            })?;
        std::fs::rename(&self.target, &aside).with_context(|| {
            format!(
                "moving the old {} aside to {}; {}",
                self.target.display(),
                aside.display(),
                kept()
            )
        })?;
        if let Err(e) = std::fs::rename(&self.tmp, &self.target) {
            let back = std::fs::rename(&aside, &self.target);
            return Err(anyhow::Error::new(e).context(format!(
                "renaming {} into {} ({}); {}",
                self.tmp.display(),
                self.target.display(),
                if back.is_ok() {
                    "the old one is back in place".to_string()
                } else {
                    format!("the old one is in {}", aside.display())
                },
                kept()
            )));
        }
        let removed = match std::fs::symlink_metadata(&aside) {
            Ok(m) if m.file_type().is_dir() => std::fs::remove_dir_all(&aside),
            Ok(_) => std::fs::remove_file(&aside),
            Err(e) => Err(e),
        };
        if let Err(e) = removed {
            eprintln!(
                "dfac: warning: the replaced results are left in {}: {e}",
                aside.display()
            );
        }
        Ok(self.target)
    }
}

/// The current UTC time as `yyyymmddThhmmss` (for results-folder names).
pub fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (days, sod) = ((secs / 86_400) as i64, secs % 86_400);
    // Civil date from days since 1970 (Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}T{:02}{:02}{:02}",
        sod / 3600,
        sod / 60 % 60,
        sod % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("dfac-results-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn create_file_does_not_follow_a_link() {
        let d = scratch("nofollow");
        let victim = d.join("victim.txt");
        std::fs::write(&victim, "keep me").unwrap();
        std::os::unix::fs::symlink(&victim, d.join("report.md")).unwrap();
        let e = write(&d.join("report.md"), "overwritten").unwrap_err();
        assert!(e.to_string().contains("symbolic link"), "{e}");
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep me");
        assert!(read_to_string(&d.join("report.md")).is_err());
        // A plain file is written (and truncated) as usual.
        write(&d.join("plain.txt"), "a longer first text").unwrap();
        write(&d.join("plain.txt"), "second").unwrap();
        assert_eq!(read_to_string(&d.join("plain.txt")).unwrap(), "second");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn check_target_refuses_what_is_not_an_empty_folder() {
        let d = scratch("check");
        assert!(check_target(&d.join("absent"), false).is_ok());
        std::fs::create_dir(d.join("empty")).unwrap();
        assert!(check_target(&d.join("empty"), false).is_ok());
        std::fs::create_dir(d.join("full")).unwrap();
        std::fs::write(d.join("full/old.txt"), "x").unwrap();
        let Err(TargetError::Refused(e)) = check_target(&d.join("full"), false) else {
            panic!("a non-empty folder must be refused");
        };
        assert!(
            e.to_string().contains("not empty (1 entry: old.txt)"),
            "{e}"
        );
        assert!(check_target(&d.join("full"), true).is_ok());
        std::os::unix::fs::symlink(d.join("full"), d.join("link")).unwrap();
        assert!(matches!(
            check_target(&d.join("link"), false),
            Err(TargetError::Refused(_))
        ));
        for p in [".", "..", "/"] {
            assert!(matches!(
                check_target(Path::new(p), true),
                Err(TargetError::Refused(_))
            ));
        }
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn staging_renames_into_place_and_forced_replaces_a_link_not_its_target() {
        let d = scratch("stage");
        // Default names: the second run gets -2.
        let a = Staging::begin(d.join("run"), true, false).unwrap();
        let b = Staging::begin(d.join("run"), true, false).unwrap();
        assert_ne!(a.dir(), b.dir());
        write(&a.dir().join("f"), "a").unwrap();
        write(&b.dir().join("f"), "b").unwrap();
        assert_eq!(a.commit().unwrap(), d.join("run"));
        assert_eq!(b.commit().unwrap(), d.join("run-2"));
        assert_eq!(std::fs::read_to_string(d.join("run/f")).unwrap(), "a");
        assert_eq!(std::fs::read_to_string(d.join("run-2/f")).unwrap(), "b");
        // Given, not forced: a folder filled meanwhile is not overwritten; the partial is kept.
        let c = Staging::begin(d.join("run"), false, false).unwrap();
        let tmp = c.dir().to_path_buf();
        let e = c.commit().unwrap_err();
        assert!(format!("{e:#}").contains("kept in"), "{e:#}");
        assert!(tmp.is_dir());
        assert_eq!(std::fs::read_to_string(d.join("run/f")).unwrap(), "a");
        std::fs::remove_dir_all(&tmp).unwrap();
        // Forced over a symbolic link to a folder: the link goes, its target stays.
        std::os::unix::fs::symlink(d.join("run-2"), d.join("linked")).unwrap();
        let f = Staging::begin(d.join("linked"), false, true).unwrap();
        write(&f.dir().join("f"), "new").unwrap();
        assert_eq!(f.commit().unwrap(), d.join("linked"));
        assert!(!std::fs::symlink_metadata(d.join("linked"))
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read_to_string(d.join("linked/f")).unwrap(), "new");
        assert_eq!(std::fs::read_to_string(d.join("run-2/f")).unwrap(), "b");
        // Nothing temporary is left.
        let hidden: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with('.'))
            .collect();
        assert!(hidden.is_empty(), "{hidden:?}");
        let _ = std::fs::remove_dir_all(&d);
    }
}
