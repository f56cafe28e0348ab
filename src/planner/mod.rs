//! The reach planner: a best-first search over a lazily discretised workspace for the wrist,
//! IK postures at each cell, collision checks through [`CollisionBackend`].
//!
//! ## Modes
//! [`PlannerMode::Paper`] is the paper's §3.2 procedure (steps 3–8), kept as the baseline: a
//! greedy best-first walk over the six face neighbours with backtracking, one IK posture per
//! cell, node-only collision checks. [`PlannerMode::Improved`] is a lazy weighted A* over the
//! 26-neighbourhood with an obstacle-aware heuristic, several IK postures per cell, bounded
//! joint steps, rigorous motion checks and shortcut smoothing, and RRT-Connect over the joints
//! ([`joint_space`]) beside it once it has visited a few hundred cells without a path, for the
//! ways round it cannot represent. Every improvement is a
//! [`PlannerConfig`] switch, and the paper's search honours the switches that make sense for it
//! (postures per cell, neighbourhood, motion checks), so each can be measured on its own.
//!
//! ## Incremental and asynchronous
//! [`ReachPlanner::step`] does bounded work and never waits for the collision backend: checks
//! are queued with a broker ([`motion::CheckBroker`]) that keeps up to `max_in_flight` in
//! flight and files verdicts as [`CollisionBackend::collect`] delivers them. With a
//! synchronous (CPU) backend one evaluation runs at a time and finishes within the call; with
//! an asynchronous one the best open cells are evaluated speculatively in parallel so that a
//! batch is always in flight while earlier verdicts are read back: a few at first, more with
//! each step a query takes ([`PlannerConfig::speculation_start`]). The smoother then checks
//! as many shortcut attempts at once ([`smoothing::Shortcutter::set_window`]).
//!
//! ## Safety
//! With `motion_checks` on, the whole joint-space motion between consecutive waypoints is
//! proven free at the model's real radius (see [`motion`]): samples are checked with capsules
//! inflated by `safety_margin` (at least 1 mm then) and spaced by a displacement bound. Verdicts
//! are cached per posture while the backend's epoch is unchanged; when it changes the search
//! restarts (or, for a found path, [`ReachPlanner::revalidate`] re-checks and repairs it), so
//! the arm is never sent along a path checked against an old scene.
//!
//! ## Failures
//! Every failure is a [`PlanStatus::Failed`] with a [`PlanFailure`], never a panic: an invalid
//! model, a non-finite goal, an invalid start and an unreachable goal are found by
//! [`ReachPlanner::begin`] itself; a start in collision and a goal whose every sampled IK
//! posture collides (at the inflated radius) by the first steps; then no path, time limit and
//! node budget with the statistics gathered so far.

pub mod grid;
pub mod joint_space;
pub mod motion;
pub mod search;
pub mod smoothing;

use std::f64::consts::TAU;
use std::sync::LazyLock;
use std::time::{Duration, Instant};

use bevy::math::{DQuat, DVec3};
use bevy::reflect::Reflect;

use crate::arm::{ArmModel, ArmModelError, ArmPosture, IkError, IkGoal, ReachIk};
use crate::collision::CollisionBackend;

use grid::WorkspaceGrid;
use joint_space::JointSpaceSearch;
use motion::{CheckBroker, CheckRadius, MotionCheck, MotionState, Verdict};
use search::{AStarSearch, Advance, CoveredPosture, GOAL_CELL, PaperSearch, SearchContext};
use smoothing::{MIN_JERK_PEAK_RATE, Shortcutter, SmoothStep, min_jerk, subdivide};

/// Which search the planner runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Reflect)]
pub enum PlannerMode {
    /// The paper's greedy best-first search over six face neighbours with backtracking and one
    /// IK posture per cell: the baseline.
    Paper,
    /// Weighted A* with the improvements switched on in [`PlannerConfig`].
    #[default]
    Improved,
}

/// Which cells neighbour a cell.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Reflect)]
pub enum Neighbourhood {
    /// The six face neighbours (the paper's).
    Six,
    /// Faces, edges and corners.
    #[default]
    TwentySix,
}

/// Planner settings; `Default` is the improved planner.
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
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
    /// Largest joint change (rad) allowed from one posture to the next when no posture of a
    /// cell is within `max_joint_step`: the one that changes least is tried then. Where the
    /// shoulder's first and third axes near alignment (abduction near π/2, reached from an
    /// arm raised overhead) a 5 cm wrist step turns shoulder flexion and rotation by more
    /// than `max_joint_step`, and without this the search must fill every cell around before
    /// it finds a way across. The motion is checked as any other, and the plan's waypoints are
    /// still cut to `max_joint_step`. Not above `max_joint_step` (0, say): off.
    pub relaxed_joint_step: f64,
    /// Check the interpolated motion between postures, not only the postures.
    pub motion_checks: bool,
    /// Extra capsule radius (m) checked around the arm, which also bounds how far apart motion
    /// samples may be.
    pub safety_margin: f64,
    /// A* weight on the heuristic (1 = optimal A*).
    pub heuristic_weight: f64,
    /// Cell sizes added to the A* heuristic (the improved mode's) of a cell whose wrist cannot
    /// see the goal: the capsule of the checking radius along its wrist's straight line to the
    /// goal overlaps an obstacle ([`CollisionBackend::capsule_blocked`]), tested once per
    /// cell, when it is first popped. A cell in the pocket under an overhang is then left for
    /// one that can see past its edge before the pocket is filled, at one line test per popped
    /// cell and no IK solve or check (0: off).
    pub sight_penalty: f64,
    /// Drop a shortcut over two or more waypoints without a check when the wrist's path along
    /// it, taken as the two chords through the wrist position halfway along its joint-space
    /// motion, is blocked at the checking radius ([`CollisionBackend::capsule_blocked`]): such
    /// a shortcut is almost always blocked, and found so only after a check or more. A filter,
    /// not a verdict: it may drop a free shortcut, never take a blocked one.
    pub shortcut_culling: bool,
    /// Shortcut and smooth the found path.
    pub smoothing: bool,
    /// After the shortcuts, passes that pull each interior waypoint part of the way towards
    /// the joint-space midpoint of its neighbours where that shortens the wrist's path, each
    /// move kept only once both motions it changes are proven free (0: off; needs
    /// `smoothing` and `motion_checks`). Shortcuts end at the search's waypoints, so a corner
    /// it turned at a cell centre stays there; a pass costs up to two motion checks for each
    /// pull that would shorten the path (two pulls at most per waypoint), and a pass that
    /// moves nothing ends them.
    pub relaxation_passes: usize,
    /// Most collision checks kept in flight with an asynchronous backend.
    pub max_in_flight: usize,
    /// Open cells an asynchronous backend's search evaluates at once in a query's first step
    /// (a synchronous backend's evaluates one, in true best-first order). Speculation mostly
    /// evaluates the siblings of the cell the search would take next, which an easy reach
    /// never needs; a hard one, exploring a pocket, profits from the breadth. So the width
    /// starts here and grows by [`PlannerConfig::speculation_growth`] each step, up to
    /// `max_in_flight`. With verdicts 2–3 frames late, over 300 seeded random tasks and the
    /// shared scenes it took 8 % fewer frames and 39 % fewer checks than the full width from
    /// the start (geometric means; 6–7 % and 38–39 % on 180 random tasks it was not tuned
    /// on), though a single hard task can go either way, by up to about 4×. The joint-space
    /// search ([`PlannerConfig::joint_space_samples`]) grows as many moves at once, half as
    /// many while the workspace search runs beside it.
    pub speculation_start: usize,
    /// Open cells added to the speculation width ([`PlannerConfig::speculation_start`]) at
    /// each step of a query.
    pub speculation_growth: usize,
    /// With a synchronous backend, check a motion's samples one at a time, the middle ones
    /// first, so that a blocked motion stops at its first blocked sample (an asynchronous
    /// backend still gets whole batches).
    pub fail_fast: bool,
    /// From every node nearer the goal than any before, try the straight motion to a goal
    /// posture before expanding further (the "connect" of RRT-Connect): open space is crossed
    /// in one motion instead of cell by cell. An attempt is skipped, without an IK solve or a
    /// check, when the wrist's straight line to the goal is blocked
    /// ([`CollisionBackend::capsule_blocked`]).
    pub goal_connect: bool,
    /// Lazy edges: the A* search checks only the postures it visits, not the motions between
    /// them; the found path is then certified motion by motion while it is shortcut, and if a
    /// motion of it is blocked the search runs again with every motion checked (reusing the
    /// cached verdicts). Needs `motion_checks` and `smoothing`; safety is unchanged, since no
    /// path is returned before each of its motions is proven free.
    pub lazy_edges: bool,
    /// Bound the motion of the three shoulder joints together, by the norm of their combined
    /// angular velocity instead of the sum of their rates
    /// ([`motion::MotionBound::with_coupled_shoulder`]): a tighter, still rigorous bound, so
    /// fewer motion samples.
    pub coupled_shoulder_bound: bool,
    /// Skip a wrist cell without solving IK or checking anything when the ball of the
    /// checking radius around its wrist position overlaps an obstacle
    /// ([`CollisionBackend::ball_blocked`]): every link capsule ending at the wrist contains
    /// that ball, so every posture there would be blocked anyway. The same test makes a goal
    /// inside an obstacle fail at once.
    pub wrist_culling: bool,
    /// File a posture as blocked without a check when the ball of the checking radius around
    /// its hand tip overlaps an obstacle, or, while the last check was blocked, when the
    /// capsule of the link it found blocked does ([`motion::CheckBroker::set_posture_culling`]);
    /// every posture the planner checks, motion samples included.
    pub posture_culling: bool,
    /// Before a motion interval is sampled more finely, try to prove it free by the convex
    /// hull each link's axis sweeps over it, grown by the checking radius
    /// ([`motion::CheckBroker::set_hull_checks`]; the exact and CPU and GPU depth backends
    /// answer it by exact geometry, [`CollisionBackend::hull_clear`]). A hull keeps the
    /// margin, so the search decides almost always as without: on every committed scene and
    /// 480 random tasks the paths are the same, with a tenth to a fifth fewer checks on the
    /// shared scenes.
    pub hull_checks: bool,
    /// For a position goal whose every posture collides with the hand as it starts (the hand
    /// keeps the start's wrist angles, `q4..q6`, all the way), look for a free goal posture
    /// with the wrist turned as well ([`goal_hand_angles`]), and when one is needed, turn the
    /// hand towards it along the way, by at most `max_joint_step` per cell. A goal in front of
    /// a wall or inside a shelf, where the straight hand would go through the back, is then
    /// reached instead of reported inside an obstacle. Where a goal posture with the start's
    /// hand is free, as on both shared scenes, nothing changes.
    pub hand_turning: bool,
    /// Search the joints as well: RRT-Connect from the start to the free goal postures
    /// ([`joint_space::JointSpaceSearch`]), drawing at most this many random postures (0:
    /// off), once the workspace search has visited `joint_space_after` cells without a path,
    /// or has ended without one. The workspace search cannot represent every way round (one
    /// wrist cell per step, a few swivels per cell, each within a joint step of the last), so
    /// it can report no path where one exists, or fill thousands of cells before it finds
    /// one. The two then take turns, a check each, until either finds a path; its motions are
    /// checked like the search's, and its path is smoothed like theirs. Needs
    /// `motion_checks`.
    pub joint_space_samples: usize,
    /// Cells the workspace search visits alone before the joint-space search
    /// ([`PlannerConfig::joint_space_samples`]) joins it. Most reaches need far fewer (the
    /// shared scenes 30 and 64), so they are planned as before. On 400 seeded random scenes,
    /// with the joint space searched beside them after 300 cells, the 99th percentile of the
    /// plan time fell from 21–24 ms to 6–9 ms (docs/performance.md); sooner gained little.
    pub joint_space_after: usize,
    /// Treat the safety margin as a preference: a query that finds no path keeping it (no
    /// path, the node budget spent, or every goal posture within the margin of an obstacle)
    /// is planned once more at the bare radius (the motion checks' 1 mm floor kept), and its
    /// statistics say so ([`PlanStats::margin_relaxed`]). Other planners succeed wherever the
    /// arm merely clears the obstacles; without this, a reach through a gap a little wider
    /// than the arm, or to a goal in a tight spot, fails although a collision-free motion
    /// exists. The time limit covers both attempts; each has its own node budget.
    pub margin_fallback: bool,
}

/// How many wrist-angle sets [`goal_hand_angles`] gives.
pub const GOAL_HAND_VARIANTS: usize = 75;

/// The `k`-th wrist-angle set (`q4`, `q5`, `q6`: pronation, flexion, deviation) that
/// [`PlannerConfig::hand_turning`] tries at the goal after the start's, for
/// `k < GOAL_HAND_VARIANTS` (each is clamped to the arm's limits when used): the combinations
/// of pronation 0, ±0.7, ±1.4, flexion 0, ±0.6, ±1.2 and deviation 0, 0.6, −0.35, the least
/// turned first (by the largest of the three angles, then their sum), since a hand turned
/// less is more natural and less in the way on the way there. The sets that share their
/// largest angle are tried as one tier, their goal postures nearest the natural swivel first.
pub fn goal_hand_angles(k: usize) -> [f64; 3] {
    static TABLE: LazyLock<Vec<[f64; 3]>> = LazyLock::new(|| {
        const PRONATION: [f64; 5] = [0.0, 0.7, -0.7, 1.4, -1.4];
        const FLEXION: [f64; 5] = [0.0, 0.6, -0.6, 1.2, -1.2];
        const DEVIATION: [f64; 3] = [0.0, 0.6, -0.35];
        let mut table: Vec<[f64; 3]> = FLEXION
            .iter()
            .flat_map(|&f| {
                PRONATION
                    .iter()
                    .flat_map(move |&p| DEVIATION.iter().map(move |&d| [p, f, d]))
            })
            .collect();
        let turn = |h: &[f64; 3]| (largest_turn(h), h.iter().map(|a| a.abs()).sum::<f64>());
        // Stable: ties keep the flexion-first order above.
        table.sort_by(|a, b| {
            turn(a)
                .partial_cmp(&turn(b))
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        table
    });
    TABLE[k % GOAL_HAND_VARIANTS]
}

/// The largest of a wrist-angle set's three angles (by magnitude): [`goal_hand_angles`] is
/// ordered by it first, and the sets that share it are tried as one tier.
fn largest_turn(hand: &[f64; 3]) -> f64 {
    hand.iter().fold(0.0f64, |m, a| m.max(a.abs()))
}

/// A search towards a goal posture with the hand turned gets this fraction of the node budget
/// before the next goal hand is tried.
const HAND_TRIES: usize = 10;

/// Goal postures asked for at once from an asynchronous backend.
const GOAL_BATCH: usize = 64;

/// Swivel angles tried per [`goal_hand_angles`] set when looking for a free goal posture with
/// the hand turned.
const GOAL_HAND_SWIVELS: usize = 24;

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
            relaxed_joint_step: 0.0,
            motion_checks: false,
            safety_margin: 0.0,
            smoothing: false,
            relaxation_passes: 0,
            fail_fast: false,
            goal_connect: false,
            lazy_edges: false,
            coupled_shoulder_bound: false,
            wrist_culling: false,
            posture_culling: false,
            hull_checks: false,
            hand_turning: false,
            joint_space_samples: 0,
            sight_penalty: 0.0,
            shortcut_culling: false,
            margin_fallback: false,
            ..Self::improved()
        }
    }

    /// The improved planner with the improvements that pay on the shared scenes on, plus two
    /// that pay on cluttered random scenes: goal connection (a fifth fewer checks and cells
    /// over 200 of them, the slowest tenth visiting half as many cells, for 1–2 % on the
    /// shared ones) and the relaxed joint step of 1.2 rad where no posture is within 0.6 (every
    /// one of those 200 solved instead of 194, the shared scenes unchanged); and hand turning,
    /// for goals that no posture reaches with the start's hand (nothing changes elsewhere).
    /// The sight penalty of one cell size takes the desk reach out from under the desk top
    /// sooner and the cube reach round the cube's far side with 31 checks where 0.25 took 49;
    /// the cube's search path is then longer (0.687 m against 0.674 m), which one relaxation
    /// pass more than makes up (0.663 m, and the desk's 0.745 m against 0.761 m), for fewer
    /// checks in all on both (56 and 78 against 58 and 83). Over 400 seeded random scenes the
    /// two together take 1.5 % more checks for wrist paths 3.2 % shorter (docs/performance.md,
    /// session 26). Shortcut culling takes the cube's query from 56 checks to 52 for the same
    /// path, and 0.97× the instructions with the exact backend, 0.88× with the CPU depth one;
    /// the desk's line tests find nothing to drop (1.01×), and over 716 random tasks it is
    /// even in instructions with the exact backend for 0.6 % fewer checks (docs/performance.md,
    /// session 27). Lazy edges are off (slower on the exact cube, with a longer path there,
    /// see docs/performance.md).
    ///
    /// The defaults were tuned on the shared scenes (see `benches/planner.rs`): a 5 cm step
    /// (the paper used 6 and 10 cm) keeps the number of cells small; a joint step of 0.6 rad
    /// lets the search leave the near-singular hanging arm, whose shoulder angles change fast
    /// per centimetre of wrist motion; weight 6 makes A* nearly greedy (against 3, it visits 30 %
    /// fewer cells on the desk and 10 % fewer on the cube, for a desk wrist path 5 % longer
    /// with the exact backend and the same elsewhere); fail-fast motion checks; a 1 cm
    /// margin halves the motion samples of backends without clearance compared with 5 mm;
    /// wrist-cell culling skips about half of the cube's visited cells and a fifth of the
    /// desk's before any IK solve, and posture culling files most of the desk's blocked
    /// postures (the hand tip in the desk top) without a check. Hull checks prove the motion
    /// intervals whose links slide along an obstacle without sampling them: 59 checks instead
    /// of 66 on the cube and 84 instead of 105 on the desk, the same paths (docs/performance.md,
    /// session 17).
    pub fn improved() -> Self {
        Self {
            mode: PlannerMode::Improved,
            step_size: 0.05,
            time_limit: Duration::from_millis(200),
            node_budget: 20_000,
            neighbourhood: Neighbourhood::TwentySix,
            postures_per_cell: 6,
            swivel_spacing: 0.25,
            max_joint_step: 0.6,
            relaxed_joint_step: 1.2,
            motion_checks: true,
            safety_margin: 0.01,
            heuristic_weight: 6.0,
            sight_penalty: 1.0,
            shortcut_culling: true,
            smoothing: true,
            relaxation_passes: 1,
            max_in_flight: 64,
            speculation_start: 12,
            speculation_growth: 1,
            fail_fast: true,
            goal_connect: true,
            lazy_edges: false,
            coupled_shoulder_bound: true,
            wrist_culling: true,
            posture_culling: true,
            hull_checks: true,
            hand_turning: true,
            joint_space_samples: 2_000,
            joint_space_after: 300,
            margin_fallback: true,
        }
    }

    /// Builder: [`PlannerConfig::margin_fallback`].
    pub fn with_margin_fallback(mut self, on: bool) -> Self {
        self.margin_fallback = on;
        self
    }

    /// Builder: [`PlannerConfig::joint_space_samples`].
    pub fn with_joint_space_samples(mut self, samples: usize) -> Self {
        self.joint_space_samples = samples;
        self
    }

    /// Builder: [`PlannerConfig::joint_space_after`].
    pub fn with_joint_space_after(mut self, cells: usize) -> Self {
        self.joint_space_after = cells;
        self
    }

    /// Builder: [`PlannerConfig::hand_turning`].
    pub fn with_hand_turning(mut self, on: bool) -> Self {
        self.hand_turning = on;
        self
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

    /// The margin (m) each link is inflated by in the planner's checks: the safety margin, and
    /// with motion checks at least [`MIN_MOTION_MARGIN`], without which a backend that does
    /// not measure clearance could prove no motion free.
    pub fn checking_margin(&self) -> f64 {
        if self.motion_checks {
            self.safety_margin.max(MIN_MOTION_MARGIN)
        } else {
            self.safety_margin
        }
    }

    /// Builder: largest joint change when no posture is within `max_joint_step`
    /// ([`PlannerConfig::relaxed_joint_step`]; 0 turns the fallback off).
    pub fn with_relaxed_joint_step(mut self, step: f64) -> Self {
        self.relaxed_joint_step = step;
        self
    }

    /// Builder: heuristic weight.
    pub fn with_heuristic_weight(mut self, weight: f64) -> Self {
        self.heuristic_weight = weight;
        self
    }

    /// Builder: [`PlannerConfig::shortcut_culling`].
    pub fn with_shortcut_culling(mut self, on: bool) -> Self {
        self.shortcut_culling = on;
        self
    }

    /// Builder: [`PlannerConfig::sight_penalty`].
    pub fn with_sight_penalty(mut self, cells: f64) -> Self {
        self.sight_penalty = cells;
        self
    }

    /// Builder: smoothing on or off.
    pub fn with_smoothing(mut self, on: bool) -> Self {
        self.smoothing = on;
        self
    }

    /// Builder: [`PlannerConfig::relaxation_passes`].
    pub fn with_relaxation_passes(mut self, passes: usize) -> Self {
        self.relaxation_passes = passes;
        self
    }

    /// Builder: fail-fast motion checks on or off.
    pub fn with_fail_fast(mut self, on: bool) -> Self {
        self.fail_fast = on;
        self
    }

    /// Builder: goal connection attempts on or off.
    pub fn with_goal_connect(mut self, on: bool) -> Self {
        self.goal_connect = on;
        self
    }

    /// Builder: lazy edges on or off.
    pub fn with_lazy_edges(mut self, on: bool) -> Self {
        self.lazy_edges = on;
        self
    }

    /// Builder: the coupled shoulder bound on or off.
    pub fn with_coupled_shoulder_bound(mut self, on: bool) -> Self {
        self.coupled_shoulder_bound = on;
        self
    }

    /// Builder: wrist-cell culling on or off.
    pub fn with_wrist_culling(mut self, on: bool) -> Self {
        self.wrist_culling = on;
        self
    }

    /// Builder: posture culling on or off.
    pub fn with_posture_culling(mut self, on: bool) -> Self {
        self.posture_culling = on;
        self
    }

    /// Builder: [`PlannerConfig::hull_checks`].
    pub fn with_hull_checks(mut self, on: bool) -> Self {
        self.hull_checks = on;
        self
    }

    /// Builder: checks in flight.
    pub fn with_max_in_flight(mut self, n: usize) -> Self {
        self.max_in_flight = n;
        self
    }

    /// Builder: [`PlannerConfig::speculation_start`] and
    /// [`PlannerConfig::speculation_growth`] (`(max_in_flight, 0)`: the full width at once).
    pub fn with_speculation(mut self, start: usize, growth: usize) -> Self {
        self.speculation_start = start;
        self.speculation_growth = growth;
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

    /// The IK goal of the exact position (and the orientation, if any).
    pub fn ik_goal(&self) -> IkGoal {
        match self.orientation {
            Some(orientation) => IkGoal::Pose {
                position: self.position,
                orientation,
            },
            None => IkGoal::Position(self.position),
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
#[derive(Clone, Copy, Debug, Default, PartialEq, Reflect)]
pub struct PlanStats {
    /// Workspace nodes (cells) visited.
    pub visited_nodes: usize,
    /// Nodes on the solution path (before smoothing).
    pub solution_nodes: usize,
    /// Collision checks submitted (postures, motion samples included).
    pub collision_checks: usize,
    /// IK solves: postures solved into joint angles. A cell's alternative swivel that
    /// posture culling rules out from the elbow circle alone, before its angles, is not one.
    pub ik_solves: usize,
    /// Random postures drawn by the joint-space search
    /// ([`PlannerConfig::joint_space_samples`]); 0 when it did not run. They count against
    /// the node budget with the visited nodes.
    pub joint_space_samples: usize,
    /// Whether the path came from the joint-space search rather than the workspace search.
    pub joint_space_path: bool,
    /// Whether no path kept the safety margin and the query was planned again at the bare
    /// radius ([`PlannerConfig::margin_fallback`]); the counts include both attempts.
    pub margin_relaxed: bool,
    /// Planning time so far, the query's set-up in [`ReachPlanner::begin`] or
    /// [`ReachPlanner::retarget`] (the goal's IK postures among it) included; a repair that
    /// [`ReachPlanner::revalidate`] starts counts from its first step.
    pub elapsed: Duration,
    /// Planning time until the search handed its path to the smoother (or, with smoothing
    /// off, returned it); `None` before that, and again after obstacles moved mid-query.
    /// Planners such as VAMP and OMPL report their planning time apart from their path
    /// simplification, so this, not [`PlanStats::elapsed`], is the figure to set beside
    /// theirs. A lazy search's path is handed over unproven (the smoother certifies it); one
    /// found broken is searched for again, and this then counts to the last path.
    pub search_elapsed: Option<Duration>,
    /// Collision checks submitted until the search handed over its path (see
    /// [`PlanStats::search_elapsed`]); 0 before that.
    pub search_checks: usize,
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
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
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
            let n = (pair[0].max_abs_diff(&pair[1]) / max_joint_step)
                .ceil()
                .max(1.0) as usize;
            for i in 0..n {
                out.push(pair[0].lerp(&pair[1], i as f64 / n as f64));
            }
        }
        out.extend(self.waypoints.last().copied());
        out
    }

    /// Joint-space path length (rad).
    pub fn joint_length(&self) -> f64 {
        self.waypoints
            .windows(2)
            .map(|w| w[0].distance(&w[1]))
            .sum()
    }

    /// Wrist path length (m) of the executed motion.
    pub fn wrist_length(&self, model: &ArmModel) -> f64 {
        let samples = self.sample(0.01);
        samples
            .windows(2)
            .map(|w| {
                model
                    .wrist_position(&w[0])
                    .distance(model.wrist_position(&w[1]))
            })
            .sum()
    }

    /// Path length in the max-norm (rad): the sum over segments of the largest joint change,
    /// the length the timing runs along (so that it bounds every joint's speed).
    pub fn max_norm_length(&self) -> f64 {
        self.waypoints
            .windows(2)
            .map(|w| w[0].max_abs_diff(&w[1]))
            .sum()
    }

    /// Duration (s) of the minimum-jerk execution ([`Plan::posture_at`]) whose fastest joint
    /// peaks at `max_joint_speed` rad/s.
    pub fn min_jerk_duration(&self, max_joint_speed: f64) -> f64 {
        if !(max_joint_speed.is_finite() && max_joint_speed > 0.0) {
            return 0.0;
        }
        MIN_JERK_PEAK_RATE * self.max_norm_length() / max_joint_speed
    }

    /// Where along the path (max-norm arc length, rad) a minimum-jerk execution lasting
    /// `duration` seconds is at time `t`: it starts and ends at rest.
    fn arc_at(&self, t: f64, duration: f64) -> f64 {
        let tau = if duration > 0.0 { t / duration } else { 1.0 };
        self.max_norm_length() * min_jerk(tau)
    }

    /// The posture at time `t` (s) of the executed motion timed by minimum jerk over
    /// `duration` seconds: the same joint-space path as [`Plan::sample`], smoothly timed.
    pub fn posture_at(&self, t: f64, duration: f64) -> ArmPosture {
        let (segment, frac) = self.locate(self.arc_at(t, duration));
        match (self.waypoints.get(segment), self.waypoints.get(segment + 1)) {
            (Some(a), Some(b)) => a.lerp(b, frac),
            (Some(a), None) => *a,
            _ => ArmPosture::ZERO,
        }
    }

    /// The waypoint index the motion at time `t` has last passed (for
    /// [`ReachPlanner::revalidate`]'s `from`, use this plus one).
    pub fn segment_at(&self, t: f64, duration: f64) -> usize {
        self.locate(self.arc_at(t, duration)).0
    }

    fn locate(&self, arc: f64) -> (usize, f64) {
        let mut left = arc.max(0.0);
        for (i, w) in self.waypoints.windows(2).enumerate() {
            let len = w[0].max_abs_diff(&w[1]);
            if left <= len {
                return (i, if len > 0.0 { left / len } else { 1.0 });
            }
            left -= len;
        }
        (self.waypoints.len().saturating_sub(1), 0.0)
    }
}

/// The search a query runs.
#[derive(Clone, Debug)]
enum Search {
    Paper(Box<PaperSearch>),
    AStar(AStarSearch),
}

/// The start and goal checks before a search: the start must be free at the model's real
/// radius, and some goal posture free at the inflated one.
#[derive(Clone, Debug)]
struct Prepare {
    goal_postures: Vec<ArmPosture>,
    goal_next: usize,
    goal_free: bool,
    /// The goal, for the postures with the hand turned, made only once every posture before
    /// them collides.
    goal: IkGoal,
    /// The swivel those are sampled around: the natural goal posture's.
    swivel: f64,
    /// How many of `goal_postures` keep the start's hand (the first ones).
    straight: usize,
    /// The next [`goal_hand_angles`] set, and how many are tried (0 without
    /// [`PlannerConfig::hand_turning`]).
    hand_next: usize,
    hand_end: usize,
    /// Why the search with an earlier goal hand failed, reported if no other goal hand is
    /// left to try (rather than `GoalInCollision`, which is not so).
    earlier_failure: Option<PlanFailure>,
}

impl Prepare {
    /// The scan of `goal_postures` (those with the start's hand, sampled around `swivel`),
    /// then of `hand_end` wrist-angle sets.
    fn new(goal: IkGoal, goal_postures: Vec<ArmPosture>, swivel: f64, hand_end: usize) -> Self {
        Self {
            straight: goal_postures.len(),
            goal_postures,
            goal_next: 0,
            goal_free: false,
            goal,
            swivel,
            hand_next: 0,
            hand_end,
            earlier_failure: None,
        }
    }

    /// Adds the goal postures of the next tier of wrist-angle sets (those turned by the same
    /// largest angle, [`goal_hand_angles`]) that differ from `start`'s hand, the elbow nearest
    /// the natural goal posture's first; `false` when there is none left.
    ///
    /// Within a tier, the swivel comes before the hand: a goal posture whose elbow must swing
    /// far from where the arm would naturally put it is one the search, which keeps the
    /// swivel near the previous posture's, reaches only by rerouting the elbow. Under an
    /// overhead board the least turned hand's free postures have the arm raised sideways,
    /// 1.6 rad of swivel away, and a search towards each of three such hands spent its whole
    /// share of the node budget before a hand of the same tier, free with the elbow 1.0 rad
    /// away, was tried and reached (7,100 cells in all; in this order, 1,100).
    fn add_turned_hand(&mut self, model: &ArmModel, start: &ArmPosture) -> bool {
        if self.hand_next >= self.hand_end {
            return false;
        }
        let Ok(ik) = ReachIk::new(model, &self.goal) else {
            return false;
        };
        // (swivel distance from the natural posture's, order of finding, posture).
        let mut found: Vec<(f64, usize, ArmPosture)> = Vec::new();
        while self.hand_next < self.hand_end {
            let tier = largest_turn(&goal_hand_angles(self.hand_next));
            while self.hand_next < self.hand_end
                && largest_turn(&goal_hand_angles(self.hand_next)) == tier
            {
                let ik = ik
                    .clone()
                    .with_hand_angles(goal_hand_angles(self.hand_next));
                self.hand_next += 1;
                for phi in ik.alternatives(self.swivel, 0.26, GOAL_HAND_SWIVELS) {
                    if let Some(q) = ik.feasible_posture(phi)
                        && q.0[4..] != start.0[4..]
                    {
                        let gap = (phi - self.swivel).rem_euclid(TAU);
                        found.push((gap.min(TAU - gap), found.len(), q));
                    }
                }
            }
            if !found.is_empty() {
                // Ties (the same swivel) keep the less turned hand first.
                found.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                self.goal_postures
                    .extend(found.into_iter().map(|(_, _, q)| q));
                return true;
            }
        }
        false
    }
}

/// Re-checking a found path after the obstacles moved.
#[derive(Clone, Debug)]
struct Validate {
    current: ArmPosture,
    /// The waypoint the arm goes on to from `current`: the checks start with that motion.
    from: usize,
    checks: Vec<MotionCheck>,
    /// The path under test, withheld from [`ReachPlanner::plan`] until it is confirmed.
    plan: Plan,
}

/// Where the query's work stands.
#[derive(Clone, Debug, Default)]
enum Phase {
    #[default]
    Idle,
    Prepare(Prepare),
    Search(Box<Search>),
    Smooth(Box<Shortcutter>),
    /// The joint-space search alone, after the workspace search ended without a path.
    JointSpace(Box<JointSpaceSearch>),
    Validate(Validate),
    Done,
}

/// Most lazy searches per query before the search checks every motion: each broken lazy path
/// teaches the next search one blocked move.
const MAX_LAZY_SEARCHES: usize = 4;

/// How many rounds of [`ReachPlanner::step`]'s loop go by between readings of the clock.
const CLOCK_ROUNDS: u32 = 8;

/// Most goal postures sampled to decide that every goal posture collides.
const MAX_GOAL_SAMPLES: usize = 64;

/// Goal postures for the "goal inside an obstacle" test, nearest the start's swivel first so
/// that a free one is usually found with the first check, and that swivel.
fn goal_postures(
    model: &ArmModel,
    goal: &IkGoal,
    start: &ArmPosture,
    swivel_spacing: f64,
) -> Result<(Vec<ArmPosture>, f64), IkError> {
    let ik = ReachIk::new(model, goal)?;
    let natural = ik.solve(Some(start))?;
    let mut postures = vec![natural];
    let reference = ik.swivel_of(&natural);
    for phi in ik.alternatives(reference, swivel_spacing.max(0.05), MAX_GOAL_SAMPLES) {
        if let Some(q) = ik.feasible_posture(phi)
            && postures.iter().all(|g| g.max_abs_diff(&q) > 1e-9)
        {
            postures.push(q);
        }
    }
    Ok((postures, reference))
}

/// A point within `target`'s tolerance (at 0.9 of it, along one of the 26 grid directions)
/// whose wrist ball at the checking radius is clear, with the tolerance left around it, for a
/// goal whose own ball is not: a goal 5 cm above a table top with a 4.5 cm link radius and
/// a 1 cm margin. `None` when none is, or when the wrist ball at the link's real radius is
/// blocked at the goal itself (then the goal is inside an obstacle).
fn goal_within_tolerance(
    ctx: &SearchContext,
    backend: &dyn CollisionBackend,
) -> Option<ReachTarget> {
    let target = ctx.target;
    let real = ctx.model.link_radius as f32;
    if target.tolerance <= 0.0 || backend.ball_blocked(target.position.as_vec3(), real) {
        return None;
    }
    let shift = 0.9 * target.tolerance;
    WorkspaceGrid::offsets(Neighbourhood::TwentySix)
        .iter()
        .map(|off| target.position + off.as_dvec3().normalize() * shift)
        .find(|p| !ctx.wrist_blocked(backend, *p))
        .map(|position| ReachTarget {
            position,
            tolerance: target.tolerance - shift,
            ..target
        })
}

/// The incremental planner for one arm.
#[derive(Clone, Debug)]
pub struct ReachPlanner {
    model: ArmModel,
    config: PlannerConfig,
    status: PlanStatus,
    stats: PlanStats,
    plan: Option<Plan>,
    ctx: Option<SearchContext>,
    phase: Phase,
    start: ArmPosture,
    checks_base: usize,
    /// Whether the backend of the last step answered at once.
    synchronous: bool,
    /// The start of the current search with its cover, for the eager search that follows a
    /// lazy path found broken.
    search_start: Option<CoveredPosture>,
    /// Lazy searches run for the current query (see [`MAX_LAZY_SEARCHES`]).
    lazy_searches: usize,
    /// While the search turns the hand towards a goal posture's ([`PlannerConfig::hand_turning`]):
    /// the goal-posture scan to go on with, past that hand, if the search fails, and the cells
    /// visited when that search began.
    hand_retry: Option<(Prepare, usize)>,
    /// The joint-space search taking turns with the workspace search
    /// ([`PlannerConfig::joint_space_after`]).
    joint_space: Option<Box<JointSpaceSearch>>,
    /// Whether this query has started a joint-space search (it gets one).
    joint_space_started: bool,
    /// Whether the joint-space search has the next turn.
    joint_space_turn: bool,
    /// Turns owed to the joint-space search for candidate postures the workspace search
    /// culled without a round of their own ([`CheckBroker::culled_unasked`]), and how many
    /// such culls were counted so far.
    joint_space_debt: usize,
    joint_space_culls_seen: usize,
    /// Steps taken in the current query, which widen its speculation
    /// ([`PlannerConfig::speculation_growth`]).
    query_steps: usize,
    /// The target of the last [`ReachPlanner::begin`] or [`ReachPlanner::retarget`], which a
    /// query planned again at the bare radius aims at ([`PlannerConfig::margin_fallback`]).
    query_target: ReachTarget,
    /// Whether the current query plans at the bare radius, and the counts of its attempt
    /// that kept the margin.
    margin_relaxed: bool,
    carried: PlanStats,
    /// When the current [`ReachPlanner::step`] began, and the planning time spent before it:
    /// the clock that [`PlanStats::search_elapsed`] is read from.
    step_clock: Option<(Instant, Duration)>,
    /// The partial path's waypoints an arm has executed ([`ReachPlanner::keep_executed`]).
    executed: Vec<ArmPosture>,
    /// Where the arm rejoins a plan that revalidation confirmed ([`ReachPlanner::rejoin_at`]).
    rejoin: Option<usize>,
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
            ctx: None,
            phase: Phase::Idle,
            start: ArmPosture::ZERO,
            checks_base: 0,
            synchronous: true,
            search_start: None,
            lazy_searches: 0,
            hand_retry: None,
            joint_space: None,
            joint_space_started: false,
            joint_space_turn: false,
            joint_space_debt: 0,
            joint_space_culls_seen: 0,
            query_steps: 0,
            query_target: ReachTarget::point(DVec3::ZERO),
            margin_relaxed: false,
            carried: PlanStats::default(),
            step_clock: None,
            executed: Vec::new(),
            rejoin: None,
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
        self.ctx = None;
        self.new_query(start, target);
    }

    /// The goal changed mid-plan (or mid-motion): continue at once from `current` toward
    /// `target`, reusing the collision verdicts cached while the backend's epoch is unchanged.
    ///
    /// The search starts as a fresh query from `current` would, on a grid anchored at its
    /// wrist; checks the previous query had asked for and not yet submitted are dropped.
    pub fn retarget(&mut self, current: ArmPosture, target: ReachTarget) {
        self.new_query(current, target);
    }

    /// Tells the planner how far an arm that executes the partial path while it is planned
    /// ("planning and execution", [`ReachPlanner::partial_path`]) has got: the waypoints it
    /// has `passed`, start first, and the one it is `heading` towards. The smoother then keeps
    /// the found path as it is along the prefix it shares with them and smooths only the
    /// rest, so the arm carries on along the plan. Otherwise a shortcut from an earlier
    /// waypoint, or a waypoint relaxed away, would leave the arm off the plan, and it would go
    /// back along its proven way to where the plan leaves the search's path.
    /// [`ReachPlanner::begin`], [`ReachPlanner::retarget`] and [`ReachPlanner::revalidate`]
    /// forget it.
    pub fn keep_executed(&mut self, passed: &[ArmPosture], heading: Option<ArmPosture>) {
        self.executed.clear();
        self.executed.extend_from_slice(passed);
        self.executed.extend(heading);
    }

    /// A query asked for by the caller, which tries to keep the margin first.
    fn new_query(&mut self, start: ArmPosture, target: ReachTarget) {
        let t0 = Instant::now();
        self.executed.clear();
        self.query_target = target;
        self.margin_relaxed = false;
        self.carried = PlanStats::default();
        self.start_query(start, target);
        // The goal's postures are made here, outside any step: planning time all the same.
        self.stats.elapsed += t0.elapsed();
    }

    /// A joint-space search from the current search's start, if this query may have one
    /// ([`PlannerConfig::joint_space_samples`]) and has not had it yet.
    fn start_joint_space(&mut self, failure: PlanFailure) -> Option<Box<JointSpaceSearch>> {
        let (ctx, start) = (self.ctx.as_mut()?, self.search_start?);
        let samples = ctx.config.joint_space_samples;
        if self.joint_space_started || samples == 0 || !ctx.checks_motion() {
            return None;
        }
        self.joint_space_started = true;
        Some(Box::new(JointSpaceSearch::new(
            ctx, start, samples, failure,
        )))
    }

    /// While the workspace search runs: starts the joint-space search beside it once it has
    /// visited [`PlannerConfig::joint_space_after`] cells, and gives that search every other
    /// turn. `Some` when this round's work was the joint-space search's; `None` leaves the
    /// round to the workspace search.
    fn advance_joint_space_beside(&mut self, backend: &dyn CollisionBackend) -> Option<Advance> {
        // Half the speculation width: the workspace search shares the checks in flight.
        let lanes = self.parallel_evaluations().div_ceil(2);
        let ctx = self.ctx.as_mut()?;
        let Some(joint_space) = self.joint_space.as_mut() else {
            self.joint_space_turn = false;
            if ctx.visited_nodes < ctx.config.joint_space_after {
                return None;
            }
            (self.joint_space_debt, self.joint_space_culls_seen) = (0, ctx.broker.culled_unasked);
            self.joint_space = Some(self.start_joint_space(PlanFailure::NoPath)?);
            return Some(Advance::Progressed);
        };
        // Turns alternate: this round is the joint-space search's if the last one was not.
        // A candidate posture that the workspace search culled before its motion check took
        // no round of its own; the joint-space search gets the turn it would have had, so
        // that its share stays a round per candidate evaluated.
        let culls = ctx.broker.culled_unasked;
        self.joint_space_debt += culls.saturating_sub(self.joint_space_culls_seen);
        self.joint_space_culls_seen = culls;
        self.joint_space_turn = !self.joint_space_turn;
        if self.joint_space_turn {
            if self.joint_space_debt == 0 {
                return None;
            }
            self.joint_space_debt -= 1;
            self.joint_space_turn = false;
        }
        match joint_space.advance(ctx, backend, lanes) {
            Advance::Found(path) => {
                self.joint_space = None;
                self.stats.joint_space_path = true;
                self.found(path);
                Some(Advance::Progressed)
            }
            // The workspace search goes on alone.
            Advance::Failed(_) => {
                self.joint_space = None;
                None
            }
            Advance::Progressed => Some(Advance::Progressed),
            // Waiting on verdicts: the workspace search's turn.
            Advance::Stalled => None,
        }
    }

    /// Ends the query with `failure` from a workspace search, unless the joint-space search
    /// may still find a path ([`PlannerConfig::joint_space_samples`]): it goes on alone.
    fn fail_or_fall_back(&mut self, failure: PlanFailure) {
        if !matches!(failure, PlanFailure::NoPath | PlanFailure::NodeBudget) {
            return self.fail(failure);
        }
        let search = match self.joint_space.take() {
            Some(mut search) => {
                search.set_search_failure(failure.clone());
                Some(search)
            }
            None => self.start_joint_space(failure.clone()),
        };
        match search {
            Some(search) => self.phase = Phase::JointSpace(search),
            None => self.fail(failure),
        }
    }

    /// Continues with a found path whose motions are proven: smoothing, or the plan.
    fn found(&mut self, path: Vec<CoveredPosture>) {
        // The search is over: the checks it asked for and the broker has not submitted yet
        // would only take the smoother's room. With verdicts 2–3 frames late about 20 are
        // queued when a path is found; dropping them took 0.97× the checks over 482 seeded
        // tasks. A motion check that still wants one of them asks again.
        if let Some(ctx) = self.ctx.as_mut() {
            ctx.broker.drop_queued();
        }
        self.stats.solution_nodes = path.len();
        self.note_search_done();
        match self.ctx.as_ref() {
            Some(ctx) if ctx.config.smoothing && ctx.checks_motion() && path.len() > 2 => {
                let held = shared_prefix(&path, &self.executed);
                let smoother = ctx.smoother(Shortcutter::new(path).holding(held));
                self.phase = Phase::Smooth(Box::new(smoother));
            }
            _ => self.finish(path),
        }
    }

    /// Records [`PlanStats::search_elapsed`] and `search_checks`: a search has its path.
    fn note_search_done(&mut self) {
        if let Some((t0, spent_before)) = self.step_clock {
            self.refresh_stats();
            self.stats.search_elapsed = Some(spent_before + t0.elapsed());
            self.stats.search_checks = self.stats.collision_checks;
        }
    }

    fn fail(&mut self, failure: PlanFailure) {
        let no_path_keeps_the_margin = matches!(
            failure,
            PlanFailure::NoPath | PlanFailure::NodeBudget | PlanFailure::GoalInCollision
        );
        if no_path_keeps_the_margin
            && self.config.margin_fallback
            && !self.margin_relaxed
            && sanitized(self.config).safety_margin > 0.0
        {
            // Plan again at the bare radius, from the same start towards the asked target,
            // the counts so far carried over (the time so far is the step's to add).
            self.refresh_stats();
            self.carried = self.stats;
            self.margin_relaxed = true;
            let (start, target) = (self.start, self.query_target);
            self.start_query(start, target);
            self.refresh_stats();
            return;
        }
        self.status = PlanStatus::Failed(failure);
        self.phase = Phase::Done;
        self.plan = None;
    }

    /// Validates a query and sets up its first phase; reuses the collision broker (its cache)
    /// of the current query when there is one.
    fn start_query(&mut self, start: ArmPosture, target: ReachTarget) {
        self.stats = PlanStats::default();
        self.query_steps = 0;
        self.plan = None;
        self.rejoin = None;
        self.hand_retry = None;
        self.joint_space = None;
        self.joint_space_started = false;
        self.start = start;
        let mut config = sanitized(self.config);
        if self.margin_relaxed {
            config.safety_margin = 0.0;
        }
        if let Err(e) = self.model.validate() {
            return self.fail(PlanFailure::InvalidModel(e));
        }
        let finite_goal = target.position.is_finite()
            && target.tolerance.is_finite()
            && target.tolerance >= 0.0
            && target.orientation.is_none_or(|q| q.is_finite());
        if !finite_goal {
            return self.fail(PlanFailure::NonFiniteGoal);
        }
        if !start.is_finite() || !self.model.within_limits(&start, 1e-9) {
            return self.fail(PlanFailure::InvalidStart);
        }
        let goal = target.ik_goal();
        let (goal_postures, reference) =
            match goal_postures(&self.model, &goal, &start, config.swivel_spacing) {
                Ok(found) => found,
                Err(e) => return self.fail(PlanFailure::Unreachable(e)),
            };
        let start_wrist = self.model.wrist_position(&start);
        let grid = WorkspaceGrid::new(&self.model, start_wrist, config.step_size);
        // A new query is a new context on the new start's grid, as a fresh planner's would
        // be; only the collision broker, with its cache, is kept from the current query. Its
        // verdicts are those the backend would give again (same postures, same epoch), so with
        // a synchronous backend, between queries, the search makes exactly a fresh query's
        // decisions and asks the backend for at most as many checks. With late verdicts, the
        // checks still in flight and the verdicts already known change the order in which
        // speculative evaluations finish, so it may search otherwise. (Kept on the old grid
        // with the old query's learned obstacle cells, as before session 26, a goal changed
        // mid-motion was searched from a wrist off the cells' centres: over eight new goals on
        // each shared scene that took more checks than a fresh query in 9 of the 16 reaches,
        // up to 3×, and fewer in 4; docs/performance.md.)
        let broker = match self
            .ctx
            .take()
            .filter(|c| c.config == config && c.model == self.model)
        {
            Some(ctx) => {
                let mut broker = ctx.broker;
                // The old query's checks asked for and not yet submitted are not this one's.
                broker.drop_queued();
                broker
            }
            None => CheckBroker::new(
                self.model.clone(),
                config.checking_margin(),
                config.max_in_flight,
            ),
        };
        let ctx = SearchContext::new(self.model.clone(), config, grid, target, broker);
        self.checks_base = ctx.broker.submitted;
        self.ctx = Some(ctx);
        let turned_hands = if config.hand_turning && target.orientation.is_none() {
            GOAL_HAND_VARIANTS
        } else {
            0
        };
        self.phase = Phase::Prepare(Prepare::new(goal, goal_postures, reference, turned_hands));
        self.status = PlanStatus::Searching;
    }

    /// Does bounded work: submits checks, takes arrived verdicts, expands nodes.
    pub fn step(&mut self, backend: &mut dyn CollisionBackend, budget: StepBudget) -> &PlanStatus {
        if self.status != PlanStatus::Searching || self.ctx.is_none() {
            return &self.status;
        }
        let t0 = Instant::now();
        self.synchronous = backend.is_synchronous();
        self.query_steps += 1;
        let parallel = self.parallel_evaluations();
        if let Phase::Search(search) = &mut self.phase
            && let Search::AStar(s) = search.as_mut()
        {
            s.set_parallel(parallel);
        }
        if let Some(ctx) = self.ctx.as_mut() {
            let one_at_a_time = self.synchronous && ctx.config.fail_fast;
            ctx.broker
                .set_request_batch(if one_at_a_time { 1 } else { usize::MAX });
        }
        let moved = self
            .ctx
            .as_mut()
            .is_some_and(|ctx| ctx.broker.sync_epoch(backend));
        if moved {
            self.on_obstacles_moved();
        }
        let visited_before = self.ctx.as_ref().map_or(0, |c| c.nodes_spent());
        let time_limit = self.config.time_limit;
        let spent_before = self.stats.elapsed;
        self.step_clock = Some((t0, spent_before));
        let mut rounds = 0u32;
        while let Some(ctx) = self.ctx.as_mut() {
            rounds += 1;
            ctx.broker.collect(backend);
            let advance = self.advance_phase(&*backend);
            let Some(ctx) = self.ctx.as_mut() else {
                break;
            };
            let culled = ctx.broker.flush(backend);
            let (visited, outstanding) = (ctx.nodes_spent(), ctx.broker.outstanding());
            self.refresh_stats();
            if self.status != PlanStatus::Searching {
                break;
            }
            if visited >= self.config.node_budget {
                self.fail(PlanFailure::NodeBudget);
                break;
            }
            if visited.saturating_sub(visited_before) >= budget.max_expansions {
                break;
            }
            // With a CPU backend a round is about one check, and a reading of the clock
            // (about 40 ns on a VM) costs a few per cent of that: read it in the first round
            // and then every few. Stalled rounds are no exception: with a synchronous backend
            // and one check at a time, nearly every round stalls on the verdict the next one
            // collects, so reading on each of them read the clock for every check.
            if rounds % CLOCK_ROUNDS == 1 {
                let spent = t0.elapsed();
                if spent_before + spent >= time_limit {
                    // A path found is not lost to the limit while it is being smoothed: the
                    // part smoothed so far and the rest of it are proven.
                    let proven = match &self.phase {
                        Phase::Smooth(smoother) => smoother.proven_so_far(),
                        _ => None,
                    };
                    match proven {
                        Some(path) => self.finish(path),
                        None => self.fail(PlanFailure::TimeLimit),
                    }
                    break;
                }
                if spent >= budget.max_time {
                    break;
                }
            }
            // Stalled on verdicts: go on while some are known now (filed by the broker itself)
            // or, with a synchronous backend, are about to be collected.
            if advance == Advance::Stalled
                && culled == 0
                && !(backend.is_synchronous() && outstanding > 0)
            {
                break;
            }
        }
        self.stats.elapsed = spent_before + t0.elapsed();
        self.step_clock = None;
        self.refresh_stats();
        &self.status
    }

    /// One evaluation at a time when verdicts come at once (the true best-first order);
    /// otherwise enough to keep a batch in flight while earlier verdicts are read back,
    /// widening with the steps the query has taken ([`PlannerConfig::speculation_start`]).
    fn parallel_evaluations(&self) -> usize {
        if self.synchronous {
            return 1;
        }
        let growth = self
            .config
            .speculation_growth
            .saturating_mul(self.query_steps.saturating_sub(1));
        self.config
            .speculation_start
            .saturating_add(growth)
            .clamp(1, self.config.max_in_flight.max(1))
    }

    fn refresh_stats(&mut self) {
        let carried = self.carried;
        self.stats.margin_relaxed = self.margin_relaxed;
        if let Some(ctx) = &self.ctx {
            self.stats.visited_nodes = carried.visited_nodes + ctx.visited_nodes;
            self.stats.joint_space_samples = carried.joint_space_samples + ctx.joint_space_samples;
            self.stats.ik_solves = carried.ik_solves + ctx.ik_solves;
            self.stats.collision_checks =
                carried.collision_checks + ctx.broker.submitted - self.checks_base;
        }
    }

    /// The backend's epoch changed while working: what was checked is void.
    fn on_obstacles_moved(&mut self) {
        let Some(ctx) = self.ctx.as_mut() else {
            return;
        };
        ctx.forget_obstacle_cells();
        ctx.blocked_moves.clear();
        let target = ctx.target;
        match &self.phase {
            Phase::Validate(v) => {
                // Start the validation over against the new scene.
                let (current, from, plan) = (v.current, v.from, v.plan.clone());
                let checks = self.validation_checks(&plan, current, from);
                self.phase = Phase::Validate(Validate {
                    current,
                    from,
                    checks,
                    plan,
                });
            }
            Phase::Prepare(_) | Phase::Search(_) | Phase::Smooth(_) | Phase::JointSpace(_) => {
                let stats = self.stats;
                self.start_query(self.start, target);
                // The counts go on; the path the search had handed over is void.
                self.stats = PlanStats {
                    search_elapsed: None,
                    search_checks: 0,
                    ..stats
                };
            }
            Phase::Idle | Phase::Done => {}
        }
    }

    fn validation_checks(&self, plan: &Plan, current: ArmPosture, from: usize) -> Vec<MotionCheck> {
        let Some(ctx) = &self.ctx else {
            return Vec::new();
        };
        let motion = ctx.checks_motion();
        let mut checks = Vec::new();
        let rest = &plan.waypoints[from.min(plan.waypoints.len())..];
        if let Some(first) = rest.first() {
            checks.push(MotionCheck::new(current, None, *first, motion));
        } else {
            checks.push(MotionCheck::posture(current));
        }
        for w in rest.windows(2) {
            checks.push(MotionCheck::new(w[0], None, w[1], motion));
        }
        checks
    }

    /// Advances the current phase by one bounded piece of work.
    fn advance_phase(&mut self, backend: &dyn CollisionBackend) -> Advance {
        if matches!(self.phase, Phase::Search(_))
            && let Some(advance) = self.advance_joint_space_beside(backend)
        {
            return advance;
        }
        // The width a search started in this round evaluates at once.
        let parallel = self.parallel_evaluations();
        let Some(ctx) = self.ctx.as_mut() else {
            return Advance::Stalled;
        };
        match &mut self.phase {
            Phase::Idle | Phase::Done => Advance::Stalled,
            Phase::Prepare(prep) => {
                let inflated = ctx.broker.request(&self.start);
                // A start that keeps the margin is free at the real radius too, so a
                // synchronous backend checks the real radius only where the inflated check is
                // blocked; late verdicts are asked for both at once, a round trip fewer.
                let real = match inflated {
                    Some(v @ Verdict::Free { .. }) => Some(v),
                    None if self.synchronous => None,
                    _ => ctx.broker.request_at(&self.start, CheckRadius::Real),
                };
                if real == Some(Verdict::Blocked) {
                    self.fail(PlanFailure::StartInCollision);
                    return Advance::Progressed;
                }
                if !prep.goal_free && ctx.wrist_blocked(backend, ctx.target.position) {
                    // Within the margin of an obstacle but not in it: aim at a point within
                    // the tolerance that is clear of the margin, if there is one.
                    let spacing = ctx.config.swivel_spacing;
                    let shifted = goal_within_tolerance(ctx, backend).and_then(|target| {
                        let goal = target.ik_goal();
                        let (postures, swivel) =
                            goal_postures(&ctx.model, &goal, &self.start, spacing).ok()?;
                        Some((target, goal, postures, swivel))
                    });
                    let Some((target, goal, postures, swivel)) = shifted else {
                        self.fail(PlanFailure::GoalInCollision);
                        return Advance::Progressed;
                    };
                    ctx.target = target;
                    *prep = Prepare::new(goal, postures, swivel, prep.hand_end);
                }
                if !self.synchronous && !prep.goal_free && prep.goal_next > 0 {
                    // Once the natural goal posture collides, an asynchronous backend gets the
                    // others in batches, so that a goal whose postures mostly collide costs a
                    // few round trips, not one each.
                    while prep.goal_postures.len() < prep.goal_next + GOAL_BATCH
                        && prep.add_turned_hand(&ctx.model, &self.start)
                    {}
                    for q in prep
                        .goal_postures
                        .iter()
                        .skip(prep.goal_next)
                        .take(GOAL_BATCH)
                    {
                        ctx.broker.request(q);
                    }
                }
                while !prep.goal_free
                    && (prep.goal_next < prep.goal_postures.len()
                        || prep.add_turned_hand(&ctx.model, &self.start))
                {
                    let goal = prep.goal_postures[prep.goal_next];
                    match ctx.broker.request(&goal) {
                        Some(Verdict::Free { .. }) => {
                            prep.goal_free = true;
                            // A free goal posture only with the hand turned: turn it on the
                            // way there.
                            let turned = prep.goal_next >= prep.straight;
                            ctx.target_hand = turned.then(|| goal.wrist_angles());
                        }
                        Some(Verdict::Blocked) => prep.goal_next += 1,
                        None => break,
                    }
                }
                if !prep.goal_free && prep.goal_next >= prep.goal_postures.len() {
                    let failure = prep.earlier_failure.clone();
                    match failure {
                        // Searches with every free goal hand failed: search the joints.
                        Some(f) => self.fail_or_fall_back(f),
                        None => self.fail(PlanFailure::GoalInCollision),
                    }
                    return Advance::Progressed;
                }
                let (Some(real), Some(inflated), true) = (real, inflated, prep.goal_free) else {
                    return Advance::Stalled;
                };
                // Within the margin of an obstacle (but free) a start can still move away by
                // its real clearance.
                let cover = if inflated.is_free() {
                    inflated.cover()
                } else {
                    real.cover()
                };
                let start = CoveredPosture {
                    posture: self.start,
                    cover,
                };
                let wrist = ctx.model.wrist_position(&self.start);
                if wrist.distance(ctx.target.position) <= ctx.target.tolerance {
                    self.finish(vec![start]);
                    return Advance::Progressed;
                }
                self.hand_retry = ctx.target_hand.map(|hand| {
                    // Should no path turn the hand this way, the scan goes on with the next
                    // hand.
                    // A tier's postures are ordered by swivel, so this hand's others may lie
                    // anywhere after this one.
                    let mut rest = prep.clone();
                    rest.goal_free = false;
                    let others: Vec<ArmPosture> = rest
                        .goal_postures
                        .drain(rest.goal_next..)
                        .filter(|q| q.0[4..] != hand)
                        .collect();
                    rest.goal_postures.extend(others);
                    (rest, ctx.visited_nodes)
                });
                let search = match ctx.config.mode {
                    PlannerMode::Paper => Search::Paper(Box::new(PaperSearch::new(ctx, start))),
                    PlannerMode::Improved => {
                        let lazy = ctx.config.lazy_edges && ctx.config.smoothing;
                        self.lazy_searches = lazy as usize;
                        Search::AStar(AStarSearch::with_lazy_edges(ctx, start, parallel, lazy))
                    }
                };
                self.search_start = Some(start);
                self.phase = Phase::Search(Box::new(search));
                Advance::Progressed
            }
            Phase::Search(search) => {
                let mut advance = match search.as_mut() {
                    Search::Paper(s) => s.advance(ctx, backend),
                    Search::AStar(s) => s.advance(ctx, backend),
                };
                if let Some((_, visited_at_start)) = &self.hand_retry
                    && ctx.visited_nodes - visited_at_start >= ctx.config.node_budget / HAND_TRIES
                {
                    // A hand that needs this many cells is given up for the next one.
                    advance = Advance::Failed(PlanFailure::NodeBudget);
                }
                if let Advance::Failed(failure) = &advance
                    && let Some((mut rest, _)) = self.hand_retry.take()
                {
                    // No path with the hand turned this way: try the next free goal posture
                    // with another hand. What the search learned of blocked cells held for
                    // this hand only; the verdicts stay cached.
                    rest.earlier_failure = Some(failure.clone());
                    ctx.target_hand = None;
                    ctx.forget_obstacle_cells();
                    self.phase = Phase::Prepare(rest);
                    return Advance::Progressed;
                }
                match advance {
                    Advance::Found(path) => {
                        let lazy = matches!(search.as_ref(), Search::AStar(s) if s.is_lazy());
                        if lazy {
                            let smoother = ctx.smoother(Shortcutter::certifying(path));
                            self.stats.solution_nodes = smoother.path().len();
                            self.note_search_done();
                            self.phase = Phase::Smooth(Box::new(smoother));
                        } else {
                            self.found(path);
                        }
                        Advance::Progressed
                    }
                    Advance::Failed(f) => {
                        self.fail_or_fall_back(f);
                        Advance::Progressed
                    }
                    other => other,
                }
            }
            Phase::JointSpace(search) => match search.advance(ctx, backend, parallel) {
                Advance::Found(path) => {
                    self.stats.joint_space_path = true;
                    self.found(path);
                    Advance::Progressed
                }
                Advance::Failed(f) => {
                    self.fail(f);
                    Advance::Progressed
                }
                other => other,
            },
            Phase::Smooth(smoother) => {
                let mut progressed = false;
                // As many shortcut attempts at once as the search's evaluations: one with a
                // synchronous backend, so that a blocked attempt stops the run at once.
                smoother.set_window(parallel);
                match smoother.step(&mut ctx.broker, &ctx.bound, backend, &mut progressed) {
                    SmoothStep::Done(path) => {
                        self.finish(path);
                        Advance::Progressed
                    }
                    SmoothStep::Broken(at) => {
                        // The lazy search's path has a blocked move: search lazily again
                        // without that move, at most a few times, then with every motion
                        // checked. The verdicts so far stay cached.
                        let Some(start) = self.search_start else {
                            self.fail(PlanFailure::NoPath);
                            return Advance::Progressed;
                        };
                        let path = smoother.path();
                        let cell =
                            |i: usize| ctx.grid.cell_of(ctx.model.wrist_position(&path[i].posture));
                        let to = if at + 2 >= path.len() {
                            GOAL_CELL
                        } else {
                            cell(at + 1)
                        };
                        ctx.blocked_moves.insert((cell(at), to), ());
                        let lazy = self.lazy_searches < MAX_LAZY_SEARCHES;
                        self.lazy_searches += 1;
                        self.phase = Phase::Search(Box::new(Search::AStar(
                            AStarSearch::with_lazy_edges(ctx, start, parallel, lazy),
                        )));
                        Advance::Progressed
                    }
                    SmoothStep::Pending if progressed => Advance::Progressed,
                    SmoothStep::Pending => Advance::Stalled,
                }
            }
            Phase::Validate(v) => {
                let mut waiting = false;
                let mut blocked = false;
                for check in &mut v.checks {
                    match check.poll(&mut ctx.broker, &ctx.bound, backend) {
                        MotionState::Waiting => waiting = true,
                        MotionState::Blocked => {
                            blocked = true;
                            break;
                        }
                        MotionState::Free(_) => {}
                    }
                }
                if blocked {
                    // Repair: plan again from where the arm is. The old path is withdrawn so
                    // that nothing executes it meanwhile.
                    let current = v.current;
                    let target = ctx.target;
                    self.start_query(current, target);
                    Advance::Progressed
                } else if waiting {
                    Advance::Stalled
                } else {
                    self.plan = Some(v.plan.clone());
                    self.rejoin = Some(v.from.min(v.plan.waypoints.len()));
                    self.status = PlanStatus::Found;
                    self.phase = Phase::Done;
                    Advance::Progressed
                }
            }
        }
    }

    fn finish(&mut self, path: Vec<CoveredPosture>) {
        let postures: Vec<ArmPosture> = path.iter().map(|c| c.posture).collect();
        if self.stats.solution_nodes == 0 {
            self.stats.solution_nodes = postures.len();
        }
        let max_step = sanitized(self.config).max_joint_step;
        self.plan = Some(Plan {
            waypoints: subdivide(&postures, max_step),
        });
        self.status = PlanStatus::Found;
        self.phase = Phase::Done;
    }

    /// Runs [`ReachPlanner::step`] until the query ends (for synchronous backends, or to wait on
    /// an asynchronous one).
    pub fn run_to_end(&mut self, backend: &mut dyn CollisionBackend) -> Result<&Plan, PlanFailure> {
        while self.status == PlanStatus::Searching {
            self.step(backend, StepBudget::UNLIMITED);
            if !backend.is_synchronous() {
                std::thread::yield_now();
            }
        }
        match &self.status {
            PlanStatus::Found => self.plan.as_ref().ok_or(PlanFailure::NoPath),
            PlanStatus::Failed(f) => Err(f.clone()),
            PlanStatus::Idle | PlanStatus::Searching => Err(PlanFailure::NoPath),
        }
    }

    /// Re-checks the rest of the found path from waypoint `from` after obstacles moved; when it
    /// is blocked, replans from `current` toward the same target. Returns whether the path was
    /// still free.
    ///
    /// `current` is where the arm is now (on the path, before waypoint `from`): the motion
    /// from it to waypoint `from` is checked too. With a synchronous backend the answer is
    /// final; with an asynchronous one the checks are only submitted, this returns `false`
    /// and the status is [`PlanStatus::Searching`] until [`ReachPlanner::step`] has either
    /// confirmed the path ([`PlanStatus::Found`] again, same plan) or replaced it. Until the
    /// path is confirmed, [`ReachPlanner::plan`] is `None`: the arm should hold still.
    pub fn revalidate(
        &mut self,
        current: ArmPosture,
        from: usize,
        backend: &mut dyn CollisionBackend,
    ) -> bool {
        if self.ctx.is_none() {
            return false;
        }
        let Some(plan) = self.plan.take() else {
            return false;
        };
        // A repair searches from `current`: what an arm executed of an earlier search's
        // partial path is not on its way.
        self.executed.clear();
        self.rejoin = None;
        if let Some(ctx) = self.ctx.as_mut() {
            ctx.broker.sync_epoch(backend);
        }
        let checks = self.validation_checks(&plan, current, from);
        self.phase = Phase::Validate(Validate {
            current,
            from,
            checks,
            plan,
        });
        self.status = PlanStatus::Searching;
        if !backend.is_synchronous() {
            return false;
        }
        while matches!(self.phase, Phase::Validate(_)) {
            let Some(ctx) = self.ctx.as_mut() else {
                return false;
            };
            ctx.broker.collect(backend);
            let advance = self.advance_phase(&*backend);
            if let Some(ctx) = self.ctx.as_mut() {
                let culled = ctx.broker.flush(backend);
                if advance == Advance::Stalled && culled == 0 && ctx.broker.outstanding() == 0 {
                    break;
                }
            }
        }
        self.refresh_stats();
        self.status == PlanStatus::Found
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

    /// When [`ReachPlanner::revalidate`] confirmed the plan (the old one, from the query's
    /// start): the index of the waypoint an arm at its `current` posture goes on to. The
    /// motion from `current` to that waypoint was checked with the rest; the plan's earlier
    /// waypoints are behind the arm, and the way back to them was not. `None` for a plan a
    /// search found (it starts at the search's start).
    pub fn rejoin_at(&self) -> Option<usize> {
        self.rejoin
    }

    /// The backend epoch the planner's verdicts (and so its plan) were checked in; when
    /// [`CollisionBackend::epoch`] differs, call [`ReachPlanner::revalidate`] before executing
    /// more of the plan.
    pub fn checked_epoch(&self) -> Option<u64> {
        self.ctx.as_ref().and_then(|c| c.broker.epoch())
    }

    /// Centres of the workspace cells visited so far (for debug drawing).
    pub fn visited_cells(&self) -> Vec<DVec3> {
        self.ctx.as_ref().map_or_else(Vec::new, |ctx| {
            ctx.visited_order
                .iter()
                .map(|c| ctx.grid.centre(*c))
                .collect()
        })
    }

    /// The best path found so far while searching (start first): the paper's current path,
    /// or the A* path to the cell nearest the goal. An arm may start along it in "planning and
    /// execution" fashion; every motion on it has been proven free like a final path's.
    pub fn partial_path(&self) -> Vec<ArmPosture> {
        match &self.phase {
            Phase::Search(search) => match search.as_ref() {
                Search::Paper(s) => s.current_path(),
                Search::AStar(s) => s.current_path(),
            },
            _ => self
                .plan
                .as_ref()
                .map_or_else(Vec::new, |p| p.waypoints.clone()),
        }
    }
}

/// The last waypoint of `path` up to which it is `executed`'s waypoints (postures within
/// 10⁻⁹ rad in every joint), 0 when they share no more than the start.
fn shared_prefix(path: &[CoveredPosture], executed: &[ArmPosture]) -> usize {
    path.iter()
        .zip(executed)
        .take_while(|(p, q)| p.posture.max_abs_diff(q) < 1e-9)
        .count()
        .saturating_sub(1)
}

/// The smallest safety margin (m) used with motion checks: without one, a backend that does
/// not measure clearance could prove no motion free at all.
pub const MIN_MOTION_MARGIN: f64 = 0.001;

/// The settings with unusable values replaced by the improved defaults', so that a bad
/// setting degrades gracefully instead of panicking or looping.
fn sanitized(mut config: PlannerConfig) -> PlannerConfig {
    let defaults = PlannerConfig::improved();
    if !(config.step_size.is_finite() && config.step_size >= 1e-3) {
        config.step_size = defaults.step_size;
    }
    if !(config.swivel_spacing.is_finite() && config.swivel_spacing > 1e-3) {
        config.swivel_spacing = defaults.swivel_spacing;
    }
    if !(config.max_joint_step.is_finite() && config.max_joint_step > 1e-3) {
        config.max_joint_step = defaults.max_joint_step;
    }
    if config.relaxed_joint_step.is_nan() {
        config.relaxed_joint_step = 0.0;
    }
    if !(config.safety_margin.is_finite() && config.safety_margin >= 0.0) {
        config.safety_margin = defaults.safety_margin;
    }
    if !(config.heuristic_weight.is_finite() && config.heuristic_weight >= 0.0) {
        config.heuristic_weight = defaults.heuristic_weight;
    }
    if !(config.sight_penalty.is_finite() && config.sight_penalty >= 0.0) {
        config.sight_penalty = 0.0;
    }
    config.postures_per_cell = config.postures_per_cell.max(1);
    config.max_in_flight = config.max_in_flight.max(1);
    config
}
