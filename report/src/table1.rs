//! TABLE 1 of the paper: the DFAC requirements, and judging a run's spectra against them.
//!
//! Bounds are on the root of the one-sided PSD per axis and band; F0 also bounds the RMS over
//! the band. Bands: F0 = f <= 5 mHz, F1 (MBW, eq. 1) = 5..100 mHz, F2 = 100 mHz..5 Hz.
//! A cell's measured value is the maximum root PSD over the Welch bins in the band (DC
//! excluded), its margin `20 log10(bound / measured)` dB (positive = met). F0's PSD cells come
//! from a Welch estimate with segments of at least two orbits; F0 also has an RMS cell that
//! includes the mean, computed over the whole analysed span (see [`judge`]).

use serde::Serialize;

use super::psd::Psd;

/// Band edges, Hz.
pub const F1_LO: f64 = 0.005;
/// Upper edge of the MBW, Hz.
pub const F1_HI: f64 = 0.1;

/// A requirement band.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Band {
    /// f <= 5 mHz.
    F0,
    /// 5 mHz .. 100 mHz (MBW).
    F1,
    /// 100 mHz .. Nyquist.
    F2,
}

impl Band {
    /// (lo, hi) in Hz for a series sampled at `fs`. F0 starts above DC.
    pub fn range(self, fs: f64) -> (f64, f64) {
        match self {
            Band::F0 => (f64::MIN_POSITIVE, F1_LO),
            Band::F1 => (F1_LO, F1_HI),
            Band::F2 => (F1_HI, fs / 2.0),
        }
    }
}

/// The four TABLE 1 variables.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Variable {
    /// Residual non-gravitational COM acceleration, LORF.
    A,
    /// Angular acceleration.
    OmegaDot,
    /// Rate with respect to LORF.
    DeltaOmega,
    /// Attitude with respect to LORF.
    Q,
}

impl Variable {
    /// All four, in TABLE 1 order.
    pub const ALL: [Variable; 4] = [
        Variable::A,
        Variable::OmegaDot,
        Variable::DeltaOmega,
        Variable::Q,
    ];

    /// Name as in the paper.
    pub fn name(self) -> &'static str {
        match self {
            Variable::A => "a",
            Variable::OmegaDot => "omega_dot",
            Variable::DeltaOmega => "delta_omega",
            Variable::Q => "q",
        }
    }

    /// Unit of the root PSD (the RMS unit drops the /rtHz), micro-units as in TABLE 1.
    pub fn unit(self) -> &'static str {
        match self {
            Variable::A => "um/s^2/rtHz",
            Variable::OmegaDot => "urad/s^2/rtHz",
            Variable::DeltaOmega => "urad/s/rtHz",
            Variable::Q => "urad/rtHz",
        }
    }

    /// Root-PSD bound in SI units per band; `None` = NA in TABLE 1.
    pub fn bound(self, band: Band) -> Option<f64> {
        let micro = match (self, band) {
            (Variable::A, Band::F0) => Some(35.0),
            (Variable::A, Band::F1) => Some(0.025),
            (Variable::A, Band::F2) => Some(0.2),
            (Variable::OmegaDot, Band::F0) => Some(70.0),
            (Variable::OmegaDot, Band::F1) => Some(0.025),
            (Variable::OmegaDot, Band::F2) => Some(0.025),
            (Variable::DeltaOmega, Band::F0) => Some(700.0),
            (Variable::DeltaOmega, Band::F1) => Some(0.5),
            (Variable::DeltaOmega, Band::F2) => None,
            (Variable::Q, Band::F0) => Some(26_000.0),
            (Variable::Q, Band::F1) => Some(7.9),
            (Variable::Q, Band::F2) => None,
        };
        micro.map(|m| m * 1e-6)
    }

    /// RMS bound over F0, SI units.
    pub fn rms_bound_f0(self) -> f64 {
        1e-6 * match self {
            Variable::A => 0.5,
            Variable::OmegaDot => 1.0,
            Variable::DeltaOmega => 10.0,
            Variable::Q => 370.0,
        }
    }

    /// The mask as (frequency, bound) steps for plots, SI units; NA bands are left out.
    pub fn mask(self, fs: f64, f_min: f64) -> (Vec<f64>, Vec<f64>) {
        let mut xs = Vec::new();
        let mut ys = Vec::new();
        for band in [Band::F0, Band::F1, Band::F2] {
            if let Some(b) = self.bound(band) {
                let (lo, hi) = band.range(fs);
                xs.extend([lo.max(f_min), hi]);
                ys.extend([b, b]);
            }
        }
        (xs, ys)
    }
}

/// The requirements table a run is judged against: the paper's TABLE 1 (the MTA design), or
/// the as-flown table (magnetic attitude control). Paper III.C says the flown configuration's
/// requirements were relaxed and the lateral COM motion left free, without giving values.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Requirements {
    /// TABLE 1 of the paper.
    #[default]
    Table1,
    /// As flown (ITA and magnetic torquers): TABLE 1 without the a rows of the lateral axes
    /// (no lateral drag-free control: the one relaxation the paper states). No public source
    /// gives the flown DFACS's relaxed attitude values, so every attitude row is TABLE 1's,
    /// unrelaxed: the report shows by how much the magnetic mode misses them (README,
    /// "As flown").
    AsFlown,
}

impl Requirements {
    /// Name for reports.
    pub fn name(self) -> &'static str {
        match self {
            Requirements::Table1 => "TABLE 1",
            Requirements::AsFlown => "as-flown table",
        }
    }

    /// One-line description for reports.
    pub fn describe(self) -> &'static str {
        match self {
            Requirements::Table1 => "TABLE 1 of the paper (the MTA design)",
            Requirements::AsFlown => {
                "the as-flown table (ITA and magnetic torquers: TABLE 1 without the lateral a rows; the attitude rows unrelaxed, no public relaxed values; README \"As flown\")"
            }
        }
    }

    /// Whether `variable` on `axis` (0..3) is required at all.
    pub fn required(self, variable: Variable, axis: usize) -> bool {
        !(self == Requirements::AsFlown && variable == Variable::A && axis != 0)
    }

    /// Root-PSD bound in SI units of `variable` on `axis` in `band`; `None` = not required.
    pub fn bound(self, variable: Variable, axis: usize, band: Band) -> Option<f64> {
        self.required(variable, axis)
            .then(|| variable.bound(band))
            .flatten()
    }

    /// F0 RMS bound, SI units (`None` where the variable-axis is not required).
    pub fn rms_bound_f0(self, variable: Variable, axis: usize) -> Option<f64> {
        self.required(variable, axis)
            .then(|| variable.rms_bound_f0())
    }

    /// The mask of `variable` as (frequency, bound) steps for plots (axis 0's bounds).
    pub fn mask(self, variable: Variable, fs: f64, f_min: f64) -> (Vec<f64>, Vec<f64>) {
        let mut xs = Vec::new();
        let mut ys = Vec::new();
        for band in [Band::F0, Band::F1, Band::F2] {
            if let Some(b) = self.bound(variable, 0, band) {
                let (lo, hi) = band.range(fs);
                xs.extend([lo.max(f_min), hi]);
                ys.extend([b, b]);
            }
        }
        (xs, ys)
    }
}

/// One judged cell of TABLE 1.
#[derive(Clone, Debug, Serialize)]
pub struct Cell {
    /// Variable.
    pub variable: Variable,
    /// Axis index 0..3 (x, y, z).
    pub axis: usize,
    /// Band.
    pub band: Band,
    /// Max root PSD in the band, SI units.
    pub measured: f64,
    /// Frequency of that maximum, Hz.
    pub at_hz: f64,
    /// Bound, SI units.
    pub bound: f64,
    /// 20 log10(bound / measured), dB.
    pub margin_db: f64,
    /// measured <= bound.
    pub pass: bool,
    /// For F0: RMS over the band (mean included, over the whole analysed span), its bound and
    /// pass.
    pub rms: Option<(f64, f64, bool)>,
}

/// Judge one variable-axis series in every band that has a bound.
///
/// `psd` is the main Welch estimate (F1, F2), `psd_f0` the long-segment one (F0 PSD cells:
/// its segments span at least two orbits, so the orbital line is resolved rather than sitting
/// below the first bin). `f0_rms` is the series' RMS over F0 (f <= 5 mHz, DC included, so a
/// constant offset such as the gradiometer bias left in `a` counts), computed directly over the
/// analysed span ([`super::lowpass`]), not from Welch bins: a Welch estimate removes each
/// segment's mean and, with segments shorter than the orbit, most of the orbital line with it.
pub fn judge(
    requirements: Requirements,
    variable: Variable,
    axis: usize,
    psd: &Psd,
    psd_f0: &Psd,
    fs: f64,
    f0_rms: f64,
) -> Vec<Cell> {
    let mut cells = Vec::new();
    for band in [Band::F0, Band::F1, Band::F2] {
        let Some(bound) = requirements.bound(variable, axis, band) else {
            continue;
        };
        let (lo, hi) = band.range(fs);
        let spectrum = if band == Band::F0 { psd_f0 } else { psd };
        let Some((at_hz, measured)) = spectrum.band_max_root(lo, hi) else {
            continue;
        };
        let rms = if band == Band::F0 {
            requirements
                .rms_bound_f0(variable, axis)
                .map(|b| (f0_rms, b, f0_rms <= b))
        } else {
            None
        };
        cells.push(Cell {
            variable,
            axis,
            band,
            measured,
            at_hz,
            bound,
            margin_db: 20.0 * (bound / measured).log10(),
            pass: measured <= bound,
            rms,
        });
    }
    cells
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn as_flown_drops_only_the_lateral_a_rows() {
        let bands = [Band::F0, Band::F1, Band::F2];
        for v in Variable::ALL {
            for axis in 0..3 {
                let lateral_a = v == Variable::A && axis != 0;
                for band in bands {
                    let t1 = Requirements::Table1.bound(v, axis, band);
                    let af = Requirements::AsFlown.bound(v, axis, band);
                    assert_eq!(t1, v.bound(band));
                    assert_eq!(
                        af,
                        if lateral_a { None } else { t1 },
                        "{v:?} {axis} {band:?}"
                    );
                }
                assert_eq!(
                    Requirements::AsFlown.rms_bound_f0(v, axis),
                    (!lateral_a).then(|| v.rms_bound_f0())
                );
            }
        }
    }
}
