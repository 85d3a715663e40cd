//! The one bridge between egui and our renderer: a paint callback that prepares and draws a
//! panel through the [`PanelRenderer`] stored in egui-wgpu's callback resources, and the
//! function that renders a whole egui frame into a texture view (window or off-screen): egui's
//! meshes through our [`MeshPainter`], the panels through egui-wgpu's callbacks.

use super::gpu::{Gpu, Offscreen, RenderError};
use super::panel::PanelRenderer;
use super::scene::Scene;
use super::ui_mesh::MeshPainter;
use std::sync::Arc;

/// The frame's clear colour: egui's dark panel fill (gray 27), so panels need no fill.
pub const CLEAR: wgpu::Color = wgpu::Color {
    r: 27.0 / 255.0,
    g: 27.0 / 255.0,
    b: 27.0 / 255.0,
    a: 1.0,
};

/// Draws `scene` as panel `id` inside an egui rect.
pub struct PanelCallback {
    pub id: u64,
    pub scene: Arc<Scene>,
    /// Size of the panel's rect in points.
    pub size_points: [f32; 2],
}

impl egui_wgpu::CallbackTrait for PanelCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        screen: &egui_wgpu::ScreenDescriptor,
        _encoder: &mut wgpu::CommandEncoder,
        resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        if let Some(r) = resources.get_mut::<PanelRenderer>() {
            let ppp = screen.pixels_per_point;
            r.prepare(
                device,
                queue,
                self.id,
                &self.scene,
                [self.size_points[0] * ppp, self.size_points[1] * ppp],
            );
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &egui_wgpu::CallbackResources,
    ) {
        // Missing resources means setup failed earlier and was reported there; draw nothing.
        if let Some(r) = resources.get::<PanelRenderer>() {
            r.paint(pass, self.id);
        }
    }
}

/// An egui paint callback shape for a panel.
pub fn panel_shape(rect: egui::Rect, id: u64, scene: Arc<Scene>) -> egui::Shape {
    egui::Shape::Callback(egui_wgpu::Callback::new_paint_callback(
        rect,
        PanelCallback {
            id,
            scene,
            size_points: [rect.width(), rect.height()],
        },
    ))
}

/// An egui renderer for `format` with our panel renderer registered in its resources.
pub fn egui_renderer(device: &wgpu::Device, format: wgpu::TextureFormat) -> egui_wgpu::Renderer {
    // No MSAA and no dithering: frames are byte-identical run to run. egui's "predictable"
    // manual texture filtering is left off: on a software rasteriser it costs more than the
    // whole rest of the frame, and lavapipe's own filtering is deterministic.
    let options = egui_wgpu::RendererOptions {
        msaa_samples: 1,
        depth_stencil_format: None,
        dithering: false,
        predictable_texture_filtering: false,
    };
    let mut r = egui_wgpu::Renderer::new(device, format, options);
    r.callback_resources
        .insert(PanelRenderer::new(device, format));
    r
}

/// What draws a whole egui frame: egui-wgpu's renderer (textures and the panels' callbacks)
/// and our mesh painter (everything else), built for one colour format.
pub struct UiRenderer {
    pub egui: egui_wgpu::Renderer,
    meshes: MeshPainter,
}

impl UiRenderer {
    pub fn new(device: &wgpu::Device, format: wgpu::TextureFormat) -> Self {
        UiRenderer {
            egui: egui_renderer(device, format),
            meshes: MeshPainter::new(device, format),
        }
    }
}

/// Upload egui's texture changes (always drained, or a debug build panics), tessellate and
/// draw a frame into `view`.
pub fn paint_frame(
    gpu: &Gpu,
    renderer: &mut UiRenderer,
    ctx: &egui::Context,
    output: egui::FullOutput,
    size_px: [u32; 2],
    view: &wgpu::TextureView,
) {
    let egui::FullOutput {
        mut textures_delta,
        shapes,
        pixels_per_point,
        ..
    } = output;
    for (id, deltas) in textures_delta.set.drain() {
        for delta in &deltas {
            renderer
                .egui
                .update_texture(&gpu.device, &gpu.queue, id, delta);
        }
    }
    let jobs = ctx.tessellate(shapes, pixels_per_point);
    let screen = egui_wgpu::ScreenDescriptor {
        size_in_pixels: size_px,
        pixels_per_point,
    };
    let mut enc = gpu
        .device
        .create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("egui frame"),
        });
    let callbacks: Vec<egui::ClippedPrimitive> = jobs
        .iter()
        .filter(|j| matches!(j.primitive, egui::epaint::Primitive::Callback(_)))
        .cloned()
        .collect();
    let extra =
        renderer
            .egui
            .update_buffers(&gpu.device, &gpu.queue, &mut enc, &callbacks, &screen);
    renderer
        .meshes
        .prepare(&gpu.device, &gpu.queue, &jobs, &renderer.egui, &screen);
    {
        let mut pass = enc
            .begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("egui frame"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(CLEAR),
                        store: wgpu::StoreOp::Store,
                    },
                    depth_slice: None,
                })],
                ..Default::default()
            })
            .forget_lifetime();
        renderer
            .meshes
            .paint(&mut pass, &jobs, &renderer.egui, &screen);
    }
    gpu.queue
        .submit(extra.into_iter().chain(std::iter::once(enc.finish())));
    for id in textures_delta.free.drain() {
        renderer.egui.free_texture(&id);
        renderer.meshes.free_texture(&id);
    }
}

/// A whole egui frame rendered off-screen and read back as RGBA. `format` is the format
/// `renderer` (and its panel pipelines) were built for: a render pass must use the colour
/// format of its pipelines.
pub fn render_offscreen(
    gpu: &Gpu,
    renderer: &mut UiRenderer,
    format: wgpu::TextureFormat,
    ctx: &egui::Context,
    output: egui::FullOutput,
    size_px: [u32; 2],
) -> Result<image::RgbaImage, RenderError> {
    render_into(gpu, renderer, format, ctx, output, size_px, &mut None)
}

/// As [`render_offscreen`], into `target` (kept between frames), made or remade when the
/// size or format changes.
pub fn render_into(
    gpu: &Gpu,
    renderer: &mut UiRenderer,
    format: wgpu::TextureFormat,
    ctx: &egui::Context,
    output: egui::FullOutput,
    size_px: [u32; 2],
    target: &mut Option<Offscreen>,
) -> Result<image::RgbaImage, RenderError> {
    let fits = |t: &Offscreen| [t.width, t.height] == size_px && t.format == format;
    let t = match target.take() {
        Some(t) if fits(&t) => t,
        _ => Offscreen::new(gpu, size_px[0], size_px[1], format)?,
    };
    paint_frame(gpu, renderer, ctx, output, size_px, &t.view);
    let img = t.read(gpu);
    *target = Some(t);
    img
}
