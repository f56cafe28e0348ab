//! A small software rasterizer: near-plane clipping, perspective projection, edge functions
//! and perspective-correct `1/z`, with a per-fragment callback so that the same code fills a
//! z-buffer or compares fragments against a link's depth map as it draws (stopping at the
//! first hit, which avoids clearing and reading back a buffer at all).

use bevy::math::{DVec2, DVec3};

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

/// What part of the view can hold a collision: the capsule's square prism around the axis
/// (`|x|, |y| ≤ radius`) up to the far plane, and within it the disc of pixels where a fragment
/// at depth `z` can lie inside the capsule (`radius · scale / z` pixels from the centre).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Scissor {
    pub(crate) radius: f32,
    pub(crate) far: f32,
}

/// Most vertices a triangle clipped by the near plane and the scissor's five planes can have.
const MAX_CLIPPED: usize = 3 + 6;

/// Clips a convex polygon against `n·p + d ≥ 0` (Sutherland–Hodgman), in place.
///
/// In `f64`, as are the view-space vertices: an obstacle far larger than the scene (a box
/// hundreds of kilometres across) has edges from one side of the camera to the other, and the
/// point where such an edge crosses the near plane, interpolated in `f32`, lands metres off
/// (seen: a 10⁹ m box drawn up to 7 cm short of where it is, so the arm went into it).
fn clip(poly: &mut [DVec3; MAX_CLIPPED], len: &mut usize, n: DVec3, d: f64) {
    let mut dist = [0.0f64; MAX_CLIPPED];
    let mut inside = 0;
    for i in 0..*len {
        dist[i] = n.dot(poly[i]) + d;
        inside += (dist[i] >= 0.0) as usize;
    }
    // Most planes cut nothing (a scissor plane the triangle is well inside): no copy then.
    if inside == *len {
        return;
    }
    if inside == 0 {
        *len = 0;
        return;
    }
    let mut out = [DVec3::ZERO; MAX_CLIPPED];
    let mut m = 0;
    for i in 0..*len {
        let j = if i + 1 == *len { 0 } else { i + 1 };
        let (a, b) = (poly[i], poly[j]);
        let (da, db) = (dist[i], dist[j]);
        if da >= 0.0 && m < MAX_CLIPPED {
            out[m] = a;
            m += 1;
        }
        if (da >= 0.0) != (db >= 0.0) && m < MAX_CLIPPED {
            out[m] = a + (b - a) * (da / (da - db));
            m += 1;
        }
    }
    *poly = out;
    *len = m;
}

/// Draws a view-space triangle, clipped at the near plane and, with a `scissor`, to the part
/// that can lie inside the capsule (a much smaller polygon, nearer the axis, for the big
/// triangles of floors and desks). `fragment(pixel, 1/z)` returns `true` to stop; so does this
/// function. `fragments` counts the fragments produced.
pub(crate) fn draw_triangle(
    tri: &[DVec3; 3],
    proj: &Projection,
    scissor: Option<Scissor>,
    fragments: &mut u64,
    fragment: &mut impl FnMut(usize, f32) -> bool,
) -> bool {
    let mut poly = [DVec3::ZERO; MAX_CLIPPED];
    poly[..3].copy_from_slice(tri);
    let mut n = 3;
    let near = f64::from(proj.near);
    clip(&mut poly, &mut n, DVec3::Z, -near);
    if let Some(s) = scissor {
        let (far, radius) = (f64::from(s.far), f64::from(s.radius));
        for (normal, d) in [
            (DVec3::NEG_Z, far),
            (DVec3::NEG_X, radius),
            (DVec3::X, radius),
            (DVec3::NEG_Y, radius),
            (DVec3::Y, radius),
        ] {
            if n < 3 {
                break;
            }
            clip(&mut poly, &mut n, normal, d);
        }
    }
    if n < 3 {
        return false;
    }
    for p in &mut poly[..n] {
        // Rounding in the intersection must not leave a vertex behind the camera.
        p.z = p.z.max(near);
    }
    let disc_scale = scissor.map(|s| s.radius * proj.scale);
    let z_min = poly[..n].iter().map(|p| p.z).fold(f64::INFINITY, f64::min) as f32;
    let disc = disc_scale.map(|s| {
        let r = s / z_min + 0.5;
        (r * r, s)
    });
    let (center, scale) = (proj.center as f64, proj.scale as f64);
    let sv = |p: DVec3| {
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
    let edge = |a: DVec2, b: DVec2, p: DVec2| (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
    let mut area = edge(v[0].p, v[1].p, v[2].p);
    if area < 0.0 {
        v.swap(1, 2);
        area = -area;
    }
    if area.is_nan() || area <= 1e-12 {
        return false;
    }
    let n = proj.resolution as i64;
    let center = proj.center as f64;
    let lo = v[0].p.min(v[1].p).min(v[2].p);
    let hi = v[0].p.max(v[1].p).max(v[2].p);
    // Pixel centres at i + 0.5 inside the bounding box.
    let mut x0 = ceil_i64(lo.x - 0.5).max(0);
    let mut x1 = floor_i64(hi.x - 0.5).min(n - 1);
    let mut y0 = ceil_i64(lo.y - 0.5).max(0);
    let mut y1 = floor_i64(hi.y - 0.5).min(n - 1);
    if let Some((r2, _)) = disc {
        let r = r2.sqrt() as f64;
        let c = center;
        x0 = x0.max(ceil_i64(c - r - 0.5));
        x1 = x1.min(floor_i64(c + r - 0.5));
        y0 = y0.max(ceil_i64(c - r - 0.5));
        y1 = y1.min(floor_i64(c + r - 0.5));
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
    let cone = disc.and_then(|(_, scale)| CapsuleCone::new(scale as f64, wa, wb, wc, center));
    // Where each edge crosses a row, as `x = slope·y + offset` (one division per edge, not
    // one per edge and row); the span keeps a pixel of padding either side, and every pixel
    // in it is tested exactly below, so the rounding of the quotient changes no fragment.
    let crossings = e.map(|(ea, eb, ec)| (-eb / ea, -ec / ea));
    for y in y0..=y1 {
        let py = y as f64 + 0.5;
        let (mut xs, mut xe) = (x0, x1);
        if let Some(cone) = &cone {
            let Some((lo, hi)) = cone.row(py) else {
                continue;
            };
            xs = xs.max(toward_zero(lo - 0.5));
            xe = xe.min(toward_zero(hi - 0.5));
            if xs > xe {
                continue;
            }
        }
        // Narrow the span to where every edge function is non-negative on this row.
        for ((ea, eb, ec), (slope, offset)) in e.iter().zip(&crossings) {
            if *ea > 0.0 {
                xs = xs.max(toward_zero(slope * py + offset - 0.5) - 1);
            } else if *ea < 0.0 {
                xe = xe.min(toward_zero(slope * py + offset - 0.5) + 1);
            } else if eb * py + ec < 0.0 {
                xe = xs - 1;
            }
        }
        if xs > xe {
            continue;
        }
        if let (None, Some((_, scale))) = (&cone, disc) {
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
            xs = xs.max(toward_zero(center - h - 0.5));
            xe = xe.min(toward_zero(center + h - 0.5));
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

/// The pixels of one triangle's plane whose fragment can lie inside the capsule, row by row.
///
/// With `u` a pixel's offset from the image centre, `k = radius·scale` and `w(u)` the
/// plane's `1/z` (linear in screen space), a fragment within `radius` of the axis has
/// `|u| ≤ k·w(u)`; half a pixel of slack, for where the link map's rays and the pixel centres
/// part in rounding, makes it `|u| ≤ k·(w(u) + 0.5/k)`. Squared, that is a conic, and on a row
/// a quadratic in `x` whose roots bound the span exactly. The fallback disc bounds a row by
/// its largest `1/z` instead, after the edge tests: the cone rejects a row for one square root
/// before them, and keeps fewer pixels (on the shared desk scene 89 compared per query
/// instead of 189, with the same verdicts). It needs the quadratic to open upward
/// (`k·|∂w/∂x| < 1`: a plane not too steep along `x` for its distance from the camera);
/// otherwise the fallback bounds the row.
struct CapsuleCone {
    /// `k²`.
    k2: f64,
    /// `∂w/∂x`, `∂w/∂y`.
    wa: f64,
    wb: f64,
    /// `w + 0.5/k` at the image centre.
    w0: f64,
    /// `1 − k²·wa²`, the row quadratic's leading coefficient, and its inverse.
    a: f64,
    inv_a: f64,
    /// Image centre (pixels).
    center: f64,
}

impl CapsuleCone {
    /// Smallest leading coefficient the roots are taken for: below it they run to ~10⁶ pixels
    /// and beyond, where the fallback's bound is as good and better conditioned.
    const MIN_LEADING: f64 = 1e-6;

    fn new(k: f64, wa: f64, wb: f64, wc: f64, center: f64) -> Option<Self> {
        let a = 1.0 - k * k * wa * wa;
        (a > Self::MIN_LEADING && k > 0.0).then(|| Self {
            k2: k * k,
            wa,
            wb,
            w0: (wa + wb) * center + wc + 0.5 / k,
            a,
            inv_a: 1.0 / a,
            center,
        })
    }

    /// The pixel-centre `x` interval of row `py` inside the conic, `None` when the row misses
    /// it. (Both nappes of the squared cone: where `w < 0` no fragment is drawn anyway.)
    fn row(&self, py: f64) -> Option<(f64, f64)> {
        let dy = py - self.center;
        let l = self.wb * dy + self.w0;
        let d = self.k2 * l * l - self.a * dy * dy;
        if d.is_nan() || d < 0.0 {
            return None;
        }
        let h = d.sqrt();
        let mid = self.k2 * self.wa * l;
        Some((
            self.center + (mid - h) * self.inv_a,
            self.center + (mid + h) * self.inv_a,
        ))
    }
}

/// `x.floor() as i64` without the libm call that `floor` is on x86-64 without SSE4.1 (the
/// rasteriser calls it for every row span). Exact within ±1e15, beyond which it saturates
/// there (pixel bounds are clamped to the image anyway); NaN gives 0, as the cast does.
fn floor_i64(x: f64) -> i64 {
    let x = x.clamp(-1e15, 1e15);
    let i = x as i64;
    if (i as f64) > x { i - 1 } else { i }
}

/// `x` rounded towards zero (`x as i64`, saturating, NaN to 0): at most `x.ceil()` and at
/// least `x.floor()`, so a row span's start rounded with it instead of `ceil` and its end
/// instead of `floor` can only grow, by a pixel. The rows use it: every pixel of a span gets
/// the exact edge tests, and one beyond the capsule's cone has no fragment inside the capsule,
/// so the verdicts are the same, for a third of [`floor_i64`]'s instructions (a row costs up
/// to five of them).
fn toward_zero(x: f64) -> i64 {
    x as i64
}

/// `x.ceil() as i64`, as [`floor_i64`].
fn ceil_i64(x: f64) -> i64 {
    -floor_i64(-x)
}

#[cfg(test)]
mod tests {
    use super::super::view::{FAR_MARGIN, LinkDepthMap, NEAR_OFFSET};
    use super::*;
    use bevy::math::Vec3;

    /// A random view-space triangle near a capsule on the `z` axis: some far from the camera,
    /// some through the camera's neighbourhood (where the cone gives way to the fallback).
    fn random_triangle(rng: &mut crate::random::SplitMix64) -> [DVec3; 3] {
        let centre = Vec3::new(
            rng.range(-0.1, 0.1) as f32,
            rng.range(-0.1, 0.1) as f32,
            rng.range(-0.02, 0.45) as f32,
        );
        let size = rng.range(0.01, 0.4) as f32;
        std::array::from_fn(|_| {
            let p = centre
                + size
                    * Vec3::new(
                        rng.range(-1.0, 1.0) as f32,
                        rng.range(-1.0, 1.0) as f32,
                        rng.range(-1.0, 1.0) as f32,
                    );
            p.as_dvec3()
        })
    }

    #[test]
    fn capsule_cone_rows_hold_every_pixel_whose_fragment_lies_inside_the_cylinder() {
        let mut rng = crate::random::SplitMix64::new(11);
        let (n, radius) = (64usize, 0.05f64);
        let proj = Projection::new(n as u32, (0.4f32).tan(), NEAR_OFFSET);
        let (c, scale) = (proj.center as f64, proj.scale as f64);
        let k = radius * scale;
        let (mut planes, mut inside, mut rejected) = (0, 0, 0);
        while planes < 400 {
            let t = random_triangle(&mut rng);
            let nrm = (t[1] - t[0]).cross(t[2] - t[0]);
            let d = nrm.dot(t[0]);
            if nrm.length() < 1e-9 || d.abs() < 1e-6 {
                continue;
            }
            // 1/z on the plane through the pixel at (px, py): n·(x', y', 1) / d.
            let (wa, wb) = (nrm.x / (d * scale), nrm.y / (d * scale));
            let wc = nrm.z / d - (wa + wb) * c;
            let Some(cone) = CapsuleCone::new(k, wa, wb, wc, c) else {
                continue;
            };
            planes += 1;
            for j in 0..n {
                let py = j as f64 + 0.5;
                let row = cone.row(py);
                for i in 0..n {
                    let px = i as f64 + 0.5;
                    let w = wa * px + wb * py + wc;
                    if w <= 0.0 {
                        continue;
                    }
                    let lateral = ((px - c).hypot(py - c) / scale) / w;
                    if lateral <= radius {
                        inside += 1;
                        let (lo, hi) = row.expect("a row with a pixel inside has an interval");
                        assert!(lo <= px && px <= hi, "{px} outside {lo}..{hi}");
                    } else if row.is_none_or(|(lo, hi)| px < lo || px > hi) {
                        rejected += 1;
                    }
                }
            }
        }
        assert!(
            inside > 10_000 && rejected > 100_000,
            "{inside} / {rejected}"
        );
    }

    #[test]
    fn scissored_drawing_finds_a_hit_exactly_when_drawing_the_whole_view_does() {
        let mut rng = crate::random::SplitMix64::new(12);
        let (length, radius, setback, fov) = (0.3f32, 0.05f32, 0.04f32, 0.8f32);
        let map = LinkDepthMap::new(length, radius, 64, fov, setback);
        let inv = map.inverse_depths();
        // The camera and planes of `LinkView::looking` for this capsule.
        let proj = Projection::new(64, (fov * 0.5).tan(), NEAR_OFFSET);
        let scissor = Scissor {
            radius,
            far: setback + length + radius + FAR_MARGIN,
        };
        let (mut hits, mut misses, mut fragments) = (0, 0, 0u64);
        for _ in 0..3000 {
            let tri = random_triangle(&mut rng);
            let scissored =
                draw_triangle(&tri, &proj, Some(scissor), &mut fragments, &mut |p, w| {
                    w > inv[p]
                });
            let whole = draw_triangle(&tri, &proj, None, &mut fragments, &mut |p, w| w > inv[p]);
            assert_eq!(scissored, whole, "{tri:?}");
            if whole {
                hits += 1;
            } else {
                misses += 1;
            }
        }
        assert!(hits > 300 && misses > 300, "{hits} hits, {misses} misses");
    }

    #[test]
    fn fast_floor_and_ceil_agree_with_the_standard_ones() {
        let mut rng = crate::random::SplitMix64::new(5);
        let specials = [
            0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 99.5, -1e-300, 1e-300, 123456.0,
        ];
        for x in specials
            .into_iter()
            .chain((0..10_000).map(|_| rng.range(-300.0, 300.0)))
        {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
            assert_eq!(ceil_i64(x), x.ceil() as i64, "{x}");
        }
        assert_eq!(floor_i64(f64::NAN), 0);
        assert_eq!(ceil_i64(f64::INFINITY), 1e15 as i64);
        assert_eq!(floor_i64(f64::NEG_INFINITY), -1e15 as i64);
    }
}
