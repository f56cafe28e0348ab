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

struct Params {
    resolution: u32,
    view_count: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<storage, read> views: array<View>;
@group(0) @binding(1) var atlas: texture_depth_2d;
@group(0) @binding(2) var<storage, read> link_maps: array<f32>;
@group(0) @binding(3) var<storage, read_write> hits: array<u32>;
@group(0) @binding(4) var<uniform> params: Params;

const GROUP: u32 = 64u;
var<workgroup> group_hits: atomic<u32>;

@compute @workgroup_size(64)
fn compare(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(local_invocation_index) local: u32,
) {
    let v = views[group.x];
    if local == 0u {
        atomicStore(&group_hits, 0u);
    }
    workgroupBarrier();
    let n = params.resolution;
    let near = v.depth.x;
    let far = v.depth.y;
    var count = 0u;
    for (var i = local; i < n * n; i += GROUP) {
        let px = i % n;
        let py = i / n;
        let d = textureLoad(atlas, vec2<i32>(vec2<u32>(v.tile.x + px, v.tile.y + py)), 0);
        if d < 1.0 {
            let z = near * far / (far - d * (far - near));
            // Nearer than the link's interior surface: inside the capsule.
            if z < link_maps[v.tile.z + i] {
                count += 1u;
            }
        }
    }
    atomicAdd(&group_hits, count);
    workgroupBarrier();
    if local == 0u {
        hits[group.x] = atomicLoad(&group_hits);
    }
}
