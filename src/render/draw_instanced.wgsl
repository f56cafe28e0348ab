// One instanced draw for every view (prepended with `enable clip_distances;` and appended to
// draw_compare_views.wgsl where the device has clip distances): the instance is the view; its
// clip position is squeezed into the view's atlas tile, and four clip distances cut every
// primitive at the tile's edges exactly where the view's own frustum would.

struct TiledOut {
    @builtin(position) clip: vec4<f32>,
    @builtin(clip_distances) tile_edges: array<f32, 4>,
    @location(0) @interpolate(flat) view: u32,
}

@vertex
fn draw_instanced(in: VertexIn, @builtin(instance_index) view: u32) -> TiledOut {
    let v = views[view];
    let c = v.clip_from_world * (transforms[in.slot] * vec4<f32>(in.position, 1.0));
    var out: TiledOut;
    out.tile_edges = array<f32, 4>(c.w + c.x, c.w - c.x, c.w + c.y, c.w - c.y);
    out.clip = vec4<f32>(c.xy * v.atlas.xy + c.w * v.atlas.zw, c.z, c.w);
    out.view = view;
    return out;
}
