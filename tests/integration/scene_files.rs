//! Reading and writing `armbench-scene/1` files: the shared scenes, frame conversion, error
//! messages that name the field and value, and the write → read round trip.

use bevy::math::{DQuat, DVec3, Quat, Vec3};
use bevy_reach::arm::{ArmPosture, ArmSide, FILE_TO_BEVY};
use bevy_reach::collision::{Obstacle, ObstacleKind, ObstacleShape, TriangleMesh};
use bevy_reach::scene::{SceneError, SceneFile, SceneFrame};
use std::sync::Arc;

const CUBE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/scenes/cube.json");
const DESK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/scenes/desk.json");

fn cube_text() -> String {
    std::fs::read_to_string(CUBE).expect("shared cube scene")
}

/// Edits the cube scene's JSON and parses it, expecting an error.
fn parse_edited(edit: impl FnOnce(&mut serde_json::Value)) -> SceneError {
    let mut v: serde_json::Value = serde_json::from_str(&cube_text()).unwrap();
    edit(&mut v);
    match SceneFile::parse(&v.to_string()) {
        Ok(_) => panic!("edited scene parsed although it is malformed"),
        Err(e) => e,
    }
}

fn field_error(e: &SceneError) -> (&str, &str) {
    match e {
        SceneError::Field { field, problem } => (field, problem),
        other => panic!("expected a field error, got {other:?}"),
    }
}

#[test]
fn shared_scenes_load_with_their_arm_obstacles_start_and_goal() {
    let cube = SceneFile::load(CUBE).unwrap();
    assert_eq!(cube.name, "cube");
    assert_eq!(cube.arm.side, ArmSide::Right);
    assert_eq!(cube.arm.shoulder, DVec3::new(0.0, -0.2, 1.4));
    assert_eq!(
        (cube.arm.upper_arm, cube.arm.forearm, cube.arm.hand),
        (0.3, 0.27, 0.19)
    );
    assert_eq!(cube.arm.link_radius, 0.045);
    assert_eq!(cube.arm.limits[0].lower, -1.0);
    assert_eq!(cube.arm.limits[6].upper, 0.6);
    assert_eq!(cube.obstacles.len(), 2);
    assert_eq!(cube.obstacles[0].name, "torso");
    assert_eq!(cube.obstacles[0].kind, ObstacleKind::Body);
    assert_eq!(cube.obstacles[1].kind, ObstacleKind::Environment);
    match cube.obstacles[1].shape {
        ObstacleShape::Box { half_extents } => assert_eq!(half_extents, Vec3::splat(0.08)),
        ref other => panic!("cube is a box, got {other:?}"),
    }
    assert_eq!(cube.obstacles[1].translation, Vec3::new(0.42, -0.2, 1.22));
    assert_eq!(cube.start.0[0], 0.586244);
    assert!(cube.derived.is_some());
    assert_eq!(cube.goal.wrist_position, DVec3::new(0.38, 0.06, 1.22));
    assert_eq!(cube.goal.tolerance, 0.01);
    assert_eq!(cube.goal.orientation, None);

    let desk = SceneFile::load(DESK).unwrap();
    assert_eq!(desk.obstacles.len(), 7);
    assert_eq!(desk.obstacles[5].name, "thermos");
}

#[test]
fn forward_kinematics_reproduces_the_derived_positions_of_both_shared_scenes() {
    for path in [CUBE, DESK] {
        let scene = SceneFile::load(path).unwrap();
        let derived = scene
            .derived
            .expect("shared scenes carry derived positions");
        let pose = scene.arm.forward(&scene.start);
        for (name, got, want) in [
            ("elbow", pose.elbow, derived.elbow),
            ("wrist", pose.wrist, derived.wrist),
            ("hand tip", pose.hand_tip, derived.hand_tip),
        ] {
            assert!(
                got.distance(want) < 1e-5,
                "{path}: {name} at {got}, file says {want}"
            );
        }
    }
}

#[test]
fn bevy_frame_arm_and_obstacles_are_the_file_frame_ones_rotated() {
    let scene = SceneFile::load(CUBE).unwrap();
    let file_arm = scene.arm_model(SceneFrame::File);
    let bevy_arm = scene.arm_model(SceneFrame::Bevy);
    assert_eq!(bevy_arm.frame, FILE_TO_BEVY);
    let q = scene.start;
    let (pf, pb) = (file_arm.forward(&q), bevy_arm.forward(&q));
    for (f, b) in [
        (pf.shoulder, pb.shoulder),
        (pf.elbow, pb.elbow),
        (pf.wrist, pb.wrist),
        (pf.hand_tip, pb.hand_tip),
    ] {
        assert!((FILE_TO_BEVY * f).distance(b) < 1e-12);
        assert!(SceneFile::point_from(SceneFrame::Bevy, b).distance(f) < 1e-12);
    }
    // "z up" in the file is +y in Bevy: the hanging arm points along −y.
    let hanging = bevy_arm.forward(&ArmPosture::ZERO);
    assert!(
        (hanging.wrist - hanging.shoulder)
            .normalize()
            .abs_diff_eq(DVec3::NEG_Y, 1e-12)
    );
    let obstacle = SceneFile::obstacle_to(SceneFrame::Bevy, &scene.obstacles[1]);
    let expected = (FILE_TO_BEVY * DVec3::new(0.42, -0.2, 1.22)).as_vec3();
    assert!(obstacle.translation.abs_diff_eq(expected, 1e-6));
    assert!(obstacle.rotation.abs_diff_eq(FILE_TO_BEVY.as_quat(), 1e-6));
}

#[test]
fn scene_goal_converts_to_an_ik_goal_in_either_frame() {
    let scene = SceneFile::load(DESK).unwrap();
    let goal = scene.ik_goal(SceneFrame::Bevy);
    assert!(
        goal.position()
            .abs_diff_eq(FILE_TO_BEVY * scene.goal.wrist_position, 1e-12)
    );
    assert_eq!(
        scene.ik_goal(SceneFrame::File).position(),
        scene.goal.wrist_position
    );
}

#[test]
fn written_scene_reads_back_identically() {
    let mut scene = SceneFile::load(DESK).unwrap();
    // Exercise every obstacle type and an orientation goal, not only the shared boxes.
    let mesh = TriangleMesh::new(
        vec![
            Vec3::new(0.1, 0.2, 0.3),
            Vec3::new(1.0 / 3.0, -0.7, 0.9),
            Vec3::new(-0.25, 0.5, 1.1),
            Vec3::new(0.0, 0.0, 2.0),
        ],
        vec![[0, 1, 2], [0, 2, 3], [1, 3, 2], [0, 3, 1]],
    )
    .unwrap();
    scene
        .obstacles
        .push(Obstacle::mesh(Arc::new(mesh)).with_name("tetra \"quoted\""));
    scene.obstacles.push(
        Obstacle::sphere(0.123)
            .with_name("ball")
            .body()
            .with_translation(Vec3::new(0.3, 0.1, 1.7)),
    );
    scene.obstacles.push(
        Obstacle::cuboid(Vec3::new(0.1, 0.2, 0.3))
            .with_name("tilted")
            .with_translation(Vec3::new(0.5, 0.0, 1.0))
            .with_rotation(Quat::from_rotation_z(0.7) * Quat::from_rotation_x(0.2)),
    );
    scene.goal.orientation = Some(DQuat::from_rotation_y(1.1) * DQuat::from_rotation_x(0.3));
    scene.start = ArmPosture([0.1, 0.2, 0.3, 0.4, 0.5, -0.6, 0.1 / 3.0]);

    let text = scene.to_json();
    let back = SceneFile::parse(&text).unwrap();
    assert_eq!(back.name, scene.name);
    assert_eq!(back.description, scene.description);
    assert_eq!(back.arm, scene.arm);
    assert_eq!(back.start, scene.start);
    assert_eq!(back.derived, scene.derived);
    assert_eq!(back.goal, scene.goal);
    // Debug output of f32/f64 is exact (shortest round-trip form), so this compares values.
    assert_eq!(
        format!("{:?}", back.obstacles),
        format!("{:?}", scene.obstacles)
    );
    assert_eq!(back.to_json(), text);
}

#[test]
fn left_arm_file_gives_the_mirrored_model() {
    let mut v: serde_json::Value = serde_json::from_str(&cube_text()).unwrap();
    v["arm"]["side"] = "left".into();
    v["arm"]["shoulder_position"] = serde_json::json!([0.0, 0.2, 1.4]);
    let scene = SceneFile::parse(&v.to_string()).unwrap();
    assert_eq!(scene.arm.side, ArmSide::Left);
    let right = SceneFile::load(CUBE).unwrap();
    let (l, r) = (
        scene.arm.forward(&right.start),
        right.arm.forward(&right.start),
    );
    assert!(
        l.wrist
            .abs_diff_eq(DVec3::new(r.wrist.x, -r.wrist.y, r.wrist.z), 1e-12)
    );
    // And it writes and reads back as a left arm.
    let back = SceneFile::parse(&scene.to_json()).unwrap();
    assert_eq!(back.arm, scene.arm);
}

/// One change to a valid scene's JSON.
type Edit = Box<dyn FnOnce(&mut serde_json::Value)>;

#[test]
fn malformed_files_name_the_field_and_the_value() {
    let cases: Vec<(&str, Edit, &str, &str)> = vec![
        (
            "short half extents",
            Box::new(|v| v["obstacles"][1]["half_extents"] = serde_json::json!([1, 2])),
            "obstacles[1].half_extents",
            "expected 3 numbers, got [1,2]",
        ),
        (
            "negative half extent",
            Box::new(|v| v["obstacles"][0]["half_extents"] = serde_json::json!([0.1, -0.2, 0.3])),
            "obstacles[0].half_extents",
            "-0.2",
        ),
        (
            "unknown obstacle type",
            Box::new(|v| v["obstacles"][1]["type"] = "cone".into()),
            "obstacles[1].type",
            "\"cone\"",
        ),
        (
            "bad kind",
            Box::new(|v| v["obstacles"][1]["kind"] = "furniture".into()),
            "obstacles[1].kind",
            "\"furniture\"",
        ),
        (
            "six joints",
            Box::new(|v| {
                v["arm"]["joints"].as_array_mut().unwrap().pop();
            }),
            "arm.joints",
            "got 6",
        ),
        (
            "start with six angles",
            Box::new(|v| v["start"]["q"] = serde_json::json!([0, 0, 0, 0, 0, 0])),
            "start.q",
            "expected 7 numbers",
        ),
        (
            "non-unit quaternion",
            Box::new(|v| v["obstacles"][1]["rotation_wxyz"] = serde_json::json!([2, 0, 0, 0])),
            "obstacles[1].rotation_wxyz",
            "[2,0,0,0]",
        ),
        (
            "missing tolerance",
            Box::new(|v| {
                v["goal"].as_object_mut().unwrap().remove("tolerance");
            }),
            "goal.tolerance",
            "missing",
        ),
        (
            "string length",
            Box::new(|v| v["arm"]["lengths"]["forearm"] = "long".into()),
            "arm.lengths.forearm",
            "\"long\"",
        ),
        (
            "negative radius",
            Box::new(|v| v["arm"]["link_radius"] = serde_json::json!(-0.01)),
            "arm.link_radius",
            "-0.01",
        ),
        (
            "inverted limits",
            Box::new(|v| v["arm"]["joints"][3]["upper"] = serde_json::json!(-1.0)),
            "arm.joints[3].upper",
            "-1",
        ),
        (
            "wrong axis",
            Box::new(|v| v["arm"]["joints"][2]["axis"] = serde_json::json!([1, 0, 0])),
            "arm.joints[2].axis",
            "[1,0,0]",
        ),
        (
            "unknown side",
            Box::new(|v| v["arm"]["side"] = "middle".into()),
            "arm.side",
            "\"middle\"",
        ),
        (
            "start outside limits",
            Box::new(|v| v["start"]["q"][3] = serde_json::json!(-0.5)),
            "start.q[3]",
            "-0.5",
        ),
        (
            "wrong format",
            Box::new(|v| v["format"] = "armbench-scene/2".into()),
            "format",
            "armbench-scene/2",
        ),
        (
            "bad orientation",
            Box::new(|v| v["goal"]["orientation"] = serde_json::json!([1, 0, 0])),
            "goal.orientation",
            "[1,0,0]",
        ),
        (
            "mesh index out of range",
            Box::new(|v| {
                v["obstacles"]
                    .as_array_mut()
                    .unwrap()
                    .push(serde_json::json!({
                        "name": "m", "type": "mesh", "kind": "env",
                        "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                        "triangles": [[0, 1, 3]]
                    }));
            }),
            "obstacles[2].triangles[0]",
            "[0,1,3]",
        ),
        (
            "sphere without radius",
            Box::new(|v| {
                v["obstacles"]
                    .as_array_mut()
                    .unwrap()
                    .push(serde_json::json!({
                        "name": "s", "type": "sphere", "kind": "env", "center": [0, 0, 0]
                    }));
            }),
            "obstacles[2].radius",
            "missing",
        ),
    ];
    for (what, edit, field, needle) in cases {
        let e = parse_edited(edit);
        let (f, problem) = field_error(&e);
        assert_eq!(f, field, "{what}: {e}");
        assert!(
            problem.contains(needle),
            "{what}: `{problem}` lacks `{needle}`"
        );
        // The displayed message carries both.
        let shown = e.to_string();
        assert!(
            shown.contains(field) && shown.contains(needle),
            "{what}: {shown}"
        );
    }
}

#[test]
fn nearly_unit_quaternions_are_normalised_and_text_errors_are_json_errors() {
    let mut v: serde_json::Value = serde_json::from_str(&cube_text()).unwrap();
    v["obstacles"][1]["rotation_wxyz"] = serde_json::json!([0.7072, 0.7072, 0.0, 0.0]);
    let scene = SceneFile::parse(&v.to_string()).unwrap();
    assert!((scene.obstacles[1].rotation.length() - 1.0).abs() < 1e-6);
    assert!(matches!(
        SceneFile::parse("{ not json"),
        Err(SceneError::Json(_))
    ));
    assert!(matches!(
        SceneFile::load("/nonexistent/scene.json"),
        Err(SceneError::Io(_))
    ));
    assert!(matches!(
        SceneFile::parse("[1, 2]"),
        Err(SceneError::Field { .. })
    ));
}

#[test]
fn pose_goals_in_files_are_read_as_wxyz() {
    let mut v: serde_json::Value = serde_json::from_str(&cube_text()).unwrap();
    let h = std::f64::consts::FRAC_1_SQRT_2;
    v["goal"]["orientation"] = serde_json::json!([h, 0.0, h, 0.0]);
    let scene = SceneFile::parse(&v.to_string()).unwrap();
    let q = scene.goal.orientation.unwrap();
    assert!(q.abs_diff_eq(DQuat::from_rotation_y(std::f64::consts::FRAC_PI_2), 1e-12));
}
