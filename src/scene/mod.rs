//! Reading and writing `armbench-scene/1` files (../shared/scenes/FORMAT.md): the arm, the
//! obstacles, the start posture and the goal of one reach task.
//!
//! A file is in the robotics frame (x forward, y left, z up). [`SceneFrame`] picks whether
//! the arm and obstacles are built in that frame or in Bevy's y-up frame; results reported
//! back to users of the format stay in the file's frame.
//!
//! Reading walks a `serde_json::Value` by hand rather than deriving `Deserialize`, so that every
//! error names the JSON path of the offending field and quotes its value
//! (`obstacles[2].half_extents: expected 3 numbers, got [1,2]`): scene files are written by
//! other tools and people, and a precise message is what makes a bad one quick to fix.

pub mod figure4;
pub mod random_arm;
mod read;
mod write;

use bevy::math::{DQuat, DVec3};

use crate::arm::{ArmModel, ArmPosture, IkGoal};
use crate::collision::{CollisionScene, Obstacle};

/// Which world frame to build the scene's arm and obstacles in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SceneFrame {
    /// The file's own frame: x forward, y left, z up.
    #[default]
    File,
    /// Bevy's frame: y up, −z forward (x_bevy = −y, y_bevy = z, z_bevy = −x).
    Bevy,
}

/// A malformed or unusable scene file.
#[derive(Clone, Debug, PartialEq)]
pub enum SceneError {
    /// The file could not be read.
    Io(String),
    /// The text is not JSON.
    Json(String),
    /// A field is missing or has a bad value; `field` is a JSON path like
    /// `obstacles[2].half_extents`.
    Field {
        /// Where in the file.
        field: String,
        /// What is wrong, quoting the value.
        problem: String,
    },
}

impl std::fmt::Display for SceneError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io(e) => write!(f, "cannot read scene file: {e}"),
            Self::Json(e) => write!(f, "scene file is not valid JSON: {e}"),
            Self::Field { field, problem } => write!(f, "scene field `{field}`: {problem}"),
        }
    }
}

impl std::error::Error for SceneError {}

/// The goal of a scene, in the file's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneGoal {
    /// Where the wrist centre must end.
    pub wrist_position: DVec3,
    /// Accepted distance (m).
    pub tolerance: f64,
    /// Hand orientation (file frame), if asked for.
    pub orientation: Option<DQuat>,
}

/// Joint positions the file gives for its start posture, for checking forward kinematics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DerivedPositions {
    /// Elbow centre.
    pub elbow: DVec3,
    /// Wrist centre.
    pub wrist: DVec3,
    /// Hand tip.
    pub hand_tip: DVec3,
}

/// One parsed `armbench-scene/1` file, everything in the file's frame.
#[derive(Clone, Debug)]
pub struct SceneFile {
    /// Scene name.
    pub name: String,
    /// Free text.
    pub description: String,
    /// The arm, in the file's frame (`frame` = identity).
    pub arm: ArmModel,
    /// The obstacles, in the file's frame.
    pub obstacles: Vec<Obstacle>,
    /// Start posture.
    pub start: ArmPosture,
    /// The file's FK of the start posture, if present.
    pub derived: Option<DerivedPositions>,
    /// The goal.
    pub goal: SceneGoal,
}

impl SceneFile {
    /// The `format` tag this reader understands.
    pub const FORMAT: &'static str = "armbench-scene/1";

    /// Parses a scene from JSON text.
    ///
    /// Every field the format requires must be present and well formed; unknown extra fields
    /// (notes, comments) are ignored. Box rotations within 1e-3 of unit length are normalised,
    /// farther ones rejected. The start posture must lie within the file's joint limits (to
    /// 1e-6 rad, the rounding of six decimals).
    pub fn parse(json: &str) -> Result<Self, SceneError> {
        let value: serde_json::Value =
            serde_json::from_str(json).map_err(|e| SceneError::Json(e.to_string()))?;
        read::scene(&value)
    }

    /// Reads and parses a scene file.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self, SceneError> {
        let text = std::fs::read_to_string(path.as_ref())
            .map_err(|e| SceneError::Io(format!("{}: {e}", path.as_ref().display())))?;
        Self::parse(&text)
    }

    /// Writes the scene as `armbench-scene/1` JSON (file frame) that [`SceneFile::parse`]
    /// reads back to the same values. Numbers are written in their shortest exact form, and
    /// mesh vertices and triangles one compact array each, so large generated scenes stay
    /// small. A mesh obstacle with a non-identity pose is written with its vertices moved into
    /// the file frame (the format has no mesh pose).
    pub fn to_json(&self) -> String {
        write::scene(self)
    }

    /// Writes [`SceneFile::to_json`] to a file.
    pub fn save(&self, path: impl AsRef<std::path::Path>) -> Result<(), SceneError> {
        std::fs::write(path.as_ref(), self.to_json())
            .map_err(|e| SceneError::Io(format!("{}: {e}", path.as_ref().display())))
    }

    /// The arm in the chosen frame: for [`SceneFrame::Bevy`] the shoulder is converted and the
    /// anatomical frame rotated by [`crate::arm::FILE_TO_BEVY`], so the same joint angles give
    /// the same motion, seen in Bevy's axes.
    pub fn arm_model(&self, frame: SceneFrame) -> ArmModel {
        let mut arm = self.arm.clone();
        arm.shoulder = Self::point_to(frame, arm.shoulder);
        arm.frame = Self::rotation_to(frame, arm.frame);
        arm
    }

    /// The obstacles as a collision scene in the chosen frame.
    pub fn collision_scene(&self, frame: SceneFrame) -> CollisionScene {
        let mut scene = CollisionScene::new();
        for obstacle in &self.obstacles {
            scene.insert(Self::obstacle_to(frame, obstacle));
        }
        scene
    }

    /// The goal as an IK goal in the chosen frame (position only when the file's orientation
    /// is `null`).
    pub fn ik_goal(&self, frame: SceneFrame) -> IkGoal {
        let position = Self::point_to(frame, self.goal.wrist_position);
        match self.goal.orientation {
            None => IkGoal::Position(position),
            Some(q) => IkGoal::Pose {
                position,
                orientation: Self::rotation_to(frame, q),
            },
        }
    }

    /// A point from the file's frame into `frame`.
    pub fn point_to(frame: SceneFrame, p: DVec3) -> DVec3 {
        match frame {
            SceneFrame::File => p,
            SceneFrame::Bevy => crate::arm::FILE_TO_BEVY * p,
        }
    }

    /// A point from `frame` back into the file's frame.
    pub fn point_from(frame: SceneFrame, p: DVec3) -> DVec3 {
        match frame {
            SceneFrame::File => p,
            SceneFrame::Bevy => crate::arm::FILE_TO_BEVY.inverse() * p,
        }
    }

    /// A world rotation from the file's frame into `frame`.
    pub fn rotation_to(frame: SceneFrame, q: DQuat) -> DQuat {
        match frame {
            SceneFrame::File => q,
            SceneFrame::Bevy => (crate::arm::FILE_TO_BEVY * q).normalize(),
        }
    }

    /// A world rotation from `frame` back into the file's frame.
    pub fn rotation_from(frame: SceneFrame, q: DQuat) -> DQuat {
        match frame {
            SceneFrame::File => q,
            SceneFrame::Bevy => (crate::arm::FILE_TO_BEVY.inverse() * q).normalize(),
        }
    }

    /// An obstacle from the file's frame into `frame`: only its pose changes, the local
    /// geometry (and a mesh's shared vertex data) is untouched.
    pub fn obstacle_to(frame: SceneFrame, obstacle: &Obstacle) -> Obstacle {
        match frame {
            SceneFrame::File => obstacle.clone(),
            SceneFrame::Bevy => {
                let translation = Self::point_to(frame, obstacle.translation.as_dvec3());
                let rotation = Self::rotation_to(frame, obstacle.rotation.as_dquat());
                let mut moved = obstacle.clone();
                moved.translation = translation.as_vec3();
                moved.rotation = rotation.as_quat();
                moved
            }
        }
    }
}
