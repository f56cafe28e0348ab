//! The committed Figure-4 scene files are exactly what the generator writes, parse back, and
//! describe a usable pair of tasks.

use bevy_reach::arm::ArmPosture;
use bevy_reach::collision::{ArmCapsules, ExactBackend};
use bevy_reach::scene::{SceneFile, SceneFrame, figure4};

fn committed(path: &str) -> String {
    let full = format!("{}/{path}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&full).unwrap_or_else(|e| panic!("{full}: {e}"))
}

#[test]
fn committed_task_a_file_equals_the_generator_output() {
    let text = committed(figure4::TASK_A_PATH);
    assert!(
        text == figure4::desk30k().to_json(),
        "assets/scenes/desk30k.json is stale: run `cargo run --example generate_scenes`"
    );
    let parsed = SceneFile::parse(&text).unwrap();
    let scene = parsed.collision_scene(SceneFrame::File);
    assert!(
        scene.triangle_count() >= 30_000,
        "{}",
        scene.triangle_count()
    );
    // Task A starts free.
    let arm = parsed.arm_model(SceneFrame::File);
    let caps = ArmCapsules::from_pose(&arm.forward(&parsed.start), arm.link_radius);
    assert!(ExactBackend::new(scene).clearance(&caps) > 0.0);
}

#[test]
fn committed_task_b_file_starts_free_with_the_wrist_at_the_thermos_goal() {
    let text = committed(figure4::TASK_B_PATH);
    let start = figure4::task_b_start().expect("a free IK posture at the thermos");
    assert!(
        text == figure4::desk30k_task_b(start).to_json(),
        "assets/scenes/desk30k_task_b.json is stale: run `cargo run --example generate_scenes`"
    );
    let parsed = SceneFile::parse(&text).unwrap();
    assert_eq!(parsed.start, start);
    let arm = parsed.arm_model(SceneFrame::File);
    let pose = arm.forward(&ArmPosture(parsed.start.0));
    assert!(pose.wrist.distance(figure4::THERMOS_GOAL) < 1e-4);
    let caps = ArmCapsules::from_pose(&pose, arm.link_radius);
    let scene = parsed.collision_scene(SceneFrame::File);
    assert!(ExactBackend::new(scene).clearance(&caps) > 0.0);
    assert_eq!(parsed.goal.wrist_position, figure4::TEACUP_GOAL);
}
