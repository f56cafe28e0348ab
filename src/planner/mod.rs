//! The reach planner: a best-first search over a lazily discretised workspace for the wrist,
//! IK postures at each cell, collision checks through [`CollisionBackend`].
//!
//! SKELETON: the public API below is what the plugin builds on; the planner work fills in the
//! bodies and may add items.

use std::time::Duration;

use bevy::math::{DQuat, DVec3};

use crate::arm::{ArmModel, ArmModelError, ArmPosture, IkError};
use crate::collision::CollisionBackend;

/// Which search the planner runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum PlannerMode {
    /// The paper's greedy best-first search over six face neighbours with backtracking and one
    /// IK posture per cell: the baseline.
    Paper,
    /// Weighted A* with the improvements switched on in [`PlannerConfig`].
    #[default]
    Improved,
}

/// Which cells neighbour a cell.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Neighbourhood {
    /// The six face neighbours (the paper's).
    Six,
    /// Faces, edges and corners.
    #[default]
    TwentySix,
}

/// Planner settings; `Default` is the improved planner.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlannerConfig {
    /// Search algorithm.
    pub mode: PlannerMode,
    /// Workspace cell size (m): the wrist's step.
    pub step_size: f64,
    /// Planning ends in failure after this much planning time.
    pub time_limit: Duration,
    /// Planning ends in failure after this many visited nodes.
    pub node_budget: usize,
    /// Cell neighbourhood.
    pub neighbourhood: Neighbourhood,
    /// IK postures tried per cell (1 = the paper's single solution).
    pub postures_per_cell: usize,
    /// Swivel spacing between alternative postures (rad).
    pub swivel_spacing: f64,
    /// Largest joint change allowed between consecutive postures (rad).
    pub max_joint_step: f64,
    /// Check the interpolated motion between postures, not only the postures.
    pub motion_checks: bool,
    /// Extra capsule radius (m) checked around the arm, which also bounds how far apart motion
    /// samples may be.
    pub safety_margin: f64,
    /// A* weight on the heuristic (1 = optimal A*).
    pub heuristic_weight: f64,
    /// Shortcut and smooth the found path.
    pub smoothing: bool,
    /// Most collision checks kept in flight with an asynchronous backend.
    pub max_in_flight: usize,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self::improved()
    }
}

impl PlannerConfig {
    /// The paper's planner.
    pub fn paper() -> Self {
        Self {
            mode: PlannerMode::Paper,
            neighbourhood: Neighbourhood::Six,
            postures_per_cell: 1,
            motion_checks: false,
            safety_margin: 0.0,
            smoothing: false,
            ..Self::improved()
        }
    }

    /// The improved planner with every improvement on.
    pub fn improved() -> Self {
        Self {
            mode: PlannerMode::Improved,
            step_size: 0.03,
            time_limit: Duration::from_millis(200),
            node_budget: 20_000,
            neighbourhood: Neighbourhood::TwentySix,
            postures_per_cell: 6,
            swivel_spacing: 0.25,
            max_joint_step: 0.35,
            motion_checks: true,
            safety_margin: 0.005,
            heuristic_weight: 1.5,
            smoothing: true,
            max_in_flight: 64,
        }
    }

    /// Builder: search algorithm.
    pub fn with_mode(mut self, mode: PlannerMode) -> Self {
        self.mode = mode;
        self
    }

    /// Builder: workspace cell size.
    pub fn with_step_size(mut self, step_size: f64) -> Self {
        self.step_size = step_size;
        self
    }

    /// Builder: time limit.
    pub fn with_time_limit(mut self, time_limit: Duration) -> Self {
        self.time_limit = time_limit;
        self
    }

    /// Builder: node budget.
    pub fn with_node_budget(mut self, node_budget: usize) -> Self {
        self.node_budget = node_budget;
        self
    }

    /// Builder: neighbourhood.
    pub fn with_neighbourhood(mut self, neighbourhood: Neighbourhood) -> Self {
        self.neighbourhood = neighbourhood;
        self
    }

    /// Builder: IK postures per cell.
    pub fn with_postures_per_cell(mut self, n: usize) -> Self {
        self.postures_per_cell = n;
        self
    }

    /// Builder: motion checks on or off.
    pub fn with_motion_checks(mut self, on: bool) -> Self {
        self.motion_checks = on;
        self
    }

    /// Builder: safety margin.
    pub fn with_safety_margin(mut self, margin: f64) -> Self {
        self.safety_margin = margin;
        self
    }

    /// Builder: heuristic weight.
    pub fn with_heuristic_weight(mut self, weight: f64) -> Self {
        self.heuristic_weight = weight;
        self
    }

    /// Builder: smoothing on or off.
    pub fn with_smoothing(mut self, on: bool) -> Self {
        self.smoothing = on;
        self
    }

    /// Builder: checks in flight.
    pub fn with_max_in_flight(mut self, n: usize) -> Self {
        self.max_in_flight = n;
        self
    }
}

/// Where the wrist must go, in the arm model's world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReachTarget {
    /// Wrist centre goal.
    pub position: DVec3,
    /// Hand orientation goal, if any.
    pub orientation: Option<DQuat>,
    /// Accepted wrist distance from `position` (m).
    pub tolerance: f64,
}

impl ReachTarget {
    /// A position-only target with 1 cm tolerance.
    pub fn point(position: DVec3) -> Self {
        Self {
            position,
            orientation: None,
            tolerance: 0.01,
        }
    }
}

/// Why planning failed.
#[derive(Clone, Debug, PartialEq)]
pub enum PlanFailure {
    /// The arm model is unusable.
    InvalidModel(ArmModelError),
    /// The goal is NaN or infinite.
    NonFiniteGoal,
    /// The start posture is not finite or breaks a joint limit.
    InvalidStart,
    /// No posture of the arm puts the wrist on the goal.
    Unreachable(IkError),
    /// Every posture that reaches the goal collides.
    GoalInCollision,
    /// The start posture already collides.
    StartInCollision,
    /// The search exhausted every reachable cell: no path exists at this resolution.
    NoPath,
    /// The time limit ran out.
    TimeLimit,
    /// The node budget ran out.
    NodeBudget,
}

impl std::fmt::Display for PlanFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::InvalidModel(e) => write!(f, "invalid arm model: {e}"),
            Self::NonFiniteGoal => write!(f, "goal is not finite"),
            Self::InvalidStart => write!(f, "start posture is not finite or breaks a joint limit"),
            Self::Unreachable(e) => write!(f, "goal unreachable: {e}"),
            Self::GoalInCollision => write!(f, "every posture reaching the goal collides"),
            Self::StartInCollision => write!(f, "start posture collides"),
            Self::NoPath => write!(f, "no collision-free path exists at this step size"),
            Self::TimeLimit => write!(f, "time limit reached before a path was found"),
            Self::NodeBudget => write!(f, "node budget spent before a path was found"),
        }
    }
}

impl std::error::Error for PlanFailure {}

/// Where a planner stands.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum PlanStatus {
    /// No goal.
    #[default]
    Idle,
    /// Searching; call [`ReachPlanner::step`] again.
    Searching,
    /// A path was found: [`ReachPlanner::plan`].
    Found,
    /// Planning failed.
    Failed(PlanFailure),
}

/// The paper's Table 1 figures and more, for one planning query.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlanStats {
    /// Workspace nodes (cells) visited.
    pub visited_nodes: usize,
    /// Nodes on the solution path (before smoothing).
    pub solution_nodes: usize,
    /// Collision checks submitted (postures, motion samples included).
    pub collision_checks: usize,
    /// IK solves.
    pub ik_solves: usize,
    /// Planning time so far.
    pub elapsed: Duration,
}

impl PlanStats {
    /// The paper's "time per step": total time over visited nodes.
    pub fn time_per_step(&self) -> Duration {
        if self.visited_nodes == 0 {
            Duration::ZERO
        } else {
            self.elapsed / self.visited_nodes as u32
        }
    }
}

/// Bounded work for one [`ReachPlanner::step`] call.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepBudget {
    /// Most node expansions.
    pub max_expansions: usize,
    /// Most wall-clock time.
    pub max_time: Duration,
}

impl StepBudget {
    /// Effectively unbounded: run until done or failed.
    pub const UNLIMITED: Self = Self {
        max_expansions: usize::MAX,
        max_time: Duration::MAX,
    };
}

impl Default for StepBudget {
    fn default() -> Self {
        Self {
            max_expansions: 256,
            max_time: Duration::from_millis(2),
        }
    }
}

/// A found path: joint-space waypoints from the start posture to a posture on the goal,
/// executed by linear interpolation in joint space.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Plan {
    /// Waypoints, start first.
    pub waypoints: Vec<ArmPosture>,
}

impl Plan {
    /// The motion sampled so that no joint changes by more than `max_joint_step` between
    /// samples (start and end included).
    pub fn sample(&self, max_joint_step: f64) -> Vec<ArmPosture> {
        let mut out = Vec::new();
        for pair in self.waypoints.windows(2) {
            let n = (pair[0].max_abs_diff(&pair[1]) / max_joint_step).ceil().max(1.0) as usize;
            for i in 0..n {
                out.push(pair[0].lerp(&pair[1], i as f64 / n as f64));
            }
        }
        out.extend(self.waypoints.last().copied());
        out
    }

    /// Joint-space path length (rad).
    pub fn joint_length(&self) -> f64 {
        self.waypoints.windows(2).map(|w| w[0].distance(&w[1])).sum()
    }

    /// Wrist path length (m) of the executed motion.
    pub fn wrist_length(&self, model: &ArmModel) -> f64 {
        let samples = self.sample(0.01);
        samples
            .windows(2)
            .map(|w| model.wrist_position(&w[0]).distance(model.wrist_position(&w[1])))
            .sum()
    }
}

/// The incremental planner for one arm.
#[derive(Clone, Debug)]
pub struct ReachPlanner {
    model: ArmModel,
    config: PlannerConfig,
    status: PlanStatus,
    stats: PlanStats,
    plan: Option<Plan>,
}

impl ReachPlanner {
    /// A planner for `model`.
    pub fn new(model: ArmModel, config: PlannerConfig) -> Self {
        Self {
            model,
            config,
            status: PlanStatus::Idle,
            stats: PlanStats::default(),
            plan: None,
        }
    }

    /// The arm.
    pub fn model(&self) -> &ArmModel {
        &self.model
    }

    /// The settings.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// Changes the settings; takes effect at the next [`ReachPlanner::begin`].
    pub fn set_config(&mut self, config: PlannerConfig) {
        self.config = config;
    }

    /// Starts a new query from `start` to `target`, dropping any earlier one.
    pub fn begin(&mut self, start: ArmPosture, target: ReachTarget) {
        let _ = (start, target);
        todo!("planner work")
    }

    /// The goal changed mid-plan (or mid-motion): continue at once from `current` toward
    /// `target`, reusing what the search has learned.
    pub fn retarget(&mut self, current: ArmPosture, target: ReachTarget) {
        let _ = (current, target);
        todo!("planner work")
    }

    /// Does bounded work: submits checks, takes arrived verdicts, expands nodes.
    pub fn step(&mut self, backend: &mut dyn CollisionBackend, budget: StepBudget) -> &PlanStatus {
        let _ = (backend, budget);
        todo!("planner work")
    }

    /// Runs [`ReachPlanner::step`] until the query ends (for synchronous backends, or to wait on
    /// an asynchronous one).
    pub fn run_to_end(&mut self, backend: &mut dyn CollisionBackend) -> Result<&Plan, PlanFailure> {
        let _ = backend;
        todo!("planner work")
    }

    /// Re-checks the rest of the found path from waypoint `from` after obstacles moved; when it
    /// is blocked, replans from `current` toward the same target. Returns whether the path was
    /// still free.
    pub fn revalidate(
        &mut self,
        current: ArmPosture,
        from: usize,
        backend: &mut dyn CollisionBackend,
    ) -> bool {
        let _ = (current, from, backend);
        todo!("planner work")
    }

    /// Where the query stands.
    pub fn status(&self) -> &PlanStatus {
        &self.status
    }

    /// Figures for the current query.
    pub fn stats(&self) -> &PlanStats {
        &self.stats
    }

    /// The found path, once [`PlanStatus::Found`].
    pub fn plan(&self) -> Option<&Plan> {
        self.plan.as_ref()
    }

    /// Centres of the workspace cells visited so far (for debug drawing).
    pub fn visited_cells(&self) -> Vec<DVec3> {
        todo!("planner work")
    }
}
