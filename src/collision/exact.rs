//! Exact capsule-against-obstacle geometry: the crate's ground truth.
//!
//! A capsule's clearance to an obstacle is the signed distance from its axis to the obstacle
//! minus its radius: positive when apart, negative by the penetration depth when the capsule
//! overlaps the obstacle (for an axis that enters a box or sphere, the deepest point of the
//! axis counts; for meshes the depth inside is measured at evenly spaced axis points).
//!
//! Per link, obstacles are pruned by the gap between world boxes (and spheres and meshes also
//! by their bounding spheres) against the best clearance found so far, starting with the
//! obstacle that was nearest to the same link in the previous check (consecutive checks of a
//! planner are neighbouring postures), so the best is small from the start. Boxes and spheres
//! are then measured exactly in closed form (no search, no sorting: see
//! [`segment_box_signed_distance`](super::distance::segment_box_signed_distance)); a mesh
//! first gets the exact distance to its local bounding box (`lower_bound`), and its BVH
//! prunes triangles.

use bevy::math::{Vec3, Vec3A};

use super::distance::{SegmentBox, mesh_segment_signed_distance, segment_box, segment_box_signed};
use super::scene::{EntrySimd, SceneEntry};
use super::{
    ArmCapsules, ArmLink, CheckStats, CollisionBackend, CollisionScene, CollisionVerdict,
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
    /// Entry `first` is measured first; after it, an obstacle whose world-box gap (or, but for
    /// a box, bounding-sphere gap) is not below the best so far is skipped untransformed.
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
        for i in nearest_first(entries.len(), first) {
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

/// Entry indices `0..n`, `first` first (the entry nearest last time, so that its clearance
/// prunes the others), then the rest in order; `first` out of range counts as 0.
fn nearest_first(n: usize, first: usize) -> impl Iterator<Item = usize> {
    let first = if first < n { first } else { 0 };
    (0..n).map(move |k| match k {
        0 => first,
        k if k <= first => k - 1,
        k => k,
    })
}

/// One capsule prepared for many obstacles: its axis in SIMD form and the axis's world box.
struct Axis {
    start: Vec3A,
    direction: Vec3A,
    /// `1 / |direction|²`, 0 for a degenerate axis (whose nearest point is its start).
    inverse_length_squared: f32,
    min: Vec3A,
    max: Vec3A,
    radius: f32,
}

impl Axis {
    fn new(seg: LinkSegment, radius: f32) -> Self {
        let (a, b) = (Vec3A::from(seg.start), Vec3A::from(seg.end));
        let direction = b - a;
        let dd = direction.length_squared();
        Self {
            start: a,
            direction,
            inverse_length_squared: if dd > f32::MIN_POSITIVE {
                1.0 / dd
            } else {
                0.0
            },
            min: a.min(b),
            max: a.max(b),
            radius,
        }
    }

    /// Squared gap between the axis's world box and the entry's (0 when they overlap).
    #[inline(always)]
    fn gap_squared(&self, q: &EntrySimd) -> f32 {
        (self.min - q.world_max)
            .max(q.world_min - self.max)
            .max(Vec3A::ZERO)
            .length_squared()
    }

    /// Squared distance from the axis to the entry's bounding-sphere centre.
    #[inline(always)]
    fn center_distance_squared(&self, q: &EntrySimd) -> f32 {
        let ac = q.world_center - self.start;
        let t = (ac.dot(self.direction) * self.inverse_length_squared).clamp(0.0, 1.0);
        (self.direction * t - ac).length_squared()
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
        let gap = self.gap_squared(q);
        if gap > 0.0 && (need <= 0.0 || gap >= need * need) {
            return None;
        }
        // A box is measured at once: its exact distance costs little more than a sphere test
        // that would rarely prune what the box gap kept.
        if let ObstacleShape::Box { half_extents } = &e.obstacle.shape {
            let (o, d) = e.local_segment(self.start, self.direction);
            return Some(segment_box_signed(o, d, Vec3A::from(*half_extents)) - r);
        }
        // Otherwise the bounding sphere (a lower bound even for penetration: no point of the
        // shape lies outside it), on squared distances.
        let reach = need + e.geometry.sphere_radius;
        let sq = self.center_distance_squared(q);
        if reach <= 0.0 || sq >= reach * reach {
            return None;
        }
        let ObstacleShape::Mesh(_) = &e.obstacle.shape else {
            // A sphere: its bounding sphere is the sphere itself.
            return Some(sq.sqrt() - e.geometry.sphere_radius - r);
        };
        let (o, d) = e.local_segment(self.start, self.direction);
        if local_box_bound(e, o, d, sq.sqrt()) - r >= best {
            return None;
        }
        let (o, d) = (Vec3::from(o), Vec3::from(d));
        Some(mesh_segment_signed_distance(&e.geometry.bvh, o, o + d, best + r) - r)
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
///
/// Takes the axis prepared ([`Axis`]) and its squared distance to the entry's bounding-sphere
/// centre, which the cheaper tests before it have computed already.
#[inline(always)]
fn lower_bound(e: &SceneEntry, axis: &Axis, center_distance_squared: f32) -> f32 {
    let center_distance = center_distance_squared.sqrt();
    match &e.obstacle.shape {
        ObstacleShape::Sphere { .. } => center_distance - e.geometry.sphere_radius,
        ObstacleShape::Mesh(_) if e.geometry.bvh.is_empty() => f32::INFINITY,
        _ => {
            let (o, d) = e.local_segment(axis.start, axis.direction);
            local_box_bound(e, o, d, center_distance)
        }
    }
}

/// The lower bound on one capsule's clearance over a scene's entries: the smallest
/// [`lower_bound`] less the radius (`f32::INFINITY` with nothing to hit), and the entry that
/// has it, calling `touching(index)` for every entry whose bound minus the radius is not
/// positive. The one link culling of the CPU and GPU depth backends, so their verdicts and
/// clearances agree.
///
/// A box's bound is its exact signed distance, as in the exact backend: the same as
/// [`lower_bound`] where the axis misses the box, and where it enters, a penetration, which is
/// just as non-positive (what `touching` and a clamped clearance see is unchanged) but costs
/// no sphere test. Entry `first` (the one that was nearest last time) is measured first, so
/// that the others are mostly skipped: an entry is skipped without its full bound when the
/// cheap part of it (the larger of the bounding-sphere gap and the world-box gap, each at
/// most [`lower_bound`]) already shows that its bound is positive and not below the smallest
/// so far: the result is the same as with every bound computed, in any order.
pub(crate) fn link_lower_bound(
    entries: &[SceneEntry],
    filter: KindFilter,
    seg: LinkSegment,
    r: f32,
    first: usize,
    mut touching: impl FnMut(usize),
) -> (f32, Option<usize>) {
    let axis = Axis::new(seg, r);
    let mut best = f32::INFINITY;
    let mut nearest = None;
    for i in nearest_first(entries.len(), first) {
        let e = &entries[i];
        if !e.passes(filter) {
            continue;
        }
        // Skip when the cheap bound c satisfies c − r > 0 and c − r ≥ best, i.e. c > r and
        // c ≥ best + r: on squared distances for the world-box gap and the sphere gap.
        let need = best + r;
        let q = &e.simd;
        let gap = axis.gap_squared(q);
        if gap > r * r && (need <= 0.0 || gap >= need * need) {
            continue;
        }
        // A box's own signed distance is its bound: no sphere test first (see the exact
        // backend's `clearance_below`).
        if let ObstacleShape::Box { half_extents } = &e.obstacle.shape {
            let (o, d) = e.local_segment(axis.start, axis.direction);
            let lb = segment_box_signed(o, d, Vec3A::from(*half_extents)) - r;
            if lb < best {
                best = lb;
                nearest = Some(i);
            }
            if lb <= 0.0 {
                touching(i);
            }
            continue;
        }
        let sq = axis.center_distance_squared(q);
        let big = e.geometry.sphere_radius;
        let reach = need + big;
        if sq > (big + r) * (big + r) && (reach <= 0.0 || sq >= reach * reach) {
            continue;
        }
        let lb = lower_bound(e, &axis, sq) - r;
        if lb < best {
            best = lb;
            nearest = Some(i);
        }
        if lb <= 0.0 {
            touching(i);
        }
    }
    (best, nearest)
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

    crate::collision::immediate_backend_methods!();

    fn exact_geometry_filter(&self) -> Option<KindFilter> {
        Some(self.filter)
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use bevy::math::{Quat, Vec3};

    use super::*;
    use crate::collision::bvh::Aabb;
    use crate::collision::distance::reference::golden_segment_box_signed_distance;
    use crate::collision::distance::{
        mesh_contains, mesh_point_distance_squared, point_box_signed_distance,
        point_segment_distance_squared,
    };
    use crate::collision::{Obstacle, TriangleMesh, box_mesh, icosphere};
    use crate::random::SplitMix64;
    use crate::scene::{SceneFile, SceneFrame};

    fn obstacle(shape: ObstacleShape, translation: Vec3, rotation: Quat) -> Obstacle {
        Obstacle::shape(shape)
            .with_translation(translation)
            .with_rotation(rotation)
    }

    /// A random obstacle of each kind in turn (`kind` 0–3): a box, a sphere, a box mesh and a
    /// non-convex mesh, all within 0.3 of their centre.
    fn random_shape(rng: &mut SplitMix64, kind: usize) -> ObstacleShape {
        match kind {
            0 => ObstacleShape::Box {
                half_extents: rng.vec3(0.3).abs() + Vec3::splat(0.01),
            },
            1 => ObstacleShape::Sphere {
                radius: rng.range(0.02, 0.3) as f32,
            },
            2 => ObstacleShape::Mesh(Arc::new(box_mesh(rng.vec3(0.3).abs() + Vec3::splat(0.01)))),
            _ => ObstacleShape::Mesh(Arc::new(lumpy_mesh(rng, 0.3))),
        }
    }

    /// A closed, non-convex (star-shaped) mesh: an icosphere with each vertex pushed to a
    /// random radius.
    fn lumpy_mesh(rng: &mut SplitMix64, radius: f32) -> TriangleMesh {
        let ball = icosphere(1.0, 1);
        let vertices = ball
            .vertices()
            .iter()
            .map(|v| *v * radius * rng.range(0.5, 1.0) as f32)
            .collect();
        TriangleMesh::new(vertices, ball.triangles().to_vec()).unwrap()
    }

    /// The old per-pair bound: the larger of the bounding-sphere gap and the world-box gap
    /// (a lower bound only while the boxes are apart).
    fn old_lower_bound(e: &SceneEntry, seg: LinkSegment) -> f32 {
        let seg_box = Aabb::from_points([seg.start, seg.end]);
        let sphere = point_segment_distance_squared(e.world_center, seg.start, seg.end - seg.start)
            .sqrt()
            - e.geometry.sphere_radius;
        sphere.max(seg_box.gap_squared(&e.world_aabb).sqrt())
    }

    /// The old per-pair exact clearance (piecewise box distance, golden-section penetration).
    fn old_exact_clearance(e: &SceneEntry, seg: LinkSegment, radius: f32, best: f32) -> f32 {
        let r = e.rotation.transpose();
        let a = r * (seg.start - e.obstacle.translation);
        let b = r * (seg.end - e.obstacle.translation);
        let axis = match &e.obstacle.shape {
            ObstacleShape::Box { half_extents } => {
                golden_segment_box_signed_distance(a, b - a, *half_extents)
            }
            ObstacleShape::Sphere { radius } => {
                point_segment_distance_squared(Vec3::ZERO, a, b - a).sqrt() - radius
            }
            ObstacleShape::Mesh(_) => {
                mesh_segment_signed_distance(&e.geometry.bvh, a, b, best + radius)
            }
        };
        axis - radius
    }

    /// The old check's per-link clearances: bounds sorted, smallest first, then every pair
    /// whose bound beats the link's best.
    fn old_per_link(scene: &CollisionScene, caps: &ArmCapsules) -> [f32; 3] {
        caps.links.map(|seg| {
            let mut bounds: Vec<(f32, &SceneEntry)> = scene
                .entries()
                .iter()
                .map(|e| (old_lower_bound(e, seg) - caps.radius, e))
                .collect();
            bounds.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut best = f32::INFINITY;
            for (lb, e) in bounds {
                if lb < best {
                    best = best.min(old_exact_clearance(e, seg, caps.radius, best));
                }
            }
            best
        })
    }

    /// Every pair measured, nothing pruned: the ground truth of the old per-pair geometry.
    fn unpruned_per_link(scene: &CollisionScene, caps: &ArmCapsules) -> [f32; 3] {
        caps.links.map(|seg| {
            scene
                .entries()
                .iter()
                .map(|e| old_exact_clearance(e, seg, caps.radius, f32::INFINITY))
                .fold(f32::INFINITY, f32::min)
        })
    }

    fn shared_scene(name: &str) -> (crate::arm::ArmModel, CollisionScene) {
        let path = format!(
            "{}/../shared/scenes/{name}.json",
            env!("CARGO_MANIFEST_DIR")
        );
        let f = SceneFile::load(path).expect("shared scene");
        (
            f.arm_model(SceneFrame::File),
            f.collision_scene(SceneFrame::File),
        )
    }

    /// The desk's obstacles as rotated box meshes, plus a lumpy mesh and a sphere on it.
    fn mesh_desk(rng: &mut SplitMix64) -> CollisionScene {
        let (_, desk) = shared_scene("desk");
        let mut scene = CollisionScene::new();
        for (_, o) in desk.iter() {
            let ObstacleShape::Box { half_extents } = o.shape else {
                continue;
            };
            let tilt = Quat::from_rotation_z(rng.range(-0.4, 0.4) as f32);
            scene.insert(obstacle(
                ObstacleShape::Mesh(Arc::new(box_mesh(half_extents))),
                o.translation,
                o.rotation * tilt,
            ));
        }
        scene.insert(obstacle(
            ObstacleShape::Mesh(Arc::new(lumpy_mesh(rng, 0.12))),
            Vec3::new(0.45, -0.3, 0.95),
            rng.rotation(),
        ));
        scene.insert(obstacle(
            ObstacleShape::Sphere { radius: 0.07 },
            Vec3::new(0.35, 0.1, 0.85),
            Quat::IDENTITY,
        ));
        scene
    }

    #[test]
    fn checks_give_the_old_implementations_clearances_on_shared_and_mesh_scenes() {
        let mut rng = SplitMix64::new(2024);
        let (arm, cube) = shared_scene("cube");
        let (_, desk) = shared_scene("desk");
        let meshes = mesh_desk(&mut rng);
        for (name, scene, postures) in [
            ("cube", cube, 3000),
            ("desk", desk, 3000),
            ("mesh", meshes, 600),
        ] {
            let mut backend = ExactBackend::new(scene.clone());
            let (mut penetrating, mut near) = (0, 0);
            for i in 0..postures {
                let caps = ArmCapsules::from_pose(
                    &arm.forward(&arm.random_posture(&mut rng)),
                    arm.link_radius,
                );
                let v = backend.check(&caps);
                let new = v.link_clearance.unwrap();
                let old = old_per_link(&scene, &caps);
                let truth = unpruned_per_link(&scene, &caps);
                for l in 0..3 {
                    let (n, o, t) = (new[l], old[l], truth[l]);
                    assert!(
                        (n - t).abs() <= 1e-5,
                        "{name} {i} link {l}: {n} vs unpruned {t}"
                    );
                    if o >= 0.0 {
                        assert!((n - o).abs() <= 1e-5, "{name} {i} link {l}: {n} vs old {o}");
                    } else {
                        // The old bound was no bound inside a box, so the old check could
                        // miss a deeper penetration; never a shallower one.
                        assert!(
                            n < 0.0 && n <= o + 1e-5,
                            "{name} {i} link {l}: {n} vs old {o}"
                        );
                    }
                    penetrating += (t < 0.0) as u32;
                    near += (0.0..0.03).contains(&t) as u32;
                }
                let min = new[0].min(new[1]).min(new[2]);
                assert_eq!(v.clearance, Some(min));
                assert_eq!(v.colliding, min < 0.0);
                let clearance = backend.clearance(&caps);
                assert!(
                    (clearance - min).abs() <= 1e-6,
                    "{name} {i}: {clearance} vs {min}"
                );
            }
            assert!(
                penetrating > postures / 10 && near > postures / 20,
                "{name}: {penetrating} penetrating, {near} near links"
            );
        }
    }

    /// The signed distance from the segment to the shape at 1001 axis points: never below
    /// the true minimum.
    fn sampled_signed_distance(e: &SceneEntry, seg: LinkSegment) -> f32 {
        (0..=1000)
            .map(|i| {
                let p = seg.start.lerp(seg.end, i as f32 / 1000.0);
                let local = e.rotation.transpose() * (p - e.obstacle.translation);
                match &e.obstacle.shape {
                    ObstacleShape::Box { half_extents } => {
                        point_box_signed_distance(local, *half_extents)
                    }
                    ObstacleShape::Sphere { radius } => local.length() - radius,
                    ObstacleShape::Mesh(_) => {
                        let d = mesh_point_distance_squared(&e.geometry.bvh, local).sqrt();
                        if mesh_contains(&e.geometry.bvh, local) {
                            -d
                        } else {
                            d
                        }
                    }
                }
            })
            .fold(f32::INFINITY, f32::min)
    }

    #[test]
    fn a_hull_is_shown_clear_only_when_every_capsule_in_it_is_clear_of_each_shape() {
        let mut rng = SplitMix64::new(91);
        let mut shown = [0u32; 4];
        for case in 0..800 {
            let shape = random_shape(&mut rng, case % 4);
            let scene =
                CollisionScene::from_obstacles([obstacle(shape, rng.vec3(0.2), rng.rotation())]);
            let backend = ExactBackend::new(scene.clone());
            // A link's axis at both ends of a short motion, somewhere near the shape.
            let c = rng.vec3(0.6);
            let d = rng.vec3(0.15);
            let m = rng.vec3(0.06);
            let points = [c - d, c + d, c - d + m, c + d + m + rng.vec3(0.02)];
            let radius = rng.range(0.0, 0.06) as f32;
            if !backend.hull_clear(&points, radius) {
                continue;
            }
            shown[case % 4] += 1;
            // Every chord between the two axes, and every point of the hull, is clear.
            for k in 0..=20 {
                let s = k as f32 / 20.0;
                let a = points[0].lerp(points[1], s);
                let b = points[2].lerp(points[3], s);
                for seg in [
                    LinkSegment { start: a, end: b },
                    LinkSegment {
                        start: points[0].lerp(points[3], s),
                        end: points[2].lerp(points[1], s),
                    },
                ] {
                    let clear = backend.link_clearance(seg, radius);
                    assert!(clear > -1e-5, "case {case}: {points:?} r {radius}: {clear}");
                }
            }
        }
        // Each kind of shape had hulls shown clear, not only far-away ones skipped.
        assert!(shown.iter().all(|&n| n > 20), "{shown:?}");
    }

    #[test]
    fn lower_bound_never_exceeds_the_signed_distance_and_is_a_boxs_exact_distance() {
        let mut rng = SplitMix64::new(77);
        let (mut inside, mut apart_boxes) = (0, 0);
        for case in 0..1500 {
            let shape = random_shape(&mut rng, case % 4);
            let scene =
                CollisionScene::from_obstacles([obstacle(shape, rng.vec3(0.2), rng.rotation())]);
            let e = &scene.entries()[0];
            // Half the segments short, often inside the shape.
            let c = rng.vec3(0.4);
            let d = rng.vec3(if case % 2 == 0 { 0.08 } else { 0.5 });
            let seg = LinkSegment {
                start: c - d,
                end: c + d,
            };
            let axis = Axis::new(seg, 0.0);
            let bound = lower_bound(e, &axis, axis.center_distance_squared(&e.simd));
            let sampled = sampled_signed_distance(e, seg);
            assert!(
                bound <= sampled + 1e-5,
                "case {case}: bound {bound} > {sampled}"
            );
            inside += (sampled < 0.0) as u32;
            if case % 4 == 0 && sampled > 0.0 {
                // A box's bound is its distance (sampling overestimates it by at most half
                // the sample spacing).
                apart_boxes += 1;
                let slack = (seg.end - seg.start).length() / 1000.0 + 1e-5;
                assert!(
                    bound >= sampled - slack,
                    "case {case}: bound {bound} < {sampled}"
                );
            }
        }
        assert!(
            inside > 150 && apart_boxes > 150,
            "{inside} inside, {apart_boxes} apart"
        );
    }

    #[test]
    fn link_bound_is_the_same_from_any_first_entry_and_a_boxs_signed_clearance() {
        let mut rng = SplitMix64::new(91);
        let (mut touching_cases, mut box_cases) = (0, 0);
        for case in 0..300 {
            let obstacles: Vec<Obstacle> = (0..6)
                .map(|k| {
                    let shape = match (case + k) % 3 {
                        0 => ObstacleShape::Box {
                            half_extents: rng.vec3(0.2).abs() + Vec3::splat(0.01),
                        },
                        1 => ObstacleShape::Sphere {
                            radius: rng.range(0.02, 0.2) as f32,
                        },
                        _ => ObstacleShape::Mesh(Arc::new(lumpy_mesh(&mut rng, 0.2))),
                    };
                    obstacle(shape, rng.vec3(0.6), rng.rotation())
                })
                .collect();
            let scene = CollisionScene::from_obstacles(obstacles);
            let c = rng.vec3(0.5);
            let d = rng.vec3(0.2);
            let seg = LinkSegment {
                start: c - d,
                end: c + d,
            };
            let r = 0.04;
            let run = |first: usize| {
                let mut touching = Vec::new();
                let (bound, nearest) =
                    link_lower_bound(scene.entries(), KindFilter::All, seg, r, first, |i| {
                        touching.push(i)
                    });
                touching.sort_unstable();
                (bound, nearest, touching)
            };
            let (bound, nearest, touching) = run(0);
            for first in 1..8 {
                let (b, _, t) = run(first);
                assert_eq!(b, bound, "case {case}, first {first}");
                assert_eq!(t, touching, "case {case}, first {first}");
            }
            touching_cases += !touching.is_empty() as u32;
            // The nearest entry is a box: its bound is the exact backend's signed clearance.
            if let Some(i) = nearest
                && matches!(scene.entries()[i].obstacle.shape, ObstacleShape::Box { .. })
            {
                box_cases += 1;
                let one = CollisionScene::from_obstacles([scene.entries()[i].obstacle.clone()]);
                let exact = ExactBackend::new(one).link_clearance(seg, r);
                assert!(
                    (bound - exact).abs() < 1e-5,
                    "case {case}: {bound} vs {exact}"
                );
            }
        }
        assert!(
            touching_cases > 30 && box_cases > 30,
            "{touching_cases} touching, {box_cases} boxes nearest"
        );
    }
}
