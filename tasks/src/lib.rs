//! DFAC flight software: the Embedded Model Control laws of the paper (sections IV-V).
//!
//! `#![no_std]`, no heap, nalgebra fixed-size types and `libm`, so the same inputs give the
//! same commands on the host and on a target. This crate knows nothing of the plant (`sim`),
//! of iceoryx2, of std or of the clock: it meets the plant only through `dfac-ipc` frames.
//!
//! - [`gains`]: gains from eigenvalue sets, with closed-loop eigenvalue checks (section V.C);
//! - [`ml1`]: static noise estimators of the gradiometer axes (eq. 27-30);
//! - [`ml2`]: first-order dynamic attitude measurement law (eq. 31-33);
//! - [`acquisition`]: fast start-up attitude loops, handover to fine pointing;
//! - [`ml3`]: orbit estimator and LORF reference generator (eq. 2, 4, 17, 22);
//! - [`allocation`]: least-thrust MTA allocation with explicit saturation (eq. 25);
//! - [`magnetic`]: the as-flown torquer command m = B x tau / |B|^2 (section III.C);
//! - [`dfac`]: the task set (input hygiene, ML1-3, the command laws of eq. 24-26, allocation,
//!   output), its bus and its schedule table;
//! - [`open_loop`]: the plant-characterisation law.
#![cfg_attr(not(test), no_std)]
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod acquisition;
pub mod allocation;
pub mod dfac;
pub mod gains;
pub mod magnetic;
pub mod ml1;
pub mod ml2;
pub mod ml3;
pub mod open_loop;

pub use dfac::{Bus, DfacConfig, DfacError, DfacTask, DfacTasks, Nominal};
