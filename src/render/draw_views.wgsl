// Batched per-link depth views (bevy_reach, paper §3.2.3).
//
// `draw`: the obstacles' vertices, drawn once per link view into that view's tile of a depth
// atlas (viewport + scissor per view; the instance index selects the view's matrix).
// `compare`: one workgroup per view reads its tile, turns depth back into view distance and
// counts pixels where an obstacle lies inside the link (the link's interior depth per pixel
// comes from the link depth maps uploaded once); only these counts are read back.

struct View {
    clip_from_world: mat4x4<f32>,
    // x, y: tile origin in atlas pixels; z: offset of the link map in `link_maps`; w: unused.
    tile: vec4<u32>,
    // x: near, y: far; z: resolution (as f32); w: capsule radius / tan(fov/2).
    depth: vec4<f32>,
    // Tile placement for the single instanced draw: clip.xy · (x, y) + clip.w · (z, w).
    atlas: vec4<f32>,
}

@group(0) @binding(0) var<storage, read> views: array<View>;
@group(0) @binding(1) var<storage, read> transforms: array<mat4x4<f32>>;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) slot: u32,
}

@vertex
fn draw(in: VertexIn, @builtin(instance_index) view: u32) -> @builtin(position) vec4<f32> {
    let world = transforms[in.slot] * vec4<f32>(in.position, 1.0);
    return views[view].clip_from_world * world;
}

