//! Exact capsule-against-obstacle geometry: the crate's ground truth.
//!
//! SKELETON: the collision work fills in the bodies.

use super::{ArmCapsules, CheckId, CheckStats, CollisionBackend, CollisionScene, CollisionVerdict};

/// Exact geometric backend: verdicts and clearances from capsule–box, capsule–sphere and
/// capsule–triangle distances.
#[derive(Clone, Debug, Default)]
pub struct ExactBackend {
    scene: CollisionScene,
    next_id: u64,
    ready: Vec<(CheckId, CollisionVerdict)>,
    stats: CheckStats,
}

impl ExactBackend {
    /// A backend checking against `scene`.
    pub fn new(scene: CollisionScene) -> Self {
        Self {
            scene,
            ..Default::default()
        }
    }

    /// The exact verdict with clearance for one posture.
    pub fn check(&mut self, capsules: &ArmCapsules) -> CollisionVerdict {
        let _ = capsules;
        todo!("collision work")
    }

    /// Signed distance from the capsules to the nearest obstacle (negative: penetration).
    pub fn clearance(&self, capsules: &ArmCapsules) -> f32 {
        let _ = capsules;
        todo!("collision work")
    }
}

impl CollisionBackend for ExactBackend {
    fn name(&self) -> &str {
        "exact"
    }

    fn submit(&mut self, capsules: &ArmCapsules) -> CheckId {
        let id = CheckId(self.next_id);
        self.next_id += 1;
        let verdict = self.check(capsules);
        self.ready.push((id, verdict));
        id
    }

    fn collect(&mut self, verdicts: &mut Vec<(CheckId, CollisionVerdict)>) {
        verdicts.append(&mut self.ready);
    }

    fn in_flight(&self) -> usize {
        self.ready.len()
    }

    fn scene(&self) -> &CollisionScene {
        &self.scene
    }

    fn scene_mut(&mut self) -> &mut CollisionScene {
        &mut self.scene
    }

    fn is_synchronous(&self) -> bool {
        true
    }

    fn stats(&self) -> CheckStats {
        self.stats
    }

    fn reset_stats(&mut self) {
        self.stats = CheckStats::default();
    }
}
