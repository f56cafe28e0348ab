//! The project's own humanoid character, written as a glTF 2.0 binary (`.glb`) by plain code:
//! a skeleton in our bone naming ([`BoneNaming::reach`](super::BoneNaming::reach)) and a
//! rigidly skinned mesh of capsule limbs.
//!
//! The character is generated rather than downloaded so that its arm lengths are known exactly
//! (they are the scene format's arm: upper arm 0.30 m, forearm 0.27 m, hand 0.19 m) and tests
//! can check that a skeleton loaded through Bevy's glTF loader gives back those lengths.
//!
//! Conventions (glTF's): y up, the character faces +z, so its right side is −x. Every bone's
//! local +y axis points along the bone towards its child, as exporters such as Blender and
//! Mixamo write them, so a rig built from this file exercises non-trivial rest rotations.

use bevy::math::{Mat3, Mat4, Quat, Vec3};
use serde_json::{Value, json};

/// Where the generated character lives under `assets/`, for `AssetServer::load`.
pub const HUMANOID_ASSET_PATH: &str = "characters/humanoid.glb";

/// Body measurements of the generated humanoid (metres). The defaults give a 1.75 m adult whose
/// right arm is the arm of the shared scenes (`cube.json`): shoulder 1.40 m high and 0.20 m to
/// the side of the midline, upper arm 0.30 m, forearm 0.27 m, hand 0.19 m, torso 0.24 m wide.
#[derive(Clone, Debug, PartialEq)]
pub struct HumanoidSpec {
    /// Height of the hip joint above the feet.
    pub hip_height: f32,
    /// Hip joint to the base of the neck.
    pub torso_length: f32,
    /// Lateral distance from the body's midline to each shoulder (glenohumeral) joint.
    pub shoulder_half_width: f32,
    /// Shoulder to elbow.
    pub upper_arm: f32,
    /// Elbow to wrist.
    pub forearm: f32,
    /// Wrist to the middle-finger tip.
    pub hand: f32,
    /// Radius of the head sphere.
    pub head_radius: f32,
    /// Half width of the torso's capsule (x), kept clear of a hanging arm.
    pub torso_half_width: f32,
    /// Half depth of the torso's capsule (z).
    pub torso_half_depth: f32,
    /// Elbow flexion of the rest pose (rad): the forearms tilt forward by this much.
    ///
    /// A relaxed arm is slightly bent, and a planner needs it so: with a straight arm the
    /// wrist sits at full reach on the elbow's limit, where moving it inwards by one search
    /// step (3 cm) takes an elbow change of about 0.65 rad, more than the planner allows
    /// between neighbouring cells, so a reach could never leave its first cell.
    pub elbow_flexion: f32,
}

impl Default for HumanoidSpec {
    fn default() -> Self {
        Self {
            hip_height: 0.90,
            torso_length: 0.55,
            shoulder_half_width: 0.20,
            upper_arm: 0.30,
            forearm: 0.27,
            hand: 0.19,
            head_radius: 0.11,
            torso_half_width: 0.12,
            torso_half_depth: 0.10,
            elbow_flexion: 0.35,
        }
    }
}

/// One bone of the generated skeleton, in the bind (rest) pose.
#[derive(Clone, Debug, PartialEq)]
pub struct HumanoidBone {
    /// Node name in the glTF file.
    pub name: &'static str,
    /// Index of the parent bone in [`HumanoidSpec::bones`], `None` for the root (`hips`).
    pub parent: Option<usize>,
    /// Joint position in the model's space (y up, facing +z).
    pub position: Vec3,
}

impl HumanoidSpec {
    /// The skeleton in the bind pose, parents before children. Upper arms hang straight down,
    /// palms facing forward, and the elbows are bent forward by
    /// [`elbow_flexion`](Self::elbow_flexion), hands in line with the forearms.
    pub fn bones(&self) -> Vec<HumanoidBone> {
        let hip = self.hip_height;
        let neck_y = hip + self.torso_length;
        let shoulder_y = neck_y - 0.05;
        let mut bones = Vec::new();
        let mut add = |name: &'static str, parent: Option<usize>, position: Vec3| {
            bones.push(HumanoidBone {
                name,
                parent,
                position,
            });
            bones.len() - 1
        };
        let hips = add("hips", None, Vec3::new(0.0, hip, 0.0));
        let spine = add("spine", Some(hips), Vec3::new(0.0, hip + 0.10, 0.0));
        let chest = add("chest", Some(spine), Vec3::new(0.0, hip + 0.30, 0.0));
        let neck = add("neck", Some(chest), Vec3::new(0.0, neck_y, 0.0));
        let head = add("head", Some(neck), Vec3::new(0.0, neck_y + 0.10, 0.0));
        add(
            "head_end",
            Some(head),
            Vec3::new(0.0, neck_y + 0.10 + 2.0 * self.head_radius, 0.0),
        );
        for (sign, names) in [
            (
                -1.0,
                [
                    "shoulder_r",
                    "upper_arm_r",
                    "forearm_r",
                    "hand_r",
                    "hand_end_r",
                ],
            ),
            (
                1.0,
                [
                    "shoulder_l",
                    "upper_arm_l",
                    "forearm_l",
                    "hand_l",
                    "hand_end_l",
                ],
            ),
        ] {
            let x = sign * self.shoulder_half_width;
            let clavicle = add(
                names[0],
                Some(chest),
                Vec3::new(sign * 0.04, shoulder_y, 0.0),
            );
            let upper = add(names[1], Some(clavicle), Vec3::new(x, shoulder_y, 0.0));
            let elbow = Vec3::new(x, shoulder_y - self.upper_arm, 0.0);
            let fore = add(names[2], Some(upper), elbow);
            let along = Vec3::new(0.0, -self.elbow_flexion.cos(), self.elbow_flexion.sin());
            let wrist = elbow + along * self.forearm;
            let hand = add(names[3], Some(fore), wrist);
            add(names[4], Some(hand), wrist + along * self.hand);
        }
        for (sign, names) in [
            (-1.0, ["thigh_r", "shin_r", "foot_r", "toe_r"]),
            (1.0, ["thigh_l", "shin_l", "foot_l", "toe_l"]),
        ] {
            let x = sign * 0.10;
            let thigh = add(names[0], Some(hips), Vec3::new(x, hip - 0.03, 0.0));
            let shin = add(names[1], Some(thigh), Vec3::new(x, 0.50, 0.0));
            let foot = add(names[2], Some(shin), Vec3::new(x, 0.08, 0.0));
            add(names[3], Some(foot), Vec3::new(x, 0.03, 0.15));
        }
        bones
    }

    /// The bone's model-space rest rotation: local +y along the bone towards its first child
    /// (tips keep their parent's rotation).
    fn bone_rotations(&self, bones: &[HumanoidBone]) -> Vec<Quat> {
        let mut rotations = vec![Quat::IDENTITY; bones.len()];
        for (i, bone) in bones.iter().enumerate() {
            let child = bones.iter().position(|b| b.parent == Some(i));
            rotations[i] = match child {
                Some(c) => bone_rotation(bones[c].position - bone.position),
                None => bone.parent.map_or(Quat::IDENTITY, |p| rotations[p]),
            };
        }
        rotations
    }
}

/// The rotation taking +y onto `direction`, with the bone's local +z kept facing the
/// character's front (+z) where possible, so the rest frames are deterministic and readable.
fn bone_rotation(direction: Vec3) -> Quat {
    let y = direction.normalize();
    let reference = if y.z.abs() > 0.9 { Vec3::Y } else { Vec3::Z };
    let x = y.cross(reference).normalize();
    let z = x.cross(y);
    Quat::from_mat3(&Mat3::from_cols(x, y, z)).normalize()
}

/// One material's triangles, all rigidly skinned.
#[derive(Default)]
struct Part {
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    joints: Vec<u16>,
    indices: Vec<u32>,
}

impl Part {
    /// Appends a capsule: a unit capsule along y (radius 1, cylinder half length
    /// `half_length`, all before `shape`'s scale), placed by `shape` and skinned to `joint`.
    fn capsule(&mut self, shape: Mat4, half_length: f32, joint: u16) {
        const SEGMENTS: u32 = 12;
        const RINGS: u32 = 4; // per hemisphere
        let normal_matrix = Mat3::from_mat4(shape).inverse().transpose();
        let base = self.positions.len() as u32;
        // Latitude rows from the bottom pole to the top pole; the equator row is doubled so
        // the cylinder part has its own height.
        let mut rows: Vec<(f32, f32, f32)> = Vec::new(); // (y offset, ring radius, normal y)
        for r in 0..=RINGS {
            let phi = -std::f32::consts::FRAC_PI_2
                + std::f32::consts::FRAC_PI_2 * r as f32 / RINGS as f32;
            rows.push((-half_length + phi.sin(), phi.cos(), phi.sin()));
        }
        for r in 0..=RINGS {
            let phi = std::f32::consts::FRAC_PI_2 * r as f32 / RINGS as f32;
            rows.push((half_length + phi.sin(), phi.cos(), phi.sin()));
        }
        for &(y, ring, ny) in &rows {
            for s in 0..=SEGMENTS {
                let theta = std::f32::consts::TAU * s as f32 / SEGMENTS as f32;
                let (sin, cos) = theta.sin_cos();
                let local = Vec3::new(ring * cos, y, ring * sin);
                let normal = Vec3::new(ring * cos, ny, ring * sin);
                self.positions.push(shape.transform_point3(local));
                self.normals
                    .push((normal_matrix * normal).normalize_or_zero());
                self.joints.push(joint);
            }
        }
        let stride = SEGMENTS + 1;
        for row in 0..(rows.len() as u32 - 1) {
            for s in 0..SEGMENTS {
                let a = base + row * stride + s;
                let b = a + stride;
                // Counter-clockwise seen from outside.
                self.indices
                    .extend_from_slice(&[a, a + 1, b, b, a + 1, b + 1]);
            }
        }
    }

    /// A capsule around the segment `a`–`b` with radii `rx`, `rz` across it (`rz` along the
    /// character's front), skinned to `joint`.
    fn limb(&mut self, a: Vec3, b: Vec3, rx: f32, rz: f32, joint: u16) {
        let rotation = bone_rotation(b - a);
        let length = (b - a).length();
        // Caps are as tall as the smaller cross radius; the cylinder part fills the rest so the
        // capsule's ends sit at `a` and `b`. Scaling a unit capsule keeps normals exact.
        let cap = rx.min(rz);
        let half_length = (length * 0.5 - cap).max(0.0);
        let shape = Mat4::from_rotation_translation(rotation, (a + b) * 0.5)
            * Mat4::from_scale(Vec3::new(rx, cap, rz));
        self.capsule(shape, half_length / cap, joint);
    }
}

/// The humanoid as glTF 2.0 binary bytes: one scene with a root node `humanoid`, the skeleton
/// under it and one skinned mesh with four materials (skin, shirt, trousers, shoes).
///
/// The output depends only on `spec` (no time stamps, fixed ordering), so a test can
/// regenerate it and compare with the committed file.
pub fn humanoid_glb(spec: &HumanoidSpec) -> Vec<u8> {
    let bones = spec.bones();
    let rotations = spec.bone_rotations(&bones);
    let index = |name: &str| bones.iter().position(|b| b.name == name).unwrap_or(0);
    let pos = |name: &str| bones[index(name)].position;
    let j = |name: &str| index(name) as u16;

    // ---- mesh parts, in bind pose (model space) ----
    let mut skin = Part::default();
    let mut shirt = Part::default();
    let mut trousers = Part::default();
    let mut shoes = Part::default();
    let hw = spec.torso_half_width;
    let hd = spec.torso_half_depth;
    // Torso: abdomen and chest, flattened front to back.
    shirt.limb(
        pos("spine") - Vec3::Y * 0.05,
        pos("chest"),
        hw * 0.92,
        hd * 0.95,
        j("spine"),
    );
    shirt.limb(
        pos("chest"),
        pos("neck") - Vec3::Y * 0.02,
        hw,
        hd,
        j("chest"),
    );
    trousers.limb(
        pos("hips") - Vec3::Y * 0.06,
        pos("spine"),
        hw * 0.95,
        hd,
        j("hips"),
    );
    skin.limb(pos("neck"), pos("head"), 0.045, 0.045, j("neck"));
    let head_centre = pos("head") + Vec3::Y * spec.head_radius;
    skin.limb(
        head_centre - Vec3::Y * 0.02,
        head_centre + Vec3::Y * 0.02,
        spec.head_radius * 0.9,
        spec.head_radius,
        j("head"),
    );
    for side in ["r", "l"] {
        let n = |base: &str| format!("{base}_{side}");
        shirt.limb(
            pos(&n("shoulder")),
            pos(&n("upper_arm")),
            0.05,
            0.05,
            j(&n("shoulder")),
        );
        shirt.limb(
            pos(&n("upper_arm")),
            pos(&n("forearm")),
            0.045,
            0.045,
            j(&n("upper_arm")),
        );
        skin.limb(
            pos(&n("forearm")),
            pos(&n("hand")),
            0.038,
            0.038,
            j(&n("forearm")),
        );
        skin.limb(
            pos(&n("hand")),
            pos(&n("hand_end")),
            0.042,
            0.016,
            j(&n("hand")),
        );
        trousers.limb(
            pos(&n("thigh")),
            pos(&n("shin")),
            0.075,
            0.075,
            j(&n("thigh")),
        );
        trousers.limb(
            pos(&n("shin")),
            pos(&n("foot")),
            0.055,
            0.055,
            j(&n("shin")),
        );
        shoes.limb(
            pos(&n("foot")) - Vec3::Z * 0.04,
            pos(&n("toe")),
            0.045,
            0.035,
            j(&n("foot")),
        );
    }

    // ---- binary buffer ----
    let mut bin: Vec<u8> = Vec::new();
    let mut views: Vec<Value> = Vec::new();
    let mut accessors: Vec<Value> = Vec::new();
    let mut push_view = |bin: &mut Vec<u8>, bytes: &[u8], target: Option<u32>| -> usize {
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        let mut view = json!({
            "buffer": 0,
            "byteOffset": bin.len(),
            "byteLength": bytes.len(),
        });
        if let Some(t) = target {
            view["target"] = json!(t);
        }
        bin.extend_from_slice(bytes);
        views.push(view);
        views.len() - 1
    };
    const FLOAT: u32 = 5126;
    const USHORT: u32 = 5123;
    const UINT: u32 = 5125;
    const ARRAY_BUFFER: u32 = 34962;
    const ELEMENT_ARRAY_BUFFER: u32 = 34963;

    let mut primitives = Vec::new();
    for (material, part) in [&skin, &shirt, &trousers, &shoes].into_iter().enumerate() {
        let mut min = Vec3::splat(f32::INFINITY);
        let mut max = Vec3::splat(f32::NEG_INFINITY);
        let mut position_bytes = Vec::new();
        for p in &part.positions {
            min = min.min(*p);
            max = max.max(*p);
            for c in p.to_array() {
                position_bytes.extend_from_slice(&c.to_le_bytes());
            }
        }
        let normal_bytes: Vec<u8> = part
            .normals
            .iter()
            .flat_map(|n| n.to_array())
            .flat_map(f32::to_le_bytes)
            .collect();
        let joint_bytes: Vec<u8> = part
            .joints
            .iter()
            .flat_map(|&j| [j, 0, 0, 0])
            .flat_map(u16::to_le_bytes)
            .collect();
        let weight_bytes: Vec<u8> = part
            .joints
            .iter()
            .flat_map(|_| [1.0f32, 0.0, 0.0, 0.0])
            .flat_map(f32::to_le_bytes)
            .collect();
        let index_bytes: Vec<u8> = part.indices.iter().flat_map(|i| i.to_le_bytes()).collect();
        let count = part.positions.len();
        let pv = push_view(&mut bin, &position_bytes, Some(ARRAY_BUFFER));
        accessors.push(json!({
            "bufferView": pv, "componentType": FLOAT, "count": count, "type": "VEC3",
            "min": min.to_array(), "max": max.to_array(),
        }));
        let position = accessors.len() - 1;
        let nv = push_view(&mut bin, &normal_bytes, Some(ARRAY_BUFFER));
        accessors.push(
            json!({"bufferView": nv, "componentType": FLOAT, "count": count, "type": "VEC3"}),
        );
        let normal = accessors.len() - 1;
        let jv = push_view(&mut bin, &joint_bytes, Some(ARRAY_BUFFER));
        accessors.push(
            json!({"bufferView": jv, "componentType": USHORT, "count": count, "type": "VEC4"}),
        );
        let joints = accessors.len() - 1;
        let wv = push_view(&mut bin, &weight_bytes, Some(ARRAY_BUFFER));
        accessors.push(
            json!({"bufferView": wv, "componentType": FLOAT, "count": count, "type": "VEC4"}),
        );
        let weights = accessors.len() - 1;
        let iv = push_view(&mut bin, &index_bytes, Some(ELEMENT_ARRAY_BUFFER));
        accessors.push(json!({
            "bufferView": iv, "componentType": UINT, "count": part.indices.len(), "type": "SCALAR",
        }));
        let indices = accessors.len() - 1;
        primitives.push(json!({
            "attributes": {
                "POSITION": position, "NORMAL": normal, "JOINTS_0": joints, "WEIGHTS_0": weights,
            },
            "indices": indices,
            "material": material,
        }));
    }

    // Inverse bind matrices: the inverse of each joint's model-space rest transform.
    let ibm_bytes: Vec<u8> = bones
        .iter()
        .zip(&rotations)
        .flat_map(|(b, r)| {
            Mat4::from_rotation_translation(*r, b.position)
                .inverse()
                .to_cols_array()
        })
        .flat_map(f32::to_le_bytes)
        .collect();
    let ibv = push_view(&mut bin, &ibm_bytes, None);
    accessors.push(
        json!({"bufferView": ibv, "componentType": FLOAT, "count": bones.len(), "type": "MAT4"}),
    );
    let ibm = accessors.len() - 1;

    // ---- nodes: 0 = root, 1 = mesh, 2.. = bones ----
    let bone_node = |i: usize| i + 2;
    let mut nodes = vec![
        json!({"name": "humanoid", "children": [1, bone_node(0)]}),
        json!({"name": "humanoid_mesh", "mesh": 0, "skin": 0}),
    ];
    for (i, bone) in bones.iter().enumerate() {
        let (parent_position, parent_rotation) =
            bone.parent.map_or((Vec3::ZERO, Quat::IDENTITY), |p| {
                (bones[p].position, rotations[p])
            });
        let local_translation = parent_rotation.inverse() * (bone.position - parent_position);
        let local_rotation = (parent_rotation.inverse() * rotations[i]).normalize();
        let children: Vec<usize> = bones
            .iter()
            .enumerate()
            .filter(|(_, b)| b.parent == Some(i))
            .map(|(c, _)| bone_node(c))
            .collect();
        let mut node = json!({
            "name": bone.name,
            "translation": local_translation.to_array(),
            "rotation": local_rotation.to_array(),
        });
        if !children.is_empty() {
            node["children"] = json!(children);
        }
        nodes.push(node);
    }

    let material = |name: &str, rgb: [f32; 3], roughness: f32| {
        json!({
            "name": name,
            "pbrMetallicRoughness": {
                "baseColorFactor": [rgb[0], rgb[1], rgb[2], 1.0],
                "metallicFactor": 0.0,
                "roughnessFactor": roughness,
            }
        })
    };
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let document = json!({
        "asset": {"version": "2.0", "generator": "bevy_reach character generator"},
        "scene": 0,
        "scenes": [{"name": "humanoid", "nodes": [0]}],
        "nodes": nodes,
        "meshes": [{"name": "humanoid_body", "primitives": primitives}],
        "materials": [
            material("skin", [0.86, 0.67, 0.54], 0.7),
            material("shirt", [0.20, 0.36, 0.62], 0.9),
            material("trousers", [0.16, 0.16, 0.21], 0.9),
            material("shoes", [0.10, 0.08, 0.06], 0.6),
        ],
        "skins": [{
            "name": "humanoid_skeleton",
            "inverseBindMatrices": ibm,
            "skeleton": bone_node(0),
            "joints": (0..bones.len()).map(bone_node).collect::<Vec<_>>(),
        }],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": bin.len()}],
    });
    write_glb(&document, &bin)
}

/// Packs a glTF JSON document and its binary buffer into the GLB container.
fn write_glb(document: &Value, bin: &[u8]) -> Vec<u8> {
    let mut json_bytes = serde_json::to_vec(document).unwrap_or_default();
    while !json_bytes.len().is_multiple_of(4) {
        json_bytes.push(b' ');
    }
    let total = 12 + 8 + json_bytes.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json_bytes);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(bin);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generated_glb_has_a_valid_header_and_chunks() {
        let bytes = humanoid_glb(&HumanoidSpec::default());
        assert_eq!(&bytes[0..4], b"glTF");
        let total = u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize;
        assert_eq!(total, bytes.len());
        let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
        assert_eq!(&bytes[16..20], b"JSON");
        let doc: Value = serde_json::from_slice(&bytes[20..20 + json_len]).unwrap();
        assert_eq!(doc["asset"]["version"], "2.0");
        assert_eq!(
            doc["skins"][0]["joints"].as_array().unwrap().len(),
            HumanoidSpec::default().bones().len()
        );
    }

    #[test]
    fn generator_is_deterministic() {
        let spec = HumanoidSpec::default();
        assert_eq!(humanoid_glb(&spec), humanoid_glb(&spec));
    }

    #[test]
    fn bone_rotation_points_local_y_along_the_bone() {
        for d in [
            Vec3::NEG_Y,
            Vec3::X,
            Vec3::new(0.0, 0.2, 1.0),
            Vec3::new(0.3, -1.0, 0.2),
        ] {
            let r = bone_rotation(d);
            assert!((r * Vec3::Y).abs_diff_eq(d.normalize(), 1e-5), "{d}");
        }
    }
}
