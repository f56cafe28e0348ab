//! The per-character work: build the rig, follow the goal, step the search, execute the path,
//! write the joints.

use bevy::ecs::entity::Entities;
use bevy::math::DQuat;
use bevy::prelude::*;

use crate::arm::{ArmModel, ArmPosture};
use crate::collision::{ArmCapsules, ArmLink, CollisionBackend, CollisionScene};
use crate::planner::{Plan, PlanStatus, ReachPlanner, ReachTarget};

use super::components::{GoalTarget, ReachBlend, ReachFailure, ReachGoal, ReachPhase, ReachState};
use super::config::{BackendSharing, ExecutionTiming, GoalRemoved, ReachSettings};
use super::messages::ReachNotice;
use super::obstacles::{MirroredBackend, ReachCollisionWorld};
use super::rig::{
    ArmRig, BuiltRig, RigError, build_rig, compose_world, compose_world_with, link_rotations,
};

/// One query the planner is working on or has finished.
#[derive(Clone, Debug)]
pub(crate) struct ActiveQuery {
    target: ReachTarget,
    /// Going back to rest after the goal was removed (no messages).
    to_rest: bool,
    /// Reached or failed: the planner has nothing more to do until the goal changes.
    finished: bool,
}

/// A path being executed, parameterised by its joint-space length (sum of the largest joint
/// change of each segment), so that "speed" is the fastest joint's speed.
#[derive(Clone, Debug)]
pub(crate) struct Execution {
    path: Vec<ArmPosture>,
    /// Length at each waypoint, `cumulative[0] = 0`.
    cumulative: Vec<f64>,
    elapsed: f64,
    /// The final hop from a planned rest-wrist posture onto the exact rest posture.
    final_rest_hop: bool,
}

impl Execution {
    fn new(current: ArmPosture, waypoints: &[ArmPosture]) -> Self {
        let mut path = Vec::with_capacity(waypoints.len() + 1);
        path.push(current);
        for w in waypoints {
            if path
                .last()
                .is_none_or(|l: &ArmPosture| l.max_abs_diff(w) >= SAME_WAYPOINT)
            {
                path.push(*w);
            }
        }
        let mut cumulative = vec![0.0];
        for pair in path.windows(2) {
            let last = *cumulative.last().unwrap_or(&0.0);
            cumulative.push(last + pair[0].max_abs_diff(&pair[1]));
        }
        Self {
            path,
            cumulative,
            elapsed: 0.0,
            final_rest_hop: false,
        }
    }

    fn total(&self) -> f64 {
        *self.cumulative.last().unwrap_or(&0.0)
    }

    /// How long the whole path takes.
    fn duration(&self, speed: f64, timing: ExecutionTiming) -> f64 {
        let speed = speed.max(1e-6);
        match timing {
            ExecutionTiming::ConstantSpeed => self.total() / speed,
            // The minimum-jerk profile's peak velocity is 1.875 times its mean.
            ExecutionTiming::MinJerk => 1.875 * self.total() / speed,
        }
    }

    /// Path length covered after `t` seconds.
    fn progress(&self, t: f64, speed: f64, timing: ExecutionTiming) -> f64 {
        let duration = self.duration(speed, timing);
        if duration <= 0.0 || t >= duration {
            return self.total();
        }
        let tau = (t / duration).clamp(0.0, 1.0);
        let s = match timing {
            ExecutionTiming::ConstantSpeed => tau,
            ExecutionTiming::MinJerk => tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau),
        };
        s * self.total()
    }

    /// The posture at path length `s`, and the index of the waypoint it heads to.
    fn at(&self, s: f64) -> (ArmPosture, usize) {
        let last = self.path.len() - 1;
        if s >= self.total() || last == 0 {
            return (self.path[last], last);
        }
        let segment = self.cumulative.partition_point(|&c| c <= s).clamp(1, last);
        let (a, b) = (self.cumulative[segment - 1], self.cumulative[segment]);
        let t = if b > a { (s - a) / (b - a) } else { 1.0 };
        (self.path[segment - 1].lerp(&self.path[segment], t), segment)
    }
}

/// A character's planner, its collision backend and its execution state. Added with
/// [`ArmRig`]; read it for the measured [`ArmModel`] or the planner itself (debug drawing,
/// statistics).
#[derive(Component, Default)]
pub struct ArmPlanner {
    pub(crate) rig: Option<BuiltRig>,
    pub(crate) rig_error: Option<RigError>,
    pub(crate) planner: Option<ReachPlanner>,
    pub(crate) backend: Option<MirroredBackend>,
    pub(crate) query: Option<ActiveQuery>,
    pub(crate) execution: Option<Execution>,
    pub(crate) awaiting_plan: bool,
    pub(crate) posture: ArmPosture,
    /// Whether joint writing drives the skeleton (false until the first reach and after a
    /// finished return to rest).
    pub(crate) engaged: bool,
    pub(crate) last_written: [Option<Transform>; 4],
    pub(crate) notices: Vec<ReachNotice>,
    pub(crate) colliding: Option<ArmLink>,
    pub(crate) epoch_seen: u64,
    pub(crate) blocked_replans: u32,
    /// While planning: the waypoints of proven motions the arm has passed since the current
    /// search started, its start first.
    pub(crate) trail: Vec<ArmPosture>,
    /// While planning: the waypoint the arm moves toward; the arm lies on the proven segment
    /// from the trail's last waypoint to it.
    pub(crate) heading: Option<ArmPosture>,
    /// The [`ReachCollisionWorld::backend_version`] the current query runs against.
    pub(crate) backend_version: u64,
}

impl ArmPlanner {
    /// The arm measured from the rig, placed where the character is now.
    pub fn model(&self) -> Option<&ArmModel> {
        self.rig.as_ref().map(|r| &r.model)
    }

    /// The posture that reproduces the skeleton's rest pose.
    pub fn rest_posture(&self) -> Option<ArmPosture> {
        self.rig.as_ref().map(|r| r.rest_posture)
    }

    /// Why the rig could not be built.
    pub fn rig_error(&self) -> Option<&RigError> {
        self.rig_error.as_ref()
    }

    /// The planner.
    pub fn planner(&self) -> Option<&ReachPlanner> {
        self.planner.as_ref()
    }

    /// The current commanded posture.
    pub fn posture(&self) -> ArmPosture {
        self.posture
    }

    /// The link that blocked the last executed step, if one did.
    pub fn colliding_link(&self) -> Option<ArmLink> {
        self.colliding
    }

    /// The scene of this character's own backend (with [`BackendSharing::PerCharacter`]).
    pub fn backend_scene(&self) -> Option<&CollisionScene> {
        self.backend.as_ref().map(|b| b.backend.scene())
    }

    /// The name of this character's own backend (with [`BackendSharing::PerCharacter`]).
    pub fn backend_name(&self) -> Option<&str> {
        self.backend.as_ref().map(|b| b.backend.name())
    }

    /// Whether joint writing currently drives the skeleton.
    pub fn is_engaged(&self) -> bool {
        self.engaged
    }

    fn fail(&mut self, state: &mut ReachState, failure: ReachFailure) {
        if state.phase != ReachPhase::Failed(failure.clone()) {
            self.notices.push(ReachNotice::Failed(failure.clone()));
        }
        state.phase = ReachPhase::Failed(failure);
        self.execution = None;
        self.awaiting_plan = false;
        if let Some(q) = &mut self.query {
            q.finished = true;
        }
    }

    fn config_for(
        &self,
        settings: &ReachSettings,
        goal: Option<&ReachGoal>,
    ) -> crate::planner::PlannerConfig {
        let mut config = settings.planner;
        if let Some(limit) = goal.and_then(|g| g.time_limit) {
            config.time_limit = limit;
        }
        config
    }

    /// Starts a fresh query from the current posture.
    fn begin(
        &mut self,
        state: &mut ReachState,
        target: ReachTarget,
        to_rest: bool,
        config: crate::planner::PlannerConfig,
    ) {
        let Some(planner) = &mut self.planner else {
            return;
        };
        planner.set_config(config);
        planner.begin(self.posture, target);
        self.query = Some(ActiveQuery {
            target,
            to_rest,
            finished: false,
        });
        self.engaged = true;
        self.colliding = None;
        state.returning = to_rest;
        self.await_plan(state, target);
    }

    /// Waits for the plan of a query just begun or retargeted from the current posture.
    fn await_plan(&mut self, state: &mut ReachState, target: ReachTarget) {
        self.execution = None;
        self.awaiting_plan = true;
        self.trail = vec![self.posture];
        self.heading = None;
        state.phase = ReachPhase::Planning;
        state.path.clear();
        state.target = Some(target.position.as_vec3());
    }

    /// The settings of the running search (what it was begun with), else the world's.
    fn active_config(&self, settings: &ReachSettings) -> crate::planner::PlannerConfig {
        self.planner
            .as_ref()
            .map_or(settings.planner, |p| *p.config())
    }

    /// Begins the unfinished query again from the current posture (what the old search knew
    /// no longer holds).
    fn restart_query(&mut self, state: &mut ReachState, config: crate::planner::PlannerConfig) {
        if let Some(q) = self.query.clone()
            && !q.finished
        {
            self.begin(state, q.target, q.to_rest, config);
        }
    }

    /// The verdict on `posture` if it collides and executed postures are verified (synchronous
    /// backends only).
    fn collision_at(
        &self,
        posture: &ArmPosture,
        backend: &mut dyn CollisionBackend,
        settings: &ReachSettings,
    ) -> Option<crate::collision::CollisionVerdict> {
        if !settings.verify_motion {
            return None;
        }
        let model = &self.rig.as_ref()?.model;
        let capsules = ArmCapsules::from_pose(&model.forward(posture), model.link_radius);
        backend.check_now(&capsules).filter(|v| v.colliding)
    }

    /// The next posture would collide (an obstacle moved onto the way): the arm holds and the
    /// query starts over from here, or fails after too many tries in a row.
    fn on_blocked(
        &mut self,
        state: &mut ReachState,
        link: Option<ArmLink>,
        settings: &ReachSettings,
    ) {
        self.colliding = link.or(Some(ArmLink::UpperArm));
        self.blocked_replans += 1;
        if self.query.is_none() {
            return;
        }
        if self.blocked_replans > settings.max_blocked_replans {
            self.fail(state, ReachFailure::Blocked);
        } else {
            self.restart_query(state, self.active_config(settings));
        }
    }

    /// The goal moved mid-query: continue from the current posture.
    fn retarget(
        &mut self,
        state: &mut ReachState,
        target: ReachTarget,
        config: crate::planner::PlannerConfig,
    ) {
        let Some(planner) = &mut self.planner else {
            return;
        };
        planner.set_config(config);
        planner.retarget(self.posture, target);
        if let Some(q) = &mut self.query {
            q.target = target;
        }
        self.await_plan(state, target);
    }

    /// Starts executing `plan` from where the arm is, through proven motions only; `false`
    /// (and nothing started) when there is no such way onto it.
    fn load_plan(&mut self, state: &mut ReachState, plan: &Plan, epoch: u64) -> bool {
        // The arm may have moved along the search's partial path: join the plan through
        // proven motions only (back along the trail to a waypoint the plan shares). A plan
        // that revalidation confirmed is rejoined where the validation checked the way to.
        let route = route_onto(&self.trail, self.heading, self.posture, &plan.waypoints)
            .map(|r| r.waypoints)
            .or_else(|| {
                let from = self.planner.as_ref()?.rejoin_at()?;
                plan.waypoints.get(from..).map(<[ArmPosture]>::to_vec)
            });
        let Some(route) = route else {
            return false;
        };
        let execution = Execution::new(self.posture, &route);
        state.path = execution.path.clone();
        state.waypoint = 0;
        state.phase = ReachPhase::Moving;
        self.execution = Some(execution);
        self.awaiting_plan = false;
        self.epoch_seen = epoch;
        true
    }
}

/// How the arm gets from where it is onto a path that starts at the current search's start.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Route {
    /// The waypoints to pass, in order.
    pub(crate) waypoints: Vec<ArmPosture>,
    /// How many of the first waypoints go back along the trail.
    pub(crate) back: usize,
}

/// Postures this close (rad, every joint) are the same waypoint.
const SAME_WAYPOINT: f64 = 1e-9;

/// The way from the arm's posture `at` onto `path` through proven motions only. `trail` holds
/// the waypoints passed so far, and the arm lies on the segment from its last one toward
/// `heading`. Where `path` goes on along that segment, the route carries on forward from the
/// first of its waypoints ahead of the arm; otherwise it goes back along `trail` to the latest
/// waypoint `path` shares, then along `path`. `None` when they share none.
pub(crate) fn route_onto(
    trail: &[ArmPosture],
    heading: Option<ArmPosture>,
    at: ArmPosture,
    path: &[ArmPosture],
) -> Option<Route> {
    let same = |a: &ArmPosture, b: &ArmPosture| a.max_abs_diff(b) < SAME_WAYPOINT;
    let (i, m) = (0..trail.len()).rev().find_map(|i| {
        path.iter()
            .rposition(|p| same(p, &trail[i]))
            .map(|m| (i, m))
    })?;
    let last = trail.len() - 1;
    // Already on the segment the path goes along next: carry on forward, from the first of
    // its waypoints ahead of the arm (a plan's long segments are cut into pieces along them).
    if i == last
        && let Some(h) = heading
        && let Some(ahead) = ahead_on_segment(&trail[last], &h, at, &path[m + 1..])
    {
        return Some(Route {
            waypoints: path[m + 1 + ahead..].to_vec(),
            back: 0,
        });
    }
    // Back to trail[i] (the first of these is the trail's last waypoint: a zero step when
    // the arm stands on it), then on along the path.
    let mut waypoints: Vec<ArmPosture> = trail[i..].iter().rev().copied().collect();
    let back = waypoints.len();
    waypoints.extend_from_slice(&path[m + 1..]);
    Some(Route { waypoints, back })
}

/// Where `rest` (a path after `from`) goes straight along the segment `from → to`, through
/// points in order, to `to` itself: the index in `rest` of its first point ahead of `at` (a
/// posture on that segment). `None` when `rest` leaves the segment before `to`.
fn ahead_on_segment(
    from: &ArmPosture,
    to: &ArmPosture,
    at: ArmPosture,
    rest: &[ArmPosture],
) -> Option<usize> {
    // The fraction of the way along the segment, by its largest joint change.
    let axis = (0..7).max_by(|&a, &b| {
        let d = |j: usize| (to.0[j] - from.0[j]).abs();
        d(a).total_cmp(&d(b))
    })?;
    let span = to.0[axis] - from.0[axis];
    if span.abs() < SAME_WAYPOINT {
        return None;
    }
    let along = |q: &ArmPosture| (q.0[axis] - from.0[axis]) / span;
    let arm = along(&at);
    let mut previous = 0.0;
    for (k, q) in rest.iter().enumerate() {
        let t = along(q);
        if !(t > previous && t <= 1.0 + SAME_WAYPOINT)
            || from.lerp(to, t).max_abs_diff(q) >= SAME_WAYPOINT
        {
            return None;
        }
        if t >= 1.0 - SAME_WAYPOINT {
            // `q` is `to`: the first point past the arm, or `to` when the arm is past them all.
            return Some(
                rest[..k]
                    .iter()
                    .position(|p| along(p) > arm + SAME_WAYPOINT)
                    .unwrap_or(k),
            );
        }
        previous = t;
    }
    None
}

/// Moves `planner`'s arm up to `distance` (the largest joint's travel, rad) along `route`,
/// keeping the trail and heading up to date.
fn advance_on_route(planner: &mut ArmPlanner, route: &Route, mut distance: f64) {
    let trail_len = planner.trail.len();
    for (j, w) in route.waypoints.iter().enumerate() {
        let gap = planner.posture.max_abs_diff(w);
        let backward = j < route.back;
        // Going back, waypoint j is trail[trail_len - 1 - j].
        if gap > distance {
            let t = if gap > 0.0 { distance / gap } else { 1.0 };
            planner.posture = planner.posture.lerp(w, t);
            if backward && j > 0 {
                // Part-way back from the waypoint just passed to `w`: the arm lies on the
                // segment from `w` (now the trail's last) toward the one it came from.
                planner.trail.truncate(trail_len - j);
                planner.heading = Some(route.waypoints[j - 1]);
            } else if !backward {
                planner.heading = Some(*w);
            }
            // Going back to the trail's last waypoint keeps the segment (and heading) it is on.
            return;
        }
        distance -= gap;
        planner.posture = *w;
        planner.heading = None;
        if backward {
            planner.trail.truncate(trail_len - j);
        } else {
            planner.trail.push(*w);
        }
    }
}

/// Read-only context shared by the per-character work.
struct PlanContext<'a, 'w, 's> {
    settings: &'a ReachSettings,
    collision: &'a ReachCollisionWorld,
    transforms: &'a Query<'w, 's, (&'static Transform, Option<&'static ChildOf>)>,
    globals: &'a Query<'w, 's, &'static GlobalTransform>,
    entities: &'a Entities,
}

fn resolve_target(goal: &ReachGoal, ctx: &PlanContext) -> Result<ReachTarget, ReachFailure> {
    let position = match goal.target {
        GoalTarget::Point(p) => p,
        GoalTarget::Entity { entity, offset } => ctx
            .globals
            .get(entity)
            .map(|g| g.transform_point(offset))
            .map_err(|_| ReachFailure::TargetMissing(entity))?,
    };
    if !position.is_finite()
        || !goal.tolerance.is_finite()
        || goal.orientation.is_some_and(|q| !q.is_finite())
    {
        return Err(ReachFailure::NonFiniteGoal);
    }
    Ok(ReachTarget {
        position: position.as_dvec3(),
        orientation: goal.orientation.map(|q| q.as_dquat().normalize()),
        tolerance: goal.tolerance.max(1e-4) as f64,
    })
}

fn target_moved(old: &ReachTarget, new: &ReachTarget, fraction: f64) -> bool {
    let orientation_changed = match (old.orientation, new.orientation) {
        (None, None) => false,
        (Some(a), Some(b)) => a.angle_between(b) > 1e-3,
        _ => true,
    };
    old.position.distance(new.position) > fraction * new.tolerance
        || orientation_changed
        || (old.tolerance - new.tolerance).abs() > 1e-9
}

/// Builds (or rebuilds) the rig when needed; false when the character cannot plan.
fn ensure_rig(
    entity: Entity,
    rig: &Ref<ArmRig>,
    planner: &mut ArmPlanner,
    state: &mut ReachState,
    ctx: &PlanContext,
) -> bool {
    let stale = match &planner.rig {
        Some(built) => rig.is_changed() && built.rig != **rig,
        None => true,
    };
    if stale {
        match build_rig(entity, rig, ctx.transforms, |e| ctx.entities.contains(e)) {
            Ok(built) => {
                let model = built.model.clone();
                planner.posture = model.clamp(&built.rest_posture);
                // The rest posture reproduces the skeleton within the limits wherever some
                // posture can; where none can, the first reach starts from the clamped one,
                // so the arm will jump there. Say so once, at build time.
                let (rest, clamped) = (
                    model.forward(&built.rest_posture),
                    model.forward(&planner.posture),
                );
                let moved = [
                    rest.elbow.distance(clamped.elbow),
                    rest.wrist.distance(clamped.wrist),
                    rest.hand_tip.distance(clamped.hand_tip),
                ]
                .into_iter()
                .fold(0.0, f64::max);
                if moved > 1e-3 {
                    warn!(
                        "arm of {entity}: the skeleton's pose lies outside the joint limits; \
                         reaches start from it clamped into them, {:.0} mm away",
                        moved * 1e3
                    );
                }
                planner.planner = Some(ReachPlanner::new(model, ctx.settings.planner));
                planner.rig = Some(built);
                planner.rig_error = None;
                planner.query = None;
                planner.execution = None;
                planner.awaiting_plan = false;
                planner.engaged = false;
                planner.last_written = [None; 4];
                state.phase = ReachPhase::Idle;
                state.posture = planner.posture;
                state.path.clear();
            }
            Err(error) => {
                planner.rig = None;
                planner.planner = None;
                planner.rig_error = Some(error.clone());
                planner.fail(state, ReachFailure::Rig(error));
                return false;
            }
        }
    }
    // Follow the character: the shoulder where the skeleton has it now, the frame turned
    // with the character.
    let Some(built) = &planner.rig else {
        return false;
    };
    let (Ok(shoulder), Ok(character)) = (
        compose_world(built.rig.shoulder, ctx.transforms),
        compose_world(entity, ctx.transforms),
    ) else {
        return true;
    };
    let (_, rotation, _) = character.to_scale_rotation_translation();
    let frame = (rotation.as_dquat() * built.frame_in_character).normalize();
    let position = shoulder.translation().as_dvec3();
    if position.distance(built.model.shoulder) > 1e-6
        || frame.angle_between(built.model.frame) > 1e-6
    {
        // Execution checks and joint writing always use the true placement.
        let model = built
            .model
            .clone()
            .with_shoulder(position)
            .with_frame(frame);
        if let Some(built) = &mut planner.rig {
            built.model = model.clone();
        }
        // The search plans in world space: once the character has drifted noticeably from
        // where its planner thinks it is, replan from the current posture. Smaller drifts
        // are covered by the per-step check of every executed posture.
        let drifted = planner.planner.as_ref().is_none_or(|p| {
            p.model().shoulder.distance(position) > PLACEMENT_DRIFT
                || p.model().frame.angle_between(frame) > PLACEMENT_DRIFT_ANGLE
        });
        if drifted {
            let config = planner.active_config(ctx.settings);
            planner.planner = Some(ReachPlanner::new(model, config));
            planner.restart_query(state, config);
        }
    }
    true
}

/// How far (m) a character may move from where its planner placed it before it replans.
const PLACEMENT_DRIFT: f64 = 0.01;
/// How far (rad) a character may turn before it replans.
const PLACEMENT_DRIFT_ANGLE: f64 = 0.02;

/// Goal handling, revalidation and one bounded search step for one character.
fn plan_character(
    entity: Entity,
    rig: &Ref<ArmRig>,
    goal: Option<&Ref<ReachGoal>>,
    planner: &mut ArmPlanner,
    state: &mut ReachState,
    backend: &mut dyn CollisionBackend,
    ctx: &PlanContext,
) {
    if !ensure_rig(entity, rig, planner, state, ctx) {
        return;
    }
    let settings = ctx.settings;
    if planner.backend_version != ctx.collision.backend_version() {
        // A new backend: checks in flight on the old one never come back.
        planner.backend_version = ctx.collision.backend_version();
        if planner.awaiting_plan {
            planner.restart_query(state, planner.active_config(settings));
        }
    }
    match goal {
        Some(goal) => {
            let target = match resolve_target(goal, ctx) {
                Ok(t) => t,
                Err(failure) => {
                    planner.fail(state, failure);
                    return;
                }
            };
            let config = planner.config_for(settings, Some(goal));
            match planner.query.clone() {
                Some(q) if !q.to_rest && !goal.is_added() => {
                    if target_moved(&q.target, &target, settings.retarget_fraction) {
                        if q.finished {
                            planner.notices.push(ReachNotice::Started);
                            planner.blocked_replans = 0;
                            planner.begin(state, target, false, config);
                        } else {
                            planner.retarget(state, target, config);
                        }
                    }
                }
                _ => {
                    planner.notices.push(ReachNotice::Started);
                    planner.blocked_replans = 0;
                    planner.begin(state, target, false, config);
                }
            }
        }
        None => {
            if let Some(q) = planner.query.clone()
                && !q.to_rest
            {
                match settings.goal_removed {
                    GoalRemoved::Stay => {
                        planner.query = None;
                        planner.execution = None;
                        planner.awaiting_plan = false;
                        state.phase = ReachPhase::Idle;
                        state.target = None;
                    }
                    GoalRemoved::ReturnToRest => {
                        if let Some(built) = &planner.rig {
                            let rest = built.model.forward(&built.model.clamp(&built.rest_posture));
                            let target = ReachTarget {
                                position: rest.wrist,
                                orientation: Some(rest.hand_rotation),
                                tolerance: 0.005,
                            };
                            let config = planner.config_for(settings, None);
                            planner.begin(state, target, true, config);
                        }
                    }
                }
            }
        }
    }

    // Obstacles moved while executing: re-check the rest of the path from the current
    // posture, replanning if it is blocked.
    let epoch = backend.epoch();
    if let (Some(execution), Some(p)) = (&planner.execution, &mut planner.planner)
        && epoch != planner.epoch_seen
    {
        let (_, next) =
            execution.at(execution.progress(execution.elapsed, settings.speed, settings.timing));
        let from = execution_waypoint_to_plan_index(execution, next, p.plan());
        if !p.revalidate(planner.posture, from, backend) {
            planner.execution = None;
            planner.awaiting_plan = true;
            // The repair searches from here: its partial path starts where the arm is.
            planner.trail = vec![planner.posture];
            planner.heading = None;
            state.phase = ReachPhase::Planning;
            state.path.clear();
        }
        planner.epoch_seen = epoch;
    }

    if planner.awaiting_plan
        && let Some(p) = &mut planner.planner
    {
        let status = p.step(backend, settings.budget).clone();
        state.stats = *p.stats();
        match status {
            PlanStatus::Found => {
                if let Some(plan) = p.plan().cloned()
                    && !planner.load_plan(state, &plan, epoch)
                {
                    // No proven way onto it from here: plan again from where the arm is.
                    let config = planner.active_config(settings);
                    planner.restart_query(state, config);
                }
            }
            PlanStatus::Failed(failure) => {
                let to_rest = planner.query.as_ref().is_some_and(|q| q.to_rest);
                if to_rest {
                    // Could not get back to rest: hold where the arm is.
                    planner.query = None;
                    planner.awaiting_plan = false;
                    state.phase = ReachPhase::Idle;
                    state.returning = false;
                } else {
                    planner.fail(state, ReachFailure::Plan(failure));
                }
            }
            PlanStatus::Searching | PlanStatus::Idle => state.phase = ReachPhase::Planning,
        }
    }
    state.posture = planner.posture;
}

/// The plan's waypoint index matching the execution's waypoint `next` (the execution path may
/// have the current posture prepended).
fn execution_waypoint_to_plan_index(
    execution: &Execution,
    next: usize,
    plan: Option<&Plan>,
) -> usize {
    let Some(plan) = plan else {
        return 0;
    };
    let target = execution.path[next.min(execution.path.len() - 1)];
    plan.waypoints
        .iter()
        .position(|w| w.max_abs_diff(&target) < SAME_WAYPOINT)
        .unwrap_or(0)
}

type CharacterQuery<'w, 's> = Query<
    'w,
    's,
    (
        Entity,
        Ref<'static, ArmRig>,
        Option<Ref<'static, ReachGoal>>,
        &'static mut ArmPlanner,
        &'static mut ReachState,
    ),
>;

/// Builds rigs, follows goals and steps every character's search.
pub(crate) fn plan_reaches(
    settings: Res<ReachSettings>,
    mut collision: ResMut<ReachCollisionWorld>,
    transforms: Query<(&'static Transform, Option<&'static ChildOf>)>,
    globals: Query<&'static GlobalTransform>,
    entities: &Entities,
    mut characters: CharacterQuery,
    mut removed: RemovedComponents<ArmPlanner>,
) {
    for gone in removed.read() {
        collision.router.forget(gone);
    }
    match collision.sharing() {
        BackendSharing::PerCharacter => {
            let ctx = PlanContext {
                settings: &settings,
                collision: &collision,
                transforms: &transforms,
                globals: &globals,
                entities,
            };
            characters
                .par_iter_mut()
                .for_each(|(entity, rig, goal, mut planner, mut state)| {
                    let mut backend = match planner.backend.take() {
                        Some(mut b) => {
                            b.sync(ctx.collision);
                            b
                        }
                        None => MirroredBackend::new(ctx.collision),
                    };
                    plan_character(
                        entity,
                        &rig,
                        goal.as_ref(),
                        &mut planner,
                        &mut state,
                        &mut *backend.backend,
                        &ctx,
                    );
                    planner.backend = Some(backend);
                });
        }
        BackendSharing::Shared => {
            let Some(mut shared) = collision.shared.take() else {
                return;
            };
            shared.sync(&collision);
            let mut router = std::mem::take(&mut collision.router);
            let ctx = PlanContext {
                settings: &settings,
                collision: &collision,
                transforms: &transforms,
                globals: &globals,
                entities,
            };
            for (entity, rig, goal, mut planner, mut state) in &mut characters {
                // Left over from per-character sharing before a reconfigure.
                planner.backend = None;
                let mut view = router.view(&mut *shared.backend, entity);
                plan_character(
                    entity,
                    &rig,
                    goal.as_ref(),
                    &mut planner,
                    &mut state,
                    &mut view,
                    &ctx,
                );
            }
            collision.router = router;
            collision.shared = Some(shared);
        }
    }
}

/// Advances one character along its path, checking each new posture before accepting it.
fn execute_character(
    planner: &mut ArmPlanner,
    state: &mut ReachState,
    backend: &mut dyn CollisionBackend,
    settings: &ReachSettings,
    dt: f64,
) {
    let Some(mut execution) = planner.execution.take() else {
        follow_partial_path(planner, state, backend, settings, dt);
        return;
    };
    let previous_elapsed = execution.elapsed;
    execution.elapsed += dt;
    let s = execution.progress(execution.elapsed, settings.speed, settings.timing);
    let (posture, waypoint) = execution.at(s);
    if let Some(verdict) = planner.collision_at(&posture, backend, settings) {
        // Never write a colliding posture: hold, and replan from here.
        execution.elapsed = previous_elapsed;
        if execution.final_rest_hop {
            planner.colliding = verdict.link.or(Some(ArmLink::UpperArm));
            planner.query = None;
            state.phase = ReachPhase::Idle;
            state.returning = false;
        } else {
            planner.on_blocked(state, verdict.link, settings);
        }
        return;
    }
    planner.colliding = None;
    planner.posture = posture;
    state.posture = posture;
    state.waypoint = waypoint;
    if s < execution.total() {
        planner.execution = Some(execution);
        return;
    }
    // Arrived at the end of the path.
    let Some(query) = planner.query.as_mut() else {
        return;
    };
    if !query.to_rest {
        query.finished = true;
        state.phase = ReachPhase::Reached;
        planner.notices.push(ReachNotice::Completed);
        return;
    }
    let rest = planner.rig.as_ref().map(|r| r.model.clamp(&r.rest_posture));
    match rest {
        Some(rest) if !execution.final_rest_hop && rest.max_abs_diff(&posture) >= SAME_WAYPOINT => {
            let mut hop = Execution::new(posture, &[rest]);
            hop.final_rest_hop = true;
            state.path = hop.path.clone();
            planner.execution = Some(hop);
        }
        _ => {
            // Back at rest: hand the skeleton back to animation.
            planner.query = None;
            planner.engaged = false;
            planner.last_written = [None; 4];
            state.phase = ReachPhase::Idle;
            state.returning = false;
            state.target = None;
            state.path.clear();
        }
    }
}

/// Planning and execution (the paper's): while the search goes on, the arm starts along its
/// best partial path, whose every motion is already proven free. Only with motion checks; the
/// paper's node-only checks prove nothing between nodes.
fn follow_partial_path(
    planner: &mut ArmPlanner,
    state: &mut ReachState,
    backend: &mut dyn CollisionBackend,
    settings: &ReachSettings,
    dt: f64,
) {
    if !settings.execute_while_planning || !planner.awaiting_plan {
        return;
    }
    let Some(p) = planner.planner.as_ref() else {
        return;
    };
    if !p.config().motion_checks || *p.status() != PlanStatus::Searching {
        return;
    }
    let path = p.partial_path();
    let Some(route) = route_onto(&planner.trail, planner.heading, planner.posture, &path) else {
        return;
    };
    let before = (planner.posture, planner.trail.clone(), planner.heading);
    advance_on_route(planner, &route, settings.speed.max(0.0) * dt);
    if planner.posture.max_abs_diff(&before.0) < SAME_WAYPOINT {
        return;
    }
    if let Some(verdict) = planner.collision_at(&planner.posture, backend, settings) {
        (planner.posture, planner.trail, planner.heading) = before;
        planner.on_blocked(state, verdict.link, settings);
        return;
    }
    planner.colliding = None;
    state.posture = planner.posture;
    // The smoother keeps what the arm has executed, and the way it is going.
    if let Some(p) = planner.planner.as_mut() {
        p.keep_executed(&planner.trail, planner.heading);
    }
}

/// Moves every character along its path.
pub(crate) fn execute_reaches(
    settings: Res<ReachSettings>,
    time: Res<Time>,
    mut collision: ResMut<ReachCollisionWorld>,
    mut characters: Query<(Entity, &mut ArmPlanner, &mut ReachState)>,
) {
    let dt = time.delta_secs_f64();
    match collision.sharing() {
        BackendSharing::PerCharacter => {
            characters
                .par_iter_mut()
                .for_each(|(_, mut planner, mut state)| {
                    let Some(mut backend) = planner.backend.take() else {
                        return;
                    };
                    execute_character(
                        &mut planner,
                        &mut state,
                        &mut *backend.backend,
                        &settings,
                        dt,
                    );
                    planner.backend = Some(backend);
                });
        }
        BackendSharing::Shared => {
            let Some(mut shared) = collision.shared.take() else {
                return;
            };
            let mut router = std::mem::take(&mut collision.router);
            for (entity, mut planner, mut state) in &mut characters {
                let mut view = router.view(&mut *shared.backend, entity);
                execute_character(&mut planner, &mut state, &mut view, &settings, dt);
            }
            collision.router = router;
            collision.shared = Some(shared);
        }
    }
}

/// Writes every engaged character's posture onto its skeleton, blended over the animated pose.
pub(crate) fn write_joints(
    mut characters: Query<(&mut ArmPlanner, &ReachBlend)>,
    mut transforms: Query<(&mut Transform, Option<&ChildOf>)>,
) {
    for (mut planner, blend) in &mut characters {
        let planner = &mut *planner;
        let (Some(built), true) = (&planner.rig, planner.engaged) else {
            continue;
        };
        // Weight 0 writes the animated pose back unchanged (or the rest pose when nothing
        // animates the joint), so fading IK out never leaves the arm stuck where IK put it.
        let weight = if blend.0.is_finite() {
            blend.0.clamp(0.0, 1.0)
        } else {
            1.0
        };
        let pose = built.model.forward(&planner.posture);
        let links = link_rotations(&pose);
        let joints = built.rig.joints();
        let positions = [pose.shoulder, pose.elbow, pose.wrist, pose.hand_tip];
        for k in 0..4 {
            let entity = joints[k];
            let parent_world = match transforms.get(entity) {
                Ok((_, Some(parent))) => compose_world_with(parent.parent(), |e| {
                    transforms
                        .get(e)
                        .ok()
                        .map(|(t, p)| (*t, p.map(|p| p.parent())))
                })
                .ok(),
                Ok((_, None)) => Some(GlobalTransform::IDENTITY),
                Err(_) => None,
            };
            let Some(parent_world) = parent_world else {
                continue;
            };
            let Ok((mut transform, _)) = transforms.get_mut(entity) else {
                continue;
            };
            let (_, parent_rotation, _) = parent_world.to_scale_rotation_translation();
            let mut target = *transform;
            if k < 3 {
                let world_rotation: DQuat = links[k] * built.offsets[k];
                target.rotation =
                    (parent_rotation.inverse() * world_rotation.as_quat()).normalize();
            }
            if k > 0 && !built.direct_child[k - 1] {
                target.translation = parent_world
                    .affine()
                    .inverse()
                    .transform_point3(positions[k].as_vec3());
            }
            // Blend against the animated pose; when nothing but this system wrote the joint
            // since last frame, the animated pose is the rest pose.
            let base = match planner.last_written[k] {
                Some(last) if last == *transform => built.rest_locals[k],
                _ => *transform,
            };
            let blended = if weight >= 1.0 {
                target
            } else {
                Transform {
                    translation: base.translation.lerp(target.translation, weight),
                    rotation: base.rotation.slerp(target.rotation, weight),
                    scale: target.scale,
                }
            };
            *transform = blended;
            planner.last_written[k] = Some(blended);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::{ArmSide, FILE_TO_BEVY};
    use crate::plugin::{ReachPlannerPlugin, spawn_plain_arm};
    use crate::random::SplitMix64;
    use bevy::math::DVec3;

    fn app() -> App {
        let mut app = App::new();
        app.add_plugins((
            MinimalPlugins,
            TransformPlugin,
            ReachPlannerPlugin::default(),
        ));
        app
    }

    fn random_rotation(rng: &mut SplitMix64) -> Quat {
        Quat::from_euler(
            EulerRot::XYZ,
            rng.range(-3.0, 3.0) as f32,
            rng.range(-1.5, 1.5) as f32,
            rng.range(-3.0, 3.0) as f32,
        )
    }

    fn posture(x: f64) -> ArmPosture {
        ArmPosture([x, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
    }

    #[test]
    fn route_carries_on_forward_when_the_arm_is_on_the_paths_next_segment() {
        let (a, b, c, d) = (posture(0.0), posture(0.1), posture(0.2), posture(0.3));
        let route = route_onto(&[a, b], Some(c), posture(0.15), &[a, b, c, d]).unwrap();
        assert_eq!(route.waypoints, vec![c, d]);
        assert_eq!(route.back, 0);
    }

    #[test]
    fn route_carries_on_forward_when_the_plan_cuts_the_arms_segment_into_pieces() {
        // The plan's subdivision puts b1..b3 between b and c; the arm is between b1 and b2.
        let (a, b, c, d) = (posture(0.0), posture(0.1), posture(0.5), posture(0.6));
        let cuts = [posture(0.2), posture(0.3), posture(0.4)];
        let path = [vec![a, b], cuts.to_vec(), vec![c, d]].concat();
        let route = route_onto(&[a, b], Some(c), posture(0.25), &path).unwrap();
        assert_eq!(route.waypoints, vec![cuts[1], cuts[2], c, d]);
        assert_eq!(route.back, 0);
        // A path that leaves the segment before c joins through b, as before.
        let off = ArmPosture([0.3, 0.2, 0.0, 0.5, 0.0, 0.0, 0.0]);
        let route = route_onto(&[a, b], Some(c), posture(0.25), &[a, b, cuts[0], off]).unwrap();
        assert_eq!(route.waypoints, vec![b, cuts[0], off]);
        assert_eq!(route.back, 1);
    }

    #[test]
    fn route_goes_back_along_the_trail_to_where_the_new_path_branches() {
        let (a, b, x) = (posture(0.0), posture(0.1), posture(0.15));
        let (y, z) = (posture(-0.1), posture(-0.2));
        let route = route_onto(&[a, b], Some(x), posture(0.12), &[a, y, z]).unwrap();
        assert_eq!(route.waypoints, vec![b, a, y, z]);
        assert_eq!(route.back, 2);
        assert!(route_onto(&[a, b], None, b, &[y, z]).is_none());
    }

    #[test]
    fn advancing_on_a_route_keeps_the_arm_on_proven_segments() {
        let (a, b, x) = (posture(0.0), posture(0.1), posture(0.2));
        let (y, z) = (posture(-0.1), posture(-0.2));
        let mut planner = ArmPlanner {
            posture: posture(0.15),
            trail: vec![a, b],
            heading: Some(x),
            ..default()
        };
        // Back to b, half-way to a.
        let route =
            route_onto(&planner.trail, planner.heading, planner.posture, &[a, y, z]).unwrap();
        advance_on_route(&mut planner, &route, 0.1);
        assert!((planner.posture.0[0] - 0.05).abs() < 1e-12);
        assert_eq!(planner.trail, vec![a]);
        assert_eq!(planner.heading, Some(b));
        // On through a (no detour back to b) to y and past it toward z.
        let route =
            route_onto(&planner.trail, planner.heading, planner.posture, &[a, y, z]).unwrap();
        assert_eq!(route.waypoints, vec![a, y, z]);
        advance_on_route(&mut planner, &route, 0.05 + 0.1 + 0.05);
        assert!(
            (planner.posture.0[0] + 0.15).abs() < 1e-12,
            "{:?}",
            planner.posture
        );
        assert_eq!(planner.trail, vec![a, y]);
        assert_eq!(planner.heading, Some(z));
    }

    fn world_of(app: &App, e: Entity) -> GlobalTransform {
        *app.world().get::<GlobalTransform>(e).unwrap()
    }

    /// Bones with arbitrary rest rotations under a turned character: writing the rest posture
    /// reproduces the rest pose, and any posture puts the joints on the posture's forward
    /// kinematics with every bone rigidly attached to its link.
    #[test]
    fn joints_follow_forward_kinematics_for_any_bone_rest_rotation() {
        let mut rng = SplitMix64::new(11);
        for side in [ArmSide::Right, ArmSide::Left] {
            let mut app = app();
            let character_transform = Transform::from_xyz(1.0, 0.2, -2.0)
                .with_rotation(Quat::from_rotation_y(0.9) * Quat::from_rotation_x(0.1));
            let character = app.world_mut().spawn(character_transform).id();
            let frame = character_transform.rotation.as_dquat() * FILE_TO_BEVY;
            let model = ArmModel::human(side)
                .with_shoulder(DVec3::new(1.1, 1.6, -2.1))
                .with_frame(frame)
                .with_lengths(0.31, 0.26, 0.18);
            let rest = ArmPosture([0.3, 0.4, -0.2, 0.8, 0.1, 0.2, 0.1]);
            let offsets = [
                random_rotation(&mut rng),
                random_rotation(&mut rng),
                random_rotation(&mut rng),
            ];
            let rig = spawn_plain_arm(app.world_mut(), character, &model, &rest, offsets);
            app.world_mut().entity_mut(character).insert(rig.clone());
            app.update();
            let joints = rig.joints();
            let rest_worlds: Vec<GlobalTransform> =
                joints.iter().map(|&e| world_of(&app, e)).collect();
            let planner = app.world().get::<ArmPlanner>(character).unwrap();
            assert!(planner.rig_error().is_none(), "{:?}", planner.rig_error());
            let built = planner.model().unwrap().clone();
            assert!((built.upper_arm - 0.31).abs() < 1e-5 && (built.hand - 0.18).abs() < 1e-5);

            // The rest posture, written back, changes nothing.
            let found_rest = planner.rest_posture().unwrap();
            {
                let mut p = app.world_mut().get_mut::<ArmPlanner>(character).unwrap();
                p.posture = found_rest;
                p.engaged = true;
            }
            app.update();
            for (k, &e) in joints.iter().enumerate() {
                let w = world_of(&app, e);
                assert!(w.translation().distance(rest_worlds[k].translation()) < 1e-4);
                assert!(w.rotation().angle_between(rest_worlds[k].rotation()) < 1e-3);
            }

            // Two other postures: joints on the FK, bones rigid in their link frames.
            let mut attachments: Vec<[Quat; 3]> = Vec::new();
            for q in [
                ArmPosture([1.2, 0.3, 0.5, 1.4, -0.6, 0.4, -0.2]),
                ArmPosture([-0.4, 1.1, -0.9, 0.2, 0.9, -0.8, 0.5]),
            ] {
                app.world_mut()
                    .get_mut::<ArmPlanner>(character)
                    .unwrap()
                    .posture = q;
                app.update();
                let pose = built.forward(&q);
                let expected = [pose.shoulder, pose.elbow, pose.wrist, pose.hand_tip];
                let links = link_rotations(&pose);
                let mut attachment = [Quat::IDENTITY; 3];
                for (k, &e) in joints.iter().enumerate() {
                    let w = world_of(&app, e);
                    let d = w.translation().as_dvec3().distance(expected[k]);
                    assert!(d < 1e-4, "{side:?} joint {k} is {d} m off the FK");
                    if k < 3 {
                        attachment[k] = links[k].as_quat().inverse() * w.rotation();
                    }
                }
                attachments.push(attachment);
            }
            for (a, b) in attachments[0].iter().zip(&attachments[1]) {
                assert!(a.angle_between(*b) < 1e-3);
            }
        }
    }
}
