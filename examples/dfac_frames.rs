//! Replays a recorded closed-loop sensor stream through a fresh DFAC, for instruction counting:
//! `valgrind --tool=callgrind --toggle-collect=*replay* target/release/examples/dfac_frames N`
//! (see scripts/dfac-instructions.sh). Only `replay` is counted.

use dfac::scenario::{Overrides, Scenario};
use dfac_ipc::SensorFrame;
use dfac_sim::config::SolarPreset;
use dfac_tasks::Dfac;

#[inline(never)]
fn replay(d: &mut Dfac, frames: &[SensorFrame]) -> f64 {
    let mut sum = 0.0;
    for s in frames {
        sum += std::hint::black_box(d.step(s)).ita_thrust;
    }
    sum
}

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(1000);
    let warm = 36_000;
    let scn = Scenario::load(
        None,
        &Overrides {
            solar: Some(SolarPreset::Mean),
            ..Default::default()
        },
    )
    .expect("default scenario");
    let cfg = scn.dfac_config().expect("dfac config");
    let mut plant = dfac_sim::Plant::new(&scn.plant, scn.run.seed).expect("plant");
    let mut dfac = Dfac::new(&cfg).expect("dfac");
    let (mut s, _) = plant.initial();
    let mut frames = Vec::with_capacity(warm + n);
    for _ in 0..warm + n {
        frames.push(s);
        let c = dfac.step(&s);
        s = plant.step(&c).0;
    }
    // Warm a fresh DFAC over the first hour uncounted, then count n frames.
    let mut d = Dfac::new(&cfg).expect("dfac");
    for f in &frames[..warm] {
        d.step(f);
    }
    println!("{}", replay(&mut d, &frames[warm..]));
}
