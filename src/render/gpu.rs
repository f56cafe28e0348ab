//! The render-world half: per-view culling, the batched depth pass, the compare dispatch and
//! the verdict readback, as systems of the render app.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::{Arc, Weak};

use bevy::math::Mat4;
use bevy::prelude::*;
use bevy::render::render_resource::{
    BindGroupEntries, BindGroupLayout, BindGroupLayoutEntry, BindingResource, BindingType, Buffer,
    BufferBinding, BufferBindingType, BufferDescriptor, BufferInitDescriptor, BufferUsages,
    CommandEncoderDescriptor, CompareFunction, ComputePassDescriptor, ComputePipeline,
    DepthStencilState, DownlevelFlags, Extent3d, LoadOp, MapMode, MultisampleState, Operations,
    PipelineCompilationOptions, PipelineLayout, PipelineLayoutDescriptor, PollType, PrimitiveState,
    RawComputePipelineDescriptor, RawFragmentState, RawRenderPipelineDescriptor,
    RawVertexBufferLayout, RawVertexState, RenderPassDepthStencilAttachment, RenderPassDescriptor,
    RenderPipeline, ShaderModule, ShaderModuleDescriptor, ShaderSource, ShaderStages, StoreOp,
    Texture, TextureDescriptor, TextureDimension, TextureFormat, TextureSampleType, TextureUsages,
    TextureView, TextureViewDescriptor, TextureViewDimension, VertexAttribute, VertexFormat,
    VertexStepMode, WgpuFeatures,
};
use bevy::render::renderer::{RenderAdapter, RenderDevice, RenderQueue};

use super::backend::{Channel, SceneChange};
use super::views::{CulledPosture, SceneMirror};
use super::{CompareStage, Registry};
use crate::collision::{
    ArmCapsules, ArmLink, CheckId, CheckStats, CollisionScene, CollisionVerdict, DepthSettings,
    KindFilter, LinkDepthMap,
};

/// Most link views rendered per backend per frame; the rest wait for the next frame.
pub const MAX_VIEWS_PER_FRAME: usize = 1024;

/// The render world's handle on the main world's backends.
#[derive(Resource, Clone)]
pub(crate) struct GpuCollisionRegistry(pub(crate) Arc<Registry>);

/// Pipelines, atlases and the per-backend GPU state.
#[derive(Resource)]
pub(crate) struct DepthViewRenderer {
    draw_layout: BindGroupLayout,
    compare_layout: BindGroupLayout,
    draw_pipeline: RenderPipeline,
    compare_pipeline: ComputePipeline,
    fragment_layout: BindGroupLayout,
    fragment_pipeline: RenderPipeline,
    /// Views as instances clipped to their tiles by clip distances (so a whole batch can be
    /// one multi-draw); `None` without clip distances, where each view's draws get its
    /// viewport and scissor.
    instanced_pipeline: Option<RenderPipeline>,
    /// Whether a batch's draws (each a `(view, cluster range)`) go into one indirect
    /// multi-draw, which needs indirect draws with a first instance.
    multi_draw: bool,
    stage: CompareStage,
    max_dimension: u32,
    atlases: HashMap<(u32, u32, u32), Atlas>,
    backends: HashMap<u64, BackendGpu>,
}

struct Atlas {
    _texture: Texture,
    view: TextureView,
}

/// One backend's scene, obstacles on the GPU, link maps, queued postures and batches awaiting
/// readback.
struct BackendGpu {
    channel: Weak<Channel>,
    settings: DepthSettings,
    filter: KindFilter,
    /// The scene the culling reads (bounds, BVHs, kinds), as last sent.
    scene: CollisionScene,
    geometry: Option<Geometry>,
    link_maps: LinkMaps,
    pending: Vec<(CheckId, ArmCapsules)>,
    in_flight: Vec<Batch>,
    /// The per-frame buffers, kept between frames: a batch's fixed cost is most of a small
    /// batch's time on a software rasteriser.
    buffers: FrameBuffers,
}

/// Buffers every batch needs, reused from frame to frame (rewritten with queue writes).
#[derive(Default)]
struct FrameBuffers {
    views: Reused,
    hits: Reused,
    indirect: Reused,
    params: Reused,
    resolve: Reused,
    query: Option<wgpu::QuerySet>,
    /// Readback buffers back from their batches, free to map again.
    staging: Vec<Buffer>,
}

/// One buffer reused across frames, replaced by one twice as large when too small.
#[derive(Default)]
struct Reused(Option<Buffer>);

impl Reused {
    fn fit(
        &mut self,
        device: &RenderDevice,
        label: &'static str,
        usage: BufferUsages,
        size: u64,
    ) -> Buffer {
        match &self.0 {
            Some(buffer) if buffer.size() >= size => buffer.clone(),
            _ => {
                let buffer = device.create_buffer(&BufferDescriptor {
                    label: Some(label),
                    size: size.next_power_of_two().max(256),
                    usage: usage | BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                self.0 = Some(buffer.clone());
                buffer
            }
        }
    }
}

impl FrameBuffers {
    /// A free readback buffer of at least `size` bytes.
    fn staging(&mut self, device: &RenderDevice, size: u64) -> Buffer {
        match self.staging.iter().position(|b| b.size() >= size) {
            Some(i) => self.staging.swap_remove(i),
            None => device.create_buffer(&BufferDescriptor {
                label: Some("bevy_reach view hits readback"),
                size: size.next_power_of_two().max(256),
                usage: BufferUsages::MAP_READ | BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
        }
    }

    /// Takes a readback buffer back (keeping a few).
    fn give_back(&mut self, staging: Buffer) {
        if self.staging.len() < 4 {
            self.staging.push(staging);
        }
    }
}

struct Geometry {
    vertices: Buffer,
    transforms: Buffer,
    /// [`SceneMirror::first_vertex`].
    first_vertex: Vec<u32>,
}

/// Link interior maps keyed as the CPU backend keys them (length in 0.1 mm steps, the
/// radius's bits; the map is made for the quantised length), concatenated in one storage
/// buffer; uploaded again only when a new link shape appears.
#[derive(Default)]
struct LinkMaps {
    keys: Vec<(u32, u32)>,
    data: Vec<f32>,
    buffer: Option<Buffer>,
}

impl LinkMaps {
    const MAX_KEYS: usize = 64;

    /// Forgets every map when too many link shapes piled up (radii changing at run time);
    /// called between batches so that no offset of a batch goes stale.
    fn trim(&mut self) {
        if self.keys.len() >= Self::MAX_KEYS {
            self.keys.clear();
            self.data.clear();
            self.buffer = None;
        }
    }

    /// The offset (in pixels) of the map of a link of `length` and `radius`, computing it the
    /// first time.
    fn offset(&mut self, length: f32, radius: f32, settings: &DepthSettings) -> u32 {
        let key = ((length * 1e4).round() as u32, radius.to_bits());
        let pixels = (settings.resolution * settings.resolution) as usize;
        if let Some(i) = self.keys.iter().position(|k| *k == key) {
            return (i * pixels) as u32;
        }
        self.keys.push(key);
        self.data.extend_from_slice(
            LinkDepthMap::new(
                key.0 as f32 * 1e-4,
                radius,
                settings.resolution,
                settings.effective_fov(key.0 as f32 * 1e-4, radius),
                settings.effective_setback(radius),
            )
            .depths(),
        );
        self.buffer = None;
        ((self.keys.len() - 1) * pixels) as u32
    }
}

/// The postures of one backend rendered in one frame, awaiting their readback.
struct Batch {
    checks: Vec<CheckId>,
    /// Per check, the clearance lower bound of each link (0 where its views had to be drawn),
    /// reported with a free verdict as the CPU backend does.
    link_clearance: Vec<[f32; 3]>,
    /// `(posture index in checks, link index)` of each drawn view, in view order.
    views: Vec<(u32, u8)>,
    staging: Buffer,
    /// Where the fragment count of the occlusion query lies in `staging`, if there is one.
    samples_at: Option<usize>,
    /// 0: waiting, 1: mapped, 2: failed.
    state: Arc<AtomicU8>,
    /// Counters of the checks, except the pixels compared of a fragment-stage batch (which
    /// the readback delivers).
    stats: CheckStats,
}

const DRAW_SHADER: &str = include_str!("draw_views.wgsl");
const COMPARE_SHADER: &str = include_str!("compare_views.wgsl");
const FRAGMENT_SHADER: &str = include_str!("draw_compare_views.wgsl");
/// Bytes of one view record (`View` in the shaders).
const VIEW_BYTES: usize = 112;
const INSTANCED_SHADER: &str = include_str!("draw_instanced.wgsl");

fn storage_entry(binding: u32, stages: ShaderStages, read_only: bool) -> BindGroupLayoutEntry {
    BindGroupLayoutEntry {
        binding,
        visibility: stages,
        ty: BindingType::Buffer {
            ty: BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn whole(buffer: &Buffer) -> BindingResource<'_> {
    BindingResource::Buffer(BufferBinding {
        buffer,
        offset: 0,
        size: None,
    })
}

/// How one depth-view pipeline differs from the others; [`depth_view_pipeline`] builds it.
struct DepthViewPipeline<'a> {
    label: &'static str,
    layout: &'a PipelineLayout,
    module: &'a ShaderModule,
    vertex_entry: &'static str,
    /// The depth test (`None`: every fragment passes and nothing is written).
    depth_test: Option<CompareFunction>,
    /// The fragment entry point of `module` that compares, if the pass compares while drawing.
    fragment_entry: Option<&'static str>,
}

/// Every depth-view pipeline: the obstacle vertices (local position, obstacle slot), no
/// culling by winding (a camera inside an obstacle must still see its far faces), a
/// `Depth32Float` attachment and no colour targets; they differ only in shaders and depth test.
fn depth_view_pipeline(device: &RenderDevice, p: DepthViewPipeline) -> RenderPipeline {
    let attributes = [
        VertexAttribute {
            format: VertexFormat::Float32x3,
            offset: 0,
            shader_location: 0,
        },
        VertexAttribute {
            format: VertexFormat::Uint32,
            offset: 12,
            shader_location: 1,
        },
    ];
    device.create_render_pipeline(&RawRenderPipelineDescriptor {
        label: Some(p.label),
        layout: Some(p.layout),
        vertex: RawVertexState {
            module: p.module,
            entry_point: Some(p.vertex_entry),
            compilation_options: PipelineCompilationOptions::default(),
            buffers: &[RawVertexBufferLayout {
                array_stride: 16,
                step_mode: VertexStepMode::Vertex,
                attributes: &attributes,
            }],
        },
        primitive: PrimitiveState::default(),
        depth_stencil: Some(DepthStencilState {
            format: TextureFormat::Depth32Float,
            depth_write_enabled: Some(p.depth_test.is_some()),
            depth_compare: Some(p.depth_test.unwrap_or(CompareFunction::Always)),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: MultisampleState::default(),
        fragment: p.fragment_entry.map(|entry| RawFragmentState {
            module: p.module,
            entry_point: Some(entry),
            compilation_options: PipelineCompilationOptions::default(),
            targets: &[],
        }),
        multiview_mask: None,
        cache: None,
    })
}

impl DepthViewRenderer {
    /// Pipelines for `device`, or `None` when the device cannot run them (no storage buffers
    /// in vertex shaders, e.g. WebGL2).
    pub(crate) fn new(
        device: &RenderDevice,
        adapter: &RenderAdapter,
        stage: CompareStage,
    ) -> Option<Self> {
        let limits = device.limits();
        let downlevel = adapter.get_downlevel_capabilities().flags;
        let stage = if downlevel.contains(DownlevelFlags::FRAGMENT_WRITABLE_STORAGE) {
            stage
        } else {
            CompareStage::Compute
        };
        if limits.max_storage_buffers_per_shader_stage < 3 {
            return None;
        }
        let draw_layout = device.create_bind_group_layout(
            "bevy_reach depth views: draw",
            &[
                storage_entry(0, ShaderStages::VERTEX, true),
                storage_entry(1, ShaderStages::VERTEX, true),
            ],
        );
        let compare_layout = device.create_bind_group_layout(
            "bevy_reach depth views: compare",
            &[
                storage_entry(0, ShaderStages::COMPUTE, true),
                BindGroupLayoutEntry {
                    binding: 1,
                    visibility: ShaderStages::COMPUTE,
                    ty: BindingType::Texture {
                        sample_type: TextureSampleType::Depth,
                        view_dimension: TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                storage_entry(2, ShaderStages::COMPUTE, true),
                storage_entry(3, ShaderStages::COMPUTE, false),
                BindGroupLayoutEntry {
                    binding: 4,
                    visibility: ShaderStages::COMPUTE,
                    ty: BindingType::Buffer {
                        ty: BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
            ],
        );
        let fragment_layout = device.create_bind_group_layout(
            "bevy_reach depth views: draw and compare",
            &[
                storage_entry(0, ShaderStages::VERTEX_FRAGMENT, true),
                storage_entry(1, ShaderStages::VERTEX, true),
                storage_entry(2, ShaderStages::FRAGMENT, true),
                storage_entry(3, ShaderStages::FRAGMENT, false),
            ],
        );
        let wgpu = device.wgpu_device();
        let module = |label: &str, source: String| {
            wgpu.create_shader_module(ShaderModuleDescriptor {
                label: Some(label),
                source: ShaderSource::Wgsl(source.into()),
            })
        };
        let pipeline_layout = |label: &str, layout: &BindGroupLayout| {
            device.create_pipeline_layout(&PipelineLayoutDescriptor {
                label: Some(label),
                bind_group_layouts: &[Some(layout)],
                immediate_size: 0,
            })
        };
        let draw_module = module("bevy_reach draw_views.wgsl", DRAW_SHADER.into());
        let compare_module = module("bevy_reach compare_views.wgsl", COMPARE_SHADER.into());
        let fragment_module = module("bevy_reach draw_compare_views.wgsl", FRAGMENT_SHADER.into());
        let draw_pipeline_layout = pipeline_layout("bevy_reach depth views: draw", &draw_layout);
        let compare_pipeline_layout =
            pipeline_layout("bevy_reach depth views: compare", &compare_layout);
        let fragment_pipeline_layout =
            pipeline_layout("bevy_reach depth views: draw and compare", &fragment_layout);
        // The depth map the compute pass reads: the nearest obstacle per pixel.
        let draw_pipeline = depth_view_pipeline(
            device,
            DepthViewPipeline {
                label: "bevy_reach depth views: draw",
                layout: &draw_pipeline_layout,
                module: &draw_module,
                vertex_entry: "draw",
                depth_test: Some(CompareFunction::Less),
                fragment_entry: None,
            },
        );
        // Every fragment is compared; the attachment only sizes the framebuffer.
        let fragment_pipeline = depth_view_pipeline(
            device,
            DepthViewPipeline {
                label: "bevy_reach depth views: draw and compare",
                layout: &fragment_pipeline_layout,
                module: &fragment_module,
                vertex_entry: "draw",
                depth_test: None,
                fragment_entry: Some("compare"),
            },
        );
        let compare_pipeline = device.create_compute_pipeline(&RawComputePipelineDescriptor {
            label: Some("bevy_reach depth views: compare"),
            layout: Some(&compare_pipeline_layout),
            module: &compare_module,
            entry_point: Some("compare"),
            compilation_options: PipelineCompilationOptions::default(),
            cache: None,
        });
        // With early depth tests forced, a fragment hidden behind an obstacle fragment already
        // drawn at its pixel is never shaded (the nearest one always is, and "the nearest
        // obstacle is nearer than the link's interior" is the whole test), cutting overdraw.
        let features = device.features();
        let early_depth = features.contains(WgpuFeatures::SHADER_EARLY_DEPTH_TEST);
        let instanced_pipeline = features.contains(WgpuFeatures::CLIP_DISTANCES).then(|| {
            let mut fragment_source = FRAGMENT_SHADER.to_string();
            if early_depth {
                fragment_source = fragment_source.replace(
                    "@fragment\nfn compare",
                    "@fragment @early_depth_test(force)\nfn compare",
                );
            }
            let instanced_module = module(
                "bevy_reach draw_instanced.wgsl",
                format!("enable clip_distances;\n{fragment_source}\n{INSTANCED_SHADER}"),
            );
            depth_view_pipeline(
                device,
                DepthViewPipeline {
                    label: "bevy_reach depth views: instanced, clipped to tiles",
                    layout: &fragment_pipeline_layout,
                    module: &instanced_module,
                    vertex_entry: "draw_instanced",
                    depth_test: early_depth.then_some(CompareFunction::Less),
                    fragment_entry: Some("compare"),
                },
            )
        });
        let multi_draw = downlevel.contains(DownlevelFlags::INDIRECT_EXECUTION)
            && features.contains(WgpuFeatures::INDIRECT_FIRST_INSTANCE);
        Some(Self {
            draw_layout,
            compare_layout,
            draw_pipeline,
            compare_pipeline,
            fragment_layout,
            fragment_pipeline,
            instanced_pipeline,
            multi_draw,
            stage,
            max_dimension: limits.max_texture_dimension_2d,
            atlases: HashMap::new(),
            backends: HashMap::new(),
        })
    }

    /// Whether batches are drawn with one instanced draw.
    pub(crate) fn is_single_draw(&self) -> bool {
        self.instanced_pipeline.is_some() && self.stage == CompareStage::Fragment
    }

    fn atlas(&mut self, device: &RenderDevice, cols: u32, rows: u32, res: u32) -> TextureView {
        self.atlases
            .entry((cols, rows, res))
            .or_insert_with(|| {
                let texture = device.create_texture(&TextureDescriptor {
                    label: Some("bevy_reach depth atlas"),
                    size: Extent3d {
                        width: cols * res,
                        height: rows * res,
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: TextureDimension::D2,
                    format: TextureFormat::Depth32Float,
                    usage: TextureUsages::RENDER_ATTACHMENT | TextureUsages::TEXTURE_BINDING,
                    view_formats: &[],
                });
                let view = texture.create_view(&TextureViewDescriptor::default());
                Atlas {
                    _texture: texture,
                    view,
                }
            })
            .view
            .clone()
    }
}

/// Takes every backend's new postures and scene changes into the render world (extract).
pub(crate) fn extract_depth_requests(
    registry: Res<GpuCollisionRegistry>,
    mut renderer: ResMut<DepthViewRenderer>,
    device: Res<RenderDevice>,
    render_queue: Res<RenderQueue>,
) {
    let channels: Vec<Arc<Channel>> = {
        let mut list = registry
            .0
            .channels
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        list.retain(|c| c.strong_count() > 0);
        list.iter().filter_map(Weak::upgrade).collect()
    };
    renderer
        .backends
        .retain(|_, b| b.channel.strong_count() > 0);
    for channel in channels {
        let backend = renderer
            .backends
            .entry(channel.id)
            .or_insert_with(|| BackendGpu {
                channel: Arc::downgrade(&channel),
                settings: channel.settings,
                filter: KindFilter::All,
                scene: CollisionScene::new(),
                geometry: None,
                link_maps: LinkMaps::default(),
                pending: Vec::new(),
                in_flight: Vec::new(),
                buffers: FrameBuffers::default(),
            });
        let mut queue = channel.lock();
        if let Some((scene, change)) = queue.scene.take() {
            match (change, &backend.geometry) {
                (SceneChange::Poses, Some(geometry)) => {
                    let transforms = SceneMirror::transforms_of(&scene);
                    // Poses alone come only for the same obstacles (checked for safety).
                    if geometry.first_vertex.len() == transforms.len() {
                        render_queue.write_buffer(
                            &geometry.transforms,
                            0,
                            &transforms_bytes(&transforms),
                        );
                    } else {
                        backend.geometry =
                            upload_geometry(&device, &SceneMirror::from_scene(&scene));
                    }
                }
                _ => backend.geometry = upload_geometry(&device, &SceneMirror::from_scene(&scene)),
            }
            backend.scene = scene;
        }
        backend.filter = queue.filter;
        backend.pending.append(&mut queue.requests);
    }
}

fn mat4_bytes(out: &mut Vec<u8>, m: &Mat4) {
    for v in m.to_cols_array() {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

fn transforms_bytes(transforms: &[Mat4]) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(64 * transforms.len().max(1));
    for m in transforms {
        mat4_bytes(&mut bytes, m);
    }
    if transforms.is_empty() {
        mat4_bytes(&mut bytes, &Mat4::IDENTITY);
    }
    bytes
}

fn upload_geometry(device: &RenderDevice, mirror: &SceneMirror) -> Option<Geometry> {
    if mirror.positions.is_empty() {
        return None;
    }
    let mut vertices = Vec::with_capacity(16 * mirror.positions.len());
    for (p, slot) in mirror.positions.iter().zip(&mirror.slots) {
        for v in p.to_array() {
            vertices.extend_from_slice(&v.to_le_bytes());
        }
        vertices.extend_from_slice(&slot.to_le_bytes());
    }
    Some(Geometry {
        vertices: device.create_buffer_with_data(&BufferInitDescriptor {
            label: Some("bevy_reach obstacle vertices"),
            contents: &vertices,
            usage: BufferUsages::VERTEX,
        }),
        transforms: device.create_buffer_with_data(&BufferInitDescriptor {
            label: Some("bevy_reach obstacle transforms"),
            contents: &transforms_bytes(&mirror.transforms),
            usage: BufferUsages::STORAGE | BufferUsages::COPY_DST,
        }),
        first_vertex: mirror.first_vertex.clone(),
    })
}

/// Reports checks nobody could look at (device lost) as colliding, so that a planner never
/// accepts such a posture.
fn fail_checks(channel: &Weak<Channel>, checks: &[CheckId]) {
    let Some(channel) = channel.upgrade() else {
        return;
    };
    let mut queue = channel.lock();
    queue.stats.checks += checks.len() as u64;
    for id in checks {
        queue.verdicts.push((
            *id,
            CollisionVerdict {
                colliding: true,
                link: None,
                clearance: None,
                link_clearance: None,
            },
        ));
    }
}

/// One backend's postures of this frame, culled and laid out: the view records, the draws
/// and the atlas grid.
struct Frame {
    checks: Vec<CheckId>,
    link_clearance: Vec<[f32; 3]>,
    views: Vec<(u32, u8)>,
    view_bytes: Vec<u8>,
    /// `(view, first vertex, vertex count)` per draw, views ascending.
    draws: Vec<[u32; 3]>,
    cols: u32,
    rows: u32,
    stats: CheckStats,
}

/// Takes `backend`'s pending postures while their drawn views fit `max_views` tiles, culls
/// them, answers those with nothing to draw at once, and lays out the rest.
fn plan_frame(backend: &mut BackendGpu, res: u32, tile_limit: u32, max_views: usize) -> Frame {
    backend.link_maps.trim();
    let settings = backend.settings;
    let first_vertex = backend
        .geometry
        .as_ref()
        .map_or(&[][..], |g| &g.first_vertex[..]);
    let mut frame = Frame {
        checks: Vec::new(),
        link_clearance: Vec::new(),
        views: Vec::new(),
        view_bytes: Vec::new(),
        draws: Vec::new(),
        cols: 1,
        rows: 1,
        stats: CheckStats::default(),
    };
    let mut culled = Vec::new();
    let mut free = Vec::new();
    let mut free_stats = CheckStats::default();
    let mut views = 0;
    let mut take = 0;
    for (id, capsules) in &backend.pending {
        let c = CulledPosture::new(
            &backend.scene,
            first_vertex,
            backend.filter,
            capsules,
            &settings,
        );
        if views + c.views.len() > max_views && take > 0 {
            break;
        }
        take += 1;
        let stats = CheckStats {
            checks: 1,
            links: c.views_checked,
            triangles_culled: c.triangles_culled,
            triangles_drawn: c.triangles_drawn,
            ..CheckStats::default()
        };
        if c.views.is_empty() {
            // Every link cleared by its bound or by culling: free without rendering.
            free.push((
                *id,
                CollisionVerdict::free_with_link_clearance(c.link_clearance),
            ));
            free_stats.add(&stats);
        } else {
            views += c.views.len();
            frame.stats.add(&stats);
            culled.push((*id, capsules.radius, c));
        }
    }
    backend.pending.drain(..take);
    if !free.is_empty()
        && let Some(channel) = backend.channel.upgrade()
    {
        let mut queue = channel.lock();
        queue.verdicts.append(&mut free);
        queue.stats.add(&free_stats);
    }
    let cols = (views as f64).sqrt().ceil().max(1.0) as u32;
    let cols = cols.next_power_of_two().min(tile_limit);
    let rows = (views as u32).div_ceil(cols).max(1).next_power_of_two();
    frame.cols = cols;
    frame.rows = rows;
    frame.view_bytes.reserve(views * VIEW_BYTES);
    let (w, h) = ((cols * res) as f32, (rows * res) as f32);
    let n = res as f32;
    for (k, (id, radius, posture)) in culled.into_iter().enumerate() {
        frame.checks.push(id);
        frame.link_clearance.push(posture.link_clearance);
        for cv in &posture.views {
            let v = frame.views.len() as u32;
            frame.views.push((k as u32, cv.view.link));
            let cam = &cv.view.camera;
            let offset = backend.link_maps.offset(cv.view.length, radius, &settings);
            let (tx, ty) = ((v % cols) * res, (v / cols) * res);
            mat4_bytes(&mut frame.view_bytes, &cam.clip_from_world());
            for u in [tx, ty, offset, 0] {
                frame.view_bytes.extend_from_slice(&u.to_le_bytes());
            }
            let atlas = [
                n / w,
                n / h,
                (n + 2.0 * tx as f32) / w - 1.0,
                1.0 - (n + 2.0 * ty as f32) / h,
            ];
            // The prism's half-width in image units at depth 1: the radius over the view's
            // own `tan(fov / 2)`, which is per link.
            for f in [cam.near, cam.far, n, radius * (1.0 / cam.tan_half_fov)]
                .into_iter()
                .chain(atlas)
            {
                frame.view_bytes.extend_from_slice(&f.to_le_bytes());
            }
            frame.draws.extend(
                posture.draws[cv.draws.clone()]
                    .iter()
                    .map(|[first, count]| [v, *first, *count]),
            );
        }
    }
    frame
}

/// Renders every pending posture of every backend: per backend the culling, one atlas pass
/// (one indirect multi-draw of every view's kept clusters, or a draw per cluster), the
/// comparison (in that pass's fragment shader, or one compute dispatch after it) and one
/// verdict copy, all in one command buffer.
pub(crate) fn render_depth_views(
    mut renderer: ResMut<DepthViewRenderer>,
    device: Res<RenderDevice>,
    queue: Res<RenderQueue>,
) {
    let renderer = &mut *renderer;
    let ids: Vec<u64> = renderer
        .backends
        .iter()
        .filter(|(_, b)| !b.pending.is_empty())
        .map(|(id, _)| *id)
        .collect();
    if ids.is_empty() {
        return;
    }
    let mut encoder = device.create_command_encoder(&CommandEncoderDescriptor {
        label: Some("bevy_reach depth views"),
    });
    let mut batches = Vec::new();
    for id in ids {
        let Some(backend) = renderer.backends.get_mut(&id) else {
            continue;
        };
        let res = backend.settings.resolution.max(1);
        let tile_limit = (renderer.max_dimension / res).max(1);
        let max_views = ((tile_limit * tile_limit) as usize).min(MAX_VIEWS_PER_FRAME);
        let frame = plan_frame(backend, res, tile_limit, max_views);
        let views = frame.views.len() as u32;
        if views == 0 {
            continue;
        }
        if backend.link_maps.buffer.is_none() {
            let data: Vec<u8> = backend
                .link_maps
                .data
                .iter()
                .flat_map(|f| f.to_le_bytes())
                .collect();
            backend.link_maps.buffer =
                Some(device.create_buffer_with_data(&BufferInitDescriptor {
                    label: Some("bevy_reach link depth maps"),
                    contents: &data,
                    usage: BufferUsages::STORAGE,
                }));
        }
        let (Some(maps), Some(geometry)) = (&backend.link_maps.buffer, &backend.geometry) else {
            // Views to draw imply geometry and maps; answer rather than lose the checks.
            fail_checks(&backend.channel, &frame.checks);
            continue;
        };
        let (maps, vertices, transforms) = (
            maps.clone(),
            geometry.vertices.clone(),
            geometry.transforms.clone(),
        );
        let fragment = renderer.stage == CompareStage::Fragment;
        let multi = renderer.multi_draw && fragment && renderer.instanced_pipeline.is_some();
        let bufs = &mut backend.buffers;
        let view_buffer = bufs.views.fit(
            &device,
            "bevy_reach link views",
            BufferUsages::STORAGE,
            frame.view_bytes.len() as u64,
        );
        queue.write_buffer(&view_buffer, 0, &frame.view_bytes);
        let hits_size = 4 * views as u64;
        let hits = bufs.hits.fit(
            &device,
            "bevy_reach view hits",
            BufferUsages::STORAGE | BufferUsages::COPY_SRC,
            hits_size,
        );
        // The fragment stage counts the fragments it compares with an occlusion query (with
        // early depth tests, the ones not hidden behind a nearer obstacle fragment).
        let samples_at = fragment.then_some(hits_size.next_multiple_of(8));
        let staging = bufs.staging(&device, samples_at.map_or(hits_size, |at| at + 8));
        let query = fragment.then(|| {
            bufs.query
                .get_or_insert_with(|| {
                    device
                        .wgpu_device()
                        .create_query_set(&wgpu::QuerySetDescriptor {
                            label: Some("bevy_reach fragments compared"),
                            ty: wgpu::QueryType::Occlusion,
                            count: 1,
                        })
                })
                .clone()
        });
        let resolve = fragment.then(|| {
            bufs.resolve.fit(
                &device,
                "bevy_reach fragments compared",
                BufferUsages::QUERY_RESOLVE | BufferUsages::COPY_SRC,
                8,
            )
        });
        let indirect = multi.then(|| {
            let mut args = Vec::with_capacity(16 * frame.draws.len());
            for [v, first, count] in &frame.draws {
                for u in [*count, 1, *first, *v] {
                    args.extend_from_slice(&u.to_le_bytes());
                }
            }
            let buffer = bufs.indirect.fit(
                &device,
                "bevy_reach depth view draws",
                BufferUsages::INDIRECT,
                args.len() as u64,
            );
            queue.write_buffer(&buffer, 0, &args);
            buffer
        });
        let params = (!fragment).then(|| {
            let mut params = Vec::with_capacity(16);
            for u in [res, views, 0, 0] {
                params.extend_from_slice(&u.to_le_bytes());
            }
            let buffer = bufs.params.fit(
                &device,
                "bevy_reach compare params",
                BufferUsages::UNIFORM,
                16,
            );
            queue.write_buffer(&buffer, 0, &params);
            buffer
        });
        encoder.clear_buffer(&hits, 0, Some(hits_size));
        let (cols, rows) = (frame.cols, frame.rows);
        let atlas = renderer.atlas(&device, cols, rows, res);
        {
            let mut pass = encoder.begin_render_pass(&RenderPassDescriptor {
                label: Some("bevy_reach depth atlas"),
                color_attachments: &[],
                depth_stencil_attachment: Some(RenderPassDepthStencilAttachment {
                    view: &atlas,
                    depth_ops: Some(Operations {
                        load: LoadOp::Clear(1.0),
                        store: if fragment {
                            StoreOp::Discard
                        } else {
                            StoreOp::Store
                        },
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: query.as_ref(),
                multiview_mask: None,
            });
            let bind_group = if fragment {
                device.create_bind_group(
                    "bevy_reach depth views: draw and compare",
                    &renderer.fragment_layout,
                    &BindGroupEntries::sequential((
                        whole(&view_buffer),
                        whole(&transforms),
                        whole(&maps),
                        whole(&hits),
                    )),
                )
            } else {
                device.create_bind_group(
                    "bevy_reach depth views: draw",
                    &renderer.draw_layout,
                    &BindGroupEntries::sequential((whole(&view_buffer), whole(&transforms))),
                )
            };
            let instanced = renderer.instanced_pipeline.as_ref().filter(|_| fragment);
            pass.set_pipeline(match instanced {
                Some(p) => p,
                None if fragment => &renderer.fragment_pipeline,
                None => &renderer.draw_pipeline,
            });
            pass.set_bind_group(0, &*bind_group, &[]);
            pass.set_vertex_buffer(0, *vertices.slice(..));
            if query.is_some() {
                pass.begin_occlusion_query(0);
            }
            if let Some(indirect) = &indirect {
                pass.multi_draw_indirect(indirect, 0, frame.draws.len() as u32);
            } else {
                let mut tile = u32::MAX;
                for [v, first, count] in &frame.draws {
                    if instanced.is_none() && *v != tile {
                        // Without clip distances, viewport and scissor confine each view.
                        tile = *v;
                        let (x, y) = ((v % cols) * res, (v / cols) * res);
                        pass.set_viewport(x as f32, y as f32, res as f32, res as f32, 0.0, 1.0);
                        pass.set_scissor_rect(x, y, res, res);
                    }
                    pass.draw(*first..first + count, *v..v + 1);
                }
            }
            if query.is_some() {
                pass.end_occlusion_query();
            }
        }
        if let Some(params) = &params {
            let bind_group = device.create_bind_group(
                "bevy_reach depth views: compare",
                &renderer.compare_layout,
                &BindGroupEntries::sequential((
                    whole(&view_buffer),
                    BindingResource::TextureView(&atlas),
                    whole(&maps),
                    whole(&hits),
                    whole(params),
                )),
            );
            let mut pass = encoder.begin_compute_pass(&ComputePassDescriptor {
                label: Some("bevy_reach depth compare"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&renderer.compare_pipeline);
            pass.set_bind_group(0, &*bind_group, &[]);
            pass.dispatch_workgroups(views, 1, 1);
        }
        encoder.copy_buffer_to_buffer(&hits, 0, &staging, 0, hits_size);
        if let (Some(query), Some(resolve), Some(at)) = (&query, &resolve, samples_at) {
            encoder.resolve_query_set(query, 0..1, resolve, 0);
            encoder.copy_buffer_to_buffer(resolve, 0, &staging, at, 8);
        }
        let mut stats = frame.stats;
        if !fragment {
            // The compute pass reads every pixel of every drawn view.
            stats.pixels_compared = (res * res) as u64 * views as u64;
        }
        batches.push((
            id,
            Batch {
                checks: frame.checks,
                link_clearance: frame.link_clearance,
                views: frame.views,
                staging,
                samples_at: samples_at.map(|at| at as usize),
                state: Arc::new(AtomicU8::new(0)),
                stats,
            },
        ));
    }
    queue.submit([encoder.finish()]);
    for (id, batch) in batches {
        let state = batch.state.clone();
        batch.staging.slice(..).map_async(MapMode::Read, move |r| {
            state.store(if r.is_ok() { 1 } else { 2 }, Ordering::Release);
        });
        if let Some(backend) = renderer.backends.get_mut(&id) {
            backend.in_flight.push(batch);
        }
    }
}

/// Polls the device and hands the verdicts of every finished batch to its backend.
pub(crate) fn read_back_depth_verdicts(
    mut renderer: ResMut<DepthViewRenderer>,
    device: Res<RenderDevice>,
) {
    if renderer.backends.values().all(|b| b.in_flight.is_empty()) {
        return;
    }
    let _ = device.poll(PollType::Poll);
    for backend in renderer.backends.values_mut() {
        let Some(channel) = backend.channel.upgrade() else {
            continue;
        };
        let mut i = 0;
        while i < backend.in_flight.len() {
            let state = backend.in_flight[i].state.load(Ordering::Acquire);
            if state == 0 {
                i += 1;
                continue;
            }
            let batch = backend.in_flight.remove(i);
            let mut queue = channel.lock();
            if state == 1 {
                let (counts, samples) = {
                    let data = batch.staging.slice(..).get_mapped_range();
                    let word = |at: usize| {
                        u32::from_le_bytes([data[at], data[at + 1], data[at + 2], data[at + 3]])
                    };
                    let counts: Vec<u32> = (0..batch.views.len()).map(|v| word(4 * v)).collect();
                    let samples = batch
                        .samples_at
                        .map(|at| word(at) as u64 | (word(at + 4) as u64) << 32);
                    (counts, samples)
                };
                batch.staging.unmap();
                backend.buffers.give_back(batch.staging.clone());
                // The first colliding link of each posture, in link order.
                let mut first: Vec<Option<u8>> = vec![None; batch.checks.len()];
                for ((k, l), hits) in batch.views.iter().zip(&counts) {
                    let slot = &mut first[*k as usize];
                    if *hits > 0 && slot.is_none_or(|f| *l < f) {
                        *slot = Some(*l);
                    }
                }
                for ((id, link), clearance) in
                    batch.checks.iter().zip(first).zip(&batch.link_clearance)
                {
                    let verdict = match link {
                        Some(l) => CollisionVerdict {
                            colliding: true,
                            link: Some(ArmLink::ALL[l as usize]),
                            clearance: None,
                            link_clearance: None,
                        },
                        None => CollisionVerdict::free_with_link_clearance(*clearance),
                    };
                    queue.verdicts.push((*id, verdict));
                }
                let mut stats = batch.stats;
                stats.pixels_compared += samples.unwrap_or(0);
                queue.stats.add(&stats);
            } else {
                drop(queue);
                warn!("bevy_reach: GPU depth readback failed; reporting checks as colliding");
                fail_checks(&backend.channel, &batch.checks);
            }
        }
    }
}
