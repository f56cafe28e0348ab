//! Obstacle entities mirrored into the collision scene: meshes and primitive shapes, moves as
//! pose updates, scale changes as rebuilds, despawns as removals.

use std::sync::Arc;

use bevy::asset::AssetPlugin;
use bevy::prelude::*;
use bevy_reach::collision::{ObstacleKind, ObstacleShape};
use bevy_reach::prelude::*;

use crate::plugin_support::*;

fn mesh_app() -> App {
    let mut app = app(test_plugin());
    app.add_plugins(AssetPlugin::default()).init_asset::<Mesh>();
    app
}

fn synced(app: &App, e: Entity) -> Option<bevy_reach::collision::Obstacle> {
    app.world()
        .resource::<ReachCollisionWorld>()
        .obstacle(e)
        .cloned()
}

fn mesh_geometry(app: &App, e: Entity) -> Arc<bevy_reach::collision::TriangleMesh> {
    match synced(app, e).expect("synced").shape {
        ObstacleShape::Mesh(m) => m,
        other => panic!("not a mesh: {other:?}"),
    }
}

#[test]
fn mesh_obstacle_moves_by_pose_and_rebuilds_only_when_scaled() {
    let mut app = mesh_app();
    let mesh = app
        .world_mut()
        .resource_mut::<Assets<Mesh>>()
        .add(Mesh::from(Cuboid::new(0.2, 0.4, 0.6)));
    let e = app
        .world_mut()
        .spawn((
            Obstacle::mesh(),
            Mesh3d(mesh),
            Transform::from_xyz(1.0, 2.0, 3.0).with_scale(Vec3::new(2.0, 1.0, 1.0)),
        ))
        .id();
    app.update();
    app.update();
    let o = synced(&app, e).expect("mesh obstacle synced");
    assert_eq!(o.translation, Vec3::new(1.0, 2.0, 3.0));
    assert_eq!(o.kind, ObstacleKind::Environment);
    let geometry = mesh_geometry(&app, e);
    assert!(!geometry.triangles().is_empty());
    // Non-uniform scale baked into the local vertices: x spans 2 × 0.2.
    let max_x = geometry
        .vertices()
        .iter()
        .map(|v| v.x)
        .fold(f32::MIN, f32::max);
    assert!((max_x - 0.2).abs() < 1e-6, "{max_x}");

    // A move is a pose update: same geometry, new pose.
    let epoch = app
        .world()
        .resource::<ReachCollisionWorld>()
        .scene()
        .epoch();
    app.world_mut().get_mut::<Transform>(e).unwrap().translation = Vec3::new(0.0, 1.0, 0.0);
    app.world_mut().get_mut::<Transform>(e).unwrap().rotation = Quat::from_rotation_y(0.5);
    app.update();
    app.update();
    let o = synced(&app, e).unwrap();
    assert_eq!(o.translation, Vec3::new(0.0, 1.0, 0.0));
    assert!(o.rotation.angle_between(Quat::from_rotation_y(0.5)) < 1e-6);
    assert!(
        Arc::ptr_eq(&geometry, &mesh_geometry(&app, e)),
        "a move copied the geometry"
    );
    assert_ne!(
        app.world()
            .resource::<ReachCollisionWorld>()
            .scene()
            .epoch(),
        epoch
    );

    // A scale change rebuilds it.
    app.world_mut().get_mut::<Transform>(e).unwrap().scale = Vec3::splat(3.0);
    app.update();
    app.update();
    let rebuilt = mesh_geometry(&app, e);
    assert!(!Arc::ptr_eq(&geometry, &rebuilt));
    let max_x = rebuilt
        .vertices()
        .iter()
        .map(|v| v.x)
        .fold(f32::MIN, f32::max);
    assert!((max_x - 0.3).abs() < 1e-6, "{max_x}");

    // Despawning removes it.
    app.world_mut().despawn(e);
    app.update();
    assert!(synced(&app, e).is_none());
    assert!(
        app.world()
            .resource::<ReachCollisionWorld>()
            .scene()
            .is_empty()
    );
}

#[test]
fn primitive_obstacles_bake_scale_and_keep_their_kind() {
    let mut app = app(test_plugin());
    let parent = app
        .world_mut()
        .spawn(Transform::from_xyz(0.0, 1.0, 0.0).with_scale(Vec3::new(1.0, 2.0, 1.0)))
        .id();
    let b = app
        .world_mut()
        .spawn((
            Obstacle::cuboid(Vec3::new(0.1, 0.2, 0.3)).body(),
            Transform::from_xyz(0.0, 0.5, 0.0),
            ChildOf(parent),
        ))
        .id();
    let s = app
        .world_mut()
        .spawn((
            Obstacle::sphere(0.1),
            Transform::from_xyz(0.0, 0.0, 1.0).with_scale(Vec3::new(1.0, 1.5, 1.0)),
        ))
        .id();
    app.update();
    app.update();
    let o = synced(&app, b).unwrap();
    assert_eq!(o.kind, ObstacleKind::Body);
    assert!(o.translation.abs_diff_eq(Vec3::new(0.0, 2.0, 0.0), 1e-6));
    match o.shape {
        ObstacleShape::Box { half_extents } => {
            assert!(half_extents.abs_diff_eq(Vec3::new(0.1, 0.4, 0.3), 1e-6))
        }
        other => panic!("{other:?}"),
    }
    match synced(&app, s).unwrap().shape {
        // The sphere around the ellipsoid: conservative.
        ObstacleShape::Sphere { radius } => assert!((radius - 0.15).abs() < 1e-6),
        other => panic!("{other:?}"),
    }
    // Removing the component removes the obstacle, the entity stays.
    app.world_mut().entity_mut(s).remove::<Obstacle>();
    app.update();
    assert!(synced(&app, s).is_none());
    assert_eq!(
        app.world().resource::<ReachCollisionWorld>().scene().len(),
        1
    );
}

#[test]
fn every_characters_backend_follows_the_obstacles() {
    let scene = load_scene("cube");
    let mut app = app(test_plugin());
    let a = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    let b = spawn_scene_character(&mut app, &scene, Vec3::new(3.0, 0.0, 0.0));
    app.update();
    app.update();
    let cube = a.obstacles[1];
    app.world_mut()
        .get_mut::<Transform>(cube)
        .unwrap()
        .translation += Vec3::Y;
    app.update();
    app.update();
    let world = app.world().resource::<ReachCollisionWorld>();
    let truth: Vec<Vec3> = world.scene().iter().map(|(_, o)| o.translation).collect();
    assert_eq!(truth.len(), 4);
    for c in [a.character, b.character] {
        let planner = app.world().get::<ArmPlanner>(c).unwrap();
        let mine: Vec<Vec3> = planner
            .backend_scene()
            .expect("per-character backend")
            .iter()
            .map(|(_, o)| o.translation)
            .collect();
        let mut t = truth.clone();
        let mut m = mine.clone();
        t.sort_by(|x, y| x.to_array().partial_cmp(&y.to_array()).unwrap());
        m.sort_by(|x, y| x.to_array().partial_cmp(&y.to_array()).unwrap());
        assert_eq!(t, m);
    }
}

#[test]
fn bevys_solid_primitives_are_closed_meshes_and_a_plane_is_a_surface() {
    use bevy_reach::plugin::triangle_mesh_from_mesh;
    // Their seams and poles sit a rounding apart (the cylinder's at sin(τ) ≈ 1.7e-7), which
    // welding by exact position took for holes.
    let solids: [(&str, Mesh); 9] = [
        ("cuboid", Cuboid::new(1.0, 2.0, 0.5).into()),
        ("ico sphere", Sphere::new(0.3).mesh().ico(3).unwrap()),
        ("uv sphere", Sphere::new(0.3).mesh().uv(32, 18)),
        ("cylinder", Cylinder::new(0.2, 1.0).into()),
        ("capsule", Capsule3d::new(0.2, 0.6).into()),
        ("cone", Cone::new(0.3, 0.8).into()),
        ("conical frustum", ConicalFrustum::default().into()),
        ("torus", Torus::new(0.2, 0.5).into()),
        ("tetrahedron", Tetrahedron::default().into()),
    ];
    for (name, mesh) in &solids {
        for scale in [Vec3::ONE, Vec3::new(0.1, 3.0, 1.0), Vec3::splat(100.0)] {
            let m = triangle_mesh_from_mesh(mesh, scale).expect(name);
            assert!(m.is_closed(), "{name} at scale {scale} is not closed");
        }
    }
    let plane: Mesh = Plane3d::default().mesh().size(4.0, 4.0).into();
    assert!(
        !triangle_mesh_from_mesh(&plane, Vec3::ONE)
            .unwrap()
            .is_closed()
    );
}
