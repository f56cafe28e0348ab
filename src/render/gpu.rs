//! The render-world half: the batched depth pass, the compare dispatch and the verdict
//! readback, as systems of the render app.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::{Arc, Weak};

use bevy::math::Mat4;
use bevy::prelude::*;
use bevy::render::render_resource::{
    BindGroupEntry, BindGroupLayout, BindGroupLayoutEntry, BindingResource, BindingType, Buffer,
    BufferBinding, BufferBindingType, BufferDescriptor, BufferInitDescriptor, BufferUsages,
    CommandEncoderDescriptor, CompareFunction, ComputePassDescriptor, ComputePipeline,
    DepthStencilState, DownlevelFlags, Extent3d, LoadOp, MapMode, MultisampleState, Operations,
    PipelineCompilationOptions, PipelineLayoutDescriptor, PollType, PrimitiveState,
    RawComputePipelineDescriptor, RawFragmentState, RawRenderPipelineDescriptor,
    RawVertexBufferLayout, RawVertexState, RenderPassDepthStencilAttachment, RenderPassDescriptor,
    RenderPipeline, ShaderModuleDescriptor, ShaderSource, ShaderStages, StoreOp, Texture,
    TextureDescriptor, TextureDimension, TextureFormat, TextureSampleType, TextureUsages,
    TextureView, TextureViewDescriptor, TextureViewDimension, VertexAttribute, VertexFormat,
    VertexStepMode, WgpuFeatures,
};
use bevy::render::renderer::{RenderAdapter, RenderDevice, RenderQueue};

use super::backend::Channel;
use super::views::{SceneMirror, posture_views};
use super::{CompareStage, Registry};
use crate::collision::{
    ArmCapsules, ArmLink, CheckId, CollisionVerdict, DepthSettings, LinkDepthMap,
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
    /// All views in one instanced draw (clip distances cut at the tiles); `None` without
    /// clip distances, where each view is its own draw with viewport and scissor.
    instanced_pipeline: Option<RenderPipeline>,
    stage: CompareStage,
    max_dimension: u32,
    atlases: HashMap<(u32, u32, u32), Atlas>,
    backends: HashMap<u64, BackendGpu>,
}

struct Atlas {
    _texture: Texture,
    view: TextureView,
}

/// One backend's obstacles, link maps, queued postures and batches awaiting readback.
struct BackendGpu {
    channel: Weak<Channel>,
    settings: DepthSettings,
    geometry: Option<Geometry>,
    link_maps: LinkMaps,
    pending: Vec<(CheckId, ArmCapsules)>,
    in_flight: Vec<Batch>,
}

struct Geometry {
    vertices: Buffer,
    indices: Buffer,
    index_count: u32,
    transforms: Buffer,
    slot_count: usize,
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
                settings.fov,
                settings.effective_setback(radius),
            )
            .depths(),
        );
        self.buffer = None;
        ((self.keys.len() - 1) * pixels) as u32
    }
}

struct Batch {
    checks: Vec<CheckId>,
    /// `(posture index in checks, link index)` of each view, in view order.
    views: Vec<(u32, u8)>,
    staging: Buffer,
    /// 0: waiting, 1: mapped, 2: failed.
    state: Arc<AtomicU8>,
    triangles: u64,
    pixels: u64,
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

impl DepthViewRenderer {
    /// Pipelines for `device`, or `None` when the device cannot run them (no storage buffers
    /// in vertex shaders, e.g. WebGL2).
    pub(crate) fn new(
        device: &RenderDevice,
        adapter: &RenderAdapter,
        stage: CompareStage,
    ) -> Option<Self> {
        let limits = device.limits();
        let fragment_storage = adapter
            .get_downlevel_capabilities()
            .flags
            .contains(DownlevelFlags::FRAGMENT_WRITABLE_STORAGE);
        let stage = if fragment_storage {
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
        let wgpu = device.wgpu_device();
        let draw_module = wgpu.create_shader_module(ShaderModuleDescriptor {
            label: Some("bevy_reach draw_views.wgsl"),
            source: ShaderSource::Wgsl(DRAW_SHADER.into()),
        });
        let compare_module = wgpu.create_shader_module(ShaderModuleDescriptor {
            label: Some("bevy_reach compare_views.wgsl"),
            source: ShaderSource::Wgsl(COMPARE_SHADER.into()),
        });
        let draw_pipeline_layout = device.create_pipeline_layout(&PipelineLayoutDescriptor {
            label: Some("bevy_reach depth views: draw"),
            bind_group_layouts: &[Some(&draw_layout)],
            immediate_size: 0,
        });
        let compare_pipeline_layout = device.create_pipeline_layout(&PipelineLayoutDescriptor {
            label: Some("bevy_reach depth views: compare"),
            bind_group_layouts: &[Some(&compare_layout)],
            immediate_size: 0,
        });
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
        let draw_pipeline = device.create_render_pipeline(&RawRenderPipelineDescriptor {
            label: Some("bevy_reach depth views: draw"),
            layout: Some(&draw_pipeline_layout),
            vertex: RawVertexState {
                module: &draw_module,
                entry_point: Some("draw"),
                compilation_options: PipelineCompilationOptions::default(),
                buffers: &[RawVertexBufferLayout {
                    array_stride: 16,
                    step_mode: VertexStepMode::Vertex,
                    attributes: &attributes,
                }],
            },
            // No culling: a camera inside an obstacle must still see its far faces.
            primitive: PrimitiveState::default(),
            depth_stencil: Some(DepthStencilState {
                format: TextureFormat::Depth32Float,
                depth_write_enabled: Some(true),
                depth_compare: Some(CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: MultisampleState::default(),
            fragment: None,
            multiview_mask: None,
            cache: None,
        });
        let compare_pipeline = device.create_compute_pipeline(&RawComputePipelineDescriptor {
            label: Some("bevy_reach depth views: compare"),
            layout: Some(&compare_pipeline_layout),
            module: &compare_module,
            entry_point: Some("compare"),
            compilation_options: PipelineCompilationOptions::default(),
            cache: None,
        });
        let fragment_layout = device.create_bind_group_layout(
            "bevy_reach depth views: draw and compare",
            &[
                storage_entry(0, ShaderStages::VERTEX_FRAGMENT, true),
                storage_entry(1, ShaderStages::VERTEX, true),
                storage_entry(2, ShaderStages::FRAGMENT, true),
                storage_entry(3, ShaderStages::FRAGMENT, false),
            ],
        );
        let fragment_module = wgpu.create_shader_module(ShaderModuleDescriptor {
            label: Some("bevy_reach draw_compare_views.wgsl"),
            source: ShaderSource::Wgsl(FRAGMENT_SHADER.into()),
        });
        let fragment_pipeline_layout = device.create_pipeline_layout(&PipelineLayoutDescriptor {
            label: Some("bevy_reach depth views: draw and compare"),
            bind_group_layouts: &[Some(&fragment_layout)],
            immediate_size: 0,
        });
        let fragment_pipeline = device.create_render_pipeline(&RawRenderPipelineDescriptor {
            label: Some("bevy_reach depth views: draw and compare"),
            layout: Some(&fragment_pipeline_layout),
            vertex: RawVertexState {
                module: &fragment_module,
                entry_point: Some("draw"),
                compilation_options: PipelineCompilationOptions::default(),
                buffers: &[RawVertexBufferLayout {
                    array_stride: 16,
                    step_mode: VertexStepMode::Vertex,
                    attributes: &attributes,
                }],
            },
            primitive: PrimitiveState::default(),
            // Every fragment is compared; the attachment only sizes the framebuffer.
            depth_stencil: Some(DepthStencilState {
                format: TextureFormat::Depth32Float,
                depth_write_enabled: Some(false),
                depth_compare: Some(CompareFunction::Always),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: MultisampleState::default(),
            fragment: Some(RawFragmentState {
                module: &fragment_module,
                entry_point: Some("compare"),
                compilation_options: PipelineCompilationOptions::default(),
                targets: &[],
            }),
            multiview_mask: None,
            cache: None,
        });
        // With early depth tests forced, a fragment hidden behind an obstacle fragment already
        // drawn at its pixel is never shaded (the nearest one always is, and "the nearest
        // obstacle is nearer than the link's interior" is the whole test), cutting overdraw.
        let early_depth = device
            .features()
            .contains(WgpuFeatures::SHADER_EARLY_DEPTH_TEST);
        let instanced_pipeline = device
            .features()
            .contains(WgpuFeatures::CLIP_DISTANCES)
            .then(|| {
                let mut fragment_source = FRAGMENT_SHADER.to_string();
                if early_depth {
                    fragment_source = fragment_source.replace(
                        "@fragment\nfn compare",
                        "@fragment @early_depth_test(force)\nfn compare",
                    );
                }
                let source =
                    format!("enable clip_distances;\n{fragment_source}\n{INSTANCED_SHADER}");
                let module = wgpu.create_shader_module(ShaderModuleDescriptor {
                    label: Some("bevy_reach draw_instanced.wgsl"),
                    source: ShaderSource::Wgsl(source.into()),
                });
                device.create_render_pipeline(&RawRenderPipelineDescriptor {
                    label: Some("bevy_reach depth views: one instanced draw"),
                    layout: Some(&fragment_pipeline_layout),
                    vertex: RawVertexState {
                        module: &module,
                        entry_point: Some("draw_instanced"),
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
                        depth_write_enabled: Some(early_depth),
                        depth_compare: Some(if early_depth {
                            CompareFunction::Less
                        } else {
                            CompareFunction::Always
                        }),
                        stencil: Default::default(),
                        bias: Default::default(),
                    }),
                    multisample: MultisampleState::default(),
                    fragment: Some(RawFragmentState {
                        module: &module,
                        entry_point: Some("compare"),
                        compilation_options: PipelineCompilationOptions::default(),
                        targets: &[],
                    }),
                    multiview_mask: None,
                    cache: None,
                })
            });
        Some(Self {
            draw_layout,
            compare_layout,
            draw_pipeline,
            compare_pipeline,
            fragment_layout,
            fragment_pipeline,
            instanced_pipeline,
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
                geometry: None,
                link_maps: LinkMaps::default(),
                pending: Vec::new(),
                in_flight: Vec::new(),
            });
        let mut queue = channel.lock();
        if let Some(mirror) = queue.geometry.take() {
            backend.geometry = upload_geometry(&device, &mirror);
        }
        if let Some(transforms) = queue.transforms.take() {
            update_transforms(&render_queue, backend, &transforms);
        }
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
    if mirror.indices.is_empty() {
        return None;
    }
    let mut vertices = Vec::with_capacity(16 * mirror.positions.len());
    for (p, slot) in mirror.positions.iter().zip(&mirror.slots) {
        for v in p.to_array() {
            vertices.extend_from_slice(&v.to_le_bytes());
        }
        vertices.extend_from_slice(&slot.to_le_bytes());
    }
    let indices: Vec<u8> = mirror
        .indices
        .iter()
        .flat_map(|i| i.to_le_bytes())
        .collect();
    Some(Geometry {
        vertices: device.create_buffer_with_data(&BufferInitDescriptor {
            label: Some("bevy_reach obstacle vertices"),
            contents: &vertices,
            usage: BufferUsages::VERTEX,
        }),
        indices: device.create_buffer_with_data(&BufferInitDescriptor {
            label: Some("bevy_reach obstacle indices"),
            contents: &indices,
            usage: BufferUsages::INDEX,
        }),
        index_count: mirror.indices.len() as u32,
        transforms: device.create_buffer_with_data(&BufferInitDescriptor {
            label: Some("bevy_reach obstacle transforms"),
            contents: &transforms_bytes(&mirror.transforms),
            usage: BufferUsages::STORAGE | BufferUsages::COPY_DST,
        }),
        slot_count: mirror.transforms.len(),
    })
}

/// A move: rewrites the transforms in place (the geometry stays).
fn update_transforms(queue: &RenderQueue, backend: &mut BackendGpu, transforms: &[Mat4]) {
    let Some(geometry) = backend.geometry.as_mut() else {
        return;
    };
    // The main world sends poses alone only when the obstacles are the same ones.
    if geometry.slot_count == transforms.len() {
        queue.write_buffer(&geometry.transforms, 0, &transforms_bytes(transforms));
    }
}

/// Renders every pending posture of every backend: per backend one atlas pass (one instanced
/// draw, or one draw per view), the comparison (in that pass's fragment shader, or one compute
/// dispatch after it) and one verdict copy, all in one command buffer.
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
        let res;
        let tile_limit;
        {
            let backend = &renderer.backends[&id];
            res = backend.settings.resolution.max(1);
            tile_limit = (renderer.max_dimension / res).max(1) as usize;
        }
        let max_views = (tile_limit * tile_limit).min(MAX_VIEWS_PER_FRAME);
        let (postures, view_links, views_bytes, cols, rows, maps, triangles) = {
            let backend = renderer.backends.get_mut(&id).expect("listed above");
            backend.link_maps.trim();
            let settings = backend.settings;
            // Take postures until their views fill the frame's budget.
            let mut cameras = Vec::new();
            let mut take = 0;
            for (_, capsules) in &backend.pending {
                let views = posture_views(capsules, &settings);
                if cameras.len() + views.len() > max_views {
                    break;
                }
                cameras.extend(views.into_iter().map(|v| (take as u32, v)));
                take += 1;
            }
            let postures: Vec<(CheckId, ArmCapsules)> = backend.pending.drain(..take).collect();
            let views = cameras.len();
            let cols = (views as f64).sqrt().ceil().max(1.0) as u32;
            let cols = cols.next_power_of_two().min(tile_limit as u32);
            let rows = (views as u32).div_ceil(cols).max(1).next_power_of_two();
            let mut bytes = Vec::with_capacity(views * VIEW_BYTES);
            for (v, (k, view)) in cameras.iter().enumerate() {
                let v = v as u32;
                let cam = &view.camera;
                let radius = postures[*k as usize].1.radius;
                let offset = backend.link_maps.offset(view.length, radius, &settings);
                mat4_bytes(&mut bytes, &cam.clip_from_world());
                for u in [(v % cols) * res, (v / cols) * res, offset, 0] {
                    bytes.extend_from_slice(&u.to_le_bytes());
                }
                let (tx, ty) = ((v % cols) * res, (v / cols) * res);
                let (w, h) = ((cols * res) as f32, (rows * res) as f32);
                let n = res as f32;
                let atlas = [
                    n / w,
                    n / h,
                    (n + 2.0 * tx as f32) / w - 1.0,
                    1.0 - (n + 2.0 * ty as f32) / h,
                ];
                let prism = radius / (settings.fov * 0.5).tan();
                for f in [cam.near, cam.far, n, prism].into_iter().chain(atlas) {
                    bytes.extend_from_slice(&f.to_le_bytes());
                }
            }
            if backend.link_maps.buffer.is_none() && !backend.link_maps.data.is_empty() {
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
            let maps = backend.link_maps.buffer.clone();
            let triangles = backend
                .geometry
                .as_ref()
                .map_or(0, |g| g.index_count as u64 / 3);
            let view_links: Vec<(u32, u8)> = cameras.iter().map(|(k, v)| (*k, v.link)).collect();
            (postures, view_links, bytes, cols, rows, maps, triangles)
        };
        let views = view_links.len() as u32;
        let Some(maps) = maps.filter(|_| views > 0) else {
            // Nothing to look at (degenerate capsules): free, as the CPU backend says.
            if let Some(channel) = renderer.backends[&id].channel.upgrade() {
                let mut queue = channel.lock();
                queue.stats.checks += postures.len() as u64;
                for (c, _) in postures {
                    queue.verdicts.push((c, CollisionVerdict::FREE));
                }
            }
            continue;
        };
        let atlas = renderer.atlas(&device, cols, rows, res);
        let view_buffer = device.create_buffer_with_data(&BufferInitDescriptor {
            label: Some("bevy_reach link views"),
            contents: &views_bytes,
            usage: BufferUsages::STORAGE,
        });
        let hits_size = 4 * views as u64;
        let hits = device.create_buffer(&BufferDescriptor {
            label: Some("bevy_reach view hits"),
            size: hits_size,
            usage: BufferUsages::STORAGE | BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let staging = device.create_buffer(&BufferDescriptor {
            label: Some("bevy_reach view hits readback"),
            size: hits_size,
            usage: BufferUsages::MAP_READ | BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut params = Vec::with_capacity(16);
        for u in [res, views, 0, 0] {
            params.extend_from_slice(&u.to_le_bytes());
        }
        let params = device.create_buffer_with_data(&BufferInitDescriptor {
            label: Some("bevy_reach compare params"),
            contents: &params,
            usage: BufferUsages::UNIFORM,
        });
        let backend = &renderer.backends[&id];
        let fragment = renderer.stage == CompareStage::Fragment;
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
                occlusion_query_set: None,
                multiview_mask: None,
            });
            if let Some(geometry) = &backend.geometry {
                let bind_group = if fragment {
                    device.create_bind_group(
                        "bevy_reach depth views: draw and compare",
                        &renderer.fragment_layout,
                        &[
                            BindGroupEntry {
                                binding: 0,
                                resource: whole(&view_buffer),
                            },
                            BindGroupEntry {
                                binding: 1,
                                resource: whole(&geometry.transforms),
                            },
                            BindGroupEntry {
                                binding: 2,
                                resource: whole(&maps),
                            },
                            BindGroupEntry {
                                binding: 3,
                                resource: whole(&hits),
                            },
                        ],
                    )
                } else {
                    device.create_bind_group(
                        "bevy_reach depth views: draw",
                        &renderer.draw_layout,
                        &[
                            BindGroupEntry {
                                binding: 0,
                                resource: whole(&view_buffer),
                            },
                            BindGroupEntry {
                                binding: 1,
                                resource: whole(&geometry.transforms),
                            },
                        ],
                    )
                };
                pass.set_pipeline(if fragment {
                    &renderer.fragment_pipeline
                } else {
                    &renderer.draw_pipeline
                });
                pass.set_bind_group(0, &*bind_group, &[]);
                pass.set_vertex_buffer(0, *geometry.vertices.slice(..));
                pass.set_index_buffer(
                    *geometry.indices.slice(..),
                    bevy::render::render_resource::IndexFormat::Uint32,
                );
                match (&renderer.instanced_pipeline, fragment) {
                    (Some(instanced), true) => {
                        pass.set_pipeline(instanced);
                        pass.draw_indexed(0..geometry.index_count, 0, 0..views);
                    }
                    _ => {
                        for v in 0..views {
                            let (x, y) = ((v % cols) * res, (v / cols) * res);
                            pass.set_viewport(x as f32, y as f32, res as f32, res as f32, 0.0, 1.0);
                            pass.set_scissor_rect(x, y, res, res);
                            pass.draw_indexed(0..geometry.index_count, 0, v..v + 1);
                        }
                    }
                }
            }
        }
        if !fragment {
            let bind_group = device.create_bind_group(
                "bevy_reach depth views: compare",
                &renderer.compare_layout,
                &[
                    BindGroupEntry {
                        binding: 0,
                        resource: whole(&view_buffer),
                    },
                    BindGroupEntry {
                        binding: 1,
                        resource: BindingResource::TextureView(&atlas),
                    },
                    BindGroupEntry {
                        binding: 2,
                        resource: whole(&maps),
                    },
                    BindGroupEntry {
                        binding: 3,
                        resource: whole(&hits),
                    },
                    BindGroupEntry {
                        binding: 4,
                        resource: whole(&params),
                    },
                ],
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
        // The compute pass reads every pixel; the fragment stage's work is not counted.
        let pixels = if fragment {
            0
        } else {
            (res * res) as u64 * views as u64
        };
        batches.push((
            id,
            Batch {
                checks: postures.into_iter().map(|(c, _)| c).collect(),
                views: view_links,
                staging,
                state: Arc::new(AtomicU8::new(0)),
                triangles: triangles * views as u64,
                pixels,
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
                let counts: Vec<u32> = {
                    let data = batch.staging.slice(..).get_mapped_range();
                    data.chunks_exact(4)
                        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                        .collect()
                };
                batch.staging.unmap();
                // The first colliding link of each posture, in link order.
                let mut first: Vec<Option<u8>> = vec![None; batch.checks.len()];
                for ((k, l), hits) in batch.views.iter().zip(&counts) {
                    let slot = &mut first[*k as usize];
                    if *hits > 0 && slot.is_none_or(|f| *l < f) {
                        *slot = Some(*l);
                    }
                }
                for (id, link) in batch.checks.iter().zip(first) {
                    let link = link.map(|l| ArmLink::ALL[l as usize]);
                    queue.verdicts.push((
                        *id,
                        CollisionVerdict {
                            colliding: link.is_some(),
                            link,
                            clearance: None,
                            link_clearance: None,
                        },
                    ));
                }
                queue.stats.checks += batch.checks.len() as u64;
                queue.stats.links += batch.views.len() as u64;
                queue.stats.triangles_drawn += batch.triangles;
                queue.stats.pixels_compared += batch.pixels;
            } else {
                // The readback failed (device lost): report the checks as colliding so a
                // planner never accepts a posture nobody looked at.
                warn!("bevy_reach: GPU depth readback failed; reporting checks as colliding");
                for id in &batch.checks {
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
        }
    }
}
