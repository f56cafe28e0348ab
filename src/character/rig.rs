//! Turning a spawned skeleton into an [`ArmRig`] and body obstacles, by bone names.

use bevy::prelude::*;

use crate::arm::ArmSide;
use crate::plugin::{ArmRig, Obstacle};

use super::naming::{BoneNaming, find_bone};

/// Put this on a character's root entity (the one with `WorldAssetRoot`, or any entity whose
/// descendants are the skeleton's bones with [`Name`]s). Once the bones exist,
/// [`CharacterRigPlugin`] finds the arm's joints by name, inserts an [`ArmRig`] on the root and
/// spawns the torso and head as [`Obstacle::body`] children of their bones, so the arm plans
/// around its own body and other characters' arms avoid it.
///
/// The root's local frame says where the character faces: glTF characters face +z with +y up,
/// the defaults. On success the component is replaced by [`ArmRig`]; on failure by
/// [`CharacterRigError`].
#[derive(Component, Clone, Debug, PartialEq)]
pub struct RigFromSkeleton {
    /// Which arm.
    pub side: ArmSide,
    /// The naming to use; `None` detects one of [`BoneNaming::presets`].
    pub naming: Option<BoneNaming>,
    /// Spawn the torso and head obstacles.
    pub body_obstacles: bool,
    /// The character's forward direction in the root's local frame.
    pub forward: Vec3,
    /// The character's up direction in the root's local frame.
    pub up: Vec3,
    /// Radius of the arm's collision capsules (m).
    pub link_radius: f32,
}

impl RigFromSkeleton {
    /// A rig for `side`, naming detected, body obstacles on, facing +z.
    pub fn new(side: ArmSide) -> Self {
        Self {
            side,
            naming: None,
            body_obstacles: true,
            forward: Vec3::Z,
            up: Vec3::Y,
            link_radius: 0.045,
        }
    }

    /// Builder: use this naming instead of detecting one.
    pub fn with_naming(mut self, naming: BoneNaming) -> Self {
        self.naming = Some(naming);
        self
    }

    /// Builder: do not spawn torso and head obstacles.
    pub fn without_body_obstacles(mut self) -> Self {
        self.body_obstacles = false;
        self
    }

    /// Builder: the character's forward and up directions in the root's frame.
    pub fn with_facing(mut self, forward: Vec3, up: Vec3) -> Self {
        self.forward = forward;
        self.up = up;
        self
    }
}

/// Why a rig could not be built from a skeleton; left on the root entity in place of
/// [`RigFromSkeleton`].
#[derive(Component, Clone, Debug, PartialEq)]
pub enum CharacterRigError {
    /// No preset naming matches the skeleton's bone names: give one with
    /// [`RigFromSkeleton::with_naming`].
    UnknownNaming {
        /// A few of the bone names found, to help write a [`BoneNaming`].
        sample: Vec<String>,
    },
    /// A bone of the naming is not in the skeleton.
    MissingBone {
        /// The role (`"shoulder"`, `"elbow"`, `"wrist"`, `"hand end"`).
        role: &'static str,
        /// The names that were tried.
        candidates: Vec<String>,
    },
}

impl std::fmt::Display for CharacterRigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::UnknownNaming { sample } => write!(
                f,
                "no known bone naming matches this skeleton (bones include {sample:?})"
            ),
            Self::MissingBone { role, candidates } => {
                write!(
                    f,
                    "no {role} bone: none of {candidates:?} is in the skeleton"
                )
            }
        }
    }
}

impl std::error::Error for CharacterRigError {}

/// Marks the torso and head obstacles spawned for a character.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodyPart {
    /// The torso box, from the lowest torso bone to the neck.
    Torso,
    /// The head sphere.
    Head,
}

/// Builds [`ArmRig`]s from skeletons for entities with [`RigFromSkeleton`].
#[derive(Clone, Copy, Debug, Default)]
pub struct CharacterRigPlugin;

impl Plugin for CharacterRigPlugin {
    fn build(&self, app: &mut App) {
        #[cfg(feature = "gltf")]
        register_gltf_character_types(app);
        app.add_systems(
            Update,
            rig_from_skeleton.before(crate::plugin::ReachPlannerSystems::SyncObstacles),
        );
    }
}

/// World transform of `entity` composed from the local transforms up the hierarchy, so it is
/// right in the frame the skeleton spawned, before transform propagation has run.
fn compose(entity: Entity, transforms: &Query<(&Transform, Option<&ChildOf>)>) -> Transform {
    let mut chain = Vec::new();
    let mut current = Some(entity);
    while let Some(e) = current {
        let Ok((t, parent)) = transforms.get(e) else {
            break;
        };
        chain.push(*t);
        current = parent.map(|p| p.parent());
        if chain.len() > 1024 {
            break;
        }
    }
    let mut world = GlobalTransform::IDENTITY;
    for t in chain.iter().rev() {
        world = world.mul_transform(*t);
    }
    world.compute_transform()
}

/// The arm's four joints found by `naming` among `(entity, name)` bones.
pub fn find_arm_joints(
    bones: &[(Entity, &str)],
    naming: &BoneNaming,
    side: ArmSide,
) -> Result<[Entity; 4], CharacterRigError> {
    const ROLES: [&str; 4] = ["shoulder", "elbow", "wrist", "hand end"];
    let roles = naming.arm(side);
    let mut joints = [Entity::PLACEHOLDER; 4];
    for (k, candidates) in roles.iter().enumerate() {
        joints[k] = find_bone(bones.iter().copied(), candidates).ok_or_else(|| {
            CharacterRigError::MissingBone {
                role: ROLES[k],
                candidates: candidates.clone(),
            }
        })?;
    }
    Ok(joints)
}

fn rig_from_skeleton(
    mut commands: Commands,
    roots: Query<(Entity, &RigFromSkeleton), Without<ArmRig>>,
    children: Query<&Children>,
    names: Query<&Name>,
    transforms: Query<(&Transform, Option<&ChildOf>)>,
) {
    for (root, request) in &roots {
        let bones: Vec<(Entity, &str)> = children
            .iter_descendants(root)
            .filter_map(|e| names.get(e).ok().map(|n| (e, n.as_str())))
            .collect();
        if bones.is_empty() {
            continue; // the scene has not spawned yet
        }
        let naming = match &request.naming {
            Some(n) => Some(n.clone()),
            None => BoneNaming::detect(bones.iter().map(|(_, n)| *n)),
        };
        let result = naming
            .ok_or_else(|| CharacterRigError::UnknownNaming {
                sample: bones.iter().take(8).map(|(_, n)| n.to_string()).collect(),
            })
            .and_then(|naming| {
                find_arm_joints(&bones, &naming, request.side).map(|joints| (naming, joints))
            });
        let (naming, [shoulder, elbow, wrist, hand_end]) = match result {
            Ok(found) => found,
            Err(e) => {
                warn!("character {root}: {e}");
                commands.entity(root).remove::<RigFromSkeleton>().insert(e);
                continue;
            }
        };
        commands.entity(root).remove::<RigFromSkeleton>().insert(
            ArmRig::new(request.side, shoulder, elbow, wrist, hand_end)
                .with_facing(request.forward, request.up)
                .with_link_radius(request.link_radius),
        );
        if request.body_obstacles {
            spawn_body_obstacles(&mut commands, root, request, &naming, &bones, &transforms);
        }
    }
}

/// The torso box and head sphere, sized from the skeleton: the torso spans the lowest torso
/// bone to the neck and is as wide as the shoulders allow with a hanging arm clear of it; the
/// head's radius follows the shoulder width.
fn spawn_body_obstacles(
    commands: &mut Commands,
    root: Entity,
    request: &RigFromSkeleton,
    naming: &BoneNaming,
    bones: &[(Entity, &str)],
    transforms: &Query<(&Transform, Option<&ChildOf>)>,
) {
    let find = |c: &[String]| find_bone(bones.iter().copied(), c);
    let (Some(bottom), Some(top)) = (find(&naming.torso_bottom), find(&naming.torso_top)) else {
        warn!("character {root}: no torso bones for body obstacles");
        return;
    };
    let root_world = compose(root, transforms);
    let forward = (root_world.rotation * request.forward).normalize_or_zero();
    let up0 = (root_world.rotation * request.up).normalize_or_zero();
    let lateral = up0.cross(forward).normalize_or_zero(); // the character's left
    let up = forward.cross(lateral);
    let body_rotation = Quat::from_mat3(&Mat3::from_cols(lateral, up, forward));

    let p_bottom = compose(bottom, transforms).translation;
    let p_top = compose(top, transforms).translation;
    let shoulders: Vec<Vec3> = [&naming.right_arm[0], &naming.left_arm[0]]
        .into_iter()
        .filter_map(|c| find(c))
        .map(|e| compose(e, transforms).translation)
        .collect();
    let centre_line = (p_bottom + p_top) * 0.5;
    let half_shoulders = shoulders
        .iter()
        .map(|s| (*s - centre_line).dot(lateral).abs())
        .fold(0.0f32, f32::max)
        .max(0.1);
    let half_width = (half_shoulders - request.link_radius - 0.035).max(0.05);
    let half_depth = 0.5 * half_shoulders;
    let half_height = 0.5 * (p_top - p_bottom).dot(up).abs().max(0.1);

    // Obstacles are children of their bones (so they follow a posed or animated body) with a
    // local transform that puts them at the wanted world pose in the rest pose.
    let mut spawn_child = |bone: Entity, world: Transform, obstacle: Obstacle, part: BodyPart| {
        let bone_world = compose(bone, transforms);
        let local = GlobalTransform::from(bone_world).affine().inverse()
            * GlobalTransform::from(world).affine();
        commands.spawn((
            obstacle.body(),
            Transform::from_matrix(local.into()),
            part,
            Name::new(match part {
                BodyPart::Torso => "torso obstacle",
                BodyPart::Head => "head obstacle",
            }),
            ChildOf(bone),
        ));
    };
    spawn_child(
        bottom,
        Transform::from_translation(centre_line).with_rotation(body_rotation),
        Obstacle::cuboid(Vec3::new(half_width, half_height, half_depth)),
        BodyPart::Torso,
    );
    if let Some(head) = find(&naming.head) {
        let radius = 0.55 * half_shoulders;
        let centre = compose(head, transforms).translation + up * radius;
        spawn_child(
            head,
            Transform::from_translation(centre),
            Obstacle::sphere(radius),
            BodyPart::Head,
        );
    }
}

/// Registers for reflection the components a spawned glTF character is made of.
///
/// Bevy copies a glTF scene into the world by reflection, so every component type in it must
/// be registered. [`CharacterRigPlugin`] calls this, so apps need not.
///
/// Why a list: in Bevy 0.19 the plugins no longer register these types themselves; Bevy's
/// `reflect_auto_register` feature (in Bevy's default features) registers every reflected
/// type at start-up instead. This crate takes Bevy without default features, and turning that
/// one on changes the features of `bevy_reflect`, `bevy_ecs`, `bevy_app` and `bevy_render`, so
/// all of Bevy is built again for it (and it relies on link-time registration through the
/// `inventory` crate). Registering the handful of types a skinned glTF scene is made of costs
/// nothing; an app that enables `reflect_auto_register` is unaffected (registering twice is
/// harmless).
#[cfg(feature = "gltf")]
pub fn register_gltf_character_types(app: &mut App) {
    use bevy::camera::primitives::Aabb;
    use bevy::camera::visibility::{
        DynamicSkinnedMeshBounds, InheritedVisibility, NoFrustumCulling, ViewVisibility,
        VisibilityClass,
    };
    use bevy::gltf::{GltfExtras, GltfMaterialName, GltfMeshName, GltfSceneName};
    use bevy::mesh::skinning::SkinnedMesh;
    app.register_type::<Transform>()
        .register_type::<GlobalTransform>()
        .register_type::<bevy::transform::components::TransformTreeChanged>()
        .register_type::<Name>()
        .register_type::<ChildOf>()
        .register_type::<Children>()
        .register_type::<Visibility>()
        .register_type::<InheritedVisibility>()
        .register_type::<ViewVisibility>()
        .register_type::<VisibilityClass>()
        .register_type::<NoFrustumCulling>()
        .register_type::<DynamicSkinnedMeshBounds>()
        .register_type::<Aabb>()
        .register_type::<Mesh3d>()
        .register_type::<MeshMaterial3d<StandardMaterial>>()
        .register_type::<SkinnedMesh>()
        .register_type::<GltfExtras>()
        .register_type::<GltfMeshName>()
        .register_type::<GltfMaterialName>()
        .register_type::<GltfSceneName>();
}
