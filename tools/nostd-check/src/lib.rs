//! A `#![no_std]` consumer of `dfac-tasks` (see Cargo.toml): builds the DFAC from a
//! configuration and steps its task set (the 10 Hz chain, and the LET correction with its
//! sample and publish) on a sensor frame, with no allocator and no std.
#![no_std]
#![forbid(unsafe_code)]

use dfac_ipc::{CommandFrame, SensorFrame, N_MTA};
use dfac_tasks::gains::EigenvalueSets;
use dfac_tasks::{Bus, DfacConfig, DfacTask, DfacTasks, Nominal};

/// The target's panic: stop (a flight build would reset into safe mode).
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    loop {}
}

/// A DFAC on the default scenario's fine-pointing sets and design values, stepped `frames`
/// times on `s`; the last command, or `None` if the configuration is refused. `as_flown`
/// builds the magnetic torquer law instead of the MTA allocation.
pub fn step(
    s: &SensorFrame,
    b_mta: &nalgebra::SMatrix<f64, 5, N_MTA>,
    frames: u32,
    as_flown: bool,
) -> Option<CommandFrame> {
    let cfg = DfacConfig {
        eigenvalues: EigenvalueSets {
            ml1_linear: [0.0, 0.7, 0.75],
            ml1_angular: [0.0, 0.985, 0.99],
            ml2: [0.9995, 0.99945, 0.9994, 0.99935, 0.9993],
            ml3: [0.97, 0.975, 0.98, 0.985],
            attitude: [0.9994, 0.9992],
        },
        acquisition: None,
        nominal: Nominal {
            t: 0.1,
            gps_period: 1.0,
            gps_latency: 0.2,
            mass: 1050.0,
            inertia: [173.8, 2823.9, 2796.6],
            b_ita: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            b_mta: *b_mta,
            mta_max: 1.5e-3,
            ita_range: [1e-3, 20e-3],
            ita_slew: 2.5e-3,
            ita_resolution: 12e-6,
            torquers: as_flown.then_some(dfac_tasks::magnetic::TorquerLimits {
                max_dipole: 400.0,
                resolution: 0.2,
                max_accel: 1e-6,
            }),
        },
    };
    let mut tasks = DfacTasks::new(&cfg).ok()?;
    let (mut bus, mut view) = (Bus::default(), Bus::default());
    let mut c = None;
    for k in 0..u64::from(frames) {
        let (chain, (corr_decl, corr)) = tasks.table();
        let released = k % u64::from(corr_decl.period) == u64::from(corr_decl.offset);
        if released {
            Bus::publish(&mut bus, &view);
            Bus::sample(&mut view, &bus);
        }
        bus.sensors = *s;
        for (_, t) in chain {
            t.run(k, &mut bus).ok()?;
        }
        if released {
            let _ = corr.run(k, &mut view);
        }
        c = Some(bus.command);
    }
    c
}
