//! Exact capsule-against-obstacle geometry: the crate's ground truth.
//!
//! A capsule's clearance to an obstacle is the signed distance from its axis to the obstacle
//! minus its radius: positive when apart, negative by the penetration depth when the capsule
//! overlaps the obstacle (for an axis that enters a box or sphere, the deepest point of the
//! axis counts; for meshes the depth inside is measured at evenly spaced axis points).
//!
//! Per link, obstacles are pruned by their bounding spheres against the best clearance found
//! so far, starting with the obstacle that was nearest to the same link in the previous check
//! (consecutive checks of a planner are neighbouring postures), so the best is small from the
//! start. Boxes and spheres are then measured exactly in closed form; a mesh first gets the
//! exact distance to its local bounding box ([`lower_bound`]), and its BVH prunes triangles.

use bevy::math::{Vec3, Vec3A};

use super::distance::{
    SegmentBox, mesh_segment_signed_distance, point_segment_distance_squared, segment_box,
    segment_box_signed,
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
    /// Per link, the index of the entry nearest to it in the last check: measured first in
    /// the next one. Only the order of the work depends on it, never a result.
    nearest_hint: [usize; 3],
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
        let mut per_link = [f32::INFINITY; 3];
        for (li, seg) in capsules.links.iter().enumerate() {
            let (c, nearest) = self.nearest_to_link(
                *seg,
                capsules.radius,
                f32::INFINITY,
                self.nearest_hint[li],
                &mut pairs,
            );
            per_link[li] = c;
            if let Some(i) = nearest {
                self.nearest_hint[li] = i;
            }
        }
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

    /// Signed distance from the capsules to the nearest obstacle (negative: penetration);
    /// `f32::INFINITY` when there is nothing to hit.
    pub fn clearance(&self, capsules: &ArmCapsules) -> f32 {
        let mut best = f32::INFINITY;
        for seg in capsules.links {
            // Each link only has to beat the links before it.
            best = self
                .nearest_to_link(seg, capsules.radius, best, 0, &mut 0)
                .0;
        }
        best
    }

    /// Signed distance from one capsule to the nearest obstacle.
    pub fn link_clearance(&self, segment: LinkSegment, radius: f32) -> f32 {
        self.nearest_to_link(segment, radius, f32::INFINITY, 0, &mut 0)
            .0
    }

    /// The smallest clearance of one capsule to the obstacles when it is below `cutoff`
    /// (otherwise `cutoff`), and the index of the entry that has it.
    ///
    /// Entry `first` is measured first; after it, an obstacle whose world-box gap or
    /// bounding-sphere gap is not below the best so far is skipped without being transformed.
    /// `pairs` counts the pairs measured with exact geometry.
    fn nearest_to_link(
        &self,
        seg: LinkSegment,
        r: f32,
        cutoff: f32,
        first: usize,
        pairs: &mut u64,
    ) -> (f32, Option<usize>) {
        let entries = self.scene.entries();
        let axis = Axis::new(seg, r);
        let mut best = cutoff;
        let mut nearest = None;
        let order = (first < entries.len())
            .then_some(first)
            .into_iter()
            .chain((0..entries.len()).filter(|&i| i != first));
        for i in order {
            let e = &entries[i];
            if !e.passes(self.filter) {
                continue;
            }
            if let Some(c) = axis.clearance_below(e, best) {
                *pairs += 1;
                if c < best {
                    best = c;
                    nearest = Some(i);
                }
            }
        }
        (best, nearest)
    }
}

/// One capsule prepared for many obstacles: its axis in SIMD form and the axis's world box.
struct Axis {
    start: Vec3A,
    direction: Vec3A,
    length_squared: f32,
    min: Vec3A,
    max: Vec3A,
    radius: f32,
}

impl Axis {
    fn new(seg: LinkSegment, radius: f32) -> Self {
        let (a, b) = (Vec3A::from(seg.start), Vec3A::from(seg.end));
        let direction = b - a;
        Self {
            start: a,
            direction,
            length_squared: direction.length_squared(),
            min: a.min(b),
            max: a.max(b),
            radius,
        }
    }

    /// The capsule's exact clearance to `e` (see the module docs), or `None` when the cheap
    /// bounds already show that it is not below `best`.
    #[inline(always)]
    fn clearance_below(&self, e: &SceneEntry, best: f32) -> Option<f32> {
        let r = self.radius;
        // The axis's signed distance must be below `need` for the pair to matter.
        let need = best + r;
        // World boxes first: a positive gap between the axis's box and the obstacle's means
        // they are apart, by at least the gap.
        let q = &e.simd;
        let gap = (self.min - q.world_max)
            .max(q.world_min - self.max)
            .max(Vec3A::ZERO)
            .length_squared();
        if gap > 0.0 && (need <= 0.0 || gap >= need * need) {
            return None;
        }
        // Then the bounding sphere (a lower bound even for penetration: no point of the shape
        // lies outside it), on squared distances.
        let reach = need + e.geometry.sphere_radius;
        let ac = q.world_center - self.start;
        let t = if self.length_squared > f32::MIN_POSITIVE {
            (ac.dot(self.direction) / self.length_squared).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let sq = (self.direction * t - ac).length_squared();
        if reach <= 0.0 || sq >= reach * reach {
            return None;
        }
        Some(match &e.obstacle.shape {
            // The bounding sphere is the sphere itself.
            ObstacleShape::Sphere { .. } => sq.sqrt() - e.geometry.sphere_radius - r,
            ObstacleShape::Box { half_extents } => {
                let (o, d) = e.local_segment(self.start, self.direction);
                segment_box_signed(o, d, Vec3A::from(*half_extents)) - r
            }
            ObstacleShape::Mesh(_) => {
                let (o, d) = e.local_segment(self.start, self.direction);
                if local_box_bound(e, o, d, sq.sqrt()) - r >= best {
                    return None;
                }
                let (o, d) = (Vec3::from(o), Vec3::from(d));
                mesh_segment_signed_distance(&e.geometry.bvh, o, o + d, best + r) - r
            }
        })
    }
}

/// A cheap, tight lower bound on the signed distance from a link's axis to an obstacle (valid
/// for every shape, penetration included); what the depth backends cull links with and report
/// as the clearance of a link they do not draw, and what prunes meshes in the exact backend.
///
/// For a sphere it is the exact distance to the sphere. Otherwise it is the larger of the
/// bounding-sphere gap and the exact distance from the axis to the obstacle's local bounding
/// box (its oriented box in the world): the shape lies inside both, so no point of the axis is
/// nearer to the shape than to either (when the axis touches the box, only the sphere gap
/// counts: no point of the shape is farther inside than the sphere's surface, so the gap
/// bounds penetration too). For a box obstacle the local box *is* the box, so the bound is
/// its exact distance whenever the axis misses it, and a depth map is drawn only for a link
/// whose capsule actually touches a box.
pub(crate) fn lower_bound(e: &SceneEntry, seg: LinkSegment) -> f32 {
    let sphere =
        point_segment_distance_squared(e.world_center, seg.start, seg.end - seg.start).sqrt();
    match &e.obstacle.shape {
        ObstacleShape::Sphere { .. } => sphere - e.geometry.sphere_radius,
        ObstacleShape::Mesh(_) if e.geometry.bvh.is_empty() => f32::INFINITY,
        _ => {
            let a = Vec3A::from(seg.start);
            let (o, d) = e.local_segment(a, Vec3A::from(seg.end) - a);
            local_box_bound(e, o, d, sphere)
        }
    }
}

/// [`lower_bound`] for a segment already in the entry's local frame, given the distance from
/// the axis to the bounding sphere's centre.
fn local_box_bound(e: &SceneEntry, o: Vec3A, d: Vec3A, center_distance: f32) -> f32 {
    let g = &e.geometry;
    let sphere = center_distance - g.sphere_radius;
    match segment_box(o - Vec3A::from(g.box_center), d, g.box_half_extents.into()) {
        SegmentBox::Apart(sq) => sphere.max(sq.sqrt()),
        SegmentBox::Overlap(..) => sphere,
    }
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
}
