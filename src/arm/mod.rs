//! The 7-DOF human arm of model `human_arm_7dof_srs_v1`: its description ([`ArmModel`]),
//! forward kinematics ([`ArmModel::forward`]) and analytic, IKAN-style inverse kinematics
//! ([`ik`]).
//!
//! Everything here is `f64` so that IK round trips hold to 1e-6 m; the collision core works in
//! `f32` and converts at its boundary.
//!
//! ## Frames
//! The arm's own *anatomical frame* is the one of the scene format: x forward, y left, z up,
//! with the zero pose hanging along −z. [`ArmModel::frame`] rotates that frame into the world
//! (identity for scene files read in their own frame, [`FILE_TO_BEVY`] for Bevy's y-up world),
//! so the same kinematics serve every world convention. A left arm is the mirror image of a
//! right arm through the sagittal (x–z) plane: the same joint angle means the same anatomical
//! motion on both sides.

pub mod ik;
mod kinematics;
mod model;
pub(crate) mod trig;

pub use ik::{
    AlternativePostures, ElbowCircle, IkError, IkGoal, MIN_WALK_SPACING, ReachIk, SwivelInterval,
};
pub use kinematics::ArmPose;
pub(crate) use kinematics::{UpperArmFrame, shoulder_x_z};
pub use model::{ArmJoint, ArmModel, ArmModelError, ArmSide, JOINT_NAMES, JointLimit};

use bevy::math::{DMat3, DQuat, DVec3};
use bevy::reflect::Reflect;

/// Rotation from the scene file's frame (x forward, y left, z up) to Bevy's (y up, −z
/// forward): x_bevy = −y, y_bevy = z, z_bevy = −x.
pub const FILE_TO_BEVY: DQuat = {
    // Columns are the images of the file's basis vectors; this is the quaternion of
    // [[0,-1,0],[0,0,1],[-1,0,0]] (rows), precomputed so it can be a constant.
    DQuat::from_xyzw(-0.5, 0.5, 0.5, 0.5)
};

/// The file-frame to Bevy-frame rotation as a matrix (handy for tests and conversions).
pub fn file_to_bevy_matrix() -> DMat3 {
    DMat3::from_cols(
        DVec3::new(0.0, 0.0, -1.0),
        DVec3::new(-1.0, 0.0, 0.0),
        DVec3::new(0.0, 1.0, 0.0),
    )
}

/// Seven joint angles in radians, in the order and sign convention of the scene format:
/// shoulder flexion, abduction, rotation, elbow flexion, wrist pronation, flexion, deviation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Reflect)]
pub struct ArmPosture(pub [f64; 7]);

impl ArmPosture {
    /// The zero pose: arm hanging, palm forward.
    pub const ZERO: Self = Self([0.0; 7]);

    /// Linear interpolation in joint space (`t` in `[0, 1]`), the motion the planner executes
    /// between two waypoints.
    pub fn lerp(&self, other: &Self, t: f64) -> Self {
        let mut q = [0.0; 7];
        for (i, v) in q.iter_mut().enumerate() {
            *v = self.0[i] + (other.0[i] - self.0[i]) * t;
        }
        Self(q)
    }

    /// Largest absolute joint change between two postures (radians).
    pub fn max_abs_diff(&self, other: &Self) -> f64 {
        self.0
            .iter()
            .zip(other.0.iter())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }

    /// The wrist angles `q4..q6` (pronation, flexion, deviation): the hand's own joints, which
    /// position goals leave free.
    pub fn wrist_angles(&self) -> [f64; 3] {
        [self.0[4], self.0[5], self.0[6]]
    }

    /// Euclidean length of the joint change (radians), the joint-path metric of the benchmark.
    pub fn distance(&self, other: &Self) -> f64 {
        self.0
            .iter()
            .zip(other.0.iter())
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt()
    }

    /// Whether every angle is finite.
    pub fn is_finite(&self) -> bool {
        self.0.iter().all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_to_bevy_constant_matches_the_documented_axis_mapping() {
        let m = file_to_bevy_matrix();
        let q = DQuat::from_mat3(&m);
        assert!(q.abs_diff_eq(FILE_TO_BEVY, 1e-12) || q.abs_diff_eq(-FILE_TO_BEVY, 1e-12));
        let v = FILE_TO_BEVY * DVec3::new(1.0, 2.0, 3.0);
        assert!(v.abs_diff_eq(DVec3::new(-2.0, 3.0, -1.0), 1e-12));
    }
}
