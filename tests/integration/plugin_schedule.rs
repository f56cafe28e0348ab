//! Where joint writing runs (after animation, before propagation), blending over the animated
//! pose, and the debug plugin in a headless app.

use bevy::asset::AssetPlugin;
use bevy::gizmos::GizmoPlugin;
use bevy::mesh::MeshPlugin;
use bevy::prelude::*;
use bevy_reach::prelude::*;

use crate::plugin_support::*;

/// A game's own animation set (procedural animation, retargeting) the plugin is told about.
#[derive(SystemSet, Clone, Debug, PartialEq, Eq, Hash)]
struct FakeAnimation;

#[derive(Resource)]
struct AnimatedJoint(Entity);

/// "Animates" the shoulder: sets its rotation every frame, as an animation player would.
fn fake_animation(joint: Res<AnimatedJoint>, mut transforms: Query<&mut Transform>) {
    if let Ok(mut t) = transforms.get_mut(joint.0) {
        t.rotation = Quat::from_rotation_x(0.3);
    }
}

/// Reaches the cube scene's goal while `set` "animates" the shoulder every frame; every frame
/// checks the skeleton against the posture's FK, so the planned pose must win over the
/// animation each frame: joint writing ran after it.
fn reach_over_animation(plugin: ReachPlannerPlugin, set: impl SystemSet + Clone) {
    let scene = load_scene("cube");
    let mut app = app(plugin);
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    app.insert_resource(AnimatedJoint(c.rig.shoulder))
        .configure_sets(
            PostUpdate,
            set.clone()
                .before(bevy::transform::TransformSystems::Propagate),
        )
        .add_systems(PostUpdate, fake_animation.in_set(set));
    // As `App::run` does: plugins finish once every plugin and set is in place.
    app.finish();
    app.cleanup();
    app.world_mut()
        .entity_mut(c.character)
        .insert(ReachGoal::point(c.goal));
    let (_, _) = run_checked(&mut app, &[(c.character, c.rig.clone())], 600, |app| {
        state(app, c.character).is_reached()
    });
    assert!(state(&app, c.character).is_reached());
}

#[test]
fn joint_writing_runs_after_a_set_given_to_the_plugin_and_overrides_it() {
    reach_over_animation(
        test_plugin().with_joint_writes_after(FakeAnimation),
        FakeAnimation,
    );
}

#[test]
fn joint_writing_runs_after_bevys_animation_set_without_being_told() {
    reach_over_animation(test_plugin(), bevy::app::AnimationSystems);
}

#[test]
fn ordering_after_an_absent_set_is_skipped() {
    // MinimalPlugins has no animation: asking to follow a set nobody added must not add it.
    let mut app = app(test_plugin().with_joint_writes_after(FakeAnimation));
    app.finish();
    app.cleanup();
    app.update();
    let schedules = app.world().resource::<Schedules>();
    assert!(
        !schedules
            .get(PostUpdate)
            .unwrap()
            .graph()
            .system_sets
            .contains(FakeAnimation)
    );
}

#[test]
fn blend_weight_mixes_the_planned_pose_with_the_animated_one() {
    let scene = load_scene("cube");
    let mut app = app(test_plugin());
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    app.update();
    let rest = *app.world().get::<Transform>(c.rig.shoulder).unwrap();
    app.world_mut()
        .entity_mut(c.character)
        .insert(ReachGoal::point(c.goal));
    run_checked(&mut app, &[(c.character, c.rig.clone())], 600, |app| {
        state(app, c.character).is_reached()
    });
    let ik = *app.world().get::<Transform>(c.rig.shoulder).unwrap();
    let full = rest.rotation.angle_between(ik.rotation);
    assert!(full > 0.1, "the reach should turn the shoulder");

    app.world_mut()
        .get_mut::<ReachBlend>(c.character)
        .unwrap()
        .0 = 0.5;
    app.update();
    let half = *app.world().get::<Transform>(c.rig.shoulder).unwrap();
    assert!((rest.rotation.angle_between(half.rotation) - 0.5 * full).abs() < 1e-3);
    // Stable from frame to frame (blends against the animated pose, not its own output):
    // blending its own output would move the shoulder another quarter of `full` (> 0.025 rad).
    // The tolerance is f32 `acos` resolution near 1 (about 3.5e-4 rad), not a blend error.
    app.update();
    let again = *app.world().get::<Transform>(c.rig.shoulder).unwrap();
    assert!(again.rotation.angle_between(half.rotation) < 1e-3);

    app.world_mut()
        .get_mut::<ReachBlend>(c.character)
        .unwrap()
        .0 = 0.0;
    app.update();
    let off = *app.world().get::<Transform>(c.rig.shoulder).unwrap();
    assert!(off.rotation.angle_between(rest.rotation) < 1e-3);
}

#[test]
fn debug_plugin_draws_in_a_headless_app() {
    let scene = load_scene("cube");
    let mut app = app(test_plugin());
    app.add_plugins((AssetPlugin::default(), MeshPlugin, GizmoPlugin))
        .add_plugins(ReachDebugPlugin {
            settings: ReachDebugSettings {
                frusta: true,
                ..Default::default()
            },
        });
    app.finish();
    app.cleanup();
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    app.world_mut()
        .entity_mut(c.character)
        .insert(ReachGoal::point(c.goal));
    for _ in 0..10 {
        app.update();
    }
    assert!(
        app.world()
            .resource::<ReachDebugSettings>()
            .drawn_last_frame
            > 3
    );
}
