//! IK speed: one position solve, one pose solve and one feasible-interval computation for the
//! shared scenes' arm (target: under 1 µs per position solve in release).

use std::hint::black_box;

use bevy::math::DVec3;
use bevy_reach::arm::{ArmModel, ArmPosture, ArmSide, IkGoal, ReachIk};
use bevy_reach::random::SplitMix64;
use criterion::{Criterion, criterion_group, criterion_main};

/// Goals from random postures within limits, so every solve is reachable and typical.
fn goals(arm: &ArmModel, count: usize, pose: bool) -> Vec<IkGoal> {
    let mut rng = SplitMix64::new(42);
    (0..count)
        .map(|_| {
            let q = ArmPosture(std::array::from_fn(|i| {
                rng.range(arm.limits[i].lower, arm.limits[i].upper)
            }));
            let p = arm.forward(&q);
            if pose {
                IkGoal::Pose {
                    position: p.wrist,
                    orientation: p.hand_rotation,
                }
            } else {
                IkGoal::Position(p.wrist)
            }
        })
        .collect()
}

fn ik(c: &mut Criterion) {
    let arm = ArmModel::human(ArmSide::Right).with_shoulder(DVec3::new(0.0, -0.2, 1.4));
    let positions = goals(&arm, 1024, false);
    let poses = goals(&arm, 1024, true);

    let mut i = 0;
    c.bench_function("ik/position_solve", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            black_box(arm.solve_ik(black_box(&positions[i]), None))
        })
    });
    let mut i = 0;
    c.bench_function("ik/pose_solve", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            black_box(arm.solve_ik(black_box(&poses[i]), None))
        })
    });
    let mut i = 0;
    let mut out = Vec::new();
    c.bench_function("ik/pose_feasible_intervals", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            if let Ok(ik) = ReachIk::new(&arm, black_box(&poses[i])) {
                ik.feasible_intervals_into(&mut out);
            }
            black_box(out.len())
        })
    });
    let mut i = 0;
    c.bench_function("ik/position_feasible_intervals", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            if let Ok(ik) = ReachIk::new(&arm, black_box(&positions[i])) {
                ik.feasible_intervals_into(&mut out);
            }
            black_box(out.len())
        })
    });
}

criterion_group!(benches, ik);
criterion_main!(benches);
