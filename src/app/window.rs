//! The desktop window: winit's event loop, a wgpu surface and egui-winit input. Frames are
//! painted with the same UI and renderer as the headless mode.

use super::headless::{AppError, serve_screenshot, setup_context};
use super::ui::app_ui;
use super::{Execution, HipsoApp};
use crate::core::config::Config;
use crate::render::bridge::{UiRenderer, paint_frame};
use crate::render::{Gpu, RenderError};
use std::sync::Arc;
use std::time::Instant;
use winit::application::ApplicationHandler;
use winit::event::{StartCause, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::window::{Window, WindowId};

struct Running {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    /// `config.format` is also the format of egui's and the panels' pipelines.
    config: wgpu::SurfaceConfiguration,
    gpu: Gpu,
    egui: UiRenderer,
    state: egui_winit::State,
}

struct Shell {
    app: HipsoApp,
    running: Option<Running>,
    error: Option<AppError>,
    last: Instant,
    /// When egui asked to be painted again (a tooltip's delay), if it did.
    repaint_at: Option<Instant>,
}

fn start(event_loop: &ActiveEventLoop, app: &HipsoApp) -> Result<Running, AppError> {
    let attrs = Window::default_attributes()
        .with_title("hipso")
        .with_inner_size(winit::dpi::LogicalSize::new(1280.0, 800.0));
    let window = Arc::new(
        event_loop
            .create_window(attrs)
            .map_err(|e| RenderError::Surface(e.to_string()))?,
    );
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends =
        wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY | wgpu::Backends::GL);
    let instance = wgpu::Instance::new(desc);
    let surface = instance
        .create_surface(window.clone())
        .map_err(|e| RenderError::Surface(e.to_string()))?;
    let gpu = Gpu::with_instance(instance, Some(&surface))?;
    let caps = surface.get_capabilities(&gpu.adapter);
    let format = caps
        .formats
        .iter()
        .copied()
        .find(|f| !f.is_srgb())
        .or_else(|| caps.formats.first().copied())
        .ok_or_else(|| RenderError::Surface("the surface supports no format".into()))?;
    let size = window.inner_size();
    let mut config = surface
        .get_default_config(&gpu.adapter, size.width.max(1), size.height.max(1))
        .ok_or_else(|| RenderError::Surface("the adapter cannot present to this window".into()))?;
    config.format = format;
    config.present_mode = wgpu::PresentMode::AutoVsync;
    surface.configure(&gpu.device, &config);
    let egui = UiRenderer::new(&gpu.device, format);
    let ctx = egui::Context::default();
    setup_context(&ctx);
    ctx.set_pixels_per_point(window.scale_factor() as f32);
    let state = egui_winit::State::new(
        ctx.clone(),
        egui::ViewportId::ROOT,
        &window,
        Some(window.scale_factor() as f32),
        None,
        None,
    );
    let w = window.clone();
    app.set_waker(Arc::new(move || w.request_redraw()));
    Ok(Running {
        window,
        surface,
        config,
        gpu,
        egui,
        state,
    })
}

impl ApplicationHandler for Shell {
    fn new_events(&mut self, _event_loop: &ActiveEventLoop, cause: StartCause) {
        if let StartCause::ResumeTimeReached { .. } = cause {
            self.repaint_at = None;
            if let Some(r) = &self.running {
                r.window.request_redraw();
            }
        }
    }

    /// Idle means idle: wait for input, a job's reply or egui's own deadline; draw nothing in
    /// between.
    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        match self.repaint_at {
            Some(t) => event_loop.set_control_flow(ControlFlow::WaitUntil(t)),
            None => event_loop.set_control_flow(ControlFlow::Wait),
        }
    }

    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.running.is_some() {
            return;
        }
        match start(event_loop, &self.app) {
            Ok(r) => {
                self.app.adapter = r.gpu.describe();
                self.running = Some(r);
            }
            Err(e) => {
                self.error = Some(e);
                event_loop.exit();
            }
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let Some(r) = &mut self.running else { return };
        let response = r.state.on_window_event(&r.window, &event);
        // egui-winit asks to repaint after a redraw too; honouring that would draw forever.
        let redraw = matches!(event, WindowEvent::RedrawRequested);
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => {
                r.config.width = size.width.max(1);
                r.config.height = size.height.max(1);
                r.surface.configure(&r.gpu.device, &r.config);
                r.window.request_redraw();
            }
            WindowEvent::RedrawRequested => {
                let start = Instant::now();
                let dt = self.last.elapsed().as_secs_f64().min(0.1);
                self.last = Instant::now();
                self.app.poll();
                self.app.advance(dt);
                let raw = r.state.take_egui_input(&r.window);
                let ctx = r.state.egui_ctx().clone();
                let out = ctx.run_ui(raw, |ui| app_ui(&mut self.app, ui));
                r.state
                    .handle_platform_output(&r.window, out.platform_output.clone());
                let size = [r.config.width, r.config.height];
                let delay = out
                    .viewport_output
                    .get(&egui::ViewportId::ROOT)
                    .map(|v| v.repaint_delay);
                let shapes_only = egui::FullOutput {
                    shapes: out.shapes.clone(),
                    pixels_per_point: out.pixels_per_point,
                    ..Default::default()
                };
                match r.surface.get_current_texture() {
                    wgpu::CurrentSurfaceTexture::Success(frame)
                    | wgpu::CurrentSurfaceTexture::Suboptimal(frame) => {
                        let view = frame
                            .texture
                            .create_view(&wgpu::TextureViewDescriptor::default());
                        paint_frame(&r.gpu, &mut r.egui, &ctx, out, size, &view);
                        r.gpu.queue.present(frame);
                        // Let wgpu reclaim what finished frames used (staging memory), so a
                        // long session stays flat.
                        let _ = r.gpu.device.poll(wgpu::PollType::Poll);
                    }
                    _ => {
                        r.surface.configure(&r.gpu.device, &r.config);
                    }
                }
                // After the frame, whose texture updates are then uploaded: the same shapes,
                // off-screen in the surface's format.
                serve_screenshot(
                    &mut self.app,
                    &r.gpu,
                    &mut r.egui,
                    r.config.format,
                    &ctx,
                    &shapes_only,
                    size,
                );
                self.app.frame_ms = start.elapsed().as_secs_f64() * 1e3;
                // Only playback, or egui itself, asks for the next frame; replies wake the
                // window through the waker.
                match delay {
                    _ if self.app.wants_frames() => r.window.request_redraw(),
                    Some(d) if d.is_zero() => r.window.request_redraw(),
                    Some(d) if d < std::time::Duration::from_secs(3600) => {
                        self.repaint_at = Some(Instant::now() + d);
                    }
                    _ => {}
                }
            }
            _ => {}
        }
        if response.repaint && !redraw {
            r.window.request_redraw();
        }
    }
}

/// Why no window can open here, when that is known before trying: on Linux and the BSDs a
/// window needs an X11 or a Wayland display.
fn missing_display() -> Option<String> {
    if !cfg!(all(
        unix,
        not(target_os = "macos"),
        not(target_os = "android")
    )) {
        return None;
    }
    let set = |k: &str| std::env::var_os(k).is_some_and(|v| !v.is_empty());
    if set("DISPLAY") || set("WAYLAND_DISPLAY") {
        None
    } else {
        Some("neither DISPLAY nor WAYLAND_DISPLAY is set".into())
    }
}

/// "cannot connect to DISPLAY=:0" (or WAYLAND_DISPLAY), for a display that is set but does
/// not answer.
fn display_named() -> String {
    let vars: Vec<String> = ["WAYLAND_DISPLAY", "DISPLAY"]
        .iter()
        .filter_map(|k| {
            std::env::var(k)
                .ok()
                .filter(|v| !v.is_empty())
                .map(|v| format!("{k}={v}"))
        })
        .collect();
    if vars.is_empty() {
        "cannot connect to a display".into()
    } else {
        format!("cannot connect to {}", vars.join(" or "))
    }
}

/// Open the window and run until it closes.
pub fn run(config: Config) -> Result<(), AppError> {
    if let Some(why) = missing_display() {
        return Err(AppError::NoDisplay(why));
    }
    // winit's own error names its source file; the display the user set says more.
    let event_loop = EventLoop::new().map_err(|_| AppError::NoDisplay(display_named()))?;
    let app = HipsoApp::new(config, Execution::Background)?;
    let mut shell = Shell {
        app,
        running: None,
        error: None,
        last: Instant::now(),
        repaint_at: None,
    };
    event_loop
        .run_app(&mut shell)
        .map_err(|e| RenderError::Surface(e.to_string()))?;
    match shell.error {
        Some(e) => Err(e),
        None => Ok(()),
    }
}
