//! Prints the collision accuracy report: over 100,000 seeded random postures (uniform within
//! the joint limits) in each shared scene and the 30k-triangle scene, the depth backend's false
//! negatives (depth free, exact penetration > 1 mm), worst missed depth and false positives,
//! at 100×100 and 600×600, with the paper's set-up and with the blind-zone fix; then the
//! unchecked (blind) volume fraction per link for each set-up.
//!
//! `cargo run --release --example collision_report [samples]`

use std::time::Instant;

use bevy_reach::arm::ArmModel;
use bevy_reach::collision::accuracy::{FALSE_NEGATIVE_TOLERANCE, depth_accuracy, exact_samples};
use bevy_reach::collision::depth::blind_zone_fraction;
use bevy_reach::collision::{CollisionScene, DepthSettings};
use bevy_reach::scene::{SceneFile, SceneFrame, figure4};

fn main() {
    let samples: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000);
    let mut scenes: Vec<(String, ArmModel, CollisionScene)> = Vec::new();
    for name in ["cube", "desk"] {
        let path = format!(
            "{}/../shared/scenes/{name}.json",
            env!("CARGO_MANIFEST_DIR")
        );
        match SceneFile::load(&path) {
            Ok(f) => scenes.push((
                name.to_string(),
                f.arm_model(SceneFrame::File),
                f.collision_scene(SceneFrame::File),
            )),
            Err(e) => eprintln!("skipping {name}: {e}"),
        }
    }
    let big = figure4::desk30k();
    scenes.push((
        "desk30k".into(),
        big.arm_model(SceneFrame::File),
        big.collision_scene(SceneFrame::File),
    ));
    let setups = [
        ("100 paper", DepthSettings::paper()),
        ("100 fixed", DepthSettings::default()),
        ("600 paper", DepthSettings::paper().with_resolution(600)),
        ("600 fixed", DepthSettings::default().with_resolution(600)),
    ];
    println!(
        "{samples} postures per scene; FN = depth free while exact penetration > {} mm",
        FALSE_NEGATIVE_TOLERANCE * 1e3
    );
    println!(
        "{:<8} {:>8} {:<10} {:>9} {:>6} {:>13} {:>6} {:>10}",
        "scene", "tris", "setup", "colliding", "FN", "worst FN mm", "FP", "us/check"
    );
    for (name, arm, scene) in &scenes {
        let truth = exact_samples(arm, scene, samples, 2024);
        let exact_colliding = truth.iter().filter(|t| t.1 < 0.0).count();
        let rows: Vec<_> = setups
            .iter()
            .map(|(label, settings)| {
                let t = Instant::now();
                let r = depth_accuracy(scene, *settings, &truth);
                (label, r, t.elapsed().as_secs_f64() / samples as f64 * 1e6)
            })
            .collect();
        for (label, r, us) in rows {
            println!(
                "{:<8} {:>8} {:<10} {:>9} {:>6} {:>13.2} {:>6} {:>10.1}",
                name,
                scene.triangle_count(),
                label,
                format!("{}/{}", r.depth_colliding, exact_colliding),
                r.false_negatives,
                r.worst_false_negative_depth * 1e3,
                r.false_positives,
                us
            );
        }
    }
    println!("\nblind (unchecked) volume fraction per link, radius 0.045 m, fov 45°:");
    let variants = [
        ("paper (setback 0, one view)", DepthSettings::paper()),
        (
            "setback 0.04 only",
            DepthSettings {
                reverse_view: false,
                ..DepthSettings::default()
            },
        ),
        (
            "reverse view only",
            DepthSettings {
                camera_setback: 0.0,
                ..DepthSettings::default()
            },
        ),
        ("default: setback 0.04 + reverse", DepthSettings::default()),
    ];
    for (label, s) in variants {
        let f: Vec<String> = [("upper", 0.30), ("fore", 0.27), ("hand", 0.19)]
            .iter()
            .map(|(n, l)| {
                format!(
                    "{n} {:.3}%",
                    100.0 * blind_zone_fraction(*l, 0.045, &s, 400_000)
                )
            })
            .collect();
        println!("  {label:<34} {}", f.join("  "));
    }
}
