//! Closed-form distance queries between a segment (a capsule's axis) and points, boxes and
//! triangles, in the obstacle's local frame. The exact backend is built from these; they are
//! tested against dense sampling.

use bevy::math::{Vec3, Vec3A};

use super::bvh::{Aabb, TriangleBvh};

/// Parameter in `[0, 1]` of the point of segment `a + t·d` nearest `p`.
pub fn segment_param_nearest(p: Vec3, a: Vec3, d: Vec3) -> f32 {
    let dd = d.length_squared();
    if dd <= f32::MIN_POSITIVE {
        return 0.0;
    }
    ((p - a).dot(d) / dd).clamp(0.0, 1.0)
}

/// Squared distance from `p` to the segment `a + t·d`, `t ∈ [0, 1]`.
pub fn point_segment_distance_squared(p: Vec3, a: Vec3, d: Vec3) -> f32 {
    let t = segment_param_nearest(p, a, d);
    (a + d * t - p).length_squared()
}

/// Where segment `o + t·d` (`t ∈ [0, 1]`) stands to the box `|x_i| ≤ h_i`.
pub(crate) enum SegmentBox {
    /// Inside the box for `t` in this interval.
    Overlap(f32, f32),
    /// Apart, at this squared distance.
    Apart(f32),
}

/// Stands in for a zero direction component in the slab test, so that its parameters are
/// huge but finite (never `0·∞`): the same slabs for every coordinate below 10³⁸·10⁻³⁰.
const TINY_DIRECTION: f32 = 1e-30;

/// The slab test of segment `o + t·d` against the box `min ≤ x ≤ max`: per axis, the
/// parameters where it crosses the two bounding planes, and the interval `[t_in, t_out]` of
/// `[0, 1]` inside every slab (empty, `t_in > t_out`, when the segment misses the box).
struct Slab {
    ta: Vec3A,
    tb: Vec3A,
    t_in: f32,
    t_out: f32,
}

impl Slab {
    #[inline(always)]
    fn new(o: Vec3A, d: Vec3A, min: Vec3A, max: Vec3A) -> Self {
        let safe = Vec3A::select(d.cmpeq(Vec3A::ZERO), Vec3A::splat(TINY_DIRECTION), d);
        let inv = safe.recip();
        let (ta, tb) = ((min - o) * inv, (max - o) * inv);
        Self {
            ta,
            tb,
            t_in: ta.min(tb).max_element().max(0.0),
            t_out: ta.max(tb).min_element().min(1.0),
        }
    }
}

/// The one pass behind the segment–box queries (four-wide SIMD): a slab test, and when the
/// segment misses the box its squared distance.
///
/// Along the segment the squared distance `f(t) = Σ max(0, |o_i + d_i·t| − h_i)²` is convex
/// and continuously differentiable; its slope is non-decreasing and linear between the (at
/// most six) parameters where the segment crosses a face plane, the slab test's own
/// parameters. So the minimum is where the slope changes sign: the crossings bracket it (the
/// last one with a negative slope, the first one with a non-negative slope, found without
/// sorting), and inside the bracket the slope is linear, so one interpolation gives it
/// exactly.
#[inline]
pub(crate) fn segment_box(o: Vec3A, d: Vec3A, h: Vec3A) -> SegmentBox {
    let Slab {
        ta,
        tb,
        t_in,
        t_out,
    } = Slab::new(o, d, -h, h);
    if t_in <= t_out {
        return SegmentBox::Overlap(t_in, t_out);
    }
    let excess = |t: f32| {
        let p = o + d * t;
        p - p.max(-h).min(h)
    };
    let slope = |t: f32| d.dot(excess(t));
    let (mut tl, mut gl) = (0f32, slope(0.0));
    if gl >= 0.0 {
        return SegmentBox::Apart(excess(0.0).length_squared());
    }
    let (mut tr, mut gr) = (1f32, slope(1.0));
    if gr <= 0.0 {
        return SegmentBox::Apart(excess(1.0).length_squared());
    }
    for t in [ta.x, ta.y, ta.z, tb.x, tb.y, tb.z] {
        // Only crossings inside the bracket narrow it; the bracket only shrinks, so at the
        // end no crossing lies strictly inside it (a zero direction's huge parameters never
        // enter it, and its coordinate adds nothing to the slope).
        if t > tl && t < tr {
            let g = slope(t);
            if g < 0.0 {
                (tl, gl) = (t, g);
            } else {
                (tr, gr) = (t, g);
            }
        }
    }
    let t = tl + (tr - tl) * (-gl / (gr - gl));
    SegmentBox::Apart(excess(t).length_squared())
}

/// Whether segment `o + t·d` (`t ∈ [0, 1]`) meets the axis-aligned box `min ≤ x ≤ max`:
/// the slab test alone, a cheap way to rule a segment out before measuring distances.
#[inline]
pub(crate) fn segment_meets_aabb(o: Vec3A, d: Vec3A, min: Vec3A, max: Vec3A) -> bool {
    let slab = Slab::new(o, d, min, max);
    slab.t_in <= slab.t_out
}

/// The parameter interval `[t_in, t_out] ⊆ [0, 1]` over which segment `o + t·d` lies inside
/// the box `|x_i| ≤ h_i` (slab test), or `None` when it misses the box.
pub fn segment_box_overlap(o: Vec3, d: Vec3, h: Vec3) -> Option<(f32, f32)> {
    match segment_box(o.into(), d.into(), h.into()) {
        SegmentBox::Overlap(a, b) => Some((a, b)),
        SegmentBox::Apart(_) => None,
    }
}

/// Squared distance from segment `o + t·d` (`t ∈ [0, 1]`) to the box `|x_i| ≤ h_i`: exactly
/// 0 for a segment that enters the box, otherwise the minimum of the convex piecewise
/// quadratic along it, bracketed between face-plane crossings (no sorting, no search).
pub fn segment_box_distance_squared(o: Vec3, d: Vec3, h: Vec3) -> f32 {
    match segment_box(o.into(), d.into(), h.into()) {
        SegmentBox::Overlap(..) => 0.0,
        SegmentBox::Apart(sq) => sq,
    }
}

/// Signed distance of a point to the box `|x_i| ≤ h_i` (negative inside).
pub fn point_box_signed_distance(p: Vec3, h: Vec3) -> f32 {
    let q = p.abs() - h;
    q.max(Vec3::ZERO).length() + q.max_element().min(0.0)
}

/// Smallest signed distance from the segment `o + t·d` to the box: the Euclidean distance
/// when apart, minus the deepest penetration of the axis when it enters the box.
pub fn segment_box_signed_distance(o: Vec3, d: Vec3, h: Vec3) -> f32 {
    segment_box_signed(o.into(), d.into(), h.into())
}

/// [`segment_box_signed_distance`] in SIMD form.
///
/// Inside the box the signed distance is `φ(t) = max_i(|x_i(t)| − h_i)`, the upper envelope
/// of lines in `t`. A convex envelope is lowest at an end of the inside interval or where a
/// rising line meets a falling one: for axes `i`, `j` with non-zero direction, the rising
/// line `σ_i·x_i − h_i` (`σ = sign d`) meets the falling `−σ_j·x_j − h_j` at
/// `t = (h_i − h_j − σ_i·o_i − σ_j·o_j) / (|d_i| + |d_j|)` (for `i = j`, the axis's centre
/// plane): nine candidates, each clamped into the interval. An axis the segment runs parallel
/// to only adds a constant to the envelope, which shifts no minimum, so it adds no candidate.
#[inline]
pub(crate) fn segment_box_signed(o: Vec3A, d: Vec3A, h: Vec3A) -> f32 {
    let (t_in, t_out) = match segment_box(o, d, h) {
        SegmentBox::Overlap(a, b) => (a, b),
        SegmentBox::Apart(sq) => return sq.sqrt(),
    };
    let inside = |t: f32| ((o + d * t).abs() - h).max_element();
    let mut best = inside(t_in).min(inside(t_out));
    let moving = d.cmpne(Vec3A::ZERO);
    let sigma = Vec3A::select(moving, d.signum(), Vec3A::ZERO);
    let rising = h - sigma * o;
    let falling = h + sigma * o;
    let speed = d.abs();
    for i in 0..3 {
        if d[i] == 0.0 {
            continue;
        }
        let t = (Vec3A::splat(rising[i]) - falling) / (Vec3A::splat(speed[i]) + speed);
        let t = Vec3A::select(moving, t, Vec3A::splat(t_in))
            .clamp(Vec3A::splat(t_in), Vec3A::splat(t_out));
        best = best.min(inside(t.x)).min(inside(t.y)).min(inside(t.z));
    }
    best.min(0.0)
}

/// Point of triangle `abc` nearest `p` (Ericson, Real-Time Collision Detection §5.1.5).
pub fn closest_point_on_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return a + ab * v;
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return a + ac * w;
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return b + (c - b) * w;
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    a + ab * v + ac * w
}

/// Squared distance between segments `p1 q1` and `p2 q2` (Ericson §5.1.9).
pub fn segment_segment_distance_squared(p1: Vec3, q1: Vec3, p2: Vec3, q2: Vec3) -> f32 {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.length_squared();
    let e = d2.length_squared();
    let f = d2.dot(r);
    const EPS: f32 = 1e-12;
    let (s, t);
    if a <= EPS && e <= EPS {
        return r.length_squared();
    }
    if a <= EPS {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(r);
        if e <= EPS {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > EPS * a * e {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    (p1 + d1 * s - (p2 + d2 * t)).length_squared()
}

/// Where the line `o + t·d` meets triangle `tri` (Möller–Trumbore), as its parameter `t`.
pub fn line_triangle_hit(o: Vec3, d: Vec3, tri: &[Vec3; 3]) -> Option<f32> {
    let e1 = tri[1] - tri[0];
    let e2 = tri[2] - tri[0];
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    if det.abs() < 1e-20 {
        return None;
    }
    let inv = 1.0 / det;
    let tv = o - tri[0];
    let u = tv.dot(pv) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let qv = tv.cross(e1);
    let v = d.dot(qv) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    Some(e2.dot(qv) * inv)
}

/// Squared distance between segment `a b` and triangle `tri`.
pub fn segment_triangle_distance_squared(a: Vec3, b: Vec3, tri: &[Vec3; 3]) -> f32 {
    if let Some(t) = line_triangle_hit(a, b - a, tri)
        && (0.0..=1.0).contains(&t)
    {
        return 0.0;
    }
    let [p, q, r] = *tri;
    let mut best = (closest_point_on_triangle(a, p, q, r) - a).length_squared();
    best = best.min((closest_point_on_triangle(b, p, q, r) - b).length_squared());
    best = best.min(segment_segment_distance_squared(a, b, p, q));
    best = best.min(segment_segment_distance_squared(a, b, q, r));
    best.min(segment_segment_distance_squared(a, b, r, p))
}

/// Squared distance from a point to an AABB.
fn point_aabb_distance_squared(p: Vec3, b: &Aabb) -> f32 {
    (b.min - p).max(p - b.max).max(Vec3::ZERO).length_squared()
}

/// Squared distance from segment `a b` to the mesh surface, exact where it is below `limit_sq`
/// (otherwise some value at or above it).
pub fn mesh_segment_distance_squared(bvh: &TriangleBvh, a: Vec3, b: Vec3, limit_sq: f32) -> f32 {
    let seg_box = Aabb::from_points([a, b]);
    let mut best = limit_sq;
    bvh.traverse_nearest(
        &mut best,
        |node| {
            // The exact segment-box distance: much tighter than box gaps for a long
            // diagonal axis, and cheap next to the triangle tests it saves.
            if node.gap_squared(&seg_box) >= limit_sq {
                return limit_sq;
            }
            let c = node.center();
            segment_box_distance_squared(a - c, b - a, node.half_extents())
        },
        |tris, best| {
            for t in tris {
                let tb = Aabb::from_points(*t);
                if tb.gap_squared(&seg_box) >= *best {
                    continue;
                }
                let d = segment_triangle_distance_squared(a, b, t);
                if d < *best {
                    *best = d;
                }
            }
        },
    );
    best
}

/// Squared distance from a point to the mesh surface.
pub fn mesh_point_distance_squared(bvh: &TriangleBvh, p: Vec3) -> f32 {
    let mut best = f32::INFINITY;
    bvh.traverse_nearest(
        &mut best,
        |node| point_aabb_distance_squared(p, node),
        |tris, best| {
            for t in tris {
                let d = (closest_point_on_triangle(p, t[0], t[1], t[2]) - p).length_squared();
                if d < *best {
                    *best = d;
                }
            }
        },
    );
    best
}

/// Direction of the parity rays: skewed so that rays rarely graze the edges of axis-aligned
/// geometry.
const PARITY_DIRECTION: Vec3 = Vec3::new(0.577_215_7, 0.612_372_4, 0.540_302_3);

/// Whether `p` lies inside the closed mesh: a ray from it crosses the surface an odd number of
/// times. Nothing is inside an open mesh ([`TriangleMesh::is_closed`](super::TriangleMesh::is_closed)).
pub fn mesh_contains(bvh: &TriangleBvh, p: Vec3) -> bool {
    if !bvh.closed || !bvh.bounds().contains(p) {
        return false;
    }
    let d = PARITY_DIRECTION;
    let inv = d.recip();
    let mut crossings = 0u32;
    let mut skipped = 0;
    bvh.traverse(
        |b| ray_hits_aabb(p, inv, b),
        |tris| {
            for t in tris {
                if let Some(s) = line_triangle_hit(p, d, t)
                    && s > 0.0
                {
                    crossings += 1;
                }
            }
            false
        },
        &mut skipped,
    );
    crossings % 2 == 1
}

/// Slab test of the ray `o + t·d`, `t ≥ 0`, given `1/d`.
fn ray_hits_aabb(o: Vec3, inv_d: Vec3, b: &Aabb) -> bool {
    let t1 = (b.min - o) * inv_d;
    let t2 = (b.max - o) * inv_d;
    let tmin = t1.min(t2).max_element();
    let tmax = t1.max(t2).min_element();
    tmax >= tmin.max(0.0)
}

/// Points along the axis sampled to measure how deep a segment lies inside a mesh.
const DEPTH_SAMPLES: usize = 17;

/// Signed distance from segment `a b` to a closed mesh: the distance to the surface when the
/// segment is outside; when part of it is inside (the ray parity test), minus the deepest
/// inside point's distance to the surface, measured at evenly spaced points of the axis (a
/// lower bound on the depth, and always negative). Exact when positive and below `limit`.
pub fn mesh_segment_signed_distance(bvh: &TriangleBvh, a: Vec3, b: Vec3, limit: f32) -> f32 {
    let lim = limit.max(0.0);
    let d_sq = mesh_segment_distance_squared(bvh, a, b, lim * lim);
    let touches = d_sq == 0.0;
    if !touches && !mesh_contains(bvh, a) {
        return d_sq.sqrt();
    }
    // Part of the axis is inside (or on) the surface.
    let mut depth = 0f32;
    for i in 0..DEPTH_SAMPLES {
        let p = a.lerp(b, i as f32 / (DEPTH_SAMPLES - 1) as f32);
        if mesh_contains(bvh, p) {
            depth = depth.max(mesh_point_distance_squared(bvh, p).sqrt());
        }
    }
    -depth.max(f32::MIN_POSITIVE)
}

/// The previous closed-form queries, kept for tests to compare the faster ones against.
#[cfg(test)]
pub(crate) mod reference {
    use bevy::math::Vec3;

    use super::point_box_signed_distance;

    /// The previous segment–box distance, kept as a reference: every piece between sorted
    /// face-plane crossings minimised in closed form.
    pub(crate) fn piecewise_segment_box_distance_squared(o: Vec3, d: Vec3, h: Vec3) -> f32 {
        let mut ts = vec![0.0, 1.0];
        for i in 0..3 {
            if d[i] != 0.0 {
                for bound in [-h[i], h[i]] {
                    let t = (bound - o[i]) / d[i];
                    if t > 0.0 && t < 1.0 {
                        ts.push(t);
                    }
                }
            }
        }
        ts.sort_by(f32::total_cmp);
        let mut best = f32::INFINITY;
        for w in ts.windows(2) {
            let m = 0.5 * (w[0] + w[1]);
            let (mut qa, mut qb) = (0.0, 0.0);
            let mut bounds = [None; 3];
            for i in 0..3 {
                let v = o[i] + d[i] * m;
                if v > h[i] {
                    bounds[i] = Some(h[i]);
                } else if v < -h[i] {
                    bounds[i] = Some(-h[i]);
                }
                if let Some(b) = bounds[i] {
                    qa += d[i] * d[i];
                    qb += d[i] * (o[i] - b);
                }
            }
            let t = if qa > 0.0 {
                (-qb / qa).clamp(w[0], w[1])
            } else {
                w[0]
            };
            let s: f32 = (0..3)
                .filter_map(|i| bounds[i].map(|b| (o[i] + d[i] * t - b).powi(2)))
                .sum();
            best = best.min(s);
        }
        best
    }

    /// The previous signed segment–box distance: the piecewise distance, and inside the box
    /// a golden-section search of the convex signed distance.
    pub(crate) fn golden_segment_box_signed_distance(o: Vec3, d: Vec3, h: Vec3) -> f32 {
        let sq = piecewise_segment_box_distance_squared(o, d, h);
        if sq > 0.0 {
            return sq.sqrt();
        }
        const INV_PHI: f32 = 0.618_034;
        let f = |t: f32| point_box_signed_distance(o + d * t, h);
        let (mut a, mut b) = (0f32, 1f32);
        let mut c = b - (b - a) * INV_PHI;
        let mut e = a + (b - a) * INV_PHI;
        let (mut fc, mut fe) = (f(c), f(e));
        for _ in 0..40 {
            if fc < fe {
                b = e;
                e = c;
                fe = fc;
                c = b - (b - a) * INV_PHI;
                fc = f(c);
            } else {
                a = c;
                c = e;
                fc = fe;
                e = a + (b - a) * INV_PHI;
                fe = f(e);
            }
        }
        fc.min(fe).min(f(0.0)).min(f(1.0))
    }
}

#[cfg(test)]
mod tests {
    use super::reference::{
        golden_segment_box_signed_distance, piecewise_segment_box_distance_squared,
    };
    use super::*;
    use crate::random::SplitMix64;

    fn sampled<F: Fn(Vec3) -> f32>(a: Vec3, b: Vec3, f: F) -> f32 {
        (0..=4000)
            .map(|i| f(a.lerp(b, i as f32 / 4000.0)))
            .fold(f32::INFINITY, f32::min)
    }

    #[test]
    fn segment_box_signed_distance_matches_dense_sampling() {
        let mut rng = SplitMix64::new(11);
        for _ in 0..2000 {
            let h = Vec3::new(
                rng.range(0.01, 0.5) as f32,
                rng.range(0.01, 0.5) as f32,
                rng.range(0.01, 0.5) as f32,
            );
            let a = rng.vec3(0.8);
            let b = rng.vec3(0.8);
            let exact = segment_box_signed_distance(a, b - a, h);
            let brute = sampled(a, b, |p| point_box_signed_distance(p, h));
            // Sampling overestimates the minimum by at most half the sample spacing.
            let slack = (b - a).length() / 4000.0 + 1e-5;
            assert!(exact <= brute + 1e-5, "{exact} > {brute}");
            assert!(exact >= brute - slack, "{exact} < {brute}");
        }
    }

    /// Random boxes and segments, a third of them with axis-parallel or degenerate
    /// directions (the cases without face crossings on some axis).
    fn random_box_cases(seed: u64, n: usize) -> Vec<(Vec3, Vec3, Vec3)> {
        let mut rng = SplitMix64::new(seed);
        (0..n)
            .map(|i| {
                let h = Vec3::new(
                    rng.range(0.01, 0.5) as f32,
                    rng.range(0.01, 0.5) as f32,
                    rng.range(0.01, 0.5) as f32,
                );
                let o = rng.vec3(0.8);
                let mut d = rng.vec3(1.2);
                match i % 9 {
                    0 => d.x = 0.0,
                    1 => (d.y, d.z) = (0.0, 0.0),
                    2 => d = Vec3::ZERO,
                    _ => {}
                }
                (o, d, h)
            })
            .collect()
    }

    #[test]
    fn bracketed_segment_box_distance_equals_the_piecewise_minimisation() {
        for (o, d, h) in random_box_cases(3, 20000) {
            let new = segment_box_distance_squared(o, d, h).sqrt();
            let old = piecewise_segment_box_distance_squared(o, d, h).sqrt();
            assert!((new - old).abs() < 1e-5, "{o} {d} {h}: {new} vs {old}");
            assert_eq!(new == 0.0, segment_box_overlap(o, d, h).is_some());
        }
    }

    #[test]
    fn segment_box_penetration_is_the_deepest_axis_point_as_before_and_by_sampling() {
        let mut inside = 0;
        for (o, d, h) in random_box_cases(4, 4000) {
            let exact = segment_box_signed_distance(o, d, h);
            let golden = golden_segment_box_signed_distance(o, d, h);
            assert!((exact - golden).abs() < 1e-5, "{exact} vs {golden}");
            let brute = sampled(o, o + d, |p| point_box_signed_distance(p, h));
            let slack = d.length() / 4000.0 + 1e-5;
            assert!(exact <= brute + 1e-5, "{exact} > {brute}");
            assert!(exact >= brute - slack, "{exact} < {brute}");
            inside += (exact < 0.0) as u32;
        }
        assert!(inside > 300, "{inside} penetrating cases");
    }

    #[test]
    fn segment_triangle_distance_matches_dense_sampling() {
        let mut rng = SplitMix64::new(5);
        for _ in 0..2000 {
            let tri = [rng.vec3(0.5), rng.vec3(0.5), rng.vec3(0.5)];
            let a = rng.vec3(0.8);
            let b = rng.vec3(0.8);
            let exact = segment_triangle_distance_squared(a, b, &tri).sqrt();
            let brute = sampled(a, b, |p| {
                (closest_point_on_triangle(p, tri[0], tri[1], tri[2]) - p).length()
            });
            let slack = (b - a).length() / 4000.0 + 1e-4;
            assert!(exact <= brute + 1e-4, "{exact} > {brute}");
            assert!(exact >= brute - slack, "{exact} < {brute}");
        }
    }

    #[test]
    fn closest_point_on_triangle_is_no_farther_than_any_sampled_triangle_point() {
        let mut rng = SplitMix64::new(9);
        for _ in 0..300 {
            let tri = [rng.vec3(0.5), rng.vec3(0.5), rng.vec3(0.5)];
            let p = rng.vec3(1.0);
            let c = (closest_point_on_triangle(p, tri[0], tri[1], tri[2]) - p).length();
            for i in 0..=30 {
                for j in 0..=(30 - i) {
                    let (u, v) = (i as f32 / 30.0, j as f32 / 30.0);
                    let q = tri[0] + (tri[1] - tri[0]) * u + (tri[2] - tri[0]) * v;
                    assert!(c <= (q - p).length() + 1e-5);
                }
            }
        }
    }
}
