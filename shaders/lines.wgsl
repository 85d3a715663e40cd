// One-pixel lines for hipso's panels (the many Monte Carlo traces): a line list in data
// coordinates, drawn by the rasteriser's own line stage, two vertices a segment. On a software
// rasteriser this costs a fraction of a pair of triangles per segment.

struct View {
    // data rectangle shown: x0, x1, y0, y1
    rect: vec4<f32>,
    // viewport size in pixels (x, y), unused, unused
    size: vec4<f32>,
};

@group(0) @binding(0) var<uniform> view: View;

struct VsOut {
    @builtin(position) pos: vec4<f32>,
    @location(0) color: vec4<f32>,
};

@vertex
fn vs_main(@location(0) p: vec2<f32>, @location(1) color: vec4<f32>) -> VsOut {
    let u = (p.x - view.rect.x) / (view.rect.y - view.rect.x);
    let v = (p.y - view.rect.z) / (view.rect.w - view.rect.z);
    var out: VsOut;
    out.pos = vec4<f32>(2.0 * u - 1.0, 2.0 * v - 1.0, 0.0, 1.0);
    out.color = color;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    return in.color;
}
