//! Many characters reaching at once: a grid of humanoids, each with its own box in front of it
//! and its own endless sequence of goals (orange spheres) around the box. Every character has
//! its own planner and, with the CPU backends, its own copy of the collision scene, so the
//! planners step in parallel; the panel shows the frame rate and each character's statistics.
//!
//! Drive it: `cargo run --release --example crowd` (`REACH_CROWD=N` for an N×N grid, default
//! 4); right-drag orbits, the wheel zooms. Headless (every character must complete one reach):
//! `REACH_HEADLESS_FRAMES=400 REACH_SCREENSHOT=crowd.png cargo run --example crowd`.

mod common;

use bevy::prelude::*;
use bevy_reach::prelude::*;
use bevy_reach::random::SplitMix64;
use common::{ExampleSpec, GoalSequence, example_app};

fn grid_size() -> usize {
    std::env::var("REACH_CROWD")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(4)
        .clamp(1, 12)
}

fn main() -> AppExit {
    let n = grid_size();
    let extent = n as f32 * 1.2;
    example_app(ExampleSpec {
        title: "crowd",
        expected_reaches: n * n,
        camera: (
            Vec3::new(extent * 0.9, 1.6 + extent * 0.7, -extent * 1.1),
            Vec3::new(extent * 0.5 - 0.6, 1.0, -extent * 0.5 + 0.6),
        ),
        plugin: ReachPlannerPlugin::default().with_step_size(0.04),
    })
    .add_systems(Startup, setup)
    .add_systems(Update, report_frame_rate)
    .run()
}

fn setup(
    mut commands: Commands,
    assets: Res<AssetServer>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let n = grid_size();
    let mut random = SplitMix64::new(7);
    let box_mesh = meshes.add(Cuboid::from_length(0.14));
    let box_material = materials.add(Color::srgb(0.7, 0.25, 0.25));
    let goal_mesh = meshes.add(Sphere::new(0.025).mesh().uv(12, 6));
    let goal_material = materials.add(StandardMaterial {
        base_color: Color::srgb(1.0, 0.45, 0.0),
        emissive: LinearRgba::rgb(0.5, 0.15, 0.0),
        ..default()
    });
    for i in 0..n {
        for j in 0..n {
            // Each character faces −z; its right shoulder is 0.2 m to its +x at 1.4 m.
            let origin = Vec3::new(i as f32 * 1.2, 0.0, -(j as f32) * 1.2);
            let character = common::spawn_humanoid(
                &mut commands,
                &assets,
                Transform::from_translation(origin)
                    .with_rotation(Quat::from_rotation_y(std::f32::consts::PI)),
            );
            let shoulder = origin + Vec3::new(0.2, 1.4, 0.0);
            let obstacle = shoulder + Vec3::new(0.0, -0.15, -0.4);
            commands.spawn((
                Mesh3d(box_mesh.clone()),
                MeshMaterial3d(box_material.clone()),
                Transform::from_translation(obstacle),
                Obstacle::cuboid(Vec3::splat(0.07)),
            ));
            // Goals to the left and right of the box, at varying heights and depths.
            let goals: Vec<Vec3> = (0..4)
                .map(|k| {
                    // Alternately left of the box (across the body, nearer to it so the
                    // forearm passes in front of the box's near face) and right of it, all
                    // within 0.53 m of the shoulder (the wrist reaches 0.57 m).
                    let (side, depth) = if k % 2 == 0 {
                        (-0.2, -0.27)
                    } else {
                        (0.2, -0.38)
                    };
                    shoulder
                        + Vec3::new(
                            side + random.range(-0.03, 0.03) as f32,
                            random.range(-0.25, -0.05) as f32,
                            depth + random.range(-0.04, 0.04) as f32,
                        )
                })
                .collect();
            for goal in &goals {
                commands.spawn((
                    Mesh3d(goal_mesh.clone()),
                    MeshMaterial3d(goal_material.clone()),
                    Transform::from_translation(*goal),
                ));
            }
            commands
                .entity(character)
                .insert(GoalSequence::new(goals).repeating());
        }
    }
}

/// Logs the frame rate every few seconds (the panel shows it live).
fn report_frame_rate(
    diagnostics: Res<bevy::diagnostic::DiagnosticsStore>,
    frames: Res<bevy::diagnostic::FrameCount>,
) {
    if frames.0.is_multiple_of(120)
        && let Some(fps) = diagnostics
            .get(&bevy::diagnostic::FrameTimeDiagnosticsPlugin::FPS)
            .and_then(|d| d.smoothed())
    {
        info!("{fps:.1} fps");
    }
}
