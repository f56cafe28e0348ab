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
//! ## Why a broker
//! The search never calls the backend directly: it asks the [`CheckBroker`] for verdicts by
//! posture. The broker queues what it does not know, submits at most `max_in_flight` checks,
//! and files verdicts when the backend delivers them, a frame or three later for a GPU backend,
//! at once for a CPU one. Verdicts are cached by posture (its exact bit pattern: IK is
//! deterministic, so the same cell and swivel give the same posture) for as long as the
//! backend's epoch is unchanged, which lets a retargeted query reuse what was checked.

use std::collections::VecDeque;

use crate::arm::{ArmModel, ArmPosture};
use crate::collision::{ArmCapsules, CheckId, CollisionBackend, CollisionVerdict};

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
        Self {
            rho: [whole, whole, whole, from_elbow, hand, hand, hand],
        }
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

/// Which capsule radius a check uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CheckRadius {
    /// The model's radius plus the safety margin: every planned posture.
    Inflated,
    /// The model's own radius: whether a start posture really collides.
    Real,
}

type CacheKey = (PostureKey, CheckRadius);

/// Turns backend verdicts into [`Verdict`]s, queues and submits checks, caches results.
#[derive(Clone, Debug)]
pub struct CheckBroker {
    model: ArmModel,
    margin: f64,
    max_in_flight: usize,
    epoch: Option<u64>,
    cache: FastMap<CacheKey, Verdict>,
    /// Postures asked for and not yet submitted.
    queue: VecDeque<(CacheKey, ArmPosture)>,
    /// Keys queued or in flight, so that nothing is submitted twice.
    requested: FastMap<CacheKey, ()>,
    in_flight: FastMap<CheckId, CacheKey>,
    arrived: Vec<(CheckId, CollisionVerdict)>,
    /// Checks submitted so far (the planner's statistics).
    pub submitted: usize,
}

impl CheckBroker {
    /// A broker checking `model`'s capsules inflated by `margin`.
    pub fn new(model: ArmModel, margin: f64, max_in_flight: usize) -> Self {
        Self {
            model,
            margin: margin.max(0.0),
            max_in_flight: max_in_flight.max(1),
            epoch: None,
            cache: FastMap::default(),
            queue: VecDeque::new(),
            requested: FastMap::default(),
            in_flight: FastMap::default(),
            arrived: Vec::new(),
            submitted: 0,
        }
    }

    /// The safety margin (m).
    pub fn margin(&self) -> f64 {
        self.margin
    }

    /// Forgets every cached verdict (obstacles moved) and every check asked for. Verdicts still
    /// in flight are dropped when they arrive.
    pub fn invalidate(&mut self) {
        self.cache.clear();
        self.queue.clear();
        self.requested.clear();
        self.in_flight.clear();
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
        let key = (posture_key(q), radius);
        if let Some(v) = self.cache.get(&key) {
            return Some(*v);
        }
        if self.requested.insert(key, ()).is_none() {
            self.queue.push_back((key, *q));
        }
        None
    }

    /// The cached verdict on `q` at the inflated radius, without queueing a check.
    pub fn known(&self, q: &ArmPosture) -> Option<Verdict> {
        self.cache
            .get(&(posture_key(q), CheckRadius::Inflated))
            .copied()
    }

    /// Checks waiting to be submitted plus checks in flight.
    pub fn outstanding(&self) -> usize {
        self.queue.len() + self.in_flight.len()
    }

    /// Room left under `max_in_flight`.
    pub fn room(&self) -> usize {
        self.max_in_flight.saturating_sub(self.outstanding())
    }

    /// Submits queued checks while fewer than `max_in_flight` are in flight.
    pub fn flush(&mut self, backend: &mut dyn CollisionBackend) {
        while self.in_flight.len() < self.max_in_flight {
            let Some((key, q)) = self.queue.pop_front() else {
                break;
            };
            let radius = match key.1 {
                CheckRadius::Inflated => self.model.link_radius + self.margin,
                CheckRadius::Real => self.model.link_radius,
            };
            let capsules = ArmCapsules::from_pose(&self.model.forward(&q), radius);
            let id = backend.submit(&capsules);
            self.submitted += 1;
            self.in_flight.insert(id, key);
        }
    }

    /// Files every verdict that has arrived; returns how many.
    pub fn collect(&mut self, backend: &mut dyn CollisionBackend) -> usize {
        self.arrived.clear();
        backend.collect(&mut self.arrived);
        let mut filed = 0;
        for (id, v) in self.arrived.drain(..) {
            let Some(key) = self.in_flight.remove(&id) else {
                continue;
            };
            self.requested.remove(&key);
            let verdict = if v.colliding {
                Verdict::Blocked
            } else {
                let clearance = v
                    .clearance
                    .map_or(0.0, |c| (c as f64 - CLEARANCE_SLACK).max(0.0));
                let base = match key.1 {
                    CheckRadius::Inflated => self.margin,
                    CheckRadius::Real => 0.0,
                };
                Verdict::Free {
                    cover: base + clearance,
                }
            };
            self.cache.insert(key, verdict);
            filed += 1;
        }
        filed
    }
}

/// The state of one motion check from a known-free posture to another.
#[derive(Clone, Debug)]
pub struct MotionCheck {
    /// Motion start (already known free, with its cover).
    pub from: ArmPosture,
    /// Motion end.
    pub to: ArmPosture,
    total: f64,
    /// Samples in motion order: parameter and cover once known (start included).
    samples: Vec<(f64, Option<f64>)>,
    check_motion: bool,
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
        bound: &MotionBound,
        from: ArmPosture,
        from_cover: Option<f64>,
        to: ArmPosture,
        check_motion: bool,
    ) -> Self {
        let samples = if check_motion || from_cover.is_none() {
            vec![(0.0, from_cover), (1.0, None)]
        } else {
            vec![(1.0, None)]
        };
        Self {
            from,
            to,
            total: bound.displacement(&from, &to),
            samples,
            check_motion,
        }
    }

    /// A check of a single posture (no motion).
    pub fn posture(q: ArmPosture) -> Self {
        Self {
            from: q,
            to: q,
            total: 0.0,
            samples: vec![(1.0, None)],
            check_motion: false,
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
    pub fn poll(&mut self, broker: &mut CheckBroker) -> MotionState {
        loop {
            let mut waiting = false;
            for i in 0..self.samples.len() {
                if self.samples[i].1.is_some() {
                    continue;
                }
                let q = self.at(self.samples[i].0);
                match broker.request(&q) {
                    Some(Verdict::Blocked) => return MotionState::Blocked,
                    Some(Verdict::Free { cover }) => self.samples[i].1 = Some(cover),
                    None => waiting = true,
                }
            }
            if waiting {
                return MotionState::Waiting;
            }
            let end_cover = self.samples.last().and_then(|s| s.1).unwrap_or(0.0);
            if !self.check_motion {
                return MotionState::Free(end_cover);
            }
            // Every sample known: certify each interval or subdivide it.
            let margin = broker.margin().max(1e-4);
            let mut next = Vec::with_capacity(self.samples.len() * 2);
            let mut refined = false;
            for pair in self.samples.windows(2) {
                let (t0, c0) = (pair[0].0, pair[0].1.unwrap_or(0.0));
                let (t1, c1) = (pair[1].0, pair[1].1.unwrap_or(0.0));
                next.push(pair[0]);
                let length = self.total * (t1 - t0);
                if c0 + c1 >= length {
                    continue;
                }
                // Enough new samples that, were their covers like the ends', the pieces would
                // certify; never sparser than the margin-only spacing needs.
                let by_cover = (length / (c0 + c1).max(2.0 * margin)).ceil();
                let pieces = by_cover.clamp(2.0, (length / (2.0 * margin)).ceil().max(2.0));
                if (t1 - t0) / pieces < 1e-9 {
                    // Cannot refine further: a posture with no cover next to the motion.
                    return MotionState::Blocked;
                }
                for k in 1..pieces as usize {
                    next.push((t0 + (t1 - t0) * k as f64 / pieces, None));
                }
                refined = true;
            }
            next.extend(self.samples.last().copied());
            self.samples = next;
            if !refined {
                return MotionState::Free(end_cover);
            }
        }
    }
}
