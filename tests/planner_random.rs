//! The planner on seeded random scenes (random boxes and spheres around the straight wrist
//! path that cover neither start nor goal), with the exact backend as oracle.

mod planner_support;

use bevy_reach::collision::{CollisionBackend, DepthBackend, DepthSettings, ExactBackend};
use bevy_reach::planner::{PlanFailure, PlannerConfig, ReachPlanner};
use planner_support::{assert_plan_valid, random_task};

const SEEDS: u64 = 12;

fn run(config: PlannerConfig, depth: bool) -> (usize, Vec<PlanFailure>) {
    let mut found = 0;
    let mut failures = Vec::new();
    for seed in 0..SEEDS {
        let task = random_task(1000 + seed, 4);
        let mut backend: Box<dyn CollisionBackend> = if depth {
            Box::new(DepthBackend::new(
                task.scene.clone(),
                DepthSettings::default(),
            ))
        } else {
            Box::new(ExactBackend::new(task.scene.clone()))
        };
        let mut planner = ReachPlanner::new(task.model.clone(), config);
        planner.begin(task.start, task.target);
        match planner.run_to_end(backend.as_mut()) {
            Ok(plan) => {
                let plan = plan.clone();
                assert_plan_valid(
                    &format!("{} {:?} depth={depth}", task.name, config.mode),
                    &task.model,
                    &task.scene,
                    &task.start,
                    &task.target,
                    &plan,
                    config.max_joint_step,
                );
                found += 1;
            }
            Err(e) => failures.push(e),
        }
    }
    (found, failures)
}

#[test]
fn improved_paths_on_random_scenes_are_valid_with_the_exact_backend() {
    let (found, failures) = run(PlannerConfig::improved(), false);
    assert!(
        found as u64 * 10 >= SEEDS * 8,
        "only {found}/{SEEDS} found: {failures:?}"
    );
}

#[test]
fn improved_paths_on_random_scenes_are_valid_with_the_depth_backend() {
    let (found, failures) = run(PlannerConfig::improved(), true);
    assert!(
        found as u64 * 10 >= SEEDS * 7,
        "only {found}/{SEEDS} found: {failures:?}"
    );
}

#[test]
fn paper_search_with_motion_checks_gives_valid_paths_on_random_scenes() {
    let config = PlannerConfig::paper()
        .with_motion_checks(true)
        .with_safety_margin(0.005);
    let (found, failures) = run(config, false);
    // The greedy baseline may fail where A* succeeds, but never with an invalid path, and a
    // failure must be a search failure, not a bad query.
    assert!(found > 0, "{failures:?}");
    for f in failures {
        assert!(
            matches!(
                f,
                PlanFailure::NoPath | PlanFailure::NodeBudget | PlanFailure::TimeLimit
            ),
            "{f:?}"
        );
    }
}
