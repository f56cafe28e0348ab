//! `RigFromSkeleton`: an `ArmRig` found by bone names on skeletons of our, Mixamo's and VRM's
//! naming, body obstacles sized from the skeleton, and a clear error for unknown skeletons.
//! Plain entity hierarchies stand in for spawned glTF scenes (`tests/integration/character_glb.rs` does
//! the real file).

use std::time::Duration;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_reach::arm::ArmSide;
use bevy_reach::character::{
    BodyPart, BoneNaming, CharacterRigError, CharacterRigPlugin, RigFromSkeleton,
};
use bevy_reach::collision::ObstacleKind;
use bevy_reach::prelude::*;

fn app() -> App {
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, TransformPlugin))
        .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_millis(
            16,
        )))
        .add_plugins((ReachPlannerPlugin::default(), CharacterRigPlugin));
    app
}

/// A skeleton like the generated humanoid's (arms hanging, facing +z) with the given names:
/// `[hips, neck, head, r_upper, r_fore, r_hand, r_end, l_upper, l_fore, l_hand, l_end]`.
/// Bones get a rest rotation that is not the identity, as exported rigs have.
fn skeleton(world: &mut World, names: [&str; 11]) -> (Entity, Vec<Entity>) {
    let root = world.spawn(Transform::from_xyz(2.0, 0.0, 1.0)).id();
    let twist = Quat::from_rotation_y(0.7) * Quat::from_rotation_x(0.3);
    let mut spawn = |name: &str, parent: Entity, parent_world: Transform, world_pos: Vec3| {
        // Local transform that puts the bone at `world_pos` with rotation `twist` (relative
        // to the root), whatever the parent's rotation.
        let local = Transform {
            translation: parent_world.rotation.inverse() * (world_pos - parent_world.translation),
            rotation: parent_world.rotation.inverse() * twist,
            scale: Vec3::ONE,
        };
        let e = world
            .spawn((Name::new(name.to_string()), local, ChildOf(parent)))
            .id();
        (
            e,
            Transform::from_translation(world_pos).with_rotation(twist),
        )
    };
    let root_t = Transform::IDENTITY;
    let (hips, hips_t) = spawn(names[0], root, root_t, Vec3::new(0.0, 0.9, 0.0));
    let (neck, neck_t) = spawn(names[1], hips, hips_t, Vec3::new(0.0, 1.45, 0.0));
    let (head, _) = spawn(names[2], neck, neck_t, Vec3::new(0.0, 1.55, 0.0));
    let mut bones = vec![hips, neck, head];
    for (side, first) in [(-1.0f32, 3usize), (1.0, 7)] {
        let x = side * 0.2;
        let (u, ut) = spawn(names[first], neck, neck_t, Vec3::new(x, 1.4, 0.0));
        let (f, ft) = spawn(names[first + 1], u, ut, Vec3::new(x, 1.1, 0.0));
        let (h, ht) = spawn(names[first + 2], f, ft, Vec3::new(x, 0.83, 0.0));
        let (e, _) = spawn(names[first + 3], h, ht, Vec3::new(x, 0.64, 0.0));
        bones.extend([u, f, h, e]);
    }
    (root, bones)
}

fn check_rig(names: [&str; 11], naming: Option<BoneNaming>) {
    let mut app = app();
    let (root, bones) = skeleton(app.world_mut(), names);
    let mut request = RigFromSkeleton::new(ArmSide::Right);
    if let Some(n) = naming {
        request = request.with_naming(n);
    }
    app.world_mut().entity_mut(root).insert(request);
    for _ in 0..3 {
        app.update();
    }
    let rig = app.world().get::<ArmRig>(root).unwrap_or_else(|| {
        panic!(
            "no rig for {names:?}: {:?}",
            app.world().get::<CharacterRigError>(root)
        )
    });
    assert_eq!(rig.joints(), [bones[3], bones[4], bones[5], bones[6]]);
    let planner = app.world().get::<ArmPlanner>(root).unwrap();
    let model = planner
        .model()
        .unwrap_or_else(|| panic!("rig not built: {:?}", planner.rig_error()));
    assert!((model.upper_arm - 0.30).abs() < 1e-4, "{}", model.upper_arm);
    assert!((model.forearm - 0.27).abs() < 1e-4, "{}", model.forearm);
    assert!((model.hand - 0.19).abs() < 1e-4, "{}", model.hand);

    // Torso and head obstacles of kind body, children of their bones.
    let mut parts = app
        .world_mut()
        .query::<(&BodyPart, &Obstacle, &ChildOf, &GlobalTransform)>();
    let found: Vec<_> = parts
        .iter(app.world())
        .map(|(p, o, c, g)| (*p, o.kind, c.parent(), g.translation()))
        .collect();
    assert_eq!(found.len(), 2, "{found:?}");
    let torso = found.iter().find(|f| f.0 == BodyPart::Torso).unwrap();
    assert_eq!(torso.1, ObstacleKind::Body);
    assert_eq!(torso.2, bones[0], "torso hangs on the hips");
    let root_pos = Vec3::new(2.0, 0.0, 1.0);
    assert!(
        torso
            .3
            .abs_diff_eq(root_pos + Vec3::new(0.0, 1.175, 0.0), 1e-3),
        "{}",
        torso.3
    );
    let head = found.iter().find(|f| f.0 == BodyPart::Head).unwrap();
    assert_eq!(head.2, bones[2]);
    assert!(head.3.y > 1.55 + root_pos.y, "head above its joint");

    // Both are in the planners' obstacle scene (`generated_humanoid_reaches_...` below shows
    // they do not trap the arm).
    let collision = app.world().resource::<ReachCollisionWorld>();
    assert_eq!(collision.scene().len(), 2);
}

#[test]
fn rig_found_by_our_bone_names() {
    check_rig(
        [
            "hips",
            "neck",
            "head",
            "upper_arm_r",
            "forearm_r",
            "hand_r",
            "hand_end_r",
            "upper_arm_l",
            "forearm_l",
            "hand_l",
            "hand_end_l",
        ],
        None,
    );
}

#[test]
fn rig_found_by_mixamo_bone_names() {
    check_rig(
        [
            "mixamorig:Hips",
            "mixamorig:Neck",
            "mixamorig:Head",
            "mixamorig:RightArm",
            "mixamorig:RightForeArm",
            "mixamorig:RightHand",
            "mixamorig:RightHandMiddle4",
            "mixamorig:LeftArm",
            "mixamorig:LeftForeArm",
            "mixamorig:LeftHand",
            "mixamorig:LeftHandMiddle4",
        ],
        None,
    );
}

#[test]
fn rig_found_by_vrm_humanoid_bone_names() {
    check_rig(
        [
            "hips",
            "neck",
            "head",
            "rightUpperArm",
            "rightLowerArm",
            "rightHand",
            "rightMiddleDistal",
            "leftUpperArm",
            "leftLowerArm",
            "leftHand",
            "leftMiddleDistal",
        ],
        None,
    );
}

#[test]
fn rig_found_by_a_custom_naming() {
    let names = [
        "Pelvis",
        "Neck01",
        "Head01",
        "R_Shoulder",
        "R_Elbow",
        "R_Wrist",
        "R_Tip",
        "L_Shoulder",
        "L_Elbow",
        "L_Wrist",
        "L_Tip",
    ];
    let naming = BoneNaming::custom(
        "custom",
        ["R_Shoulder", "R_Elbow", "R_Wrist", "R_Tip"],
        ["L_Shoulder", "L_Elbow", "L_Wrist", "L_Tip"],
        "Pelvis",
        "Neck01",
        "Head01",
    );
    check_rig(names, Some(naming));
}

#[test]
fn unknown_skeleton_gives_an_error_component_not_a_panic() {
    let mut app = app();
    let names = [
        "Bone", "Bone.001", "Bone.002", "Bone.003", "Bone.004", "Bone.005", "Bone.006", "Bone.007",
        "Bone.008", "Bone.009", "Bone.010",
    ];
    let (root, _) = skeleton(app.world_mut(), names);
    app.world_mut()
        .entity_mut(root)
        .insert(RigFromSkeleton::new(ArmSide::Right));
    app.update();
    let error = app
        .world()
        .get::<CharacterRigError>(root)
        .expect("error recorded");
    assert!(
        matches!(error, CharacterRigError::UnknownNaming { .. }),
        "{error}"
    );
    assert!(app.world().get::<ArmRig>(root).is_none());

    // A naming that matches the arm but misses the hand end names the missing role.
    let mut app = self::app();
    let (root, _) = skeleton(app.world_mut(), names);
    let naming = BoneNaming::custom(
        "partial",
        ["Bone.003", "Bone.004", "Bone.005", "NoSuchBone"],
        ["Bone.007", "Bone.008", "Bone.009", "Bone.010"],
        "Bone",
        "Bone.001",
        "Bone.002",
    );
    app.world_mut()
        .entity_mut(root)
        .insert(RigFromSkeleton::new(ArmSide::Right).with_naming(naming));
    app.update();
    let error = app
        .world()
        .get::<CharacterRigError>(root)
        .expect("error recorded");
    assert_eq!(
        *error,
        CharacterRigError::MissingBone {
            role: "hand end",
            candidates: vec!["NoSuchBone".into()]
        }
    );
}

#[test]
fn left_arm_rig_uses_the_left_bones() {
    let mut app = app();
    let (root, bones) = skeleton(
        app.world_mut(),
        [
            "hips",
            "neck",
            "head",
            "upper_arm_r",
            "forearm_r",
            "hand_r",
            "hand_end_r",
            "upper_arm_l",
            "forearm_l",
            "hand_l",
            "hand_end_l",
        ],
    );
    app.world_mut()
        .entity_mut(root)
        .insert(RigFromSkeleton::new(ArmSide::Left).without_body_obstacles());
    app.update();
    let rig = app.world().get::<ArmRig>(root).expect("rig");
    assert_eq!(rig.side, ArmSide::Left);
    assert_eq!(rig.joints(), [bones[7], bones[8], bones[9], bones[10]]);
    let mut parts = app.world_mut().query::<&BodyPart>();
    assert_eq!(parts.iter(app.world()).count(), 0);
}

/// The generated humanoid's skeleton (bones from [`HumanoidSpec::bones`], as the glTF file
/// has them) with its torso and head obstacles: its rest pose must be a posture a reach can
/// start from, and the body must not trap the arm. Both goals are the shared `cube.json`
/// task's wrist positions in the character's frame (right of the body, then across the front
/// of the torso).
#[test]
fn generated_humanoid_reaches_in_front_of_its_own_body_from_its_rest_pose() {
    humanoid_reaches_in_front_of_its_body(bevy_reach::character::HumanoidSpec::default());
}

/// A straight arm at rest (a T-pose or straight-armed rig): the first step from full extension
/// bends the elbow fast, which the planner's continuity rule must allow.
#[test]
fn humanoid_with_straight_arms_at_rest_reaches_too() {
    humanoid_reaches_in_front_of_its_body(bevy_reach::character::HumanoidSpec {
        elbow_flexion: 0.0,
        ..Default::default()
    });
}

fn humanoid_reaches_in_front_of_its_body(spec: bevy_reach::character::HumanoidSpec) {
    let mut app = app();
    let root = app.world_mut().spawn(Transform::IDENTITY).id();
    let bones = spec.bones();
    let mut entities: Vec<Entity> = Vec::new();
    for bone in &bones {
        let (parent, parent_pos) = match bone.parent {
            Some(p) => (entities[p], bones[p].position),
            None => (root, Vec3::ZERO),
        };
        let e = app
            .world_mut()
            .spawn((
                Name::new(bone.name),
                Transform::from_translation(bone.position - parent_pos),
                ChildOf(parent),
            ))
            .id();
        entities.push(e);
    }
    app.world_mut()
        .entity_mut(root)
        .insert(RigFromSkeleton::new(ArmSide::Right));
    // Faces +z, right side −x: file (x forward, y left, z up) → (−y, z, x).
    let goals = [Vec3::new(-0.48, 1.22, 0.38), Vec3::new(0.06, 1.22, 0.38)];
    for goal in goals {
        app.world_mut()
            .entity_mut(root)
            .insert(ReachGoal::point(goal).with_tolerance(0.02));
        let mut reached = false;
        for _ in 0..600 {
            app.update();
            let state = app.world().get::<ReachState>(root).expect("state");
            assert!(state.failure().is_none(), "{goal}: {:?}", state.failure());
            if state.is_reached() {
                reached = true;
                break;
            }
        }
        assert!(reached, "goal {goal} not reached");
        let planner = app.world().get::<ArmPlanner>(root).unwrap();
        let wrist = planner.model().unwrap().forward(&planner.posture()).wrist;
        assert!(
            wrist.as_vec3().distance(goal) <= 0.021,
            "wrist {wrist} vs {goal}"
        );
    }
    let collision = app.world().resource::<ReachCollisionWorld>();
    let bodies = collision
        .scene()
        .iter()
        .filter(|(_, o)| o.kind == ObstacleKind::Body)
        .count();
    assert_eq!(bodies, 2, "torso and head stayed obstacles");
}
