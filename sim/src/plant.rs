//! The plant: one frame of the fine model from a command to the next sensor and truth frames.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::actuators::{Ita, Mta, Torquers};
use crate::aero::panels::{Gas, Linearised, Panel, PanelModel};
use crate::aero::{drag_force, Atmosphere};
use crate::config::GravityStages;
use crate::config::{frames_of, AeroModelName, AttitudeActuators, PlantConfig, WindModelName};
use crate::dynamics::{
    euler_zyx, lorf, orbit_rate, rk4_step, rot_zyx, Inertia, Loads, Stage, State,
};
use crate::earth::{
    geodetic_lat_height, geodetic_lat_height_sin_cos, r_earth, r_earth_sin_cos, Epoch, R_EQUATOR,
    WGS84_F,
};
use crate::gravity::{gravity_gradient_torque, Gravity, StageMemo};
use crate::magnetic::Igrf;
use crate::noise::GaussMarkov;
use crate::rng::Streams;
use crate::sensors::{Gps, GpsFix, Gradiometer, Magnetometer, StarTrackers};
use crate::wind::{WindModel, WindPoint};
use crate::{SimError, EARTH_RATE};
use dfac_ipc::{sensor_valid, CommandFrame, SensorFrame, TruthFrame, FRAME_PERIOD_S, N_MTA};

/// A slowly varying environment quantity sampled every `interval` frames and extrapolated from
/// its last samples in between: linearly from two (`order` 1) or by the parabola through three
/// (`order` 2; error ~ h^3 d3f/dt3 instead of h^2 d2f/dt2, so a longer interval at the same
/// error). `interval` 0 = not cached: evaluate every RK stage.
#[derive(Clone, Copy, Debug)]
struct Sampled<T> {
    interval: u64,
    order: usize,
    /// Sample times, oldest first (NaN: none yet).
    t: [f64; 3],
    v: [T; 3],
    /// The last extrapolation and its time (NaN: none since the last sample): a frame asks at
    /// t_i, twice at t_i + h/2 (RK4 stages 2 and 3), twice at t_{i+1} (stage 4 and the sample)
    /// and the next frame's stage 1 again at t_{i+1}; a hit is the same arithmetic's bits.
    memo: (f64, T),
}

impl<T> Sampled<T>
where
    T: Copy
        + Default
        + core::ops::Sub<Output = T>
        + core::ops::Add<Output = T>
        + core::ops::Mul<f64, Output = T>,
{
    /// Empty, refreshed every `interval` frames (0: not cached), extrapolated at `order`.
    fn new(interval: u64, order: usize) -> Self {
        Self {
            interval,
            order,
            t: [f64::NAN; 3],
            v: [T::default(); 3],
            memo: (f64::NAN, T::default()),
        }
    }

    #[inline]
    fn at(&mut self, t: f64) -> T {
        if self.memo.0 == t {
            return self.memo.1;
        }
        let v = self.extrapolate(t);
        self.memo = (t, v);
        v
    }

    #[inline]
    fn extrapolate(&self, t: f64) -> T {
        let [t0, t1, t2] = self.t;
        let [v0, v1, v2] = self.v;
        if self.order == 2 {
            // Lagrange's parabola through the three samples.
            let (a, b, c) = (t - t0, t - t1, t - t2);
            v0 * (b * c / ((t0 - t1) * (t0 - t2)))
                + v1 * (a * c / ((t1 - t0) * (t1 - t2)))
                + v2 * (a * b / ((t2 - t0) * (t2 - t1)))
        } else {
            v2 + (v2 - v1) * ((t - t2) / (t2 - t1))
        }
    }

    /// Add a sample; one at the time of a held (predicted) sample replaces it.
    fn push(&mut self, t: f64, v: T) {
        self.memo.0 = f64::NAN;
        if let Some(k) = self.t.iter().position(|&x| x == t) {
            self.v[k] = v;
            return;
        }
        self.t = [self.t[1], self.t[2], t];
        self.v = [self.v[1], self.v[2], v];
    }
}

/// The panel coefficients as a linear function of the flow direction u: C(u) = e + J u, the
/// tangent at the sampled direction (exact derivatives). Between samples e and J are
/// extrapolated in time like the density; u is each RK stage's own.
#[derive(Clone, Copy, Debug, Default)]
struct AeroLin {
    e_force: Vector3<f64>,
    e_torque: Vector3<f64>,
    j_force: Matrix3<f64>,
    j_torque: Matrix3<f64>,
}

impl AeroLin {
    fn tangent(l: &Linearised, u: &Vector3<f64>) -> Self {
        Self {
            e_force: l.at.force - l.d_force * u,
            e_torque: l.at.torque - l.d_torque * u,
            j_force: l.d_force,
            j_torque: l.d_torque,
        }
    }
}

impl core::ops::Add for AeroLin {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self {
            e_force: self.e_force + o.e_force,
            e_torque: self.e_torque + o.e_torque,
            j_force: self.j_force + o.j_force,
            j_torque: self.j_torque + o.j_torque,
        }
    }
}

impl core::ops::Sub for AeroLin {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self {
            e_force: self.e_force - o.e_force,
            e_torque: self.e_torque - o.e_torque,
            j_force: self.j_force - o.j_force,
            j_torque: self.j_torque - o.j_torque,
        }
    }
}

impl core::ops::Mul<f64> for AeroLin {
    type Output = Self;
    fn mul(self, k: f64) -> Self {
        Self {
            e_force: self.e_force * k,
            e_torque: self.e_torque * k,
            j_force: self.j_force * k,
            j_torque: self.j_torque * k,
        }
    }
}

/// The spacecraft's aerodynamic model.
// One per plant: the panels' variant carries its two linearisations inline (no indirection in
// the RK stages); the size difference costs nothing.
#[allow(clippy::large_enum_variant)]
enum Aero {
    /// The earlier box: one Cd along the relative wind, a fixed centre of pressure.
    Box {
        cd: f64,
        areas: [f64; 3],
        cop: Vector3<f64>,
    },
    /// Flat panels, with the coefficients' linearisation when sampled.
    Panels {
        model: PanelModel,
        lin: Sampled<AeroLin>,
    },
}

/// The aerodynamic model at zero incidence (see [`Plant::aero_reference`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct AeroReference {
    /// Drag area C_D A, m^2 (force along the flow per dynamic pressure).
    pub drag_area_m2: f64,
    /// Yaw stiffness -dC_Tz/dpsi, m^3/rad (positive: weathercock-stable).
    pub yaw_stiffness_m3: f64,
    /// Pitch stiffness -dC_Ty/dtheta, m^3/rad.
    pub pitch_stiffness_m3: f64,
    /// The density it was evaluated at (no variability), kg/m^3.
    pub density_kg_m3: f64,
    /// The relative speed it was evaluated at, m/s.
    pub speed_m_s: f64,
}

/// What one frame of the fine model cost, split by component, for benches (nanoseconds are
/// measured by the bench, this only counts calls).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameCost {
    /// Whole-field gravity evaluations (the closed-form central and J2 terms not counted).
    pub gravity_calls: u32,
    /// NRLMSISE-00 evaluations.
    pub density_calls: u32,
    /// IGRF evaluations.
    pub field_calls: u32,
    /// Wind model evaluations.
    pub wind_calls: u32,
    /// Full evaluations of the panel model (every panel and species).
    pub panel_calls: u32,
}

/// The fine model of GOCE (section III).
pub struct Plant {
    epoch: Epoch,
    theta0: f64,
    gravity: Gravity,
    gravity_stages: GravityStages,
    gravity_memo: StageMemo,
    atmosphere: Atmosphere,
    igrf: Igrf,
    mass: f64,
    inertia: Inertia,
    aero: Aero,
    /// The wind model and its scale factor; `None` = co-rotating air only.
    wind: Option<(Box<dyn WindModel>, f64)>,
    dipole: Vector3<f64>,
    ita: Ita,
    mta: Mta,
    /// The MTAs are fitted (the paper's design); as flown they are not, and deliver nothing.
    mta_fitted: bool,
    /// As flown: the magnetic torquers and the magnetometer.
    torquers: Option<Torquers>,
    magnetometer: Option<Magnetometer>,
    /// The dipole the torquers produced over the last frame (truth), A m^2.
    mtq_last: Vector3<f64>,
    gradiometer: Gradiometer,
    gps: Gps,
    stus: StarTrackers,
    density_var: GaussMarkov,
    density: Sampled<f64>,
    /// Temperature and composition, sampled with the density (the panel model's gas).
    gas: Sampled<Gas>,
    /// The wind (relative to the rotating Earth), J2000 axes, m/s.
    wind_i: Sampled<Vector3<f64>>,
    field: Sampled<Vector3<f64>>,
    substeps: u32,
    state: State,
    frame: u64,
    last_fix: GpsFix,
    cost: FrameCost,
    /// The last two (t, sin, cos) of the Earth angle (see [`Plant::earth_rotation`]).
    earth_memo: [(f64, f64, f64); 2],
    /// The last sample's Earth-fixed position with its geodetic latitude and height: the
    /// density refresh at the next frame start converts the same position.
    geo_memo: (Vector3<f64>, f64, f64),
}

impl std::fmt::Debug for Plant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Plant")
            .field("frame", &self.frame)
            .field("state", &self.state)
            .finish_non_exhaustive()
    }
}

/// Everything a right-hand-side evaluation needs that is fixed over one frame.
struct FrameInputs {
    t0: f64,
    thrust_force: Vector3<f64>,
    thrust_torque: Vector3<f64>,
    density_mult: f64,
    /// The torquers' dipole held over the frame (as flown), body axes, A m^2.
    mtq: Option<Vector3<f64>>,
}

/// Frame means accumulated over the RK stages with the RK4 weights.
#[derive(Default)]
struct Means {
    a_body: Vector3<f64>,
    a_lorf: Vector3<f64>,
    drag_lorf: Vector3<f64>,
    dist_torque: Vector3<f64>,
}

impl Plant {
    /// Build the plant at frame 0 from validated parameters and the run seed.
    pub fn new(cfg: &PlantConfig, seed: u64) -> Result<Self, SimError> {
        Self::build(cfg, seed, None)
    }

    /// [`Self::new`] with a wind model of the caller's in place of `plant.wind.model` (its
    /// scale and update interval still apply): for tools and tests.
    pub fn with_wind_model(
        cfg: &PlantConfig,
        seed: u64,
        model: Box<dyn WindModel>,
    ) -> Result<Self, SimError> {
        Self::build(cfg, seed, Some(model))
    }

    fn build(
        cfg: &PlantConfig,
        seed: u64,
        wind_model: Option<Box<dyn WindModel>>,
    ) -> Result<Self, SimError> {
        cfg.validate()?;
        let streams = Streams::new(seed);
        let epoch = Epoch::parse(&cfg.epoch)?;
        let gravity = Gravity::new(&cfg.gravity)?;
        let igrf = Igrf::new(cfg.magnetic.degree, epoch.jd(0.0) - 2_440_587.5)?;
        let inertia = Inertia::new(&cfg.spacecraft.inertia_kgm2)?;
        let theta0 = epoch.gmst(0.0);

        // Initial orbit: circular at the given altitude, RAAN from the local time of the node.
        let o = &cfg.orbit;
        let raan = epoch.mean_sun_ra(0.0) + (o.ltan_h - 12.0) * 15f64.to_radians();
        let inc = o.inclination_deg.to_radians();
        let u = o.argument_of_latitude_deg.to_radians();
        let p = Vector3::new(raan.cos(), raan.sin(), 0.0);
        let q = Vector3::new(-inc.cos() * raan.sin(), inc.cos() * raan.cos(), inc.sin());
        // Mean geodetic altitude over the orbit: the ellipsoid radius R_eq (1 - f sin^2 lat)
        // averages sin^2 lat = sin^2 i / 2 over a circular orbit.
        let a = R_EQUATOR * (1.0 - WGS84_F * 0.5 * inc.sin().powi(2)) + o.altitude_km * 1e3;
        let r = a * (u.cos() * p + u.sin() * q);
        let g = r_earth(theta0) * gravity.accel_ef(&(r_earth(theta0).transpose() * r));
        // Speed for a circular orbit in the actual radial gravity (not only mu/r^2).
        let speed = (a * (-g.dot(&r) / a)).sqrt();
        let v = speed * (-u.sin() * p + u.cos() * q);
        let r_o = lorf(&r, &v);
        let sc = &cfg.spacecraft;
        let q0 = sc.initial_attitude_urad.map(|x| x * 1e-6);
        let r_b = r_o * rot_zyx(&q0);
        let att = UnitQuaternion::from_matrix(&r_b);
        let w_lorf = orbit_rate(&r, &v) * r_o.column(1).into_owned();
        let w = r_b.transpose() * w_lorf + Vector3::from(sc.initial_rate_urad_s) * 1e-6;

        let dt = FRAME_PERIOD_S;
        let order = cfg.integrator.cache_order as usize;
        let atm = &cfg.atmosphere;
        let ae = &cfg.aero;
        let aero = match ae.model {
            AeroModelName::Box => Aero::Box {
                cd: ae.box_model.drag_coefficient,
                areas: ae.box_model.areas_m2,
                cop: Vector3::from(ae.box_model.cop_offset_m),
            },
            AeroModelName::Panels => {
                let com = Vector3::from(ae.com_m);
                let mut panels = Vec::with_capacity(2 * ae.panels.len());
                for p in &ae.panels {
                    let one = Panel {
                        name: p.name.clone(),
                        area_m2: p.area_m2 * p.unshadowed_share,
                        normal: Vector3::from(p.normal),
                        centroid_m: Vector3::from(p.centroid_m) - com,
                    };
                    if p.two_sided {
                        panels.push(Panel {
                            name: format!("{} (back)", p.name),
                            normal: -one.normal,
                            ..one.clone()
                        });
                    }
                    panels.push(one);
                }
                Aero::Panels {
                    model: PanelModel::new(
                        "plant.aero.panels",
                        panels,
                        ae.energy_accommodation,
                        ae.wall_temperature_k,
                    )?,
                    // Linear whatever the order: the samples follow the attitude's motion (the
                    // tangent is taken at the sampled flow direction), which a parabola
                    // through three of them amplifies (measured: scenarios/default.toml).
                    lin: Sampled::new(
                        frames_of("plant.aero.update_interval_s", ae.update_interval_s, true)?,
                        1,
                    ),
                }
            }
        };
        let wc = &cfg.wind;
        let wind: Option<(Box<dyn WindModel>, f64)> = match (wind_model, wc.model) {
            (Some(m), _) => Some((m, wc.scale)),
            (None, WindModelName::Off) => None,
            (None, WindModelName::Hwm93) => {
                Some((Box::new(crate::wind::hwm93::Hwm93::new()?), wc.scale))
            }
            (None, WindModelName::Hwm14) => {
                let dir = wc.hwm14_data_dir.as_deref().unwrap_or_default();
                Some((
                    Box::new(crate::wind::hwm14::Hwm14::load(std::path::Path::new(dir))?),
                    wc.scale,
                ))
            }
        };
        let density_interval = frames_of(
            "plant.atmosphere.update_interval_s",
            atm.update_interval_s,
            true,
        )?;
        let mut plant = Self {
            epoch,
            theta0,
            gravity,
            gravity_stages: cfg.gravity.stages,
            gravity_memo: StageMemo::new(cfg.gravity.boundary_every),
            atmosphere: Atmosphere::new(atm.activity()),
            igrf,
            mass: sc.mass_kg,
            inertia,
            aero,
            wind,
            dipole: Vector3::from(cfg.magnetic.residual_dipole_am2),
            ita: Ita::new(&cfg.ita, &streams),
            mta: Mta::new(&cfg.mta, &streams),
            mta_fitted: cfg.attitude_actuators == AttitudeActuators::Mta,
            torquers: (cfg.attitude_actuators == AttitudeActuators::Torquers)
                .then(|| Torquers::new(&cfg.torquers, &streams)),
            magnetometer: (cfg.attitude_actuators == AttitudeActuators::Torquers)
                .then(|| Magnetometer::new(&cfg.magnetometer, &streams)),
            mtq_last: Vector3::zeros(),
            gradiometer: Gradiometer::new(&cfg.gradiometer, &streams),
            gps: Gps::new(&cfg.gps, &streams),
            stus: StarTrackers::new(&cfg.star_tracker, &streams),
            density_var: GaussMarkov::new(
                atm.variability_sigma,
                atm.variability_tau_s,
                dt,
                streams.gauss("atmosphere.variability"),
            ),
            density: Sampled::new(density_interval, order),
            gas: Sampled::new(density_interval, order),
            wind_i: Sampled::new(
                frames_of("plant.wind.update_interval_s", wc.update_interval_s, true)?,
                order,
            ),
            field: Sampled::new(
                frames_of(
                    "plant.magnetic.update_interval_s",
                    cfg.magnetic.update_interval_s,
                    true,
                )?,
                order,
            ),
            substeps: cfg.integrator.substeps,
            state: State { r, v, q: att, w },
            frame: 0,
            last_fix: GpsFix {
                time: 0.0,
                position: [0.0; 3],
                velocity: [0.0; 3],
            },
            cost: FrameCost::default(),
            earth_memo: [(f64::NAN, 0.0, 1.0); 2],
            geo_memo: (Vector3::repeat(f64::NAN), 0.0, 0.0),
        };
        // Seed the extrapolating caches with samples at t0 and the next `order` refresh times,
        // those at Taylor-predicted positions (error ~ jerk h^3 / 6, along track: ~2 m at 10 s,
        // a density change of ~1e-7; radially h^4 n^4 r / 24 ~ 5 mm) and attitudes (turned by
        // the initial rate); each refresh replaces its prediction. Forward, not backward: a
        // run starting at midnight would otherwise sample the previous day, where
        // NRLMSISE-00's day-of-year terms jump. The order matters: the panels' linearisation
        // reads the gas and the wind.
        let s0 = plant.state;
        let ahead_of = |frames: u64| {
            let h = frames as f64 * dt;
            if frames == 0 {
                return (h, s0);
            }
            let turned = s0.q * UnitQuaternion::from_scaled_axis(s0.w * h);
            (
                h,
                State {
                    r: r + v * h + 0.5 * g * h * h,
                    v: v + g * h,
                    q: turned,
                    w: s0.w,
                },
            )
        };
        let seeds =
            |interval: u64, order: usize| (0..=order as u64).map(move |m| ahead_of(m * interval));
        if plant.density.interval > 0 {
            let needs_gas = plant.needs_gas();
            for (t, st) in seeds(plant.density.interval, order) {
                if needs_gas {
                    let (d, gas) = plant.atmosphere_exact(t, &st.r);
                    plant.density.push(t, d);
                    plant.gas.push(t, gas);
                } else {
                    let d = plant.density_exact(t, &st.r);
                    plant.density.push(t, d);
                }
            }
        }
        if plant.field.interval > 0 {
            for (t, st) in seeds(plant.field.interval, order) {
                let b = plant.field_exact(t, &st.r);
                plant.field.push(t, b);
            }
        }
        if plant.wind.is_some() && plant.wind_i.interval > 0 {
            for (t, st) in seeds(plant.wind_i.interval, order) {
                let w = plant.wind_exact(t, &st.r);
                plant.wind_i.push(t, w);
            }
        }
        if let Aero::Panels { lin, .. } = &plant.aero {
            if lin.interval > 0 {
                for (t, st) in seeds(lin.interval, 1) {
                    let l = plant.linearise(t, &st);
                    if let Aero::Panels { lin, .. } = &mut plant.aero {
                        lin.push(t, l);
                    }
                }
            }
        }
        Ok(plant)
    }

    /// Current frame number.
    pub fn frame(&self) -> u64 {
        self.frame
    }

    /// Current 6-axis state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// An error naming the frame and the state if any component is not finite, or the frame
    /// and altitude once the orbit is below [`crate::REENTRY_FLOOR_KM`] (checked by the runners
    /// after every step, so a run stops where the state broke or re-entered, not at the report).
    pub fn check_state(&self) -> Result<(), SimError> {
        let s = &self.state;
        let q = s.q.quaternion();
        let finite =
            s.r.iter()
                .chain(s.v.iter())
                .chain(s.w.iter())
                .all(|x| x.is_finite())
                && [q.w, q.i, q.j, q.k].iter().all(|x| x.is_finite());
        let limit = crate::MAX_ROTATION_PER_STEP * self.substeps as f64 / FRAME_PERIOD_S;
        let rate = s.w.norm();
        if finite && rate > limit {
            return Err(SimError::Diverged {
                frame: self.frame,
                omega_rad_s: rate,
                limit_rad_s: limit,
                omega: [s.w.x, s.w.y, s.w.z],
            });
        }
        // The geodetic height of the last truth sample (a step always takes one).
        let height = self.geo_memo.2;
        if finite && self.frame > 0 && height < crate::REENTRY_FLOOR_KM * 1e3 {
            return Err(SimError::Reentry {
                frame: self.frame,
                altitude_km: height / 1e3,
                floor_km: crate::REENTRY_FLOOR_KM,
            });
        }
        if finite {
            Ok(())
        } else {
            Err(SimError::NonFinite {
                frame: self.frame,
                state: format!(
                    "r = {:?} m, v = {:?} m/s, q = {:?}, omega = {:?} rad/s",
                    s.r.as_slice(),
                    s.v.as_slice(),
                    [q.w, q.i, q.j, q.k],
                    s.w.as_slice()
                ),
            })
        }
    }

    /// The gravity model (for benches and tests).
    pub fn gravity(&self) -> &Gravity {
        &self.gravity
    }

    /// The atmosphere model (for benches and tests).
    pub fn atmosphere(&self) -> &Atmosphere {
        &self.atmosphere
    }

    /// The panel model, when the aerodynamics are panels (for benches and tests).
    pub fn panel_model(&self) -> Option<&PanelModel> {
        match &self.aero {
            Aero::Panels { model, .. } => Some(model),
            Aero::Box { .. } => None,
        }
    }

    /// The magnetic field model (for benches and tests).
    pub fn igrf(&self) -> &Igrf {
        &self.igrf
    }

    /// The scenario epoch.
    pub fn epoch(&self) -> &Epoch {
        &self.epoch
    }

    /// The MTA set (geometry for B_m).
    pub fn mta(&self) -> &Mta {
        &self.mta
    }

    /// Spacecraft mass, kg.
    pub fn mass(&self) -> f64 {
        self.mass
    }

    /// Environment calls made in the last frame.
    pub fn last_cost(&self) -> FrameCost {
        self.cost
    }

    /// Earth angle at `t`.
    #[inline]
    fn theta(&self, t: f64) -> f64 {
        self.theta0 + EARTH_RATE * t
    }

    /// R_E at `t` through a two-entry memo: a frame needs it at t_i, t_i + h/2 (stages 2 and
    /// 3), t_i + h and at the sample time t_{i+1}, where the next frame's first stage needs it
    /// again. A hit returns the sine and cosine computed for the same `t`, so the same bits.
    #[inline]
    fn earth_rotation(&mut self, t: f64) -> Matrix3<f64> {
        let [a, b] = self.earth_memo;
        let (s, c) = if a.0 == t {
            (a.1, a.2)
        } else if b.0 == t {
            (b.1, b.2)
        } else {
            let (s, c) = self.theta(t).sin_cos();
            self.earth_memo = [(t, s, c), a];
            (s, c)
        };
        r_earth_sin_cos(s, c)
    }

    /// NRLMSISE-00 density at J2000 position `r` and time `t`, without variability.
    pub fn density_exact(&self, t: f64, r: &Vector3<f64>) -> f64 {
        let (r_ef, lat, h) = self.geodetic(t, r);
        let lon = r_ef.y.atan2(r_ef.x);
        let (doy, ut) = self.epoch.doy_ut(t);
        self.atmosphere.density(lat, lon, h, doy, ut)
    }

    /// NRLMSISE-00 density without variability, with the gas's temperature and composition,
    /// at J2000 position `r` and time `t` (the density has [`Self::density_exact`]'s bits).
    pub fn atmosphere_exact(&self, t: f64, r: &Vector3<f64>) -> (f64, Gas) {
        let (r_ef, lat, h) = self.geodetic(t, r);
        let lon = r_ef.y.atan2(r_ef.x);
        let (doy, ut) = self.epoch.doy_ut(t);
        self.atmosphere.sample(lat, lon, h, doy, ut)
    }

    /// Earth-fixed position of J2000 `r` at `t`, with its geodetic latitude (rad) and height
    /// (m), through the memo of the last sample's conversion.
    fn geodetic(&self, t: f64, r: &Vector3<f64>) -> (Vector3<f64>, f64, f64) {
        let r_ef = r_earth(self.theta(t)).transpose() * r;
        // A pure function of r_ef: the memo, when its input has the same bits, is its result.
        let (m, lat, h) = self.geo_memo;
        let same = m
            .iter()
            .zip(r_ef.iter())
            .all(|(a, b)| a.to_bits() == b.to_bits());
        if same {
            (r_ef, lat, h)
        } else {
            let (lat, h) = geodetic_lat_height(&r_ef);
            (r_ef, lat, h)
        }
    }

    /// The wind model's wind at J2000 position `r` and time `t`, scaled, J2000 axes, m/s
    /// (zero without a wind model): its north and east components along the local geodetic
    /// north and east, turned from Earth-fixed into J2000 axes.
    pub fn wind_exact(&self, t: f64, r: &Vector3<f64>) -> Vector3<f64> {
        let Some((model, scale)) = &self.wind else {
            return Vector3::zeros();
        };
        let (r_ef, lat, h) = self.geodetic(t, r);
        let lon = r_ef.y.atan2(r_ef.x);
        let (doy, ut) = self.epoch.doy_ut(t);
        let a = self.atmosphere.activity();
        let [north, east] = model.wind(&WindPoint {
            doy,
            ut_s: ut,
            alt_km: h / 1000.0,
            lat_deg: lat.to_degrees(),
            lon_deg: lon.to_degrees(),
            f107: a.f107_daily,
            f107a: a.f107_81day,
            ap: a.ap,
        });
        let (n, e) = north_east(lat, lon);
        r_earth(self.theta(t)) * ((north * n + east * e) * *scale)
    }

    /// Whether the aerodynamic model needs the gas's temperature and composition.
    fn needs_gas(&self) -> bool {
        matches!(self.aero, Aero::Panels { .. })
    }

    /// The wind at `t` for state `s`: sampled, or exact when not cached.
    #[inline]
    fn wind_at(&mut self, t: f64, r: &Vector3<f64>) -> Option<Vector3<f64>> {
        self.wind.as_ref()?;
        Some(if self.wind_i.interval == 0 {
            self.cost.wind_calls += 1;
            self.wind_exact(t, r)
        } else {
            self.wind_i.at(t)
        })
    }

    /// The gas at `t`: sampled with the density, or exact when the density is not cached.
    #[inline]
    fn gas_at(&mut self, t: f64, r: &Vector3<f64>) -> Gas {
        if self.gas.interval == 0 {
            self.cost.density_calls += 1;
            self.atmosphere_exact(t, r).1
        } else {
            self.gas.at(t)
        }
    }

    /// The panel model's tangent at the flow direction of state `s` at `t` (its gas and wind
    /// as the frame's stages see them). Panels only.
    fn linearise(&mut self, t: f64, s: &State) -> AeroLin {
        let wind = self.wind_at(t, &s.r);
        let rbt = s.q.to_rotation_matrix().into_inner().transpose();
        let v_rel_b = rbt * relative_velocity(s, wind);
        let gas = self.gas_at(t, &s.r);
        let speed = v_rel_b.norm();
        let u = -v_rel_b / speed;
        self.cost.panel_calls += 1;
        match &self.aero {
            Aero::Panels { model, .. } => AeroLin::tangent(&model.linearised(&u, speed, &gas), &u),
            Aero::Box { .. } => AeroLin::default(),
        }
    }

    /// Aerodynamic force and torque about the COM, body axes, for density `rho` and the
    /// relative velocity `v_rel_b` (body axes) at `t`.
    #[inline]
    fn aero_loads(
        &mut self,
        t: f64,
        rho: f64,
        v_rel_b: &Vector3<f64>,
        r: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let exact = matches!(&self.aero, Aero::Panels { lin, .. } if lin.interval == 0);
        let gas = exact.then(|| self.gas_at(t, r));
        // The panels' flow direction and dynamic pressure.
        let flow = || {
            let speed = v_rel_b.norm();
            (-v_rel_b / speed, speed, 0.5 * rho * speed * speed)
        };
        match (&mut self.aero, gas) {
            (Aero::Box { cd, areas, cop }, _) => {
                let f = drag_force(rho, *cd, areas, v_rel_b);
                (f, cop.cross(&f))
            }
            (Aero::Panels { model, .. }, Some(gas)) => {
                self.cost.panel_calls += 1;
                let (u, speed, q) = flow();
                let c = model.coefficients(&u, speed, &gas);
                (q * c.force, q * c.torque)
            }
            (Aero::Panels { lin, .. }, None) => {
                let (u, _, q) = flow();
                // e and J both extrapolated: e + J u nearly cancels (both are O(C)), so holding
                // either alone is an O(C) error, not a small one.
                let c = lin.at(t);
                (
                    q * (c.e_force + c.j_force * u),
                    q * (c.e_torque + c.j_torque * u),
                )
            }
        }
    }

    /// IGRF field at J2000 position `r` and time `t`, J2000 axes, tesla.
    pub fn field_exact(&self, t: f64, r: &Vector3<f64>) -> Vector3<f64> {
        let re = r_earth(self.theta(t));
        re * self.igrf.field_ef(&(re.transpose() * r), t / 86_400.0)
    }

    /// Right-hand side at RK4 stage `stage`, absolute time `t`, for state `s`; accumulates frame
    /// means with the stage's weight times `inv_sub` (1 / the number of sub-steps).
    #[inline]
    fn loads(
        &mut self,
        stage: Stage,
        t: f64,
        s: &State,
        inp: &FrameInputs,
        inv_sub: f64,
        means: &mut Means,
    ) -> Loads {
        let wgt = stage.weight * inv_sub;
        let re = self.earth_rotation(t);
        let r_ef = re.transpose() * s.r;
        let g = re
            * self.gravity.accel_stage(
                self.gravity_stages,
                &mut self.gravity_memo,
                stage.index,
                &r_ef,
            );
        let rb: Matrix3<f64> = s.q.to_rotation_matrix().into_inner();
        let rbt = rb.transpose();

        let rho = if self.density.interval == 0 {
            self.cost.density_calls += 1;
            self.density_exact(t, &s.r)
        } else {
            self.density.at(t)
        } * inp.density_mult;
        let wind = self.wind_at(t, &s.r);
        let v_rel_b = rbt * relative_velocity(s, wind);
        let (f_drag, aero_torque) = self.aero_loads(t, rho, &v_rel_b, &s.r);
        let a_ng = (f_drag + inp.thrust_force) / self.mass;

        let b_inertial = if self.field.interval == 0 {
            self.cost.field_calls += 1;
            self.field_exact(t, &s.r)
        } else {
            self.field.at(t)
        };
        let dist = aero_torque
            + gravity_gradient_torque(self.gravity.mu(), &(rbt * s.r), &self.inertia.j)
            + self.dipole.cross(&(rbt * b_inertial));

        let r_o = lorf(&s.r, &s.v);
        let rot = r_o.transpose() * rb;
        means.a_body += a_ng * wgt;
        means.a_lorf += rot * a_ng * wgt;
        means.drag_lorf += rot * f_drag * wgt;
        means.dist_torque += dist * wgt;
        // The torquers' m x B is a control torque, not a disturbance (kept out of `dist`).
        let torque = match &inp.mtq {
            Some(m) => dist + inp.thrust_torque + m.cross(&(rbt * b_inertial)),
            None => dist + inp.thrust_torque,
        };
        Loads {
            accel: g + rb * a_ng,
            torque,
        }
    }

    /// Frame 0: sensors and truth before any command (the gradiometer has no past-frame mean
    /// yet, so its validity bits are clear).
    pub fn initial(&mut self) -> (SensorFrame, TruthFrame) {
        let zero = Vector3::zeros();
        let means = Means::default();
        self.sample(&means, &zero, 0.0, [0.0; N_MTA], false)
    }

    /// Hold `cmd` over [t_i, t_{i+1}), integrate, and return sensor and truth frames i+1.
    pub fn step(&mut self, cmd: &CommandFrame) -> (SensorFrame, TruthFrame) {
        self.cost = FrameCost::default();
        let i = self.frame;
        let t0 = i as f64 * FRAME_PERIOD_S;
        // Refresh the slowly varying environment at the frame start.
        let due = |interval: u64| interval > 0 && i > 0 && i.is_multiple_of(interval);
        if due(self.density.interval) {
            if self.needs_gas() {
                let (d, gas) = self.atmosphere_exact(t0, &self.state.r);
                self.density.push(t0, d);
                self.gas.push(t0, gas);
            } else {
                let d = self.density_exact(t0, &self.state.r);
                self.density.push(t0, d);
            }
            self.cost.density_calls += 1;
        }
        if due(self.field.interval) {
            let b = self.field_exact(t0, &self.state.r);
            self.field.push(t0, b);
            self.cost.field_calls += 1;
        }
        if self.wind.is_some() && due(self.wind_i.interval) {
            let w = self.wind_exact(t0, &self.state.r);
            self.wind_i.push(t0, w);
            self.cost.wind_calls += 1;
        }
        if let Aero::Panels { lin, .. } = &self.aero {
            if due(lin.interval) {
                let s = self.state;
                let l = self.linearise(t0, &s);
                if let Aero::Panels { lin, .. } = &mut self.aero {
                    lin.push(t0, l);
                }
            }
        }
        let density_mult = 1.0 + self.density_var.value();
        self.density_var.sample();

        let ita = self.ita.deliver(cmd.ita_thrust);
        // Not fitted, the MTAs draw no noise and deliver nothing.
        let mta = if self.mta_fitted {
            self.mta.deliver(&cmd.mta_thrust)
        } else {
            [0.0; N_MTA]
        };
        let mtq = self.torquers.as_ref().map(|q| q.deliver(&cmd.mtq_dipole));
        self.mtq_last = mtq.unwrap_or_else(Vector3::zeros);
        let mut thrust_force = ita * self.ita.thruster.direction;
        let mut thrust_torque = ita * self.ita.thruster.torque_per_newton();
        for (k, th) in self.mta.geometry.thrusters.iter().enumerate() {
            thrust_force += mta[k] * th.direction;
            thrust_torque += mta[k] * th.torque_per_newton();
        }
        let inp = FrameInputs {
            t0,
            thrust_force,
            thrust_torque,
            density_mult,
            mtq,
        };
        let w0 = self.state.w;
        let mut means = Means::default();
        let h = FRAME_PERIOD_S / self.substeps as f64;
        let inertia = self.inertia;
        let inv_sub = 1.0 / self.substeps as f64;
        let evaluations = self.gravity_memo.evaluations;
        for k in 0..self.substeps {
            let ts = inp.t0 + k as f64 * h;
            let s = self.state;
            self.state = rk4_step(&s, h, &inertia, |stage, st| {
                self.loads(stage, ts + stage.offset, st, &inp, inv_sub, &mut means)
            });
        }
        self.cost.gravity_calls = self.gravity_memo.evaluations.wrapping_sub(evaluations);
        self.frame += 1;
        let w_dot = (self.state.w - w0) / FRAME_PERIOD_S;
        self.sample(&means, &w_dot, ita, mta, true)
    }

    /// Sensors and truth at the current frame.
    fn sample(
        &mut self,
        means: &Means,
        w_dot: &Vector3<f64>,
        ita: f64,
        mta: [f64; N_MTA],
        grad_valid: bool,
    ) -> (SensorFrame, TruthFrame) {
        let i = self.frame;
        let t = i as f64 * FRAME_PERIOD_S;
        let s = self.state;
        let mut valid = 0;
        let (grad_linear, grad_angular) = if grad_valid {
            valid |= sensor_valid::GRAD_LINEAR | sensor_valid::GRAD_ANGULAR;
            self.gradiometer.measure(&means.a_body, w_dot)
        } else {
            ([0.0; 3], [0.0; 3])
        };
        if let Some(fix) = self.gps.frame(i, &s.r, &s.v) {
            self.last_fix = fix;
            valid |= sensor_valid::GPS;
        }
        let (stu_unit, qs) = self.stus.frame(i, &s.q);
        let stu_quaternion = match qs {
            Some(q) => {
                valid |= sensor_valid::STU;
                let q = q.quaternion();
                [q.w, q.i, q.j, q.k]
            }
            None => [0.0; 4],
        };
        // As flown: the field in body axes (truth) and the magnetometer's reading of it. The
        // MTA design has neither (its frames carry zeros, and its frame costs nothing more).
        let rb: Matrix3<f64> = s.q.to_rotation_matrix().into_inner();
        let mut field_body = Vector3::zeros();
        let mut magnetometer = [0.0; 3];
        if self.magnetometer.is_some() {
            let b_inertial = if self.field.interval == 0 {
                self.field_exact(t, &s.r)
            } else {
                self.field.at(t)
            };
            field_body = rb.transpose() * b_inertial;
            if let Some(m) = self.magnetometer.as_mut() {
                valid |= sensor_valid::MAGNETOMETER;
                magnetometer = m.measure(&field_body);
            }
        }
        let sensors = SensorFrame {
            frame: i,
            time: t,
            valid,
            stu_unit,
            grad_linear,
            grad_angular,
            gps_position: self.last_fix.position,
            gps_velocity: self.last_fix.velocity,
            gps_time: self.last_fix.time,
            stu_quaternion,
            magnetometer,
        };

        let r_o = lorf(&s.r, &s.v);
        let w_o = orbit_rate(&s.r, &s.v);
        let delta_omega = s.w - rb.transpose() * (w_o * r_o.column(1).into_owned());
        let euler = euler_zyx(&(r_o.transpose() * rb));
        let r_ef = self.earth_rotation(t).transpose() * s.r;
        let (lat, altitude, lat_sin_cos) = geodetic_lat_height_sin_cos(&r_ef);
        self.geo_memo = (r_ef, lat, altitude);
        let density = if self.density.interval == 0 {
            self.density_exact(t, &s.r)
        } else {
            self.density.at(t)
        } * (1.0 + self.density_var.value());
        // The air at t_i: the wind in local north and east, the relative velocity and the
        // aerodynamic loads as a right-hand side at t_i would see them.
        let longitude = r_ef.y.atan2(r_ef.x);
        let wind = self.wind_at(t, &s.r);
        let wind_ne = match wind {
            Some(w) => {
                let (n, e) =
                    north_east_of(lat_sin_cos, &r_ef).unwrap_or_else(|| north_east(lat, longitude));
                let w_ef = self.earth_rotation(t).transpose() * w;
                [w_ef.dot(&n), w_ef.dot(&e)]
            }
            None => [0.0; 2],
        };
        let v_rel_b = rb.transpose() * relative_velocity(&s, wind);
        let (aero_force, aero_torque) = self.aero_loads(t, density, &v_rel_b, &s.r);
        let temperature = if self.needs_gas() {
            self.gas_at(t, &s.r).temp_k
        } else {
            0.0
        };
        let q = s.q.quaternion();
        let truth = TruthFrame {
            frame: i,
            time: t,
            position: s.r.into(),
            velocity: s.v.into(),
            attitude: [q.w, q.i, q.j, q.k],
            omega: s.w.into(),
            accel_lorf: means.a_lorf.into(),
            accel_body: means.a_body.into(),
            omega_dot: (*w_dot).into(),
            delta_omega: delta_omega.into(),
            euler,
            drag_lorf: means.drag_lorf.into(),
            disturbance_torque: means.dist_torque.into(),
            density,
            altitude,
            orbit_rate: w_o,
            ita_actual: ita,
            mta_actual: mta,
            mtq_actual: self.mtq_last.into(),
            field_body: field_body.into(),
            latitude: lat,
            longitude,
            wind_ne,
            v_rel_body: v_rel_b.into(),
            aero_force: aero_force.into(),
            aero_torque: aero_torque.into(),
            temperature,
        };
        (sensors, truth)
    }

    /// Along-track drag at `samples` points evenly spaced over one revolution of the initial
    /// circular orbit, attitude on LORF, no density variability, N. The orbit is rotated
    /// rigidly about its normal (J2 moves it by ~0.07 deg in one revolution, negligible here).
    pub fn drag_along_initial_orbit(&self, samples: usize) -> Vec<f64> {
        self.drag_over_revolutions(1.0, samples)
    }

    /// [`Self::drag_along_initial_orbit`] over `revolutions` turns (the Earth turns beneath,
    /// so a day of them crosses every longitude), `per_rev` samples a turn.
    pub fn drag_over_revolutions(&self, revolutions: f64, per_rev: usize) -> Vec<f64> {
        let (r0, v0) = (self.state.r, self.state.v);
        let h = nalgebra::Unit::new_normalize(r0.cross(&v0));
        let n = orbit_rate(&r0, &v0);
        let samples = (revolutions * per_rev as f64).ceil() as usize;
        (0..samples)
            .map(|k| {
                let u = k as f64 * std::f64::consts::TAU / per_rev as f64;
                let rot = nalgebra::Rotation3::from_axis_angle(&h, u);
                let (r, v) = (rot * r0, rot * v0);
                let t = u / n;
                let v_rel = v - Vector3::new(-EARTH_RATE * r.y, EARTH_RATE * r.x, 0.0);
                let v_rel = match self.wind {
                    Some(_) => v_rel - self.wind_exact(t, &r),
                    None => v_rel,
                };
                let v_rel_o = lorf(&r, &v).transpose() * v_rel;
                -self.aero_force_exact(t, &r, &v_rel_o).x
            })
            .collect()
    }

    /// The aerodynamic force at `t` and J2000 position `r` for the relative velocity `v_rel_b`
    /// in body axes (no density variability), every model evaluated exactly, body axes, N.
    fn aero_force_exact(&self, t: f64, r: &Vector3<f64>, v_rel_b: &Vector3<f64>) -> Vector3<f64> {
        match &self.aero {
            Aero::Box { cd, areas, .. } => {
                drag_force(self.density_exact(t, r), *cd, areas, v_rel_b)
            }
            Aero::Panels { model, .. } => {
                let (rho, gas) = self.atmosphere_exact(t, r);
                let speed = v_rel_b.norm();
                let c = model.coefficients(&(-v_rel_b / speed), speed, &gas);
                0.5 * rho * speed * speed * c.force
            }
        }
    }

    /// The aerodynamic model at zero incidence, per unit dynamic pressure, for the gas and the
    /// relative speed of the initial state (co-rotating air, no wind): its drag area and its
    /// yaw and pitch stiffness (central differences of the exact torque over +-1e-4 rad).
    /// Multiplied by q = rho V^2 / 2 they give N and N m/rad.
    pub fn aero_reference(&self) -> AeroReference {
        let s = &self.state;
        let (rho, gas) = self.atmosphere_exact(0.0, &s.r);
        let speed = (s.v - Vector3::new(-EARTH_RATE * s.r.y, EARTH_RATE * s.r.x, 0.0)).norm();
        // Force and torque per q for the flow along u (unit, body axes).
        let per_q = |u: Vector3<f64>| -> (Vector3<f64>, Vector3<f64>) {
            match &self.aero {
                Aero::Box { cd, areas, cop } => {
                    // drag_force per q: the box's force for a unit density and speed.
                    let f = drag_force(2.0, *cd, areas, &(-u));
                    (f, cop.cross(&f))
                }
                Aero::Panels { model, .. } => {
                    let c = model.coefficients(&u, speed, &gas);
                    (c.force, c.torque)
                }
            }
        };
        let d = 1e-4;
        // Yawing the body by psi turns the flow, seen from the body, by -psi about z; pitching
        // by theta, by -theta about y.
        let turned = |axis: Vector3<f64>, angle: f64| {
            nalgebra::Rotation3::from_scaled_axis(axis * -angle) * -Vector3::x()
        };
        let yaw =
            -(per_q(turned(Vector3::z(), d)).1.z - per_q(turned(Vector3::z(), -d)).1.z) / (2.0 * d);
        let pitch =
            -(per_q(turned(Vector3::y(), d)).1.y - per_q(turned(Vector3::y(), -d)).1.y) / (2.0 * d);
        AeroReference {
            drag_area_m2: -per_q(-Vector3::x()).0.x,
            yaw_stiffness_m3: yaw,
            pitch_stiffness_m3: pitch,
            density_kg_m3: rho,
            speed_m_s: speed,
        }
    }

    /// Orbital period of the initial orbit, s.
    pub fn initial_period(&self) -> f64 {
        std::f64::consts::TAU / orbit_rate(&self.state.r, &self.state.v)
    }

    /// Mean of [`Self::drag_along_initial_orbit`] over 180 points, N: the open-loop ITA level
    /// ("held at the mean drag").
    pub fn orbit_mean_drag(&self) -> f64 {
        let d = self.drag_along_initial_orbit(180);
        d.iter().sum::<f64>() / d.len() as f64
    }
}

/// Velocity relative to the air: the co-rotating atmosphere plus the wind (J2000 axes).
#[inline]
fn relative_velocity(s: &State, wind: Option<Vector3<f64>>) -> Vector3<f64> {
    let v_rel = s.v - Vector3::new(-EARTH_RATE * s.r.y, EARTH_RATE * s.r.x, 0.0);
    match wind {
        Some(w) => v_rel - w,
        None => v_rel,
    }
}

/// Local geodetic north and east, Earth-fixed axes, at geodetic latitude and longitude (rad).
#[inline]
fn north_east(lat: f64, lon: f64) -> (Vector3<f64>, Vector3<f64>) {
    north_east_sin_cos(lat.sin_cos(), lon.sin_cos())
}

/// [`north_east`] from the latitude's sine and cosine and the longitude's of Earth-fixed `r`
/// (y / rho and x / rho: no trigonometry); `None` on the axis, where the longitude's are not.
#[inline]
fn north_east_of(
    lat_sin_cos: (f64, f64),
    r_ef: &Vector3<f64>,
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let rho = (r_ef.x * r_ef.x + r_ef.y * r_ef.y).sqrt();
    (rho > 0.0).then(|| north_east_sin_cos(lat_sin_cos, (r_ef.y / rho, r_ef.x / rho)))
}

#[inline]
fn north_east_sin_cos((sp, cp): (f64, f64), (sl, cl): (f64, f64)) -> (Vector3<f64>, Vector3<f64>) {
    (
        Vector3::new(-sp * cl, -sp * sl, cp),
        Vector3::new(-sl, cl, 0.0),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn caches_extrapolate_lines_and_parabolas_exactly_and_replace_predictions() {
        let f = |t: f64| 3.0 - 2.0 * t + 0.25 * t * t;
        let mut quad = Sampled::<f64>::new(50, 2);
        let mut lin = Sampled::<f64>::new(50, 1);
        for t in [0.0, 5.0, 10.0] {
            quad.push(t, f(t) + 1.0); // a prediction, replaced below
            quad.push(t, f(t));
            lin.push(t, 1.0 + 0.5 * t);
        }
        for t in [10.0, 12.5, 15.0] {
            // Exact up to round-off of O(1) values (a few ulp).
            assert!((quad.at(t) - f(t)).abs() < 1e-13, "{t}: {}", quad.at(t));
            assert!((lin.at(t) - (1.0 + 0.5 * t)).abs() < 1e-13);
        }
        // Linear from the last two only: its error on a parabola is f''/2 (t - t1)(t - t2).
        let mut lin = Sampled::<f64>::new(50, 1);
        for t in [0.0, 5.0, 10.0] {
            lin.push(t, f(t));
        }
        let miss = 0.5 / 2.0 * (15.0 - 5.0) * (15.0 - 10.0);
        assert!((lin.at(15.0) - (f(15.0) - miss)).abs() < 1e-12);
    }

    #[test]
    fn a_non_finite_state_is_named_with_its_frame() {
        let table: toml::Table =
            toml::from_str(include_str!("../../scenarios/default.toml")).unwrap();
        let cfg: PlantConfig = table["plant"].clone().try_into().unwrap();
        let mut p = Plant::new(&cfg, 1).unwrap();
        p.initial();
        p.step(&CommandFrame::default());
        assert!(p.check_state().is_ok());
        p.state.w.y = f64::NAN;
        let e = p.check_state().unwrap_err().to_string();
        assert!(
            e.contains("frame 1") && e.contains("omega") && e.contains("NaN"),
            "{e}"
        );
    }
}
