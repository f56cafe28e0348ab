//! Drag things and watch the plan follow: the orange goal sphere and every obstacle can be
//! moved with the left mouse button (bevy picking), and two obstacles move on their own. The
//! character's goal follows the sphere, so each move of it replans from the arm's current
//! posture at once; a moved obstacle revalidates the remaining path and replans if it is hit.
//!
//! Drive it: `cargo run --release --example interactive`; left-drag the goal or an obstacle
//! (it slides in the plane facing the camera), right-drag orbits, the wheel zooms, the panel
//! changes settings. Headless (no mouse; the moving obstacles still move):
//! `REACH_HEADLESS_FRAMES=300 REACH_SCREENSHOT=interactive.png cargo run --example interactive`.

mod common;

use bevy::prelude::*;
use bevy_reach::prelude::*;
use common::{ExampleSpec, example_app, humanoid_in_scene_frame};

fn main() -> AppExit {
    let mut app = example_app(ExampleSpec {
        title: "interactive",
        expected_reaches: 1,
        camera: (Vec3::new(1.4, 1.8, -1.9), Vec3::new(0.1, 1.1, -0.3)),
        plugin: ReachPlannerPlugin::default().with_step_size(0.03),
    });
    app.add_plugins(MeshPickingPlugin)
        .add_systems(Startup, setup)
        .add_systems(Update, oscillate);
    app.run()
}

/// Moves an obstacle back and forth along `axis` around `centre`.
#[derive(Component)]
struct Oscillate {
    centre: Vec3,
    axis: Vec3,
    period: f32,
}

fn setup(
    mut commands: Commands,
    assets: Res<AssetServer>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    // The character faces −z with its right shoulder at (0.2, 1.4, 0).
    let character = common::spawn_humanoid(&mut commands, &assets, humanoid_in_scene_frame(0.0));
    let goal = commands
        .spawn((
            Mesh3d(meshes.add(Sphere::new(0.04).mesh().uv(24, 12))),
            MeshMaterial3d(materials.add(StandardMaterial {
                base_color: Color::srgb(1.0, 0.45, 0.0),
                emissive: LinearRgba::rgb(0.6, 0.2, 0.0),
                ..default()
            })),
            Transform::from_xyz(-0.02, 1.15, -0.42),
            Name::new("goal"),
        ))
        .observe(drag_in_view_plane)
        .id();
    commands
        .entity(character)
        .insert(ReachGoal::entity(goal).with_tolerance(0.02));

    let grey = materials.add(Color::srgb(0.6, 0.62, 0.66));
    let blue = materials.add(Color::srgb(0.25, 0.4, 0.8));
    let statics = [
        (Vec3::new(0.22, 1.2, -0.42), Vec3::new(0.07, 0.07, 0.07)),
        (Vec3::new(0.0, 0.86, -0.5), Vec3::new(0.35, 0.02, 0.2)),
        (Vec3::new(-0.3, 1.0, -0.55), Vec3::new(0.05, 0.14, 0.05)),
    ];
    for (i, (centre, half)) in statics.into_iter().enumerate() {
        commands
            .spawn((
                Mesh3d(meshes.add(Cuboid::from_size(half * 2.0))),
                MeshMaterial3d(grey.clone()),
                Transform::from_translation(centre),
                Obstacle::cuboid(half),
                Name::new(format!("box {i}")),
            ))
            .observe(drag_in_view_plane);
    }
    let movers = [
        (
            Vec3::new(0.1, 1.45, -0.5),
            Vec3::new(0.25, 0.0, 0.0),
            6.0,
            0.05,
        ),
        (
            Vec3::new(0.45, 1.0, -0.3),
            Vec3::new(0.0, 0.15, -0.1),
            4.0,
            0.06,
        ),
    ];
    for (i, (centre, axis, period, radius)) in movers.into_iter().enumerate() {
        commands
            .spawn((
                Mesh3d(meshes.add(Sphere::new(radius).mesh().uv(24, 12))),
                MeshMaterial3d(blue.clone()),
                Transform::from_translation(centre),
                Obstacle::sphere(radius),
                Oscillate {
                    centre,
                    axis,
                    period,
                },
                Name::new(format!("mover {i}")),
            ))
            .observe(drag_in_view_plane);
    }
}

fn oscillate(time: Res<Time>, mut movers: Query<(&Oscillate, &mut Transform)>) {
    for (o, mut t) in &mut movers {
        let phase = time.elapsed_secs() * std::f32::consts::TAU / o.period;
        t.translation = o.centre + o.axis * phase.sin();
    }
}

/// Moves the dragged entity in the plane through it that faces the camera, so it stays under
/// the pointer.
fn drag_in_view_plane(
    drag: On<Pointer<Drag>>,
    mut transforms: Query<(&mut Transform, Option<&mut Oscillate>)>,
    cameras: Query<(&Camera, &GlobalTransform), With<common::OrbitCamera>>,
) {
    if drag.button != PointerButton::Primary {
        return;
    }
    let Ok((camera, camera_transform)) = cameras.single() else {
        return;
    };
    let Ok((mut transform, oscillate)) = transforms.get_mut(drag.entity) else {
        return;
    };
    let Ok(ray) = camera.viewport_to_world(camera_transform, drag.pointer_location.position) else {
        return;
    };
    let plane = InfinitePlane3d::new(camera_transform.forward().as_vec3());
    let Some(t) = ray.intersect_plane(transform.translation, plane) else {
        return;
    };
    let target = ray.get_point(t);
    let shift = target - transform.translation;
    transform.translation = target;
    if let Some(mut o) = oscillate {
        o.centre += shift;
    }
}
