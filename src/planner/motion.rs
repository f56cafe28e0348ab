//! Collision checks of postures and of the motions between them, through the asynchronous
//! [`CollisionBackend`] interface.
//!
//! ## Why a motion check is rigorous
//! Between two postures the arm moves by linear interpolation in joint space. Every point of
//! the arm moves at most `Σ |Δq_i| · ρ_i`, where `ρ_i` bounds the distance from joint `i`'s axis
//! to any point of the chain it moves (capsule radius included; the bound holds for any
//! configuration because it bounds the distance from the joint centre, which lies on the axis).
//! If a posture is free with the capsules inflated by the safety margin `m`, every point of the
//! *real* arm is at least `m` (plus any measured clearance `c`) from every obstacle: the arm may
//! move by that much, its *cover*, and stay free. An interval of the motion is proven free when
//! the covers of its two end samples add up to at least the interval's displacement bound, since
//! every intermediate posture is then within its cover of one of the ends. Without clearances
//! (depth backends) this is uniform sampling at `2m` of displacement, which also absorbs a depth
//! backend's small false negatives (penetrations shallower than `m`); with the exact backend's
//! clearances, open space is proven free with a handful of samples.
//!
//! The certificate is kept per link: each link's displacement is bounded only by the joints
//! that move it (the upper arm by the shoulder, the forearm by the shoulder and elbow — the
//! pronation twist leaves its capsule in place — the hand by all), with the shoulder's lever
//! arm on the forearm and hand shrunk to the shoulder–wrist distance the swept elbow angle
//! allows, and covered by that link's own clearance when the backend reports per-link
//! clearances ([`crate::collision::CollisionVerdict::link_clearance`]). The upper arm, which
//! hugs the torso but barely moves, then no longer forces the whole arm to fine samples.
//!
//! The joint-rate bound above is 2–3× the links' real travel on the shared scenes' steps: the
//! shoulder joints turn a lot and partly cancel. Between two samples whose joint positions are
//! known, a second bound is then used where it is smaller: each point of a link's axis stays
//! within `deviation` of the chord between its two sampled positions
//! ([`MotionBound::chord_deviations`], shrinking with the square of the interval), so it moves
//! at most `chord + 2·deviation` in all. The axis is what counts: a link's clearance is the
//! distance from its axis to the obstacles less its radius, so an axis that moved by less than
//! the cover keeps the real capsule free.
//!
//! A cover is room in every direction, yet near an obstacle a link mostly slides along it,
//! and keeps its distance while it moves farther than its covers add up to. So before an
//! interval that its covers leave unproven is sampled more finely, each unproven link's swept
//! volume is tested at once, where the backend has exact geometry
//! ([`CheckBroker::set_hull_checks`]): every chord a point of the axis moves along joins a
//! point of the axis at one end to the same point at the other, so it lies in the convex hull
//! of the two axes, and the axis strays from its chord by at most its deviation; the hull
//! grown by the radius, the margin and that deviation therefore holds the moving capsule, and
//! one GJK query per nearby obstacle ([`CollisionBackend::hull_clear`]) proves the interval
//! free.
//!
//! ## Why a broker
//! The search never calls the backend directly: it asks the [`CheckBroker`] for verdicts by
//! posture. The broker queues what it does not know, submits at most `max_in_flight` checks,
//! and files verdicts when the backend delivers them, a frame or three later for a GPU backend,
//! at once for a CPU one. Verdicts are cached by posture (its exact bit pattern: IK is
//! deterministic, so the same cell and swivel give the same posture) for as long as the
//! backend's epoch is unchanged, which lets a retargeted query reuse what was checked.

use std::collections::VecDeque;
use std::collections::hash_map::Entry;

use bevy::math::DVec3;

use crate::arm::trig::sin_cos;
use crate::arm::{ArmModel, ArmPosture};
use crate::collision::{ArmCapsules, ArmLink, CheckId, CollisionBackend, CollisionVerdict};

use super::grid::FastMap;

/// A posture's exact bit pattern, the key of the verdict cache.
pub type PostureKey = [u64; 7];

/// The cache key of a posture.
pub fn posture_key(q: &ArmPosture) -> PostureKey {
    // `+ 0.0` folds −0 into +0 so that the two spell one key.
    std::array::from_fn(|i| (q.0[i] + 0.0).to_bits())
}

/// How far (m) a joint change can move any point of the arm: the `ρ_i` of the module docs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionBound {
    rho: [f64; 7],
    /// Per link (upper arm, forearm, hand), the lever arm of each joint on that link alone:
    /// zero for the joints that do not move it.
    link_rho: [[f64; 7]; 3],
    /// Upper arm, forearm, hand lengths and the link radius.
    lengths: [f64; 4],
    /// Whether the three shoulder joints are bounded together by the norm of their combined
    /// angular velocity (see [`MotionBound::with_coupled_shoulder`]) rather than by the sum
    /// of their rates.
    coupled_shoulder: bool,
}

impl MotionBound {
    /// The lever arms of `model`: the three shoulder joints move the whole arm, the elbow the
    /// forearm and hand, pronation (about the forearm's own axis) and the two wrist joints only
    /// the hand.
    pub fn new(model: &ArmModel) -> Self {
        let r = model.link_radius;
        let whole = model.upper_arm + model.forearm + model.hand + r;
        let from_elbow = model.forearm + model.hand + r;
        let hand = model.hand + r;
        let upper = model.upper_arm + r;
        let to_wrist = model.upper_arm + model.forearm + r;
        let fore = model.forearm + r;
        Self {
            rho: [whole, whole, whole, from_elbow, hand, hand, hand],
            link_rho: [
                // The upper arm moves only with the shoulder.
                [upper, upper, upper, 0.0, 0.0, 0.0, 0.0],
                // The forearm with the shoulder and the elbow; pronation twists it about its
                // own axis, which leaves its capsule where it is.
                [to_wrist, to_wrist, to_wrist, fore, 0.0, 0.0, 0.0],
                [whole, whole, whole, from_elbow, hand, hand, hand],
            ],
            lengths: [model.upper_arm, model.forearm, model.hand, r],
            coupled_shoulder: false,
        }
    }

    /// Builder: bound the shoulder's three joints together.
    ///
    /// They all turn about axes through the shoulder centre, so together they turn the arm
    /// with one angular velocity `Ω = q̇0·ω0 + q̇1·ω1 + q̇2·ω2`, and a point at distance `ρ`
    /// from the shoulder moves at most `|Ω|·ρ`. For the format's `Ry(−q0)·Rx(−q1)·Rz(q2)`
    /// the axes are `ω0 = −y`, `ω1 = Ry(−q0)·(−x)` and `ω2 = Ry(−q0)·Rx(−q1)·z`: `ω1` is
    /// perpendicular to both others and `ω0·ω2 = −sin q1`, so
    /// `|Ω|² ≤ q̇0² + q̇1² + q̇2² + 2|q̇0·q̇2|·max|sin q1|` over the motion — never more than
    /// the sum `|q̇0| + |q̇1| + |q̇2|` the uncoupled bound uses, and up to √3 times less.
    pub fn with_coupled_shoulder(mut self, on: bool) -> Self {
        self.coupled_shoulder = on;
        self
    }

    /// The shoulder joints' combined "rate" over the motion `a → b`: the factor their lever
    /// arm is multiplied by (the sum of `|Δq_i|`, or `|Ω|` when coupled).
    fn shoulder_rate(&self, a: &ArmPosture, b: &ArmPosture) -> f64 {
        let d: [f64; 3] = std::array::from_fn(|i| (a.0[i] - b.0[i]).abs());
        let sum = d[0] + d[1] + d[2];
        if !self.coupled_shoulder {
            return sum;
        }
        let (lo, hi) = (a.0[1].min(b.0[1]), a.0[1].max(b.0[1]));
        // max |sin| over [lo, hi]: 1 if a multiple of π/2 with |sin| = 1 lies inside.
        let half_pi = std::f64::consts::FRAC_PI_2;
        let k = ((lo - half_pi) / std::f64::consts::PI).ceil();
        let peak = half_pi + k * std::f64::consts::PI;
        let max_sin = if peak <= hi {
            1.0
        } else {
            sin_cos(lo).0.abs().max(sin_cos(hi).0.abs())
        };
        let coupled = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2] + 2.0 * d[0] * d[2] * max_sin)
            .max(0.0)
            .sqrt();
        // Float safety: never above the uncoupled bound.
        coupled.min(sum)
    }

    /// Upper bounds on each link's displacement (upper arm, forearm, hand) along the straight
    /// joint-space motion from `a` to `b`: each counts only the joints that move that link.
    ///
    /// The shoulder joints' lever arms on the forearm and hand follow the elbow: the
    /// shoulder–wrist distance is `√(u² + f² + 2uf·cos q3)` (the chain has no offsets), so over
    /// the motion it is at most that with the largest `cos q3` of the swept elbow interval; a
    /// bent elbow brings the wrist and hand closer to the shoulder's axes.
    pub fn link_displacements(&self, a: &ArmPosture, b: &ArmPosture) -> [f64; 3] {
        let [u, f, h, r] = self.lengths;
        let (lo, hi) = (a.0[3].min(b.0[3]), a.0[3].max(b.0[3]));
        let tau = std::f64::consts::TAU;
        let max_cos = if (lo / tau).ceil() * tau <= hi {
            1.0
        } else {
            sin_cos(lo).1.max(sin_cos(hi).1)
        };
        let shoulder_wrist = (u * u + f * f + 2.0 * u * f * max_cos).max(0.0).sqrt();
        // Never above the configuration-free lever arms (float safety).
        let fore_arm = (u.max(shoulder_wrist) + r).min(self.link_rho[1][0]);
        let hand_arm = (shoulder_wrist + h + r).min(self.link_rho[2][0]);
        let shoulder_arm = [self.link_rho[0][0], fore_arm, hand_arm];
        let shoulder = self.shoulder_rate(a, b);
        std::array::from_fn(|l| {
            shoulder * shoulder_arm[l]
                + (3..7)
                    .map(|i| (a.0[i] - b.0[i]).abs() * self.link_rho[l][i])
                    .sum::<f64>()
        })
    }

    /// Per link (upper arm, forearm, hand), a bound on how far any point of the link's *axis*
    /// strays from its chord (the straight line between where it is at `a` and at `b`) along
    /// the straight joint-space motion from `a` to `b`; over a part of the motion a fraction
    /// `h` long, the bound shrinks with `h²`.
    ///
    /// Why it holds: with the joints moving at constant rates `d_i = |Δq_i|`, a point `p` of
    /// the chain has `p'' = Σ_ij Δq_i Δq_j ∂²p/∂q_i∂q_j`, and a curve with `|p''| ≤ M` strays
    /// at most `M/8` from its chord. With `ω_k` joint `k`'s unit axis through its centre `c_k`,
    /// `∂p/∂q_k = ω_k × (p − c_k)`; turning a proximal joint `i < j` turns `ω_j`, `c_j` and `p`
    /// together, so `∂²p/∂q_i∂q_j = (ω_i × ω_j) × (p − c_j) + ω_j × (ω_i × (p − c_j))`, at most
    /// `2ρ_j`, and `∂²p/∂q_j² = ω_j × (ω_j × (p − c_j))`, at most `ρ_j`, where `ρ_j` is the
    /// farthest the link's axis gets from `c_j`. Hence
    /// `M ≤ Σ_j d_j² ρ_j + 4 Σ_{i<j} d_i d_j ρ_j`, at most half the `2ρ_max(Σ d_i)²` of bounding
    /// every term by the farthest joint, since the distal joints' centres (elbow, wrist) are
    /// near the links they move. Only the joints that move the link's axis count: the upper
    /// arm's axis turns with `q0`, `q1` alone (`q2` spins it about itself), the forearm's with
    /// `q0..q3` (pronation spins it about itself), the hand with all seven; the shoulder's three
    /// axes meet at the shoulder, the elbow's is at the elbow, and pronation's axis and the two
    /// wrist axes pass through the wrist. A point of the axis is a blend of its two ends, so
    /// its distance from any centre is at most the larger of theirs.
    pub fn chord_deviations(&self, a: &ArmPosture, b: &ArmPosture) -> [f64; 3] {
        let [u, f, h, _] = self.lengths;
        let d: [f64; 7] = std::array::from_fn(|i| (a.0[i] - b.0[i]).abs());
        // `joints`: proximal first, each with its lever `ρ_j` on the link's axis.
        let bound = |joints: &[(usize, f64)]| {
            let (mut m, mut before) = (0.0, 0.0);
            for &(j, rho) in joints {
                m += d[j] * (d[j] + 4.0 * before) * rho;
                before += d[j];
            }
            m / 8.0
        };
        let (fore, whole) = (u + f, u + f + h);
        let each = [
            bound(&[(0, u), (1, u)]),
            bound(&[(0, fore), (1, fore), (2, fore), (3, f)]),
            bound(&[
                (0, whole),
                (1, whole),
                (2, whole),
                (3, f + h),
                (4, h),
                (5, h),
                (6, h),
            ]),
        ];
        // The shoulder as one ball joint: `p = R·x` with `x` the point in the upper-arm frame,
        // so `p'' = Ω'×p + Ω×(Ω×p) + 2Ω×(R·x') + R·x''`. `|Ω|` is the shoulder rate (coupled
        // when so configured), and `Ω' = Σ_{i<j} q̇_i q̇_j ω_i×ω_j` has `|Ω'| ≤ d0·d1 + d0·d2
        // + d1·d2`; `x'` and `x''` are the distal joints' alone, bounded as above.
        let omega = self.shoulder_rate(a, b);
        let omega_dot = d[0] * d[1] + d[0] * d[2] + d[1] * d[2];
        let ball = |rho: f64, x1: f64, x2: f64| {
            (rho * (omega * omega + omega_dot) + 2.0 * omega * x1 + x2) / 8.0
        };
        let hand_x1 = d[3] * (f + h) + (d[4] + d[5] + d[6]) * h;
        let hand_x2 = bound(&[(3, f + h), (4, h), (5, h), (6, h)]) * 8.0;
        let together = [
            ball(u, 0.0, 0.0),
            ball(fore, d[3] * f, d[3] * d[3] * f),
            ball(whole, hand_x1, hand_x2),
        ];
        // Both bounds hold; the smaller is used.
        std::array::from_fn(|l| each[l].min(together[l]))
    }

    /// Upper bound on the displacement of any point of the arm along the straight joint-space
    /// motion from `a` to `b`.
    pub fn displacement(&self, a: &ArmPosture, b: &ArmPosture) -> f64 {
        (0..7).map(|i| (a.0[i] - b.0[i]).abs() * self.rho[i]).sum()
    }
}

/// What the broker knows about one posture at the checking radius.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Verdict {
    /// Free: the real arm may move this far (m) and stay free (see the module docs).
    Free {
        /// The posture's cover (m).
        cover: f64,
    },
    /// Colliding at the checking radius.
    Blocked,
}

impl Verdict {
    /// Whether the posture is free.
    pub fn is_free(&self) -> bool {
        matches!(self, Self::Free { .. })
    }

    /// The cover, zero when blocked.
    pub fn cover(&self) -> f64 {
        match self {
            Self::Free { cover } => *cover,
            Self::Blocked => 0.0,
        }
    }
}

/// Float slack taken off measured clearances: capsules are checked in `f32`.
const CLEARANCE_SLACK: f64 = 1e-5;

/// Added to the radius of a hull test (m): the link's joint positions are rounded to `f32`
/// for the backend, and the hull's corners moved into each obstacle's frame in `f32`.
const HULL_SLACK: f64 = 1e-5;

/// Which capsule radius a check uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CheckRadius {
    /// The model's radius plus the safety margin: every planned posture.
    Inflated,
    /// The model's own radius: whether a start posture really collides.
    Real,
}

/// The verdict cache's key: a posture's bits and the radius it is checked at.
///
/// Hashed word by word and compared without a library call: the derived impls of a
/// `([u64; 7], CheckRadius)` hash the 56 bytes through the byte-slice path and compare them
/// with `memcmp`, which was half the cost of a lookup, and motion checks look up every sample
/// at least once per poll.
#[derive(Clone, Copy, Debug)]
struct CacheKey {
    bits: PostureKey,
    radius: CheckRadius,
}

impl CacheKey {
    fn new(q: &ArmPosture, radius: CheckRadius) -> Self {
        Self {
            bits: posture_key(q),
            radius,
        }
    }
}

impl PartialEq for CacheKey {
    fn eq(&self, other: &Self) -> bool {
        let mut differ = 0;
        for (a, b) in self.bits.iter().zip(&other.bits) {
            differ |= a ^ b;
        }
        differ == 0 && self.radius == other.radius
    }
}

impl Eq for CacheKey {}

impl std::hash::Hash for CacheKey {
    fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
        for word in self.bits {
            state.write_u64(word);
        }
        state.write_u64(self.radius as u64);
    }
}

/// A filed verdict with each link's own cover and the joint positions it was checked at.
type CachedVerdict = (Verdict, [f64; 3], [DVec3; 4]);

/// Turns backend verdicts into [`Verdict`]s, queues and submits checks, caches results.
#[derive(Clone, Debug)]
pub struct CheckBroker {
    model: ArmModel,
    margin: f64,
    max_in_flight: usize,
    epoch: Option<u64>,
    /// Verdicts with each link's own cover (all the verdict's cover when the backend measured
    /// no per-link clearance; zero when blocked) and the joint positions the check was made
    /// at (which motion checks reuse for their chords); `None` while the check is queued or
    /// in flight, so that nothing is submitted twice (one map, one hash per lookup).
    cache: FastMap<CacheKey, Option<CachedVerdict>>,
    /// Postures asked for and not yet submitted.
    queue: VecDeque<(CacheKey, ArmPosture)>,
    in_flight: FastMap<CheckId, (CacheKey, [DVec3; 4])>,
    arrived: Vec<(CheckId, CollisionVerdict)>,
    /// Most unknown samples one [`MotionCheck::poll`] asks for at once (see
    /// [`CheckBroker::set_request_batch`]).
    request_batch: usize,
    /// Checks submitted so far (the planner's statistics).
    pub submitted: usize,
    /// Whether postures whose joint balls overlap an obstacle are filed as blocked without a
    /// check (see [`CheckBroker::set_posture_culling`]).
    cull_postures: bool,
    /// Postures filed as blocked by that test so far.
    pub culled: usize,
    /// Of those, the ones filed by [`CheckBroker::cull_unasked`], before any request.
    pub culled_unasked: usize,
    /// Whether motion checks ask the backend to prove an interval free by the hull its links
    /// sweep (see [`CheckBroker::set_hull_checks`]).
    hull_checks: bool,
    /// Intervals proven free that way so far.
    pub hull_proofs: usize,
    /// The link the last arrived verdict found blocked, while no free verdict has arrived
    /// since (posture culling tests its capsule first).
    suspect: Option<ArmLink>,
    /// The joint positions [`CheckBroker::cull_unasked`] computed for a posture it did not
    /// cull, for the flush that submits that posture's check next, with the suspect link it
    /// was tested under: while that is unchanged, the flush need not test it again.
    prefetched: Option<(CacheKey, [DVec3; 4], Option<ArmLink>)>,
    /// Sample vectors that motion checks have finished with (a check's when it ends, the one
    /// it leaves when it refines into another), which the next checks and refinements take:
    /// a search starts a check or two per cell, and most end at their first verdict.
    spare_samples: Vec<Vec<Sample>>,
}

impl CheckBroker {
    /// A broker checking `model`'s capsules inflated by `margin`.
    pub fn new(model: ArmModel, margin: f64, max_in_flight: usize) -> Self {
        Self {
            model,
            margin: margin.max(0.0),
            max_in_flight: max_in_flight.max(1),
            epoch: None,
            cache: FastMap::with_capacity_and_hasher(256, Default::default()),
            queue: VecDeque::new(),
            in_flight: FastMap::with_capacity_and_hasher(16, Default::default()),
            arrived: Vec::new(),
            request_batch: usize::MAX,
            submitted: 0,
            cull_postures: false,
            culled: 0,
            culled_unasked: 0,
            hull_checks: false,
            hull_proofs: 0,
            suspect: None,
            prefetched: None,
            spare_samples: Vec::new(),
        }
    }

    /// Before a posture is submitted, ask the backend whether the ball of the checking radius
    /// around its hand tip overlaps an obstacle ([`CollisionBackend::ball_blocked`]): that
    /// ball lies inside the hand's capsule, so such a posture collides, and it is filed as
    /// blocked without a check.
    ///
    /// A blocked verdict is the dear one for a depth backend (it draws the link's views until a
    /// fragment hits), and the hand tip, 19 cm beyond the wrist, is where most postures first
    /// touch an obstacle: on the shared desk 66 of the 108 blocked checks have the hand tip
    /// inside the desk top or the thermos. Testing the elbow and wrist balls as well caught
    /// few more and cost more than it saved.
    ///
    /// While the last verdict to arrive was blocked, the capsule of the link it found blocked
    /// is tested first, whole ([`CollisionBackend::capsule_blocked`]): the postures asked for
    /// next are mostly that cell's other swivels, or the next samples of that motion, and
    /// where the forearm met the desk's edge at one swivel it usually meets it at the next.
    /// A free verdict ends the test, so a search in the open pays nothing for it. On the
    /// shared scenes it files 14 of the cube's 80 checks and 18 of the desk's 123 without a
    /// check, with the same search and paths. Each test costs a few hundred instructions: the
    /// depth backend's queries take 0.82× / 0.91× the instructions (cube / desk), the exact
    /// backend's, whose checks are cheap, 0.98×.
    pub fn set_posture_culling(&mut self, on: bool) {
        self.cull_postures = on;
    }

    /// Before a motion check samples an interval more finely because its samples' covers do
    /// not reach across it, ask the backend whether each uncovered link's swept hull (its axis
    /// at the interval's two ends, grown by the checking radius and by how far the axis can
    /// stray from the chords between them) is clear of every obstacle
    /// ([`CollisionBackend::hull_clear`]): where it is, the interval is proven without a check.
    ///
    /// A cover is a ball's worth of room around one posture's links, so where a link moves
    /// farther than the covers of its two ends add up to, the interval is sampled, however the
    /// link moves. Near an obstacle that is most intervals, yet a link sliding along a face or
    /// past an edge keeps its distance all the way: the hull, a thin sheet, shows it in one
    /// query. The hull is grown by the margin too, so no sample of the interval could have
    /// found the tested links blocked. A link its covers proved keeps only its real radius
    /// clear between samples, so a sample that the other links asked for could in principle
    /// have found it within the margin and blocked the motion: the search decides as before
    /// except then, which happened on no committed scene and none of 480 random tasks. A
    /// backend that shows nothing ([`CollisionBackend::hull_clear`]'s default) is sampled as
    /// before.
    pub fn set_hull_checks(&mut self, on: bool) {
        self.hull_checks = on;
    }

    /// How many unknown samples a motion check asks for at once. With a synchronous backend
    /// one at a time (`1`) makes a blocked motion stop at its first blocked sample instead of
    /// paying for every sample of its level; an asynchronous backend wants whole levels
    /// (`usize::MAX`, the default) so that a batch is in flight.
    pub fn set_request_batch(&mut self, batch: usize) {
        self.request_batch = batch.max(1);
    }

    /// The current request batch.
    pub fn request_batch(&self) -> usize {
        self.request_batch
    }

    /// The safety margin (m).
    pub fn margin(&self) -> f64 {
        self.margin
    }

    /// The capsule radius of the search's checks (m): the link radius plus the margin. The
    /// planner's cheap geometric filters (wrist, line and shortcut culling) test at it, so
    /// that what they rule out is what a check would find blocked.
    pub fn inflated_radius(&self) -> f64 {
        self.checking_radius(CheckRadius::Inflated)
    }

    /// The arm whose capsules are checked.
    pub fn model(&self) -> &ArmModel {
        &self.model
    }

    /// Forgets every cached verdict (obstacles moved) and every check asked for. Verdicts still
    /// in flight are dropped when they arrive.
    pub fn invalidate(&mut self) {
        self.cache.clear();
        self.queue.clear();
        self.in_flight.clear();
    }

    /// Forgets the checks asked for and not yet submitted (those in flight still arrive and
    /// are cached). Asking for one of them again queues it again.
    pub fn drop_queued(&mut self) {
        for (key, _) in self.queue.drain(..) {
            if let Some(None) = self.cache.get(&key) {
                self.cache.remove(&key);
            }
        }
    }

    /// The backend epoch the cached verdicts belong to (`None` before the first step).
    pub fn epoch(&self) -> Option<u64> {
        self.epoch
    }

    /// Keeps the cache only while `backend`'s epoch is the one the verdicts were made in;
    /// returns whether it had to forget them.
    pub fn sync_epoch(&mut self, backend: &dyn CollisionBackend) -> bool {
        let epoch = backend.epoch();
        let changed = self.epoch.is_some_and(|e| e != epoch);
        if changed {
            self.invalidate();
        }
        self.epoch = Some(epoch);
        changed
    }

    /// The verdict on `q` at the inflated radius if known; otherwise queues a check and
    /// returns `None`.
    pub fn request(&mut self, q: &ArmPosture) -> Option<Verdict> {
        self.request_at(q, CheckRadius::Inflated)
    }

    /// The verdict on `q` at `radius` if known; otherwise queues a check.
    pub fn request_at(&mut self, q: &ArmPosture, radius: CheckRadius) -> Option<Verdict> {
        self.request_with_links(q, radius).map(|(v, _)| v)
    }

    /// The verdict on `q` at `radius` with each link's own cover if known; otherwise queues a
    /// check.
    fn request_with_links(
        &mut self,
        q: &ArmPosture,
        radius: CheckRadius,
    ) -> Option<(Verdict, [f64; 3])> {
        let key = CacheKey::new(q, radius);
        match self.cache.entry(key) {
            Entry::Occupied(known) => known.get().map(|(v, links, _)| (v, links)),
            Entry::Vacant(slot) => {
                slot.insert(None);
                self.queue.push_back((key, *q));
                None
            }
        }
    }

    /// The cached verdict on `q` at the inflated radius with each link's cover and the joint
    /// positions, without queueing a check.
    fn known_with_links(&self, q: &ArmPosture) -> Option<&CachedVerdict> {
        self.cache
            .get(&CacheKey::new(q, CheckRadius::Inflated))?
            .as_ref()
    }

    /// The cached verdict on `q` at the inflated radius, without queueing a check.
    pub fn known(&self, q: &ArmPosture) -> Option<Verdict> {
        self.cache
            .get(&CacheKey::new(q, CheckRadius::Inflated))?
            .as_ref()
            .map(|(v, _, _)| *v)
    }

    /// Each link's own cover for a known-free `q` at the inflated radius (upper arm, forearm,
    /// hand): the cover every link may move by, the verdict's cover, when the backend measured
    /// no per-link clearance.
    pub fn link_covers(&self, q: &ArmPosture) -> Option<[f64; 3]> {
        match self.cache.get(&CacheKey::new(q, CheckRadius::Inflated)) {
            Some(Some((Verdict::Free { .. }, links, _))) => Some(*links),
            _ => None,
        }
    }

    /// Checks waiting to be submitted plus checks in flight.
    pub fn outstanding(&self) -> usize {
        self.queue.len() + self.in_flight.len()
    }

    /// Room left under `max_in_flight`.
    pub fn room(&self) -> usize {
        self.max_in_flight.saturating_sub(self.outstanding())
    }

    /// Submits queued checks while fewer than `max_in_flight` are in flight; returns how
    /// many postures it filed as blocked itself (posture culling), whose verdicts are known at
    /// once.
    pub fn flush(&mut self, backend: &mut dyn CollisionBackend) -> usize {
        let mut filed = 0;
        while self.in_flight.len() < self.max_in_flight {
            let Some((key, q)) = self.queue.pop_front() else {
                break;
            };
            let radius = self.checking_radius(key.radius);
            let (points, tested) = match self.prefetched.take() {
                Some((prefetched, points, suspect)) if prefetched == key => {
                    (points, suspect == self.suspect)
                }
                _ => (self.model.joint_positions(&q), false),
            };
            // Not culled when it was tested under the same suspect link: the same tests would
            // say the same.
            if !tested && self.file_if_culled(key, &points, backend) {
                filed += 1;
                continue;
            }
            let id = backend.submit(&ArmCapsules::from_joint_positions(&points, radius));
            self.submitted += 1;
            self.in_flight.insert(id, (key, points));
        }
        filed
    }

    /// The capsule radius a check at `radius` is made with.
    fn checking_radius(&self, radius: CheckRadius) -> f64 {
        match radius {
            CheckRadius::Inflated => self.model.link_radius + self.margin,
            CheckRadius::Real => self.model.link_radius,
        }
    }

    /// Files the posture of `key`, with these joint positions, as blocked, and returns
    /// `true`, if posture culling catches it: its hand-tip ball, or the capsule of the link
    /// found blocked last, surely overlaps an obstacle ([`CheckBroker::set_posture_culling`]).
    // Both callers are on every posture's path; left out of line it cost 0.7 % of a query.
    #[inline]
    fn file_if_culled(
        &mut self,
        key: CacheKey,
        points: &[DVec3; 4],
        backend: &dyn CollisionBackend,
    ) -> bool {
        let culled = self.cull_postures && self.culling_catches(key.radius, points, backend);
        if culled {
            self.cache
                .insert(key, Some((Verdict::Blocked, [0.0; 3], *points)));
            self.culled += 1;
        }
        culled
    }

    /// [`CheckBroker::cull_unasked`] for a candidate known only by its joint positions: a
    /// swivel of a cell's elbow circle not yet solved into joint angles
    /// (`ReachIk::swivel_points_at`). Nothing is filed, as there is no posture to file; a
    /// culled swivel is counted as a culled candidate, since the joint-space search's turns
    /// follow that count. Culling it before its IK saves the angles' solve and the forward
    /// kinematics that [`CheckBroker::cull_unasked`] would have taken to reach the same
    /// verdict: about 5 % of a desk query's search.
    pub fn cull_unsolved(&mut self, points: &[DVec3; 4], backend: &dyn CollisionBackend) -> bool {
        if !self.cull_postures {
            return false;
        }
        let culled = self.culling_catches(CheckRadius::Inflated, points, backend);
        if culled {
            self.culled += 1;
            self.culled_unasked += 1;
        }
        culled
    }

    /// Counts a swivel as [`CheckBroker::cull_unsolved`] counts one it culls, for a swivel
    /// whose posture [`CheckBroker::cull_unasked`] has just culled: the same tests on the same
    /// joint positions (up to rounding), not run twice.
    pub(crate) fn count_culled_unsolved(&mut self) {
        self.culled += 1;
        self.culled_unasked += 1;
    }

    /// Posture culling's tests: the hand-tip ball, or the capsule of the link found blocked
    /// last, surely overlaps an obstacle at the checking radius.
    #[inline]
    fn culling_catches(
        &self,
        radius: CheckRadius,
        points: &[DVec3; 4],
        backend: &dyn CollisionBackend,
    ) -> bool {
        let radius = self.checking_radius(radius) as f32;
        self.suspect.is_some_and(|link| {
            let l = link as usize;
            backend.capsule_blocked(points[l].as_vec3(), points[l + 1].as_vec3(), radius)
        }) || backend.ball_blocked(points[3].as_vec3(), radius)
    }

    /// Files `q` as blocked at the inflated radius, and returns `true`, if posture culling
    /// would file it so when it is asked for; `false` (and nothing filed) when culling does
    /// not catch it or the broker already knows of it.
    ///
    /// A search that is about to start a motion check towards a candidate posture asks this
    /// first, so that a culled candidate costs its forward kinematics and the culling tests
    /// only, not a motion check, a queued request and a round of the planner. It gives the
    /// verdict [`CheckBroker::flush`] would give only while nothing is collected before that
    /// flush (the culling test of the link found blocked last depends on the verdicts
    /// collected so far), which holds for a synchronous backend's one-at-a-time requests.
    pub fn cull_unasked(&mut self, q: &ArmPosture, backend: &dyn CollisionBackend) -> bool {
        if !self.cull_postures {
            return false;
        }
        let key = CacheKey::new(q, CheckRadius::Inflated);
        if self.cache.contains_key(&key) {
            return false;
        }
        let points = self.model.joint_positions(q);
        if !self.file_if_culled(key, &points, backend) {
            // Its check is likely the next one asked for: keep what its flush would compute.
            self.prefetched = Some((key, points, self.suspect));
            return false;
        }
        self.culled_unasked += 1;
        true
    }

    /// An empty sample vector for a motion check, a spare one if there is one.
    fn take_sample_vector(&mut self) -> Vec<Sample> {
        self.spare_samples.pop().unwrap_or_default()
    }

    /// Keeps a motion check's finished-with sample vector for the next ones.
    fn keep_sample_vector(&mut self, mut samples: Vec<Sample>) {
        if self.spare_samples.len() < SPARE_SAMPLE_VECTORS {
            samples.clear();
            self.spare_samples.push(samples);
        }
    }

    /// Files every verdict that has arrived; returns how many.
    pub fn collect(&mut self, backend: &mut dyn CollisionBackend) -> usize {
        self.arrived.clear();
        backend.collect(&mut self.arrived);
        let mut filed = 0;
        for (id, v) in self.arrived.drain(..) {
            let Some((key, points)) = self.in_flight.remove(&id) else {
                continue;
            };
            self.suspect = if v.colliding { v.link } else { None };
            let (verdict, links) = if v.colliding {
                (Verdict::Blocked, [0.0; 3])
            } else {
                let covered = |c: f32| (c as f64 - CLEARANCE_SLACK).max(0.0);
                let clearance = v.clearance.map_or(0.0, covered);
                let base = match key.radius {
                    CheckRadius::Inflated => self.margin,
                    CheckRadius::Real => 0.0,
                };
                // Never below the verdict's own clearance, whatever the backend reports.
                let links = v.link_clearance.map_or([base + clearance; 3], |l| {
                    l.map(|c| base + covered(c).max(clearance))
                });
                (
                    Verdict::Free {
                        cover: base + clearance,
                    },
                    links,
                )
            };
            self.cache.insert(key, Some((verdict, links, points)));
            filed += 1;
        }
        filed
    }
}

/// Whether a motion sample's verdict has been looked for in the broker's cache.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Lookup {
    /// Not yet: it may be there already (another motion's sample, a cached end posture).
    Fresh,
    /// Looked up, absent, and not asked for: nothing this check waits on can have filed it.
    Unasked,
    /// Asked for: look again at every poll until its verdict is filed.
    Asked,
}

/// The state of one motion check from a known-free posture to another.
#[derive(Clone, Debug)]
pub struct MotionCheck {
    /// Motion start (already known free, with its cover).
    pub from: ArmPosture,
    /// Motion end.
    pub to: ArmPosture,
    /// Per link, the displacement bound over the whole motion and how far the link's axis
    /// strays from its chord ([`MotionBound::chord_deviations`]); computed when the motion is
    /// first certified, since most checks of a blocked cell end at its posture before.
    bounds: Option<([f64; 3], [f64; 3])>,
    /// Samples in motion order (start included); empty until the first poll takes one of the
    /// broker's spare vectors, refined into another, and handed back when the check ends, so
    /// that checks cost no allocation once the broker has a few.
    samples: Vec<Sample>,
    /// The samples the first poll starts with.
    initial: InitialSamples,
    /// The check's end, once reached (what later polls return).
    done: Option<MotionState>,
    check_motion: bool,
    /// Whether the start's given cover has been refined with the broker's per-link covers.
    start_refined: bool,
}

/// What a [`MotionCheck`]'s samples start as.
#[derive(Clone, Copy, Debug)]
enum InitialSamples {
    /// The start (with its cover, if given) and the end.
    StartAndEnd(Option<f64>),
    /// The end posture only.
    End,
}

/// Most finished checks' sample vectors a broker keeps for the next checks (more are in
/// flight at once only with an asynchronous backend's batches).
const SPARE_SAMPLE_VECTORS: usize = 64;

/// Most samples one [`MotionCheck`] may hold. A motion that cannot be proven free with this
/// many is filed blocked, which is always safe: it is then not taken. Motions of ordinary arms
/// take a handful (at most 111 in any motion of the planner tests' tasks); an arm far larger
/// than its scene goes past it (a scene file's 10⁹ m hand asked for 10 GB of samples in one
/// refinement), and its check then ends within a few megabytes.
const MAX_MOTION_SAMPLES: usize = 1 << 16;

/// One sample of a [`MotionCheck`].
#[derive(Clone, Copy, Debug)]
struct Sample {
    /// Motion parameter, 0 at the start and 1 at the end.
    t: f64,
    /// Per-link covers once known.
    covers: Option<[f64; 3]>,
    lookup: Lookup,
    /// Shoulder, elbow, wrist and hand tip, once computed (for the chords).
    points: Option<[DVec3; 4]>,
}

impl Sample {
    fn new(t: f64, covers: Option<[f64; 3]>) -> Self {
        Self {
            t,
            covers,
            lookup: Lookup::Fresh,
            points: None,
        }
    }
}

/// Where a [`MotionCheck`] stands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MotionState {
    /// Verdicts are still to come.
    Waiting,
    /// The motion (and its end posture) is proven free; the end's cover.
    Free(f64),
    /// A sample (or the end posture) collides.
    Blocked,
}

impl MotionCheck {
    /// A check of the motion `from → to`, `from` having cover `from_cover` (`None`: check it
    /// too). With `check_motion == false` only the end posture is checked (the paper's node
    /// checks).
    pub fn new(
        from: ArmPosture,
        from_cover: Option<f64>,
        to: ArmPosture,
        check_motion: bool,
    ) -> Self {
        let initial = if check_motion || from_cover.is_none() {
            InitialSamples::StartAndEnd(from_cover)
        } else {
            InitialSamples::End
        };
        Self {
            from,
            to,
            bounds: None,
            samples: Vec::new(),
            initial,
            done: None,
            check_motion,
            start_refined: false,
        }
    }

    /// A check of a single posture (no motion).
    pub fn posture(q: ArmPosture) -> Self {
        Self {
            from: q,
            to: q,
            bounds: Some(([0.0; 3], [0.0; 3])),
            samples: Vec::new(),
            initial: InitialSamples::End,
            done: None,
            check_motion: false,
            start_refined: true,
        }
    }

    fn at(&self, t: f64) -> ArmPosture {
        if t <= 0.0 {
            self.from
        } else if t >= 1.0 {
            self.to
        } else {
            self.from.lerp(&self.to, t)
        }
    }

    /// Advances the check with what the broker knows; queues the samples it needs next.
    ///
    /// At most [`CheckBroker::request_batch`] unknown samples are asked for per call, the
    /// middle ones first (farthest from the known-free ends, so the likeliest to be blocked).
    /// `bound` is the arm's motion bound (the same for every poll of a check).
    pub fn poll(
        &mut self,
        broker: &mut CheckBroker,
        bound: &MotionBound,
        backend: &dyn CollisionBackend,
    ) -> MotionState {
        if let Some(done) = self.done {
            return done;
        }
        if self.samples.is_empty() {
            let mut samples = broker.take_sample_vector();
            let end = Sample::new(1.0, None);
            match self.initial {
                InitialSamples::StartAndEnd(cover) => {
                    samples.extend([Sample::new(0.0, cover.map(|c| [c; 3])), end]);
                }
                InitialSamples::End => samples.push(end),
            }
            self.samples = samples;
        }
        let state = self.poll_samples(broker, bound, backend);
        if state != MotionState::Waiting {
            self.done = Some(state);
            broker.keep_sample_vector(std::mem::take(&mut self.samples));
        }
        state
    }

    /// Whether every link `open` names is proven free over an interval (a fraction `h` of the
    /// motion) by the hull its axis sweeps, from the interval's two end samples' covers and
    /// joint positions ([`CheckBroker::set_hull_checks`]).
    ///
    /// Every point of a link's axis stays within its chord deviation of the chord it moves
    /// along, and those chords lie in the hull of the axis at the interval's two ends; so the
    /// hull grown by the checking radius (the link's radius and the margin) and that deviation
    /// holds the moving capsule, margin included. The hull holds both ends' axes, so it cannot
    /// be clear where an end's cover falls short of the margin and deviation: such intervals
    /// are not tested. The link with the least room is tested first, since one failure leaves
    /// the interval to be sampled anyway.
    fn hull_proves(
        backend: &dyn CollisionBackend,
        broker: &CheckBroker,
        covers: [[f64; 3]; 2],
        points: [[DVec3; 4]; 2],
        deviation: &[f64; 3],
        open: &[bool; 3],
        h: f64,
    ) -> bool {
        let [c0, c1] = covers;
        let [p0, p1] = points;
        let grow: [f64; 3] =
            std::array::from_fn(|l| broker.margin + deviation[l] * h * h + HULL_SLACK);
        let room: [f64; 3] = std::array::from_fn(|l| c0[l].min(c1[l]) - grow[l]);
        if (0..3).any(|l| open[l] && room[l] <= 0.0) {
            return false;
        }
        let mut links = [0usize, 1, 2];
        links.sort_by(|&a, &b| room[a].total_cmp(&room[b]));
        links.into_iter().filter(|&l| open[l]).all(|l| {
            let points = [p0[l], p0[l + 1], p1[l], p1[l + 1]].map(|p| p.as_vec3());
            backend.hull_clear(&points, (broker.model.link_radius + grow[l]) as f32)
        })
    }

    fn poll_samples(
        &mut self,
        broker: &mut CheckBroker,
        bound: &MotionBound,
        backend: &dyn CollisionBackend,
    ) -> MotionState {
        if !self.start_refined {
            self.start_refined = true;
            // A given start cover holds for every link; a link's own cover, where the broker
            // knows it, may be larger.
            if let (Some(first), Some(links)) =
                (self.samples.first_mut(), broker.link_covers(&self.from))
                && let (0.0, Some(given)) = (first.t, first.covers.as_mut())
            {
                for (g, l) in given.iter_mut().zip(links) {
                    *g = g.max(l);
                }
            }
        }
        loop {
            let mut waiting = false;
            let mut unknown = 0usize;
            let mut blocked = false;
            for i in 0..self.samples.len() {
                let (t, lookup) = match &self.samples[i] {
                    s if s.covers.is_some() => continue,
                    s => (s.t, s.lookup),
                };
                if lookup == Lookup::Unasked {
                    // Looked up before and not asked for since: only another motion's check
                    // of the very same posture could have filed it, which the request below
                    // notices.
                    unknown += 1;
                    continue;
                }
                let q = self.at(t);
                match broker.known_with_links(&q) {
                    Some((Verdict::Blocked, _, _)) => {
                        blocked = true;
                        break;
                    }
                    Some((Verdict::Free { .. }, links, points)) => {
                        let s = &mut self.samples[i];
                        s.covers = Some(*links);
                        s.points = Some(*points);
                    }
                    None => {
                        if lookup == Lookup::Fresh {
                            self.samples[i].lookup = Lookup::Unasked;
                        }
                        unknown += 1;
                    }
                }
            }
            if blocked {
                return MotionState::Blocked;
            }
            if unknown > 0 {
                // Ask for the middle unknown samples first, at most a batch of them.
                let batch = broker.request_batch.min(unknown);
                let skip = (unknown - batch) / 2;
                let mut seen = 0usize;
                let mut known_already = false;
                for i in 0..self.samples.len() {
                    if self.samples[i].covers.is_some() {
                        continue;
                    }
                    if seen >= skip && seen < skip + batch {
                        let q = self.at(self.samples[i].t);
                        self.samples[i].lookup = Lookup::Asked;
                        // Filed meanwhile by another check: look again before choosing.
                        known_already |= broker
                            .request_with_links(&q, CheckRadius::Inflated)
                            .is_some();
                    }
                    seen += 1;
                }
                if known_already {
                    continue;
                }
                waiting = true;
            }
            if waiting {
                return MotionState::Waiting;
            }
            let end_cover = self
                .samples
                .last()
                .and_then(|s| s.covers)
                .map_or(0.0, |c| c[0].min(c[1]).min(c[2]));
            if !self.check_motion {
                return MotionState::Free(end_cover);
            }
            // Every sample known: certify each interval or subdivide it.
            let margin = broker.margin().max(1e-4);
            for i in 0..self.samples.len() {
                if self.samples[i].points.is_none() {
                    // The start, known free with a given cover: its check, if the broker made
                    // it, already has the joint positions.
                    let q = self.at(self.samples[i].t);
                    self.samples[i].points = Some(match broker.known_with_links(&q) {
                        Some((_, _, points)) => *points,
                        None => broker.model.joint_positions(&q),
                    });
                }
            }
            let (total, deviation) = *self.bounds.get_or_insert_with(|| {
                (
                    bound.link_displacements(&self.from, &self.to),
                    bound.chord_deviations(&self.from, &self.to),
                )
            });
            // Refined into a spare vector, which then trades places with this check's.
            let mut next = broker.take_sample_vector();
            let mut refined = false;
            for pair in self.samples.windows(2) {
                let (t0, c0) = (pair[0].t, pair[0].covers.unwrap_or([0.0; 3]));
                let (t1, c1) = (pair[1].t, pair[1].covers.unwrap_or([0.0; 3]));
                let (p0, p1) = (
                    pair[0].points.unwrap_or_default(),
                    pair[1].points.unwrap_or_default(),
                );
                next.push(pair[0]);
                // Each link must be covered by its own ends' covers over its own displacement:
                // the smaller of the joint-rate bound and the chord-and-deviation bound (every
                // point of the axis stays within `chord·s + dev` of where it was at `t0` and
                // `chord·(1 − s) + dev` of where it is at `t1`, so covers adding up to
                // `chord + 2·dev` leave no point of the motion uncovered).
                let h = t1 - t0;
                let mut by_cover: f64 = 0.0;
                let mut by_margin: f64 = 0.0;
                let mut length = [0.0; 3];
                let mut open = [false; 3];
                for l in 0..3 {
                    let chord = p0[l].distance(p1[l]).max(p0[l + 1].distance(p1[l + 1]));
                    length[l] = (total[l] * h).min(chord + 2.0 * deviation[l] * h * h);
                    open[l] = c0[l] + c1[l] < length[l];
                }
                if open == [false; 3] {
                    continue;
                }
                if broker.hull_checks
                    && Self::hull_proves(backend, broker, [c0, c1], [p0, p1], &deviation, &open, h)
                {
                    broker.hull_proofs += 1;
                    continue;
                }
                for l in (0..3).filter(|&l| open[l]) {
                    // Enough new samples that, were their covers like the ends', the pieces
                    // would certify; never sparser than the margin-only spacing needs.
                    by_cover = by_cover.max((length[l] / (c0[l] + c1[l]).max(2.0 * margin)).ceil());
                    by_margin = by_margin.max((length[l] / (2.0 * margin)).ceil());
                }
                let pieces = by_cover.clamp(2.0, by_margin.max(2.0));
                if (t1 - t0) / pieces < 1e-9
                    || (next.len() + self.samples.len()) as f64 + pieces > MAX_MOTION_SAMPLES as f64
                {
                    // Cannot refine further: a posture with no cover next to the motion, or
                    // more samples than a check may hold.
                    broker.keep_sample_vector(next);
                    return MotionState::Blocked;
                }
                for j in 1..pieces as usize {
                    next.push(Sample::new(t0 + (t1 - t0) * j as f64 / pieces, None));
                }
                refined = true;
            }
            next.extend(self.samples.last().copied());
            std::mem::swap(&mut self.samples, &mut next);
            broker.keep_sample_vector(next);
            if !refined {
                return MotionState::Free(end_cover);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::ArmSide;
    use crate::random::SplitMix64;
    use bevy::math::DVec3;

    /// Points of each link's axis (start, middle, end) at a posture.
    fn link_points(model: &ArmModel, q: &ArmPosture) -> [[DVec3; 3]; 3] {
        let p = model.forward(q);
        let seg = |a: DVec3, b: DVec3| [a, (a + b) * 0.5, b];
        [
            seg(p.shoulder, p.elbow),
            seg(p.elbow, p.wrist),
            seg(p.wrist, p.hand_tip),
        ]
    }

    /// A hanging right arm with a box behind it (−x): every posture raising the arm forward
    /// is free, with covers of a few centimetres, so long motions need many samples.
    fn arm_with_a_box_behind() -> (ArmModel, crate::collision::CollisionScene) {
        use bevy::math::Vec3;
        hanging_arm_and_a_box(Vec3::new(0.05, 0.3, 0.3), Vec3::new(-0.08, -0.2, 1.0))
    }

    /// A right arm with its shoulder at (0.1, −0.2, 1.4), and one axis-aligned box.
    fn hanging_arm_and_a_box(
        half_extents: bevy::math::Vec3,
        centre: bevy::math::Vec3,
    ) -> (ArmModel, crate::collision::CollisionScene) {
        use crate::collision::{CollisionScene, Obstacle};
        let model = ArmModel::human(ArmSide::Right).with_shoulder(DVec3::new(0.1, -0.2, 1.4));
        let mut scene = CollisionScene::new();
        scene.insert(Obstacle::cuboid(half_extents).with_translation(centre));
        (model, scene)
    }

    #[test]
    fn cache_keys_tell_postures_and_radii_apart_and_fold_negative_zero() {
        use std::hash::BuildHasher;
        let hasher = std::hash::BuildHasherDefault::<super::super::grid::FastHasher>::default();
        let q = ArmPosture([0.0, 0.3, -0.2, 1.1, 0.0, 0.4, -0.1]);
        let mut negative_zero = q;
        negative_zero.0[0] = -0.0;
        negative_zero.0[4] = -0.0;
        let a = CacheKey::new(&q, CheckRadius::Inflated);
        let b = CacheKey::new(&negative_zero, CheckRadius::Inflated);
        assert_eq!(a, b);
        assert_eq!(hasher.hash_one(a), hasher.hash_one(b));
        assert_ne!(a, CacheKey::new(&q, CheckRadius::Real));
        for joint in 0..7 {
            let mut moved = q;
            moved.0[joint] = f64::from_bits(q.0[joint].to_bits() + 1);
            assert_ne!(
                a,
                CacheKey::new(&moved, CheckRadius::Inflated),
                "joint {joint}"
            );
        }
    }

    #[test]
    fn hull_checks_prove_motions_with_fewer_checks_and_never_through_an_obstacle() {
        use crate::collision::ExactBackend;
        let (model, scene) = arm_with_a_box_behind();
        let bound = MotionBound::new(&model);
        let oracle = ExactBackend::new(scene.clone());
        let clearance = |q: &ArmPosture| {
            oracle.clearance(&ArmCapsules::from_pose(
                &model.forward(q),
                model.link_radius,
            ))
        };
        let mut rng = crate::random::SplitMix64::new(5);
        let mut motions = Vec::new();
        while motions.len() < 60 {
            let a = ArmPosture(std::array::from_fn(|_| rng.range(-0.6, 0.6)));
            let step = ArmPosture(std::array::from_fn(|_| rng.range(-0.25, 0.25)));
            let b = ArmPosture(std::array::from_fn(|i| a.0[i] + step.0[i]));
            if clearance(&a) > 0.02 && clearance(&b) > 0.02 {
                motions.push((a, b));
            }
        }
        let run = |hull: bool| {
            let mut backend = ExactBackend::new(scene.clone());
            let mut broker = CheckBroker::new(model.clone(), 0.01, 8);
            broker.set_request_batch(1);
            broker.set_hull_checks(hull);
            let states: Vec<MotionState> = motions
                .iter()
                .map(|(a, b)| {
                    let mut check = MotionCheck::new(*a, None, *b, true);
                    for _ in 0..10_000 {
                        match check.poll(&mut broker, &bound, &backend) {
                            MotionState::Waiting => {
                                broker.flush(&mut backend);
                                broker.collect(&mut backend);
                            }
                            state => return state,
                        }
                    }
                    panic!("the motion check never finished");
                })
                .collect();
            (states, broker.submitted, broker.hull_proofs)
        };
        let (sampled, sampled_checks, none) = run(false);
        let (hulled, hulled_checks, proofs) = run(true);
        assert_eq!(none, 0);
        assert!(
            proofs > 0 && hulled_checks < sampled_checks,
            "{hulled_checks} vs {sampled_checks}"
        );
        let mut free = 0;
        for (((a, b), with), without) in motions.iter().zip(&hulled).zip(&sampled) {
            assert_eq!(
                matches!(with, MotionState::Free(_)),
                matches!(without, MotionState::Free(_)),
                "{a:?} → {b:?}"
            );
            if matches!(with, MotionState::Free(_)) {
                free += 1;
                for k in 0..=400 {
                    let q = a.lerp(b, k as f64 / 400.0);
                    assert!(clearance(&q) >= 0.0, "{a:?} → {b:?} at {k}");
                }
            }
        }
        assert!(free > 10, "{free} free motions");
    }

    #[test]
    fn posture_culling_files_a_posture_blocked_by_the_last_blocked_link_until_a_free_verdict() {
        use crate::collision::ExactBackend;
        use bevy::math::Vec3;
        // A hanging arm's forearm (z 0.83–1.1) runs through a small box; its upper arm and
        // its hand tip ball are clear of it.
        let (model, scene) = hanging_arm_and_a_box(Vec3::splat(0.03), Vec3::new(0.1, -0.2, 0.96));
        let hand_turned = |flexion: f64| ArmPosture([0.0, 0.0, 0.0, 0.0, 0.0, flexion, 0.0]);
        let raised = ArmPosture([1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let mut backend = ExactBackend::new(scene);
        let mut broker = CheckBroker::new(model, 0.01, 8);
        broker.set_posture_culling(true);
        let mut ask = |broker: &mut CheckBroker, q: &ArmPosture| {
            assert!(broker.request(q).is_none());
            broker.flush(&mut backend);
            broker.collect(&mut backend);
            (broker.known(q).expect("filed"), broker.submitted)
        };
        // The first is checked: the hand tip ball does not see the box.
        assert_eq!(ask(&mut broker, &hand_turned(0.0)), (Verdict::Blocked, 1));
        // The next shares the forearm that was blocked: filed without a check.
        assert_eq!(ask(&mut broker, &hand_turned(0.3)), (Verdict::Blocked, 1));
        assert_eq!(broker.culled, 1);
        // A free verdict ends the suspicion: the next forearm-blocked posture is checked.
        assert!(ask(&mut broker, &raised).0.is_free());
        assert_eq!(ask(&mut broker, &hand_turned(0.6)), (Verdict::Blocked, 3));
        assert_eq!(broker.culled, 1);
    }

    /// The exact backend, counting the hand-tip ball tests posture culling asks of it.
    struct BallCounting {
        inner: crate::collision::ExactBackend,
        balls: std::sync::atomic::AtomicUsize,
    }

    impl BallCounting {
        fn balls(&self) -> usize {
            self.balls.load(std::sync::atomic::Ordering::Relaxed)
        }
    }

    impl CollisionBackend for BallCounting {
        fn name(&self) -> &str {
            "ball-counting"
        }
        fn submit(&mut self, capsules: &ArmCapsules) -> CheckId {
            self.inner.submit(capsules)
        }
        fn collect(&mut self, verdicts: &mut Vec<(CheckId, CollisionVerdict)>) {
            self.inner.collect(verdicts);
        }
        fn in_flight(&self) -> usize {
            self.inner.in_flight()
        }
        fn scene(&self) -> &crate::collision::CollisionScene {
            self.inner.scene()
        }
        fn scene_mut(&mut self) -> &mut crate::collision::CollisionScene {
            self.inner.scene_mut()
        }
        fn is_synchronous(&self) -> bool {
            true
        }
        fn stats(&self) -> crate::collision::CheckStats {
            self.inner.stats()
        }
        fn reset_stats(&mut self) {
            self.inner.reset_stats();
        }
        fn ball_blocked(&self, centre: bevy::math::Vec3, radius: f32) -> bool {
            self.balls
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            self.inner.ball_blocked(centre, radius)
        }
    }

    #[test]
    fn a_posture_let_through_before_it_is_asked_for_is_not_culling_tested_again_by_its_flush() {
        use bevy::math::Vec3;
        let (model, scene) = hanging_arm_and_a_box(Vec3::splat(0.03), Vec3::new(0.1, -0.2, 0.65));
        let raised = ArmPosture([1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let raised_further = ArmPosture([1.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let mut backend = BallCounting {
            inner: crate::collision::ExactBackend::new(scene),
            balls: 0.into(),
        };
        let mut broker = CheckBroker::new(model, 0.01, 8);
        broker.set_posture_culling(true);
        assert!(!broker.cull_unasked(&raised, &backend));
        assert_eq!(backend.balls(), 1);
        assert!(broker.request(&raised).is_none());
        broker.flush(&mut backend);
        broker.collect(&mut backend);
        assert!(broker.known(&raised).is_some_and(|v| v.is_free()));
        // Tested once, checked once.
        assert_eq!((backend.balls(), broker.submitted), (1, 1));
        // Asked for without being let through first, a posture is tested by its flush.
        assert!(broker.request(&raised_further).is_none());
        broker.flush(&mut backend);
        assert_eq!((backend.balls(), broker.submitted), (2, 2));
    }

    #[test]
    fn a_candidate_culled_before_it_is_asked_for_is_filed_as_a_flush_would_file_it() {
        use crate::collision::ExactBackend;
        use bevy::math::Vec3;
        // A hanging arm's hand tip (z 0.64) is inside a small box; raised forward it is
        // clear of it.
        let (model, scene) = hanging_arm_and_a_box(Vec3::splat(0.03), Vec3::new(0.1, -0.2, 0.65));
        let hanging = ArmPosture::ZERO;
        let raised = ArmPosture([1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let mut backend = ExactBackend::new(scene);
        let fresh = |culling: bool| {
            let mut broker = CheckBroker::new(model.clone(), 0.01, 8);
            broker.set_posture_culling(culling);
            broker
        };
        // What asking and flushing files.
        let mut asked = fresh(true);
        assert!(asked.request(&hanging).is_none());
        asked.flush(&mut backend);
        assert_eq!(
            (asked.known(&hanging), asked.culled),
            (Some(Verdict::Blocked), 1)
        );

        // Culled before it is asked for: the same verdict, no check, nothing queued.
        let mut broker = fresh(true);
        assert!(broker.cull_unasked(&hanging, &backend));
        assert_eq!(broker.known(&hanging), Some(Verdict::Blocked));
        assert_eq!((broker.culled, broker.culled_unasked), (1, 1));
        assert_eq!((broker.submitted, broker.outstanding()), (0, 0));
        // Known already: left to the usual request.
        assert!(!broker.cull_unasked(&hanging, &backend));
        assert_eq!(broker.culled_unasked, 1);

        // Not culled: nothing filed, and the joint positions wait for the flush that
        // submits its check, which files them with the verdict.
        assert!(!broker.cull_unasked(&raised, &backend));
        assert_eq!(broker.known(&raised), None);
        assert!(broker.prefetched.is_some());
        assert!(broker.request(&raised).is_none());
        broker.flush(&mut backend);
        assert!(broker.prefetched.is_none());
        broker.collect(&mut backend);
        assert!(broker.known(&raised).is_some_and(|v| v.is_free()));
        assert_eq!(broker.submitted, 1);
        let filed = broker.known_with_links(&raised).expect("filed").2;
        assert_eq!(filed, model.joint_positions(&raised));

        // Without posture culling nothing is culled early either.
        let mut plain = fresh(false);
        assert!(!plain.cull_unasked(&hanging, &backend));
        assert_eq!(plain.known(&hanging), None);
    }

    #[test]
    fn a_posture_asked_for_again_before_its_verdict_is_filed_is_submitted_once() {
        let (model, scene) = arm_with_a_box_behind();
        let mut backend = crate::collision::ExactBackend::new(scene);
        let mut broker = CheckBroker::new(model, 0.01, 8);
        let q = ArmPosture([0.3, 0.2, 0.0, 0.5, 0.0, 0.0, 0.0]);
        assert!(broker.request(&q).is_none());
        assert!(broker.request(&q).is_none());
        assert_eq!(broker.outstanding(), 1);
        broker.flush(&mut backend);
        assert!(broker.request(&q).is_none(), "in flight, not filed yet");
        broker.flush(&mut backend);
        assert_eq!(broker.submitted, 1);
        broker.collect(&mut backend);
        assert!(broker.request(&q).is_some_and(|v| v.is_free()));
        assert_eq!(broker.submitted, 1);
    }

    #[test]
    fn dropped_queued_checks_are_never_submitted_and_are_queued_again_when_asked_for() {
        let (model, scene) = arm_with_a_box_behind();
        let mut backend = crate::collision::ExactBackend::new(scene);
        let mut broker = CheckBroker::new(model, 0.01, 8);
        let (q, r) = (
            ArmPosture([0.3, 0.2, 0.0, 0.5, 0.0, 0.0, 0.0]),
            ArmPosture([0.4, 0.2, 0.0, 0.5, 0.0, 0.0, 0.0]),
        );
        assert!(broker.request(&q).is_none());
        broker.flush(&mut backend);
        assert!(broker.request(&r).is_none());
        broker.drop_queued();
        // `q` was in flight: it still arrives and is filed; `r` was only queued.
        assert_eq!(broker.outstanding(), 1);
        broker.flush(&mut backend);
        assert_eq!(broker.submitted, 1);
        broker.collect(&mut backend);
        assert!(broker.known(&q).is_some_and(|v| v.is_free()));
        assert_eq!(broker.known(&r), None);
        assert!(broker.request(&r).is_none());
        assert_eq!(broker.outstanding(), 1, "asked for again");
        broker.flush(&mut backend);
        broker.collect(&mut backend);
        assert!(broker.request(&r).is_some_and(|v| v.is_free()));
        assert_eq!(broker.submitted, 2);
    }

    #[test]
    fn a_finished_motion_check_answers_the_same_and_the_next_starts_from_its_own_samples() {
        use crate::collision::ExactBackend;
        let (model, scene) = arm_with_a_box_behind();
        let bound = MotionBound::new(&model);
        let run =
            |broker: &mut CheckBroker, backend: &mut ExactBackend, check: &mut MotionCheck| {
                for _ in 0..10_000 {
                    match check.poll(broker, &bound, &*backend) {
                        MotionState::Waiting => {
                            broker.flush(backend);
                            broker.collect(backend);
                        }
                        state => return state,
                    }
                }
                panic!("the motion check never finished");
            };
        let (a, b, c) = (
            ArmPosture::ZERO,
            ArmPosture([0.9, 0.3, 0.2, 0.8, 0.2, 0.1, 0.0]),
            ArmPosture([0.3, 0.6, -0.2, 1.2, 0.0, 0.2, 0.1]),
        );
        let mut backend = ExactBackend::new(scene.clone());
        let mut broker = CheckBroker::new(model.clone(), 0.01, 8);
        let mut first = MotionCheck::new(a, None, b, true);
        let state = run(&mut broker, &mut backend, &mut first);
        assert!(matches!(state, MotionState::Free(_)), "{state:?}");
        let submitted = broker.submitted;
        assert_eq!(first.poll(&mut broker, &bound, &backend), state);
        assert_eq!((broker.submitted, broker.outstanding()), (submitted, 0));
        // The next check takes the finished one's sample vector.
        let mut next = MotionCheck::new(b, None, c, true);
        let reused = run(&mut broker, &mut backend, &mut next);
        let mut fresh_backend = ExactBackend::new(scene);
        let mut fresh_broker = CheckBroker::new(model, 0.01, 8);
        let mut fresh = MotionCheck::new(b, None, c, true);
        let alone = run(&mut fresh_broker, &mut fresh_backend, &mut fresh);
        assert_eq!(reused, alone);
    }

    #[test]
    fn a_motion_check_takes_a_sample_another_check_filed_meanwhile() {
        let (model, scene) = arm_with_a_box_behind();
        let bound = MotionBound::new(&model);
        let from = ArmPosture::ZERO;
        let to = ArmPosture([0.9, 0.3, 0.2, 0.8, 0.2, 0.1, 0.0]);
        let run = |meddle: bool| {
            let mut backend = crate::collision::ExactBackend::new(scene.clone());
            let mut broker = CheckBroker::new(model.clone(), 0.01, 8);
            broker.set_request_batch(1);
            // The start's cover, as the search would know it.
            broker.request(&from);
            broker.flush(&mut backend);
            broker.collect(&mut backend);
            let cover = broker.known(&from).expect("checked").cover();
            let mut check = MotionCheck::new(from, Some(cover), to, true);
            let mut meddled = false;
            for _ in 0..10_000 {
                match check.poll(&mut broker, &bound, &backend) {
                    MotionState::Waiting => {
                        let unasked = check.samples.iter().find(|s| s.lookup == Lookup::Unasked);
                        if let (true, false, Some(&Sample { t, .. })) = (meddle, meddled, unasked) {
                            // Another check asks for the very same posture.
                            broker.request(&check.at(t));
                            meddled = true;
                        }
                        broker.flush(&mut backend);
                        broker.collect(&mut backend);
                    }
                    state => return (state, broker.submitted, meddled),
                }
            }
            panic!("the motion check never finished");
        };
        let (plain, plain_checks, _) = run(false);
        let (meddled, meddled_checks, did) = run(true);
        assert!(did, "no sample was ever left unasked: nothing was tested");
        assert!(matches!(plain, MotionState::Free(_)), "{plain:?}");
        assert_eq!(meddled, plain);
        // The posture the other check filed is taken, not checked again.
        assert_eq!(meddled_checks, plain_checks);
    }

    #[test]
    fn link_axes_stay_within_the_chord_deviation_bound_along_random_motions() {
        let model = ArmModel::human(ArmSide::Right).with_shoulder(DVec3::new(0.1, -0.2, 1.4));
        for coupled in [false, true] {
            let bound = MotionBound::new(&model).with_coupled_shoulder(coupled);
            let mut rng = SplitMix64::new(17);
            let mut worst_ratio: f64 = 0.0;
            for _ in 0..400 {
                let a = ArmPosture(std::array::from_fn(|_| rng.range(-3.0, 3.0)));
                let step = [0.02, 0.1, 0.5, 1.5][(rng.next_f64() * 4.0) as usize % 4];
                // A quarter turn the shoulder alone, where its one-ball-joint bound is the
                // smaller one.
                let moving = if rng.next_f64() < 0.25 { 3 } else { 7 };
                let b = ArmPosture(std::array::from_fn(|i| {
                    a.0[i]
                        + if i < moving {
                            rng.range(-step, step)
                        } else {
                            0.0
                        }
                }));
                let dev = bound.chord_deviations(&a, &b);
                let (pa, pb) = (link_points(&model, &a), link_points(&model, &b));
                for k in 1..40 {
                    let s = k as f64 / 40.0;
                    let now = link_points(&model, &a.lerp(&b, s));
                    for l in 0..3 {
                        for p in 0..3 {
                            let chord_point = pa[l][p].lerp(pb[l][p], s);
                            let off = now[l][p].distance(chord_point);
                            assert!(off <= dev[l] + 1e-12, "link {l}: {off} > {}", dev[l]);
                            if dev[l] > 1e-6 {
                                worst_ratio = worst_ratio.max(off / dev[l]);
                            }
                        }
                    }
                }
            }
            // Not vacuous, and tight: some motions come within 10 % of the bound (which a turn of
            // one joint alone attains to second order: its arc strays by `ρθ²/8`).
            assert!(worst_ratio > 0.9, "coupled {coupled}: {worst_ratio}");
        }
    }

    #[test]
    fn per_link_displacement_bounds_hold_along_random_motions() {
        let model = ArmModel::human(ArmSide::Right).with_shoulder(DVec3::new(0.1, -0.2, 1.4));
        let uncoupled = MotionBound::new(&model);
        for coupled in [false, true] {
            let bound = MotionBound::new(&model).with_coupled_shoulder(coupled);
            let mut rng = SplitMix64::new(7);
            let mut tighter = 0;
            for _ in 0..300 {
                let a = model.random_posture(&mut rng);
                // Short and long motions, the elbow crossing straight or not.
                let b = if rng.next_f64() < 0.5 {
                    a.lerp(&model.random_posture(&mut rng), 0.1)
                } else {
                    model.random_posture(&mut rng)
                };
                let total = bound.link_displacements(&a, &b);
                let start = link_points(&model, &a);
                for k in 1..=50 {
                    let t = k as f64 / 50.0;
                    let now = link_points(&model, &a.lerp(&b, t));
                    for l in 0..3 {
                        for p in 0..3 {
                            let moved = now[l][p].distance(start[l][p]);
                            assert!(
                                moved <= total[l] * t + 1e-9,
                                "link {l}: {moved} > {}",
                                total[l] * t
                            );
                        }
                    }
                }
                let whole = bound.displacement(&a, &b);
                assert!(total.iter().all(|d| *d <= whole + 1e-12));
                let loose = uncoupled.link_displacements(&a, &b);
                assert!((0..3).all(|l| total[l] <= loose[l] + 1e-12));
                tighter += (total[2] < 0.9 * loose[2]) as usize;
            }
            // The coupled bound is a real saving on many motions, not a no-op.
            assert_eq!(
                tighter > 50,
                coupled,
                "{tighter} of 300 motions bound tighter"
            );
        }
    }
}
