//! Figure 4 of Liu & Badler: a seated character at a desk with a computer, a keyboard, a
//! thermos and a teacup — more than 30,000 triangles of obstacles, from the project's own
//! generator (`bevy_reach::scene::figure4`, the scene of `assets/scenes/desk30k.json`). Task A reaches for the
//! thermos; Task B then moves the hand from the thermos to the teacup. The depth-map backend
//! (the paper's method) checks postures; the gizmos show visited cells and the path.
//!
//! Drive it: `cargo run --release --example desk`; right-drag orbits, the wheel zooms, the
//! panel changes settings and replans. Headless:
//! `REACH_HEADLESS_FRAMES=600 REACH_SCREENSHOT=desk.png cargo run --example desk`.

mod common;

use bevy::prelude::*;
use bevy_reach::prelude::*;
use bevy_reach::scene::{SceneFile, figure4};
use common::{ExampleSpec, GoalSequence, Seated, example_app, humanoid_in_scene_frame, to_bevy};

fn main() -> AppExit {
    let scene = figure4::desk30k();
    let mut app = example_app(ExampleSpec {
        title: "desk (Figure 4)",
        expected_reaches: 2,
        camera: (Vec3::new(1.3, 1.65, -1.5), Vec3::new(0.2, 0.85, -0.45)),
        // Task A searches ~1,700 cells of the 36,640-triangle scene: ~0.13 s of planning in
        // a debug build, more on a loaded machine or beside a software-rendered window, so the
        // default 0.2 s limit would turn a slow machine into a failed reach.
        plugin: ReachPlannerPlugin::default()
            .with_backend(ReachBackend::Depth)
            .with_step_size(0.03)
            .with_time_limit(std::time::Duration::from_secs(2)),
    });
    app.insert_resource(DeskScene(scene))
        .add_systems(Startup, setup);
    app.run()
}

#[derive(Resource)]
struct DeskScene(SceneFile);

fn setup(
    mut commands: Commands,
    assets: Res<AssetServer>,
    scene: Res<DeskScene>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let scene = &scene.0;
    common::spawn_scene_obstacles(&mut commands, &mut meshes, &mut materials, scene, |name| {
        match name {
            n if n.contains("thermos") => Color::srgb(0.75, 0.75, 0.8),
            n if n.contains("teacup") || n.contains("cup") => Color::srgb(0.95, 0.95, 0.9),
            n if n.contains("monitor") || n.contains("screen") => Color::srgb(0.12, 0.12, 0.14),
            n if n.contains("keyboard") => Color::srgb(0.25, 0.25, 0.28),
            _ => Color::srgb(0.55, 0.4, 0.26),
        }
    });
    // Seat the humanoid so its right shoulder is the scene's shoulder.
    let shoulder = to_bevy(scene.arm.shoulder);
    let drop = 1.40 - shoulder.y;
    let character = common::spawn_humanoid(&mut commands, &assets, humanoid_in_scene_frame(drop));
    commands.entity(character).insert(Seated);
    spawn_chair(&mut commands, &mut meshes, &mut materials, drop);

    // Task A: the scene's goal, beside the thermos. Task B: from there to the teacup.
    let task_a = scene.goal.wrist_position;
    let task_b = figure4::TEACUP_GOAL;
    let goals = vec![to_bevy(task_a), to_bevy(task_b)];
    common::spawn_goal_markers(
        &mut commands,
        &mut meshes,
        &mut materials,
        character,
        &goals,
    );
    commands.entity(character).insert(GoalSequence::new(goals));
}

/// A simple chair under the seated humanoid (not an obstacle: the arm never goes there).
fn spawn_chair(
    commands: &mut Commands,
    meshes: &mut Assets<Mesh>,
    materials: &mut Assets<StandardMaterial>,
    drop: f32,
) {
    let seat_height = 0.9 - drop - 0.06;
    let material = materials.add(Color::srgb(0.2, 0.2, 0.22));
    commands.spawn((
        Mesh3d(meshes.add(Cuboid::new(0.32, 0.05, 0.45))),
        MeshMaterial3d(material.clone()),
        Transform::from_xyz(0.0, seat_height, 0.05),
    ));
    commands.spawn((
        Mesh3d(meshes.add(Cuboid::new(0.32, 0.55, 0.05))),
        MeshMaterial3d(material.clone()),
        Transform::from_xyz(0.0, seat_height + 0.3, 0.3),
    ));
    commands.spawn((
        Mesh3d(meshes.add(Cylinder::new(0.03, seat_height))),
        MeshMaterial3d(material),
        Transform::from_xyz(0.0, seat_height * 0.5, 0.05),
    ));
}
