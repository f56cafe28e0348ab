//! The `peer-task` binary end to end: the task it writes for the peers' harnesses
//! (`tools/peers/`) states the scene and goal postures that reach the goal, and its
//! `check` accepts a planned motion and rejects one through an obstacle.

use std::io::Write;
use std::process::{Command, Output, Stdio};

use bevy_reach::bench_report::BenchScene;
use bevy_reach::collision::ExactBackend;
use bevy_reach::planner::{PlannerConfig, ReachPlanner};

const CUBE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/scenes/cube.json");
const DESK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/scenes/desk.json");
const MESH_DESK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes/desk30k.json");

fn peer_task(args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_peer-task"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("peer-task runs");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(stdin.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    eprintln!("{}", String::from_utf8_lossy(&out.stderr));
    out
}

/// The task's lines with `tag`, as numbers.
fn lines(task: &str, tag: &str) -> Vec<Vec<f64>> {
    task.lines()
        .filter_map(|l| l.strip_prefix(tag).and_then(|r| r.strip_prefix(' ')))
        .map(|r| r.split_whitespace().map(|v| v.parse().unwrap()).collect())
        .collect()
}

fn waypoints_text(path: &[bevy_reach::arm::ArmPosture]) -> String {
    let mut text = String::new();
    for q in path {
        let v: Vec<String> = q.0.iter().map(|v| format!("{v:.12}")).collect();
        text.push_str(&v.join(" "));
        text.push('\n');
    }
    text.push('\n');
    text
}

#[test]
fn task_states_the_scene_and_free_goal_postures_at_the_goal() {
    for file in [CUBE, DESK] {
        let scene = BenchScene::load(file).unwrap();
        let out = peer_task(&["task", file], "");
        assert!(out.status.success(), "{file}");
        let task = String::from_utf8(out.stdout).unwrap();
        assert_eq!(
            lines(&task, "box").len(),
            scene.file.obstacles.len(),
            "{file}"
        );
        assert_eq!(lines(&task, "start")[0], scene.file.start.0.to_vec());
        let shoulder = &lines(&task, "shoulder")[0];
        assert!((shoulder[2] - scene.model.shoulder.z).abs() < 1e-9);
        let limits = &lines(&task, "limits")[0];
        assert_eq!(limits.len(), 14);
        assert!(lines(&task, "goal_ik_us")[0][0] > 0.0);
        let goals = lines(&task, "goal");
        assert!(!goals.is_empty(), "{file}: no free goal posture");
        for g in goals {
            let q = bevy_reach::arm::ArmPosture(std::array::from_fn(|i| g[i]));
            let wrist = scene.model.wrist_position(&q);
            assert!(
                wrist.distance(scene.target.position) < 1e-6,
                "{file}: {q:?}"
            );
            assert!(
                scene.clearance(&q) > 0.0,
                "{file}: a listed goal posture collides"
            );
            assert!(scene.model.within_limits(&q, 1e-9), "{file}");
        }
    }
}

#[test]
fn check_accepts_a_planned_motion_and_rejects_one_through_the_desk() {
    let scene = BenchScene::load(DESK).unwrap();
    let mut planner = ReachPlanner::new(scene.model.clone(), PlannerConfig::improved());
    planner.begin(scene.file.start, scene.target);
    let mut backend = ExactBackend::new(scene.obstacles.clone());
    let plan = planner
        .run_to_end(&mut backend)
        .expect("the desk is planned")
        .clone();
    let out = peer_task(&["check", DESK], &waypoints_text(&plan.waypoints));
    let report = String::from_utf8(out.stdout).unwrap();
    assert!(out.status.success(), "{report}");
    assert!(
        report.contains("valid true") && report.contains("invalid 0"),
        "{report}"
    );

    // Straight from the start to the goal posture the forearm passes through the desk top.
    let task = String::from_utf8(peer_task(&["task", DESK], "").stdout).unwrap();
    let goal = &lines(&task, "goal")[0];
    let goal = bevy_reach::arm::ArmPosture(std::array::from_fn(|i| goal[i]));
    let straight = waypoints_text(&[scene.file.start, goal]);
    let both = format!("{}{straight}", waypoints_text(&plan.waypoints));
    let out = peer_task(&["check", DESK], &both);
    let report = String::from_utf8(out.stdout).unwrap();
    assert_eq!(out.status.code(), Some(1), "{report}");
    assert!(report.contains("summary paths 2 invalid 1"), "{report}");
}

#[test]
fn unusable_inputs_are_errors_not_panics() {
    for (args, stdin) in [
        (&["task"][..], ""),
        (&["task", MESH_DESK][..], ""),
        (&["task", "does_not_exist.json"][..], ""),
        (&["task", DESK, "0"][..], ""),
        (&["frobnicate", DESK][..], ""),
        (&["check", DESK][..], ""),
        (&["check", DESK][..], "1 2 3\n\n"),
    ] {
        let out = peer_task(args, stdin);
        assert_eq!(out.status.code(), Some(2), "{args:?} {stdin:?}");
        assert!(!out.stderr.is_empty(), "{args:?}: no message");
    }
}
