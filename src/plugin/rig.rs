//! From a character's skeleton to an [`ArmModel`] and back: [`ArmRig`] names the joints, the
//! rig build measures the arm from their rest transforms, and joint writing turns a posture
//! into the joints' local [`Transform`]s.
//!
//! ## Conventions
//! - The character entity (the one carrying [`ArmRig`]) defines the arm's anatomical frame:
//!   [`ArmRig::forward`] and [`ArmRig::up`] are directions in the character's local frame
//!   (default: faces +Z, up +Y, as glTF characters are modelled). The anatomical frame is
//!   x = forward, z = up, y = up × forward (the character's left), rotated into the world by
//!   the character's rotation.
//! - The shoulder joint stays where the skeleton puts it (fixed to its parent); only its
//!   rotation is written. Elbow, wrist and hand end are moved by their parents' rotations;
//!   their translations are written only when a joint is not a direct child of the previous
//!   one (twist bones in between).
//! - Link lengths are the distances between the joints' rest world positions.
//! - Bones may have any rest orientation. At build time the rig finds the posture `q_rest`
//!   whose forward kinematics put elbow, wrist and hand end exactly at their rest positions
//!   (upper-arm twist from the elbow's bend plane, hand direction from the hand bone), and
//!   keeps for every bone the offset `offset = link_frame(q_rest)⁻¹ · bone_rest_world`. At run
//!   time `bone_world = link_frame(q) · offset` and `local = parent_world⁻¹ · bone_world`, so
//!   the rest posture reproduces the rest pose exactly and any other posture moves each bone
//!   rigidly with its link.

use bevy::math::{DQuat, DVec3};
use bevy::prelude::*;

use crate::arm::ik::{shoulder_angles, wrist_angles_for_direction};
use crate::arm::{ArmModel, ArmModelError, ArmPose, ArmPosture, ArmSide, JointLimit};

/// The character's arm: four joint entities of its skeleton and how to read them.
///
/// Needs a [`Transform`] on the character and on each joint (joints are normally descendants
/// of the character; the rig reads rest poses by composing local transforms up the
/// [`ChildOf`] chain, so it works in the frame the entities are spawned).
#[derive(Component, Clone, Debug, PartialEq, Reflect)]
#[reflect(Component)]
#[require(super::ReachState, super::ReachBlend, super::systems::ArmPlanner)]
pub struct ArmRig {
    /// Right or left arm.
    pub side: ArmSide,
    /// The upper-arm bone, whose origin is the shoulder joint centre.
    pub shoulder: Entity,
    /// The forearm bone, origin at the elbow.
    pub elbow: Entity,
    /// The hand bone, origin at the wrist centre.
    pub wrist: Entity,
    /// An end site at the hand tip (middle-finger tip); only its position is used.
    pub hand_end: Entity,
    /// The character's forward direction in its own frame.
    pub forward: Vec3,
    /// The character's up direction in its own frame.
    pub up: Vec3,
    /// Radius of the arm's collision capsules (m).
    pub link_radius: f32,
    /// Joint limits; `None` uses [`ArmModel::HUMAN_LIMITS`].
    pub limits: Option<[JointLimit; 7]>,
}

impl ArmRig {
    /// A rig from its four joints; facing +Z, up +Y, 4.5 cm capsules, human limits.
    pub fn new(
        side: ArmSide,
        shoulder: Entity,
        elbow: Entity,
        wrist: Entity,
        hand_end: Entity,
    ) -> Self {
        Self {
            side,
            shoulder,
            elbow,
            wrist,
            hand_end,
            forward: Vec3::Z,
            up: Vec3::Y,
            link_radius: 0.045,
            limits: None,
        }
    }

    /// Builder: the character's forward and up directions in its own frame.
    pub fn with_facing(mut self, forward: Vec3, up: Vec3) -> Self {
        self.forward = forward;
        self.up = up;
        self
    }

    /// Builder: capsule radius.
    pub fn with_link_radius(mut self, radius: f32) -> Self {
        self.link_radius = radius;
        self
    }

    /// Builder: joint limits.
    pub fn with_limits(mut self, limits: [JointLimit; 7]) -> Self {
        self.limits = Some(limits);
        self
    }

    /// The joints in [`RigJoint::ALL`] order.
    pub fn joints(&self) -> [Entity; 4] {
        [self.shoulder, self.elbow, self.wrist, self.hand_end]
    }
}

/// One of the rig's joints.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Reflect)]
pub enum RigJoint {
    /// Shoulder (upper-arm bone).
    Shoulder,
    /// Elbow (forearm bone).
    Elbow,
    /// Wrist (hand bone).
    Wrist,
    /// Hand tip end site.
    HandEnd,
}

impl RigJoint {
    /// From the shoulder outwards.
    pub const ALL: [RigJoint; 4] = [Self::Shoulder, Self::Elbow, Self::Wrist, Self::HandEnd];
}

/// Why an [`ArmRig`] cannot be built.
#[derive(Clone, Debug, PartialEq)]
pub enum RigError {
    /// A joint entity does not exist.
    MissingJoint {
        /// Which joint.
        joint: RigJoint,
        /// The entity named.
        entity: Entity,
    },
    /// A joint entity (or one of its ancestors) has no [`Transform`].
    NoTransform {
        /// Which joint.
        joint: RigJoint,
        /// The entity lacking it.
        entity: Entity,
    },
    /// The character entity has no [`Transform`].
    CharacterWithoutTransform,
    /// Two consecutive joints sit at the same place.
    ZeroLength {
        /// `"upper_arm"`, `"forearm"` or `"hand"`.
        link: &'static str,
        /// The measured length (m).
        length: f32,
    },
    /// The same entity is used for two joints.
    DuplicateJoint(Entity),
    /// Forward and up are zero, parallel or not finite.
    BadFacing,
    /// The measured model is unusable (limits, radius, non-finite transforms).
    Model(ArmModelError),
    /// The joints form a cycle in the hierarchy.
    HierarchyCycle(Entity),
}

impl std::fmt::Display for RigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::MissingJoint { joint, entity } => {
                write!(f, "{joint:?} joint entity {entity} does not exist")
            }
            Self::NoTransform { joint, entity } => write!(
                f,
                "{joint:?} joint: entity {entity} (the joint or an ancestor) has no Transform"
            ),
            Self::CharacterWithoutTransform => write!(f, "the character entity has no Transform"),
            Self::ZeroLength { link, length } => {
                write!(
                    f,
                    "arm link `{link}` has zero length ({length} m) in the rest pose"
                )
            }
            Self::DuplicateJoint(e) => write!(f, "entity {e} is used for two joints"),
            Self::BadFacing => write!(f, "the rig's forward and up directions are unusable"),
            Self::Model(e) => write!(f, "{e}"),
            Self::HierarchyCycle(e) => write!(f, "the hierarchy above {e} has a cycle"),
        }
    }
}

impl std::error::Error for RigError {}

/// A joint's world transform found by composing local [`Transform`]s up the hierarchy, so it
/// is right even before (or between) transform propagations.
pub(crate) fn compose_world(
    entity: Entity,
    transforms: &Query<(&Transform, Option<&ChildOf>)>,
) -> Result<GlobalTransform, Entity> {
    compose_world_with(entity, |e| {
        transforms
            .get(e)
            .ok()
            .map(|(t, p)| (*t, p.map(|p| p.parent())))
    })
}

/// [`compose_world`] over any lookup of (local transform, parent).
pub(crate) fn compose_world_with(
    entity: Entity,
    lookup: impl Fn(Entity) -> Option<(Transform, Option<Entity>)>,
) -> Result<GlobalTransform, Entity> {
    let mut chain = Vec::new();
    let mut current = entity;
    loop {
        let Some((transform, parent)) = lookup(current) else {
            return Err(current);
        };
        chain.push(transform);
        if chain.len() > 4096 {
            return Err(current);
        }
        match parent {
            Some(p) => current = p,
            None => break,
        }
    }
    let mut world = GlobalTransform::IDENTITY;
    for t in chain.iter().rev() {
        world = world.mul_transform(*t);
    }
    Ok(world)
}

/// What the rig build measured: the model, the rest posture and each bone's offset from its
/// link frame.
#[derive(Clone, Debug)]
pub(crate) struct BuiltRig {
    /// The rig this was built from (rebuilt when it changes).
    pub rig: ArmRig,
    /// The arm, in world coordinates at the time of the last update.
    pub model: ArmModel,
    /// The posture that reproduces the rest pose (may break limits).
    pub rest_posture: ArmPosture,
    /// Bone rotation relative to its link frame, shoulder/elbow/wrist.
    pub offsets: [DQuat; 3],
    /// Rest local transforms of the four joints.
    pub rest_locals: [Transform; 4],
    /// Whether each of elbow, wrist and hand end is a direct child of the previous joint.
    pub direct_child: [bool; 3],
    /// Anatomical frame relative to the character, to follow a turning character.
    pub frame_in_character: DQuat,
}

/// The anatomical frame (x forward, y left, z up) in the character's frame.
fn anatomical_frame(forward: Vec3, up: Vec3) -> Option<DQuat> {
    let f = forward.as_dvec3();
    let u = up.as_dvec3();
    if !f.is_finite() || !u.is_finite() {
        return None;
    }
    let x = f.try_normalize()?;
    let z = (u - u.dot(x) * x).try_normalize()?;
    let y = z.cross(x);
    Some(DQuat::from_mat3(&bevy::math::DMat3::from_cols(x, y, z)).normalize())
}

/// Builds the rig: measures the arm, finds the rest posture and the bone offsets.
pub(crate) fn build_rig(
    character: Entity,
    rig: &ArmRig,
    transforms: &Query<(&Transform, Option<&ChildOf>)>,
    exists: impl Fn(Entity) -> bool,
) -> Result<BuiltRig, RigError> {
    let joints = rig.joints();
    for (i, a) in joints.iter().enumerate() {
        if joints[i + 1..].contains(a) {
            return Err(RigError::DuplicateJoint(*a));
        }
    }
    let character_world =
        compose_world(character, transforms).map_err(|_| RigError::CharacterWithoutTransform)?;
    let mut worlds = [GlobalTransform::IDENTITY; 4];
    let mut rest_locals = [Transform::IDENTITY; 4];
    let mut parents = [None; 4];
    for (k, joint) in RigJoint::ALL.iter().enumerate() {
        let entity = joints[k];
        if !exists(entity) {
            return Err(RigError::MissingJoint {
                joint: *joint,
                entity,
            });
        }
        worlds[k] = compose_world(entity, transforms).map_err(|e| RigError::NoTransform {
            joint: *joint,
            entity: e,
        })?;
        let (t, p) = transforms.get(entity).map_err(|_| RigError::NoTransform {
            joint: *joint,
            entity,
        })?;
        rest_locals[k] = *t;
        parents[k] = p.map(|p| p.parent());
    }
    let p: [DVec3; 4] = std::array::from_fn(|k| worlds[k].translation().as_dvec3());
    for (name, a, b) in [("upper_arm", 0, 1), ("forearm", 1, 2), ("hand", 2, 3)] {
        let length = p[a].distance(p[b]);
        if !length.is_finite() || length < 1e-4 {
            return Err(RigError::ZeroLength {
                link: name,
                length: length as f32,
            });
        }
    }
    let frame_in_character = anatomical_frame(rig.forward, rig.up).ok_or(RigError::BadFacing)?;
    let (_, character_rotation, _) = character_world.to_scale_rotation_translation();
    let frame = (character_rotation.as_dquat() * frame_in_character).normalize();
    let model = ArmModel::human(rig.side)
        .with_shoulder(p[0])
        .with_frame(frame)
        .with_lengths(
            p[0].distance(p[1]),
            p[1].distance(p[2]),
            p[2].distance(p[3]),
        )
        .with_link_radius(rig.link_radius as f64)
        .with_limits(rig.limits.unwrap_or(ArmModel::HUMAN_LIMITS));
    model.validate().map_err(RigError::Model)?;

    let rest_posture = posture_from_positions(&model, p[1], p[2], p[3]);
    let pose = model.forward(&rest_posture);
    let offsets: [DQuat; 3] = std::array::from_fn(|k| {
        let (_, bone, _) = worlds[k].to_scale_rotation_translation();
        (link_rotations(&pose)[k].inverse() * bone.as_dquat()).normalize()
    });
    Ok(BuiltRig {
        rig: rig.clone(),
        model,
        rest_posture,
        offsets,
        rest_locals,
        direct_child: [
            parents[1] == Some(joints[0]),
            parents[2] == Some(joints[1]),
            parents[3] == Some(joints[2]),
        ],
        frame_in_character,
    })
}

/// The world rotations of the three link frames of a pose.
pub(crate) fn link_rotations(pose: &ArmPose) -> [DQuat; 3] {
    [
        pose.upper_arm_rotation,
        pose.forearm_rotation,
        pose.hand_rotation,
    ]
}

/// The posture whose forward kinematics put the elbow, wrist and hand tip on the given world
/// positions (the link lengths must be the model's), within the joint limits wherever a
/// posture within them does: of the equivalent joint angles, those the limits allow. A
/// skeleton's rest pose may still lie outside every such posture; the planner then starts
/// from the posture clamped into the limits.
///
/// The upper-arm frame has its −z along the upper arm and its x toward the forearm's bend
/// (the elbow flexes about the frame's −y); a straight arm takes the bend direction from the
/// hand, then from the anatomical forward axis. Its Euler branch is chosen as IK chooses it.
/// The wrist keeps zero pronation where flexion and deviation then fit their limits, and is
/// otherwise turned as little as lets them fit ([`wrist_angles_for_direction`]).
pub(crate) fn posture_from_positions(
    model: &ArmModel,
    elbow: DVec3,
    wrist: DVec3,
    hand_tip: DVec3,
) -> ArmPosture {
    let s = model.to_anatomical(model.shoulder);
    let e = model.to_anatomical(elbow);
    let w = model.to_anatomical(wrist);
    let h = model.to_anatomical(hand_tip);
    let u = (e - s).normalize();
    let f = (w - e).normalize();
    let d = (h - w).normalize();
    let q3 = u.dot(f).clamp(-1.0, 1.0).acos();
    // A direction nearly along the upper arm says nothing about the twist: its perpendicular
    // part is rounding noise, which would give a random twist (out of limits, then clamped,
    // twisting the skin) for a straight arm with the hand in line.
    let perpendicular = |v: DVec3| {
        let p = v - v.dot(u) * u;
        (p.length() > 1e-4).then(|| p.normalize())
    };
    let x = perpendicular(f)
        .or_else(|| perpendicular(d))
        .or_else(|| perpendicular(DVec3::X))
        .or_else(|| perpendicular(DVec3::Y))
        .unwrap_or(DVec3::X);
    let z = -u;
    let y = z.cross(x);
    let r_sh = DQuat::from_mat3(&bevy::math::DMat3::from_cols(x, y, z)).normalize();
    // The frame has two Euler decompositions (and 2π shifts of each angle): an arm raised
    // beyond abduction π/2 reads as the other one, so take the one within the limits, as IK
    // does. Clamping the wrong one would move the arm away from the skeleton's pose.
    let ([q0, q1, q2], _) = shoulder_angles(x, y, z, &model.limits[0..3], None);
    let r_fa = r_sh * DQuat::from_rotation_y(-q3);
    let local = (r_fa.inverse() * d).normalize();
    let ([q4, q5, q6], _) = wrist_angles_for_direction(local, &model.limits[4..7]);
    ArmPosture([q0, q1, q2, q3, q4, q5, q6])
}

/// Spawns an arm of plain entities (no meshes) for `model` in the posture `posture` under
/// `character`, and returns the [`ArmRig`] naming them (insert it on the character).
///
/// Each bone gets the world rotation `link_frame(posture) · bone_offsets[k]` (shoulder,
/// elbow, wrist), so any bone rest orientation can be produced; identity offsets give bones
/// whose −z runs along their link. The rig's facing is taken from `model.frame` relative to
/// the character. Handy for prototypes and tests; real characters name their skeleton's
/// joints with [`ArmRig::new`].
pub fn spawn_plain_arm(
    world: &mut World,
    character: Entity,
    model: &ArmModel,
    posture: &ArmPosture,
    bone_offsets: [Quat; 3],
) -> ArmRig {
    let character_world = {
        let mut state = world.query::<(&Transform, Option<&ChildOf>)>();
        let query = state.query(world);
        compose_world_with(character, |e| {
            query.get(e).ok().map(|(t, p)| (*t, p.map(|p| p.parent())))
        })
        .unwrap_or(GlobalTransform::IDENTITY)
    };
    let pose = model.forward(posture);
    let links = link_rotations(&pose);
    let positions = [pose.shoulder, pose.elbow, pose.wrist, pose.hand_tip];
    let mut parent = character;
    let mut parent_world = character_world;
    let mut joints = [Entity::PLACEHOLDER; 4];
    for k in 0..4 {
        let rotation = if k < 3 {
            (links[k].as_quat() * bone_offsets[k]).normalize()
        } else {
            (links[2].as_quat() * bone_offsets[2]).normalize()
        };
        let bone_world = GlobalTransform::from(
            Transform::from_translation(positions[k].as_vec3()).with_rotation(rotation),
        );
        let local =
            Transform::from_matrix((parent_world.affine().inverse() * bone_world.affine()).into());
        joints[k] = world.spawn((local, ChildOf(parent))).id();
        parent = joints[k];
        parent_world = bone_world;
    }
    let (_, character_rotation, _) = character_world.to_scale_rotation_translation();
    let in_character = character_rotation.inverse() * model.frame.as_quat();
    ArmRig::new(model.side, joints[0], joints[1], joints[2], joints[3])
        .with_facing(in_character * Vec3::X, in_character * Vec3::Z)
        .with_link_radius(model.link_radius as f32)
        .with_limits(model.limits)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::FILE_TO_BEVY;
    use crate::random::SplitMix64;

    #[test]
    fn straight_arm_with_the_hand_in_line_reads_as_no_twist() {
        for side in [ArmSide::Right, ArmSide::Left] {
            let model = ArmModel::human(side)
                .with_shoulder(DVec3::new(0.3, 1.4, -0.2))
                .with_frame(DQuat::from_rotation_y(0.7) * FILE_TO_BEVY);
            let straight = ArmPosture::ZERO;
            let pose = model.forward(&straight);
            // Rounding noise of the size a glTF skeleton's f32 transforms carry.
            let noise = DVec3::new(3e-8, -2e-8, 1e-8);
            let found = posture_from_positions(
                &model,
                pose.elbow + noise,
                pose.wrist - noise,
                pose.hand_tip + noise,
            );
            assert!(
                found.max_abs_diff(&straight) < 1e-3,
                "{side:?}: {found:?} for a straight arm"
            );
        }
    }

    #[test]
    fn posture_from_positions_reproduces_every_joint_position() {
        let mut rng = SplitMix64::new(7);
        for side in [ArmSide::Right, ArmSide::Left] {
            let model = ArmModel::human(side)
                .with_shoulder(DVec3::new(0.3, 1.4, -0.2))
                .with_frame(DQuat::from_rotation_y(0.7) * FILE_TO_BEVY);
            for _ in 0..500 {
                let q = model.random_posture(&mut rng);
                let pose = model.forward(&q);
                let found = posture_from_positions(&model, pose.elbow, pose.wrist, pose.hand_tip);
                // A posture within the limits reads as one within them: the planner clamps
                // the rest posture, and clamping one outside would move the arm.
                assert!(
                    model.within_limits(&found, 1e-9),
                    "{side:?} {q:?} read as {found:?}, outside the limits"
                );
                let back = model.forward(&found);
                for (a, b) in [
                    (pose.elbow, back.elbow),
                    (pose.wrist, back.wrist),
                    (pose.hand_tip, back.hand_tip),
                ] {
                    assert!(
                        a.distance(b) < 1e-9,
                        "{side:?} {q:?} -> {found:?}: {a} vs {b}"
                    );
                }
            }
        }
    }
}
