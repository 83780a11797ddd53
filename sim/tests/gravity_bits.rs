//! The own gravity evaluator gives satkit's bits: same operations, same order, same fused
//! multiply-adds (the closed loop turns a last-bit difference into a different command
//! stream, so "the same physics" here means the same bits).
#![forbid(unsafe_code)]

use dfac_sim::config::{GravityConfig, GravityModelName, GravityStages};
use dfac_sim::gravity::Gravity;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// LEO positions: radius 6,500-6,800 km, uniform directions, plus poles and equator points.
fn positions(n: usize) -> Vec<Vector3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut out: Vec<Vector3<f64>> = [
        [0.0, 0.0, 6.6e6],
        [0.0, 0.0, -6.6e6],
        [6.6e6, 0.0, 0.0],
        [0.0, -6.6e6, 0.0],
        [4.0e6, 4.0e6, 3.0e6],
    ]
    .iter()
    .map(|p| Vector3::from(*p))
    .collect();
    while out.len() < n {
        let u = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let len = u.norm();
        if !(1e-3..=1.0).contains(&len) {
            continue;
        }
        out.push(u / len * rng.random_range(6.5e6..6.8e6));
    }
    out
}

fn check(model: GravityModelName, degree: usize, order: usize, points: &[Vector3<f64>]) {
    let g = Gravity::new(&GravityConfig {
        model,
        degree,
        order,
        stages: GravityStages::Every,
        boundary_every: 1,
    })
    .unwrap();
    for p in points {
        let own = g.accel_ef(p);
        let reference = g.accel_satkit(p);
        for k in 0..3 {
            assert_eq!(
                own[k].to_bits(),
                reference[k].to_bits(),
                "{model:?} {degree}x{order} at {p:?}, axis {k}: {:e} vs {:e}",
                own[k],
                reference[k]
            );
        }
    }
}

#[test]
fn own_evaluator_is_bit_identical_to_satkit() {
    let g = Gravity::new(&GravityConfig {
        model: GravityModelName::JGM3,
        degree: 10,
        order: 10,
        stages: GravityStages::Every,
        boundary_every: 1,
    })
    .unwrap();
    if !g.own_evaluator() {
        eprintln!("no FMA on this CPU: satkit evaluates, nothing to compare");
        return;
    }
    let many = positions(5_000);
    let few = positions(200);
    for model in [GravityModelName::JGM3, GravityModelName::EGM96] {
        // The default and its neighbours on many points, every degree on fewer.
        check(model, 10, 10, &many);
        for degree in 2..=70usize {
            let pts = if degree <= 20 { &many[..1000] } else { &few };
            for order in [0, 1, degree / 2, degree.saturating_sub(1), degree] {
                check(model, degree, order, pts);
            }
        }
    }
}
