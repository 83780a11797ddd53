//! Replays a recorded closed-loop sensor stream through a fresh DFAC, for instruction counting:
//! `valgrind --tool=callgrind --toggle-collect=*replay* target/release/examples/dfac_frames N`
//! (see scripts/dfac-instructions.sh). Only `replay` is counted.

use dfac::flight;
use dfac::scenario::{Overrides, Scenario};
use dfac_ipc::SensorFrame;
use dfac_sim::config::SolarPreset;
use dfac_tasks::{Bus, DfacTasks};

type Exec<'b> = dfac_executive::Executive<'b, Bus, dfac_executive::Lockstep, { flight::CAPACITY }>;

#[inline(never)]
fn replay(e: &mut Exec<'_>, bus: &mut Bus, frames: &[SensorFrame]) -> f64 {
    let mut sum = 0.0;
    for s in frames {
        sum += std::hint::black_box(flight::step(e, bus, s)).ita_thrust;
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
    let mut frames = Vec::with_capacity(warm + n);
    {
        let mut tasks = DfacTasks::new(&cfg).expect("dfac");
        let mut view = Bus::default();
        let mut wired = flight::wire(&mut tasks);
        let mut e = flight::lockstep(flight::table(&mut wired, &mut view).expect("table"));
        let mut bus = Bus::default();
        let (mut s, _) = plant.initial();
        for _ in 0..warm + n {
            frames.push(s);
            let c = flight::step(&mut e, &mut bus, &s);
            s = plant.step(&c).0;
        }
    }
    // Warm a fresh DFAC over the first hour uncounted, then count n frames.
    let mut tasks = DfacTasks::new(&cfg).expect("dfac");
    let mut view = Bus::default();
    let mut wired = flight::wire(&mut tasks);
    let mut e = flight::lockstep(flight::table(&mut wired, &mut view).expect("table"));
    let mut bus = Bus::default();
    for f in &frames[..warm] {
        flight::step(&mut e, &mut bus, f);
    }
    println!("{}", replay(&mut e, &mut bus, &frames[warm..]));
}
