//! The mesh as drawn, whatever draws it (the wgpu renderer, or a page's own scene through the
//! renderer-less build): a frame's positions become, per render vertex, the placed position and
//! its normal (the format ships none); the topology gives the triangles and UVs once.

use surfcast_protocol::Topology;
use surfcast_protocol::topology::UV_SCALE;

use crate::engine::Placement;

/// Floats per render vertex in a frame stream: position, then normal.
pub const FRAME_STRIDE: usize = 6;

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[1] * b[2] - b[1] * a[2], a[2] * b[0] - b[2] * a[0], a[0] * b[1] - b[0] * a[1]]
}

/// `n` at unit length, or straight up where it has none.
fn unit_or_up(n: [f32; 3]) -> [f32; 3] {
    let r = 1.0 / (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if r.is_finite() && r > 0.0 { [n[0] * r, n[1] * r, n[2] * r] } else { [0.0, 1.0, 0.0] }
}

/// A frame's positions (one per topology position) as the drawn stream: per render vertex the
/// placed position and its normal, the area-weighted mean of its triangles' normals.
pub fn frame_vertices(topology: &Topology, positions: &[[f32; 3]], placement: Placement) -> Vec<f32> {
    let n = positions.len();
    let mut normals = vec![[0.0f32; 3]; n];
    for [a, b, c] in topology.position_triangles() {
        let (a, b, c) = (a as usize, b as usize, c as usize);
        if a >= n || b >= n || c >= n {
            continue;
        }
        let face = cross(sub(positions[b], positions[a]), sub(positions[c], positions[a]));
        for i in [a, b, c] {
            for k in 0..3 {
                normals[i][k] += face[k];
            }
        }
    }
    let (s, co) = placement.yaw.sin_cos();
    let mut out = Vec::with_capacity(topology.vertices() * FRAME_STRIDE);
    for &p in &topology.position_of {
        let i = p as usize;
        let pos = positions.get(i).copied().unwrap_or_default();
        let nrm = normals.get(i).copied().map_or([0.0, 1.0, 0.0], unit_or_up);
        let placed = placement.apply(pos);
        out.extend_from_slice(&[placed[0], placed[1], placed[2], nrm[0] * co - nrm[2] * s, nrm[1], nrm[0] * s + nrm[2] * co]);
    }
    out
}

/// The topology's UVs per render vertex, as floats in 0..1 (u, v; v down the image).
pub fn uvs(topology: &Topology) -> Vec<f32> {
    topology.uvs.iter().flat_map(|[u, v]| [f32::from(*u) / UV_SCALE, f32::from(*v) / UV_SCALE]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flat_triangle_faces_up_and_placement_moves_and_turns_it() {
        let t = Topology { positions: 3, position_of: vec![0, 1, 2], uvs: vec![[0, 0]; 3], triangles: vec![[0, 2, 1]], rest_pose: None };
        let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
        let v = frame_vertices(&t, &p, Placement::default());
        assert_eq!(v.len(), 3 * FRAME_STRIDE);
        for k in 0..3 {
            assert_eq!(&v[k * FRAME_STRIDE + 3..(k + 1) * FRAME_STRIDE], &[0.0, 1.0, 0.0], "vertex {k}'s normal");
        }
        let turned = Placement { yaw: std::f32::consts::FRAC_PI_2, offset: [5.0, 0.0] };
        let v = frame_vertices(&t, &p, turned);
        // (1, 0, 0) turned a quarter about y lands on (0, 0, 1), then moved 5 along x.
        assert!((v[FRAME_STRIDE] - 5.0).abs() < 1e-6 && (v[FRAME_STRIDE + 2] - 1.0).abs() < 1e-6, "{:?}", &v[FRAME_STRIDE..]);
    }

    #[test]
    fn a_position_without_triangles_gets_an_upward_normal() {
        let t = Topology { positions: 4, position_of: vec![0, 1, 2, 3], uvs: vec![[0, 0]; 4], triangles: vec![[0, 1, 2]], rest_pose: None };
        let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [9.0, 9.0, 9.0]];
        let v = frame_vertices(&t, &p, Placement::default());
        assert_eq!(&v[3 * FRAME_STRIDE + 3..], &[0.0, 1.0, 0.0]);
        assert_eq!(&v[3..6], &[0.0, 0.0, 1.0], "the triangle's normal by the right-hand rule");
    }
}
