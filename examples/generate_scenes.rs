//! Writes the Figure-4-like 30k-triangle scene files under `assets/scenes/`:
//! `desk30k.json` (Task A: rest → thermos) and `desk30k_task_b.json` (thermos → teacup, its
//! start from an IK solve at the thermos goal).
//!
//! `cargo run --example generate_scenes` — the test `collision_scene_files` checks that the
//! committed files equal what this writes.

use bevy_reach::scene::figure4;

fn main() {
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
