//! Device creation with clear errors, off-screen targets and read-back to an RGBA image.

use std::sync::mpsc::channel;
use std::time::Duration;

/// Format of off-screen targets and the preferred window format: non-sRGB, as egui expects.
pub const OFFSCREEN_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(
        "no GPU adapter found ({0}); on Linux install a Vulkan driver, e.g. `apt-get install mesa-vulkan-drivers` (software, lavapipe)"
    )]
    NoAdapter(String),
    #[error("cannot open the GPU device: {0}")]
    Device(String),
    #[error("GPU read-back failed: {0}")]
    Readback(String),
    #[error("window surface: {0}")]
    Surface(String),
    #[error("cannot write {path}: {reason}")]
    Write { path: String, reason: String },
}

pub struct Gpu {
    pub instance: wgpu::Instance,
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
}

impl Gpu {
    /// A device with no surface. `WGPU_BACKEND=vulkan|gl` picks the backend; by default
    /// Vulkan is tried first, then any backend, so renders (and snapshots) come from the same
    /// backend wherever Vulkan exists.
    pub fn headless() -> Result<Self, RenderError> {
        let attempt = |backends: wgpu::Backends| {
            let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
            desc.backends = backends;
            Self::with_instance(wgpu::Instance::new(desc), None)
        };
        match wgpu::Backends::from_env() {
            Some(b) => attempt(b),
            None => attempt(wgpu::Backends::VULKAN).or_else(|_| attempt(wgpu::Backends::all())),
        }
    }

    pub fn with_instance(
        instance: wgpu::Instance,
        surface: Option<&wgpu::Surface<'_>>,
    ) -> Result<Self, RenderError> {
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: surface,
            ..Default::default()
        }))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("hipso"),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        Ok(Gpu {
            instance,
            adapter,
            device,
            queue,
        })
    }

    /// "name (backend, device type)" for reports.
    pub fn describe(&self) -> String {
        let i = self.adapter.get_info();
        format!("{} ({:?}, {:?})", i.name, i.backend, i.device_type)
    }
}

/// A texture to render into and copy back, with its read-back buffer (both reused when the
/// target renders frame after frame).
pub struct Offscreen {
    pub texture: wgpu::Texture,
    pub view: wgpu::TextureView,
    pub width: u32,
    pub height: u32,
    pub format: wgpu::TextureFormat,
    readback: wgpu::Buffer,
}

/// Bytes per row of a read-back copy: wgpu aligns rows to 256 bytes.
fn padded_row(width: u32) -> usize {
    let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT as usize;
    (width as usize * 4).div_ceil(align) * align
}

/// Whether `format` stores its channels blue first (read-back swaps them to RGBA).
fn is_bgra(format: wgpu::TextureFormat) -> bool {
    matches!(
        format,
        wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb
    )
}

impl Offscreen {
    /// A target in `format`, which must be the format the pipelines drawing into it were built
    /// for (egui's renderer and the panels): the window's surface format for a screenshot.
    /// Only 8-bit RGBA and BGRA formats can be read back.
    pub fn new(
        gpu: &Gpu,
        width: u32,
        height: u32,
        format: wgpu::TextureFormat,
    ) -> Result<Self, RenderError> {
        use wgpu::TextureFormat as F;
        if !matches!(
            format,
            F::Rgba8Unorm | F::Rgba8UnormSrgb | F::Bgra8Unorm | F::Bgra8UnormSrgb
        ) {
            return Err(RenderError::Readback(format!(
                "cannot read back a {format:?} target (8-bit RGBA or BGRA only)"
            )));
        }
        let texture = gpu.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("hipso offscreen"),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        let readback = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("hipso readback"),
            size: (padded_row(width) * height as usize) as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(Offscreen {
            texture,
            view,
            width,
            height,
            format,
            readback,
        })
    }

    /// Copy the texture to an RGBA image (blocking), swapping blue and red for BGRA targets.
    pub fn read(&self, gpu: &Gpu) -> Result<image::RgbaImage, RenderError> {
        let unpadded = self.width as usize * 4;
        let padded = padded_row(self.width);
        let buffer = &self.readback;
        let mut enc = gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("readback"),
            });
        enc.copy_texture_to_buffer(
            self.texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded as u32),
                    rows_per_image: None,
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
        let idx = gpu.queue.submit(std::iter::once(enc.finish()));
        let slice = buffer.slice(..);
        let (tx, rx) = channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        gpu.device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(idx),
                timeout: Some(Duration::from_secs(30)),
            })
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| RenderError::Readback(e.to_string()))?
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let data = slice
            .get_mapped_range()
            .map_err(|e| RenderError::Readback(format!("{e:?}")))?;
        let mut out = Vec::with_capacity(unpadded * self.height as usize);
        for row in data.chunks_exact(padded) {
            out.extend_from_slice(&row[..unpadded]);
        }
        drop(data);
        buffer.unmap();
        if is_bgra(self.format) {
            for px in out.chunks_exact_mut(4) {
                px.swap(0, 2);
            }
        }
        image::RgbaImage::from_raw(self.width, self.height, out)
            .ok_or_else(|| RenderError::Readback("image size mismatch".into()))
    }
}
