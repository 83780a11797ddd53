//! The ion thruster's envelope: does the along-track drag of a scenario stay inside the ITA's
//! thrust range, and from which altitude up does it?
//!
//! No control law compensates drag the thruster cannot produce, so a verdict on TABLE 1 must
//! say first whether the environment is inside the actuator envelope. The drag model is the
//! plant's own (NRLMSISE-00 at the scenario's activity, free-molecular drag, attitude on LORF)
//! along the initial orbit for one day, so the Earth turns beneath it through every longitude;
//! the short-term density variability is left out: the margin is there to cover it.

use crate::config::PlantConfig;
use crate::{Plant, SimError};

/// Share of the thrust range kept free for the density variability (5 % 1-sigma) and the
/// drag-free loop's own excursions: the drag must stay within 90 % of the ITA maximum.
pub const MARGIN: f64 = 0.10;

/// Time the drag is sampled over, s: a day of revolutions crosses every longitude.
const SPAN_S: f64 = 86_400.0;
/// Samples per revolution (every 4 deg of argument of latitude: the drag varies smoothly).
const PER_REV: usize = 90;
/// Search bracket and resolution of the lowest altitude, km.
const ALT_MIN_KM: f64 = 150.0;
const ALT_MAX_KM: f64 = 1000.0;
const ALT_TOL_KM: f64 = 0.1;

/// The along-track drag of a scenario against its ITA range.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ItaEnvelope {
    /// ITA thrust range [min, max], N.
    pub ita_range_n: [f64; 2],
    /// Smallest and largest along-track drag over a day of the initial orbit, N.
    pub drag_range_n: [f64; 2],
    /// The drag stays in [min / (1 - MARGIN), (1 - MARGIN) max] of the ITA range.
    pub inside: bool,
    /// Lowest mean altitude at which the peak drag stays within (1 - MARGIN) of the ITA
    /// maximum at the same activity, km (to 0.1 km); `None` if even 1000 km does not.
    pub lowest_altitude_km: Option<f64>,
}

/// Drag extremes over a day of the initial orbit of `cfg` at `altitude_km`, N.
fn drag_range(cfg: &PlantConfig, altitude_km: f64) -> Result<[f64; 2], SimError> {
    let mut c = cfg.clone();
    c.orbit.altitude_km = altitude_km;
    let plant = Plant::new(&c, 0)?;
    let revs = SPAN_S / plant.initial_period();
    let d = plant.drag_over_revolutions(revs, PER_REV);
    let lo = d.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = d.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Ok([lo, hi])
}

/// What [`ita_envelope`] reads of a scenario, as text: the epoch, orbit and gravity (the
/// initial state), the atmosphere, wind and aerodynamic model (the drag) and the ITA's range.
/// Not the spacecraft's mass or inertia, the sensors, the actuators' noise or the seed (the
/// drag is a force along the orbit with the attitude on LORF, from a plant at seed 0).
fn inputs(cfg: &PlantConfig) -> String {
    format!(
        "{:?}",
        (
            &cfg.epoch,
            &cfg.orbit,
            &cfg.gravity,
            &cfg.atmosphere,
            &cfg.wind,
            &cfg.aero,
            cfg.ita.thrust_range_mn,
        )
    )
}

/// Envelopes already evaluated in this process, by [`inputs`]: a campaign's runs share one
/// when they differ only in what the envelope does not read (it is about a fifth of a 6 h
/// run's cost). One slot per inputs: a worker wanting an envelope another is evaluating waits
/// for it instead of evaluating it again; other inputs go on in parallel. Cleared when full,
/// so a campaign over many orbits stays bounded.
type Slot = std::sync::Arc<std::sync::Mutex<Option<ItaEnvelope>>>;
static MEMO: std::sync::Mutex<Vec<(String, Slot)>> = std::sync::Mutex::new(Vec::new());
const MEMO_ENTRIES: usize = 64;

/// [`ita_envelope`] through a process-wide memo of its inputs: the same bits.
pub fn ita_envelope_memo(cfg: &PlantConfig) -> Result<ItaEnvelope, SimError> {
    let key = inputs(cfg);
    let slot = {
        let mut m = MEMO.lock().unwrap_or_else(|p| p.into_inner());
        match m.iter().find(|(k, _)| *k == key) {
            Some((_, s)) => s.clone(),
            None => {
                if m.len() >= MEMO_ENTRIES {
                    m.clear();
                }
                let s = Slot::default();
                m.push((key, s.clone()));
                s
            }
        }
    };
    let mut e = slot.lock().unwrap_or_else(|p| p.into_inner());
    if let Some(e) = *e {
        return Ok(e);
    }
    // An error leaves the slot empty: the next run with these inputs tries (and says) again.
    let v = ita_envelope(cfg)?;
    *e = Some(v);
    Ok(v)
}

/// The envelope of scenario `cfg`: its drag range, and the lowest altitude that keeps the
/// peak drag within (1 - [`MARGIN`]) of the ITA maximum (bisection: the density, and so the
/// drag at every point of the day's ground track, falls monotonically with altitude).
pub fn ita_envelope(cfg: &PlantConfig) -> Result<ItaEnvelope, SimError> {
    let [ita_min, ita_max] = cfg.ita.thrust_range_mn.map(|x| x * 1e-3);
    let limit = (1.0 - MARGIN) * ita_max;
    let drag = drag_range(cfg, cfg.orbit.altitude_km)?;
    let inside = drag[1] <= limit && drag[0] * (1.0 - MARGIN) >= ita_min;
    let fits = |h: f64| drag_range(cfg, h).map(|d| d[1] <= limit);
    let lowest = if fits(ALT_MIN_KM)? {
        Some(ALT_MIN_KM)
    } else if !fits(ALT_MAX_KM)? {
        None
    } else {
        // Invariant: lo does not fit, hi fits.
        let (mut lo, mut hi) = (ALT_MIN_KM, ALT_MAX_KM);
        if drag[1] <= limit {
            hi = cfg.orbit.altitude_km;
        } else {
            lo = cfg.orbit.altitude_km;
        }
        while hi - lo > ALT_TOL_KM {
            let mid = 0.5 * (lo + hi);
            if fits(mid)? {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        Some(hi)
    };
    Ok(ItaEnvelope {
        ita_range_n: [ita_min, ita_max],
        drag_range_n: drag,
        inside,
        lowest_altitude_km: lowest,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn default_config() -> PlantConfig {
        let t: toml::Table = toml::from_str(include_str!("../../scenarios/default.toml")).unwrap();
        t["plant"].clone().try_into().unwrap()
    }

    #[test]
    fn the_memo_keys_what_the_envelope_reads() {
        let base = default_config();
        // What a dispersion campaign varies and the envelope does not read: the same key, and
        // (evaluated without the memo) the same envelope bit for bit.
        let mut other = base.clone();
        other.spacecraft.mass_kg = 1100.0;
        other.spacecraft.inertia_kgm2[0] = 180.0;
        other.ita.scale_factor = 0.97;
        other.mta.scale_factors = [1.02; 8];
        other.gradiometer.readout_time_constant_s *= 2.0;
        assert_eq!(inputs(&base), inputs(&other));
        let low = |c: &PlantConfig| {
            let mut c = c.clone();
            c.orbit.altitude_km = 400.0; // thin air: a short bisection keeps the test fast
            c
        };
        assert_eq!(
            ita_envelope(&low(&base)).unwrap(),
            ita_envelope(&low(&other)).unwrap()
        );
        assert_eq!(
            ita_envelope_memo(&low(&other)).unwrap(),
            ita_envelope(&low(&base)).unwrap()
        );
        // What it reads: each changes the key.
        let mut k = Vec::new();
        for f in [
            |c: &mut PlantConfig| c.orbit.altitude_km += 1.0,
            |c: &mut PlantConfig| c.atmosphere.f107_daily = Some(180.0),
            |c: &mut PlantConfig| c.wind.scale = 0.5,
            |c: &mut PlantConfig| c.aero.energy_accommodation = 0.9,
            |c: &mut PlantConfig| c.ita.thrust_range_mn[1] = 21.0,
            |c: &mut PlantConfig| c.epoch = "2010-01-01T00:00:00Z".into(),
            |c: &mut PlantConfig| c.gravity.degree = 12,
        ] {
            let mut c = base.clone();
            f(&mut c);
            k.push(inputs(&c));
        }
        assert!(k.iter().all(|x| *x != inputs(&base)));
    }
}
