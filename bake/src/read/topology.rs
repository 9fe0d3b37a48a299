//! The canonical topology from a reference OBJ: every reader goes through it.

use std::collections::HashMap;
use std::path::Path;

use surfcast_protocol::topology::{Topology, UV_SCALE};

use super::obj::ObjMesh;
use crate::error::{BakeError, Result};

/// Canonical topology from a reference OBJ: render vertices are the distinct (position, uv)
/// corners in order of first use, positions are numbered in order of first use. Returns the
/// topology and, for each topology position, the OBJ vertex it came from.
pub fn topology_from_obj(mesh: &ObjMesh, path: &Path) -> Result<(Topology, Vec<u32>)> {
    if mesh.faces.is_empty() {
        return Err(BakeError::Obj { path: path.into(), line: 0, message: "no faces".into() });
    }
    let mut pos_index: HashMap<u32, u32> = HashMap::new();
    let mut source = Vec::new();
    let mut corner_index: HashMap<(u32, u32), u32> = HashMap::new();
    let mut position_of = Vec::new();
    let mut uvs = Vec::new();
    let mut triangles = Vec::with_capacity(mesh.faces.len());
    for face in &mesh.faces {
        let mut tri = [0u32; 3];
        for (k, &(v, t)) in face.iter().enumerate() {
            let next = corner_index.len() as u32;
            tri[k] = *corner_index.entry((v, t)).or_insert_with(|| {
                let np = pos_index.len() as u32;
                let p = *pos_index.entry(v).or_insert_with(|| {
                    source.push(v);
                    np
                });
                position_of.push(p);
                uvs.push((v, t));
                next
            });
        }
        triangles.push(tri);
    }
    let mut quantized = Vec::with_capacity(uvs.len());
    for &(_, t) in &uvs {
        let [u, v] = mesh.uvs[t as usize];
        const EPS: f32 = 1e-4;
        if !(-EPS..=1.0 + EPS).contains(&u) || !(-EPS..=1.0 + EPS).contains(&v) {
            return Err(BakeError::Obj {
                path: path.into(),
                line: 0,
                message: format!("texture coordinate {} ({u}, {v}) is outside 0..1", t + 1),
            });
        }
        // OBJ's v points up the image; ours points down.
        quantized.push([quantize_uv(u), quantize_uv(1.0 - v)]);
    }
    let topology = Topology { positions: source.len() as u32, position_of, uvs: quantized, triangles, rest_pose: None };
    Ok((topology, source))
}

pub fn quantize_uv(c: f32) -> u16 {
    (c.clamp(0.0, 1.0) * UV_SCALE).round() as u16
}
