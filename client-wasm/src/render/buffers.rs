//! The character's buffers (UVs and indices once, two frame streams) and the floor's quad.

use glam::Vec3;
use surfcast_protocol::Topology;
use wgpu::util::DeviceExt;

use super::{FRAME_STRIDE, f32_bytes};

pub(super) struct MeshBuffers {
    pub(super) uv: wgpu::Buffer,
    pub(super) index: wgpu::Buffer,
    pub(super) frames: [wgpu::Buffer; 2],
}

impl MeshBuffers {
    pub(super) fn new(device: &wgpu::Device, topology: &Topology) -> MeshBuffers {
        let uvs = crate::mesh::uvs(topology);
        let uv = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("uv"),
            contents: &f32_bytes(&uvs),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let indices: Vec<u8> = topology.triangles.iter().flatten().flat_map(|i| i.to_le_bytes()).collect();
        let index = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("indices"),
            contents: &indices,
            usage: wgpu::BufferUsages::INDEX,
        });
        let frame_bytes = (topology.vertices() * FRAME_STRIDE * 4).max(4) as u64;
        let frame = |label| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: frame_bytes,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let frames = [frame("frame a"), frame("frame b")];
        MeshBuffers { uv, index, frames }
    }
}

/// The floor under the character's box: a square four times its largest side (at least 2 m),
/// and that half-size.
pub(super) fn floor_vertices(device: &wgpu::Device, bounds: ([f32; 3], [f32; 3])) -> (wgpu::Buffer, f32) {
    let (lo, hi) = (Vec3::from(bounds.0), Vec3::from(bounds.1));
    let floor_size = ((hi - lo).max_element() * 4.0).max(2.0);
    let (cx, cz, y) = ((lo.x + hi.x) * 0.5, (lo.z + hi.z) * 0.5, lo.y);
    let corners = [
        [cx - floor_size, y, cz - floor_size],
        [cx + floor_size, y, cz - floor_size],
        [cx + floor_size, y, cz + floor_size],
        [cx - floor_size, y, cz - floor_size],
        [cx + floor_size, y, cz + floor_size],
        [cx - floor_size, y, cz + floor_size],
    ];
    let floor_vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("floor"),
        contents: &f32_bytes(&corners.concat()),
        usage: wgpu::BufferUsages::VERTEX,
    });
    (floor_vertices, floor_size)
}
