//! Figure 5 of Liu & Badler: a series of goals (orange spheres) reached one after another in a
//! cluttered room: a table with books and boxes, a shelf to the right, a lamp and a hanging
//! ball. Each reach plans from where the previous one ended; the current goal glows, reached
//! ones turn brown.
//!
//! Drive it: `cargo run --release --example sequence`; right-drag orbits, the wheel zooms, the
//! panel changes planner settings (Replan restarts the current goal). Headless:
//! `REACH_HEADLESS_FRAMES=600 REACH_SCREENSHOT=sequence.png cargo run --example sequence`.

mod common;

use bevy::prelude::*;
use bevy_reach::prelude::*;
use common::{ExampleSpec, GoalSequence, example_app, humanoid_in_scene_frame};

/// Wrist goals, in order (the character faces −z, right shoulder at (0.2, 1.4, 0)).
const GOALS: [Vec3; 6] = [
    Vec3::new(0.30, 1.10, -0.35),
    Vec3::new(0.50, 1.32, -0.25),
    Vec3::new(-0.05, 1.25, -0.40),
    Vec3::new(0.15, 1.60, -0.35),
    Vec3::new(0.05, 1.12, -0.30),
    Vec3::new(0.45, 1.05, -0.10),
];

fn main() -> AppExit {
    example_app(ExampleSpec {
        title: "sequence (Figure 5)",
        expected_reaches: GOALS.len(),
        camera: (Vec3::new(-1.0, 2.0, -1.9), Vec3::new(0.2, 1.15, -0.3)),
        plugin: ReachPlannerPlugin::default()
            .with_backend(ReachBackend::Depth)
            .with_step_size(0.03),
    })
    .add_systems(Startup, setup)
    .run()
}

fn setup(
    mut commands: Commands,
    assets: Res<AssetServer>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let wood = materials.add(Color::srgb(0.55, 0.38, 0.22));
    let paper = materials.add(Color::srgb(0.85, 0.8, 0.65));
    let metal = materials.add(Color::srgb(0.5, 0.52, 0.56));
    let red = materials.add(Color::srgb(0.7, 0.2, 0.2));
    // (name, centre, half extents, material)
    let boxes = [
        (
            "table top",
            Vec3::new(0.1, 0.88, -0.55),
            Vec3::new(0.45, 0.02, 0.25),
            &wood,
        ),
        (
            "table leg",
            Vec3::new(-0.3, 0.43, -0.75),
            Vec3::new(0.03, 0.43, 0.03),
            &wood,
        ),
        (
            "table leg",
            Vec3::new(0.5, 0.43, -0.75),
            Vec3::new(0.03, 0.43, 0.03),
            &wood,
        ),
        (
            "books",
            Vec3::new(0.25, 0.98, -0.52),
            Vec3::new(0.05, 0.08, 0.04),
            &paper,
        ),
        (
            "box",
            Vec3::new(-0.12, 0.96, -0.47),
            Vec3::new(0.06, 0.06, 0.06),
            &red,
        ),
        (
            "shelf board",
            Vec3::new(0.55, 1.2, -0.3),
            Vec3::new(0.12, 0.015, 0.2),
            &wood,
        ),
        (
            "shelf board",
            Vec3::new(0.55, 1.5, -0.3),
            Vec3::new(0.12, 0.015, 0.2),
            &wood,
        ),
        (
            "shelf side",
            Vec3::new(0.68, 1.1, -0.3),
            Vec3::new(0.015, 0.5, 0.2),
            &wood,
        ),
        (
            "lamp pole",
            Vec3::new(-0.05, 1.1, -0.75),
            Vec3::new(0.015, 0.2, 0.015),
            &metal,
        ),
    ];
    for (name, centre, half, material) in boxes {
        commands.spawn((
            Mesh3d(meshes.add(Cuboid::from_size(half * 2.0))),
            MeshMaterial3d(material.clone()),
            Transform::from_translation(centre),
            Obstacle::cuboid(half),
            Name::new(name),
        ));
    }
    for (name, centre, radius) in [
        ("lamp", Vec3::new(-0.05, 1.33, -0.75), 0.07),
        ("hanging ball", Vec3::new(0.35, 1.58, -0.35), 0.05),
    ] {
        commands.spawn((
            Mesh3d(meshes.add(Sphere::new(radius).mesh().uv(24, 12))),
            MeshMaterial3d(metal.clone()),
            Transform::from_translation(centre),
            Obstacle::sphere(radius),
            Name::new(name),
        ));
    }
    let character = common::spawn_humanoid(&mut commands, &assets, humanoid_in_scene_frame(0.0));
    common::spawn_goal_markers(
        &mut commands,
        &mut meshes,
        &mut materials,
        character,
        &GOALS,
    );
    commands
        .entity(character)
        .insert(GoalSequence::new(GOALS.to_vec()));
}
