//! Fingerprint of the frame definitions (FNV-1a 64 of `src/frames.rs`), baked into the
//! iceoryx2 type names so that a peer built from different frames is refused at connect even
//! when sizes and alignments happen to agree.
fn main() {
    println!("cargo:rerun-if-changed=src/frames.rs");
    let bytes = std::fs::read("src/frames.rs").expect("read src/frames.rs");
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    println!("cargo:rustc-env=DFAC_FRAMES_FP={h:016x}");
}
