//! Link views per frame and time per batch of the GPU depth backend, against one Bevy camera
//! per view, in one run on the same adapter (lavapipe where there is no GPU).
//!
//! `cargo run --release --bin gpu-views-bench [-- --frames 40] [--scene desk|desk30k|empty]`
//!
//! Both set-ups draw the shared desk scene's obstacles from the link cameras of random arm
//! postures at 100×100 (paper settings: one view per link). Each frame is `app.update()` plus a
//! blocking wait for the GPU to finish, so the GPU's work is inside the frame time.
//! * batched: [`GpuDepthBackend`] with `V` single-view checks submitted every frame (each
//!   check is one link; the other two links are zero-length and have no view), rendered into
//!   one atlas pass, compared in one dispatch, verdicts read back.
//! * cameras: `V` depth-prepass cameras (`RenderTarget::None`, `Msaa::Off`, `DepthPrepass`) over
//!   the same obstacles as Bevy meshes, moved to new link views every frame, no readback: a
//!   lower bound on the per-camera route's cost.

use std::time::{Duration, Instant};

use bevy::asset::RenderAssetUsages;
use bevy::camera::RenderTarget;
use bevy::core_pipeline::prepass::DepthPrepass;
use bevy::mesh::{Indices, PrimitiveTopology};
use bevy::prelude::*;
use bevy::render::RenderApp;
use bevy::render::render_resource::PollType;
use bevy::render::renderer::RenderDevice;
use bevy::render::view::Msaa;
use bevy_reach::collision::accuracy::random_posture;
use bevy_reach::collision::{
    ArmCapsules, CollisionBackend, CollisionScene, DepthSettings, LinkSegment, LinkView,
};
use bevy_reach::random::SplitMix64;
use bevy_reach::render::headless::{finish_plugins, headless_render_plugins};
use bevy_reach::render::{CompareStage, GpuCollision, GpuCollisionPlugin};
use bevy_reach::scene::{SceneFile, SceneFrame};

fn wait_for_gpu(app: &App) {
    if let Some(render) = app.get_sub_app(RenderApp) {
        let _ = render
            .world()
            .resource::<RenderDevice>()
            .poll(PollType::wait_indefinitely());
    }
}

fn frame(app: &mut App) -> Duration {
    let t = Instant::now();
    app.update();
    wait_for_gpu(app);
    t.elapsed()
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// One link of a random posture as a single-view check.
fn single_links(file: &SceneFile, count: usize, seed: u64) -> Vec<ArmCapsules> {
    let arm = file.arm_model(SceneFrame::File);
    let mut rng = SplitMix64::new(seed);
    let mut out = Vec::with_capacity(count);
    while out.len() < count {
        let caps = ArmCapsules::from_pose(
            &arm.forward(&random_posture(&arm, &mut rng)),
            arm.link_radius,
        );
        for link in caps.links {
            let end = LinkSegment {
                start: link.end,
                end: link.end,
            };
            out.push(ArmCapsules {
                links: [link, end, end],
                radius: caps.radius,
            });
        }
    }
    out.truncate(count);
    out
}

struct Batched {
    frame: Duration,
    latency_frames: f64,
}

fn batched(
    app: &mut App,
    gpu: &GpuCollision,
    scene: &CollisionScene,
    checks: &[ArmCapsules],
    views: usize,
    frames: usize,
) -> Batched {
    let mut backend = gpu
        .gpu_backend(scene.clone(), DepthSettings::paper())
        .expect("a GPU adapter (lavapipe: apt-get install mesa-vulkan-drivers)");
    let mut got = Vec::new();
    let mut submitted_at = std::collections::HashMap::new();
    let mut latency = Vec::new();
    let mut total = Duration::ZERO;
    let warmup = 5;
    for f in 0..frames + warmup {
        for k in 0..views {
            let id = backend.submit(&checks[(f * views + k) % checks.len()]);
            submitted_at.insert(id, f);
        }
        let dt = frame(app);
        backend.collect(&mut got);
        for (id, _) in got.drain(..) {
            if let Some(at) = submitted_at.remove(&id) {
                latency.push((f + 1 - at) as f64);
            }
        }
        if f >= warmup {
            total += dt;
        }
    }
    // Drain what is still in flight.
    for _ in 0..20 {
        if backend.in_flight() == 0 {
            break;
        }
        frame(app);
        backend.collect(&mut got);
    }
    let latency_frames = if latency.is_empty() {
        0.0
    } else {
        latency.iter().sum::<f64>() / latency.len() as f64
    };
    Batched {
        frame: total / frames as u32,
        latency_frames,
    }
}

#[derive(Component)]
struct LinkCam(usize);

fn camera_app(scene: &CollisionScene) -> App {
    let mut app = App::new();
    app.add_plugins(headless_render_plugins());
    finish_plugins(&mut app);
    let world = app.world_mut();
    let material = world
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::default());
    for (id, o) in scene.iter() {
        let Some(render) = scene.render_mesh(id) else {
            continue;
        };
        let mut mesh = Mesh::new(
            PrimitiveTopology::TriangleList,
            RenderAssetUsages::default(),
        );
        mesh.insert_attribute(
            Mesh::ATTRIBUTE_POSITION,
            render
                .vertices()
                .iter()
                .map(|v| v.to_array())
                .collect::<Vec<_>>(),
        );
        mesh.insert_indices(Indices::U32(
            render.triangles().iter().flatten().copied().collect(),
        ));
        mesh.duplicate_vertices();
        mesh.compute_flat_normals();
        let handle = world.resource_mut::<Assets<Mesh>>().add(mesh);
        world.spawn((
            Mesh3d(handle),
            MeshMaterial3d(material.clone()),
            Transform::from_translation(o.translation).with_rotation(o.rotation),
        ));
    }
    app
}

fn place(transform: &mut Transform, link: &LinkSegment, radius: f32, settings: &DepthSettings) {
    if let Some(view) = LinkView::looking(link.start, link.end, radius, settings) {
        *transform = Transform::from_translation(view.eye).looking_to(view.forward, view.up);
    }
}

fn cameras(
    scene: &CollisionScene,
    checks: &[ArmCapsules],
    views: usize,
    frames: usize,
) -> Duration {
    let settings = DepthSettings::paper();
    let mut app = camera_app(scene);
    for (k, check) in checks.iter().enumerate().take(views) {
        let mut transform = Transform::default();
        place(&mut transform, &check.links[0], check.radius, &settings);
        app.world_mut().spawn((
            Camera3d::default(),
            Camera {
                order: k as isize,
                ..default()
            },
            Projection::Perspective(PerspectiveProjection {
                fov: settings.fov,
                aspect_ratio: 1.0,
                near: 1e-3,
                ..default()
            }),
            RenderTarget::None {
                size: UVec2::splat(settings.resolution),
            },
            Msaa::Off,
            DepthPrepass,
            transform,
            LinkCam(k),
        ));
    }
    let mut total = Duration::ZERO;
    let warmup = 5;
    for f in 0..frames + warmup {
        let world = app.world_mut();
        let mut q = world.query::<(&mut Transform, &LinkCam)>();
        for (mut t, cam) in q.iter_mut(world) {
            let c = &checks[(f * views + cam.0) % checks.len()];
            place(&mut t, &c.links[0], c.radius, &settings);
        }
        let dt = frame(&mut app);
        if f >= warmup {
            total += dt;
        }
    }
    total / frames as u32
}

fn main() {
    let mut frames = 40;
    let mut scene_name = String::from("desk");
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--scene" {
            scene_name = args.next().unwrap_or(scene_name);
        }
        if a == "--frames" {
            frames = args.next().and_then(|v| v.parse().ok()).unwrap_or(frames);
        }
    }
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/scenes/desk.json");
    let desk = SceneFile::load(path).expect("shared desk scene");
    let (file, scene) = match scene_name.as_str() {
        // The fixed cost of views: nothing to draw.
        "empty" => (desk.clone(), CollisionScene::new()),
        "desk30k" => {
            let f = bevy_reach::scene::figure4::desk30k();
            let s = f.collision_scene(SceneFrame::File);
            (f, s)
        }
        _ => {
            let s = desk.collision_scene(SceneFrame::File);
            (desk, s)
        }
    };
    let checks = single_links(&file, 4096, 0xBE7C);

    let mut batched_one = Duration::ZERO;
    let mut batched_64 = Duration::ZERO;
    for stage in [CompareStage::Fragment, CompareStage::Compute] {
        let gpu_plugin = GpuCollisionPlugin {
            compare: stage,
            ..default()
        };
        let gpu = gpu_plugin.collision.clone();
        let mut app = App::new();
        app.add_plugins((headless_render_plugins(), gpu_plugin));
        finish_plugins(&mut app);
        if stage == CompareStage::Fragment {
            let adapter = app
                .get_sub_app(RenderApp)
                .and_then(|r| {
                    r.world()
                        .get_resource::<bevy::render::renderer::RenderAdapterInfo>()
                        .map(|i| format!("{} ({:?})", i.name, i.backend))
                })
                .unwrap_or_else(|| "none".into());
            println!(
                "adapter: {adapter}; {scene_name} scene ({} triangles), 100x100, 45 deg, \
                 {frames} frames per figure; one instanced draw: {}",
                scene.triangle_count(),
                gpu.is_single_draw()
            );
            let empty = batched(&mut app, &gpu, &scene, &checks, 0, frames).frame;
            println!(
                "{:<40} {:>9.2} ms",
                "batched, no views (app frame)",
                ms(empty)
            );
        }
        for views in [1usize, 3, 64, 256, 1024] {
            let b = batched(&mut app, &gpu, &scene, &checks, views, frames);
            if stage == CompareStage::Fragment && views == 1 {
                batched_one = b.frame;
            }
            if stage == CompareStage::Fragment && views == 64 {
                batched_64 = b.frame;
            }
            println!(
                "{:<40} {:>9.2} ms   {:>8.0} views/s   verdicts after {:.1} frames ({:.2} ms per batch)",
                format!("batched {stage:?}, {views} views/frame"),
                ms(b.frame),
                views as f64 / b.frame.as_secs_f64(),
                b.latency_frames,
                b.latency_frames * ms(b.frame),
            );
        }
    }
    let mut cams_one = Duration::ZERO;
    let mut cams_64 = Duration::ZERO;
    for views in [1usize, 64] {
        let t = cameras(&scene, &checks, views, frames);
        if views == 1 {
            cams_one = t;
        } else {
            cams_64 = t;
        }
        println!(
            "{:<40} {:>9.2} ms   {:>8.0} views/s",
            format!("one camera per view, {views} views"),
            ms(t),
            views as f64 / t.as_secs_f64(),
        );
    }
    println!(
        "ratio batched (fragment) 64 views / 1 view: {:.2} (target < 2)",
        batched_64.as_secs_f64() / batched_one.as_secs_f64()
    );
    println!(
        "ratio batched (fragment) 64 views / one camera, 1 view: {:.2} (target < 2)",
        batched_64.as_secs_f64() / cams_one.as_secs_f64()
    );
    println!(
        "one camera per view / batched (fragment), 64 views: {:.1}x",
        cams_64.as_secs_f64() / batched_64.as_secs_f64()
    );
}
