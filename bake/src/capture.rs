//! A capture in memory: one topology, and per motion a sequence of frames of positions, plus
//! where each frame's texture comes from. Readers of each input kind (capture folders here,
//! glTF in `gltf_import`) produce this; bake and inspect consume it.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use rayon::prelude::*;
use serde::Deserialize;
use surfcast_protocol::topology::{Topology, UV_SCALE};

use crate::error::{BakeError, Result, io};
use crate::obj::{self, ObjMesh};

/// The file that describes a capture folder.
pub const CONFIG_FILE: &str = "character.toml";

#[derive(Debug, Clone)]
pub struct Capture {
    pub name: String,
    pub topology: Topology,
    pub motions: Vec<CaptureMotion>,
    pub textures: TextureSource,
    /// Name of the motion a player starts with.
    pub default_motion: usize,
    /// Which motion may follow which, and the parametric nodes.
    pub graph: crate::graph::GraphSpec,
}

#[derive(Debug, Clone)]
pub struct CaptureMotion {
    pub name: String,
    pub fps: f32,
    pub looping: bool,
    /// `frames[f][p]`: position `p` of frame `f`, metres, y up, in topology order.
    pub frames: Vec<Vec<[f32; 3]>>,
    /// Where each frame came from, for error messages.
    pub sources: Vec<PathBuf>,
}

/// An image in memory or on disk, or a texture to extract from camera images when loaded.
#[derive(Debug, Clone)]
pub enum Image {
    File(PathBuf),
    Memory { name: String, image: image::RgbImage },
    Extract(Arc<Extraction>),
}

/// A frame's texture to extract (`crate::extract`) from the images of calibrated cameras.
#[derive(Debug)]
pub struct Extraction {
    pub rig: Arc<Rig>,
    /// The folder of this frame's camera images (one per camera, named as the camera).
    pub frame_dir: PathBuf,
    pub positions: Vec<[f32; 3]>,
    /// The true texture, where the capture has one (synthetic captures do), to measure the
    /// extraction against.
    pub reference: Option<PathBuf>,
}

/// What every frame's extraction shares: the cameras, the topology, the options.
#[derive(Debug)]
pub struct Rig {
    pub cameras: Vec<crate::cameras::Camera>,
    pub topology: Topology,
    pub options: crate::extract::Options,
}

impl Extraction {
    /// The frame's camera images, each checked against its camera's size.
    pub fn views(&self) -> Result<Vec<image::RgbImage>> {
        self.rig
            .cameras
            .par_iter()
            .map(|c| {
                let path = crate::cameras::image_path(&self.frame_dir, c);
                let img = image::open(&path)
                    .map_err(|e| BakeError::Texture { path: path.clone(), message: format!("cannot read camera image: {e}") })?
                    .to_rgb8();
                c.check_image_size(img.dimensions()).map_err(|message| BakeError::Texture { path, message })?;
                Ok(img)
            })
            .collect()
    }

    pub fn run(&self) -> Result<crate::extract::Extracted> {
        let images = self.views()?;
        let views: Vec<crate::extract::View<'_>> =
            self.rig.cameras.iter().zip(&images).map(|(camera, image)| crate::extract::View { camera, image }).collect();
        Ok(crate::extract::extract(&self.rig.topology, &self.positions, &views, &self.rig.options))
    }
}

impl Image {
    pub fn describe(&self) -> PathBuf {
        match self {
            Image::File(p) => p.clone(),
            Image::Memory { name, .. } => PathBuf::from(name),
            Image::Extract(e) => e.frame_dir.clone(),
        }
    }

    pub fn load(&self) -> Result<image::RgbImage> {
        match self {
            Image::Memory { image, .. } => Ok(image.clone()),
            Image::File(p) => {
                let img = image::open(p).map_err(|e| BakeError::Texture { path: p.clone(), message: format!("cannot read image: {e}") })?;
                Ok(img.to_rgb8())
            }
            Image::Extract(e) => Ok(e.run()?.texture),
        }
    }

    pub fn dimensions(&self) -> Result<(u32, u32)> {
        match self {
            Image::Memory { image, .. } => Ok(image.dimensions()),
            Image::File(p) => {
                image::image_dimensions(p).map_err(|e| BakeError::Texture { path: p.clone(), message: format!("cannot read image: {e}") })
            }
            Image::Extract(e) => Ok((e.rig.options.size, e.rig.options.size)),
        }
    }
}

#[derive(Debug, Clone)]
pub enum TextureSource {
    /// One texture for every frame.
    Shared(Image),
    /// `per_frame[motion][frame]`.
    PerFrame(Vec<Vec<Image>>),
}

impl TextureSource {
    pub fn first(&self) -> &Image {
        match self {
            TextureSource::Shared(i) => i,
            TextureSource::PerFrame(m) => &m[0][0],
        }
    }
}

/// How to read a capture.
#[derive(Debug, Clone)]
pub struct LoadOptions {
    /// Rate at which glTF clips are sampled into frames (capture folders give their own).
    pub gltf_fps: f32,
    /// A progress bar while frames are read.
    pub progress: bool,
}

impl Default for LoadOptions {
    fn default() -> Self {
        Self { gltf_fps: 25.0, progress: false }
    }
}

impl Capture {
    /// Reads a capture: a folder with `character.toml`, or a `.gltf` / `.glb` file.
    pub fn load(path: &Path, options: &LoadOptions) -> Result<Self> {
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("gltf" | "glb") => {
                let f = options.gltf_fps;
                if !(f > 0.0 && f.is_finite() && f <= 1000.0) {
                    return Err(BakeError::Invalid(format!("glTF sampling rate {f} must be in (0, 1000] frames per second")));
                }
                crate::gltf_import::load(path, f)
            }
            _ if path.is_dir() => load_folder(path, options.progress),
            _ if !path.exists() => Err(BakeError::Config { path: path.into(), message: "no such file or folder".into() }),
            _ => Err(BakeError::Config {
                path: path.into(),
                message: format!("not a capture: expected a folder with {CONFIG_FILE} or a .gltf/.glb file"),
            }),
        }
    }

    pub fn total_frames(&self) -> usize {
        self.motions.iter().map(|m| m.frames.len()).sum()
    }

    /// Smallest box holding every position of every frame.
    pub fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        let mut min = [f32::INFINITY; 3];
        let mut max = [f32::NEG_INFINITY; 3];
        for p in self.motions.iter().flat_map(|m| m.frames.iter().flatten()) {
            for a in 0..3 {
                min[a] = min[a].min(p[a]);
                max[a] = max[a].max(p[a]);
            }
        }
        (min, max)
    }
}

/// `character.toml`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub name: String,
    /// Frames per second of every motion that does not give its own.
    pub fps: f32,
    /// One texture for all frames. Without it, each frame has its own texture in
    /// `textures/<motion>/<frame stem>.jpg|png` (or the motion's `textures` folder).
    pub texture: Option<String>,
    /// A folder of calibrated cameras (`cameras.toml`, or COLMAP's `cameras.txt` and
    /// `images.txt`) with each frame's images in `<motion>/<frame stem>/`: the textures are
    /// extracted from them instead of read from `textures/`.
    pub cameras: Option<String>,
    /// Side of the extracted textures in texels (default 1024).
    pub texture_size: Option<u32>,
    /// Cameras blended per texel when extracting (default 3).
    pub extract_best: Option<usize>,
    /// An OBJ whose `vt` and `f` lines serve frames that hold only `v` lines.
    pub topology: Option<String>,
    /// Length unit of the OBJ coordinates: "m" (default), "cm" or "mm".
    pub units: Option<String>,
    /// The motion a player starts with (default: the first looping motion, else the first).
    pub default_motion: Option<String>,
    #[serde(rename = "motion", default)]
    pub motions: Vec<MotionConfig>,
    /// Which motion may follow which (`*` for every motion). None: every motion may follow every
    /// other.
    #[serde(rename = "edge", default)]
    pub edges: Vec<EdgeConfig>,
    #[serde(rename = "parametric", default)]
    pub parametric: Vec<ParametricConfig>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EdgeConfig {
    pub from: String,
    pub to: String,
}

/// Motions blended by a parameter: `motions = ["walk", "jog"]`, `values = [1.4, 3.0]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParametricConfig {
    pub name: String,
    pub parameter: String,
    pub motions: Vec<String>,
    pub values: Vec<f32>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionConfig {
    pub name: String,
    /// Folder of the motion's OBJ files, one per frame, in name order.
    pub frames: String,
    #[serde(rename = "loop", default)]
    pub looping: bool,
    pub fps: Option<f32>,
    /// Folder of the motion's per-frame textures.
    pub textures: Option<String>,
}

pub fn read_config(dir: &Path) -> Result<Config> {
    let path = dir.join(CONFIG_FILE);
    let text = std::fs::read_to_string(&path).map_err(io(&path))?;
    toml::from_str(&text).map_err(|e| BakeError::Config { path, message: e.to_string().trim_end().to_string() })
}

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
    let topology = Topology { positions: source.len() as u32, position_of, uvs: quantized, triangles };
    Ok((topology, source))
}

pub fn quantize_uv(c: f32) -> u16 {
    (c.clamp(0.0, 1.0) * UV_SCALE).round() as u16
}

fn unit_scale(units: Option<&str>, path: &Path) -> Result<f32> {
    match units.unwrap_or("m") {
        "m" => Ok(1.0),
        "cm" => Ok(0.01),
        "mm" => Ok(0.001),
        other => Err(BakeError::Config { path: path.into(), message: format!("unknown units '{other}' (expected m, cm or mm)") }),
    }
}

fn sorted_files(dir: &Path, exts: &[&str]) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io(dir))? {
        let p = entry.map_err(io(dir))?.path();
        let ext = p.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        if p.is_file() && ext.as_deref().is_some_and(|e| exts.contains(&e)) {
            files.push(p);
        }
    }
    files.sort();
    Ok(files)
}

fn load_folder(dir: &Path, progress: bool) -> Result<Capture> {
    let config_path = dir.join(CONFIG_FILE);
    let config = read_config(dir)?;
    let cfg_err = |message: String| BakeError::Config { path: config_path.clone(), message };
    if config.motions.is_empty() {
        return Err(cfg_err("no [[motion]] tables".into()));
    }
    if !surfcast_protocol::manifest::is_safe_file_name(&config.name) {
        return Err(cfg_err(format!("name '{}' must be letters, digits, '.', '-' or '_'", config.name)));
    }
    let scale = unit_scale(config.units.as_deref(), &config_path)?;
    let mut seen = std::collections::HashSet::new();
    for m in &config.motions {
        if m.name.is_empty() || !seen.insert(m.name.as_str()) {
            return Err(cfg_err(format!("motion name '{}' is empty or used twice", m.name)));
        }
    }
    let fps_ok = |f: f32| f > 0.0 && f.is_finite() && f <= 1000.0;
    if !fps_ok(config.fps) {
        return Err(cfg_err(format!("fps {} must be in (0, 1000]", config.fps)));
    }
    // Frame files of every motion.
    let mut frame_files = Vec::new();
    for m in &config.motions {
        let folder = dir.join(&m.frames);
        if !folder.is_dir() {
            return Err(BakeError::EmptyMotion { motion: m.name.clone(), path: folder });
        }
        let files = sorted_files(&folder, &["obj"])?;
        if files.is_empty() {
            return Err(BakeError::EmptyMotion { motion: m.name.clone(), path: folder });
        }
        if let Some(f) = m.fps
            && !fps_ok(f)
        {
            return Err(cfg_err(format!("motion '{}': fps {f} must be in (0, 1000]", m.name)));
        }
        frame_files.push(files);
    }
    // The reference topology: the topology file, or the first frame of the first motion.
    let reference_path = match &config.topology {
        Some(t) => dir.join(t),
        None => frame_files[0][0].clone(),
    };
    let reference = obj::read(&reference_path)?;
    let (topology, source) = topology_from_obj(&reference, &reference_path)?;
    let obj_vertices = reference.positions.len();
    // Every frame, in parallel.
    let bar = crate::progress::Progress::new(progress, "reading", frame_files.iter().map(|f| f.len() as u64).sum());
    let mut motions = Vec::with_capacity(config.motions.len());
    for (m, files) in config.motions.iter().zip(&frame_files) {
        let frames = files
            .par_iter()
            .enumerate()
            .map(|(f, path)| {
                let r = read_frame(path, &m.name, f, &reference, obj_vertices, &source, scale);
                bar.inc();
                r
            })
            .collect::<Result<Vec<_>>>()?;
        motions.push(CaptureMotion {
            name: m.name.clone(),
            fps: m.fps.unwrap_or(config.fps),
            looping: m.looping,
            frames,
            sources: files.clone(),
        });
    }
    bar.finish();
    // Textures.
    let textures = match (&config.texture, &config.cameras) {
        (Some(_), Some(_)) => {
            return Err(cfg_err("'texture' and 'cameras' exclude each other: textures are either given or extracted".into()));
        }
        (None, Some(c)) => {
            let folder = dir.join(c);
            let cameras = crate::cameras::load(&folder)?;
            let size = config.texture_size.unwrap_or(1024);
            if !(16..=8192).contains(&size) {
                return Err(cfg_err(format!("texture_size {size} must be in 16..=8192")));
            }
            let best = config.extract_best.unwrap_or(3);
            if best == 0 {
                return Err(cfg_err("extract_best must be at least 1".into()));
            }
            let rig = Arc::new(Rig {
                cameras,
                topology: topology.clone(),
                options: crate::extract::Options { size, best, ..Default::default() },
            });
            let mut per = Vec::new();
            for ((m, files), motion) in config.motions.iter().zip(&frame_files).zip(&motions) {
                let tex_folder = texture_folder(dir, m);
                let mut list = Vec::with_capacity(files.len());
                for (f, obj_path) in files.iter().enumerate() {
                    let stem = obj_path.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
                    let frame_dir = folder.join(&m.name).join(stem);
                    // Every camera's image must be there and of its calibrated size.
                    for cam in &rig.cameras {
                        let path = crate::cameras::image_path(&frame_dir, cam);
                        let d = image::image_dimensions(&path).map_err(|e| BakeError::Frame {
                            path: path.clone(),
                            motion: m.name.clone(),
                            frame: f,
                            message: format!("camera image missing or unreadable: {e}"),
                        })?;
                        cam.check_image_size(d).map_err(|message| BakeError::Frame { path, motion: m.name.clone(), frame: f, message })?;
                    }
                    let reference = frame_texture(&tex_folder, stem);
                    list.push(Image::Extract(Arc::new(Extraction {
                        rig: rig.clone(),
                        frame_dir,
                        positions: motion.frames[f].clone(),
                        reference,
                    })));
                }
                per.push(list);
            }
            TextureSource::PerFrame(per)
        }
        (Some(t), None) => {
            let p = dir.join(t);
            if !p.is_file() {
                return Err(BakeError::Texture { path: p, message: "texture file not found".into() });
            }
            TextureSource::Shared(Image::File(p))
        }
        (None, None) => {
            let mut per = Vec::new();
            for (m, files) in config.motions.iter().zip(&frame_files) {
                let folder = texture_folder(dir, m);
                let mut list = Vec::with_capacity(files.len());
                for (f, obj_path) in files.iter().enumerate() {
                    let stem = obj_path.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
                    match frame_texture(&folder, stem) {
                        Some(p) => list.push(Image::File(p)),
                        None => {
                            return Err(BakeError::Frame {
                                path: folder.join(format!("{stem}.jpg")),
                                motion: m.name.clone(),
                                frame: f,
                                message: "texture missing (no 'texture' key in character.toml, so every frame needs its own)".into(),
                            });
                        }
                    }
                }
                per.push(list);
            }
            TextureSource::PerFrame(per)
        }
    };
    check_texture_sizes(&textures)?;
    let default_motion = match &config.default_motion {
        Some(n) => {
            config.motions.iter().position(|m| &m.name == n).ok_or_else(|| cfg_err(format!("default_motion '{n}' is not a motion")))?
        }
        None => config.motions.iter().position(|m| m.looping).unwrap_or(0),
    };
    let names: Vec<&str> = config.motions.iter().map(|m| m.name.as_str()).collect();
    let graph = if config.edges.is_empty() && config.parametric.is_empty() {
        crate::graph::GraphSpec::all_pairs(names.len())
    } else {
        let edges: Vec<(String, String)> = if config.edges.is_empty() {
            vec![("*".into(), "*".into())]
        } else {
            config.edges.iter().map(|e| (e.from.clone(), e.to.clone())).collect()
        };
        let parametric: Vec<_> =
            config.parametric.iter().map(|p| (p.name.clone(), p.parameter.clone(), p.motions.clone(), p.values.clone())).collect();
        crate::graph::GraphSpec::from_names(&edges, &parametric, &names).map_err(cfg_err)?
    };
    Ok(Capture { name: config.name, topology, motions, textures, default_motion, graph })
}

/// The folder of a motion's per-frame textures.
fn texture_folder(dir: &Path, m: &MotionConfig) -> PathBuf {
    dir.join(m.textures.clone().unwrap_or_else(|| format!("textures/{}", m.name)))
}

/// A frame's texture in `folder`: named after the frame's OBJ, jpg, jpeg or png.
fn frame_texture(folder: &Path, stem: &str) -> Option<PathBuf> {
    ["jpg", "jpeg", "png"].iter().map(|e| folder.join(format!("{stem}.{e}"))).find(|p| p.is_file())
}

fn read_frame(
    path: &Path,
    motion: &str,
    f: usize,
    reference: &ObjMesh,
    obj_vertices: usize,
    source: &[u32],
    scale: f32,
) -> Result<Vec<[f32; 3]>> {
    let mesh = obj::read(path)?;
    let frame_err = |message: String| BakeError::Frame { path: path.into(), motion: motion.into(), frame: f, message };
    if mesh.positions.len() != obj_vertices {
        return Err(frame_err(format!("{} vertices, the reference frame has {obj_vertices}", mesh.positions.len())));
    }
    if !mesh.faces.is_empty() {
        if mesh.faces.len() != reference.faces.len() {
            return Err(frame_err(format!("{} faces, the reference frame has {}", mesh.faces.len(), reference.faces.len())));
        }
        if mesh.faces != reference.faces {
            return Err(frame_err("faces differ from the reference frame (a mesh sequence must keep one topology)".into()));
        }
        if mesh.uvs != reference.uvs {
            return Err(frame_err("texture coordinates differ from the reference frame".into()));
        }
    }
    Ok(source.iter().map(|&v| mesh.positions[v as usize].map(|c| c * scale)).collect())
}

/// Every texture must have the size of the first.
pub fn check_texture_sizes(textures: &TextureSource) -> Result<()> {
    let first = textures.first();
    let (w, h) = first.dimensions()?;
    if w == 0 || h == 0 || w > 8192 || h > 8192 {
        return Err(BakeError::Texture { path: first.describe(), message: format!("size {w}x{h} is outside 1..=8192") });
    }
    if let TextureSource::PerFrame(per) = textures {
        per.par_iter().flatten().try_for_each(|img| {
            let d = img.dimensions()?;
            if d != (w, h) {
                return Err(BakeError::Texture {
                    path: img.describe(),
                    message: format!("size {}x{} differs from the first texture's {w}x{h}", d.0, d.1),
                });
            }
            Ok(())
        })?;
    }
    Ok(())
}
