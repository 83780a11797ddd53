//! The interface between the plant and the DFAC: fixed-size `#[repr(C)]` frames.
//!
//! These frames are the only thing `sim` and `tasks` share (ARCHITECTURE.md, dependency
//! direction). They are plain-old-data so that they can later cross process boundaries
//! zero-copy over iceoryx2 shared memory: no pointers, no padding holes (every struct is laid
//! out with 8-byte fields, or 4-byte fields in pairs: `zerocopy`'s derives prove it at compile
//! time, and the sizes are asserted), and a byte view that is stable for hashing and logs
//! ([`AsBytes`], safe code over those derives).
//!
//! Frame `i` is at sim time `t_i = i T`, `T = 0.1 s`. `SensorFrame i` holds what the sensors
//! deliver at `t_i`; the controller answers with `CommandFrame i`, held by the plant over
//! `[t_i, t_{i+1})` (zero-order hold); the plant then produces `SensorFrame i+1` and the
//! `TruthFrame i+1` that the controller never sees.
//!
//! The `transport` feature (on by default, off for `no_std` users such as `dfac-tasks`) adds
//! the iceoryx2 publish-subscribe transport between a plant and a controller process.
#![cfg_attr(not(feature = "transport"), no_std)]
#![deny(missing_docs)]
// No unsafe code but iceoryx2's `ZeroCopySend` impls and a `clock_gettime` call in the
// transport, and prctl(2) and kill(2) in `process`; `frames` forbids it outright.
#![deny(unsafe_code)]

mod frames;
#[cfg(feature = "transport")]
#[allow(unsafe_code)]
pub mod process;
#[cfg(feature = "transport")]
#[allow(unsafe_code)]
pub mod transport;

pub use frames::*;

/// Fingerprint of the frame layout (FNV-1a 64 of each frame's repr, field names and types and
/// of the flag and mode constants, computed by `build.rs` from `frames.rs`; comments, derives
/// and impls do not enter it): peers and logs made from different frames carry a different
/// value.
pub const FRAMES_FINGERPRINT: &str = env!("DFAC_FRAMES_FP");

/// Whether data carrying the fingerprint `fp` has this build's frames: `fp` is
/// [`FRAMES_FINGERPRINT`], or the fingerprint of an earlier build (which hashed the text of
/// `frames.rs`) whose frames had this same layout, so that replay logs written by it still read.
pub fn same_frames(fp: &[u8]) -> bool {
    fp == FRAMES_FINGERPRINT.as_bytes()
        || env!("DFAC_FRAMES_FP_LEGACY")
            .split(',')
            .any(|legacy| !legacy.is_empty() && legacy.as_bytes() == fp)
}

/// DFAC time unit T of the paper, in seconds (10 Hz).
pub const FRAME_PERIOD_S: f64 = 0.1;

/// Number of micro-thruster assemblies (MTA) on the spacecraft.
pub const N_MTA: usize = 8;

#[cfg(test)]
mod tests {
    #[test]
    fn this_build_and_the_text_fingerprinted_build_of_the_same_frames_are_the_same_frames() {
        assert!(super::same_frames(super::FRAMES_FINGERPRINT.as_bytes()));
        // frames.rs at 3f9a5b2 .. b4bf35c (every replay log v3 written before this
        // fingerprint): read while the layout was theirs (47306387441af918); the torquer and
        // magnetometer fields of issue 11 changed it, so those logs are now refused.
        assert_eq!(
            super::same_frames(b"b349bb7d967cb657"),
            super::FRAMES_FINGERPRINT == "47306387441af918"
        );
        assert!(!super::same_frames(b"0000000000000000"));
        assert!(!super::same_frames(b""));
    }
}
