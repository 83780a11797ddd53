//! The `[report]` section of a scenario: the report's own settings, here as `dfac-sim` owns
//! `[plant]`; the scenario validates them.

use serde::{Deserialize, Serialize};

/// Spectral analysis of the results.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReportConfig {
    /// Initial transient excluded from spectra and statistics, s (at most half of a shorter
    /// run is excluded; the value used is recorded in `summary.json`).
    pub transient_s: f64,
    /// Welch segment length, samples (the largest power of two that fits is used for shorter
    /// runs, and recorded).
    pub welch_nperseg: usize,
    /// Welch segment length of the F0 PSD cells, samples: segments of at least two orbits, so
    /// that the orbital line (~0.19 mHz) lies above the first bin (the largest power of two that
    /// fits is used for shorter runs, and recorded). The F1 and F2 cells and the figures use
    /// `welch_nperseg`; the F0 RMS is computed over the whole analysed span, not from bins.
    pub f0_welch_nperseg: usize,
    /// Welch overlap as a fraction of the segment (0..0.9), for both estimates.
    pub welch_overlap: f64,
}
