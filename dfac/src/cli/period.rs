//! The wall-clock frame period and the controller's offset, checked in one place for every
//! command that takes them: `dfac timing --period-ms` and the PIL's `--period-ms` /
//! `--offset-ms` (`dfac pil --wall-clock`, `dfac plant`, `dfac controller`).

/// The frame periods accepted, ms, inclusive.
///
/// Down to 10 us: `dfac timing` studies release jitter at sub-ms frames, and nothing in the
/// PIL breaks there (the plant's executive catches up, the controller's skips, and the link
/// policies count the late and missing frames), so the PIL takes the same floor. Up to 10 s:
/// one period is the PIL loop's end-to-end latency and its latency histograms end at 10 s
/// (`pil::HIST_MAX_NS`); a longer frame's latencies would be clamped, and no timing study
/// needs one (the flight frame is 100 ms).
pub const PERIOD_MS: [f64; 2] = [0.01, 10_000.0];

/// `--period-ms` in ns, or why it is refused (naming the flag and the value).
pub fn period_ns(period_ms: f64) -> Result<u64, String> {
    let [lo, hi] = PERIOD_MS;
    if !(period_ms.is_finite() && (lo..=hi).contains(&period_ms)) {
        return Err(format!(
            "--period-ms {period_ms}: must be in [{lo}, {hi}] ms"
        ));
    }
    Ok((period_ms * 1e6) as u64)
}

/// `--period-ms` and `--offset-ms` in ns: the controller's release after the plant's, half
/// the period unless given, at or after the plant's and before the next frame.
pub fn period_offset_ns(period_ms: f64, offset_ms: Option<f64>) -> Result<(u64, u64), String> {
    let period = period_ns(period_ms)?;
    let offset_ms = offset_ms.unwrap_or(period_ms / 2.0);
    let bad =
        || format!("--offset-ms {offset_ms}: must be >= 0 and below the period ({period_ms} ms)");
    if !(offset_ms.is_finite() && offset_ms >= 0.0 && offset_ms < period_ms) {
        return Err(bad());
    }
    let offset = (offset_ms * 1e6) as u64;
    // Below the period in ms can still truncate to the period in ns.
    if offset >= period {
        return Err(bad());
    }
    Ok((period, offset))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn period_boundaries() {
        let rows: &[(f64, Option<u64>)] = &[
            (0.01, Some(10_000)),
            (0.009_999, None),
            (1.0, Some(1_000_000)),
            (100.0, Some(100_000_000)),
            (10_000.0, Some(10_000_000_000)),
            (10_000.001, None),
            (0.0, None),
            (-1.0, None),
            (f64::NAN, None),
            (f64::INFINITY, None),
        ];
        for &(ms, want) in rows {
            let got = period_ns(ms);
            assert_eq!(got.as_ref().ok().copied(), want, "{ms}: {got:?}");
            if let Err(m) = got {
                assert!(m.starts_with(&format!("--period-ms {ms}: ")), "{m}");
            }
        }
    }

    #[test]
    fn offset_boundaries() {
        type Row = (f64, Option<f64>, Option<(u64, u64)>);
        let rows: &[Row] = &[
            (100.0, None, Some((100_000_000, 50_000_000))),
            (100.0, Some(0.0), Some((100_000_000, 0))),
            (100.0, Some(99.999), Some((100_000_000, 99_999_000))),
            (100.0, Some(100.0), None),
            (100.0, Some(-0.001), None),
            (100.0, Some(f64::NAN), None),
            (0.01, None, Some((10_000, 5_000))),
            // Below the period in ms, equal to it in ns.
            (1.000_000_000_5, Some(1.000_000_000_1), None),
        ];
        for &(period, offset, want) in rows {
            let got = period_offset_ns(period, offset);
            assert_eq!(got.clone().ok(), want, "{period} {offset:?}: {got:?}");
            if let (Err(m), Some(o)) = (got, offset) {
                assert!(m.starts_with(&format!("--offset-ms {o}: ")), "{m}");
            }
        }
        // A bad period is named before the offset.
        let m = period_offset_ns(0.0, Some(5.0)).unwrap_err();
        assert!(m.starts_with("--period-ms 0: "), "{m}");
    }
}
