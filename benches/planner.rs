//! Plan time per shared scene: the paper's baseline against the improved planner, with the
//! exact and the CPU depth backends. Goal IK and the start/goal checks are included (a whole
//! `begin` + `run_to_end`), as in the peers' figures.
//!
//! Before timing, one run per configuration prints the figures of the report: success, wrist
//! and joint path lengths, visited and solution nodes, checks, and the worst exact clearance of
//! the executed motion. Run with `cargo bench --bench planner`.

use std::hint::black_box;

use bevy_reach::arm::{ArmModel, ArmPosture};
use bevy_reach::collision::{
    ArmCapsules, CollisionBackend, CollisionScene, DepthBackend, DepthSettings, ExactBackend,
};
use bevy_reach::planner::{PlannerConfig, ReachPlanner, ReachTarget};
use bevy_reach::scene::{SceneFile, SceneFrame};
use criterion::{Criterion, criterion_group, criterion_main};

struct Task {
    name: &'static str,
    model: ArmModel,
    scene: CollisionScene,
    start: ArmPosture,
    target: ReachTarget,
}

fn load(name: &'static str) -> Task {
    let path = format!(
        "{}/../shared/scenes/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let file = SceneFile::load(&path).expect("shared scene");
    Task {
        name,
        model: file.arm_model(SceneFrame::File),
        scene: file.collision_scene(SceneFrame::File),
        start: file.start,
        target: ReachTarget {
            position: file.goal.wrist_position,
            orientation: file.goal.orientation,
            tolerance: file.goal.tolerance,
        },
    }
}

fn configs() -> [(&'static str, PlannerConfig); 3] {
    [
        ("paper", PlannerConfig::paper()),
        (
            "paper+motion",
            PlannerConfig::paper()
                .with_motion_checks(true)
                .with_safety_margin(PlannerConfig::improved().safety_margin),
        ),
        ("improved", PlannerConfig::improved()),
    ]
}

fn backend(kind: &str, scene: &CollisionScene) -> Box<dyn CollisionBackend> {
    match kind {
        "exact" => Box::new(ExactBackend::new(scene.clone())),
        _ => Box::new(DepthBackend::new(scene.clone(), DepthSettings::default())),
    }
}

fn report(task: &Task) {
    let oracle = ExactBackend::new(task.scene.clone());
    for (label, config) in configs() {
        for kind in ["exact", "depth"] {
            let mut b = backend(kind, &task.scene);
            let mut planner = ReachPlanner::new(task.model.clone(), config);
            planner.begin(task.start, task.target);
            let result = planner.run_to_end(b.as_mut()).map(|p| p.clone());
            let s = *planner.stats();
            match result {
                Ok(plan) => {
                    let worst = plan
                        .sample(0.01)
                        .iter()
                        .map(|q| {
                            oracle.clearance(&ArmCapsules::from_pose(
                                &task.model.forward(q),
                                task.model.link_radius,
                            ))
                        })
                        .fold(f32::INFINITY, f32::min);
                    println!(
                        "FIGURES {:5} {:13} {:5} ok   wrist {:.3} m  joint {:.3} rad  visited {:4}  solution {:3}  checks {:5}  ik {:5}  worst clearance {:+.4} m  ({:?} once)",
                        task.name,
                        label,
                        kind,
                        plan.wrist_length(&task.model),
                        plan.joint_length(),
                        s.visited_nodes,
                        s.solution_nodes,
                        s.collision_checks,
                        s.ik_solves,
                        worst,
                        s.elapsed,
                    );
                }
                Err(e) => println!(
                    "FIGURES {:5} {:13} {:5} FAIL {e}  visited {} checks {}",
                    task.name, label, kind, s.visited_nodes, s.collision_checks
                ),
            }
        }
    }
}

fn bench(c: &mut Criterion) {
    for name in ["cube", "desk"] {
        let task = load(name);
        report(&task);
        let mut group = c.benchmark_group(format!("plan/{name}"));
        for (label, config) in configs() {
            for kind in ["exact", "depth"] {
                let mut b = backend(kind, &task.scene);
                let mut planner = ReachPlanner::new(task.model.clone(), config);
                group.bench_function(format!("{label}/{kind}"), |bench| {
                    bench.iter(|| {
                        planner.begin(black_box(task.start), black_box(task.target));
                        black_box(planner.run_to_end(b.as_mut()).is_ok())
                    })
                });
            }
        }
        group.finish();
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
