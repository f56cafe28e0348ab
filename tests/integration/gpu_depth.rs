//! The GPU depth backend against the CPU depth backend and the exact one, on the shared scenes,
//! rendered for real (lavapipe on CI). One headless rendering app per test.

use bevy::math::{Quat, Vec3};
use bevy::prelude::*;
use bevy::render::RenderPlugin;
use bevy::render::pipelined_rendering::PipelinedRenderingPlugin;
use bevy::render::settings::{RenderCreation, WgpuSettings};
use bevy_reach::collision::accuracy::{AccuracyReport, exact_samples};
use bevy_reach::collision::{
    ArmCapsules, CheckId, CollisionBackend, CollisionScene, CollisionVerdict, DepthBackend,
    DepthSettings, KindFilter, LinkSegment, Obstacle,
};
use bevy_reach::render::headless::{finish_plugins, headless_render_plugins};
use bevy_reach::render::{CompareStage, GpuCollision, GpuCollisionPlugin};
use bevy_reach::scene::{SceneFile, SceneFrame};

use crate::collision_depth::{
    arm, ball_under_the_short_thick_hand, short_thick_hand, slab_under_the_forearm,
};

fn gpu_app(compare: CompareStage) -> App {
    gpu_app_with(compare, headless_render_plugins())
}

fn gpu_app_with(compare: CompareStage, plugins: bevy::app::PluginGroupBuilder) -> App {
    let mut app = App::new();
    app.add_plugins((
        plugins,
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
    use CompareStage::{Compute, Fragment};
    let mut fragment_app = gpu_app(CompareStage::Fragment);
    let mut compute_app = gpu_app(CompareStage::Compute);
    let all = KindFilter::All;
    for (name, settings, stage, samples, filter) in [
        ("cube", DepthSettings::default(), Fragment, 1000, all),
        ("desk", DepthSettings::default(), Fragment, 1000, all),
        ("desk", DepthSettings::paper(), Fragment, 1000, all),
        ("desk", DepthSettings::default(), Compute, 1000, all),
        // The desk's torso is a body obstacle: the filter leaves it out on both.
        (
            "desk",
            DepthSettings::default(),
            Fragment,
            1000,
            KindFilter::EnvironmentOnly,
        ),
        ("desk30k", DepthSettings::default(), Fragment, 250, all),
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

        let mut cpu = DepthBackend::new(scene.clone(), settings).with_filter(filter);
        let cpu_verdicts: Vec<CollisionVerdict> = postures.iter().map(|c| cpu.check(c)).collect();
        let mut backend = gpu
            .gpu_backend(scene.clone(), settings)
            .expect("GPU")
            .with_filter(filter);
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
            "{name} {settings:?} {stage:?} {filter:?}: agreement {agree}/{samples} (GPU only {only_gpu}, CPU only \
             {only_cpu}) in {frames} frames; colliding exact {} cpu {} gpu {}; false negatives \
             cpu {} gpu {} (worst {:.4} / {:.4} m); false positives cpu {} gpu {}; views cpu {} \
             gpu {}, triangles drawn cpu {} gpu {}, pixels compared cpu {} gpu {}",
            cpu_report.exact_colliding,
            cpu_report.depth_colliding,
            gpu_report.depth_colliding,
            cpu_report.false_negatives,
            gpu_report.false_negatives,
            cpu_report.worst_false_negative_depth,
            gpu_report.worst_false_negative_depth,
            cpu_report.false_positives,
            gpu_report.false_positives,
            cpu.stats().links,
            stats.links,
            cpu.stats().triangles_drawn,
            stats.triangles_drawn,
            cpu.stats().pixels_compared,
            stats.pixels_compared,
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
        // Fragments compared: counted by an occlusion query, or every pixel of every view
        // with something to draw.
        let pixels = (settings.resolution * settings.resolution) as u64;
        assert!(stats.pixels_compared > 0, "{name}: {stats:?}");
        if stage == Compute {
            assert_eq!(stats.pixels_compared % pixels, 0);
        }
        assert!(
            cpu_report.exact_colliding * 20 > samples as u64,
            "{name}: the sample must hit obstacles"
        );
    }
}

fn ball(at: Vec3) -> Obstacle {
    Obstacle::sphere(0.06)
        .with_name("ball")
        .with_translation(at)
}

/// An arm along -z from the origin: upper arm to z = -0.3, forearm to -0.55, hand to -0.7.
fn straight_arm() -> ArmCapsules {
    let seg = |a: f32, b: f32| LinkSegment {
        start: Vec3::new(0.0, 0.0, a),
        end: Vec3::new(0.0, 0.0, b),
    };
    ArmCapsules {
        links: [seg(0.0, -0.3), seg(-0.3, -0.55), seg(-0.55, -0.7)],
        radius: 0.04,
    }
}

#[test]
fn a_kind_filter_leaves_body_obstacles_out_of_the_gpu_views_as_on_the_cpu() {
    let mut app = gpu_app(CompareStage::default());
    let gpu = app.world().resource::<GpuCollision>().clone();
    let mut scene = CollisionScene::new();
    // A body obstacle on the upper arm, an environment one on the hand.
    scene.insert(ball(Vec3::new(0.0, 0.03, -0.15)).body());
    let env = scene.insert(ball(Vec3::new(0.0, 0.07, -0.68)));
    let arm = straight_arm();
    let mut verdicts = Vec::new();
    for filter in [KindFilter::All, KindFilter::EnvironmentOnly] {
        let mut backend = gpu
            .gpu_backend(scene.clone(), DepthSettings::default())
            .expect("GPU")
            .with_filter(filter);
        assert_eq!(backend.filter(), filter);
        let gpu_link = run_batch(&mut app, &mut backend, &[arm]).0[0].link;
        let mut cpu =
            DepthBackend::new(scene.clone(), DepthSettings::default()).with_filter(filter);
        assert_eq!(gpu_link, cpu.check(&arm).link, "{filter:?}");
        // Without the environment ball only the body is left: free when filtered.
        backend.scene_mut().remove(env);
        let free = run_batch(&mut app, &mut backend, &[arm]).0[0];
        verdicts.push((gpu_link, free.colliding));
    }
    use bevy_reach::collision::ArmLink::{Hand, UpperArm};
    assert_eq!(verdicts, [(Some(UpperArm), true), (Some(Hand), false)]);
}

#[test]
fn a_short_thick_hand_is_seen_whole_by_the_gpu_views_as_by_the_cpu_ones() {
    // The CPU test's hand (0.157 m at 6.9 cm, the margin included) with a ball poking 5 mm
    // into its middle from below: at the set 45° neither view of the hand saw it; the GPU
    // views take the wider angle of `DepthSettings::effective_fov` as the CPU ones do.
    let mut app = gpu_app(CompareStage::default());
    let gpu = app.world().resource::<GpuCollision>().clone();
    let caps = short_thick_hand();
    for (depth, colliding) in [(0.005, true), (-0.01, false)] {
        let ball = ball_under_the_short_thick_hand(depth);
        let scene = CollisionScene::from_obstacles([ball]);
        let mut backend = gpu
            .gpu_backend(scene.clone(), DepthSettings::default())
            .expect("GPU");
        let verdict = run_batch(&mut app, &mut backend, &[caps]).0[0];
        let cpu = DepthBackend::new(scene, DepthSettings::default()).check(&caps);
        assert_eq!(verdict.colliding, colliding, "{verdict:?}");
        assert_eq!(verdict.colliding, cpu.colliding);
        if colliding {
            assert_eq!(verdict.link, Some(bevy_reach::collision::ArmLink::Hand));
        }
    }
}

#[test]
fn an_obstacle_too_large_for_the_gpus_clipping_is_checked_on_the_cpu_and_seen() {
    // A slab 2·10⁶ m long 1 cm into the forearm: drawn on the GPU (lavapipe) it went unseen,
    // its near-plane crossings misplaced by `f32` clipping.
    let mut app = gpu_app(CompareStage::default());
    let gpu = app.world().resource::<GpuCollision>().clone();
    for (length, on_cpu) in [(1.0, false), (1e6, true)] {
        for (gap, colliding) in [(-0.01, true), (0.004, false)] {
            let scene = CollisionScene::from_obstacles([slab_under_the_forearm(length, gap)]);
            let mut backend = gpu
                .gpu_backend(scene, DepthSettings::default())
                .expect("GPU");
            let (verdicts, _) = run_batch(&mut app, &mut backend, &[arm()]);
            let what = format!("length {length}, gap {gap}");
            assert_eq!(verdicts[0].colliding, colliding, "{what}");
            assert_eq!(backend.is_oversized_fallback(), on_cpu, "{what}");
            assert!(!backend.is_cpu_fallback());
        }
    }
}

#[test]
fn verdicts_arrive_with_pipelined_rendering_and_match_the_cpu() {
    // Bevy's default with `multi_threaded`: the render app runs on its own thread, a frame
    // behind the main world.
    let mut app = gpu_app_with(
        CompareStage::default(),
        headless_render_plugins().enable::<PipelinedRenderingPlugin>(),
    );
    let gpu = app.world().resource::<GpuCollision>().clone();
    let file = SceneFile::load(scene_path("desk")).expect("shared scene");
    let arm = file.arm_model(SceneFrame::File);
    let scene = file.collision_scene(SceneFrame::File);
    let truth = exact_samples(&arm, &scene, 300, 0x917E);
    let postures: Vec<ArmCapsules> = truth.iter().map(|(c, _)| *c).collect();
    let mut cpu = DepthBackend::new(scene.clone(), DepthSettings::default());
    let mut backend = gpu
        .gpu_backend(scene, DepthSettings::default())
        .expect("GPU");
    // Three rounds, the scene moving in between, so that requests, scene updates and
    // verdicts cross the threads while the render thread is busy.
    for round in 0..3 {
        let (verdicts, frames) = run_batch(&mut app, &mut backend, &postures);
        let agree = postures
            .iter()
            .zip(&verdicts)
            .filter(|(c, v)| cpu.check(c).colliding == v.colliding)
            .count();
        println!("pipelined round {round}: {agree}/300 agree in {frames} frames");
        assert!(agree * 1000 >= 300 * 995, "round {round}: {agree}/300");
        assert!(verdicts.iter().any(|v| v.colliding));
        let (id, o) = backend
            .scene()
            .iter()
            .nth(1)
            .map(|(i, o)| (i, o.clone()))
            .unwrap();
        let to = o.translation + Vec3::new(0.0, 0.01, 0.02);
        backend.scene_mut().set_pose(id, to, o.rotation);
        cpu.scene_mut().set_pose(id, to, o.rotation);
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
