//! Time and Earth: epoch parsing, uniform Earth rotation from GMST, geodetic coordinates and
//! a low-precision mean Sun (for the local time of the ascending node).
//!
//! Earth rotation is uniform about J2000 z from the GMST at epoch, without precession or
//! nutation: adequate inside the control band, where a few arc-seconds of
//! frame error are invisible, and free of the EOP files a full GCRF-ITRF transform needs.
//! UTC is used as UT1 and TT (sub-minute differences move the field and density by a
//! negligible amount over 6 h).

use nalgebra::{Matrix3, Vector3};

use crate::{SimError, EARTH_RATE};

/// WGS-84 equatorial radius, m.
pub const R_EQUATOR: f64 = 6_378_137.0;
/// WGS-84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;

/// A UTC calendar epoch, kept as a Julian date split for precision.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Epoch {
    /// Julian day number at 0h of the day (x.5).
    jd0: f64,
    /// Seconds of day.
    sod: f64,
    year: i32,
    /// Day of year, 1-based.
    doy: u32,
}

fn days_from_civil(y: i32, m: u32, d: u32) -> i64 {
    // Howard Hinnant's days-from-civil, proleptic Gregorian, days since 1970-01-01.
    let y = if m <= 2 { y - 1 } else { y } as i64;
    let era = if y >= 0 { y } else { y - 399 } / 400;
    let yoe = y - era * 400;
    let mp = (m as i64 + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d as i64 - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

fn is_leap(y: i32) -> bool {
    (y % 4 == 0 && y % 100 != 0) || y % 400 == 0
}

impl Epoch {
    /// Parse `YYYY-MM-DDTHH:MM:SSZ` (seconds may have a fraction).
    pub fn parse(s: &str) -> Result<Self, SimError> {
        let bad = || SimError::config("plant.epoch", s, "must be YYYY-MM-DDTHH:MM:SSZ (UTC)");
        let body = s.strip_suffix('Z').ok_or_else(bad)?;
        let (date, time) = body.split_once('T').ok_or_else(bad)?;
        let d: Vec<&str> = date.split('-').collect();
        let t: Vec<&str> = time.split(':').collect();
        if d.len() != 3 || t.len() != 3 {
            return Err(bad());
        }
        let year: i32 = d[0].parse().map_err(|_| bad())?;
        let month: u32 = d[1].parse().map_err(|_| bad())?;
        let day: u32 = d[2].parse().map_err(|_| bad())?;
        let hh: u32 = t[0].parse().map_err(|_| bad())?;
        let mm: u32 = t[1].parse().map_err(|_| bad())?;
        let ss: f64 = t[2].parse().map_err(|_| bad())?;
        let mdays = [
            31,
            if is_leap(year) { 29 } else { 28 },
            31,
            30,
            31,
            30,
            31,
            31,
            30,
            31,
            30,
            31,
        ];
        if !(1900..=2100).contains(&year) {
            return Err(SimError::config(
                "plant.epoch",
                s,
                "year must be in [1900, 2100] (and the IGRF table covers 2000..2020)",
            ));
        }
        if !(1..=12).contains(&month)
            || day < 1
            || day > mdays[month as usize - 1]
            || hh > 23
            || mm > 59
            || !(0.0..60.0).contains(&ss)
        {
            return Err(bad());
        }
        let days = days_from_civil(year, month, day);
        let doy = (days - days_from_civil(year, 1, 1)) as u32 + 1;
        Ok(Self {
            jd0: days as f64 + 2_440_587.5,
            sod: hh as f64 * 3600.0 + mm as f64 * 60.0 + ss,
            year,
            doy,
        })
    }

    /// Julian date at `t` seconds after the epoch.
    pub fn jd(&self, t: f64) -> f64 {
        self.jd0 + (self.sod + t) / 86_400.0
    }

    /// (day of year 1-based, UT seconds of day) at `t` seconds after the epoch, for MSIS.
    /// Crossing the year end wraps to day 1 (runs are hours to days long).
    pub fn doy_ut(&self, t: f64) -> (u32, f64) {
        let s = self.sod + t;
        let days = (s / 86_400.0).floor();
        let year_len = if is_leap(self.year) { 366 } else { 365 };
        let doy = (self.doy as i64 - 1 + days as i64).rem_euclid(year_len) as u32 + 1;
        (doy, s - days * 86_400.0)
    }

    /// Decimal year at `t` (year + (doy - 1 + fraction of day) / days in year).
    pub fn decimal_year(&self, t: f64) -> f64 {
        let (doy, ut) = self.doy_ut(t);
        let year_len = if is_leap(self.year) { 366.0 } else { 365.0 };
        self.year as f64 + (doy as f64 - 1.0 + ut / 86_400.0) / year_len
    }

    /// Days since 2000-01-01 12:00 (J2000.0) at `t`, split to keep precision.
    fn days_j2000(&self, t: f64) -> f64 {
        (self.jd0 - 2_451_545.0) + (self.sod + t) / 86_400.0
    }

    /// Greenwich mean sidereal angle at `t`, rad (IAU 1982, linear term).
    pub fn gmst(&self, t: f64) -> f64 {
        let d0 = self.jd0 - 2_451_545.0 + self.sod / 86_400.0;
        let deg = 280.460_618_37 + 360.985_647_366_29 * d0;
        deg.to_radians().rem_euclid(std::f64::consts::TAU) + EARTH_RATE * t
    }

    /// Right ascension of the mean Sun at `t`, rad (Astronomical Almanac low precision).
    pub fn mean_sun_ra(&self, t: f64) -> f64 {
        let n = self.days_j2000(t);
        (280.460 + 0.985_647_4 * n)
            .to_radians()
            .rem_euclid(std::f64::consts::TAU)
    }
}

/// Earth-fixed to J2000 rotation R_E of eq. 5 at Earth angle `theta`.
pub fn r_earth(theta: f64) -> Matrix3<f64> {
    let (s, c) = theta.sin_cos();
    r_earth_sin_cos(s, c)
}

/// [`r_earth`] from the sine and cosine of the Earth angle.
#[inline]
pub fn r_earth_sin_cos(s: f64, c: f64) -> Matrix3<f64> {
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Geodetic (latitude rad, longitude rad, height m) of an Earth-fixed position (WGS-84,
/// [`geodetic_lat_height`]'s closed form).
pub fn geodetic(r: &Vector3<f64>) -> (f64, f64, f64) {
    let lon = r.y.atan2(r.x);
    let (lat, h) = geodetic_lat_height(r);
    (lat, lon, h)
}

/// The geodetic latitude (rad) and height (m) of an Earth-fixed position, WGS-84, in closed
/// form: Vermeille (2011), "An analytical method to transform geocentric into geodetic
/// coordinates", J. Geodesy 85, eq. 14-21 (one cube root, four square roots, one arctangent;
/// valid outside the ellipsoid's evolute, i.e. everywhere more than ~50 km from the centre).
/// Agrees with [`geodetic_lat_height_iterated`] within 5e-9 m and 1e-15 rad over 150-1000 km
/// (test `closed_form_geodetic_matches_the_iteration`), at a fifth of its cost.
#[inline]
pub fn geodetic_lat_height(r: &Vector3<f64>) -> (f64, f64) {
    let (lat, h, _) = geodetic_lat_height_sin_cos(r);
    (lat, h)
}

/// [`geodetic_lat_height`] with the latitude's sine and cosine, which the closed form has
/// without trigonometry: lat = 2 atan2(z, d + hypot(d, z)) is the half-angle form of
/// atan2(z, d), so sin lat = z / hypot(d, z) and cos lat = d / hypot(d, z) (to rounding).
#[inline]
pub fn geodetic_lat_height_sin_cos(r: &Vector3<f64>) -> (f64, f64, (f64, f64)) {
    let e2 = WGS84_F * (2.0 - WGS84_F);
    let e4 = e2 * e2;
    let a2 = R_EQUATOR * R_EQUATOR;
    let rho2 = r.x * r.x + r.y * r.y;
    let p = rho2 / a2;
    let q = (1.0 - e2) / a2 * r.z * r.z;
    let rr = (p + q - e4) / 6.0;
    let s = e4 * p * q / (4.0 * rr * rr * rr);
    let t = (1.0 + s + (s * (2.0 + s)).sqrt()).cbrt();
    let u = rr * (1.0 + t + 1.0 / t);
    let v = (u * u + e4 * q).sqrt();
    let w = e2 * (u + v - q) / (2.0 * v);
    let k = (u + v + w * w).sqrt() - w;
    let d = k * rho2.sqrt() / (k + e2);
    let dz = (d * d + r.z * r.z).sqrt();
    let lat = 2.0 * r.z.atan2(d + dz);
    let h = (k + e2 - 1.0) / k * dz;
    (lat, h, (r.z / dz, d / dz))
}

/// The geodetic latitude and height by fixed-point iteration on the latitude (at most ten
/// rounds): the conversion before the closed form, kept as its test's reference.
///
/// A round that returns its own input latitude is a fixed point: every later round would
/// recompute the same latitude and height, so stopping there gives the ten-round result bit
/// for bit (at LEO that happens after about five rounds).
pub fn geodetic_lat_height_iterated(r: &Vector3<f64>) -> (f64, f64) {
    let e2 = WGS84_F * (2.0 - WGS84_F);
    let p = (r.x * r.x + r.y * r.y).sqrt();
    let mut lat = r.z.atan2(p * (1.0 - e2));
    let mut h = 0.0;
    for _ in 0..10 {
        let s = lat.sin();
        let n = R_EQUATOR / (1.0 - e2 * s * s).sqrt();
        h = p / lat.cos() - n;
        let next = r.z.atan2(p * (1.0 - e2 * n / (n + h)));
        if next == lat {
            break;
        }
        lat = next;
    }
    (lat, h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_latitudes_sine_and_cosine_are_its_own() {
        for (x, y, z) in [
            (6.6e6, 1.0e5, 2.0e5),
            (-1.2e6, 3.0e6, -5.7e6),
            (7.7e5, -2.0e4, 6.58e6),
            (4.0e6, 4.0e6, 0.0),
        ] {
            let r = Vector3::new(x, y, z);
            let (lat, h, (s, c)) = geodetic_lat_height_sin_cos(&r);
            assert_eq!((lat, h), geodetic_lat_height(&r));
            // Two roundings each against libm's sin and cos of the same latitude.
            assert!(
                (s - lat.sin()).abs() < 4.0 * f64::EPSILON,
                "{s} vs {}",
                lat.sin()
            );
            assert!(
                (c - lat.cos()).abs() < 4.0 * f64::EPSILON,
                "{c} vs {}",
                lat.cos()
            );
        }
    }

    #[test]
    fn epoch_parse_and_calendar() {
        let e = Epoch::parse("2009-11-01T00:00:00Z").unwrap();
        // JD of 2009-11-01 0h UTC is 2455136.5 (USNO tables).
        assert_eq!(e.jd(0.0), 2_455_136.5);
        assert_eq!(e.doy_ut(0.0), (305, 0.0));
        assert_eq!(e.doy_ut(86_400.0 * 1.5), (306, 43_200.0));
        assert!((e.decimal_year(0.0) - (2009.0 + 304.0 / 365.0)).abs() < 1e-12);
        for bad in [
            "2009-13-01T00:00:00Z",
            "2009-11-01 00:00:00",
            "2009-02-29T00:00:00Z",
            "x",
        ] {
            let msg = Epoch::parse(bad).unwrap_err().to_string();
            assert!(msg.contains("plant.epoch") && msg.contains(bad), "{msg}");
        }
    }

    #[test]
    fn gmst_at_j2000_and_rate() {
        let e = Epoch::parse("2000-01-01T12:00:00Z").unwrap();
        // GMST at J2000.0 is 280.46061837 deg by definition of the formula.
        assert!((e.gmst(0.0).to_degrees() - 280.460_618_37).abs() < 1e-9);
        let d = e.gmst(86_164.090_5) - e.gmst(0.0);
        // One sidereal day turns the Earth once, to the precision of the rate constant.
        assert!((d - std::f64::consts::TAU).abs() < 1e-6, "{d}");
    }

    #[test]
    fn closed_form_geodetic_matches_the_iteration() {
        let (mut dh, mut dlat) = (0.0f64, 0.0f64);
        for i in 0..=180 {
            let lat = (i as f64 - 90.0).to_radians();
            for h in [150e3, 255e3, 400e3, 1000e3] {
                for lon in [0.0f64, 1.0, -2.5] {
                    // The point at geodetic (lat, lon, h), from the ellipsoid's normal.
                    let e2 = WGS84_F * (2.0 - WGS84_F);
                    let n = R_EQUATOR / (1.0 - e2 * lat.sin().powi(2)).sqrt();
                    let r = Vector3::new(
                        (n + h) * lat.cos() * lon.cos(),
                        (n + h) * lat.cos() * lon.sin(),
                        (n * (1.0 - e2) + h) * lat.sin(),
                    );
                    let (a, b) = (geodetic_lat_height(&r), geodetic_lat_height_iterated(&r));
                    dlat = dlat.max((a.0 - b.0).abs());
                    dh = dh.max((a.1 - b.1).abs());
                    // Both against the point's own coordinates: the round-trip's round-off.
                    assert!(
                        (a.0 - lat).abs() < 1e-14 && (a.1 - h).abs() < 1e-8,
                        "{a:?} {lat} {h}"
                    );
                }
            }
        }
        // Round-off of 7e6 m quantities (ulp 9.3e-10 m) through a dozen operations: a few ulp
        // (measured 3.4e-9 m), ~1e-16 rad.
        assert!(dh < 5e-9, "height {dh:e} m");
        assert!(dlat < 1e-15, "latitude {dlat:e} rad");
    }

    #[test]
    fn geodetic_round_trip() {
        let e2 = WGS84_F * (2.0 - WGS84_F);
        for (lat, lon, h) in [(0.3, 1.0, 250e3), (-1.2, -2.0, 150e3), (1.5, 0.1, 400e3)] {
            let f: f64 = lat;
            let n = R_EQUATOR / (1.0 - e2 * f.sin().powi(2)).sqrt();
            let r = Vector3::new(
                (n + h) * f.cos() * f64::cos(lon),
                (n + h) * f.cos() * f64::sin(lon),
                (n * (1.0 - e2) + h) * f.sin(),
            );
            let (la, lo, hh) = geodetic(&r);
            assert!(
                (la - lat).abs() < 1e-12 && (lo - lon).abs() < 1e-12,
                "{la} {lo}"
            );
            assert!((hh - h).abs() < 1e-4, "{hh}");
        }
    }
}
