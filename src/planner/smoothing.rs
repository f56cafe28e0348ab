//! Path smoothing: shortcuts over the found waypoints, waypoint relaxation, joint-step
//! subdivision and minimum-jerk timing for execution.
//!
//! A grid path zig-zags between cell centres; a shortcut replaces a run of waypoints by the
//! straight joint-space motion between its ends when that motion is proven free (the same
//! rigorous motion check as the search's, so smoothing never trades safety for length); a
//! long shortcut whose wrist would run through an obstacle is dropped without a check.
//! Shortcuts end at the search's waypoints, so a corner the search turned around a cell
//! centre stays where the cell was; relaxation then pulls each corner part of the way towards
//! its neighbours where that shortens the wrist's path and both new motions are proven free.
//! The prefix an arm has executed while the path was searched, up to the waypoint it heads
//! for, is kept as it is ([`Shortcutter::holding`]). Long segments are then cut into pieces
//! no joint changes by more than `max_joint_step` (the executed motion is unchanged), and
//! [`min_jerk`] times the whole path so that the arm starts and stops with zero velocity and
//! acceleration, as human reaches do.

use std::collections::VecDeque;

use bevy::math::DVec3;

use crate::arm::{ArmModel, ArmPosture};
use crate::collision::CollisionBackend;

#[cfg(test)]
use super::Plan;
use super::motion::{CheckBroker, MotionBound, MotionCheck, MotionState};
use super::search::CoveredPosture;

/// Greedy furthest-reachable shortcutting, incremental like the search: from waypoint `i`
/// the shortcut to `i + 2` is tried, then `i + 3`, … while they are free; the furthest free
/// one is taken (the next waypoint always is reachable) and the walk goes on from there.
///
/// Growing the shortcut one waypoint at a time, rather than trying the longest first, keeps
/// every failed attempt short: a long joint-space shortcut sweeps the arm through much of the
/// workspace and costs many samples before it is proven blocked. With an asynchronous
/// backend the next few attempts from `i` are checked at once ([`Shortcutter::set_window`]),
/// so that they cost one round trip rather than one each, for the same path.
#[derive(Clone, Debug)]
pub struct Shortcutter {
    path: Vec<CoveredPosture>,
    out: Vec<CoveredPosture>,
    i: usize,
    /// The furthest waypoint proven reachable from `i` (with the cover of its check).
    reach: (usize, Option<f64>),
    /// The check of the path's own segment from `i` (certifying).
    check: Option<MotionCheck>,
    /// The shortcut attempts from `i` in progress, to consecutive waypoints past `reach`.
    attempts_open: VecDeque<(usize, MotionCheck)>,
    /// How many shortcut attempts from `i` are kept going at once ([`Shortcutter::set_window`]).
    window: usize,
    /// Whether the path's own segments are unproven (a lazy search's), so that every taken
    /// segment must be proven here, not only the shortcuts.
    certify: bool,
    /// The last shortcut from `i` was blocked: take the furthest proven waypoint next.
    settle: bool,
    /// Relaxation passes over the shortcut path ([`Shortcutter::with_relaxation`]).
    relax_passes: usize,
    /// The path's waypoints up to this one are kept as they are ([`Shortcutter::holding`]).
    held: usize,
    /// The relaxation under way, once the shortcuts are done.
    relax: Option<Relaxation>,
    /// The waypoints' wrist positions, with shortcut culling on
    /// ([`Shortcutter::with_shortcut_culling`]).
    wrists: Option<Vec<DVec3>>,
    /// The first waypoint past `reach` that shortcut culling found the way to blocked: the
    /// shortcuts from `i` end before it.
    culled_at: Option<usize>,
    /// Shortcut motions tried (for statistics; the relaxation's are not counted).
    pub attempts: usize,
}

/// What one [`Shortcutter::advance`] call achieved.
#[derive(Clone, Debug, PartialEq)]
pub enum SmoothStep {
    /// Waiting on verdicts, or more to do.
    Pending,
    /// The smoothed path, every segment proven free.
    Done(Vec<CoveredPosture>),
    /// A certifying smoother met a segment of the path itself that is not free (after
    /// waypoint `usize`): the path is unusable.
    Broken(usize),
}

impl Shortcutter {
    /// Smoothing of `path` (start first).
    pub fn new(path: Vec<CoveredPosture>) -> Self {
        let out = path.first().copied().into_iter().collect();
        Self {
            path,
            out,
            i: 0,
            reach: (1, None),
            check: None,
            attempts_open: VecDeque::new(),
            window: 1,
            certify: false,
            settle: false,
            relax_passes: 0,
            held: 0,
            relax: None,
            wrists: None,
            culled_at: None,
            attempts: 0,
        }
    }

    /// Builder: a shortcut over more than one waypoint whose wrist path, taken as the two
    /// chords through the wrist position halfway along its joint-space motion, is blocked at
    /// the checking radius ([`CollisionBackend::capsule_blocked`]) is taken as blocked without
    /// a check ([`super::PlannerConfig::shortcut_culling`]). A filter, not a verdict: it may
    /// drop a shortcut that is free, never take one that is not.
    pub fn with_shortcut_culling(mut self, model: &ArmModel) -> Self {
        self.wrists = Some(
            self.path
                .iter()
                .map(|p| model.wrist_position(&p.posture))
                .collect(),
        );
        self
    }

    /// Whether shortcut culling drops the shortcut from waypoint `i` to `j`.
    fn culls_shortcut(
        &self,
        j: usize,
        broker: &CheckBroker,
        backend: &dyn CollisionBackend,
    ) -> bool {
        let Some(wrists) = &self.wrists else {
            return false;
        };
        if j < self.i + MIN_CULLED_SPAN {
            return false;
        }
        let model = broker.model();
        let (from, to) = (&self.path[self.i].posture, &self.path[j].posture);
        let (a, b) = (wrists[self.i].as_vec3(), wrists[j].as_vec3());
        let middle = model.wrist_position(&from.lerp(to, 0.5)).as_vec3();
        let radius = broker.inflated_radius() as f32;
        backend.capsule_blocked(a, middle, radius) || backend.capsule_blocked(middle, b, radius)
    }

    /// Builder: the path is kept as it is up to waypoint `through` (clamped to the path),
    /// neither shortcut nor relaxed there; smoothing starts from that waypoint. An arm that
    /// executes the search's partial path while it is planned has gone that far already
    /// ([`super::ReachPlanner::keep_executed`]): a shortcut from an earlier waypoint, or a
    /// waypoint relaxed away, would take it back to where the smoothed path leaves its own.
    /// A certifying smoother ([`Shortcutter::certifying`]) holds nothing: its path's segments
    /// are proven only as it takes them.
    pub fn holding(mut self, through: usize) -> Self {
        let through = through.min(self.path.len().saturating_sub(1));
        if through > 0 && self.i == 0 && !self.certify {
            self.out = self.path[..=through].to_vec();
            self.i = through;
            self.reach = (through + 1, None);
            self.held = through;
        }
        self
    }

    /// Builder: after the shortcuts, relax the path's corners in up to `passes` passes
    /// ([`super::PlannerConfig::relaxation_passes`]; 0: off).
    pub fn with_relaxation(mut self, passes: usize) -> Self {
        self.relax_passes = passes;
        self
    }

    /// Smoothing of a path whose segments are not proven free (a lazy search's): each segment
    /// taken is proven here, and a path segment that cannot be proven ends the smoothing with
    /// [`SmoothStep::Broken`].
    pub fn certifying(path: Vec<CoveredPosture>) -> Self {
        Self {
            certify: true,
            ..Self::new(path)
        }
    }

    /// The path being smoothed.
    pub fn path(&self) -> &[CoveredPosture] {
        &self.path
    }

    /// The path as smoothed so far, every motion of it proven: the shortcuts taken, then the
    /// rest of the search's path (or the relaxation's current points, every move of them
    /// proven). `None` for a certifying smoother, whose remaining segments are unproven.
    pub fn proven_so_far(&self) -> Option<Vec<CoveredPosture>> {
        if self.certify {
            return None;
        }
        if let Some(relax) = &self.relax {
            return Some(relax.path());
        }
        let mut path = self.out.clone();
        path.extend(self.path.iter().skip(self.i + 1));
        Some(path)
    }

    /// Keeps up to `window` shortcut attempts from a waypoint going at once (at least one):
    /// with an asynchronous backend they then cost one round trip between them instead of
    /// one each. The path is the same for any window, since the furthest attempt taken is
    /// still the last of the unbroken run of free ones; the attempts past the first blocked
    /// one are the price.
    pub fn set_window(&mut self, window: usize) {
        self.window = window.max(1);
    }

    /// Advances; `Some(path)` when done. `None` means waiting on verdicts (or more to do, when
    /// `progressed` is set). A certifying smoother that meets a broken segment returns the
    /// path as far as it was proven; use [`Shortcutter::step`] to tell the two apart.
    pub fn advance(
        &mut self,
        broker: &mut CheckBroker,
        bound: &MotionBound,
        backend: &dyn CollisionBackend,
        progressed: &mut bool,
    ) -> Option<Vec<CoveredPosture>> {
        match self.step(broker, bound, backend, progressed) {
            SmoothStep::Pending => None,
            SmoothStep::Done(path) => Some(path),
            SmoothStep::Broken(_) => Some(std::mem::take(&mut self.out)),
        }
    }

    /// Advances by bounded work (see [`SmoothStep`]).
    pub fn step(
        &mut self,
        broker: &mut CheckBroker,
        bound: &MotionBound,
        backend: &dyn CollisionBackend,
        progressed: &mut bool,
    ) -> SmoothStep {
        let last = self.path.len().saturating_sub(1);
        loop {
            if self.i >= last {
                if self.relax.is_none()
                    && (self.relax_passes == 0 || self.out.len() < self.held + 2)
                {
                    return SmoothStep::Done(std::mem::take(&mut self.out));
                }
                let (passes, held) = (self.relax_passes, self.held);
                let relax = self.relax.get_or_insert_with(|| {
                    Relaxation::new(&self.out, passes, held, broker.model())
                });
                if !relax.step(broker, bound, backend, self.window > 1, progressed) {
                    return SmoothStep::Pending;
                }
                let path = relax.path();
                self.relax = None;
                self.out.clear();
                return SmoothStep::Done(path);
            }
            let from = self.path[self.i];
            let settling = self.settle || self.reach.0 + 1 > last;
            if settling {
                if !self.certify || self.reach.1.is_some() {
                    self.accept();
                    *progressed = true;
                    continue;
                }
                // Certifying, nothing proven yet from `i`: the path's own next segment.
                let j = self.reach.0;
                let check = self.check.get_or_insert_with(|| {
                    MotionCheck::new(from.posture, Some(from.cover), self.path[j].posture, true)
                });
                match check.poll(broker, bound, backend) {
                    MotionState::Waiting => return SmoothStep::Pending,
                    MotionState::Free(cover) => {
                        self.attempts += 1;
                        self.check = None;
                        self.reach = (j, Some(cover));
                        *progressed = true;
                    }
                    MotionState::Blocked => {
                        self.check = None;
                        return SmoothStep::Broken(self.i);
                    }
                }
                continue;
            }
            // The next shortcuts, `reach + 1` onwards, as many at once as the window allows
            // and none from the one shortcut culling dropped.
            let end = (self.reach.0 + 1 + self.window)
                .min(last + 1)
                .min(self.culled_at.unwrap_or(usize::MAX));
            let mut j = self
                .attempts_open
                .back()
                .map_or(self.reach.0 + 1, |(j, _)| j + 1);
            while j < end {
                if self.culls_shortcut(j, broker, backend) {
                    self.culled_at = Some(j);
                    break;
                }
                let to = self.path[j].posture;
                let check = MotionCheck::new(from.posture, Some(from.cover), to, true);
                self.attempts_open.push_back((j, check));
                j += 1;
            }
            if self.attempts_open.is_empty() {
                // The next shortcut was dropped: the furthest proven waypoint is taken.
                self.settle = true;
                *progressed = true;
                continue;
            }
            let mut front = MotionState::Waiting;
            for (k, (_, check)) in self.attempts_open.iter_mut().enumerate() {
                let state = check.poll(broker, bound, backend);
                if k == 0 {
                    front = state;
                }
            }
            match front {
                MotionState::Waiting => return SmoothStep::Pending,
                MotionState::Free(cover) => {
                    self.attempts += 1;
                    if let Some((j, _)) = self.attempts_open.pop_front() {
                        self.reach = (j, Some(cover));
                    }
                    *progressed = true;
                }
                MotionState::Blocked => {
                    self.attempts += 1;
                    self.attempts_open.clear();
                    self.settle = true;
                    *progressed = true;
                }
            }
        }
    }

    /// Takes the furthest reachable waypoint and continues from it.
    fn accept(&mut self) {
        let (j, cover) = self.reach;
        let mut at = self.path[j];
        if let Some(c) = cover {
            at.cover = at.cover.max(c);
        }
        self.out.push(at);
        self.i = j;
        self.reach = (j + 1, None);
        self.check = None;
        self.attempts_open.clear();
        self.settle = false;
        self.culled_at = None;
    }
}

/// Shortcut culling ([`Shortcutter::with_shortcut_culling`]) tests shortcuts over at least
/// this many path segments: a shortcut over one waypoint stays next to the path's own two
/// motions, and on the shared scenes every such one was free.
const MIN_CULLED_SPAN: usize = 3;

/// How far a waypoint is pulled towards the joint-space midpoint of its two neighbours, as a
/// fraction of the way, tried in this order until one shortens the wrist's path and both its
/// motions are proven free (docs/performance.md, session 26).
const RELAX_PULLS: [f64; 2] = [0.5, 0.25];

/// Before relaxing, each segment is cut into pieces no joint changes by more than this (rad),
/// and the cut points are relaxed like the corners. A shortcut ends where the next one was
/// blocked, so pulling a corner towards the midpoint of neighbours a whole shortcut away
/// mostly meets the obstacle that ended it, while a point 0.3 rad from the corner still moves.
/// On the shared scenes, cut points 0.3 rad apart gave shorter paths than 0.4 or 0.6 with as
/// few checks; uncut, the cube's corners did not move at all.
const RELAX_SPACING: f64 = 0.3;

/// A pull is checked only when it shortens the estimated wrist path of its two segments by
/// more than this fraction: smaller gains are not worth their checks.
const RELAX_MIN_GAIN: f64 = 0.06;

/// Chords per segment in the wrist path's length estimate ([`wrist_length`]).
const LENGTH_CHORDS: usize = 2;

/// A waypoint this close (rad, in every joint) to the midpoint of its neighbours lies on a
/// straight stretch of the path, and is not pulled.
const STRAIGHT: f64 = 1e-9;

/// The wrist path's length over the straight joint-space motion `a → b`, estimated by
/// [`LENGTH_CHORDS`] chords (`wa`, `wb`: the ends' wrist positions). A chord estimate is a
/// little short of the arc, alike for every segment it compares.
fn wrist_length(model: &ArmModel, a: &ArmPosture, b: &ArmPosture, wa: DVec3, wb: DVec3) -> f64 {
    let mut length = 0.0;
    let mut previous = wa;
    for k in 1..LENGTH_CHORDS {
        let w = model.wrist_position(&a.lerp(b, k as f64 / LENGTH_CHORDS as f64));
        length += w.distance(previous);
        previous = w;
    }
    length + wb.distance(previous)
}

/// One waypoint of a [`Relaxation`].
#[derive(Clone, Copy, Debug)]
struct RelaxPoint {
    posture: ArmPosture,
    /// Its cover, where known: a cut point's is not until it moves.
    cover: Option<f64>,
    wrist: DVec3,
    /// A cut point ([`RELAX_SPACING`]), not one of the shortcut path's own.
    cut: bool,
    moved: bool,
}

/// Waypoint relaxation: passes over a proven path that move each interior waypoint part of
/// the way towards the midpoint of its neighbours ([`RELAX_PULLS`]) where that shortens the
/// wrist's path, keeping a move only once both motions it changes are proven free. The ends
/// stay where they are (the start, and the goal posture), and every posture stays within the
/// joint limits (a blend of postures within them is). A pass that moves nothing ends the
/// relaxation early.
#[derive(Clone, Debug)]
struct Relaxation {
    points: Vec<RelaxPoint>,
    /// The estimated wrist length of each segment `k → k + 1`, once needed (a segment on a
    /// straight stretch of cut points is never measured).
    lengths: Vec<Option<f64>>,
    passes_left: usize,
    /// The first point that may move: those before it are held ([`Shortcutter::holding`]).
    first: usize,
    /// The waypoint being relaxed.
    i: usize,
    /// The next pull to try at `i`.
    pull: usize,
    /// Whether this pass moved a waypoint.
    moved: bool,
    attempt: Option<RelaxAttempt>,
}

/// One pulled waypoint being proven.
#[derive(Clone, Debug)]
struct RelaxAttempt {
    candidate: ArmPosture,
    wrist: DVec3,
    lengths: [f64; 2],
    /// From the previous waypoint to the candidate.
    into: MotionCheck,
    /// From the candidate to the next waypoint: made at once with late verdicts, after
    /// `into` is proven otherwise (so that a blocked `into` costs nothing more).
    out: Option<MotionCheck>,
}

impl Relaxation {
    /// Relaxation of `path` whose waypoints up to `held` stay where they are, uncut.
    fn new(path: &[CoveredPosture], passes: usize, held: usize, model: &ArmModel) -> Self {
        let point = |posture: ArmPosture, cover: Option<f64>, cut: bool| RelaxPoint {
            posture,
            cover,
            wrist: model.wrist_position(&posture),
            cut,
            moved: false,
        };
        let mut points: Vec<RelaxPoint> = path
            .first()
            .map(|c| point(c.posture, Some(c.cover), false))
            .into_iter()
            .collect();
        for (segment, pair) in path.windows(2).enumerate() {
            let (a, b) = (pair[0].posture, pair[1].posture);
            let pieces = if segment < held {
                1
            } else {
                (a.max_abs_diff(&b) / RELAX_SPACING).ceil().max(1.0) as usize
            };
            for k in 1..pieces {
                points.push(point(a.lerp(&b, k as f64 / pieces as f64), None, true));
            }
            points.push(point(b, Some(pair[1].cover), false));
        }
        let lengths = vec![None; points.len().saturating_sub(1)];
        // With no cut points before it, the held waypoint is point `held`.
        let first = held + 1;
        Self {
            passes_left: if points.len() > first + 1 { passes } else { 0 },
            points,
            lengths,
            first,
            i: first,
            pull: 0,
            moved: false,
            attempt: None,
        }
    }

    /// The relaxed path. Cut points on a stretch where nothing moved lie on its straight
    /// motion, so they are left out again.
    fn path(&self) -> Vec<CoveredPosture> {
        let mut path = Vec::with_capacity(self.points.len());
        let mut run_start = 0;
        for (k, p) in self.points.iter().enumerate() {
            if p.cut {
                continue;
            }
            // `run_start..=k`: from one of the path's own waypoints to the next.
            let run = &self.points[run_start..=k];
            let keep_cuts = run.iter().any(|q| q.moved);
            path.extend(
                run.iter()
                    .skip(usize::from(k > 0))
                    .filter(|q| !q.cut || keep_cuts)
                    .map(|q| CoveredPosture {
                        posture: q.posture,
                        cover: q.cover.unwrap_or(0.0),
                    }),
            );
            run_start = k;
        }
        path
    }

    /// The estimated wrist length of segment `k → k + 1`.
    fn length(&mut self, model: &ArmModel, k: usize) -> f64 {
        let (a, b) = (&self.points[k], &self.points[k + 1]);
        *self.lengths[k]
            .get_or_insert_with(|| wrist_length(model, &a.posture, &b.posture, a.wrist, b.wrist))
    }

    /// Makes the next attempt worth checking; false when the passes are over.
    fn next_attempt(&mut self, model: &ArmModel) -> bool {
        let last = self.points.len() - 1;
        loop {
            if self.passes_left == 0 {
                return false;
            }
            if self.i >= last {
                self.passes_left -= 1;
                if !self.moved {
                    self.passes_left = 0;
                }
                (self.i, self.pull, self.moved) = (self.first, 0, false);
                continue;
            }
            let Some(&pull) = RELAX_PULLS.get(self.pull) else {
                (self.i, self.pull) = (self.i + 1, 0);
                continue;
            };
            self.pull += 1;
            let i = self.i;
            let (a, q, b) = (self.points[i - 1], self.points[i], self.points[i + 1]);
            let midpoint = a.posture.lerp(&b.posture, 0.5);
            if q.posture.max_abs_diff(&midpoint) < STRAIGHT {
                // Halfway along a straight stretch (most cut points): nothing to pull.
                (self.i, self.pull) = (self.i + 1, 0);
                continue;
            }
            let candidate = q.posture.lerp(&midpoint, pull);
            let wrist = model.wrist_position(&candidate);
            let lengths = [
                wrist_length(model, &a.posture, &candidate, a.wrist, wrist),
                wrist_length(model, &candidate, &b.posture, wrist, b.wrist),
            ];
            let old = self.length(model, i - 1) + self.length(model, i);
            if lengths[0] + lengths[1] < old * (1.0 - RELAX_MIN_GAIN) {
                let into = MotionCheck::new(a.posture, a.cover, candidate, true);
                self.attempt = Some(RelaxAttempt {
                    candidate,
                    wrist,
                    lengths,
                    into,
                    out: None,
                });
                return true;
            }
        }
    }

    /// Advances by bounded work; true when done ([`Relaxation::path`]). `parallel`:
    /// check a candidate's two motions at once (late verdicts), not one after the other.
    fn step(
        &mut self,
        broker: &mut CheckBroker,
        bound: &MotionBound,
        backend: &dyn CollisionBackend,
        parallel: bool,
        progressed: &mut bool,
    ) -> bool {
        loop {
            if self.attempt.is_none() && !self.next_attempt(broker.model()) {
                return true;
            }
            let next = self.points[self.i + 1].posture;
            let Some(attempt) = self.attempt.as_mut() else {
                return true;
            };
            let into = attempt.into.poll(broker, bound, backend);
            if into == MotionState::Blocked {
                self.attempt = None;
                *progressed = true;
                continue;
            }
            let out = match (&mut attempt.out, into) {
                (Some(out), _) => out.poll(broker, bound, backend),
                (None, MotionState::Free(cover)) => attempt
                    .out
                    .insert(MotionCheck::new(attempt.candidate, Some(cover), next, true))
                    .poll(broker, bound, backend),
                (None, _) if parallel => attempt
                    .out
                    .insert(MotionCheck::new(attempt.candidate, None, next, true))
                    .poll(broker, bound, backend),
                (None, _) => MotionState::Waiting,
            };
            match (into, out) {
                (_, MotionState::Blocked) => {
                    self.attempt = None;
                    *progressed = true;
                }
                (MotionState::Free(cover), MotionState::Free(next_cover)) => {
                    let i = self.i;
                    let p = &mut self.points[i];
                    (p.posture, p.cover, p.wrist) = (attempt.candidate, Some(cover), attempt.wrist);
                    p.moved = true;
                    let n = &mut self.points[i + 1];
                    n.cover = Some(n.cover.map_or(next_cover, |c| c.max(next_cover)));
                    [self.lengths[i - 1], self.lengths[i]] = attempt.lengths.map(Some);
                    (self.i, self.pull, self.moved) = (i + 1, 0, true);
                    self.attempt = None;
                    *progressed = true;
                }
                _ => return false,
            }
        }
    }
}

/// Cuts every segment into equal pieces so that no joint changes by more than `max_step`
/// between consecutive waypoints; the executed (linearly interpolated) motion is unchanged.
pub fn subdivide(waypoints: &[ArmPosture], max_step: f64) -> Vec<ArmPosture> {
    let mut out = Vec::with_capacity(waypoints.len());
    out.extend(waypoints.first().copied());
    if !(max_step.is_finite() && max_step > 0.0) {
        out.extend(waypoints.iter().skip(1).copied());
        return out;
    }
    for pair in waypoints.windows(2) {
        let pieces = (pair[0].max_abs_diff(&pair[1]) / max_step).ceil().max(1.0) as usize;
        for k in 1..=pieces {
            out.push(if k == pieces {
                pair[1]
            } else {
                pair[0].lerp(&pair[1], k as f64 / pieces as f64)
            });
        }
    }
    out
}

/// The minimum-jerk time scaling `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵` on `τ ∈ [0, 1]`: zero velocity and
/// acceleration at both ends, the profile of human point-to-point reaches (Flash & Hogan).
pub fn min_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

/// The peak of `ds/dτ` of [`min_jerk`] (at `τ = ½`).
pub const MIN_JERK_PEAK_RATE: f64 = 1.875;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::ArmSide;
    use crate::collision::{ArmCapsules, CollisionScene, ExactBackend, Obstacle};

    /// Polls `poll` until it answers, the broker submitting and collecting in between.
    fn settle<T>(
        broker: &mut CheckBroker,
        backend: &mut ExactBackend,
        mut poll: impl FnMut(&mut CheckBroker, &ExactBackend) -> Option<T>,
    ) -> T {
        for _ in 0..100_000 {
            if let Some(answer) = poll(broker, backend) {
                return answer;
            }
            broker.flush(backend);
            broker.collect(backend);
        }
        panic!("never answered");
    }

    #[test]
    fn relaxation_shortens_cornered_paths_and_keeps_their_ends_limits_and_clearance() {
        // A right arm beside a box: random three-waypoint paths near it whose two motions keep
        // the margin and whose straight motion does not, relaxed by one pass. Unchecked, the
        // first pull of the tight ones would take the arm into the box.
        let model = ArmModel::human(ArmSide::Right).with_shoulder(DVec3::new(0.1, -0.2, 1.4));
        let mut scene = CollisionScene::new();
        scene.insert(
            Obstacle::cuboid(bevy::math::Vec3::new(0.08, 0.12, 0.1))
                .with_translation(bevy::math::Vec3::new(0.45, -0.25, 0.95)),
        );
        let margin = 0.01;
        let oracle = ExactBackend::new(scene.clone());
        let clearance = |q: &ArmPosture| {
            oracle.clearance(&ArmCapsules::from_pose(
                &model.forward(q),
                model.link_radius + margin,
            ))
        };
        let free = |a: &ArmPosture, b: &ArmPosture| {
            (0..=100).all(|k| clearance(&a.lerp(b, f64::from(k) / 100.0)) >= 0.0)
        };
        let within = |q: &ArmPosture| model.within_limits(q, 1e-9);
        let bound = MotionBound::new(&model);
        let mut rng = crate::random::SplitMix64::new(11);
        // Half of them tight: the first pull would take the arm into the box.
        let (mut tight, mut open, mut shortened) = (0, 0, 0);
        while tight + open < 40 {
            // Near the box, where corners are needed.
            let a = model.random_posture(&mut rng);
            if !(0.0..0.04).contains(&clearance(&a)) {
                continue;
            }
            // Within `RELAX_SPACING` of each other, so that no segment is cut and the corner's
            // first pull is the one computed below.
            let b = model.clamp(&ArmPosture(std::array::from_fn(|j| {
                a.0[j] + rng.range(-0.3, 0.3)
            })));
            let detour = ArmPosture(std::array::from_fn(|_| rng.range(-0.14, 0.14)));
            let c = model.clamp(&ArmPosture(std::array::from_fn(|j| {
                0.5 * (a.0[j] + b.0[j]) + detour.0[j]
            })));
            if a.max_abs_diff(&c).max(c.max_abs_diff(&b)) > RELAX_SPACING {
                continue;
            }
            // The straight motion is blocked, as where the shortcutter left a corner.
            if free(&a, &b) || !(free(&a, &c) && free(&c, &b)) {
                continue;
            }
            let pulled = c.lerp(&a.lerp(&b, 0.5), RELAX_PULLS[0]);
            let touches = |p: &ArmPosture, q: &ArmPosture| {
                (0..=100).any(|k| {
                    let q = p.lerp(q, f64::from(k) / 100.0);
                    oracle.clearance(&ArmCapsules::from_pose(
                        &model.forward(&q),
                        model.link_radius,
                    )) < 0.0
                })
            };
            if touches(&a, &pulled) || touches(&pulled, &b) {
                if tight == 20 {
                    continue;
                }
                tight += 1;
            } else if open == 20 {
                continue;
            } else {
                open += 1;
            }
            let mut backend = ExactBackend::new(scene.clone());
            let mut broker = CheckBroker::new(model.clone(), margin, 8);
            broker.set_request_batch(1);
            let path: Vec<CoveredPosture> = [a, c, b]
                .iter()
                .map(|&q| {
                    let mut check = MotionCheck::posture(q);
                    let state = settle(&mut broker, &mut backend, |broker, backend| {
                        match check.poll(broker, &bound, backend) {
                            MotionState::Waiting => None,
                            state => Some(state),
                        }
                    });
                    let MotionState::Free(cover) = state else {
                        panic!("{q:?} keeps the margin: {state:?}");
                    };
                    CoveredPosture { posture: q, cover }
                })
                .collect();
            let mut relaxation = Relaxation::new(&path, 1, 0, &model);
            let mut progressed = false;
            settle(&mut broker, &mut backend, |broker, backend| {
                relaxation
                    .step(broker, &bound, backend, false, &mut progressed)
                    .then_some(())
            });
            let out: Vec<ArmPosture> = relaxation.path().iter().map(|c| c.posture).collect();
            assert_eq!(out.first(), Some(&a));
            assert_eq!(out.last(), Some(&b));
            for pair in out.windows(2) {
                assert!(within(&pair[1]), "{:?}", pair[1]);
                // The checks prove the margin at their samples and the real radius between.
                let real = |q: &ArmPosture| {
                    oracle.clearance(&ArmCapsules::from_pose(
                        &model.forward(q),
                        model.link_radius,
                    ))
                };
                for k in 0..=400 {
                    let q = pair[0].lerp(&pair[1], f64::from(k) / 400.0);
                    assert!(real(&q) >= 0.0, "{:?} → {:?} at {k}", pair[0], pair[1]);
                }
            }
            let length = |path: &[ArmPosture]| {
                Plan {
                    waypoints: path.to_vec(),
                }
                .wrist_length(&model)
            };
            let (old, new) = (length(&[a, c, b]), length(&out));
            assert!(new <= old + 1e-9, "{new} > {old}");
            if new < old - 1e-4 {
                shortened += 1;
            }
        }
        // Not every corner can be pulled (16 of these 40 are shortened).
        assert!(shortened >= 12, "{shortened} of 40 shortened");
    }

    #[test]
    fn min_jerk_starts_and_ends_at_rest_and_is_monotonic() {
        assert_eq!(min_jerk(0.0), 0.0);
        assert!((min_jerk(1.0) - 1.0).abs() < 1e-12);
        assert!((min_jerk(0.5) - 0.5).abs() < 1e-12);
        let h = 1e-6;
        assert!((min_jerk(h) - min_jerk(0.0)) / h < 1e-6);
        assert!((min_jerk(1.0) - min_jerk(1.0 - h)) / h < 1e-6);
        let rate = (min_jerk(0.5 + h) - min_jerk(0.5 - h)) / (2.0 * h);
        assert!((rate - MIN_JERK_PEAK_RATE).abs() < 1e-6);
        let mut prev = 0.0;
        for i in 1..=100 {
            let s = min_jerk(i as f64 / 100.0);
            assert!(s >= prev);
            prev = s;
        }
    }

    #[test]
    fn subdivision_bounds_the_joint_step_and_keeps_the_corners() {
        let a = ArmPosture([0.0; 7]);
        let b = ArmPosture([1.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0]);
        let c = ArmPosture([1.0, 0.1, 0.0, 0.5, 0.0, 0.0, 0.0]);
        let out = subdivide(&[a, b, c], 0.3);
        assert_eq!(out.first(), Some(&a));
        assert_eq!(out.last(), Some(&c));
        assert!(out.contains(&b));
        assert!(
            out.windows(2)
                .all(|w| w[0].max_abs_diff(&w[1]) <= 0.3 + 1e-12)
        );
        assert_eq!(out.len(), 1 + 4 + 1);
    }
}
