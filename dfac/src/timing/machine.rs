//! The machine as far as timing depends on it, read from /proc and /sys.

use super::Machine;

pub(super) fn machine() -> Machine {
    let read = |p: &str| std::fs::read_to_string(p).unwrap_or_default();
    let kernel = read("/proc/sys/kernel/osrelease").trim().to_string();
    let cpu_model = read("/proc/cpuinfo")
        .lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split_once(':'))
        .map(|(_, v)| v.trim().to_string())
        .unwrap_or_else(|| "unknown".into());
    let version = read("/proc/sys/kernel/version");
    let rt = read("/sys/kernel/realtime").trim() == "1" || version.contains("PREEMPT_RT");
    let preempt = if rt {
        "PREEMPT_RT"
    } else if version.contains("PREEMPT_DYNAMIC") {
        "PREEMPT_DYNAMIC (not PREEMPT_RT)"
    } else if version.contains("PREEMPT") {
        "PREEMPT (not PREEMPT_RT)"
    } else {
        "not PREEMPT_RT"
    }
    .to_string();
    Machine {
        kernel,
        cpu_model,
        nproc: std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
        preempt,
    }
}
