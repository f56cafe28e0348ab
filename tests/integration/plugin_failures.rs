//! Failures are values: unreachable goals and broken rigs give a `ReachState` failure and a
//! `ReachFailed` message, never a panic.

use bevy::prelude::*;
use bevy_reach::arm::{ArmPosture, ArmSide};
use bevy_reach::planner::PlanFailure;
use bevy_reach::prelude::*;

use crate::plugin_support::*;

#[test]
fn unreachable_goal_fails_with_a_message_and_the_arm_stays_put() {
    let scene = load_scene("cube");
    let mut app = app(test_plugin());
    listen(&mut app);
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    app.update();
    let before = joint_positions(&app, &c.rig);
    // Two metres in front of the shoulder: beyond the arm's 0.57 m reach.
    let far = c.model.shoulder.as_vec3() + Vec3::new(0.0, 0.0, -2.0);
    app.world_mut()
        .entity_mut(c.character)
        .insert(ReachGoal::point(far));
    for _ in 0..5 {
        app.update();
    }
    let s = state(&app, c.character);
    assert!(
        matches!(
            s.failure(),
            Some(ReachFailure::Plan(PlanFailure::Unreachable(_)))
        ),
        "{:?}",
        s.phase()
    );
    let heard = app.world().resource::<Heard>();
    assert_eq!(
        heard.failed.len(),
        1,
        "one failure message, not one per frame"
    );
    assert_eq!(heard.failed[0].0, c.character);
    assert!(heard.completed.is_empty());
    for (a, b) in joint_positions(&app, &c.rig).iter().zip(before) {
        assert!(a.distance(b) < 1e-5, "the arm moved: {a} vs {b}");
    }

    // A reachable goal afterwards starts a new reach.
    app.world_mut()
        .get_mut::<ReachGoal>(c.character)
        .unwrap()
        .target = GoalTarget::Point(c.goal);
    run_checked(&mut app, &[(c.character, c.rig.clone())], 600, |app| {
        state(app, c.character).is_reached()
    });
    assert!(
        state(&app, c.character).is_reached(),
        "{:?}",
        state(&app, c.character).phase()
    );
}

#[test]
fn goal_following_a_despawned_entity_fails_cleanly() {
    let scene = load_scene("cube");
    let mut app = app(test_plugin());
    listen(&mut app);
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    let marker = app
        .world_mut()
        .spawn(Transform::from_translation(c.goal))
        .id();
    app.world_mut()
        .entity_mut(c.character)
        .insert(ReachGoal::entity(marker));
    app.update();
    app.world_mut().despawn(marker);
    for _ in 0..3 {
        app.update();
    }
    assert_eq!(
        state(&app, c.character).failure(),
        Some(&ReachFailure::TargetMissing(marker))
    );
    assert_eq!(app.world().resource::<Heard>().failed.len(), 1);
}

/// A straight hanging arm of plain entities under a character at the origin.
fn chain(app: &mut App, lengths: [f32; 3]) -> (Entity, [Entity; 4]) {
    let world = app.world_mut();
    let character = world.spawn(Transform::default()).id();
    let shoulder = world
        .spawn((Transform::from_xyz(-0.2, 1.4, 0.0), ChildOf(character)))
        .id();
    let elbow = world
        .spawn((
            Transform::from_xyz(0.0, -lengths[0], 0.0),
            ChildOf(shoulder),
        ))
        .id();
    let wrist = world
        .spawn((Transform::from_xyz(0.0, -lengths[1], 0.0), ChildOf(elbow)))
        .id();
    let hand = world
        .spawn((Transform::from_xyz(0.0, -lengths[2], 0.0), ChildOf(wrist)))
        .id();
    (character, [shoulder, elbow, wrist, hand])
}

fn rig_failure(app: &mut App, character: Entity) -> Option<RigError> {
    listen(app);
    app.world_mut()
        .entity_mut(character)
        .insert(ReachGoal::point(Vec3::new(-0.2, 1.2, 0.3)));
    for _ in 0..3 {
        app.update();
    }
    let failed = &app.world().resource::<Heard>().failed;
    assert_eq!(failed.len(), 1, "exactly one failure message: {failed:?}");
    match state(app, character).failure() {
        Some(ReachFailure::Rig(e)) => {
            assert_eq!(failed[0].1, ReachFailure::Rig(e.clone()));
            assert!(!e.to_string().is_empty());
            Some(e.clone())
        }
        _ => None,
    }
}

#[test]
fn rig_with_a_missing_joint_entity_is_a_clear_error() {
    let mut app = app(test_plugin());
    let (character, j) = chain(&mut app, [0.3, 0.27, 0.19]);
    app.world_mut().despawn(j[2]);
    let rig = ArmRig::new(ArmSide::Right, j[0], j[1], j[2], j[3]);
    app.world_mut().entity_mut(character).insert(rig);
    let error = rig_failure(&mut app, character);
    assert!(
        matches!(
            error,
            Some(RigError::MissingJoint { joint: RigJoint::Wrist, entity }) if entity == j[2]
        ),
        "{error:?}"
    );
}

#[test]
fn rig_with_a_joint_without_transform_is_a_clear_error() {
    let mut app = app(test_plugin());
    let (character, j) = chain(&mut app, [0.3, 0.27, 0.19]);
    let bare = app.world_mut().spawn_empty().id();
    let rig = ArmRig::new(ArmSide::Right, j[0], bare, j[2], j[3]);
    app.world_mut().entity_mut(character).insert(rig);
    let error = rig_failure(&mut app, character);
    assert!(
        matches!(
            error,
            Some(RigError::NoTransform {
                joint: RigJoint::Elbow,
                ..
            })
        ),
        "{error:?}"
    );
}

#[test]
fn rig_with_a_zero_length_bone_is_a_clear_error() {
    let mut app = app(test_plugin());
    let (character, j) = chain(&mut app, [0.3, 0.0, 0.19]);
    let rig = ArmRig::new(ArmSide::Left, j[0], j[1], j[2], j[3]);
    app.world_mut().entity_mut(character).insert(rig);
    let error = rig_failure(&mut app, character);
    assert!(
        matches!(
            error,
            Some(RigError::ZeroLength {
                link: "forearm",
                ..
            })
        ),
        "{error:?}"
    );
}

#[test]
fn rig_with_the_same_entity_twice_or_bad_facing_is_a_clear_error() {
    let mut app = app(test_plugin());
    let (character, j) = chain(&mut app, [0.3, 0.27, 0.19]);
    let rig = ArmRig::new(ArmSide::Right, j[0], j[1], j[1], j[3]);
    app.world_mut().entity_mut(character).insert(rig);
    assert_eq!(
        rig_failure(&mut app, character),
        Some(RigError::DuplicateJoint(j[1]))
    );

    let mut app = app_with_chain_and_facing(Vec3::Y, Vec3::Y);
    let character = app.1;
    assert_eq!(
        rig_failure(&mut app.0, character),
        Some(RigError::BadFacing)
    );
}

fn app_with_chain_and_facing(forward: Vec3, up: Vec3) -> (App, Entity) {
    let mut app = app(test_plugin());
    let (character, j) = chain(&mut app, [0.3, 0.27, 0.19]);
    let rig = ArmRig::new(ArmSide::Right, j[0], j[1], j[2], j[3]).with_facing(forward, up);
    app.world_mut().entity_mut(character).insert(rig);
    (app, character)
}

#[test]
fn fixing_a_broken_rig_makes_it_usable() {
    let mut app = app(test_plugin());
    let (character, j) = chain(&mut app, [0.3, 0.27, 0.19]);
    let bare = app.world_mut().spawn_empty().id();
    app.world_mut().entity_mut(character).insert(ArmRig::new(
        ArmSide::Right,
        j[0],
        j[1],
        bare,
        j[3],
    ));
    app.update();
    assert!(state(&app, character).is_failed());
    app.world_mut().entity_mut(character).insert(ArmRig::new(
        ArmSide::Right,
        j[0],
        j[1],
        j[2],
        j[3],
    ));
    app.update();
    let planner = app.world().get::<ArmPlanner>(character).unwrap();
    assert!(planner.rig_error().is_none());
    let model = planner.model().unwrap();
    assert!((model.forearm - 0.27).abs() < 1e-6);
    // Hanging straight down from a character facing +Z: the zero posture.
    let rest = planner.rest_posture().unwrap();
    assert!(rest.max_abs_diff(&ArmPosture::ZERO) < 1e-6, "{rest:?}");
}
