//! Forward kinematics: joint angles to joint positions and link frames.

use bevy::math::{DQuat, DVec3};

use super::{ArmModel, ArmPosture, trig};

/// Where the arm is for one posture, in world coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmPose {
    /// Shoulder centre.
    pub shoulder: DVec3,
    /// Elbow centre.
    pub elbow: DVec3,
    /// Wrist centre (the planner's end effector).
    pub wrist: DVec3,
    /// Hand tip (middle-finger tip).
    pub hand_tip: DVec3,
    /// World rotation of the upper arm frame (zero pose: identity in the anatomical frame;
    /// the link runs along its −z).
    pub upper_arm_rotation: DQuat,
    /// World rotation of the forearm frame (link along its −z).
    pub forearm_rotation: DQuat,
    /// World rotation of the hand frame (link along its −z). This is the hand orientation an
    /// [`super::IkGoal::Pose`] asks for.
    pub hand_rotation: DQuat,
}

impl ArmModel {
    /// Forward kinematics of the format: `R_sh = Ry(−q0)·Rx(−q1)·Rz(q2)`, `R_fa = R_sh·Ry(−q3)`,
    /// `R_h = R_fa·Rz(q4)·Ry(−q5)·Rx(q6)`, each link along its frame's −z.
    pub fn forward(&self, q: &ArmPosture) -> ArmPose {
        let [q0, q1, q2, q3, q4, q5, q6] = q.0;
        let r_sh =
            DQuat::from_rotation_y(-q0) * DQuat::from_rotation_x(-q1) * DQuat::from_rotation_z(q2);
        let r_fa = r_sh * DQuat::from_rotation_y(-q3);
        let r_h = r_fa
            * DQuat::from_rotation_z(q4)
            * DQuat::from_rotation_y(-q5)
            * DQuat::from_rotation_x(q6);
        let down = DVec3::NEG_Z;
        let elbow = self.upper_arm * (r_sh * down);
        let wrist = elbow + self.forearm * (r_fa * down);
        let hand_tip = wrist + self.hand * (r_h * down);
        ArmPose {
            shoulder: self.shoulder,
            elbow: self.from_anatomical(elbow),
            wrist: self.from_anatomical(wrist),
            hand_tip: self.from_anatomical(hand_tip),
            upper_arm_rotation: self.rotation_from_anatomical(r_sh),
            forearm_rotation: self.rotation_from_anatomical(r_fa),
            hand_rotation: self.rotation_from_anatomical(r_h),
        }
    }

    /// The wrist position alone: [`ArmModel::joint_positions`] without the hand, whose three
    /// wrist joints it needs no sine or cosine of (the smoother's path-length estimates take
    /// several per segment).
    pub fn wrist_position(&self, q: &ArmPosture) -> DVec3 {
        let (s3, c3) = trig::sin_cos(q.0[3]);
        let (x, z) = shoulder_x_z(q);
        // The forearm direction `Ry(−q3)·(−z)` in the upper-arm frame, as in `joint_positions`.
        let fore = x * s3 - z * c3;
        self.from_anatomical(-self.upper_arm * z + self.forearm * fore)
    }

    /// Shoulder, elbow, wrist and hand tip, without the link frames: what a collision check
    /// needs, for about half the cost of [`ArmModel::forward`] (no quaternion products).
    ///
    /// The link directions are the frames' −z columns written out: with `X, Y, Z` the columns
    /// of `R_sh`, the upper arm runs along `−Z`, the forearm along `R_sh·Ry(−q3)·(−z)` and the
    /// hand along `R_sh·Ry(−q3)·Rz(q4)·Ry(−q5)·Rx(q6)·(−z)`.
    pub fn joint_positions(&self, q: &ArmPosture) -> [DVec3; 4] {
        let [_, _, _, q3, q4, q5, q6] = q.0;
        let (x, z) = shoulder_x_z(q);
        self.joint_positions_in_frame(x, z, trig::sin_cos(q3), [q4, q5, q6])
    }

    /// [`ArmModel::joint_positions`] from the upper-arm frame's x and z columns (anatomical)
    /// instead of the shoulder angles, and the sine and cosine of elbow flexion `q3`: the IK
    /// has that frame for a swivel before it solves the swivel's angles, and one elbow angle
    /// for all of a goal's swivels (`ReachIk::swivel_points_at`).
    #[inline]
    pub(super) fn joint_positions_in_frame(
        &self,
        x: DVec3,
        z: DVec3,
        (s3, c3): (f64, f64),
        [q4, q5, q6]: [f64; 3],
    ) -> [DVec3; 4] {
        let y = z.cross(x);
        let in_shoulder = |v: DVec3| x * v.x + y * v.y + z * v.z;
        // Forearm direction: Ry(−q3)·(−z) in the upper-arm frame.
        let fore = in_shoulder(DVec3::new(s3, 0.0, -c3));
        // Hand direction in the forearm frame, then through Ry(−q3). A straight hand (all
        // three wrist angles zero: the search's postures keep the start's hand, most often
        // straight) continues the forearm, without the three sines and cosines.
        let hand = if q4 == 0.0 && q5 == 0.0 && q6 == 0.0 {
            fore
        } else {
            let (s4, c4) = trig::sin_cos(q4);
            let (s5, c5) = trig::sin_cos(q5);
            let (s6, c6) = trig::sin_cos(q6);
            let w = DVec3::new(c4 * s5 * c6 - s4 * s6, s4 * s5 * c6 + c4 * s6, -c5 * c6);
            in_shoulder(DVec3::new(c3 * w.x - s3 * w.z, w.y, s3 * w.x + c3 * w.z))
        };
        let elbow = -self.upper_arm * z;
        let wrist = elbow + self.forearm * fore;
        let hand_tip = wrist + self.hand * hand;
        [
            self.shoulder,
            self.from_anatomical(elbow),
            self.from_anatomical(wrist),
            self.from_anatomical(hand_tip),
        ]
    }
}

/// The x and z columns of a posture's upper-arm frame (anatomical), what its elbow's swivel
/// on any goal's circle follows from ([`shoulder_x_z`]).
pub(crate) type UpperArmFrame = (DVec3, DVec3);

/// The x and z columns of the upper-arm frame `R_sh = Ry(−q0)·Rx(−q1)·Rz(q2)` of `q`,
/// written out (the upper arm runs along −z); for the forward kinematics of checked postures
/// and the IK's swivel of a posture, which run too often for quaternion products.
pub(crate) fn shoulder_x_z(q: &ArmPosture) -> UpperArmFrame {
    let [q0, q1, q2, ..] = q.0;
    let (s0, c0) = trig::sin_cos(q0);
    let (s1, c1) = trig::sin_cos(q1);
    let (s2, c2) = trig::sin_cos(q2);
    (
        DVec3::new(c0 * c2 + s0 * s1 * s2, s2 * c1, s0 * c2 - c0 * s1 * s2),
        DVec3::new(-s0 * c1, s1, c0 * c1),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::ArmSide;

    #[test]
    fn joint_positions_match_the_full_forward_kinematics() {
        let mut rng = crate::random::SplitMix64::new(3);
        for side in [ArmSide::Right, ArmSide::Left] {
            let arm = ArmModel::human(side).with_shoulder(DVec3::new(0.1, -0.2, 1.4));
            for i in 0..1000 {
                let mut q = ArmPosture(std::array::from_fn(|_| rng.range(-3.5, 3.5)));
                if i % 2 == 0 {
                    // A straight hand takes its own path.
                    q.0[4..].fill(0.0);
                }
                let full = arm.forward(&q);
                let points = arm.joint_positions(&q);
                for (a, b) in [full.shoulder, full.elbow, full.wrist, full.hand_tip]
                    .into_iter()
                    .zip(points)
                {
                    assert!(a.abs_diff_eq(b, 1e-12), "{q:?}: {a} vs {b}");
                }
                let wrist = arm.wrist_position(&q);
                assert!(wrist.abs_diff_eq(points[2], 1e-15), "{q:?}: {wrist}");
            }
        }
    }

    #[test]
    fn zero_pose_hangs_every_link_straight_down() {
        let arm = ArmModel::human(ArmSide::Right).with_shoulder(DVec3::new(0.0, -0.2, 1.4));
        let p = arm.forward(&ArmPosture::ZERO);
        assert!(p.elbow.abs_diff_eq(DVec3::new(0.0, -0.2, 1.1), 1e-12));
        assert!(p.wrist.abs_diff_eq(DVec3::new(0.0, -0.2, 0.83), 1e-12));
        assert!(p.hand_tip.abs_diff_eq(DVec3::new(0.0, -0.2, 0.64), 1e-12));
    }

    #[test]
    fn left_arm_is_the_mirror_image_of_the_right() {
        let right = ArmModel::human(ArmSide::Right).with_shoulder(DVec3::new(0.0, -0.2, 1.4));
        let left = right.mirrored();
        let q = ArmPosture([0.4, 0.7, -0.3, 1.1, 0.2, 0.3, -0.1]);
        let (r, l) = (right.forward(&q), left.forward(&q));
        for (a, b) in [
            (r.elbow, l.elbow),
            (r.wrist, l.wrist),
            (r.hand_tip, l.hand_tip),
        ] {
            assert!(a.abs_diff_eq(DVec3::new(b.x, -b.y, b.z), 1e-12));
        }
        // Abduction moves a left arm towards +y, away from the body.
        let raised = left.forward(&ArmPosture([0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
        assert!(raised.wrist.y > left.shoulder.y + 0.3);
    }
}
