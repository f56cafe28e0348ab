//! The reader: walks the parsed JSON value field by field, carrying the JSON path so that every
//! error says where it is and what it found.

use std::sync::Arc;

use bevy::math::{DQuat, DVec3, Quat, Vec3};
use serde_json::Value;

use super::{DerivedPositions, SceneError, SceneFile, SceneGoal};
use crate::arm::{ArmModel, ArmPosture, ArmSide, JOINT_NAMES, JointLimit};
use crate::collision::{Obstacle, ObstacleKind, ObstacleShape, TriangleMesh};

/// The arm model name the format defines.
pub(super) const ARM_MODEL: &str = "human_arm_7dof_srs_v1";

/// How far from unit length a quaternion may be and still be taken as a (rounded) rotation.
const QUAT_NORM_TOLERANCE: f64 = 1e-3;

/// How far from unit length a quaternion is kept as written (so a written file reads back
/// bit for bit); between this and [`QUAT_NORM_TOLERANCE`] it is normalised.
const QUAT_KEEP_TOLERANCE: f64 = 1e-6;

/// How far outside its limits a start angle may be: six written decimals round by 5e-7.
const START_LIMIT_TOLERANCE: f64 = 1e-6;

/// A JSON value with its path from the document root.
#[derive(Clone)]
struct Field<'a> {
    value: &'a Value,
    path: String,
}

/// A short, quoted rendering of a value for error messages.
fn show(value: &Value) -> String {
    let text = value.to_string();
    const MAX: usize = 80;
    if text.chars().count() <= MAX {
        text
    } else {
        let short: String = text.chars().take(MAX).collect();
        format!("{short}…")
    }
}

impl<'a> Field<'a> {
    fn root(value: &'a Value) -> Self {
        Self {
            value,
            path: String::new(),
        }
    }

    fn error(&self, problem: impl Into<String>) -> SceneError {
        SceneError::Field {
            field: if self.path.is_empty() {
                "(root)".to_owned()
            } else {
                self.path.clone()
            },
            problem: problem.into(),
        }
    }

    fn child_path(&self, key: &str) -> String {
        if self.path.is_empty() {
            key.to_owned()
        } else {
            format!("{}.{key}", self.path)
        }
    }

    fn object(&self) -> Result<&'a serde_json::Map<String, Value>, SceneError> {
        self.value
            .as_object()
            .ok_or_else(|| self.error(format!("expected an object, got {}", show(self.value))))
    }

    /// A required member.
    fn key(&self, key: &str) -> Result<Field<'a>, SceneError> {
        self.opt_key(key)?.ok_or_else(|| SceneError::Field {
            field: self.child_path(key),
            problem: "required field is missing".to_owned(),
        })
    }

    /// An optional member (absent gives `None`; `null` is returned as a value).
    fn opt_key(&self, key: &str) -> Result<Option<Field<'a>>, SceneError> {
        Ok(self.object()?.get(key).map(|value| Field {
            value,
            path: self.child_path(key),
        }))
    }

    fn array(&self) -> Result<Vec<Field<'a>>, SceneError> {
        let items = self
            .value
            .as_array()
            .ok_or_else(|| self.error(format!("expected a list, got {}", show(self.value))))?;
        Ok(items
            .iter()
            .enumerate()
            .map(|(i, value)| Field {
                value,
                path: format!("{}[{i}]", self.path),
            })
            .collect())
    }

    fn str(&self) -> Result<&'a str, SceneError> {
        self.value
            .as_str()
            .ok_or_else(|| self.error(format!("expected a string, got {}", show(self.value))))
    }

    fn number(&self) -> Result<f64, SceneError> {
        match self.value.as_f64() {
            Some(v) if v.is_finite() => Ok(v),
            _ => Err(self.error(format!(
                "expected a finite number, got {}",
                show(self.value)
            ))),
        }
    }

    fn non_negative(&self) -> Result<f64, SceneError> {
        let v = self.number()?;
        if v < 0.0 {
            return Err(self.error(format!(
                "expected a non-negative size, got {}",
                show(self.value)
            )));
        }
        Ok(v)
    }

    fn positive(&self) -> Result<f64, SceneError> {
        let v = self.number()?;
        if v <= 0.0 {
            return Err(self.error(format!(
                "expected a positive length, got {}",
                show(self.value)
            )));
        }
        Ok(v)
    }

    /// Exactly `N` finite numbers.
    fn numbers<const N: usize>(&self) -> Result<[f64; N], SceneError> {
        let bad = || self.error(format!("expected {N} numbers, got {}", show(self.value)));
        let items = self.value.as_array().ok_or_else(bad)?;
        if items.len() != N {
            return Err(bad());
        }
        let mut out = [0.0; N];
        for (slot, item) in out.iter_mut().zip(items) {
            match item.as_f64() {
                Some(v) if v.is_finite() => *slot = v,
                _ => return Err(bad()),
            }
        }
        Ok(out)
    }

    fn vec3(&self) -> Result<DVec3, SceneError> {
        Ok(DVec3::from_array(self.numbers::<3>()?))
    }

    /// Three numbers that must also fit an `f32` (obstacle geometry is single precision).
    fn vec3_f32(&self) -> Result<Vec3, SceneError> {
        let v = self.vec3()?.as_vec3();
        if !v.is_finite() {
            return Err(self.error(format!(
                "expected 3 numbers within single precision, got {}",
                show(self.value)
            )));
        }
        Ok(v)
    }

    /// A `[w, x, y, z]` unit quaternion; normalised when slightly off, rejected when far off.
    fn quaternion_wxyz(&self) -> Result<DQuat, SceneError> {
        let [w, x, y, z] = self.numbers::<4>()?;
        let q = DQuat::from_xyzw(x, y, z, w);
        let norm = q.length();
        if (norm - 1.0).abs() <= QUAT_KEEP_TOLERANCE {
            Ok(q)
        } else if (norm - 1.0).abs() <= QUAT_NORM_TOLERANCE {
            Ok(q / norm)
        } else {
            Err(self.error(format!(
                "expected a unit quaternion [w, x, y, z], got {} (length {norm})",
                show(self.value)
            )))
        }
    }
}

pub(super) fn scene(value: &Value) -> Result<SceneFile, SceneError> {
    let root = Field::root(value);
    root.object()?;
    let format = root.key("format")?;
    if format.str()? != SceneFile::FORMAT {
        return Err(format.error(format!(
            "expected \"{}\", got {}",
            SceneFile::FORMAT,
            show(format.value)
        )));
    }
    let name = root.key("name")?.str()?.to_owned();
    let description = match root.opt_key("description")? {
        Some(d) if !d.value.is_null() => d.str()?.to_owned(),
        _ => String::new(),
    };
    if let Some(units) = root.opt_key("units")? {
        for (key, expected) in [("length", "m"), ("angle", "rad")] {
            if let Some(unit) = units.opt_key(key)?
                && unit.str()? != expected
            {
                return Err(
                    unit.error(format!("expected \"{expected}\", got {}", show(unit.value)))
                );
            }
        }
    }
    if let Some(frame) = root.opt_key("frame")? {
        frame.str()?;
    }
    let arm = arm(&root.key("arm")?)?;
    let obstacles = root
        .key("obstacles")?
        .array()?
        .iter()
        .map(obstacle)
        .collect::<Result<Vec<_>, _>>()?;
    let (start, derived) = start(&root.key("start")?, &arm)?;
    let goal = goal(&root.key("goal")?)?;
    Ok(SceneFile {
        name,
        description,
        arm,
        obstacles,
        start,
        derived,
        goal,
    })
}

/// Zero-pose axes of the right arm's joints, as the format lists them.
fn right_axes() -> [DVec3; 7] {
    ArmModel::human(ArmSide::Right).joints().map(|j| j.axis)
}

fn arm(arm: &Field) -> Result<ArmModel, SceneError> {
    let model = arm.key("model")?;
    if model.str()? != ARM_MODEL {
        return Err(model.error(format!(
            "unknown arm model {} (expected \"{ARM_MODEL}\")",
            show(model.value)
        )));
    }
    let side_field = arm.key("side")?;
    let side = match side_field.str()? {
        "right" => ArmSide::Right,
        "left" => ArmSide::Left,
        _ => {
            return Err(side_field.error(format!(
                "expected \"right\" or \"left\", got {}",
                show(side_field.value)
            )));
        }
    };
    let shoulder = arm.key("shoulder_position")?.vec3()?;
    let lengths = arm.key("lengths")?;
    let upper_arm = lengths.key("upper_arm")?.positive()?;
    let forearm = lengths.key("forearm")?.positive()?;
    let hand = lengths.key("hand")?.positive()?;
    let link_radius = arm.key("link_radius")?.non_negative()?;

    let joints_field = arm.key("joints")?;
    let joints = joints_field.array()?;
    if joints.len() != 7 {
        return Err(joints_field.error(format!(
            "expected 7 joints ({}), got {}",
            JOINT_NAMES.join(", "),
            joints.len()
        )));
    }
    let right = right_axes();
    let mirrored = ArmModel::human(ArmSide::Left).joints().map(|j| j.axis);
    let mut limits = [JointLimit::new(0.0, 0.0); 7];
    for (i, joint) in joints.iter().enumerate() {
        if let Some(name) = joint.opt_key("name")?
            && name.str()? != JOINT_NAMES[i]
        {
            return Err(name.error(format!(
                "expected joint {i} to be \"{}\", got {}",
                JOINT_NAMES[i],
                show(name.value)
            )));
        }
        if let Some(axis_field) = joint.opt_key("axis")? {
            let axis = axis_field.vec3()?;
            // A left arm's file may list the right arm's axes (the format's definition) or
            // the mirrored ones; either describes the same model.
            let fits = axis.abs_diff_eq(right[i], 1e-6)
                || (side == ArmSide::Left && axis.abs_diff_eq(mirrored[i], 1e-6));
            if !fits {
                return Err(axis_field.error(format!(
                    "joint {} of {ARM_MODEL} has axis [{}, {}, {}], got {}",
                    JOINT_NAMES[i],
                    right[i].x,
                    right[i].y,
                    right[i].z,
                    show(axis_field.value)
                )));
            }
        }
        let lower = joint.key("lower")?.number()?;
        let upper_field = joint.key("upper")?;
        let upper = upper_field.number()?;
        if lower > upper {
            return Err(upper_field.error(format!(
                "upper limit {upper} is below the lower limit {lower}"
            )));
        }
        limits[i] = JointLimit::new(lower, upper);
    }
    let model = ArmModel::human(side)
        .with_shoulder(shoulder)
        .with_lengths(upper_arm, forearm, hand)
        .with_link_radius(link_radius)
        .with_limits(limits);
    model.validate().map_err(|e| arm.error(e.to_string()))?;
    Ok(model)
}

fn obstacle(field: &Field) -> Result<Obstacle, SceneError> {
    let name = field.key("name")?.str()?.to_owned();
    let kind_field = field.key("kind")?;
    let kind = match kind_field.str()? {
        "env" => ObstacleKind::Environment,
        "body" => ObstacleKind::Body,
        _ => {
            return Err(kind_field.error(format!(
                "expected \"env\" or \"body\", got {}",
                show(kind_field.value)
            )));
        }
    };
    let type_field = field.key("type")?;
    let (shape, translation, rotation) = match type_field.str()? {
        "box" => {
            let center = field.key("center")?.vec3_f32()?;
            let half_field = field.key("half_extents")?;
            let half = half_field.vec3_f32()?;
            if half.min_element() < 0.0 {
                return Err(half_field.error(format!(
                    "expected non-negative half extents, got {}",
                    show(half_field.value)
                )));
            }
            let rotation = field.key("rotation_wxyz")?.quaternion_wxyz()?;
            (
                ObstacleShape::Box { half_extents: half },
                center,
                rotation.as_quat(),
            )
        }
        "sphere" => {
            let center = field.key("center")?.vec3_f32()?;
            let radius_field = field.key("radius")?;
            let radius = radius_field.non_negative()?;
            if !(radius as f32).is_finite() {
                return Err(radius_field.error(format!(
                    "expected a radius within single precision, got {}",
                    show(radius_field.value)
                )));
            }
            (
                ObstacleShape::Sphere {
                    radius: radius as f32,
                },
                center,
                Quat::IDENTITY,
            )
        }
        "mesh" => (
            ObstacleShape::Mesh(Arc::new(mesh(field)?)),
            Vec3::ZERO,
            Quat::IDENTITY,
        ),
        _ => {
            return Err(type_field.error(format!(
                "unknown obstacle type {} (expected \"box\", \"sphere\" or \"mesh\")",
                show(type_field.value)
            )));
        }
    };
    Ok(Obstacle {
        name,
        kind,
        shape,
        translation,
        rotation,
    })
}

fn mesh(field: &Field) -> Result<TriangleMesh, SceneError> {
    let vertices_field = field.key("vertices")?;
    let vertices = vertices_field
        .array()?
        .iter()
        .map(Field::vec3_f32)
        .collect::<Result<Vec<_>, SceneError>>()?;
    let triangles_field = field.key("triangles")?;
    let triangle_fields = triangles_field.array()?;
    if triangle_fields.is_empty() {
        return Err(triangles_field.error("expected at least one triangle, got []"));
    }
    let n = vertices.len();
    let mut triangles = Vec::with_capacity(triangle_fields.len());
    for t in &triangle_fields {
        let bad = || {
            t.error(format!(
                "expected 3 vertex indices below {n}, got {}",
                show(t.value)
            ))
        };
        let items = t.value.as_array().ok_or_else(bad)?;
        if items.len() != 3 {
            return Err(bad());
        }
        let mut tri = [0u32; 3];
        for (slot, item) in tri.iter_mut().zip(items) {
            match item.as_u64() {
                Some(i) if (i as usize) < n => *slot = i as u32,
                _ => return Err(bad()),
            }
        }
        triangles.push(tri);
    }
    TriangleMesh::new(vertices, triangles)
        .ok_or_else(|| field.error("mesh has non-finite vertices or bad indices"))
}

fn start(
    field: &Field,
    arm: &ArmModel,
) -> Result<(ArmPosture, Option<DerivedPositions>), SceneError> {
    let q_field = field.key("q")?;
    let q = q_field.numbers::<7>()?;
    for (i, (angle, limit)) in q.iter().zip(arm.limits.iter()).enumerate() {
        if !limit.contains(*angle, START_LIMIT_TOLERANCE) {
            return Err(SceneError::Field {
                field: format!("{}[{i}]", q_field.path),
                problem: format!(
                    "{} = {angle} is outside its limits [{}, {}]",
                    JOINT_NAMES[i], limit.lower, limit.upper
                ),
            });
        }
    }
    let derived = match field.opt_key("derived")? {
        Some(d) if !d.value.is_null() => Some(DerivedPositions {
            elbow: d.key("elbow")?.vec3()?,
            wrist: d.key("wrist_position")?.vec3()?,
            hand_tip: d.key("hand_tip")?.vec3()?,
        }),
        _ => None,
    };
    Ok((ArmPosture(q), derived))
}

fn goal(field: &Field) -> Result<SceneGoal, SceneError> {
    let wrist_position = field.key("wrist_position")?.vec3()?;
    let tolerance = field.key("tolerance")?.non_negative()?;
    let orientation = match field.opt_key("orientation")? {
        None => None,
        Some(o) if o.value.is_null() => None,
        // The format says "a wxyz quaternion": a plain [w, x, y, z] list, or an object with a
        // `wxyz` member.
        Some(o) if o.value.is_object() => Some(o.key("wxyz")?.quaternion_wxyz()?),
        Some(o) => Some(o.quaternion_wxyz()?),
    };
    Ok(SceneGoal {
        wrist_position,
        tolerance,
        orientation,
    })
}
