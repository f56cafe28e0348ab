//! The `reach-bench` binary end to end: its JSON report, its handling of unloadable scenes,
//! and its replayable paths, checked with kinematics written here from the scene format (not
//! the crate's own) so a shared mistake cannot hide.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use bevy::math::{DQuat, DVec3};
use bevy_reach::arm::ArmPosture;
use bevy_reach::collision::{ArmCapsules, ExactBackend};
use bevy_reach::planner::PlannerConfig;
use bevy_reach::scene::{SceneFile, SceneFrame};
use serde_json::Value;

const CUBE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/scenes/cube.json");
const DESK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/scenes/desk.json");

/// A fresh, empty scratch directory for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("reach_bench_{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn bench(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_reach-bench"))
        .args(args)
        .output()
        .expect("reach-bench runs");
    eprintln!("{}", String::from_utf8_lossy(&out.stdout));
    eprintln!("{}", String::from_utf8_lossy(&out.stderr));
    out
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).expect("output file written");
    serde_json::from_str(&text).expect("output is JSON")
}

fn num(entry: &Value, field: &str) -> f64 {
    entry[field]
        .as_f64()
        .unwrap_or_else(|| panic!("`{field}` is a number in {entry}"))
}

/// The scene format's forward kinematics, straight from FORMAT.md: the wrist centre.
fn format_wrist(scene: &Value, q: &[f64]) -> DVec3 {
    let arm = &scene["arm"];
    let s = &arm["shoulder_position"];
    let shoulder = DVec3::new(
        s[0].as_f64().unwrap(),
        s[1].as_f64().unwrap(),
        s[2].as_f64().unwrap(),
    );
    let upper = arm["lengths"]["upper_arm"].as_f64().unwrap();
    let fore = arm["lengths"]["forearm"].as_f64().unwrap();
    let r_sh = DQuat::from_rotation_y(-q[0])
        * DQuat::from_rotation_x(-q[1])
        * DQuat::from_rotation_z(q[2]);
    let r_fa = r_sh * DQuat::from_rotation_y(-q[3]);
    let elbow = shoulder + upper * (r_sh * DVec3::NEG_Z);
    elbow + fore * (r_fa * DVec3::NEG_Z)
}

const FIELDS: [&str; 17] = [
    "scene",
    "backend",
    "mode",
    "step_size",
    "runs",
    "successes",
    "plan_ms_median",
    "plan_ms_p95",
    "per_step_ms_median",
    "search_ms_median",
    "search_checks",
    "visited_nodes",
    "solution_nodes",
    "collision_checks",
    "wrist_path_m",
    "joint_path_rad",
    "min_clearance_m",
];

#[test]
fn json_report_has_every_field_with_sane_values_for_each_case() {
    let dir = scratch("fields");
    let json = dir.join("out.json");
    let out = bench(&[
        "--backend",
        "exact,depth",
        "--mode",
        "paper,improved",
        "--runs",
        "2",
        "--warmup",
        "0",
        "--json",
        json.to_str().unwrap(),
        CUBE,
    ]);
    assert!(out.status.success());
    let entries = read_json(&json);
    let entries = entries.as_array().expect("an array");
    assert_eq!(entries.len(), 4, "one object per backend x mode");
    let mut seen = Vec::new();
    for e in entries {
        let mode = e["mode"].as_str().unwrap().to_string();
        let backend = e["backend"].as_str().unwrap().to_string();
        for field in FIELDS {
            assert!(e.get(field).is_some(), "`{field}` missing in {e}");
        }
        assert_eq!(e["scene"], CUBE);
        assert_eq!(e["runs"], 2);
        assert_eq!(e["resolution"].is_null(), backend == "exact");
        assert_eq!(e["link_fov_deg"].is_null(), backend == "exact");
        if backend == "depth" {
            // The cube's links are long enough for the set angle.
            let links = e["link_fov_deg"].as_array().expect("three links");
            assert_eq!(links.len(), 3);
            assert!(links.iter().all(|f| f == &e["fov_deg"]), "{e}");
        }
        seen.push((backend, mode.clone()));
        if mode == "improved" {
            // The improved planner checks its motion: it must succeed, and the exact oracle
            // must find no penetration anywhere along it, whichever backend planned it.
            assert_eq!(e["successes"], 2, "{e}");
            assert_eq!(e["valid_successes"], 2, "{e}");
            assert!(num(e, "min_clearance_m") >= 0.0, "{e}");
        } else if e["successes"] == 0 {
            // The paper's greedy search may fail here; then it must say why.
            assert!(!e["failures"].as_object().unwrap().is_empty(), "{e}");
            continue;
        }
        for field in FIELDS {
            assert!(!e[field].is_null(), "`{field}` null in {e}");
        }
        assert_eq!(
            num(e, "step_size"),
            PlannerConfig::improved().step_size,
            "the improved planner's default step"
        );
        let plan_ms = num(e, "plan_ms_median");
        assert!(plan_ms > 0.0 && plan_ms <= num(e, "plan_ms_p95"));
        assert!(num(e, "per_step_ms_median") > 0.0);
        assert!(num(e, "per_step_ms_median") <= plan_ms);
        // The search's share: on the planner's own clock, and without the smoothing's checks
        // (the paper's mode does not smooth).
        assert!(num(e, "search_ms_median") > 0.0);
        assert!(
            num(e, "search_ms_median") <= num(e, "planner_ms_median"),
            "{e}"
        );
        if mode == "improved" {
            assert!(num(e, "search_checks") < num(e, "collision_checks"), "{e}");
        } else {
            assert_eq!(e["search_checks"], e["collision_checks"], "{e}");
        }
        assert!(num(e, "visited_nodes") >= num(e, "solution_nodes"));
        assert!(num(e, "solution_nodes") >= 2.0);
        assert!(num(e, "collision_checks") >= num(e, "solution_nodes"));
        assert!(num(e, "ik_solves") >= 1.0);
        assert!(num(e, "wrist_path_m") > 0.0);
        assert!(num(e, "joint_path_rad") > 0.0);
        // The goal lies 0.54 m from the start on the far side of the cube: no path is shorter.
        assert!(num(e, "wrist_path_m") >= 0.54 - 0.02);
        assert!(num(e, "goal_error_m") <= num(e, "tolerance_m") + 1e-9);
        assert_eq!(e["within_limits"], true);
    }
    seen.sort();
    assert_eq!(
        seen,
        [
            ("depth".into(), "improved".into()),
            ("depth".into(), "paper".into()),
            ("exact".into(), "improved".into()),
            ("exact".into(), "paper".into()),
        ]
    );
}

#[test]
fn unloadable_scenes_are_reported_with_an_error_while_good_ones_still_run() {
    let dir = scratch("errors");
    let not_json = dir.join("not_json.json");
    std::fs::write(&not_json, "{ this is not json").unwrap();
    let bad_field = dir.join("bad_field.json");
    let mut cube: Value = serde_json::from_str(&std::fs::read_to_string(CUBE).unwrap()).unwrap();
    cube["arm"]["lengths"]["forearm"] = "long".into();
    std::fs::write(&bad_field, cube.to_string()).unwrap();
    let missing = dir.join("does_not_exist.json");
    let json = dir.join("out.json");
    let paths: Vec<String> = [&not_json, &bad_field, &missing]
        .iter()
        .map(|p| p.display().to_string())
        .collect();

    let out = bench(&[
        "--backend",
        "exact",
        "--mode",
        "improved",
        "--runs",
        "1",
        "--warmup",
        "0",
        "--json",
        json.to_str().unwrap(),
        &paths[0],
        CUBE,
        &paths[1],
        &paths[2],
    ]);
    assert!(out.status.success(), "one good scene: exit 0");
    let entries = read_json(&json);
    let entries = entries.as_array().unwrap();
    assert_eq!(entries.len(), 4);
    for bad in &paths {
        let e = entries
            .iter()
            .find(|e| e["scene"] == bad.as_str())
            .unwrap_or_else(|| panic!("{bad} reported"));
        assert!(e["error"].as_str().is_some_and(|s| !s.is_empty()), "{e}");
    }
    let good = entries.iter().find(|e| e["scene"] == CUBE).unwrap();
    assert!(good.get("error").is_none());
    assert_eq!(good["successes"], 1);

    let out = bench(&["--json", json.to_str().unwrap(), &paths[0], &paths[2]]);
    assert_eq!(out.status.code(), Some(1), "every scene failed: exit 1");
    let entries = read_json(&json);
    assert_eq!(entries.as_array().unwrap().len(), 2);
    assert!(entries[0]["error"].is_string());
}

#[test]
fn bad_command_lines_exit_2_and_help_exits_0() {
    assert_eq!(bench(&[]).status.code(), Some(2));
    assert_eq!(bench(&["--runs", "x", CUBE]).status.code(), Some(2));
    assert_eq!(bench(&["--backend", "warp", CUBE]).status.code(), Some(2));
    assert_eq!(bench(&["--step", "-0.1", CUBE]).status.code(), Some(2));
    assert_eq!(bench(&["--frobnicate", CUBE]).status.code(), Some(2));
    let help = bench(&["--help"]);
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--paper-tasks"));
}

#[test]
fn written_paths_replay_densely_from_the_start_onto_the_goal_without_penetration() {
    let dir = scratch("paths");
    let paths = dir.join("paths");
    let out = bench(&[
        "--backend",
        "exact",
        "--mode",
        "improved",
        "--step",
        "0.03,0.04",
        "--runs",
        "1",
        "--warmup",
        "0",
        "--paths",
        paths.to_str().unwrap(),
        CUBE,
        DESK,
    ]);
    assert!(out.status.success());
    let mut files: Vec<PathBuf> = std::fs::read_dir(&paths)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert_eq!(files.len(), 4, "{files:?}");
    for file in files {
        let motion = read_json(&file);
        let scene_path = motion["scene"].as_str().unwrap();
        let scene_json: Value =
            serde_json::from_str(&std::fs::read_to_string(scene_path).unwrap()).unwrap();
        let scene = SceneFile::load(scene_path).unwrap();
        let model = scene.arm_model(SceneFrame::File);
        let oracle = ExactBackend::new(scene.collision_scene(SceneFrame::File));
        assert_eq!(motion["backend"], "exact");
        assert!(motion["step_size"].as_f64().is_some());
        assert_eq!(motion["success"], true, "{file:?}");
        let q: Vec<Vec<f64>> = serde_json::from_value(motion["q"].clone()).unwrap();
        assert!(q.len() >= 2);
        assert!(q.iter().all(|s| s.len() == 7));
        let start: Vec<f64> = serde_json::from_value(scene_json["start"]["q"].clone()).unwrap();
        let gap = |a: &[f64], b: &[f64]| {
            a.iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max)
        };
        assert!(
            gap(&q[0], &start) < 1e-9,
            "starts at the file's start posture"
        );
        for pair in q.windows(2) {
            assert!(
                gap(&pair[0], &pair[1]) <= 0.01,
                "samples at most 0.01 rad apart"
            );
        }
        let g = &scene_json["goal"]["wrist_position"];
        let goal = DVec3::new(
            g[0].as_f64().unwrap(),
            g[1].as_f64().unwrap(),
            g[2].as_f64().unwrap(),
        );
        let tolerance = scene_json["goal"]["tolerance"].as_f64().unwrap();
        let end = format_wrist(&scene_json, q.last().unwrap());
        assert!(
            end.distance(goal) <= tolerance + 1e-9,
            "{file:?} ends {} m from the goal",
            end.distance(goal)
        );
        for s in &q {
            let posture = ArmPosture(s.as_slice().try_into().unwrap());
            let capsules = ArmCapsules::from_pose(&model.forward(&posture), model.link_radius);
            assert!(
                oracle.clearance(&capsules) >= 0.0,
                "{file:?} penetrates at {s:?}"
            );
        }
    }
}

#[test]
fn paper_tasks_run_both_desk_tasks_at_both_paper_step_sizes() {
    let dir = scratch("paper");
    let json = dir.join("out.json");
    let out = bench(&[
        "--paper-tasks",
        "--backend",
        "exact",
        "--mode",
        "improved",
        "--runs",
        "1",
        "--warmup",
        "0",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let entries = read_json(&json);
    let entries = entries.as_array().unwrap();
    let mut cases: Vec<(String, f64)> = entries
        .iter()
        .map(|e| {
            assert!(e.get("error").is_none(), "{e}");
            assert!(
                num(e, "triangles") >= 30_000.0,
                "the 30k-triangle desk: {e}"
            );
            assert_eq!(e["successes"], 1, "{e}");
            assert!(num(e, "min_clearance_m") >= 0.0, "{e}");
            (
                e["scene_name"].as_str().unwrap().to_string(),
                num(e, "step_size"),
            )
        })
        .collect();
    cases.sort_by(|a, b| a.partial_cmp(b).unwrap());
    assert_eq!(
        cases,
        [
            ("desk30k".to_string(), 0.015),
            ("desk30k".to_string(), 0.025),
            ("desk30k_task_b".to_string(), 0.015),
            ("desk30k_task_b".to_string(), 0.025),
        ]
    );
}

#[test]
fn a_link_too_short_for_its_thickness_reports_its_wider_field_of_view() {
    let dir = scratch("link_fov");
    let json = dir.join("out.json");
    let scene = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/scenes/varied_arms/short_thick_hand.json"
    );
    let out = bench(&[
        "--backend",
        "depth",
        "--mode",
        "improved",
        "--runs",
        "1",
        "--warmup",
        "0",
        "--json",
        json.to_str().unwrap(),
        scene,
    ]);
    assert!(out.status.success());
    let entries = read_json(&json);
    let e = &entries.as_array().expect("an array")[0];
    let set = num(e, "fov_deg");
    let links: Vec<f64> = e["link_fov_deg"]
        .as_array()
        .expect("three links")
        .iter()
        .map(|f| f.as_f64().unwrap())
        .collect();
    assert_eq!(links[..2], [set, set], "{e}");
    assert!(links[2] > set + 10.0, "the hand's views are wider: {e}");
}

#[test]
fn no_smoothing_reports_the_search_alone_with_its_path_as_found() {
    let dir = scratch("no_smoothing");
    let mut entries = Vec::new();
    for extra in [&[][..], &["--no-smoothing"][..]] {
        let json = dir.join("out.json");
        let mut args = vec![
            "--backend",
            "exact",
            "--mode",
            "improved",
            "--runs",
            "1",
            "--warmup",
            "0",
            "--json",
            json.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        args.push(CUBE);
        let out = bench(&args);
        assert!(out.status.success());
        entries.push(read_json(&json)[0].clone());
    }
    let (smoothed, found) = (&entries[0], &entries[1]);
    assert_eq!(smoothed["smoothing"], true);
    assert_eq!(found["smoothing"], false);
    // The same search, then nothing: no check after the search's, the path as long or longer,
    // and still proven collision-free.
    assert_eq!(found["search_checks"], smoothed["search_checks"], "{found}");
    assert_eq!(found["collision_checks"], found["search_checks"], "{found}");
    assert!(
        num(found, "wrist_path_m") >= num(smoothed, "wrist_path_m"),
        "{found}"
    );
    assert_eq!(found["valid_successes"], 1, "{found}");
}
