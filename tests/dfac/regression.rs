use dfac::runner::{closed_loop, RunOptions};
use dfac::scenario::{Overrides, Scenario};

use super::common::temp_dir;

const BLESSED: &str = "tests/data/command_hash.txt";

/// The command stream of a fixed short closed-loop run, hashed. An intended change re-blesses
/// it: `DFAC_BLESS=1 cargo test --test dfac regression`, then commit the file with the reason.
#[test]
fn command_stream_hash_is_blessed() {
    let scn = Scenario::load(
        None,
        &Overrides {
            duration_s: Some(600.0),
            seed: Some(42),
            ..Default::default()
        },
    )
    .unwrap();
    let dir = temp_dir("regression");
    let opts = RunOptions {
        out_dir: dir.clone(),
        telemetry_every: 0,
        telemetry_format: Default::default(),
        progress: false,
    };
    let a = closed_loop(&scn, &opts).unwrap();
    let b = closed_loop(&scn, &opts).unwrap();
    std::fs::remove_dir_all(dir).ok();
    assert_eq!(
        a.command_hash, b.command_hash,
        "two runs in one process differ"
    );
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(BLESSED);
    if std::env::var_os("DFAC_BLESS").is_some() {
        std::fs::write(&path, format!("{}\n", a.command_hash)).unwrap();
    }
    let blessed = std::fs::read_to_string(&path)
        .expect("tests/data/command_hash.txt (bless with DFAC_BLESS=1)");
    assert_eq!(
        a.command_hash,
        blessed.trim(),
        "command stream changed; re-bless if intended"
    );
}
