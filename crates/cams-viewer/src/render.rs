//! The renderer: draws [`Scene`]s with wgpu. It knows wgpu and the scene, nothing of
//! egui: [`Renderer::prepare`] uploads the views, [`Renderer::paint`] records them into
//! a render pass, which is either its own on a [`RenderTarget`] (screenshots, read back)
//! or the window's, from egui's paint callback (so the window shows the 3D without
//! sampling a texture, which costs a software rasterizer as much as drawing it).
//!
//! Each view is drawn in two layers in one pass: the world (background, meshes, grid)
//! in the depth range 0.5..1, then the overlays in 0..0.5, so a skeleton inside the
//! hand shows over it while overlays still hide each other.
//!
//! Multisampling costs a software rasterizer 4 to 5 times the frame (lavapipe at
//! 1280x720: about 9 ms a frame without, 37 ms with), so the window (whose pass egui
//! owns) draws one sample and screenshots, made once, draw 4.

use crate::camera::Camera;
use crate::scene::{Layer, MeshKind, Scene};
use bytemuck::{Pod, Zeroable};

/// The colour format of a [`RenderTarget`]: 8-bit sRGB, what PNGs hold.
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
/// The depth format of a [`RenderTarget`], and what the window asks eframe for.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// The background, linear RGBA (a light grey-blue).
pub const BACKGROUND: [f32; 4] = [0.78, 0.80, 0.84, 1.0];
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
    /// x: 1 when the target is not sRGB, so the shader encodes its output.
    output: [f32; 4],
    /// The background, linear RGBA.
    background: [f32; 4],
}

/// The formats of the pass a [`Renderer`] draws into.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PassFormat {
    /// Colour.
    pub color: wgpu::TextureFormat,
    /// Depth.
    pub depth: wgpu::TextureFormat,
    /// Samples per pixel.
    pub samples: u32,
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

/// A colour texture (with its multisampled and depth companions) to render into and
/// read back.
pub struct RenderTarget {
    size: [u32; 2],
    /// The multisampled colour, resolved into `resolved` (none at one sample).
    msaa: Option<wgpu::TextureView>,
    depth: wgpu::TextureView,
    resolved: wgpu::Texture,
    resolved_view: wgpu::TextureView,
}

impl RenderTarget {
    /// A target of `size` pixels (at least 1 x 1) for `renderer`.
    pub fn new(device: &wgpu::Device, renderer: &Renderer, size: [u32; 2]) -> Self {
        let samples = renderer.format.samples;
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
                renderer.format.color,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
            )
            .create_view(&Default::default())
        });
        let depth = texture(
            "cams depth",
            samples,
            renderer.format.depth,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let resolved = texture(
            "cams colour",
            1,
            renderer.format.color,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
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

/// The layers' depth ranges: overlays in front of the whole world, depth-tested among
/// themselves.
const LAYER_DEPTHS: [(f32, f32); 2] = [(0.5, 1.0), (0.0, 0.5)];

/// The pipelines and buffers for one pass format on one device.
pub struct Renderer {
    format: PassFormat,
    background_pipeline: wgpu::RenderPipeline,
    mesh_pipeline: wgpu::RenderPipeline,
    line_pipeline: wgpu::RenderPipeline,
    uniform_layout: wgpu::BindGroupLayout,
    uniforms: wgpu::Buffer,
    uniform_slots: u64,
    bind_group: wgpu::BindGroup,
    vertices: GrowBuffer,
    indices: GrowBuffer,
    prepared: Vec<ViewRanges>,
}

impl Renderer {
    /// The pipelines for passes of `format` on `device`.
    pub fn new(device: &wgpu::Device, format: PassFormat) -> Self {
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
        let vertex_layout = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<GpuVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &attributes,
        })];
        let pipeline = |topology, vertex: &str, fragment: &str, compare| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(fragment),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some(vertex),
                    compilation_options: Default::default(),
                    buffers: if vertex == "vs_main" { &vertex_layout } else { &[] },
                },
                primitive: wgpu::PrimitiveState {
                    topology,
                    // Two-sided: part meshes may be open, and a lid's inside shows.
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: format.depth,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(compare),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: format.samples,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(fragment),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: format.color,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let triangles = wgpu::PrimitiveTopology::TriangleList;
        let less_equal = wgpu::CompareFunction::LessEqual;
        // The background also resets the depth under the view (the window's pass holds
        // whatever egui left there).
        let background_pipeline = pipeline(
            triangles,
            "vs_background",
            "fs_background",
            wgpu::CompareFunction::Always,
        );
        let mesh_pipeline = pipeline(triangles, "vs_main", "fs_mesh", less_equal);
        let line_pipeline = pipeline(wgpu::PrimitiveTopology::LineList, "vs_main", "fs_line", less_equal);
        let (uniforms, bind_group) = Self::uniform_slots(device, &uniform_layout, 4);
        Self {
            format,
            background_pipeline,
            mesh_pipeline,
            line_pipeline,
            uniforms,
            uniform_slots: 4,
            bind_group,
            uniform_layout,
            vertices: GrowBuffer::new(device, wgpu::BufferUsages::VERTEX),
            indices: GrowBuffer::new(device, wgpu::BufferUsages::INDEX),
            prepared: Vec::new(),
        }
    }

    /// The pass format this renderer draws into.
    pub fn format(&self) -> PassFormat {
        self.format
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

    /// Uploads the views for the next [`Renderer::paint`].
    pub fn prepare(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, views: &[View<'_>]) {
        if views.len() as u64 > self.uniform_slots {
            self.uniform_slots = (views.len() as u64).next_power_of_two();
            (self.uniforms, self.bind_group) = Self::uniform_slots(device, &self.uniform_layout, self.uniform_slots);
        }
        let encode_srgb = if self.format.color.is_srgb() { 0.0 } else { 1.0 };
        let mut vertices: Vec<GpuVertex> = Vec::new();
        let mut indices: Vec<u32> = Vec::new();
        let mut uniform_bytes = vec![0u8; views.len() * UNIFORM_STRIDE as usize];
        self.prepared.clear();
        for (i, view) in views.iter().enumerate() {
            let [_, _, w, h] = view.viewport;
            let uniform = ViewUniform {
                view_projection: view
                    .camera
                    .view_projection(w as f32 / h.max(1) as f32)
                    .to_cols_array_2d(),
                eye: view.camera.eye().extend(1.0).to_array(),
                output: [encode_srgb, 0.0, 0.0, 0.0],
                background: BACKGROUND,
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
            self.prepared.push(ViewRanges {
                viewport: view.viewport,
                triangles,
                lines,
            });
        }
        queue.write_buffer(&self.uniforms, 0, &uniform_bytes);
        self.vertices.write(device, queue, bytemuck::cast_slice(&vertices));
        self.indices.write(device, queue, bytemuck::cast_slice(&indices));
    }

    /// Records the prepared views into a pass of [`Renderer::format`], each cut to its
    /// viewport and to `clip` (x, y, width, height in the pass's pixels). With
    /// `background`, each view first fills its viewport with the background and resets
    /// the depth there (for a pass that holds other drawing, like egui's); without, the
    /// pass must have been cleared to [`BACKGROUND`] and depth 1.
    pub fn paint(&self, pass: &mut wgpu::RenderPass<'_>, clip: [u32; 4], background: bool) {
        pass.set_vertex_buffer(0, self.vertices.buffer.slice(..));
        pass.set_index_buffer(self.indices.buffer.slice(..), wgpu::IndexFormat::Uint32);
        for (i, r) in self.prepared.iter().enumerate() {
            let Some([sx, sy, sw, sh]) = intersect(r.viewport, clip) else {
                continue;
            };
            pass.set_scissor_rect(sx, sy, sw, sh);
            pass.set_bind_group(0, &self.bind_group, &[(i as u64 * UNIFORM_STRIDE) as u32]);
            let [x, y, w, h] = r.viewport.map(|v| v as f32);
            for (slot, (near, far)) in LAYER_DEPTHS.into_iter().enumerate() {
                pass.set_viewport(x, y, w, h, near, far);
                if slot == 0 && background {
                    pass.set_pipeline(&self.background_pipeline);
                    pass.draw(0..3, 0..1);
                }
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
    }

    /// Draws the views into `target` and submits the work.
    pub fn render(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, target: &RenderTarget, views: &[View<'_>]) {
        self.prepare(device, queue, views);
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("cams frame"),
        });
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("cams"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: target.msaa.as_ref().unwrap_or(&target.resolved_view),
                    depth_slice: None,
                    resolve_target: target.msaa.as_ref().map(|_| &target.resolved_view),
                    ops: wgpu::Operations {
                        // A clear is cheaper than drawing the background (on a software
                        // rasterizer, by a few milliseconds a frame).
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: BACKGROUND[0] as f64,
                            g: BACKGROUND[1] as f64,
                            b: BACKGROUND[2] as f64,
                            a: 1.0,
                        }),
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
            let [w, h] = target.size;
            self.paint(&mut pass, [0, 0, w, h], false);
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

/// The overlap of two rectangles (x, y, width, height), if not empty.
fn intersect(a: [u32; 4], b: [u32; 4]) -> Option<[u32; 4]> {
    let x0 = a[0].max(b[0]);
    let y0 = a[1].max(b[1]);
    let x1 = (a[0] + a[2]).min(b[0] + b[2]);
    let y1 = (a[1] + a[3]).min(b[1] + b[3]);
    (x1 > x0 && y1 > y0).then(|| [x0, y0, x1 - x0, y1 - y0])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rectangles_intersect_or_not() {
        assert_eq!(intersect([0, 0, 10, 10], [5, 5, 10, 10]), Some([5, 5, 5, 5]));
        assert_eq!(intersect([0, 0, 10, 10], [10, 0, 5, 5]), None);
        assert_eq!(intersect([2, 3, 4, 5], [0, 0, 100, 100]), Some([2, 3, 4, 5]));
    }
}
