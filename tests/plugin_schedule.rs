//! Where joint writing runs (after animation, before propagation), blending over the animated
//! pose, and the debug plugin in a headless app.

mod plugin_support;

use bevy::asset::AssetPlugin;
use bevy::gizmos::GizmoPlugin;
use bevy::prelude::*;
use bevy_reach::prelude::*;
use plugin_support::*;

/// Stands in for `bevy::animation::AnimationSystems`, which this crate's build does not have.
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

#[test]
fn joint_writing_runs_after_the_animation_set_and_overrides_it() {
    let scene = load_scene("cube");
    let mut app = app(test_plugin().with_joint_writes_after(FakeAnimation));
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    app.insert_resource(AnimatedJoint(c.rig.shoulder))
        .configure_sets(
            PostUpdate,
            FakeAnimation.before(bevy::transform::TransformSystems::Propagate),
        )
        .add_systems(PostUpdate, fake_animation.in_set(FakeAnimation));
    app.world_mut()
        .entity_mut(c.character)
        .insert(ReachGoal::point(c.goal));
    let (_, _) = run_checked(&mut app, &[(c.character, c.rig.clone())], 600, |app| {
        state(app, c.character).is_reached()
    });
    assert!(state(&app, c.character).is_reached());
    // The executable order has the animation first.
    let schedules = app.world().resource::<Schedules>();
    let names: Vec<String> = schedules
        .get(PostUpdate)
        .unwrap()
        .systems()
        .unwrap()
        .map(|(_, s)| s.name().to_string())
        .collect();
    let anim = names
        .iter()
        .position(|n| n.contains("fake_animation"))
        .unwrap();
    let write = names
        .iter()
        .position(|n| n.contains("write_joints"))
        .unwrap();
    assert!(anim < write, "{names:?}");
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
    let rest = *app.world().get::<Transform>(c.rig.elbow).unwrap();
    app.world_mut()
        .entity_mut(c.character)
        .insert(ReachGoal::point(c.goal));
    run_checked(&mut app, &[(c.character, c.rig.clone())], 600, |app| {
        state(app, c.character).is_reached()
    });
    let ik = *app.world().get::<Transform>(c.rig.elbow).unwrap();
    let full = rest.rotation.angle_between(ik.rotation);
    assert!(full > 0.1, "the reach should bend the elbow");

    app.world_mut()
        .get_mut::<ReachBlend>(c.character)
        .unwrap()
        .0 = 0.5;
    app.update();
    let half = *app.world().get::<Transform>(c.rig.elbow).unwrap();
    assert!((rest.rotation.angle_between(half.rotation) - 0.5 * full).abs() < 1e-3);
    // Stable from frame to frame (blends against the animated pose, not its own output).
    app.update();
    let again = *app.world().get::<Transform>(c.rig.elbow).unwrap();
    assert!(again.rotation.angle_between(half.rotation) < 1e-5);

    app.world_mut()
        .get_mut::<ReachBlend>(c.character)
        .unwrap()
        .0 = 0.0;
    app.update();
    let off = *app.world().get::<Transform>(c.rig.elbow).unwrap();
    assert!(off.rotation.angle_between(rest.rotation) < 1e-5);
}

#[test]
fn debug_plugin_draws_in_a_headless_app() {
    let scene = load_scene("cube");
    let mut app = app(test_plugin());
    app.add_plugins((AssetPlugin::default(), GizmoPlugin))
        .add_plugins(ReachDebugPlugin {
            settings: ReachDebugSettings {
                frusta: true,
                ..Default::default()
            },
        });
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
