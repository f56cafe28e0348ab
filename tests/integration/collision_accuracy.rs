//! The depth backend against exact geometry over seeded random postures in the shared scenes
//! and the 30k-triangle scene (100,000 each): with the blind-zone fix at 100×100 no miss is deeper than
//! 5 mm, and the paper's original set-up really does miss deeper contacts (so the fix matters).
//! The full table (100,000 postures, 100×100 and 600×600) is printed by
//! `cargo run --release --example collision_report`.

use bevy_reach::arm::ArmModel;
use bevy_reach::collision::accuracy::{AccuracyReport, depth_accuracy, exact_samples};
use bevy_reach::collision::{CollisionScene, DepthSettings};
use bevy_reach::scene::{SceneFile, SceneFrame, figure4};

const SAMPLES: usize = 100_000;

fn shared(name: &str) -> (ArmModel, CollisionScene) {
    let path = format!(
        "{}/../shared/scenes/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let file = SceneFile::load(path).unwrap();
    (
        file.arm_model(SceneFrame::File),
        file.collision_scene(SceneFrame::File),
    )
}

fn scenes() -> Vec<(&'static str, ArmModel, CollisionScene)> {
    let (ca, cs) = shared("cube");
    let (da, ds) = shared("desk");
    let big = figure4::desk30k();
    vec![
        ("cube", ca, cs),
        ("desk", da, ds),
        (
            "desk30k",
            big.arm_model(SceneFrame::File),
            big.collision_scene(SceneFrame::File),
        ),
    ]
}

#[test]
fn fixed_depth_maps_miss_nothing_deeper_than_5_mm_and_the_paper_setup_does() {
    let mut paper_worst = 0f32;
    for (name, arm, scene) in scenes() {
        let truth = exact_samples(&arm, &scene, SAMPLES, 2024);
        let fixed: AccuracyReport = depth_accuracy(&scene, DepthSettings::default(), &truth);
        println!("{name}: fixed {fixed:?}");
        // The sample is not vacuous: plenty of postures collide.
        assert!(
            fixed.exact_colliding > SAMPLES as u64 / 10,
            "{name}: {fixed:?}"
        );
        assert!(
            fixed.worst_false_negative_depth <= 0.005,
            "{name}: {fixed:?}"
        );
        assert!(
            fixed.false_negatives <= SAMPLES as u64 / 1000,
            "{name}: {fixed:?}"
        );
        assert!(
            fixed.false_positives <= SAMPLES as u64 / 1000,
            "{name}: {fixed:?}"
        );
        let paper = depth_accuracy(&scene, DepthSettings::paper(), &truth[..SAMPLES / 4]);
        println!("{name}: paper {paper:?}");
        paper_worst = paper_worst.max(paper.worst_false_negative_depth);
    }
    assert!(paper_worst > 0.005, "paper set-up worst miss {paper_worst}");
}
