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
    ImmediateVerdicts, KindFilter, LinkSegment, ObstacleShape,
};

/// Exact geometric backend: verdicts and clearances from capsule–box, capsule–sphere and
/// capsule–triangle distances.
#[derive(Clone, Debug, Default)]
pub struct ExactBackend {
    scene: CollisionScene,
    filter: KindFilter,
    verdicts: ImmediateVerdicts,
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
        let per_link = self.nearest_per_link(capsules, &mut pairs);
        let mut link = 0;
        for i in 1..3 {
            if per_link[i] < per_link[link] {
                link = i;
            }
        }
        let clearance = per_link[link];
        self.stats.checks += 1;
        self.stats.links += 3;
        self.stats.exact_pair_tests += pairs;
        let colliding = clearance < 0.0;
        CollisionVerdict {
            colliding,
            link: colliding.then_some(ArmLink::ALL[link]),
            clearance: Some(clearance),
            link_clearance: Some(per_link),
        }
    }

    /// Each link's signed distance to its nearest obstacle, pruned per link: the pair with the
    /// smallest bound first, then only pairs whose bound beats that link's best so far.
    fn nearest_per_link(&self, capsules: &ArmCapsules, pairs: &mut u64) -> [f32; 3] {
        let r = capsules.radius;
        let entries = self.scene.entries();
        let mut best = [f32::INFINITY; 3];
        let mut stack = [(0f32, 0u32); 32];
        let mut heap = Vec::new();
        for (li, seg) in capsules.links.iter().enumerate() {
            let seg_box = Aabb::from_points([seg.start, seg.end]);
            let mut n = 0;
            heap.clear();
            for (ei, e) in entries.iter().enumerate() {
                if !e.passes(self.filter) {
                    continue;
                }
                let item = (lower_bound(e, *seg, &seg_box) - r, ei as u32);
                if n < stack.len() {
                    stack[n] = item;
                } else {
                    heap.push(item);
                }
                n += 1;
            }
            let bounds: &[(f32, u32)] = if n <= stack.len() {
                &stack[..n]
            } else {
                heap.extend_from_slice(&stack);
                &heap
            };
            let Some(first) =
                (0..bounds.len()).min_by(|&a, &b| bounds[a].0.total_cmp(&bounds[b].0))
            else {
                continue;
            };
            let mut link_best = f32::INFINITY;
            let mut measure = |(lb, ei): (f32, u32)| {
                if lb < link_best {
                    *pairs += 1;
                    let c = exact_clearance(&entries[ei as usize], *seg, r, link_best);
                    link_best = link_best.min(c);
                }
            };
            measure(bounds[first]);
            for (i, b) in bounds.iter().enumerate() {
                if i != first {
                    measure(*b);
                }
            }
            best[li] = link_best;
        }
        best
    }

    /// Signed distance from the capsules to the nearest obstacle (negative: penetration);
    /// `f32::INFINITY` when there is nothing to hit.
    pub fn clearance(&self, capsules: &ArmCapsules) -> f32 {
        self.nearest(capsules, &mut 0).0
    }

    /// Signed distance from one capsule to the nearest obstacle.
    pub fn link_clearance(&self, segment: LinkSegment, radius: f32) -> f32 {
        let seg_box = Aabb::from_points([segment.start, segment.end]);
        let mut best = f32::INFINITY;
        for e in self.scene.entries() {
            if e.passes(self.filter) && lower_bound(e, segment, &seg_box) - radius < best {
                best = best.min(exact_clearance(e, segment, radius, best));
            }
        }
        best
    }

    /// The smallest clearance over links and obstacles, and the link that has it.
    ///
    /// Every (link, obstacle) pair first gets a cheap lower bound; the pair with the smallest
    /// bound is measured first, and after it only pairs whose bound beats the best clearance
    /// found, so most pairs never reach exact geometry.
    fn nearest(&self, capsules: &ArmCapsules, pairs: &mut u64) -> (f32, ArmLink) {
        let r = capsules.radius;
        let entries = self.scene.entries();
        let mut stack = [(0f32, 0u32, 0u8); 96];
        let mut heap = Vec::new();
        let mut n = 0;
        for (li, seg) in capsules.links.iter().enumerate() {
            let seg_box = Aabb::from_points([seg.start, seg.end]);
            for (ei, e) in entries.iter().enumerate() {
                if !e.passes(self.filter) {
                    continue;
                }
                let item = (lower_bound(e, *seg, &seg_box) - r, ei as u32, li as u8);
                if n < stack.len() {
                    stack[n] = item;
                } else {
                    heap.push(item);
                }
                n += 1;
            }
        }
        let mut best = f32::INFINITY;
        let mut best_link = ArmLink::UpperArm;
        let bounds: &[(f32, u32, u8)] = if n <= stack.len() {
            &stack[..n]
        } else {
            heap.extend_from_slice(&stack);
            &heap
        };
        // The pair with the smallest bound first (it usually is the nearest), then every other
        // pair whose bound still beats the best clearance found.
        let Some(first) = (0..bounds.len()).min_by(|&a, &b| bounds[a].0.total_cmp(&bounds[b].0))
        else {
            return (best, best_link);
        };
        let mut measure = |(lb, ei, li): (f32, u32, u8)| {
            if lb < best {
                *pairs += 1;
                let c =
                    exact_clearance(&entries[ei as usize], capsules.links[li as usize], r, best);
                if c < best {
                    best = c;
                    best_link = ArmLink::ALL[li as usize];
                }
            }
        };
        measure(bounds[first]);
        for (i, b) in bounds.iter().enumerate() {
            if i != first {
                measure(*b);
            }
        }
        (best, best_link)
    }
}

/// A cheap lower bound on the signed distance from a segment to an obstacle: the larger of
/// the bounding-sphere and world-box gaps (inside points lie no deeper than the bounding
/// sphere's surface, so the sphere bound holds for penetration too).
pub(crate) fn lower_bound(e: &SceneEntry, seg: LinkSegment, seg_box: &Aabb) -> f32 {
    let sphere = point_segment_distance_squared(e.world_center, seg.start, seg.end - seg.start)
        .sqrt()
        - e.geometry.sphere_radius;
    let gap = seg_box.gap_squared(&e.world_aabb).sqrt();
    sphere.max(gap)
}

/// Exact clearance of one capsule to one obstacle, exact when below `best` (meshes stop
/// refining above it).
fn exact_clearance(e: &SceneEntry, seg: LinkSegment, radius: f32, best: f32) -> f32 {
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
        let verdict = self.check(capsules);
        self.verdicts.push(verdict)
    }

    fn collect(&mut self, verdicts: &mut Vec<(CheckId, CollisionVerdict)>) {
        self.verdicts.drain_into(verdicts);
    }

    /// Answers directly, leaving the queue (a planner's verdicts waiting for its next step)
    /// alone.
    fn check_now(&mut self, capsules: &ArmCapsules) -> Option<CollisionVerdict> {
        Some(self.check(capsules))
    }

    fn in_flight(&self) -> usize {
        self.verdicts.len()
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

    fn ball_blocked(&self, centre: Vec3, radius: f32) -> bool {
        self.scene
            .ball_touches_obstacle(centre, radius, self.filter)
    }
}
