//! Plant parameters as they appear in the scenario file (section `[plant]`).
//!
//! Field names carry their unit. There are no defaults in code: the values, and where each one
//! comes from, live in the scenario file (`scenarios/default.toml`). The command line
//! merges a user's file over that default, so a user states only what differs.
//! [`PlantConfig::validate`] checks every range and names the key in its error.

use serde::{Deserialize, Serialize};

use crate::SimError;
use dfac_ipc::N_MTA;

/// Everything the fine model needs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct PlantConfig {
    /// Scenario epoch, UTC, `YYYY-MM-DDTHH:MM:SSZ`.
    pub epoch: String,
    pub orbit: OrbitConfig,
    pub gravity: GravityConfig,
    pub atmosphere: AtmosphereConfig,
    pub wind: WindConfig,
    pub aero: AeroConfig,
    pub magnetic: MagneticConfig,
    pub spacecraft: SpacecraftConfig,
    pub ita: ItaConfig,
    pub mta: MtaConfig,
    pub gradiometer: GradiometerConfig,
    pub gps: GpsConfig,
    pub star_tracker: StarTrackerConfig,
    pub integrator: IntegratorConfig,
    pub torquers: TorquerConfig,
    pub magnetometer: MagnetometerConfig,
    /// Which attitude actuators are fitted. Not a `[plant]` key: the scenario's `run.mode`
    /// sets it, so the plant and the flight software cannot disagree.
    #[serde(skip)]
    pub attitude_actuators: AttitudeActuators,
}

/// The attitude actuators fitted to the plant.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AttitudeActuators {
    /// The paper's design: eight micro-thrusters, no torquers, no magnetometer.
    #[default]
    Mta,
    /// As flown (paper section III.C): three magnetic torquers and a magnetometer; no MTAs.
    Torquers,
}

/// Three magnetic torquers along body x, y, z (as-flown mode).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TorquerConfig {
    /// Linear dipole range of each rod, +-A m^2 (beyond it the command saturates), 1..10,000.
    pub max_dipole_am2: f64,
    /// Command resolution, A m^2 (0 = continuous), below the range.
    pub resolution_am2: f64,
    /// Residual magnetisation of each rod as a fraction of the range (0..0.1): a constant
    /// dipole per rod, `fraction * max * u` with u uniform in [-1, 1] from `mtq.<k>.residual`.
    pub residual_fraction: f64,
}

/// Three-axis magnetometer (as-flown mode): B_meas = (I + [e x]) B + bias + noise.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MagnetometerConfig {
    /// White noise per axis, 1 sigma per sample, nT (0..10,000).
    pub noise_nt: f64,
    /// Random constant bias per axis, 1 sigma, nT (0..100,000).
    pub bias_nt: f64,
    /// Fixed misalignment per axis, 1 sigma, mrad (0..100).
    pub misalignment_mrad: f64,
}

/// Initial orbit: near-circular, given by mean altitude, inclination and local time of the
/// ascending node.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrbitConfig {
    /// Mean geodetic altitude of the initial circular orbit, km (150..1000).
    pub altitude_km: f64,
    /// Inclination, deg (0..180).
    pub inclination_deg: f64,
    /// Local time of the ascending node, hours (0..24); 18 = dawn-dusk.
    pub ltan_h: f64,
    /// Argument of latitude at start, deg.
    pub argument_of_latitude_deg: f64,
}

/// Spherical-harmonic gravity.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GravityConfig {
    /// Coefficient set compiled into satkit.
    pub model: GravityModelName,
    /// Maximum degree (2..70).
    pub degree: usize,
    /// Maximum order (0..degree).
    pub order: usize,
    /// How the RK4 stages evaluate the field (see [`GravityStages`]).
    pub stages: GravityStages,
    /// With `predicted`: steps between evaluations of the rest at stage 4 (the step boundary),
    /// the cubic through the last four evaluations in between (1..=4; 1: every step; see
    /// [`crate::gravity::StageMemo::new`]).
    pub boundary_every: u32,
}

/// How the RK4 stages of a step evaluate the gravity field (`plant.gravity.stages`). The
/// central term and J2 are evaluated in closed form at every stage in both approximations;
/// "the rest" is the field beyond them (degree 2's tesseral terms and every higher degree),
/// whose gradient is ~4e-10 1/s^2 at degree 10 and GOCE's altitude.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GravityStages {
    /// The whole field at every stage: the exact setting (4 evaluations a step).
    Every,
    /// The rest at a step's first stage is the last step's fourth: the same time, about
    /// h^3 |dg/dt| / 12 ~ 1e-6 m away (force error ~1e-15 m/s^2). 3 evaluations a step.
    Reuse,
    /// `reuse`, and stages 2 and 3 from the cubic through the rest at the last four step
    /// boundaries (the trajectory at mid-step), minus and plus half the rest's change along the
    /// stage 2 -> 3 displacement (the two stages sit about h^2 g / 8 inside and outside the
    /// trajectory), that change measured every [`crate::gravity::DERIVATIVE_REFRESH`] steps by
    /// evaluating both. Only stage 4 evaluates otherwise, every `boundary_every` steps (the
    /// cubic through the last four evaluations in between): 1.125 a step at 1, 0.375 at 4.
    Predicted,
}

/// Gravity coefficient sets compiled into satkit (no data download).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[allow(missing_docs)]
pub enum GravityModelName {
    JGM3,
    EGM96,
}

/// Solar and geomagnetic activity presets (values and sources: `scenarios/default.toml`). `worst`, the name of `extreme`
/// before the presets were widened, is refused with a message naming `extreme`: it meant a
/// stress case, and a silent alias would hide that the default moved to `high`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SolarPreset {
    /// F10.7 70 / 81-day 70 / Ap 4 (solar minimum).
    Low,
    /// F10.7 150 / 150 / Ap 15: the design case, inside the ITA envelope at 255 km.
    Mean,
    /// F10.7 200 / 200 / Ap 27: outside the ITA envelope below ~265 km with the panel model
    /// (the box model's design case at 250 km).
    High,
    /// F10.7 250 / 250 / Ap 50 (the paper's Fig. 1 "worse solar activity"): outside the ITA
    /// envelope below ~283 km, a stress case.
    Extreme,
}

impl SolarPreset {
    /// Every preset, mildest first.
    pub const ALL: [SolarPreset; 4] = [Self::Low, Self::Mean, Self::High, Self::Extreme];

    /// The activity of the preset.
    pub fn activity(self) -> SolarActivity {
        let (f107, ap) = match self {
            Self::Low => (70.0, 4.0),
            Self::Mean => (150.0, 15.0),
            Self::High => (200.0, 27.0),
            Self::Extreme => (250.0, 50.0),
        };
        SolarActivity {
            f107_daily: f107,
            f107_81day: f107,
            ap,
        }
    }

    /// Lower-case name as in the scenario file.
    pub fn name(self) -> &'static str {
        match self {
            Self::Low => "low",
            Self::Mean => "mean",
            Self::High => "high",
            Self::Extreme => "extreme",
        }
    }
}

impl std::str::FromStr for SolarPreset {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "worst" => Err(
                "\"worst\" is now called \"extreme\" (F10.7 250 / 250, Ap 50: outside \
                 the ITA envelope, a stress case); the design case is \"mean\""
                    .into(),
            ),
            _ => Self::ALL
                .into_iter()
                .find(|p| p.name() == s)
                .ok_or_else(|| {
                    format!("unknown preset {s:?}: expected low, mean, high or extreme")
                }),
        }
    }
}

impl<'de> Deserialize<'de> for SolarPreset {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// Solar and geomagnetic activity as NRLMSISE-00 takes it (held constant over a run).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SolarActivity {
    /// F10.7 of the previous day, sfu.
    pub f107_daily: f64,
    /// 81-day centred mean of F10.7, sfu.
    pub f107_81day: f64,
    /// Daily Ap (also used for every 3-hour slot of the Ap history).
    pub ap: f64,
}

/// NRLMSISE-00 atmosphere and its short-term variability.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AtmosphereConfig {
    /// Solar activity preset; the three keys below, where given, override its values.
    pub solar: SolarPreset,
    /// F10.7 of the previous day, sfu (60..400); default: the preset's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub f107_daily: Option<f64>,
    /// 81-day mean F10.7, sfu (60..400); default: the preset's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub f107_81day: Option<f64>,
    /// Daily Ap (0..400); default: the preset's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ap: Option<f64>,
    /// Std of the first-order Gauss-Markov density multiplier (0..0.5).
    pub variability_sigma: f64,
    /// Its correlation time, s (> 0).
    pub variability_tau_s: f64,
    /// Interval between NRLMSISE-00 evaluations, s, a multiple of T, at most
    /// [`MAX_UPDATE_INTERVAL_S`]; density in between is
    /// extrapolated linearly from the last two samples. 0 = evaluate at every RK stage.
    pub update_interval_s: f64,
}

impl AtmosphereConfig {
    /// The activity in force: the preset with any explicit value in its place.
    pub fn activity(&self) -> SolarActivity {
        let p = self.solar.activity();
        SolarActivity {
            f107_daily: self.f107_daily.unwrap_or(p.f107_daily),
            f107_81day: self.f107_81day.unwrap_or(p.f107_81day),
            ap: self.ap.unwrap_or(p.ap),
        }
    }

    /// The preset's name, or `custom` when an explicit value differs from it.
    pub fn activity_name(&self) -> &'static str {
        if self.activity() == self.solar.activity() {
            self.solar.name()
        } else {
            "custom"
        }
    }
}

/// Main geomagnetic field and the spacecraft's residual dipole.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MagneticConfig {
    /// Maximum IGRF degree (1..13).
    pub degree: usize,
    /// Residual dipole, body axes, A m^2.
    pub residual_dipole_am2: [f64; 3],
    /// Interval between IGRF evaluations, s (as for the atmosphere); 0 = every RK stage.
    pub update_interval_s: f64,
}

/// Thermospheric horizontal wind (`sim::wind`), added to the co-rotating atmosphere.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindConfig {
    /// The wind model.
    pub model: WindModelName,
    /// Factor on the model's wind (0..5; campaigns disperse it; 0 = the co-rotating air only).
    pub scale: f64,
    /// Interval between wind evaluations, s, a multiple of T (at most a minute); linear extrapolation from the
    /// last two samples in between, as for the density. 0 = every RK stage.
    pub update_interval_s: f64,
    /// `model = "hwm14"` only: the directory holding NRL's release files (hwm123114.bin,
    /// dwm07b104i.dat, gd2qd.dat), which the tool does not ship.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hwm14_data_dir: Option<String>,
}

/// Thermospheric wind models.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WindModelName {
    /// No wind: the atmosphere co-rotates with the Earth.
    Off,
    /// HWM93 (Hedin et al. 1996), compiled in.
    Hwm93,
    /// HWM14 (Drob et al. 2015) with DWM07, from NRL's data files (`hwm14_data_dir`).
    Hwm14,
}

impl WindModelName {
    /// Every model.
    pub const ALL: [Self; 3] = [Self::Off, Self::Hwm93, Self::Hwm14];

    /// The name as in the scenario file.
    pub fn name(self) -> &'static str {
        match self {
            Self::Off => "off",
            Self::Hwm93 => "hwm93",
            Self::Hwm14 => "hwm14",
        }
    }
}

impl std::str::FromStr for WindModelName {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                let names: Vec<_> = Self::ALL.iter().map(|m| m.name()).collect();
                format!("unknown wind model {s:?}: expected {}", names.join(", "))
            })
    }
}

impl AeroModelName {
    /// The name as in the scenario file.
    pub fn name(self) -> &'static str {
        match self {
            Self::Panels => "panels",
            Self::Box => "box",
        }
    }
}

impl std::str::FromStr for AeroModelName {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "panels" => Ok(Self::Panels),
            "box" => Ok(Self::Box),
            _ => Err(format!(
                "unknown aerodynamic model {s:?}: expected panels or box"
            )),
        }
    }
}

/// The aerodynamic model of the spacecraft.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AeroConfig {
    /// `panels` (free-molecular flat panels) or `box` (the earlier constant-Cd box, for
    /// comparison runs).
    pub model: AeroModelName,
    /// Sentman's energy accommodation coefficient (0..1).
    pub energy_accommodation: f64,
    /// Temperature of the surfaces the gas re-emits from, K (100..1000).
    pub wall_temperature_k: f64,
    /// Interval between exact evaluations of the panel model, s, a multiple of T (at most a
    /// minute): in between
    /// the coefficients are the last evaluation's, linear in the flow direction (its exact
    /// derivative) and extrapolated in time from the last two. 0 = every RK stage.
    pub update_interval_s: f64,
    /// Centre of mass in the panels' geometry frame (axes parallel to body axes), m.
    pub com_m: [f64; 3],
    /// The panels.
    pub panels: Vec<PanelConfig>,
    /// The box model's parameters (`model = "box"`).
    #[serde(rename = "box")]
    pub box_model: BoxConfig,
}

/// Aerodynamic models.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AeroModelName {
    /// Flat panels, Sentman's free-molecular plate each (`sim::aero::panels`).
    Panels,
    /// A box: one drag coefficient along the relative wind, a fixed centre of pressure.
    Box,
}

/// One flat surface.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PanelConfig {
    /// Name, for reports.
    pub name: String,
    /// Area of one side, m^2 (0..100).
    pub area_m2: f64,
    /// Outward normal of the side exposed (any length > 0), body axes.
    pub normal: [f64; 3],
    /// Centroid in the geometry frame, m.
    pub centroid_m: [f64; 3],
    /// A thin plate exposed on both sides (wings, fins): a second panel with the opposite
    /// normal at the same centroid.
    pub two_sided: bool,
    /// Share of the incident gas the rest of the body leaves to the panel (0..1; the rest is
    /// hidden at the concave junctions of wings and fins with the body), applied to its whole
    /// force: `tools/refgen/shadowing_mc.py` computes it by test particles at zero incidence.
    pub unshadowed_share: f64,
}

/// The box model: projected areas, one drag coefficient, a fixed centre of pressure.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxConfig {
    /// Projected areas normal to body x, y, z, m^2.
    pub areas_m2: [f64; 3],
    /// Free-molecular drag coefficient (1..4).
    pub drag_coefficient: f64,
    /// Centre of pressure minus COM, body axes, m.
    pub cop_offset_m: [f64; 3],
}

/// Mass properties.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpacecraftConfig {
    /// Mass, kg (> 0).
    pub mass_kg: f64,
    /// Inertia tensor about the COM, body axes: [Ixx, Iyy, Izz, Ixy, Ixz, Iyz], kg m^2.
    pub inertia_kgm2: [f64; 6],
    /// Initial attitude w.r.t. LORF, Euler angles of eq. 3 (roll, pitch, yaw), urad.
    pub initial_attitude_urad: [f64; 3],
    /// Initial rate w.r.t. LORF, body axes, urad/s.
    pub initial_rate_urad_s: [f64; 3],
}

/// Ion thruster assembly (eq. 8).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ItaConfig {
    /// Thrust range [min, max], mN.
    pub thrust_range_mn: [f64; 2],
    /// Thrust resolution, uN.
    pub resolution_un: f64,
    /// Slew-rate limit, mN/s.
    pub slew_mn_s: f64,
    /// White thrust noise, uN/rtHz.
    pub noise_un_rthz: f64,
    /// Angle of the thrust vector from body +x, deg.
    pub misalignment_deg: f64,
    /// Direction of that tilt about body x, deg (0 = towards +y).
    pub misalignment_azimuth_deg: f64,
    /// Point of application of the thrust, body axes, m (aft end, small lateral offset).
    pub position_m: [f64; 3],
    /// Delivered over commanded thrust (K_t of eq. 8 against the value the flight software
    /// assumes), 0.5..1.5.
    pub scale_factor: f64,
    /// First-order response time constant of the thrust, s (0 = instantaneous), 0..1.
    pub time_constant_s: f64,
}

/// Micro-thruster assemblies: 8 unidirectional thrusters on two rings (see `actuators`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MtaConfig {
    /// Maximum thrust of each unit, mN.
    pub max_thrust_mn: f64,
    /// White thrust noise per unit, uN/rtHz.
    pub noise_un_rthz: f64,
    /// Distance of each ring from the COM along x, m.
    pub arm_m: f64,
    /// Ring radius, m.
    pub radius_m: f64,
    /// Cant of each thrust from radial towards tangential (gives roll authority), deg (1..89).
    pub cant_deg: f64,
    /// Delivered over commanded thrust per unit (K_m of eq. 8), 0.5..1.5 each.
    pub scale_factors: [f64; N_MTA],
    /// Misalignment of each unit's thrust direction from the design, deg (0..10), about an
    /// axis normal to it drawn per unit from the `mta.<k>.misalignment` stream.
    pub misalignment_deg: f64,
    /// First-order response time constant of the thrust, s (0 = instantaneous), 0..1.
    pub time_constant_s: f64,
}

/// Gradiometer (eq. 9): root-PSD shape S0 sqrt(1 + (f_lo/f)^2 + (f/f_hi)^4) plus random bias.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GradiometerConfig {
    /// Flat linear noise in the MBW, m/s^2/rtHz.
    pub linear_noise: f64,
    /// Flat angular noise in the MBW, rad/s^2/rtHz.
    pub angular_noise: f64,
    /// Corner below which the drift gives a 1/f root PSD, Hz.
    pub corner_low_hz: f64,
    /// Corner above which the noise rises as f^2, Hz.
    pub corner_high_hz: f64,
    /// Std of the random constant linear bias per axis, m/s^2.
    pub linear_bias: f64,
    /// Std of the random constant angular bias per axis, rad/s^2.
    pub angular_bias: f64,
    /// Time constant of the readout low-pass, s (0..1; 0 = the ideal frame mean, the embedded
    /// model's z^-1 of eq. 16). The frame means pass F(z) = (1 - p) / (1 - p z^-1), p =
    /// exp(-T / tau), before the noise is added.
    pub readout_time_constant_s: f64,
}

/// GPS receiver (eq. 10).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpsConfig {
    /// Output period, s (a multiple of T).
    pub period_s: f64,
    /// Latency from sampling to delivery, s (a multiple of T, < period).
    pub latency_s: f64,
    /// Position noise 1 sigma per axis, m.
    pub position_sigma_m: f64,
    /// Velocity noise 1 sigma per axis, m/s.
    pub velocity_sigma_m_s: f64,
    /// Receiver outage [start, end), s: no fix is delivered; end <= start = none.
    pub outage_s: [f64; 2],
}

/// Two star trackers in cold redundancy (eq. 11-12).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StarTrackerConfig {
    /// Noise 1 sigma about body x, y, z of unit A, urad (larger about the boresight).
    pub noise_a_urad: [f64; 3],
    /// The same for unit B.
    pub noise_b_urad: [f64; 3],
    /// Std of each unit's fixed misalignment per axis, urad.
    pub misalignment_urad: f64,
    /// Time of the switch from A to B, s; negative = never.
    pub switch_at_s: f64,
    /// Time for the cold unit to deliver after the switch, s.
    pub switch_outage_s: f64,
}

/// Numerical integration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntegratorConfig {
    /// RK4 sub-steps per frame (1..100).
    pub substeps: u32,
    /// Polynomial order of the environment caches' extrapolation between samples (density,
    /// gas, wind, magnetic field, panel coefficients): 1 linear, 2 quadratic.
    pub cache_order: u32,
}

/// A closed range check that names the key.
fn range(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), SimError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(SimError::config(key, v, format!("must be in [{lo}, {hi}]")))
    }
}

fn positive(key: &str, v: f64) -> Result<(), SimError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SimError::config(key, v, "must be finite and > 0"))
    }
}

/// Each component in [-limit, limit], named with its index.
fn ranges3(key: &str, v: &[f64], limit: f64) -> Result<(), SimError> {
    for (k, x) in v.iter().enumerate() {
        range(&format!("{key}[{k}]"), *x, -limit, limit)?;
    }
    Ok(())
}

/// A duration that must be a whole number of frames (or zero when `zero_ok`).
pub(crate) fn frames_of(key: &str, v: f64, zero_ok: bool) -> Result<u64, SimError> {
    let n = (v / dfac_ipc::FRAME_PERIOD_S).round();
    let whole = (v / dfac_ipc::FRAME_PERIOD_S - n).abs() < 1e-9;
    if v.is_finite() && whole && (n >= 1.0 || (zero_ok && n == 0.0)) && n < 1e9 {
        Ok(n as u64)
    } else {
        Err(SimError::config(
            key,
            v,
            format!(
                "must be a {}multiple of the frame period {} s",
                if zero_ok {
                    "non-negative "
                } else {
                    "positive "
                },
                dfac_ipc::FRAME_PERIOD_S
            ),
        ))
    }
}

/// The longest interval between exact evaluations of an environment quantity, s. In between
/// it is extrapolated linearly in time, and the first interval is sampled at a ballistic
/// look-ahead of the state (r + v h + g h^2/2): both hold for a small arc of the orbit only.
/// A minute is 1/90 of GOCE's orbit (the look-ahead's neglected jerk term, |g| omega_orbit
/// h^3 / 6, stays below 0.4 km); longer is refused rather than extrapolated into nonsense.
pub const MAX_UPDATE_INTERVAL_S: f64 = 60.0;

/// An environment update interval: a non-negative multiple of T, at most a minute.
fn update_interval(key: &str, v: f64) -> Result<u64, SimError> {
    let n = frames_of(key, v, true)?;
    if v > MAX_UPDATE_INTERVAL_S {
        return Err(SimError::config(
            key,
            v,
            format!(
                "must be at most {MAX_UPDATE_INTERVAL_S} s (linear extrapolation along a small \
                 arc of the orbit)"
            ),
        ));
    }
    Ok(n)
}

impl PlantConfig {
    /// Check every parameter; the error names the first bad key, its value and the range.
    pub fn validate(&self) -> Result<(), SimError> {
        let epoch = crate::earth::Epoch::parse(&self.epoch)?;
        let (first, last) = crate::magnetic::Igrf::date_range();
        if !(first..=last).contains(&(epoch.jd(0.0) - 2_440_587.5)) {
            return Err(SimError::config(
                "plant.epoch",
                &self.epoch,
                "must be in [2000-01-01T00:00:00Z, 2020-01-01T00:00:00Z]: the IGRF-14 table of the \
                 fine model covers 2000-2015, extrapolated 5 years on its secular variation",
            ));
        }
        let o = &self.orbit;
        range("plant.orbit.altitude_km", o.altitude_km, 150.0, 1000.0)?;
        range("plant.orbit.inclination_deg", o.inclination_deg, 0.0, 180.0)?;
        range("plant.orbit.ltan_h", o.ltan_h, 0.0, 24.0)?;
        range(
            "plant.orbit.argument_of_latitude_deg",
            o.argument_of_latitude_deg,
            -360.0,
            360.0,
        )?;
        let g = &self.gravity;
        if !(2..=70).contains(&g.degree) {
            return Err(SimError::config(
                "plant.gravity.degree",
                g.degree,
                "must be in [2, 70]",
            ));
        }
        if g.order > g.degree {
            return Err(SimError::config(
                "plant.gravity.order",
                g.order,
                format!("must be in [0, degree = {}]", g.degree),
            ));
        }
        if !(1..=crate::gravity::MAX_BOUNDARY_EVERY).contains(&g.boundary_every) {
            return Err(SimError::config(
                "plant.gravity.boundary_every",
                g.boundary_every,
                format!(
                    "must be in [1, {}] steps",
                    crate::gravity::MAX_BOUNDARY_EVERY
                ),
            ));
        }
        let a = &self.atmosphere;
        // NRLMSISE-00's fitted range of solar flux and geomagnetic index.
        for (key, v, lo, hi) in [
            ("plant.atmosphere.f107_daily", a.f107_daily, 60.0, 400.0),
            ("plant.atmosphere.f107_81day", a.f107_81day, 60.0, 400.0),
            ("plant.atmosphere.ap", a.ap, 0.0, 400.0),
        ] {
            if let Some(v) = v {
                range(key, v, lo, hi)?;
            }
        }
        range(
            "plant.atmosphere.variability_sigma",
            a.variability_sigma,
            0.0,
            0.5,
        )?;
        positive("plant.atmosphere.variability_tau_s", a.variability_tau_s)?;
        update_interval("plant.atmosphere.update_interval_s", a.update_interval_s)?;
        let m = &self.magnetic;
        if !(1..=13).contains(&m.degree) {
            return Err(SimError::config(
                "plant.magnetic.degree",
                m.degree,
                "must be in [1, 13]",
            ));
        }
        ranges3(
            "plant.magnetic.residual_dipole_am2",
            &m.residual_dipole_am2,
            1e4,
        )?;
        update_interval("plant.magnetic.update_interval_s", m.update_interval_s)?;
        let q = &self.torquers;
        range("plant.torquers.max_dipole_am2", q.max_dipole_am2, 1.0, 1e4)?;
        range(
            "plant.torquers.resolution_am2",
            q.resolution_am2,
            0.0,
            q.max_dipole_am2,
        )?;
        range(
            "plant.torquers.residual_fraction",
            q.residual_fraction,
            0.0,
            0.1,
        )?;
        let g = &self.magnetometer;
        range("plant.magnetometer.noise_nt", g.noise_nt, 0.0, 1e4)?;
        range("plant.magnetometer.bias_nt", g.bias_nt, 0.0, 1e5)?;
        range(
            "plant.magnetometer.misalignment_mrad",
            g.misalignment_mrad,
            0.0,
            100.0,
        )?;
        let s = &self.spacecraft;
        // Physical ranges, far around GOCE, so nothing accepted here overflows the dynamics.
        range("plant.spacecraft.mass_kg", s.mass_kg, 1.0, 1e5)?;
        for (k, v) in s.inertia_kgm2.iter().enumerate() {
            let (lo, hi) = if k < 3 { (1e-3, 1e6) } else { (-1e6, 1e6) };
            range(&format!("plant.spacecraft.inertia_kgm2[{k}]"), *v, lo, hi)?;
        }
        crate::dynamics::Inertia::new(&s.inertia_kgm2)?;
        let w = &self.wind;
        range("plant.wind.scale", w.scale, 0.0, 5.0)?;
        update_interval("plant.wind.update_interval_s", w.update_interval_s)?;
        match (w.model, &w.hwm14_data_dir) {
            (WindModelName::Hwm14, None) => {
                return Err(SimError::config(
                    "plant.wind.hwm14_data_dir",
                    "(absent)",
                    "must name the directory of NRL's HWM14 release files (hwm123114.bin, \
                     dwm07b104i.dat, gd2qd.dat) when plant.wind.model = \"hwm14\"",
                ))
            }
            (WindModelName::Off | WindModelName::Hwm93, Some(d)) => {
                return Err(SimError::config(
                    "plant.wind.hwm14_data_dir",
                    d,
                    "is for plant.wind.model = \"hwm14\" only",
                ))
            }
            _ => {}
        }
        let ae = &self.aero;
        range(
            "plant.aero.energy_accommodation",
            ae.energy_accommodation,
            0.0,
            1.0,
        )?;
        range(
            "plant.aero.wall_temperature_k",
            ae.wall_temperature_k,
            100.0,
            1000.0,
        )?;
        update_interval("plant.aero.update_interval_s", ae.update_interval_s)?;
        ranges3("plant.aero.com_m", &ae.com_m, 20.0)?;
        if ae.panels.is_empty() || ae.panels.len() > 256 {
            return Err(SimError::config(
                "plant.aero.panels",
                ae.panels.len(),
                "must list 1..256 panels",
            ));
        }
        for (k, p) in ae.panels.iter().enumerate() {
            let key = |f: &str| format!("plant.aero.panels[{k}].{f}");
            range(&key("area_m2"), p.area_m2, 0.0, 100.0)?;
            ranges3(&key("normal"), &p.normal, 1e3)?;
            if p.normal.iter().all(|x| *x == 0.0) {
                return Err(SimError::config(
                    &key("normal"),
                    format!("{:?}", p.normal),
                    "must not be zero",
                ));
            }
            ranges3(&key("centroid_m"), &p.centroid_m, 20.0)?;
            range(&key("unshadowed_share"), p.unshadowed_share, 0.0, 1.0)?;
        }
        let b = &ae.box_model;
        for (k, v) in b.areas_m2.iter().enumerate() {
            range(&format!("plant.aero.box.areas_m2[{k}]"), *v, 0.0, 100.0)?;
        }
        range(
            "plant.aero.box.drag_coefficient",
            b.drag_coefficient,
            1.0,
            4.0,
        )?;
        ranges3("plant.aero.box.cop_offset_m", &b.cop_offset_m, 10.0)?;
        // Attitude within +-pi/2 (eq. 3's Euler angles), rate within 0.1 rad/s.
        ranges3(
            "plant.spacecraft.initial_attitude_urad",
            &s.initial_attitude_urad,
            1.5e6,
        )?;
        ranges3(
            "plant.spacecraft.initial_rate_urad_s",
            &s.initial_rate_urad_s,
            1e5,
        )?;
        let t = &self.ita;
        range(
            "plant.ita.thrust_range_mn[0]",
            t.thrust_range_mn[0],
            0.0,
            1000.0,
        )?;
        range(
            "plant.ita.thrust_range_mn[1]",
            t.thrust_range_mn[1],
            t.thrust_range_mn[0].max(0.0) + f64::MIN_POSITIVE,
            1000.0,
        )?;
        range("plant.ita.resolution_un", t.resolution_un, 0.0, 1000.0)?;
        // The thruster quantises its command to resolution steps inside the range: the range
        // must hold at least one step.
        if t.resolution_un > 0.0 {
            let [lo, hi] = t.thrust_range_mn.map(|x| x * 1e3 / t.resolution_un);
            if hi.floor() < lo.ceil() {
                return Err(SimError::config(
                    "plant.ita.thrust_range_mn",
                    format!("{:?}", t.thrust_range_mn),
                    format!(
                        "must hold at least one resolution step of plant.ita.resolution_un = {} uN",
                        t.resolution_un
                    ),
                ));
            }
        }
        range("plant.ita.slew_mn_s", t.slew_mn_s, 1e-6, 1e3)?;
        range("plant.ita.noise_un_rthz", t.noise_un_rthz, 0.0, 1000.0)?;
        range("plant.ita.misalignment_deg", t.misalignment_deg, 0.0, 10.0)?;
        range(
            "plant.ita.misalignment_azimuth_deg",
            t.misalignment_azimuth_deg,
            -360.0,
            360.0,
        )?;
        ranges3("plant.ita.position_m", &t.position_m, 10.0)?;
        range("plant.ita.scale_factor", t.scale_factor, 0.5, 1.5)?;
        range("plant.ita.time_constant_s", t.time_constant_s, 0.0, 1.0)?;
        let u = &self.mta;
        range("plant.mta.max_thrust_mn", u.max_thrust_mn, 1e-6, 1e3)?;
        range("plant.mta.noise_un_rthz", u.noise_un_rthz, 0.0, 1000.0)?;
        range("plant.mta.arm_m", u.arm_m, 0.01, 10.0)?;
        range("plant.mta.radius_m", u.radius_m, 0.01, 10.0)?;
        range("plant.mta.cant_deg", u.cant_deg, 1.0, 89.0)?;
        for (k, v) in u.scale_factors.iter().enumerate() {
            range(&format!("plant.mta.scale_factors[{k}]"), *v, 0.5, 1.5)?;
        }
        range("plant.mta.misalignment_deg", u.misalignment_deg, 0.0, 10.0)?;
        range("plant.mta.time_constant_s", u.time_constant_s, 0.0, 1.0)?;
        let gr = &self.gradiometer;
        range("plant.gradiometer.linear_noise", gr.linear_noise, 0.0, 1e-3)?;
        range(
            "plant.gradiometer.angular_noise",
            gr.angular_noise,
            0.0,
            1e-3,
        )?;
        positive("plant.gradiometer.corner_low_hz", gr.corner_low_hz)?;
        range(
            "plant.gradiometer.corner_high_hz",
            gr.corner_high_hz,
            gr.corner_low_hz,
            0.5 / dfac_ipc::FRAME_PERIOD_S,
        )?;
        range("plant.gradiometer.linear_bias", gr.linear_bias, 0.0, 1e-2)?;
        range("plant.gradiometer.angular_bias", gr.angular_bias, 0.0, 1e-2)?;
        range(
            "plant.gradiometer.readout_time_constant_s",
            gr.readout_time_constant_s,
            0.0,
            1.0,
        )?;
        let p = &self.gps;
        let period = frames_of("plant.gps.period_s", p.period_s, false)?;
        let latency = frames_of("plant.gps.latency_s", p.latency_s, true)?;
        if latency >= period {
            return Err(SimError::config(
                "plant.gps.latency_s",
                p.latency_s,
                format!("must be shorter than plant.gps.period_s = {}", p.period_s),
            ));
        }
        for (k, v) in p.outage_s.iter().enumerate() {
            range(&format!("plant.gps.outage_s[{k}]"), *v, 0.0, 1e9)?;
        }
        range("plant.gps.position_sigma_m", p.position_sigma_m, 0.0, 1e4)?;
        range(
            "plant.gps.velocity_sigma_m_s",
            p.velocity_sigma_m_s,
            0.0,
            1e2,
        )?;
        let st = &self.star_tracker;
        for (k, v) in st.noise_a_urad.iter().chain(&st.noise_b_urad).enumerate() {
            let unit = if k < 3 { "a" } else { "b" };
            range(
                &format!("plant.star_tracker.noise_{unit}_urad[{}]", k % 3),
                *v,
                0.0,
                1e5,
            )?;
        }
        range(
            "plant.star_tracker.misalignment_urad",
            st.misalignment_urad,
            0.0,
            1e5,
        )?;
        if !st.switch_at_s.is_finite() {
            return Err(SimError::config(
                "plant.star_tracker.switch_at_s",
                st.switch_at_s,
                "must be finite (negative = never)",
            ));
        }
        range(
            "plant.star_tracker.switch_outage_s",
            st.switch_outage_s,
            0.0,
            3600.0,
        )?;
        if !(1..=2).contains(&self.integrator.cache_order) {
            return Err(SimError::config(
                "plant.integrator.cache_order",
                self.integrator.cache_order,
                "must be 1 (linear) or 2 (quadratic)",
            ));
        }
        if !(1..=100).contains(&self.integrator.substeps) {
            return Err(SimError::config(
                "plant.integrator.substeps",
                self.integrator.substeps,
                "must be in [1, 100]",
            ));
        }
        Ok(())
    }
}
