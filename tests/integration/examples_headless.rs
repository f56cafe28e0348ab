//! Every example runs headless (no window, rendering into an image on whatever Vulkan adapter
//! there is — lavapipe in CI) for a bounded number of frames, writes a screenshot, and exits
//! 0 only if its reaches succeeded.
//!
//! The examples are built with `cargo build --examples` in the test's own profile and target
//! directory, then run one after another. `REACH_SCREENSHOT_DIR=docs/screenshots` keeps the
//! images (that is how the README's screenshots are made); otherwise they go to a temporary
//! directory and are only checked to be PNG files.

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

/// (example, frame limit). Each run stops 10 frames after its reaches are done. The frames
/// that takes vary with the machine (the planner works to a time budget per frame): in the
/// dev profile here cube took 178, desk 245–398, sequence 497, interactive 128, crowd 84. The
/// limits leave about 2.5× that, so a run that no longer succeeds fails instead of running on.
const EXAMPLES: [(&str, u32); 5] = [
    ("cube", 500),
    ("desk", 1000),
    ("sequence", 1200),
    ("interactive", 400),
    ("crowd", 400),
];

fn examples_dir() -> PathBuf {
    // target/<profile>/deps/examples_headless-<hash> → target/<profile>/examples
    let exe = std::env::current_exe().expect("test executable path");
    exe.parent()
        .and_then(|deps| deps.parent())
        .expect("target/<profile>")
        .join("examples")
}

fn build_examples() {
    let profile_dir = examples_dir()
        .parent()
        .map(|p| {
            p.file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned()
        })
        .unwrap_or_default();
    let mut cargo = Command::new(env!("CARGO"));
    cargo
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["build", "--examples"]);
    match profile_dir.as_str() {
        "debug" => {}
        "release" => {
            cargo.arg("--release");
        }
        other => {
            cargo.args(["--profile", other]);
        }
    }
    let status = cargo.status().expect("cargo runs");
    assert!(status.success(), "building the examples failed");
}

fn run_headless(name: &str, frames: u32, out: &std::path::Path) -> (bool, String, Duration) {
    let screenshot = out.join(format!("{name}.png"));
    let _ = std::fs::remove_file(&screenshot);
    let started = Instant::now();
    let mut child = Command::new(examples_dir().join(name))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("REACH_HEADLESS_FRAMES", frames.to_string())
        .env("REACH_SCREENSHOT", &screenshot)
        .env(
            "REACH_SIZE",
            std::env::var("REACH_SIZE").unwrap_or("480x300".into()),
        )
        .env("CARGO_MANIFEST_DIR", env!("CARGO_MANIFEST_DIR"))
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .env("RUST_LOG", "warn,bevy_reach=info")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start example {name}: {e}"));
    // Bound the run: a hung example must not hang CI.
    let limit = Duration::from_secs(240);
    loop {
        if child.try_wait().ok().flatten().is_some() {
            break;
        }
        if started.elapsed() > limit {
            let _ = child.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let output = child.wait_with_output().expect("example output");
    let log = format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    let shot_ok = std::fs::read(&screenshot)
        .map(|b| b.starts_with(b"\x89PNG"))
        .unwrap_or(false);
    (
        output.status.success() && shot_ok,
        format!("{log}\nscreenshot written: {shot_ok}"),
        started.elapsed(),
    )
}

#[test]
fn every_example_reaches_its_goals_headless() {
    build_examples();
    let out = std::env::var_os("REACH_SCREENSHOT_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("screenshots"));
    std::fs::create_dir_all(&out).expect("screenshot directory");
    let only = std::env::var("REACH_EXAMPLES").ok();
    let mut failures = Vec::new();
    for (name, frames) in EXAMPLES {
        if only
            .as_deref()
            .is_some_and(|o| !o.split(',').any(|n| n == name))
        {
            continue;
        }
        let (ok, log, took) = run_headless(name, frames, &out);
        let summary = log
            .lines()
            .filter(|l| l.contains("headless run") || l.contains("ERROR") || l.contains("panicked"))
            .collect::<Vec<_>>()
            .join("\n");
        eprintln!(
            "{name}: {} in {:.1} s\n{summary}",
            if ok { "ok" } else { "FAILED" },
            took.as_secs_f64()
        );
        if !ok {
            failures.push(format!("{name}:\n{log}"));
        }
    }
    assert!(
        failures.is_empty(),
        "examples failed:\n{}",
        failures.join("\n\n")
    );
}
