//! Every way a query can fail ends in `PlanStatus::Failed` with its reason, never a panic.

use std::time::Duration;

use bevy::math::{DQuat, DVec3, Vec3};
use bevy_reach::arm::{ArmPosture, IkError};
use bevy_reach::collision::{ExactBackend, Obstacle};
use bevy_reach::planner::{
    PlanFailure, PlanStatus, PlannerConfig, ReachPlanner, ReachTarget, StepBudget,
};

use crate::planner_support::shared_task;

fn failure_of(
    planner: &mut ReachPlanner,
    backend: &mut ExactBackend,
    start: ArmPosture,
    target: ReachTarget,
) -> PlanFailure {
    planner.begin(start, target);
    match planner.run_to_end(backend) {
        Ok(_) => panic!("planning unexpectedly succeeded"),
        Err(e) => {
            // (Compared by variant: a failure may carry a NaN, which equals nothing.)
            let PlanStatus::Failed(status) = planner.status() else {
                panic!("status is not a failure: {:?}", planner.status());
            };
            assert_eq!(std::mem::discriminant(status), std::mem::discriminant(&e));
            assert!(planner.plan().is_none());
            e
        }
    }
}

#[test]
fn nan_and_infinite_goals_fail_as_non_finite() {
    let task = shared_task("cube");
    let mut backend = ExactBackend::new(task.scene.clone());
    for config in [PlannerConfig::improved(), PlannerConfig::paper()] {
        let mut planner = ReachPlanner::new(task.model.clone(), config);
        for goal in [
            DVec3::new(f64::NAN, 0.0, 1.2),
            DVec3::new(0.3, f64::INFINITY, 1.2),
        ] {
            let f = failure_of(
                &mut planner,
                &mut backend,
                task.start,
                ReachTarget::point(goal),
            );
            assert_eq!(f, PlanFailure::NonFiniteGoal);
        }
        let mut target = task.target;
        target.tolerance = f64::NAN;
        let f = failure_of(&mut planner, &mut backend, task.start, target);
        assert_eq!(f, PlanFailure::NonFiniteGoal);
        let mut target = task.target;
        target.orientation = Some(DQuat::from_xyzw(f64::NAN, 0.0, 0.0, 1.0));
        let f = failure_of(&mut planner, &mut backend, task.start, target);
        assert_eq!(f, PlanFailure::NonFiniteGoal);
    }
}

#[test]
fn a_goal_beyond_the_arms_reach_fails_as_unreachable() {
    let task = shared_task("cube");
    let mut backend = ExactBackend::new(task.scene.clone());
    let far = task.model.shoulder + DVec3::new(1.5, 0.0, 0.0);
    for config in [PlannerConfig::improved(), PlannerConfig::paper()] {
        let mut planner = ReachPlanner::new(task.model.clone(), config);
        let f = failure_of(
            &mut planner,
            &mut backend,
            task.start,
            ReachTarget::point(far),
        );
        assert!(
            matches!(f, PlanFailure::Unreachable(IkError::TooFar { .. })),
            "{f:?}"
        );
    }
}

#[test]
fn a_goal_inside_an_obstacle_fails_as_goal_in_collision() {
    let task = shared_task("cube");
    let mut backend = ExactBackend::new(task.scene.clone());
    // The cube's centre is reachable by the wrist, but every posture there is inside the cube.
    let inside = DVec3::new(0.42, -0.2, 1.22);
    for config in [PlannerConfig::improved(), PlannerConfig::paper()] {
        let mut planner = ReachPlanner::new(task.model.clone(), config);
        let f = failure_of(
            &mut planner,
            &mut backend,
            task.start,
            ReachTarget::point(inside),
        );
        assert_eq!(f, PlanFailure::GoalInCollision);
        if config.wrist_culling {
            // The goal's wrist ball already overlaps the cube: no goal posture is checked,
            // only the start (at the real and the inflated radius).
            assert!(
                planner.stats().collision_checks <= 2,
                "{:?}",
                planner.stats()
            );
        }
    }
}

#[test]
fn a_start_in_collision_fails_as_such() {
    let task = shared_task("cube");
    let mut scene = task.scene.clone();
    let elbow = task.model.forward(&task.start).elbow;
    scene.insert(
        Obstacle::sphere(0.05)
            .with_name("on the elbow")
            .with_translation(elbow.as_vec3()),
    );
    let mut backend = ExactBackend::new(scene);
    let mut planner = ReachPlanner::new(task.model.clone(), PlannerConfig::improved());
    let f = failure_of(&mut planner, &mut backend, task.start, task.target);
    assert_eq!(f, PlanFailure::StartInCollision);
}

#[test]
fn invalid_models_and_starts_fail_with_their_reason() {
    let task = shared_task("cube");
    let mut backend = ExactBackend::new(task.scene.clone());
    let bad = task.model.clone().with_lengths(0.3, f64::NAN, 0.19);
    let mut planner = ReachPlanner::new(bad, PlannerConfig::improved());
    let f = failure_of(&mut planner, &mut backend, task.start, task.target);
    assert!(matches!(f, PlanFailure::InvalidModel(_)), "{f:?}");

    let mut planner = ReachPlanner::new(task.model.clone(), PlannerConfig::improved());
    let mut start = task.start;
    start.0[3] = -1.0; // elbow hyper-extended
    let f = failure_of(&mut planner, &mut backend, start, task.target);
    assert_eq!(f, PlanFailure::InvalidStart);
    start.0[3] = f64::NAN;
    let f = failure_of(&mut planner, &mut backend, start, task.target);
    assert_eq!(f, PlanFailure::InvalidStart);
}

#[test]
fn an_enclosed_goal_runs_out_of_budget_or_time_with_statistics() {
    let task = shared_task("cube");
    // A hollow shell of boxes around the goal: the goal posture is free but no path gets in.
    let mut scene = task.scene.clone();
    let g = task.target.position.as_vec3();
    let (half, wall) = (0.14_f32, 0.01_f32);
    for axis in 0..3 {
        for sign in [-1.0_f32, 1.0] {
            let mut offset = Vec3::ZERO;
            offset[axis] = sign * half;
            let mut extents = Vec3::splat(half + wall);
            extents[axis] = wall;
            scene.insert(
                Obstacle::cuboid(extents)
                    .with_name(format!("wall{axis}{sign}"))
                    .with_translation(g + offset),
            );
        }
    }
    let mut backend = ExactBackend::new(scene);
    let config = PlannerConfig::improved().with_node_budget(150);
    let mut planner = ReachPlanner::new(task.model.clone(), config);
    planner.begin(task.start, task.target);
    let f = planner.run_to_end(&mut backend).err();
    // Either the goal's postures all touch the shell (the forearm must pass through it), or
    // the search gives up.
    assert!(
        matches!(
            f,
            Some(PlanFailure::NodeBudget | PlanFailure::GoalInCollision | PlanFailure::NoPath)
        ),
        "{f:?}"
    );
    if f == Some(PlanFailure::NodeBudget) {
        assert!(planner.stats().visited_nodes >= 150);
        assert!(planner.stats().collision_checks > 0);
    }

    let config = PlannerConfig::improved().with_time_limit(Duration::ZERO);
    let mut planner = ReachPlanner::new(task.model.clone(), config);
    let mut backend = ExactBackend::new(task.scene.clone());
    planner.begin(task.start, task.target);
    let status = planner.step(&mut backend, StepBudget::default()).clone();
    assert_eq!(status, PlanStatus::Failed(PlanFailure::TimeLimit));
    assert!(planner.stats().elapsed > Duration::ZERO);
}

#[test]
fn unusable_settings_degrade_to_defaults_instead_of_panicking() {
    let task = shared_task("cube");
    let mut backend = ExactBackend::new(task.scene.clone());
    let config = PlannerConfig::improved()
        .with_step_size(f64::NAN)
        .with_safety_margin(-1.0)
        .with_heuristic_weight(f64::INFINITY)
        .with_postures_per_cell(0)
        .with_max_in_flight(0);
    let mut planner = ReachPlanner::new(task.model.clone(), config);
    planner.begin(task.start, task.target);
    assert!(planner.run_to_end(&mut backend).is_ok());
}

#[test]
fn an_arm_far_larger_than_its_scene_ends_its_query_without_exhausting_memory() {
    // A scene file's 10⁹ m hand: proving one of its motions free would take billions of
    // samples (10 GB asked for at once before motion checks were capped), so every such
    // motion is filed blocked and the query ends with a reason.
    let task = shared_task("cube");
    let mut model = task.model.clone();
    model.hand = 1e9;
    let mut backend = ExactBackend::new(task.scene.clone());
    let mut planner = ReachPlanner::new(model, PlannerConfig::improved());
    let f = failure_of(&mut planner, &mut backend, task.start, task.target);
    assert!(
        matches!(f, PlanFailure::NoPath | PlanFailure::GoalInCollision),
        "{f}"
    );
}
