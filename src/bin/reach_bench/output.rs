//! The printed table and the replayable path files.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use bevy_reach::bench_report::{BenchScene, CaseReport, CaseResult, REPLAY_JOINT_STEP};

pub fn print_scene_header(scene: &BenchScene, shown: &str, title: Option<&str>) {
    let g = scene.target.position;
    println!();
    println!(
        "== {}{} ({}): {} obstacles, {} triangles; goal ({:.3}, {:.3}, {:.3}) ± {:.3} m",
        title.map(|t| format!("{t}: ")).unwrap_or_default(),
        scene.file.name,
        shown,
        scene.obstacles.len(),
        scene.obstacles.triangle_count(),
        g.x,
        g.y,
        g.z,
        scene.target.tolerance,
    );
    println!(
        "{:<7} {:<8} {:>6} {:>7} {:>6} {:>8} {:>8} {:>9} {:>9} {:>9} {:>10} {:>8} {:>6} {:>8} {:>9} {:>9}",
        "backend",
        "mode",
        "step",
        "ok",
        "valid",
        "visited",
        "solution",
        "total ms",
        "p95 ms",
        "search ms",
        "ms/step",
        "checks",
        "ik",
        "wrist m",
        "joint rad",
        "clear mm",
    );
}

fn opt(v: Option<f64>, scale: f64, decimals: usize) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{:.*}", decimals, v * scale),
        Some(_) => "inf".to_string(),
        None => "-".to_string(),
    }
}

pub fn print_row(r: &CaseReport) {
    println!(
        "{:<7} {:<8} {:>6.3} {:>7} {:>6} {:>8} {:>8} {:>9.3} {:>9.3} {:>9} {:>10} {:>8} {:>6} {:>8} {:>9} {:>9}",
        r.backend,
        r.mode,
        r.step_size,
        format!("{}/{}", r.successes, r.runs),
        r.valid_successes,
        r.visited_nodes,
        r.solution_nodes,
        r.plan_ms_median,
        r.plan_ms_p95,
        opt(r.search_ms_median, 1.0, 3),
        opt(r.per_step_ms_median, 1.0, 4),
        r.collision_checks,
        r.ik_solves,
        opt(r.wrist_path_m, 1.0, 3),
        opt(r.joint_path_rad, 1.0, 3),
        opt(r.min_clearance_m, 1e3, 1),
    );
}

pub fn print_failures(results: &[CaseResult]) {
    for r in results.iter().map(|r| &r.report) {
        for (reason, count) in &r.failures {
            println!(
                "   {} {} step {}: {count}/{} runs failed: {reason}",
                r.backend, r.mode, r.step_size, r.runs
            );
        }
        if r.margin_relaxed_runs > 0 {
            println!(
                "   {} {} step {}: {}/{} runs found no path keeping the safety margin and were \
                 planned again at the bare radius",
                r.backend, r.mode, r.step_size, r.margin_relaxed_runs, r.runs
            );
        }
    }
}

/// A file-name-safe stem for a scene path.
fn stem(scene: &BenchScene) -> String {
    let raw = Path::new(&scene.label)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| scene.file.name.clone());
    raw.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Where a case's motion goes inside `dir`: `<scene>_<backend>_<mode>_<step>.json`, with a
/// `-2`, `-3`, ... before the extension when two scenes share a file stem in one run.
pub fn path_file(
    dir: &Path,
    scene: &BenchScene,
    report: &CaseReport,
    used: &mut HashSet<PathBuf>,
) -> PathBuf {
    let base = format!(
        "{}_{}_{}_{}",
        stem(scene),
        report.backend,
        report.mode,
        report.step_size
    );
    let mut file = dir.join(format!("{base}.json"));
    let mut n = 1;
    while used.contains(&file) {
        n += 1;
        file = dir.join(format!("{base}-{n}.json"));
    }
    used.insert(file.clone());
    file
}

/// Writes the first run's executed motion (file frame, file joint convention).
pub fn write_path(
    dir: &Path,
    scene: &BenchScene,
    result: &CaseResult,
    used: &mut HashSet<PathBuf>,
) -> std::io::Result<()> {
    let r = &result.report;
    let g = scene.target.position;
    let mut value = serde_json::json!({
        "scene": r.scene,
        "scene_name": r.scene_name,
        "backend": r.backend,
        "mode": r.mode,
        "step_size": r.step_size,
        "max_joint_step_rad": REPLAY_JOINT_STEP,
        "goal": [g.x, g.y, g.z],
        "tolerance": scene.target.tolerance,
    });
    match &result.first_motion {
        Ok(samples) => {
            value["success"] = true.into();
            value["q"] = samples.iter().map(|q| q.0.to_vec()).collect();
        }
        Err(failure) => {
            value["success"] = false.into();
            value["failure"] = failure.to_string().into();
            value["q"] = serde_json::Value::Array(Vec::new());
        }
    }
    let text = serde_json::to_string(&value).map_err(std::io::Error::other)?;
    std::fs::write(path_file(dir, scene, r, used), text + "\n")
}

/// The tables as Markdown, one per scene, for docs/performance.md.
pub fn markdown(results: &[(String, Vec<CaseReport>)]) -> String {
    let mut out = String::new();
    for (title, reports) in results {
        out.push_str(&format!("\n#### {title}\n\n"));
        out.push_str(
            "| backend | mode | step | ok | valid | visited | solution | total ms (median) \
             | p95 ms | min ms | search ms | ms/step | checks | search checks | IK | wrist m | joint rad \
             | min clearance mm |\n",
        );
        out.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
        for r in reports {
            out.push_str(&format!(
                "| {} | {} | {} | {}/{} | {} | {} | {} | {:.3} | {:.3} | {:.3} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                r.backend,
                r.mode,
                r.step_size,
                r.successes,
                r.runs,
                r.valid_successes,
                r.visited_nodes,
                r.solution_nodes,
                r.plan_ms_median,
                r.plan_ms_p95,
                r.plan_ms_min,
                opt(r.search_ms_median, 1.0, 3),
                opt(r.per_step_ms_median, 1.0, 4),
                r.collision_checks,
                r.search_checks.map_or("-".to_string(), |n| n.to_string()),
                r.ik_solves,
                opt(r.wrist_path_m, 1.0, 3),
                opt(r.joint_path_rad, 1.0, 3),
                opt(r.min_clearance_m, 1e3, 2),
            ));
        }
    }
    out
}
