use dfac::scenario::{Overrides, Scenario};
use dfac_ipc::mode;
use dfac_sim::config::SolarPreset;
use dfac_sim::Plant;
use dfac_tasks::acquisition::Phase;
use dfac_tasks::dfac::health;

/// One start-up, 3000 s: (max |q| per axis during acquisition, max |q| after the handover,
/// handover frame, acquisition bias estimate, mean gradiometer angular error over 300-600 s).
fn start_up(seed: u64, solar: SolarPreset) -> ([f64; 3], f64, u64, [f64; 3], [f64; 3]) {
    let scn = Scenario::load(
        None,
        &Overrides {
            solar: Some(solar),
            ..Default::default()
        },
    )
    .unwrap();
    let mut plant = Plant::new(&scn.plant, seed).unwrap();
    let (mut s, _) = plant.initial();
    let (mut during, mut after) = ([0.0f64; 3], 0.0f64);
    let mut handover = None;
    let mut grad_err = [0.0; 3];
    let ((), dfac) = dfac::flight::with_dfac(&scn.dfac_config().unwrap(), |d| {
        for i in 0..30_000u64 {
            let c = d.step(&s);
            let acquiring = c.mode == mode::ACQUISITION;
            assert_eq!(acquiring, c.health & health::ACQUISITION != 0);
            if acquiring {
                assert!(handover.is_none(), "acquisition again at frame {i}");
            } else {
                assert_eq!(c.mode, mode::DFAC, "frame {i}");
                handover.get_or_insert(i);
            }
            let (s2, t) = plant.step(&c);
            for k in 0..3 {
                if acquiring {
                    during[k] = during[k].max(t.euler[k].abs());
                } else {
                    after = after.max(t.euler[k].abs());
                }
                if (3_000..6_000).contains(&i) {
                    grad_err[k] += (s2.grad_angular[k] - t.omega_dot[k]) / 3_000.0;
                }
            }
            s = s2;
        }
    })
    .unwrap();
    let h = handover.expect("no handover to fine pointing");
    assert_eq!(dfac.counters().acquisition as u64, h);
    let a = dfac.acquisition().unwrap();
    assert_eq!(a.phase(), Phase::Fine);
    (during, after, h, a.bias().unwrap(), grad_err)
}

#[test]
fn excursion_below_10_mrad_and_handover_at_the_scheduled_time() {
    for solar in [SolarPreset::Mean, SolarPreset::High, SolarPreset::Extreme] {
        for seed in 1..=5 {
            let (during, after, h, bias, grad_err) = start_up(seed, solar);
            // The requirement: below 10 mrad on every axis from frame 0 (measured ~1.5 mrad at
            // most), where the fine loops alone swing by ~0.1 rad.
            for (k, q) in during.iter().enumerate() {
                assert!(*q < 10e-3, "{solar:?} seed {seed} axis {k}: {q:e} rad");
            }
            // The handover is bumpless: the fine loops take over within their own noise.
            assert!(after < 200e-6, "{solar:?} seed {seed}: {after:e} rad after");
            // 2400 s after ML2's start, which waits for the first LORF reference: the fix
            // of frame 2, corrected by the 1 Hz LET task released at 3 and visible at 13.
            assert_eq!(h, 24_013, "handover at frame {h}");
            // The bias learnt is the gradiometer's (the true angular acceleration is minus it).
            for k in 0..3 {
                assert!(
                    (bias[k] + grad_err[k]).abs() < 2e-8,
                    "{solar:?} seed {seed} axis {k}: {:e} vs {:e}",
                    bias[k],
                    -grad_err[k]
                );
            }
        }
    }
}

#[test]
fn disabled_acquisition_keeps_the_fine_sets_from_frame_0() {
    let text = "[dfac.acquisition]\nenabled = false\n";
    let scn = Scenario::load(Some((text, "off")), &Overrides::default()).unwrap();
    let mut plant = Plant::new(&scn.plant, 1).unwrap();
    let (mut s, _) = plant.initial();
    let ((), dfac) = dfac::flight::with_dfac(&scn.dfac_config().unwrap(), |d| {
        for _ in 0..100 {
            let c = d.step(&s);
            assert_eq!(c.mode, mode::DFAC);
            assert_eq!(c.health & (health::ACQUISITION | health::FINE_SHADOW), 0);
            s = plant.step(&c).0;
        }
    })
    .unwrap();
    assert_eq!(dfac.counters().acquisition, 0);
    assert!(dfac.acquisition().is_none());
}
