//! Figure 1 of Liu & Badler: a cube stands in front of a character's right side, between where
//! the hand starts and where it must go. The character first reaches to the start (to the
//! right of the cube), then plans across to the goal on the cube's left; the debug gizmos show
//! the workspace cells the search visited (blue) and the wrist path (yellow). The layout is the
//! shared `cube.json` scene (cube of 0.16 m, shoulder 1.40 m high), built here in Bevy's frame.
//!
//! Drive it: `cargo run --release --example cube`; right-drag orbits the camera, the wheel
//! zooms, the panel on the left changes planner settings and has a Replan button.
//! Headless: `REACH_HEADLESS_FRAMES=300 REACH_SCREENSHOT=cube.png cargo run --example cube`.

mod common;

use bevy::math::DVec3;
use bevy::prelude::*;
use bevy_reach::prelude::*;
use common::{ExampleSpec, GoalSequence, example_app, humanoid_in_scene_frame, to_bevy};

fn main() -> AppExit {
    example_app(ExampleSpec {
        title: "cube (Figure 1)",
        expected_reaches: 2,
        camera: (Vec3::new(1.5, 1.9, -1.7), Vec3::new(0.15, 1.15, -0.25)),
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
    // `cube.json`, file frame (x forward, y left, z up).
    let cube_centre = to_bevy(DVec3::new(0.42, -0.2, 1.22));
    let start_wrist = to_bevy(DVec3::new(0.38, -0.48, 1.22));
    let goal_wrist = to_bevy(DVec3::new(0.38, 0.06, 1.22));

    commands.spawn((
        Mesh3d(meshes.add(Cuboid::from_length(0.16))),
        MeshMaterial3d(materials.add(Color::srgb(0.75, 0.2, 0.2))),
        Transform::from_translation(cube_centre),
        Obstacle::cuboid(Vec3::splat(0.08)),
        Name::new("cube"),
    ));
    let character = common::spawn_humanoid(&mut commands, &assets, humanoid_in_scene_frame(0.0));
    let goals = vec![start_wrist, goal_wrist];
    common::spawn_goal_markers(
        &mut commands,
        &mut meshes,
        &mut materials,
        character,
        &goals,
    );
    commands.entity(character).insert(GoalSequence::new(goals));
}
