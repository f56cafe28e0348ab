//! The writer: `armbench-scene/1` JSON laid out like the shared scenes, with compact mesh arrays.
//!
//! Numbers go through `serde_json`, which writes the shortest text that reads back to the same
//! `f64` (or `f32` for obstacle geometry), so a written scene parses to identical values.

use std::fmt::Write as _;

use bevy::math::{DQuat, DVec3, Vec3};

use super::SceneFile;
use super::read::ARM_MODEL;
use crate::arm::ArmSide;
use crate::collision::{Obstacle, ObstacleKind, ObstacleShape};

/// Where each joint's axis passes, as the format's `through` field says.
const THROUGH: [&str; 7] = [
    "shoulder", "shoulder", "shoulder", "elbow", "elbow", "wrist", "wrist",
];

fn text(s: &str) -> String {
    serde_json::to_string(s).expect("a string always serialises")
}

fn num(v: f64) -> String {
    serde_json::to_string(&v).expect("a number always serialises")
}

fn num32(v: f32) -> String {
    serde_json::to_string(&v).expect("a number always serialises")
}

fn dvec3(v: DVec3) -> String {
    format!("[{}, {}, {}]", num(v.x), num(v.y), num(v.z))
}

fn vec3_compact(v: Vec3) -> String {
    format!("[{},{},{}]", num32(v.x), num32(v.y), num32(v.z))
}

fn dquat_wxyz(q: DQuat) -> String {
    format!("[{}, {}, {}, {}]", num(q.w), num(q.x), num(q.y), num(q.z))
}

pub(super) fn scene(scene: &SceneFile) -> String {
    let mut out = String::new();
    let arm = &scene.arm;
    out.push_str("{\n");
    let _ = writeln!(out, " \"format\": {},", text(SceneFile::FORMAT));
    let _ = writeln!(out, " \"name\": {},", text(&scene.name));
    let _ = writeln!(out, " \"description\": {},", text(&scene.description));
    out.push_str(" \"units\": {\"length\": \"m\", \"angle\": \"rad\"},\n");
    out.push_str(" \"frame\": \"world; x forward, y left, z up\",\n");
    out.push_str(" \"arm\": {\n");
    let _ = writeln!(out, "  \"model\": {},", text(ARM_MODEL));
    let side = match arm.side {
        ArmSide::Right => "right",
        ArmSide::Left => "left",
    };
    let _ = writeln!(out, "  \"side\": \"{side}\",");
    let _ = writeln!(out, "  \"shoulder_position\": {},", dvec3(arm.shoulder));
    let _ = writeln!(
        out,
        "  \"lengths\": {{\"upper_arm\": {}, \"forearm\": {}, \"hand\": {}}},",
        num(arm.upper_arm),
        num(arm.forearm),
        num(arm.hand)
    );
    let _ = writeln!(out, "  \"link_radius\": {},", num(arm.link_radius));
    out.push_str("  \"joints\": [\n");
    for (i, joint) in arm.joints().iter().enumerate() {
        let _ = write!(
            out,
            "   {{\"name\": {}, \"axis\": {}, \"through\": \"{}\", \"lower\": {}, \"upper\": {}}}",
            text(joint.name),
            dvec3(joint.axis),
            THROUGH[i],
            num(joint.limit.lower),
            num(joint.limit.upper)
        );
        out.push_str(if i + 1 < 7 { ",\n" } else { "\n" });
    }
    out.push_str("  ]\n },\n");
    out.push_str(" \"obstacles\": [\n");
    for (i, obstacle) in scene.obstacles.iter().enumerate() {
        write_obstacle(&mut out, obstacle);
        out.push_str(if i + 1 < scene.obstacles.len() {
            ",\n"
        } else {
            "\n"
        });
    }
    out.push_str(" ],\n");
    out.push_str(" \"start\": {\n");
    let q: Vec<String> = scene.start.0.iter().map(|v| num(*v)).collect();
    let _ = write!(out, "  \"q\": [{}]", q.join(", "));
    if let Some(d) = &scene.derived {
        let _ = write!(
            out,
            ",\n  \"derived\": {{\"elbow\": {}, \"wrist_position\": {}, \"hand_tip\": {}}}",
            dvec3(d.elbow),
            dvec3(d.wrist),
            dvec3(d.hand_tip)
        );
    }
    out.push_str("\n },\n");
    out.push_str(" \"goal\": {\n");
    let g = &scene.goal;
    let _ = writeln!(out, "  \"wrist_position\": {},", dvec3(g.wrist_position));
    let _ = writeln!(out, "  \"tolerance\": {},", num(g.tolerance));
    let orientation = match g.orientation {
        None => "null".to_owned(),
        Some(q) => dquat_wxyz(q),
    };
    let _ = writeln!(out, "  \"orientation\": {orientation}");
    out.push_str(" }\n}\n");
    out
}

fn write_obstacle(out: &mut String, obstacle: &Obstacle) {
    let kind = match obstacle.kind {
        ObstacleKind::Environment => "env",
        ObstacleKind::Body => "body",
    };
    let _ = write!(out, "  {{\"name\": {}, ", text(&obstacle.name));
    let r = obstacle.rotation;
    let t = obstacle.translation;
    match &obstacle.shape {
        ObstacleShape::Box { half_extents } => {
            let _ = write!(
                out,
                "\"type\": \"box\", \"center\": {}, \"half_extents\": {}, \"rotation_wxyz\": [{}, {}, {}, {}]",
                vec3_compact(t),
                vec3_compact(*half_extents),
                num32(r.w),
                num32(r.x),
                num32(r.y),
                num32(r.z)
            );
        }
        ObstacleShape::Sphere { radius } => {
            let _ = write!(
                out,
                "\"type\": \"sphere\", \"center\": {}, \"radius\": {}",
                vec3_compact(t),
                num32(*radius)
            );
        }
        ObstacleShape::Mesh(mesh) => {
            // The format's meshes live in the file frame; a posed mesh is baked in.
            let posed = t != Vec3::ZERO || r != bevy::math::Quat::IDENTITY;
            out.push_str("\"type\": \"mesh\", \"vertices\": [");
            for (i, v) in mesh.vertices().iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                let v = if posed { r * *v + t } else { *v };
                out.push_str(&vec3_compact(v));
            }
            out.push_str("], \"triangles\": [");
            for (i, [a, b, c]) in mesh.triangles().iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                let _ = write!(out, "[{a},{b},{c}]");
            }
            out.push(']');
        }
    }
    let _ = write!(out, ", \"kind\": \"{kind}\"}}");
}
