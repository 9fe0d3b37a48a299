//! The renderer (wgpu: WebGL2 or WebGPU in the browser, Vulkan or GL natively). The topology
//! (indices, UVs) is uploaded once; per frame only positions with their normals (recomputed from
//! the positions: the format ships none) and the textures change. Two frames blend on the GPU.
//! A floor lit by a virtual light receives the character's shadow from a depth map, softened by
//! 3x3 percentage-closer filtering.
//!
//! - [`frame_vertices`] (the `mesh` module's, re-exported): positions to the interleaved
//!   position + normal stream, placed.
//! - [`Camera`]: the orbit camera.
//! - [`Renderer`]: pipelines, buffers, textures and the passes (shadow, floor, character).
//! - `offscreen` (native): a headless device and a frame read back to RGBA bytes.

mod buffers;
mod camera;
#[cfg(not(target_arch = "wasm32"))]
pub mod offscreen;
mod pipelines;

use glam::{Mat4, Vec3};
use surfcast_protocol::Topology;

pub use crate::mesh::{FRAME_STRIDE, frame_vertices};
use buffers::{MeshBuffers, floor_vertices};
pub use camera::Camera;
use pipelines::{Layouts, Pipelines};

const SHADOW_SIZE: u32 = 2048;
const DEPTH: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// The background (linear RGB); the floor fades into it at its edge (shader.wgsl, `sky`).
const SKY: [f64; 3] = [0.52, 0.58, 0.68];

/// The light's view of the scene: an orthographic box around the character, looking along the
/// light direction.
fn light_view_proj(light: Vec3, centre: Vec3, radius: f32) -> Mat4 {
    let eye = centre + light * radius * 3.0;
    let up = if light.abs().y > 0.99 { Vec3::Z } else { Vec3::Y };
    let view = Mat4::look_at_rh(eye, centre, up);
    let proj = Mat4::orthographic_rh(-radius, radius, -radius, radius, radius * 0.5, radius * 6.0);
    proj * view
}

#[repr(C)]
#[derive(Clone, Copy)]
struct Globals {
    view_proj: [[f32; 4]; 4],
    light_view_proj: [[f32; 4]; 4],
    light_dir: [f32; 4],
    params: [f32; 4],
}

impl Globals {
    fn bytes(&self) -> Vec<u8> {
        let mut v = Vec::with_capacity(160);
        for m in [&self.view_proj, &self.light_view_proj] {
            for col in m {
                for x in col {
                    v.extend_from_slice(&x.to_le_bytes());
                }
            }
        }
        for x in self.light_dir.iter().chain(&self.params) {
            v.extend_from_slice(&x.to_le_bytes());
        }
        v
    }
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Everything on the GPU for one character.
#[derive(Debug)]
pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    format: wgpu::TextureFormat,
    character: wgpu::RenderPipeline,
    shadow: wgpu::RenderPipeline,
    floor: wgpu::RenderPipeline,
    globals: wgpu::Buffer,
    scene_group: wgpu::BindGroup,
    shadow_group: wgpu::BindGroup,
    texture_layout: wgpu::BindGroupLayout,
    texture_sampler: wgpu::Sampler,
    textures: [(wgpu::Texture, wgpu::TextureView); 2],
    texture_group: wgpu::BindGroup,
    uv: wgpu::Buffer,
    index: wgpu::Buffer,
    index_count: u32,
    frames: [wgpu::Buffer; 2],
    floor_vertices: wgpu::Buffer,
    shadow_view: wgpu::TextureView,
    depth: Option<(wgpu::TextureView, (u32, u32))>,
    weight: f32,
    bounds: ([f32; 3], [f32; 3]),
    floor_size: f32,
}

fn texture(device: &wgpu::Device, width: u32, height: u32) -> (wgpu::Texture, wgpu::TextureView) {
    let t = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("character texture"),
        size: wgpu::Extent3d { width: width.max(1), height: height.max(1), depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba8UnormSrgb,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST | wgpu::TextureUsages::RENDER_ATTACHMENT,
        view_formats: &[],
    });
    let v = t.create_view(&wgpu::TextureViewDescriptor::default());
    (t, v)
}

impl Renderer {
    /// Uploads the topology; `format` is the colour target's format, `bounds` the character's
    /// box (min, max) over all frames, which places the floor and the light.
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        format: wgpu::TextureFormat,
        topology: &Topology,
        bounds: ([f32; 3], [f32; 3]),
    ) -> Self {
        let layouts = Layouts::new(device);
        let Pipelines { character, shadow, floor } = Pipelines::new(device, format, &layouts);
        let Layouts { globals: globals_layout, scene: scene_layout, texture: texture_layout } = layouts;
        let globals = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("globals"),
            size: 160,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let shadow_texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("shadow map"),
            size: wgpu::Extent3d { width: SHADOW_SIZE, height: SHADOW_SIZE, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let shadow_view = shadow_texture.create_view(&wgpu::TextureViewDescriptor::default());
        let shadow_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("shadow"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            compare: Some(wgpu::CompareFunction::LessEqual),
            ..Default::default()
        });
        let scene_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("scene"),
            layout: &scene_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: globals.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&shadow_view) },
                wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::Sampler(&shadow_sampler) },
            ],
        });
        let shadow_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &globals_layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: globals.as_entire_binding() }],
        });
        let texture_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("texture"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            ..Default::default()
        });
        let textures = [texture(device, 1, 1), texture(device, 1, 1)];
        let texture_group = Self::texture_group(device, &texture_layout, &textures, &texture_sampler);

        let MeshBuffers { uv, index, frames } = MeshBuffers::new(device, topology);
        let (floor_vertices, floor_size) = floor_vertices(device, bounds);
        Self {
            device: device.clone(),
            queue: queue.clone(),
            format,
            character,
            shadow,
            floor,
            globals,
            scene_group,
            shadow_group,
            texture_layout,
            texture_sampler,
            textures,
            texture_group,
            uv,
            index,
            index_count: (topology.triangles.len() * 3) as u32,
            frames,
            floor_vertices,
            shadow_view,
            depth: None,
            weight: 0.0,
            bounds,
            floor_size,
        }
    }

    fn texture_group(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        t: &[(wgpu::Texture, wgpu::TextureView); 2],
        sampler: &wgpu::Sampler,
    ) -> wgpu::BindGroup {
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("textures"),
            layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&t[0].1) },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&t[1].1) },
                wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::Sampler(sampler) },
            ],
        })
    }

    pub fn format(&self) -> wgpu::TextureFormat {
        self.format
    }

    /// The frames to draw: stream `a` (from [`frame_vertices`]) and, for a blend, `b` with the
    /// weight of `b`.
    pub fn set_frames(&mut self, a: &[f32], b: Option<(&[f32], f32)>) {
        self.queue.write_buffer(&self.frames[0], 0, &f32_bytes(a));
        match b {
            Some((b, w)) => {
                self.queue.write_buffer(&self.frames[1], 0, &f32_bytes(b));
                self.weight = w.clamp(0.0, 1.0);
            }
            None => {
                self.queue.write_buffer(&self.frames[1], 0, &f32_bytes(a));
                self.weight = 0.0;
            }
        }
    }

    /// Makes texture slot `slot` (0: frame a, 1: frame b) `width` x `height`, returning the
    /// texture to copy an image into (a new one when the size changes).
    pub fn texture_slot(&mut self, slot: usize, width: u32, height: u32) -> &wgpu::Texture {
        let slot = slot.min(1);
        let size = self.textures[slot].0.size();
        if (size.width, size.height) != (width.max(1), height.max(1)) {
            self.textures[slot] = texture(&self.device, width, height);
            self.texture_group = Self::texture_group(&self.device, &self.texture_layout, &self.textures, &self.texture_sampler);
        }
        &self.textures[slot].0
    }

    /// Uploads decoded RGBA8 (sRGB) pixels into a texture slot.
    pub fn set_texture_rgba(&mut self, slot: usize, width: u32, height: u32, rgba: &[u8]) {
        if rgba.len() != (width as usize) * (height as usize) * 4 {
            return;
        }
        let queue = self.queue.clone();
        let t = self.texture_slot(slot, width, height);
        queue.write_texture(
            wgpu::TexelCopyTextureInfo { texture: t, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
            rgba,
            wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(width * 4), rows_per_image: Some(height) },
            wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
        );
    }

    /// Draws the scene into `target` (`size` pixels, the renderer's format).
    pub fn draw(&mut self, target: &wgpu::TextureView, size: (u32, u32), camera: &Camera) {
        let (w, h) = (size.0.max(1), size.1.max(1));
        if self.depth.as_ref().is_none_or(|d| d.1 != (w, h)) {
            let t = self.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("depth"),
                size: wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: DEPTH,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                view_formats: &[],
            });
            self.depth = Some((t.create_view(&wgpu::TextureViewDescriptor::default()), (w, h)));
        }
        let (lo, hi) = (Vec3::from(self.bounds.0), Vec3::from(self.bounds.1));
        let centre = (lo + hi) * 0.5;
        let radius = ((hi - lo).length() * 0.5).max(0.1) * 1.6;
        let light = Vec3::new(0.45, 1.0, 0.55).normalize();
        let globals = Globals {
            view_proj: camera.view_proj(w as f32 / h as f32).to_cols_array_2d(),
            light_view_proj: light_view_proj(light, centre, radius).to_cols_array_2d(),
            light_dir: [light.x, light.y, light.z, 1.0 / SHADOW_SIZE as f32],
            params: [self.weight, self.floor_size, 0.0, 0.0],
        };
        self.queue.write_buffer(&self.globals, 0, &globals.bytes());
        let mut encoder = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("shadow"),
                color_attachments: &[],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.shadow_view,
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Store }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.shadow);
            pass.set_bind_group(0, &self.shadow_group, &[]);
            self.character_buffers(&mut pass);
            pass.draw_indexed(0..self.index_count, 0, 0..1);
        }
        {
            let depth = self.depth.as_ref().map(|d| &d.0);
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: target,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color { r: SKY[0], g: SKY[1], b: SKY[2], a: 1.0 }),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: depth.map(|view| wgpu::RenderPassDepthStencilAttachment {
                    view,
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.floor);
            pass.set_bind_group(0, &self.scene_group, &[]);
            pass.set_vertex_buffer(0, self.floor_vertices.slice(..));
            pass.draw(0..6, 0..1);
            pass.set_pipeline(&self.character);
            pass.set_bind_group(0, &self.scene_group, &[]);
            pass.set_bind_group(1, &self.texture_group, &[]);
            self.character_buffers(&mut pass);
            pass.draw_indexed(0..self.index_count, 0, 0..1);
        }
        self.queue.submit([encoder.finish()]);
    }

    fn character_buffers(&self, pass: &mut wgpu::RenderPass<'_>) {
        pass.set_vertex_buffer(0, self.uv.slice(..));
        pass.set_vertex_buffer(1, self.frames[0].slice(..));
        pass.set_vertex_buffer(2, self.frames[1].slice(..));
        pass.set_index_buffer(self.index.slice(..), wgpu::IndexFormat::Uint32);
    }

    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }
}
