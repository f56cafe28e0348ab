//! Per-link camera set-up and the link's own depth map: the parts a GPU backend reuses to
//! place its cameras and to upload the reference maps.

use bevy::math::Vec3;

use super::DepthSettings;
use crate::collision::LinkSegment;

/// How far past the camera the near plane sits (m): "just past the camera".
pub const NEAR_OFFSET: f32 = 1e-3;

/// How far past the capsule's distal tip the far plane sits (m).
pub const FAR_MARGIN: f32 = 1e-3;

/// One perspective camera looking down a link from inside its capsule.
///
/// View space: `x` along [`LinkView::right`], `y` along [`LinkView::up`], `z` (the depth)
/// along [`LinkView::forward`], from [`LinkView::eye`]. The capsule's axis is the view's `z`
/// axis, so the link's depth map depends only on the link's length, the radius and the
/// settings, never on where the link is or how the camera is rolled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkView {
    /// Camera position: the proximal joint (or the distal one for the reverse view), moved
    /// back along the axis by the setback.
    pub eye: Vec3,
    /// Viewing direction (unit).
    pub forward: Vec3,
    /// Image `x` direction (unit).
    pub right: Vec3,
    /// Image `y` direction (unit).
    pub up: Vec3,
    /// Near plane depth.
    pub near: f32,
    /// Far plane depth.
    pub far: f32,
    /// Full field of view (radians), the same horizontally and vertically.
    pub fov: f32,
    /// The camera's distance behind the joint it sits at (the clamped setback).
    pub setback: f32,
}

impl LinkView {
    /// The camera for one link: at `from`, looking at `to`; `None` for a zero-length link.
    pub fn looking(
        from: Vec3,
        to: Vec3,
        radius: f32,
        settings: &DepthSettings,
    ) -> Option<LinkView> {
        let axis = to - from;
        let length = axis.length();
        if length.is_nan() || length <= 1e-6 || !axis.is_finite() {
            return None;
        }
        let forward = axis / length;
        let (right, up) = forward.any_orthonormal_pair();
        let setback = settings.effective_setback(radius);
        Some(LinkView {
            eye: from - forward * setback,
            forward,
            right,
            up,
            near: NEAR_OFFSET,
            far: setback + length + radius + FAR_MARGIN,
            fov: settings.effective_fov(length, radius),
            setback,
        })
    }

    /// The views that check one link: from the proximal joint towards the distal one, and,
    /// with [`DepthSettings::reverse_view`], back from the distal joint.
    pub fn for_link(
        segment: LinkSegment,
        radius: f32,
        settings: &DepthSettings,
    ) -> [Option<LinkView>; 2] {
        let forward = Self::looking(segment.start, segment.end, radius, settings);
        let reverse = if settings.reverse_view {
            Self::looking(segment.end, segment.start, radius, settings)
        } else {
            None
        };
        [forward, reverse]
    }

    /// A world point in view space.
    pub fn to_view(&self, p: Vec3) -> Vec3 {
        let d = p - self.eye;
        Vec3::new(d.dot(self.right), d.dot(self.up), d.dot(self.forward))
    }

    /// `tan(fov / 2)`: the half-width of the image at depth 1.
    pub fn tan_half_fov(&self) -> f32 {
        (self.fov * 0.5).tan()
    }

    /// The planes bounding what this view can find inside the capsule, as `(n, d)` with
    /// `n·p + d ≥ 0` inside, in world space: near, far, the four frustum sides and the four
    /// sides of the capsule's square prism around the axis (`|x|, |y| ≤ radius`).
    pub fn culling_planes(&self, radius: f32) -> [(Vec3, f32); 10] {
        let t = self.tan_half_fov();
        let plane = |n: Vec3, d_view: f32| {
            // A view-space plane n·v + d ≥ 0 with v = B^T (p − eye).
            let nw = self.right * n.x + self.up * n.y + self.forward * n.z;
            (nw, d_view - nw.dot(self.eye))
        };
        [
            plane(Vec3::new(0.0, 0.0, 1.0), -self.near),
            plane(Vec3::new(0.0, 0.0, -1.0), self.far),
            plane(Vec3::new(-1.0, 0.0, 0.0), radius),
            plane(Vec3::new(1.0, 0.0, 0.0), radius),
            plane(Vec3::new(0.0, -1.0, 0.0), radius),
            plane(Vec3::new(0.0, 1.0, 0.0), radius),
            plane(Vec3::new(-1.0, 0.0, t), 0.0),
            plane(Vec3::new(1.0, 0.0, t), 0.0),
            plane(Vec3::new(0.0, -1.0, t), 0.0),
            plane(Vec3::new(0.0, 1.0, t), 0.0),
        ]
    }
}

/// A link's own depth map: per pixel, the view depth at which the ray through the pixel
/// centre leaves the capsule (its interior surface seen from the camera inside it).
#[derive(Clone, Debug, PartialEq)]
pub struct LinkDepthMap {
    resolution: u32,
    depth: Vec<f32>,
    inv_depth: Vec<f32>,
}

impl LinkDepthMap {
    /// The map of a capsule of `length` and `radius` seen by a camera `setback` behind one
    /// end on its axis (the setback is clamped to the radius so the camera stays inside).
    pub fn new(length: f32, radius: f32, resolution: u32, fov: f32, setback: f32) -> Self {
        let n = resolution as usize;
        let s = setback.clamp(0.0, radius);
        let t = (fov * 0.5).tan();
        let mut depth = Vec::with_capacity(n * n);
        for j in 0..n {
            for i in 0..n {
                let tx = ((i as f32 + 0.5) / n as f32 * 2.0 - 1.0) * t;
                let ty = ((j as f32 + 0.5) / n as f32 * 2.0 - 1.0) * t;
                depth.push(capsule_exit_depth(tx, ty, s, length, radius));
            }
        }
        let inv_depth = depth.iter().map(|z| 1.0 / z).collect();
        Self {
            resolution,
            depth,
            inv_depth,
        }
    }

    /// Width and height in pixels.
    pub fn resolution(&self) -> u32 {
        self.resolution
    }

    /// View depths, row-major (row `j` is image `y`), `resolution²` values.
    pub fn depths(&self) -> &[f32] {
        &self.depth
    }

    /// `1 / depth` per pixel: what the rasterizer compares against (it interpolates `1/z`).
    pub fn inverse_depths(&self) -> &[f32] {
        &self.inv_depth
    }

    /// The depth at pixel `(i, j)`.
    pub fn depth(&self, i: u32, j: u32) -> f32 {
        self.depth[(j * self.resolution + i) as usize]
    }
}

/// Depth (view `z`) where the ray `λ·(tx, ty, 1)` from the origin leaves the capsule whose
/// axis runs along `z` from `s` to `s + length`. The capsule is the union of a finite cylinder
/// and two balls, and the exit of a ray from a union is the largest of its pieces' exits.
pub fn capsule_exit_depth(tx: f32, ty: f32, s: f32, length: f32, radius: f32) -> f32 {
    let v = Vec3::new(tx, ty, 1.0);
    let rho = (tx * tx + ty * ty).sqrt();
    let mut exit: f32 = 0.0;
    // Cylinder: lateral distance λ·ρ ≤ r and z = λ in [s, s + length].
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
