//! Opt-in debug drawing with gizmos: visited cells, the path, the goal, the link cameras'
//! view frusta of the depth backends, and which links collide.

use bevy::gizmos::{AppGizmoBuilder, GizmoPlugin};
use bevy::prelude::*;

use crate::collision::{ArmCapsules, ArmLink, DepthSettings};

use super::components::ReachState;
use super::systems::ArmPlanner;
use super::{ReachCollisionWorld, ReachPlannerSystems};

/// Gizmo group of the reach debug drawing (turn it off or restyle it through
/// [`GizmoConfigStore`]).
#[derive(Default, Reflect, GizmoConfigGroup)]
pub struct ReachGizmos;

/// What [`ReachDebugPlugin`] draws.
#[derive(Resource, Clone, Debug, Reflect)]
#[reflect(Resource)]
pub struct ReachDebugSettings {
    /// Workspace cells the search visited, as small cubes.
    pub visited_cells: bool,
    /// The wrist path of the executed plan.
    pub path: bool,
    /// The goal and its tolerance.
    pub goal: bool,
    /// The depth cameras' view frusta, one per link (proximal joint looking at the distal).
    pub frusta: bool,
    /// The arm's links, red where the last executed step was blocked.
    pub links: bool,
    /// Shapes drawn in the last frame (for tests and overlays).
    pub drawn_last_frame: usize,
}

impl Default for ReachDebugSettings {
    fn default() -> Self {
        Self {
            visited_cells: true,
            path: true,
            goal: true,
            frusta: false,
            links: true,
            drawn_last_frame: 0,
        }
    }
}

/// Draws the planners' state with gizmos. Needs Bevy's `GizmoPlugin` (part of
/// `DefaultPlugins`); without it the plugin warns and draws nothing.
#[derive(Clone, Debug, Default)]
pub struct ReachDebugPlugin {
    /// Initial settings.
    pub settings: ReachDebugSettings,
}

impl Plugin for ReachDebugPlugin {
    fn build(&self, app: &mut App) {
        app.register_type::<ReachDebugSettings>()
            .insert_resource(self.settings.clone());
    }

    fn finish(&self, app: &mut App) {
        if !app.is_plugin_added::<GizmoPlugin>() {
            warn!("ReachDebugPlugin needs GizmoPlugin (DefaultPlugins has it); drawing nothing");
            return;
        }
        app.init_gizmo_group::<ReachGizmos>().add_systems(
            PostUpdate,
            draw_reach_debug.after(ReachPlannerSystems::WriteJoints),
        );
    }
}

const VISITED: Color = Color::srgba(0.4, 0.6, 1.0, 0.35);
const PATH: Color = Color::srgb(1.0, 0.85, 0.1);
const GOAL: Color = Color::srgb(1.0, 0.5, 0.0);
const FREE: Color = Color::srgb(0.2, 0.9, 0.3);
const BLOCKED: Color = Color::srgb(1.0, 0.1, 0.1);
const FRUSTUM: Color = Color::srgba(0.8, 0.8, 0.8, 0.6);

fn draw_reach_debug(
    mut gizmos: Gizmos<ReachGizmos>,
    mut settings: ResMut<ReachDebugSettings>,
    collision: Res<ReachCollisionWorld>,
    characters: Query<(&ArmPlanner, &ReachState)>,
) {
    let mut drawn = 0;
    let depth = collision.depth_settings();
    for (planner, state) in &characters {
        let (Some(model), Some(search)) = (planner.model(), planner.planner()) else {
            continue;
        };
        if settings.visited_cells {
            let size = search.config().step_size as f32;
            for cell in search.visited_cells() {
                gizmos.cube(
                    Transform::from_translation(cell.as_vec3()).with_scale(Vec3::splat(size * 0.9)),
                    VISITED,
                );
                drawn += 1;
            }
        }
        // The path being executed, or while searching the proven partial path the arm
        // already follows.
        let path = if state.path().len() > 1 {
            state.path().to_vec()
        } else if settings.path {
            search.partial_path()
        } else {
            Vec::new()
        };
        if settings.path && path.len() > 1 {
            let samples = crate::planner::Plan { waypoints: path }.sample(0.05);
            gizmos.linestrip(
                samples.iter().map(|q| model.wrist_position(q).as_vec3()),
                PATH,
            );
            drawn += 1;
        }
        if settings.goal
            && let Some(target) = state.target()
        {
            let tolerance = search.config().step_size.max(0.01) as f32 * 0.5;
            gizmos.sphere(Isometry3d::from_translation(target), tolerance, GOAL);
            drawn += 1;
        }
        let pose = model.forward(&planner.posture());
        let capsules = ArmCapsules::from_pose(&pose, model.link_radius);
        if settings.links {
            for link in ArmLink::ALL {
                let segment = capsules.link(link);
                let color = if planner.colliding_link() == Some(link) {
                    BLOCKED
                } else {
                    FREE
                };
                gizmos.line(segment.start, segment.end, color);
                gizmos.sphere(
                    Isometry3d::from_translation(segment.end),
                    capsules.radius,
                    color,
                );
                drawn += 2;
            }
        }
        if settings.frusta {
            for link in ArmLink::ALL {
                let segment = capsules.link(link);
                draw_frustum(
                    &mut gizmos,
                    segment.start,
                    segment.end,
                    capsules.radius,
                    &depth,
                );
                drawn += 1;
            }
        }
    }
    settings.drawn_last_frame = drawn;
}

/// The square frustum of a link camera at `start` looking at `end`, as the depth backends set
/// it up: camera moved back by the set-back, far plane at the distal joint.
fn draw_frustum(
    gizmos: &mut Gizmos<ReachGizmos>,
    start: Vec3,
    end: Vec3,
    radius: f32,
    depth: &DepthSettings,
) {
    let Some(axis) = (end - start).try_normalize() else {
        return;
    };
    let eye = start - axis * depth.effective_setback(radius);
    let far = (end - eye).length();
    let fov = depth.effective_fov((end - start).length(), radius);
    let half = (fov * 0.5).tan() * far;
    let helper = if axis.y.abs() < 0.9 { Vec3::Y } else { Vec3::X };
    let right = axis.cross(helper).normalize() * half;
    let up = right.cross(axis).normalize() * half;
    let centre = eye + axis * far;
    let corners = [
        centre + right + up,
        centre - right + up,
        centre - right - up,
        centre + right - up,
    ];
    for c in corners {
        gizmos.line(eye, c, FRUSTUM);
    }
    gizmos.linestrip(corners.iter().copied().chain([corners[0]]), FRUSTUM);
}
