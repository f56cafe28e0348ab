//! Changes mid-reach: the goal moves, an obstacle moves into the path, the goal is removed.

use bevy::prelude::*;
use bevy_reach::arm::ArmPosture;
use bevy_reach::collision::{ArmCapsules, ExactBackend};
use bevy_reach::planner::Plan;
use bevy_reach::prelude::*;

use crate::plugin_support::*;

/// Runs until the character is moving along a path and has covered a few frames of it.
fn run_until_moving(app: &mut App, c: &SceneCharacter, frames_moving: usize) {
    let mut moving = 0;
    run_checked(app, &[(c.character, c.rig.clone())], 600, |app| {
        if state(app, c.character).is_moving() {
            moving += 1;
        }
        moving >= frames_moving
    });
    assert!(state(app, c.character).is_moving(), "never started moving");
}

#[test]
fn goal_moved_mid_reach_replans_from_the_current_posture_and_reaches_the_new_goal() {
    let scene = load_scene("cube");
    let mut app = app(test_plugin());
    listen(&mut app);
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    app.world_mut()
        .entity_mut(c.character)
        .insert(ReachGoal::point(c.goal));
    run_until_moving(&mut app, &c, 5);

    // The new goal: above the cube, in front of the chest.
    let new_goal = c.goal + Vec3::new(0.1, 0.18, 0.0);
    let before = posture_of(&app, c.character);
    app.world_mut()
        .get_mut::<ReachGoal>(c.character)
        .unwrap()
        .target = GoalTarget::Point(new_goal);
    app.update();
    let s = state(&app, c.character);
    // Replanned at once from where the arm was (no jump back to the start).
    assert!(s.posture().max_abs_diff(&before) < 0.1);
    assert_eq!(s.target(), Some(new_goal));

    let (frames, worst) = run_checked(&mut app, &[(c.character, c.rig.clone())], 600, |app| {
        state(app, c.character).is_reached() || state(app, c.character).is_failed()
    });
    let s = state(&app, c.character);
    assert!(s.is_reached(), "after {frames} frames: {:?}", s.phase());
    assert!(worst >= 0.0);
    assert!(wrist(&app, &c.rig).distance(new_goal) <= 0.0101);
    let heard = app.world().resource::<Heard>();
    assert_eq!(heard.started.len(), 1, "a retarget is not a new reach");
    assert_eq!(heard.completed.len(), 1);
}

/// Moves `intruder` (a sphere of `radius`) onto the arm's remaining path, away from the arm
/// now and at the end; returns the path it blocks.
fn block_the_remaining_path(
    app: &mut App,
    c: &SceneCharacter,
    intruder: Entity,
    radius: f32,
) -> Vec<ArmPosture> {
    let s = state(app, c.character);
    let model = c.model.clone();
    let now = ArmCapsules::from_pose(&model.forward(&s.posture()), 0.0);
    let end = ArmCapsules::from_pose(&model.forward(s.path().last().unwrap()), 0.0);
    let distance_to = |caps: &ArmCapsules, p: Vec3| {
        caps.links
            .iter()
            .map(|l| {
                let ab = l.end - l.start;
                let t = ((p - l.start).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
                (l.start + ab * t).distance(p)
            })
            .fold(f32::INFINITY, f32::min)
    };
    let remaining: Vec<ArmPosture> = std::iter::once(s.posture())
        .chain(s.path()[s.waypoint()..].iter().copied())
        .collect();
    let samples = Plan {
        waypoints: remaining,
    }
    .sample(0.02);
    // Points on the arm's future links (so the old path surely hits a sphere there), as far
    // as possible from the arm now and at the end.
    let (spot, room) = samples
        .iter()
        .flat_map(|q| {
            let pose = model.forward(q);
            [
                pose.wrist,
                pose.elbow.lerp(pose.wrist, 0.5),
                pose.wrist.lerp(pose.hand_tip, 0.5),
            ]
            .map(|p| p.as_vec3())
        })
        .map(|p| (p, distance_to(&now, p).min(distance_to(&end, p))))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    assert!(
        room > radius + 0.045 + 0.01,
        "no point on the remaining path away from the arm ({room} m)"
    );
    let old_path = s.path().to_vec();
    app.world_mut()
        .get_mut::<Transform>(intruder)
        .unwrap()
        .translation = spot;
    old_path
}

/// The radius of the sphere the cube reach's tests move about.
const INTRUDER_RADIUS: f32 = 0.05;

/// The cube reach with `plugin`, `frames_moving` frames along its plan, with a sphere of
/// [`INTRUDER_RADIUS`] far away: the app, the character and the sphere.
fn cube_reach_under_way(
    plugin: ReachPlannerPlugin,
    frames_moving: usize,
) -> (App, SceneCharacter, Entity) {
    let scene = load_scene("cube");
    let mut app = app(plugin);
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    let intruder = app
        .world_mut()
        .spawn((
            Obstacle::sphere(INTRUDER_RADIUS),
            Transform::from_xyz(5.0, 5.0, 5.0),
        ))
        .id();
    app.world_mut()
        .entity_mut(c.character)
        .insert(ReachGoal::point(c.goal));
    run_until_moving(&mut app, &c, frames_moving);
    (app, c, intruder)
}

/// The cube reach with `plugin`, a few frames along its plan, and a sphere just moved onto
/// the rest of it: the app, the character and the blocked path.
fn cube_reach_blocked_on_its_way(
    plugin: ReachPlannerPlugin,
) -> (App, SceneCharacter, Vec<ArmPosture>) {
    let (mut app, c, intruder) = cube_reach_under_way(plugin, 3);
    let old_path = block_the_remaining_path(&mut app, &c, intruder, INTRUDER_RADIUS);
    (app, c, old_path)
}

/// What happened while a reach ran on to its end ([`run_to_the_end`]).
struct RunToTheEnd {
    frames: usize,
    worst: f32,
    /// Frames spent planning, and those of them in which the arm moved.
    planning: usize,
    moved_while_planning: usize,
    /// The arm's travel, summed over the frames (largest joint, rad).
    travel: f64,
}

/// Runs `c`'s reach until it ends (at most 900 frames), checking every frame.
fn run_to_the_end(app: &mut App, c: &SceneCharacter) -> RunToTheEnd {
    let mut last = posture_of(app, c.character);
    let (mut planning, mut moved_while_planning, mut travel) = (0, 0, 0.0);
    let (frames, worst) = run_checked(app, &[(c.character, c.rig.clone())], 900, |app| {
        let s = state(app, c.character);
        let step = s.posture().max_abs_diff(&last);
        if s.is_planning() {
            planning += 1;
            moved_while_planning += usize::from(step > 1e-9);
        }
        travel += step;
        last = s.posture();
        s.is_reached() || s.is_failed()
    });
    RunToTheEnd {
        frames,
        worst,
        planning,
        moved_while_planning,
        travel,
    }
}

#[test]
fn obstacle_moved_into_the_path_is_avoided() {
    let (mut app, c, old_path) = cube_reach_blocked_on_its_way(test_plugin());
    let model = c.model.clone();

    let mut replanned = false;
    let (frames, worst) = run_checked(&mut app, &[(c.character, c.rig.clone())], 900, |app| {
        let s = state(app, c.character);
        if s.is_planning() || (s.is_moving() && s.path() != old_path.as_slice()) {
            replanned = true;
        }
        s.is_reached() || s.is_failed()
    });
    let s = state(&app, c.character);
    assert!(s.is_reached(), "after {frames} frames: {:?}", s.phase());
    assert!(replanned, "the blocked path was not replaced");
    assert!(worst >= 0.0);
    // The old path would have hit the sphere: the test moved it into the way.
    let oracle = oracle(&mut app);
    let old_worst = Plan {
        waypoints: old_path,
    }
    .sample(0.02)
    .iter()
    .map(|q| {
        oracle.clearance(&ArmCapsules::from_pose(
            &model.forward(q),
            model.link_radius,
        ))
    })
    .fold(f32::INFINITY, f32::min);
    assert!(
        old_worst < 0.0,
        "the sphere did not block the old path ({old_worst})"
    );
}

#[test]
fn the_arm_moves_along_a_repair_searchs_partial_path_while_it_searches() {
    // One expansion a frame, so that the repair of the blocked path takes frames.
    let plugin = test_plugin().with_step_budget(bevy_reach::planner::StepBudget {
        max_expansions: 1,
        max_time: std::time::Duration::from_secs(1),
    });
    let (mut app, c, _) = cube_reach_blocked_on_its_way(plugin);
    let RunToTheEnd {
        frames,
        worst,
        planning,
        moved_while_planning: moved,
        ..
    } = run_to_the_end(&mut app, &c);
    let s = state(&app, c.character);
    assert!(s.is_reached(), "after {frames} frames: {:?}", s.phase());
    assert!(worst >= 0.0);
    assert!(planning > 3, "the repair searched for {planning} frames");
    assert!(
        moved > 0,
        "the arm stood still through the repair's {planning} frames of search"
    );
}

#[test]
fn removed_goal_returns_the_arm_to_rest_and_hands_it_back() {
    let scene = load_scene("cube");
    let mut app = app(test_plugin().with_goal_removed(GoalRemoved::ReturnToRest));
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    app.update();
    let rest = joint_positions(&app, &c.rig);
    app.world_mut()
        .entity_mut(c.character)
        .insert(ReachGoal::point(c.goal));
    run_checked(&mut app, &[(c.character, c.rig.clone())], 600, |app| {
        state(app, c.character).is_reached()
    });
    assert!(state(&app, c.character).is_reached());
    app.world_mut()
        .entity_mut(c.character)
        .remove::<ReachGoal>();
    let (frames, _) = run_checked(&mut app, &[(c.character, c.rig.clone())], 900, |app| {
        let s = state(app, c.character);
        *s.phase() == ReachPhase::Idle && !s.is_returning()
    });
    let back = joint_positions(&app, &c.rig);
    for k in 0..4 {
        assert!(
            back[k].distance(rest[k]) < 1e-3,
            "after {frames} frames joint {k} is {} m from rest",
            back[k].distance(rest[k])
        );
    }
    assert!(
        !app.world()
            .get::<ArmPlanner>(c.character)
            .unwrap()
            .is_engaged()
    );
}

#[test]
fn removed_goal_with_stay_holds_the_posture() {
    let scene = load_scene("cube");
    let mut app = app(test_plugin().with_goal_removed(GoalRemoved::Stay));
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    app.world_mut()
        .entity_mut(c.character)
        .insert(ReachGoal::point(c.goal));
    run_until_moving(&mut app, &c, 10);
    app.world_mut()
        .entity_mut(c.character)
        .remove::<ReachGoal>();
    app.update();
    let held = joint_positions(&app, &c.rig);
    assert_eq!(*state(&app, c.character).phase(), ReachPhase::Idle);
    for _ in 0..30 {
        app.update();
    }
    assert_eq!(joint_positions(&app, &c.rig), held);
}

#[test]
fn character_moved_mid_reach_replans_in_its_new_place() {
    let scene = load_scene("cube");
    let mut app = app(test_plugin());
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    app.world_mut()
        .entity_mut(c.character)
        .insert(ReachGoal::point(c.goal));
    run_until_moving(&mut app, &c, 4);
    // Character, its obstacles and its goal move together half a metre and turn a little.
    let shift = Transform::from_xyz(0.5, 0.0, 0.2).with_rotation(Quat::from_rotation_y(0.3));
    for e in std::iter::once(c.character).chain(c.obstacles.iter().copied()) {
        let mut t = app.world_mut().get_mut::<Transform>(e).unwrap();
        *t = shift * *t;
    }
    let new_goal = shift.transform_point(c.goal);
    app.world_mut()
        .get_mut::<ReachGoal>(c.character)
        .unwrap()
        .target = GoalTarget::Point(new_goal);
    let (frames, worst) = run_checked(&mut app, &[(c.character, c.rig.clone())], 600, |app| {
        state(app, c.character).is_reached() || state(app, c.character).is_failed()
    });
    let s = state(&app, c.character);
    assert!(s.is_reached(), "after {frames} frames: {:?}", s.phase());
    assert!(worst >= 0.0);
    assert!(wrist(&app, &c.rig).distance(new_goal) <= 0.0101);
    let model = app
        .world()
        .get::<ArmPlanner>(c.character)
        .unwrap()
        .model()
        .unwrap()
        .clone();
    let shoulder = shift.transform_point(c.model.shoulder.as_vec3());
    assert!(model.shoulder.as_vec3().distance(shoulder) < 1e-4);
}

#[test]
fn a_plan_confirmed_late_by_its_revalidation_is_rejoined_where_the_arm_is() {
    // Verdicts a few collects late, so that the revalidation after an obstacle moved is
    // answered frames later and the arm waits for it part-way along its plan.
    let late = ReachBackend::custom("late", BackendSharing::PerCharacter, |scene, _| {
        Box::new(crate::planner_support::Delayed::new(ExactBackend::new(scene), 2).ticking())
    });
    let (mut app, c, far) = cube_reach_under_way(test_plugin().with_backend(late), 50);
    let s = state(&app, c.character);
    let joint_length =
        |path: &[ArmPosture]| -> f64 { path.windows(2).map(|w| w[0].max_abs_diff(&w[1])).sum() };
    // What is left of the plan: from the arm to its next waypoint, then the rest.
    let left = {
        let mut rest = vec![s.posture()];
        rest.extend_from_slice(&s.path()[s.waypoint()..]);
        joint_length(&rest)
    };
    // An obstacle moves, out of the way: the plan is checked again and confirmed.
    app.world_mut()
        .get_mut::<Transform>(far)
        .unwrap()
        .translation
        .y += 1.0;
    let RunToTheEnd {
        frames,
        worst,
        planning,
        travel,
        ..
    } = run_to_the_end(&mut app, &c);
    let s = state(&app, c.character);
    assert!(s.is_reached(), "after {frames} frames: {:?}", s.phase());
    assert!(worst >= 0.0);
    assert!(planning > 0, "the revalidation was answered at once");
    // On along the plan from where the arm was, not back to the plan's start.
    assert!(
        travel <= left + 1e-6,
        "the arm travelled {travel} rad (largest joint) for the {left} rad left of its plan"
    );
}
