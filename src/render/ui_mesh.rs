//! egui's meshes (widgets and text) drawn through our own pipeline (`shaders/ui.wgsl`).
//!
//! egui-wgpu keeps the textures and runs the paint callbacks (our panels); only the meshes are
//! drawn here. Its shader samples every fragment through a branch for its optional manual
//! filtering; on a software rasteriser (lavapipe) that made a full-window fill cost about
//! 30 ms, against about 2 ms for a plain textured fill. The output is the same: the vertex
//! colour times the texel, blended as premultiplied alpha.

use super::panel::{pipeline, uniform_entry};
use bytemuck::{Pod, Zeroable};
use std::collections::HashMap;

pub const UI_WGSL: &str = include_str!("../../shaders/ui.wgsl");

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ScreenUniform {
    size: [f32; 4],
}

/// egui's premultiplied-alpha blending.
const PREMULTIPLIED: wgpu::BlendState = wgpu::BlendState {
    color: wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::One,
        dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
        operation: wgpu::BlendOperation::Add,
    },
    alpha: wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::OneMinusDstAlpha,
        dst_factor: wgpu::BlendFactor::One,
        operation: wgpu::BlendOperation::Add,
    },
};

/// Where one mesh lies in the shared buffers.
struct MeshSlice {
    indices: std::ops::Range<u32>,
    base_vertex: i32,
    texture: egui::TextureId,
}

pub struct MeshPainter {
    pipeline: wgpu::RenderPipeline,
    texture_layout: wgpu::BindGroupLayout,
    screen: wgpu::Buffer,
    screen_group: wgpu::BindGroup,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    samplers: HashMap<egui::TextureOptions, wgpu::Sampler>,
    /// A bind group per egui texture, with the wgpu texture and options it was made for:
    /// egui-wgpu replaces the texture on a full update, and the group is remade then.
    groups: HashMap<egui::TextureId, (wgpu::Texture, egui::TextureOptions, wgpu::BindGroup)>,
    slices: Vec<MeshSlice>,
    /// The frame's meshes packed into one vertex and one index list (kept for their room).
    vertex_data: Vec<egui::epaint::Vertex>,
    index_data: Vec<u32>,
}

fn buffer(
    device: &wgpu::Device,
    label: &str,
    size: u64,
    usage: wgpu::BufferUsages,
) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage: usage | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

/// `data` written at the start of `buf`, grown (to a power of two) when it does not fit. Its
/// length is a multiple of 4 bytes, as wgpu needs: vertices are 20 bytes, indices 4.
fn upload(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    buf: &mut wgpu::Buffer,
    label: &str,
    usage: wgpu::BufferUsages,
    data: &[u8],
) {
    let len = data.len() as u64;
    if len > buf.size() {
        *buf = buffer(device, label, len.next_power_of_two(), usage);
    }
    queue.write_buffer(buf, 0, data);
}

impl MeshPainter {
    pub fn new(device: &wgpu::Device, format: wgpu::TextureFormat) -> Self {
        let screen_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("ui screen"),
            entries: &[uniform_entry(0)],
        });
        let texture_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("ui texture"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let attrs = wgpu::vertex_attr_array![0 => Float32x2, 1 => Float32x2, 2 => Unorm8x4];
        let layout = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<egui::epaint::Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &attrs,
        };
        let pipeline = pipeline(
            device,
            "ui meshes",
            UI_WGSL,
            &[&screen_layout, &texture_layout],
            &[Some(layout)],
            format,
            wgpu::PrimitiveTopology::TriangleList,
            PREMULTIPLIED,
        );
        let screen = buffer(
            device,
            "ui screen",
            std::mem::size_of::<ScreenUniform>() as u64,
            wgpu::BufferUsages::UNIFORM,
        );
        let screen_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("ui screen"),
            layout: &screen_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: screen.as_entire_binding(),
            }],
        });
        MeshPainter {
            pipeline,
            texture_layout,
            screen,
            screen_group,
            vertices: buffer(device, "ui vertices", 1 << 16, wgpu::BufferUsages::VERTEX),
            indices: buffer(device, "ui indices", 1 << 16, wgpu::BufferUsages::INDEX),
            samplers: HashMap::new(),
            groups: HashMap::new(),
            slices: Vec::new(),
            vertex_data: Vec::new(),
            index_data: Vec::new(),
        }
    }

    /// Upload the meshes of `jobs` and bind their textures, which `textures` (egui-wgpu's
    /// renderer, after this frame's texture updates) holds.
    pub fn prepare(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        jobs: &[egui::ClippedPrimitive],
        textures: &egui_wgpu::Renderer,
        screen: &egui_wgpu::ScreenDescriptor,
    ) {
        let ppp = screen.pixels_per_point;
        let size = [
            screen.size_in_pixels[0] as f32 / ppp,
            screen.size_in_pixels[1] as f32 / ppp,
        ];
        queue.write_buffer(
            &self.screen,
            0,
            bytemuck::bytes_of(&ScreenUniform {
                size: [size[0], size[1], 0.0, 0.0],
            }),
        );
        let (vertices, indices) = (&mut self.vertex_data, &mut self.index_data);
        vertices.clear();
        indices.clear();
        self.slices.clear();
        for job in jobs {
            let egui::epaint::Primitive::Mesh(mesh) = &job.primitive else {
                continue;
            };
            let start = indices.len() as u32;
            self.slices.push(MeshSlice {
                indices: start..start + mesh.indices.len() as u32,
                base_vertex: vertices.len() as i32,
                texture: mesh.texture_id,
            });
            vertices.extend_from_slice(&mesh.vertices);
            indices.extend_from_slice(&mesh.indices);
            let Some(egui_wgpu::Texture {
                texture: Some(texture),
                options: Some(options),
                ..
            }) = textures.texture(&mesh.texture_id)
            else {
                continue;
            };
            let current = self
                .groups
                .get(&mesh.texture_id)
                .is_some_and(|(t, o, _)| t == texture && o == options);
            if current {
                continue;
            }
            let sampler = self
                .samplers
                .entry(*options)
                .or_insert_with(|| sampler(device, *options));
            let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("ui texture"),
                layout: &self.texture_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(&view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::Sampler(sampler),
                    },
                ],
            });
            self.groups
                .insert(mesh.texture_id, (texture.clone(), *options, group));
        }
        let usage = wgpu::BufferUsages::VERTEX;
        let bytes = bytemuck::cast_slice(vertices);
        upload(
            device,
            queue,
            &mut self.vertices,
            "ui vertices",
            usage,
            bytes,
        );
        let usage = wgpu::BufferUsages::INDEX;
        let bytes = bytemuck::cast_slice(indices);
        upload(device, queue, &mut self.indices, "ui indices", usage, bytes);
    }

    /// Drop what was kept for texture `id`, which egui has freed.
    pub fn free_texture(&mut self, id: &egui::TextureId) {
        self.groups.remove(id);
    }

    /// Draw `jobs` (the ones given to [`MeshPainter::prepare`]) in order: meshes here, paint
    /// callbacks through egui-wgpu's renderer, whose `update_buffers` has prepared them.
    pub fn paint(
        &self,
        pass: &mut wgpu::RenderPass<'static>,
        jobs: &[egui::ClippedPrimitive],
        callbacks: &egui_wgpu::Renderer,
        screen: &egui_wgpu::ScreenDescriptor,
    ) {
        let [w, h] = screen.size_in_pixels;
        let ppp = screen.pixels_per_point;
        let mut bound = false;
        let mut meshes = self.slices.iter();
        for job in jobs {
            match &job.primitive {
                egui::epaint::Primitive::Mesh(_) => {
                    let Some(slice) = meshes.next() else {
                        return;
                    };
                    let Some((_, _, group)) = self.groups.get(&slice.texture) else {
                        continue;
                    };
                    // The clip rect in whole pixels, inside the target.
                    let c = job.clip_rect;
                    let x0 = ((c.min.x * ppp).round().max(0.0) as u32).min(w);
                    let y0 = ((c.min.y * ppp).round().max(0.0) as u32).min(h);
                    let x1 = ((c.max.x * ppp).round().max(0.0) as u32).clamp(x0, w);
                    let y1 = ((c.max.y * ppp).round().max(0.0) as u32).clamp(y0, h);
                    if x1 == x0 || y1 == y0 {
                        continue;
                    }
                    if !bound {
                        pass.set_viewport(0.0, 0.0, w as f32, h as f32, 0.0, 1.0);
                        pass.set_pipeline(&self.pipeline);
                        pass.set_bind_group(0, &self.screen_group, &[]);
                        pass.set_vertex_buffer(0, self.vertices.slice(..));
                        pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
                        bound = true;
                    }
                    pass.set_scissor_rect(x0, y0, x1 - x0, y1 - y0);
                    pass.set_bind_group(1, group, &[]);
                    pass.draw_indexed(slice.indices.clone(), slice.base_vertex, 0..1);
                }
                egui::epaint::Primitive::Callback(_) => {
                    callbacks.render(pass, std::slice::from_ref(job), screen);
                    bound = false;
                }
            }
        }
        pass.set_scissor_rect(0, 0, w, h);
    }
}

/// The sampler egui asks for in `options` (filters and wrap mode; egui's textures have one
/// mip level).
fn sampler(device: &wgpu::Device, options: egui::TextureOptions) -> wgpu::Sampler {
    let filter = |f: egui::TextureFilter| match f {
        egui::TextureFilter::Nearest => wgpu::FilterMode::Nearest,
        egui::TextureFilter::Linear => wgpu::FilterMode::Linear,
    };
    let address = match options.wrap_mode {
        egui::TextureWrapMode::ClampToEdge => wgpu::AddressMode::ClampToEdge,
        egui::TextureWrapMode::Repeat => wgpu::AddressMode::Repeat,
        egui::TextureWrapMode::MirroredRepeat => wgpu::AddressMode::MirrorRepeat,
    };
    device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("ui sampler"),
        mag_filter: filter(options.magnification),
        min_filter: filter(options.minification),
        address_mode_u: address,
        address_mode_v: address,
        ..Default::default()
    })
}
