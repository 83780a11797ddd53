//! The fine model of GOCE and its environment (paper section III, eq. 5-12).
//!
//! A [`Plant`] steps one DFAC frame (T = 0.1 s) at a time: it holds a
//! [`dfac_ipc::CommandFrame`] over the frame (zero-order hold), integrates the coupled orbit and
//! attitude dynamics with RK4 sub-steps, and samples its sensors into the next
//! [`dfac_ipc::SensorFrame`] plus a [`dfac_ipc::TruthFrame`] for verification.
//!
//! Environment: spherical-harmonic gravity (satkit, JGM3/EGM96 compiled in, degree x order up to
//! 70; evaluated with satkit's bits by [`gravity`]'s own AVX/FMA code where the CPU has both),
//! NRLMSISE-00 density (tobari) in a co-rotating atmosphere with a Gauss-Markov variability
//! multiplier, IGRF main field (own evaluator, validated against ppigrf on stored vectors),
//! gravity-gradient, aerodynamic and residual-dipole torques. Actuators per eq. 8; sensors per
//! eq. 9-12. Every random source is its own seeded ChaCha stream ([`rng`]).
//!
//! Architecture invariant: `sim` knows nothing of the flight software (`tasks`); the two meet
//! only through `dfac-ipc` frames. Assumed parameter values live in the scenario file, not here.
#![deny(missing_docs)]
#![deny(unsafe_code)]

pub mod actuators;
pub mod aero;
pub mod config;
pub mod dynamics;
pub mod earth;
pub mod envelope;
mod error;
pub mod gravity;
pub mod magnetic;
pub mod noise;
mod plant;
pub mod rng;
pub mod sensors;
pub mod wind;

pub use config::PlantConfig;
pub use error::{DataFileProblem, SimError};
pub use plant::{AeroReference, FrameCost, Plant};

/// Earth rotation rate about the J2000 z axis, rad/s (IERS value).
pub const EARTH_RATE: f64 = 7.292_115_9e-5;

/// The re-entry floor, km of geodetic altitude: below it a run ends ([`SimError::Reentry`]).
/// 120 km is the customary entry interface (where aerodynamic heating begins and an orbit
/// decays within a revolution); the fine model's free-molecular drag and rigid body are for
/// the thermosphere above it, and its accepted initial orbits start at 150 km or higher.
pub const REENTRY_FLOOR_KM: f64 = 120.0;

/// The largest rotation in one integration step the fine model accepts, rad: at 0.1 rad the
/// RK4 step of the attitude is accurate to ~1e-7 rad (its local error goes as the fifth
/// power); the limit on |omega| is this over the step (1 rad/s at the 0.1 s frame without
/// substeps, ten times the largest accepted initial rate). A faster rate means the attitude
/// diverged ([`SimError::Diverged`]).
pub const MAX_ROTATION_PER_STEP: f64 = 0.1;
