//! Which bones of a skeleton are the arm's joints, torso and head, by name.
//!
//! Rigs from different tools name the same bones differently. A [`BoneNaming`] lists, for each
//! role, the names one convention uses; [`BoneNaming::presets`] knows three:
//!
//! | role | ours ([`BoneNaming::reach`]) | Mixamo ([`BoneNaming::mixamo`]) | VRM humanoid ([`BoneNaming::vrm`]) |
//! |---|---|---|---|
//! | shoulder joint | `upper_arm_r` | `mixamorig:RightArm` | `rightUpperArm` |
//! | elbow | `forearm_r` | `mixamorig:RightForeArm` | `rightLowerArm` |
//! | wrist | `hand_r` | `mixamorig:RightHand` | `rightHand` |
//! | hand end | `hand_end_r` | `mixamorig:RightHandMiddle4` | `rightMiddleDistal` |
//! | torso bottom, top | `hips`, `neck` | `mixamorig:Hips`, `mixamorig:Neck` | `hips`, `neck` |
//! | head | `head` | `mixamorig:Head` | `head` |
//!
//! Left arms use the mirrored names (`_l`, `Left…`, `left…`). The arm's *shoulder joint* is the
//! glenohumeral joint, i.e. the head of the upper-arm bone, not the clavicle.
//!
//! Matching ignores a namespace prefix ending in `:` or `|` (exporters write
//! `Armature|mixamorig:RightArm`), so `mixamorig:RightArm` also matches `RightArm`. Any other
//! convention is a [`BoneNaming`] built by hand with [`BoneNaming::custom`] or by editing the
//! fields of a preset.

use crate::arm::ArmSide;

/// The bone names of one skeleton convention. Each role lists candidate names, tried in order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BoneNaming {
    /// A short label for messages (`"reach"`, `"mixamo"`, `"vrm"`, ...).
    pub label: String,
    /// Right arm: shoulder (upper-arm bone), elbow (forearm bone), wrist (hand bone), hand end.
    pub right_arm: [Vec<String>; 4],
    /// Left arm, same roles.
    pub left_arm: [Vec<String>; 4],
    /// The lowest torso bone (its joint is the bottom of the torso obstacle); candidates in order.
    pub torso_bottom: Vec<String>,
    /// The top of the torso: the base of the neck.
    pub torso_top: Vec<String>,
    /// The head bone (the head obstacle sits above its joint).
    pub head: Vec<String>,
}

fn names(list: &[&str]) -> Vec<String> {
    list.iter().map(|s| s.to_string()).collect()
}

impl BoneNaming {
    /// The project's own naming, used by the generated character
    /// ([`humanoid_glb`](super::humanoid_glb)).
    pub fn reach() -> Self {
        Self {
            label: "reach".into(),
            right_arm: [
                names(&["upper_arm_r"]),
                names(&["forearm_r"]),
                names(&["hand_r"]),
                names(&["hand_end_r"]),
            ],
            left_arm: [
                names(&["upper_arm_l"]),
                names(&["forearm_l"]),
                names(&["hand_l"]),
                names(&["hand_end_l"]),
            ],
            torso_bottom: names(&["hips", "spine"]),
            torso_top: names(&["neck"]),
            head: names(&["head"]),
        }
    }

    /// Mixamo's `mixamorig:` skeleton. The hand end is the middle finger's tip bone
    /// (`…HandMiddle4`), or its last joint where the tip was not exported.
    pub fn mixamo() -> Self {
        Self {
            label: "mixamo".into(),
            right_arm: [
                names(&["mixamorig:RightArm"]),
                names(&["mixamorig:RightForeArm"]),
                names(&["mixamorig:RightHand"]),
                names(&["mixamorig:RightHandMiddle4", "mixamorig:RightHandMiddle3"]),
            ],
            left_arm: [
                names(&["mixamorig:LeftArm"]),
                names(&["mixamorig:LeftForeArm"]),
                names(&["mixamorig:LeftHand"]),
                names(&["mixamorig:LeftHandMiddle4", "mixamorig:LeftHandMiddle3"]),
            ],
            torso_bottom: names(&["mixamorig:Hips", "mixamorig:Spine"]),
            torso_top: names(&["mixamorig:Neck"]),
            head: names(&["mixamorig:Head"]),
        }
    }

    /// VRM 1.0 humanoid bone names. VRM has no finger-tip bone, so the hand end is the middle
    /// finger's distal joint: the measured hand is a little shorter than the real one.
    pub fn vrm() -> Self {
        Self {
            label: "vrm".into(),
            right_arm: [
                names(&["rightUpperArm"]),
                names(&["rightLowerArm"]),
                names(&["rightHand"]),
                names(&["rightMiddleDistal", "rightMiddleIntermediate"]),
            ],
            left_arm: [
                names(&["leftUpperArm"]),
                names(&["leftLowerArm"]),
                names(&["leftHand"]),
                names(&["leftMiddleDistal", "leftMiddleIntermediate"]),
            ],
            torso_bottom: names(&["hips", "spine"]),
            torso_top: names(&["neck"]),
            head: names(&["head"]),
        }
    }

    /// Every built-in convention, tried in this order by [`BoneNaming::detect`].
    pub fn presets() -> [Self; 3] {
        [Self::reach(), Self::mixamo(), Self::vrm()]
    }

    /// A naming with one name per role, for skeletons of another convention; `arm` is
    /// `[shoulder, elbow, wrist, hand_end]` of the right arm, `left_arm` of the left.
    pub fn custom(
        label: &str,
        right_arm: [&str; 4],
        left_arm: [&str; 4],
        torso_bottom: &str,
        torso_top: &str,
        head: &str,
    ) -> Self {
        Self {
            label: label.into(),
            right_arm: right_arm.map(|n| vec![n.to_string()]),
            left_arm: left_arm.map(|n| vec![n.to_string()]),
            torso_bottom: vec![torso_bottom.into()],
            torso_top: vec![torso_top.into()],
            head: vec![head.into()],
        }
    }

    /// The four arm roles of one side.
    pub fn arm(&self, side: ArmSide) -> &[Vec<String>; 4] {
        match side {
            ArmSide::Right => &self.right_arm,
            ArmSide::Left => &self.left_arm,
        }
    }

    /// The first preset whose right-arm shoulder, elbow and wrist names all occur in `bones`.
    pub fn detect<'a>(bones: impl IntoIterator<Item = &'a str> + Clone) -> Option<Self> {
        Self::presets().into_iter().find(|naming| {
            naming.right_arm[..3]
                .iter()
                .all(|role| bones.clone().into_iter().any(|b| matches_any(b, role)))
        })
    }
}

/// Whether a bone `name` is `wanted`, ignoring namespace prefixes (`Armature|`, `mixamorig:`)
/// on either side.
pub fn bone_name_matches(name: &str, wanted: &str) -> bool {
    fn strip(s: &str) -> &str {
        s.rsplit([':', '|']).next().unwrap_or(s)
    }
    name == wanted || strip(name) == strip(wanted)
}

/// Whether `name` matches one of `candidates`.
pub fn matches_any(name: &str, candidates: &[String]) -> bool {
    candidates.iter().any(|c| bone_name_matches(name, c))
}

/// Finds the bone playing a role: the first candidate name (in the naming's order) that some
/// bone has. `bones` yields `(id, name)` pairs.
pub fn find_bone<'a, T: Copy>(
    bones: impl IntoIterator<Item = (T, &'a str)> + Clone,
    candidates: &[String],
) -> Option<T> {
    candidates.iter().find_map(|c| {
        bones
            .clone()
            .into_iter()
            .find(|(_, n)| bone_name_matches(n, c))
            .map(|(id, _)| id)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mixamo_names_match_with_or_without_namespace() {
        assert!(bone_name_matches(
            "mixamorig:RightArm",
            "mixamorig:RightArm"
        ));
        assert!(bone_name_matches(
            "Armature|mixamorig:RightArm",
            "mixamorig:RightArm"
        ));
        assert!(bone_name_matches("RightArm", "mixamorig:RightArm"));
        assert!(!bone_name_matches(
            "mixamorig:RightForeArm",
            "mixamorig:RightArm"
        ));
    }

    #[test]
    fn detect_picks_the_convention_of_the_skeleton() {
        let vrm = [
            "hips",
            "spine",
            "rightUpperArm",
            "rightLowerArm",
            "rightHand",
        ];
        assert_eq!(BoneNaming::detect(vrm).unwrap().label, "vrm");
        let mixamo = [
            "mixamorig:RightArm",
            "mixamorig:RightForeArm",
            "mixamorig:RightHand",
        ];
        assert_eq!(BoneNaming::detect(mixamo).unwrap().label, "mixamo");
        let ours = ["upper_arm_r", "forearm_r", "hand_r"];
        assert_eq!(BoneNaming::detect(ours).unwrap().label, "reach");
        assert!(BoneNaming::detect(["Bone", "Bone.001"]).is_none());
    }

    #[test]
    fn find_bone_prefers_earlier_candidates() {
        let bones = [
            (1, "mixamorig:RightHandMiddle3"),
            (2, "mixamorig:RightHandMiddle4"),
        ];
        let naming = BoneNaming::mixamo();
        assert_eq!(find_bone(bones, &naming.right_arm[3]), Some(2));
        assert_eq!(
            find_bone(bones[..1].iter().copied(), &naming.right_arm[3]),
            Some(1)
        );
    }
}
