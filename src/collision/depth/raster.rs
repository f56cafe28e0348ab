//! A small software rasterizer: near-plane clipping, perspective projection, edge functions
//! and perspective-correct `1/z`, with a per-fragment callback so that the same code fills a
//! z-buffer or compares fragments against a link's depth map as it draws (stopping at the
//! first hit, which avoids clearing and reading back a buffer at all).

use bevy::math::{DVec2, Vec3};

/// Projection of one square view onto its pixel grid.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Projection {
    /// Pixels across the image.
    pub(crate) resolution: usize,
    /// Pixels per unit of `x/z`.
    pub(crate) scale: f32,
    /// Image centre in pixels.
    pub(crate) center: f32,
    /// Near plane depth.
    pub(crate) near: f32,
}

impl Projection {
    pub(crate) fn new(resolution: u32, tan_half_fov: f32, near: f32) -> Self {
        let n = resolution as f32;
        Self {
            resolution: resolution as usize,
            scale: n * 0.5 / tan_half_fov,
            center: n * 0.5,
            near,
        }
    }
}

/// Screen-space vertex: pixel position and `1/z`, in `f64`: a triangle clipped at the near
/// plane projects to coordinates far outside the image, and in `f32` the edge functions and
/// the `1/z` plane lose whole pixels (and millimetres of depth) to cancellation there.
#[derive(Clone, Copy, Debug)]
struct ScreenVertex {
    p: DVec2,
    w: f64,
}

/// Draws a view-space triangle. `disc_scale`, when given, restricts the fragments to the disc
/// around the image centre of radius `disc_scale / z_min` pixels (outside it nothing at this
/// triangle's depths can lie inside the capsule). `fragment(pixel, 1/z)` returns `true` to
/// stop; so does this function. `fragments` counts the fragments produced.
pub(crate) fn draw_triangle(
    tri: &[Vec3; 3],
    proj: &Projection,
    disc_scale: Option<f32>,
    fragments: &mut u64,
    fragment: &mut impl FnMut(usize, f32) -> bool,
) -> bool {
    // Clip against the near plane (Sutherland–Hodgman on one plane: at most 4 vertices).
    let mut poly = [Vec3::ZERO; 4];
    let mut n = 0;
    for i in 0..3 {
        let a = tri[i];
        let b = tri[(i + 1) % 3];
        let (ina, inb) = (a.z >= proj.near, b.z >= proj.near);
        if ina {
            poly[n] = a;
            n += 1;
        }
        if ina != inb {
            let t = (proj.near - a.z) / (b.z - a.z);
            let mut p = a + (b - a) * t;
            p.z = proj.near;
            poly[n] = p;
            n += 1;
        }
    }
    if n < 3 {
        return false;
    }
    let z_min = poly[..n].iter().map(|p| p.z).fold(f32::INFINITY, f32::min);
    let disc = disc_scale.map(|s| {
        let r = s / z_min + 0.5;
        (r * r, s)
    });
    let (center, scale) = (proj.center as f64, proj.scale as f64);
    let sv = |p: Vec3| {
        let p = p.as_dvec3();
        let w = 1.0 / p.z;
        ScreenVertex {
            p: DVec2::new(center + p.x * w * scale, center + p.y * w * scale),
            w,
        }
    };
    let v0 = sv(poly[0]);
    let mut prev = sv(poly[1]);
    for p in &poly[2..n] {
        let cur = sv(*p);
        if draw_screen_triangle([v0, prev, cur], proj, disc, fragments, fragment) {
            return true;
        }
        prev = cur;
    }
    false
}

fn draw_screen_triangle(
    mut v: [ScreenVertex; 3],
    proj: &Projection,
    disc: Option<(f32, f32)>,
    fragments: &mut u64,
    fragment: &mut impl FnMut(usize, f32) -> bool,
) -> bool {
    let edge =
        |a: DVec2, b: DVec2, p: DVec2| (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
    let mut area = edge(v[0].p, v[1].p, v[2].p);
    if area < 0.0 {
        v.swap(1, 2);
        area = -area;
    }
    if !(area > 1e-12) {
        return false;
    }
    let n = proj.resolution as i64;
    let center = proj.center as f64;
    let lo = v[0].p.min(v[1].p).min(v[2].p);
    let hi = v[0].p.max(v[1].p).max(v[2].p);
    // Pixel centres at i + 0.5 inside the bounding box.
    let mut x0 = ((lo.x - 0.5).ceil() as i64).max(0);
    let mut x1 = ((hi.x - 0.5).floor() as i64).min(n - 1);
    let mut y0 = ((lo.y - 0.5).ceil() as i64).max(0);
    let mut y1 = ((hi.y - 0.5).floor() as i64).min(n - 1);
    if let Some((r2, _)) = disc {
        let r = r2.sqrt() as f64;
        let c = center;
        x0 = x0.max(((c - r - 0.5).ceil()) as i64);
        x1 = x1.min(((c + r - 0.5).floor()) as i64);
        y0 = y0.max(((c - r - 0.5).ceil()) as i64);
        y1 = y1.min(((c + r - 0.5).floor()) as i64);
    }
    if x0 > x1 || y0 > y1 {
        return false;
    }
    // Edge functions e_i(p) = A_i x + B_i y + C_i, positive inside; barycentric weight of
    // vertex i is e_i / area, and 1/z interpolates linearly in screen space.
    let inv_area = 1.0 / area;
    let coeffs = |a: DVec2, b: DVec2| {
        let ea = -(b.y - a.y);
        let eb = b.x - a.x;
        (ea, eb, -(ea * a.x + eb * a.y))
    };
    let e = [
        coeffs(v[1].p, v[2].p),
        coeffs(v[2].p, v[0].p),
        coeffs(v[0].p, v[1].p),
    ];
    let wa = (e[0].0 * v[0].w + e[1].0 * v[1].w + e[2].0 * v[2].w) * inv_area;
    let wb = (e[0].1 * v[0].w + e[1].1 * v[1].w + e[2].1 * v[2].w) * inv_area;
    let wc = (e[0].2 * v[0].w + e[1].2 * v[1].w + e[2].2 * v[2].w) * inv_area;
    for y in y0..=y1 {
        let py = y as f64 + 0.5;
        let (mut xs, mut xe) = (x0, x1);
        // Narrow the span to where every edge function is non-negative on this row.
        for (ea, eb, ec) in e {
            let base = eb * py + ec;
            if ea > 0.0 {
                xs = xs.max(((-base / ea) - 0.5).ceil() as i64 - 1);
            } else if ea < 0.0 {
                xe = xe.min(((-base / ea) - 0.5).floor() as i64 + 1);
            } else if base < 0.0 {
                xe = xs - 1;
            }
        }
        if xs > xe {
            continue;
        }
        if let Some((_, scale)) = disc {
            // Inside the capsule a fragment's lateral distance z·ρ is at most r, so its pixel
            // lies within r·scale·(1/z) of the centre; 1/z is linear along the row, so its
            // larger end value bounds the whole span.
            let w_max = (wa * (xs as f64 + 0.5)).max(wa * (xe as f64 + 0.5)) + wb * py + wc;
            let r = scale as f64 * w_max + 0.5;
            let dy = py - center;
            let rem = r * r - dy * dy;
            if w_max <= 0.0 || rem < 0.0 {
                continue;
            }
            let h = rem.sqrt();
            xs = xs.max((center - h - 0.5).ceil() as i64);
            xe = xe.min((center + h - 0.5).floor() as i64);
        }
        let row = y as usize * proj.resolution;
        for x in xs..=xe {
            let px = x as f64 + 0.5;
            if e.iter().any(|(ea, eb, ec)| ea * px + eb * py + ec < 0.0) {
                continue;
            }
            *fragments += 1;
            let w = wa * px + wb * py + wc;
            if fragment(row + x as usize, w as f32) {
                return true;
            }
        }
    }
    false
}
