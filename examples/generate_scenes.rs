//! Writes the Figure-4-like 30k-triangle scene files under `assets/scenes/`:
//! `desk30k.json` (Task A: rest → thermos) and `desk30k_task_b.json` (thermos → teacup, its
//! start from an IK solve at the thermos goal).
//!
//! `cargo run --example generate_scenes` — the test `collision_scene_files` checks that the
//! committed files equal what this writes.
//!
//! `cargo run --release --example generate_scenes -- --random-arms FIRST COUNT DIR` writes
//! instead `COUNT` seeded tasks on arms unlike the shared scenes'
//! (`bevy_reach::scene::random_arm::random_arm_scene`, seeds `FIRST..FIRST + COUNT`) as
//! `DIR/random_arm_<seed>.json`, for `reach-bench`.

use bevy_reach::scene::{figure4, random_arm};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("--random-arms") {
        return write_random_arms(&args[1..]);
    }
    let root = env!("CARGO_MANIFEST_DIR");
    let a = figure4::desk30k();
    let path_a = format!("{root}/{}", figure4::TASK_A_PATH);
    if let Err(e) = a.save(&path_a) {
        eprintln!("{e}");
        std::process::exit(1);
    }
    println!("wrote {path_a}");
    let Some(start) = figure4::task_b_start() else {
        eprintln!("no collision-free IK posture at the thermos goal");
        std::process::exit(1);
    };
    let b = figure4::desk30k_task_b(start);
    let path_b = format!("{root}/{}", figure4::TASK_B_PATH);
    if let Err(e) = b.save(&path_b) {
        eprintln!("{e}");
        std::process::exit(1);
    }
    println!("wrote {path_b} (start {:?})", start.0);
}

/// `FIRST COUNT DIR`: the random-arm scene files.
fn write_random_arms(args: &[String]) {
    let (Some(first), Some(count), Some(dir)) = (
        args.first().and_then(|a| a.parse::<u64>().ok()),
        args.get(1).and_then(|a| a.parse::<u64>().ok()),
        args.get(2),
    ) else {
        eprintln!("usage: generate_scenes --random-arms FIRST COUNT DIR");
        std::process::exit(2);
    };
    if let Err(e) = std::fs::create_dir_all(dir) {
        eprintln!("{dir}: {e}");
        std::process::exit(1);
    }
    for seed in first..first + count {
        let path = format!("{dir}/random_arm_{seed}.json");
        if let Err(e) = random_arm::random_arm_scene(seed).save(&path) {
            eprintln!("{e}");
            std::process::exit(1);
        }
    }
    println!("wrote {count} scenes to {dir}");
}
