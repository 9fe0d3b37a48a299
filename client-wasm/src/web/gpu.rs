//! The canvas's GPU (the `webgpu` build): a device and surface made while the first chunks
//! download, then the renderer that draws the player's frames on it.

use wasm_bindgen::prelude::*;

use super::js_err;
use super::player::{Screen, WebPlayer};
use crate::render::Renderer;

/// The browser's GPU: a device and the canvas's surface, made while the character's first chunks
/// download (`Gpu.create`), then handed to the player (`WebPlayer.attach`). The backend is the
/// browser's WebGPU (the `webgpu` build).
#[wasm_bindgen]
pub struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    view_format: wgpu::TextureFormat,
    backend: String,
}

impl std::fmt::Debug for Gpu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gpu").field("backend", &self.backend).finish()
    }
}

#[wasm_bindgen]
impl Gpu {
    pub async fn create(canvas: web_sys::HtmlCanvasElement) -> Result<Gpu, JsValue> {
        let (w, h) = (canvas.width().max(1), canvas.height().max(1));
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::BROWSER_WEBGPU;
        let instance = wgpu::Instance::new(desc);
        let surface = instance.create_surface(wgpu::SurfaceTarget::Canvas(canvas)).map_err(js_err)?;
        let adapter = instance
            .request_adapter(&wgpu::RequestAdapterOptions {
                power_preference: wgpu::PowerPreference::HighPerformance,
                force_fallback_adapter: false,
                compatible_surface: Some(&surface),
                apply_limit_buckets: false,
            })
            .await
            .map_err(js_err)?;
        let backend = format!("{:?}", adapter.get_info().backend);
        let limits = wgpu::Limits::downlevel_webgl2_defaults().using_resolution(adapter.limits());
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor { label: Some("surfcast"), required_limits: limits, ..Default::default() })
            .await
            .map_err(js_err)?;
        let caps = surface.get_capabilities(&adapter);
        let format = caps
            .formats
            .iter()
            .copied()
            .find(wgpu::TextureFormat::is_srgb)
            .or_else(|| caps.formats.first().copied())
            .ok_or_else(|| js_err("the canvas offers no format"))?;
        // WebGPU canvases are not sRGB: draw through an sRGB view of them.
        let view_format = format.add_srgb_suffix();
        let config = wgpu::SurfaceConfiguration {
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            format,
            width: w,
            height: h,
            present_mode: wgpu::PresentMode::AutoVsync,
            desired_maximum_frame_latency: 2,
            alpha_mode: caps.alpha_modes.first().copied().unwrap_or(wgpu::CompositeAlphaMode::Auto),
            view_formats: if view_format == format { Vec::new() } else { vec![view_format] },
            color_space: wgpu::SurfaceColorSpace::Auto,
        };
        surface.configure(&device, &config);
        Ok(Gpu { device, queue, surface, config, view_format, backend })
    }
}

#[wasm_bindgen]
impl WebPlayer {
    /// Gives the player its GPU: the topology goes up once, and frames step from now on.
    pub fn attach(&mut self, gpu: Gpu) {
        let c = self.session.character();
        let renderer = Renderer::new(&gpu.device, &gpu.queue, gpu.view_format, &c.topology, c.bounds());
        self.backend = gpu.backend;
        self.screen = Some(Screen { renderer, surface: gpu.surface, config: gpu.config, view_format: gpu.view_format });
    }

    /// Copies a decoded image into texture slot 0 (frame a) or 1 (frame b).
    pub fn set_texture(&mut self, slot: usize, bitmap: web_sys::ImageBitmap) {
        let Some(screen) = &mut self.screen else { return };
        let (w, h) = (bitmap.width(), bitmap.height());
        let queue = screen.renderer.queue().clone();
        let texture = screen.renderer.texture_slot(slot, w, h);
        queue.copy_external_image_to_texture(
            &wgpu::CopyExternalImageSourceInfo {
                source: wgpu::ExternalImageSource::ImageBitmap(bitmap),
                origin: wgpu::Origin2d::ZERO,
                flip_y: false,
            },
            wgpu::CopyExternalImageDestInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
                color_space: wgpu::PredefinedColorSpace::Srgb,
                premultiplied_alpha: false,
            },
            wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
        );
    }

    /// Draws the current frame to the canvas.
    pub fn draw(&mut self) -> Result<(), JsValue> {
        let Some(s) = &mut self.screen else { return Ok(()) };
        let frame = match s.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(f) | wgpu::CurrentSurfaceTexture::Suboptimal(f) => f,
            other => {
                s.surface.configure(s.renderer.device(), &s.config);
                return Err(js_err(format!("canvas frame unavailable: {other:?}")));
            }
        };
        let view = frame.texture.create_view(&wgpu::TextureViewDescriptor { format: Some(s.view_format), ..Default::default() });
        s.renderer.draw(&view, (s.config.width, s.config.height), &self.camera);
        s.renderer.queue().present(frame);
        Ok(())
    }

    pub fn resize(&mut self, width: u32, height: u32) {
        let Some(s) = &mut self.screen else { return };
        if width > 0 && height > 0 && (width, height) != (s.config.width, s.config.height) {
            s.config.width = width;
            s.config.height = height;
            s.surface.configure(s.renderer.device(), &s.config);
        }
    }

    pub fn orbit(&mut self, dyaw: f32, dpitch: f32) {
        self.camera.orbit(dyaw, dpitch);
    }

    pub fn zoom(&mut self, factor: f32) {
        self.camera.zoom(factor);
    }
}

impl WebPlayer {
    pub(super) fn upload_geometry(&mut self) {
        let Some(screen) = &mut self.screen else { return };
        match self.streams.as_slice() {
            [(a, _)] => screen.renderer.set_frames(a, None),
            [(a, _), (b, w)] => screen.renderer.set_frames(a, Some((b, *w))),
            _ => {}
        }
    }
}
