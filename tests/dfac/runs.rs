use super::common::temp_dir;
use dfac::runner::{open_loop, RunOptions};
use dfac::scenario::{Overrides, Scenario};

fn short(seed: u64) -> Scenario {
    Scenario::load(
        None,
        &Overrides {
            duration_s: Some(900.0),
            seed: Some(seed),
            ..Default::default()
        },
    )
    .unwrap()
}

#[test]
fn same_seed_bit_identical_different_seed_differs() {
    let dir = temp_dir("determinism");
    let opts = RunOptions {
        out_dir: dir.clone(),
        telemetry_every: 0,
        telemetry_format: Default::default(),
        progress: false,
    };
    let a = open_loop(&short(7), &opts).unwrap();
    let b = open_loop(&short(7), &opts).unwrap();
    let c = open_loop(&short(8), &opts).unwrap();
    assert_eq!(a.telemetry_hash, b.telemetry_hash);
    assert_eq!(a.command_hash, b.command_hash);
    assert_ne!(
        a.telemetry_hash, c.telemetry_hash,
        "a different seed must give different noise"
    );
    assert_eq!(a.frames, 9000);
    std::fs::remove_dir_all(dir).ok();
}
