// Batched per-link depth views with the comparison in the fragment stage (bevy_reach, paper
// §3.2.3).
//
// The obstacles are drawn once per link view into that view's tile of an atlas (viewport +
// scissor per view; the instance index selects the view). Every fragment nearer than the
// link's interior surface at its pixel marks its view as colliding. "Some fragment is nearer
// than the link map" is the same test as "the nearest fragment is", so no depth test is needed,
// and work follows the fragments actually drawn instead of every pixel of every view.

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
@group(0) @binding(2) var<storage, read> link_maps: array<f32>;
@group(0) @binding(3) var<storage, read_write> hits: array<u32>;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) slot: u32,
}

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) view: u32,
}

@vertex
fn draw(in: VertexIn, @builtin(instance_index) view: u32) -> VertexOut {
    let world = transforms[in.slot] * vec4<f32>(in.position, 1.0);
    var out: VertexOut;
    out.clip = views[view].clip_from_world * world;
    out.view = view;
    return out;
}

@fragment
fn compare(in: VertexOut) {
    let v = views[in.view];
    let n = u32(v.depth.z);
    let px = min(u32(in.clip.x) - v.tile.x, n - 1u);
    let py = min(u32(in.clip.y) - v.tile.y, n - 1u);
    let near = v.depth.x;
    let far = v.depth.y;
    let z = near * far / (far - in.clip.z * (far - near));
    if z < link_maps[v.tile.z + py * n + px] {
        hits[in.view] = 1u;
    }
}
