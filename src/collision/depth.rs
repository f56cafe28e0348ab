//! The paper's per-link depth-map collision check (§3.2.3), in software.
//!
//! SKELETON: the collision work fills in the bodies (and may split this into a folder).

use super::{ArmCapsules, CheckId, CheckStats, CollisionBackend, CollisionScene, CollisionVerdict};

/// Settings shared by the CPU and GPU depth backends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthSettings {
    /// Depth map width and height in pixels (square).
    pub resolution: u32,
    /// Full field of view of each link camera, radians.
    pub fov: f32,
    /// Blind-zone fix: how far (m) the camera is moved back along the link axis behind the
    /// proximal joint, with the near plane following; 0 gives the paper's original set-up.
    pub camera_setback: f32,
}

impl Default for DepthSettings {
    fn default() -> Self {
        Self {
            resolution: 100,
            fov: 45f32.to_radians(),
            camera_setback: 0.0,
        }
    }
}

/// The paper's depth-map backend on the CPU.
#[derive(Clone, Debug)]
pub struct DepthBackend {
    scene: CollisionScene,
    settings: DepthSettings,
    next_id: u64,
    ready: Vec<(CheckId, CollisionVerdict)>,
    stats: CheckStats,
}

impl DepthBackend {
    /// A backend checking against `scene` with `settings`.
    pub fn new(scene: CollisionScene, settings: DepthSettings) -> Self {
        Self {
            scene,
            settings,
            next_id: 0,
            ready: Vec::new(),
            stats: CheckStats::default(),
        }
    }

    /// The settings in use.
    pub fn settings(&self) -> &DepthSettings {
        &self.settings
    }

    /// The depth verdict for one posture.
    pub fn check(&mut self, capsules: &ArmCapsules) -> CollisionVerdict {
        let _ = capsules;
        todo!("collision work")
    }
}

impl CollisionBackend for DepthBackend {
    fn name(&self) -> &str {
        "depth"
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
