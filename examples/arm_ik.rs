//! The arm core on its own, without a window: loads the shared cube scene's arm (or the default
//! human arm when the file is missing), solves analytic IK for a few wrist goals — position
//! only and full hand pose — and prints for each the elbow flexion, the natural swivel, the
//! feasible swivel intervals, the chosen posture, a few alternative swivels, and a forward
//! kinematics check of where the wrist actually lands.
//!
//! Run with `cargo run --example arm_ik`.

use bevy::math::{DQuat, DVec3};
use bevy_reach::arm::{ArmModel, ArmSide, IkGoal, ReachIk};
use bevy_reach::scene::{SceneFile, SceneFrame};

const CUBE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/scenes/cube.json");

fn main() {
    let (arm, scene_goal) = match SceneFile::load(CUBE) {
        Ok(scene) => {
            println!("arm of scene `{}` ({CUBE})", scene.name);
            (
                scene.arm_model(SceneFrame::File),
                Some(scene.ik_goal(SceneFrame::File)),
            )
        }
        Err(e) => {
            println!("{e}; using the default human arm, shoulder at (0, -0.2, 1.4)");
            (
                ArmModel::human(ArmSide::Right).with_shoulder(DVec3::new(0.0, -0.2, 1.4)),
                None,
            )
        }
    };
    let s = arm.shoulder;
    let mut goals = vec![
        (
            "forward, chest height",
            IkGoal::Position(s + DVec3::new(0.40, 0.0, -0.15)),
        ),
        (
            "across the body",
            IkGoal::Position(s + DVec3::new(0.30, 0.25, -0.10)),
        ),
        (
            "out to the side",
            IkGoal::Position(s + DVec3::new(0.05, -0.45, 0.0)),
        ),
        (
            "forward, palm down",
            IkGoal::Pose {
                position: s + DVec3::new(0.40, -0.05, -0.20),
                orientation: DQuat::from_rotation_y(-std::f64::consts::FRAC_PI_2),
            },
        ),
        ("too far", IkGoal::Position(s + DVec3::new(0.70, 0.0, 0.0))),
        ("NaN", IkGoal::Position(DVec3::new(f64::NAN, 0.0, 0.0))),
    ];
    if let Some(goal) = scene_goal {
        goals.insert(0, ("the scene's goal", goal));
    }
    for (name, goal) in goals {
        println!("\n== {name}: wrist at {:.3}", goal.position());
        let ik = match ReachIk::new(&arm, &goal) {
            Ok(ik) => ik,
            Err(e) => {
                println!("   no elbow circle: {e}");
                continue;
            }
        };
        println!("   elbow flexion q3 = {:.4} rad", ik.elbow_flexion());
        println!("   natural swivel   = {:.4} rad", ik.natural_swivel());
        let intervals: Vec<String> = ik
            .feasible_intervals()
            .iter()
            .map(|iv| format!("[{:.4}, {:.4}]", iv.start, iv.end))
            .collect();
        println!("   feasible swivels: {}", intervals.join(" ∪ "));
        match ik.solve(None) {
            Ok(q) => {
                let pose = arm.forward(&q);
                let angles: Vec<String> = q.0.iter().map(|a| format!("{a:+.4}")).collect();
                println!("   posture q = [{}]", angles.join(", "));
                println!("   swivel of posture = {:.4} rad", ik.swivel_of(&q));
                println!(
                    "   FK: elbow {:.3}, wrist {:.3} (error {:.2e} m), within limits: {}",
                    pose.elbow,
                    pose.wrist,
                    pose.wrist.distance(goal.position()),
                    arm.within_limits(&q, 1e-12)
                );
                if let IkGoal::Pose { orientation, .. } = goal {
                    let d = pose.hand_rotation.dot(orientation).abs().min(1.0);
                    println!("   FK: hand orientation error {:.2e} rad", 2.0 * d.acos());
                }
                let alternatives: Vec<String> = ik
                    .alternatives(ik.swivel_of(&q), 0.3, 5)
                    .iter()
                    .map(|p| format!("{p:.3}"))
                    .collect();
                println!(
                    "   alternative swivels (0.3 rad apart): {}",
                    alternatives.join(", ")
                );
            }
            Err(e) => println!("   no posture: {e}"),
        }
    }
}
