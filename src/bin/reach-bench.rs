//! `reach-bench`: the paper's Table 1 and peer-comparable figures from `armbench-scene/1`
//! files.
//!
//! ```text
//! cargo run --release --bin reach-bench -- [options] SCENE.json...
//! ```
//!
//! Every scene is planned for the arm exactly as its file defines it, in the file's frame,
//! for every backend × step size × planner mode asked for; `--help` lists the options.
//! Exit status: 0 when the benchmark ran (scenes that fail to load are reported with an
//! `error` and the others still run), 1 when every scene failed to load or an output file
//! could not be written, 2 for a bad command line.

#[path = "reach_bench/args.rs"]
mod args;
#[path = "reach_bench/output.rs"]
mod output;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use bevy_reach::bench_report::{BenchCase, BenchScene, CaseResult, mode_config, run_case};

use args::{Args, Command};

/// The paper's two tasks on the 30,000-triangle Figure-4 desk, generated into `assets/`.
const PAPER_TASKS: [(&str, &str); 2] = [
    ("Task A", "assets/scenes/desk30k.json"),
    ("Task B", "assets/scenes/desk30k_task_b.json"),
];

/// The paper's step sizes (0.06 and 0.1 for an arm of radius 0.18) scaled to the 0.045 m arm.
const PAPER_STEPS: [f64; 2] = [0.015, 0.025];

/// The paper's tasks' time limit unless `--time-limit` says otherwise: the paper's planner
/// had none and took about a second per task, so the planner's interactive default (a
/// fraction of that) would turn slow successes into failures instead of figures.
const PAPER_TASK_TIME_LIMIT: Duration = Duration::from_secs(5);

/// One scene to run: where it comes from, the label of its table, its step sizes and the
/// time limit it gets when the command line sets none.
struct SceneJob {
    path: PathBuf,
    /// How tables name the file: as given, or relative to the crate for the paper's tasks.
    shown: String,
    title: Option<&'static str>,
    steps: Vec<f64>,
    time_limit: Option<Duration>,
}

fn main() -> ExitCode {
    let args = match args::parse(std::env::args().skip(1)) {
        Ok(Command::Help) => {
            print!("{}", args::USAGE);
            return ExitCode::SUCCESS;
        }
        Ok(Command::Run(args)) => args,
        Err(message) => {
            eprintln!("reach-bench: {message}\n\n{}", args::USAGE);
            return ExitCode::from(2);
        }
    };
    run(&args)
}

fn jobs(args: &Args) -> Vec<SceneJob> {
    let mut jobs: Vec<SceneJob> = args
        .scenes
        .iter()
        .map(|path| SceneJob {
            path: path.clone(),
            shown: path.display().to_string(),
            title: None,
            steps: args.steps.clone(),
            time_limit: args.time_limit,
        })
        .collect();
    if args.paper_tasks {
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
        jobs.extend(PAPER_TASKS.iter().map(|(title, rel)| SceneJob {
            path: root.join(rel),
            shown: rel.to_string(),
            title: Some(*title),
            steps: PAPER_STEPS.to_vec(),
            time_limit: Some(args.time_limit.unwrap_or(PAPER_TASK_TIME_LIMIT)),
        }));
    }
    jobs
}

fn run(args: &Args) -> ExitCode {
    let jobs = jobs(args);
    let mut entries: Vec<serde_json::Value> = Vec::new();
    let mut tables = Vec::new();
    let mut path_files = std::collections::HashSet::new();
    let mut loaded = 0;
    let mut io_failed = false;
    if let Some(dir) = &args.paths
        && let Err(e) = std::fs::create_dir_all(dir)
    {
        eprintln!("reach-bench: cannot create {}: {e}", dir.display());
        return ExitCode::from(1);
    }

    if args.no_smoothing {
        println!("--no-smoothing: every path is the search's as found, not shortcut or relaxed");
    }
    for job in &jobs {
        let label = job.path.display().to_string();
        let scene = match BenchScene::load(&job.path) {
            Ok(scene) => scene,
            Err(e) => {
                println!("\n{label}: cannot load scene: {e}");
                entries.push(serde_json::json!({ "scene": label, "error": e.to_string() }));
                continue;
            }
        };
        loaded += 1;
        output::print_scene_header(&scene, &job.shown, job.title);
        let mut results: Vec<CaseResult> = Vec::new();
        for backend in &args.backends {
            for &step in &job.steps {
                for &mode in &args.modes {
                    let mut config = mode_config(mode).with_step_size(step);
                    if let Some(limit) = job.time_limit {
                        config = config.with_time_limit(limit);
                    }
                    if args.no_smoothing {
                        config = config.with_smoothing(false);
                    }
                    if let Some(budget) = args.node_budget {
                        config = config.with_node_budget(budget);
                    }
                    let case = BenchCase {
                        backend: backend.settings(args),
                        config,
                    };
                    let result = run_case(&scene, &case, args.runs, args.warmup);
                    output::print_row(&result.report);
                    if let Some(dir) = &args.paths
                        && let Err(e) = output::write_path(dir, &scene, &result, &mut path_files)
                    {
                        eprintln!("reach-bench: cannot write path: {e}");
                        io_failed = true;
                    }
                    results.push(result);
                }
            }
        }
        output::print_failures(&results);
        let title = match job.title {
            Some(t) => format!("{t}: {} ({})", scene.file.name, job.shown),
            None => format!("{} ({})", scene.file.name, job.shown),
        };
        tables.push((title, results.iter().map(|r| r.report.clone()).collect()));
        entries.extend(
            results
                .iter()
                .map(|r| serde_json::to_value(&r.report).unwrap_or_default()),
        );
    }

    if let Some(file) = &args.json {
        let text = serde_json::to_string_pretty(&entries).unwrap_or_default();
        if let Err(e) = std::fs::write(file, text + "\n") {
            eprintln!("reach-bench: cannot write {}: {e}", file.display());
            io_failed = true;
        }
    }
    if let Some(file) = &args.markdown
        && let Err(e) = std::fs::write(file, output::markdown(&tables))
    {
        eprintln!("reach-bench: cannot write {}: {e}", file.display());
        io_failed = true;
    }
    if io_failed || (loaded == 0 && !jobs.is_empty()) {
        if loaded == 0 {
            eprintln!("reach-bench: no scene could be loaded");
        }
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}
