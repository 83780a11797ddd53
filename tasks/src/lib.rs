//! DFAC flight software: the Embedded Model Control laws of the paper (sections IV-V).
//!
//! `#![no_std]`, no heap, nalgebra fixed-size types and `libm`, so the same inputs give the
//! same commands on the host and on a target. This crate knows nothing of the plant (`sim`),
//! of iceoryx2, of std or of the clock: it meets the plant only through `dfac-ipc` frames.
//!
//! The control laws themselves are the subject of the DFAC issue; this crate currently holds
//! the open-loop command law used by `dfac run --open-loop`.
#![cfg_attr(not(test), no_std)]
#![deny(missing_docs)]

pub mod open_loop;
