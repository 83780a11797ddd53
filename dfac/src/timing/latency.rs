//! The release-latency files: exact quantiles over every scheduled release, the 1 us
//! histogram (CSV and SVG) and every release's latency.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;

use dfac_executive::TimingReport;

use super::ExactLatency;
use crate::report::svg::{MaskShape, Plot, Scale, Series};

pub(super) fn exact(lat: &[u64]) -> ExactLatency {
    if lat.is_empty() {
        return ExactLatency::default();
    }
    let mut s = lat.to_vec();
    s.sort_unstable();
    let q = |p: f64| s[((p * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1];
    ExactLatency {
        count: s.len(),
        skipped_counted: 0,
        min_ns: s[0],
        p50_ns: q(0.5),
        p99_ns: q(0.99),
        p999_ns: q(0.999),
        max_ns: s[s.len() - 1],
        mean_ns: s.iter().map(|&v| v as f64).sum::<f64>() / s.len() as f64,
    }
}

/// 1 us bins, truncated as cyclictest's histogram: bin i counts latencies in [i, i+1) us.
pub(super) fn bins(lat: &[u64]) -> Vec<u64> {
    let max = lat.iter().copied().max().unwrap_or(0) / 1000;
    let mut b = vec![0u64; max as usize + 1];
    for &v in lat {
        b[(v / 1000) as usize] += 1;
    }
    b
}

pub(super) fn write_histogram(
    out: &Path,
    lat: &[u64],
    report: &TimingReport,
) -> anyhow::Result<()> {
    let b = bins(lat);
    let mut csv = String::from("bin_lo_us,bin_hi_us,count\n");
    for (i, c) in b.iter().enumerate() {
        let _ = writeln!(csv, "{},{},{}", i, i + 1, c);
    }
    crate::results::write(&out.join("release_latency.csv"), csv)
        .context("writing release_latency.csv")?;
    let mut raw = String::with_capacity(lat.len() * 8 + 16);
    raw.push_str("latency_ns\n");
    for v in lat {
        let _ = writeln!(raw, "{v}");
    }
    crate::results::write(&out.join("release_latency_frames.csv"), raw)
        .context("writing release_latency_frames.csv")?;
    // One bar per non-empty bin, from a base of 0.5 (a log axis cannot show zero); a NaN
    // point lifts the pen between bars.
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for (i, &c) in b.iter().enumerate().filter(|(_, &c)| c > 0) {
        let (lo, hi, c) = (i as f64, (i + 1) as f64, c as f64);
        xs.extend([lo, lo, hi, hi, hi]);
        ys.extend([0.5, c, c, 0.5, f64::NAN]);
    }
    let peak = b.iter().copied().max().unwrap_or(1).max(1) as f64;
    let r = &report.release_latency;
    let us = |ns: u64| ns as f64 / 1e3;
    let marker =
        |name: String, x: f64, shape| Series::mask(name, vec![x, x], vec![1.0, peak], shape);
    let plot = Plot::new(
        format!(
            "Release latency, {} frames at {} ms",
            lat.len(),
            report.frame_period_ns as f64 / 1e6
        ),
        "release latency (actual start - scheduled release), us (1 us bins)",
        "frames per bin",
    )
    .scales(Scale::Linear, Scale::Log10)
    .with_series(Series::line("release latency", xs, ys))
    .with_series(marker(
        format!("median {:.1} us", us(r.p50_ns)),
        us(r.p50_ns),
        MaskShape::Piecewise,
    ))
    .with_series(marker(
        format!("p99 {:.1} us", us(r.p99_ns)),
        us(r.p99_ns),
        MaskShape::Piecewise,
    ));
    plot.save(out.join("release_latency.svg"), crate::report::write_file)
        .context("writing release_latency.svg")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_truncate_to_whole_microseconds() {
        assert_eq!(bins(&[0, 999, 1000, 2999]), [2, 1, 1]);
    }

    #[test]
    fn exact_quantiles_nearest_rank() {
        let v: Vec<u64> = (1..=100).collect();
        let e = exact(&v);
        assert_eq!((e.min_ns, e.p50_ns, e.p99_ns, e.max_ns), (1, 50, 99, 100));
    }
}
