//! Analytic inverse kinematics in the manner of IKAN (Tolani, Goswami & Badler 2000).
//!
//! SKELETON: the API below is frozen; bodies are filled in by the arm work.

use bevy::math::{DQuat, DVec3};

use super::{ArmModel, ArmModelError, ArmPosture};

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
    /// The goal has a NaN or infinite component.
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
}

/// The one-parameter family of arm postures that put the wrist on one goal: the elbow on its
/// circle, parameterised by the swivel angle φ.
#[derive(Clone, Debug)]
pub struct ReachIk<'a> {
    model: &'a ArmModel,
    goal: IkGoal,
}

impl<'a> ReachIk<'a> {
    /// Sets up the elbow circle for `goal`, or says why it does not exist.
    pub fn new(model: &'a ArmModel, goal: &IkGoal) -> Result<Self, IkError> {
        let _ = (model, goal);
        todo!("arm work")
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
        todo!("arm work")
    }

    /// The posture at swivel `phi`, limits not enforced.
    pub fn posture(&self, phi: f64) -> ArmPosture {
        let _ = phi;
        todo!("arm work")
    }

    /// The posture at swivel `phi` if it keeps every joint within limits.
    pub fn feasible_posture(&self, phi: f64) -> Option<ArmPosture> {
        let _ = phi;
        todo!("arm work")
    }

    /// The swivel angles at which every joint is within its limits, as sorted, disjoint
    /// intervals (ends exact to 1e-6 rad).
    pub fn feasible_intervals(&self) -> Vec<SwivelInterval> {
        todo!("arm work")
    }

    /// The swivel of a posture's elbow on this goal's circle.
    pub fn swivel_of(&self, posture: &ArmPosture) -> f64 {
        let _ = posture;
        todo!("arm work")
    }

    /// The natural swivel, documented in the module docs.
    pub fn natural_swivel(&self) -> f64 {
        todo!("arm work")
    }

    /// Up to `max` feasible swivel angles spaced `spacing` apart, the one nearest `reference`
    /// first, then alternately farther on either side.
    pub fn alternatives(&self, reference: f64, spacing: f64, max: usize) -> Vec<f64> {
        let _ = (reference, spacing, max);
        todo!("arm work")
    }

    /// The default solution: nearest `previous`'s swivel when given, else the natural swivel;
    /// moved to the nearest feasible swivel when that one breaks a limit.
    pub fn solve(&self, previous: Option<&ArmPosture>) -> Result<ArmPosture, IkError> {
        let _ = previous;
        todo!("arm work")
    }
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
