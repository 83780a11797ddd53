//! Timing evidence, recorded on the real-time path without allocating.
//!
//! Every buffer is sized when the executive is built: HdrHistograms with fixed bounds
//! (`1 ns ..= max`, 3 significant digits) and auto-resize off, so a value is counted in a
//! bucket that already exists and a value above the bound is clamped to it (and counted as
//! saturated) instead of growing the histogram; raw execution-time samples for the pWCET go to
//! a fixed ring that keeps the most recent `capacity` of them. Counters are plain integers,
//! never throttled.

use hdrhistogram::Histogram;

/// Significant decimal digits kept by every histogram.
pub const SIGFIG: u8 = 3;

/// A fixed-bounds histogram of nanoseconds that never resizes.
#[derive(Clone, Debug)]
pub struct NsHistogram {
    hist: Histogram<u64>,
    saturated: u64,
}

impl NsHistogram {
    /// Allocates the buckets for `0..=max_ns` (`max_ns >= 2`).
    pub fn new(max_ns: u64) -> Self {
        let mut hist = Histogram::new_with_bounds(1, max_ns.max(2), SIGFIG)
            .expect("bounds 1..max with 3 digits are valid");
        hist.auto(false);
        Self { hist, saturated: 0 }
    }

    /// Counts one value; above the bound it is clamped and counted as saturated.
    #[inline]
    pub fn record(&mut self, ns: u64) {
        if ns > self.hist.high() {
            self.saturated += 1;
        }
        self.hist.saturating_record(ns);
    }

    /// The underlying histogram.
    pub fn histogram(&self) -> &Histogram<u64> {
        &self.hist
    }

    /// Values clamped to the upper bound.
    pub fn saturated(&self) -> u64 {
        self.saturated
    }

    /// Number of buckets (constant over the histogram's life: it never resizes).
    pub fn buckets(&self) -> usize {
        self.hist.distinct_values()
    }
}

/// The most recent `capacity` samples, in a buffer allocated once.
#[derive(Clone, Debug)]
pub struct SampleRing {
    buf: Vec<u64>,
    capacity: usize,
    next: usize,
    total: u64,
}

impl SampleRing {
    /// A ring of `capacity` samples (allocated now).
    pub fn new(capacity: usize) -> Self {
        Self {
            buf: Vec::with_capacity(capacity),
            capacity,
            next: 0,
            total: 0,
        }
    }

    /// Stores a sample, overwriting the oldest when full; never allocates.
    #[inline]
    pub fn push(&mut self, v: u64) {
        self.total += 1;
        if self.capacity == 0 {
            return;
        }
        if self.buf.len() < self.capacity {
            self.buf.push(v); // within the reserved capacity: no allocation
        } else {
            self.buf[self.next] = v;
        }
        self.next = (self.next + 1) % self.capacity;
    }

    /// Samples kept, oldest first.
    pub fn to_vec(&self) -> Vec<u64> {
        if self.buf.len() < self.capacity {
            self.buf.clone()
        } else {
            let mut v = self.buf[self.next..].to_vec();
            v.extend_from_slice(&self.buf[..self.next]);
            v
        }
    }

    /// Samples ever pushed (kept or overwritten).
    pub fn total(&self) -> u64 {
        self.total
    }
}

/// Evidence for one task.
#[derive(Clone, Debug)]
pub struct TaskEvidence {
    /// Execution time, wall clock (`CLOCK_MONOTONIC`), ns.
    pub wall: NsHistogram,
    /// Execution time, thread CPU time, ns (when measured).
    pub cpu: Option<NsHistogram>,
    /// Raw wall execution times for the pWCET estimate.
    pub samples: SampleRing,
    /// Releases run.
    pub releases: u64,
    /// Releases whose wall execution time exceeded the budget.
    pub budget_violations: u64,
    /// Releases that returned a `TaskError`.
    pub errors: u64,
    /// The last error's text.
    pub last_error: Option<&'static str>,
}

/// Evidence of one LET task's rate group (its own thread in the preemptive mode).
#[derive(Clone, Debug)]
pub struct GroupEvidence {
    /// Release latency: start of the job - its scheduled release, ns.
    pub latency: NsHistogram,
    /// Response time: end of the job - its scheduled release, ns.
    pub response: NsHistogram,
    /// Jobs released.
    pub releases: u64,
    /// Jobs not finished by their deadline (output not published).
    pub deadline_misses: u64,
    /// Releases not made because the previous job still ran (cycle slips).
    pub cycle_slips: u64,
}

/// Frame counters; never throttled.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Counters {
    /// Frames run.
    pub frames: u64,
    /// Frames at whose end the next release had already passed.
    pub overruns: u64,
    /// Releases dropped by the overrun policy (never run).
    pub skipped: u64,
    /// Frames run late, back to back, by the catch-up policy.
    pub late: u64,
    /// Task releases over budget (all tasks).
    pub budget_violations: u64,
    /// Telemetry events dropped because the queue was full.
    pub telemetry_dropped: u64,
    /// Overrun and budget log events suppressed by throttling (the counters above still count
    /// every one).
    pub log_suppressed: u64,
    /// Task releases that returned an error (all tasks).
    #[serde(default)]
    pub task_errors: u64,
    /// LET jobs that missed their deadline (all LET tasks).
    #[serde(default)]
    pub deadline_misses: u64,
    /// LET releases not made because the previous job still ran.
    #[serde(default)]
    pub cycle_slips: u64,
    /// The first frame in safe mode (a task error under the safe-mode policy).
    #[serde(default)]
    pub safe_mode_from: Option<u64>,
}

/// All evidence of one executive.
#[derive(Clone, Debug)]
pub struct Evidence {
    /// Per task, in priority order.
    pub tasks: Vec<TaskEvidence>,
    /// Frame release latency: actual start - scheduled release, ns.
    pub latency: NsHistogram,
    /// Frame response time: end of the frame's last task - scheduled release, ns.
    pub response: NsHistogram,
    /// Per LET task, in the table's LET order.
    pub groups: Vec<GroupEvidence>,
    /// Counters.
    pub counters: Counters,
}

impl Evidence {
    /// Allocates everything for `n` tasks.
    pub fn new(n: usize, lets: usize, max_ns: u64, samples: usize, cpu: bool) -> Self {
        let tasks = (0..n)
            .map(|_| TaskEvidence {
                wall: NsHistogram::new(max_ns),
                cpu: cpu.then(|| NsHistogram::new(max_ns)),
                samples: SampleRing::new(samples),
                releases: 0,
                budget_violations: 0,
                errors: 0,
                last_error: None,
            })
            .collect();
        let groups = (0..lets)
            .map(|_| GroupEvidence {
                latency: NsHistogram::new(max_ns),
                response: NsHistogram::new(max_ns),
                releases: 0,
                deadline_misses: 0,
                cycle_slips: 0,
            })
            .collect();
        Self {
            tasks,
            latency: NsHistogram::new(max_ns),
            response: NsHistogram::new(max_ns),
            groups,
            counters: Counters::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_never_resizes_and_counts_saturation() {
        let mut h = NsHistogram::new(1_000_000);
        let buckets = h.buckets();
        for v in [0, 1, 999, 1_000_000, 5_000_000, u64::MAX] {
            h.record(v);
        }
        assert_eq!(h.buckets(), buckets);
        assert_eq!(h.saturated(), 2);
        assert_eq!(h.histogram().len(), 6);
    }

    #[test]
    fn ring_keeps_most_recent_in_order() {
        let mut r = SampleRing::new(3);
        for v in 1..=5 {
            r.push(v);
        }
        assert_eq!(r.to_vec(), [3, 4, 5]);
        assert_eq!(r.total(), 5);
        let mut r = SampleRing::new(4);
        r.push(7);
        assert_eq!(r.to_vec(), [7]);
    }
}
