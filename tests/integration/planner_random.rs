//! The planner on seeded random scenes (random boxes and spheres around the straight wrist
//! path that cover neither start nor goal, and boards just beyond a goal that the straight
//! hand would go through), with the exact backend as oracle.

use bevy_reach::collision::ExactBackend;
use bevy_reach::planner::{PlanFailure, PlannerConfig, ReachPlanner};

use crate::planner_support::{
    Task, assert_plan_valid, assert_task_plan_valid, cpu_backend, plan_checked, random_arm_task,
    random_board_task, random_task, untimed, worst_clearance,
};

const SEEDS: u64 = 40;

fn run(config: PlannerConfig, depth: bool) -> (usize, Vec<PlanFailure>) {
    run_tasks(
        config,
        depth,
        (0..SEEDS).map(|seed| random_task(1000 + seed, 4)),
    )
}

/// Plans each task (untimed), checks every plan found with the exact oracle, and returns how
/// many were found and why the others failed.
fn run_tasks(
    config: PlannerConfig,
    depth: bool,
    tasks: impl IntoIterator<Item = Task>,
) -> (usize, Vec<PlanFailure>) {
    let (mut tried, mut found) = (0, 0);
    let mut failures = Vec::new();
    for task in tasks {
        tried += 1;
        let mut backend = cpu_backend(&task.scene, depth);
        let mut planner = ReachPlanner::new(task.model.clone(), untimed(config));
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
    println!(
        "{:?} depth={depth}: {found}/{tried} random scenes planned; failures {failures:?}",
        config.mode
    );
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
fn improved_paths_on_random_arms_are_valid_with_both_cpu_backends() {
    // Arms unlike the shared scenes' (other lengths, thicknesses, shoulders, joint ranges),
    // half of them with the goal's hand orientation given, among rotated boxes, spheres and
    // box meshes: what other scene files may hold. Every path found is valid along the
    // whole motion, and every reach is found. Among these seeds:
    // 5079, where the CPU depth backend passed a hand 6 mm deep in a box (its two views at
    // 45° left the middle of the short, thick hand unseen), and 5100 and 5108, oriented goals
    // that the joint-space search's goal tree found no root for (their feasible swivels lay
    // between the sampled ones). 5093 and 5095 were found only at the bare radius
    // (`PlannerConfig::margin_fallback`); with 0.3 rad joint-space moves 5095's path there
    // took 7,000 samples, more than the search's 2,000, and with 0.8 rad moves it is found.
    const FIRST_SEED: u64 = 5076;
    const ARM_SEEDS: u64 = 36;
    for depth in [false, true] {
        let tasks = (FIRST_SEED..FIRST_SEED + ARM_SEEDS).map(random_arm_task);
        let (found, failures) = run_tasks(PlannerConfig::improved(), depth, tasks);
        assert_eq!(found as u64, ARM_SEEDS, "depth={depth}: {failures:?}");
    }
}

#[test]
fn paper_search_with_motion_checks_gives_valid_paths_on_random_scenes() {
    let config = PlannerConfig::paper()
        .with_postures_per_cell(6)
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

#[test]
fn a_reach_across_the_shoulder_singularity_takes_a_relaxed_step_instead_of_filling_the_workspace() {
    // Seed 1153: the arm starts raised overhead and the goal's posture lies across abduction
    // π/2, where a 5 cm wrist step turns shoulder flexion or rotation by more than 0.6 rad.
    let task = random_task(1153, 4);
    let plan = |config: PlannerConfig| {
        plan_checked(&task, config, &mut ExactBackend::new(task.scene.clone())).visited_nodes
    };
    // The workspace search alone: the joint-space search, which would join it after 300
    // cells, is not what is measured here.
    let alone = PlannerConfig::improved().with_joint_space_samples(0);
    let relaxed = plan(alone);
    let strict = plan(alone.with_relaxed_joint_step(0.0));
    assert!(
        relaxed * 20 < strict,
        "{relaxed} cells with the relaxed step, {strict} without"
    );
}

/// Over 80 seeded boards just beyond the goal: how many tasks are solved, how many of those
/// with the hand turned, how many of those gave up a goal hand after its share of the node
/// budget first, and how many the joint-space search solved (beside the workspace search
/// after 300 cells, or after it); every found path is checked by the oracle.
fn random_boards() -> (usize, usize, usize, usize) {
    let config = PlannerConfig::improved();
    let (mut found, mut turned, mut hands_given_up, mut fell_back) = (0, 0, 0, 0);
    for seed in 0..80 {
        let task = random_board_task(2000 + seed);
        let mut backend = ExactBackend::new(task.scene.clone());
        let mut planner = ReachPlanner::new(task.model.clone(), untimed(config));
        planner.begin(task.start, task.target);
        if let Ok(plan) = planner.run_to_end(&mut backend) {
            let plan = plan.clone();
            assert_task_plan_valid(&task.name, &task, &plan, config.max_joint_step);
            found += 1;
            turned += usize::from(plan.waypoints.last().unwrap().0[4..] != task.start.0[4..]);
            let stats = planner.stats();
            if stats.joint_space_path {
                fell_back += 1;
            } else {
                hands_given_up += usize::from(stats.visited_nodes > config.node_budget / 10);
            }
        }
    }
    (found, turned, hands_given_up, fell_back)
}

#[test]
fn goals_just_before_random_boards_are_reached_with_the_hand_turned_and_rarely_a_hand_given_up() {
    // 79 found (the 80th goal is inside an obstacle), 65 with the hand turned. The 7 that
    // needed more than 300 cells were solved by the joint-space search that then joins the
    // workspace search (3 of them the workspace search alone reports as having no path,
    // after about 7,600 cells); none of the others gave up a goal hand first. With the goal
    // hands tried one by one, the least turned first (before the tiers, and without the
    // joint-space search), 10 of 76 gave up a hand.
    let (found, turned, given_up, fell_back) = random_boards();
    assert!(found >= 78, "{found} of 80 found");
    assert!(
        fell_back <= 10,
        "{fell_back} of {found} were solved by the joint-space search"
    );
    assert!(turned >= found / 2, "{turned} of {found} turned the hand");
    assert!(
        given_up <= 6,
        "{given_up} of {found} gave a goal hand up first"
    );
}

#[test]
fn improved_motions_keep_nearly_the_safety_margin_not_only_clear_of_obstacles() {
    // Between its samples a motion check proves only the real radius free, and a looser
    // proof would still give collision-free paths; yet the margin is what an application
    // asks for, and sampling as dense as the covers need keeps 96 % of it or more on 480
    // random tasks (9.64 mm of 1 cm at the least). These seeds hold the tasks whose paths
    // came within 5.5–8.8 mm when the swept hulls were tried at the real radius.
    let config = PlannerConfig::improved();
    let tasks = (1150..1360)
        .map(|seed| random_task(seed, 4))
        .chain((2000..2080).map(random_board_task));
    let mut found = 0;
    for task in tasks {
        let mut backend = ExactBackend::new(task.scene.clone());
        let mut planner = ReachPlanner::new(task.model.clone(), untimed(config));
        planner.begin(task.start, task.target);
        let Ok(plan) = planner.run_to_end(&mut backend).cloned() else {
            continue;
        };
        found += 1;
        // A reach with no path keeping the margin is planned without it, and says so.
        if planner.stats().margin_relaxed {
            continue;
        }
        let worst = worst_clearance(&task.model, &task.scene, &plan);
        assert!(
            f64::from(worst) >= 0.9 * config.safety_margin,
            "{}: the motion comes within {:.2} mm of an obstacle",
            task.name,
            worst * 1000.0
        );
    }
    assert!(found >= 280, "only {found} of 290 planned");
}
