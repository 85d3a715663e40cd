//! The long-lived renderer of hipso's data panels: three pipelines (instanced primitives, a
//! one-pixel line list, and the heat map), built once per target format, and per-panel GPU buffers refreshed from a
//! [`Scene`] each frame. It draws into whatever render pass it is given: egui's (in the window
//! and in kittest) or an off-screen one (headless), so all three show the same pixels.

use super::scene::{Heatmap, LineVertex, Prim, Scene};
use bytemuck::{Pod, Zeroable};
use std::collections::HashMap;
use wgpu::util::DeviceExt;

pub const PRIMS_WGSL: &str = include_str!("../../shaders/prims.wgsl");
pub const HEATMAP_WGSL: &str = include_str!("../../shaders/heatmap.wgsl");
pub const LINES_WGSL: &str = include_str!("../../shaders/lines.wgsl");

/// Uniforms shared by both shaders (the prims shader reads the first two fields). Padded to
/// WGSL's 16-byte vec4 alignment.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ViewUniform {
    rect: [f32; 4],
    size: [f32; 4],
    extent: [f32; 4],
}

struct HeatGpu {
    texture: wgpu::Texture,
    bind_group: wgpu::BindGroup,
    version: u64,
    dims: (u32, u32),
}

struct PanelGpu {
    uniform: wgpu::Buffer,
    prims_bind_group: wgpu::BindGroup,
    instances: wgpu::Buffer,
    capacity: usize,
    count: u32,
    /// Prims drawn before the lines.
    split: u32,
    lines: wgpu::Buffer,
    line_capacity: usize,
    line_count: u32,
    heat: Option<HeatGpu>,
    show_heat: bool,
}

pub struct PanelRenderer {
    prims_pipeline: wgpu::RenderPipeline,
    lines_pipeline: wgpu::RenderPipeline,
    heat_pipeline: wgpu::RenderPipeline,
    prims_layout: wgpu::BindGroupLayout,
    heat_layout: wgpu::BindGroupLayout,
    panels: HashMap<u64, PanelGpu>,
}

pub(super) fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// A render pipeline of `source`'s `vs_main` and `fs_main` into `format`, with `blend`.
#[allow(clippy::too_many_arguments)]
pub(super) fn pipeline(
    device: &wgpu::Device,
    label: &str,
    source: &str,
    layouts: &[&wgpu::BindGroupLayout],
    buffers: &[Option<wgpu::VertexBufferLayout<'_>>],
    format: wgpu::TextureFormat,
    topology: wgpu::PrimitiveTopology,
    blend: wgpu::BlendState,
) -> wgpu::RenderPipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &layouts.iter().map(|l| Some(*l)).collect::<Vec<_>>(),
        immediate_size: 0,
    });
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(label),
        layout: Some(&pl),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers,
        },
        primitive: wgpu::PrimitiveState {
            topology,
            ..Default::default()
        },
        depth_stencil: None,
        // No MSAA: frames must be byte-identical run to run.
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs_main"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format,
                blend: Some(blend),
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

impl PanelRenderer {
    pub fn new(device: &wgpu::Device, format: wgpu::TextureFormat) -> Self {
        let prims_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("prims"),
            entries: &[uniform_entry(0)],
        });
        let heat_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("heatmap"),
            entries: &[
                uniform_entry(0),
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: false },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
            ],
        });
        let attrs = wgpu::vertex_attr_array![0 => Float32x2, 1 => Float32x2, 2 => Float32x4, 3 => Float32x4];
        let instance_layout = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Prim>() as u64,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &attrs,
        };
        let prims_pipeline = pipeline(
            device,
            "prims",
            PRIMS_WGSL,
            &[&prims_layout],
            &[Some(instance_layout)],
            format,
            wgpu::PrimitiveTopology::TriangleList,
            wgpu::BlendState::ALPHA_BLENDING,
        );
        let line_attrs = wgpu::vertex_attr_array![0 => Float32x2, 1 => Float32x4];
        let line_layout = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<LineVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &line_attrs,
        };
        let lines_pipeline = pipeline(
            device,
            "lines",
            LINES_WGSL,
            &[&prims_layout],
            &[Some(line_layout)],
            format,
            wgpu::PrimitiveTopology::LineList,
            wgpu::BlendState::ALPHA_BLENDING,
        );
        let heat_pipeline = pipeline(
            device,
            "heatmap",
            HEATMAP_WGSL,
            &[&heat_layout],
            &[],
            format,
            wgpu::PrimitiveTopology::TriangleList,
            wgpu::BlendState::ALPHA_BLENDING,
        );
        PanelRenderer {
            prims_pipeline,
            lines_pipeline,
            heat_pipeline,
            prims_layout,
            heat_layout,
            panels: HashMap::new(),
        }
    }

    /// Upload `scene` for panel `id`, drawn into a viewport of `size_px` pixels.
    pub fn prepare(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        id: u64,
        scene: &Scene,
        size_px: [f32; 2],
    ) {
        let extent = scene.heatmap.as_ref().map_or([0.0; 4], |h| h.extent);
        let u = ViewUniform {
            rect: scene.view,
            size: [size_px[0].max(1.0), size_px[1].max(1.0), 0.0, 0.0],
            extent,
        };
        let prims_layout = &self.prims_layout;
        let panel = self.panels.entry(id).or_insert_with(|| {
            let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("panel view"),
                contents: bytemuck::bytes_of(&u),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            });
            let prims_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("prims"),
                layout: prims_layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: uniform.as_entire_binding(),
                }],
            });
            let instances = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("prims instances"),
                size: 64 * std::mem::size_of::<Prim>() as u64,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let lines = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("lines"),
                size: 64 * std::mem::size_of::<LineVertex>() as u64,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            PanelGpu {
                uniform,
                prims_bind_group,
                instances,
                capacity: 64,
                count: 0,
                split: 0,
                lines,
                line_capacity: 64,
                line_count: 0,
                heat: None,
                show_heat: false,
            }
        });
        queue.write_buffer(&panel.uniform, 0, bytemuck::bytes_of(&u));
        if scene.prims.len() > panel.capacity {
            let capacity = scene.prims.len().next_power_of_two();
            panel.instances = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("prims instances"),
                size: (capacity * std::mem::size_of::<Prim>()) as u64,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            panel.capacity = capacity;
        }
        if !scene.prims.is_empty() {
            queue.write_buffer(&panel.instances, 0, bytemuck::cast_slice(&scene.prims));
        }
        panel.count = scene.prims.len() as u32;
        panel.split = scene.lines_at.min(scene.prims.len()) as u32;
        if scene.lines.len() > panel.line_capacity {
            let capacity = scene.lines.len().next_power_of_two();
            panel.lines = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("lines"),
                size: (capacity * std::mem::size_of::<LineVertex>()) as u64,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            panel.line_capacity = capacity;
        }
        if !scene.lines.is_empty() {
            queue.write_buffer(&panel.lines, 0, bytemuck::cast_slice(&scene.lines));
        }
        panel.line_count = scene.lines.len() as u32;
        panel.show_heat = scene.heatmap.is_some();
        if let Some(h) = &scene.heatmap {
            upload_heat(device, queue, &self.heat_layout, panel, h);
        }
    }

    /// Draw panel `id` (prepared earlier this frame) into `pass`.
    pub fn paint(&self, pass: &mut wgpu::RenderPass<'_>, id: u64) {
        let Some(panel) = self.panels.get(&id) else {
            return;
        };
        if panel.show_heat
            && let Some(h) = &panel.heat
        {
            pass.set_pipeline(&self.heat_pipeline);
            pass.set_bind_group(0, &h.bind_group, &[]);
            pass.draw(0..6, 0..1);
        }
        let prims = |pass: &mut wgpu::RenderPass<'_>, range: std::ops::Range<u32>| {
            if !range.is_empty() {
                pass.set_pipeline(&self.prims_pipeline);
                pass.set_bind_group(0, &panel.prims_bind_group, &[]);
                pass.set_vertex_buffer(0, panel.instances.slice(..));
                pass.draw(0..6, range);
            }
        };
        prims(pass, 0..panel.split);
        if panel.line_count > 0 {
            pass.set_pipeline(&self.lines_pipeline);
            pass.set_bind_group(0, &panel.prims_bind_group, &[]);
            pass.set_vertex_buffer(0, panel.lines.slice(..));
            pass.draw(0..panel.line_count, 0..1);
        }
        prims(pass, panel.split..panel.count);
    }
}

fn upload_heat(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    layout: &wgpu::BindGroupLayout,
    panel: &mut PanelGpu,
    h: &Heatmap,
) {
    let (w, hgt) = (h.width.max(1), h.height.max(1));
    if h.values.len() != (w * hgt) as usize {
        return;
    }
    let fresh = match &panel.heat {
        Some(g) => g.dims != (w, hgt),
        None => true,
    };
    if fresh {
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("cost surface"),
            size: wgpu::Extent3d {
                width: w,
                height: hgt,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::R32Float,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("heatmap"),
            layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: panel.uniform.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&view),
                },
            ],
        });
        panel.heat = Some(HeatGpu {
            texture,
            bind_group,
            version: u64::MAX,
            dims: (w, hgt),
        });
    }
    if let Some(g) = &mut panel.heat
        && g.version != h.version
    {
        queue.write_texture(
            g.texture.as_image_copy(),
            bytemuck::cast_slice(&h.values),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(4 * w),
                rows_per_image: None,
            },
            wgpu::Extent3d {
                width: w,
                height: hgt,
                depth_or_array_layers: 1,
            },
        );
        g.version = h.version;
    }
}
