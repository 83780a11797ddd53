//! Real-time set-up of the calling thread: SCHED_FIFO, mlockall, CPU affinity.
//!
//! Each step is optional and independent. Where the OS refuses one (no CAP_SYS_NICE, an
//! RLIMIT_MEMLOCK too small, a CPU outside the cgroup's set), [`apply`] prints one line saying
//! what was refused and why (the errno text) and goes on: a run without real-time privileges
//! is still a run, and its report says so through the returned [`RtReport`].
//!
//! This is Linux (`target_os = "linux"`). On any other target every step that is asked for
//! is reported as [`RtOutcome::Refused`] with errno 0 and the reason [`UNSUPPORTED`], and
//! nothing is done; [`reset_policy`] does nothing.

/// What to ask the OS for. `Default` asks for nothing.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RtConfig {
    /// SCHED_FIFO with this priority (1..=99) for the calling thread.
    pub fifo_priority: Option<i32>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`.
    pub lock_memory: bool,
    /// Pin the calling thread to this CPU.
    pub cpu: Option<usize>,
}

/// The outcome of one set-up step.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum RtOutcome {
    /// Not asked for.
    NotRequested,
    /// Done.
    Applied,
    /// The OS refused.
    Refused {
        /// errno value (0: not an OS error; the step is not supported on this target).
        errno: i32,
        /// errno text (`strerror`).
        reason: String,
    },
}

/// The reason of every refusal on a target other than Linux.
pub const UNSUPPORTED: &str = "not supported on this target";

impl RtOutcome {
    #[cfg(target_os = "linux")]
    fn from_rc(rc: i32) -> Self {
        if rc == 0 {
            Self::Applied
        } else {
            Self::Refused {
                errno: rc,
                reason: std::io::Error::from_raw_os_error(rc).to_string(),
            }
        }
    }
}

/// What [`apply`] obtained.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RtReport {
    /// What was asked.
    pub requested: RtConfig,
    /// SCHED_FIFO.
    pub fifo: RtOutcome,
    /// mlockall.
    pub mlockall: RtOutcome,
    /// CPU affinity.
    pub affinity: RtOutcome,
}

impl RtReport {
    /// One line per refused step, e.g. `SCHED_FIFO priority 80 refused: Operation not
    /// permitted (os error 1); running with the default policy`.
    pub fn refusals(&self) -> Vec<String> {
        let c = self.requested;
        let mut lines = Vec::new();
        let mut add = |what: String, outcome: &RtOutcome, instead: &str| {
            if let RtOutcome::Refused { reason, .. } = outcome {
                lines.push(format!("{what} refused: {reason}; {instead}"));
            }
        };
        add(
            format!("SCHED_FIFO priority {}", c.fifo_priority.unwrap_or(0)),
            &self.fifo,
            "running with the default policy",
        );
        add(
            "mlockall(MCL_CURRENT|MCL_FUTURE)".into(),
            &self.mlockall,
            "memory may be paged",
        );
        add(
            format!("CPU affinity to CPU {}", c.cpu.unwrap_or(0)),
            &self.affinity,
            "running on any CPU",
        );
        lines
    }
}

#[cfg(target_os = "linux")]
fn errno() -> i32 {
    std::io::Error::last_os_error().raw_os_error().unwrap_or(0)
}

/// Applies `config` to the calling thread, printing one line on stderr per refusal.
pub fn apply(config: &RtConfig) -> RtReport {
    let report = apply_quiet(config);
    for line in report.refusals() {
        eprintln!("executive: {line}");
    }
    report
}

/// [`apply`] without printing.
#[cfg(target_os = "linux")]
pub fn apply_quiet(config: &RtConfig) -> RtReport {
    let affinity = match config.cpu {
        None => RtOutcome::NotRequested,
        Some(cpu) if cpu >= libc::CPU_SETSIZE as usize => RtOutcome::from_rc(libc::EINVAL),
        Some(cpu) => {
            // SAFETY: cpu_set_t is plain data for which all-zero is the empty set; CPU_SET is
            // given an index checked against CPU_SETSIZE above; sched_setaffinity reads
            // exactly size_of::<cpu_set_t>() bytes from a valid pointer (pid 0 = this thread).
            let rc = unsafe {
                let mut set: libc::cpu_set_t = core::mem::zeroed();
                libc::CPU_SET(cpu, &mut set);
                libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set)
            };
            RtOutcome::from_rc(if rc == 0 { 0 } else { errno() })
        }
    };
    let mlockall = if config.lock_memory {
        // SAFETY: mlockall takes flags only and touches no memory of ours.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        RtOutcome::from_rc(if rc == 0 { 0 } else { errno() })
    } else {
        RtOutcome::NotRequested
    };
    let fifo = match config.fifo_priority {
        None => RtOutcome::NotRequested,
        Some(priority) => {
            let param = libc::sched_param {
                sched_priority: priority,
            };
            // SAFETY: pthread_self() is the calling thread, alive for the call; `param` is a
            // valid sched_param read by the call. pthread functions return the error number.
            let rc = unsafe {
                libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param)
            };
            RtOutcome::from_rc(rc)
        }
    };
    RtReport {
        requested: *config,
        fifo,
        mlockall,
        affinity,
    }
}

/// [`apply`] without printing. On this target (not Linux) nothing can be applied: every step
/// asked for is refused with [`UNSUPPORTED`].
#[cfg(not(target_os = "linux"))]
pub fn apply_quiet(config: &RtConfig) -> RtReport {
    let step = |asked: bool| {
        if asked {
            RtOutcome::Refused {
                errno: 0,
                reason: UNSUPPORTED.to_string(),
            }
        } else {
            RtOutcome::NotRequested
        }
    };
    RtReport {
        requested: *config,
        fifo: step(config.fifo_priority.is_some()),
        mlockall: step(config.lock_memory),
        affinity: step(config.cpu.is_some()),
    }
}

/// Returns the calling thread to SCHED_OTHER (used by tests that raised it).
#[cfg(target_os = "linux")]
pub fn reset_policy() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: as in `apply_quiet`: the calling thread and a valid sched_param.
    unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_OTHER, &param) };
}

/// Returns the calling thread to SCHED_OTHER (used by tests that raised it); nothing to do on
/// this target (not Linux), where the policy is never changed.
#[cfg(not(target_os = "linux"))]
pub fn reset_policy() {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_requested_nothing_done() {
        let r = apply_quiet(&RtConfig::default());
        assert_eq!(r.fifo, RtOutcome::NotRequested);
        assert_eq!(r.mlockall, RtOutcome::NotRequested);
        assert_eq!(r.affinity, RtOutcome::NotRequested);
        assert!(r.refusals().is_empty());
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_refusal_is_one_line_with_the_errno_text() {
        // Priority 1000 is outside 1..=99: always refused, with EINVAL.
        let r = apply_quiet(&RtConfig {
            fifo_priority: Some(1000),
            lock_memory: false,
            cpu: Some(100_000),
        });
        let lines = r.refusals();
        assert_eq!(lines.len(), 2, "{lines:?}");
        assert!(lines[0].starts_with("SCHED_FIFO priority 1000 refused: Invalid argument"));
        assert!(lines[1].starts_with("CPU affinity to CPU 100000 refused: Invalid argument"));
    }

    #[cfg(not(target_os = "linux"))]
    #[test]
    fn every_step_asked_for_is_refused_off_linux() {
        let r = apply_quiet(&RtConfig {
            fifo_priority: Some(80),
            lock_memory: true,
            cpu: Some(0),
        });
        let lines = r.refusals();
        assert_eq!(lines.len(), 3, "{lines:?}");
        assert!(lines.iter().all(|l| l.contains(UNSUPPORTED)), "{lines:?}");
        reset_policy();
    }
}
