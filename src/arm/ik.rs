//! Analytic inverse kinematics in the manner of IKAN (Tolani, Goswami & Badler 2000).
//!
//! The arm is an SRS chain (spherical shoulder, revolute elbow, spherical wrist), so a wrist
//! goal fixes the shoulder–wrist distance and with it the elbow flexion `q3` (law of cosines).
//! What is left is one free parameter: the elbow can turn on a circle around the shoulder–wrist
//! axis, the *swivel angle* φ. For every φ, the shoulder angles `q0..q2` follow in closed form
//! from the upper-arm frame, and for a pose goal the wrist angles `q4..q6` from the remaining
//! hand rotation. Everything is computed in the right-arm anatomical frame of the scene format
//! (x forward, y left, z up, shoulder at the origin): [`ArmModel::to_anatomical`] and
//! [`ArmModel::rotation_to_anatomical`] bring world goals there, so a left arm (mirrored) and
//! any world frame (e.g. Bevy's y-up) use the same code.
//!
//! ## The elbow circle and the meaning of φ
//! With `n` the unit shoulder→wrist direction, the elbow lies on a circle of centre
//! `L_upper·cos α·n` and radius `L_upper·sin α`, where α is the angle at the shoulder between
//! the upper arm and `n`. The circle's basis is `u` = the body's *down* (anatomical −z)
//! projected onto the circle's plane, and `v = n × u`; the elbow is at
//! `centre + radius·(cos φ·u + sin φ·v)`. So **φ = 0 puts the elbow at its lowest point**.
//! For a right arm reaching forward (`n = +x`), `v = +y`: positive φ swings the elbow inward
//! (towards the body), negative φ outward. When the wrist is straight above or below the
//! shoulder, down has no projection and `u` is the limit reached from the front: anatomical
//! −x (backward) for a wrist below the shoulder, +x for a wrist above it.
//!
//! ## Closed forms and branches
//! The upper-arm frame at φ has columns `x_s = σ(sin α·n − cos α·d)`, `y_s = σ·n × d`,
//! `z_s = −(cos α·n + sin α·d)` with `d = cos φ·u + sin φ·v` and σ the sign of `q3`; each is
//! of the form `a·cos φ + b·sin φ + c`. `R_sh = Ry(−q0)·Rx(−q1)·Rz(q2)` then gives
//! `sin q1 = z_s.y`, `q0 = atan2(−z_s.x, z_s.z)`, `q2 = atan2(x_s.y, y_s.y)` (signs flipped on
//! the `cos q1 < 0` branch, which is `(q0+π, π−q1, q2+π)`). Because the human limits
//! (`q0 ∈ [−1, 3.1]`, `q1 ∈ [−0.9, 2.9]`) exceed ±π/2, both branches are evaluated, each angle is
//! taken in the 2π-representation that fits its limits, and the branch within limits is used.
//! The wrist works the same way on `R_w = R_faᵀ·R_h = Rz(q4)·Ry(−q5)·Rx(q6)`.
//!
//! ## Feasible swivel intervals
//! Every joint angle reaches a limit θ where an equation `a·cos φ + b·sin φ + c = 0` holds
//! (`sin q1 = sin θ`; `−z_s.x·cos θ − z_s.z·sin θ = 0` for `q0`; likewise for the others; plus
//! the gimbal points `sin q1 = ±1`, `sin q5 = ±1` where a branch can switch). Their roots, in
//! closed form, cut `[−π, π]` into pieces that are wholly feasible or wholly not; one test at
//! each piece's midpoint (direction-in-arc tests, no angles computed) classifies it, so
//! interval ends are exact to rounding (~1e-15 rad). At a gimbal point the two coupled joints
//! share one rotation freely ([`ReachIk::posture`] then picks the split that fits both
//! limits), so such a point can be feasible while its neighbourhood is not; it is returned as
//! a single-point interval.
//!
//! ## Natural swivel
//! [`ReachIk::natural_swivel`] points the elbow down and slightly out: φ is the swivel whose
//! elbow direction is nearest the direction `cos 20°·down + sin 20°·lateral` (anatomical
//! `(0, −sin 20°, −cos 20°)`, lateral being away from the body), i.e. that direction projected
//! onto the elbow circle's plane. For a forward reach this is φ = −20°.
//!
//! ## The hand for position-only goals
//! The wrist position does not depend on `q4..q6`, so [`IkGoal::Position`] leaves the hand
//! free. [`ReachIk::posture`] then uses `q4 = q5 = q6 = 0` — the hand continuing the forearm,
//! palm as in the zero pose relative to the forearm — each clamped into its limits when 0 lies
//! outside them. [`ReachIk::solve`] with a previous posture keeps that posture's `q4..q6`
//! (clamped into the limits) instead, so a planner stepping along a wrist path never moves the
//! wrist joints needlessly.

use std::f64::consts::{PI, TAU};

use bevy::math::{DMat3, DQuat, DVec3};

use super::{ArmModel, ArmModelError, ArmPosture, JointLimit, UpperArmFrame, trig};

/// What the wrist must reach, in world coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum IkGoal {
    /// The wrist centre at a point; the hand orientation is chosen naturally.
    Position(DVec3),
    /// The wrist centre at a point and the hand frame ([`super::ArmPose::hand_rotation`]) at
    /// an orientation.
    Pose {
        /// Wrist centre.
        position: DVec3,
        /// World rotation of the hand frame.
        orientation: DQuat,
    },
}

impl IkGoal {
    /// The wrist position asked for.
    pub fn position(&self) -> DVec3 {
        match self {
            Self::Position(p) => *p,
            Self::Pose { position, .. } => *position,
        }
    }
}

/// Why no posture reaches a goal.
#[derive(Clone, Debug, PartialEq)]
pub enum IkError {
    /// The goal has a NaN or infinite component (or its orientation is not a rotation).
    NonFiniteGoal,
    /// The arm model itself is unusable.
    InvalidModel(ArmModelError),
    /// The wrist goal is farther from the shoulder than the arm reaches.
    TooFar {
        /// Shoulder–goal distance.
        distance: f64,
        /// Longest reach.
        reach: f64,
    },
    /// The wrist goal is nearer the shoulder than the folded arm allows.
    TooNear {
        /// Shoulder–goal distance.
        distance: f64,
        /// Shortest reach.
        min: f64,
    },
    /// The elbow flexion the distance needs lies outside the elbow's limits.
    ElbowLimit {
        /// Needed elbow flexion (rad).
        required: f64,
    },
    /// The elbow circle exists, but no swivel angle keeps every joint within its limits.
    NoFeasibleSwivel,
}

impl std::fmt::Display for IkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NonFiniteGoal => write!(f, "IK goal is not finite"),
            Self::InvalidModel(e) => write!(f, "invalid arm model: {e}"),
            Self::TooFar { distance, reach } => write!(
                f,
                "goal is {distance:.4} m from the shoulder, beyond the arm's reach of {reach:.4} m"
            ),
            Self::TooNear { distance, min } => write!(
                f,
                "goal is {distance:.4} m from the shoulder, nearer than the folded arm's {min:.4} m"
            ),
            Self::ElbowLimit { required } => write!(
                f,
                "goal needs an elbow flexion of {required:.4} rad, outside the elbow's limits"
            ),
            Self::NoFeasibleSwivel => {
                write!(f, "no swivel angle keeps every joint within its limits")
            }
        }
    }
}

impl std::error::Error for IkError {}

/// A closed interval `[start, end]` of swivel angles (radians, within `[-π, π]`) over which
/// every joint stays within its limits. An interval that wraps past ±π is split in two.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SwivelInterval {
    /// Lower end.
    pub start: f64,
    /// Upper end (`>= start`).
    pub end: f64,
}

impl SwivelInterval {
    /// Whether `phi` lies inside (with `eps` of rounding).
    pub fn contains(&self, phi: f64, eps: f64) -> bool {
        phi >= self.start - eps && phi <= self.end + eps
    }

    /// Length of the interval (rad).
    pub fn width(&self) -> f64 {
        self.end - self.start
    }
}

/// The circle the elbow moves on for one wrist goal, in world coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ElbowCircle {
    /// Centre (on the shoulder–wrist line).
    pub centre: DVec3,
    /// Radius (m); zero for a straight arm.
    pub radius: f64,
    /// Unit shoulder→wrist direction, the circle's normal.
    pub axis: DVec3,
    /// Direction of the elbow at φ = 0 (the lowest point).
    pub u: DVec3,
    /// Direction of the elbow at φ = π/2 (`axis × u`, mirrored for a left arm).
    pub v: DVec3,
}

/// How far outside a limit an angle may be and still count as within it (rounding).
const LIMIT_EPS: f64 = 1e-9;

/// Below this `|cos|` the shoulder (`q1`) or wrist (`q5`) decomposition is treated as gimbal
/// locked and the rotation about the coincident axes is given to one joint.
const GIMBAL_EPS: f64 = 1e-9;

/// The natural elbow direction in the right-arm anatomical frame: down (−z) tilted by
/// [`ReachIk::NATURAL_OUTWARD_TILT`] away from the body (−y), i.e. `(0, −sin 20°, −cos 20°)`.
const NATURAL_ELBOW_DIRECTION: DVec3 =
    DVec3::new(0.0, -0.342_020_143_325_668_7, -0.939_692_620_785_908_4);

/// `a·cos φ + b·sin φ + c`: how every rotation entry of the arm depends on the swivel.
#[derive(Clone, Copy, Debug, Default)]
struct Trig {
    a: f64,
    b: f64,
    c: f64,
}

impl Trig {
    #[cfg(test)]
    fn at(&self, cos: f64, sin: f64) -> f64 {
        self.a * cos + self.b * sin + self.c
    }

    /// `k1·self + k2·other + k0`.
    fn combine(k1: f64, t1: Trig, k2: f64, t2: Trig, k0: f64) -> Trig {
        Trig {
            a: k1 * t1.a + k2 * t2.a,
            b: k1 * t1.b + k2 * t2.b,
            c: k1 * t1.c + k2 * t2.c + k0,
        }
    }

    /// Where a sine (`self` = sin q1 or sin q5) reaches ±1, the gimbal points where an Euler
    /// branch can switch. These are tangencies, which root finding handles badly, so they are
    /// taken as the extremes of the curve (`atan2(b, a)` and opposite) when those reach ±1.
    fn push_gimbal_points(&self, cuts: &mut Roots, gimbal: &mut Roots) {
        let r = (self.a * self.a + self.b * self.b).sqrt();
        let top = trig::atan2(self.b, self.a);
        for (phi, extreme, target) in [(top, self.c + r, 1.0), (top + PI, self.c - r, -1.0)] {
            if (extreme - target).abs() <= 1e-9 {
                let phi = wrap_angle(phi);
                cuts.push(phi);
                gimbal.push(phi);
            }
        }
    }

    /// The roots in `(−π, π]`, pushed onto `out`.
    fn push_roots(&self, out: &mut Roots) {
        let r = (self.a * self.a + self.b * self.b).sqrt();
        if r < 1e-14 {
            return;
        }
        let x = -self.c / r;
        if !(-1.0..=1.0).contains(&x) {
            return;
        }
        let centre = trig::atan2(self.b, self.a);
        let spread = x.acos();
        out.push(wrap_angle(centre + spread));
        if spread > 0.0 {
            out.push(wrap_angle(centre - spread));
        }
    }
}

/// A vector each of whose components is a [`Trig`].
#[derive(Clone, Copy, Debug, Default)]
struct TrigVec {
    a: DVec3,
    b: DVec3,
    c: DVec3,
}

impl TrigVec {
    fn at(&self, cos: f64, sin: f64) -> DVec3 {
        self.a * cos + self.b * sin + self.c
    }

    fn x(&self) -> Trig {
        Trig {
            a: self.a.x,
            b: self.b.x,
            c: self.c.x,
        }
    }

    fn y(&self) -> Trig {
        Trig {
            a: self.a.y,
            b: self.b.y,
            c: self.c.y,
        }
    }

    fn z(&self) -> Trig {
        Trig {
            a: self.a.z,
            b: self.b.z,
            c: self.c.z,
        }
    }

    /// `mᵀ·self` component-wise in φ.
    fn transform_transposed(&self, m: &DMat3) -> Self {
        let mt = m.transpose();
        Self {
            a: mt * self.a,
            b: mt * self.b,
            c: mt * self.c,
        }
    }

    fn scale_add(k1: f64, v1: &TrigVec, k2: f64, v2: &TrigVec) -> Self {
        Self {
            a: k1 * v1.a + k2 * v2.a,
            b: k1 * v1.b + k2 * v2.b,
            c: k1 * v1.c + k2 * v2.c,
        }
    }
}

/// A small fixed-capacity list of candidate swivel angles (no allocation on the interval path).
struct Roots {
    items: [f64; 48],
    len: usize,
}

impl Roots {
    fn new() -> Self {
        Self {
            items: [0.0; 48],
            len: 0,
        }
    }

    fn push(&mut self, phi: f64) {
        if self.len < self.items.len() {
            self.items[self.len] = phi;
            self.len += 1;
        }
    }

    fn as_mut_slice(&mut self) -> &mut [f64] {
        &mut self.items[..self.len]
    }
}

/// Wraps an angle into `(−π, π]`.
fn wrap_angle(a: f64) -> f64 {
    let w = a - TAU * ((a + PI) / TAU).floor();
    // `w` is in [−π, π); move −π to π so the range is (−π, π].
    if w <= -PI { w + TAU } else { w }
}

/// Signed circular difference `a − b` in `(−π, π]`.
fn angle_diff(a: f64, b: f64) -> f64 {
    wrap_angle(a - b)
}

/// The 2π-representative of `angle` nearest the limit range, and how far outside it lies.
fn fit(angle: f64, limit: JointLimit) -> (f64, f64) {
    if limit.contains(angle, 0.0) {
        return (angle, 0.0);
    }
    let k = ((limit.lower - angle) / TAU).ceil();
    let above = angle + k * TAU; // smallest representative >= lower
    if above <= limit.upper {
        return (above, 0.0);
    }
    let below = above - TAU;
    let va = above - limit.upper;
    let vb = limit.lower - below;
    if va <= vb { (above, va) } else { (below, vb) }
}

/// Fits three angles into three limits; the total violation.
fn fit3(angles: [f64; 3], limits: &[JointLimit]) -> ([f64; 3], f64) {
    let (a, va) = fit(angles[0], limits[0]);
    let (b, vb) = fit(angles[1], limits[1]);
    let (c, vc) = fit(angles[2], limits[2]);
    ([a, b, c], va + vb + vc)
}

/// Picks between the two Euler branches: the one within limits (violation ≤ eps); when both
/// are, the one nearest `prefer` (or the first).
fn pick(
    first: ([f64; 3], f64),
    second: ([f64; 3], f64),
    prefer: Option<[f64; 3]>,
) -> ([f64; 3], f64) {
    let ok1 = first.1 <= LIMIT_EPS;
    let ok2 = second.1 <= LIMIT_EPS;
    match (ok1, ok2) {
        (true, true) => match prefer {
            Some(p) => {
                let d = |q: &[f64; 3]| (0..3).map(|i| (q[i] - p[i]).abs()).sum::<f64>();
                if d(&second.0) < d(&first.0) {
                    second
                } else {
                    first
                }
            }
            None => first,
        },
        (true, false) => first,
        (false, true) => second,
        (false, false) => {
            if second.1 < first.1 {
                second
            } else {
                first
            }
        }
    }
}

/// A joint's limit range as an arc of directions, for telling whether `atan2(y, x)` has a
/// 2π-representative within the limits without computing the angle: the direction `(x, y)` must
/// be within half the range of the range's middle direction.
#[derive(Clone, Copy, Debug)]
struct LimitArc {
    cos_mid: f64,
    sin_mid: f64,
    /// `cos` of half the range (plus the rounding allowance); `None` for a full circle.
    cos_half: Option<f64>,
}

impl LimitArc {
    fn new(limit: JointLimit) -> Self {
        let half = 0.5 * (limit.upper - limit.lower) + LIMIT_EPS;
        let (sin_mid, cos_mid) = trig::sin_cos(0.5 * (limit.upper + limit.lower));
        Self {
            cos_mid,
            sin_mid,
            cos_half: (half < PI).then(|| trig::sin_cos(half).1),
        }
    }

    fn contains(&self, y: f64, x: f64) -> bool {
        match self.cos_half {
            None => true,
            Some(cos_half) => {
                x * self.cos_mid + y * self.sin_mid >= cos_half * (x * x + y * y).sqrt()
            }
        }
    }
}

/// A model's joint limits as [`LimitArc`]s: the same for every goal, so the search makes them
/// once per query instead of once for each cell whose alternatives it asks for (six sines
/// and cosines each time).
#[derive(Clone, Copy, Debug)]
pub(crate) struct LimitArcs {
    shoulder: [LimitArc; 3],
    wrist: [LimitArc; 3],
}

impl LimitArcs {
    /// The arcs of `model`'s shoulder (`q0..q2`) and wrist (`q4..q6`) limits.
    pub(crate) fn new(model: &ArmModel) -> Self {
        let limits = &model.limits;
        Self {
            shoulder: [0, 1, 2].map(|i| LimitArc::new(limits[i])),
            wrist: [4, 5, 6].map(|i| LimitArc::new(limits[i])),
        }
    }
}

/// Whether some Euler branch of the frame (columns `x`, `y`, `z`) keeps the shoulder within
/// its arcs (`[q0, q1, q2]`).
fn shoulder_fits(x: DVec3, y: DVec3, z: DVec3, arcs: &[LimitArc; 3]) -> bool {
    let c1 = (x.y * x.y + y.y * y.y).sqrt();
    (arcs[1].contains(z.y, c1) && arcs[0].contains(-z.x, z.z) && arcs[2].contains(x.y, y.y))
        || (arcs[1].contains(z.y, -c1)
            && arcs[0].contains(z.x, -z.z)
            && arcs[2].contains(-x.y, -y.y))
}

/// Whether some Euler branch of the wrist rotation (rows `r0`, `r1`, `r2`) keeps the wrist
/// within its arcs (`[q4, q5, q6]`).
fn wrist_fits(r0: DVec3, r1: DVec3, r2: DVec3, arcs: &[LimitArc; 3]) -> bool {
    let c5 = (r2.y * r2.y + r2.z * r2.z).sqrt();
    (arcs[1].contains(r2.x, c5) && arcs[0].contains(r1.x, r0.x) && arcs[2].contains(r2.y, r2.z))
        || (arcs[1].contains(r2.x, -c5)
            && arcs[0].contains(-r1.x, -r0.x)
            && arcs[2].contains(-r2.y, -r2.z))
}

/// At gimbal lock the first and third angles of a decomposition turn about one axis, so only
/// a combination is fixed: `first_for(third)` = `first_for(0) ± third`. Picks the third angle
/// (nearest zero) for which both fit their limits, or its clamped zero when none does.
fn gimbal_free_angle(
    first_for: impl Fn(f64) -> f64,
    first_limit: JointLimit,
    third_limit: JointLimit,
) -> f64 {
    let f0 = first_for(0.0);
    let slope = if angle_diff(first_for(1.0), f0) > 0.0 {
        1.0
    } else {
        -1.0
    };
    let mut best: Option<f64> = None;
    for k in -3..=3 {
        let shift = TAU * k as f64 - f0;
        // third ∈ slope·([lower, upper] + 2πk − f0)
        let (a, b) = (
            slope * (first_limit.lower + shift),
            slope * (first_limit.upper + shift),
        );
        let lo = a.min(b).max(third_limit.lower);
        let hi = a.max(b).min(third_limit.upper);
        if lo <= hi {
            let t = 0.0_f64.clamp(lo, hi);
            if best.is_none_or(|b| t.abs() < b.abs()) {
                best = Some(t);
            }
        }
    }
    best.unwrap_or_else(|| 0.0_f64.clamp(third_limit.lower, third_limit.upper))
}

/// Decomposes the upper-arm frame (columns `x`, `y`, `z`) as `Ry(−q0)·Rx(−q1)·Rz(q2)`.
pub(crate) fn shoulder_angles(
    x: DVec3,
    y: DVec3,
    z: DVec3,
    limits: &[JointLimit],
    prefer: Option<[f64; 3]>,
) -> ([f64; 3], f64) {
    // R_sh entries: R02 = −sin q0 cos q1, R12 = sin q1, R22 = cos q0 cos q1,
    // R10 = cos q1 sin q2, R11 = cos q1 cos q2.
    let c1 = (x.y * x.y + y.y * y.y).sqrt();
    if c1 < GIMBAL_EPS {
        // q1 = ±π/2: q0 and q2 turn about the same axis. Given q2, the first column of
        // R_sh·Rz(−q2) = (cos a, 0, −sin a) with a = −q0 gives q0.
        let q0_for = |q2: f64| {
            let (s2, c2) = trig::sin_cos(q2);
            let col0 = x * c2 - y * s2;
            -trig::atan2(-col0.z, col0.x)
        };
        let q2 = gimbal_free_angle(q0_for, limits[0], limits[2]);
        let q1 = trig::atan2(z.y, 0.0);
        return fit3([q0_for(q2), q1, q2], limits);
    }
    let angles = [
        trig::atan2(-z.x, z.z),
        trig::atan2(z.y, c1),
        trig::atan2(x.y, y.y),
    ];
    let first = fit3(angles, limits);
    if first.1 <= LIMIT_EPS && prefer.is_none() {
        // The common case: the principal branch fits and nothing asks for another.
        return first;
    }
    // [z.x.atan2(−z.z), z.y.atan2(−c1), (−x.y).atan2(−y.y)], from the first branch.
    let second = [
        opposite(angles[0]),
        supplement(angles[1], z.y),
        opposite(angles[2]),
    ];
    pick(first, fit3(second, limits), prefer)
}

/// Wrist angles `q4..q6` that point the hand along `direction` (a unit vector in the forearm
/// frame), and their limit violation: zero pronation when flexion and deviation fit their
/// limits with it, else the pronation nearest zero (of a fine scan over its range, both Euler
/// branches) that fits them best. The hand's roll about its own axis is free, so a skeleton
/// whose hand is bent beyond the deviation limit but within reach with the forearm turned is
/// read as turned, not as a posture outside the limits.
pub(crate) fn wrist_angles_for_direction(
    direction: DVec3,
    limits: &[JointLimit],
) -> ([f64; 3], f64) {
    // Ry(−q5)·Rx(q6)·(0, 0, −1) = Rz(−q4)·direction.
    let at = |q4: f64, branch: bool| {
        let (s, c) = trig::sin_cos(q4);
        let v = DVec3::new(
            c * direction.x + s * direction.y,
            -s * direction.x + c * direction.y,
            direction.z,
        );
        let q6 = v.y.clamp(-1.0, 1.0).asin();
        let q5 = trig::atan2(v.x, -v.z);
        let (q5, q6) = if branch {
            (opposite(q5), if q6 >= 0.0 { PI - q6 } else { -PI - q6 })
        } else {
            (q5, q6)
        };
        let (q4, v4) = fit(q4, limits[0]);
        let (q5, v5) = fit(q5, limits[1]);
        let (q6, v6) = fit(q6, limits[2]);
        ([q4, q5, q6], v4 + v5 + v6)
    };
    let natural = at(0.0, false);
    if natural.1 <= LIMIT_EPS {
        return natural;
    }
    const SCAN: usize = 128;
    let (lower, upper) = (limits[0].lower, limits[0].upper);
    let mut best = natural;
    for i in 0..=SCAN {
        let q4 = lower + (upper - lower) * i as f64 / SCAN as f64;
        for branch in [false, true] {
            let candidate = at(q4, branch);
            let better = candidate.1 < best.1 - LIMIT_EPS
                || (candidate.1 <= best.1 + LIMIT_EPS
                    && best.1 <= LIMIT_EPS
                    && candidate.0[0].abs() < best.0[0].abs());
            if better {
                best = candidate;
            }
        }
    }
    best
}

/// Decomposes the wrist rotation `R_w` (rows `r0`, `r1`, `r2`) as `Rz(q4)·Ry(−q5)·Rx(q6)`.
fn wrist_angles(
    r0: DVec3,
    r1: DVec3,
    r2: DVec3,
    limits: &[JointLimit],
    prefer: Option<[f64; 3]>,
) -> ([f64; 3], f64) {
    // R20 = sin q5, R21 = cos q5 sin q6, R22 = cos q5 cos q6, R10 = sin q4 cos q5,
    // R00 = cos q4 cos q5.
    let c5 = (r2.y * r2.y + r2.z * r2.z).sqrt();
    if c5 < GIMBAL_EPS {
        // q5 = ±π/2: q4 and q6 turn about the same axis. Given q6, column 1 of
        // R_w·Rx(−q6) = Rz(q4)·Ry(−q5)·(0,1,0) = (−sin q4, cos q4, 0) gives q4.
        let q4_for = |q6: f64| {
            let (s6, c6) = trig::sin_cos(q6);
            let m01 = r0.y * c6 - r0.z * s6;
            let m11 = r1.y * c6 - r1.z * s6;
            trig::atan2(-m01, m11)
        };
        let q6 = gimbal_free_angle(q4_for, limits[0], limits[2]);
        let q5 = trig::atan2(r2.x, 0.0);
        return fit3([q4_for(q6), q5, q6], limits);
    }
    let angles = [
        trig::atan2(r1.x, r0.x),
        trig::atan2(r2.x, c5),
        trig::atan2(r2.y, r2.z),
    ];
    let first = fit3(angles, limits);
    if first.1 <= LIMIT_EPS && prefer.is_none() {
        // The common case: the principal branch fits and nothing asks for another.
        return first;
    }
    // [(−r1.x).atan2(−r0.x), r2.x.atan2(−c5), (−r2.y).atan2(−r2.z)], from the first branch.
    let second = [
        opposite(angles[0]),
        supplement(angles[1], r2.x),
        opposite(angles[2]),
    ];
    pick(first, fit3(second, limits), prefer)
}

/// `(−y).atan2(−x)` given `a = y.atan2(x)`: the opposite direction, half a turn away, in
/// `[−π, π]`. The Euler decompositions' second branch is the first's mirror, so it needs no
/// more `atan2` calls (three of the IK's dearest instructions per branch).
fn opposite(a: f64) -> f64 {
    if a > 0.0 { a - PI } else { a + PI }
}

/// `y.atan2(−x)` given `a = y.atan2(x)` for `x ≥ 0`: the mirror through the vertical axis.
fn supplement(a: f64, y: f64) -> f64 {
    if y.is_sign_negative() {
        -PI - a
    } else {
        PI - a
    }
}

/// Twice the area of the triangle with sides `a`, `b`, `c`, accurate for the needle-like
/// triangles of a nearly straight arm (Kahan's form of Heron's formula); from it the sines of
/// the elbow flexion and of the shoulder angle α follow without cancellation.
fn triangle_area2(a: f64, b: f64, c: f64) -> f64 {
    let mut s = [a, b, c];
    s.sort_by(|x, y| y.total_cmp(x));
    let [a, b, c] = s;
    let p = (a + (b + c)) * (c - (a - b)) * (c + (a - b)) * (a + (b - c));
    0.5 * p.max(0.0).sqrt()
}

/// The one-parameter family of arm postures that put the wrist on one goal: the elbow on its
/// circle, parameterised by the swivel angle φ.
#[derive(Clone, Debug)]
pub struct ReachIk<'a> {
    model: &'a ArmModel,
    goal: IkGoal,
    /// Elbow flexion, fixed by the distance.
    q3: f64,
    /// Unit shoulder→wrist direction (anatomical, right arm).
    axis: DVec3,
    /// Circle basis (anatomical, right arm).
    u: DVec3,
    v: DVec3,
    cos_alpha: f64,
    sin_alpha: f64,
    /// Upper-arm frame columns as functions of φ.
    xs: TrigVec,
    ys: TrigVec,
    zs: TrigVec,
    /// Wrist rotation rows `R_w = R_faᵀ·R_h` as functions of φ, for pose goals.
    wrist_rows: Option<[TrigVec; 3]>,
    /// Hand angles used for position goals.
    hand: [f64; 3],
}

impl<'a> ReachIk<'a> {
    /// Outward tilt (rad) of the natural elbow direction from straight down: 20°.
    pub const NATURAL_OUTWARD_TILT: f64 = 20.0 * PI / 180.0;

    /// Sets up the elbow circle for `goal`, or says why it does not exist.
    pub fn new(model: &'a ArmModel, goal: &IkGoal) -> Result<Self, IkError> {
        model.validate().map_err(IkError::InvalidModel)?;
        Self::for_valid_model(model, goal)
    }

    /// [`ReachIk::new`] for a model that has passed [`ArmModel::validate`]: the search sets
    /// up a solver per cell for its query's one model, validated when the query began, and
    /// validating it again each time was a fifth of the set-up.
    pub(crate) fn for_valid_model(model: &'a ArmModel, goal: &IkGoal) -> Result<Self, IkError> {
        let position = goal.position();
        if !position.is_finite() {
            return Err(IkError::NonFiniteGoal);
        }
        let goal_rotation = match goal {
            IkGoal::Position(_) => None,
            IkGoal::Pose { orientation, .. } => {
                let len = orientation.length();
                if !(orientation.is_finite() && len > 1e-9) {
                    return Err(IkError::NonFiniteGoal);
                }
                let local = model.rotation_to_anatomical(*orientation / len);
                Some(DMat3::from_quat(local.normalize()))
            }
        };
        let (l1, l2) = (model.upper_arm, model.forearm);
        let w = model.to_anatomical(position);
        let distance = w.length();
        if !distance.is_finite() {
            return Err(IkError::NonFiniteGoal);
        }
        let scale = l1 + l2;
        let slack = 1e-12 * scale;
        let reach = l1 + l2;
        let min = (l1 - l2).abs();
        if distance > reach + slack {
            return Err(IkError::TooFar { distance, reach });
        }
        if distance < min - slack || distance <= slack {
            return Err(IkError::TooNear {
                distance,
                min: min.max(slack),
            });
        }
        let d = distance.clamp(min, reach);
        let area2 = triangle_area2(l1, l2, d);
        // Elbow flexion: the forearm's angle from the upper arm's line.
        let cos_q3 = ((d * d - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)).clamp(-1.0, 1.0);
        let sin_q3 = (area2 / (l1 * l2)).min(1.0);
        let flex = trig::atan2(sin_q3, cos_q3);
        let lim3 = model.limits[3];
        let q3 = if lim3.contains(flex, LIMIT_EPS) {
            flex
        } else if lim3.contains(-flex, LIMIT_EPS) {
            -flex
        } else {
            return Err(IkError::ElbowLimit { required: flex });
        };
        let q3 = q3.clamp(lim3.lower, lim3.upper);
        // Shoulder angle α between the upper arm and the shoulder–wrist axis.
        let cos_alpha = ((l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d)).clamp(-1.0, 1.0);
        let sin_alpha = (area2 / (l1 * d)).min(1.0);

        let axis = w / distance;
        let down = DVec3::NEG_Z;
        let projected = down - down.dot(axis) * axis;
        let u = if projected.length_squared() > 1e-18 {
            projected.normalize()
        } else {
            // Straight above or below the shoulder: the limit approached from the front.
            let reference = if axis.z < 0.0 { DVec3::NEG_X } else { DVec3::X };
            (reference - reference.dot(axis) * axis).normalize()
        };
        let v = axis.cross(u);

        let sigma = if q3 < 0.0 { -1.0 } else { 1.0 };
        // d(φ) = cos φ·u + sin φ·v.
        let zs = TrigVec {
            a: -sin_alpha * u,
            b: -sin_alpha * v,
            c: -cos_alpha * axis,
        };
        let xs = TrigVec {
            a: -sigma * cos_alpha * u,
            b: -sigma * cos_alpha * v,
            c: sigma * sin_alpha * axis,
        };
        // y_s = σ·n × d = σ(cos φ·v − sin φ·u).
        let ys = TrigVec {
            a: sigma * v,
            b: -sigma * u,
            c: DVec3::ZERO,
        };
        let wrist_rows = goal_rotation.map(|r_h| {
            // M = R_shᵀ·R_h, row i = col_iᵀ·R_h; R_w = Ry(q3)·M.
            let m0 = xs.transform_transposed(&r_h);
            let m1 = ys.transform_transposed(&r_h);
            let m2 = zs.transform_transposed(&r_h);
            let (s3, c3) = trig::sin_cos(q3);
            [
                TrigVec::scale_add(c3, &m0, s3, &m2),
                m1,
                TrigVec::scale_add(-s3, &m0, c3, &m2),
            ]
        });
        let hand = std::array::from_fn(|i| {
            let l = model.limits[4 + i];
            0.0_f64.clamp(l.lower, l.upper)
        });
        Ok(Self {
            model,
            goal: *goal,
            q3,
            axis,
            u,
            v,
            cos_alpha,
            sin_alpha,
            xs,
            ys,
            zs,
            wrist_rows,
            hand,
        })
    }

    /// The goal this family reaches.
    pub fn goal(&self) -> &IkGoal {
        &self.goal
    }

    /// The arm model.
    pub fn model(&self) -> &ArmModel {
        self.model
    }

    /// Elbow flexion `q3` fixed by the shoulder–wrist distance (law of cosines).
    pub fn elbow_flexion(&self) -> f64 {
        self.q3
    }

    /// Whether the goal fixes the hand orientation (a pose goal) or leaves it free.
    pub fn constrains_hand(&self) -> bool {
        self.wrist_rows.is_some()
    }

    /// Builder for position goals: the hand angles `q4..q6` to use instead of zero (clamped
    /// into the limits). Pose goals ignore them.
    pub fn with_hand_angles(mut self, hand: [f64; 3]) -> Self {
        self.set_hand_angles(hand);
        self
    }

    /// [`ReachIk::with_hand_angles`] in place, for the search's cells: the solver is some
    /// 600 bytes, which the builder would move.
    pub fn set_hand_angles(&mut self, hand: [f64; 3]) {
        self.hand = std::array::from_fn(|i| {
            let l = self.model.limits[4 + i];
            if hand[i].is_finite() {
                hand[i].clamp(l.lower, l.upper)
            } else {
                0.0_f64.clamp(l.lower, l.upper)
            }
        });
    }

    /// The elbow circle in world coordinates.
    pub fn elbow_circle(&self) -> ElbowCircle {
        let l1 = self.model.upper_arm;
        let to_world_dir = |d: DVec3| self.model.from_anatomical(d) - self.model.shoulder;
        ElbowCircle {
            centre: self.model.from_anatomical(l1 * self.cos_alpha * self.axis),
            radius: l1 * self.sin_alpha,
            axis: to_world_dir(self.axis),
            u: to_world_dir(self.u),
            v: to_world_dir(self.v),
        }
    }

    /// The elbow centre at swivel `phi`, in world coordinates.
    pub fn elbow_position(&self, phi: f64) -> DVec3 {
        let (s, c) = trig::sin_cos(phi);
        let dir = c * self.u + s * self.v;
        let l1 = self.model.upper_arm;
        self.model
            .from_anatomical(l1 * (self.cos_alpha * self.axis + self.sin_alpha * dir))
    }

    /// The posture at `phi` with the given shoulder/wrist branch preferences, and its total
    /// limit violation (0 within limits).
    fn evaluate(&self, phi: f64, hand: [f64; 3], prefer: Option<&ArmPosture>) -> (ArmPosture, f64) {
        let (s, c) = trig::sin_cos(phi);
        self.evaluate_at(s, c, hand, prefer)
    }

    /// [`Self::evaluate`] at the swivel whose sine and cosine are `s` and `c`.
    fn evaluate_at(
        &self,
        s: f64,
        c: f64,
        hand: [f64; 3],
        prefer: Option<&ArmPosture>,
    ) -> (ArmPosture, f64) {
        let (x, y, z) = (self.xs.at(c, s), self.ys.at(c, s), self.zs.at(c, s));
        let limits = &self.model.limits;
        let prefer_sh = prefer.map(|p| [p.0[0], p.0[1], p.0[2]]);
        let (sh, v_sh) = shoulder_angles(x, y, z, &limits[0..3], prefer_sh);
        let (wr, v_wr) = match &self.wrist_rows {
            None => (hand, 0.0),
            Some(rows) => {
                let prefer_wr = prefer.map(|p| p.wrist_angles());
                wrist_angles(
                    rows[0].at(c, s),
                    rows[1].at(c, s),
                    rows[2].at(c, s),
                    &limits[4..7],
                    prefer_wr,
                )
            }
        };
        (
            ArmPosture([sh[0], sh[1], sh[2], self.q3, wr[0], wr[1], wr[2]]),
            v_sh + v_wr,
        )
    }

    /// Shoulder, elbow, wrist and hand tip (world) of the posture at the swivel whose sine
    /// and cosine are `s` and `c`, with the solver's hand angles, from the elbow circle alone
    /// (no joint angles): what posture culling tests, for a swivel not yet solved. `None` for
    /// pose goals. `elbow` is [`ReachIk::elbow_sin_cos`], taken once for all of a cell's
    /// swivels; the alternatives walk has each swivel's sine and cosine already.
    pub(crate) fn swivel_points_at(&self, s: f64, c: f64, elbow: (f64, f64)) -> Option<[DVec3; 4]> {
        if self.wrist_rows.is_some() {
            return None;
        }
        let (x, z) = (self.xs.at(c, s), self.zs.at(c, s));
        Some(self.model.joint_positions_in_frame(x, z, elbow, self.hand))
    }

    /// Sine and cosine of the elbow flexion, which is the same at every swivel.
    pub(crate) fn elbow_sin_cos(&self) -> (f64, f64) {
        trig::sin_cos(self.q3)
    }

    /// The posture at swivel `phi`, limits not enforced (each angle is taken in the branch and
    /// 2π-representation nearest its limits).
    pub fn posture(&self, phi: f64) -> ArmPosture {
        self.evaluate(phi, self.hand, None).0
    }

    /// The posture at swivel `phi` if it keeps every joint within limits.
    pub fn feasible_posture(&self, phi: f64) -> Option<ArmPosture> {
        let (s, c) = trig::sin_cos(phi);
        self.feasible_posture_at(s, c)
    }

    /// [`ReachIk::feasible_posture`] at the swivel whose sine and cosine are `s` and `c`.
    fn feasible_posture_at(&self, s: f64, c: f64) -> Option<ArmPosture> {
        let (q, violation) = self.evaluate_at(s, c, self.hand, None);
        (violation <= LIMIT_EPS).then(|| self.model.clamp(&q))
    }

    /// Whether the posture at `phi` is within limits; the same verdict as
    /// [`ReachIk::feasible_posture`] away from limit crossings, without computing angles.
    fn fits(&self, phi: f64, shoulder: &[LimitArc; 3], wrist: Option<&[LimitArc; 3]>) -> bool {
        let (s, c) = trig::sin_cos(phi);
        self.fits_at(s, c, shoulder, wrist)
    }

    /// [`ReachIk::fits`] at the swivel whose sine and cosine are `s` and `c`.
    fn fits_at(
        &self,
        s: f64,
        c: f64,
        shoulder: &[LimitArc; 3],
        wrist: Option<&[LimitArc; 3]>,
    ) -> bool {
        if !shoulder_fits(
            self.xs.at(c, s),
            self.ys.at(c, s),
            self.zs.at(c, s),
            shoulder,
        ) {
            return false;
        }
        match (&self.wrist_rows, wrist) {
            (Some(rows), Some(arcs)) => {
                wrist_fits(rows[0].at(c, s), rows[1].at(c, s), rows[2].at(c, s), arcs)
            }
            _ => true,
        }
    }

    /// Candidate swivel angles where some joint meets a limit or a branch can switch.
    fn limit_crossings(&self, roots: &mut Roots, gimbal: &mut Roots) {
        let limits = &self.model.limits;
        let (zx, zy, zz) = (self.zs.x(), self.zs.y(), self.zs.z());
        let (xy, yy) = (self.xs.y(), self.ys.y());
        for theta in [limits[1].lower, limits[1].upper] {
            Trig::combine(1.0, zy, 0.0, zy, -theta.sin()).push_roots(roots);
        }
        for theta in [limits[0].lower, limits[0].upper] {
            let (s, c) = trig::sin_cos(theta);
            Trig::combine(-c, zx, -s, zz, 0.0).push_roots(roots);
        }
        for theta in [limits[2].lower, limits[2].upper] {
            let (s, c) = trig::sin_cos(theta);
            Trig::combine(c, xy, -s, yy, 0.0).push_roots(roots);
        }
        zy.push_gimbal_points(roots, gimbal);
        if let Some([r0, r1, r2]) = &self.wrist_rows {
            let (r00, r10, r20, r21, r22) = (r0.x(), r1.x(), r2.x(), r2.y(), r2.z());
            for theta in [limits[5].lower, limits[5].upper] {
                Trig::combine(1.0, r20, 0.0, r20, -theta.sin()).push_roots(roots);
            }
            for theta in [limits[6].lower, limits[6].upper] {
                let (s, c) = trig::sin_cos(theta);
                Trig::combine(c, r21, -s, r22, 0.0).push_roots(roots);
            }
            for theta in [limits[4].lower, limits[4].upper] {
                let (s, c) = trig::sin_cos(theta);
                Trig::combine(c, r10, -s, r00, 0.0).push_roots(roots);
            }
            r20.push_gimbal_points(roots, gimbal);
        }
    }

    /// The swivel angles at which every joint is within its limits, as sorted, disjoint
    /// intervals (ends exact to 1e-6 rad; in practice to rounding). An interval through ±π
    /// comes as two, `[a, π]` and `[−π, b]`; a feasible gimbal point with infeasible
    /// neighbours comes as `[φ, φ]` (see the module docs).
    pub fn feasible_intervals(&self) -> Vec<SwivelInterval> {
        let mut out = Vec::new();
        self.feasible_intervals_into(&mut out);
        out
    }

    /// [`ReachIk::feasible_intervals`] into a reused buffer (cleared first).
    pub fn feasible_intervals_into(&self, out: &mut Vec<SwivelInterval>) {
        out.clear();
        let mut roots = Roots::new();
        let mut gimbal = Roots::new();
        roots.push(-PI);
        roots.push(PI);
        self.limit_crossings(&mut roots, &mut gimbal);
        let cuts = roots.as_mut_slice();
        cuts.sort_by(f64::total_cmp);
        let limits = &self.model.limits;
        let shoulder_arcs = [0, 1, 2].map(|i| LimitArc::new(limits[i]));
        let wrist_arcs = self
            .wrist_rows
            .is_some()
            .then(|| [4, 5, 6].map(|i| LimitArc::new(limits[i])));
        for pair in cuts.windows(2) {
            let (lo, hi) = (pair[0], pair[1]);
            if hi - lo <= 1e-13 {
                continue;
            }
            if !self.fits(0.5 * (lo + hi), &shoulder_arcs, wrist_arcs.as_ref()) {
                continue;
            }
            match out.last_mut() {
                Some(last) if lo - last.end <= 1e-13 => last.end = hi,
                _ => out.push(SwivelInterval { start: lo, end: hi }),
            }
        }
        // At a gimbal point the two coupled joints share their rotation freely, so it can be
        // feasible while its neighbourhood is not: a single-point interval.
        let mut added = false;
        for &phi in gimbal.as_mut_slice().iter() {
            if out.iter().any(|iv| iv.contains(phi, 1e-12)) {
                continue;
            }
            if self.evaluate(phi, self.hand, None).1 <= LIMIT_EPS {
                out.push(SwivelInterval {
                    start: phi,
                    end: phi,
                });
                added = true;
            }
        }
        if added {
            out.sort_by(|a, b| a.start.total_cmp(&b.start));
        }
    }

    /// The swivel of a posture's elbow on this goal's circle.
    pub fn swivel_of(&self, posture: &ArmPosture) -> f64 {
        self.swivel_in(super::shoulder_x_z(posture))
    }

    /// [`ReachIk::swivel_of`] for a posture whose upper-arm frame is known: the search takes
    /// one parent posture's swivel on each of its children's circles.
    pub(crate) fn swivel_in(&self, frame: UpperArmFrame) -> f64 {
        let (v, u) = self.swivel_direction(frame);
        trig::atan2(v, u)
    }

    /// Sine and cosine of [`ReachIk::swivel_in`], without the round trip through the angle
    /// (the solve fast path).
    fn swivel_sin_cos(&self, frame: UpperArmFrame) -> (f64, f64) {
        let (v, u) = self.swivel_direction(frame);
        let r = (u * u + v * v).sqrt();
        if r > 0.0 && r.is_finite() {
            (v / r, u / r)
        } else {
            trig::sin_cos(trig::atan2(v, u))
        }
    }

    /// The elbow's direction off the shoulder–wrist axis in the circle's `(v, u)` basis,
    /// unnormalised, for a posture with the upper-arm frame `(x_axis, z_axis)`.
    fn swivel_direction(&self, (x_axis, z_axis): UpperArmFrame) -> (f64, f64) {
        // Elbow direction from the shoulder; off the axis it names the swivel directly.
        let elbow = -z_axis;
        let off = elbow - elbow.dot(self.axis) * self.axis;
        let dir = if off.length_squared() > 1e-18 {
            off
        } else {
            // A straight upper arm along the axis: the bending direction names the swivel
            // (the elbow is displaced opposite to where the forearm bends, −x_s).
            let x = -x_axis;
            x - x.dot(self.axis) * self.axis
        };
        (dir.dot(self.v), dir.dot(self.u))
    }

    /// The natural swivel, documented in the module docs.
    pub fn natural_swivel(&self) -> f64 {
        let (s, c) = self.natural_sin_cos();
        trig::atan2(s, c)
    }

    /// Sine and cosine of the natural swivel, without trigonometry (the solve fast path).
    fn natural_sin_cos(&self) -> (f64, f64) {
        let (pu, pv) = (
            NATURAL_ELBOW_DIRECTION.dot(self.u),
            NATURAL_ELBOW_DIRECTION.dot(self.v),
        );
        let r = (pu * pu + pv * pv).sqrt();
        if r > 1e-12 {
            (pv / r, pu / r)
        } else {
            (0.0, 1.0)
        }
    }

    /// Up to `max` feasible swivel angles spaced `spacing` apart, the one nearest `reference`
    /// first, then alternately farther on either side.
    ///
    /// The angles are `reference + k·spacing` (wrapped into `(−π, π]`) that are feasible,
    /// ordered by `|k|` (positive `k` first on ties). A feasible interval too narrow to hold
    /// a grid angle contributes its point nearest `reference` instead, so no posture family is
    /// lost to the spacing. A non-positive or non-finite spacing yields the feasible swivel
    /// nearest `reference` alone.
    pub fn alternatives(&self, reference: f64, spacing: f64, max: usize) -> Vec<f64> {
        if max == 0 || !reference.is_finite() {
            return Vec::new();
        }
        let reference = wrap_angle(reference);
        let intervals = self.feasible_intervals();
        if !(spacing.is_finite() && spacing > 0.0) {
            return nearest_feasible(&intervals, reference)
                .into_iter()
                .collect();
        }
        // (|offset|, offset) candidates, offsets relative to the reference.
        // Each interval piece gives at most `max`; two pieces per interval, rarely more than two
        // intervals: sized once instead of regrown.
        let mut found: Vec<(f64, f64)> = Vec::with_capacity(2 * max.min(16) + 2);
        let kmax = (PI / spacing).floor();
        for iv in &intervals {
            for (lo, hi) in offset_pieces(iv, reference) {
                if lo > hi {
                    continue;
                }
                let k_lo = (lo / spacing).ceil().max(-kmax);
                let k_hi = (hi / spacing).floor().min(kmax);
                if k_lo > k_hi {
                    // No grid angle inside: its point nearest the reference.
                    let o = 0.0_f64.clamp(lo, hi);
                    found.push((o.abs(), o));
                    continue;
                }
                // Grid angles in |k| order from the end nearest zero, at most `max` of them.
                let (near, step) = if k_lo >= 0.0 {
                    (k_lo, 1.0)
                } else if k_hi <= 0.0 {
                    (k_hi, -1.0)
                } else {
                    (0.0, 0.0)
                };
                let mut taken = 0usize;
                if step == 0.0 {
                    // Zero inside: 0, 1, −1, 2, −2, ...
                    let mut k = 0.0;
                    while taken < max && (k <= k_hi || -k >= k_lo) {
                        if k <= k_hi {
                            found.push((k * spacing, k * spacing));
                            taken += 1;
                        }
                        if k > 0.0 && -k >= k_lo && taken < max {
                            found.push((k * spacing, -k * spacing));
                            taken += 1;
                        }
                        k += 1.0;
                    }
                } else {
                    let mut k = near;
                    while taken < max && k >= k_lo && k <= k_hi {
                        found.push(((k * spacing).abs(), k * spacing));
                        taken += 1;
                        k += step;
                    }
                }
            }
        }
        found.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.total_cmp(&a.1)));
        let mut out: Vec<f64> = Vec::with_capacity(max.min(found.len()));
        for (_, offset) in found {
            let phi = wrap_angle(reference + offset);
            if out.iter().all(|p| angle_diff(*p, phi).abs() > 1e-12) {
                out.push(phi);
                if out.len() == max {
                    break;
                }
            }
        }
        out
    }

    /// The feasible postures at [`ReachIk::alternatives`]'s angles, found lazily: the grid
    /// angles `reference + k·spacing` in `|k|` order (positive `k` first on ties) that keep
    /// every joint within limits, then, only once the grid is exhausted, the points of the
    /// feasible intervals too narrow to hold a grid angle, nearest `reference` first; at most
    /// `max` in all.
    ///
    /// The planner wants the first few alternatives of a cell whose first posture is blocked:
    /// a grid angle costs a limit test without angles (a third of an evaluation) plus the
    /// evaluation when it fits, where the feasible intervals cost about ten evaluations.
    /// A spacing finer than [`MIN_WALK_SPACING`] (many grid angles) or not positive takes
    /// `alternatives`'s angles directly. The postures are those of
    /// [`ReachIk::feasible_posture`] at `alternatives(reference, spacing, max)`, in its order,
    /// except that a narrow interval's point comes after every grid angle instead of in order
    /// of its distance from `reference`.
    pub fn alternative_postures(
        &self,
        reference: f64,
        spacing: f64,
        max: usize,
    ) -> AlternativePostures<'_, 'a> {
        self.alternative_postures_within(reference, spacing, max, &LimitArcs::new(self.model))
    }

    /// [`ReachIk::alternative_postures`] with the model's limits already made into `arcs`
    /// ([`LimitArcs::new`] of this solver's model).
    pub(crate) fn alternative_postures_within(
        &self,
        reference: f64,
        spacing: f64,
        max: usize,
        arcs: &LimitArcs,
    ) -> AlternativePostures<'_, 'a> {
        let walk = spacing.is_finite() && spacing >= MIN_WALK_SPACING && reference.is_finite();
        let kmax = if walk { (PI / spacing).floor() } else { 0.0 };
        let rest = (!walk).then(|| {
            let mut rest = self.alternatives(reference, spacing, max);
            rest.reverse();
            rest
        });
        AlternativePostures {
            ik: self,
            reference: wrap_angle(reference),
            spacing,
            max,
            // With a spacing that divides π, `+kmax` and `−kmax` name the same angle.
            kmax_negative: if walk && (TAU - 2.0 * kmax * spacing).abs() <= 1e-12 {
                kmax - 1.0
            } else {
                kmax
            },
            kmax,
            k: 0.0,
            shoulder_arcs: arcs.shoulder,
            wrist_arcs: self.wrist_rows.is_some().then_some(arcs.wrist),
            taken: Vec::with_capacity(max.min(16)),
            rest,
        }
    }

    /// The default solution: nearest `previous`'s swivel when given, else the natural swivel;
    /// moved to the nearest feasible swivel when that one breaks a limit.
    ///
    /// For position goals the hand keeps `previous`'s `q4..q6` (see the module docs). The
    /// returned posture is always within the limits.
    pub fn solve(&self, previous: Option<&ArmPosture>) -> Result<ArmPosture, IkError> {
        self.solve_in(previous, None)
    }

    /// [`ReachIk::solve`] with `previous`'s upper-arm frame given, if known
    /// ([`super::shoulder_x_z`] of it, used only when `previous` is finite): the search
    /// solves each of a node's children from the node's posture.
    pub(crate) fn solve_in(
        &self,
        previous: Option<&ArmPosture>,
        frame: Option<UpperArmFrame>,
    ) -> Result<ArmPosture, IkError> {
        let hand = match (previous, self.wrist_rows.is_some()) {
            (Some(p), false) if p.is_finite() => std::array::from_fn(|i| {
                let l = self.model.limits[4 + i];
                p.0[4 + i].clamp(l.lower, l.upper)
            }),
            _ => self.hand,
        };
        let previous = previous.filter(|p| p.is_finite());
        let (s, c) = match previous {
            Some(p) => self.swivel_sin_cos(frame.unwrap_or_else(|| super::shoulder_x_z(p))),
            None => self.natural_sin_cos(),
        };
        let (q, violation) = self.evaluate_at(s, c, hand, previous);
        if violation <= LIMIT_EPS {
            return Ok(self.model.clamp(&q));
        }
        let phi = trig::atan2(s, c);
        // The preferred swivel breaks a limit: go to the nearest feasible one.
        let intervals = self.feasible_intervals();
        let target = nearest_feasible(&intervals, phi).ok_or(IkError::NoFeasibleSwivel)?;
        let iv = intervals
            .iter()
            .find(|iv| iv.contains(target, 0.0))
            .copied()
            .unwrap_or(SwivelInterval {
                start: target,
                end: target,
            });
        // The end itself sits on a limit; step a hair inside so rounding cannot fall out.
        let nudge = (0.5 * iv.width()).min(1e-9);
        let inside = if target <= iv.start {
            target + nudge
        } else if target >= iv.end {
            target - nudge
        } else {
            target
        };
        for candidate in [inside, target] {
            let (q, violation) = self.evaluate(candidate, hand, previous);
            if violation <= LIMIT_EPS {
                return Ok(self.model.clamp(&q));
            }
        }
        Err(IkError::NoFeasibleSwivel)
    }
}

/// The finest spacing at which [`ReachIk::alternative_postures`] walks the grid (at most 125
/// angles) before computing the feasible intervals.
pub const MIN_WALK_SPACING: f64 = 0.05;

/// The iterator of [`ReachIk::alternative_postures`].
#[derive(Clone, Debug)]
pub struct AlternativePostures<'r, 'a> {
    ik: &'r ReachIk<'a>,
    reference: f64,
    spacing: f64,
    max: usize,
    kmax: f64,
    kmax_negative: f64,
    /// The next grid offset in the order 0, 1, −1, 2, −2, …
    k: f64,
    shoulder_arcs: [LimitArc; 3],
    wrist_arcs: Option<[LimitArc; 3]>,
    /// The swivel angles yielded so far.
    taken: Vec<f64>,
    /// Once the grid is exhausted: `alternatives`'s angles not yet tried, reversed.
    rest: Option<Vec<f64>>,
}

impl AlternativePostures<'_, '_> {
    fn next_grid_angle(&mut self) -> Option<f64> {
        while self.k.abs() <= self.kmax {
            let k = self.k;
            self.k = if k > 0.0 { -k } else { 1.0 - k };
            if k >= 0.0 || -k <= self.kmax_negative {
                return Some(wrap_angle(self.reference + k * self.spacing));
            }
        }
        None
    }
}

impl AlternativePostures<'_, '_> {
    /// The next alternative, or `Err(phi)` for a swivel that `skip` ruled out before it was
    /// solved: it still counts towards `max`, as the planner asks for the first few swivels
    /// nearest its reference, culled or not.
    /// `skip` is given each swivel's angle, sine and cosine, which the walk has taken once
    /// for its limit test and its posture, and whether it is the reference itself (the
    /// grid's first angle), which a caller that solved the reference already may skip.
    pub(crate) fn next_unless(
        &mut self,
        mut skip: impl FnMut(f64, f64, f64, bool) -> bool,
    ) -> Option<Result<ArmPosture, f64>> {
        while self.taken.len() < self.max {
            let (phi, s, c, at_reference) = match &mut self.rest {
                None => {
                    let at_reference = self.k == 0.0;
                    match self.next_grid_angle() {
                        Some(phi) => {
                            let (s, c) = trig::sin_cos(phi);
                            if !self
                                .ik
                                .fits_at(s, c, &self.shoulder_arcs, self.wrist_arcs.as_ref())
                            {
                                continue;
                            }
                            (phi, s, c, at_reference)
                        }
                        None => {
                            let mut rest =
                                self.ik.alternatives(self.reference, self.spacing, self.max);
                            rest.reverse();
                            self.rest = Some(rest);
                            continue;
                        }
                    }
                }
                Some(rest) => {
                    let phi = rest.pop()?;
                    if self
                        .taken
                        .iter()
                        .any(|t| angle_diff(*t, phi).abs() <= 1e-12)
                    {
                        continue;
                    }
                    let (s, c) = trig::sin_cos(phi);
                    (phi, s, c, false)
                }
            };
            if skip(phi, s, c, at_reference) {
                self.taken.push(phi);
                return Some(Err(phi));
            }
            if let Some(q) = self.ik.feasible_posture_at(s, c) {
                self.taken.push(phi);
                return Some(Ok(q));
            }
        }
        None
    }
}

impl Iterator for AlternativePostures<'_, '_> {
    type Item = ArmPosture;

    fn next(&mut self) -> Option<ArmPosture> {
        self.next_unless(|_, _, _, _| false)
            .map(|swivel| swivel.expect("nothing is skipped"))
    }
}

/// An interval in offsets from `reference`, split where the offset wraps past π (the second
/// piece empty, `lo > hi`, when it does not).
fn offset_pieces(iv: &SwivelInterval, reference: f64) -> [(f64, f64); 2] {
    let start = angle_diff(iv.start, reference);
    let end = start + iv.width();
    if end > PI {
        [(start, PI), (-PI, end - TAU)]
    } else {
        [(start, end), (1.0, 0.0)]
    }
}

/// The feasible swivel nearest `phi` (circularly): `phi` itself when inside an interval, else
/// the nearest interval end.
fn nearest_feasible(intervals: &[SwivelInterval], phi: f64) -> Option<f64> {
    nearest_feasible_within(intervals, phi, 0.0)
}

/// `phi` if it lies in one of `intervals`, or else the feasible swivel nearest it moved
/// `inset` into its interval (at most to the interval's middle), so that a posture made
/// there keeps clear of the joint limit that ends the interval; `None` when no swivel is
/// feasible.
pub(crate) fn nearest_feasible_within(
    intervals: &[SwivelInterval],
    phi: f64,
    inset: f64,
) -> Option<f64> {
    let phi = wrap_angle(phi);
    let mut best: Option<(f64, f64)> = None;
    for iv in intervals {
        if iv.contains(phi, 0.0) {
            return Some(phi);
        }
        let inset = inset.min(0.5 * iv.width());
        for (end, inside) in [(iv.start, iv.start + inset), (iv.end, iv.end - inset)] {
            let d = angle_diff(end, phi).abs();
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, inside));
            }
        }
    }
    best.map(|(_, inside)| inside)
}

impl ArmModel {
    /// One IK solve with the default rule of [`ReachIk::solve`].
    pub fn solve_ik(
        &self,
        goal: &IkGoal,
        previous: Option<&ArmPosture>,
    ) -> Result<ArmPosture, IkError> {
        ReachIk::new(self, goal)?.solve(previous)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::ArmSide;
    use crate::random::SplitMix64;

    /// A random point within 0.5 m of `arm`'s shoulder on each axis: goals in and out of reach.
    fn near_shoulder(arm: &ArmModel, rng: &mut SplitMix64) -> DVec3 {
        arm.shoulder
            + DVec3::new(
                rng.range(-0.5, 0.5),
                rng.range(-0.5, 0.5),
                rng.range(-0.5, 0.5),
            )
    }

    #[test]
    fn second_euler_branch_angles_match_their_own_atan2() {
        let mut rng = SplitMix64::new(17);
        let same = |a: f64, b: f64| angle_diff(a, b).abs() < 1e-12;
        for _ in 0..10_000 {
            let (y, x) = (rng.range(-2.0, 2.0), rng.range(-2.0, 2.0));
            let a = y.atan2(x);
            assert!(same(opposite(a), (-y).atan2(-x)), "{y} {x}");
            let c = x.abs();
            assert!(same(supplement(y.atan2(c), y), y.atan2(-c)), "{y} {c}");
        }
        for (y, x) in [
            (0.0, 1.0),
            (-0.0, 1.0),
            (0.0, -1.0),
            (1.0, 0.0),
            (-1.0, 0.0),
        ] {
            assert!(
                same(opposite(f64::atan2(y, x)), f64::atan2(-y, -x)),
                "{y} {x}"
            );
        }
        assert!(same(
            supplement(f64::atan2(-0.0, 1.0), -0.0),
            f64::atan2(-0.0, -1.0)
        ));
    }

    #[test]
    fn wrap_angle_maps_into_the_half_open_circle() {
        for a in [-7.0, -PI, -1.0, 0.0, 1.0, PI, 4.0, 100.0] {
            let w = wrap_angle(a);
            assert!(w > -PI && w <= PI, "{a} -> {w}");
            assert!(((a - w) / TAU - ((a - w) / TAU).round()).abs() < 1e-12);
        }
    }

    #[test]
    fn a_swivel_outside_every_interval_moves_inside_the_nearest_by_the_inset() {
        let intervals = [
            SwivelInterval {
                start: -2.0,
                end: -1.0,
            },
            SwivelInterval {
                start: 0.5,
                end: 0.52,
            },
        ];
        // Inside: unchanged, also when given unwrapped.
        assert_eq!(nearest_feasible_within(&intervals, -1.5, 0.05), Some(-1.5));
        assert!(
            (nearest_feasible_within(&intervals, -1.5 + TAU, 0.05).unwrap() + 1.5).abs() < 1e-12
        );
        // Nearest end -1.0, moved 0.05 inside.
        assert_eq!(nearest_feasible_within(&intervals, -0.8, 0.05), Some(-1.05));
        // Nearest end 0.52 of an interval 0.02 wide: to its middle, not past it.
        assert!((nearest_feasible_within(&intervals, 1.0, 0.05).unwrap() - 0.51).abs() < 1e-12);
        // Across ±π: 3.0 is 1.28 from -2.0 the short way round, nearer than 0.52 (2.48).
        assert_eq!(nearest_feasible_within(&intervals, 3.0, 0.05), Some(-1.95));
        // No inset: the end itself, as `nearest_feasible` gives it.
        assert_eq!(nearest_feasible(&intervals, -0.8), Some(-1.0));
        assert_eq!(nearest_feasible_within(&[], 0.3, 0.05), None);
    }

    #[test]
    fn fit_picks_the_representative_inside_the_limits() {
        let l = JointLimit::new(-1.0, 3.1);
        assert_eq!(fit(0.5, l), (0.5, 0.0));
        let (a, v) = fit(3.0 - TAU, l);
        assert!((a - 3.0).abs() < 1e-12 && v == 0.0);
        let (_, v) = fit(-2.0, l);
        assert!((v - 1.0).abs() < 1e-12);
    }

    #[test]
    fn trig_roots_solve_the_equation() {
        let t = Trig {
            a: 0.3,
            b: -0.7,
            c: 0.2,
        };
        let mut r = Roots::new();
        t.push_roots(&mut r);
        assert_eq!(r.len, 2);
        for phi in r.as_mut_slice() {
            let (s, c) = phi.sin_cos();
            assert!(t.at(c, s).abs() < 1e-14);
        }
    }

    #[test]
    fn natural_elbow_direction_is_down_tilted_twenty_degrees_out() {
        let (s, c) = ReachIk::NATURAL_OUTWARD_TILT.sin_cos();
        assert!(NATURAL_ELBOW_DIRECTION.abs_diff_eq(DVec3::new(0.0, -s, -c), 1e-15));
    }

    #[test]
    fn swivel_points_are_the_joint_positions_of_the_solved_swivel() {
        let mut rng = SplitMix64::new(29);
        let mut compared = 0;
        for side in [ArmSide::Right, ArmSide::Left] {
            let arm = ArmModel::human(side).with_shoulder(DVec3::new(0.1, -0.2, 1.4));
            for i in 0..400 {
                let goal = near_shoulder(&arm, &mut rng);
                let Ok(mut ik) = ReachIk::new(&arm, &IkGoal::Position(goal)) else {
                    continue;
                };
                if i % 2 == 1 {
                    // A turned hand takes the full hand direction.
                    ik.set_hand_angles([rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), 0.3]);
                }
                for k in 0..16 {
                    let phi = -PI + TAU * (f64::from(k) + rng.range(0.0, 1.0)) / 16.0;
                    let Some(q) = ik.feasible_posture(phi) else {
                        continue;
                    };
                    let (s, c) = trig::sin_cos(phi);
                    let points = ik
                        .swivel_points_at(s, c, ik.elbow_sin_cos())
                        .expect("a position goal");
                    for (a, b) in points.into_iter().zip(arm.joint_positions(&q)) {
                        assert!(
                            a.abs_diff_eq(b, 1e-9),
                            "{side:?} {goal} φ {phi}: {a} vs {b}"
                        );
                    }
                    compared += 1;
                }
            }
        }
        assert!(compared > 1000, "only {compared} swivels compared");
        let arm = ArmModel::human(ArmSide::Right);
        let pose = IkGoal::Pose {
            position: DVec3::new(0.3, -0.2, -0.3),
            orientation: DQuat::IDENTITY,
        };
        let ik = ReachIk::new(&arm, &pose).unwrap();
        assert_eq!(
            ik.swivel_points_at(0.0, 1.0, ik.elbow_sin_cos()),
            None,
            "pose goals turn the hand per swivel"
        );
    }

    /// The walk tells its caller which swivel is the reference itself, the one a caller that
    /// solved the nearest solution already may skip: the first grid angle when it keeps the
    /// limits, and no other.
    #[test]
    fn the_walk_names_its_reference_swivel_once_and_first() {
        let mut rng = SplitMix64::new(43);
        let arm = ArmModel::human(ArmSide::Right).with_shoulder(DVec3::new(0.1, -0.2, 1.4));
        let arcs = LimitArcs::new(&arm);
        let (mut flagged, mut unflagged) = (0, 0);
        for _ in 0..600 {
            let Ok(ik) = ReachIk::new(&arm, &IkGoal::Position(near_shoulder(&arm, &mut rng)))
            else {
                continue;
            };
            let reference = rng.range(-PI, PI);
            let mut seen = Vec::new();
            let mut walk = ik.alternative_postures_within(reference, 0.25, 7, &arcs);
            while walk
                .next_unless(|phi, _, _, at_reference| {
                    seen.push((phi, at_reference));
                    false
                })
                .is_some()
            {}
            let first_fits = ik.feasible_posture(reference).is_some();
            for (i, &(phi, at_reference)) in seen.iter().enumerate() {
                let is_reference = i == 0 && first_fits;
                assert_eq!(at_reference, is_reference, "{reference}: {i}th, {phi}");
                if is_reference {
                    assert!(angle_diff(phi, reference).abs() < 1e-12);
                }
            }
            flagged += usize::from(first_fits && !seen.is_empty());
            unflagged += usize::from(!first_fits && !seen.is_empty());
        }
        assert!(flagged > 100 && unflagged > 20, "{flagged} / {unflagged}");
    }

    /// The search makes its model's arcs once and asks every cell's solver for its
    /// alternatives with them: what it gets must still be what
    /// [`ReachIk::alternative_postures`] promises (the feasible postures at `alternatives`'s
    /// angles, grid angles first), for position goals (shoulder arcs) and pose goals (wrist
    /// arcs too).
    #[test]
    fn alternatives_with_arcs_made_once_per_model_are_the_feasible_postures_grid_first() {
        let mut rng = SplitMix64::new(41);
        let (spacing, max) = (0.25, 7);
        let mut compared = 0;
        for side in [ArmSide::Right, ArmSide::Left] {
            let arm = ArmModel::human(side).with_shoulder(DVec3::new(0.1, -0.2, 1.4));
            let arcs = LimitArcs::new(&arm);
            for i in 0..600 {
                let position = near_shoulder(&arm, &mut rng);
                let goal = if i % 3 == 0 {
                    let axis = DVec3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), 1.0);
                    let angle = rng.range(-2.0, 2.0);
                    IkGoal::Pose {
                        position,
                        orientation: DQuat::from_axis_angle(axis.normalize(), angle),
                    }
                } else {
                    IkGoal::Position(position)
                };
                let Ok(ik) = ReachIk::new(&arm, &goal) else {
                    continue;
                };
                let reference = rng.range(-PI, PI);
                let on_grid = |phi: f64| {
                    let offset = (phi - reference + PI).rem_euclid(TAU) - PI;
                    (offset - (offset / spacing).round() * spacing).abs() < 1e-9
                };
                let (grid, narrow): (Vec<f64>, Vec<f64>) = ik
                    .alternatives(reference, spacing, 10_000)
                    .into_iter()
                    .partition(|p| on_grid(*p));
                let want: Vec<ArmPosture> = grid
                    .into_iter()
                    .chain(narrow)
                    .filter_map(|phi| ik.feasible_posture(phi))
                    .take(max)
                    .collect();
                let got: Vec<ArmPosture> = ik
                    .alternative_postures_within(reference, spacing, max, &arcs)
                    .collect();
                assert_eq!(got.len(), want.len(), "{side:?} {goal:?}");
                for (g, w) in got.iter().zip(&want) {
                    assert!(
                        g.max_abs_diff(w) < 1e-12,
                        "{side:?} {goal:?}: {g:?} against {w:?}"
                    );
                }
                compared += got.len();
            }
        }
        assert!(compared > 2000, "only {compared} postures compared");
    }

    #[test]
    fn elbow_circle_puts_phi_zero_lowest() {
        let arm = ArmModel::human(ArmSide::Right);
        let ik = ReachIk::new(&arm, &IkGoal::Position(DVec3::new(0.4, -0.1, -0.1))).unwrap();
        let low = ik.elbow_position(0.0).z;
        for i in 1..64 {
            let phi = -PI + TAU * i as f64 / 64.0;
            assert!(ik.elbow_position(phi).z >= low - 1e-12);
        }
    }
}
