//! How well the depth-map backend agrees with the exact one, over random postures: the
//! accuracy report of the collision work (false negatives and positives, worst missed depth).

use super::{ArmCapsules, CollisionScene, DepthBackend, DepthSettings, ExactBackend};
use crate::arm::{ArmModel, ArmPosture};
use crate::random::SplitMix64;

/// Penetration below which a miss is not counted as a false negative (m): contacts this
/// shallow are within the depth maps' resolution and the exact backend's rounding.
pub const FALSE_NEGATIVE_TOLERANCE: f32 = 1e-3;

/// The depth backend's agreement with exact geometry over a set of postures.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AccuracyReport {
    /// Postures compared.
    pub samples: u64,
    /// Postures the exact backend finds colliding (clearance < 0).
    pub exact_colliding: u64,
    /// Postures the depth backend finds colliding.
    pub depth_colliding: u64,
    /// Depth says free, exact says penetrating by more than [`FALSE_NEGATIVE_TOLERANCE`].
    pub false_negatives: u64,
    /// Deepest penetration (m, positive) among the depth backend's misses of any depth.
    pub worst_false_negative_depth: f32,
    /// Depth says colliding, exact says free (clearance > 0).
    pub false_positives: u64,
    /// Largest exact clearance (m) among the false positives: how far from touching they are.
    pub worst_false_positive_clearance: f32,
}

impl AccuracyReport {
    /// Adds one comparison.
    pub fn record(&mut self, exact_clearance: f32, depth_colliding: bool) {
        self.samples += 1;
        self.exact_colliding += (exact_clearance < 0.0) as u64;
        self.depth_colliding += depth_colliding as u64;
        if !depth_colliding && exact_clearance < 0.0 {
            self.worst_false_negative_depth = self.worst_false_negative_depth.max(-exact_clearance);
            self.false_negatives += (exact_clearance < -FALSE_NEGATIVE_TOLERANCE) as u64;
        }
        if depth_colliding && exact_clearance > 0.0 {
            self.false_positives += 1;
            self.worst_false_positive_clearance =
                self.worst_false_positive_clearance.max(exact_clearance);
        }
    }
}

/// A posture drawn uniformly within the model's joint limits ([`ArmModel::random_posture`]).
pub fn random_posture(arm: &ArmModel, rng: &mut SplitMix64) -> ArmPosture {
    arm.random_posture(rng)
}

/// `samples` seeded random postures of `arm` as capsules, with their exact clearances in
/// `scene`: the shared ground truth every depth setting is compared against.
pub fn exact_samples(
    arm: &ArmModel,
    scene: &CollisionScene,
    samples: usize,
    seed: u64,
) -> Vec<(ArmCapsules, f32)> {
    let exact = ExactBackend::new(scene.clone());
    let mut rng = SplitMix64::new(seed);
    (0..samples)
        .map(|_| {
            let q = random_posture(arm, &mut rng);
            let caps = ArmCapsules::from_pose(&arm.forward(&q), arm.link_radius);
            (caps, exact.clearance(&caps))
        })
        .collect()
}

/// Compares the depth backend with `settings` against precomputed exact clearances.
pub fn depth_accuracy(
    scene: &CollisionScene,
    settings: DepthSettings,
    truth: &[(ArmCapsules, f32)],
) -> AccuracyReport {
    let mut depth = DepthBackend::new(scene.clone(), settings);
    let mut report = AccuracyReport::default();
    for (caps, clearance) in truth {
        report.record(*clearance, depth.check(caps).colliding);
    }
    report
}
