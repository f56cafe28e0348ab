//! Path smoothing: shortcuts over the found waypoints, joint-step subdivision and
//! minimum-jerk timing for execution.
//!
//! A grid path zig-zags between cell centres; a shortcut replaces a run of waypoints by the
//! straight joint-space motion between its ends when that motion is proven free (the same
//! rigorous motion check as the search's, so smoothing never trades safety for length).
//! Long shortcuts are then cut into pieces no joint changes by more than `max_joint_step` (the
//! executed motion is unchanged), and [`min_jerk`] times the whole path so that the arm starts
//! and stops with zero velocity and acceleration, as human reaches do.

use std::collections::VecDeque;

use crate::arm::ArmPosture;
use crate::collision::CollisionBackend;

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
    /// Shortcut motions tried (for statistics).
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
            attempts: 0,
        }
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
                return SmoothStep::Done(std::mem::take(&mut self.out));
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
            // The next shortcuts, `reach + 1` onwards, as many at once as the window allows.
            let end = (self.reach.0 + 1 + self.window).min(last + 1);
            let mut j = self
                .attempts_open
                .back()
                .map_or(self.reach.0 + 1, |(j, _)| j + 1);
            while j < end {
                let to = self.path[j].posture;
                let check = MotionCheck::new(from.posture, Some(from.cover), to, true);
                self.attempts_open.push_back((j, check));
                j += 1;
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
