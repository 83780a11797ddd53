//! Seeded random streams (ARCHITECTURE.md, Determinism).
//!
//! Each noise source draws from its own xoshiro256++ stream (Blackman & Vigna 2019) whose
//! 256-bit state is SHA-256 of the run seed and a stable stream name, so adding or removing a
//! source never changes the others, and the same seed gives bit-identical noise on any host.
//! xoshiro256++ rather than a ChaCha stream: a noise source needs statistical quality, not
//! unpredictability, and a draw costs a quarter of ChaCha8's (the fine model makes ~35 normal
//! draws a frame; BENCHMARKS.md "Speed levers"). The normals are rand_distr's ziggurat.

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;
use sha2::{Digest, Sha256};

/// Derives named streams from one run seed.
#[derive(Clone, Copy, Debug)]
pub struct Streams {
    seed: u64,
}

impl Streams {
    /// Streams for run seed `seed`.
    pub fn new(seed: u64) -> Self {
        Self { seed }
    }

    /// The Gaussian stream called `name`.
    pub fn gauss(&self, name: &str) -> Gauss {
        let mut h = Sha256::new();
        h.update(b"dfac-stream-v1\0");
        h.update(self.seed.to_le_bytes());
        h.update(name.as_bytes());
        Gauss(Xoshiro256PlusPlus::from_seed(h.finalize().into()))
    }

    /// One sample uniform in [0, 1) from the stream called `name` (a constant of the run, e.g.
    /// a residual magnetisation): the stream's first 53 bits.
    pub fn uniform(&self, name: &str) -> f64 {
        let mut g = self.gauss(name);
        (rand::RngCore::next_u64(&mut g.0) >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// Standard normal samples from one stream.
#[derive(Clone, Debug)]
pub struct Gauss(Xoshiro256PlusPlus);

impl Gauss {
    /// Next N(0, 1) sample.
    #[inline]
    pub fn sample(&mut self) -> f64 {
        StandardNormal.sample(&mut self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_independent() {
        let s = Streams::new(7);
        let a: Vec<f64> = (0..4)
            .map({
                let mut g = s.gauss("a");
                move |_| g.sample()
            })
            .collect();
        let a2: Vec<f64> = (0..4)
            .map({
                let mut g = Streams::new(7).gauss("a");
                move |_| g.sample()
            })
            .collect();
        let b = Streams::new(7).gauss("b").sample();
        let other_seed = Streams::new(8).gauss("a").sample();
        assert_eq!(a, a2);
        assert_ne!(a[0], b);
        assert_ne!(a[0], other_seed);
    }
}
