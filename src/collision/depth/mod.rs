//! The paper's per-link depth-map collision check (§3.2.3), in software.
//!
//! For each link a perspective camera sits on the link's axis at the proximal joint, looking
//! at the distal joint, *inside* the capsule. Every ray from it leaves the capsule exactly once
//! (the capsule is convex), so the link's own depth map — per pixel, the depth of the capsule's
//! interior surface — depends only on the link's length, the radius and the settings, and is
//! computed once and cached ([`LinkDepthMap`]). An obstacle fragment nearer than that surface
//! in some pixel lies inside the capsule: a collision.
//!
//! Obstacles are drawn by a software rasterizer (near-plane clipping, edge functions,
//! perspective-correct `1/z`) after culling through each
//! mesh's BVH against the view's planes (frustum, and the capsule's square prism around the
//! axis). Since the test is "some fragment is nearer than the link map", fragments are compared
//! as they are drawn and the check stops at the first hit: no buffer is cleared or read back.
//! [`DepthBackend::obstacle_depth_map`] renders the classic z-buffer for inspection and tests.
//!
//! ## The blind zone and its fix
//! A camera at the joint with a 45° field of view cannot see the capsule's back cap nor the
//! part of the cylinder within `r / tan(22.5°) ≈ 2.4 r` of the joint (the paper's zones Z1,
//! Z2: 26 % of the shared arm's upper arm volume, 38 % of its hand's). Two settings fix it:
//! [`DepthSettings::camera_setback`] moves the camera back along the axis (clamped to the
//! radius, so the camera stays inside the capsule and a single far map with a standard
//! z-buffer stays valid — what the GPU backend copies), and [`DepthSettings::reverse_view`]
//! adds a second camera at the distal joint looking back, whose far region covers the first
//! camera's blind zone and vice versa. [`blind_zone_fraction`] measures what stays unchecked.
//! The default uses both: 0.04 m setback and the reverse view, which leaves no measurable
//! part of the shared arm's links unchecked (setback alone still leaves 15–22 %, the reverse
//! view alone 0.45 % of the hand). Over 100,000 random postures per scene the fixed set-up at
//! 100×100 misses no contact deeper than 2 mm, the paper's misses contacts up to 19 mm deep
//! (`examples/collision_report.rs`). The two views meet only where a link is long for its
//! thickness: each sees the whole cross-section from `r / tan(fov / 2) − setback` along the
//! axis on, so a short, thick link (a hand 0.16 m long at a 7 cm radius, say, as another
//! scene file's arm may have) kept a band in its middle unseen at 45°. With the reverse view
//! on, such a link is seen through a field of view as much wider as it needs
//! ([`DepthSettings::effective_fov`]); the shared scenes' arm keeps 45°.
//!
//! Drawing is also scissored: each triangle is clipped to the capsule's square prism before it
//! is projected, and each row's span to the pixels where a fragment at that row's depths can
//! lie inside the capsule, so a big desk triangle beside the arm costs a few pixels, not the
//! whole image.

mod raster;
mod view;

use std::collections::HashMap;
use std::sync::{Arc, LazyLock, Mutex};

use bevy::math::{DVec3, Mat3, Vec3};
use bevy::reflect::Reflect;

pub use view::{FAR_MARGIN, LinkDepthMap, LinkView, NEAR_OFFSET, capsule_exit_depth};

use super::exact::link_lower_bound;
use super::{
    Aabb, ArmCapsules, ArmLink, CheckStats, CollisionBackend, CollisionScene, CollisionVerdict,
    ImmediateVerdicts, KindFilter, ObstacleShape,
};
use crate::random::SplitMix64;
use raster::{Projection, Scissor, draw_triangle};

/// Settings shared by the CPU and GPU depth backends.
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
pub struct DepthSettings {
    /// Depth map width and height in pixels (square).
    pub resolution: u32,
    /// Full field of view of each link camera, radians.
    pub fov: f32,
    /// Blind-zone fix: how far (m) the camera is moved back along the link axis behind the
    /// proximal joint, with the near plane following; 0 gives the paper's original set-up.
    /// Clamped to the capsule radius so the camera stays inside the capsule.
    pub camera_setback: f32,
    /// Blind-zone fix: also look back from the distal joint towards the proximal one (a
    /// second view per link, same set-up mirrored), which sees the first view's blind zone.
    pub reverse_view: bool,
}

impl Default for DepthSettings {
    /// 100×100 pixels and 45° as in the paper, with the blind-zone fix on.
    fn default() -> Self {
        Self {
            resolution: 100,
            fov: 45f32.to_radians(),
            camera_setback: 0.04,
            reverse_view: true,
        }
    }
}

impl DepthSettings {
    /// The paper's original set-up: one camera per link at the proximal joint, no fix.
    pub fn paper() -> Self {
        Self {
            camera_setback: 0.0,
            reverse_view: false,
            ..Self::default()
        }
    }

    /// Builder: the resolution.
    pub fn with_resolution(mut self, resolution: u32) -> Self {
        self.resolution = resolution;
        self
    }

    /// The setback actually used for a capsule of `radius`: never outside the capsule.
    pub fn effective_setback(&self, radius: f32) -> f32 {
        self.camera_setback.clamp(0.0, radius.max(0.0))
    }

    /// The field of view a link of `length` and `radius` is seen with: [`DepthSettings::fov`],
    /// or, with the reverse view on, as much wider as that link needs for its two views to
    /// leave none of it unseen.
    ///
    /// A view sees the capsule's whole cross-section from `radius / tan(fov / 2) − setback`
    /// along the axis on, so the two views leave a band in the middle unseen where that is
    /// more than half the link: at 45° a hand 0.16 m long and 6 cm thick (7 cm at a 1 cm
    /// safety margin) kept 5 % of its volume unchecked, and the CPU depth backend passed a
    /// posture 5 mm deep in a box. The paper's set-up has no reverse view and is left as the
    /// paper had it. The length is taken in the link maps' 0.1 mm steps, so that a link's map
    /// and its views agree on the angle to the bit.
    pub fn effective_fov(&self, length: f32, radius: f32) -> f32 {
        if !self.reverse_view || radius.is_nan() || radius <= 0.0 {
            return self.fov;
        }
        let length = map_key(length, radius).0 as f32 * 1e-4;
        let setback = self.effective_setback(radius);
        let needed = 2.0 * (COVER_SLACK * 2.0 * radius / (length + 2.0 * setback)).atan();
        // Also where `needed` is NaN: the set angle.
        if needed > self.fov { needed } else { self.fov }
    }

    /// Views drawn per link.
    pub fn views_per_link(&self) -> u32 {
        1 + self.reverse_view as u32
    }
}

/// The fraction of a capsule's volume that no view of a link checks: points outside every
/// view's frustum or nearer than its near plane. Estimated from `samples` seeded uniform points
/// of the capsule.
pub fn blind_zone_fraction(
    length: f32,
    radius: f32,
    settings: &DepthSettings,
    samples: u32,
) -> f32 {
    let seg = super::LinkSegment {
        start: Vec3::ZERO,
        end: Vec3::new(0.0, 0.0, length),
    };
    let views = LinkView::for_link(seg, radius, settings);
    let mut rng = SplitMix64::new(0x5EED_B11D);
    let (mut inside, mut blind) = (0u32, 0u32);
    while inside < samples {
        let p = Vec3::new(
            rng.range(-radius as f64, radius as f64) as f32,
            rng.range(-radius as f64, radius as f64) as f32,
            rng.range(-radius as f64, (length + radius) as f64) as f32,
        );
        let axial = p.z.clamp(0.0, length);
        if (p - Vec3::new(0.0, 0.0, axial)).length() > radius {
            continue;
        }
        inside += 1;
        let seen = views.iter().flatten().any(|v| {
            let q = v.to_view(p);
            let t = v.tan_half_fov();
            q.z >= v.near && q.x.abs() <= q.z * t && q.y.abs() <= q.z * t
        });
        if !seen {
            blind += 1;
        }
    }
    blind as f32 / samples.max(1) as f32
}

/// How much wider than the two views' bare meeting point [`DepthSettings::effective_fov`]
/// makes them meet, for rounding: at 1 % the shared scenes' arm (its hand 0.19 m long, 5.5 cm
/// thick at the margin) keeps the set 45°.
const COVER_SLACK: f32 = 1.01;

/// Key of a cached link map: the link length in 0.1 mm steps and the radius's bits. Lengths
/// computed from posed joints wobble in the last float bits; 0.1 mm buckets absorb that.
type MapKey = (u32, u32);

fn map_key(length: f32, radius: f32) -> MapKey {
    ((length * 1e4).round() as u32, radius.to_bits())
}

/// Most link maps the process-wide cache holds; when full it starts over (maps in use stay
/// alive through their `Arc`s). 256 maps of 100×100 are 10 MB.
const SHARED_MAPS_MAX: usize = 256;

/// A shared map's key: the backend key and every setting the map depends on.
type SharedMapKey = (MapKey, u32, u32, u32);

/// Link maps shared by every depth backend of the process.
static SHARED_MAPS: LazyLock<Mutex<HashMap<SharedMapKey, Arc<LinkDepthMap>>>> =
    LazyLock::new(Default::default);

/// The link map for `key` under `settings` from the process-wide cache, computed (outside the
/// lock) when missing. A poisoned lock is taken over: the cache only ever holds finished maps.
fn shared_link_map(key: MapKey, settings: &DepthSettings) -> Arc<LinkDepthMap> {
    let radius = f32::from_bits(key.1);
    let setback = settings.effective_setback(radius);
    let length = key.0 as f32 * 1e-4;
    let fov = settings.effective_fov(length, radius);
    let shared_key = (key, settings.resolution, fov.to_bits(), setback.to_bits());
    let lock = || SHARED_MAPS.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(map) = lock().get(&shared_key) {
        return map.clone();
    }
    let map = Arc::new(LinkDepthMap::new(
        length,
        radius,
        settings.resolution,
        fov,
        setback,
    ));
    let mut maps = lock();
    if maps.len() >= SHARED_MAPS_MAX {
        maps.clear();
    }
    maps.entry(shared_key).or_insert(map).clone()
}

/// The paper's depth-map backend on the CPU.
#[derive(Clone, Debug)]
pub struct DepthBackend {
    scene: CollisionScene,
    settings: DepthSettings,
    filter: KindFilter,
    /// This backend's link maps: a handful per arm it checks (three links, a length bucket or
    /// two each), so a scan, without the hashing a map costs on every view.
    maps: Vec<(MapKey, Arc<LinkDepthMap>)>,
    /// Per link, the entry nearest it at the last check: measured first next time.
    nearest_hint: [usize; 3],
    verdicts: ImmediateVerdicts,
    stats: CheckStats,
}

impl DepthBackend {
    /// A backend checking against `scene` with `settings`.
    pub fn new(scene: CollisionScene, settings: DepthSettings) -> Self {
        Self {
            scene,
            settings,
            filter: KindFilter::All,
            maps: Vec::new(),
            nearest_hint: [0; 3],
            verdicts: ImmediateVerdicts::default(),
            stats: CheckStats::default(),
        }
    }

    /// Builder: which obstacle kinds to check against.
    pub fn with_filter(mut self, filter: KindFilter) -> Self {
        self.filter = filter;
        self
    }

    /// The settings in use.
    pub fn settings(&self) -> &DepthSettings {
        &self.settings
    }

    /// Changes the settings (dropping the cached link maps).
    pub fn set_settings(&mut self, settings: DepthSettings) {
        self.settings = settings;
        self.maps.clear();
    }

    /// The link's own depth map for a capsule of `length` and `radius`, computed on first use
    /// and cached (for the quantised length, see [`LinkDepthMap`]).
    ///
    /// The cache has two levels: this backend's own (no lock on the hot path), and one shared
    /// by every depth backend of the process (`shared_link_map`), so that a backend made for
    /// a new scene or a new character (or each benchmark run) does not recompute the maps of
    /// an arm already seen: a 100×100 map costs about as much as a whole planning query.
    pub fn link_depth_map(&mut self, length: f32, radius: f32) -> Arc<LinkDepthMap> {
        let key = map_key(length, radius);
        if let Some((_, map)) = self.maps.iter().find(|(k, _)| *k == key) {
            return map.clone();
        }
        let map = shared_link_map(key, &self.settings);
        self.maps.push((key, map.clone()));
        map
    }

    /// The depth verdict for one posture.
    ///
    /// Geometry culling first (the paper's future work): each link gets a conservative lower
    /// bound on its clearance from every obstacle: the exact distance from its axis to the
    /// obstacle's oriented bounding box (for a box obstacle, the box itself; for a sphere, the
    /// sphere), or the bounding-sphere gap when larger. A link with a positive bound cannot
    /// touch anything, so its views are not drawn at all, and the bound is reported as its
    /// clearance (a free verdict's `clearance` is the smallest link bound, zero for a link the
    /// depth maps had to clear) so that a planner can take long covered steps even near
    /// obstacles. In a scene of boxes, views are drawn only for links whose capsule touches a
    /// box; the depth maps stay the narrow phase for those and for links near meshes.
    pub fn check(&mut self, capsules: &ArmCapsules) -> CollisionVerdict {
        self.stats.checks += 1;
        let r = capsules.radius;
        let mut bounds = [f32::INFINITY; 3];
        // Per link, the obstacles (of the first 64; later ones always) that may touch it.
        let mut near = [0u64; 3];
        for (li, seg) in capsules.links.iter().enumerate() {
            let hint = self.nearest_hint[li];
            let (bound, nearest) =
                link_lower_bound(self.scene.entries(), self.filter, *seg, r, hint, |ei| {
                    if ei < 64 {
                        near[li] |= 1u64 << ei;
                    }
                });
            bounds[li] = bound;
            if let Some(i) = nearest {
                self.nearest_hint[li] = i;
            }
        }
        for (link, seg) in ArmLink::ALL.into_iter().zip(capsules.links) {
            let length = (seg.end - seg.start).length();
            if !(length > 1e-6 && r > 0.0) || bounds[link as usize] > 0.0 {
                continue;
            }
            let map = self.link_depth_map(length, r);
            for view in LinkView::for_link(seg, r, &self.settings)
                .into_iter()
                .flatten()
            {
                self.stats.links += 1;
                if self.view_collides(&view, r, &map, near[link as usize]) {
                    return CollisionVerdict {
                        colliding: true,
                        link: Some(link),
                        clearance: None,
                        link_clearance: None,
                    };
                }
            }
        }
        CollisionVerdict::free_with_link_clearance(bounds.map(|b| b.max(0.0)))
    }

    /// Draws the obstacles into one view, calling `fragment(pixel, 1/z)` per fragment until it
    /// returns `true`; `scissor` restricts drawing to where the capsule can be, and only the
    /// obstacles whose bit is set in `near` are drawn (bit `i` for entry `i < 64`; later
    /// entries always are).
    fn draw_view(
        &self,
        view: &LinkView,
        radius: f32,
        scissor: Option<Scissor>,
        near: u64,
        stats: &mut CheckStats,
        mut fragment: impl FnMut(usize, f32) -> bool,
    ) -> bool {
        let planes = view.culling_planes(radius);
        let proj = Projection::new(self.settings.resolution, view.tan_half_fov(), view.near);
        let basis_t = Mat3::from_cols(view.right, view.up, view.forward).transpose();
        let t = view.tan_half_fov();
        let (near_z, far_z, r, t64) = (
            f64::from(view.near),
            f64::from(view.far),
            f64::from(radius),
            f64::from(t),
        );
        for (ei, e) in self.scene.entries().iter().enumerate() {
            if !e.passes(self.filter) {
                continue;
            }
            let bvh = &e.geometry.bvh;
            if (ei < 64 && near & (1u64 << ei) == 0)
                || planes
                    .iter()
                    .any(|(n, d)| e.world_aabb.outside_plane(*n, *d))
            {
                stats.triangles_culled += bvh.len() as u64;
                continue;
            }
            // Planes and the view transform in the obstacle's local frame.
            let rot = e.rotation;
            let trans = e.obstacle.translation;
            // In `f64`, as the clipping is (`raster::clip`, for obstacles far larger than the
            // scene); the drawn triangles' vertices are stored in `f32`, and so are the tests
            // on the BVH's boxes, which get a slack of a few `f32` steps of the largest
            // coordinate involved so that rounding never culls what the view holds.
            let bounds = bvh.bounds();
            let extent = f64::from(bounds.reach())
                + f64::from(trans.abs().max_element())
                + f64::from(view.eye.abs().max_element());
            let slack = 1e-6 * extent;
            let local: [(Vec3, f32); 10] = planes.map(|(n, d)| {
                let nl = rot.transpose() * n;
                let dl = f64::from(d) + n.as_dvec3().dot(trans.as_dvec3());
                (nl, (dl + slack + 1e-6 * dl.abs()) as f32)
            });
            let m = (basis_t * rot).as_dmat3();
            let off = basis_t.as_dmat3() * (trans.as_dvec3() - view.eye.as_dvec3());
            // Seen from outside, a closed convex solid's front faces cover every pixel its
            // back faces do, nearer, and within the capsule's prism (where fragments are
            // tested; triangles are clipped to it) the front point on a pixel's ray is inside
            // wherever the back one is: the back faces change no fragment test and are
            // skipped. Boxes and spheres are tessellated outwards. The camera must be clear
            // of the drawn solid (its local box) by enough that every point of it in the view
            // lies beyond the near plane (a point at distance `d` within the frustum has depth
            // at least `d / √(1 + 2t²)`), or a front face could be clipped where the back face
            // behind it is not.
            let eye_local =
                (rot.transpose().as_dmat3() * (view.eye.as_dvec3() - trans.as_dvec3())).as_vec3();
            let clear = view.near * (1.0 + 2.0 * t * t).sqrt() + slack as f32;
            let cull_back = matches!(
                e.obstacle.shape,
                ObstacleShape::Box { .. } | ObstacleShape::Sphere { .. }
            ) && bounds.gap_squared(&Aabb::from_points([eye_local]))
                > clear * clear;
            let mut drawn = 0u64;
            let mut culled = 0u64;
            let mut pruned = 0u64;
            let mut pixels = 0u64;
            let hit = bvh.traverse(
                |b| !local.iter().any(|(n, d)| b.outside_plane(*n, *d)),
                |tris| {
                    for tri in tris {
                        if cull_back
                            && (tri[1] - tri[0])
                                .cross(tri[2] - tri[0])
                                .dot(eye_local - tri[0])
                                <= 0.0
                        {
                            culled += 1;
                            continue;
                        }
                        let v = tri.map(|p| m * p.as_dvec3() + off);
                        // Per-triangle rejects: every vertex beyond one view-space plane.
                        let all = |f: &dyn Fn(DVec3) -> bool| v.iter().all(|p| f(*p));
                        if all(&|p| p.z < near_z)
                            || all(&|p| p.z > far_z)
                            || all(&|p| p.x > r)
                            || all(&|p| p.x < -r)
                            || all(&|p| p.y > r)
                            || all(&|p| p.y < -r)
                            || all(&|p| p.x > p.z * t64)
                            || all(&|p| p.x < -p.z * t64)
                            || all(&|p| p.y > p.z * t64)
                            || all(&|p| p.y < -p.z * t64)
                        {
                            culled += 1;
                            continue;
                        }
                        drawn += 1;
                        if draw_triangle(&v, &proj, scissor, &mut pixels, &mut fragment) {
                            return true;
                        }
                    }
                    false
                },
                &mut pruned,
            );
            stats.triangles_drawn += drawn;
            stats.triangles_culled += culled + pruned;
            stats.pixels_compared += pixels;
            if hit {
                return true;
            }
        }
        false
    }

    /// Whether an obstacle is nearer than the link's interior surface in some pixel.
    fn view_collides(
        &mut self,
        view: &LinkView,
        radius: f32,
        map: &LinkDepthMap,
        near: u64,
    ) -> bool {
        let inv = map.inverse_depths();
        let scissor = Scissor {
            radius,
            far: view.far,
        };
        let mut stats = self.stats;
        // Fragment 1/z above the map's 1/z: nearer than the interior surface.
        let hit = self.draw_view(view, radius, Some(scissor), near, &mut stats, |pixel, w| {
            w > inv[pixel]
        });
        self.stats = stats;
        hit
    }

    /// The classic obstacle depth map of one view: per pixel the nearest obstacle's view depth
    /// (`f32::INFINITY` where none), drawn with a z-buffer after the same culling. For
    /// inspection, and to show that comparing while drawing gives the same verdict.
    pub fn obstacle_depth_map(&self, view: &LinkView, radius: f32) -> Vec<f32> {
        let n = self.settings.resolution as usize;
        let mut zbuf = vec![f32::INFINITY; n * n];
        let mut stats = CheckStats::default();
        self.draw_view(view, radius, None, u64::MAX, &mut stats, |pixel, w| {
            let z = 1.0 / w;
            if z < zbuf[pixel] {
                zbuf[pixel] = z;
            }
            false
        });
        zbuf
    }
}

impl CollisionBackend for DepthBackend {
    fn name(&self) -> &str {
        "depth"
    }

    crate::collision::immediate_backend_methods!();

    /// Exact geometry, as the link culling of [`DepthBackend::check`] already proves links
    /// free without drawing them: the depth maps are for what exact bounds cannot clear.
    fn exact_geometry_filter(&self) -> Option<KindFilter> {
        Some(self.filter)
    }
}
