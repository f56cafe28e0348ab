//! `peer-task`: an `armbench-scene/1` file made into a task for the peers rebuilt in
//! `tools/peers/` (VAMP's and OMPL's RRT-Connect on this arm), and their paths judged with
//! this crate's exact oracle.
//!
//! ```text
//! peer-task task SCENE.json [SWIVELS] > TASK.txt
//! peer-task check SCENE.json < PATHS.txt
//! ```
//!
//! `task` prints the arm, the obstacles (boxes and spheres; meshes are refused, VAMP's
//! environment has none), the start and the goal postures: the crate's own IK at `SWIVELS`
//! (default 8) swivel angles spaced evenly round the natural one, with the start's hand, kept
//! where the exact oracle finds them free. A peer planning in joint space needs goal postures,
//! and the issue's peers were timed "goal IK included", so the IK's median time is printed too
//! (`goal_ik_us`) for the harnesses to add to their planning times.
//!
//! `check` reads paths on standard input (seven joint angles a line, a blank line after each
//! path) and judges each as `reach-bench` judges ours ([`check_motion`]: sampled at 0.01 rad,
//! the exact clearance at the true link radius, the limits, the start, the goal). It prints one
//! line a path, then a summary; exit status 1 if any path is invalid. A first waypoint within
//! 1e-6 rad of the start is taken for it (VAMP plans in `f32`).
//!
//! Exit status 2 for a bad command line or a scene that cannot be used.

use std::io::Read;
use std::process::ExitCode;
use std::time::Instant;

use bevy_reach::arm::{ArmPosture, ArmSide, IkGoal, ReachIk};
use bevy_reach::bench_report::{BenchScene, check_motion, stats};
use bevy_reach::collision::ObstacleShape;
use bevy_reach::planner::Plan;

/// How far (rad) a path's first waypoint may lie from the scene's start and still be taken
/// for it: `f32` keeps about 7 significant digits of angles up to π.
const START_PRECISION: f64 = 1e-6;

const USAGE: &str =
    "usage: peer-task task SCENE.json [SWIVELS]\n       peer-task check SCENE.json < PATHS";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(command), Some(path)) = (args.first(), args.get(1)) else {
        eprintln!("{USAGE}");
        return ExitCode::from(2);
    };
    let scene = match BenchScene::load(path) {
        Ok(scene) => scene,
        Err(e) => {
            eprintln!("peer-task: {path}: {e}");
            return ExitCode::from(2);
        }
    };
    let result = match command.as_str() {
        "task" => match args.get(2).map(|s| s.parse::<usize>()) {
            None => task(&scene, 8),
            Some(Ok(n)) if n > 0 => task(&scene, n),
            Some(_) => Err(format!("SWIVELS must be a positive integer\n{USAGE}")),
        },
        "check" => return check(&scene),
        _ => Err(USAGE.to_string()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("peer-task: {e}");
            ExitCode::from(2)
        }
    }
}

/// The goal postures a joint-space peer plans to: `swivels` evenly spaced swivels, the
/// start's hand.
fn goal_postures(scene: &BenchScene, swivels: usize) -> Result<Vec<ArmPosture>, String> {
    let start = scene.file.start.0;
    let ik = ReachIk::new(&scene.model, &IkGoal::Position(scene.target.position))
        .map_err(|e| format!("goal IK: {e}"))?
        .with_hand_angles([start[4], start[5], start[6]]);
    let spacing = std::f64::consts::TAU / swivels as f64;
    Ok(ik
        .alternatives(ik.natural_swivel(), spacing, swivels)
        .into_iter()
        .filter_map(|phi| ik.feasible_posture(phi))
        .collect())
}

fn task(scene: &BenchScene, swivels: usize) -> Result<(), String> {
    let model = &scene.model;
    if model.side != ArmSide::Right {
        return Err("the harness's kinematics are the format's right arm".into());
    }
    let mut out = String::new();
    let line = |out: &mut String, tag: &str, values: &[f64]| {
        let v: Vec<String> = values.iter().map(|v| format!("{v:.9}")).collect();
        out.push_str(&format!("{tag} {}\n", v.join(" ")));
    };
    line(&mut out, "shoulder", &model.shoulder.to_array());
    line(
        &mut out,
        "lengths",
        &[model.upper_arm, model.forearm, model.hand],
    );
    line(&mut out, "radius", &[model.link_radius]);
    let limits: Vec<f64> = model
        .limits
        .iter()
        .flat_map(|l| [l.lower, l.upper])
        .collect();
    line(&mut out, "limits", &limits);
    line(&mut out, "start", &scene.file.start.0);
    for o in &scene.file.obstacles {
        let c = o.translation.as_dvec3().to_array();
        match &o.shape {
            ObstacleShape::Box { half_extents } => {
                let h = half_extents.as_dvec3().to_array();
                let q = o.rotation.as_dquat();
                line(
                    &mut out,
                    "box",
                    &[c[0], c[1], c[2], h[0], h[1], h[2], q.w, q.x, q.y, q.z],
                );
            }
            ObstacleShape::Sphere { radius } => {
                line(&mut out, "sphere", &[c[0], c[1], c[2], f64::from(*radius)]);
            }
            ObstacleShape::Mesh(_) => {
                return Err(format!(
                    "obstacle {:?} is a mesh: VAMP has no meshes",
                    o.name
                ));
            }
        }
    }
    let goals = goal_postures(scene, swivels)?;
    let times: Vec<f64> = (0..2000)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(goal_postures(scene, swivels).ok());
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    line(
        &mut out,
        "goal_ik_us",
        &[stats::median(&times).unwrap_or(0.0)],
    );
    let mut free = 0;
    for q in &goals {
        if scene.clearance(q) > 0.0 {
            line(&mut out, "goal", &q.0);
            free += 1;
        }
    }
    if free == 0 {
        return Err(format!(
            "none of the {} goal postures is free: try more SWIVELS",
            goals.len()
        ));
    }
    print!("{out}");
    eprintln!(
        "peer-task: {free} of the {} feasible goal postures free",
        goals.len()
    );
    Ok(())
}

fn check(scene: &BenchScene) -> ExitCode {
    let mut text = String::new();
    if let Err(e) = std::io::stdin().read_to_string(&mut text) {
        eprintln!("peer-task: reading paths: {e}");
        return ExitCode::from(2);
    }
    let mut paths = Vec::new();
    for (i, block) in text
        .split("\n\n")
        .filter(|b| !b.trim().is_empty())
        .enumerate()
    {
        let mut waypoints = Vec::new();
        for l in block.lines() {
            let v: Result<Vec<f64>, _> = l.split_whitespace().map(str::parse).collect();
            match v {
                Ok(v) if v.len() == 7 => {
                    waypoints.push(ArmPosture(std::array::from_fn(|j| v[j])));
                }
                _ => {
                    eprintln!("peer-task: path {i}: not seven numbers: {l:?}");
                    return ExitCode::from(2);
                }
            }
        }
        // VAMP plans in `f32`: a first waypoint within that precision of the start is the
        // start, which `check_motion` asks for to within 1e-9.
        let start = scene.file.start;
        if let Some(first) = waypoints.first_mut()
            && first.max_abs_diff(&start) <= START_PRECISION
        {
            *first = start;
        }
        paths.push(Plan { waypoints });
    }
    let tolerance = scene.target.tolerance;
    let mut lengths = Vec::new();
    let (mut invalid, mut worst) = (0, f64::INFINITY);
    for plan in &paths {
        let m = check_motion(scene, plan);
        let valid = m.is_valid(tolerance);
        invalid += usize::from(!valid);
        worst = worst.min(m.min_clearance_m);
        lengths.push(m.wrist_path_m);
        println!(
            "waypoints {} wrist_m {:.4} min_clearance_mm {:.2} goal_error_mm {:.2} valid {valid}",
            plan.waypoints.len(),
            m.wrist_path_m,
            m.min_clearance_m * 1e3,
            m.goal_error_m * 1e3,
        );
    }
    let Some(median) = stats::median(&lengths) else {
        eprintln!("peer-task: no paths on standard input");
        return ExitCode::from(2);
    };
    let (shortest, longest) = lengths
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), &l| {
            (lo.min(l), hi.max(l))
        });
    println!(
        "summary paths {} invalid {invalid} wrist_m median {median:.3} min {shortest:.3} max {longest:.3} worst_clearance_mm {:.2}",
        paths.len(),
        worst * 1e3
    );
    if invalid > 0 {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}
