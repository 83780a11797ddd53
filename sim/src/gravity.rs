//! Gravity: spherical harmonics from satkit (eq. 5's g) and the gravity-gradient torque.
//!
//! satkit evaluates the field in the Earth-fixed frame without the centrifugal term, which is
//! what an inertial integration wants; the rotation to J2000 is ours (see `earth`).

use nalgebra::{Matrix3, Vector3};
use satkit::earthgravity::{ensure_loaded, Gravity as Model, GravityModel};

use crate::config::{GravityConfig, GravityModelName};
use crate::SimError;

/// A loaded spherical-harmonic model truncated at a degree and order.
#[derive(Clone, Copy)]
pub struct Gravity {
    model: &'static Model,
    degree: usize,
    order: usize,
}

impl std::fmt::Debug for Gravity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Gravity({} {}x{})",
            self.model.name, self.degree, self.order
        )
    }
}

impl Gravity {
    /// Load the compiled-in coefficients (no file or network access for JGM3/EGM96).
    pub fn new(cfg: &GravityConfig) -> Result<Self, SimError> {
        let which = match cfg.model {
            GravityModelName::JGM3 => GravityModel::JGM3,
            GravityModelName::EGM96 => GravityModel::EGM96,
        };
        let model = ensure_loaded(which).map_err(|e| SimError::Gravity {
            model: format!("{which}"),
            reason: e.to_string(),
        })?;
        Ok(Self {
            model,
            degree: cfg.degree,
            order: cfg.order,
        })
    }

    /// Gravitational parameter GM of the model, m^3/s^2.
    pub fn mu(&self) -> f64 {
        self.model.gravity_constant
    }

    /// Gravity acceleration at an Earth-fixed position, Earth-fixed axes, m/s^2.
    #[inline]
    pub fn accel_ef(&self, r_ef: &Vector3<f64>) -> Vector3<f64> {
        let p = satkit::mathtypes::Vector3::from_array([r_ef.x, r_ef.y, r_ef.z]);
        let a = self.model.accel(&p, self.degree, self.order);
        Vector3::new(a[0], a[1], a[2])
    }
}

/// Gravity-gradient torque 3 mu / r^5 (r_b x J r_b), body axes, for the COM position `r_b` in
/// body axes (point-mass field; J2 corrections are 1e-3 of it).
#[inline]
pub fn gravity_gradient_torque(
    mu: f64,
    r_b: &Vector3<f64>,
    inertia: &Matrix3<f64>,
) -> Vector3<f64> {
    let r2 = r_b.norm_squared();
    let k = 3.0 * mu / (r2 * r2 * r2.sqrt());
    k * r_b.cross(&(inertia * r_b))
}
