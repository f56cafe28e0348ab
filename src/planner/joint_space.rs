//! The joint-space search: RRT-Connect between the start and the free goal postures, beside
//! the workspace search once that has visited [`super::PlannerConfig::joint_space_after`]
//! cells without a path, and alone once it has ended without one.
//!
//! The workspace search is complete only over what it can represent: one wrist cell at a
//! time, a handful of swivel postures per cell, each within a joint step of its parent, the
//! hand turned only towards the goal's. A reach whose way round lies in joint space (the
//! elbow swung over, the hand turned first and back later) is then reported as having no
//! path although one exists, or found only after thousands of cells: on seeded random boards
//! before a goal, 3 of 80 searches exhausted every cell they could reach (about 7,600) where
//! RRT-Connect over the joints finds a path within a few dozen samples. RRT-Connect (Kuffner
//! & LaValle) grows one tree from the start and one from the free goal postures, each towards
//! random postures and then greedily towards the other tree's newest node. Every motion it
//! adds is a [`MotionCheck`] through the same broker as the workspace search's, so it is
//! proven free in the same way, waits on an asynchronous backend in the same way, and reuses
//! every verdict cached so far.

use std::f64::consts::TAU;

use crate::arm::ik::nearest_feasible_within;
use crate::arm::{ArmModel, ArmPosture, IkGoal, ReachIk};
use crate::collision::CollisionBackend;
use crate::random::SplitMix64;

use super::motion::{MotionCheck, MotionState};
use super::search::{Advance, CoveredPosture, SearchContext};
use super::{GOAL_HAND_VARIANTS, PlanFailure, goal_hand_angles};

/// Longest joint-space move (rad, Euclidean over the 7 joints) a tree grows by at once. A
/// blocked move's check stops at its first blocked sample (`fail_fast`), so longer moves cost
/// little where they fail and cross the arm's joint space (about 12 rad across its
/// limits) in fewer rounds where they pass. Against 0.3 rad (docs/performance.md, session
/// 23): 0.84× the checks summed over 400 seeded random scenes (only the searches that run
/// past 300 cells change), for wrist paths 0.6 % longer in sum; two more of 236 generated
/// arms reached (seeds 5095 and 6005). 1.2 rad reached one more arm but took 1.1× the checks
/// on the arms.
const STEP: f64 = 0.8;

/// Swivel angles sampled per wrist-angle set for the goal tree's roots.
const GOAL_SWIVELS: usize = 12;

/// RRT-Connect over the joints, incremental like the searches: each call polls the checks in
/// progress and starts the next ones.
///
/// With a synchronous backend one piece of work is in progress at a time, RRT-Connect as
/// published. Late verdicts would make each of its moves wait for a round trip (2–3 frames
/// for a GPU readback) and a hard reach take thousands of frames, so an asynchronous backend
/// gets several *lanes*, as many as the planner's speculation width (half as many while the
/// workspace search runs beside this one, since both share the checks in flight): each grows a tree
/// towards its own random posture, or connects the trees, at the same time as the others.
/// The trees only gain nodes, so a lane's move from a node stays valid whatever the others
/// add meanwhile.
#[derive(Clone, Debug)]
pub struct JointSpaceSearch {
    /// The start's tree (`0`) and the goal postures' (`1`).
    trees: [Vec<TreeNode>; 2],
    /// Goal postures not yet checked, the next one last: one swivel angle's, over every
    /// wrist-angle set, at a time.
    goal_candidates: Vec<ArmPosture>,
    /// The wrist-angle sets the goal postures take ([`JointSpaceSearch::new`]).
    goal_hands: Vec<[f64; 3]>,
    /// The goal's natural swivel, and how many swivels' postures have been made.
    goal_swivel: f64,
    swivels_made: usize,
    /// The swivels whose goal postures have been made: sampled swivels moved to the same
    /// feasible one make theirs once.
    swivels_tried: Vec<f64>,
    rng: SplitMix64,
    /// Which tree grows towards the next random posture.
    grow: usize,
    /// The work in progress, one entry per lane (one with a synchronous backend).
    lanes: Vec<Pending>,
    /// Most random postures to draw; those drawn are counted in
    /// [`SearchContext::joint_space_samples`], reset with each query as this search is.
    max_samples: usize,
    /// Why the workspace search failed: what is reported if this one fails too.
    search_failure: PlanFailure,
}

#[derive(Clone, Copy, Debug)]
struct TreeNode {
    at: CoveredPosture,
    parent: Option<u32>,
}

#[derive(Clone, Debug)]
enum Pending {
    /// Nothing in progress: start the next piece of work.
    Idle,
    /// A goal posture being checked as a root of the goal tree.
    Root(MotionCheck),
    /// `tree` growing from node `from` towards a random posture.
    Extend {
        check: MotionCheck,
        tree: usize,
        from: u32,
    },
    /// The other tree of `tree` growing from node `from` towards `tree`'s node `target`.
    Connect {
        check: MotionCheck,
        tree: usize,
        from: u32,
        target: u32,
    },
    /// A lane with nothing more to do (the samples are spent, or no goal posture is free):
    /// the search fails once every lane is done, or once one is and no lane has a check in
    /// progress.
    Done,
}

impl JointSpaceSearch {
    /// A search from `start` towards the goal of `ctx`, drawing at most `max_samples` random
    /// postures; `search_failure` is reported should it find no path.
    ///
    /// The goal tree's roots are the goal's postures with the start's hand and then, with
    /// [`super::PlannerConfig::hand_turning`], with each wrist-angle set of
    /// [`goal_hand_angles`], at the natural swivel first and then at swivels that each halve a
    /// gap left by the earlier ones: one is checked before each random sample, so that the
    /// goal tree has roots as soon as the start's tree has grown a little, and a goal that
    /// needs the hand turned costs no more checks than one that does not.
    pub fn new(
        ctx: &mut SearchContext,
        start: CoveredPosture,
        max_samples: usize,
        search_failure: PlanFailure,
    ) -> Self {
        let goal = ctx.goal_ik();
        let (goal_hands, goal_swivel) =
            goal_hands(&ctx.model, &goal, &start.posture, ctx.config.hand_turning);
        Self {
            trees: [
                vec![TreeNode {
                    at: start,
                    parent: None,
                }],
                Vec::new(),
            ],
            goal_candidates: Vec::new(),
            goal_hands,
            goal_swivel,
            swivels_made: 0,
            swivels_tried: Vec::new(),
            // Seeded by the query so that the same query plans the same path.
            rng: SplitMix64::new(seed_of(&start.posture, ctx.target.position.to_array())),
            grow: 0,
            lanes: vec![Pending::Idle],
            max_samples,
            search_failure,
        }
    }

    /// Polls each lane's check in progress, or starts its next one; at least `lanes` lanes
    /// work at once from now on (1 with a synchronous backend; the width never shrinks within
    /// a query).
    ///
    /// `Found` as soon as a lane joins the trees; `Failed` once every lane is done, or once a
    /// lane is and no lane has a check in progress (an idle lane would then fail too: no
    /// sample is left to draw, or no goal posture to check); `Progressed` if any lane moved
    /// on; else `Stalled`, every lane waiting on verdicts or on another lane's goal posture.
    pub fn advance(
        &mut self,
        ctx: &mut SearchContext,
        backend: &dyn CollisionBackend,
        lanes: usize,
    ) -> Advance {
        if self.lanes.len() < lanes {
            self.lanes.resize(lanes, Pending::Idle);
        }
        let (mut progressed, mut failed) = (false, false);
        for lane in 0..self.lanes.len() {
            if matches!(self.lanes[lane], Pending::Done) {
                continue;
            }
            let pending = std::mem::replace(&mut self.lanes[lane], Pending::Idle);
            match self.advance_lane(lane, pending, ctx, backend) {
                found @ Advance::Found(_) => return found,
                Advance::Progressed => progressed = true,
                Advance::Stalled => {}
                Advance::Failed(_) => {
                    self.lanes[lane] = Pending::Done;
                    failed = true;
                }
            }
        }
        let in_progress = |l: &Pending| !matches!(l, Pending::Idle | Pending::Done);
        if failed && !self.lanes.iter().any(in_progress)
            || self.lanes.iter().all(|l| matches!(l, Pending::Done))
        {
            return Advance::Failed(self.search_failure.clone());
        }
        if progressed {
            Advance::Progressed
        } else {
            Advance::Stalled
        }
    }

    /// Polls one lane's check in progress (`pending`, taken out of the lane), or starts the
    /// lane's next one; what follows is left in the lane.
    fn advance_lane(
        &mut self,
        lane: usize,
        pending: Pending,
        ctx: &mut SearchContext,
        backend: &dyn CollisionBackend,
    ) -> Advance {
        match pending {
            // Skipped by `advance`; a done lane stays done.
            Pending::Done => {
                self.lanes[lane] = Pending::Done;
                Advance::Stalled
            }
            Pending::Idle => self.start_next(lane, ctx),
            Pending::Root(mut check) => match check.poll(&mut ctx.broker, &ctx.bound, backend) {
                MotionState::Waiting => self.wait(lane, Pending::Root(check)),
                MotionState::Free(cover) => {
                    self.trees[1].push(TreeNode {
                        at: CoveredPosture {
                            posture: check.to,
                            cover,
                        },
                        parent: None,
                    });
                    self.sample(lane, ctx)
                }
                MotionState::Blocked => self.sample(lane, ctx),
            },
            Pending::Extend {
                mut check,
                tree,
                from,
            } => match check.poll(&mut ctx.broker, &ctx.bound, backend) {
                MotionState::Waiting => self.wait(lane, Pending::Extend { check, tree, from }),
                MotionState::Free(cover) => {
                    let target = self.push(tree, from, check.to, cover);
                    self.connect_towards(lane, tree, target)
                }
                MotionState::Blocked => {
                    self.grow = 1 - self.grow;
                    Advance::Progressed
                }
            },
            Pending::Connect {
                mut check,
                tree,
                from,
                target,
            } => match check.poll(&mut ctx.broker, &ctx.bound, backend) {
                MotionState::Waiting => self.wait(
                    lane,
                    Pending::Connect {
                        check,
                        tree,
                        from,
                        target,
                    },
                ),
                MotionState::Free(cover) => {
                    let other = 1 - tree;
                    let reached = check.to == self.trees[tree][target as usize].at.posture;
                    let node = self.push(other, from, check.to, cover);
                    if reached {
                        return Advance::Found(self.joined(tree, target, node));
                    }
                    self.continue_connect(lane, tree, target, node)
                }
                MotionState::Blocked => {
                    self.grow = 1 - self.grow;
                    Advance::Progressed
                }
            },
        }
    }

    /// Sets what is reported should this search fail: the workspace search's failure, once
    /// that search has ended.
    pub fn set_search_failure(&mut self, failure: PlanFailure) {
        self.search_failure = failure;
    }

    fn wait(&mut self, lane: usize, pending: Pending) -> Advance {
        self.lanes[lane] = pending;
        Advance::Stalled
    }

    /// Checks the next goal posture as a root, or, with none left, draws a sample.
    fn start_next(&mut self, lane: usize, ctx: &mut SearchContext) -> Advance {
        if self.goal_candidates.is_empty() {
            self.make_goal_candidates(ctx);
        }
        if let Some(q) = self.goal_candidates.pop() {
            self.lanes[lane] = Pending::Root(MotionCheck::posture(q));
            return Advance::Progressed;
        }
        self.sample(lane, ctx)
    }

    /// Grows the tree whose turn it is towards a random posture within the joint limits.
    fn sample(&mut self, lane: usize, ctx: &mut SearchContext) -> Advance {
        if self.trees[1].is_empty()
            && self.goal_candidates.is_empty()
            && self.swivels_made >= GOAL_SWIVELS
        {
            // Another lane's goal posture may still be found free: wait for it.
            if self.lanes.iter().any(|l| matches!(l, Pending::Root(_))) {
                return Advance::Stalled;
            }
            // No goal posture is free with any hand: nothing to grow towards.
            return Advance::Failed(self.search_failure.clone());
        }
        if self.trees[1].is_empty() {
            return Advance::Progressed;
        }
        if ctx.joint_space_samples >= self.max_samples {
            return Advance::Failed(self.search_failure.clone());
        }
        ctx.joint_space_samples += 1;
        let q = ctx.model.random_posture(&mut self.rng);
        let tree = self.grow;
        let from = self.nearest(tree, &q);
        let at = self.trees[tree][from as usize].at;
        self.lanes[lane] = Pending::Extend {
            check: MotionCheck::new(at.posture, Some(at.cover), steer(&at.posture, &q), true),
            tree,
            from,
        };
        Advance::Progressed
    }

    /// Starts growing the other tree from its node nearest `tree`'s node `target`.
    fn connect_towards(&mut self, lane: usize, tree: usize, target: u32) -> Advance {
        let goal = self.trees[tree][target as usize].at.posture;
        let from = self.nearest(1 - tree, &goal);
        self.continue_connect(lane, tree, target, from)
    }

    /// Grows the other tree of `tree` one move from its node `from` towards `tree`'s `target`.
    fn continue_connect(&mut self, lane: usize, tree: usize, target: u32, from: u32) -> Advance {
        let goal = self.trees[tree][target as usize].at.posture;
        let at = self.trees[1 - tree][from as usize].at;
        self.lanes[lane] = Pending::Connect {
            check: MotionCheck::new(at.posture, Some(at.cover), steer(&at.posture, &goal), true),
            tree,
            from,
            target,
        };
        Advance::Progressed
    }

    /// The goal postures of the next swivel angle (the natural one first, then each halving
    /// a gap the earlier ones left) over every wrist-angle set, in reverse.
    fn make_goal_candidates(&mut self, ctx: &mut SearchContext) {
        if self.swivels_made >= GOAL_SWIVELS {
            // Every swivel's postures made: a lane waiting on another's goal posture asks
            // every round, and the IK need not be set up for nothing.
            return;
        }
        let Ok(ik) = ReachIk::new(&ctx.model, &ctx.goal_ik()) else {
            self.swivels_made = GOAL_SWIVELS;
            return;
        };
        let intervals = ik.feasible_intervals();
        while self.goal_candidates.is_empty() && self.swivels_made < GOAL_SWIVELS {
            let sampled = self.goal_swivel + TAU * van_der_corput(self.swivels_made);
            self.swivels_made += 1;
            // A goal that fixes the hand's orientation is often within the wrist's limits
            // over a few degrees of swivel only, between the sampled ones: a sampled swivel
            // outside every feasible interval stands for the nearest one instead.
            let Some(phi) = nearest_feasible_within(&intervals, sampled, FEASIBLE_INSET) else {
                self.swivels_made = GOAL_SWIVELS;
                return;
            };
            if self.swivels_tried.contains(&phi) {
                continue;
            }
            self.swivels_tried.push(phi);
            for hand in self.goal_hands.iter().rev() {
                ctx.ik_solves += 1;
                if let Some(q) = ik.clone().with_hand_angles(*hand).feasible_posture(phi) {
                    self.goal_candidates.push(q);
                }
            }
        }
    }

    fn push(&mut self, tree: usize, parent: u32, posture: ArmPosture, cover: f64) -> u32 {
        let nodes = &mut self.trees[tree];
        nodes.push(TreeNode {
            at: CoveredPosture { posture, cover },
            parent: Some(parent),
        });
        (nodes.len() - 1) as u32
    }

    /// The node of `tree` nearest `q` in joint space (a linear scan: the trees stay small).
    fn nearest(&self, tree: usize, q: &ArmPosture) -> u32 {
        let mut best = (f64::INFINITY, 0);
        for (i, node) in self.trees[tree].iter().enumerate() {
            let d = node.at.posture.distance(q);
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1 as u32
    }

    /// The path through `tree`'s node `a` and the other tree's node `b`, which are the same
    /// posture, start first.
    fn joined(&self, tree: usize, a: u32, b: u32) -> Vec<CoveredPosture> {
        let (start_side, goal_side) = if tree == 0 { (a, b) } else { (b, a) };
        let mut path = self.chain(0, start_side);
        path.reverse();
        let mut rest = self.chain(1, goal_side);
        // The meeting posture is in both chains; keep the larger cover of the two.
        if let (Some(last), Some(first)) = (path.last_mut(), rest.first()) {
            last.cover = last.cover.max(first.cover);
        }
        rest.remove(0);
        path.extend(rest);
        path
    }

    /// From `tree`'s node `index` to its root.
    fn chain(&self, tree: usize, index: u32) -> Vec<CoveredPosture> {
        let nodes = &self.trees[tree];
        let mut out = vec![nodes[index as usize].at];
        let mut at = nodes[index as usize].parent;
        while let Some(p) = at {
            out.push(nodes[p as usize].at);
            at = nodes[p as usize].parent;
        }
        out
    }
}

/// The wrist-angle sets of the goal tree's roots: `start`'s, then (position goals,
/// `turn_hand`) each of [`goal_hand_angles`]'s; with the goal's natural swivel.
fn goal_hands(
    model: &ArmModel,
    goal: &IkGoal,
    start: &ArmPosture,
    turn_hand: bool,
) -> (Vec<[f64; 3]>, f64) {
    let start_hand = start.wrist_angles();
    let mut hands = vec![start_hand];
    let Ok(ik) = ReachIk::new(model, goal) else {
        return (hands, 0.0);
    };
    if turn_hand && !ik.constrains_hand() {
        hands.extend(
            (0..GOAL_HAND_VARIANTS)
                .map(goal_hand_angles)
                .filter(|h| *h != start_hand),
        );
    }
    (hands, ik.natural_swivel())
}

/// How far inside a feasible interval (rad) a goal root's swivel moved there is put, where
/// the interval is that wide: at its very end the posture meets a joint limit.
const FEASIBLE_INSET: f64 = 0.05;

/// The `j`-th term of the base-2 van der Corput sequence in `[0, 1)`.
fn van_der_corput(mut j: usize) -> f64 {
    let (mut x, mut scale) = (0.0, 0.5);
    while j > 0 {
        if j & 1 == 1 {
            x += scale;
        }
        j >>= 1;
        scale *= 0.5;
    }
    x
}

/// `from` moved towards `to` by at most [`STEP`].
fn steer(from: &ArmPosture, to: &ArmPosture) -> ArmPosture {
    let d = from.distance(to);
    if d <= STEP {
        *to
    } else {
        from.lerp(to, STEP / d)
    }
}

/// A seed from the query's start and goal.
fn seed_of(start: &ArmPosture, goal: [f64; 3]) -> u64 {
    start
        .0
        .iter()
        .chain(goal.iter())
        .fold(0x9e37_79b9_7f4a_7c15_u64, |h, x| {
            (h.rotate_left(7) ^ x.to_bits()).wrapping_mul(0x0100_0000_01b3)
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn van_der_corput_halves_the_gaps() {
        let terms: Vec<f64> = (0..4).map(van_der_corput).collect();
        assert_eq!(terms, vec![0.0, 0.5, 0.25, 0.75]);
    }

    #[test]
    fn steering_moves_at_most_one_step_and_stops_at_the_target() {
        let a = ArmPosture([0.0; 7]);
        let far = ArmPosture([1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let near = ArmPosture([0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert!((a.distance(&steer(&a, &far)) - STEP).abs() < 1e-12);
        assert_eq!(steer(&a, &near), near);
    }
}
