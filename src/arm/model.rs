//! The arm's description: side, shoulder, link lengths and radius, joint limits.

use bevy::math::{DQuat, DVec3};
use bevy::reflect::Reflect;

use super::ArmPosture;
use crate::random::SplitMix64;

/// Joint names in posture order, as in the scene format.
pub const JOINT_NAMES: [&str; 7] = [
    "shoulder_flexion",
    "shoulder_abduction",
    "shoulder_rotation",
    "elbow_flexion",
    "wrist_pronation",
    "wrist_flexion",
    "wrist_deviation",
];

/// Which arm: the model is defined for a right arm and mirrored for a left one.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Reflect)]
pub enum ArmSide {
    /// The right arm, as the scene format defines it.
    #[default]
    Right,
    /// The left arm, the mirror image of the right through the sagittal plane.
    Left,
}

/// Inclusive joint range in radians.
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
pub struct JointLimit {
    /// Smallest allowed angle.
    pub lower: f64,
    /// Largest allowed angle.
    pub upper: f64,
}

impl JointLimit {
    /// A limit from its two ends.
    pub const fn new(lower: f64, upper: f64) -> Self {
        Self { lower, upper }
    }

    /// Whether `angle` lies inside the range, allowing `eps` of rounding.
    pub fn contains(&self, angle: f64, eps: f64) -> bool {
        angle >= self.lower - eps && angle <= self.upper + eps
    }
}

/// One joint as the scene format lists it: its axis in the zero pose (anatomical frame, right
/// arm) and its limit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmJoint {
    /// The format's joint name.
    pub name: &'static str,
    /// Axis in the zero pose, in the arm's anatomical frame, already mirrored for a left arm.
    pub axis: DVec3,
    /// Allowed range.
    pub limit: JointLimit,
}

/// Why an [`ArmModel`] cannot be used.
#[derive(Clone, Debug, PartialEq)]
pub enum ArmModelError {
    /// A link length is zero, negative or not finite.
    BadLength {
        /// `"upper_arm"`, `"forearm"` or `"hand"`.
        link: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The link radius is negative or not finite.
    BadRadius(f64),
    /// The shoulder position or frame is not finite.
    NonFiniteShoulder,
    /// A joint's limits are not finite or `lower > upper`.
    BadLimit {
        /// Joint index 0..7.
        joint: usize,
        /// The offending limit.
        limit: JointLimit,
    },
}

impl std::fmt::Display for ArmModelError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::BadLength { link, value } => {
                write!(f, "arm link `{link}` has unusable length {value}")
            }
            Self::BadRadius(r) => write!(f, "arm link radius {r} is unusable"),
            Self::NonFiniteShoulder => write!(f, "arm shoulder position or frame is not finite"),
            Self::BadLimit { joint, limit } => write!(
                f,
                "joint {} ({}) has unusable limits [{}, {}]",
                joint, JOINT_NAMES[*joint], limit.lower, limit.upper
            ),
        }
    }
}

impl std::error::Error for ArmModelError {}

/// A 7-DOF human arm (model `human_arm_7dof_srs_v1`): spherical shoulder, revolute elbow,
/// spherical wrist, with capsule links for collision.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmModel {
    /// Right or left arm.
    pub side: ArmSide,
    /// Shoulder centre in world coordinates.
    pub shoulder: DVec3,
    /// Rotation from the arm's anatomical frame (x forward, y left, z up) into the world.
    pub frame: DQuat,
    /// Shoulder to elbow (m).
    pub upper_arm: f64,
    /// Elbow to wrist (m).
    pub forearm: f64,
    /// Wrist to hand tip (m).
    pub hand: f64,
    /// Radius of the three collision capsules (m).
    pub link_radius: f64,
    /// Joint limits in posture order.
    pub limits: [JointLimit; 7],
}

impl ArmModel {
    /// The human joint limits of the scene format's arm.
    pub const HUMAN_LIMITS: [JointLimit; 7] = [
        JointLimit::new(-1.0, 3.1),
        JointLimit::new(-0.9, 2.9),
        JointLimit::new(-1.2, 1.5),
        JointLimit::new(0.0, 2.5),
        JointLimit::new(-1.4, 1.4),
        JointLimit::new(-1.2, 1.2),
        JointLimit::new(-0.35, 0.6),
    ];

    /// The shared scenes' arm (upper arm 0.30 m, forearm 0.27 m, hand 0.19 m, radius 0.045 m,
    /// human limits) with its shoulder at the origin of an anatomical-frame world.
    pub fn human(side: ArmSide) -> Self {
        Self {
            side,
            shoulder: DVec3::ZERO,
            frame: DQuat::IDENTITY,
            upper_arm: 0.30,
            forearm: 0.27,
            hand: 0.19,
            link_radius: 0.045,
            limits: Self::HUMAN_LIMITS,
        }
    }

    /// The same arm on the other side of the body: the shoulder is mirrored through the world
    /// plane that contains the anatomical x and z axes through the world origin.
    pub fn mirrored(&self) -> Self {
        let lateral = self.frame * DVec3::Y;
        let shoulder = self.shoulder - 2.0 * self.shoulder.dot(lateral) * lateral;
        Self {
            side: match self.side {
                ArmSide::Right => ArmSide::Left,
                ArmSide::Left => ArmSide::Right,
            },
            shoulder,
            ..self.clone()
        }
    }

    /// Builder: place the shoulder.
    pub fn with_shoulder(mut self, shoulder: DVec3) -> Self {
        self.shoulder = shoulder;
        self
    }

    /// Builder: set the anatomical-to-world rotation.
    pub fn with_frame(mut self, frame: DQuat) -> Self {
        self.frame = frame;
        self
    }

    /// Builder: set the three link lengths.
    pub fn with_lengths(mut self, upper_arm: f64, forearm: f64, hand: f64) -> Self {
        self.upper_arm = upper_arm;
        self.forearm = forearm;
        self.hand = hand;
        self
    }

    /// Builder: set the capsule radius.
    pub fn with_link_radius(mut self, radius: f64) -> Self {
        self.link_radius = radius;
        self
    }

    /// Builder: set the joint limits.
    pub fn with_limits(mut self, limits: [JointLimit; 7]) -> Self {
        self.limits = limits;
        self
    }

    /// Checks that the model can be used for kinematics; every planner entry point calls it so
    /// that a bad rig gives an error, not a panic or NaNs.
    pub fn validate(&self) -> Result<(), ArmModelError> {
        for (link, value) in [
            ("upper_arm", self.upper_arm),
            ("forearm", self.forearm),
            ("hand", self.hand),
        ] {
            if !(value.is_finite() && value > 1e-6) {
                return Err(ArmModelError::BadLength { link, value });
            }
        }
        if !(self.link_radius.is_finite() && self.link_radius >= 0.0) {
            return Err(ArmModelError::BadRadius(self.link_radius));
        }
        if !self.shoulder.is_finite() || !self.frame.is_finite() {
            return Err(ArmModelError::NonFiniteShoulder);
        }
        for (joint, limit) in self.limits.iter().enumerate() {
            if !(limit.lower.is_finite() && limit.upper.is_finite() && limit.lower <= limit.upper) {
                return Err(ArmModelError::BadLimit {
                    joint,
                    limit: *limit,
                });
            }
        }
        Ok(())
    }

    /// The seven joints with their zero-pose axes (anatomical frame, mirrored for a left arm).
    pub fn joints(&self) -> [ArmJoint; 7] {
        let right = [
            DVec3::new(0.0, -1.0, 0.0),
            DVec3::new(-1.0, 0.0, 0.0),
            DVec3::new(0.0, 0.0, 1.0),
            DVec3::new(0.0, -1.0, 0.0),
            DVec3::new(0.0, 0.0, 1.0),
            DVec3::new(0.0, -1.0, 0.0),
            DVec3::new(1.0, 0.0, 0.0),
        ];
        std::array::from_fn(|i| {
            // Mirroring a rotation axis (a pseudo-vector) through the x-z plane flips its x
            // and z components and keeps y.
            let axis = match self.side {
                ArmSide::Right => right[i],
                ArmSide::Left => DVec3::new(-right[i].x, right[i].y, -right[i].z),
            };
            ArmJoint {
                name: JOINT_NAMES[i],
                axis,
                limit: self.limits[i],
            }
        })
    }

    /// Whether every angle of `q` lies within the limits (with `eps` of rounding).
    pub fn within_limits(&self, q: &ArmPosture, eps: f64) -> bool {
        q.0.iter()
            .zip(self.limits.iter())
            .all(|(a, l)| l.contains(*a, eps))
    }

    /// A posture drawn uniformly within the joint limits, joint by joint in order: the
    /// joint-space search's samples and every seeded test draw them so.
    pub fn random_posture(&self, rng: &mut SplitMix64) -> ArmPosture {
        ArmPosture(std::array::from_fn(|i| {
            rng.range(self.limits[i].lower, self.limits[i].upper)
        }))
    }

    /// Clamps every angle into its limit.
    pub fn clamp(&self, q: &ArmPosture) -> ArmPosture {
        ArmPosture(std::array::from_fn(|i| {
            q.0[i].clamp(self.limits[i].lower, self.limits[i].upper)
        }))
    }

    /// Distance from the shoulder to the farthest reachable wrist position.
    pub fn max_wrist_reach(&self) -> f64 {
        self.upper_arm + self.forearm
    }

    /// Converts a world point into the arm's anatomical frame of a right arm, relative to the
    /// shoulder (a left arm's points are mirrored), where the kinematics are defined.
    pub fn to_anatomical(&self, world: DVec3) -> DVec3 {
        let local = self.frame.inverse() * (world - self.shoulder);
        match self.side {
            ArmSide::Right => local,
            ArmSide::Left => DVec3::new(local.x, -local.y, local.z),
        }
    }

    /// The inverse of [`ArmModel::to_anatomical`].
    pub fn from_anatomical(&self, local: DVec3) -> DVec3 {
        let local = match self.side {
            ArmSide::Right => local,
            ArmSide::Left => DVec3::new(local.x, -local.y, local.z),
        };
        self.shoulder + self.frame * local
    }

    /// Converts a world rotation into the right-arm anatomical frame (mirrored for a left arm).
    pub fn rotation_to_anatomical(&self, world: DQuat) -> DQuat {
        let local = self.frame.inverse() * world;
        match self.side {
            ArmSide::Right => local,
            // S R S with S = diag(1,-1,1): in quaternion terms, negate the x and z parts.
            ArmSide::Left => DQuat::from_xyzw(-local.x, local.y, -local.z, local.w),
        }
    }

    /// The inverse of [`ArmModel::rotation_to_anatomical`].
    pub fn rotation_from_anatomical(&self, local: DQuat) -> DQuat {
        let local = match self.side {
            ArmSide::Right => local,
            ArmSide::Left => DQuat::from_xyzw(-local.x, local.y, -local.z, local.w),
        };
        self.frame * local
    }
}
