//! Time per three-link collision check: the depth backend at 100×100 and 600×600 (paper set-up
//! and the default blind-zone fix) and the exact backend, on the shared desk and cube scenes
//! and on the 30k-triangle Figure 4 scene. Postures are seeded random ones within the joint
//! limits: "mixed" as drawn (about a quarter collide, which a depth check answers early),
//! "free" only those the exact backend finds collision-free (every view drawn in full), and
//! "near" free ones within 2 cm of an obstacle (triangles inside the links' view volumes but
//! outside the capsules: the depth backend's worst case, and a planner's common one).
//!
//! `cargo bench --bench collision` (one core, release).

use std::hint::black_box;

use bevy_reach::arm::ArmModel;
use bevy_reach::collision::accuracy::random_posture;
use bevy_reach::collision::{
    ArmCapsules, CollisionScene, DepthBackend, DepthSettings, ExactBackend,
};
use bevy_reach::random::SplitMix64;
use bevy_reach::scene::{SceneFile, SceneFrame, figure4};
use criterion::{Criterion, criterion_group, criterion_main};

fn scenes() -> Vec<(&'static str, ArmModel, CollisionScene)> {
    let mut out = Vec::new();
    for name in ["cube", "desk"] {
        let path = format!(
            "{}/../shared/scenes/{name}.json",
            env!("CARGO_MANIFEST_DIR")
        );
        let f = SceneFile::load(path).expect("shared scene");
        out.push((
            name,
            f.arm_model(SceneFrame::File),
            f.collision_scene(SceneFrame::File),
        ));
    }
    let big = figure4::desk30k();
    out.push((
        "desk30k",
        big.arm_model(SceneFrame::File),
        big.collision_scene(SceneFrame::File),
    ));
    out
}

/// 512 mixed postures, 512 free ones and 256 free ones near obstacles.
fn postures(arm: &ArmModel, scene: &CollisionScene) -> [Vec<ArmCapsules>; 3] {
    let exact = ExactBackend::new(scene.clone());
    let mut rng = SplitMix64::new(99);
    let (mut mixed, mut free, mut near) = (Vec::new(), Vec::new(), Vec::new());
    while mixed.len() < 512 || free.len() < 512 || near.len() < 256 {
        let q = random_posture(arm, &mut rng);
        let caps = ArmCapsules::from_pose(&arm.forward(&q), arm.link_radius);
        let c = exact.clearance(&caps);
        if mixed.len() < 512 {
            mixed.push(caps);
        }
        if c > 0.0 && free.len() < 512 {
            free.push(caps);
        }
        if c > 0.0 && c < 0.02 && near.len() < 256 {
            near.push(caps);
        }
    }
    [mixed, free, near]
}

fn bench(c: &mut Criterion) {
    for (name, arm, scene) in scenes() {
        let [mixed, free, near] = postures(&arm, &scene);
        for (set, caps) in [("mixed", &mixed), ("free", &free), ("near", &near)] {
            let mut exact = ExactBackend::new(scene.clone());
            let mut i = 0;
            c.bench_function(&format!("exact/{name}/{set}"), |b| {
                b.iter(|| {
                    i = (i + 1) % caps.len();
                    black_box(exact.check(black_box(&caps[i])))
                })
            });
            for (label, settings) in [
                ("100/fixed", DepthSettings::default()),
                ("100/paper", DepthSettings::paper()),
                ("600/fixed", DepthSettings::default().with_resolution(600)),
                ("600/paper", DepthSettings::paper().with_resolution(600)),
            ] {
                let mut depth = DepthBackend::new(scene.clone(), settings);
                // Link maps are computed once per arm; warm the cache outside the timing.
                depth.check(&caps[0]);
                let mut i = 0;
                c.bench_function(&format!("depth/{label}/{name}/{set}"), |b| {
                    b.iter(|| {
                        i = (i + 1) % caps.len();
                        black_box(depth.check(black_box(&caps[i])))
                    })
                });
            }
        }
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(20)
        .warm_up_time(std::time::Duration::from_millis(300))
        .measurement_time(std::time::Duration::from_millis(1500));
    targets = bench
}
criterion_main!(benches);
