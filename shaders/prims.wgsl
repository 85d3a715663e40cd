// Instanced 2-D primitives for hipso's panels: filled rectangles, line segments of a width in
// pixels, discs and rings of a radius in pixels, and bands (the quadrilateral between two
// samples of an envelope), all positioned in data coordinates.
// One instance = 6 vertices (two triangles); the kind selects how the quad is built.

struct View {
    // data rectangle shown: x0, x1, y0, y1
    rect: vec4<f32>,
    // viewport size in pixels (x, y), unused, unused
    size: vec4<f32>,
};

@group(0) @binding(0) var<uniform> view: View;

struct Instance {
    @location(0) a: vec2<f32>,
    @location(1) b: vec2<f32>,
    @location(2) color: vec4<f32>,
    // kind (0 rect, 1 segment, 2 disc, 3 ring, 4 band), then width px, radius px (segment,
    // disc, ring) or the upper edge's heights at a and b (band)
    @location(3) params: vec4<f32>,
};

struct VsOut {
    @builtin(position) pos: vec4<f32>,
    @location(0) color: vec4<f32>,
    // local coordinates for discs (-1..1) and the radius in pixels
    @location(1) local: vec2<f32>,
    @location(2) @interpolate(flat) kind_radius: vec2<f32>,
};

fn to_ndc(p: vec2<f32>) -> vec2<f32> {
    let u = (p.x - view.rect.x) / (view.rect.y - view.rect.x);
    let v = (p.y - view.rect.z) / (view.rect.w - view.rect.z);
    return vec2<f32>(2.0 * u - 1.0, 2.0 * v - 1.0);
}

// NDC offset of a pixel-space vector.
fn px_to_ndc(d: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(2.0 * d.x / view.size.x, 2.0 * d.y / view.size.y);
}

@vertex
fn vs_main(@builtin(vertex_index) vi: u32, inst: Instance) -> VsOut {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, 1.0),
    );
    let c = corners[vi % 6u];
    let kind = inst.params.x;
    var out: VsOut;
    out.color = inst.color;
    out.local = c;
    out.kind_radius = vec2<f32>(kind, inst.params.z);
    var ndc: vec2<f32>;
    if (kind < 0.5) {
        // rectangle with corners a, b
        let lo = to_ndc(min(inst.a, inst.b));
        let hi = to_ndc(max(inst.a, inst.b));
        ndc = mix(lo, hi, 0.5 * (c + vec2<f32>(1.0, 1.0)));
    } else if (kind < 1.5) {
        // segment a -> b, `width` pixels wide
        let pa = to_ndc(inst.a);
        let pb = to_ndc(inst.b);
        let dpx = (pb - pa) * view.size.xy * 0.5;
        let len = max(length(dpx), 1e-6);
        let dir = dpx / len;
        let normal = vec2<f32>(-dir.y, dir.x) * 0.5 * inst.params.y;
        let along = 0.5 * (c.x + 1.0);
        ndc = mix(pa, pb, along) + px_to_ndc(normal * c.y);
    } else if (kind > 3.5) {
        // band: x from a.x to b.x, the lower edge from a.y to b.y, the upper from params.y
        // to params.z
        let f = 0.5 * (c.x + 1.0);
        let x = mix(inst.a.x, inst.b.x, f);
        let lo = mix(inst.a.y, inst.b.y, f);
        let hi = mix(inst.params.y, inst.params.z, f);
        ndc = to_ndc(vec2<f32>(x, mix(lo, hi, 0.5 * (c.y + 1.0))));
    } else {
        // disc or ring centred at a, radius in pixels (one pixel of margin for the edge)
        let r = inst.params.z + 1.0;
        ndc = to_ndc(inst.a) + px_to_ndc(c * r);
        out.local = c * r;
    }
    out.pos = vec4<f32>(ndc, 0.0, 1.0);
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    let kind = in.kind_radius.x;
    if (kind < 1.5 || kind > 3.5) {
        return in.color;
    }
    let r = in.kind_radius.y;
    let d = length(in.local);
    // coverage of the disc edge over one pixel
    var alpha = clamp(r + 0.5 - d, 0.0, 1.0);
    if (kind > 2.5) {
        // ring: a 1.5 px outline
        alpha = alpha * clamp(d - (r - 1.5) + 0.5, 0.0, 1.0);
    }
    if (alpha <= 0.0) {
        discard;
    }
    return vec4<f32>(in.color.rgb, in.color.a * alpha);
}
