//! Uses an API newer than this crate's declared MSRV, on purpose (see Cargo.toml).

/// Whether `k` is a multiple of three (`is_multiple_of`: Rust 1.87).
pub fn third(k: u64) -> bool {
    k.is_multiple_of(3)
}
