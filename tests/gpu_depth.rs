//! The GPU depth backend against the CPU depth backend and the exact one, on the shared scenes,
//! rendered for real (lavapipe on CI). One headless rendering app per test.

use bevy::math::{Quat, Vec3};
use bevy::prelude::*;
use bevy::render::RenderPlugin;
use bevy::render::settings::{RenderCreation, WgpuSettings};
use bevy_reach::collision::accuracy::{AccuracyReport, exact_samples};
use bevy_reach::collision::{
    ArmCapsules, CheckId, CollisionBackend, CollisionScene, CollisionVerdict, DepthBackend,
    DepthSettings, LinkSegment, Obstacle, ObstacleKind, ObstacleShape,
};
use bevy_reach::render::headless::{finish_plugins, headless_render_plugins};
use bevy_reach::render::{CompareStage, GpuCollision, GpuCollisionPlugin};
use bevy_reach::scene::{SceneFile, SceneFrame};

fn gpu_app(compare: CompareStage) -> App {
    let mut app = App::new();
    app.add_plugins((
        headless_render_plugins(),
        GpuCollisionPlugin {
            compare,
            ..default()
        },
    ));
    finish_plugins(&mut app);
    assert!(
        app.world().resource::<GpuCollision>().is_available(),
        "no GPU adapter: install mesa-vulkan-drivers for lavapipe"
    );
    app
}

/// Submits every posture at once and runs frames until all verdicts are back.
fn run_batch(
    app: &mut App,
    backend: &mut dyn CollisionBackend,
    postures: &[ArmCapsules],
) -> (Vec<CollisionVerdict>, u32) {
    let ids: Vec<CheckId> = postures.iter().map(|c| backend.submit(c)).collect();
    let mut got: Vec<(CheckId, CollisionVerdict)> = Vec::new();
    let mut frames = 0;
    while backend.in_flight() > 0 {
        assert!(frames < 200, "verdicts stopped arriving");
        app.update();
        backend.collect(&mut got);
        frames += 1;
    }
    got.sort_by_key(|(id, _)| *id);
    assert_eq!(got.len(), ids.len());
    assert!(got.iter().zip(&ids).all(|((a, _), b)| a == b));
    (got.into_iter().map(|(_, v)| v).collect(), frames)
}

fn scene_path(name: &str) -> String {
    format!(
        "{}/../shared/scenes/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    )
}

#[test]
fn gpu_verdicts_agree_with_the_cpu_depth_backend_on_1000_random_postures_per_shared_scene() {
    let mut fragment_app = gpu_app(CompareStage::Fragment);
    let mut compute_app = gpu_app(CompareStage::Compute);
    for (name, settings, stage, samples) in [
        (
            "cube",
            DepthSettings::default(),
            CompareStage::Fragment,
            1000,
        ),
        (
            "desk",
            DepthSettings::default(),
            CompareStage::Fragment,
            1000,
        ),
        ("desk", DepthSettings::paper(), CompareStage::Fragment, 1000),
        (
            "desk",
            DepthSettings::default(),
            CompareStage::Compute,
            1000,
        ),
        (
            "desk30k",
            DepthSettings::default(),
            CompareStage::Fragment,
            250,
        ),
    ] {
        let app = match stage {
            CompareStage::Fragment => &mut fragment_app,
            CompareStage::Compute => &mut compute_app,
        };
        let gpu = app.world().resource::<GpuCollision>().clone();
        let file = if name == "desk30k" {
            // The project's generated Figure-4 scene (30k+ triangles).
            bevy_reach::scene::figure4::desk30k()
        } else {
            SceneFile::load(scene_path(name)).expect("shared scene")
        };
        let arm = file.arm_model(SceneFrame::File);
        let scene = file.collision_scene(SceneFrame::File);
        let truth = exact_samples(&arm, &scene, samples, 0x6B0_u64 + name.len() as u64);
        let postures: Vec<ArmCapsules> = truth.iter().map(|(c, _)| *c).collect();

        let mut cpu = DepthBackend::new(scene.clone(), settings);
        let cpu_verdicts: Vec<CollisionVerdict> = postures.iter().map(|c| cpu.check(c)).collect();
        let mut backend = gpu.gpu_backend(scene.clone(), settings).expect("GPU");
        assert!(!backend.is_synchronous());
        let (gpu_verdicts, frames) = run_batch(app, &mut backend, &postures);

        let mut cpu_report = AccuracyReport::default();
        let mut gpu_report = AccuracyReport::default();
        let mut agree = 0;
        let mut only_gpu = 0;
        let mut only_cpu = 0;
        for (((_, clearance), c), g) in truth.iter().zip(&cpu_verdicts).zip(&gpu_verdicts) {
            cpu_report.record(*clearance, c.colliding);
            gpu_report.record(*clearance, g.colliding);
            match (c.colliding, g.colliding) {
                (a, b) if a == b => agree += 1,
                (false, true) => only_gpu += 1,
                _ => only_cpu += 1,
            }
        }
        let stats = backend.stats();
        println!(
            "{name} {settings:?} {stage:?}: agreement {agree}/{samples} (GPU only {only_gpu}, CPU only \
             {only_cpu}) in {frames} frames; colliding exact {} cpu {} gpu {}; false negatives \
             cpu {} gpu {} (worst {:.4} / {:.4} m); false positives cpu {} gpu {}; views {} \
             triangles drawn {}",
            cpu_report.exact_colliding,
            cpu_report.depth_colliding,
            gpu_report.depth_colliding,
            cpu_report.false_negatives,
            gpu_report.false_negatives,
            cpu_report.worst_false_negative_depth,
            gpu_report.worst_false_negative_depth,
            cpu_report.false_positives,
            gpu_report.false_positives,
            stats.links,
            stats.triangles_drawn,
        );
        assert!(
            agree * 1000 >= samples * 995,
            "{name}: only {agree}/{samples} verdicts agree"
        );
        assert!(
            gpu_report.false_negatives <= cpu_report.false_negatives,
            "{name}: GPU misses more penetrations than the CPU depth backend"
        );
        assert_eq!(stats.checks, samples as u64);
        assert!(
            cpu_report.exact_colliding * 20 > samples as u64,
            "{name}: the sample must hit obstacles"
        );
    }
}

fn ball(at: Vec3) -> Obstacle {
    Obstacle {
        name: "ball".into(),
        kind: ObstacleKind::Environment,
        shape: ObstacleShape::Sphere { radius: 0.06 },
        translation: at,
        rotation: Quat::IDENTITY,
    }
}

#[test]
fn moving_adding_and_removing_obstacles_reach_the_gpu_between_batches() {
    let mut app = gpu_app(CompareStage::default());
    let gpu = app.world().resource::<GpuCollision>().clone();
    let mut scene = CollisionScene::new();
    let id = scene.insert(ball(Vec3::new(0.0, 0.0, -0.15)));
    let mut backend = gpu
        .gpu_backend(scene, DepthSettings::default())
        .expect("GPU");
    let arm = ArmCapsules {
        links: [
            LinkSegment {
                start: Vec3::ZERO,
                end: Vec3::new(0.0, 0.0, -0.3),
            },
            LinkSegment {
                start: Vec3::new(0.0, 0.0, -0.3),
                end: Vec3::new(0.0, 0.0, -0.55),
            },
            LinkSegment {
                start: Vec3::new(0.0, 0.0, -0.55),
                end: Vec3::new(0.0, 0.0, -0.7),
            },
        ],
        radius: 0.04,
    };
    let check = |app: &mut App, b: &mut dyn CollisionBackend| run_batch(app, b, &[arm]).0[0];
    let v = check(&mut app, &mut backend);
    assert!(v.colliding);
    assert_eq!(v.link, Some(bevy_reach::collision::ArmLink::UpperArm));
    // A move (transform-only update) takes the ball away from the arm...
    assert!(
        backend
            .scene_mut()
            .set_pose(id, Vec3::new(0.5, 0.0, -0.15), Quat::IDENTITY)
    );
    assert!(!check(&mut app, &mut backend).colliding);
    // ...onto the hand.
    backend
        .scene_mut()
        .set_pose(id, Vec3::new(0.0, 0.07, -0.68), Quat::IDENTITY);
    let v = check(&mut app, &mut backend);
    assert_eq!(v.link, Some(bevy_reach::collision::ArmLink::Hand));
    // Removing it (geometry rebuild) frees the arm; adding one on the forearm collides.
    backend.scene_mut().remove(id);
    assert!(!check(&mut app, &mut backend).colliding);
    backend
        .scene_mut()
        .insert(ball(Vec3::new(0.03, 0.0, -0.45)));
    let v = check(&mut app, &mut backend);
    assert_eq!(v.link, Some(bevy_reach::collision::ArmLink::Forearm));
}

#[test]
fn without_a_render_device_the_cpu_depth_backend_stands_in() {
    let plugin = GpuCollisionPlugin::default();
    // Made before the app is finished (as the planner plugin makes its shared backend): it
    // cannot know yet and decides at its first check.
    let mut early = plugin
        .collision
        .depth_backend(CollisionScene::new(), DepthSettings::default());
    let mut app = App::new();
    app.add_plugins((
        headless_render_plugins().set(RenderPlugin {
            render_creation: RenderCreation::Automatic(Box::new(WgpuSettings {
                backends: None,
                ..default()
            })),
            ..default()
        }),
        plugin,
    ));
    finish_plugins(&mut app);
    app.update();
    early.scene_mut().insert(ball(Vec3::ZERO));
    let capsules = ArmCapsules {
        links: [
            LinkSegment {
                start: Vec3::new(0.0, 0.3, 0.0),
                end: Vec3::ZERO,
            },
            LinkSegment {
                start: Vec3::ZERO,
                end: Vec3::new(0.0, -0.25, 0.0),
            },
            LinkSegment {
                start: Vec3::new(0.0, -0.25, 0.0),
                end: Vec3::new(0.0, -0.4, 0.0),
            },
        ],
        radius: 0.04,
    };
    let id = early.submit(&capsules);
    let mut got = Vec::new();
    early.collect(&mut got);
    assert_eq!(got.len(), 1, "the CPU fallback answers without frames");
    assert_eq!(got[0].0, id);
    assert!(got[0].1.colliding);
    let gpu = app.world().resource::<GpuCollision>().clone();
    assert!(!gpu.is_available());
    assert!(
        gpu.gpu_backend(CollisionScene::new(), DepthSettings::default())
            .is_none()
    );
    let mut backend = gpu.depth_backend(CollisionScene::new(), DepthSettings::default());
    assert_eq!(backend.name(), "depth");
    assert!(backend.is_synchronous());
    let again = gpu.depth_backend(CollisionScene::new(), DepthSettings::default());
    assert_eq!(again.name(), "depth");
    let _ = backend.scene_mut();
}
