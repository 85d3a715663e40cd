//! The desktop window: winit's event loop, a wgpu surface and egui-winit input. Frames are
//! painted with the same UI and renderer as the headless mode.

use super::headless::{AppError, setup_context};
use super::ui::app_ui;
use super::{Execution, HipsoApp};
use crate::core::config::Config;
use crate::render::bridge::{egui_renderer, paint_frame, render_offscreen};
use crate::render::{Gpu, RenderError};
use std::sync::Arc;
use std::time::Instant;
use winit::application::ApplicationHandler;
use winit::event::WindowEvent;
use winit::event_loop::{ActiveEventLoop, EventLoop};
use winit::window::{Window, WindowId};

struct Running {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    gpu: Gpu,
    egui: egui_wgpu::Renderer,
    state: egui_winit::State,
}

struct Shell {
    app: HipsoApp,
    running: Option<Running>,
    error: Option<AppError>,
    last: Instant,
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
    let egui = egui_renderer(&gpu.device, format);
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
                if self.app.swarm.playing {
                    self.app.step_swarm(1);
                }
                let raw = r.state.take_egui_input(&r.window);
                let ctx = r.state.egui_ctx().clone();
                let out = ctx.run_ui(raw, |ui| app_ui(&mut self.app, ui));
                r.state
                    .handle_platform_output(&r.window, out.platform_output.clone());
                let size = [r.config.width, r.config.height];
                if let Some(path) = self.app.screenshot_requested.take() {
                    let msg = match render_offscreen(&r.gpu, &mut r.egui, &ctx, out.clone(), size)
                        .map_err(|e| e.to_string())
                        .and_then(|img| crate::app::save_png(std::path::Path::new(&path), &img))
                    {
                        Ok(()) => format!("screenshot saved to {path}"),
                        Err(e) => format!("screenshot failed: {e}"),
                    };
                    self.app.messages.push(msg);
                }
                match r.surface.get_current_texture() {
                    wgpu::CurrentSurfaceTexture::Success(frame)
                    | wgpu::CurrentSurfaceTexture::Suboptimal(frame) => {
                        let view = frame
                            .texture
                            .create_view(&wgpu::TextureViewDescriptor::default());
                        paint_frame(&r.gpu, &mut r.egui, &ctx, out, size, &view);
                        r.gpu.queue.present(frame);
                    }
                    _ => {
                        r.surface.configure(&r.gpu.device, &r.config);
                    }
                }
                self.app.frame_ms = start.elapsed().as_secs_f64() * 1e3;
                if self.app.animation.playing || self.app.swarm.playing {
                    r.window.request_redraw();
                }
            }
            _ => {}
        }
        if response.repaint {
            r.window.request_redraw();
        }
    }
}

/// Open the window and run until it closes.
pub fn run(config: Config) -> Result<(), AppError> {
    let app = HipsoApp::new(config, Execution::Background)?;
    let event_loop = EventLoop::new().map_err(|e| RenderError::Surface(e.to_string()))?;
    let mut shell = Shell {
        app,
        running: None,
        error: None,
        last: Instant::now(),
    };
    event_loop
        .run_app(&mut shell)
        .map_err(|e| RenderError::Surface(e.to_string()))?;
    match shell.error {
        Some(e) => Err(e),
        None => Ok(()),
    }
}
