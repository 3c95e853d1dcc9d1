//! Rendering without a window: a wgpu device with no surface (no display needed), the
//! same [`Renderer`] the window uses, and PNG screenshots.

use crate::ViewerError;
use crate::camera::Camera;
use crate::render::{COLOR_FORMAT, DEPTH_FORMAT, PassFormat, RenderTarget, Renderer, View};
use crate::scene::{Overlays, SceneInputs, scene};

/// A device with the renderer, for screenshots and benchmarks.
pub struct Headless {
    device: wgpu::Device,
    queue: wgpu::Queue,
    renderer: Renderer,
    adapter: wgpu::AdapterInfo,
    target: Option<RenderTarget>,
}

impl Headless {
    /// Opens the first adapter wgpu finds (`WGPU_BACKEND` and friends pick one; on a
    /// machine without a GPU, Mesa's lavapipe through Vulkan works), rendering with
    /// `samples` per pixel (1 as the window, or 4).
    pub fn new(samples: u32) -> Result<Self, ViewerError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter =
            pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions::default())).map_err(|e| {
                ViewerError::Gpu(format!(
                    "no graphics adapter ({e}); without a GPU, install Mesa's software Vulkan driver \
                     (apt-get install mesa-vulkan-drivers)"
                ))
            })?;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("cams headless"),
            ..Default::default()
        }))
        .map_err(|e| ViewerError::Gpu(format!("{}: {e}", adapter.get_info().name)))?;
        let format = PassFormat {
            color: COLOR_FORMAT,
            depth: DEPTH_FORMAT,
            samples,
        };
        let renderer = Renderer::new(&device, format);
        Ok(Self {
            adapter: adapter.get_info(),
            device,
            queue,
            renderer,
            target: None,
        })
    }

    /// The adapter's name and backend, e.g. `llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan)`.
    pub fn adapter_name(&self) -> String {
        format!("{} ({:?})", self.adapter.name, self.adapter.backend)
    }

    /// Draws views into a target of `size` pixels (kept for the next call of the same
    /// size) and waits until the GPU is done.
    pub fn draw(&mut self, size: [u32; 2], views: &[View<'_>]) -> Result<&RenderTarget, ViewerError> {
        if self.target.as_ref().is_none_or(|t| t.size() != size) {
            self.target = Some(RenderTarget::new(&self.device, &self.renderer, size));
        }
        let target = self.target.as_ref().expect("just made");
        self.renderer.render(&self.device, &self.queue, target, views);
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| ViewerError::Gpu(e.to_string()))?;
        Ok(target)
    }

    /// Draws views and reads the picture back.
    pub fn render(&mut self, size: [u32; 2], views: &[View<'_>]) -> Result<image::RgbaImage, ViewerError> {
        self.draw(size, views)?;
        let target = self.target.as_ref().expect("drawn above");
        let rgba = target
            .read_rgba(&self.device, &self.queue)
            .map_err(|e| ViewerError::Gpu(e.to_string()))?;
        Ok(image::RgbaImage::from_raw(size[0], size[1], rgba).expect("the readback has one pixel per texel"))
    }
}

/// What a screenshot shows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScreenshotOptions {
    /// The frame (clamped into each sequence).
    pub frame: usize,
    /// Width and height, pixels.
    pub size: [u32; 2],
    /// The overlays.
    pub overlays: Overlays,
}

/// The sequences side by side (same frame), each framed by its own home camera.
pub fn screenshot(
    headless: &mut Headless,
    inputs: &[SceneInputs],
    options: &ScreenshotOptions,
) -> Result<image::RgbaImage, ViewerError> {
    let scenes: Vec<_> = inputs
        .iter()
        .map(|i| scene(i, options.frame, &options.overlays))
        .collect();
    let viewports = side_by_side(options.size, inputs.len());
    let cameras: Vec<Camera> = inputs
        .iter()
        .zip(&viewports)
        .map(|(i, [_, _, w, h])| {
            let (lo, hi) = i.framed_bounds();
            Camera::framing(lo, hi, *w as f32 / *h as f32)
        })
        .collect();
    let views: Vec<View<'_>> = scenes
        .iter()
        .zip(&cameras)
        .zip(viewports)
        .map(|((scene, camera), viewport)| View {
            scene,
            camera,
            viewport,
        })
        .collect();
    headless.render(options.size, &views)
}

/// `count` equal columns across a target of `size` pixels (x, y, width, height).
pub fn side_by_side(size: [u32; 2], count: usize) -> Vec<[u32; 4]> {
    let count = count.max(1) as u32;
    (0..count)
        .map(|i| {
            let x0 = size[0] * i / count;
            let x1 = size[0] * (i + 1) / count;
            [x0, 0, x1 - x0, size[1]]
        })
        .collect()
}

/// Encodes a picture as PNG bytes.
pub fn encode_png(picture: &image::RgbaImage) -> Result<Vec<u8>, ViewerError> {
    let mut bytes = Vec::new();
    picture
        .write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
        .map_err(|e| ViewerError::Png(e.to_string()))?;
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_tile_the_width_exactly() {
        let v = side_by_side([1001, 10], 3);
        assert_eq!(v, vec![[0, 0, 333, 10], [333, 0, 334, 10], [667, 0, 334, 10]]);
        assert_eq!(side_by_side([64, 32], 0), vec![[0, 0, 64, 32]]);
    }
}
