//! Reading and writing `armbench-scene/1` files (../shared/scenes/FORMAT.md): the arm, the
//! obstacles, the start posture and the goal of one reach task.
//!
//! A file is in the robotics frame (x forward, y left, z up). [`SceneFrame`] picks whether
//! the arm and obstacles are built in that frame or in Bevy's y-up frame; results reported
//! back to users of the format stay in the file's frame.
//!
//! SKELETON: the arm work fills in the bodies.

pub mod figure4;

use bevy::math::{DQuat, DVec3};

use crate::arm::{ArmModel, ArmPosture};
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
    /// Parses a scene from JSON text.
    pub fn parse(json: &str) -> Result<Self, SceneError> {
        let _ = json;
        todo!("arm work")
    }

    /// Reads and parses a scene file.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self, SceneError> {
        let text = std::fs::read_to_string(path.as_ref())
            .map_err(|e| SceneError::Io(format!("{}: {e}", path.as_ref().display())))?;
        Self::parse(&text)
    }

    /// Writes the scene as `armbench-scene/1` JSON (file frame).
    pub fn to_json(&self) -> String {
        todo!("arm work")
    }

    /// The arm in the chosen frame.
    pub fn arm_model(&self, frame: SceneFrame) -> ArmModel {
        let _ = frame;
        todo!("arm work")
    }

    /// The obstacles as a collision scene in the chosen frame.
    pub fn collision_scene(&self, frame: SceneFrame) -> CollisionScene {
        let _ = frame;
        todo!("arm work")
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
}
