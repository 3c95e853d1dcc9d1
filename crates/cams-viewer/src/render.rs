//! The renderer: draws [`Scene`]s with wgpu into a [`RenderTarget`] (4x multisampled,
//! resolved into a texture that is read back for a screenshot or shown by the window).
//! It knows wgpu and the scene, nothing of egui. Multisampling is 4x where a GPU makes
//! it cheap and off on a software rasterizer, where it costs 4 to 5 times the frame
//! (lavapipe at 1280x720: about 9 ms a frame without, 37 ms with).
//!
//! A frame is two passes over every view: the world layer (meshes and the grid, depth
//! tested), then, with the depth cleared, the overlay layer, so a skeleton inside the
//! hand still shows.

use crate::camera::Camera;
use crate::scene::{Layer, MeshKind, Scene};
use bytemuck::{Pod, Zeroable};

/// The colour format of a target: 8-bit sRGB, what PNGs and egui textures hold.
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// The background, linear RGB (a light grey-blue).
const BACKGROUND: wgpu::Color = wgpu::Color {
    r: 0.78,
    g: 0.80,
    b: 0.84,
    a: 1.0,
};
/// Uniform slots are this far apart (the largest dynamic-offset alignment wgpu allows).
const UNIFORM_STRIDE: u64 = 256;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct GpuVertex {
    position: [f32; 3],
    normal: [f32; 3],
    color: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ViewUniform {
    view_projection: [[f32; 4]; 4],
    eye: [f32; 4],
}

/// One sequence's scene to draw into a rectangle of the target.
#[derive(Clone, Copy, Debug)]
pub struct View<'a> {
    /// What to draw.
    pub scene: &'a Scene,
    /// From where.
    pub camera: &'a Camera,
    /// The rectangle, in target pixels: x, y (from the top left), width, height.
    pub viewport: [u32; 4],
}

/// A colour texture (with its multisampled and depth companions) to render into.
pub struct RenderTarget {
    size: [u32; 2],
    /// The multisampled colour, resolved into `resolved` (none at one sample).
    msaa: Option<wgpu::TextureView>,
    depth: wgpu::TextureView,
    resolved: wgpu::Texture,
    resolved_view: wgpu::TextureView,
}

/// The sample count for an adapter: 4, or 1 on a CPU (software) adapter.
pub fn samples_for(adapter: &wgpu::AdapterInfo) -> u32 {
    if adapter.device_type == wgpu::DeviceType::Cpu {
        1
    } else {
        4
    }
}

impl RenderTarget {
    /// A target of `size` pixels (at least 1 x 1) for `renderer`.
    pub fn new(device: &wgpu::Device, renderer: &Renderer, size: [u32; 2]) -> Self {
        let samples = renderer.samples;
        let size = [size[0].max(1), size[1].max(1)];
        let extent = wgpu::Extent3d {
            width: size[0],
            height: size[1],
            depth_or_array_layers: 1,
        };
        let texture = |label, samples, format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: extent,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let msaa = (samples > 1).then(|| {
            texture(
                "cams msaa",
                samples,
                COLOR_FORMAT,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
            )
            .create_view(&Default::default())
        });
        let depth = texture(
            "cams depth",
            samples,
            DEPTH_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let resolved = texture(
            "cams colour",
            1,
            COLOR_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_SRC,
        );
        Self {
            size,
            msaa,
            depth: depth.create_view(&Default::default()),
            resolved_view: resolved.create_view(&Default::default()),
            resolved,
        }
    }

    /// Width and height, pixels.
    pub fn size(&self) -> [u32; 2] {
        self.size
    }

    /// The resolved colour texture's view (what a window shows).
    pub fn view(&self) -> &wgpu::TextureView {
        &self.resolved_view
    }

    /// Copies the colour out: RGBA8 (sRGB), rows top to bottom, no padding. Waits for
    /// the GPU.
    pub fn read_rgba(&self, device: &wgpu::Device, queue: &wgpu::Queue) -> Result<Vec<u8>, wgpu::PollError> {
        let [w, h] = self.size;
        let row = 4 * w as u64;
        let padded =
            row.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT as u64) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT as u64;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("cams readback"),
            size: padded * h as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.resolved,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded as u32),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
        queue.submit([encoder.finish()]);
        let slice = buffer.slice(..);
        slice.map_async(wgpu::MapMode::Read, |_| {});
        device.poll(wgpu::PollType::wait_indefinitely())?;
        let mut out = Vec::with_capacity((row * h as u64) as usize);
        {
            // Mapping was waited for above, so the range is available.
            let data = slice.get_mapped_range().expect("the readback buffer is mapped");
            for r in 0..h as usize {
                out.extend_from_slice(&data[r * padded as usize..][..row as usize]);
            }
        }
        buffer.unmap();
        Ok(out)
    }
}

/// A vertex or index buffer that grows as needed.
struct GrowBuffer {
    buffer: wgpu::Buffer,
    usage: wgpu::BufferUsages,
}

impl GrowBuffer {
    fn new(device: &wgpu::Device, usage: wgpu::BufferUsages) -> Self {
        let usage = usage | wgpu::BufferUsages::COPY_DST;
        Self {
            buffer: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cams geometry"),
                size: 1 << 16,
                usage,
                mapped_at_creation: false,
            }),
            usage,
        }
    }

    fn write(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, bytes: &[u8]) {
        if bytes.len() as u64 > self.buffer.size() {
            self.buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cams geometry"),
                size: (bytes.len() as u64).next_power_of_two(),
                usage: self.usage,
                mapped_at_creation: false,
            });
        }
        if !bytes.is_empty() {
            queue.write_buffer(&self.buffer, 0, bytes);
        }
    }
}

/// Where one view's pieces sit in the shared buffers.
struct ViewRanges {
    viewport: [u32; 4],
    /// Per layer (world, overlay): index range of the triangles, vertex range of the lines.
    triangles: [std::ops::Range<u32>; 2],
    lines: [std::ops::Range<u32>; 2],
}

/// The pipelines and buffers; one per device.
pub struct Renderer {
    samples: u32,
    mesh_pipeline: wgpu::RenderPipeline,
    line_pipeline: wgpu::RenderPipeline,
    uniform_layout: wgpu::BindGroupLayout,
    uniforms: wgpu::Buffer,
    uniform_slots: u64,
    bind_group: wgpu::BindGroup,
    vertices: GrowBuffer,
    indices: GrowBuffer,
}

impl Renderer {
    /// The pipelines for [`RenderTarget`]s on `device` with `samples` per pixel (1 or
    /// 4; see [`samples_for`]).
    pub fn new(device: &wgpu::Device, samples: u32) -> Self {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("cams shader"),
            source: wgpu::ShaderSource::Wgsl(include_str!("shader.wgsl").into()),
        });
        let uniform_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("cams view"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: wgpu::BufferSize::new(std::mem::size_of::<ViewUniform>() as u64),
                },
                count: None,
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("cams"),
            bind_group_layouts: &[Some(&uniform_layout)],
            immediate_size: 0,
        });
        let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x4];
        let pipeline = |topology, fragment: &str| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(fragment),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &[Some(wgpu::VertexBufferLayout {
                        array_stride: std::mem::size_of::<GpuVertex>() as u64,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &attributes,
                    })],
                },
                primitive: wgpu::PrimitiveState {
                    topology,
                    // Two-sided: part meshes may be open, and a lid's inside shows.
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::LessEqual),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: samples,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(fragment),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: COLOR_FORMAT,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let mesh_pipeline = pipeline(wgpu::PrimitiveTopology::TriangleList, "fs_mesh");
        let line_pipeline = pipeline(wgpu::PrimitiveTopology::LineList, "fs_line");
        let (uniforms, bind_group) = Self::uniform_slots(device, &uniform_layout, 4);
        Self {
            samples,
            mesh_pipeline,
            line_pipeline,
            uniforms,
            uniform_slots: 4,
            bind_group,
            uniform_layout,
            vertices: GrowBuffer::new(device, wgpu::BufferUsages::VERTEX),
            indices: GrowBuffer::new(device, wgpu::BufferUsages::INDEX),
        }
    }

    fn uniform_slots(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        slots: u64,
    ) -> (wgpu::Buffer, wgpu::BindGroup) {
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("cams views"),
            size: slots * UNIFORM_STRIDE,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("cams views"),
            layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &buffer,
                    offset: 0,
                    size: wgpu::BufferSize::new(std::mem::size_of::<ViewUniform>() as u64),
                }),
            }],
        });
        (buffer, bind_group)
    }

    /// Draws the views into `target` (clearing it first) and submits the work.
    pub fn render(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, target: &RenderTarget, views: &[View<'_>]) {
        if views.len() as u64 > self.uniform_slots {
            self.uniform_slots = (views.len() as u64).next_power_of_two();
            (self.uniforms, self.bind_group) = Self::uniform_slots(device, &self.uniform_layout, self.uniform_slots);
        }
        let mut vertices: Vec<GpuVertex> = Vec::new();
        let mut indices: Vec<u32> = Vec::new();
        let mut uniform_bytes = vec![0u8; views.len() * UNIFORM_STRIDE as usize];
        let mut ranges = Vec::with_capacity(views.len());
        for (i, view) in views.iter().enumerate() {
            let [_, _, w, h] = view.viewport;
            let uniform = ViewUniform {
                view_projection: view
                    .camera
                    .view_projection(w as f32 / h.max(1) as f32)
                    .to_cols_array_2d(),
                eye: view.camera.eye().extend(1.0).to_array(),
            };
            uniform_bytes[i * UNIFORM_STRIDE as usize..][..std::mem::size_of::<ViewUniform>()]
                .copy_from_slice(bytemuck::bytes_of(&uniform));
            let mut triangles = [0..0, 0..0];
            let mut lines = [0..0, 0..0];
            for (slot, layer) in [Layer::World, Layer::Overlay].into_iter().enumerate() {
                let start = indices.len() as u32;
                for mesh in view.scene.meshes.iter().filter(|m| layer_of(m.kind) == layer) {
                    let base = vertices.len() as u32;
                    vertices.extend(mesh.vertices.iter().map(|v| GpuVertex {
                        position: v.position.to_array(),
                        normal: v.normal.to_array(),
                        color: v.color,
                    }));
                    indices.extend(mesh.triangles.iter().flatten().map(|i| base + i));
                }
                triangles[slot] = start..indices.len() as u32;
                let start = vertices.len() as u32;
                for line in view.scene.lines.iter().filter(|l| l.layer == layer) {
                    for p in [line.a, line.b] {
                        vertices.push(GpuVertex {
                            position: p.to_array(),
                            normal: [0.0; 3],
                            color: line.color,
                        });
                    }
                }
                lines[slot] = start..vertices.len() as u32;
            }
            ranges.push(ViewRanges {
                viewport: view.viewport,
                triangles,
                lines,
            });
        }
        queue.write_buffer(&self.uniforms, 0, &uniform_bytes);
        self.vertices.write(device, queue, bytemuck::cast_slice(&vertices));
        self.indices.write(device, queue, bytemuck::cast_slice(&indices));

        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("cams frame"),
        });
        for (slot, clear_color) in [(0, Some(BACKGROUND)), (1, None)] {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some(if slot == 0 { "cams world" } else { "cams overlay" }),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: target.msaa.as_ref().unwrap_or(&target.resolved_view),
                    depth_slice: None,
                    // Resolve once, after the overlays.
                    resolve_target: target.msaa.as_ref().and((slot == 1).then_some(&target.resolved_view)),
                    ops: wgpu::Operations {
                        load: clear_color.map_or(wgpu::LoadOp::Load, wgpu::LoadOp::Clear),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &target.depth,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_vertex_buffer(0, self.vertices.buffer.slice(..));
            pass.set_index_buffer(self.indices.buffer.slice(..), wgpu::IndexFormat::Uint32);
            for (i, r) in ranges.iter().enumerate() {
                let [x, y, w, h] = clamp_viewport(r.viewport, target.size);
                if w == 0 || h == 0 {
                    continue;
                }
                pass.set_viewport(x as f32, y as f32, w as f32, h as f32, 0.0, 1.0);
                pass.set_scissor_rect(x, y, w, h);
                pass.set_bind_group(0, &self.bind_group, &[(i as u64 * UNIFORM_STRIDE) as u32]);
                if !r.triangles[slot].is_empty() {
                    pass.set_pipeline(&self.mesh_pipeline);
                    pass.draw_indexed(r.triangles[slot].clone(), 0, 0..1);
                }
                if !r.lines[slot].is_empty() {
                    pass.set_pipeline(&self.line_pipeline);
                    pass.draw(r.lines[slot].clone(), 0..1);
                }
            }
        }
        queue.submit([encoder.finish()]);
    }
}

/// Markers and the penetration x-ray are overlays; the hand and the parts are the world.
fn layer_of(kind: MeshKind) -> Layer {
    match kind {
        MeshKind::Hand | MeshKind::Part(_) => Layer::World,
        MeshKind::Markers | MeshKind::Penetration => Layer::Overlay,
    }
}

/// A viewport cut to the target (wgpu refuses viewports outside it).
fn clamp_viewport([x, y, w, h]: [u32; 4], [tw, th]: [u32; 2]) -> [u32; 4] {
    let x = x.min(tw);
    let y = y.min(th);
    [x, y, w.min(tw - x), h.min(th - y)]
}
