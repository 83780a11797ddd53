//! Rate-monotonic cyclic executive (the executive issue). Knows nothing of GOCE.
//!
//! Placeholder crate in the workspace layout of ARCHITECTURE.md: the task table, clocks and
//! timing evidence are built by the executive issue. Until then it only defines the frame
//! period type shared by the runners.
#![deny(missing_docs)]

use core::time::Duration;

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
