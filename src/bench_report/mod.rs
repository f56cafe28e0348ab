//! Benchmark cases on `armbench-scene/1` files and their reports: what the `reach-bench`
//! binary runs and prints, kept in the library so tests and other tools can run a case
//! without going through the command line.
//!
//! A *case* is one scene × collision backend × planner configuration (mode and step size),
//! repeated a number of times. Each repetition plans from the file's start posture to the
//! file's goal, in the file's own frame ([`SceneFrame::File`]), on a fresh backend, so no
//! run profits from another's caches. The executed motion of every successful run is then
//! judged independently of the backend that planned it: sampled at most
//! [`REPLAY_JOINT_STEP`] apart in joint space and measured with [`ExactBackend::clearance`]
//! at the arm's true link radius, so a backend that misses a collision shows up as a
//! negative clearance instead of hiding behind its own verdicts.

pub mod stats;

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::arm::{ArmModel, ArmPosture};
use crate::collision::{
    ArmCapsules, CollisionBackend, CollisionScene, DepthBackend, DepthSettings, ExactBackend,
};
use crate::planner::{
    Plan, PlanFailure, PlanStats, PlannerConfig, PlannerMode, ReachPlanner, ReachTarget,
};
use crate::scene::{SceneError, SceneFile, SceneFrame};

/// Largest joint change (rad) between consecutive samples of an executed motion, both for
/// the clearance sweep and for the replayable paths. Kept a little under the 0.01 rad the
/// benchmark promises so rounding in the interpolation can never push a gap over it.
pub const REPLAY_JOINT_STEP: f64 = 0.0095;

/// Slack (rad) allowed on joint limits when judging an executed motion: rounding only.
const LIMIT_SLACK: f64 = 1e-9;

/// The name a report uses for a planner mode.
pub fn mode_name(mode: PlannerMode) -> &'static str {
    match mode {
        PlannerMode::Paper => "paper",
        PlannerMode::Improved => "improved",
    }
}

/// The planner configuration a benchmark uses for `mode`: the mode's preset
/// ([`PlannerConfig::paper`] or [`PlannerConfig::improved`]).
pub fn mode_config(mode: PlannerMode) -> PlannerConfig {
    match mode {
        PlannerMode::Paper => PlannerConfig::paper(),
        PlannerMode::Improved => PlannerConfig::improved(),
    }
}

/// Which collision backend plans a case.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BenchBackend {
    /// [`ExactBackend`]: exact capsule geometry.
    Exact,
    /// [`DepthBackend`]: the paper's per-link depth maps in software.
    Depth(DepthSettings),
}

impl BenchBackend {
    /// The backend's report name (`"exact"`, `"depth"`).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Exact => "exact",
            Self::Depth(_) => "depth",
        }
    }

    /// The depth settings, for depth backends.
    pub fn depth_settings(&self) -> Option<DepthSettings> {
        match self {
            Self::Exact => None,
            Self::Depth(settings) => Some(*settings),
        }
    }

    /// A fresh backend checking against `scene`.
    pub fn build(&self, scene: CollisionScene) -> Box<dyn CollisionBackend> {
        match self {
            Self::Exact => Box::new(ExactBackend::new(scene)),
            Self::Depth(settings) => Box::new(DepthBackend::new(scene, *settings)),
        }
    }
}

/// One benchmark case, less its scene: a backend and a planner configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BenchCase {
    /// The backend the planner checks postures with.
    pub backend: BenchBackend,
    /// The planner settings (mode, step size, limits).
    pub config: PlannerConfig,
}

/// A scene file made ready for benchmarking: the arm, the obstacles and the target in the
/// file's frame, plus the exact oracle that judges executed motions.
#[derive(Clone, Debug)]
pub struct BenchScene {
    /// How the scene is named in reports: the path it was loaded from.
    pub label: String,
    /// The parsed file.
    pub file: SceneFile,
    /// The arm exactly as the file defines it, in the file's frame.
    pub model: ArmModel,
    /// The obstacles in the file's frame.
    pub obstacles: CollisionScene,
    /// The file's goal as a planner target.
    pub target: ReachTarget,
    oracle: ExactBackend,
}

impl BenchScene {
    /// Loads and prepares the scene at `path` (labelled with the path as given).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, SceneError> {
        let file = SceneFile::load(path.as_ref())?;
        Ok(Self::from_file(path.as_ref().display().to_string(), file))
    }

    /// Prepares an already parsed scene.
    pub fn from_file(label: String, file: SceneFile) -> Self {
        let model = file.arm_model(SceneFrame::File);
        let obstacles = file.collision_scene(SceneFrame::File);
        let target = ReachTarget {
            position: file.goal.wrist_position,
            orientation: file.goal.orientation,
            tolerance: file.goal.tolerance,
        };
        let oracle = ExactBackend::new(obstacles.clone());
        Self {
            label,
            file,
            model,
            obstacles,
            target,
            oracle,
        }
    }

    /// Exact signed clearance (m) of one posture at the arm's true link radius.
    pub fn clearance(&self, q: &ArmPosture) -> f64 {
        let capsules = ArmCapsules::from_pose(&self.model.forward(q), self.model.link_radius);
        f64::from(self.oracle.clearance(&capsules))
    }
}

/// One planning repetition.
#[derive(Clone, Debug)]
pub struct RunRecord {
    /// Wall-clock time of `begin` + `run_to_end` (goal IK included), milliseconds.
    pub plan_ms: f64,
    /// Time to build the backend for the run (not part of `plan_ms`), milliseconds.
    pub setup_ms: f64,
    /// The planner's own figures.
    pub stats: PlanStats,
    /// Postures the backend itself counted.
    pub backend_checks: u64,
    /// The plan, or why there is none.
    pub outcome: Result<Plan, PlanFailure>,
}

/// Plans once, on a fresh backend.
pub fn run_once(scene: &BenchScene, case: &BenchCase) -> RunRecord {
    let setup = Instant::now();
    let mut backend = case.backend.build(scene.obstacles.clone());
    backend.reset_stats();
    let mut planner = ReachPlanner::new(scene.model.clone(), case.config);
    let setup_ms = setup.elapsed().as_secs_f64() * 1e3;

    let started = Instant::now();
    planner.begin(scene.file.start, scene.target);
    let outcome = planner.run_to_end(backend.as_mut()).cloned();
    let plan_ms = started.elapsed().as_secs_f64() * 1e3;

    RunRecord {
        plan_ms,
        setup_ms,
        stats: *planner.stats(),
        backend_checks: backend.stats().checks,
        outcome,
    }
}

/// An executed motion judged by the exact oracle.
#[derive(Clone, Debug, PartialEq)]
pub struct MotionCheck {
    /// The motion sampled at most [`REPLAY_JOINT_STEP`] apart, start and end included.
    pub samples: Vec<ArmPosture>,
    /// Wrist path length of the executed motion (m).
    pub wrist_path_m: f64,
    /// Joint-space path length (rad).
    pub joint_path_rad: f64,
    /// Worst exact clearance over the samples (m); negative is penetration.
    pub min_clearance_m: f64,
    /// Distance from the final wrist position to the goal (m).
    pub goal_error_m: f64,
    /// Whether every sample keeps every joint within its limits.
    pub within_limits: bool,
    /// Whether the motion begins at the file's start posture.
    pub starts_at_start: bool,
    /// Largest joint change between consecutive waypoints (rad): how far the motion jumps
    /// between the postures the planner checked.
    pub max_waypoint_step_rad: f64,
}

impl MotionCheck {
    /// Collision-free (clearance ≥ 0), within limits, from the start and onto the goal.
    pub fn is_valid(&self, tolerance: f64) -> bool {
        self.min_clearance_m >= 0.0
            && self.within_limits
            && self.starts_at_start
            && self.goal_error_m <= tolerance + 1e-9
    }
}

/// Judges an executed motion with the exact oracle.
pub fn check_motion(scene: &BenchScene, plan: &Plan) -> MotionCheck {
    let samples = plan.sample(REPLAY_JOINT_STEP);
    let model = &scene.model;
    let min_clearance_m = samples
        .iter()
        .map(|q| scene.clearance(q))
        .fold(f64::INFINITY, f64::min);
    let wrist_path_m = samples
        .windows(2)
        .map(|w| {
            model
                .wrist_position(&w[0])
                .distance(model.wrist_position(&w[1]))
        })
        .sum();
    let goal_error_m = samples
        .last()
        .map(|q| model.wrist_position(q).distance(scene.target.position))
        .unwrap_or(f64::INFINITY);
    let within_limits = samples.iter().all(|q| model.within_limits(q, LIMIT_SLACK));
    let starts_at_start = plan
        .waypoints
        .first()
        .is_some_and(|q| q.max_abs_diff(&scene.file.start) <= 1e-9);
    let max_waypoint_step_rad = plan
        .waypoints
        .windows(2)
        .map(|w| w[0].max_abs_diff(&w[1]))
        .fold(0.0, f64::max);
    MotionCheck {
        samples,
        wrist_path_m,
        joint_path_rad: plan.joint_length(),
        min_clearance_m,
        goal_error_m,
        within_limits,
        starts_at_start,
        max_waypoint_step_rad,
    }
}

/// The summary of one case over its repetitions: one object of `reach-bench --json`.
///
/// Times are over every timed run (failures included, so a planner that fails slowly is
/// not flattered); counts are lower medians over every run; path figures are over the
/// successful runs, the clearance being the worst of them. Fields without any successful run
/// to measure are `null`.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct CaseReport {
    /// The scene's path as given.
    pub scene: String,
    /// The scene's `name` field.
    pub scene_name: String,
    /// `"exact"` or `"depth"`.
    pub backend: String,
    /// `"paper"` or `"improved"`.
    pub mode: String,
    /// Workspace cell size (m).
    pub step_size: f64,
    /// The planner's time limit (ms): runs that reach it fail.
    pub time_limit_ms: f64,
    /// The planner's node budget.
    pub node_budget: usize,
    /// Whether the search's path was shortcut and relaxed ([`PlannerConfig::smoothing`]);
    /// `false` times the search alone.
    pub smoothing: bool,
    /// Depth-map resolution (pixels per side), depth backends only.
    pub resolution: Option<u32>,
    /// Depth camera field of view (degrees) as set, depth backends only.
    pub fov_deg: Option<f64>,
    /// The field of view (degrees) each link's views are drawn with at the planner's checking
    /// radius (upper arm, forearm, hand), depth backends only: wider than `fov_deg` for a link
    /// too short for its thickness ([`crate::collision::DepthSettings::effective_fov`]), so
    /// that a reader comparing depth resolutions knows which links saw the scene coarser.
    pub link_fov_deg: Option<[f64; 3]>,
    /// Depth camera set-back (m), depth backends only.
    pub camera_setback_m: Option<f64>,
    /// Obstacles in the scene.
    pub obstacles: usize,
    /// Triangles in the scene's meshes.
    pub triangles: usize,
    /// Timed repetitions.
    pub runs: usize,
    /// Untimed warm-up repetitions before them.
    pub warmup_runs: usize,
    /// Repetitions that returned a plan.
    pub successes: usize,
    /// Successful repetitions whose executed motion is collision-free by the exact oracle,
    /// within limits and ends within tolerance of the goal.
    pub valid_successes: usize,
    /// Failure reasons and how many runs ended with each.
    pub failures: BTreeMap<String, usize>,
    /// Runs that found no path keeping the planner's safety margin and were planned again at
    /// the bare radius (`PlannerConfig::margin_fallback`), whether they then succeeded or not.
    pub margin_relaxed_runs: usize,
    /// Median planning time (ms), goal IK included.
    pub plan_ms_median: f64,
    /// 95th-percentile planning time (ms).
    pub plan_ms_p95: f64,
    /// Fastest planning time (ms).
    pub plan_ms_min: f64,
    /// Median of the planner's own elapsed time (ms).
    pub planner_ms_median: f64,
    /// Median of the planner's own time until its search handed over the path, before
    /// smoothing (ms; `PlanStats::search_elapsed`), over the runs that found one: the figure
    /// to set beside planners that report their planning time apart from their path
    /// simplification, as VAMP and OMPL do.
    pub search_ms_median: Option<f64>,
    /// Collision checks submitted until then (lower median over the same runs).
    pub search_checks: Option<usize>,
    /// Median of the paper's "time per step": planning time over visited nodes (ms).
    pub per_step_ms_median: Option<f64>,
    /// Median time to build the backend for a run (ms), not part of the planning time.
    pub setup_ms_median: f64,
    /// Visited nodes (lower median).
    pub visited_nodes: usize,
    /// Solution nodes (lower median).
    pub solution_nodes: usize,
    /// Collision checks submitted by the planner (lower median).
    pub collision_checks: usize,
    /// Postures the backend counted itself (lower median).
    pub backend_checks: usize,
    /// IK solves (lower median).
    pub ik_solves: usize,
    /// Waypoints of the returned plan (lower median over successes).
    pub waypoints: Option<usize>,
    /// Median wrist path length of the executed motion (m).
    pub wrist_path_m: Option<f64>,
    /// Median joint path length (rad).
    pub joint_path_rad: Option<f64>,
    /// Worst exact clearance of any successful run's executed motion (m); negative is
    /// penetration. Infinite, and so `null` in JSON, for a scene without obstacles.
    pub min_clearance_m: Option<f64>,
    /// Worst final wrist distance to the goal (m).
    pub goal_error_m: Option<f64>,
    /// Goal tolerance of the file (m).
    pub tolerance_m: f64,
    /// Whether every successful run stayed within the joint limits.
    pub within_limits: Option<bool>,
    /// Largest joint jump between consecutive waypoints of any successful run (rad).
    pub max_waypoint_step_rad: Option<f64>,
}

/// A finished case: its report and the first run's executed motion.
#[derive(Clone, Debug)]
pub struct CaseResult {
    /// The summary.
    pub report: CaseReport,
    /// The first timed run's motion sampled at most [`REPLAY_JOINT_STEP`] apart, or why that
    /// run failed.
    pub first_motion: Result<Vec<ArmPosture>, PlanFailure>,
}

/// Runs `warmup` untimed and then `runs` timed repetitions of `case` on `scene` (at least
/// one) and summarises them.
pub fn run_case(scene: &BenchScene, case: &BenchCase, runs: usize, warmup: usize) -> CaseResult {
    let runs = runs.max(1);
    for _ in 0..warmup {
        let _ = run_once(scene, case);
    }
    let records: Vec<RunRecord> = (0..runs).map(|_| run_once(scene, case)).collect();

    // The planner is deterministic, so repetitions usually return the same plan: judge each
    // distinct plan once.
    let mut checks: Vec<(usize, MotionCheck)> = Vec::new();
    let mut last: Option<(&Plan, MotionCheck)> = None;
    for (i, record) in records.iter().enumerate() {
        if let Ok(plan) = &record.outcome {
            let check = match &last {
                Some((p, c)) if *p == plan => c.clone(),
                _ => check_motion(scene, plan),
            };
            last = Some((plan, check.clone()));
            checks.push((i, check));
        }
    }

    let mut failures = BTreeMap::new();
    for record in &records {
        if let Err(failure) = &record.outcome {
            *failures.entry(failure.to_string()).or_insert(0) += 1;
        }
    }

    let f = |g: &dyn Fn(&RunRecord) -> f64| records.iter().map(g).collect::<Vec<f64>>();
    let n = |g: &dyn Fn(&RunRecord) -> usize| {
        stats::lower_median(&records.iter().map(g).collect::<Vec<_>>()).unwrap_or(0)
    };
    let plan_ms = f(&|r| r.plan_ms);
    let per_step: Vec<f64> = records
        .iter()
        .filter(|r| r.stats.visited_nodes > 0)
        .map(|r| r.plan_ms / r.stats.visited_nodes as f64)
        .collect();
    let ok = |g: &dyn Fn(&MotionCheck) -> f64| checks.iter().map(|(_, c)| g(c)).collect::<Vec<_>>();
    let worst = |v: Vec<f64>, pick: fn(f64, f64) -> f64| v.into_iter().reduce(pick);
    let waypoints: Vec<usize> = records
        .iter()
        .filter_map(|r| r.outcome.as_ref().ok().map(|p| p.waypoints.len()))
        .collect();
    let depth = case.backend.depth_settings();
    // The search's time and checks of the runs that found a path.
    let searched: Vec<(Duration, usize)> = records
        .iter()
        .filter(|r| r.outcome.is_ok())
        .filter_map(|r| r.stats.search_elapsed.map(|t| (t, r.stats.search_checks)))
        .collect();

    let report = CaseReport {
        scene: scene.label.clone(),
        scene_name: scene.file.name.clone(),
        backend: case.backend.name().to_string(),
        mode: mode_name(case.config.mode).to_string(),
        step_size: case.config.step_size,
        time_limit_ms: case.config.time_limit.as_secs_f64() * 1e3,
        node_budget: case.config.node_budget,
        smoothing: case.config.smoothing,
        resolution: depth.map(|d| d.resolution),
        fov_deg: depth.map(|d| f64::from(d.fov).to_degrees()),
        link_fov_deg: depth.map(|d| {
            let model = &scene.model;
            let radius = (model.link_radius + case.config.checking_margin()) as f32;
            [model.upper_arm, model.forearm, model.hand]
                .map(|length| f64::from(d.effective_fov(length as f32, radius)).to_degrees())
        }),
        camera_setback_m: depth.map(|d| f64::from(d.camera_setback)),
        obstacles: scene.obstacles.len(),
        triangles: scene.obstacles.triangle_count(),
        runs,
        warmup_runs: warmup,
        successes: checks.len(),
        valid_successes: checks
            .iter()
            .filter(|(_, c)| c.is_valid(scene.target.tolerance))
            .count(),
        failures,
        margin_relaxed_runs: records.iter().filter(|r| r.stats.margin_relaxed).count(),
        plan_ms_median: stats::median(&plan_ms).unwrap_or(f64::NAN),
        plan_ms_p95: stats::percentile(&plan_ms, 95.0).unwrap_or(f64::NAN),
        plan_ms_min: worst(plan_ms.clone(), f64::min).unwrap_or(f64::NAN),
        planner_ms_median: stats::median(&f(&|r| r.stats.elapsed.as_secs_f64() * 1e3))
            .unwrap_or(f64::NAN),
        search_ms_median: stats::median(
            &searched
                .iter()
                .map(|(t, _)| t.as_secs_f64() * 1e3)
                .collect::<Vec<_>>(),
        ),
        search_checks: stats::lower_median(&searched.iter().map(|(_, n)| *n).collect::<Vec<_>>()),
        per_step_ms_median: stats::median(&per_step),
        setup_ms_median: stats::median(&f(&|r| r.setup_ms)).unwrap_or(f64::NAN),
        visited_nodes: n(&|r| r.stats.visited_nodes),
        solution_nodes: n(&|r| r.stats.solution_nodes),
        collision_checks: n(&|r| r.stats.collision_checks),
        backend_checks: n(&|r| r.backend_checks as usize),
        ik_solves: n(&|r| r.stats.ik_solves),
        waypoints: stats::lower_median(&waypoints),
        wrist_path_m: stats::median(&ok(&|c| c.wrist_path_m)),
        joint_path_rad: stats::median(&ok(&|c| c.joint_path_rad)),
        min_clearance_m: worst(ok(&|c| c.min_clearance_m), f64::min),
        goal_error_m: worst(ok(&|c| c.goal_error_m), f64::max),
        tolerance_m: scene.target.tolerance,
        within_limits: (!checks.is_empty()).then(|| checks.iter().all(|(_, c)| c.within_limits)),
        max_waypoint_step_rad: worst(ok(&|c| c.max_waypoint_step_rad), f64::max),
    };

    let first_motion = match &records[0].outcome {
        Ok(_) => Ok(checks
            .iter()
            .find(|(i, _)| *i == 0)
            .map(|(_, c)| c.samples.clone())
            .unwrap_or_default()),
        Err(failure) => Err(failure.clone()),
    };
    CaseResult {
        report,
        first_motion,
    }
}

#[cfg(test)]
mod tests {
    use bevy::math::Vec3;

    use super::*;
    use crate::collision::Obstacle;

    const CUBE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/scenes/cube.json");

    fn cube() -> SceneFile {
        SceneFile::load(CUBE).expect("shared cube scene loads")
    }

    #[test]
    fn motion_check_samples_densely_and_measures_path_lengths() {
        let scene = BenchScene::from_file("cube".into(), cube());
        let start = scene.file.start;
        let mut end = start;
        end.0[0] += 0.2;
        end.0[3] += 0.1;
        let check = check_motion(
            &scene,
            &Plan {
                waypoints: vec![start, end],
            },
        );
        assert_eq!(check.samples.first(), Some(&start));
        assert_eq!(check.samples.last(), Some(&end));
        assert!(
            check
                .samples
                .windows(2)
                .all(|w| w[0].max_abs_diff(&w[1]) <= REPLAY_JOINT_STEP + 1e-12)
        );
        assert!((check.joint_path_rad - start.distance(&end)).abs() < 1e-12);
        let chord = scene
            .model
            .wrist_position(&start)
            .distance(scene.model.wrist_position(&end));
        assert!(check.wrist_path_m >= chord - 1e-9);
        assert!(check.starts_at_start && check.within_limits);
        assert!((check.max_waypoint_step_rad - 0.2).abs() < 1e-12);
    }

    #[test]
    fn motion_through_an_obstacle_has_negative_clearance_and_is_not_valid() {
        let free = BenchScene::from_file("cube".into(), cube());
        let start = free.file.start;
        let still = Plan {
            waypoints: vec![start, start],
        };
        let goal_error = free
            .model
            .wrist_position(&start)
            .distance(free.target.position);
        let check = check_motion(&free, &still);
        assert!(check.min_clearance_m >= 0.0);
        assert!(
            !check.is_valid(free.target.tolerance),
            "ends {goal_error} m from the goal"
        );
        assert!(check.is_valid(goal_error));

        let mut blocked = cube();
        blocked.obstacles.push(
            Obstacle::sphere(0.05)
                .with_name("blob on the elbow")
                .with_translation(
                    free.model.forward(&start).elbow.as_vec3() + Vec3::new(0.0, 0.0, 0.01),
                ),
        );
        let blocked = BenchScene::from_file("blocked".into(), blocked);
        let check = check_motion(&blocked, &still);
        assert!(check.min_clearance_m < -0.05, "{}", check.min_clearance_m);
        assert!(!check.is_valid(goal_error));
    }

    #[test]
    fn a_case_on_the_cube_reports_every_run_and_the_first_motion() {
        let scene = BenchScene::from_file("cube".into(), cube());
        let case = BenchCase {
            backend: BenchBackend::Exact,
            config: PlannerConfig::improved(),
        };
        let result = run_case(&scene, &case, 2, 0);
        let r = &result.report;
        assert_eq!((r.runs, r.successes, r.valid_successes), (2, 2, 2));
        assert_eq!((r.backend.as_str(), r.mode.as_str()), ("exact", "improved"));
        assert!(r.failures.is_empty());
        assert!(r.plan_ms_min <= r.plan_ms_median && r.plan_ms_median <= r.plan_ms_p95);
        assert!(r.min_clearance_m.is_some_and(|c| c >= 0.0));
        let motion = result.first_motion.expect("first run found a plan");
        assert_eq!(motion.first(), Some(&scene.file.start));
        assert_eq!(r.margin_relaxed_runs, 0);
    }

    #[test]
    fn runs_planned_at_the_bare_radius_are_counted_and_judged_like_the_others() {
        // A generated reach whose every way passes within the 1 cm margin of a box.
        let file = crate::scene::random_arm::random_arm_scene(5093);
        let scene = BenchScene::from_file("random arm".into(), file);
        let case = BenchCase {
            backend: BenchBackend::Exact,
            config: PlannerConfig::improved().with_time_limit(std::time::Duration::from_secs(60)),
        };
        let r = run_case(&scene, &case, 1, 0).report;
        assert_eq!(
            (r.successes, r.valid_successes, r.margin_relaxed_runs),
            (1, 1, 1)
        );
        assert!(r.min_clearance_m.is_some_and(|c| (0.0..0.01).contains(&c)));
    }
}
