//! What a panel draws, as plain data: a data-space view rectangle, a list of instanced
//! primitives and an optional heat map. Built by the app, consumed by [`super::panel`]; nothing
//! here touches the GPU, so scenes can be built (and tested) anywhere.

use bytemuck::{Pod, Zeroable};
use std::sync::Arc;

/// One instance of `shaders/prims.wgsl`. Layout matches the shader's `Instance`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct Prim {
    pub a: [f32; 2],
    pub b: [f32; 2],
    pub color: [f32; 4],
    /// kind (0 rect, 1 segment, 2 disc, 3 ring, 4 band), then per kind: width px, radius px
    /// (segment, disc, ring), or the upper edge's two heights (band).
    pub params: [f32; 4],
}

pub type Rgba = [f32; 4];

/// One vertex of `shaders/lines.wgsl`: a one-pixel line list, two vertices a segment.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct LineVertex {
    pub pos: [f32; 2],
    pub color: [f32; 4],
}

impl Prim {
    pub fn rect(a: [f32; 2], b: [f32; 2], color: Rgba) -> Self {
        Prim {
            a,
            b,
            color,
            params: [0.0, 0.0, 0.0, 0.0],
        }
    }
    pub fn segment(a: [f32; 2], b: [f32; 2], width_px: f32, color: Rgba) -> Self {
        Prim {
            a,
            b,
            color,
            params: [1.0, width_px, 0.0, 0.0],
        }
    }
    pub fn disc(c: [f32; 2], radius_px: f32, color: Rgba) -> Self {
        Prim {
            a: c,
            b: c,
            color,
            params: [2.0, 0.0, radius_px, 0.0],
        }
    }
    pub fn ring(c: [f32; 2], radius_px: f32, color: Rgba) -> Self {
        Prim {
            a: c,
            b: c,
            color,
            params: [3.0, 0.0, radius_px, 0.0],
        }
    }
    /// A filled band between two samples `[x, lo, hi]` of an envelope: the quadrilateral with
    /// corners (x0, lo0), (x1, lo1), (x1, hi1), (x0, hi0).
    pub fn band(from: [f32; 3], to: [f32; 3], color: Rgba) -> Self {
        Prim {
            a: [from[0], from[1]],
            b: [to[0], to[1]],
            color,
            params: [4.0, from[2], to[2], 0.0],
        }
    }
}

/// A cost surface: `values` row-major from the bottom row (y0) up, each in [0, 1], or
/// negative for an unstable loop.
#[derive(Clone, Debug, PartialEq)]
pub struct Heatmap {
    pub width: u32,
    pub height: u32,
    pub values: Vec<f32>,
    /// Data rectangle covered: x0, x1, y0, y1.
    pub extent: [f32; 4],
    /// The costs at the two ends of the colour scale (values 0 and 1; the scale is
    /// logarithmic between them), for its key; None when no cost is finite.
    pub cost_range: Option<[f64; 2]>,
    /// Bumped whenever `values` change, so the GPU copy is refreshed only then.
    pub version: u64,
}

/// Drawn in this order: the heat map, `prims[..lines_at]`, the lines, the other prims.
#[derive(Clone, Debug, Default)]
pub struct Scene {
    /// Data rectangle mapped onto the panel: x0, x1, y0, y1.
    pub view: [f32; 4],
    pub heatmap: Option<Arc<Heatmap>>,
    pub prims: Vec<Prim>,
    /// One-pixel lines, as pairs of vertices.
    pub lines: Vec<LineVertex>,
    /// How many prims are drawn before the lines.
    pub lines_at: usize,
}

impl Scene {
    pub fn new(view: [f32; 4]) -> Self {
        Scene {
            view,
            heatmap: None,
            prims: Vec::new(),
            lines: Vec::new(),
            lines_at: 0,
        }
    }
    /// A one-pixel polyline (the lines layer).
    pub fn thin_polyline(&mut self, pts: &[[f32; 2]], color: Rgba) {
        for w in pts.windows(2) {
            if w[0].iter().chain(w[1].iter()).all(|v| v.is_finite()) {
                self.lines.push(LineVertex { pos: w[0], color });
                self.lines.push(LineVertex { pos: w[1], color });
            }
        }
    }
    /// The lines are drawn after the prims pushed so far.
    pub fn lines_here(&mut self) {
        self.lines_at = self.prims.len();
    }
    pub fn push(&mut self, p: Prim) {
        self.prims.push(p);
    }
    /// A polyline as segments.
    pub fn polyline(&mut self, pts: &[[f32; 2]], width_px: f32, color: Rgba) {
        for w in pts.windows(2) {
            if w[0].iter().chain(w[1].iter()).all(|v| v.is_finite()) {
                self.prims.push(Prim::segment(w[0], w[1], width_px, color));
            }
        }
    }
    /// A rectangle outline as four segments.
    pub fn outline(&mut self, a: [f32; 2], b: [f32; 2], width_px: f32, color: Rgba) {
        let c = [
            [a[0], a[1]],
            [b[0], a[1]],
            [b[0], b[1]],
            [a[0], b[1]],
            [a[0], a[1]],
        ];
        self.polyline(&c, width_px, color);
    }
}
