//! Each planner improvement switched on and off against the presets, on `armbench-scene/1`
//! files: median and min plan time of 31 runs (`begin` + `run_to_end`, goal IK included, fresh
//! backend per run, as `reach-bench` times it), wrist path length and the planner's counters,
//! all in one run so that the ratios share the machine's conditions.
//!
//! ```text
//! cargo bench --bench planner_variants -- [exact|depth] SCENE.json...
//! ```
//!
//! The depth backend uses the paper's set-up (`DepthSettings::paper()`, as `reach-bench`).

use std::time::Instant;

use bevy_reach::bench_report::{BenchBackend, BenchScene};
use bevy_reach::collision::DepthSettings;
use bevy_reach::planner::{PlannerConfig, ReachPlanner};

const RUNS: usize = 31;

fn variants() -> Vec<(&'static str, PlannerConfig)> {
    let improved = PlannerConfig::improved();
    // The switches are added one by one from here; goal connection, the sight penalty, hull
    // checks, relaxation and shortcut culling come last.
    let relaxed = improved.with_shortcut_culling(false);
    let hulled = relaxed.with_relaxation_passes(0);
    let sighted = hulled.with_hull_checks(false);
    let connected = sighted.with_sight_penalty(0.0);
    let now = connected.with_goal_connect(false);
    // The improved preset before fail-fast checks, weight 6, the coupled shoulder bound and
    // wrist and posture culling.
    let before = now
        .with_fail_fast(false)
        .with_heuristic_weight(3.0)
        .with_coupled_shoulder_bound(false)
        .with_wrist_culling(false)
        .with_posture_culling(false);
    vec![
        ("paper", PlannerConfig::paper()),
        ("improved, previous preset (batched checks, w 3)", before),
        ("previous + fail-fast", before.with_fail_fast(true)),
        (
            "previous + fail-fast + w 6",
            now.with_coupled_shoulder_bound(false)
                .with_wrist_culling(false)
                .with_posture_culling(false),
        ),
        (
            "... + coupled shoulder bound",
            now.with_wrist_culling(false).with_posture_culling(false),
        ),
        ("... + wrist culling", now.with_posture_culling(false)),
        ("... + posture culling", now),
        ("... + goal connection", connected),
        ("... + sight penalty", sighted),
        ("... + hull checks", hulled),
        ("... + relaxation", relaxed),
        ("improved (+ shortcut culling)", improved),
        ("improved + lazy edges", improved.with_lazy_edges(true)),
    ]
}

fn main() {
    // `cargo bench` passes `--bench`; anything starting with `-` is not ours.
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let (backend, scenes) = match args.split_first() {
        Some((b, rest)) if b == "exact" || b == "depth" => (b.as_str(), rest.to_vec()),
        _ => ("exact", args.clone()),
    };
    let bench_backend = if backend == "exact" {
        BenchBackend::Exact
    } else {
        BenchBackend::Depth(DepthSettings::paper())
    };
    for path in scenes {
        let scene = match BenchScene::load(&path) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("{path}: {e}");
                continue;
            }
        };
        println!("== {path} ({backend})");
        println!(
            "{:<50} {:>9} {:>9} {:>8} {:>8} {:>7} {:>6} {:>6}",
            "variant", "med ms", "min ms", "wrist m", "visited", "checks", "ik", "ok"
        );
        for (name, config) in variants() {
            let mut times = Vec::with_capacity(RUNS);
            let mut ok = 0;
            let mut last = None;
            for _ in 0..RUNS {
                let mut b = bench_backend.build(scene.obstacles.clone());
                let mut planner = ReachPlanner::new(scene.model.clone(), config);
                let t = Instant::now();
                planner.begin(scene.file.start, scene.target);
                let result = planner.run_to_end(b.as_mut()).cloned();
                times.push(t.elapsed().as_secs_f64() * 1e3);
                ok += result.is_ok() as usize;
                last = Some((
                    result.map(|p| p.wrist_length(&scene.model)),
                    *planner.stats(),
                ));
            }
            times.sort_by(f64::total_cmp);
            let Some((wrist, stats)) = last else { continue };
            let wrist = wrist.map_or_else(|_| "-".to_string(), |w| format!("{w:.3}"));
            println!(
                "{name:<50} {:>9.3} {:>9.3} {wrist:>8} {:>8} {:>7} {:>6} {ok:>3}/{RUNS}",
                times[RUNS / 2],
                times[0],
                stats.visited_nodes,
                stats.collision_checks,
                stats.ik_solves,
            );
        }
    }
}
