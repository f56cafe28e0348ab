//! The paper's hardware depth-buffer collision check (§3.2.3), done in Bevy's render world and
//! batched: [`GpuDepthBackend`] is a [`CollisionBackend`] whose checks are rendered as link
//! depth views on the GPU.
//!
//! Why batched: under Bevy every camera costs a full trip through view preparation, and the
//! measured cost on software Vulkan grows with the number of cameras, not pixels. So the backend
//! does not spawn cameras. Each frame it takes every posture submitted since the last frame,
//! renders all their link views (three per posture) into the tiles of one depth atlas in a
//! single render pass (one draw of the obstacle geometry per view, selected by instance index
//! and confined to its tile by viewport and scissor), compares each tile with the link's
//! interior depth map in one compute dispatch, and reads back only one counter per view. The
//! verdicts arrive one or a few frames later through [`CollisionBackend::collect`].
//!
//! The render world sees only the obstacles (the collision scene mirrored into GPU buffers,
//! the equivalent of a render layer of its own), updated when the scene's epoch changes: a move
//! rewrites one transform per obstacle, a new or removed obstacle rebuilds the vertex buffers.
//!
//! [`GpuCollisionPlugin`] sets this up only when the app has a render sub-app with a device
//! (so `MinimalPlugins` apps and tests without a GPU still work); otherwise
//! [`GpuCollision::depth_backend`] hands out the CPU [`DepthBackend`] and logs once that it did.

mod backend;
mod gpu;
pub mod headless;
pub mod views;

pub use backend::GpuDepthBackend;

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, Weak};

use bevy::prelude::*;
use bevy::render::renderer::RenderDevice;
use bevy::render::{ExtractSchedule, Render, RenderApp, RenderSystems};

#[cfg(test)]
use crate::collision::ArmLink;
use crate::collision::{CollisionBackend, CollisionScene, DepthBackend, DepthSettings};

/// Renders collision checks of [`GpuDepthBackend`]s in the render world.
///
/// Add it after `RenderPlugin` (e.g. after `DefaultPlugins`). Without a render sub-app or GPU
/// device it only inserts a [`GpuCollision`] that reports itself unavailable.
#[derive(Clone, Debug, Default)]
pub struct GpuCollisionPlugin;

impl Plugin for GpuCollisionPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<GpuCollision>();
    }

    fn finish(&self, app: &mut App) {
        let handle = app.world().resource::<GpuCollision>().clone();
        let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
            return;
        };
        let Some(device) = render_app.world().get_resource::<RenderDevice>().cloned() else {
            return;
        };
        let Some(renderer) = gpu::DepthViewRenderer::new(&device) else {
            return;
        };
        handle.shared.available.store(true, Ordering::Release);
        render_app
            .insert_resource(gpu::GpuCollisionRegistry(handle.shared.clone()))
            .insert_resource(renderer)
            .add_systems(ExtractSchedule, gpu::extract_depth_requests)
            .add_systems(
                Render,
                (
                    gpu::render_depth_views.in_set(RenderSystems::Render),
                    gpu::read_back_depth_verdicts.in_set(RenderSystems::PostCleanup),
                ),
            );
    }
}

/// The main world's door to the GPU depth views: creates backends that the render world
/// serves. Cloning shares the same registry.
#[derive(Resource, Clone, Default)]
pub struct GpuCollision {
    shared: Arc<Registry>,
}

#[derive(Default)]
pub(crate) struct Registry {
    available: AtomicBool,
    fallback_logged: AtomicBool,
    next_backend: AtomicU64,
    channels: Mutex<Vec<Weak<backend::Channel>>>,
}

impl GpuCollision {
    /// Whether a GPU device is there to render checks (known once the app's plugins are
    /// finished).
    pub fn is_available(&self) -> bool {
        self.shared.available.load(Ordering::Acquire)
    }

    /// A GPU backend checking against `scene`, or `None` without a GPU.
    pub fn gpu_backend(
        &self,
        scene: CollisionScene,
        settings: DepthSettings,
    ) -> Option<GpuDepthBackend> {
        self.is_available()
            .then(|| GpuDepthBackend::new(&self.shared, scene, settings))
    }

    /// The GPU depth backend when there is a GPU, else the CPU [`DepthBackend`] with the same
    /// settings (saying so once per app in the log).
    pub fn depth_backend(
        &self,
        scene: CollisionScene,
        settings: DepthSettings,
    ) -> Box<dyn CollisionBackend> {
        if self.is_available() {
            Box::new(GpuDepthBackend::new(&self.shared, scene, settings))
        } else {
            if !self.shared.fallback_logged.swap(true, Ordering::AcqRel) {
                warn!(
                    "bevy_reach: no GPU render device; collision checks use the CPU depth backend"
                );
            }
            Box::new(DepthBackend::new(scene, settings))
        }
    }

    /// Live GPU backends served by the render world.
    pub fn backend_count(&self) -> usize {
        let channels = self
            .shared
            .channels
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        channels.iter().filter(|c| c.strong_count() > 0).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::collision::{ArmCapsules, CheckId, CollisionVerdict, LinkSegment, box_mesh};
    use bevy::math::{Mat4, Vec3};
    use views::SceneMirror;

    /// The smallest end-to-end path: postures submitted in the main world, rendered and
    /// compared in the render world, verdicts back some frames later. The obstacle geometry is
    /// handed to the render world directly (independent of the collision scene's storage).
    #[test]
    fn gpu_batch_finds_the_posture_whose_link_passes_through_a_box() {
        let mut app = App::new();
        app.add_plugins((headless::headless_render_plugins(), GpuCollisionPlugin));
        headless::finish_plugins(&mut app);
        let gpu = app.world().resource::<GpuCollision>().clone();
        assert!(
            gpu.is_available(),
            "no GPU adapter (install mesa-vulkan-drivers)"
        );
        let settings = DepthSettings::default();
        let mut backend = gpu
            .gpu_backend(CollisionScene::new(), settings)
            .expect("available");
        let mut mirror = SceneMirror::default();
        let cube = box_mesh(Vec3::splat(0.05));
        mirror.push(
            cube.vertices(),
            cube.triangles(),
            Mat4::from_translation(Vec3::new(0.0, 0.0, -0.5)),
        );
        backend.channel_for_tests().lock().geometry = Some(mirror);
        backend.mark_scene_sent_for_tests();
        let capsules = |x: f32| ArmCapsules {
            links: [
                LinkSegment {
                    start: Vec3::new(x, 0.3, -0.5),
                    end: Vec3::new(x, 0.0, -0.5),
                },
                LinkSegment {
                    start: Vec3::new(x, 0.0, -0.5),
                    end: Vec3::new(x, -0.25, -0.5),
                },
                LinkSegment {
                    start: Vec3::new(x, -0.25, -0.5),
                    end: Vec3::new(x, -0.4, -0.5),
                },
            ],
            radius: 0.04,
        };
        let through = backend.submit(&capsules(0.0));
        let beside = backend.submit(&capsules(0.3));
        let touching = backend.submit(&capsules(0.085));
        let mut verdicts: Vec<(CheckId, CollisionVerdict)> = Vec::new();
        let mut frames = 0;
        while backend.in_flight() > 0 && frames < 50 {
            app.update();
            backend.collect(&mut verdicts);
            frames += 1;
        }
        assert_eq!(verdicts.len(), 3, "verdicts after {frames} frames");
        let find = |id| verdicts.iter().find(|(i, _)| *i == id).unwrap().1;
        assert!(find(through).colliding);
        assert_eq!(find(through).link, Some(ArmLink::UpperArm));
        assert!(!find(beside).colliding);
        assert!(
            find(touching).colliding,
            "box edge 0.05 from x=0.085 link of radius 0.04"
        );
        let stats = backend.stats();
        assert_eq!(stats.checks, 3);
        assert_eq!(stats.links, 9 * settings.views_per_link() as u64);
    }
}
