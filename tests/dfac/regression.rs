use dfac::runner::{closed_loop, RunOptions};
use dfac::scenario::{Overrides, Scenario};

use super::common::temp_dir;

const BLESSED: &str = "tests/data/command_hash.txt";

/// The blessed hash of the same run with the earlier model (250 km, `high` activity, the box
/// model, no wind). Its history: bc681fd's c7a8c277..., 3ba9da5f... with the allocator that
/// tries the whole force first (issue 21), adc790b5... with issue 22's speed levers (the
/// integrator's compensated sums, the gravity stages predicted, the closed-form geodetic
/// conversion, xoshiro256++ noise streams, quadratic environment caches), ad9624f1... with the
/// rest of the field at stage 4 every 2nd step (`plant.gravity.boundary_every`). It
/// guards the box path against side effects of the air's plumbing (relative wind, truth and
/// caches), which must leave these settings' commands unchanged bit for bit.
const BOX_WITHOUT_WIND: &str = "ad9624f1972873cbded19b8d4708f55d5c7b7b0393e7dfdae97abf1923235e3e";

#[test]
fn the_box_without_wind_is_its_blessed_physics_bit_for_bit() {
    let scn = Scenario::load(
        Some((
            "[plant.orbit]\naltitude_km = 250.0\n",
            "the previous default's orbit",
        )),
        &Overrides {
            duration_s: Some(600.0),
            seed: Some(42),
            solar: Some(dfac_sim::config::SolarPreset::High),
            wind: Some(dfac_sim::config::WindModelName::Off),
            aero: Some(dfac_sim::config::AeroModelName::Box),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(
        command_hashes(&scn, "regression-box", 1)[0],
        BOX_WITHOUT_WIND
    );
}

/// The command hashes of `runs` closed-loop runs of `scn` in this process, no telemetry.
fn command_hashes(scn: &Scenario, name: &str, runs: usize) -> Vec<String> {
    let dir = temp_dir(name);
    let opts = RunOptions {
        out_dir: dir.clone(),
        telemetry_every: 0,
        telemetry_format: Default::default(),
        progress: false,
    };
    let hashes = (0..runs)
        .map(|_| closed_loop(scn, &opts).unwrap().command_hash)
        .collect();
    std::fs::remove_dir_all(dir).ok();
    hashes
}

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
    let h = command_hashes(&scn, "regression", 2);
    assert_eq!(h[0], h[1], "two runs in one process differ");
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(BLESSED);
    if std::env::var_os("DFAC_BLESS").is_some() {
        std::fs::write(&path, format!("{}\n", h[0])).unwrap();
    }
    let blessed = std::fs::read_to_string(&path)
        .expect("tests/data/command_hash.txt (bless with DFAC_BLESS=1)");
    assert_eq!(
        h[0],
        blessed.trim(),
        "command stream changed; re-bless if intended"
    );
}
