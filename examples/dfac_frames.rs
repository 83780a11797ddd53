//! Replays a recorded closed-loop sensor stream through a fresh DFAC, for instruction counting:
//! `valgrind --tool=callgrind --toggle-collect=*replay* target/release/examples/dfac_frames N
//! [hand]` (see scripts/dfac-instructions.sh). Only `replay*` is counted: the task set on its
//! lockstep executive, or with `hand` the same tasks called in the table's order with the LET
//! correction's sample, release and publish done by hand (the tasks' own instructions; the
//! difference is the executive's).
#![forbid(unsafe_code)]

use dfac::flight;
use dfac::scenario::{Overrides, Scenario};
use dfac_ipc::SensorFrame;
use dfac_sim::config::SolarPreset;
use dfac_tasks::{Bus, DfacTasks};

#[inline(never)]
fn replay(dfac: &mut flight::Dfac<'_, '_>, frames: &[SensorFrame]) -> f64 {
    let mut sum = 0.0;
    for s in frames {
        sum += std::hint::black_box(dfac.step(s)).ita_thrust;
    }
    sum
}

/// The task set without an executive (what the executive does, by hand).
struct Hand {
    tasks: DfacTasks,
    bus: Bus,
    view: Bus,
    pending: bool,
    k: u64,
}

impl Hand {
    fn step(&mut self, s: &SensorFrame) -> f64 {
        use dfac_tasks::DfacTask;
        let (chain, (d, corr)) = self.tasks.table();
        let released = self.k % u64::from(d.period) == u64::from(d.offset);
        if released {
            if self.pending {
                Bus::publish(&mut self.bus, &self.view);
            }
            Bus::sample(&mut self.view, &self.bus);
            self.pending = true;
        }
        self.bus.sensors = *s;
        for (_, t) in chain {
            let _ = t.run(self.k, &mut self.bus);
        }
        if released {
            let _ = corr.run(self.k, &mut self.view);
        }
        self.k += 1;
        self.bus.command.ita_thrust
    }
}

#[inline(never)]
fn replay_by_hand(h: &mut Hand, frames: &[SensorFrame]) -> f64 {
    let mut sum = 0.0;
    for s in frames {
        sum += std::hint::black_box(h.step(s));
    }
    sum
}

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(1000);
    let hand = std::env::args().nth(2).as_deref() == Some("hand");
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
    flight::with_dfac(&cfg, |dfac| {
        let (mut s, _) = plant.initial();
        for _ in 0..warm + n {
            frames.push(s);
            let c = dfac.step(&s);
            s = plant.step(&c).0;
        }
    })
    .expect("dfac");
    if hand {
        let mut h = Hand {
            tasks: DfacTasks::new(&cfg).expect("dfac"),
            bus: Bus::default(),
            view: Bus::default(),
            pending: false,
            k: 0,
        };
        for f in &frames[..warm] {
            h.step(f);
        }
        println!("{}", replay_by_hand(&mut h, &frames[warm..]));
        return;
    }
    // Warm a fresh DFAC over the first hour uncounted, then count n frames.
    flight::with_dfac(&cfg, |dfac| {
        for f in &frames[..warm] {
            dfac.step(f);
        }
        println!("{}", replay(dfac, &frames[warm..]));
    })
    .expect("dfac");
}
