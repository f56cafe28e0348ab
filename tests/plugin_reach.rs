//! A character reaches around an obstacle in a headless app: the shared cube scene's arm as
//! plain entities, its obstacles as `Obstacle` entities.

mod plugin_support;

use bevy::prelude::*;
use bevy_reach::prelude::*;
use plugin_support::*;

#[test]
fn goal_behind_the_cube_is_reached_without_touching_it_in_any_frame() {
    let scene = load_scene("cube");
    let mut app = app(test_plugin());
    listen(&mut app);
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    app.world_mut()
        .entity_mut(c.character)
        .insert(ReachGoal::point(c.goal).with_tolerance(scene.goal.tolerance as f32));

    let (frames, worst) = run_checked(&mut app, &[(c.character, c.rig.clone())], 600, |app| {
        state(app, c.character).is_reached() || state(app, c.character).is_failed()
    });
    let s = state(&app, c.character);
    assert!(s.is_reached(), "after {frames} frames: {:?}", s.phase());
    assert!(worst >= 0.0, "worst clearance {worst}");
    // The wrist is at the goal, on the skeleton itself.
    let d = wrist(&app, &c.rig).distance(c.goal);
    assert!(
        d <= scene.goal.tolerance as f32 + 1e-4,
        "wrist {d} m from the goal"
    );
    // The straight line from start to goal goes through the cube: the path is not trivial.
    assert!(s.path().len() >= 2);
    assert!(s.stats().visited_nodes > 0 && s.stats().collision_checks > 0);
    let heard = app.world().resource::<Heard>();
    assert_eq!(heard.started, vec![c.character]);
    assert_eq!(heard.completed, vec![c.character]);
    assert!(heard.failed.is_empty());
}

#[test]
fn entity_events_reach_observers_on_the_character() {
    #[derive(Resource, Default)]
    struct Seen(Vec<&'static str>);

    let scene = load_scene("cube");
    let mut app = app(test_plugin());
    app.init_resource::<Seen>();
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    app.world_mut()
        .entity_mut(c.character)
        .observe(|_: On<ReachStarted>, mut seen: ResMut<Seen>| seen.0.push("started"))
        .observe(|_: On<ReachCompleted>, mut seen: ResMut<Seen>| seen.0.push("completed"))
        .insert(ReachGoal::point(c.goal));
    run_checked(&mut app, &[(c.character, c.rig.clone())], 600, |app| {
        state(app, c.character).is_reached()
    });
    assert_eq!(
        app.world().resource::<Seen>().0,
        vec!["started", "completed"]
    );
}

#[test]
fn a_goal_following_an_entity_is_reached_where_the_entity_is() {
    let scene = load_scene("cube");
    let mut app = app(test_plugin());
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    let marker = app
        .world_mut()
        .spawn(Transform::from_translation(c.goal - Vec3::Y * 0.05))
        .id();
    app.world_mut().entity_mut(c.character).insert(
        ReachGoal::entity(marker)
            .with_offset(Vec3::Y * 0.05)
            .with_tolerance(0.01),
    );
    run_checked(&mut app, &[(c.character, c.rig.clone())], 600, |app| {
        state(app, c.character).is_reached() || state(app, c.character).is_failed()
    });
    assert!(state(&app, c.character).is_reached());
    assert!(wrist(&app, &c.rig).distance(c.goal) <= 0.0101);
}

#[test]
fn fixed_update_schedule_plans_and_executes_too() {
    let scene = load_scene("cube");
    let mut app = app(test_plugin().with_schedule(ReachSchedule::FixedUpdate));
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    app.world_mut()
        .entity_mut(c.character)
        .insert(ReachGoal::point(c.goal));
    let (frames, _) = run_checked(&mut app, &[(c.character, c.rig.clone())], 900, |app| {
        state(app, c.character).is_reached() || state(app, c.character).is_failed()
    });
    assert!(
        state(&app, c.character).is_reached(),
        "after {frames} frames"
    );
}

#[test]
fn depth_backend_plans_a_reach_that_is_exactly_collision_free() {
    let scene = load_scene("cube");
    let mut app = app(test_plugin()
        .with_backend(ReachBackend::Depth)
        .with_depth_resolution(64));
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    app.world_mut()
        .entity_mut(c.character)
        .insert(ReachGoal::point(c.goal));
    run_checked(&mut app, &[(c.character, c.rig.clone())], 900, |app| {
        state(app, c.character).is_reached() || state(app, c.character).is_failed()
    });
    assert!(
        state(&app, c.character).is_reached(),
        "{:?}",
        state(&app, c.character).phase()
    );
}
