//! Collision detection for the arm's three capsule links against a scene of boxes, spheres and
//! triangle meshes, behind one interface ([`CollisionBackend`]) for every backend: the exact
//! geometric one ([`ExactBackend`]), the paper's depth maps in software ([`DepthBackend`]),
//! and the GPU depth views of the render module.
//!
//! The interface is asynchronous on purpose: a planner *submits* candidate postures and
//! *collects* verdicts when they arrive, so a GPU backend can keep a batch in flight across
//! frames of readback latency; CPU backends simply answer at once.
//!
//! Obstacles live in a [`CollisionScene`]: local-frame geometry shared through `Arc`, a BVH per
//! mesh ([`TriangleBvh`]) built once, world bounds refreshed on every move.

pub mod accuracy;
mod bvh;
pub mod depth;
pub mod distance;
pub mod exact;
mod hull;
mod scene;

pub use bvh::{Aabb, TriangleBvh};
pub use depth::{DepthBackend, DepthSettings, LinkDepthMap, LinkView};
pub use exact::ExactBackend;
pub use scene::{
    CollisionScene, Obstacle, ObstacleId, ObstacleKind, ObstacleShape, SPHERE_SUBDIVISIONS,
    TriangleMesh, box_mesh, circumscribed_icosphere, icosphere,
};

use bevy::math::{DVec3, Vec3};
use bevy::reflect::Reflect;

use crate::arm::ArmPose;

/// One of the arm's three links.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ArmLink {
    /// Shoulder to elbow.
    UpperArm,
    /// Elbow to wrist.
    Forearm,
    /// Wrist to hand tip.
    Hand,
}

impl ArmLink {
    /// The three links from the shoulder outwards.
    pub const ALL: [ArmLink; 3] = [ArmLink::UpperArm, ArmLink::Forearm, ArmLink::Hand];
}

/// A link's collision capsule: the segment from its proximal to its distal joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkSegment {
    /// Proximal joint (where the paper's camera sits).
    pub start: Vec3,
    /// Distal joint (where the camera looks).
    pub end: Vec3,
}

/// The arm's three capsules for one posture: what every backend checks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmCapsules {
    /// Upper arm, forearm and hand, in [`ArmLink::ALL`] order.
    pub links: [LinkSegment; 3],
    /// Capsule radius (the model's link radius, plus any safety margin the planner adds).
    pub radius: f32,
}

impl ArmCapsules {
    /// The capsules of a posed arm with the given radius.
    pub fn from_pose(pose: &ArmPose, radius: f64) -> Self {
        Self::from_joint_positions(
            &[pose.shoulder, pose.elbow, pose.wrist, pose.hand_tip],
            radius,
        )
    }

    /// The capsules through shoulder, elbow, wrist and hand tip
    /// ([`crate::arm::ArmModel::joint_positions`]).
    pub fn from_joint_positions(points: &[DVec3; 4], radius: f64) -> Self {
        let segment = |i: usize| LinkSegment {
            start: points[i].as_vec3(),
            end: points[i + 1].as_vec3(),
        };
        Self {
            links: [segment(0), segment(1), segment(2)],
            radius: radius as f32,
        }
    }

    /// The capsule of one link.
    pub fn link(&self, link: ArmLink) -> LinkSegment {
        self.links[link as usize]
    }
}

/// Which obstacles a check considers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Reflect)]
pub enum KindFilter {
    /// Environment and body obstacles.
    #[default]
    All,
    /// Environment obstacles only (e.g. when the body is handled elsewhere).
    EnvironmentOnly,
}

/// A backend's answer for one submitted posture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollisionVerdict {
    /// Whether any link touches an obstacle.
    pub colliding: bool,
    /// The first colliding link, when known.
    pub link: Option<ArmLink>,
    /// Signed distance from the capsules to the nearest obstacle (negative: penetration
    /// depth), for backends that measure it (the exact one).
    pub clearance: Option<f32>,
    /// Per-link clearances in [`ArmLink::ALL`] order (each a lower bound on that link's signed
    /// distance; `clearance` is their minimum), for backends that measure them. A planner uses
    /// them to let each link move by its own clearance rather than by the arm's smallest one.
    pub link_clearance: Option<[f32; 3]>,
}

impl CollisionVerdict {
    /// A free verdict without a distance.
    pub const FREE: Self = Self {
        colliding: false,
        link: None,
        clearance: None,
        link_clearance: None,
    };

    /// A free verdict whose links are at least these distances (m) from every obstacle (a
    /// lower bound, or exact); the posture's clearance is the smallest.
    pub fn free_with_link_clearance(link_clearance: [f32; 3]) -> Self {
        Self {
            colliding: false,
            link: None,
            clearance: Some(link_clearance.into_iter().fold(f32::INFINITY, f32::min)),
            link_clearance: Some(link_clearance),
        }
    }
}

/// Names a submitted check so its verdict can be matched when it arrives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct CheckId(pub u64);

/// Per-backend counters, summed over checks since the last reset.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CheckStats {
    /// Postures checked.
    pub checks: u64,
    /// Links (views) checked.
    pub links: u64,
    /// Triangles rejected by culling before rasterisation (depth backends).
    pub triangles_culled: u64,
    /// Triangles rasterised (depth backends).
    pub triangles_drawn: u64,
    /// Depth pixels compared (depth backends).
    pub pixels_compared: u64,
    /// Obstacle pairs tested with exact geometry.
    pub exact_pair_tests: u64,
}

impl CheckStats {
    /// Adds `other`'s counters to these (a batch's into a frame's, a frame's into a backend's).
    pub(crate) fn add(&mut self, other: &CheckStats) {
        self.checks += other.checks;
        self.links += other.links;
        self.triangles_culled += other.triangles_culled;
        self.triangles_drawn += other.triangles_drawn;
        self.pixels_compared += other.pixels_compared;
        self.exact_pair_tests += other.exact_pair_tests;
    }
}

/// The verdict queue of a backend that answers every check as it is submitted (the CPU
/// backends): ids in submission order, verdicts kept until collected.
#[derive(Clone, Debug, Default)]
pub struct ImmediateVerdicts {
    next_id: u64,
    ready: Vec<(CheckId, CollisionVerdict)>,
}

impl ImmediateVerdicts {
    /// Queues a verdict just computed; its id is what [`CollisionBackend::submit`] returns.
    pub fn push(&mut self, verdict: CollisionVerdict) -> CheckId {
        let id = CheckId(self.next_id);
        self.next_id += 1;
        self.ready.push((id, verdict));
        id
    }

    /// Hands every queued verdict over, as [`CollisionBackend::collect`] does.
    pub fn drain_into(&mut self, verdicts: &mut Vec<(CheckId, CollisionVerdict)>) {
        verdicts.append(&mut self.ready);
    }

    /// Verdicts not collected yet.
    pub fn len(&self) -> usize {
        self.ready.len()
    }

    /// Whether every verdict has been collected.
    pub fn is_empty(&self) -> bool {
        self.ready.is_empty()
    }
}

/// The [`CollisionBackend`] methods of a backend that answers every check as it is submitted
/// (the CPU backends), written once: the backend's inherent `check` gives each verdict, its
/// `verdicts` field ([`ImmediateVerdicts`]) keeps them until collected, and its `scene` and
/// `stats` fields are what it reports. The exact and depth backends differ only in their
/// check, their name and the kind filter of their exact queries, which each writes itself.
macro_rules! immediate_backend_methods {
    () => {
        fn submit(
            &mut self,
            capsules: &$crate::collision::ArmCapsules,
        ) -> $crate::collision::CheckId {
            let verdict = self.check(capsules);
            self.verdicts.push(verdict)
        }

        fn collect(
            &mut self,
            verdicts: &mut Vec<(
                $crate::collision::CheckId,
                $crate::collision::CollisionVerdict,
            )>,
        ) {
            self.verdicts.drain_into(verdicts);
        }

        /// Answers directly, leaving the queue (a planner's verdicts waiting for its next
        /// step) alone.
        fn check_now(
            &mut self,
            capsules: &$crate::collision::ArmCapsules,
        ) -> Option<$crate::collision::CollisionVerdict> {
            Some(self.check(capsules))
        }

        fn in_flight(&self) -> usize {
            self.verdicts.len()
        }

        fn scene(&self) -> &$crate::collision::CollisionScene {
            &self.scene
        }

        fn scene_mut(&mut self) -> &mut $crate::collision::CollisionScene {
            &mut self.scene
        }

        fn is_synchronous(&self) -> bool {
            true
        }

        fn stats(&self) -> $crate::collision::CheckStats {
            self.stats
        }

        fn reset_stats(&mut self) {
            self.stats = $crate::collision::CheckStats::default();
        }
    };
}
pub(crate) use immediate_backend_methods;

/// The one collision interface of the crate.
///
/// Backends own the obstacle scene they check against (so a GPU backend can mirror it into
/// the render world); a planner only submits postures and collects verdicts. Every verdict
/// answers a check made against the scene as it was at some moment at or after submission;
/// [`CollisionBackend::epoch`] changes whenever obstacles change, so a planner knows when to
/// re-check what it has accepted.
pub trait CollisionBackend: Send + Sync {
    /// Short name for reports (`"exact"`, `"depth"`, `"gpu"`).
    fn name(&self) -> &str;

    /// Queues a check of one posture's capsules.
    fn submit(&mut self, capsules: &ArmCapsules) -> CheckId;

    /// Appends every verdict that has arrived since the last call.
    fn collect(&mut self, verdicts: &mut Vec<(CheckId, CollisionVerdict)>);

    /// Checks submitted whose verdicts have not been collected yet.
    fn in_flight(&self) -> usize;

    /// The obstacles checked against.
    fn scene(&self) -> &CollisionScene;

    /// Mutable access to the obstacles (moves bump [`CollisionBackend::epoch`]).
    fn scene_mut(&mut self) -> &mut CollisionScene;

    /// Changes whenever the scene changes.
    fn epoch(&self) -> u64 {
        self.scene().epoch()
    }

    /// Whether verdicts arrive in the same call that submits them (CPU backends).
    fn is_synchronous(&self) -> bool;

    /// Counters since the last [`CollisionBackend::reset_stats`].
    fn stats(&self) -> CheckStats;

    /// Zeroes the counters.
    fn reset_stats(&mut self);

    /// The obstacle kinds under which this backend's [`CollisionBackend::scene`] answers its
    /// exact queries ([`CollisionBackend::ball_blocked`], [`CollisionBackend::capsule_blocked`]
    /// and [`CollisionBackend::hull_clear`]) by exact geometry; `None`, the default, for a
    /// backend whose verdicts exact geometry cannot stand in for, so that each query shows
    /// nothing.
    ///
    /// A backend whose verdicts agree with its scene's geometry (the exact one, and the depth
    /// backends, whose link culling trusts the same bounds) names its kind filter here once,
    /// rather than answering each query itself, so the three never disagree on which obstacles
    /// count. A backend that wraps another forwards the queries themselves, since the inner
    /// one may answer them otherwise.
    fn exact_geometry_filter(&self) -> Option<KindFilter> {
        None
    }

    /// Whether the ball of `radius` around `centre` surely overlaps an obstacle this backend
    /// checks against, by exact geometry.
    ///
    /// A cheap sufficient condition for a collision, not a verdict: a planner skips a wrist
    /// position for which it holds, and files a posture whose hand tip it holds for as blocked,
    /// since every capsule of that radius ending there collides. The default asks the scene
    /// ([`CollisionScene::ball_touches_obstacle`]) under the
    /// [`CollisionBackend::exact_geometry_filter`], and without one is `false`, skipping
    /// nothing.
    fn ball_blocked(&self, centre: Vec3, radius: f32) -> bool {
        self.exact_geometry_filter()
            .is_some_and(|filter| self.scene().ball_touches_obstacle(centre, radius, filter))
    }

    /// Whether the capsule of `radius` around the segment `a`–`b` surely overlaps an
    /// obstacle this backend checks against, by exact geometry: the swept
    /// [`CollisionBackend::ball_blocked`], with the same use (a cheap sufficient condition, not
    /// a verdict). A planner asks it of the wrist's straight line before trying a long
    /// motion that moves the wrist near that line.
    ///
    /// The default asks the scene in one query per obstacle
    /// ([`CollisionScene::capsule_touches_obstacle`]) under the
    /// [`CollisionBackend::exact_geometry_filter`]; without one it tests balls along the
    /// segment at most `radius` apart, so that a backend answering only `ball_blocked`
    /// answers this too.
    fn capsule_blocked(&self, a: Vec3, b: Vec3, radius: f32) -> bool {
        if let Some(filter) = self.exact_geometry_filter() {
            return self.scene().capsule_touches_obstacle(a, b, radius, filter);
        }
        let n = (a.distance(b) / radius.max(1e-3)).ceil().max(1.0) as usize;
        (0..=n).any(|i| self.ball_blocked(a.lerp(b, i as f32 / n as f32), radius))
    }

    /// Whether every capsule of `radius` whose axis lies in the convex hull of `points` (a
    /// link's axis at the two ends of a short motion) is apart from every obstacle this
    /// backend checks against, by exact geometry; `false` when that is not shown. A motion
    /// check asks it of an interval that its samples' covers leave unproven, before it samples
    /// the interval more finely (see `planner::motion`).
    ///
    /// The default asks the scene ([`CollisionScene::hull_clear`]) under the
    /// [`CollisionBackend::exact_geometry_filter`]; without one it shows nothing, so that a
    /// backend without exact geometry keeps its motions proven by its own verdicts.
    fn hull_clear(&self, points: &[Vec3; 4], radius: f32) -> bool {
        self.exact_geometry_filter()
            .is_some_and(|filter| self.scene().hull_clear(points, radius, filter))
    }

    /// Submits one check and returns its verdict if the backend answers at once.
    ///
    /// The default collects every verdict that has arrived and keeps only this one, so
    /// verdicts a planner is still waiting for are lost: backends that answer at once
    /// override it to check directly, and a backend shared by planners must not rely on it.
    fn check_now(&mut self, capsules: &ArmCapsules) -> Option<CollisionVerdict> {
        let id = self.submit(capsules);
        let mut out = Vec::new();
        self.collect(&mut out);
        out.into_iter().find(|(i, _)| *i == id).map(|(_, v)| v)
    }
}
