// A cost surface drawn as a texture over a data rectangle. The texture holds the cost already
// mapped to [0, 1] (log scale); a negative texel marks an unstable loop, drawn as diagonal
// hatching so it reads as "no cost here", not as a colour of the scale.

struct View {
    rect: vec4<f32>,
    size: vec4<f32>,
    // data rectangle the texture covers: x0, x1, y0, y1
    extent: vec4<f32>,
};

@group(0) @binding(0) var<uniform> view: View;
@group(0) @binding(1) var cost: texture_2d<f32>;

struct VsOut {
    @builtin(position) pos: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

@vertex
fn vs_main(@builtin(vertex_index) vi: u32) -> VsOut {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 0.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 1.0), vec2<f32>(0.0, 1.0),
    );
    let c = corners[vi % 6u];
    let p = vec2<f32>(mix(view.extent.x, view.extent.y, c.x), mix(view.extent.z, view.extent.w, c.y));
    let u = (p.x - view.rect.x) / (view.rect.y - view.rect.x);
    let v = (p.y - view.rect.z) / (view.rect.w - view.rect.z);
    var out: VsOut;
    out.pos = vec4<f32>(2.0 * u - 1.0, 2.0 * v - 1.0, 0.0, 1.0);
    out.uv = c;
    return out;
}

// A perceptually ordered dark-blue → teal → yellow ramp (viridis-like), as a cubic fit.
fn ramp(t: f32) -> vec3<f32> {
    let x = clamp(t, 0.0, 1.0);
    let c0 = vec3<f32>(0.267, 0.005, 0.329);
    let c1 = vec3<f32>(0.127, 1.384, 0.718);
    let c2 = vec3<f32>(0.630, -0.430, -0.595);
    let c3 = vec3<f32>(-0.040, -0.050, -0.350);
    return clamp(c0 + x * (c1 + x * (c2 + x * c3)), vec3<f32>(0.0), vec3<f32>(1.0));
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    let dims = vec2<f32>(textureDimensions(cost));
    let texel = vec2<i32>(clamp(in.uv * dims, vec2<f32>(0.0), dims - vec2<f32>(1.0)));
    let v = textureLoad(cost, texel, 0).r;
    if (v < 0.0) {
        let s = in.pos.x + in.pos.y;
        let stripe = fract(s / 8.0) < 0.5;
        if (stripe) {
            return vec4<f32>(0.45, 0.12, 0.12, 1.0);
        }
        return vec4<f32>(0.22, 0.06, 0.06, 1.0);
    }
    return vec4<f32>(ramp(v), 1.0);
}
