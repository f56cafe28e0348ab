//! Seeded reach tasks on arms unlike the shared scenes' — other link lengths, thicknesses,
//! shoulders and joint ranges, half the goals with the hand's orientation given, among
//! rotated boxes, spheres and box meshes — as scene files, for testing a planner on what
//! other `armbench-scene/1` files may hold rather than on the two it was tuned on.
//!
//! `cargo run --release --example generate_scenes -- --random-arms FIRST COUNT DIR` writes
//! them for `reach-bench`.

use std::sync::Arc;

use bevy::math::{DVec3, Vec3};

use super::{SceneFile, SceneGoal};
use crate::arm::{ArmModel, ArmPosture, ArmSide};
use crate::collision::{ArmCapsules, CollisionScene, ExactBackend, Obstacle, box_mesh};
use crate::random::SplitMix64;

/// The task of `seed`: a right arm with its link lengths (upper arm 0.24–0.36 m, forearm
/// 0.22–0.32 m, hand 0.09–0.22 m), radius (0.03–0.07 m), shoulder and joint ranges (each
/// human range narrowed by up to a tenth at either end) drawn afresh; a torso beside the
/// shoulder; a start and a goal posture, each keeping 4 cm from the torso, their wrists in
/// front of the shoulder and at least 0.3 m apart; the goal at the goal posture's wrist, with
/// its hand orientation for about half the seeds; and one to six rotated boxes, spheres and
/// box meshes about the straight wrist path, each keeping 2.5 cm off both postures (exact
/// clearance). The goal posture is free, so the goal can be reached; whether a path leads
/// there is the planner's to find.
pub fn random_arm_scene(seed: u64) -> SceneFile {
    let mut rng = SplitMix64::new(seed);
    let mut model = ArmModel::human(ArmSide::Right);
    model.shoulder = DVec3::new(
        rng.range(-0.1, 0.1),
        rng.range(-0.35, 0.0),
        rng.range(0.9, 1.5),
    );
    model.upper_arm = rng.range(0.24, 0.36);
    model.forearm = rng.range(0.22, 0.32);
    model.hand = rng.range(0.09, 0.22);
    model.link_radius = rng.range(0.03, 0.07);
    for limit in &mut model.limits {
        let width = limit.upper - limit.lower;
        limit.lower += rng.range(0.0, 0.1) * width;
        limit.upper -= rng.range(0.0, 0.1) * width;
    }
    let s = model.shoulder;
    let mut obstacles = Vec::new();
    // Its near side 5.5 cm beyond the shoulder's capsule, as the shared scenes' torso is.
    let torso_y = s.y + 0.12 + model.link_radius + 0.055;
    obstacles.push(
        Obstacle::cuboid(Vec3::new(0.1, 0.12, 0.3))
            .with_name("torso")
            .with_translation(DVec3::new(s.x - 0.02, torso_y, s.z - 0.25).as_vec3())
            .body(),
    );
    let oracle = |obstacles: &[Obstacle]| {
        ExactBackend::new(CollisionScene::from_obstacles(obstacles.iter().cloned()))
    };
    let clear = |oracle: &ExactBackend, q: &ArmPosture, extra: f32| {
        oracle.clearance(&ArmCapsules::from_pose(
            &model.forward(q),
            model.link_radius,
        )) >= extra
    };
    let pick = |rng: &mut SplitMix64, obstacles: &[Obstacle]| {
        let oracle = oracle(obstacles);
        loop {
            let q = model.random_posture(rng);
            if model.wrist_position(&q).x - s.x > 0.05 && clear(&oracle, &q, 0.04) {
                break q;
            }
        }
    };
    let start = pick(&mut rng, &obstacles);
    let a = model.wrist_position(&start);
    let goal = loop {
        let q = pick(&mut rng, &obstacles);
        if model.wrist_position(&q).distance(a) > 0.3 {
            break q;
        }
    };
    let b = model.wrist_position(&goal);
    let wanted = 1 + (rng.next_f64() * 6.0) as usize;
    let (mut placed, mut tries) = (0, 0);
    while placed < wanted && tries < 300 {
        tries += 1;
        let centre = a.lerp(b, rng.range(0.2, 0.8)).as_vec3() + rng.vec3(0.12);
        let half = Vec3::new(
            rng.range(0.02, 0.08) as f32,
            rng.range(0.02, 0.08) as f32,
            rng.range(0.02, 0.08) as f32,
        );
        let obstacle = match (rng.next_f64() * 4.0) as usize {
            0 => Obstacle::sphere(rng.range(0.02, 0.07) as f32),
            1 => Obstacle::mesh(Arc::new(box_mesh(half))),
            _ => Obstacle::cuboid(half),
        }
        .with_name(format!("random{placed}"))
        .with_translation(centre)
        .with_rotation(rng.rotation());
        obstacles.push(obstacle);
        let oracle = oracle(&obstacles);
        if clear(&oracle, &start, 0.025) && clear(&oracle, &goal, 0.025) {
            placed += 1;
        } else {
            obstacles.pop();
        }
    }
    let orientation = (rng.next_f64() < 0.5).then(|| model.forward(&goal).hand_rotation);
    SceneFile {
        name: format!("random_arm_{seed}"),
        description: format!(
            "bevy_reach::scene::random_arm_scene({seed}): a generated arm (upper arm {:.3} m, \
             forearm {:.3} m, hand {:.3} m, radius {:.3} m) reaching among {placed} random \
             obstacles",
            model.upper_arm, model.forearm, model.hand, model.link_radius
        ),
        arm: model,
        obstacles,
        start,
        derived: None,
        goal: SceneGoal {
            wrist_position: b,
            tolerance: 0.01,
            orientation,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::ReachIk;
    use crate::scene::SceneFrame;

    #[test]
    fn random_arm_scenes_vary_the_arm_keep_the_start_free_and_survive_their_file() {
        let mut lengths = Vec::new();
        for seed in 0..8 {
            let file = random_arm_scene(seed);
            let model = file.arm_model(SceneFrame::File);
            assert!(model.validate().is_ok(), "seed {seed}");
            assert!((0.09..=0.22).contains(&model.hand), "seed {seed}");
            for (limit, human) in model.limits.iter().zip(ArmModel::HUMAN_LIMITS) {
                assert!(limit.lower >= human.lower && limit.upper <= human.upper);
            }
            let oracle = ExactBackend::new(file.collision_scene(SceneFrame::File));
            let capsules = ArmCapsules::from_pose(&model.forward(&file.start), model.link_radius);
            assert!(oracle.clearance(&capsules) >= 0.025, "seed {seed}");
            assert!(ReachIk::new(&model, &file.ik_goal(SceneFrame::File)).is_ok());
            // Written and read back as `reach-bench` reads it, to the files' six decimals.
            let read = SceneFile::parse(&file.to_json()).expect("parses");
            assert_eq!(read.obstacles.len(), file.obstacles.len());
            assert!(read.start.max_abs_diff(&file.start) < 1e-6);
            lengths.push(model.upper_arm);
        }
        lengths.dedup();
        assert_eq!(lengths.len(), 8, "each seed draws its own arm");
    }
}
