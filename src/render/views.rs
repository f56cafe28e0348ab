//! The per-link depth views of the CPU depth backend (paper §3.2.3), turned into GPU matrices,
//! and the obstacle scene flattened into GPU-ready triangles.
//!
//! The cameras themselves are the CPU backend's ([`LinkView::for_link`]: on the link axis,
//! set back from the proximal joint by the clamped setback, looking at the distal joint, plus
//! the reverse view when enabled), and the link maps are its [`LinkDepthMap`]s, so the two
//! backends check exactly the same thing; only the rasteriser differs.
//!
//! Pixel conventions: the CPU rasterizer puts pixel `(i, j)` at image
//! `x = ((i + 0.5)/n · 2 − 1)·tan(fov/2)` along `right` and `y` likewise along `up`. The GPU's
//! framebuffer rows grow downwards in NDC `y`, so the view matrix maps `up` to view `−y`;
//! GPU pixel `(col, row)` is then CPU pixel `(i, j)` and the link maps index the same way.

use bevy::math::{Mat4, Vec3, Vec4};

use crate::collision::{ArmCapsules, CollisionScene, DepthSettings, LinkView};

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
/// CPU depth backend draws, [`CollisionScene::render_mesh`]) in one vertex and index list, each
/// vertex tagged with its obstacle's slot, plus one world transform per slot. A move only
/// rewrites [`SceneMirror::transforms`]; the geometry is rebuilt only when the set of
/// obstacles or their shapes change.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneMirror {
    /// Local positions.
    pub positions: Vec<Vec3>,
    /// The obstacle slot of each vertex (index into `transforms`).
    pub slots: Vec<u32>,
    /// Triangle list indices.
    pub indices: Vec<u32>,
    /// World-from-local per obstacle slot.
    pub transforms: Vec<Mat4>,
}

impl SceneMirror {
    /// Flattens `scene` (every obstacle kind, as the CPU backend's default filter).
    pub fn from_scene(scene: &CollisionScene) -> Self {
        let mut mirror = Self::default();
        for (id, obstacle) in scene.iter() {
            let Some(mesh) = scene.render_mesh(id) else {
                continue;
            };
            mirror.push(
                mesh.vertices(),
                mesh.triangles(),
                obstacle_transform(obstacle),
            );
        }
        mirror
    }

    /// Adds one obstacle's local triangles with its world transform.
    pub fn push(&mut self, vertices: &[Vec3], triangles: &[[u32; 3]], transform: Mat4) {
        let slot = self.transforms.len() as u32;
        let base = self.positions.len() as u32;
        self.positions.extend_from_slice(vertices);
        self.slots.extend(std::iter::repeat_n(slot, vertices.len()));
        self.indices
            .extend(triangles.iter().flatten().map(|i| i + base));
        self.transforms.push(transform);
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }

    /// The world-from-local transforms of `scene`'s obstacles in mirror slot order.
    pub fn transforms_of(scene: &CollisionScene) -> Vec<Mat4> {
        scene
            .iter()
            .filter(|(id, _)| scene.render_mesh(*id).is_some())
            .map(|(_, o)| obstacle_transform(o))
            .collect()
    }
}

fn obstacle_transform(o: &crate::collision::Obstacle) -> Mat4 {
    Mat4::from_rotation_translation(o.rotation, o.translation)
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
}
