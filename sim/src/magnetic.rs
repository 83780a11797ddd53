//! Main geomagnetic field: IGRF-14, our own spherical-harmonic evaluator.
//!
//! The IGRF of tobari 0.2.0 was found wrong against ppigrf, so the field is evaluated here from the
//! IGRF-14 coefficient table (public data, `sim/data/igrf14_2000_2015.txt`, taken from the file
//! ppigrf ships) and validated against ppigrf on stored vectors (`tests/igrf.rs`). Coefficients
//! are interpolated linearly in elapsed time between the 5-year epochs, as ppigrf does.
//! Schmidt semi-normalised Legendre functions without the Condon-Shortley phase.

use nalgebra::Vector3;

use crate::SimError;

const TABLE: &str = include_str!("../data/igrf14_2000_2015.txt");
/// IGRF reference radius, m.
const A_REF: f64 = 6_371_200.0;
const N_MAX: usize = 13;
const N_EPOCHS: usize = 4;
const EPOCH_YEARS: [i32; N_EPOCHS] = [2000, 2005, 2010, 2015];
const NC: usize = (N_MAX + 1) * (N_MAX + 2) / 2;

#[inline]
fn idx(n: usize, m: usize) -> usize {
    n * (n + 1) / 2 + m
}

/// Days from 1970-01-01 to 1 January of `y` (Gregorian).
fn jan1_days(y: i32) -> f64 {
    let y1 = (y - 1) as i64;
    (365 * (y as i64 - 1970) + (y1 / 4 - 1969 / 4) - (y1 / 100 - 1969 / 100)
        + (y1 / 400 - 1969 / 400)) as f64
}

/// IGRF main field, coefficients resolved once for the run's date.
#[derive(Clone, Debug)]
pub struct Igrf {
    degree: usize,
    g: [f64; NC],
    h: [f64; NC],
    /// Secular variation per day, to follow the date during long runs.
    gd: [f64; NC],
    hd: [f64; NC],
    day0: f64,
    // Recursion constants: sqrt((n-1)^2 - m^2) and sqrt(n^2 - m^2), sqrt((2n-1)/(2n)).
    k1: [f64; NC],
    k2: [f64; NC],
    ks: [f64; N_MAX + 1],
}

impl Igrf {
    /// Dates the coefficient table serves, days since 1970: 2000-01-01 to 2020-01-01 (the last
    /// 5 years on the 2010-2015 secular variation).
    pub fn date_range() -> (f64, f64) {
        (jan1_days(EPOCH_YEARS[0]), jan1_days(2020))
    }

    /// Field truncated at `degree` (1..13) around the date `days_since_1970` (UTC days), valid
    /// for dates 2000..2020.
    pub fn new(degree: usize, days_since_1970: f64) -> Result<Self, SimError> {
        let mut table = [[[0.0f64; 2]; N_EPOCHS]; NC];
        for (i, line) in TABLE.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let err = |reason: &str| SimError::Igrf {
                line: i + 1,
                reason: reason.to_string(),
            };
            let f: Vec<f64> = line
                .split_whitespace()
                .map(|x| x.parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| err("not a number"))?;
            if f.len() != 2 + 2 * N_EPOCHS {
                return Err(err("wrong column count"));
            }
            let (n, m) = (f[0] as usize, f[1] as usize);
            if n == 0 || n > N_MAX || m > n {
                return Err(err("degree/order out of range"));
            }
            for e in 0..N_EPOCHS {
                table[idx(n, m)][e] = [f[2 + 2 * e], f[3 + 2 * e]];
            }
        }
        let days: Vec<f64> = EPOCH_YEARS.iter().map(|&y| jan1_days(y)).collect();
        let (first, last) = Self::date_range();
        if !(first..=last).contains(&days_since_1970) {
            return Err(SimError::config(
                "plant.epoch",
                format!("{days_since_1970:.1} days after 1970"),
                "IGRF table covers 2000-01-01..2020-01-01",
            ));
        }
        // Bracketing epochs; past 2015 the 2010-2015 trend is extrapolated (IGRF SV).
        let k = (0..N_EPOCHS - 1)
            .rev()
            .find(|&k| days_since_1970 >= days[k])
            .unwrap_or(0)
            .min(N_EPOCHS - 2);
        let span = days[k + 1] - days[k];
        let w = (days_since_1970 - days[k]) / span;
        let mut s = Self {
            degree,
            g: [0.0; NC],
            h: [0.0; NC],
            gd: [0.0; NC],
            hd: [0.0; NC],
            day0: days_since_1970,
            k1: [0.0; NC],
            k2: [0.0; NC],
            ks: [0.0; N_MAX + 1],
        };
        for (c, row) in table.iter().enumerate() {
            let (a, b) = (row[k], row[k + 1]);
            s.g[c] = (1.0 - w) * a[0] + w * b[0];
            s.h[c] = (1.0 - w) * a[1] + w * b[1];
            s.gd[c] = (b[0] - a[0]) / span;
            s.hd[c] = (b[1] - a[1]) / span;
        }
        for n in 1..=N_MAX {
            s.ks[n] = ((2 * n - 1) as f64 / (2 * n) as f64).sqrt();
            for m in 0..=n {
                let (nf, mf) = (n as f64, m as f64);
                s.k1[idx(n, m)] = ((nf - 1.0).powi(2) - mf * mf).max(0.0).sqrt();
                s.k2[idx(n, m)] = (nf * nf - mf * mf).max(0.0).sqrt();
            }
        }
        Ok(s)
    }

    /// Field at geocentric radius `r` (m), colatitude `theta` and east longitude `phi` (rad),
    /// `dt_days` after the date given at construction: (B_r outward, B_theta southward,
    /// B_phi eastward), nT.
    pub fn spherical(&self, r: f64, theta: f64, phi: f64, dt_days: f64) -> [f64; 3] {
        let (st, ct) = theta.sin_cos();
        let mut p = [0.0f64; NC];
        let mut dp = [0.0f64; NC];
        p[0] = 1.0;
        for n in 1..=self.degree {
            for m in 0..=n {
                let i = idx(n, m);
                if m == n {
                    let j = idx(n - 1, n - 1);
                    if n == 1 {
                        p[i] = st;
                        dp[i] = ct;
                    } else {
                        p[i] = self.ks[n] * st * p[j];
                        dp[i] = self.ks[n] * (ct * p[j] + st * dp[j]);
                    }
                } else {
                    let j = idx(n - 1, m);
                    let (pm2, dpm2) = if n >= m + 2 {
                        (p[idx(n - 2, m)], dp[idx(n - 2, m)])
                    } else {
                        (0.0, 0.0)
                    };
                    let two_n1 = (2 * n - 1) as f64;
                    p[i] = (two_n1 * ct * p[j] - self.k1[i] * pm2) / self.k2[i];
                    dp[i] = (two_n1 * (ct * dp[j] - st * p[j]) - self.k1[i] * dpm2) / self.k2[i];
                }
            }
        }
        // sin, cos of m phi once per order, not once per (n, m): the same calls on the same
        // arguments, so the same bits.
        let mut sc = [(0.0f64, 0.0f64); N_MAX + 1];
        for (m, x) in sc.iter_mut().enumerate().take(self.degree + 1) {
            *x = (m as f64 * phi).sin_cos();
        }
        let ratio = A_REF / r;
        let mut rn = ratio * ratio; // (a/r)^(n+2) starts at n = 1 with ^3 below
        let (mut br, mut bt, mut bp) = (0.0, 0.0, 0.0);
        for n in 1..=self.degree {
            rn *= ratio;
            let (mut sr, mut stt, mut sp) = (0.0, 0.0, 0.0);
            for (m, &(sm, cm)) in sc.iter().enumerate().take(n + 1) {
                let i = idx(n, m);
                let g = self.g[i] + self.gd[i] * dt_days;
                let h = self.h[i] + self.hd[i] * dt_days;
                let gc = g * cm + h * sm;
                sr += gc * p[i];
                stt += gc * dp[i];
                sp += m as f64 * (-g * sm + h * cm) * p[i];
            }
            br += (n as f64 + 1.0) * rn * sr;
            bt -= rn * stt;
            bp -= rn * sp;
        }
        // B_phi = -(1/sin theta) dV/dphi / r; finite at the poles for a smooth field (the m = 1
        // terms carry a sin theta factor), so guard only the exact pole.
        let bp = if st.abs() > 1e-12 { bp / st } else { 0.0 };
        [br, bt, bp]
    }

    /// Field at an Earth-fixed position (m), Earth-fixed Cartesian axes, tesla.
    pub fn field_ef(&self, r_ef: &Vector3<f64>, dt_days: f64) -> Vector3<f64> {
        let r = r_ef.norm();
        let theta = (r_ef.z / r).clamp(-1.0, 1.0).acos();
        let phi = r_ef.y.atan2(r_ef.x);
        let [br, bt, bp] = self.spherical(r, theta, phi, dt_days);
        let (st, ct) = theta.sin_cos();
        let (sp, cp) = phi.sin_cos();
        let e_r = Vector3::new(st * cp, st * sp, ct);
        let e_t = Vector3::new(ct * cp, ct * sp, -st);
        let e_p = Vector3::new(-sp, cp, 0.0);
        (br * e_r + bt * e_t + bp * e_p) * 1e-9
    }

    /// Days since 1970 of the construction date.
    pub fn day0(&self) -> f64 {
        self.day0
    }
}
