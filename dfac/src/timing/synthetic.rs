//! The `synthetic` task set: CPU-burning tasks of calibrated length.

use std::time::Instant;

use dfac_executive::{Task, TaskError};

/// Names, periods (frames) and target execution times (us) of the synthetic set.
pub(super) const SYNTHETIC: [(&str, u32, f64); 6] = [
    ("syn1", 1, 5.0),
    ("syn2", 1, 10.0),
    ("syn3", 2, 20.0),
    ("syn4", 2, 15.0),
    ("syn5", 4, 50.0),
    ("syn6", 4, 30.0),
];

/// A fixed number of iterations of a 64-bit LCG: deterministic work, no memory traffic.
#[inline(never)]
pub(super) fn burn(iterations: u64, seed: u64) -> u64 {
    let mut x = seed;
    for _ in 0..iterations {
        x = x
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        x = std::hint::black_box(x);
    }
    x
}

pub(super) struct Burner {
    pub(super) iterations: u64,
    pub(super) sink: u64,
}

impl Task<u64> for Burner {
    #[inline]
    fn run(&mut self, frame: u64, bus: &mut u64) -> Result<(), TaskError> {
        self.sink = burn(self.iterations, self.sink ^ frame);
        *bus ^= self.sink;
        Ok(())
    }
}

/// ns per burn iteration: the fastest of several timed batches.
pub(super) fn calibrate() -> f64 {
    let n = 200_000;
    let mut best = f64::INFINITY;
    let mut sink = 0u64;
    for _ in 0..15 {
        let t = Instant::now();
        sink ^= burn(n, sink);
        best = best.min(t.elapsed().as_nanos() as f64 / n as f64);
    }
    std::hint::black_box(sink);
    best.max(0.01)
}
