//! Writes the assets the project generates itself: `assets/characters/humanoid.glb`.
//!
//! Run `cargo run --bin generate-assets` from the repository root after changing the
//! generator; `tests/integration/character_glb.rs` fails while the committed file is stale.

use bevy_reach::character::{HUMANOID_ASSET_PATH, HumanoidSpec, humanoid_glb};

fn main() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
    let path = root.join(HUMANOID_ASSET_PATH);
    let bytes = humanoid_glb(&HumanoidSpec::default());
    if let Err(e) = std::fs::create_dir_all(path.parent().unwrap_or(&root))
        .and_then(|_| std::fs::write(&path, &bytes))
    {
        eprintln!("cannot write {}: {e}", path.display());
        std::process::exit(1);
    }
    println!("wrote {} ({} bytes)", path.display(), bytes.len());
}
