//! The PIL link's data: the wall-clock set-up of a side, what each side saw of the frames due
//! to it, the plant's end-to-end view, and their report section. Data and text only (no
//! processes, no clocks), so that the runner, the PIL processes and the report all use it
//! without importing one another.

use serde::{Deserialize, Serialize};

use dfac_executive::report::Distribution;
use dfac_executive::rt::RtConfig;

/// The wall-clock set-up of one side.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WallClock {
    /// Frame 0's release on `CLOCK_MONOTONIC`, ns (the same for both sides).
    pub epoch_ns: u64,
    /// Wall period of a frame, ns (100 ms: real time; shorter runs faster than real time).
    pub period_ns: u64,
    /// Controller release offset after the plant's, ns.
    pub offset_ns: u64,
    /// SCHED_FIFO, memory locking and CPU pinning of this side's executive thread.
    pub rt: RtConfig,
    /// Fault injection at the plant: sensor frames `[first, last]` are not published (a lost
    /// link), to exercise the controller's missing-frame and safe-mode policies.
    pub drop_sensor_frames: Option<[u64; 2]>,
    /// Fault injection at the plant: at release `[frame, ms]` the plant wakes `ms` late (as if
    /// preempted), to exercise the late-frame policies of both sides.
    pub late_plant: Option<[u64; 2]>,
    /// Overrun injection in the controller's DFAC tasks (`--overrun TASK:MS[@FRAME]`).
    #[serde(default)]
    pub overrun: Vec<crate::flight::Overrun>,
}

/// What one side saw of the frames due to it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinkCounters {
    /// Releases whose due frame had arrived.
    pub fresh: u64,
    /// Releases where only older frames than due had arrived (late).
    pub stale: u64,
    /// Releases where a newer frame than due had arrived (this side released late).
    pub ahead: u64,
    /// Releases with nothing new.
    pub missing: u64,
    /// Frames received whose number was already taken.
    pub repeated: u64,
    /// Frame numbers never seen (overwritten in the link or released past).
    pub gap_frames: u64,
    /// Frames superseded by a newer one in the same release.
    pub superseded: u64,
}

impl LinkCounters {
    /// Every due frame was on time.
    pub fn clean(&self) -> bool {
        self.stale == 0
            && self.ahead == 0
            && self.missing == 0
            && self.repeated == 0
            && self.gap_frames == 0
    }
}

/// The plant's view of a wall-clock run: commands due and the end-to-end latency.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlantLink {
    /// Wall-clock set-up.
    pub wall_clock: WallClock,
    /// Commands due at the plant's releases.
    pub commands: LinkCounters,
    /// Sensor sample (plant wake-up for frame k) to command k applied (the wake-up of the
    /// plant release that applies it, normally the next): the loop's end-to-end latency,
    /// every command applied (fresh or late) that answered a measured frame.
    pub end_to_end: Distribution,
    /// Sensor sample to command k published by the controller.
    pub sample_to_command: Distribution,
    /// Sensor sample to sensor frame published (the plant's own step).
    pub sample_to_publish: Distribution,
}

pub(crate) fn counters_row(name: &str, c: &LinkCounters) -> String {
    format!(
        "| {name} | {} | {} | {} | {} | {} | {} | {} |\n",
        c.fresh, c.stale, c.ahead, c.missing, c.repeated, c.gap_frames, c.superseded
    )
}

pub(crate) const COUNTERS_HEADER: &str = "| frames due | fresh | stale | ahead | missing | repeated | gap frames | superseded |\n|---|---|---|---|---|---|---|---|\n";

/// The report section of the plant's link in a wall-clock run.
pub fn link_section(l: &PlantLink) -> String {
    let w = &l.wall_clock;
    let mut s = String::from("\n## Wall-clock PIL link\n\n");
    s.push_str(&format!(
        "Frame period {} ms on `CLOCK_MONOTONIC`, controller released {} ms after the plant; \
         commands not on time are held (zero-order hold), policies in `src/pil.rs`.\n\n",
        w.period_ns as f64 / 1e6,
        w.offset_ns as f64 / 1e6
    ));
    if let Some([a, b]) = w.drop_sensor_frames {
        s.push_str(&format!(
            "Fault injected: sensor frames {a}..={b} were not published.\n\n"
        ));
    }
    if let Some([f, ms]) = w.late_plant {
        s.push_str(&format!(
            "Fault injected: the plant woke {ms} ms late at frame {f}.\n\n"
        ));
    }
    s.push_str(COUNTERS_HEADER);
    s.push_str(&counters_row("commands at the plant", &l.commands));
    s.push_str(&format!(
        "\nAll commands on time: **{}**.\n\n",
        if l.commands.clean() { "yes" } else { "no" }
    ));
    s.push_str("| us | count | min | p50 | p99 | p99.99 | max | mean |\n|---|---|---|---|---|---|---|---|\n");
    s.push_str(&dfac_executive::markdown::dist_row(
        "sample to command applied (end to end)",
        &l.end_to_end,
    ));
    s.push_str(&dfac_executive::markdown::dist_row(
        "sample to command published",
        &l.sample_to_command,
    ));
    s.push_str(&dfac_executive::markdown::dist_row(
        "sample to sensor frame published",
        &l.sample_to_publish,
    ));
    s.push_str("\nPer frame: `link.csv`.\n");
    s
}
