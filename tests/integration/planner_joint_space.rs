//! The joint-space fallback (`PlannerConfig::joint_space_samples`): reaches that the
//! workspace search reports as having no path, found by RRT-Connect over the joints, with the
//! exact backend as oracle; and a reach with truly no way there still failing with its reason.

use std::f64::consts::TAU;

use bevy::math::DVec3;
use bevy_reach::arm::{ArmPosture, ReachIk};
use bevy_reach::collision::ExactBackend;
use bevy_reach::planner::{PlanFailure, PlanStatus, PlannerConfig, ReachPlanner, StepBudget};

use crate::planner_support::{
    Delayed, Task, assert_task_plan_valid, asset_task, boards_task, cpu_backend,
    overhead_board_task, plan_checked, random_board_task, step_until_done, untimed,
};

/// Seeded boards before a goal where the workspace search tries every cell it can reach
/// (about 7,600) and finds no path, though the joints have one.
const SEARCH_FINDS_NO_PATH: [u64; 3] = [2047, 2060, 2073];

#[test]
fn reaches_the_workspace_search_finds_no_path_to_are_found_in_joint_space() {
    for seed in SEARCH_FINDS_NO_PATH {
        let task = random_board_task(seed);
        let config = untimed(PlannerConfig::improved());

        let mut backend = ExactBackend::new(task.scene.clone());
        let mut off = ReachPlanner::new(task.model.clone(), config.with_joint_space_samples(0));
        off.begin(task.start, task.target);
        assert_eq!(
            off.run_to_end(&mut backend).err(),
            Some(PlanFailure::NoPath),
            "{}: the workspace search alone",
            task.name
        );

        let stats = plan_checked(&task, config, &mut ExactBackend::new(task.scene.clone()));
        assert!(stats.joint_space_path, "{}: {stats:?}", task.name);
        assert!(
            stats.joint_space_samples > 0 && stats.joint_space_samples < 200,
            "{}: {} samples",
            task.name,
            stats.joint_space_samples
        );
    }
}

#[test]
fn an_oriented_goal_feasible_over_a_narrow_swivel_range_is_reached_in_joint_space() {
    // The goal fixes the hand's orientation, which the wrist's limits admit over 30° of
    // swivel: the twelve swivels the goal tree's roots were made at leave gaps of an eighth
    // of a turn, and here all fell outside it, so the tree had no root and the reach failed
    // although it has a path.
    let task = asset_task("varied_arms/oriented_goal_narrow_swivel");
    let ik = ReachIk::new(&task.model, &task.target.ik_goal()).expect("the goal is in reach");
    let feasible = ik.feasible_intervals();
    let widest = feasible.iter().map(|iv| iv.width()).fold(0.0, f64::max);
    assert!(widest > 0.0 && widest < TAU / 8.0, "{feasible:?}");

    let config = untimed(PlannerConfig::improved());
    let mut alone = ReachPlanner::new(task.model.clone(), config.with_joint_space_samples(0));
    alone.begin(task.start, task.target);
    assert_eq!(
        alone
            .run_to_end(&mut ExactBackend::new(task.scene.clone()))
            .err(),
        Some(PlanFailure::NoPath),
        "the workspace search alone"
    );
    for depth in [false, true] {
        let stats = plan_checked(&task, config, &mut *cpu_backend(&task.scene, depth));
        assert!(stats.joint_space_path, "depth {depth}: {stats:?}");
    }
}

#[test]
fn the_joint_space_fallback_waits_on_late_verdicts_without_blocking() {
    let task = random_board_task(SEARCH_FINDS_NO_PATH[0]);
    let config = untimed(PlannerConfig::improved());
    let mut backend = Delayed::new(ExactBackend::new(task.scene.clone()), 2);
    let mut planner = ReachPlanner::new(task.model.clone(), config);
    planner.begin(task.start, task.target);
    let budget = StepBudget {
        max_expansions: 64,
        ..StepBudget::default()
    };
    step_until_done(&mut planner, &mut backend, budget, 200_000, &task.name);
    assert_eq!(planner.status(), &PlanStatus::Found);
    assert!(planner.stats().joint_space_samples > 0);
    let plan = planner.plan().unwrap().clone();
    assert_task_plan_valid(&task.name, &task, &plan, config.max_joint_step);
}

/// A square tube around the hanging arm, closed below and open 15 cm under the shoulder:
/// the goal before the chest is free with the arm raised, but the upper arm cannot tilt out
/// of the tube without going through its walls.
fn arm_in_a_tube_task() -> Task {
    let (x, y) = (0.0_f32, -0.2_f32);
    let (inner, wall, bottom, top) = (0.085_f32, 0.005_f32, 0.2_f32, 0.9_f32);
    let (mid, half) = ((bottom + top) / 2.0, (top - bottom) / 2.0);
    let side = inner + 2.0 * wall;
    let boards = [
        ("front", [x + inner + wall, y, mid], [wall, side, half]),
        ("back", [x - inner - wall, y, mid], [wall, side, half]),
        ("outer", [x, y - inner - wall, mid], [side, wall, half]),
        ("inner", [x, y + inner + wall, mid], [side, wall, half]),
        ("bottom", [x, y, bottom - wall], [side, side, wall]),
    ];
    let mut task = boards_task("tube", &boards, DVec3::new(0.45, -0.2, 1.05));
    task.start = ArmPosture::ZERO;
    task
}

#[test]
fn an_arm_walled_into_a_tube_still_fails_with_no_path_after_the_joint_space_fallback() {
    let task = arm_in_a_tube_task();
    let samples = 300;
    let config = untimed(PlannerConfig::improved()).with_joint_space_samples(samples);
    let mut backend = ExactBackend::new(task.scene.clone());
    let mut planner = ReachPlanner::new(task.model.clone(), config);
    planner.begin(task.start, task.target);
    assert_eq!(
        planner.run_to_end(&mut backend).err(),
        Some(PlanFailure::NoPath)
    );
    let stats = planner.stats();
    assert!(stats.visited_nodes > 0, "the workspace search ran first");
    // Both attempts, keeping the margin and at the bare radius, drew all their samples.
    assert!(stats.margin_relaxed);
    assert_eq!(stats.joint_space_samples, 2 * samples);
}

#[test]
fn a_reach_the_workspace_search_needs_a_thousand_cells_for_is_found_by_the_joint_space_search_beside_it()
 {
    // Under the overhead board the workspace search alone reaches the goal after 1,100 cells;
    // the joint-space search, which joins it after 300, finds a path 77 cells later.
    let task = overhead_board_task();
    let run = |config: PlannerConfig| {
        plan_checked(&task, config, &mut ExactBackend::new(task.scene.clone()))
    };
    let alone = run(PlannerConfig::improved().with_joint_space_samples(0));
    let beside = run(PlannerConfig::improved());
    assert!(
        !alone.joint_space_path && alone.visited_nodes > 1_000,
        "{alone:?}"
    );
    assert!(beside.joint_space_path, "{beside:?}");
    assert!(
        beside.visited_nodes < 500 && beside.collision_checks * 2 < alone.collision_checks,
        "{beside:?} against {alone:?}"
    );
}

#[test]
fn late_verdicts_keep_several_joint_space_moves_in_flight() {
    // One move at a time, each of the 600 samples below waits at least one round trip of 2–3
    // frames for its verdicts (3,092 frames in all, measured); moves grown side by side, in
    // lanes as wide as the search's speculation, take 108.
    let task = arm_in_a_tube_task();
    let samples = 300;
    let config = untimed(PlannerConfig::improved()).with_joint_space_samples(samples);
    let mut backend = Delayed::new(ExactBackend::new(task.scene.clone()), 2);
    let mut planner = ReachPlanner::new(task.model.clone(), config);
    planner.begin(task.start, task.target);
    let frames = step_until_done(
        &mut planner,
        &mut backend,
        StepBudget::default(),
        100_000,
        &task.name,
    );
    assert_eq!(planner.status(), &PlanStatus::Failed(PlanFailure::NoPath));
    let drawn = planner.stats().joint_space_samples;
    assert_eq!(drawn, 2 * samples, "both attempts drew all their samples");
    assert!(
        2 * frames < drawn,
        "{frames} frames for {drawn} samples: the moves waited one after another"
    );
}
