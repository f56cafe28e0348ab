//! The pure geometry of the per-link depth views (paper §3.2.3), shared by the GPU passes and
//! their tests: where each link's camera sits, its projection, the link's own interior depth
//! map, and the obstacle scene flattened into triangles.
//!
//! Everything here is ECS-free and GPU-free so it can be unit tested and compared against the
//! CPU depth backend pixel for pixel.
//!
//! Conventions (the GPU's, so the link maps line up with the rendered depth): pixel `(x, y)` has
//! its centre at NDC `(2(x+0.5)/n − 1, 1 − 2(y+0.5)/n)` (row 0 at the top); the projection is
//! right-handed with depth in `[0, 1]` (standard, not reverse-Z) so that the stored depth maps
//! back to view distance with [`LinkCamera::view_depth`].

use bevy::math::{Mat4, Quat, Vec3, Vec4};

use crate::collision::{ArmCapsules, CollisionScene, DepthSettings, LinkSegment, ObstacleShape};

/// How far past the camera the near plane sits (m): "just past the camera" (the CPU depth
/// backend's `NEAR_OFFSET`).
pub const NEAR_OFFSET: f32 = 1e-3;

/// How far past the capsule's distal tip the far plane sits (m) (the CPU backend's
/// `FAR_MARGIN`).
pub const FAR_MARGIN: f32 = 1e-3;

/// One link's depth camera, set up exactly as the CPU depth backend's `LinkView`: on the link
/// axis, moved back from the proximal joint by the setback (clamped to the radius so the camera
/// stays inside the capsule), looking at the distal joint, with the image axes of
/// `forward.any_orthonormal_pair()`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkCamera {
    /// World to view. View `x` is the image's column direction and view `−y` its row
    /// direction, so GPU pixel `(col, row)` is the CPU rasterizer's pixel `(i, j)`; view `−z`
    /// is the viewing direction (right-handed clip conventions). The matrix may be a
    /// reflection, which is harmless as nothing is culled by winding.
    pub view_from_world: Mat4,
    /// View to clip (perspective, depth in `[0, 1]`).
    pub clip_from_view: Mat4,
    /// Near plane distance from the camera (m).
    pub near: f32,
    /// Far plane distance from the camera (m).
    pub far: f32,
    /// The link's length (proximal to distal joint).
    pub length: f32,
    /// The camera's distance behind the joint (the clamped setback).
    pub setback: f32,
}

impl LinkCamera {
    /// The camera at `from` looking at `to` for a capsule of `radius`; `None` for a
    /// zero-length link.
    pub fn looking(from: Vec3, to: Vec3, radius: f32, settings: &DepthSettings) -> Option<Self> {
        let axis = to - from;
        let length = axis.length();
        if !(length > 1e-6) || !axis.is_finite() {
            return None;
        }
        let forward = axis / length;
        let (right, up) = forward.any_orthonormal_pair();
        let setback = effective_setback(settings, radius);
        let eye = from - forward * setback;
        let down = -up;
        let back = -forward;
        let view_from_world = Mat4::from_cols(
            Vec4::new(right.x, down.x, back.x, 0.0),
            Vec4::new(right.y, down.y, back.y, 0.0),
            Vec4::new(right.z, down.z, back.z, 0.0),
            Vec4::new(-right.dot(eye), -down.dot(eye), -back.dot(eye), 1.0),
        );
        let near = NEAR_OFFSET;
        let far = setback + length + radius + FAR_MARGIN;
        let clip_from_view = Mat4::perspective_rh(settings.fov, 1.0, near, far);
        Some(Self {
            view_from_world,
            clip_from_view,
            near,
            far,
            length,
            setback,
        })
    }

    /// The camera of one link (proximal joint towards distal joint).
    pub fn new(link: &LinkSegment, radius: f32, settings: &DepthSettings) -> Option<Self> {
        Self::looking(link.start, link.end, radius, settings)
    }

    /// The views of a posture as `(link index, camera)`, links in
    /// [`crate::collision::ArmLink::ALL`] order; zero-length links have none.
    pub fn for_capsules(capsules: &ArmCapsules, settings: &DepthSettings) -> Vec<(usize, Self)> {
        let mut views = Vec::with_capacity(3);
        if !(capsules.radius > 0.0) {
            return views;
        }
        for (i, l) in capsules.links.iter().enumerate() {
            if let Some(cam) = Self::new(l, capsules.radius, settings) {
                views.push((i, cam));
            }
        }
        views
    }

    /// World to clip.
    pub fn clip_from_world(&self) -> Mat4 {
        self.clip_from_view * self.view_from_world
    }

    /// Distance along the view axis of a stored depth value (`0` = near, `1` = far).
    pub fn view_depth(&self, depth: f32) -> f32 {
        view_depth(self.near, self.far, depth)
    }
}

/// The setback used for a capsule of `radius`: never outside the capsule (as the CPU backend).
pub fn effective_setback(settings: &DepthSettings, radius: f32) -> f32 {
    settings.camera_setback.clamp(0.0, radius.max(0.0))
}

/// Distance along the view axis of a depth value of [`LinkCamera`]'s projection.
pub fn view_depth(near: f32, far: f32, depth: f32) -> f32 {
    near * far / (far - depth * (far - near))
}

/// A link's own depth map: per pixel, the view depth where the ray through the pixel centre
/// leaves the capsule (its interior surface seen from the camera inside it), row-major with
/// row `j` at image `y = ((j + 0.5) / n · 2 − 1) · tan(fov/2)` as in the CPU backend.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkDepthMap {
    /// Width and height in pixels.
    pub resolution: u32,
    /// Exit depth per pixel.
    pub depths: Vec<f32>,
}

impl LinkDepthMap {
    /// The map of a capsule of `length` and `radius`. It depends only on those and the
    /// settings, so it is computed once per arm model and reused for every posture.
    pub fn new(length: f32, radius: f32, settings: &DepthSettings) -> Self {
        let n = settings.resolution as usize;
        let s = effective_setback(settings, radius);
        let t = (settings.fov * 0.5).tan();
        let mut depths = Vec::with_capacity(n * n);
        for j in 0..n {
            for i in 0..n {
                let tx = ((i as f32 + 0.5) / n as f32 * 2.0 - 1.0) * t;
                let ty = ((j as f32 + 0.5) / n as f32 * 2.0 - 1.0) * t;
                depths.push(capsule_exit_depth(tx, ty, s, length, radius));
            }
        }
        Self {
            resolution: settings.resolution,
            depths,
        }
    }
}

/// Depth (view `z`) where the ray `λ·(tx, ty, 1)` from the origin leaves the capsule whose
/// axis runs along `z` from `s` to `s + length`: the largest exit of its cylinder and two balls
/// (the same formula as the CPU backend's).
pub fn capsule_exit_depth(tx: f32, ty: f32, s: f32, length: f32, radius: f32) -> f32 {
    let v = Vec3::new(tx, ty, 1.0);
    let rho = (tx * tx + ty * ty).sqrt();
    let mut exit: f32 = 0.0;
    let lateral = if rho > 0.0 {
        radius / rho
    } else {
        f32::INFINITY
    };
    let z = lateral.min(s + length);
    if z >= s {
        exit = exit.max(z);
    }
    for c in [s, s + length] {
        let c = Vec3::new(0.0, 0.0, c);
        let vv = v.length_squared();
        let vc = v.dot(c);
        let disc = vc * vc - vv * (c.length_squared() - radius * radius);
        if disc >= 0.0 {
            exit = exit.max((vc + disc.sqrt()) / vv);
        }
    }
    exit
}

/// Latitude bands of a tessellated sphere obstacle.
pub const SPHERE_STACKS: u32 = 12;
/// Longitude segments of a tessellated sphere obstacle.
pub const SPHERE_SLICES: u32 = 24;

/// One obstacle's triangles in its local frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LocalTriangles {
    /// Vertex positions.
    pub vertices: Vec<Vec3>,
    /// Vertex indices, three per triangle.
    pub indices: Vec<u32>,
}

impl LocalTriangles {
    /// The triangles of a shape: boxes as 12 triangles, spheres as a UV sphere whose faces
    /// circumscribe the true sphere (so tessellation never hides a penetration), meshes as
    /// they are.
    pub fn of_shape(shape: &ObstacleShape) -> Self {
        match shape {
            ObstacleShape::Box { half_extents } => box_triangles(*half_extents),
            ObstacleShape::Sphere { radius } => sphere_triangles(*radius),
            ObstacleShape::Mesh(mesh) => Self {
                vertices: mesh.vertices().to_vec(),
                indices: mesh.triangles().iter().flatten().copied().collect(),
            },
        }
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }
}

fn box_triangles(h: Vec3) -> LocalTriangles {
    let vertices = (0..8)
        .map(|i| {
            Vec3::new(
                if i & 1 == 0 { -h.x } else { h.x },
                if i & 2 == 0 { -h.y } else { h.y },
                if i & 4 == 0 { -h.z } else { h.z },
            )
        })
        .collect();
    #[rustfmt::skip]
    let indices = vec![
        0, 2, 1, 1, 2, 3, // -z
        4, 5, 6, 5, 7, 6, // +z
        0, 1, 4, 1, 5, 4, // -y
        2, 6, 3, 3, 6, 7, // +y
        0, 4, 2, 2, 4, 6, // -x
        1, 3, 5, 3, 7, 5, // +x
    ];
    LocalTriangles { vertices, indices }
}

fn sphere_triangles(radius: f32) -> LocalTriangles {
    // Scale so that the flat faces lie outside the sphere: a conservative tessellation.
    let scale = radius
        / ((std::f32::consts::PI / SPHERE_STACKS as f32).cos()
            * (std::f32::consts::PI / SPHERE_SLICES as f32).cos());
    let mut vertices = Vec::new();
    for i in 0..=SPHERE_STACKS {
        let phi = std::f32::consts::PI * i as f32 / SPHERE_STACKS as f32;
        for j in 0..SPHERE_SLICES {
            let theta = std::f32::consts::TAU * j as f32 / SPHERE_SLICES as f32;
            vertices.push(
                Vec3::new(phi.sin() * theta.cos(), phi.cos(), phi.sin() * theta.sin()) * scale,
            );
        }
    }
    let mut indices = Vec::new();
    let at = |i: u32, j: u32| i * SPHERE_SLICES + j % SPHERE_SLICES;
    for i in 0..SPHERE_STACKS {
        for j in 0..SPHERE_SLICES {
            let (a, b, c, d) = (at(i, j), at(i, j + 1), at(i + 1, j), at(i + 1, j + 1));
            if i != 0 {
                indices.extend([a, b, c]);
            }
            if i + 1 != SPHERE_STACKS {
                indices.extend([b, d, c]);
            }
        }
    }
    LocalTriangles { vertices, indices }
}

/// The obstacle scene flattened for the GPU: every obstacle's local triangles in one vertex and
/// index list (each vertex tagged with its obstacle's slot), plus one world transform per slot.
/// A move only rewrites [`SceneMirror::transforms`]; the geometry is rebuilt only when the set
/// of obstacles or their shapes change.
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
    /// Flattens `scene` (every obstacle kind).
    pub fn from_scene(scene: &CollisionScene) -> Self {
        let mut mirror = Self::default();
        for (_, obstacle) in scene.iter() {
            mirror.push(
                &LocalTriangles::of_shape(&obstacle.shape),
                obstacle.translation,
                obstacle.rotation,
            );
        }
        mirror
    }

    /// Adds one obstacle's triangles with its pose.
    pub fn push(&mut self, tris: &LocalTriangles, translation: Vec3, rotation: Quat) {
        let slot = self.transforms.len() as u32;
        let base = self.positions.len() as u32;
        self.positions.extend_from_slice(&tris.vertices);
        self.slots
            .extend(std::iter::repeat_n(slot, tris.vertices.len()));
        self.indices.extend(tris.indices.iter().map(|i| i + base));
        self.transforms
            .push(Mat4::from_rotation_translation(rotation, translation));
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }

    /// The world-from-local transforms of `scene`'s obstacles in mirror slot order.
    pub fn transforms_of(scene: &CollisionScene) -> Vec<Mat4> {
        scene
            .iter()
            .map(|(_, o)| Mat4::from_rotation_translation(o.rotation, o.translation))
            .collect()
    }
}

/// Rasterises `mirror` for one camera on the CPU with the GPU's conventions (pixel centres,
/// near/far clipping in clip space) and returns per-pixel depth in `[0, 1]` (1 = nothing).
/// A slow reference used by tests to pin down what the GPU pass must produce.
pub fn reference_depth(mirror: &SceneMirror, camera: &LinkCamera, resolution: u32) -> Vec<f32> {
    let n = resolution as usize;
    let mut depth = vec![1.0f32; n * n];
    let clip_from_world = camera.clip_from_world();
    let clip: Vec<Vec4> = mirror
        .positions
        .iter()
        .zip(&mirror.slots)
        .map(|(p, &s)| clip_from_world * mirror.transforms[s as usize] * p.extend(1.0))
        .collect();
    for tri in mirror.indices.chunks_exact(3) {
        let poly = clip_polygon(&[
            clip[tri[0] as usize],
            clip[tri[1] as usize],
            clip[tri[2] as usize],
        ]);
        if poly.len() < 3 {
            continue;
        }
        let screen: Vec<Vec3> = poly
            .iter()
            .map(|c| {
                let ndc = c.truncate() / c.w;
                Vec3::new(
                    (ndc.x + 1.0) * 0.5 * n as f32,
                    (1.0 - ndc.y) * 0.5 * n as f32,
                    ndc.z,
                )
            })
            .collect();
        for k in 1..screen.len() - 1 {
            raster_triangle(&mut depth, n, screen[0], screen[k], screen[k + 1]);
        }
    }
    depth
}

fn clip_polygon(tri: &[Vec4; 3]) -> Vec<Vec4> {
    // Clip against w > 0 side planes and 0 <= z <= w (wgpu's clip volume).
    let planes: [fn(Vec4) -> f32; 6] = [
        |c| c.w + c.x,
        |c| c.w - c.x,
        |c| c.w + c.y,
        |c| c.w - c.y,
        |c| c.z,
        |c| c.w - c.z,
    ];
    let mut poly = tri.to_vec();
    for plane in planes {
        let mut out = Vec::with_capacity(poly.len() + 2);
        for i in 0..poly.len() {
            let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
            let (da, db) = (plane(a), plane(b));
            if da >= 0.0 {
                out.push(a);
            }
            if (da >= 0.0) != (db >= 0.0) {
                out.push(a + (b - a) * (da / (da - db)));
            }
        }
        poly = out;
        if poly.len() < 3 {
            break;
        }
    }
    poly
}

fn raster_triangle(depth: &mut [f32], n: usize, a: Vec3, b: Vec3, c: Vec3) {
    let area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
    if area == 0.0 {
        return;
    }
    let min_x = a.x.min(b.x).min(c.x).floor().max(0.0) as usize;
    let max_x = (a.x.max(b.x).max(c.x).ceil() as usize).min(n);
    let min_y = a.y.min(b.y).min(c.y).floor().max(0.0) as usize;
    let max_y = (a.y.max(b.y).max(c.y).ceil() as usize).min(n);
    for y in min_y..max_y {
        for x in min_x..max_x {
            let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
            let w0 = (c.x - b.x) * (py - b.y) - (c.y - b.y) * (px - b.x);
            let w1 = (a.x - c.x) * (py - c.y) - (a.y - c.y) * (px - c.x);
            let w2 = (b.x - a.x) * (py - a.y) - (b.y - a.y) * (px - a.x);
            let inside = if area > 0.0 {
                w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0
            } else {
                w0 <= 0.0 && w1 <= 0.0 && w2 <= 0.0
            };
            if inside {
                // Screen-space z is affine in screen space after the perspective divide.
                let z = (w0 * a.z + w1 * b.z + w2 * c.z) / area;
                let cell = &mut depth[y * n + x];
                if z < *cell {
                    *cell = z;
                }
            }
        }
    }
}

/// Number of pixels where an obstacle depth (from [`reference_depth`] or the GPU) is nearer
/// than the link's interior surface: the paper's comparison `A ≥ E`.
pub fn colliding_pixels(depth: &[f32], camera: &LinkCamera, map: &LinkDepthMap) -> u32 {
    depth
        .iter()
        .zip(&map.depths)
        .filter(|(d, exit)| **d < 1.0 && camera.view_depth(**d) < **exit)
        .count() as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> DepthSettings {
        DepthSettings {
            resolution: 32,
            fov: 45f32.to_radians(),
            camera_setback: 0.1,
        }
    }

    #[test]
    fn camera_looks_from_behind_the_proximal_joint_towards_the_distal_joint() {
        let link = LinkSegment {
            start: Vec3::new(0.0, 1.0, 0.0),
            end: Vec3::new(0.0, 1.0, -0.3),
        };
        let cam = LinkCamera::new(&link, 0.05, &settings()).unwrap();
        // Setback clamped to the radius.
        assert!((cam.setback - 0.05).abs() < 1e-6);
        let distal = cam.view_from_world.transform_point3(link.end);
        assert!(distal.truncate().length() < 1e-5);
        assert!((distal.z + 0.35).abs() < 1e-5, "{distal}");
        assert!((cam.near - NEAR_OFFSET).abs() < 1e-9);
        assert!((cam.far - (0.05 + 0.3 + 0.05 + FAR_MARGIN)).abs() < 1e-6);
        // Depth round trip: the distal joint's stored depth maps back to its distance.
        let c = cam.clip_from_world() * link.end.extend(1.0);
        assert!((cam.view_depth(c.z / c.w) - 0.35).abs() < 1e-4);
    }

    #[test]
    fn gpu_pixel_rows_match_the_cpu_image_rows() {
        // A point along the camera's `up` lands in a row below the centre on the CPU
        // (row j grows with y); the GPU row must be the same.
        let link = LinkSegment {
            start: Vec3::ZERO,
            end: Vec3::new(0.2, 0.1, -0.3),
        };
        let s = settings();
        let cam = LinkCamera::new(&link, 0.05, &s).unwrap();
        let forward = (link.end - link.start).normalize();
        let (right, up) = forward.any_orthonormal_pair();
        let p = link.start + forward * 0.2 + up * 0.03 + right * 0.01;
        let c = cam.clip_from_world() * p.extend(1.0);
        let ndc = c.truncate() / c.w;
        let (col, row) = ((ndc.x + 1.0) * 16.0, (1.0 - ndc.y) * 16.0);
        let q = p - (link.start - forward * cam.setback);
        let z = q.dot(forward);
        let t = (s.fov * 0.5).tan();
        let (ci, cj) = (
            16.0 + q.dot(right) / z * 16.0 / t,
            16.0 + q.dot(up) / z * 16.0 / t,
        );
        assert!(
            (col - ci).abs() < 1e-3 && (row - cj).abs() < 1e-3,
            "{col},{row} vs {ci},{cj}"
        );
    }

    #[test]
    fn link_map_centre_pixel_reaches_the_distal_cap() {
        let s = DepthSettings {
            camera_setback: 0.0,
            ..settings()
        };
        let map = LinkDepthMap::new(0.3, 0.05, &s);
        let centre = map.depths[(16 * 32 + 16) as usize];
        assert!((centre - 0.35).abs() < 2e-3, "{centre}");
    }

    #[test]
    fn box_in_front_of_camera_collides_and_far_box_does_not() {
        let s = settings();
        let link = LinkSegment {
            start: Vec3::ZERO,
            end: Vec3::new(0.3, 0.0, 0.0),
        };
        let cam = LinkCamera::new(&link, 0.05, &s).unwrap();
        let map = LinkDepthMap::new(0.3, 0.05, &s);
        let cube = LocalTriangles::of_shape(&ObstacleShape::Box {
            half_extents: Vec3::splat(0.02),
        });
        let mut inside = SceneMirror::default();
        inside.push(&cube, Vec3::new(0.15, 0.0, 0.0), Quat::IDENTITY);
        assert!(colliding_pixels(&reference_depth(&inside, &cam, 32), &cam, &map) > 0);
        let mut outside = SceneMirror::default();
        outside.push(&cube, Vec3::new(0.15, 0.2, 0.0), Quat::IDENTITY);
        assert_eq!(
            colliding_pixels(&reference_depth(&outside, &cam, 32), &cam, &map),
            0
        );
    }

    #[test]
    fn sphere_tessellation_circumscribes_the_sphere() {
        let tris = sphere_triangles(1.0);
        for t in tris.indices.chunks_exact(3) {
            let [a, b, c] = [0, 1, 2].map(|k| tris.vertices[t[k] as usize]);
            let centroid = (a + b + c) / 3.0;
            let normal = (b - a).cross(c - a).normalize();
            // Distance from the centre to the face plane is at least the radius (minus rounding).
            assert!(
                normal.dot(centroid).abs() >= 0.999,
                "{}",
                normal.dot(centroid)
            );
        }
    }
}
