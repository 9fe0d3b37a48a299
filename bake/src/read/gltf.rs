//! glTF 2.0 input: skinned and morph-target animations sampled at a fixed rate into mesh
//! sequences, one motion per clip. Named animations are clips of their own; unnamed animations
//! that cover the same time range form one clip (exporters such as COLLADA2GLTF write one
//! animation per joint).

use std::collections::HashMap;
use std::path::Path;

use glam::{Mat4, Quat, Vec3};
use gltf::animation::{Interpolation, util::ReadOutputs};

use super::obj::ObjMesh;
use crate::capture::{Capture, CaptureMotion, Image, TextureSource};
use crate::error::{BakeError, Result};

struct Channel {
    node: usize,
    times: Vec<f32>,
    interpolation: Interpolation,
    values: Values,
}

enum Values {
    Translation(Vec<Vec3>),
    Rotation(Vec<Quat>),
    Scale(Vec<Vec3>),
    Weights(Vec<f32>),
}

struct Clip {
    name: String,
    start: f32,
    end: f32,
    channels: Vec<Channel>,
}

/// A vertex of the merged mesh: bind position, morph deltas, skin.
struct Vertex {
    node: usize,
    position: Vec3,
    morphs: Vec<Vec3>,
    joints: [u16; 4],
    weights: [f32; 4],
}

pub fn load(path: &Path, fps: f32) -> Result<Capture> {
    let gerr = |message: String| BakeError::Gltf { path: path.into(), message };
    let (doc, buffers, images) = gltf::import(path).map_err(|e| gerr(format!("cannot read: {e}")))?;
    let name = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("character")
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' })
        .collect::<String>();
    let merged = merge(&doc, &buffers, &images, path)?;
    let (rep, pos_of_vertex) = weld(&merged.vertices);
    let obj = ObjMesh {
        positions: rep.iter().map(|&i| merged.vertices[i].position.to_array()).collect(),
        // glTF UVs already point down the image; topology_from_obj flips OBJ's, so flip first.
        uvs: merged.uvs.iter().map(|&[u, v]| [u, 1.0 - v]).collect(),
        faces: merged.triangles.iter().map(|t| t.map(|i| (pos_of_vertex[i as usize], i))).collect(),
    };
    let (topology, source) = super::topology::topology_from_obj(&obj, path)?;
    let clips = clips(&doc, &buffers, path)?;
    let mut motions = Vec::new();
    for clip in &clips {
        let count = (((clip.end - clip.start) * fps).floor() as usize + 1).max(1);
        let mut frames = Vec::with_capacity(count);
        for k in 0..count {
            let t = clip.start + k as f32 / fps;
            let (globals, weights) = pose(&doc, clip, t);
            let frame: Vec<[f32; 3]> =
                source.iter().map(|&p| merged.place(&merged.vertices[rep[p as usize]], &globals, &weights)).collect();
            if frame.iter().flatten().any(|c| !c.is_finite()) {
                return Err(BakeError::Frame {
                    path: path.into(),
                    motion: clip.name.clone(),
                    frame: k,
                    message: "non-finite position after skinning".into(),
                });
            }
            frames.push(frame);
        }
        motions.push(CaptureMotion {
            name: clip.name.clone(),
            fps,
            looping: true,
            sources: vec![path.to_path_buf(); frames.len()],
            frames,
        });
    }
    let image = merged.texture.unwrap_or_else(|| Image::Memory {
        name: format!("{}#base-color", path.display()),
        image: image::RgbImage::from_pixel(64, 64, image::Rgb(merged.base_color)),
    });
    let graph = crate::capture::GraphSpec::all_pairs(motions.len());
    Ok(Capture { name, topology, motions, textures: TextureSource::Shared(image), default_motion: 0, graph })
}

/// Every triangle primitive of every mesh node merged into one mesh, with the nodes' skins and
/// the first material's base colour texture (or factor).
struct Merged {
    vertices: Vec<Vertex>,
    uvs: Vec<[f32; 2]>,
    triangles: Vec<[u32; 3]>,
    skins: HashMap<usize, (Vec<usize>, Vec<Mat4>)>,
    texture: Option<Image>,
    base_color: [u8; 3],
}

fn merge(doc: &gltf::Document, buffers: &[gltf::buffer::Data], images: &[gltf::image::Data], path: &Path) -> Result<Merged> {
    let gerr = |message: String| BakeError::Gltf { path: path.into(), message };
    // Merge every triangle primitive of every mesh node into one mesh.
    let mut vertices: Vec<Vertex> = Vec::new();
    let mut uvs: Vec<[f32; 2]> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    let mut skins: HashMap<usize, (Vec<usize>, Vec<Mat4>)> = HashMap::new();
    let mut texture: Option<Image> = None;
    let mut base_color = [204u8, 204, 204];
    for node in doc.nodes() {
        let Some(mesh) = node.mesh() else { continue };
        if let Some(skin) = node.skin() {
            let reader = skin.reader(|b| Some(&buffers[b.index()]));
            let joints: Vec<usize> = skin.joints().map(|j| j.index()).collect();
            let ibm: Vec<Mat4> = match reader.read_inverse_bind_matrices() {
                Some(it) => it.map(|m| Mat4::from_cols_array_2d(&m)).collect(),
                None => vec![Mat4::IDENTITY; joints.len()],
            };
            if ibm.len() != joints.len() {
                return Err(gerr(format!("skin {} has {} joints and {} inverse bind matrices", skin.index(), joints.len(), ibm.len())));
            }
            skins.insert(node.index(), (joints, ibm));
        }
        for prim in mesh.primitives() {
            if prim.mode() != gltf::mesh::Mode::Triangles {
                continue;
            }
            let reader = prim.reader(|b| Some(&buffers[b.index()]));
            let positions: Vec<[f32; 3]> =
                reader.read_positions().ok_or_else(|| gerr(format!("mesh {} has a primitive without positions", mesh.index())))?.collect();
            let base = vertices.len() as u32;
            let tex: Vec<[f32; 2]> = match reader.read_tex_coords(0) {
                Some(t) => t.into_f32().collect(),
                None => vec![[0.0, 0.0]; positions.len()],
            };
            let joints: Vec<[u16; 4]> = match reader.read_joints(0) {
                Some(j) => j.into_u16().collect(),
                None => vec![[0; 4]; positions.len()],
            };
            let weights: Vec<[f32; 4]> = match reader.read_weights(0) {
                Some(w) => w.into_f32().collect(),
                None => vec![[0.0; 4]; positions.len()],
            };
            let morph_sets: Vec<Vec<[f32; 3]>> = reader
                .read_morph_targets()
                .map(|(p, _, _)| p.map(|it| it.collect()).unwrap_or_else(|| vec![[0.0; 3]; positions.len()]))
                .collect();
            if tex.len() != positions.len() || joints.len() != positions.len() || weights.len() != positions.len() {
                return Err(gerr(format!("mesh {}: attribute counts differ", mesh.index())));
            }
            for (i, p) in positions.iter().enumerate() {
                vertices.push(Vertex {
                    node: node.index(),
                    position: Vec3::from(*p),
                    morphs: morph_sets.iter().map(|m| Vec3::from(m.get(i).copied().unwrap_or([0.0; 3]))).collect(),
                    joints: joints[i],
                    weights: weights[i],
                });
                uvs.push(tex[i]);
            }
            let indices: Vec<u32> = match reader.read_indices() {
                Some(ix) => ix.into_u32().collect(),
                None => (0..positions.len() as u32).collect(),
            };
            for t in indices.chunks_exact(3) {
                if t.iter().any(|&i| i as usize >= positions.len()) {
                    return Err(gerr(format!("mesh {}: index out of range", mesh.index())));
                }
                triangles.push([base + t[0], base + t[1], base + t[2]]);
            }
            if texture.is_none() {
                let pbr = prim.material().pbr_metallic_roughness();
                let f = pbr.base_color_factor();
                base_color = [f[0], f[1], f[2]].map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8);
                if let Some(info) = pbr.base_color_texture() {
                    let data = &images[info.texture().source().index()];
                    texture = Some(Image::Memory {
                        name: format!("{}#image{}", path.display(), info.texture().source().index()),
                        image: to_rgb(data).ok_or_else(|| gerr("unsupported texture pixel format".into()))?,
                    });
                }
            }
        }
    }
    if triangles.is_empty() {
        return Err(gerr("no triangle meshes".into()));
    }
    Ok(Merged { vertices, uvs, triangles, skins, texture, base_color })
}

/// Vertices welded where they share position and skin (so that UV seams share positions): each
/// welded position's first vertex, and each vertex's welded position.
fn weld(vertices: &[Vertex]) -> (Vec<usize>, Vec<u32>) {
    let mut weld: HashMap<Vec<u32>, u32> = HashMap::new();
    let mut rep: Vec<usize> = Vec::new();
    let mut pos_of_vertex = Vec::with_capacity(vertices.len());
    for (i, v) in vertices.iter().enumerate() {
        let mut key: Vec<u32> = vec![v.node as u32];
        key.extend(v.position.to_array().map(f32::to_bits));
        key.extend(v.joints.map(u32::from));
        key.extend(v.weights.map(f32::to_bits));
        key.extend(v.morphs.iter().flat_map(|m| m.to_array().map(f32::to_bits)));
        let next = rep.len() as u32;
        let p = *weld.entry(key).or_insert_with(|| {
            rep.push(i);
            next
        });
        pos_of_vertex.push(p);
    }
    (rep, pos_of_vertex)
}

impl Merged {
    /// Where vertex `v` lies at a pose: its morph targets weighted, then skinned (or placed by its
    /// node).
    fn place(&self, v: &Vertex, globals: &[Mat4], weights: &HashMap<usize, Vec<f32>>) -> [f32; 3] {
        let mw = weights.get(&v.node);
        let mut local = v.position;
        for (m, d) in v.morphs.iter().enumerate() {
            local += *d * mw.and_then(|w| w.get(m)).copied().unwrap_or(0.0);
        }
        let world = match self.skins.get(&v.node) {
            Some((joints, ibm)) if v.weights.iter().any(|&w| w > 0.0) => {
                let mut acc = Vec3::ZERO;
                let total: f32 = v.weights.iter().sum();
                for j in 0..4 {
                    let w = v.weights[j] / total;
                    if w == 0.0 {
                        continue;
                    }
                    let ji = usize::from(v.joints[j]).min(joints.len() - 1);
                    acc += (globals[joints[ji]] * ibm[ji]).transform_point3(local) * w;
                }
                acc
            }
            _ => globals[v.node].transform_point3(local),
        };
        world.to_array()
    }
}

fn to_rgb(data: &gltf::image::Data) -> Option<image::RgbImage> {
    use gltf::image::Format;
    let (w, h) = (data.width, data.height);
    let px = &data.pixels;
    let rgb: Vec<u8> = match data.format {
        Format::R8G8B8 => px.clone(),
        Format::R8G8B8A8 => px.chunks_exact(4).flat_map(|c| [c[0], c[1], c[2]]).collect(),
        Format::R8 => px.iter().flat_map(|&g| [g, g, g]).collect(),
        Format::R8G8 => px.chunks_exact(2).flat_map(|c| [c[0], c[0], c[0]]).collect(),
        _ => return None,
    };
    image::RgbImage::from_raw(w, h, rgb)
}

fn clips(doc: &gltf::Document, buffers: &[gltf::buffer::Data], path: &Path) -> Result<Vec<Clip>> {
    let mut clips: Vec<Clip> = Vec::new();
    let mut unnamed: Vec<(f32, f32, usize)> = Vec::new();
    for anim in doc.animations() {
        let mut channels = Vec::new();
        let (mut start, mut end) = (f32::INFINITY, f32::NEG_INFINITY);
        for ch in anim.channels() {
            let reader = ch.reader(|b| Some(&buffers[b.index()]));
            let Some(times) = reader.read_inputs() else { continue };
            let times: Vec<f32> = times.collect();
            let Some(outputs) = reader.read_outputs() else { continue };
            let values = match outputs {
                ReadOutputs::Translations(t) => Values::Translation(t.map(Vec3::from).collect()),
                ReadOutputs::Rotations(r) => Values::Rotation(r.into_f32().map(Quat::from_array).collect()),
                ReadOutputs::Scales(s) => Values::Scale(s.map(Vec3::from).collect()),
                ReadOutputs::MorphTargetWeights(w) => Values::Weights(w.into_f32().collect()),
            };
            if let (Some(&a), Some(&b)) = (times.first(), times.last()) {
                start = start.min(a);
                end = end.max(b);
            }
            channels.push(Channel { node: ch.target().node().index(), times, interpolation: ch.sampler().interpolation(), values });
        }
        if channels.is_empty() {
            continue;
        }
        match anim.name().filter(|n| !n.is_empty()) {
            Some(n) => clips.push(Clip { name: n.to_string(), start, end, channels }),
            None => match unnamed.iter().find(|u| (u.0 - start).abs() < 1e-4 && (u.1 - end).abs() < 1e-4) {
                Some(&(_, _, ci)) => clips[ci].channels.extend(channels),
                None => {
                    unnamed.push((start, end, clips.len()));
                    clips.push(Clip { name: String::new(), start, end, channels });
                }
            },
        }
    }
    let unnamed_count = clips.iter().filter(|c| c.name.is_empty()).count();
    let mut k = 0;
    for c in &mut clips {
        if c.name.is_empty() {
            c.name = if unnamed_count == 1 { "animation".into() } else { format!("clip{k}") };
            k += 1;
        }
    }
    if clips.is_empty() {
        // A still mesh is a one-frame motion.
        clips.push(Clip { name: "still".into(), start: 0.0, end: 0.0, channels: Vec::new() });
    }
    let mut seen = std::collections::HashSet::new();
    for c in &clips {
        if !seen.insert(c.name.clone()) {
            return Err(BakeError::Gltf { path: path.into(), message: format!("two animations are named '{}'", c.name) });
        }
    }
    Ok(clips)
}

/// Global transforms of every node, and morph weights by node, at time `t` of a clip.
fn pose(doc: &gltf::Document, clip: &Clip, t: f32) -> (Vec<Mat4>, HashMap<usize, Vec<f32>>) {
    let n = doc.nodes().count();
    let mut trs: Vec<(Vec3, Quat, Vec3)> = doc
        .nodes()
        .map(|node| {
            let (t, r, s) = node.transform().decomposed();
            (Vec3::from(t), Quat::from_array(r), Vec3::from(s))
        })
        .collect();
    let mut weights: HashMap<usize, Vec<f32>> = HashMap::new();
    for node in doc.nodes() {
        if let Some(w) = node.mesh().and_then(|m| m.weights().map(<[f32]>::to_vec)) {
            weights.insert(node.index(), w);
        }
    }
    for ch in &clip.channels {
        let (i, j, a) = locate(&ch.times, t, ch.interpolation);
        let cubic = ch.interpolation == Interpolation::CubicSpline;
        match &ch.values {
            Values::Translation(v) => trs[ch.node].0 = lerp3(key(v, i, cubic), key(v, j, cubic), a),
            Values::Scale(v) => trs[ch.node].2 = lerp3(key(v, i, cubic), key(v, j, cubic), a),
            Values::Rotation(v) => trs[ch.node].1 = key(v, i, cubic).normalize().slerp(key(v, j, cubic).normalize(), a),
            Values::Weights(w) => {
                let keys = ch.times.len().max(1);
                let per = w.len() / keys / if cubic { 3 } else { 1 };
                let get = |k: usize, m: usize| w.get(if cubic { (k * 3 + 1) * per + m } else { k * per + m }).copied().unwrap_or(0.0);
                weights.insert(ch.node, (0..per).map(|m| get(i, m) + (get(j, m) - get(i, m)) * a).collect());
            }
        }
    }
    let mut global = vec![Mat4::IDENTITY; n];
    fn walk(node: gltf::Node, parent: Mat4, trs: &[(Vec3, Quat, Vec3)], global: &mut [Mat4]) {
        let (t, r, s) = trs[node.index()];
        let m = parent * Mat4::from_scale_rotation_translation(s, r, t);
        global[node.index()] = m;
        for c in node.children() {
            walk(c, m, trs, global);
        }
    }
    let scene = doc.default_scene().or_else(|| doc.scenes().next());
    match scene {
        Some(s) => s.nodes().for_each(|root| walk(root, Mat4::IDENTITY, &trs, &mut global)),
        None => doc.nodes().for_each(|root| walk(root, Mat4::IDENTITY, &trs, &mut global)),
    }
    (global, weights)
}

fn key<T: Copy>(v: &[T], k: usize, cubic: bool) -> T {
    // Cubic-spline outputs hold (in-tangent, value, out-tangent) per key; the value is used.
    let idx = if cubic { k * 3 + 1 } else { k };
    v[idx.min(v.len() - 1)]
}

fn lerp3(a: Vec3, b: Vec3, t: f32) -> Vec3 {
    a + (b - a) * t
}

/// Keys around `t` and the blend between them.
fn locate(times: &[f32], t: f32, interp: Interpolation) -> (usize, usize, f32) {
    if times.len() < 2 || t <= times[0] {
        return (0, 0, 0.0);
    }
    let last = times.len() - 1;
    if t >= times[last] {
        return (last, last, 0.0);
    }
    let j = times.partition_point(|&x| x <= t).min(last);
    let i = j - 1;
    let span = times[j] - times[i];
    let a = if span > 0.0 { (t - times[i]) / span } else { 0.0 };
    if interp == Interpolation::Step { (i, i, 0.0) } else { (i, j, a) }
}
