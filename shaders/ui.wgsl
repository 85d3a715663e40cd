// egui's tessellated meshes (widgets and text), drawn into a non-sRGB target as egui expects:
// vertex colours are premultiplied sRGB-gamma bytes, textures are RGBA8, and the output is
// the vertex colour times the texel. The texel is sampled at mip level 0 without derivatives,
// which on a software rasteriser costs a fraction of a full `textureSample`; egui's textures
// have one level, so the result is the same.

struct Screen {
    // screen size in points (x, y), unused, unused
    size: vec4<f32>,
};

@group(0) @binding(0) var<uniform> screen: Screen;
@group(1) @binding(0) var tex: texture_2d<f32>;
@group(1) @binding(1) var tex_sampler: sampler;

struct VsOut {
    @builtin(position) pos: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) color: vec4<f32>,
};

@vertex
fn vs_main(@location(0) pos: vec2<f32>, @location(1) uv: vec2<f32>, @location(2) color: vec4<f32>) -> VsOut {
    var out: VsOut;
    out.pos = vec4<f32>(2.0 * pos.x / screen.size.x - 1.0, 1.0 - 2.0 * pos.y / screen.size.y, 0.0, 1.0);
    out.uv = uv;
    out.color = color;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    return in.color * textureSampleLevel(tex, tex_sampler, in.uv, 0.0);
}
