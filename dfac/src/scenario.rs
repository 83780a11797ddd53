//! Scenarios: the embedded default (`scenarios/default.toml`), a user's file merged over it, and
//! a few command-line overrides.
//!
//! The default file is the single source of every parameter value and its provenance; a user
//! file states only what differs. Merging happens on the TOML tree, then the whole tree is
//! deserialised with unknown keys refused, so a misspelt key in a user file is an error that
//! names it rather than a silently ignored line.

use serde::{Deserialize, Serialize};

use dfac_sim::config::SolarPreset;
use dfac_sim::{PlantConfig, SimError};

/// The embedded default scenario.
pub const DEFAULT_TOML: &str = include_str!("../../scenarios/default.toml");

/// A whole scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// What to run.
    pub run: RunConfig,
    /// How to judge it.
    pub report: ReportConfig,
    /// The fine model's parameters.
    pub plant: PlantConfig,
    /// The flight software's tuning.
    pub dfac: DfacScenario,
}

/// Eigenvalue sets of the DFAC loops (z-domain, real, inside the unit disk); every gain is
/// computed from them at start-up and the closed loops are checked (paper section V.C).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DfacScenario {
    /// ML1 linear axes (3).
    pub ml1_linear_eigenvalues: [f64; 3],
    /// ML1 angular axes (3).
    pub ml1_angular_eigenvalues: [f64; 3],
    /// ML2 attitude observer (5).
    pub ml2_eigenvalues: [f64; 5],
    /// ML3 orbit observer at the GPS period (4).
    pub ml3_eigenvalues: [f64; 4],
    /// Attitude control law (2).
    pub attitude_eigenvalues: [f64; 2],
    /// What the flight software believes about the spacecraft.
    pub nominal: NominalScenario,
    /// Start-up on fast attitude loops and the handover to the sets above.
    pub acquisition: AcquisitionScenario,
    /// The as-flown magnetic attitude law's tuning (used only with `run.mode = "as-flown"`).
    pub magnetic: MagneticScenario,
}

/// `[dfac.magnetic]`: the as-flown law (`dfac_tasks::magnetic`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MagneticScenario {
    /// Largest angular acceleration the attitude law may demand per axis, urad/s^2.
    pub max_attitude_accel_urad_s2: f64,
}

/// The spacecraft as the flight software knows it (`[dfac.nominal]`): design values, which the
/// plant's truth (`[plant]`) may differ from by knowledge errors. Interface limits (ITA range,
/// slew and resolution, MTA maximum, GPS period and latency: the receiver's interface) are specifications and come from `[plant]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NominalScenario {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Principal inertias (the embedded model is diagonal), kg m^2.
    pub inertia_kgm2: [f64; 3],
    /// Thrust per unit ITA command (K_t of eq. 8).
    pub ita_scale_factor: f64,
    /// Believed angle of the ITA thrust from body +x, deg.
    pub ita_misalignment_deg: f64,
    /// Believed direction of that tilt about body x, deg (0 = towards +y).
    pub ita_misalignment_azimuth_deg: f64,
    /// Believed point of application of the ITA thrust, body axes, m.
    pub ita_position_m: [f64; 3],
    /// MTA rings' distance from the COM along x, m.
    pub mta_arm_m: f64,
    /// MTA ring radius, m.
    pub mta_radius_m: f64,
    /// MTA cant, deg.
    pub mta_cant_deg: f64,
    /// Thrust per unit command of each MTA (K_m of eq. 8).
    pub mta_scale_factors: [f64; dfac_ipc::N_MTA],
}

/// `[dfac.acquisition]`: the attitude loops' start-up sets and the fixed handover timeline,
/// in seconds from ML2's start (`dfac_tasks::acquisition`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AcquisitionScenario {
    /// Off: the fine-pointing sets from the first frame (the behaviour before acquisition).
    pub enabled: bool,
    /// ML2 set during acquisition (5).
    pub ml2_eigenvalues: [f64; 5],
    /// Attitude-law set during acquisition (2).
    pub attitude_eigenvalues: [f64; 2],
    /// Averaging window of the fast ML2's d_q, ending at `seed_s`, s.
    pub bias_window_s: f64,
    /// When the fine ML2 is started beside the fast loops from their estimates, s.
    pub seed_s: f64,
    /// When the fine ML2 and attitude law take over, s.
    pub handover_s: f64,
}

/// Run length and seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Name used in the results folder.
    pub name: String,
    /// Simulated duration, s.
    pub duration_s: f64,
    /// Seed of every random stream.
    pub seed: u64,
    /// Attitude actuators: the paper's MTA design or the magnetic torquers as flown.
    pub mode: Spacecraft,
}

/// `run.mode`: which spacecraft flies, and which requirements table judges it (named for what
/// it selects; the TOML key and `--mode` keep their names).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Spacecraft {
    /// The paper's design: ITA along track, eight MTAs for lateral force and torque, judged
    /// against TABLE 1.
    #[default]
    MtaDesign,
    /// As flown 2009-2013 (paper III.C): ITA along track, three magnetic torquers for attitude,
    /// no MTAs (lateral COM motion free), judged against the as-flown table.
    AsFlown,
}

impl Spacecraft {
    /// The plant's attitude actuators for this mode.
    pub fn actuators(self) -> dfac_sim::config::AttitudeActuators {
        match self {
            Spacecraft::MtaDesign => dfac_sim::config::AttitudeActuators::Mta,
            Spacecraft::AsFlown => dfac_sim::config::AttitudeActuators::Torquers,
        }
    }

    /// The requirements table a run of this mode is judged against.
    pub fn requirements(self) -> dfac_report::table1::Requirements {
        match self {
            Spacecraft::MtaDesign => dfac_report::table1::Requirements::Table1,
            Spacecraft::AsFlown => dfac_report::table1::Requirements::AsFlown,
        }
    }

    /// The name used in scenario files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Spacecraft::MtaDesign => "mta-design",
            Spacecraft::AsFlown => "as-flown",
        }
    }
}

/// Spectral analysis of the results (`[report]`).
pub use dfac_report::ReportConfig;

/// A scenario that cannot be used, with the key, value and what is allowed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// Not valid TOML.
    #[error("{source_name}: not valid TOML: {message}")]
    Syntax {
        /// File name (or "default").
        source_name: String,
        /// The parser's message, with line and column.
        message: String,
    },
    /// Valid TOML with an unknown key or a value of the wrong type.
    #[error("{source_name}: {key}: {message}")]
    Schema {
        /// File name.
        source_name: String,
        /// Dotted path of the offending key.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A value outside its range.
    #[error("{key} = {value}: {expected}")]
    Range {
        /// Dotted key.
        key: String,
        /// The value.
        value: String,
        /// What is allowed.
        expected: String,
    },
    /// A plant parameter outside its range.
    #[error(transparent)]
    Plant(#[from] SimError),
    /// The DFAC refuses the tuning (the message names the key and the value).
    #[error("{0}")]
    Dfac(String),
}

/// Command-line overrides applied after the file.
#[derive(Clone, Debug, Default)]
pub struct Overrides {
    /// `--duration`, s.
    pub duration_s: Option<f64>,
    /// `--seed`.
    pub seed: Option<u64>,
    /// `--solar`.
    pub solar: Option<SolarPreset>,
    /// `--mode`.
    pub mode: Option<Spacecraft>,
    /// `--wind`.
    pub wind: Option<dfac_sim::config::WindModelName>,
    /// `--aero`.
    pub aero: Option<dfac_sim::config::AeroModelName>,
}

/// How far the truth's mass and principal inertias may be from the flight software's nominal
/// values, as a factor either way ([`Scenario::validate`]).
pub const MAX_KNOWLEDGE_RATIO: f64 = 2.0;

/// A closed range check that names the key.
fn range(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ScenarioError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ScenarioError::Range {
            key: key.to_string(),
            value: v.to_string(),
            expected: format!("must be in [{lo}, {hi}]"),
        })
    }
}

fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

fn parse_table(text: &str, source_name: &str) -> Result<toml::Table, ScenarioError> {
    text.parse::<toml::Table>()
        .map_err(|e| ScenarioError::Syntax {
            source_name: source_name.to_string(),
            message: e.to_string().trim_end().to_string(),
        })
}

impl Scenario {
    /// The embedded default.
    pub fn default_scenario() -> Self {
        Self::load(None, &Overrides::default()).expect("the embedded default scenario is valid")
    }

    /// Load `user = Some((text, name))` merged over the default, apply overrides, validate.
    pub fn load(user: Option<(&str, &str)>, overrides: &Overrides) -> Result<Self, ScenarioError> {
        let mut tree = parse_table(DEFAULT_TOML, "default scenario")?;
        let source_name = match user {
            Some((text, name)) => {
                merge(&mut tree, parse_table(text, name)?);
                name
            }
            None => "default scenario",
        };
        let mut s: Scenario =
            serde_path_to_error::deserialize(toml::Value::Table(tree)).map_err(|e| {
                ScenarioError::Schema {
                    source_name: source_name.to_string(),
                    key: e.path().to_string(),
                    message: e.inner().to_string(),
                }
            })?;
        if let Some(d) = overrides.duration_s {
            s.run.duration_s = d;
        }
        if let Some(seed) = overrides.seed {
            s.run.seed = seed;
        }
        // An override that changes the physics or the mode is added to the run's name, so that
        // every output naming the scenario says which run it is (the folder, the report, the
        // summary, the terminal): `goce-255km-mean-24h.solar-extreme`. Duration and seed are
        // printed beside the name already.
        let mut tags: Vec<String> = Vec::new();
        if let Some(mode) = overrides.mode {
            if mode != s.run.mode {
                tags.push(mode.name().into());
            }
            s.run.mode = mode;
        }
        s.plant.attitude_actuators = s.run.mode.actuators();
        if let Some(w) = overrides.wind {
            if w != s.plant.wind.model {
                tags.push(format!("wind-{}", w.name()));
            }
            s.plant.wind.model = w;
        }
        if let Some(a) = overrides.aero {
            if a != s.plant.aero.model {
                tags.push(format!("aero-{}", a.name()));
            }
            s.plant.aero.model = a;
        }
        if let Some(solar) = overrides.solar {
            // A preset on the command line means that preset's activity, whatever the file says.
            let a = &mut s.plant.atmosphere;
            if a.activity() != solar.activity() {
                tags.push(format!("solar-{}", solar.name()));
            }
            a.solar = solar;
            a.f107_daily = None;
            a.f107_81day = None;
            a.ap = None;
        }
        for t in tags {
            s.run.name = format!("{}.{t}", s.run.name);
        }
        s.validate()?;
        Ok(s)
    }

    /// Check ranges; the error names the key.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        // At least one frame, at most 30 days.
        range(
            "run.duration_s",
            self.run.duration_s,
            dfac_ipc::FRAME_PERIOD_S,
            30.0 * 86_400.0,
        )?;
        range(
            "report.transient_s",
            self.report.transient_s,
            0.0,
            30.0 * 86_400.0,
        )?;
        range("report.welch_overlap", self.report.welch_overlap, 0.0, 0.9)?;
        // The report needs 16 samples after the transient, which is at most half the run.
        range(
            "run.duration_s",
            self.run.duration_s,
            32.0 * dfac_ipc::FRAME_PERIOD_S,
            30.0 * 86_400.0,
        )?;
        // The resolved scenario is written as TOML, whose integers are i64.
        if self.run.seed > i64::MAX as u64 {
            return Err(ScenarioError::Range {
                key: "run.seed".into(),
                value: self.run.seed.to_string(),
                expected: format!("must be in [0, {}]", i64::MAX),
            });
        }
        for (key, n) in [
            ("report.welch_nperseg", self.report.welch_nperseg),
            ("report.f0_welch_nperseg", self.report.f0_welch_nperseg),
        ] {
            if !(16..=1 << 24).contains(&n) {
                return Err(ScenarioError::Range {
                    key: key.into(),
                    value: n.to_string(),
                    expected: "must be in [16, 16777216]".into(),
                });
            }
        }
        if self.run.name.is_empty()
            || !self
                .run
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        {
            return Err(ScenarioError::Range {
                key: "run.name".into(),
                value: format!("{:?}", self.run.name),
                expected: "must be non-empty ASCII letters, digits, '-', '_' or '.'".into(),
            });
        }
        // The timeline's order (window <= seed < handover) is checked by the DFAC, keyed.
        let a = &self.dfac.acquisition;
        range("dfac.acquisition.handover_s", a.handover_s, 0.0, 86_400.0)?;
        range("dfac.acquisition.seed_s", a.seed_s, 0.0, 86_400.0)?;
        range(
            "dfac.acquisition.bias_window_s",
            a.bias_window_s,
            0.0,
            86_400.0,
        )?;
        self.plant.validate()?;
        self.dfac_config()?;
        self.knowledge()?;
        Ok(())
    }

    /// The truth may differ from what the flight software believes by knowledge errors, not by
    /// any amount: the DFAC's gains come from `[dfac.nominal]`, so a mass or a principal
    /// inertia of `[plant]` more than [`MAX_KNOWLEDGE_RATIO`] times off its nominal value
    /// puts the closed loop outside its design (a truth inertia of 0.001 kg m^2 against the
    /// nominal 2800 spun the attitude up to NaN in 59 s). The factor was flown at both ends
    /// for a day in both modes (docs/scenarios.md).
    fn knowledge(&self) -> Result<(), ScenarioError> {
        let (p, n) = (&self.plant.spacecraft, &self.dfac.nominal);
        let mut pairs = vec![(
            "plant.spacecraft.mass_kg".to_string(),
            p.mass_kg,
            "dfac.nominal.mass_kg".to_string(),
            n.mass_kg,
        )];
        for k in 0..3 {
            pairs.push((
                format!("plant.spacecraft.inertia_kgm2[{k}]"),
                p.inertia_kgm2[k],
                format!("dfac.nominal.inertia_kgm2[{k}]"),
                n.inertia_kgm2[k],
            ));
        }
        for (key, truth, nkey, nominal) in pairs {
            let r = truth / nominal;
            if !(r.is_finite() && (1.0 / MAX_KNOWLEDGE_RATIO..=MAX_KNOWLEDGE_RATIO).contains(&r)) {
                return Err(ScenarioError::Range {
                    key,
                    value: truth.to_string(),
                    expected: format!(
                        "must be within a factor {MAX_KNOWLEDGE_RATIO} of {nkey} = {nominal} \
                         (the DFAC's gains assume the nominal: beyond that the closed loop is \
                         outside its design; change both to fly another spacecraft)"
                    ),
                });
            }
        }
        Ok(())
    }

    /// The flight software's configuration: the eigenvalue sets of `[dfac]`, the spacecraft it
    /// believes in (`[dfac.nominal]`) and the interface limits of `[plant]` (ITA range, slew,
    /// resolution, MTA maximum, GPS period and latency: the receiver's interface). The truth's misalignments, offsets, products of
    /// inertia and noise stay unknown to it.
    pub fn dfac_config(&self) -> Result<dfac_tasks::DfacConfig, ScenarioError> {
        let p = &self.plant;
        let d = &self.dfac;
        let nom = &d.nominal;
        let range =
            |key: &str, v: f64, lo: f64, hi: f64| range(&format!("dfac.nominal.{key}"), v, lo, hi);
        range("mass_kg", nom.mass_kg, 1.0, 1e5)?;
        for (k, v) in nom.inertia_kgm2.iter().enumerate() {
            range(&format!("inertia_kgm2[{k}]"), *v, 1e-3, 1e6)?;
        }
        range("ita_scale_factor", nom.ita_scale_factor, 0.5, 1.5)?;
        range("ita_misalignment_deg", nom.ita_misalignment_deg, 0.0, 10.0)?;
        range(
            "ita_misalignment_azimuth_deg",
            nom.ita_misalignment_azimuth_deg,
            -360.0,
            360.0,
        )?;
        for (k, v) in nom.ita_position_m.iter().enumerate() {
            range(&format!("ita_position_m[{k}]"), *v, -10.0, 10.0)?;
        }
        range("mta_arm_m", nom.mta_arm_m, 0.01, 10.0)?;
        range("mta_radius_m", nom.mta_radius_m, 0.01, 10.0)?;
        range("mta_cant_deg", nom.mta_cant_deg, 1.0, 89.0)?;
        self::range(
            "dfac.magnetic.max_attitude_accel_urad_s2",
            d.magnetic.max_attitude_accel_urad_s2,
            1e-3,
            1e4,
        )?;
        for (k, v) in nom.mta_scale_factors.iter().enumerate() {
            range(&format!("mta_scale_factors[{k}]"), *v, 0.5, 1.5)?;
        }
        // B of eq. 8 per unit command: the design geometry times each scale factor.
        let mut b_mta = dfac_sim::actuators::MtaGeometry::design(
            nom.mta_arm_m,
            nom.mta_radius_m,
            nom.mta_cant_deg,
        )
        .wrench_matrix();
        for (k, sf) in nom.mta_scale_factors.iter().enumerate() {
            b_mta.column_mut(k).scale_mut(*sf);
        }
        let (tilt, az) = (
            nom.ita_misalignment_deg.to_radians(),
            nom.ita_misalignment_azimuth_deg.to_radians(),
        );
        let dir = nalgebra::Vector3::new(tilt.cos(), tilt.sin() * az.cos(), tilt.sin() * az.sin());
        let torque = nalgebra::Vector3::from(nom.ita_position_m).cross(&dir);
        let b_ita =
            [dir.x, dir.y, dir.z, torque.x, torque.y, torque.z].map(|x| x * nom.ita_scale_factor);
        let c = dfac_tasks::DfacConfig {
            eigenvalues: dfac_tasks::gains::EigenvalueSets {
                ml1_linear: d.ml1_linear_eigenvalues,
                ml1_angular: d.ml1_angular_eigenvalues,
                ml2: d.ml2_eigenvalues,
                ml3: d.ml3_eigenvalues,
                attitude: d.attitude_eigenvalues,
            },
            acquisition: d.acquisition.enabled.then_some(
                dfac_tasks::acquisition::AcquisitionSets {
                    ml2: d.acquisition.ml2_eigenvalues,
                    attitude: d.acquisition.attitude_eigenvalues,
                    bias_window_s: d.acquisition.bias_window_s,
                    seed_s: d.acquisition.seed_s,
                    handover_s: d.acquisition.handover_s,
                },
            ),
            nominal: dfac_tasks::Nominal {
                t: dfac_ipc::FRAME_PERIOD_S,
                gps_period: p.gps.period_s,
                gps_latency: p.gps.latency_s,
                mass: nom.mass_kg,
                inertia: nom.inertia_kgm2,
                b_ita,
                b_mta,
                mta_max: p.mta.max_thrust_mn * 1e-3,
                ita_range: [
                    p.ita.thrust_range_mn[0] * 1e-3,
                    p.ita.thrust_range_mn[1] * 1e-3,
                ],
                ita_slew: p.ita.slew_mn_s * 1e-3,
                ita_resolution: p.ita.resolution_un * 1e-6,
                torquers: (self.run.mode == Spacecraft::AsFlown).then_some(
                    dfac_tasks::magnetic::TorquerLimits {
                        max_dipole: p.torquers.max_dipole_am2,
                        resolution: p.torquers.resolution_am2,
                        max_accel: d.magnetic.max_attitude_accel_urad_s2 * 1e-6,
                    },
                ),
            },
        };
        dfac_tasks::DfacTasks::new(&c).map_err(|e| ScenarioError::Dfac(e.to_string()))?;
        Ok(c)
    }

    /// Number of frames the run simulates.
    pub fn frames(&self) -> u64 {
        (self.run.duration_s / dfac_ipc::FRAME_PERIOD_S).round() as u64
    }

    /// The resolved scenario as TOML (what a run records in its results folder).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a validated scenario serialises")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(user: &str) -> String {
        Scenario::load(Some((user, "user.toml")), &Overrides::default())
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn default_loads_and_round_trips() {
        let s = Scenario::default_scenario();
        assert_eq!(s.frames(), 864_000);
        let again =
            Scenario::load(Some((&s.to_toml(), "resolved")), &Overrides::default()).unwrap();
        assert_eq!(s, again);
    }

    #[test]
    fn the_name_says_which_overrides_changed_the_run() {
        let name = |o: Overrides| Scenario::load(None, &o).unwrap().run.name;
        let plain = Scenario::default_scenario().run.name;
        assert_eq!(name(Overrides::default()), plain);
        // The file's own values given again change nothing, so they add nothing.
        let same = Overrides {
            solar: Some(SolarPreset::Mean),
            mode: Some(Spacecraft::MtaDesign),
            wind: Some(dfac_sim::config::WindModelName::Hwm93),
            aero: Some(dfac_sim::config::AeroModelName::Panels),
            duration_s: Some(60.0),
            seed: Some(7),
        };
        assert_eq!(name(same), plain);
        let all = Overrides {
            solar: Some(SolarPreset::Extreme),
            mode: Some(Spacecraft::AsFlown),
            wind: Some(dfac_sim::config::WindModelName::Off),
            aero: Some(dfac_sim::config::AeroModelName::Box),
            ..Overrides::default()
        };
        assert_eq!(
            name(all),
            format!("{plain}.as-flown.wind-off.aero-box.solar-extreme")
        );
        // A file with explicit activity values is changed by any preset on the command line.
        let custom = Scenario::load(
            Some(("[plant.atmosphere]\nap = 30.0\n", "user.toml")),
            &Overrides {
                solar: Some(SolarPreset::Mean),
                ..Overrides::default()
            },
        )
        .unwrap();
        assert_eq!(custom.run.name, format!("{plain}.solar-mean"));
    }

    #[test]
    fn user_file_overrides_only_what_it_states() {
        let s = Scenario::load(
            Some(("[plant.spacecraft]\nmass_kg = 900.0\n", "user.toml")),
            &Overrides {
                seed: Some(5),
                ..Default::default()
            },
        )
        .unwrap();
        let d = Scenario::default_scenario();
        assert_eq!(s.plant.spacecraft.mass_kg, 900.0);
        assert_eq!(
            s.plant.spacecraft.inertia_kgm2,
            d.plant.spacecraft.inertia_kgm2
        );
        assert_eq!(s.run.seed, 5);
    }

    // Each malformed scenario's message names the key (and for ranges the value and range).
    #[test]
    fn unknown_key_is_named() {
        let e = err("[plant.spacecraft]\ncolour = \"blue\"\n");
        assert!(
            e.contains("plant.spacecraft") && e.contains("colour"),
            "{e}"
        );
    }

    #[test]
    fn wrong_type_is_named() {
        let e = err("[plant.spacecraft]\nmass_kg = \"heavy\"\n");
        assert!(
            e.contains("plant.spacecraft.mass_kg") && e.contains("string"),
            "{e}"
        );
    }

    #[test]
    fn negative_mass_is_named_with_range() {
        let e = err("[plant.spacecraft]\nmass_kg = -5.0\n");
        assert!(
            e.contains("plant.spacecraft.mass_kg") && e.contains("-5") && e.contains("[1, 100000]"),
            "{e}"
        );
    }

    #[test]
    fn altitude_below_150_km_is_named_with_range() {
        let e = err("[plant.orbit]\naltitude_km = 120.0\n");
        assert!(
            e.contains("plant.orbit.altitude_km") && e.contains("120") && e.contains("[150, 1000]"),
            "{e}"
        );
    }

    #[test]
    fn unknown_solar_preset_is_named() {
        let e = err("[plant.atmosphere]\nsolar = \"stormy\"\n");
        assert!(
            e.contains("plant.atmosphere.solar") && e.contains("stormy") && e.contains("extreme"),
            "{e}"
        );
        // The old name of the stress case is refused with the new one named.
        let e = err("[plant.atmosphere]\nsolar = \"worst\"\n");
        assert!(
            e.contains("plant.atmosphere.solar") && e.contains("now called \"extreme\""),
            "{e}"
        );
    }

    #[test]
    fn nominal_keys_are_range_checked_with_the_key() {
        let e = err("[dfac.nominal]\nmass_kg = 0.0\n");
        assert!(
            e.contains("dfac.nominal.mass_kg") && e.contains("[1, 100000]"),
            "{e}"
        );
        let e =
            err("[dfac.nominal]\nmta_scale_factors = [1.0, 1.0, 1.0, 2.0, 1.0, 1.0, 1.0, 1.0]\n");
        assert!(
            e.contains("dfac.nominal.mta_scale_factors[3]") && e.contains('2'),
            "{e}"
        );
        let e = err("[plant.mta]\nmisalignment_deg = 45.0\n");
        assert!(
            e.contains("plant.mta.misalignment_deg") && e.contains("45"),
            "{e}"
        );
        // Accepted once, then a panic or a failure naming no key (issue 13's probes).
        let e = err("[plant.ita]\nthrust_range_mn = [5.001, 5.002]\n");
        assert!(
            e.contains("plant.ita.thrust_range_mn") && e.contains("resolution step"),
            "{e}"
        );
        let e = err("[plant.gps]\noutage_s = [nan, inf]\n");
        assert!(
            e.contains("plant.gps.outage_s[0]") && e.contains("NaN"),
            "{e}"
        );
        let e = Scenario::load(
            None,
            &Overrides {
                seed: Some(u64::MAX),
                ..Default::default()
            },
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("run.seed") && e.contains("18446744073709551615"),
            "{e}"
        );
        let e = Scenario::load(
            None,
            &Overrides {
                duration_s: Some(1.5),
                ..Default::default()
            },
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("run.duration_s") && e.contains("1.5"), "{e}");
        for (text, key) in [
            (
                "[plant.spacecraft]\nmass_kg = 1e-300\n",
                "plant.spacecraft.mass_kg",
            ),
            (
                "[plant.spacecraft]\ninertia_kgm2 = [1e300, 1.0, 1.0, 0.0, 0.0, 0.0]\n",
                "plant.spacecraft.inertia_kgm2[0]",
            ),
            (
                "[plant.spacecraft]\ninitial_rate_urad_s = [0.0, 1e300, 0.0]\n",
                "plant.spacecraft.initial_rate_urad_s[1]",
            ),
            (
                "[plant.aero.box]\ncop_offset_m = [1e300, 0.0, 0.0]\n",
                "plant.aero.box.cop_offset_m[0]",
            ),
            (
                "[[plant.aero.panels]]\nname = \"x\"\narea_m2 = 1.0\nnormal = [1.0, 0.0, 0.0]\n\
                 centroid_m = [0.0, 0.0, 1e300]\ntwo_sided = false\nunshadowed_share = 1.0\n",
                "plant.aero.panels[0].centroid_m[2]",
            ),
            ("[plant.wind]\nscale = -1.0\n", "plant.wind.scale"),
            (
                "[plant.magnetic]\nresidual_dipole_am2 = [0.0, 0.0, 1e300]\n",
                "plant.magnetic.residual_dipole_am2[2]",
            ),
            (
                "[plant.ita]\nposition_m = [1e300, 0.0, 0.0]\n",
                "plant.ita.position_m[0]",
            ),
        ] {
            let e = err(text);
            assert!(e.contains(key) && e.contains("must be in"), "{e}");
        }
        // The IGRF table's dates are the epoch's range; a year out of any range says so too.
        let e = err("[plant]\nepoch = \"2025-01-01T00:00:00Z\"\n");
        assert!(e.contains("plant.epoch") && e.contains("2020-01-01"), "{e}");
        let e = err("[plant]\nepoch = \"1900-01-01T00:00:00Z\"\n");
        assert!(e.contains("plant.epoch") && e.contains("2000-01-01"), "{e}");
        let e = err("[plant]\nepoch = \"2200-01-01T00:00:00Z\"\n");
        assert!(e.contains("plant.epoch") && e.contains("year"), "{e}");
        let e = err("[plant.gradiometer]\nreadout_time_constant_s = -0.1\n");
        assert!(
            e.contains("plant.gradiometer.readout_time_constant_s"),
            "{e}"
        );
        // The ideal-knowledge scenario shipped beside the default loads.
        let text = include_str!("../../scenarios/ideal-knowledge.toml");
        let s =
            Scenario::load(Some((text, "ideal-knowledge.toml")), &Overrides::default()).unwrap();
        assert_eq!(s.plant.spacecraft.mass_kg, s.dfac.nominal.mass_kg);
    }

    #[test]
    fn explicit_activity_overrides_the_preset_and_is_range_checked() {
        let s = Scenario::load(
            Some((
                "[plant.atmosphere]\nsolar = \"mean\"\nf107_daily = 180.0\n",
                "user.toml",
            )),
            &Overrides::default(),
        )
        .unwrap();
        let a = s.plant.atmosphere.activity();
        assert_eq!((a.f107_daily, a.f107_81day, a.ap), (180.0, 150.0, 15.0));
        assert_eq!(s.plant.atmosphere.activity_name(), "custom");
        let e = err("[plant.atmosphere]\nap = -3.0\n");
        assert!(
            e.contains("plant.atmosphere.ap") && e.contains("-3") && e.contains("[0, 400]"),
            "{e}"
        );
        let e = err("[plant.atmosphere]\nf107_81day = nan\n");
        assert!(e.contains("plant.atmosphere.f107_81day"), "{e}");
    }

    #[test]
    fn unstable_eigenvalue_set_is_refused_with_the_key() {
        let e = err("[dfac]\nml2_eigenvalues = [0.999, 0.998, 1.001, 0.997, 0.996]\n");
        assert!(
            e.contains("dfac.ml2_eigenvalues") && e.contains("1.001"),
            "{e}"
        );
        let e = err("[dfac]\nml1_linear_eigenvalues = [0.5, 0.5]\n");
        assert!(e.contains("dfac.ml1_linear_eigenvalues"), "{e}");
    }

    #[test]
    fn acquisition_keys_are_validated_with_the_key() {
        let e = err("[dfac.acquisition]\nml2_eigenvalues = [0.99, 0.99, 1.5, 0.99, 0.99]\n");
        assert!(
            e.contains("dfac.acquisition.ml2_eigenvalues") && e.contains("1.5"),
            "{e}"
        );
        let e = err("[dfac.acquisition]\nattitude_eigenvalues = [0.99, -1.0]\n");
        assert!(e.contains("dfac.acquisition.attitude_eigenvalues"), "{e}");
        let e = err("[dfac.acquisition]\nseed_s = -3.0\n");
        assert!(
            e.contains("dfac.acquisition.seed_s") && e.contains("-3"),
            "{e}"
        );
        let e = err("[dfac.acquisition]\nhandover_s = 1e9\n");
        assert!(
            e.contains("dfac.acquisition.handover_s") && e.contains("86400"),
            "{e}"
        );
        let e = err("[dfac.acquisition]\nseed_s = 3000.0\nhandover_s = 2000.0\n");
        assert!(
            e.contains("dfac.acquisition.seed_s") && e.contains("< handover_s"),
            "{e}"
        );
        let e = err("[dfac.acquisition]\nbias_window_s = 0.0\n");
        assert!(e.contains("dfac.acquisition.bias_window_s"), "{e}");
        let e = err("[dfac.acquisition]\nswitch = 1\n");
        assert!(
            e.contains("dfac.acquisition") && e.contains("switch"),
            "{e}"
        );
        // Off is a valid choice whatever the sets.
        let s = Scenario::load(
            Some(("[dfac.acquisition]\nenabled = false\n", "user.toml")),
            &Overrides::default(),
        )
        .unwrap();
        assert!(s.dfac_config().unwrap().acquisition.is_none());
    }

    #[test]
    fn more_malformed_scenarios() {
        let e = err("[run]\nduration_s = 0.0\n");
        assert!(e.contains("run.duration_s"), "{e}");
        let e = err("[plant.gps]\nlatency_s = 0.25\n");
        assert!(
            e.contains("plant.gps.latency_s") && e.contains("multiple"),
            "{e}"
        );
        let e = err("[plant.gravity]\ndegree = 90\n");
        assert!(
            e.contains("plant.gravity.degree") && e.contains("90"),
            "{e}"
        );
        let e = err("[plant.orbit\naltitude_km = 1\n");
        assert!(e.contains("user.toml") && e.contains("TOML"), "{e}");
        let e = err("[plant]\nepoch = \"yesterday\"\n");
        assert!(e.contains("plant.epoch") && e.contains("yesterday"), "{e}");
        let e = err("[plant.aero.box]\nareas_m2 = [1.0, 2.0]\n");
        assert!(e.contains("plant.aero.box.areas_m2"), "{e}");
        let e = err("[report]\nf0_welch_nperseg = 8\n");
        assert!(
            e.contains("report.f0_welch_nperseg")
                && e.contains("= 8")
                && e.contains("[16, 16777216]"),
            "{e}"
        );
        let e = err("[report]\nwelch_nperseg = 33554432\n");
        assert!(
            e.contains("report.welch_nperseg") && e.contains("33554432"),
            "{e}"
        );
    }
}
