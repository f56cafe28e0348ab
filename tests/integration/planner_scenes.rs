//! The planner on the shared scenes, in both modes and with both CPU backends, checked by the
//! exact-backend oracle along the whole executed motion.

use std::time::Duration;

use bevy::math::Vec3;
use bevy_reach::arm::{IkGoal, ReachIk};
use bevy_reach::collision::{
    ArmCapsules, CheckId, CheckStats, CollisionBackend, CollisionScene, CollisionVerdict,
    DepthBackend, DepthSettings, ExactBackend, KindFilter, Obstacle,
};
use bevy_reach::planner::grid::WorkspaceGrid;
use bevy_reach::planner::motion::CheckBroker;
use bevy_reach::planner::search::SearchContext;
use bevy_reach::planner::{
    PlanFailure, PlanStatus, PlannerConfig, PlannerMode, ReachPlanner, StepBudget,
};

use crate::planner_support::{
    Delayed, Task, assert_task_plan_valid, asset_task, clearance, cpu_backend, overhead_board_task,
    plan_checked, plan_found, random_arm_task, shared_task, shelf_task, step_until_done, untimed,
    worst_clearance,
};

/// [`plan_checked`] where the search must have worked: cells visited, checks made.
fn plan_with(task: &Task, config: PlannerConfig, backend: &mut dyn CollisionBackend) {
    let what = format!("{} / {:?} / {}", task.name, config.mode, backend.name());
    let stats = plan_checked(task, config, backend);
    assert!(
        stats.visited_nodes > 0 && stats.solution_nodes >= 2,
        "{what}: {stats:?}"
    );
    assert!(
        stats.collision_checks > 0 && stats.ik_solves > 0,
        "{what}: {stats:?}"
    );
}

/// The paper's search with two improvements switched on: several postures per cell and
/// motion checks. The same greedy walk, but every executed motion is proven free.
fn paper_with_motion_checks() -> PlannerConfig {
    PlannerConfig::paper()
        .with_postures_per_cell(6)
        .with_motion_checks(true)
        .with_safety_margin(0.005)
}

#[test]
fn improved_planner_finds_valid_paths_on_shared_scenes_with_the_exact_backend() {
    for name in ["cube", "desk"] {
        let task = shared_task(name);
        let mut backend = ExactBackend::new(task.scene.clone());
        plan_with(&task, PlannerConfig::improved(), &mut backend);
    }
}

#[test]
fn arms_unlike_the_shared_scenes_plan_valid_paths_with_both_cpu_backends() {
    // Generated scene files with other link lengths, radii and shoulders: a hand short and
    // thick enough that depth views at 45° left part of it unseen, and an oriented goal
    // that only the joint-space search reaches.
    for name in [
        "varied_arms/short_thick_hand",
        "varied_arms/oriented_goal_narrow_swivel",
    ] {
        let task = asset_task(name);
        for depth in [false, true] {
            plan_checked(
                &task,
                untimed(PlannerConfig::improved()),
                &mut *cpu_backend(&task.scene, depth),
            );
        }
    }
}

#[test]
fn improved_planner_finds_valid_paths_on_shared_scenes_with_the_depth_backend() {
    for name in ["cube", "desk"] {
        let task = shared_task(name);
        let mut backend = DepthBackend::new(task.scene.clone(), DepthSettings::default());
        plan_with(&task, PlannerConfig::improved(), &mut backend);
    }
}

#[test]
fn paper_search_with_motion_checks_finds_valid_paths_with_both_backends() {
    for name in ["cube", "desk"] {
        let task = shared_task(name);
        let mut exact = ExactBackend::new(task.scene.clone());
        plan_with(&task, paper_with_motion_checks(), &mut exact);
        let mut depth = DepthBackend::new(task.scene.clone(), DepthSettings::default());
        plan_with(&task, paper_with_motion_checks(), &mut depth);
    }
}

#[test]
fn pure_paper_baseline_reaches_the_goal_through_collision_free_nodes() {
    for name in ["cube", "desk"] {
        let task = shared_task(name);
        let config = untimed(PlannerConfig::paper());
        assert_eq!(config.mode, PlannerMode::Paper);
        let mut backend = ExactBackend::new(task.scene.clone());
        let mut planner = ReachPlanner::new(task.model.clone(), config);
        planner.begin(task.start, task.target);
        let plan = match planner.run_to_end(&mut backend) {
            Ok(plan) => plan.clone(),
            // One IK posture per cell cannot get the hand past the thermos on the desk at this
            // step: the baseline's known weakness (several postures per cell fix it, above).
            Err(PlanFailure::NoPath | PlanFailure::NodeBudget) if name == "desk" => continue,
            Err(e) => panic!("{name}: paper baseline failed: {e}"),
        };
        let oracle = ExactBackend::new(task.scene.clone());
        for w in &plan.waypoints {
            let c = crate::planner_support::clearance(&oracle, &task.model, w);
            assert!(c >= 0.0, "{name}: a paper node collides ({c})");
        }
        let end = task.model.wrist_position(plan.waypoints.last().unwrap());
        assert!(end.distance(task.target.position) <= task.target.tolerance);
        // The paper's step 4 walks face neighbours only: solution nodes ≤ visited + start.
        let s = planner.stats();
        assert!(s.solution_nodes <= s.visited_nodes + 2, "{s:?}");
    }
}

#[test]
fn smoothing_makes_the_improved_wrist_path_no_longer_than_the_raw_search_path() {
    for name in ["cube", "desk"] {
        let task = shared_task(name);
        let mut lengths = Vec::new();
        for smoothing in [false, true] {
            let mut backend = ExactBackend::new(task.scene.clone());
            // Lazy edges need smoothing (it certifies their path), which would change the
            // search itself: off in both, so only the smoothing differs.
            let config = untimed(
                PlannerConfig::improved()
                    .with_lazy_edges(false)
                    .with_smoothing(smoothing),
            );
            let mut planner = ReachPlanner::new(task.model.clone(), config);
            planner.begin(task.start, task.target);
            let plan = planner.run_to_end(&mut backend).expect("plan").clone();
            lengths.push(plan.wrist_length(&task.model));
        }
        assert!(
            lengths[1] <= lengths[0] + 1e-9,
            "{name}: smoothed {} > raw {}",
            lengths[1],
            lengths[0]
        );
    }
}

#[test]
fn the_search_figures_count_up_to_the_path_the_smoother_is_given() {
    for name in ["cube", "desk"] {
        let task = shared_task(name);
        let mut planner = ReachPlanner::new(task.model.clone(), PlannerConfig::improved());
        planner.begin(task.start, task.target);
        assert_eq!(planner.stats().search_elapsed, None, "{name}: no step yet");
        let run = |smoothing| {
            let config = PlannerConfig::improved().with_smoothing(smoothing);
            plan_found(&task, config, &mut ExactBackend::new(task.scene.clone())).1
        };
        let (raw, smoothed) = (run(false), run(true));
        for s in [raw, smoothed] {
            let search = s.search_elapsed.expect("a path was handed over");
            assert!(
                search > Duration::ZERO && search <= s.elapsed,
                "{name}: {s:?}"
            );
        }
        // Without smoothing the search's figures are the query's; with it they stop where
        // the smoother starts, at the same search's checks.
        assert_eq!(raw.search_checks, raw.collision_checks, "{name}: {raw:?}");
        assert_eq!(smoothed.search_checks, raw.collision_checks, "{name}");
        assert!(
            smoothed.search_checks < smoothed.collision_checks,
            "{name}: {smoothed:?}"
        );
        // A lazy search hands its path to the smoother unproven: that is where it ends too.
        let config = PlannerConfig::improved().with_lazy_edges(true);
        let lazy = plan_found(&task, config, &mut ExactBackend::new(task.scene.clone())).1;
        assert!(lazy.search_elapsed.is_some(), "{name}: {lazy:?}");
        assert!(
            lazy.search_checks < lazy.collision_checks,
            "{name}: {lazy:?}"
        );
    }
}

#[test]
fn min_jerk_timing_follows_the_planned_path_from_rest_to_rest() {
    let task = shared_task("cube");
    let mut backend = ExactBackend::new(task.scene.clone());
    let mut planner = ReachPlanner::new(task.model.clone(), untimed(PlannerConfig::improved()));
    planner.begin(task.start, task.target);
    let plan = planner.run_to_end(&mut backend).expect("plan").clone();
    let duration = plan.min_jerk_duration(2.0);
    assert!(duration > 0.0);
    let first = plan.posture_at(0.0, duration);
    let last = plan.posture_at(duration, duration);
    assert!(first.max_abs_diff(&plan.waypoints[0]) < 1e-12);
    assert!(last.max_abs_diff(plan.waypoints.last().unwrap()) < 1e-12);
    // No joint exceeds the requested peak speed, and the motion starts at rest.
    let dt = duration / 2000.0;
    let mut prev = first;
    for i in 1..=2000 {
        let q = plan.posture_at(i as f64 * dt, duration);
        assert!(
            q.max_abs_diff(&prev) / dt <= 2.0 * 1.001,
            "speed limit broken at {i}"
        );
        prev = q;
    }
    let early = plan.posture_at(dt, duration);
    assert!(early.max_abs_diff(&first) / dt < 0.01);
}

#[test]
fn fail_fast_motion_checks_find_the_same_path_with_no_more_checks() {
    for name in ["cube", "desk"] {
        let task = shared_task(name);
        let run = |config| {
            let (plan, stats) =
                plan_found(&task, config, &mut ExactBackend::new(task.scene.clone()));
            (plan, stats.collision_checks)
        };
        let (batched, batched_checks) = run(PlannerConfig::improved().with_fail_fast(false));
        let (fast, fast_checks) = run(PlannerConfig::improved().with_fail_fast(true));
        // The same verdicts decide every motion, so the search takes the same path; a blocked
        // motion only stops sooner.
        assert_eq!(fast.waypoints, batched.waypoints, "{name}");
        assert!(
            fast_checks <= batched_checks,
            "{name}: {fast_checks} > {batched_checks}"
        );
    }
}

#[test]
fn wrist_culling_finds_the_same_path_with_fewer_ik_solves_and_checks() {
    for name in ["cube", "desk"] {
        let task = shared_task(name);
        let run = |config| plan_found(&task, config, &mut ExactBackend::new(task.scene.clone()));
        let (plain, plain_stats) = run(PlannerConfig::improved().with_wrist_culling(false));
        let (culled, culled_stats) = run(PlannerConfig::improved().with_wrist_culling(true));
        // A culled cell is one whose every posture the exact backend would have found blocked,
        // so the search takes the same path without solving or checking those postures.
        assert_eq!(culled.waypoints, plain.waypoints, "{name}");
        assert!(
            culled_stats.ik_solves < plain_stats.ik_solves
                && culled_stats.collision_checks < plain_stats.collision_checks,
            "{name}: {culled_stats:?} vs {plain_stats:?}"
        );
    }
}

#[test]
fn posture_culling_finds_the_same_path_with_fewer_checks() {
    for name in ["cube", "desk"] {
        let task = shared_task(name);
        let run = |config| plan_found(&task, config, &mut ExactBackend::new(task.scene.clone()));
        let (plain, plain_stats) = run(PlannerConfig::improved().with_posture_culling(false));
        let (culled, culled_stats) = run(PlannerConfig::improved().with_posture_culling(true));
        // A culled posture is one the exact backend would have found blocked: same search,
        // without submitting those postures.
        assert_eq!(culled.waypoints, plain.waypoints, "{name}");
        assert_eq!(
            culled_stats.visited_nodes, plain_stats.visited_nodes,
            "{name}"
        );
        assert!(
            culled_stats.collision_checks < plain_stats.collision_checks,
            "{name}: {culled_stats:?} vs {plain_stats:?}"
        );
    }
}

#[test]
fn hull_checks_find_the_same_path_with_fewer_checks_on_both_cpu_backends() {
    for name in ["cube", "desk"] {
        let task = shared_task(name);
        for depth in [false, true] {
            let run = |config: PlannerConfig| {
                let found = plan_found(&task, config, cpu_backend(&task.scene, depth).as_mut());
                assert_task_plan_valid(name, &task, &found.0, config.max_joint_step);
                found
            };
            let (sampled, sampled_stats) = run(PlannerConfig::improved().with_hull_checks(false));
            let (hulled, hulled_stats) = run(PlannerConfig::improved().with_hull_checks(true));
            // A hull is grown by the margin, so what it proves no sample would have found
            // blocked by the links it tested: here the same search, with fewer samples.
            let what = format!("{name}, depth backend: {depth}");
            assert_eq!(hulled.waypoints, sampled.waypoints, "{what}");
            assert_eq!(
                hulled_stats.visited_nodes, sampled_stats.visited_nodes,
                "{what}"
            );
            assert!(
                hulled_stats.collision_checks * 10 < sampled_stats.collision_checks * 9,
                "{what}: {hulled_stats:?} vs {sampled_stats:?}"
            );
        }
    }
}

#[test]
fn the_sight_penalty_leaves_the_desks_pocket_sooner_for_the_same_path() {
    let task = shared_task("desk");
    let run = |config: PlannerConfig| {
        let mut backend = ExactBackend::new(task.scene.clone());
        plan_checked(&task, config, &mut backend)
    };
    let blind = run(PlannerConfig::improved().with_sight_penalty(0.0));
    let sighted = run(PlannerConfig::improved());
    // The cells under the desk top cannot see the goal above it: penalised, they are left for
    // the cells in front of its edge before the pocket is filled.
    assert!(
        sighted.visited_nodes * 5 < blind.visited_nodes * 4
            && sighted.collision_checks * 10 < blind.collision_checks * 9
            && sighted.ik_solves < blind.ik_solves,
        "{sighted:?} vs {blind:?}"
    );
    // An unusable penalty is turned off, not obeyed.
    for bad in [f64::NAN, -1.0, f64::INFINITY] {
        let stats = run(PlannerConfig::improved().with_sight_penalty(bad));
        assert_eq!(stats.visited_nodes, blind.visited_nodes, "{bad}");
    }
}

#[test]
fn relaxation_shortens_the_shared_wrist_paths_after_the_same_search() {
    // The cube's search path goes round the cube's far side (0.687 m with the shortcuts
    // alone, VAMP's 0.68 m); relaxing its corners takes it to 0.663 m, and the desk's from
    // 0.761 m to 0.745 m, with both CPU backends.
    for name in ["cube", "desk"] {
        let task = shared_task(name);
        for depth in [false, true] {
            let run = |passes: usize| {
                let config = PlannerConfig::improved().with_relaxation_passes(passes);
                let (plan, stats) =
                    plan_found(&task, config, cpu_backend(&task.scene, depth).as_mut());
                assert_task_plan_valid(name, &task, &plan, config.max_joint_step);
                (plan.wrist_length(&task.model), stats)
            };
            let (shortcut, plain) = run(0);
            let (relaxed, stats) = run(1);
            let what = format!("{name}, depth {depth}: {relaxed} m vs {shortcut} m");
            assert_eq!(stats.search_checks, plain.search_checks, "{what}");
            assert_eq!(stats.solution_nodes, plain.solution_nodes, "{what}");
            assert!(relaxed < shortcut * 0.985, "{what}");
        }
    }
}

#[test]
fn shortcut_culling_drops_the_cubes_blocked_shortcuts_without_checks_for_the_same_path() {
    // Round the cube, two shortcuts over three or more waypoints run the wrist through the
    // cube (0→4 and 4→8 of its search path); checked, they cost five checks before they are
    // found blocked. Culled, they cost none, and the path is the same. (With the exact
    // backend the query saves four: a verdict 0→4 found is asked for again by 3→5.)
    let task = shared_task("cube");
    for depth in [false, true] {
        let run = |culling: bool| {
            let config = PlannerConfig::improved().with_shortcut_culling(culling);
            let (plan, stats) = plan_found(&task, config, cpu_backend(&task.scene, depth).as_mut());
            assert_task_plan_valid("cube", &task, &plan, config.max_joint_step);
            (plan, stats)
        };
        let (checked, plain) = run(false);
        let (culled, stats) = run(true);
        let what = format!(
            "depth {depth}: {} checks vs {}",
            stats.collision_checks, plain.collision_checks
        );
        assert_eq!(stats.search_checks, plain.search_checks, "{what}");
        assert!(stats.collision_checks < plain.collision_checks, "{what}");
        assert_eq!(culled.waypoints, checked.waypoints, "{what}");
    }
}

/// The exact backend, answering its first `fast` checks at once and each later one after
/// `pause`: a backend that turns slow once the search is done.
struct SlowAfter {
    inner: ExactBackend,
    fast: usize,
    pause: Duration,
    submitted: usize,
}

impl CollisionBackend for SlowAfter {
    fn name(&self) -> &str {
        "slow after"
    }
    fn submit(&mut self, capsules: &ArmCapsules) -> CheckId {
        self.submitted += 1;
        if self.submitted > self.fast {
            std::thread::sleep(self.pause);
        }
        self.inner.submit(capsules)
    }
    fn collect(&mut self, verdicts: &mut Vec<(CheckId, CollisionVerdict)>) {
        self.inner.collect(verdicts);
    }
    fn in_flight(&self) -> usize {
        self.inner.in_flight()
    }
    fn scene(&self) -> &CollisionScene {
        self.inner.scene()
    }
    fn scene_mut(&mut self) -> &mut CollisionScene {
        self.inner.scene_mut()
    }
    fn is_synchronous(&self) -> bool {
        true
    }
    fn exact_geometry_filter(&self) -> Option<KindFilter> {
        self.inner.exact_geometry_filter()
    }
    fn ball_blocked(&self, centre: Vec3, radius: f32) -> bool {
        self.inner.ball_blocked(centre, radius)
    }
    fn capsule_blocked(&self, a: Vec3, b: Vec3, radius: f32) -> bool {
        self.inner.capsule_blocked(a, b, radius)
    }
    fn hull_clear(&self, points: &[Vec3; 4], radius: f32) -> bool {
        self.inner.hull_clear(points, radius)
    }
    fn stats(&self) -> CheckStats {
        self.inner.stats()
    }
    fn reset_stats(&mut self) {
        self.inner.reset_stats();
    }
}

#[test]
fn a_time_limit_reached_while_smoothing_returns_the_path_proven_so_far() {
    // The search finds its path in time; then every check takes 20 ms and the 100 ms limit
    // falls while the path is shortcut or relaxed. The query is not failed for it: it returns
    // the path as far as it is smoothed, every motion of it proven.
    for name in ["cube", "desk"] {
        let task = shared_task(name);
        let config = PlannerConfig::improved();
        let (smoothed, unlimited) =
            plan_found(&task, config, &mut ExactBackend::new(task.scene.clone()));
        let mut backend = SlowAfter {
            inner: ExactBackend::new(task.scene.clone()),
            fast: unlimited.search_checks,
            pause: Duration::from_millis(20),
            submitted: 0,
        };
        let limited = config.with_time_limit(Duration::from_millis(100));
        let mut planner = ReachPlanner::new(task.model.clone(), limited);
        planner.begin(task.start, task.target);
        let plan = match planner.run_to_end(&mut backend) {
            Ok(plan) => plan.clone(),
            Err(e) => panic!("{name}: {e} ({:?})", planner.stats()),
        };
        assert_task_plan_valid(name, &task, &plan, config.max_joint_step);
        let stats = planner.stats();
        assert!(
            stats.collision_checks < unlimited.collision_checks,
            "{name}: the limit fell after the smoothing: {stats:?}"
        );
        assert_ne!(plan.waypoints, smoothed.waypoints, "{name}");
    }
}

#[test]
fn planning_without_goal_connection_finds_valid_paths_on_shared_scenes() {
    for name in ["cube", "desk"] {
        let task = shared_task(name);
        let config = PlannerConfig::improved().with_goal_connect(false);
        let mut backend = ExactBackend::new(task.scene.clone());
        plan_with(&task, config, &mut backend);
        let mut backend = DepthBackend::new(task.scene.clone(), DepthSettings::default());
        plan_with(&task, config, &mut backend);
    }
}

#[test]
fn goal_connection_crosses_open_space_in_one_motion() {
    // The cube reach without the cube and the table.
    let mut task = shared_task("cube");
    task.scene = CollisionScene::new();
    let mut backend = ExactBackend::new(task.scene.clone());
    let connected = plan_checked(&task, PlannerConfig::improved(), &mut backend);
    let without = PlannerConfig::improved().with_goal_connect(false);
    let stepped = plan_checked(&task, without, &mut backend);
    assert_eq!(connected.visited_nodes, 0, "{connected:?}");
    assert_eq!(connected.solution_nodes, 2, "{connected:?}");
    assert!(stepped.visited_nodes > 3, "{stepped:?}");
}

#[test]
fn the_wrist_line_test_sees_the_cube_between_the_start_and_the_goal() {
    let task = shared_task("cube");
    let config = PlannerConfig::improved();
    let wrist = task.model.wrist_position(&task.start);
    let ctx = SearchContext::new(
        task.model.clone(),
        config,
        WorkspaceGrid::new(&task.model, wrist, config.step_size),
        task.target,
        CheckBroker::new(task.model.clone(), config.safety_margin, 1),
    );
    let scene = ExactBackend::new(task.scene.clone());
    let empty = ExactBackend::new(CollisionScene::new());
    let goal = task.target.position;
    assert!(ctx.wrist_line_blocked(&scene, wrist, goal));
    assert!(!ctx.wrist_line_blocked(&empty, wrist, goal));
    // The last stretch onto the goal, from the start's side, is clear of the cube.
    let near = goal + (wrist - goal).normalize() * 0.02;
    assert!(!ctx.wrist_line_blocked(&scene, near, goal));
}

/// The desk task with two fresh search contexts for it (improved preset, posture culling on),
/// its exact backend, and the position goals of the 2,145 grid cells around its start that the
/// posture tests below sweep.
struct DeskCellSweep {
    task: Task,
    contexts: [SearchContext; 2],
    backend: ExactBackend,
    goals: Vec<(bevy::math::IVec3, IkGoal)>,
}

fn desk_cell_sweep() -> DeskCellSweep {
    let task = shared_task("desk");
    let config = PlannerConfig::improved();
    let wrist = task.model.wrist_position(&task.start);
    let grid = WorkspaceGrid::new(&task.model, wrist, config.step_size);
    let context = || {
        SearchContext::new(
            task.model.clone(),
            config,
            grid,
            task.target,
            CheckBroker::new(task.model.clone(), config.safety_margin, 1),
        )
    };
    let start_cell = grid.cell_of(wrist);
    let mut goals = Vec::new();
    for dx in -2..=8 {
        for dy in -6..=6 {
            for dz in -2..=12 {
                let cell = start_cell + bevy::math::IVec3::new(dx, dy, dz);
                goals.push((cell, IkGoal::Position(grid.centre(cell))));
            }
        }
    }
    DeskCellSweep {
        contexts: [context(), context()],
        backend: ExactBackend::new(task.scene.clone()),
        task,
        goals,
    }
}

/// A cell's alternative postures with culling before their IK are those without it, less
/// the ones posture culling files blocked (and, as those no longer take the places asked
/// for, perhaps more after them), for fewer IK solves.
#[test]
fn swivels_culled_before_their_ik_are_those_posture_culling_would_file_blocked() {
    let DeskCellSweep {
        task,
        contexts: [mut early, mut late],
        backend,
        goals,
    } = desk_cell_sweep();
    let (mut cells, mut culled) = (0, 0);
    for (cell, goal) in &goals {
        let mut with = early.postures_for(goal, &task.start, true);
        let mut without = late.postures_for(goal, &task.start, true);
        assert_eq!(with, without, "{cell}");
        if with.is_empty() {
            continue;
        }
        early.more_postures(goal, &task.start, Some(&backend), &mut with);
        late.more_postures(goal, &task.start, None, &mut without);
        let mut judge = CheckBroker::new(task.model.clone(), early.config.safety_margin, 1);
        judge.set_posture_culling(true);
        let kept: Vec<_> = without
            .iter()
            .enumerate()
            .filter(|&(i, q)| i == 0 || !judge.cull_unasked(q, &backend))
            .map(|(_, q)| *q)
            .collect();
        culled += without.len() - kept.len();
        assert_eq!(with[..kept.len()], kept[..], "{cell}");
        for q in &with[kept.len()..] {
            assert!(!judge.cull_unasked(q, &backend), "{cell}: {q:?} culled");
        }
        cells += 1;
    }
    assert!(cells > 500 && culled > 50, "{cells} cells, {culled} culled");
    assert!(
        early.ik_solves < late.ik_solves,
        "{} IK solves with culling first, {} without",
        early.ik_solves,
        late.ik_solves
    );
    println!(
        "{cells} cells, {culled} alternatives culled; IK solves {} with culling first, {} without",
        early.ik_solves, late.ik_solves
    );
}

/// A cell's first posture culled at once takes its alternatives from the solver that found
/// it (`first_postures_culled`), not from a second one set up by `more_postures`: the
/// candidates, the culling verdicts, the IK solves and the broker's counts must be those of
/// the steps it merges (the first posture, its culling test, then `more_postures`), each
/// followed, as in the search, by those steps wherever the lone candidate is still untested
/// (an alternative or a fallback, when the nearest solution jumps).
#[test]
fn a_first_posture_culled_at_once_is_followed_by_the_alternatives_more_postures_gives() {
    let DeskCellSweep {
        task,
        contexts: [mut merged, mut stepwise],
        backend,
        goals,
    } = desk_cell_sweep();
    let (mut culled, mut passed) = (0, 0);
    for (cell, goal) in &goals {
        // What the search's next candidate does with a lone untested posture.
        let next_step = |ctx: &mut SearchContext, list: &mut Vec<_>| {
            let culled = list.len() == 1 && ctx.broker.cull_unasked(&list[0], &backend);
            if culled {
                ctx.more_postures(goal, &task.start, Some(&backend), list);
            }
            culled
        };
        let (mut with, tested) = merged.first_postures_culled(goal, &task.start, &backend);
        let with_culled = match tested {
            Some(culled) => culled,
            None => next_step(&mut merged, &mut with),
        };
        let mut steps = stepwise.postures_for(goal, &task.start, true);
        let steps_culled = next_step(&mut stepwise, &mut steps);
        assert_eq!(with_culled, steps_culled, "{cell}");
        assert_eq!(with, steps, "{cell}");
        culled += usize::from(tested == Some(true));
        passed += usize::from(tested == Some(false));
    }
    assert!(
        culled > 100 && passed > 100,
        "{culled} culled, {passed} let through"
    );
    assert_eq!(merged.ik_solves, stepwise.ik_solves);
    assert_eq!(
        (merged.broker.culled, merged.broker.culled_unasked),
        (stepwise.broker.culled, stepwise.broker.culled_unasked)
    );
}

/// `more_postures` does not solve the walk's reference swivel again (it is the nearest
/// solution, listed already): its list must still be the nearest solution followed by the
/// walk's other swivels within the joint step, in the walk's order, as many as a cell takes,
/// from a walk asked for one swivel more than that (the reference).
#[test]
fn more_postures_lists_the_nearest_solution_then_the_walks_other_swivels() {
    let DeskCellSweep {
        task,
        contexts: [mut ctx, _],
        goals,
        ..
    } = desk_cell_sweep();
    let config = ctx.config;
    let wanted = config.postures_per_cell;
    let jump = |q: &bevy_reach::arm::ArmPosture| {
        (0..7)
            .filter(|&i| i != 3)
            .map(|i| (q.0[i] - task.start.0[i]).abs())
            .fold(0.0, f64::max)
    };
    let (mut cells, mut added) = (0, 0);
    for (cell, goal) in &goals {
        let Ok(ik) = ReachIk::new(&task.model, goal) else {
            continue;
        };
        let Ok(nearest) = ik.solve(Some(&task.start)) else {
            continue;
        };
        let mut list = ctx.postures_for(goal, &task.start, true);
        if jump(&nearest) > config.max_joint_step || list != [nearest] {
            continue;
        }
        ctx.more_postures(goal, &task.start, None, &mut list);
        let mut expected = vec![nearest];
        for q in
            ik.alternative_postures(ik.swivel_of(&task.start), config.swivel_spacing, wanted + 1)
        {
            if expected.len() >= wanted {
                break;
            }
            if jump(&q) <= config.max_joint_step
                && expected.iter().all(|o| o.max_abs_diff(&q) > 1e-9)
            {
                expected.push(q);
            }
        }
        assert_eq!(list, expected, "{cell}");
        cells += 1;
        added += list.len() - 1;
    }
    assert!(
        cells > 300 && added > 1000,
        "{cells} cells, {added} alternatives"
    );
}

#[test]
fn lazy_edges_return_only_certified_paths_on_shared_scenes() {
    for name in ["cube", "desk"] {
        let task = shared_task(name);
        let config = PlannerConfig::improved().with_lazy_edges(true);
        let mut backend = ExactBackend::new(task.scene.clone());
        plan_with(&task, config, &mut backend);
        let mut backend = DepthBackend::new(task.scene.clone(), DepthSettings::default());
        plan_with(&task, config, &mut backend);
    }
}

/// An arm that starts fully stretched (elbow at its 0 limit, a T-pose): the first steps bend
/// the elbow faster than the continuity bound allows other joints to move, and must still be
/// taken.
#[test]
fn planner_leaves_a_fully_stretched_start() {
    for name in ["cube", "desk"] {
        let mut task = shared_task(name);
        task.start.0[3] = 0.0;
        let oracle = ExactBackend::new(task.scene.clone());
        let clear = oracle.clearance(&bevy_reach::collision::ArmCapsules::from_pose(
            &task.model.forward(&task.start),
            task.model.link_radius,
        ));
        assert!(clear > 0.0, "{name}: stretched start collides ({clear})");
        for config in [PlannerConfig::improved(), paper_with_motion_checks()] {
            let mut backend = ExactBackend::new(task.scene.clone());
            plan_with(&task, config, &mut backend);
        }
    }
}

#[test]
fn a_goal_in_a_shelf_is_reached_with_the_hand_turned() {
    let task = shelf_task();
    let config = PlannerConfig::improved();
    let start_hand = &task.start.0[4..];
    // With the start's hand no goal posture keeps the checking margin: the hand tip meets the
    // back board or the boards above and below.
    let oracle = ExactBackend::new(task.scene.clone());
    let ik = ReachIk::new(&task.model, &IkGoal::Position(task.target.position))
        .unwrap()
        .with_hand_angles([start_hand[0], start_hand[1], start_hand[2]]);
    let straight_free = (0..360)
        .filter_map(|k| ik.feasible_posture(k as f64 / 360.0 * std::f64::consts::TAU))
        .filter(|q| f64::from(clearance(&oracle, &task.model, q)) >= config.safety_margin)
        .count();
    assert_eq!(straight_free, 0);
    let backends: [Box<dyn CollisionBackend>; 2] = [
        Box::new(ExactBackend::new(task.scene.clone())),
        Box::new(DepthBackend::new(
            task.scene.clone(),
            DepthSettings::default(),
        )),
    ];
    for mut backend in backends {
        let mut planner = ReachPlanner::new(task.model.clone(), untimed(config));
        planner.begin(task.start, task.target);
        let plan = planner
            .run_to_end(backend.as_mut())
            .unwrap_or_else(|e| panic!("shelf / {}: {e}", backend.name()))
            .clone();
        assert_task_plan_valid(&format!("shelf / {}", backend.name()), &task, &plan, 0.6);
        let end = plan.waypoints.last().unwrap();
        assert_ne!(
            &end.0[4..],
            start_hand,
            "{}: the hand never turned",
            backend.name()
        );
        // Without hand turning the goal is (wrongly) reported inside an obstacle.
        let mut planner =
            ReachPlanner::new(task.model.clone(), untimed(config.with_hand_turning(false)));
        planner.begin(task.start, task.target);
        assert_eq!(
            planner.run_to_end(backend.as_mut()).err(),
            Some(PlanFailure::GoalInCollision)
        );
    }
}

#[test]
fn hand_turning_changes_nothing_where_the_straight_hand_reaches_the_goal() {
    for name in ["cube", "desk"] {
        let task = shared_task(name);
        let mut backend = ExactBackend::new(task.scene.clone());
        let on = plan_checked(&task, PlannerConfig::improved(), &mut backend);
        let off_config = PlannerConfig::improved().with_hand_turning(false);
        let off = plan_checked(&task, off_config, &mut backend);
        assert_eq!(
            (on.visited_nodes, on.collision_checks, on.ik_solves),
            (off.visited_nodes, off.collision_checks, off.ik_solves),
            "{name}"
        );
    }
}

#[test]
fn a_goal_under_an_overhead_board_is_reached_with_the_hand_whose_free_elbow_lies_nearest() {
    // The least turned hands' free goal postures raise the arm sideways, their elbows 1.6 rad
    // of swivel from the natural goal posture's; a hand of the same tier is free 1.0 rad away
    // and is tried first, so no hand uses up its share of the node budget. (The workspace
    // search alone: the joint-space search would join it after 300 cells and find a path at
    // 377, whatever the order of the hands.)
    let task = overhead_board_task();
    let config = PlannerConfig::improved().with_joint_space_samples(0);
    let mut backend = ExactBackend::new(task.scene.clone());
    let stats = plan_checked(&task, config, &mut backend);
    assert!(
        stats.visited_nodes < config.node_budget / 10,
        "a hand was given up: {stats:?}"
    );
}

#[test]
fn a_hand_that_finds_no_way_within_its_share_of_the_budget_is_given_up_for_the_next() {
    // With half the node budget, the first hand's share (a tenth) is too small for the
    // search under the overhead board: it is given up and a later hand reaches the goal
    // (the workspace search alone, as above).
    let task = overhead_board_task();
    let config = PlannerConfig::improved()
        .with_node_budget(10_000)
        .with_joint_space_samples(0);
    let mut backend = ExactBackend::new(task.scene.clone());
    let stats = plan_checked(&task, config, &mut backend);
    assert!(
        stats.visited_nodes > config.node_budget / 10,
        "no hand was given up: {stats:?}"
    );
}

#[test]
fn a_goal_within_the_margin_of_the_desk_top_is_reached_within_its_tolerance() {
    // The wrist 5 cm above the desk top: free at the link radius (4.5 cm), inside the checking
    // margin (1 cm more). A point 9 mm up, within the 1 cm tolerance, is clear of the margin.
    let mut task = shared_task("desk");
    task.target.position = bevy::math::DVec3::new(0.33, -0.55, 0.79);
    let mut backend = ExactBackend::new(task.scene.clone());
    plan_checked(&task, PlannerConfig::improved(), &mut backend);
    let keeping_the_margin = untimed(PlannerConfig::improved()).with_margin_fallback(false);
    let fails = |task: &Task, config: PlannerConfig| {
        let mut planner = ReachPlanner::new(task.model.clone(), config);
        planner.begin(task.start, task.target);
        planner.run_to_end(&mut backend.clone()).err()
    };
    // No tolerance to move within: inside the margin, reached only at the bare radius.
    let mut exact = task.clone();
    exact.target.tolerance = 0.0;
    assert_eq!(
        fails(&exact, keeping_the_margin),
        Some(PlanFailure::GoalInCollision)
    );
    let stats = plan_checked(&exact, PlannerConfig::improved(), &mut backend.clone());
    assert!(stats.margin_relaxed, "{stats:?}");
    // 4.4 cm above the top the wrist itself touches it.
    let mut touching = task.clone();
    touching.target.position.z = 0.784;
    assert_eq!(
        fails(&touching, untimed(PlannerConfig::improved())),
        Some(PlanFailure::GoalInCollision)
    );
}

#[test]
fn a_reach_whose_only_way_passes_closer_than_the_margin_is_planned_at_the_bare_radius() {
    // A generated arm among boxes where every way to the goal passes within 1 cm of one:
    // keeping the margin, both searches give up; the query planned again at the bare radius
    // finds a collision-free path, and says it did.
    let task = random_arm_task(5093);
    let config = untimed(PlannerConfig::improved());
    let mut strict = ReachPlanner::new(task.model.clone(), config.with_margin_fallback(false));
    strict.begin(task.start, task.target);
    let mut backend = ExactBackend::new(task.scene.clone());
    assert_eq!(
        strict.run_to_end(&mut backend).err(),
        Some(PlanFailure::NoPath)
    );
    assert!(!strict.stats().margin_relaxed);
    let strict_checks = strict.stats().collision_checks;

    let mut planner = ReachPlanner::new(task.model.clone(), config);
    planner.begin(task.start, task.target);
    let plan = planner.run_to_end(&mut backend).expect("planned").clone();
    assert_task_plan_valid(&task.name, &task, &plan, config.max_joint_step);
    let stats = planner.stats();
    assert!(stats.margin_relaxed, "{stats:?}");
    // The counts are both attempts'.
    assert!(stats.collision_checks > strict_checks, "{stats:?}");
    let worst = worst_clearance(&task.model, &task.scene, &plan);
    assert!((0.0..0.01).contains(&worst), "{worst}");
    // The next query keeps the margin again: the shared desk reach, as always.
    let desk = shared_task("desk");
    let mut planner = ReachPlanner::new(desk.model.clone(), config);
    planner.begin(desk.start, desk.target);
    planner
        .run_to_end(&mut ExactBackend::new(desk.scene.clone()))
        .expect("planned");
    assert!(!planner.stats().margin_relaxed);
}

#[test]
fn a_start_within_the_margin_of_an_obstacle_but_clear_of_it_plans_away() {
    // A ball 5 mm beyond the cube start's hand tip: the start breaks the 1 cm margin but
    // not the arm, so the planner moves it away by its real clearance rather than failing.
    let config = PlannerConfig::improved();
    let mut task = shared_task("cube");
    let pose = task.model.forward(&task.start);
    let along = (pose.hand_tip - pose.wrist).normalize();
    let ball = 0.02;
    let centre =
        pose.hand_tip + along * (task.model.link_radius + 0.5 * config.safety_margin + ball);
    task.scene.insert(
        Obstacle::sphere(ball as f32)
            .with_name("ball by the hand")
            .with_translation(centre.as_vec3()),
    );
    let oracle = ExactBackend::new(task.scene.clone());
    let start_clearance = f64::from(clearance(&oracle, &task.model, &task.start));
    assert!(
        start_clearance > 0.0 && start_clearance < config.safety_margin,
        "{start_clearance}"
    );
    for depth in [false, true] {
        plan_checked(&task, config, cpu_backend(&task.scene, depth).as_mut());
    }
    // With late verdicts too, whose real-radius check is asked for with the inflated one.
    let mut backend = Delayed::new(ExactBackend::new(task.scene.clone()), 2);
    let mut planner = ReachPlanner::new(task.model.clone(), untimed(config));
    planner.begin(task.start, task.target);
    step_until_done(
        &mut planner,
        &mut backend,
        StepBudget::UNLIMITED,
        20_000,
        "late",
    );
    assert_eq!(planner.status(), &PlanStatus::Found);
    assert_task_plan_valid(
        "late",
        &task,
        planner.plan().unwrap(),
        config.max_joint_step,
    );
}
