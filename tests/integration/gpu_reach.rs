//! A character reaches its goal in the shared desk scene through the reach planner plugin,
//! every posture checked by the GPU depth views of a headless rendering app (lavapipe on CI).

use std::time::Duration;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_reach::prelude::*;
use bevy_reach::render::GpuCollisionPlugin;
use bevy_reach::render::headless::{finish_plugins, headless_render_plugins};

use crate::plugin_support::{
    DT, load_scene, run_checked, spawn_scene_character, state, test_plugin,
};

#[test]
fn character_reaches_the_desk_goal_with_gpu_depth_checks_and_never_touches_the_desk() {
    let gpu = GpuCollisionPlugin::default();
    let mut app = App::new();
    app.add_plugins(headless_render_plugins())
        .insert_resource(TimeUpdateStrategy::ManualDuration(DT))
        .add_plugins((
            gpu.clone(),
            test_plugin()
                .with_backend(gpu.reach_backend())
                .with_time_limit(Duration::from_secs(60)),
        ));
    finish_plugins(&mut app);
    assert!(gpu.collision.is_available(), "no GPU adapter (lavapipe)");

    let scene = load_scene("desk");
    let c = spawn_scene_character(&mut app, &scene, Vec3::ZERO);
    app.world_mut()
        .entity_mut(c.character)
        .insert(ReachGoal::point(c.goal));
    let (frames, worst) = run_checked(&mut app, &[(c.character, c.rig.clone())], 3000, |app| {
        state(app, c.character).is_reached() || state(app, c.character).is_failed()
    });
    let s = state(&app, c.character);
    assert!(s.is_reached(), "{:?} after {frames} frames", s.phase());
    // The checks really went through the GPU backend, batched across frames.
    let world = app.world().resource::<ReachCollisionWorld>();
    let backend = world.shared_backend().expect("one shared GPU backend");
    assert_eq!(backend.name(), "gpu");
    let stats = backend.stats();
    println!(
        "desk reached in {frames} frames, worst exact clearance {worst:.4} m; GPU backend: {} \
         checks, {} link views, {} pixels compared",
        stats.checks, stats.links, stats.pixels_compared
    );
    assert!(stats.checks > 10, "{stats:?}");
}
