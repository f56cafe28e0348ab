//! Path smoothing: shortcuts over the found waypoints, joint-step subdivision and
//! minimum-jerk timing for execution.
//!
//! A grid path zig-zags between cell centres; a shortcut replaces a run of waypoints by the
//! straight joint-space motion between its ends when that motion is proven free (the same
//! rigorous motion check as the search's, so smoothing never trades safety for length).
//! Long shortcuts are then cut into pieces no joint changes by more than `max_joint_step` (the
//! executed motion is unchanged), and [`min_jerk`] times the whole path so that the arm starts
//! and stops with zero velocity and acceleration, as human reaches do.

use crate::arm::ArmPosture;

use super::motion::{CheckBroker, MotionBound, MotionCheck, MotionState};
use super::search::CoveredPosture;

/// Greedy furthest-reachable shortcutting, incremental like the search: from waypoint `i` the
/// last waypoint is tried first, then candidates halfway closer, until one is reachable (the
/// next waypoint always is).
#[derive(Clone, Debug)]
pub struct Shortcutter {
    path: Vec<CoveredPosture>,
    out: Vec<CoveredPosture>,
    i: usize,
    j: usize,
    check: Option<MotionCheck>,
    /// Shortcut motions tried (for statistics).
    pub attempts: usize,
}

impl Shortcutter {
    /// Smoothing of `path` (start first).
    pub fn new(path: Vec<CoveredPosture>) -> Self {
        let last = path.len().saturating_sub(1);
        let out = path.first().copied().into_iter().collect();
        Self {
            path,
            out,
            i: 0,
            j: last,
            check: None,
            attempts: 0,
        }
    }

    /// Advances; `Some(path)` when done. `None` means waiting on verdicts (or more to do, when
    /// `progressed` is set).
    pub fn advance(
        &mut self,
        broker: &mut CheckBroker,
        bound: &MotionBound,
        progressed: &mut bool,
    ) -> Option<Vec<CoveredPosture>> {
        let last = self.path.len().saturating_sub(1);
        loop {
            if self.i >= last {
                return Some(std::mem::take(&mut self.out));
            }
            if self.j <= self.i + 1 {
                // Consecutive waypoints: already proven.
                self.accept(self.i + 1, None);
                *progressed = true;
                continue;
            }
            let check = self.check.get_or_insert_with(|| {
                let from = self.path[self.i];
                MotionCheck::new(
                    bound,
                    from.posture,
                    Some(from.cover),
                    self.path[self.j].posture,
                    true,
                )
            });
            match check.poll(broker) {
                MotionState::Waiting => return None,
                MotionState::Free(cover) => {
                    self.attempts += 1;
                    self.accept(self.j, Some(cover));
                    *progressed = true;
                }
                MotionState::Blocked => {
                    self.attempts += 1;
                    self.check = None;
                    self.j = self.i + (self.j - self.i) / 2;
                    *progressed = true;
                }
            }
        }
    }

    fn accept(&mut self, j: usize, cover: Option<f64>) {
        let mut at = self.path[j];
        if let Some(c) = cover {
            at.cover = at.cover.max(c);
        }
        self.out.push(at);
        self.i = j;
        self.j = self.path.len() - 1;
        self.check = None;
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
