//! Whether the convex hull of a few points keeps a given distance from a convex shape: the
//! test behind [`CollisionScene::hull_clear`](super::CollisionScene::hull_clear), which proves
//! a link's motion over an interval free in one query instead of many sampled postures.
//!
//! The answer `true` rests on one inequality only: for any direction `v`, the hull's lowest
//! point along `v` less the shape's highest point along `v` is a lower bound on the distance
//! between them (a separating slab). GJK (Gilbert–Johnson–Keerthi) serves only to find a good
//! `v`, the direction of the nearest points; a flaw in its simplex steps, or rounding, can
//! make the test miss a proof, never claim a false one.

use bevy::math::DVec3;

/// Most GJK iterations; a hull of four points and a box converge in a handful.
const MAX_ITERATIONS: usize = 24;

/// A convex shape given by its support function: its farthest point along a direction.
pub(crate) trait Support {
    /// The shape's point farthest along `d` (any of them on a tie).
    fn support(&self, d: DVec3) -> DVec3;

    /// The shape's point nearest `p` (or, less usefully, any of its points): a hull point's
    /// distance to it bounds the hull's distance from above, and gives the first direction to
    /// try.
    fn nearest(&self, p: DVec3) -> DVec3;
}

/// The convex hull of points.
pub(crate) struct Points<'a>(pub(crate) &'a [DVec3]);

impl Support for Points<'_> {
    fn support(&self, d: DVec3) -> DVec3 {
        let mut best = self.0[0];
        let mut best_dot = best.dot(d);
        for p in &self.0[1..] {
            let dot = p.dot(d);
            if dot > best_dot {
                best = *p;
                best_dot = dot;
            }
        }
        best
    }

    fn nearest(&self, p: DVec3) -> DVec3 {
        match self.0 {
            [a] => *a,
            [a, b, c] => nearest_on_triangle(*a - p, *b - p, *c - p).0 + p,
            // Any point of the shape serves (see the trait), only less well.
            _ => self.0[0],
        }
    }
}

/// A box centred on the origin with the given half extents (an obstacle's local frame).
pub(crate) struct CentredBox(pub(crate) DVec3);

impl Support for CentredBox {
    fn support(&self, d: DVec3) -> DVec3 {
        DVec3::new(
            self.0.x.copysign(d.x),
            self.0.y.copysign(d.y),
            self.0.z.copysign(d.z),
        )
    }

    fn nearest(&self, p: DVec3) -> DVec3 {
        p.clamp(-self.0, self.0)
    }
}

/// Whether every point of the convex hull of `hull` is farther than `gap` from `shape`
/// (`false` also when it could not be shown).
pub(crate) fn apart_by(hull: &[DVec3], shape: &impl Support, gap: f64) -> bool {
    if hull.is_empty() {
        return true;
    }
    let hull_shape = Points(hull);
    // Support of the Minkowski difference hull − shape, whose nearest point to the origin
    // measures the distance between them.
    let lowest = |v: DVec3| hull_shape.support(-v) - shape.support(v);
    // The separating slab along `d`: nothing of the difference lies nearer the origin than
    // this (the one inequality a `true` rests on).
    let slab =
        |d: DVec3, lowest_point: DVec3| lowest_point.dot(d) / d.length().max(f64::MIN_POSITIVE);
    // The hull's corners: one within `gap` fails it at once, and the nearest corner's
    // direction to the shape is the first to try.
    let mut v = DVec3::ZERO;
    let mut nearest_sq = f64::INFINITY;
    for p in hull {
        let d = *p - shape.nearest(*p);
        let dd = d.length_squared();
        if dd < nearest_sq {
            nearest_sq = dd;
            v = d;
        }
    }
    if nearest_sq <= gap * gap {
        return false;
    }
    let centre = hull.iter().copied().sum::<DVec3>() / hull.len() as f64;
    let towards = centre - shape.nearest(centre);
    for d in [v, towards] {
        if slab(d, lowest(d)) > gap {
            return true;
        }
    }
    v = lowest(towards);
    let mut simplex = Simplex::default();
    simplex.push(v);
    for _ in 0..MAX_ITERATIONS {
        let vv = v.length_squared();
        if vv <= gap * gap || vv <= f64::MIN_POSITIVE {
            // `v` is a point of the difference: they are no farther apart than |v|.
            return false;
        }
        let w = lowest(v);
        if slab(v, w) > gap {
            return true;
        }
        if vv - v.dot(w) <= 1e-12 * vv {
            // Converged: the distance is |v|, within rounding, and the slab did not clear it.
            return false;
        }
        simplex.push(w);
        match simplex.reduce() {
            Some(nearest) => v = nearest,
            // The origin is inside: they overlap.
            None => return false,
        }
    }
    false
}

/// Up to four points of the Minkowski difference.
#[derive(Default)]
struct Simplex {
    points: [DVec3; 4],
    len: usize,
}

impl Simplex {
    fn push(&mut self, p: DVec3) {
        if self.len < 4 {
            self.points[self.len] = p;
            self.len += 1;
        }
    }

    /// Keeps the points of `from` that `keep` names, in order.
    fn keep(&mut self, keep: Keep, from: &[DVec3]) {
        let mut len = 0;
        for (i, p) in from.iter().enumerate() {
            if keep.0 & (1 << i) != 0 {
                self.points[len] = *p;
                len += 1;
            }
        }
        self.len = len;
    }

    /// Keeps the smallest face of the simplex that holds its point nearest the origin, and
    /// returns that point; `None` when the origin lies inside the simplex.
    fn reduce(&mut self) -> Option<DVec3> {
        let p = self.points;
        let (v, keep) = match self.len {
            1 => return Some(p[0]),
            2 => nearest_on_segment(p[0], p[1]),
            3 => nearest_on_triangle(p[0], p[1], p[2]),
            _ => nearest_on_tetrahedron(p[0], p[1], p[2], p[3])?,
        };
        self.keep(keep, &p[..self.len]);
        Some(v)
    }
}

/// Which of a simplex's points the nearest point needs (a bit per point).
#[derive(Clone, Copy)]
struct Keep(u8);

impl Keep {
    /// A face's own bits (a bit per corner, in order) as the bits `corners` of those corners
    /// in the larger simplex it is a face of.
    fn spread(self, corners: &[u8]) -> Keep {
        let mut bits = 0;
        for (i, corner) in corners.iter().enumerate() {
            if self.0 & (1 << i) != 0 {
                bits |= corner;
            }
        }
        Keep(bits)
    }
}

fn nearest_on_segment(a: DVec3, b: DVec3) -> (DVec3, Keep) {
    let ab = b - a;
    let dd = ab.length_squared();
    if dd <= f64::MIN_POSITIVE {
        return (a, Keep(0b01));
    }
    let t = -a.dot(ab) / dd;
    if t <= 0.0 {
        (a, Keep(0b01))
    } else if t >= 1.0 {
        (b, Keep(0b10))
    } else {
        (a + ab * t, Keep(0b11))
    }
}

/// The point of triangle `abc` nearest the origin, by its Voronoi regions (Ericson,
/// *Real-Time Collision Detection*, 5.1.5).
fn nearest_on_triangle(a: DVec3, b: DVec3, c: DVec3) -> (DVec3, Keep) {
    let (ab, ac) = (b - a, c - a);
    let (d1, d2) = (-ab.dot(a), -ac.dot(a));
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, Keep(0b001));
    }
    let (d3, d4) = (-ab.dot(b), -ac.dot(b));
    if d3 >= 0.0 && d4 <= d3 {
        return (b, Keep(0b010));
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return (a + ab * (d1 / (d1 - d3)), Keep(0b011));
    }
    let (d5, d6) = (-ab.dot(c), -ac.dot(c));
    if d6 >= 0.0 && d5 <= d6 {
        return (c, Keep(0b100));
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return (a + ac * (d2 / (d2 - d6)), Keep(0b101));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        let t = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + (c - b) * t, Keep(0b110));
    }
    let sum = va + vb + vc;
    if sum.abs() <= f64::MIN_POSITIVE {
        // Degenerate (collinear) triangle: the nearest of its edges.
        return [
            (a, b, 0b001, 0b010),
            (a, c, 0b001, 0b100),
            (b, c, 0b010, 0b100),
        ]
        .into_iter()
        .map(|(p, q, first, second)| {
            let (v, keep) = nearest_on_segment(p, q);
            (v, keep.spread(&[first, second]))
        })
        .min_by(|x, y| x.0.length_squared().total_cmp(&y.0.length_squared()))
        .unwrap_or((a, Keep(0b001)));
    }
    let (v, w) = (vb / sum, vc / sum);
    (a + ab * v + ac * w, Keep(0b111))
}

/// The point of tetrahedron `abcd` nearest the origin; `None` when the origin is inside.
fn nearest_on_tetrahedron(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> Option<(DVec3, Keep)> {
    // Each face with the vertex opposite it and the simplex bits of its corners.
    let faces = [
        ([a, b, c], d, [0b0001u8, 0b0010, 0b0100]),
        ([a, c, d], b, [0b0001, 0b0100, 0b1000]),
        ([a, d, b], c, [0b0001, 0b1000, 0b0010]),
        ([b, d, c], a, [0b0010, 0b1000, 0b0100]),
    ];
    let mut best: Option<(DVec3, Keep)> = None;
    for ([p, q, r], opposite, bits) in faces {
        let n = (q - p).cross(r - p);
        let origin_side = -p.dot(n);
        let opposite_side = (opposite - p).dot(n);
        // The origin is beyond this face when it and the opposite vertex are on either side.
        if origin_side * opposite_side >= 0.0 {
            continue;
        }
        let (v, keep) = nearest_on_triangle(p, q, r);
        if best.is_none_or(|(b, _)| v.length_squared() < b.length_squared()) {
            best = Some((v, keep.spread(&bits)));
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::SplitMix64;

    fn random_point(rng: &mut SplitMix64, scale: f64) -> DVec3 {
        DVec3::new(
            rng.range(-scale, scale),
            rng.range(-scale, scale),
            rng.range(-scale, scale),
        )
    }

    /// Brute force: the distance from the hull of four points to a box, by dense sampling of
    /// the hull (an upper bound on the true distance, within the sampling step).
    fn sampled_distance_to_box(hull: &[DVec3; 4], h: DVec3) -> f64 {
        let n = 12;
        let mut best = f64::INFINITY;
        for i in 0..=n {
            for j in 0..=n - i {
                for k in 0..=n - i - j {
                    let l = n - i - j - k;
                    let p = (hull[0] * i as f64
                        + hull[1] * j as f64
                        + hull[2] * k as f64
                        + hull[3] * l as f64)
                        / n as f64;
                    let outside = (p.abs() - h).max(DVec3::ZERO);
                    best = best.min(outside.length());
                }
            }
        }
        best
    }

    #[test]
    fn a_hull_is_proven_apart_only_when_it_is() {
        let mut rng = SplitMix64::new(11);
        let h = DVec3::new(0.3, 0.2, 0.1);
        let (mut proven, mut cases) = (0, 0);
        for _ in 0..3000 {
            let base = random_point(&mut rng, 0.8);
            let hull: [DVec3; 4] = std::array::from_fn(|_| base + random_point(&mut rng, 0.15));
            let gap = rng.range(0.0, 0.1);
            let sampled = sampled_distance_to_box(&hull, h);
            cases += 1;
            if apart_by(&hull, &CentredBox(h), gap) {
                proven += 1;
                // Never a false proof: the sampled distance is at least the true one.
                assert!(sampled > gap, "{hull:?} gap {gap}: sampled {sampled}");
            } else if sampled > gap + 0.03 {
                panic!("{hull:?} gap {gap}: apart by {sampled} but not proven");
            }
        }
        assert!(proven > cases / 4, "{proven} of {cases}");
    }

    #[test]
    fn a_thin_hull_sliding_past_a_box_corner_is_measured_to_the_corner() {
        // A segment moved sideways past a box corner: the corner faces the middle of the sheet
        // it sweeps, where no edge of the hull is nearest.
        let h = DVec3::splat(0.1);
        let corner = h;
        let hull = [
            corner + DVec3::new(-0.2, 0.05, 0.05),
            corner + DVec3::new(0.2, 0.05, 0.05),
            corner + DVec3::new(-0.2, -0.05, 0.1),
            corner + DVec3::new(0.2, -0.05, 0.1),
        ];
        // The sheet passes about 0.067 from the corner.
        assert!(apart_by(&hull, &CentredBox(h), 0.06));
        assert!(!apart_by(&hull, &CentredBox(h), 0.075));
    }

    #[test]
    fn overlapping_and_touching_hulls_are_never_apart() {
        let h = DVec3::splat(0.1);
        let inside = [
            DVec3::ZERO,
            DVec3::X * 0.05,
            DVec3::Y * 0.05,
            DVec3::Z * 0.05,
        ];
        assert!(!apart_by(&inside, &CentredBox(h), 0.0));
        let crossing = [
            DVec3::new(-1.0, 0.0, 0.0),
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(-1.0, 0.0, 0.01),
            DVec3::new(1.0, 0.0, 0.01),
        ];
        assert!(!apart_by(&crossing, &CentredBox(h), 0.0));
        let point = [DVec3::new(0.0, 0.0, 0.15); 4];
        assert!(apart_by(&point, &CentredBox(h), 0.049));
        assert!(!apart_by(&point, &CentredBox(h), 0.051));
    }

    #[test]
    fn a_hull_is_apart_from_a_point_by_its_distance() {
        let hull = [
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(1.0, 1.0, 0.0),
            DVec3::new(1.0, 0.0, 1.0),
            DVec3::new(2.0, 0.0, 0.0),
        ];
        let origin = Points(&[DVec3::ZERO]);
        assert!(apart_by(&hull, &origin, 0.99));
        assert!(!apart_by(&hull, &origin, 1.01));
    }
}
