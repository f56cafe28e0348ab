//! Incremental, asynchronous and dynamic planning: verdicts that arrive frames late, a goal
//! changed mid-plan and mid-motion, an obstacle moved across the remaining path.

use bevy::math::DVec3;
use bevy_reach::collision::{CollisionBackend, ExactBackend, Obstacle};
use bevy_reach::planner::motion::{CheckBroker, MotionBound};
use bevy_reach::planner::search::CoveredPosture;
use bevy_reach::planner::smoothing::{Shortcutter, SmoothStep};
use bevy_reach::planner::{
    PlanStatus, PlannerConfig, PlannerMode, ReachPlanner, ReachTarget, StepBudget,
};

use crate::planner_support::{
    Delayed, assert_plan_valid, assert_task_plan_valid, shared_task, shelf_task, step_until_done,
    untimed, worst_clearance,
};

#[test]
fn planning_succeeds_when_verdicts_arrive_two_or_three_steps_late() {
    for name in ["cube", "desk"] {
        for mode in [PlannerMode::Improved, PlannerMode::Paper] {
            let task = shared_task(name);
            let config = untimed(match mode {
                PlannerMode::Improved => PlannerConfig::improved(),
                PlannerMode::Paper => PlannerConfig::paper()
                    .with_postures_per_cell(6)
                    .with_motion_checks(true)
                    .with_safety_margin(0.005),
            });
            let mut backend = Delayed::new(ExactBackend::new(task.scene.clone()), 2);
            let mut planner = ReachPlanner::new(task.model.clone(), config);
            planner.begin(task.start, task.target);
            let budget = StepBudget {
                max_expansions: 8,
                ..StepBudget::default()
            };
            let what = format!("{name}/{mode:?}");
            let steps = step_until_done(&mut planner, &mut backend, budget, 20_000, &what);
            assert_eq!(planner.status(), &PlanStatus::Found, "{name}/{mode:?}");
            assert!(
                steps >= 2,
                "verdicts were late, so it must take several steps"
            );
            let plan = planner.plan().unwrap().clone();
            assert_plan_valid(
                &format!("{name}/{mode:?} delayed"),
                &task.model,
                &task.scene,
                &task.start,
                &task.target,
                &plan,
                config.max_joint_step,
            );
        }
    }
}

#[test]
fn speculation_starts_narrow_and_widens_so_late_verdicts_cost_fewer_checks_and_no_more_frames() {
    for name in ["cube", "desk"] {
        let task = shared_task(name);
        // The steps taken and the checks spent.
        let run = |config: PlannerConfig| {
            let mut backend = Delayed::new(ExactBackend::new(task.scene.clone()), 2);
            let mut planner = ReachPlanner::new(task.model.clone(), untimed(config));
            planner.begin(task.start, task.target);
            let what = format!("{name} with {config:?}");
            let frames = step_until_done(
                &mut planner,
                &mut backend,
                StepBudget::UNLIMITED,
                20_000,
                &what,
            );
            assert_eq!(planner.status(), &PlanStatus::Found, "{what}");
            assert_task_plan_valid(&what, &task, planner.plan().unwrap(), config.max_joint_step);
            (frames, planner.stats().collision_checks)
        };
        let ramp = PlannerConfig::improved();
        let (frames, checks) = run(ramp);
        let (full_frames, full_checks) = run(ramp.with_speculation(ramp.max_in_flight, 0));
        assert!(
            checks * 3 < full_checks * 2 && frames <= full_frames,
            "{name}: {checks} checks in {frames} frames, against {full_checks} in {full_frames} at full width"
        );
    }
}

#[test]
fn shortcut_attempts_kept_going_together_take_fewer_round_trips_for_the_same_path() {
    for name in ["cube", "desk"] {
        let task = shared_task(name);
        let config = untimed(PlannerConfig::improved().with_smoothing(false));
        let mut planner = ReachPlanner::new(task.model.clone(), config);
        planner.begin(task.start, task.target);
        let mut exact = ExactBackend::new(task.scene.clone());
        let raw = planner.run_to_end(&mut exact).unwrap().waypoints.clone();
        let path: Vec<CoveredPosture> = raw
            .iter()
            .map(|&posture| CoveredPosture {
                posture,
                cover: 0.0,
            })
            .collect();
        let bound = MotionBound::new(&task.model);
        // The shortcut path and the frames it took with verdicts 2–3 frames late.
        let smooth = |window: usize| {
            let mut backend = Delayed::new(ExactBackend::new(task.scene.clone()), 2);
            let mut broker = CheckBroker::new(task.model.clone(), config.safety_margin, 64);
            let mut smoother = Shortcutter::new(path.clone());
            smoother.set_window(window);
            let mut frames = 0;
            loop {
                broker.collect(&mut backend);
                let mut progressed = false;
                match smoother.step(&mut broker, &bound, &backend, &mut progressed) {
                    SmoothStep::Done(out) => {
                        return (out.iter().map(|c| c.posture).collect::<Vec<_>>(), frames);
                    }
                    SmoothStep::Broken(at) => panic!("{name}: a found path broke at {at}"),
                    SmoothStep::Pending => {}
                }
                broker.flush(&mut backend);
                backend.tick();
                frames += 1;
                assert!(frames < 10_000, "{name}: smoothing never finishes");
            }
        };
        let (one, one_frames) = smooth(1);
        let (eight, eight_frames) = smooth(8);
        assert!(one.len() < path.len(), "{name}: no shortcut was taken");
        assert_eq!(one, eight, "{name}: the window changed the path");
        assert!(
            eight_frames * 3 < one_frames * 2,
            "{name}: {eight_frames} frames with 8 attempts at once, {one_frames} one at a time"
        );
    }
}

#[test]
fn step_does_bounded_work_per_call() {
    let task = shared_task("desk");
    let mut backend = ExactBackend::new(task.scene.clone());
    let mut planner = ReachPlanner::new(task.model.clone(), untimed(PlannerConfig::improved()));
    planner.begin(task.start, task.target);
    let budget = StepBudget {
        max_expansions: 1,
        ..StepBudget::default()
    };
    let mut calls = 0;
    let mut last = 0;
    while planner.step(&mut backend, budget) == &PlanStatus::Searching {
        let visited = planner.stats().visited_nodes;
        assert!(
            visited <= last + 1,
            "one expansion per call: {last} -> {visited}"
        );
        last = visited;
        calls += 1;
        assert!(!planner.partial_path().is_empty() || visited == 0);
        assert!(calls < 100_000);
    }
    assert_eq!(planner.status(), &PlanStatus::Found);
    assert!(
        calls >= 3,
        "a desk reach takes several expansions, got {calls}"
    );
}

#[test]
fn a_goal_changed_mid_plan_is_planned_for_from_the_current_posture() {
    let task = shared_task("cube");
    let mut backend = ExactBackend::new(task.scene.clone());
    let config = untimed(PlannerConfig::improved());
    let mut planner = ReachPlanner::new(task.model.clone(), config);
    planner.begin(task.start, task.target);
    // A little search toward the first goal…
    let budget = StepBudget {
        max_expansions: 3,
        ..StepBudget::default()
    };
    planner.step(&mut backend, budget);
    assert_eq!(planner.status(), &PlanStatus::Searching);
    // …then the goal moves: above the cube instead of beyond it.
    let new_target = ReachTarget::point(DVec3::new(0.40, -0.25, 1.45));
    planner.retarget(task.start, new_target);
    let plan = planner
        .run_to_end(&mut backend)
        .expect("retargeted plan")
        .clone();
    assert_plan_valid(
        "cube retarget mid-plan",
        &task.model,
        &task.scene,
        &task.start,
        &new_target,
        &plan,
        config.max_joint_step,
    );
}

#[test]
fn a_goal_changed_mid_motion_continues_from_where_the_arm_is_and_reuses_verdicts() {
    let task = shared_task("cube");
    let mut backend = ExactBackend::new(task.scene.clone());
    let config = untimed(PlannerConfig::improved());
    let mut planner = ReachPlanner::new(task.model.clone(), config);
    planner.begin(task.start, task.target);
    let first = planner
        .run_to_end(&mut backend)
        .expect("first plan")
        .clone();
    // Half-way through the motion the goal moves.
    let duration = first.min_jerk_duration(1.5);
    let current = first.posture_at(0.5 * duration, duration);
    let new_target = ReachTarget::point(DVec3::new(0.30, -0.05, 1.00));
    planner.retarget(current, new_target);
    let second = planner
        .run_to_end(&mut backend)
        .expect("retargeted plan")
        .clone();
    assert_plan_valid(
        "cube retarget mid-motion",
        &task.model,
        &task.scene,
        &current,
        &new_target,
        &second,
        config.max_joint_step,
    );
    // The retargeted query searches as the same query from scratch would, on a grid anchored
    // at the arm's posture, asking the backend for no more checks.
    let retargeted = *planner.stats();
    let mut fresh = ReachPlanner::new(task.model.clone(), config);
    fresh.begin(current, new_target);
    let scratch = fresh.run_to_end(&mut backend).expect("fresh plan").clone();
    assert_eq!(second.waypoints, scratch.waypoints);
    assert_eq!(retargeted.visited_nodes, fresh.stats().visited_nodes);
    assert!(
        retargeted.collision_checks <= fresh.stats().collision_checks,
        "retarget {retargeted:?} vs fresh {:?}",
        fresh.stats()
    );
    // Its verdicts are reused: back to the first goal from the first start, the search is the
    // first query's, and every posture it asks about is answered from the cache.
    planner.retarget(task.start, task.target);
    let again = planner.run_to_end(&mut backend).expect("first plan again");
    assert_eq!(again.waypoints, first.waypoints);
    assert_eq!(planner.stats().collision_checks, 0, "{:?}", planner.stats());
}

#[test]
fn an_obstacle_moved_across_the_remaining_path_is_detected_and_the_path_repaired() {
    for delayed in [false, true] {
        let task = shared_task("desk");
        let config = untimed(PlannerConfig::improved());
        let mut exact = ExactBackend::new(task.scene.clone());
        let mut planner = ReachPlanner::new(task.model.clone(), config);
        planner.begin(task.start, task.target);
        let plan = planner.run_to_end(&mut exact).expect("first plan").clone();
        let n = plan.waypoints.len();
        assert!(n >= 3, "need a path with a remainder");
        // The arm has executed up to waypoint k; a ball drops onto the later path, away from
        // both the arm and the goal.
        let k = n / 4;
        let current = plan.waypoints[k];
        let here = task.model.wrist_position(&current);
        let rest = bevy_reach::planner::Plan {
            waypoints: plan.waypoints[k..].to_vec(),
        };
        let later = rest
            .sample(0.01)
            .into_iter()
            .map(|q| task.model.forward(&q))
            .find(|p| p.wrist.distance(here) > 0.15 && p.wrist.distance(task.target.position) > 0.2)
            .expect("a later stretch away from arm and goal");
        let ball = Obstacle::sphere(0.03)
            .with_name("ball")
            .with_translation(later.wrist.as_vec3());
        assert_eq!(planner.checked_epoch(), Some(exact.epoch()));
        exact.scene_mut().insert(ball);
        // The planner can tell that its plan was checked against an older scene.
        assert_ne!(planner.checked_epoch(), Some(exact.epoch()));
        let moved_scene = exact.scene().clone();
        assert!(
            worst_clearance(&task.model, &moved_scene, &plan) < 0.0,
            "the old remaining path must now collide"
        );
        let still_free = if delayed {
            let mut backend = Delayed::new(exact, 2);
            let free = planner.revalidate(current, k + 1, &mut backend);
            // Until verdicts are in, nothing says the old path is safe.
            assert!(!free);
            assert_eq!(planner.status(), &PlanStatus::Searching);
            let mut steps = 0;
            while planner.step(&mut backend, StepBudget::default()) == &PlanStatus::Searching {
                assert!(planner.plan().is_none(), "no plan while unconfirmed");
                backend.tick();
                steps += 1;
                assert!(steps < 20_000);
            }
            free
        } else {
            let free = planner.revalidate(current, k + 1, &mut exact);
            assert!(planner.plan().is_none(), "a blocked path is withdrawn");
            planner.run_to_end(&mut exact).expect("repaired plan");
            free
        };
        assert!(!still_free);
        assert_eq!(planner.status(), &PlanStatus::Found);
        let repaired = planner.plan().unwrap().clone();
        assert_plan_valid(
            &format!("desk repaired (delayed {delayed})"),
            &task.model,
            &moved_scene,
            &current,
            &task.target,
            &repaired,
            config.max_joint_step,
        );
    }
}

#[test]
fn revalidation_keeps_a_path_the_moved_obstacle_does_not_touch() {
    let task = shared_task("cube");
    let mut backend = ExactBackend::new(task.scene.clone());
    let mut planner = ReachPlanner::new(task.model.clone(), untimed(PlannerConfig::improved()));
    planner.begin(task.start, task.target);
    let plan = planner.run_to_end(&mut backend).expect("plan").clone();
    backend.scene_mut().insert(
        Obstacle::sphere(0.05)
            .with_name("far away")
            .with_translation(bevy::math::Vec3::new(-1.0, 1.0, 0.0)),
    );
    assert!(planner.revalidate(plan.waypoints[0], 1, &mut backend));
    assert_eq!(planner.status(), &PlanStatus::Found);
    assert_eq!(planner.plan(), Some(&plan));
}

#[test]
fn a_shelf_goal_is_reached_with_the_hand_turned_when_verdicts_arrive_late() {
    // Every goal posture with the start's hand collides; the ones with the hand turned are
    // asked for in batches once the natural one is known blocked.
    let task = shelf_task();
    let config = untimed(PlannerConfig::improved());
    let mut backend = Delayed::new(ExactBackend::new(task.scene.clone()), 2);
    let mut planner = ReachPlanner::new(task.model.clone(), config);
    planner.begin(task.start, task.target);
    step_until_done(
        &mut planner,
        &mut backend,
        StepBudget::default(),
        20_000,
        "shelf",
    );
    assert_eq!(planner.status(), &PlanStatus::Found);
    let plan = planner.plan().unwrap().clone();
    assert_task_plan_valid("shelf / late verdicts", &task, &plan, config.max_joint_step);
    assert_ne!(plan.waypoints.last().unwrap().0[4..], task.start.0[4..]);
}

/// Whether `plan` passes through every one of `postures`, in order.
fn passes_through(
    plan: &bevy_reach::planner::Plan,
    postures: &[bevy_reach::arm::ArmPosture],
) -> bool {
    let mut rest = plan.waypoints.iter();
    postures
        .iter()
        .all(|q| rest.any(|w| w.max_abs_diff(q) < 1e-9))
}

#[test]
fn the_smoother_keeps_the_waypoints_an_executing_arm_has_passed_and_heads_for() {
    for name in ["cube", "desk"] {
        let task = shared_task(name);
        let config = untimed(PlannerConfig::improved());
        let budget = StepBudget {
            max_expansions: 1,
            ..StepBudget::default()
        };
        let mut backend = ExactBackend::new(task.scene.clone());
        let mut planner = ReachPlanner::new(task.model.clone(), config);
        planner.begin(task.start, task.target);
        // An arm that has passed the partial path's first three waypoints and heads for the
        // fourth, whatever the search's best path is at the time.
        let mut executed = Vec::new();
        while planner.step(&mut backend, budget) == &PlanStatus::Searching {
            let partial = planner.partial_path();
            if partial.is_empty() {
                continue;
            }
            let passed = &partial[..partial.len().min(3)];
            planner.keep_executed(passed, partial.get(3).copied());
            executed = partial[..partial.len().min(4)].to_vec();
        }
        let kept = planner.plan().expect("a plan").clone();
        assert_task_plan_valid(name, &task, &kept, config.max_joint_step);
        assert!(executed.len() == 4, "{name}: partial path {executed:?}");
        assert!(
            passes_through(&kept, &executed),
            "{name}: the plan leaves out a waypoint the arm has passed or heads for"
        );
        // Smoothed freely, the plan leaves some of them out: the arm would go back.
        planner.begin(task.start, task.target);
        let free = planner.run_to_end(&mut backend).expect("a plan").clone();
        assert!(
            !passes_through(&free, &executed),
            "{name}: the smoother keeps those waypoints anyway"
        );
    }
}
