//! A windowless rendering app for tests, benchmarks and servers: Bevy's default plugins with no
//! window (and no winit event loop), no log plugin (several apps may live in one process), no pipelined rendering (so a
//! frame's render runs inside its `update`, which keeps frame counts deterministic) and
//! synchronous pipeline compilation (so the first frames already render).

use bevy::app::{PluginGroupBuilder, PluginsState};
use bevy::log::LogPlugin;
use bevy::prelude::*;
use bevy::render::RenderPlugin;
use bevy::render::pipelined_rendering::PipelinedRenderingPlugin;
use bevy::window::ExitCondition;

/// Bevy's default plugins set up for headless rendering (see the module docs).
pub fn headless_render_plugins() -> PluginGroupBuilder {
    let plugins = DefaultPlugins.build();
    // With the crate's `window` feature bevy has winit, whose event loop must not start off the
    // main thread (tests run on threads) and is not wanted without windows anyway.
    #[cfg(feature = "window")]
    let plugins = plugins.disable::<bevy::winit::WinitPlugin>();
    plugins
        .disable::<LogPlugin>()
        .disable::<PipelinedRenderingPlugin>()
        .set(WindowPlugin {
            primary_window: None,
            exit_condition: ExitCondition::DontExit,
            ..default()
        })
        .set(RenderPlugin {
            synchronous_pipeline_compilation: true,
            ..default()
        })
}

/// Waits for asynchronous plugin set-up (the render device) and finishes the app, as
/// `App::run` would, so that the caller can drive it with `update()` by hand.
pub fn finish_plugins(app: &mut App) {
    while app.plugins_state() == PluginsState::Adding {
        bevy::tasks::tick_global_task_pools_on_main_thread();
        std::thread::yield_now();
    }
    app.finish();
    app.cleanup();
}
