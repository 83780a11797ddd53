//! The actuator envelope section of the report: is the environment inside what the ion
//! thruster can compensate? A TABLE 1 failure outside the envelope is a mission-design
//! finding (altitude against solar activity), not a control-law one, and the report says so
//! apart from the verdict.

use std::fmt::Write as _;

use serde::Serialize;

use dfac_sim::envelope::{ita_envelope_memo, ItaEnvelope, MARGIN};
use dfac_sim::PlantConfig;
use dfac_tasks::dfac::Counters;

use crate::Columns;

/// The envelope as the report states it.
#[derive(Clone, Debug, Serialize)]
pub struct Envelope {
    /// The drag model along a day of the initial orbit against the ITA range.
    #[serde(flatten)]
    pub model: ItaEnvelope,
    /// Share of the ITA maximum kept free, 0..1.
    pub margin: f64,
    /// Largest along-track drag in the run (truth, with the density variability), N.
    pub run_peak_drag_n: f64,
    /// Share of the run's frames whose along-track drag exceeds the ITA maximum.
    pub drag_above_ita_max_share: f64,
    /// Share of the frames whose ITA demand exceeded the ITA maximum (closed loop in this
    /// process; the DFAC's counter).
    pub demand_above_ita_max_share: Option<f64>,
    /// Share of the frames in which the MTAs could not give the lateral force demanded (the
    /// allocation drops lateral force first; the DFAC's counter), MTA design only.
    pub mta_force_dropped_share: Option<f64>,
    /// Geodetic altitude over the run [min, mean, max], km.
    pub altitude_km: [f64; 3],
}

impl Envelope {
    /// Evaluate the envelope of `plant` and the run's own drag and altitude (`frames` frames;
    /// the DFAC's `counters` when it ran in this process).
    pub fn new(
        plant: &PlantConfig,
        c: &Columns,
        counters: Option<Counters>,
        frames: u64,
    ) -> anyhow::Result<Self> {
        let model = ita_envelope_memo(plant)?;
        let n = c.drag_along.len().max(1) as f64;
        let ita_max = model.ita_range_n[1];
        let run_peak = c.drag_along.iter().copied().fold(0.0, f64::max);
        let above = c.drag_along.iter().filter(|&&d| d > ita_max).count() as f64 / n;
        let alt = &c.altitude;
        let alt_km = [
            alt.iter().copied().fold(f64::INFINITY, f64::min) * 1e-3,
            alt.iter().sum::<f64>() / alt.len().max(1) as f64 * 1e-3,
            alt.iter().copied().fold(f64::NEG_INFINITY, f64::max) * 1e-3,
        ];
        Ok(Self {
            model,
            margin: MARGIN,
            run_peak_drag_n: run_peak,
            drag_above_ita_max_share: above,
            demand_above_ita_max_share: counters
                .map(|k| k.ita_above_range as f64 / frames.max(1) as f64),
            mta_force_dropped_share: counters
                .filter(|_| plant.attitude_actuators == dfac_sim::config::AttitudeActuators::Mta)
                .map(|k| k.mta_force_dropped as f64 / frames.max(1) as f64),
            altitude_km: alt_km,
        })
    }

    /// The share of frames the ITA could not follow: the DFAC's demand where known, else the
    /// truth drag.
    pub fn above_share(&self) -> f64 {
        self.demand_above_ita_max_share
            .unwrap_or(self.drag_above_ita_max_share)
    }

    /// One sentence on where the lowest altitude lies at this activity.
    fn lowest(&self) -> String {
        match self.model.lowest_altitude_km {
            Some(h) => format!(
                "the drag stays within {:.0} % of the ITA maximum from {h:.1} km mean altitude up",
                100.0 * (1.0 - self.margin)
            ),
            None => "no altitude up to 1000 km keeps the drag within the ITA range".into(),
        }
    }

    /// The one-screen lines (two spaces of indent, as the rest of the summary).
    pub fn terminal(&self, activity: &str) -> String {
        let m = &self.model;
        let mut s = String::new();
        if m.inside {
            let _ = writeln!(
                s,
                "  ITA envelope: drag {:.2}..{:.2} mN (model, one day) inside {:.0}..{:.0} mN with {:.0} % margin; at `{activity}` activity {}",
                m.drag_range_n[0] * 1e3,
                m.drag_range_n[1] * 1e3,
                m.ita_range_n[0] * 1e3,
                m.ita_range_n[1] * 1e3,
                100.0 * self.margin,
                self.lowest()
            );
        } else {
            let _ = writeln!(
                s,
                "  OUTSIDE THE ACTUATOR ENVELOPE: along-track drag peaks at {:.2} mN in the run ({:.2} mN model) against the ITA's {:.0} mN; the ITA demand was above its range in {:.1} % of the frames",
                self.run_peak_drag_n * 1e3,
                m.drag_range_n[1] * 1e3,
                m.ita_range_n[1] * 1e3,
                100.0 * self.above_share()
            );
            let _ = writeln!(s, "  at `{activity}` activity {}", self.lowest());
        }
        s
    }

    /// The report.md section.
    pub fn markdown(&self, activity: &str) -> String {
        let m = &self.model;
        let mut s = String::from("## Actuator envelope\n\n");
        if !m.inside {
            s.push_str("**The environment is outside the actuator envelope**: no control law compensates drag the ion thruster cannot produce, so the TABLE 1 verdict below reflects the mission design (altitude against solar activity), not the DFAC.\n\n");
        }
        let _ = writeln!(
            s,
            "| quantity | value |\n|---|---|\n\
             | ITA thrust range | {:.1}..{:.1} mN |\n\
             | along-track drag, model over one day of the initial orbit (no variability) | {:.2}..{:.2} mN |\n\
             | along-track drag, peak in the run (with variability) | {:.2} mN |\n\
             | frames with the drag above the ITA maximum | {:.2} % |\n\
             | frames with the ITA demand above its range | {} |\n\
             | frames with the MTAs short of the lateral force demanded | {} |\n\
             | inside with {:.0} % margin | {} |\n\
             | lowest mean altitude inside with that margin at `{activity}` activity | {} |\n\
             | geodetic altitude over the run, min / mean / max | {:.1} / {:.1} / {:.1} km |\n",
            m.ita_range_n[0] * 1e3,
            m.ita_range_n[1] * 1e3,
            m.drag_range_n[0] * 1e3,
            m.drag_range_n[1] * 1e3,
            self.run_peak_drag_n * 1e3,
            100.0 * self.drag_above_ita_max_share,
            self.demand_above_ita_max_share
                .map_or("n/a (controller in another process)".into(), |x| format!(
                    "{:.2} %",
                    100.0 * x
                )),
            self.mta_force_dropped_share
                .map_or("n/a (as flown, or controller in another process)".into(), |x| {
                    format!("{:.2} %", 100.0 * x)
                }),
            100.0 * self.margin,
            if m.inside { "yes" } else { "**no**" },
            m.lowest_altitude_km
                .map_or("none up to 1000 km".into(), |h| format!("{h:.1} km")),
            self.altitude_km[0],
            self.altitude_km[1],
            self.altitude_km[2],
        );
        s
    }
}
