//! Characters: the project's generated humanoid ([`humanoid_glb`]) and building an arm rig
//! from a loaded skeleton by bone names ([`BoneNaming`]).
//!
//! A glTF character spawned with `WorldAssetRoot` arrives as a tree of entities with `Name`s;
//! nothing in it says which bones are the arm's. [`BoneNaming`] knows the names of three
//! conventions (ours, Mixamo, VRM humanoid) and can be extended for others, so a rig can be
//! found without hand-wiring entities.

mod humanoid;
mod naming;
mod rig;

pub use humanoid::{HUMANOID_ASSET_PATH, HumanoidBone, HumanoidSpec, humanoid_glb};
pub use naming::{BoneNaming, bone_name_matches, find_bone, matches_any};
#[cfg(feature = "gltf")]
pub use rig::register_gltf_character_types;
pub use rig::{BodyPart, CharacterRigError, CharacterRigPlugin, RigFromSkeleton, find_arm_joints};
