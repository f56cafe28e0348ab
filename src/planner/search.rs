//! The two searches over the workspace grid: the paper's greedy best-first search with
//! backtracking ([`PaperSearch`]) and the lazy weighted A* ([`AStarSearch`]).
//!
//! Both are state machines driven by `advance` calls from the planner: each call does a small,
//! bounded piece of work (poll the checks in progress, start the next one) and never waits for
//! the collision backend, so that the planner can be stepped once per frame against a GPU
//! backend whose verdicts arrive frames later.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::collections::hash_map::Entry;

use bevy::math::{DVec3, IVec3};

use crate::arm::ik::LimitArcs;
use crate::arm::{ArmModel, ArmPosture, IkError, IkGoal, ReachIk, UpperArmFrame, shoulder_x_z};
use crate::collision::CollisionBackend;

use super::grid::{FastMap, WorkspaceGrid};
use super::motion::{CheckBroker, MotionBound, MotionCheck, MotionState};
use super::smoothing::Shortcutter;
use super::{Neighbourhood, PlanFailure, PlannerConfig, ReachTarget};

/// One posture on a path with the distance the real arm may move from it and stay free.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoveredPosture {
    /// The posture.
    pub posture: ArmPosture,
    /// Its cover (m), see [`super::motion`].
    pub cover: f64,
}

/// What one call into a search achieved.
#[derive(Clone, Debug, PartialEq)]
pub enum Advance {
    /// Work was done; call again.
    Progressed,
    /// Nothing can be done until the backend delivers verdicts.
    Stalled,
    /// A path reached the goal (start first).
    Found(Vec<CoveredPosture>),
    /// The search is over without a path.
    Failed(PlanFailure),
}

/// What every search of one query shares: the arm, the settings, the grid, the goal and the
/// collision broker, plus the figures the statistics report.
#[derive(Clone, Debug)]
pub struct SearchContext {
    /// The arm. Checked once when the context is made ([`ArmModel::validate`]): the search
    /// sets up an IK solver per cell, and those skip the check when it passed. Not public,
    /// so that no code outside the crate can put a model here afterwards without that check
    /// ([`SearchContext::model()`] reads it); crate-visible so that the planner can borrow it
    /// beside the context's counters, and nothing in the crate writes it after `new`.
    pub(crate) model: ArmModel,
    /// Whether `model` passed [`ArmModel::validate`] when the context was made.
    model_valid: bool,
    /// The model's joint limits as arcs, for the swivel alternatives' limit tests.
    limit_arcs: LimitArcs,
    /// The settings.
    pub config: PlannerConfig,
    /// The workspace grid, anchored at the query's start wrist.
    pub grid: WorkspaceGrid,
    /// Where the wrist must go.
    pub target: ReachTarget,
    /// The motion bound of the arm.
    pub bound: MotionBound,
    /// Collision checks.
    pub broker: CheckBroker,
    /// Cells tried so far, in order, without repeats (for drawing).
    pub visited_order: Vec<IVec3>,
    visited_set: FastMap<IVec3, ()>,
    /// Cell evaluations started (the paper's visited nodes).
    pub visited_nodes: usize,
    /// Random postures the joint-space fallback drew.
    pub joint_space_samples: usize,
    /// IK postures computed.
    pub ik_solves: usize,
    /// Cells where every posture tried collided, with how often: the obstacle knowledge the
    /// A* heuristic learns (valid while the backend's epoch is unchanged).
    pub obstacle_cells: FastMap<IVec3, u8>,
    /// Per cell, how many of its six face neighbours are in `obstacle_cells`: what the
    /// heuristic penalises, kept up to date as cells are learned so that it costs the
    /// heuristic one lookup instead of six.
    blocked_neighbours: FastMap<IVec3, u8>,
    /// Moves between cells (`to` = [`GOAL_CELL`] for the last move onto the goal) that a lazy
    /// search's path was found blocked on: later lazy searches avoid them. Valid while the
    /// backend's epoch is unchanged.
    pub blocked_moves: FastMap<(IVec3, IVec3), ()>,
    /// Wrist angles (`q4..q6`) the goal needs, when no goal posture with the start's is free
    /// ([`PlannerConfig::hand_turning`]): postures turn the hand towards them, by at most
    /// `max_joint_step` per cell; `None`: postures keep the previous one's.
    pub target_hand: Option<[f64; 3]>,
    /// Candidate lists of settled cell evaluations, which the next evaluations take (one per
    /// evaluation otherwise, an allocation each).
    spare_postures: Vec<Vec<ArmPosture>>,
}

/// The IK solver for the wrist at `goal`, as [`ReachIk::new`] sets it up, without validating
/// `model` again when it passed once (`valid`; a free function so that it borrows the model
/// alone, not the whole context).
fn solver<'m>(model: &'m ArmModel, valid: bool, goal: &IkGoal) -> Result<ReachIk<'m>, IkError> {
    if valid {
        ReachIk::for_valid_model(model, goal)
    } else {
        ReachIk::new(model, goal)
    }
}

/// Most candidate lists a [`SearchContext`] keeps for later evaluations (more are in flight
/// at once only with an asynchronous backend).
const SPARE_POSTURE_LISTS: usize = 64;

/// Stands for the goal in [`SearchContext::blocked_moves`].
pub const GOAL_CELL: IVec3 = IVec3::MAX;

impl SearchContext {
    /// A context for one query.
    pub fn new(
        model: ArmModel,
        config: PlannerConfig,
        grid: WorkspaceGrid,
        target: ReachTarget,
        mut broker: CheckBroker,
    ) -> Self {
        let bound = MotionBound::new(&model).with_coupled_shoulder(config.coupled_shoulder_bound);
        broker.set_posture_culling(config.posture_culling);
        broker.set_hull_checks(config.hull_checks);
        Self {
            model_valid: model.validate().is_ok(),
            limit_arcs: LimitArcs::new(&model),
            model,
            config,
            grid,
            target,
            bound,
            broker,
            // Sized for a typical query (a few dozen cells, a dozen of them blocked), so
            // that most queries never grow them: growing rehashes, about 1.5 % of a query.
            visited_order: Vec::with_capacity(64),
            visited_set: FastMap::with_capacity_and_hasher(64, Default::default()),
            visited_nodes: 0,
            joint_space_samples: 0,
            ik_solves: 0,
            obstacle_cells: FastMap::with_capacity_and_hasher(32, Default::default()),
            blocked_neighbours: FastMap::with_capacity_and_hasher(128, Default::default()),
            blocked_moves: FastMap::default(),
            target_hand: None,
            spare_postures: Vec::new(),
        }
    }

    /// The arm this context plans for. Read-only: the motion bound and the IK solvers' set-up
    /// were made for it when the context was.
    pub fn model(&self) -> &ArmModel {
        &self.model
    }

    /// `previous` with its wrist angles turned towards [`SearchContext::target_hand`] by at
    /// most `max_step` each: what a posture continuing from `previous` takes its hand from.
    fn hand_reference(&self, previous: &ArmPosture, max_step: f64) -> Option<ArmPosture> {
        let target = self.target_hand?;
        let mut q = *previous;
        for (i, t) in target.into_iter().enumerate() {
            let a = &mut q.0[4 + i];
            *a += (t - *a).clamp(-max_step, max_step);
        }
        Some(q)
    }

    /// The IK goal of the target's exact position (and orientation, if any).
    pub fn goal_ik(&self) -> IkGoal {
        self.target.ik_goal()
    }

    /// Learns that every posture tried at `cell` collided.
    pub fn note_obstacle_cell(&mut self, cell: IVec3) {
        let count = self.obstacle_cells.entry(cell).or_insert(0);
        *count = count.saturating_add(1);
        if *count == 1 {
            for o in WorkspaceGrid::offsets(Neighbourhood::Six) {
                *self.blocked_neighbours.entry(cell + *o).or_insert(0) += 1;
            }
        }
    }

    /// Forgets the learned obstacle cells (the obstacles moved).
    pub fn forget_obstacle_cells(&mut self) {
        self.obstacle_cells.clear();
        self.blocked_neighbours.clear();
    }

    /// What the node budget counts: cells visited and joint-space samples drawn.
    pub fn nodes_spent(&self) -> usize {
        self.visited_nodes + self.joint_space_samples
    }

    fn note_visit(&mut self, cell: IVec3) {
        self.visited_nodes += 1;
        if self.visited_set.insert(cell, ()).is_none() {
            self.visited_order.push(cell);
        }
    }

    /// Whether no posture with the wrist at `wrist` can be free, by the backend's cheap ball
    /// test at the checking radius (only with [`PlannerConfig::wrist_culling`]).
    pub fn wrist_blocked(&self, backend: &dyn CollisionBackend, wrist: DVec3) -> bool {
        self.config.wrist_culling
            && backend.ball_blocked(wrist.as_vec3(), self.broker.inflated_radius() as f32)
    }

    /// Whether the wrist's straight line from `from` to `to` passes through an obstacle, by
    /// the backend's capsule test at the checking radius
    /// ([`CollisionBackend::capsule_blocked`]): a goal connection's motion moves the wrist near
    /// that line, so where it is blocked the attempt would only cost an IK solve and the
    /// checks that find the motion blocked. (A filter, not a verdict: an attempt it lets
    /// through is checked as any motion is.)
    pub fn wrist_line_blocked(
        &self,
        backend: &dyn CollisionBackend,
        from: DVec3,
        to: DVec3,
    ) -> bool {
        let radius = self.broker.inflated_radius() as f32;
        backend.capsule_blocked(from.as_vec3(), to.as_vec3(), radius)
    }

    /// `shortcuts` with the smoothing the configuration asks for after the search: its
    /// relaxation passes and shortcut culling.
    pub fn smoother(&self, shortcuts: Shortcutter) -> Shortcutter {
        let shortcuts = shortcuts.with_relaxation(self.config.relaxation_passes);
        if self.config.shortcut_culling {
            shortcuts.with_shortcut_culling(&self.model)
        } else {
            shortcuts
        }
    }

    /// Whether every motion between postures is checked (needs a margin, see
    /// [`super::motion`]).
    pub fn checks_motion(&self) -> bool {
        self.config.motion_checks
    }

    /// Candidate postures for the wrist at `goal`, continuing from `previous`: the IK solution
    /// nearest `previous` first, then feasible swivel angles alternately farther on either side,
    /// at most `postures_per_cell`, each within `max_joint_step` of `previous`; when none is,
    /// the one that jumps least, if within [`PlannerConfig::relaxed_joint_step`].
    ///
    /// With `first_only`, just the first: alternatives cost IK solves and are only needed when
    /// the first posture is blocked.
    pub fn postures_for(
        &mut self,
        goal: &IkGoal,
        previous: &ArmPosture,
        first_only: bool,
    ) -> Vec<ArmPosture> {
        let mut out = self.posture_list();
        self.extend_postures(
            goal, previous, None, first_only, false, None, None, &mut out,
        );
        out
    }

    /// [`SearchContext::postures_for`]'s first posture for a synchronous `backend`, with the
    /// posture culling test ([`CheckBroker::cull_unasked`]) the search runs on it next; when
    /// that files it blocked, the alternatives [`SearchContext::more_postures`] would add
    /// next are added from the same IK solver, instead of from a second one set up for the
    /// same cell. With the list, whether that test ran on the list's first posture and
    /// filed it blocked (`Some(true)`), ran and let it through (`Some(false)`: it is not to
    /// be tested again), or did not run (`None`: the nearest solution failed or jumped, so
    /// the list holds at most an alternative or a fallback, untested; or a cell takes one
    /// posture).
    pub fn first_postures_culled(
        &mut self,
        goal: &IkGoal,
        previous: &ArmPosture,
        backend: &dyn CollisionBackend,
    ) -> (Vec<ArmPosture>, Option<bool>) {
        self.first_postures_culled_in(goal, previous, None, backend)
    }

    /// [`SearchContext::first_postures_culled`] with `previous`'s upper-arm frame given, if
    /// known: the search keeps each node's, which its children's IK all start from.
    pub(crate) fn first_postures_culled_in(
        &mut self,
        goal: &IkGoal,
        previous: &ArmPosture,
        previous_frame: Option<UpperArmFrame>,
        backend: &dyn CollisionBackend,
    ) -> (Vec<ArmPosture>, Option<bool>) {
        let mut out = self.posture_list();
        let culled = self.extend_postures(
            goal,
            previous,
            previous_frame,
            true,
            false,
            None,
            Some(backend),
            &mut out,
        );
        (out, culled)
    }

    /// An empty candidate list, with room for the alternatives `more_postures` may add.
    fn posture_list(&mut self) -> Vec<ArmPosture> {
        self.spare_postures
            .pop()
            .unwrap_or_else(|| Vec::with_capacity(self.config.postures_per_cell.clamp(1, 16)))
    }

    /// Takes back the candidate list of a settled evaluation for later ones.
    fn recycle_postures(&mut self, mut list: Vec<ArmPosture>) {
        if self.spare_postures.len() < SPARE_POSTURE_LISTS {
            list.clear();
            self.spare_postures.push(list);
        }
    }

    /// [`SearchContext::postures_for`] into `out`; with `nearest_known` (what an earlier
    /// `first_only` call returned, already in `out`), the nearest solution is not solved again.
    /// With `culling`, the alternatives that posture culling files blocked are left out before
    /// their IK ([`CheckBroker::cull_unsolved`]). With `cull_first`, a lone first posture is
    /// tested by [`CheckBroker::cull_unasked`], and one it files blocked is followed by the
    /// alternatives, culled so, as [`SearchContext::more_postures`] would add them; the
    /// test's verdict, if it ran. `previous_frame` is `previous`'s upper-arm frame, if known.
    #[allow(clippy::too_many_arguments)]
    fn extend_postures(
        &mut self,
        goal: &IkGoal,
        previous: &ArmPosture,
        previous_frame: Option<UpperArmFrame>,
        first_only: bool,
        nearest_known: bool,
        culling: Option<&dyn CollisionBackend>,
        cull_first: Option<&dyn CollisionBackend>,
        out: &mut Vec<ArmPosture>,
    ) -> Option<bool> {
        // Used where it lies: moved out of the `Result`, the solver would be copied.
        let mut solver = solver(&self.model, self.model_valid, goal);
        let Ok(ik) = solver.as_mut() else {
            return None;
        };
        // The hand reference below keeps `previous`'s shoulder angles, so its frame too.
        let frame = previous_frame.unwrap_or_else(|| shoulder_x_z(previous));
        let turned = self.hand_reference(previous, self.config.max_joint_step);
        let reference = match &turned {
            Some(q) => {
                ik.set_hand_angles(q.wrist_angles());
                q
            }
            None => previous,
        };
        let wanted = self.config.postures_per_cell.max(1);
        let max_step = self.config.max_joint_step;
        let relaxed_step = self.config.relaxed_joint_step;
        // The least jumping posture within the relaxed step, for when none is continuous.
        let mut fallback: Option<(f64, ArmPosture)> = None;
        let mut keep_as_fallback = |q: ArmPosture, jump: f64| {
            if jump <= relaxed_step && fallback.is_none_or(|(best, _)| jump < best) {
                fallback = Some((jump, q));
            }
        };
        if !nearest_known {
            self.ik_solves += 1;
            if let Ok(q) = ik.solve_in(Some(reference), Some(frame)) {
                match branch_jump(&q, previous) {
                    jump if jump <= max_step => out.push(q),
                    jump => keep_as_fallback(q, jump),
                }
            }
        }
        // Before the walk, `out` holds the nearest solution, which is the walk's reference
        // swivel, or (for `nearest_known`) the list made after solving it: solving that swivel
        // again would only find a repeat, or a jump that no fallback is needed for.
        let reference_listed = !out.is_empty();
        // The search's next step for a lone first posture: culled, its alternatives follow.
        let first_tested = cull_first
            .filter(|_| wanted > 1 && out.len() == 1)
            .map(|backend| self.broker.cull_unasked(&out[0], backend));
        let (first_only, culling) = if first_tested == Some(true) {
            (false, cull_first)
        } else {
            (first_only, culling)
        };
        if wanted > 1 && (!first_only || out.is_empty()) {
            let phi = ik.swivel_in(frame);
            // Ask for a few more than needed: the first usually repeats `solve`'s answer.
            // With a synchronous backend, a swivel that posture culling would file blocked
            // is culled before its IK (it still takes one of the swivels asked for).
            let broker = &mut self.broker;
            let ik: &ReachIk = ik;
            let culling = culling.map(|backend| (backend, ik.elbow_sin_cos()));
            // The walk starts at the reference swivel, the nearest solution's. Where that
            // posture is listed already, solving it again would only find it a repeat; where
            // posture culling has just filed it blocked, its test would only repeat too, and
            // it counts as a culled swivel of the walk, as that test would count it.
            let reference_culled = first_tested == Some(true);
            let mut cull = |_phi: f64, s: f64, c: f64, at_reference: bool| {
                if at_reference && reference_culled {
                    broker.count_culled_unsolved();
                    return true;
                }
                let culled = culling.is_some_and(|(backend, elbow)| {
                    ik.swivel_points_at(s, c, elbow)
                        .is_some_and(|points| broker.cull_unsolved(&points, backend))
                });
                culled || (at_reference && reference_listed)
            };
            let mut solves = 0;
            let mut swivels = ik.alternative_postures_within(
                phi,
                self.config.swivel_spacing,
                wanted + 1,
                &self.limit_arcs,
            );
            while let Some(swivel) = swivels.next_unless(&mut cull) {
                let Ok(q) = swivel else {
                    continue;
                };
                if out.len() >= wanted {
                    break;
                }
                solves += 1;
                let jump = branch_jump(&q, previous);
                if jump > max_step {
                    keep_as_fallback(q, jump);
                } else if out.iter().all(|o| o.max_abs_diff(&q) > 1e-9) {
                    out.push(q);
                    if first_only {
                        break;
                    }
                }
            }
            self.ik_solves += solves;
        }
        if out.is_empty()
            && let Some((_, q)) = fallback
        {
            out.push(q);
        }
        first_tested
    }

    /// The goal posture a long-range connection from `previous` tries: the IK solution
    /// nearest `previous` (its swivel and hand angles), if the straight motion to it is no
    /// jump, i.e. within `max_joint_step` per cell size of wrist travel.
    pub fn connect_posture(&mut self, goal: &IkGoal, previous: &ArmPosture) -> Vec<ArmPosture> {
        let Ok(ik) = solver(&self.model, self.model_valid, goal) else {
            return Vec::new();
        };
        self.ik_solves += 1;
        let travel = self
            .model
            .wrist_position(previous)
            .distance(goal.position());
        let cells = (travel / self.grid.step).max(1.0);
        let reference = self.hand_reference(previous, self.config.max_joint_step * cells);
        let Ok(q) = ik.solve(Some(reference.as_ref().unwrap_or(previous))) else {
            return Vec::new();
        };
        if branch_jump(&q, previous) <= self.config.max_joint_step * cells {
            let mut list = self.posture_list();
            list.push(q);
            list
        } else {
            Vec::new()
        }
    }

    /// Extends `candidates` (whose first was computed with `first_only`) with the remaining
    /// alternatives, once. With `culling` (a synchronous backend, whose verdicts the culling
    /// tests may read at once), swivels that posture culling would file blocked are left out
    /// before their IK: tried, they would be culled before their check.
    pub fn more_postures(
        &mut self,
        goal: &IkGoal,
        previous: &ArmPosture,
        culling: Option<&dyn CollisionBackend>,
        candidates: &mut Vec<ArmPosture>,
    ) {
        if self.config.postures_per_cell <= 1 {
            return;
        }
        // The nearest solution (or, were it discontinuous, the first alternative) is already
        // in `candidates`: only the other alternatives are new.
        self.extend_postures(goal, previous, None, false, true, culling, None, candidates);
    }
}

/// The paper's search: from the current cell, the nearest-to-goal unvisited face neighbour is
/// tried (IK → FK → collision check); a free one becomes the new current cell, and when every
/// neighbour is visited or blocked the path backtracks.
#[derive(Clone, Debug, Default)]
pub struct PaperSearch {
    path: Vec<PaperNode>,
    visited: FastMap<IVec3, ()>,
    task: Option<PaperTask>,
}

#[derive(Clone, Debug)]
struct PaperNode {
    cell: IVec3,
    wrist: DVec3,
    at: CoveredPosture,
    goal_tried: bool,
}

#[derive(Clone, Debug)]
struct PaperTask {
    goal: bool,
    cell: IVec3,
    wrist: DVec3,
    from: CoveredPosture,
    ik_goal: IkGoal,
    candidates: Vec<ArmPosture>,
    expanded: bool,
    next: usize,
    check: MotionCheck,
}

impl PaperSearch {
    /// A search from `start` (already checked, with its cover).
    pub fn new(ctx: &SearchContext, start: CoveredPosture) -> Self {
        let wrist = ctx.model.wrist_position(&start.posture);
        let cell = ctx.grid.cell_of(wrist);
        let mut visited = FastMap::default();
        visited.insert(cell, ());
        Self {
            path: vec![PaperNode {
                cell,
                wrist,
                at: start,
                goal_tried: false,
            }],
            visited,
            task: None,
        }
    }

    /// The current path (start first): the arm's posture so far in "planning and execution".
    pub fn current_path(&self) -> Vec<ArmPosture> {
        self.path.iter().map(|n| n.at.posture).collect()
    }

    fn try_cell(
        &mut self,
        ctx: &mut SearchContext,
        goal: bool,
        cell: IVec3,
        wrist: DVec3,
        from: CoveredPosture,
    ) {
        let ik_goal = if goal {
            ctx.goal_ik()
        } else {
            IkGoal::Position(wrist)
        };
        // Step 5: IK nearest the previous posture (and, when configured, alternatives).
        let candidates = ctx.postures_for(&ik_goal, &from.posture, true);
        if let Some(q) = candidates.first().copied() {
            let check = MotionCheck::new(from.posture, Some(from.cover), q, ctx.checks_motion());
            self.task = Some(PaperTask {
                goal,
                cell,
                wrist,
                from,
                ik_goal,
                candidates,
                expanded: false,
                next: 1,
                check,
            });
        }
    }

    /// One bounded piece of work; `backend` answers the wrist-culling test.
    pub fn advance(&mut self, ctx: &mut SearchContext, backend: &dyn CollisionBackend) -> Advance {
        if let Some(task) = &mut self.task {
            // Steps 6–7: FK and the three-link check (and the motion, when configured).
            match task.check.poll(&mut ctx.broker, &ctx.bound, backend) {
                MotionState::Waiting => return Advance::Stalled,
                MotionState::Free(cover) => {
                    let task = self.task.take().expect("task present");
                    let at = CoveredPosture {
                        posture: task.check.to,
                        cover,
                    };
                    if task.goal {
                        let mut path: Vec<CoveredPosture> =
                            self.path.iter().map(|n| n.at).collect();
                        path.push(at);
                        return Advance::Found(path);
                    }
                    // Step 8: a free posture joins the path; the search goes on from it.
                    self.path.push(PaperNode {
                        cell: task.cell,
                        wrist: task.wrist,
                        at,
                        goal_tried: false,
                    });
                    return Advance::Progressed;
                }
                MotionState::Blocked => {
                    if task.next >= task.candidates.len() && !task.expanded {
                        task.expanded = true;
                        let (goal, from) = (task.ik_goal, task.from.posture);
                        ctx.more_postures(&goal, &from, None, &mut task.candidates);
                    }
                    if let Some(q) = task.candidates.get(task.next).copied() {
                        task.next += 1;
                        task.check = MotionCheck::new(
                            task.from.posture,
                            Some(task.from.cover),
                            q,
                            ctx.checks_motion(),
                        );
                        return Advance::Progressed;
                    }
                    let task = self.task.take().expect("task present");
                    if !task.goal {
                        ctx.note_obstacle_cell(task.cell);
                    }
                    return Advance::Progressed;
                }
            }
        }
        let neighbourhood = ctx.config.neighbourhood;
        let goal_radius = ctx.grid.goal_radius(neighbourhood);
        let goal = ctx.target.position;
        let Some(top) = self.path.last_mut() else {
            return Advance::Failed(PlanFailure::NoPath);
        };
        // Within a step of the goal, a last IK puts the wrist on the goal itself.
        if !top.goal_tried && top.wrist.distance(goal) <= goal_radius {
            top.goal_tried = true;
            let (cell, from) = (top.cell, top.at);
            self.try_cell(ctx, true, cell, goal, from);
            return Advance::Progressed;
        }
        // Step 4: the neighbours less the visited ones, nearest the goal first.
        let (top_cell, from) = (top.cell, top.at);
        let mut best: Option<(f64, IVec3)> = None;
        for off in WorkspaceGrid::offsets(neighbourhood) {
            let cell = top_cell + *off;
            if self.visited.contains_key(&cell) || !ctx.grid.within_reach(cell) {
                continue;
            }
            let d = ctx.grid.centre(cell).distance(goal);
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, cell));
            }
        }
        let Some((_, cell)) = best else {
            // Every neighbour visited or blocked: backtrack.
            self.path.pop();
            return if self.path.is_empty() {
                Advance::Failed(PlanFailure::NoPath)
            } else {
                Advance::Progressed
            };
        };
        self.visited.insert(cell, ());
        ctx.note_visit(cell);
        let wrist = ctx.grid.centre(cell);
        if ctx.wrist_blocked(backend, wrist) {
            ctx.note_obstacle_cell(cell);
            return Advance::Progressed;
        }
        self.try_cell(ctx, false, cell, wrist, from);
        Advance::Progressed
    }
}

/// An accepted A* node: a cell with the posture the arm has there.
#[derive(Clone, Debug)]
struct AStarNode {
    wrist: DVec3,
    at: CoveredPosture,
    parent: Option<u32>,
    g: f64,
    h: f64,
    /// The posture's upper-arm frame, once a child's IK has needed it.
    upper_arm: Option<UpperArmFrame>,
}

/// A cell (or the goal) waiting in the open list, reached from an accepted parent.
#[derive(Clone, Copy, Debug)]
struct OpenEntry {
    f: f64,
    g: f64,
    cell: IVec3,
    parent: u32,
    goal: bool,
    /// A long-range attempt at the goal from a node beyond one step of it
    /// ([`PlannerConfig::goal_connect`]): one posture, no alternatives.
    connect: bool,
}

impl PartialEq for OpenEntry {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl Eq for OpenEntry {}

impl PartialOrd for OpenEntry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for OpenEntry {
    /// `BinaryHeap` is a max-heap: the smallest `f` must compare greatest; ties go to the
    /// deeper entry (larger `g`), which finishes paths sooner.
    fn cmp(&self, other: &Self) -> Ordering {
        other.f.total_cmp(&self.f).then(self.g.total_cmp(&other.g))
    }
}

/// What an A* search knows of a cell.
#[derive(Clone, Copy, Debug)]
struct CellState {
    /// A node was accepted there: the cell is closed.
    closed: bool,
    /// The smallest `g` an open entry for it was pushed with (∞: none that counts, so that
    /// any parent may push it again).
    best_g: f64,
    /// Blocked from every parent (its wrist ball overlaps an obstacle, or no posture reaches
    /// it): never pushed again.
    dead: bool,
    /// Its wrist's line of sight to the goal has been tested
    /// ([`PlannerConfig::sight_penalty`]).
    sighted: bool,
    /// That line is blocked: its heuristic carries the sight penalty.
    unsighted: bool,
}

impl Default for CellState {
    fn default() -> Self {
        Self {
            closed: false,
            best_g: f64::INFINITY,
            dead: false,
            sighted: false,
            unsighted: false,
        }
    }
}

/// One open entry being evaluated: its candidate postures and the motion check of the one
/// being tried.
#[derive(Clone, Debug)]
struct AStarTask {
    entry: OpenEntry,
    ik_goal: IkGoal,
    expanded: bool,
    candidates: Vec<ArmPosture>,
    next: usize,
    check: MotionCheck,
    any_node_free: bool,
}

/// How much a blocked face neighbour adds to a cell's heuristic, in cell sizes: steers the
/// search away from cells next to what it has found blocked, where motions fail most. (Tuned on
/// the shared scenes: without the two penalties the desk reach visits 745 cells, with them 96.)
const BLOCKED_NEIGHBOUR_PENALTY: f64 = 2.0;

/// How much each metre of missing clearance (below one cell size, measured at the parent's
/// posture by backends that measure it) adds to a cell's heuristic.
const CLEARANCE_PENALTY: f64 = 2.0;

/// Lazy weighted A* over the workspace grid.
///
/// Entries are pushed with `f = g + w·h` and evaluated (IK, continuity, collision and motion
/// checks) only when popped: most pushed cells never cost a check. `g` is the wrist's path
/// length; `h` is the Euclidean distance to the goal plus `BLOCKED_NEIGHBOUR_PENALTY` cell
/// sizes per face neighbour found blocked (learned during the search, so it is free), the
/// sight penalty where the wrist's line to the goal is blocked
/// ([`PlannerConfig::sight_penalty`], one line test per popped cell) and, where the backend
/// measures clearance, a term growing as the parent's clearance drops below a cell size. The
/// heuristic is not admissible once penalised, which weighted A* gives up anyway;
/// shortcutting recovers the length.
#[derive(Clone, Debug)]
pub struct AStarSearch {
    nodes: Vec<AStarNode>,
    /// What the search knows of each cell it has pushed: one map, so that each of the 26
    /// neighbours of an expansion costs one hash.
    cells: FastMap<IVec3, CellState>,
    open: BinaryHeap<OpenEntry>,
    tasks: Vec<AStarTask>,
    best_node: u32,
    /// The goal distance of the last node a goal connection was tried from: the next is
    /// tried only from a node nearer still.
    connect_from: f64,
    /// Most evaluations kept going at once (1 with a synchronous backend).
    parallel: usize,
    /// Whether only the postures are checked, not the motions between them
    /// ([`PlannerConfig::lazy_edges`]): the found path must then be certified.
    lazy: bool,
}

impl AStarSearch {
    /// A search from `start` (already checked, with its cover); `parallel` evaluations are
    /// kept going at once so an asynchronous backend always has a batch in flight.
    pub fn new(ctx: &SearchContext, start: CoveredPosture, parallel: usize) -> Self {
        Self::with_lazy_edges(ctx, start, parallel, false)
    }

    /// [`AStarSearch::new`], checking only the postures (not the motions between them) when
    /// `lazy`: the path it finds is then *not* proven free and must be certified (see
    /// [`super::smoothing::Shortcutter::certifying`]); meanwhile
    /// [`AStarSearch::current_path`] offers no motion.
    pub fn with_lazy_edges(
        ctx: &SearchContext,
        start: CoveredPosture,
        parallel: usize,
        lazy: bool,
    ) -> Self {
        let wrist = ctx.model.wrist_position(&start.posture);
        let cell = ctx.grid.cell_of(wrist);
        let mut search = Self {
            // Room for a typical query's cells, so the maps are not regrown while it runs.
            nodes: Vec::with_capacity(64),
            cells: FastMap::with_capacity_and_hasher(512, Default::default()),
            open: BinaryHeap::with_capacity(512),
            tasks: Vec::new(),
            best_node: 0,
            connect_from: f64::INFINITY,
            parallel: parallel.max(1),
            lazy: lazy && ctx.checks_motion(),
        };
        let h = wrist.distance(ctx.target.position);
        search.nodes.push(AStarNode {
            wrist,
            at: start,
            parent: None,
            g: 0.0,
            h,
            upper_arm: None,
        });
        search.cells.insert(
            cell,
            CellState {
                closed: true,
                ..CellState::default()
            },
        );
        search.expand(ctx, 0, cell);
        search
    }

    fn is_closed(&self, cell: IVec3) -> bool {
        self.cells.get(&cell).is_some_and(|c| c.closed)
    }

    /// Lets any parent push `cell` again.
    fn forget_best_g(&mut self, cell: IVec3) {
        if let Some(c) = self.cells.get_mut(&cell) {
            c.best_g = f64::INFINITY;
        }
    }

    /// Changes how many evaluations are kept going at once.
    pub fn set_parallel(&mut self, parallel: usize) {
        self.parallel = parallel.max(1);
    }

    /// Whether this search checks postures only (its path still needs certifying).
    pub fn is_lazy(&self) -> bool {
        self.lazy
    }

    /// The path to the node nearest the goal so far (start first); just the start while the
    /// search is lazy, since its motions are not proven yet.
    pub fn current_path(&self) -> Vec<ArmPosture> {
        let last = if self.lazy { 0 } else { self.best_node };
        self.chain(last).into_iter().map(|c| c.posture).collect()
    }

    fn chain(&self, mut index: u32) -> Vec<CoveredPosture> {
        let mut out = vec![self.nodes[index as usize].at];
        while let Some(p) = self.nodes[index as usize].parent {
            out.push(self.nodes[p as usize].at);
            index = p;
        }
        out.reverse();
        out
    }

    fn heuristic(
        &self,
        ctx: &SearchContext,
        cell: IVec3,
        parent_cover: f64,
        unsighted: bool,
    ) -> f64 {
        let step = ctx.grid.step;
        let mut h = ctx.grid.centre(cell).distance(ctx.target.position);
        if unsighted {
            h += ctx.config.sight_penalty * step;
        }
        if let Some(blocked) = ctx.blocked_neighbours.get(&cell) {
            h += BLOCKED_NEIGHBOUR_PENALTY * step * f64::from(*blocked);
        }
        let margin = ctx.broker.margin();
        if parent_cover > margin {
            // Measured clearance (exact backends): prefer roomier cells.
            h += CLEARANCE_PENALTY * (step - (parent_cover - margin)).max(0.0);
        }
        h
    }

    /// Tests the line of sight of a cell popped for the first time
    /// ([`PlannerConfig::sight_penalty`]); where it is blocked, pushes the entry back with the
    /// penalty added (true: the entry is not evaluated now). Tested when popped rather than
    /// when pushed: an expansion pushes up to 26 cells, of which the search pops a few.
    fn defer_unsighted(
        &mut self,
        ctx: &SearchContext,
        backend: &dyn CollisionBackend,
        mut entry: OpenEntry,
    ) -> bool {
        let penalty =
            ctx.config.heuristic_weight.max(0.0) * ctx.config.sight_penalty * ctx.grid.step;
        if penalty <= 0.0 {
            return false;
        }
        let Some(state) = self.cells.get_mut(&entry.cell) else {
            return false;
        };
        state.sighted = true;
        let wrist = ctx.grid.centre(entry.cell);
        if !ctx.wrist_line_blocked(backend, wrist, ctx.target.position) {
            return false;
        }
        state.unsighted = true;
        entry.f += penalty;
        self.open.push(entry);
        true
    }

    fn expand(&mut self, ctx: &SearchContext, index: u32, cell: IVec3) {
        let node = &self.nodes[index as usize];
        let (wrist, g, cover) = (node.wrist, node.g, node.at.cover);
        let w = ctx.config.heuristic_weight.max(0.0);
        for off in WorkspaceGrid::offsets(ctx.config.neighbourhood) {
            let n = cell + *off;
            let g2 = g + ctx.grid.centre(n).distance(wrist);
            let lazily_blocked = || self.lazy && ctx.blocked_moves.contains_key(&(cell, n));
            let unsighted = match self.cells.entry(n) {
                Entry::Occupied(mut known) => {
                    let state = known.get_mut();
                    // Every known cell passed the reach test when it was first pushed.
                    if state.closed || state.dead || lazily_blocked() {
                        continue;
                    }
                    if state.best_g <= g2 {
                        continue;
                    }
                    state.best_g = g2;
                    state.unsighted
                }
                Entry::Vacant(slot) => {
                    if !ctx.grid.within_reach(n) || lazily_blocked() {
                        continue;
                    }
                    slot.insert(CellState {
                        best_g: g2,
                        ..CellState::default()
                    });
                    false
                }
            };
            let h = self.heuristic(ctx, n, cover, unsighted);
            self.open.push(OpenEntry {
                f: g2 + w * h,
                g: g2,
                cell: n,
                parent: index,
                goal: false,
                connect: false,
            });
        }
        let to_goal = wrist.distance(ctx.target.position);
        let near = to_goal <= ctx.grid.goal_radius(ctx.config.neighbourhood);
        let connect = !near
            && ctx.config.goal_connect
            && ctx.checks_motion()
            && (index == 0 || to_goal < self.connect_from);
        let near = near && !(self.lazy && ctx.blocked_moves.contains_key(&(cell, GOAL_CELL)));
        if near || connect {
            if connect {
                self.connect_from = to_goal;
            }
            self.open.push(OpenEntry {
                f: g + to_goal,
                g: g + to_goal,
                cell,
                parent: index,
                goal: true,
                connect,
            });
        }
    }

    fn start_task(
        &mut self,
        ctx: &mut SearchContext,
        backend: &dyn CollisionBackend,
        entry: OpenEntry,
    ) -> Option<AStarTask> {
        let parent = self.nodes[entry.parent as usize].at;
        let goal = if entry.goal {
            ctx.goal_ik()
        } else {
            IkGoal::Position(ctx.grid.centre(entry.cell))
        };
        if !entry.goal {
            ctx.note_visit(entry.cell);
            if ctx.wrist_blocked(backend, goal.position()) {
                // Blocked from every parent: never evaluated again.
                self.cells.entry(entry.cell).or_default().dead = true;
                ctx.note_obstacle_cell(entry.cell);
                return None;
            }
        }
        let from = self.nodes[entry.parent as usize].wrist;
        if entry.connect && ctx.wrist_line_blocked(backend, from, goal.position()) {
            return None;
        }
        // With a synchronous backend, a first posture that posture culling files blocked is
        // followed at once by the cell's alternatives (the next step below would ask for them).
        let (candidates, first_tested) = if entry.connect {
            (ctx.connect_posture(&goal, &parent.posture), None)
        } else if backend.is_synchronous() {
            let node = &mut self.nodes[entry.parent as usize];
            let frame = *node
                .upper_arm
                .get_or_insert_with(|| shoulder_x_z(&parent.posture));
            ctx.first_postures_culled_in(&goal, &parent.posture, Some(frame), backend)
        } else {
            (ctx.postures_for(&goal, &parent.posture, true), None)
        };
        if candidates.is_empty() {
            ctx.recycle_postures(candidates);
            if !entry.goal && solver(&ctx.model, ctx.model_valid, &goal).is_err() {
                // No posture reaches this cell at all, from any parent.
                self.cells.entry(entry.cell).or_default().dead = true;
            } else if !entry.goal {
                self.forget_best_g(entry.cell);
            }
            return None;
        }
        let mut task = AStarTask {
            entry,
            ik_goal: goal,
            // A connection attempt tries its one posture only; a culled first posture's
            // alternatives are in already.
            expanded: entry.connect || first_tested == Some(true),
            candidates,
            // A first posture already tested is not the next candidate.
            next: usize::from(first_tested.is_some()),
            check: MotionCheck::posture(parent.posture),
            any_node_free: false,
        };
        if first_tested == Some(false) {
            // Its culling test already let it through: its check starts as the next
            // candidate's would.
            task.check = self.candidate_check(ctx, &parent, task.candidates[0]);
        } else if !self.next_candidate(ctx, backend, &mut task) {
            // Every candidate culled: blocked, as a settled evaluation of them would be.
            let found = self.settle(ctx, &task, None);
            debug_assert!(found.is_none());
            ctx.recycle_postures(task.candidates);
            return None;
        }
        Some(task)
    }

    /// Moves `task` on to its next candidate posture, asking for the swivel alternatives once
    /// the first ones are spent, and starts its motion check; `false` when none is left.
    ///
    /// With a synchronous backend a candidate that posture culling files as blocked is
    /// skipped here, before any motion check: the broker files it as its flush would, and
    /// the search goes on as if its check had come back blocked, with less work.
    fn next_candidate(
        &self,
        ctx: &mut SearchContext,
        backend: &dyn CollisionBackend,
        task: &mut AStarTask,
    ) -> bool {
        let parent = self.nodes[task.entry.parent as usize].at;
        let early_culling = backend.is_synchronous();
        loop {
            if task.next >= task.candidates.len() && !task.expanded {
                task.expanded = true;
                let goal = task.ik_goal;
                let culling = early_culling.then_some(backend);
                ctx.more_postures(&goal, &parent.posture, culling, &mut task.candidates);
            }
            let Some(q) = task.candidates.get(task.next).copied() else {
                return false;
            };
            task.next += 1;
            if early_culling && ctx.broker.cull_unasked(&q, backend) {
                continue;
            }
            task.check = self.candidate_check(ctx, &parent, q);
            return true;
        }
    }

    /// The check of the move from `parent` to candidate `q`.
    fn candidate_check(
        &self,
        ctx: &SearchContext,
        parent: &CoveredPosture,
        q: ArmPosture,
    ) -> MotionCheck {
        MotionCheck::new(
            parent.posture,
            Some(parent.cover),
            q,
            ctx.checks_motion() && !self.lazy,
        )
    }

    /// Polls one task; `Some(result)` when it is settled.
    fn poll_task(
        &mut self,
        ctx: &mut SearchContext,
        backend: &dyn CollisionBackend,
        task: &mut AStarTask,
    ) -> Option<Option<CoveredPosture>> {
        loop {
            match task.check.poll(&mut ctx.broker, &ctx.bound, backend) {
                MotionState::Waiting => return None,
                MotionState::Free(cover) => {
                    return Some(Some(CoveredPosture {
                        posture: task.check.to,
                        cover,
                    }));
                }
                MotionState::Blocked => {
                    if ctx
                        .broker
                        .known(&task.check.to)
                        .is_some_and(|v| v.is_free())
                    {
                        task.any_node_free = true;
                    }
                    if !self.next_candidate(ctx, backend, task) {
                        return Some(None);
                    }
                }
            }
        }
    }

    /// Settles a task: a free posture becomes a node (or the goal), a blocked cell is learned.
    fn settle(
        &mut self,
        ctx: &mut SearchContext,
        task: &AStarTask,
        result: Option<CoveredPosture>,
    ) -> Option<Vec<CoveredPosture>> {
        let entry = task.entry;
        match result {
            Some(at) if entry.goal => {
                let mut path = self.chain(entry.parent);
                path.push(at);
                Some(path)
            }
            Some(at) => {
                if self.is_closed(entry.cell) {
                    return None;
                }
                let wrist = ctx.grid.centre(entry.cell);
                let h = wrist.distance(ctx.target.position);
                let index = self.nodes.len() as u32;
                self.nodes.push(AStarNode {
                    wrist,
                    at,
                    parent: Some(entry.parent),
                    g: entry.g,
                    h,
                    upper_arm: None,
                });
                if h < self.nodes[self.best_node as usize].h {
                    self.best_node = index;
                }
                self.cells.entry(entry.cell).or_default().closed = true;
                self.expand(ctx, index, entry.cell);
                None
            }
            None => {
                if !entry.goal {
                    // Another parent may still reach it; let it be pushed again.
                    self.forget_best_g(entry.cell);
                    if !task.any_node_free {
                        ctx.note_obstacle_cell(entry.cell);
                    }
                }
                None
            }
        }
    }

    /// One bounded piece of work: polls the evaluations in progress, starts new ones;
    /// `backend` answers the wrist-culling test.
    pub fn advance(&mut self, ctx: &mut SearchContext, backend: &dyn CollisionBackend) -> Advance {
        let mut progressed = false;
        // Polled in place (the list is taken out meanwhile): a task is a few hundred bytes,
        // and with one-at-a-time checks this loop runs once per check.
        let mut tasks = std::mem::take(&mut self.tasks);
        let mut i = 0;
        while i < tasks.len() {
            match self.poll_task(ctx, backend, &mut tasks[i]) {
                None => i += 1,
                Some(result) => {
                    progressed = true;
                    let found = self.settle(ctx, &tasks[i], result);
                    ctx.recycle_postures(std::mem::take(&mut tasks[i].candidates));
                    // Dropped where it lies: moved out, the task would be copied once more.
                    if i + 1 == tasks.len() {
                        tasks.truncate(i);
                    } else {
                        tasks.swap_remove(i);
                    }
                    if let Some(path) = found {
                        tasks.clear();
                        self.tasks = tasks;
                        return Advance::Found(path);
                    }
                }
            }
        }
        self.tasks = tasks;
        // Start the best open entries, as many as the backend has room for.
        let mut started = 0;
        while self.tasks.len() < self.parallel && (started == 0 || ctx.broker.room() > 0) {
            let Some(entry) = self.open.pop() else {
                break;
            };
            if !entry.goal {
                let state = self.cells.get(&entry.cell).copied().unwrap_or_default();
                if state.closed {
                    continue;
                }
                if state.best_g < entry.g {
                    continue; // a better entry for this cell is (or was) open
                }
                if self
                    .tasks
                    .iter()
                    .any(|t| !t.entry.goal && t.entry.cell == entry.cell)
                {
                    continue;
                }
                if !state.sighted && self.defer_unsighted(ctx, backend, entry) {
                    continue;
                }
            }
            progressed = true;
            started += 1;
            let Some(mut task) = self.start_task(ctx, backend, entry) else {
                if self.parallel == 1 {
                    break;
                }
                continue;
            };
            match self.poll_task(ctx, backend, &mut task) {
                None => self.tasks.push(task),
                Some(result) => {
                    let found = self.settle(ctx, &task, result);
                    ctx.recycle_postures(task.candidates);
                    if let Some(path) = found {
                        self.tasks.clear();
                        return Advance::Found(path);
                    }
                }
            }
            if self.parallel == 1 {
                break;
            }
        }
        if self.tasks.is_empty() && self.open.is_empty() {
            return Advance::Failed(PlanFailure::NoPath);
        }
        if progressed {
            Advance::Progressed
        } else {
            Advance::Stalled
        }
    }
}

/// Index of elbow flexion in [`ArmPosture`].
const ELBOW_FLEXION: usize = 3;

/// How far `q` is from `previous` in the joints that can jump between IK branches: all but
/// elbow flexion. The elbow angle is a function of the shoulder–wrist distance alone, so it
/// cannot flip; near full extension it legitimately changes fast (a 3 cm wrist step from a
/// straight arm bends the elbow by about 0.65 rad), and bounding it would trap an arm that
/// starts straight (a T-pose or a rest pose with straight arms).
pub(crate) fn branch_jump(q: &ArmPosture, previous: &ArmPosture) -> f64 {
    q.0.iter()
        .zip(previous.0.iter())
        .enumerate()
        .filter(|(i, _)| *i != ELBOW_FLEXION)
        .map(|(_, (a, b))| (a - b).abs())
        .fold(0.0, f64::max)
}
