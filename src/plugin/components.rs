//! The components a game puts on a character ([`ReachGoal`], [`ReachBlend`]) and reads back
//! ([`ReachState`]).

use std::time::Duration;

use bevy::prelude::*;

use crate::arm::ArmPosture;
use crate::planner::{PlanFailure, PlanStats};

use super::rig::RigError;

/// Where a goal is.
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
pub enum GoalTarget {
    /// A fixed world-space point.
    Point(Vec3),
    /// An entity's world position (its [`GlobalTransform`]) plus an offset in the entity's
    /// own frame, followed while it moves.
    Entity {
        /// The entity to follow.
        entity: Entity,
        /// Offset in the entity's local frame.
        offset: Vec3,
    },
}

/// Asks a character with an [`super::ArmRig`] to reach: the wrist centre (the planner's end
/// effector) goes to the target, avoiding every [`super::Obstacle`].
///
/// Changing the goal replans from the arm's current posture at once; removing it stops the
/// arm or sends it back to rest ([`super::GoalRemoved`]).
#[derive(Component, Clone, Debug, PartialEq, Reflect)]
#[reflect(Component)]
#[require(ReachState)]
pub struct ReachGoal {
    /// The target.
    pub target: GoalTarget,
    /// World rotation the hand frame should end at (the link frame of
    /// [`crate::arm::ArmPose::hand_rotation`], hand along its −z); `None` lets the planner
    /// choose a natural one.
    pub orientation: Option<Quat>,
    /// Accepted wrist distance from the target (m).
    pub tolerance: f32,
    /// Planning time limit for this goal, overriding the plugin's.
    pub time_limit: Option<Duration>,
}

impl ReachGoal {
    /// A goal at a fixed point, 1 cm tolerance.
    pub fn point(position: Vec3) -> Self {
        Self {
            target: GoalTarget::Point(position),
            orientation: None,
            tolerance: 0.01,
            time_limit: None,
        }
    }

    /// A goal following an entity's world position.
    pub fn entity(entity: Entity) -> Self {
        Self {
            target: GoalTarget::Entity {
                entity,
                offset: Vec3::ZERO,
            },
            ..Self::point(Vec3::ZERO)
        }
    }

    /// Builder: the hand orientation.
    pub fn with_orientation(mut self, orientation: Quat) -> Self {
        self.orientation = Some(orientation);
        self
    }

    /// Builder: the tolerance.
    pub fn with_tolerance(mut self, tolerance: f32) -> Self {
        self.tolerance = tolerance;
        self
    }

    /// Builder: the planning time limit.
    pub fn with_time_limit(mut self, limit: Duration) -> Self {
        self.time_limit = Some(limit);
        self
    }

    /// Builder: an offset in the followed entity's frame (no effect on a point goal).
    pub fn with_offset(mut self, offset: Vec3) -> Self {
        if let GoalTarget::Entity { offset: o, .. } = &mut self.target {
            *o = offset;
        }
        self
    }
}

/// How strongly the planned posture overrides the joints' animated pose: 1 writes the IK pose
/// as is, 0 leaves animation alone; in between blends each joint's rotation. Animate it to
/// fade IK in and out.
#[derive(Component, Clone, Copy, Debug, PartialEq, Reflect)]
#[reflect(Component)]
pub struct ReachBlend(pub f32);

impl Default for ReachBlend {
    fn default() -> Self {
        Self(1.0)
    }
}

/// Why a reach failed.
#[derive(Clone, Debug, PartialEq)]
pub enum ReachFailure {
    /// The character's [`super::ArmRig`] cannot be used.
    Rig(RigError),
    /// The planner gave up.
    Plan(PlanFailure),
    /// The entity the goal follows does not exist or has no transform.
    TargetMissing(Entity),
    /// The goal is not finite.
    NonFiniteGoal,
    /// Execution found the path blocked again and again (obstacles keep moving into it).
    Blocked,
}

impl std::fmt::Display for ReachFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Rig(e) => write!(f, "arm rig unusable: {e}"),
            Self::Plan(e) => write!(f, "planning failed: {e}"),
            Self::TargetMissing(e) => write!(f, "goal entity {e} is missing or has no transform"),
            Self::NonFiniteGoal => write!(f, "goal is not finite"),
            Self::Blocked => write!(f, "the path kept being blocked during execution"),
        }
    }
}

impl std::error::Error for ReachFailure {}

/// Where a character's reach stands.
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
#[reflect(opaque, Debug, PartialEq, Clone, Default)]
pub enum ReachPhase {
    /// No goal (or the goal was removed and the arm stays where it is).
    #[default]
    Idle,
    /// Searching for a path (first plan, retarget or replan).
    Planning,
    /// Moving along a found path.
    Moving,
    /// The wrist is at the goal.
    Reached,
    /// The reach failed.
    Failed(ReachFailure),
}

/// A character's reach as games and UIs see it: phase, the path being executed, the current
/// posture and the planner's statistics. Kept up to date by the plugin; read-only for users.
#[derive(Component, Clone, Debug, Default, PartialEq, Reflect)]
#[reflect(Component, Default)]
pub struct ReachState {
    pub(crate) phase: ReachPhase,
    pub(crate) posture: ArmPosture,
    pub(crate) path: Vec<ArmPosture>,
    pub(crate) waypoint: usize,
    pub(crate) stats: PlanStats,
    pub(crate) returning: bool,
    pub(crate) target: Option<Vec3>,
}

impl ReachState {
    /// The phase.
    pub fn phase(&self) -> &ReachPhase {
        &self.phase
    }

    /// Whether the arm is searching.
    pub fn is_planning(&self) -> bool {
        self.phase == ReachPhase::Planning
    }

    /// Whether the arm is moving along a path.
    pub fn is_moving(&self) -> bool {
        self.phase == ReachPhase::Moving
    }

    /// Whether the goal is reached.
    pub fn is_reached(&self) -> bool {
        self.phase == ReachPhase::Reached
    }

    /// Whether the reach failed.
    pub fn is_failed(&self) -> bool {
        matches!(self.phase, ReachPhase::Failed(_))
    }

    /// The failure, if the reach failed.
    pub fn failure(&self) -> Option<&ReachFailure> {
        match &self.phase {
            ReachPhase::Failed(f) => Some(f),
            _ => None,
        }
    }

    /// The arm's current (commanded) posture.
    pub fn posture(&self) -> ArmPosture {
        self.posture
    }

    /// The joint-space waypoints being executed, start first (empty while none is found).
    pub fn path(&self) -> &[ArmPosture] {
        &self.path
    }

    /// Index of the waypoint the arm is heading to.
    pub fn waypoint(&self) -> usize {
        self.waypoint
    }

    /// Planner figures of the current or last query.
    pub fn stats(&self) -> &PlanStats {
        &self.stats
    }

    /// Whether the arm is on its way back to rest after its goal was removed.
    pub fn is_returning(&self) -> bool {
        self.returning
    }

    /// World position of the wrist target being planned for, if any.
    pub fn target(&self) -> Option<Vec3> {
        self.target
    }
}
