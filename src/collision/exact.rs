//! Exact capsule-against-obstacle geometry: the crate's ground truth.
//!
//! A capsule's clearance to an obstacle is the signed distance from its axis to the obstacle
//! minus its radius: positive when apart, negative by the penetration depth when the capsule
//! overlaps the obstacle (for an axis that enters a box or sphere, the deepest point of the
//! axis counts; for meshes the depth inside is measured at evenly spaced axis points). Bounding
//! spheres and boxes prune whole obstacles against the best clearance found so far, and BVHs
//! prune triangles, so a three-link check against a handful of boxes costs well under a
//! microsecond.

use bevy::math::Vec3;

use super::bvh::Aabb;
use super::distance::{
    mesh_segment_signed_distance, point_segment_distance_squared, segment_box_signed_distance,
};
use super::scene::SceneEntry;
use super::{
    ArmCapsules, ArmLink, CheckId, CheckStats, CollisionBackend, CollisionScene, CollisionVerdict,
    KindFilter, LinkSegment, ObstacleShape,
};

/// Exact geometric backend: verdicts and clearances from capsule–box, capsule–sphere and
/// capsule–triangle distances.
#[derive(Clone, Debug, Default)]
pub struct ExactBackend {
    scene: CollisionScene,
    filter: KindFilter,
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

    /// Builder: which obstacle kinds to check against.
    pub fn with_filter(mut self, filter: KindFilter) -> Self {
        self.filter = filter;
        self
    }

    /// The kinds checked against.
    pub fn filter(&self) -> KindFilter {
        self.filter
    }

    /// The exact verdict with clearance for one posture: colliding when the clearance is
    /// negative, with the link nearest (deepest into) an obstacle.
    pub fn check(&mut self, capsules: &ArmCapsules) -> CollisionVerdict {
        let mut pairs = 0;
        let (clearance, link) = self.nearest(capsules, &mut pairs);
        self.stats.checks += 1;
        self.stats.links += 3;
        self.stats.exact_pair_tests += pairs;
        let colliding = clearance < 0.0;
        CollisionVerdict {
            colliding,
            link: colliding.then_some(link),
            clearance: Some(clearance),
        }
    }

    /// Signed distance from the capsules to the nearest obstacle (negative: penetration);
    /// `f32::INFINITY` when there is nothing to hit.
    pub fn clearance(&self, capsules: &ArmCapsules) -> f32 {
        self.nearest(capsules, &mut 0).0
    }

    /// Signed distance from one capsule to the nearest obstacle.
    pub fn link_clearance(&self, segment: LinkSegment, radius: f32) -> f32 {
        let mut best = f32::INFINITY;
        for e in self.scene.entries() {
            if e.passes(self.filter) {
                best = best.min(entry_clearance(e, segment, radius, best, &mut 0));
            }
        }
        best
    }

    /// The smallest clearance over links and obstacles, and the link that has it.
    fn nearest(&self, capsules: &ArmCapsules, pairs: &mut u64) -> (f32, ArmLink) {
        let r = capsules.radius;
        let mut best = f32::INFINITY;
        let mut best_link = ArmLink::UpperArm;
        for (link, seg) in ArmLink::ALL.into_iter().zip(capsules.links) {
            for e in self.scene.entries() {
                if !e.passes(self.filter) {
                    continue;
                }
                let c = entry_clearance(e, seg, r, best, pairs);
                if c < best {
                    best = c;
                    best_link = link;
                }
            }
        }
        (best, best_link)
    }
}

/// Clearance of one capsule to one obstacle, exact when below `best` (otherwise a value at or
/// above it, after cheap bounds have shown it cannot be the nearest).
fn entry_clearance(
    e: &SceneEntry,
    seg: LinkSegment,
    radius: f32,
    best: f32,
    pairs: &mut u64,
) -> f32 {
    let d = seg.end - seg.start;
    // Bounding sphere: its distance is a lower bound on the signed distance (inside points
    // lie no deeper than the sphere's surface).
    let sphere = point_segment_distance_squared(e.world_center, seg.start, d).sqrt()
        - e.geometry.sphere_radius
        - radius;
    if sphere >= best {
        return sphere;
    }
    let gap = Aabb::from_points([seg.start, seg.end])
        .gap_squared(&e.world_aabb)
        .sqrt()
        - radius;
    if gap >= best {
        return gap;
    }
    *pairs += 1;
    let a = e.to_local(seg.start);
    let b = e.to_local(seg.end);
    let axis = match &e.obstacle.shape {
        ObstacleShape::Box { half_extents } => segment_box_signed_distance(a, b - a, *half_extents),
        ObstacleShape::Sphere { radius } => {
            point_segment_distance_squared(Vec3::ZERO, a, b - a).sqrt() - radius
        }
        ObstacleShape::Mesh(_) => {
            mesh_segment_signed_distance(&e.geometry.bvh, a, b, best + radius)
        }
    };
    axis - radius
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
