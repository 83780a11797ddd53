//! Wall-clock processor-in-the-loop: the plant and the controller each on their own
//! rate-monotonic executive on `CLOCK_MONOTONIC`, against one epoch, exchanging frames over the
//! iceoryx2 wall-clock link (newest frame wins, see `dfac_ipc::transport::Link`).
//!
//! Time line of frame k (period T, default 100 ms = real time; controller offset default T/2):
//!
//! * plant release `epoch + k T`: take the newest command; apply it over `[t_{k-1}, t_k]`
//!   (zero-order hold), step the fine model, publish sensor frame k stamped with the release
//!   wake-up (the sample instant);
//! * controller release `epoch + k T + offset`: take the newest sensor frame, step the DFAC,
//!   publish command k stamped with the sample instant it answers.
//!
//! When every frame is on time this is the lockstep order exactly (command k answers sensor
//! frame k and is applied over `[t_k, t_{k+1}]`), so the command stream equals `dfac run`'s bit
//! for bit. Off-nominal frames follow fixed policies, each counted:
//!
//! Controller (sensor frame k due at its release k):
//! * **fresh** (frame k arrived): the DFAC steps on it ([`Kind::Measured`](crate::replay::Kind::Measured)).
//! * **missing** (nothing new) or **stale** (only frames older than k arrived; they are
//!   discarded: their instant has passed): the DFAC steps on an empty frame k, no valid
//!   measurement, so the embedded model predicts ([`Kind::Predicted`](crate::replay::Kind::Predicted)); time stays in step.
//! * **ahead** (a frame newer than k: the controller woke late): the DFAC steps through every
//!   frame number up to the newest, on the frames received (the link holds two) and
//!   predicted on the others; only the newest frame's command is sent.
//! * **gap**: frames between the last one taken and the newest were overwritten (the link
//!   keeps two) or released past (the controller overran): counted in frames; the DFAC steps
//!   predicted through the skipped frame numbers so its time base never slips.
//! * **safe mode**: after [`SAFE_AFTER`] frames in a row without a fresh frame, or at once when
//!   the liveness watch reports the plant dead, the controller latches safe mode (ITA at its
//!   last good thrust, MTAs zero, `mode::SAFE`) for the rest of the run; a dead or vanished
//!   plant then ends the run with an error (exit 4).
//!
//! Plant (command k-1 due at its release k):
//! * **fresh** (command k-1 arrived, now or kept from the release before): applied. A plant
//!   that woke late finds command k-1 together with k in the link (it holds two) and still
//!   applies k-1 over its own interval, keeping k for the next release.
//! * **stale** (only commands older than k-1 arrived, i.e. late): the newest of them is
//!   applied, counted.
//! * **ahead** (only a command newer than k-1): it is kept for its own interval, never
//!   applied early; the last applied command is held.
//! * **missing** (nothing new) or **repeat** (a frame number already applied): the last
//!   applied command is held (zero-order hold), counted.
//! * A dead or vanished controller before the last frame ends the run with an error.
//!
//! Nothing of ours on either real-time path does I/O or allocates: frames and per-frame stamps
//! go to buffers sized at start, the controller's log to a [`BackgroundRecorder`](crate::replay::BackgroundRecorder) thread,
//! liveness comes from a [`dfac_ipc::transport::PeerWatch`] thread; files are written after
//! the run. iceoryx2 0.10.0 allocates one small block per published sample (upstream issue
//! eclipse-iceoryx/iceoryx2#101); `tests/alloc_free.rs` counts both.

//!
//! The policies are pure state machines in [`policy`] (no clock, link or model), with a table
//! test per rule above; [`plant`](fn@plant) and [`controller`] do the I/O around them. So is
//! the parent's supervision of the two processes, in [`supervisor`].

use std::time::Duration;

use anyhow::Context;
use dfac_executive::{Config, CpuTime, OverrunPolicy};
use dfac_ipc::transport::mono_ns;

pub use crate::link::{link_section, LinkCounters, PlantLink, WallClock};

mod controller;
mod plant;
pub mod policy;
pub mod supervisor;

pub use controller::{
    controller, controller_section, lockstep_controller, ControllerLink, ControllerOutcome,
};
pub use plant::plant;
pub use policy::SAFE_AFTER;

/// How often the liveness watch polls the node registry.
pub const WATCH_EVERY: Duration = Duration::from_millis(10);

/// Upper bound of the latency histograms (10 s: far above any frame).
pub(crate) const HIST_MAX_NS: u64 = 10_000_000_000;

impl WallClock {
    pub(crate) fn check(&self) -> anyhow::Result<()> {
        anyhow::ensure!(self.period_ns > 0, "wall-clock period must be > 0 (got 0)");
        anyhow::ensure!(
            self.offset_ns < self.period_ns,
            "controller offset {} ns must be below the period {} ns",
            self.offset_ns,
            self.period_ns
        );
        Ok(())
    }

    /// The frame period on the wall.
    pub fn period(&self) -> Duration {
        Duration::from_nanos(self.period_ns)
    }

    /// The configuration of this side's wall-clock executive ([`crate::flight::config`]: the
    /// run's period and the chain deadline at [`crate::flight::CHAIN_DEADLINE_FRACTION`] of
    /// it). The plant's frame has a deadline of its own: its sensor frame must be out before
    /// the controller's release takes it, `deadline` = the controller's offset.
    pub(crate) fn config(
        &self,
        overrun: OverrunPolicy,
        deadline: Option<Duration>,
    ) -> anyhow::Result<Config> {
        let base = crate::flight::config(self.period()).context("wall-clock period")?;
        Ok(Config {
            overrun,
            cpu_time: CpuTime::PerTask,
            chain_deadline: deadline.or(base.chain_deadline),
            ..base
        })
    }

    /// Err when this side is ready only after its first release.
    pub(crate) fn ready_before(&self, first_release_ns: u64, who: &str) -> anyhow::Result<()> {
        let now = mono_ns();
        anyhow::ensure!(
            now < first_release_ns,
            "the {who} was ready {:.1} ms after its first release (epoch + offset): give a \
             longer start-up delay",
            (now - first_release_ns) as f64 / 1e6
        );
        Ok(())
    }
}
