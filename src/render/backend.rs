//! The main-world half of the GPU depth backend: queues postures and scene changes for the
//! render world and hands out the verdicts the readback delivers.

use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex, MutexGuard};

use bevy::log::warn;

use super::Registry;
use crate::collision::{
    ArmCapsules, CheckId, CheckStats, CollisionBackend, CollisionScene, CollisionVerdict,
    DepthBackend, DepthSettings, KindFilter, ObstacleId, ObstacleShape,
};

/// What travels between a [`GpuDepthBackend`] and the render world, behind one lock that each
/// side takes briefly once per frame.
pub(crate) struct Channel {
    pub(crate) id: u64,
    pub(crate) settings: DepthSettings,
    pub(crate) queue: Mutex<ChannelQueue>,
}

impl Channel {
    pub(crate) fn lock(&self) -> MutexGuard<'_, ChannelQueue> {
        self.queue.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// Work for the render world and results for the main world.
#[derive(Default)]
pub(crate) struct ChannelQueue {
    /// Postures to render, in submission order.
    pub(crate) requests: Vec<(CheckId, ArmCapsules)>,
    /// The scene as it changed (a cheap clone: the geometry is shared), for the render
    /// world's culling, and whether only poses changed since the last one sent.
    pub(crate) scene: Option<(CollisionScene, SceneChange)>,
    /// Which obstacle kinds the checks consider.
    pub(crate) filter: KindFilter,
    /// Verdicts read back, not yet collected.
    pub(crate) verdicts: Vec<(CheckId, CollisionVerdict)>,
    /// Counters of the checks whose verdicts are in `verdicts`.
    pub(crate) stats: CheckStats,
}

/// What changed in a scene sent to the render world.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum SceneChange {
    /// The same obstacles and shapes as the last scene sent: only the poses are new, and the
    /// GPU rewrites one transform per obstacle.
    Poses,
    /// Obstacles were added or removed or a shape changed: the geometry is uploaded again.
    Geometry,
}

/// Identity of an obstacle's geometry: a pose change keeps it, anything else changes it.
#[derive(Clone, Copy, Debug, PartialEq)]
enum ShapeKey {
    Box([u32; 3]),
    Sphere(u32),
    Mesh(usize),
}

impl ShapeKey {
    fn of(shape: &ObstacleShape) -> Self {
        match shape {
            ObstacleShape::Box { half_extents } => {
                Self::Box(half_extents.to_array().map(f32::to_bits))
            }
            ObstacleShape::Sphere { radius } => Self::Sphere(radius.to_bits()),
            ObstacleShape::Mesh(mesh) => Self::Mesh(Arc::as_ptr(mesh) as usize),
        }
    }
}

/// How far (m) from its own origin an obstacle may reach and still be drawn on the GPU;
/// a scene holding one that reaches further is checked on the CPU.
///
/// The GPU's vertices and clipping are `f32`: an edge of an obstacle hundreds of kilometres
/// across crosses a view's near plane where `f32` interpolation puts it centimetres off (on
/// lavapipe, a slab 10⁶ m long under the forearm went unseen 1 cm deep; 10⁵ m was still seen
/// 0.3 mm deep). The CPU depth backend clips in `f64`, so a scene holding such an obstacle is
/// checked there, with the same verdicts' meaning; 10 km leaves a hundredfold margin.
pub const GPU_MAX_OBSTACLE_HALF_SIZE: f32 = 1e4;

/// The paper's depth-map check rendered on the GPU, batched across every posture in flight.
///
/// Asynchronous: [`CollisionBackend::submit`] only queues a posture; the render world renders
/// all queued postures in the next frame and the verdicts come back through
/// [`CollisionBackend::collect`] one or more frames later. Create it with
/// [`super::GpuCollision::gpu_backend`] (or `depth_backend`, which falls back to the CPU).
pub struct GpuDepthBackend {
    registry: Arc<Registry>,
    /// Set when it turned out that no GPU serves this backend: the CPU backend checks instead
    /// (and owns the scene).
    cpu: Option<DepthBackend>,
    scene: CollisionScene,
    settings: DepthSettings,
    filter: KindFilter,
    channel: Arc<Channel>,
    next_id: u64,
    outstanding: usize,
    sent_epoch: Option<u64>,
    sent_shapes: Vec<(ObstacleId, ShapeKey)>,
    stats: CheckStats,
    /// While the scene holds an obstacle reaching past [`GPU_MAX_OBSTACLE_HALF_SIZE`]: the CPU
    /// backend that checks instead, holding the scene as of `sized_epoch`.
    oversized: Option<DepthBackend>,
    /// The last epoch whose scene was looked at for oversized obstacles.
    sized_epoch: Option<u64>,
}

impl GpuDepthBackend {
    pub(crate) fn new(
        registry: &Arc<Registry>,
        scene: CollisionScene,
        settings: DepthSettings,
    ) -> Self {
        let channel = Arc::new(Channel {
            id: registry.next_backend.fetch_add(1, Ordering::Relaxed),
            settings,
            queue: Mutex::new(ChannelQueue::default()),
        });
        {
            let mut channels = registry.channels.lock().unwrap_or_else(|e| e.into_inner());
            channels.retain(|c| c.strong_count() > 0);
            channels.push(Arc::downgrade(&channel));
        }
        Self {
            registry: registry.clone(),
            cpu: None,
            scene,
            settings,
            filter: KindFilter::All,
            channel,
            next_id: 0,
            outstanding: 0,
            sent_epoch: None,
            sent_shapes: Vec::new(),
            stats: CheckStats::default(),
            oversized: None,
            sized_epoch: None,
        }
    }

    /// Whether the last check went to the CPU because an obstacle was too large for the GPU's
    /// `f32` clipping ([`GPU_MAX_OBSTACLE_HALF_SIZE`]); judged again when the scene changes.
    /// (With no GPU at all, [`GpuDepthBackend::is_cpu_fallback`] says so instead.)
    pub fn is_oversized_fallback(&self) -> bool {
        self.cpu.is_none() && self.oversized.is_some()
    }

    /// The CPU backend for a scene with an oversized obstacle, up to date with the scene.
    fn oversized_backend(&mut self) -> Option<&mut DepthBackend> {
        let epoch = self.scene.epoch();
        if self.sized_epoch != Some(epoch) {
            self.sized_epoch = Some(epoch);
            let filter = self.filter;
            let too_large = self.scene.entries().iter().find(|e| {
                e.passes(filter) && e.geometry.bvh.bounds().reach() > GPU_MAX_OBSTACLE_HALF_SIZE
            });
            match (too_large, &mut self.oversized) {
                (None, oversized) => *oversized = None,
                // The same CPU backend goes on with the changed scene (moves are cheap there).
                (Some(_), Some(cpu)) => *cpu.scene_mut() = self.scene.clone(),
                (Some(e), oversized) => {
                    warn!(
                        "bevy_reach: obstacle {:?} reaches {} km or more from its origin, beyond \
                         the GPU's f32 clipping; its backend checks on the CPU while it is in \
                         the scene",
                        e.obstacle.name,
                        GPU_MAX_OBSTACLE_HALF_SIZE / 1e3
                    );
                    let cpu = DepthBackend::new(self.scene.clone(), self.settings);
                    *oversized = Some(cpu.with_filter(filter));
                }
            }
        }
        self.oversized.as_mut()
    }

    /// Whether the checks run on the CPU because the app has no GPU.
    pub fn is_cpu_fallback(&self) -> bool {
        self.cpu.is_some()
    }

    /// Switches to the CPU backend if no GPU will serve this one.
    fn fall_back_if_unavailable(&mut self) {
        if self.cpu.is_none() && self.registry.known_unavailable() {
            let scene = std::mem::take(&mut self.scene);
            self.cpu = Some(DepthBackend::new(scene, self.settings).with_filter(self.filter));
        }
    }

    /// Builder: which obstacle kinds to check against, as [`DepthBackend::with_filter`]
    /// (the GPU draws only the admitted obstacles into each view).
    pub fn with_filter(mut self, filter: KindFilter) -> Self {
        self.filter = filter;
        self.channel.lock().filter = filter;
        self.sized_epoch = None;
        self.oversized = None;
        if let Some(cpu) = self.cpu.take() {
            self.cpu = Some(cpu.with_filter(filter));
        }
        self
    }

    /// Which obstacle kinds the checks consider.
    pub fn filter(&self) -> KindFilter {
        self.filter
    }

    /// The settings in use (the same meaning as the CPU depth backend's).
    pub fn settings(&self) -> &DepthSettings {
        &self.settings
    }

    /// Sends the scene to the render world if it changed since it was last sent: only the
    /// transforms when the obstacles and their shapes are the same, everything otherwise.
    fn sync_scene(&mut self, queue: &mut ChannelQueue) {
        let epoch = self.scene.epoch();
        if self.sent_epoch == Some(epoch) {
            return;
        }
        let shapes: Vec<(ObstacleId, ShapeKey)> = self
            .scene
            .iter()
            .map(|(id, o)| (id, ShapeKey::of(&o.shape)))
            .collect();
        // A pose-only change after a geometry change not yet taken still needs the geometry.
        let pending_geometry = matches!(queue.scene, Some((_, SceneChange::Geometry)));
        let change = if self.sent_epoch.is_some() && shapes == self.sent_shapes && !pending_geometry
        {
            SceneChange::Poses
        } else {
            self.sent_shapes = shapes;
            SceneChange::Geometry
        };
        queue.scene = Some((self.scene.clone(), change));
        self.sent_epoch = Some(epoch);
    }
}

impl CollisionBackend for GpuDepthBackend {
    fn name(&self) -> &str {
        "gpu"
    }

    fn submit(&mut self, capsules: &ArmCapsules) -> CheckId {
        self.fall_back_if_unavailable();
        let id = CheckId(self.next_id);
        self.next_id += 1;
        let on_cpu = if let Some(cpu) = &mut self.cpu {
            Some(cpu.check(capsules))
        } else if let Some(cpu) = self.oversized_backend() {
            let verdict = cpu.check(capsules);
            let s = cpu.stats();
            cpu.reset_stats();
            self.stats.add(&s);
            Some(verdict)
        } else {
            None
        };
        let channel = self.channel.clone();
        let mut queue = channel.lock();
        match on_cpu {
            // Keep this backend's ids: answer at once through `collect`.
            Some(verdict) => queue.verdicts.push((id, verdict)),
            None => {
                self.sync_scene(&mut queue);
                queue.requests.push((id, *capsules));
            }
        }
        self.outstanding += 1;
        id
    }

    fn collect(&mut self, verdicts: &mut Vec<(CheckId, CollisionVerdict)>) {
        if let Some(cpu) = &mut self.cpu {
            self.stats = cpu.stats();
        }
        let mut queue = self.channel.lock();
        self.outstanding -= queue.verdicts.len().min(self.outstanding);
        verdicts.append(&mut queue.verdicts);
        self.stats.add(&std::mem::take(&mut queue.stats));
    }

    fn in_flight(&self) -> usize {
        self.outstanding
    }

    fn scene(&self) -> &CollisionScene {
        match &self.cpu {
            Some(cpu) => cpu.scene(),
            None => &self.scene,
        }
    }

    fn scene_mut(&mut self) -> &mut CollisionScene {
        match &mut self.cpu {
            Some(cpu) => cpu.scene_mut(),
            None => &mut self.scene,
        }
    }

    /// Never: even on the CPU fallback, verdicts are handed out by `collect`.
    fn is_synchronous(&self) -> bool {
        false
    }

    fn stats(&self) -> CheckStats {
        self.stats
    }

    fn reset_stats(&mut self) {
        self.stats = CheckStats::default();
        if let Some(cpu) = &mut self.cpu {
            cpu.reset_stats();
        }
    }

    /// Exact geometry, as the CPU depth backend's (the views' own link culling trusts the
    /// same bounds).
    fn exact_geometry_filter(&self) -> Option<KindFilter> {
        Some(self.filter)
    }
}

impl std::fmt::Debug for GpuDepthBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuDepthBackend")
            .field("id", &self.channel.id)
            .field("settings", &self.settings)
            .field("in_flight", &self.outstanding)
            .finish_non_exhaustive()
    }
}
