use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard};

/// Tests that measure or depend on wall-clock timing take this lock, so that none of them
/// runs beside another: the preemption test holds a SCHED_FIFO thread busy on CPU 0 for
/// 150 ms per second, which would eat the 50 ms slack of a wall-clock PIL run there.
pub fn wall_clock() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// A fresh empty folder under the system temp dir.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dfac-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
