//! Start-up figures of a closed-loop run: the largest attitude excursion during acquisition
//! and the time to steady state, from the truth q and Delta omega columns.
//!
//! Definitions:
//! - *acquisition*: frames 0 to the handover to fine pointing (the DFAC's `ACQUISITION` mode);
//!   without an acquisition, the report's transient;
//! - *settled at*: the last time any axis of |q| exceeds [`SETTLED_Q_RAD`] (0 if never);
//! - *steady at*: the later of the settled time and the handover: from then on the fine loops
//!   control and the attitude is within the threshold, so TABLE 1 statistics may start.

use serde::Serialize;

/// |q| threshold of steady state, rad: a tenth of eq. 12's 1 mrad small-angle premise, above
/// the fine-pointing loops' own peaks (~20-75 urad over hours, seeds 1-5) so that noise alone
/// does not count as unsettled, and below TABLE 1's 370 urad F0 RMS bound on q.
pub const SETTLED_Q_RAD: f64 = 100e-6;

/// The start-up figures (`summary.json` field `acquisition`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AcquisitionStats {
    /// Span the maxima are taken over (acquisition, or the transient without one), s.
    pub span_s: f64,
    /// The span is the DFAC's acquisition (false: the report's transient).
    pub acquisition: bool,
    /// Largest |q| per axis over the span, from frame 0, rad.
    pub max_q_rad: [f64; 3],
    /// Largest |Delta omega| per axis over the span, rad/s.
    pub max_delta_omega_rad_s: [f64; 3],
    /// The |q| threshold of steady state, rad.
    pub settled_q_rad: f64,
    /// Last time any axis of |q| exceeds the threshold, s (0 if never).
    pub settled_at_s: f64,
    /// Time to steady state: the later of `settled_at_s` and the handover, s.
    pub steady_at_s: f64,
}

/// The figures from truth columns with one value per frame after frame 0 (value k at
/// `(k + 1) dt`), the acquisition's length (`None`: no acquisition) and the report's transient.
pub fn analyse(
    q: &[Vec<f64>; 3],
    delta_omega: &[Vec<f64>; 3],
    dt: f64,
    acquisition_s: Option<f64>,
    transient_s: f64,
) -> AcquisitionStats {
    let n = q.iter().map(Vec::len).min().unwrap_or(0);
    let span_s = acquisition_s.unwrap_or(transient_s).max(0.0);
    let span = ((span_s / dt).round() as usize).min(n);
    let max_abs = |x: &[f64]| x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let max_q = std::array::from_fn(|c| max_abs(&q[c][..span]));
    let max_w = std::array::from_fn(|c| {
        let m = delta_omega[c].len().min(span);
        max_abs(&delta_omega[c][..m])
    });
    let last = (0..n)
        .rev()
        .find(|&k| q.iter().any(|a| a[k].abs() > SETTLED_Q_RAD));
    let settled_at_s = last.map_or(0.0, |k| (k + 1) as f64 * dt);
    AcquisitionStats {
        span_s,
        acquisition: acquisition_s.is_some(),
        max_q_rad: max_q,
        max_delta_omega_rad_s: max_w,
        settled_q_rad: SETTLED_Q_RAD,
        settled_at_s,
        steady_at_s: settled_at_s.max(acquisition_s.unwrap_or(0.0)),
    }
}

impl AcquisitionStats {
    /// One line for `report.md` and the terminal.
    pub fn line(&self) -> String {
        let q = self.max_q_rad.map(|v| v * 1e3);
        format!(
            "start-up: max |q| over the first {:.0} s ({}) x {:.3} y {:.3} z {:.3} mrad; |q| < {:.0} urad from {:.0} s, steady (fine pointing, settled) from {:.0} s",
            self.span_s,
            if self.acquisition {
                "acquisition"
            } else {
                "transient"
            },
            q[0],
            q[1],
            q[2],
            self.settled_q_rad * 1e6,
            self.settled_at_s,
            self.steady_at_s
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cols(f: impl Fn(usize, usize) -> f64, n: usize) -> [Vec<f64>; 3] {
        std::array::from_fn(|c| (0..n).map(|k| f(c, k)).collect())
    }

    #[test]
    fn maxima_over_the_acquisition_and_the_last_unsettled_time() {
        let dt = 0.1;
        // A decaying swing: 2 mrad on y at 5 s, then below 100 urad from sample 300 on, and a
        // larger value after the acquisition that must not count in its maximum.
        let q = cols(
            |c, k| match (c, k) {
                (1, 49) => -2e-3,
                (2, 299) => 1.5e-4,
                (0, 800) => 5e-3,
                _ => 1e-5,
            },
            1000,
        );
        let w = cols(|c, _| c as f64 * 1e-6, 1000);
        let s = analyse(&q, &w, dt, Some(50.0), 3600.0);
        assert!(s.acquisition);
        assert_eq!(s.max_q_rad, [1e-5, 2e-3, 1.5e-4]);
        assert_eq!(s.max_delta_omega_rad_s, [0.0, 1e-6, 2e-6]);
        // The excursion at sample 800 (t = 80.1 s) is the last above the threshold.
        assert!((s.settled_at_s - 80.1).abs() < 1e-9, "{s:?}");
        assert!((s.steady_at_s - 80.1).abs() < 1e-9);
        // Without an acquisition the span is the transient (clipped to the run).
        let s = analyse(&q, &w, dt, None, 3600.0);
        assert!(!s.acquisition);
        assert_eq!(s.max_q_rad, [5e-3, 2e-3, 1.5e-4]);
        // Settled early, handover late: steady at the handover.
        let calm = cols(|_, _| 1e-5, 1000);
        let s = analyse(&calm, &w, dt, Some(60.0), 3600.0);
        assert_eq!(s.settled_at_s, 0.0);
        assert_eq!(s.steady_at_s, 60.0);
        assert!(s.line().contains("steady"));
        // Empty columns give zeros, not a panic.
        let e = cols(|_, _| 0.0, 0);
        let s = analyse(&e, &e, dt, Some(10.0), 0.0);
        assert_eq!(s.max_q_rad, [0.0; 3]);
    }
}
