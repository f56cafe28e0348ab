// Every view's draws in one atlas pass, as one indirect multi-draw of `(view, cluster range)`
// draws (prepended with `enable clip_distances;` and appended to draw_compare_views.wgsl where
// the device has clip distances): the instance is the view (each draw's first instance); its
// clip position is squeezed into the view's atlas tile, four clip distances cut every
// primitive at the tile's edges exactly where the view's own frustum would, and four more cut
// it to the capsule's square prism around the view axis (|x|, |y| ≤ radius in view space,
// `depth.w` = radius / tan(fov/2) in clip units): nothing outside it can be inside the link,
// so those fragments are never shaded (the CPU rasterizer scissors the same way).

struct TiledOut {
    @builtin(position) clip: vec4<f32>,
    @builtin(clip_distances) edges: array<f32, 8>,
    @location(0) @interpolate(flat) view: u32,
}

@vertex
fn draw_instanced(in: VertexIn, @builtin(instance_index) view: u32) -> TiledOut {
    let v = views[view];
    let c = v.clip_from_world * (transforms[in.slot] * vec4<f32>(in.position, 1.0));
    var out: TiledOut;
    let k = v.depth.w;
    out.edges = array<f32, 8>(
        c.w + c.x, c.w - c.x, c.w + c.y, c.w - c.y,
        k + c.x, k - c.x, k + c.y, k - c.y,
    );
    out.clip = vec4<f32>(c.xy * v.atlas.xy + c.w * v.atlas.zw, c.z, c.w);
    out.view = view;
    return out;
}
