//! Link views per frame and time per batch of the GPU depth backend, against one Bevy camera
//! per view, in one run on the same adapter (lavapipe where there is no GPU).
//!
//! `cargo run --release --no-default-features --bin gpu-views-bench [-- --frames 30]
//! [--rounds 8] [--scene desk|desk30k|empty]`
//!
//! Both set-ups draw the scene's obstacles from the link cameras of random arm postures at
//! 100×100 (paper settings: one view per link). Each frame is `app.update()` plus a blocking
//! wait for the GPU to finish, so the GPU's work is inside the frame time; figures are medians
//! over frames.
//! * batched: [`GpuDepthBackend`] with `V` single-link checks submitted every frame (the
//!   other two links are zero-length and have no view), culled per view, rendered into one
//!   atlas pass, compared, verdicts read back. Two sets of checks: `random` links of random
//!   postures (the planner's mix: many are far from every obstacle and culled by their bounds
//!   without drawing) and `near` links, whose bounds touch an obstacle so that every view is
//!   rendered (the worst case).
//! * The 1-view and 64-view figures (and the app frame with no checks) are measured
//!   interleaved, `--rounds` blocks of `--frames` frames each, so that load on the machine
//!   falls on both alike; the ratio is of their medians.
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
    ArmCapsules, CheckStats, CollisionBackend, CollisionScene, DepthBackend, DepthSettings,
    LinkSegment, LinkView,
};
use bevy_reach::random::SplitMix64;
use bevy_reach::render::headless::{finish_plugins, headless_render_plugins};
use bevy_reach::render::{CompareStage, GpuCollision, GpuCollisionPlugin, GpuDepthBackend};
use bevy_reach::scene::{SceneFile, SceneFrame};

/// One frame: the app's update, then the wait for the GPU to finish what it was given.
#[derive(Clone, Copy, Default)]
struct FrameTime {
    total: Duration,
    wait: Duration,
}

fn frame(app: &mut App) -> FrameTime {
    let t = Instant::now();
    app.update();
    let updated = t.elapsed();
    if let Some(render) = app.get_sub_app(RenderApp) {
        let _ = render
            .world()
            .resource::<RenderDevice>()
            .poll(PollType::wait_indefinitely());
    }
    let total = t.elapsed();
    FrameTime {
        total,
        wait: total - updated,
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Median, 10th and 90th percentile.
fn quantiles(mut v: Vec<Duration>) -> [Duration; 3] {
    if v.is_empty() {
        return [Duration::ZERO; 3];
    }
    v.sort();
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    [at(0.5), at(0.1), at(0.9)]
}

/// One link of a random posture as a single-view check; with `near`, only links whose
/// bounding volumes touch an obstacle (the CPU depth backend draws their views).
fn single_links(
    file: &SceneFile,
    scene: &CollisionScene,
    count: usize,
    near: bool,
    seed: u64,
) -> Vec<ArmCapsules> {
    let arm = file.arm_model(SceneFrame::File);
    let mut cpu = DepthBackend::new(scene.clone(), DepthSettings::paper());
    let mut rng = SplitMix64::new(seed);
    let mut out = Vec::with_capacity(count);
    for _ in 0..100_000 {
        if out.len() >= count {
            break;
        }
        let caps = ArmCapsules::from_pose(
            &arm.forward(&random_posture(&arm, &mut rng)),
            arm.link_radius,
        );
        for link in caps.links {
            let end = LinkSegment {
                start: link.end,
                end: link.end,
            };
            let check = ArmCapsules {
                links: [link, end, end],
                radius: caps.radius,
            };
            let before = cpu.stats().links;
            cpu.check(&check);
            if !near || cpu.stats().links > before {
                out.push(check);
            }
        }
    }
    out.truncate(count);
    out
}

/// Frames of one batch size, their times and the backend's counters over them.
#[derive(Default)]
struct Series {
    frames: Vec<FrameTime>,
    stats: CheckStats,
    latency: Vec<f64>,
}

impl Series {
    fn median(&self) -> Duration {
        quantiles(self.frames.iter().map(|f| f.total).collect())[0]
    }

    fn p10(&self) -> Duration {
        quantiles(self.frames.iter().map(|f| f.total).collect())[1]
    }

    fn row(&self, label: &str, views: usize) {
        let [med, p10, p90] = quantiles(self.frames.iter().map(|f| f.total).collect());
        let [wait, _, _] = quantiles(self.frames.iter().map(|f| f.wait).collect());
        let n = self.frames.len().max(1) as f64;
        let latency = if self.latency.is_empty() {
            0.0
        } else {
            self.latency.iter().sum::<f64>() / self.latency.len() as f64
        };
        println!(
            "{label:<34} {:>8.2} ms [{:>6.2}, {:>6.2}]  wait {:>5.2} ms  {:>8.0} views/s  \
             drawn {:>6.1} views, {:>7.0} tris, {:>8.0} px /frame  verdicts after {latency:.1} frames",
            ms(med),
            ms(p10),
            ms(p90),
            ms(wait),
            views as f64 / med.as_secs_f64(),
            self.stats.links as f64 / n,
            self.stats.triangles_drawn as f64 / n,
            self.stats.pixels_compared as f64 / n,
        );
    }
}

/// A GPU backend fed `views` checks per frame from `checks`, cycling.
struct Feeder<'a> {
    backend: GpuDepthBackend,
    checks: &'a [ArmCapsules],
    next: usize,
    frame: usize,
    submitted_at: std::collections::HashMap<bevy_reach::collision::CheckId, usize>,
}

impl<'a> Feeder<'a> {
    fn new(gpu: &GpuCollision, scene: &CollisionScene, checks: &'a [ArmCapsules]) -> Self {
        Self {
            backend: gpu
                .gpu_backend(scene.clone(), DepthSettings::paper())
                .expect("a GPU adapter (lavapipe: apt-get install mesa-vulkan-drivers)"),
            checks,
            next: 0,
            frame: 0,
            submitted_at: Default::default(),
        }
    }

    /// Runs `frames` frames of `views` checks each (after `warmup` unrecorded ones).
    fn run(&mut self, app: &mut App, views: usize, warmup: usize, frames: usize, out: &mut Series) {
        let mut got = Vec::new();
        for f in 0..warmup + frames {
            for _ in 0..views {
                let id = self
                    .backend
                    .submit(&self.checks[self.next % self.checks.len()]);
                self.next += 1;
                self.submitted_at.insert(id, self.frame);
            }
            self.backend.reset_stats();
            let t = frame(app);
            self.frame += 1;
            self.backend.collect(&mut got);
            let arrived: Vec<f64> = got
                .drain(..)
                .filter_map(|(id, _)| self.submitted_at.remove(&id))
                .map(|at| (self.frame - at) as f64)
                .collect();
            if f >= warmup {
                out.frames.push(t);
                out.latency.extend(arrived);
                let s = self.backend.stats();
                out.stats.links += s.links;
                out.stats.triangles_drawn += s.triangles_drawn;
                out.stats.pixels_compared += s.pixels_compared;
            }
        }
    }
}

fn gpu_app(stage: CompareStage) -> (App, GpuCollision) {
    let gpu_plugin = GpuCollisionPlugin {
        compare: stage,
        ..default()
    };
    let gpu = gpu_plugin.collision.clone();
    let mut app = App::new();
    app.add_plugins((headless_render_plugins(), gpu_plugin));
    finish_plugins(&mut app);
    (app, gpu)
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

fn cameras(scene: &CollisionScene, checks: &[ArmCapsules], views: usize, frames: usize) -> Series {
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
    let mut series = Series::default();
    let warmup = 5;
    for f in 0..frames + warmup {
        let world = app.world_mut();
        let mut q = world.query::<(&mut Transform, &LinkCam)>();
        for (mut t, cam) in q.iter_mut(world) {
            let c = &checks[(f * views + cam.0) % checks.len()];
            place(&mut t, &c.links[0], c.radius, &settings);
        }
        let t = frame(&mut app);
        if f >= warmup {
            series.frames.push(t);
        }
    }
    series
}

fn main() {
    let mut frames = 30;
    let mut rounds = 8;
    let mut scene_name = String::from("desk");
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let value = args.next();
        let number = |default: usize| {
            value
                .as_deref()
                .and_then(|v| v.parse().ok())
                .unwrap_or(default)
        };
        match a.as_str() {
            "--scene" => scene_name = value.unwrap_or(scene_name),
            "--frames" => frames = number(frames),
            "--rounds" => rounds = number(rounds),
            _ => {
                eprintln!(
                    "usage: gpu-views-bench [--frames N] [--rounds R] [--scene desk|desk30k|empty]"
                );
                std::process::exit(2);
            }
        }
    }
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/scenes/desk.json");
    let Ok(desk) = SceneFile::load(path) else {
        eprintln!("gpu-views-bench: cannot read {path}");
        std::process::exit(1);
    };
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
    let random = single_links(&file, &scene, 4096, false, 0xBE7C);
    let near = single_links(&file, &scene, 4096, true, 0xBE7C);
    let near = if near.is_empty() {
        random.clone()
    } else {
        near
    };

    let (mut app, gpu) = gpu_app(CompareStage::Fragment);
    let adapter = app
        .get_sub_app(RenderApp)
        .and_then(|r| {
            r.world()
                .get_resource::<bevy::render::renderer::RenderAdapterInfo>()
                .map(|i| format!("{} ({:?})", i.name, i.backend))
        })
        .unwrap_or_else(|| "none".into());
    println!(
        "adapter: {adapter}; {scene_name} scene ({} triangles), 100x100, 45 deg, one view per \
         link; one instanced draw: {}; medians [p10, p90] of {rounds} x {frames} frames",
        scene.triangle_count(),
        gpu.is_single_draw()
    );

    // The target's comparison, interleaved: app frame, 1 view, 64 views, per check set.
    let mut ratios = Vec::new();
    for (set, checks) in [("random", &random), ("near", &near)] {
        let sizes = [0usize, 1, 64];
        let mut series: Vec<Series> = sizes.iter().map(|_| Series::default()).collect();
        let mut feeder = Feeder::new(&gpu, &scene, checks);
        for _ in 0..rounds {
            for (s, &views) in series.iter_mut().zip(&sizes) {
                feeder.run(&mut app, views, 3, frames, s);
            }
        }
        for (s, &views) in series.iter().zip(&sizes) {
            let label = if views == 0 {
                format!("{set}: no checks (app frame)")
            } else {
                format!("{set}: batched, {views} views/frame")
            };
            s.row(&label, views);
        }
        ratios.push((
            set,
            series[2].median(),
            series[1].median(),
            series[0].median(),
            series[2].p10().as_secs_f64() / series[1].p10().as_secs_f64(),
        ));
    }

    // Scaling, both compare stages (not interleaved).
    for stage in [CompareStage::Fragment, CompareStage::Compute] {
        let (mut app, gpu) = gpu_app(stage);
        for views in [1usize, 3, 64, 256, 1024] {
            let mut s = Series::default();
            Feeder::new(&gpu, &scene, &near).run(&mut app, views, 5, frames, &mut s);
            s.row(&format!("near, {stage:?}: {views} views/frame"), views);
        }
    }

    let cams_one = cameras(&scene, &near, 1, frames);
    cams_one.row("one camera per view, 1 view", 1);
    let cams_64 = cameras(&scene, &near, 64, frames);
    cams_64.row("one camera per view, 64 views", 64);

    println!("\nratios of medians (target: 64 views < 2x one view)");
    for (set, v64, v1, v0, p10) in &ratios {
        println!(
            "{set:<6}: 64 views / 1 view {:.2}   (64 views {:.2} ms, 1 view {:.2} ms, app frame \
             {:.2} ms; ratio of the 10th percentiles, the least disturbed frames: {p10:.2})",
            v64.as_secs_f64() / v1.as_secs_f64(),
            ms(*v64),
            ms(*v1),
            ms(*v0),
        );
    }
    if let Some((_, v64, _, _, _)) = ratios.last() {
        println!(
            "near  : 64 views batched / one camera, 1 view {:.2}; one camera per view / batched, \
             64 views {:.1}x",
            v64.as_secs_f64() / cams_one.median().as_secs_f64(),
            cams_64.median().as_secs_f64() / v64.as_secs_f64(),
        );
    }
}
