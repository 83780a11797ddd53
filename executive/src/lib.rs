//! Rate-monotonic cyclic executive with timing evidence. Knows nothing of GOCE.
//!
//! A [`TaskTable`] fixed and validated at start-up (harmonic periods, offsets, capacity `N`)
//! is run by an [`Executive`] frame after frame, on a [`Clock`]: [`Lockstep`] when the plant's
//! frame releases it (simulated time, deterministic), [`Monotonic`] on the wall clock with
//! absolute `clock_nanosleep` releases. Each frame records, without allocating, the release
//! latency, the response time and each task's execution time (wall and thread CPU) into
//! pre-allocated HdrHistograms and counts overruns, skipped and late frames and budget
//! violations; the overrun policy ([`OverrunPolicy`]) is configuration. Log events leave the
//! real-time thread through a bounded lock-free queue ([`telemetry`]). [`rt`] asks the OS for
//! SCHED_FIFO, mlockall and CPU affinity and reports what it refused. After a run,
//! [`Executive::report`] gives a serializable [`TimingReport`] with the schedulability
//! analysis ([`analysis::rta`]) and a pWCET estimate ([`analysis::pwcet`]).
//!
//! The platform is Linux (`clock_nanosleep`, `CLOCK_THREAD_CPUTIME_ID`, SCHED_FIFO,
//! `sched_setaffinity`, `mlockall`). Elsewhere the crate builds on portable fallbacks: `std`
//! sleeps and `Instant` for the clock, no thread CPU time (0), and every [`rt`] step refused
//! as not supported (see [`clock`] and [`rt`]).
//!
//! ```
//! use dfac_executive::{Config, Executive, Lockstep, TaskSpec, TaskTable};
//!
//! // A control law is a plain `step`; the bus carries its input and output between frames.
//! struct Gain(f64);
//! impl Gain {
//!     fn step(&mut self, x: f64) -> f64 { self.0 * x }
//! }
//! struct Bus { sensor: f64, command: f64 }
//!
//! let mut law = Gain(2.0);
//! let mut adapter = |_frame: u64, bus: &mut Bus| bus.command = law.step(bus.sensor);
//! let table = TaskTable::<Bus, 4>::builder()
//!     .task(TaskSpec::new("law", 1), &mut adapter)
//!     .build()
//!     .unwrap();
//! let mut exec = Executive::new(table, Lockstep::new(), Config::default());
//! let mut bus = Bus { sensor: 0.0, command: 0.0 };
//! for i in 0..3 {
//!     bus.sensor = i as f64;        // the plant's frame i releases the executive
//!     exec.run_frame(&mut bus);
//!     assert_eq!(bus.command, 2.0 * i as f64);
//! }
//! ```
#![deny(missing_docs)]
// Unsafe code only for the libc calls of `clock` and `rt` and the prefetch instruction of
// `prefetch`, each block with its SAFETY comment.
#![deny(unsafe_code)]

pub mod analysis;
#[allow(unsafe_code)]
pub mod clock;
pub mod evidence;
mod exec;
pub mod markdown;
#[allow(unsafe_code)]
mod prefetch;
pub mod report;
#[allow(unsafe_code)]
pub mod rt;
pub mod task;
pub mod telemetry;
pub mod trace;

use core::time::Duration;

pub use clock::{Clock, ClockKind, Lockstep, Monotonic, SpinStats};
pub use evidence::Counters;
pub use exec::{
    Config, CpuTime, Executive, FrameOutcome, Injection, OverrunPolicy, Preemption, Prewarm,
    UnknownTask, WorstFrame,
};
pub use report::{PendingMbpta, TimingReport};
pub use task::{LetIo, OnError, TableError, Task, TaskError, TaskSpec, TaskTable};

/// The executive's base frame period (100 ms by default, as the paper's T).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FramePeriod(Duration);

/// A frame period that is not strictly positive.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error("frame period must be > 0, got {0:?}")]
pub struct ZeroPeriod(pub Duration);

impl FramePeriod {
    /// A period, refused when zero.
    pub fn new(period: Duration) -> Result<Self, ZeroPeriod> {
        if period.is_zero() {
            Err(ZeroPeriod(period))
        } else {
            Ok(Self(period))
        }
    }

    /// The period as a `Duration`.
    pub fn get(self) -> Duration {
        self.0
    }
}

impl Default for FramePeriod {
    fn default() -> Self {
        Self(Duration::from_millis(100))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_period_refused_default_is_100ms() {
        assert!(FramePeriod::new(Duration::ZERO).is_err());
        assert_eq!(FramePeriod::default().get(), Duration::from_millis(100));
    }
}
