//! A character reaches around an obstacle in a headless app: the shared cube scene's arm as
//! plain entities, its obstacles as `Obstacle` entities.

use bevy::prelude::*;
use bevy_reach::prelude::*;

use crate::plugin_support::*;

#[test]
fn goal_behind_the_cube_is_reached_without_touching_it_in_any_frame() {
    let scene = load_scene("cube");
    let mut app = app(test_plugin());
    listen(&mut app);
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    c.reach_scene_goal(&mut app, &scene);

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
    // The straight joint-space line from the start to the final posture goes through the
    // cube: the reach had to go around it.
    assert!(s.path().len() >= 2);
    let oracle = oracle(&mut app);
    let straight = bevy_reach::planner::Plan {
        waypoints: vec![scene.start, s.posture()],
    }
    .sample(0.01);
    let straight_worst = straight
        .iter()
        .map(|q| {
            oracle.clearance(&bevy_reach::collision::ArmCapsules::from_pose(
                &c.model.forward(q),
                c.model.link_radius,
            ))
        })
        .fold(f32::INFINITY, f32::min);
    assert!(straight_worst < 0.0, "the direct motion would not collide");
    eprintln!(
        "cube reach: {frames} frames, {} waypoints, worst clearance {worst:.4} m, {:?}",
        s.path().len(),
        s.stats()
    );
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

/// One character reaching for `scene`'s goal, checked in every frame (collision-free at the
/// real radius, the skeleton on the posture's FK); it must end reached, within tolerance.
/// Returns the app, the character, the frames run and the worst clearance seen.
fn reach_checked(scene: &bevy_reach::scene::SceneFile) -> (App, SceneCharacter, usize, f32) {
    let mut app = app(test_plugin());
    let c = spawn_scene_character(&mut app, scene, Vec3::ZERO);
    c.reach_scene_goal(&mut app, scene);
    let (frames, worst) = run_checked(&mut app, &[(c.character, c.rig.clone())], 900, |app| {
        state(app, c.character).is_reached() || state(app, c.character).is_failed()
    });
    let s = state(&app, c.character);
    assert!(s.is_reached(), "after {frames} frames: {:?}", s.phase());
    assert!(worst >= 0.0);
    assert!(wrist(&app, &c.rig).distance(c.goal) <= scene.goal.tolerance as f32 + 1e-4);
    (app, c, frames, worst)
}

#[test]
fn desk_scene_reach_is_collision_free_in_every_frame() {
    let scene = load_scene("desk");
    let (app, c, frames, worst) = reach_checked(&scene);
    let s = state(&app, c.character);
    eprintln!(
        "desk reach: {frames} frames, {} waypoints, worst clearance {worst:.4} m, {:?}",
        s.path().len(),
        s.stats()
    );
}

#[test]
fn goal_with_a_hand_orientation_ends_with_the_hand_turned_so() {
    let scene = load_scene("cube");
    let mut app = app(test_plugin());
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    // A hand orientation the arm can take at the goal: from an IK posture there, with the
    // wrist flexed a little.
    let mut q = c
        .model
        .solve_ik(
            &bevy_reach::arm::IkGoal::Position(c.goal.as_dvec3()),
            Some(&scene.start),
        )
        .expect("goal reachable");
    q.0[5] += 0.3;
    let orientation = c.model.forward(&q).hand_rotation.as_quat();
    app.world_mut()
        .entity_mut(c.character)
        .insert(ReachGoal::point(c.goal).with_orientation(orientation));
    run_checked(&mut app, &[(c.character, c.rig.clone())], 900, |app| {
        state(app, c.character).is_reached() || state(app, c.character).is_failed()
    });
    let s = state(&app, c.character);
    assert!(s.is_reached(), "{:?}", s.phase());
    let hand = c.model.forward(&s.posture()).hand_rotation.as_quat();
    assert!(
        hand.angle_between(orientation) < 0.02,
        "{}",
        hand.angle_between(orientation)
    );
    assert!(wrist(&app, &c.rig).distance(c.goal) <= 0.0101);
}

/// A search spread over many frames (one expansion per frame) with the goal behind the cube:
/// the frames it planned, those the arm moved in while it planned, the worst clearance, the
/// end state, and the frames until the goal was reached.
fn slow_search_reach(execute_while_planning: bool) -> (usize, usize, f32, ReachState, usize) {
    let scene = load_scene("cube");
    let plugin = test_plugin()
        .with_step_budget(bevy_reach::planner::StepBudget {
            max_expansions: 1,
            max_time: std::time::Duration::from_secs(1),
        })
        .with_execute_while_planning(execute_while_planning);
    let mut app = app(plugin);
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    c.reach_scene_goal(&mut app, &scene);
    let mut planning_frames = 0;
    let mut moved_while_planning = 0;
    let (frames, worst) = run_checked(&mut app, &[(c.character, c.rig.clone())], 900, |app| {
        let s = state(app, c.character);
        if matches!(s.phase(), ReachPhase::Planning) {
            planning_frames += 1;
            if s.posture().max_abs_diff(&scene.start) > 1e-6 {
                moved_while_planning += 1;
            }
        }
        s.is_reached() || s.is_failed()
    });
    assert!(frames < 900, "no end after {frames} frames");
    assert!(
        planning_frames > 5,
        "the search took {planning_frames} frames"
    );
    (
        planning_frames,
        moved_while_planning,
        worst,
        state(&app, c.character),
        frames,
    )
}

#[test]
fn arm_moves_along_the_proven_partial_path_while_the_search_goes_on() {
    let (planning, moved, worst, s, _) = slow_search_reach(true);
    assert!(s.is_reached(), "{:?}", s.phase());
    assert!(worst >= 0.0, "worst clearance {worst}");
    assert!(
        moved * 2 > planning,
        "the arm moved in only {moved} of {planning} planning frames"
    );
}

#[test]
fn reaching_while_planning_arrives_sooner_than_waiting_for_the_plan() {
    // The plan keeps the waypoints the arm has passed, so it carries on from where it is
    // instead of going back to where a shortcut leaves the search's path (before, 155 frames
    // against 139).
    let (.., moving, on) = slow_search_reach(true);
    let (.., waiting, off) = slow_search_reach(false);
    assert!(moving.is_reached() && waiting.is_reached());
    assert!(
        on < off,
        "reached after {on} frames while planning, {off} after waiting"
    );
}

#[test]
fn arm_waits_for_the_plan_when_execution_while_planning_is_off() {
    let (planning, moved, worst, s, _) = slow_search_reach(false);
    assert!(s.is_reached(), "{:?}", s.phase());
    assert!(worst >= 0.0, "worst clearance {worst}");
    assert_eq!(
        moved, 0,
        "the arm moved in {moved} of {planning} planning frames"
    );
}

#[test]
fn backend_swapped_mid_search_restarts_the_query_and_still_reaches() {
    let scene = load_scene("cube");
    let plugin = test_plugin().with_step_budget(bevy_reach::planner::StepBudget {
        max_expansions: 1,
        max_time: std::time::Duration::from_secs(1),
    });
    let mut app = app(plugin);
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    c.reach_scene_goal(&mut app, &scene);
    for _ in 0..3 {
        app.update();
    }
    assert!(matches!(
        state(&app, c.character).phase(),
        ReachPhase::Planning
    ));
    let name = |app: &App| {
        app.world()
            .get::<ArmPlanner>(c.character)
            .and_then(|p| p.backend_name().map(str::to_owned))
    };
    let before = name(&app);
    app.world_mut()
        .resource_mut::<ReachCollisionWorld>()
        .reconfigure(
            ReachBackend::Depth,
            bevy_reach::collision::DepthSettings::default(),
        );
    let (frames, worst) = run_checked(&mut app, &[(c.character, c.rig.clone())], 900, |app| {
        state(app, c.character).is_reached() || state(app, c.character).is_failed()
    });
    let s = state(&app, c.character);
    assert!(s.is_reached(), "after {frames} frames: {:?}", s.phase());
    assert!(worst >= 0.0, "worst clearance {worst}");
    let after = name(&app);
    assert_ne!(before, after, "the character kept its old backend");
    assert!(matches!(
        app.world().resource::<ReachCollisionWorld>().backend(),
        ReachBackend::Depth
    ));
}

#[test]
fn a_shelf_goal_is_reached_with_the_wrist_bent_and_the_skeleton_on_the_posture_in_every_frame() {
    // The straight hand would go through the shelf's back: the planner turns the wrist on the
    // way (`PlannerConfig::hand_turning`), and the skeleton follows the turned hand.
    let path = format!(
        "{}/assets/scenes/turned_hand/shelf_middle.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let scene = bevy_reach::scene::SceneFile::load(path).expect("shelf scene loads");
    let (app, c, _, _) = reach_checked(&scene);
    let s = state(&app, c.character);
    assert_ne!(
        s.posture().0[4..],
        scene.start.0[4..],
        "the wrist never turned"
    );
}

#[test]
fn arms_from_other_scene_files_reach_from_the_skeletons_own_pose() {
    // Generated scene files (other lengths, shoulders, joint ranges) whose start postures
    // the skeleton's pose read as a posture outside the limits, which the plugin then
    // clamped: the arm jumped at the first reach, and in 6004, raised beyond abduction π/2,
    // the jump put it 5 cm into an obstacle (reported as a start in collision). 6003 and
    // 6012 are raised so as well (6012 with the hand's orientation given); in 6003 and 6010
    // the hand is bent sideways beyond the deviation limit unless the forearm is turned.
    use bevy_reach::arm::IkGoal;
    use bevy_reach::scene::SceneFrame;
    use bevy_reach::scene::random_arm::random_arm_scene;
    for seed in [6003, 6004, 6010, 6012] {
        let scene = random_arm_scene(seed);
        let mut app = app(test_plugin());
        let c = spawn_scene_character(&mut app, &scene, Vec3::new(0.3, 0.0, -0.2));
        let start = c.model.forward(&scene.start);
        let mut goal = ReachGoal::point(c.goal).with_tolerance(scene.goal.tolerance as f32);
        let orientation = match scene.ik_goal(SceneFrame::Bevy) {
            IkGoal::Pose { orientation, .. } => Some(orientation),
            IkGoal::Position(_) => None,
        };
        if let Some(o) = orientation {
            goal = goal.with_orientation(o.as_quat());
        }
        app.world_mut().entity_mut(c.character).insert(goal);
        run_checked(&mut app, &[(c.character, c.rig.clone())], 900, |app| {
            state(app, c.character).is_reached() || state(app, c.character).is_failed()
        });
        let s = state(&app, c.character);
        assert!(s.is_reached(), "seed {seed}: {:?}", s.phase());
        // The posture reaches started from is the skeleton's own pose, within the limits.
        let planner = app.world().get::<ArmPlanner>(c.character).unwrap();
        let rest = planner.rest_posture().expect("rig built");
        assert!(c.model.within_limits(&rest, 1e-9), "seed {seed}: {rest:?}");
        let from = c.model.forward(&rest);
        for (a, b) in [
            (from.elbow, start.elbow),
            (from.wrist, start.wrist),
            (from.hand_tip, start.hand_tip),
        ] {
            assert!(
                a.distance(b) < 1e-4,
                "seed {seed}: {} m off the skeleton",
                a.distance(b)
            );
        }
        assert!(wrist(&app, &c.rig).distance(c.goal) <= scene.goal.tolerance as f32 + 1e-4);
        if let Some(o) = orientation {
            let hand = c.model.forward(&s.posture()).hand_rotation;
            assert!(hand.angle_between(o) < 0.02, "seed {seed}");
        }
    }
}
