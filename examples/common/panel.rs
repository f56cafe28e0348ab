//! The examples' egui panel: planner settings, live statistics in the manner of the paper's
//! Table 1 (visited nodes, solution nodes, total time, time per step), and a replan button.

use std::time::Duration;

use bevy::diagnostic::{DiagnosticsStore, FrameTimeDiagnosticsPlugin};
use bevy::prelude::*;
use bevy_egui::{EguiContexts, EguiPlugin, EguiPrimaryContextPass, egui};
use bevy_reach::collision::DepthSettings;
use bevy_reach::planner::{Neighbourhood, PlannerMode};
use bevy_reach::prelude::*;
use bevy_reach::render::{GpuCollision, GpuCollisionPlugin};

use super::ReachTally;

pub struct PanelPlugin;

impl Plugin for PanelPlugin {
    fn build(&self, app: &mut App) {
        // The GPU depth backend is offered in the panel; until it is chosen it costs nothing.
        app.add_plugins((EguiPlugin::default(), GpuCollisionPlugin::default()))
            .add_systems(EguiPrimaryContextPass, reach_panel);
    }
}

/// The collision backend and its depth-map settings, applied at once through
/// [`ReachCollisionWorld::reconfigure`] (searches in progress restart from the current
/// posture).
fn backend_controls(
    ui: &mut egui::Ui,
    collision: &mut ReachCollisionWorld,
    gpu: Option<&GpuCollision>,
    pending: &mut Option<DepthSettings>,
) {
    #[derive(Clone, Copy, PartialEq)]
    enum Choice {
        Exact,
        Depth,
        Gpu,
        Other,
    }
    let current = match collision.backend() {
        ReachBackend::Exact => Choice::Exact,
        ReachBackend::Depth => Choice::Depth,
        ReachBackend::Custom { name, .. } if name == "gpu" => Choice::Gpu,
        ReachBackend::Custom { .. } => Choice::Other,
    };
    let mut choice = current;
    egui::ComboBox::from_label("backend")
        .selected_text(match current {
            Choice::Exact => "exact",
            Choice::Depth => "depth maps (CPU)",
            Choice::Gpu => "depth maps (GPU)",
            Choice::Other => "custom",
        })
        .show_ui(ui, |ui| {
            ui.selectable_value(&mut choice, Choice::Exact, "exact");
            ui.selectable_value(&mut choice, Choice::Depth, "depth maps (CPU)");
            if gpu.is_some() {
                ui.selectable_value(&mut choice, Choice::Gpu, "depth maps (GPU)");
            }
        });
    ui.label(format!(
        "{:?}, {} obstacles, {} triangles",
        collision.sharing(),
        collision.scene().len(),
        collision.scene().triangle_count()
    ));
    // Sliders change a pending copy; it is applied once the pointer is released, so a drag
    // does not restart the searches on every frame.
    let applied: DepthSettings = collision.depth_settings();
    let depth = pending.get_or_insert(applied);
    ui.add(egui::Slider::new(&mut depth.resolution, 16..=600).text("depth resolution (px)"));
    let mut fov_deg = depth.fov.to_degrees();
    ui.add(egui::Slider::new(&mut fov_deg, 20.0..=120.0).text("field of view (°)"));
    depth.fov = fov_deg.to_radians();
    let depth = *depth;
    let depth_changed =
        depth.resolution != applied.resolution || (depth.fov - applied.fov).abs() > 1e-6;
    let settled = !ui.ctx().input(|i| i.pointer.any_down());
    if choice != current || (depth_changed && settled) {
        let backend = match choice {
            Choice::Exact => ReachBackend::Exact,
            Choice::Depth => ReachBackend::Depth,
            Choice::Gpu => match gpu {
                Some(gpu) => gpu.reach_backend(),
                None => return,
            },
            Choice::Other => collision.backend().clone(),
        };
        collision.reconfigure(backend, depth);
        *pending = None;
    } else if depth_changed {
        ui.label("(applied on release)");
    } else {
        *pending = None;
    }
}

fn ms(d: Duration) -> String {
    format!("{:.2} ms", d.as_secs_f64() * 1e3)
}

#[allow(clippy::too_many_arguments)]
fn reach_panel(
    mut commands: Commands,
    mut contexts: EguiContexts,
    mut settings: ResMut<ReachSettings>,
    mut collision: ResMut<ReachCollisionWorld>,
    gpu: Option<Res<GpuCollision>>,
    mut pending_depth: Local<Option<DepthSettings>>,
    mut debug: ResMut<ReachDebugSettings>,
    diagnostics: Res<DiagnosticsStore>,
    tally: Res<ReachTally>,
    characters: Query<(Entity, &ReachState, Option<&ReachGoal>)>,
) -> Result {
    let ctx = contexts.ctx_mut()?;
    egui::Window::new("Reach planner")
        .default_width(280.0)
        .default_pos((8.0, 8.0))
        .show(ctx, |ui| {
            let fps = diagnostics
                .get(&FrameTimeDiagnosticsPlugin::FPS)
                .and_then(|d| d.smoothed())
                .unwrap_or(0.0);
            ui.label(format!(
                "{fps:.0} fps, {} characters",
                characters.iter().len()
            ));
            ui.separator();

            backend_controls(ui, &mut collision, gpu.as_deref(), &mut pending_depth);
            ui.separator();

            let planner = &mut settings.planner;
            ui.add(egui::Slider::new(&mut planner.step_size, 0.01..=0.15).text("step size (m)"));
            let mut limit_ms = planner.time_limit.as_secs_f64() * 1e3;
            if ui
                .add(
                    egui::Slider::new(&mut limit_ms, 10.0..=5000.0)
                        .logarithmic(true)
                        .text("time limit (ms)"),
                )
                .changed()
            {
                planner.time_limit = Duration::from_secs_f64(limit_ms / 1e3);
            }
            egui::ComboBox::from_label("mode")
                .selected_text(format!("{:?}", planner.mode))
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut planner.mode, PlannerMode::Paper, "Paper");
                    ui.selectable_value(&mut planner.mode, PlannerMode::Improved, "Improved");
                });
            egui::ComboBox::from_label("neighbours")
                .selected_text(format!("{:?}", planner.neighbourhood))
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut planner.neighbourhood, Neighbourhood::Six, "6");
                    ui.selectable_value(&mut planner.neighbourhood, Neighbourhood::TwentySix, "26");
                });
            // The range holds the improved preset's weight (6): a slider clamps the value it
            // shows to its range, so a narrower one would change the planner by being drawn.
            ui.add(
                egui::Slider::new(&mut planner.heuristic_weight, 1.0..=20.0)
                    .logarithmic(true)
                    .text("heuristic weight"),
            );
            ui.add(
                egui::Slider::new(&mut planner.sight_penalty, 0.0..=1.0)
                    .text("sight penalty (cells)"),
            );
            ui.add(
                egui::Slider::new(&mut planner.safety_margin, 0.0..=0.05).text("safety margin (m)"),
            );
            ui.checkbox(&mut planner.motion_checks, "check motions between postures");
            ui.checkbox(&mut planner.smoothing, "smooth the path");
            ui.add(egui::Slider::new(&mut settings.speed, 0.2..=6.0).text("joint speed (rad/s)"));
            ui.separator();
            ui.checkbox(&mut debug.visited_cells, "draw visited cells");
            ui.checkbox(&mut debug.path, "draw path");
            ui.checkbox(&mut debug.frusta, "draw link view frusta");
            // A goal that is added anew starts a fresh search from the current posture, even
            // where it has not moved.
            if ui.button("Replan").clicked() {
                for (entity, _, goal) in &characters {
                    if let Some(goal) = goal {
                        commands
                            .entity(entity)
                            .remove::<ReachGoal>()
                            .insert(goal.clone());
                    }
                }
            }
            ui.separator();
            ui.label(format!(
                "reaches: {} completed, {} failed",
                tally.completed, tally.failed
            ));
            egui::Grid::new("stats").striped(true).show(ui, |ui| {
                ui.label("");
                ui.label("visited");
                ui.label("solution");
                ui.label("search");
                ui.label("total");
                ui.label("per step");
                ui.end_row();
                for (entity, state, _) in characters.iter().take(12) {
                    let stats = state.stats();
                    ui.label(format!("{entity}"))
                        .on_hover_text(format!("{:?}", state.phase()));
                    ui.label(stats.visited_nodes.to_string());
                    ui.label(stats.solution_nodes.to_string());
                    ui.label(stats.search_elapsed.map_or("-".to_string(), ms))
                        .on_hover_text("planning time until the path, before smoothing");
                    ui.label(ms(stats.elapsed));
                    ui.label(ms(stats.time_per_step()));
                    ui.end_row();
                }
            });
            for (entity, state, _) in characters.iter().take(12) {
                if let Some(f) = state.failure() {
                    ui.colored_label(egui::Color32::RED, format!("{entity}: {f}"));
                }
            }
        });
    Ok(())
}
