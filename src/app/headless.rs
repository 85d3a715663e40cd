//! `hipso render`: the window's own UI and panels, rendered off-screen through wgpu to PNG.
//! Deterministic: jobs run synchronously, the simulation time per frame is fixed, no MSAA.

use super::ui::app_ui;
use super::{Execution, HipsoApp, View};
use crate::core::config::Config;
use crate::render::bridge::{UiRenderer, render_into, render_offscreen};
use crate::render::gpu::OFFSCREEN_FORMAT;
use crate::render::{Gpu, RenderError};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Simulated seconds between animation frames.
pub const FRAME_DT: f64 = 1.0 / 30.0;

#[derive(Debug, thiserror::Error)]
pub enum AppError {
    #[error(transparent)]
    Core(#[from] crate::core::error::HipsoError),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(
        "no display was found ({0}); the window needs one, but `hipso render --view all --out DIR` draws the app's views to PNG files and `hipso design` runs the design without one"
    )]
    NoDisplay(String),
}

/// A fixed look, so snapshots do not depend on the desktop's theme.
pub fn setup_context(ctx: &egui::Context) {
    ctx.set_theme(egui::Theme::Dark);
    ctx.set_pixels_per_point(1.0);
    // Panels are not filled: the frame is cleared to the panel colour instead
    // (render::bridge::CLEAR). On a software rasteriser each full-window fill layer costs
    // tens of milliseconds.
    let mut visuals = egui::Visuals::dark();
    visuals.panel_fill = egui::Color32::TRANSPARENT;
    ctx.set_visuals_of(egui::Theme::Dark, visuals);
}

/// The raw input of a frame of `size` at `time` with no events.
pub fn raw_input(size: [u32; 2], time: f64) -> egui::RawInput {
    raw_input_with(size, time, Vec::new())
}

/// The raw input of a frame of `size` at `time` with `events` (keys, pointer).
pub fn raw_input_with(size: [u32; 2], time: f64, events: Vec<egui::Event>) -> egui::RawInput {
    egui::RawInput {
        events,
        screen_rect: Some(egui::Rect::from_min_size(
            egui::Pos2::ZERO,
            egui::vec2(size[0] as f32, size[1] as f32),
        )),
        time: Some(time),
        predicted_dt: FRAME_DT as f32,
        ..Default::default()
    }
}

/// A headless app on the given configuration, with the design and the views computed.
pub fn headless_app(config: Config, view: View) -> Result<HipsoApp, AppError> {
    let mut app = HipsoApp::new(config, Execution::Blocking)?;
    app.apply(super::Command::SetView(view));
    app.animation.playing = false;
    Ok(app)
}

/// Put the app at frame `k`: the animation time and the swarm iteration it shows.
pub fn set_frame(app: &mut HipsoApp, k: usize) {
    app.animation.time = k as f64 * FRAME_DT;
    let n = app.swarm.history.len();
    if n > 0 {
        // Frame 0 shows the final iteration when rendering one frame, else step through.
        app.swarm.iteration = k.min(n - 1);
    }
    app.request_heatmap();
}

/// Render the shapes of a frame already painted (its textures uploaded) off-screen again, in
/// the renderer's own `format`, and read it back: the window's screenshot.
pub fn screenshot_image(
    gpu: &Gpu,
    renderer: &mut UiRenderer,
    format: wgpu::TextureFormat,
    ctx: &egui::Context,
    painted: &egui::FullOutput,
    size: [u32; 2],
) -> Result<image::RgbaImage, AppError> {
    let again = egui::FullOutput {
        shapes: painted.shapes.clone(),
        pixels_per_point: painted.pixels_per_point,
        ..Default::default()
    };
    Ok(render_offscreen(gpu, renderer, format, ctx, again, size)?)
}

/// Serve a screenshot the UI asked for during the frame `painted`: render, save, and report
/// in the status bar. The window and the headless renderer share it.
pub fn serve_screenshot(
    app: &mut HipsoApp,
    gpu: &Gpu,
    renderer: &mut UiRenderer,
    format: wgpu::TextureFormat,
    ctx: &egui::Context,
    painted: &egui::FullOutput,
    size: [u32; 2],
) {
    let Some(path) = app.take_screenshot_request() else {
        return;
    };
    // The frame is read back here; the worker encodes and writes it, and says so.
    match screenshot_image(gpu, renderer, format, ctx, painted, size) {
        Ok(img) => app.save_screenshot(img, &path),
        Err(e) => app.say(format!("screenshot failed: {e}")),
    }
}

pub struct Renderer {
    pub gpu: Gpu,
    egui: UiRenderer,
    format: wgpu::TextureFormat,
    ctx: egui::Context,
    /// The off-screen target frames are drawn into, kept while the size stays.
    target: Option<crate::render::Offscreen>,
    /// When egui asked for the next frame after the last one (`Duration::MAX`: never, until
    /// input arrives); the window schedules its redraws by it.
    pub repaint_delay: std::time::Duration,
}

impl Renderer {
    pub fn new() -> Result<Self, AppError> {
        Self::with_format(OFFSCREEN_FORMAT)
    }

    /// A renderer whose pipelines target `format` (a window's surface is often BGRA).
    pub fn with_format(format: wgpu::TextureFormat) -> Result<Self, AppError> {
        let gpu = Gpu::headless()?;
        let egui = UiRenderer::new(&gpu.device, format);
        let ctx = egui::Context::default();
        setup_context(&ctx);
        Ok(Renderer {
            gpu,
            egui,
            format,
            ctx,
            target: None,
            repaint_delay: std::time::Duration::MAX,
        })
    }

    /// One frame of the app's UI. The UI runs twice, so layouts that size themselves from the
    /// previous pass settle; both passes' texture updates are applied.
    pub fn frame(
        &mut self,
        app: &mut HipsoApp,
        size: [u32; 2],
        time: f64,
    ) -> Result<image::RgbaImage, AppError> {
        self.frame_with_events(app, size, time, Vec::new())
    }

    /// One pass of the UI, as the window runs it, rendered and read back (so the frame is
    /// complete when this returns): the frame a user sees after a change.
    pub fn frame_once(
        &mut self,
        app: &mut HipsoApp,
        size: [u32; 2],
        time: f64,
    ) -> Result<image::RgbaImage, AppError> {
        app.adapter = self.gpu.describe();
        let out = self.ctx.run_ui(raw_input(size, time), |ui| app_ui(app, ui));
        self.render(out, size)
    }

    /// `out` rendered into the kept target and read back.
    fn render(
        &mut self,
        out: egui::FullOutput,
        size: [u32; 2],
    ) -> Result<image::RgbaImage, AppError> {
        let t = &mut self.target;
        Ok(render_into(
            &self.gpu,
            &mut self.egui,
            self.format,
            &self.ctx,
            out,
            size,
            t,
        )?)
    }

    /// As [`Renderer::frame`], with input `events` given to the first pass. A screenshot asked
    /// for in the frame is served as the window serves it.
    pub fn frame_with_events(
        &mut self,
        app: &mut HipsoApp,
        size: [u32; 2],
        time: f64,
        events: Vec<egui::Event>,
    ) -> Result<image::RgbaImage, AppError> {
        app.adapter = self.gpu.describe();
        let mut first = self
            .ctx
            .run_ui(raw_input_with(size, time, events), |ui| app_ui(app, ui));
        let mut out = self.ctx.run_ui(raw_input(size, time), |ui| app_ui(app, ui));
        self.repaint_delay = out
            .viewport_output
            .get(&egui::ViewportId::ROOT)
            .map_or(std::time::Duration::MAX, |v| v.repaint_delay);
        let mut deltas = std::mem::take(&mut first.textures_delta);
        deltas.append(std::mem::take(&mut out.textures_delta));
        out.textures_delta = deltas;
        let shapes_only = egui::FullOutput {
            shapes: out.shapes.clone(),
            pixels_per_point: out.pixels_per_point,
            ..Default::default()
        };
        let img = self.render(out, size)?;
        serve_screenshot(
            app,
            &self.gpu,
            &mut self.egui,
            self.format,
            &self.ctx,
            &shapes_only,
            size,
        );
        Ok(img)
    }
}

pub struct RenderReport {
    pub adapter: String,
    pub files: Vec<PathBuf>,
    /// The first frame, which also builds pipelines and uploads the font atlas.
    pub first_frame_ms: f64,
    /// Mean of the later frames (the first one's time when only one is rendered).
    pub ms_per_frame: f64,
}

/// Render `frames` frames of `view` into `out`.
pub fn render_to_dir(
    config: Config,
    view: View,
    frames: usize,
    size: [u32; 2],
    out: &Path,
) -> Result<RenderReport, AppError> {
    std::fs::create_dir_all(out).map_err(|e| RenderError::Write {
        path: out.display().to_string(),
        reason: e.to_string(),
    })?;
    let mut r = Renderer::new()?;
    let mut app = headless_app(config, view)?;
    let mut files = Vec::new();
    let mut total = 0.0;
    let mut first_ms = 0.0;
    for k in 0..frames {
        if frames == 1 {
            set_frame(&mut app, usize::MAX);
            app.animation.time = 2.0;
        } else {
            set_frame(&mut app, k);
        }
        let start = Instant::now();
        let img = r.frame(&mut app, size, k as f64 * FRAME_DT)?;
        let took = start.elapsed().as_secs_f64();
        if k == 0 {
            first_ms = took * 1e3;
        } else {
            total += took;
        }
        let path = out.join(if frames == 1 {
            format!("{}.png", view.name())
        } else {
            format!("{}-{k:04}.png", view.name())
        });
        super::save_png(&path, &img).map_err(|reason| RenderError::Write {
            path: path.display().to_string(),
            reason,
        })?;
        files.push(path);
    }
    let ms_per_frame = if frames > 1 {
        1e3 * total / (frames - 1) as f64
    } else {
        first_ms
    };
    Ok(RenderReport {
        adapter: r.gpu.describe(),
        files,
        first_frame_ms: first_ms,
        ms_per_frame,
    })
}
