//! The generated humanoid: the committed `.glb` is what the generator writes today, and Bevy's
//! glTF loader reads back a skeleton whose arm bones, found by name, have the generator's
//! lengths.

use bevy::gltf::{Gltf, GltfNode};
use bevy::prelude::*;
use bevy::render::RenderPlugin;
use bevy::render::settings::{RenderCreation, WgpuSettings};
use bevy_reach::character::{BoneNaming, HUMANOID_ASSET_PATH, HumanoidSpec, humanoid_glb};

const ASSETS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets");

/// Bevy's default plugins without a window or a renderer: the glTF loader and the scene
/// spawner run, nothing needs a GPU.
fn loader_app() -> App {
    let mut app = App::new();
    let plugins = DefaultPlugins
        .build()
        .disable::<bevy::log::LogPlugin>()
        .set(AssetPlugin {
            file_path: ASSETS.into(),
            ..default()
        })
        .set(WindowPlugin {
            primary_window: None,
            exit_condition: bevy::window::ExitCondition::DontExit,
            ..default()
        })
        .set(RenderPlugin {
            render_creation: RenderCreation::Automatic(Box::new(WgpuSettings {
                backends: None,
                ..default()
            })),
            ..default()
        });
    #[cfg(feature = "window")]
    let plugins = plugins.disable::<bevy::winit::WinitPlugin>();
    app.add_plugins(plugins);
    bevy_reach::character::register_gltf_character_types(&mut app);
    app.finish();
    app.cleanup();
    app
}

fn update_until(app: &mut App, mut done: impl FnMut(&mut App) -> bool) {
    for _ in 0..500 {
        app.update();
        if done(app) {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    panic!("gave up waiting");
}

#[test]
fn committed_humanoid_glb_is_what_the_generator_writes() {
    let committed = std::fs::read(format!("{ASSETS}/{HUMANOID_ASSET_PATH}"))
        .expect("assets/characters/humanoid.glb is missing: run `cargo run --bin generate-assets`");
    let fresh = humanoid_glb(&HumanoidSpec::default());
    assert_eq!(
        committed.len(),
        fresh.len(),
        "stale asset: run `cargo run --bin generate-assets`"
    );
    assert!(
        committed == fresh,
        "stale asset: run `cargo run --bin generate-assets`"
    );
}

#[test]
fn gltf_loader_reads_arm_bones_with_the_generators_lengths() {
    let mut app = loader_app();
    let handle: Handle<Gltf> = app
        .world()
        .resource::<AssetServer>()
        .load(HUMANOID_ASSET_PATH);
    update_until(&mut app, |app| {
        let server = app.world().resource::<AssetServer>();
        if let Some(bevy::asset::LoadState::Failed(e)) = server.get_load_state(&handle) {
            panic!("glTF load failed: {e}");
        }
        server.is_loaded_with_dependencies(&handle)
    });
    let world = app.world();
    let gltf = world.resource::<Assets<Gltf>>().get(&handle).unwrap();
    let nodes = world.resource::<Assets<GltfNode>>();
    assert_eq!(gltf.skins.len(), 1, "one skin");

    // Model-space joint positions from the nodes' local transforms, walking from the root.
    let mut model = std::collections::HashMap::<String, GlobalTransform>::new();
    fn walk(
        nodes: &Assets<GltfNode>,
        node: &GltfNode,
        parent: GlobalTransform,
        out: &mut std::collections::HashMap<String, GlobalTransform>,
    ) {
        let global = parent * node.transform;
        out.insert(node.name.clone(), global);
        for child in &node.children {
            walk(nodes, nodes.get(child).unwrap(), global, out);
        }
    }
    let root = nodes.get(&gltf.named_nodes["humanoid"]).unwrap();
    walk(nodes, root, GlobalTransform::IDENTITY, &mut model);

    let spec = HumanoidSpec::default();
    let naming = BoneNaming::reach();
    for side in [
        bevy_reach::arm::ArmSide::Right,
        bevy_reach::arm::ArmSide::Left,
    ] {
        let [s, e, w, h] = naming.arm(side).clone().map(|names| {
            model
                .iter()
                .find(|(n, _)| bevy_reach::character::matches_any(n, &names))
                .map(|(_, t)| t.translation())
                .unwrap_or_else(|| panic!("no bone named {names:?}"))
        });
        assert!((s.distance(e) - spec.upper_arm).abs() < 1e-5, "upper arm");
        assert!((e.distance(w) - spec.forearm).abs() < 1e-5, "forearm");
        assert!((w.distance(h) - spec.hand).abs() < 1e-5, "hand");
        // The right arm is on the character's right: glTF faces +z, so right is −x.
        let expected_side = if side == bevy_reach::arm::ArmSide::Right {
            -1.0
        } else {
            1.0
        };
        assert!(s.x * expected_side > 0.1, "{side:?} shoulder at {s}");
    }
    // Bones point along +y of their own frame: the upper arm's local +y is the way to the elbow.
    let upper = model["upper_arm_r"];
    let elbow = model["forearm_r"].translation();
    let along = upper.rotation() * Vec3::Y;
    assert!(along.abs_diff_eq((elbow - upper.translation()).normalize(), 1e-5));
}

#[test]
fn spawned_scene_has_named_bones_at_the_generators_positions() {
    let mut app = loader_app();
    let scene = app
        .world()
        .resource::<AssetServer>()
        .load(GltfAssetLabel::Scene(0).from_asset(HUMANOID_ASSET_PATH));
    app.world_mut()
        .spawn((WorldAssetRoot(scene), Transform::from_xyz(1.0, 0.0, 2.0)));
    update_until(&mut app, |app| {
        let mut q = app.world_mut().query::<&Name>();
        q.iter(app.world()).any(|n| n.as_str() == "hand_end_l")
    });
    app.update();
    let spec = HumanoidSpec::default();
    let bones = spec.bones();
    let mut q = app.world_mut().query::<(&Name, &GlobalTransform)>();
    let world = app.world();
    for bone in &bones {
        let (_, t) = q
            .iter(world)
            .find(|(n, _)| n.as_str() == bone.name)
            .unwrap_or_else(|| panic!("bone {} not spawned", bone.name));
        let expected = bone.position + Vec3::new(1.0, 0.0, 2.0);
        assert!(
            t.translation().abs_diff_eq(expected, 1e-5),
            "{}: {} vs {}",
            bone.name,
            t.translation(),
            expected
        );
    }
    // The skinned mesh came through with its skin.
    let mut skinned = app
        .world_mut()
        .query::<&bevy::mesh::skinning::SkinnedMesh>();
    assert_eq!(
        skinned.iter(app.world()).count(),
        4,
        "one skinned primitive per material"
    );
}
