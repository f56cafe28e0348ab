//! The per-link depth views of the CPU depth backend (paper §3.2.3), turned into GPU matrices,
//! and the obstacle scene flattened into GPU-ready triangles.
//!
//! The cameras themselves are the CPU backend's ([`LinkView::for_link`]: on the link axis,
//! set back from the proximal joint by the clamped setback, looking at the distal joint, plus
//! the reverse view when enabled), and the link maps are its [`LinkDepthMap`](crate::collision::LinkDepthMap)s, so the two
//! backends check exactly the same thing; only the rasteriser differs.
//!
//! Pixel conventions: the CPU rasterizer puts pixel `(i, j)` at image
//! `x = ((i + 0.5)/n · 2 − 1)·tan(fov/2)` along `right` and `y` likewise along `up`. The GPU's
//! framebuffer rows grow downwards in NDC `y`, so the view matrix maps `up` to view `−y`;
//! GPU pixel `(col, row)` is then CPU pixel `(i, j)` and the link maps index the same way.

use bevy::math::{Mat4, Vec3, Vec4};

use crate::collision::exact::link_lower_bound;
use crate::collision::{
    ArmCapsules, CollisionScene, DepthSettings, KindFilter, LinkView, TriangleBvh,
};

/// One link view as GPU matrices.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkCamera {
    /// World to view: view `x` = the image's `right`, view `−y` = its `up`, view `−z` = the
    /// viewing direction. The matrix may be a reflection, which is harmless as nothing is
    /// culled by winding.
    pub view_from_world: Mat4,
    /// View to clip (right-handed perspective, depth in `[0, 1]`).
    pub clip_from_view: Mat4,
    /// Near plane depth.
    pub near: f32,
    /// Far plane depth.
    pub far: f32,
    /// `tan(fov / 2)` of the view: the image's half-width at depth 1, per link
    /// ([`DepthSettings::effective_fov`]).
    pub tan_half_fov: f32,
}

impl LinkCamera {
    /// The GPU form of one of the CPU backend's views.
    pub fn from_view(view: &LinkView) -> Self {
        let (right, down, back) = (view.right, -view.up, -view.forward);
        let eye = view.eye;
        let view_from_world = Mat4::from_cols(
            Vec4::new(right.x, down.x, back.x, 0.0),
            Vec4::new(right.y, down.y, back.y, 0.0),
            Vec4::new(right.z, down.z, back.z, 0.0),
            Vec4::new(-right.dot(eye), -down.dot(eye), -back.dot(eye), 1.0),
        );
        Self {
            view_from_world,
            clip_from_view: Mat4::perspective_rh(view.fov, 1.0, view.near, view.far),
            near: view.near,
            far: view.far,
            tan_half_fov: view.tan_half_fov(),
        }
    }

    /// World to clip.
    pub fn clip_from_world(&self) -> Mat4 {
        self.clip_from_view * self.view_from_world
    }

    /// View depth of a stored depth value (`0` = near, `1` = far).
    pub fn view_depth(&self, depth: f32) -> f32 {
        view_depth(self.near, self.far, depth)
    }
}

/// View depth of a depth value of [`LinkCamera`]'s projection.
pub fn view_depth(near: f32, far: f32, depth: f32) -> f32 {
    near * far / (far - depth * (far - near))
}

/// One view of a posture: which link, its length (for the link map) and its camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PostureView {
    /// Index in [`crate::collision::ArmLink::ALL`].
    pub link: u8,
    /// The link's length.
    pub length: f32,
    /// The camera.
    pub camera: LinkCamera,
}

/// Every view the CPU depth backend would draw for `capsules`, in its order (links outwards,
/// forward view before reverse view); links it skips (zero length or radius) have none.
pub fn posture_views(capsules: &ArmCapsules, settings: &DepthSettings) -> Vec<PostureView> {
    let r = capsules.radius;
    let mut views = Vec::with_capacity(3 * settings.views_per_link() as usize);
    for (i, seg) in capsules.links.iter().enumerate() {
        let length = (seg.end - seg.start).length();
        if !(length > 1e-6 && r > 0.0) {
            continue;
        }
        for view in LinkView::for_link(*seg, r, settings).into_iter().flatten() {
            views.push(PostureView {
                link: i as u8,
                length,
                camera: LinkCamera::from_view(&view),
            });
        }
    }
    views
}

/// The obstacle scene flattened for the GPU: every obstacle's render triangles (the ones the
/// CPU depth backend draws, [`CollisionScene::render_mesh`]) as unindexed triangle corners in
/// the order of the obstacle's BVH, so that every BVH node is one contiguous vertex range and
/// a view can draw just the nodes its culling keeps. Each vertex is tagged with its obstacle's
/// slot (the scene's obstacle order), with one world transform per slot: a move only rewrites
/// [`SceneMirror::transforms`]; the geometry is rebuilt only when the set of obstacles or
/// their shapes change.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneMirror {
    /// Local positions, three per triangle.
    pub positions: Vec<Vec3>,
    /// The obstacle slot of each vertex (index into `transforms`).
    pub slots: Vec<u32>,
    /// The first vertex of each slot's triangles.
    pub first_vertex: Vec<u32>,
    /// World-from-local per obstacle slot.
    pub transforms: Vec<Mat4>,
}

impl SceneMirror {
    /// Flattens every obstacle of `scene` (filters apply per view, when drawing).
    pub fn from_scene(scene: &CollisionScene) -> Self {
        let mut mirror = Self::default();
        for e in scene.entries() {
            let slot = mirror.transforms.len() as u32;
            mirror.first_vertex.push(mirror.positions.len() as u32);
            let corners = e.geometry.bvh.triangles().iter().flatten();
            mirror.positions.extend(corners);
            mirror.slots.resize(mirror.positions.len(), slot);
            mirror.transforms.push(obstacle_transform(&e.obstacle));
        }
        mirror
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.positions.len() / 3
    }

    /// The world-from-local transforms of `scene`'s obstacles in mirror slot order.
    pub fn transforms_of(scene: &CollisionScene) -> Vec<Mat4> {
        scene.iter().map(|(_, o)| obstacle_transform(o)).collect()
    }
}

fn obstacle_transform(o: &crate::collision::Obstacle) -> Mat4 {
    Mat4::from_rotation_translation(o.rotation, o.translation)
}

/// BVH nodes of at most this many triangles are drawn whole, not split further: finer culling
/// saves vertex work but costs a draw per kept node.
pub const CLUSTER_TRIANGLES: u32 = 64;

/// One view that has something to draw, with its draws: `(first vertex, vertex count)` ranges
/// of the [`SceneMirror`], in [`CulledPosture::draws`].
#[derive(Clone, Debug, PartialEq)]
pub struct CulledView {
    /// The view.
    pub view: PostureView,
    /// Its ranges in [`CulledPosture::draws`].
    pub draws: std::ops::Range<usize>,
}

/// What one posture's check needs drawn, after the CPU depth backend's culling: links whose
/// bounding-volume lower bound proves them clear have no views at all; every other view keeps
/// only the BVH clusters of the obstacles (those the filter admits and whose bounds may touch
/// the link) that are not outside its culling planes ([`LinkView::culling_planes`]). A view
/// left with nothing to draw is clear without rendering.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CulledPosture {
    /// Views with at least one draw, in the CPU backend's order.
    pub views: Vec<CulledView>,
    /// `(first vertex, vertex count)` of every draw.
    pub draws: Vec<[u32; 2]>,
    /// Views the CPU backend would draw (links not culled by their bound), drawn or not.
    pub views_checked: u64,
    /// Triangles in the kept clusters, summed over views.
    pub triangles_drawn: u64,
    /// Triangles of the admitted obstacles culled, summed over checked views.
    pub triangles_culled: u64,
    /// Per link the CPU backend's clearance of a free verdict: its bounding-volume lower bound
    /// when positive, else 0 (its views had to be looked at).
    pub link_clearance: [f32; 3],
}

impl CulledPosture {
    /// Culls `capsules`' views against `scene` (whose [`SceneMirror`] has `first_vertex`).
    pub fn new(
        scene: &CollisionScene,
        first_vertex: &[u32],
        filter: KindFilter,
        capsules: &ArmCapsules,
        settings: &DepthSettings,
    ) -> Self {
        let mut out = Self::default();
        let r = capsules.radius;
        let entries = scene.entries();
        let mut touching = Vec::with_capacity(entries.len());
        for (i, seg) in capsules.links.iter().enumerate() {
            // The CPU backend's link culling, with the same bound: obstacles that may touch it.
            touching.clear();
            let (bound, _) =
                link_lower_bound(entries, filter, *seg, r, 0, |slot| touching.push(slot));
            out.link_clearance[i] = bound.max(0.0);
            let length = (seg.end - seg.start).length();
            if !(length > 1e-6 && r > 0.0) || touching.is_empty() {
                continue;
            }
            for view in LinkView::for_link(*seg, r, settings).into_iter().flatten() {
                out.views_checked += 1;
                let planes = view.culling_planes(r);
                let first = out.draws.len();
                for &slot in &touching {
                    let e = &entries[slot];
                    let bvh = &e.geometry.bvh;
                    if planes
                        .iter()
                        .any(|(n, d)| e.world_aabb.outside_plane(*n, *d))
                    {
                        out.triangles_culled += bvh.len() as u64;
                        continue;
                    }
                    let t = e.obstacle.translation;
                    let local = planes.map(|(n, d)| (e.rotation.transpose() * n, d + n.dot(t)));
                    let Some(&base) = first_vertex.get(slot) else {
                        continue;
                    };
                    let drawn = cluster_ranges(bvh, &local, base, first, &mut out.draws);
                    out.triangles_drawn += drawn;
                    out.triangles_culled += bvh.len() as u64 - drawn;
                }
                if out.draws.len() > first {
                    out.views.push(CulledView {
                        view: PostureView {
                            link: i as u8,
                            length,
                            camera: LinkCamera::from_view(&view),
                        },
                        draws: first..out.draws.len(),
                    });
                }
            }
        }
        out
    }
}

/// Appends the vertex ranges of the BVH clusters not outside any of `planes` (local frame),
/// merging neighbours (from `out[first..]`, the same view's); returns their triangle count.
fn cluster_ranges(
    bvh: &TriangleBvh,
    planes: &[(Vec3, f32); 10],
    base: u32,
    first: usize,
    out: &mut Vec<[u32; 2]>,
) -> u64 {
    if bvh.is_empty() {
        return 0;
    }
    let mut drawn = 0;
    let mut stack = [0u32; 64];
    let mut top = 1;
    while top > 0 {
        top -= 1;
        let node = &bvh.nodes[stack[top] as usize];
        if planes
            .iter()
            .any(|(n, d)| node.bounds.outside_plane(*n, *d))
        {
            continue;
        }
        if node.is_leaf() || node.count <= CLUSTER_TRIANGLES {
            drawn += node.count as u64;
            let (start, count) = (base + 3 * node.start, 3 * node.count);
            match out[first..].last_mut() {
                Some(last) if last[0] + last[1] == start => last[1] += count,
                _ => out.push([start, count]),
            }
        } else {
            // Left last, so it is visited first and ranges come out in ascending order.
            stack[top] = node.left + 1;
            stack[top + 1] = node.left;
            top += 2;
        }
    }
    drawn
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collision::LinkSegment;

    #[test]
    fn gpu_pixels_are_the_cpu_rasterizers_pixels() {
        let settings = DepthSettings::default().with_resolution(32);
        let seg = LinkSegment {
            start: Vec3::new(0.1, 0.2, 0.3),
            end: Vec3::new(0.3, 0.1, 0.0),
        };
        let view = LinkView::looking(seg.start, seg.end, 0.05, &settings).unwrap();
        let cam = LinkCamera::from_view(&view);
        let t = view.tan_half_fov();
        for p in [
            seg.start.lerp(seg.end, 0.5) + view.up * 0.02 + view.right * 0.01,
            seg.end - view.up * 0.03,
        ] {
            let q = view.to_view(p);
            // CPU: centre + (x/z)·scale with scale = n/2 / tan.
            let (i, j) = (16.0 + q.x / q.z * 16.0 / t, 16.0 + q.y / q.z * 16.0 / t);
            let c = cam.clip_from_world() * p.extend(1.0);
            let ndc = c.truncate() / c.w;
            let (col, row) = ((ndc.x + 1.0) * 16.0, (1.0 - ndc.y) * 16.0);
            assert!(
                (col - i).abs() < 1e-3 && (row - j).abs() < 1e-3,
                "{col},{row} vs {i},{j}"
            );
            assert!((cam.view_depth(ndc.z) - q.z).abs() < 1e-4);
        }
    }

    #[test]
    fn every_link_gets_a_forward_and_a_reverse_view_by_default() {
        let seg = |a: Vec3, b: Vec3| LinkSegment { start: a, end: b };
        let capsules = ArmCapsules {
            links: [
                seg(Vec3::ZERO, Vec3::NEG_Y * 0.3),
                seg(Vec3::NEG_Y * 0.3, Vec3::NEG_Y * 0.55),
                seg(Vec3::NEG_Y * 0.55, Vec3::NEG_Y * 0.55),
            ],
            radius: 0.04,
        };
        let views = posture_views(&capsules, &DepthSettings::default());
        // The zero-length hand has none, as on the CPU.
        assert_eq!(
            views.iter().map(|v| v.link).collect::<Vec<_>>(),
            [0, 0, 1, 1]
        );
        assert_eq!(posture_views(&capsules, &DepthSettings::paper()).len(), 2);
    }

    #[test]
    fn culling_draws_only_what_may_touch_the_link_and_skips_links_proved_clear() {
        use crate::collision::{Obstacle, ObstacleKind};
        let ball = |name: &str, kind, at: Vec3| {
            Obstacle::sphere(0.05)
                .with_name(name)
                .with_kind(kind)
                .with_translation(at)
        };
        // A body ball beside the upper arm, an environment ball far from everything.
        let scene = CollisionScene::from_obstacles([
            ball("near", ObstacleKind::Body, Vec3::new(0.0, 0.07, -0.15)),
            ball("far", ObstacleKind::Environment, Vec3::new(2.0, 0.0, 0.0)),
        ]);
        let mirror = SceneMirror::from_scene(&scene);
        assert_eq!(mirror.triangle_count(), scene.triangle_count());
        let seg = |a: f32, b: f32| LinkSegment {
            start: Vec3::new(0.0, 0.0, a),
            end: Vec3::new(0.0, 0.0, b),
        };
        let capsules = ArmCapsules {
            links: [seg(0.0, -0.3), seg(-0.3, -0.55), seg(-0.55, -0.7)],
            radius: 0.04,
        };
        let settings = DepthSettings::default();
        let all = CulledPosture::new(
            &scene,
            &mirror.first_vertex,
            KindFilter::All,
            &capsules,
            &settings,
        );
        // Only the upper arm's two views remain; they draw part of the near ball only.
        assert_eq!(
            all.views.iter().map(|v| v.view.link).collect::<Vec<_>>(),
            [0, 0]
        );
        assert_eq!(all.views_checked, 2);
        let near_end = mirror.first_vertex[1];
        for v in &all.views {
            let draws = &all.draws[v.draws.clone()];
            assert!(
                draws.windows(2).all(|w| w[0][0] + w[0][1] < w[1][0]),
                "{draws:?}"
            );
            assert!(draws.iter().all(|[first, count]| first + count <= near_end));
        }
        let drawn: u64 = all.triangles_drawn;
        assert!(drawn > 0 && drawn < 2 * 1280, "{drawn}");
        assert_eq!(all.link_clearance[0], 0.0);
        assert!(all.link_clearance[1] > 0.0 && all.link_clearance[2] > 0.0);
        // Without body obstacles nothing is left to draw.
        let env = CulledPosture::new(
            &scene,
            &mirror.first_vertex,
            KindFilter::EnvironmentOnly,
            &capsules,
            &settings,
        );
        assert!(env.views.is_empty() && env.views_checked == 0);
        assert!(env.link_clearance.iter().all(|c| *c > 1.0));
    }
}
