//! The paper's hardware depth-buffer collision check (§3.2.3), done in Bevy's render world and
//! batched: [`GpuDepthBackend`] is a [`CollisionBackend`] whose checks are rendered as link
//! depth views on the GPU.
//!
//! Why batched: under Bevy every camera costs a full trip through view preparation, and the
//! measured cost on software Vulkan grows with the number of cameras, not pixels. So the backend
//! does not spawn cameras. Each frame it takes every posture submitted since the last frame and
//! renders all their link views (the CPU depth backend's views: one or two per link) into the
//! tiles of one atlas in a single render pass.
//!
//! Why culled first: a view costs what its draws and fragments cost, so each posture is first
//! culled on the CPU exactly as the CPU depth backend culls it (the same link lower bounds from
//! the obstacles' bounding spheres and oriented boxes, the same [`KindFilter`](crate::collision::KindFilter),
//! the same ten culling planes per view applied to each obstacle's box and BVH nodes). A link
//! proved clear gets no view, a posture with nothing left to draw is answered at once, and every
//! other view draws only the BVH clusters it kept: all of a batch's `(view, cluster range)`
//! draws go into one indirect multi-draw of the obstacle vertices (stored in BVH order), the
//! instance being the view (its clip position squeezed into its tile, clip distances cutting at
//! the tile's edges and the capsule's prism), or, without clip distances or indirect first
//! instances, one draw per range confined by viewport and scissor.
//!
//! The comparison with the link's interior depth map (uploaded once per link shape) runs on the
//! GPU, by default in the fragment shader of that same pass ([`CompareStage::Fragment`]: a
//! fragment nearer than the link's interior marks its view; an occlusion query counts the
//! fragments compared), or as a compute pass over the depth atlas ([`CompareStage::Compute`]).
//! Only one word per view is read back; the verdicts arrive one or two frames later through
//! [`CollisionBackend::collect`], with the CPU backend's clearance bounds on free verdicts.
//! Works with Bevy's pipelined rendering (the render app on its own thread; tested).
//!
//! The render world sees only the obstacles (the collision scene mirrored into GPU buffers,
//! the equivalent of a render layer of its own), updated when the scene's epoch changes: a move
//! rewrites one transform per obstacle, a new or removed obstacle rebuilds the vertex buffers.
//!
//! [`GpuCollisionPlugin`] sets this up only when the app has a render sub-app with a device
//! (so `MinimalPlugins` apps and tests without a GPU still work); otherwise
//! [`GpuCollision::depth_backend`] hands out the CPU [`DepthBackend`] and logs once that it did
//! (a backend made before the app was finished switches to the CPU at its first check).

mod backend;
mod gpu;
pub mod headless;
pub mod views;

pub use backend::{GPU_MAX_OBSTACLE_HALF_SIZE, GpuDepthBackend};

use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, Weak};

use bevy::prelude::*;
use bevy::render::renderer::{RenderAdapter, RenderDevice};
use bevy::render::{ExtractSchedule, Render, RenderApp, RenderSystems};

use crate::collision::{CollisionBackend, CollisionScene, DepthBackend, DepthSettings};
use crate::plugin::{BackendSharing, ReachBackend};

/// Renders collision checks of [`GpuDepthBackend`]s in the render world.
///
/// Add it after `RenderPlugin` (e.g. after `DefaultPlugins`). Without a render sub-app or GPU
/// device it only inserts a [`GpuCollision`] that reports itself unavailable, and every backend
/// it hands out checks on the CPU instead.
///
/// With the reach planner plugin, give the planner this plugin's backend:
/// `ReachPlannerPlugin::default().with_backend(gpu.reach_backend())` where `gpu` is the
/// `GpuCollisionPlugin` added to the same app.
#[derive(Clone, Debug, Default)]
pub struct GpuCollisionPlugin {
    /// The handle inserted as the [`GpuCollision`] resource; clone it to make backends before
    /// the app is finished.
    pub collision: GpuCollision,
    /// Where the depth comparison runs.
    pub compare: CompareStage,
}

/// Where the GPU compares the obstacles' depth with the link maps. Both give the same verdicts
/// (tested); they differ in cost.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CompareStage {
    /// In the fragment shader while drawing: every obstacle fragment is compared with the link
    /// map and marks its view; no depth test, no second pass, work proportional to the
    /// fragments drawn. Needs storage writes from fragment shaders (all native backends);
    /// adapters without them use [`CompareStage::Compute`].
    #[default]
    Fragment,
    /// A depth-only pass into the atlas, then a compute pass reading every pixel of every
    /// view: the paper's "render, then compare the depth maps" literally.
    Compute,
}

impl GpuCollisionPlugin {
    /// The reach planner's backend setting for GPU depth checks (CPU depth where no GPU).
    pub fn reach_backend(&self) -> ReachBackend {
        self.collision.reach_backend()
    }
}

impl Plugin for GpuCollisionPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(self.collision.clone());
    }

    fn finish(&self, app: &mut App) {
        let handle = app.world().resource::<GpuCollision>().clone();
        let compare = self.compare;
        let renderer = app.get_sub_app_mut(RenderApp).and_then(|render_app| {
            let world = render_app.world();
            let device = world.get_resource::<RenderDevice>()?;
            let adapter = world.get_resource::<RenderAdapter>()?;
            let renderer = gpu::DepthViewRenderer::new(device, adapter, compare)?;
            Some((renderer, render_app))
        });
        let Some((renderer, render_app)) = renderer else {
            handle.shared.state.store(UNAVAILABLE, Ordering::Release);
            return;
        };
        let single_draw = renderer.is_single_draw();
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
        handle
            .shared
            .single_draw
            .store(single_draw, Ordering::Release);
        handle.shared.state.store(AVAILABLE, Ordering::Release);
    }
}

/// The main world's door to the GPU depth views: creates backends that the render world
/// serves. Cloning shares the same registry.
#[derive(Resource, Clone, Default)]
pub struct GpuCollision {
    shared: Arc<Registry>,
}

impl std::fmt::Debug for GpuCollision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuCollision")
            .field("available", &self.is_available())
            .field("backends", &self.backend_count())
            .finish()
    }
}

/// [`Registry::state`] (0, the default, means the plugins are not finished yet): the render world serves backends.
const AVAILABLE: u8 = 1;
/// [`Registry::state`]: no render device; backends check on the CPU.
const UNAVAILABLE: u8 = 2;

#[derive(Default)]
pub(crate) struct Registry {
    state: AtomicU8,
    fallback_logged: AtomicBool,
    single_draw: AtomicBool,
    next_backend: AtomicU64,
    channels: Mutex<Vec<Weak<backend::Channel>>>,
}

impl Registry {
    /// Whether it is known that no GPU will serve the backends (logs so once).
    pub(crate) fn known_unavailable(&self) -> bool {
        let unavailable = self.state.load(Ordering::Acquire) == UNAVAILABLE;
        if unavailable && !self.fallback_logged.swap(true, Ordering::AcqRel) {
            warn!("bevy_reach: no GPU render device; collision checks use the CPU depth backend");
        }
        unavailable
    }
}

impl GpuCollision {
    /// Whether a GPU device renders checks (known once the app's plugins are finished).
    pub fn is_available(&self) -> bool {
        self.shared.state.load(Ordering::Acquire) == AVAILABLE
    }

    /// Whether all views of a batch are drawn as instances of the atlas pass, clipped to their
    /// tiles (the device has clip distances and the comparison runs in the fragment stage),
    /// rather than each view confined by its own viewport and scissor.
    pub fn is_single_draw(&self) -> bool {
        self.shared.single_draw.load(Ordering::Acquire)
    }

    /// A GPU backend checking against `scene`, or `None` where the app has no GPU.
    pub fn gpu_backend(
        &self,
        scene: CollisionScene,
        settings: DepthSettings,
    ) -> Option<GpuDepthBackend> {
        self.is_available()
            .then(|| GpuDepthBackend::new(&self.shared, scene, settings))
    }

    /// The GPU depth backend, else the CPU [`DepthBackend`] with the same settings (saying so
    /// once per app in the log). Before the app's plugins are finished it is not known yet
    /// whether there is a GPU; the backend made then decides at its first check.
    pub fn depth_backend(
        &self,
        scene: CollisionScene,
        settings: DepthSettings,
    ) -> Box<dyn CollisionBackend> {
        if self.shared.known_unavailable() {
            Box::new(DepthBackend::new(scene, settings))
        } else {
            Box::new(GpuDepthBackend::new(&self.shared, scene, settings))
        }
    }

    /// The reach planner's backend setting: one shared GPU backend per world, so every
    /// character's checks are batched into the same frame's pass.
    pub fn reach_backend(&self) -> ReachBackend {
        let handle = self.clone();
        ReachBackend::custom("gpu", BackendSharing::Shared, move |scene, settings| {
            handle.depth_backend(scene, *settings)
        })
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
