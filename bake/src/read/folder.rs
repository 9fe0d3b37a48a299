//! The capture-folder reader: `character.toml` (strict keys), a folder of OBJ frames per motion,
//! and textures given per frame, shared, or extracted from calibrated cameras.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rayon::prelude::*;
use serde::Deserialize;

use super::obj::{self, ObjMesh};
use super::topology::topology_from_obj;
use crate::capture::{Capture, CaptureMotion, Extraction, GraphSpec, Image, Rig, TextureSource, check_texture_sizes};
use crate::error::{BakeError, Result, io};

/// The file that describes a capture folder.
pub const CONFIG_FILE: &str = "character.toml";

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

pub(super) fn load_folder(dir: &Path, progress: bool) -> Result<Capture> {
    let config_path = dir.join(CONFIG_FILE);
    let config = read_config(dir)?;
    let cfg_err = config_error(&config_path);
    let scale = check_config(&config, &config_path)?;
    let frame_files = frame_files(dir, &config)?;
    // The reference topology: the topology file, or the first frame of the first motion.
    let reference_path = match &config.topology {
        Some(t) => dir.join(t),
        None => frame_files[0][0].clone(),
    };
    let reference = obj::read(&reference_path)?;
    let (topology, source) = topology_from_obj(&reference, &reference_path)?;
    // Every frame, in parallel.
    let bar = crate::progress::Progress::new(progress, "reading", frame_files.iter().map(|f| f.len() as u64).sum());
    let mut motions = Vec::with_capacity(config.motions.len());
    for (m, files) in config.motions.iter().zip(&frame_files) {
        let frames = files
            .par_iter()
            .enumerate()
            .map(|(f, path)| {
                let r = read_frame(path, &m.name, f, &reference, &source, scale);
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
    let textures = match (&config.texture, &config.cameras) {
        (Some(_), Some(_)) => {
            return Err(cfg_err("'texture' and 'cameras' exclude each other: textures are either given or extracted".into()));
        }
        (None, Some(c)) => extracted_textures(dir, &dir.join(c), &config, &config_path, &frame_files, &motions, &topology)?,
        (Some(t), None) => {
            let p = dir.join(t);
            if !p.is_file() {
                return Err(BakeError::Texture { path: p, message: "texture file not found".into() });
            }
            TextureSource::Shared(Image::File(p))
        }
        (None, None) => per_frame_textures(dir, &config, &frame_files)?,
    };
    check_texture_sizes(&textures)?;
    let default_motion = match &config.default_motion {
        Some(n) => {
            config.motions.iter().position(|m| &m.name == n).ok_or_else(|| cfg_err(format!("default_motion '{n}' is not a motion")))?
        }
        None => config.motions.iter().position(|m| m.looping).unwrap_or(0),
    };
    let graph = graph_spec(&config).map_err(cfg_err)?;
    Ok(Capture { name: config.name, topology, motions, textures, default_motion, graph })
}

/// An error in `character.toml` (at `path`), from its message.
fn config_error(path: &Path) -> impl Fn(String) -> BakeError + '_ {
    move |message| BakeError::Config { path: path.to_path_buf(), message }
}

/// Checks what `character.toml` says on its own; returns the scale of its length unit to metres.
fn check_config(config: &Config, config_path: &Path) -> Result<f32> {
    let cfg_err = config_error(config_path);
    if config.motions.is_empty() {
        return Err(cfg_err("no [[motion]] tables".into()));
    }
    if !surfcast_protocol::manifest::is_safe_file_name(&config.name) {
        return Err(cfg_err(format!("name '{}' must be letters, digits, '.', '-' or '_'", config.name)));
    }
    let mut seen = std::collections::HashSet::new();
    for m in &config.motions {
        if m.name.is_empty() || !seen.insert(m.name.as_str()) {
            return Err(cfg_err(format!("motion name '{}' is empty or used twice", m.name)));
        }
        if let Some(f) = m.fps
            && !fps_ok(f)
        {
            return Err(cfg_err(format!("motion '{}': fps {f} must be in (0, 1000]", m.name)));
        }
    }
    if !fps_ok(config.fps) {
        return Err(cfg_err(format!("fps {} must be in (0, 1000]", config.fps)));
    }
    unit_scale(config.units.as_deref(), config_path)
}

fn fps_ok(f: f32) -> bool {
    f > 0.0 && f.is_finite() && f <= 1000.0
}

/// Every motion's frame files, in name order; a motion without any is an error.
fn frame_files(dir: &Path, config: &Config) -> Result<Vec<Vec<PathBuf>>> {
    let mut out = Vec::new();
    for m in &config.motions {
        let folder = dir.join(&m.frames);
        if !folder.is_dir() {
            return Err(BakeError::EmptyMotion { motion: m.name.clone(), path: folder });
        }
        let files = sorted_files(&folder, &["obj"])?;
        if files.is_empty() {
            return Err(BakeError::EmptyMotion { motion: m.name.clone(), path: folder });
        }
        out.push(files);
    }
    Ok(out)
}

/// Textures to extract from the calibrated cameras in `folder`: every camera's image of every
/// frame checked (there, of its calibrated size); each frame's true texture kept as its
/// reference where the capture has one.
fn extracted_textures(
    dir: &Path,
    folder: &Path,
    config: &Config,
    config_path: &Path,
    frame_files: &[Vec<PathBuf>],
    motions: &[CaptureMotion],
    topology: &surfcast_protocol::Topology,
) -> Result<TextureSource> {
    let cfg_err = config_error(config_path);
    let cameras = crate::cameras::load(folder)?;
    let size = config.texture_size.unwrap_or(1024);
    if !(16..=8192).contains(&size) {
        return Err(cfg_err(format!("texture_size {size} must be in 16..=8192")));
    }
    let best = config.extract_best.unwrap_or(3);
    if best == 0 {
        return Err(cfg_err("extract_best must be at least 1".into()));
    }
    let rig = Arc::new(Rig { cameras, topology: topology.clone(), options: crate::extract::Options { size, best, ..Default::default() } });
    let mut per = Vec::new();
    for ((m, files), motion) in config.motions.iter().zip(frame_files).zip(motions) {
        let tex_folder = texture_folder(dir, m);
        let mut list = Vec::with_capacity(files.len());
        for (f, obj_path) in files.iter().enumerate() {
            let stem = obj_path.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
            let frame_dir = folder.join(&m.name).join(stem);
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
            list.push(Image::Extract(Arc::new(Extraction { rig: rig.clone(), frame_dir, positions: motion.frames[f].clone(), reference })));
        }
        per.push(list);
    }
    Ok(TextureSource::PerFrame(per))
}

/// A texture per frame, named after its OBJ, in the motion's texture folder.
fn per_frame_textures(dir: &Path, config: &Config, frame_files: &[Vec<PathBuf>]) -> Result<TextureSource> {
    let mut per = Vec::new();
    for (m, files) in config.motions.iter().zip(frame_files) {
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
    Ok(TextureSource::PerFrame(per))
}

/// The graph `character.toml` asks for: its edges (`*` for every motion) and parametric nodes;
/// without either, every motion may follow every other.
fn graph_spec(config: &Config) -> std::result::Result<GraphSpec, String> {
    let names: Vec<&str> = config.motions.iter().map(|m| m.name.as_str()).collect();
    if config.edges.is_empty() && config.parametric.is_empty() {
        return Ok(GraphSpec::all_pairs(names.len()));
    }
    let edges: Vec<(String, String)> = if config.edges.is_empty() {
        vec![("*".into(), "*".into())]
    } else {
        config.edges.iter().map(|e| (e.from.clone(), e.to.clone())).collect()
    };
    let parametric: Vec<_> =
        config.parametric.iter().map(|p| (p.name.clone(), p.parameter.clone(), p.motions.clone(), p.values.clone())).collect();
    GraphSpec::from_names(&edges, &parametric, &names)
}

/// The folder of a motion's per-frame textures.
fn texture_folder(dir: &Path, m: &MotionConfig) -> PathBuf {
    dir.join(m.textures.clone().unwrap_or_else(|| format!("textures/{}", m.name)))
}

/// A frame's texture in `folder`: named after the frame's OBJ, jpg, jpeg or png.
fn frame_texture(folder: &Path, stem: &str) -> Option<PathBuf> {
    ["jpg", "jpeg", "png"].iter().map(|e| folder.join(format!("{stem}.{e}"))).find(|p| p.is_file())
}

fn read_frame(path: &Path, motion: &str, f: usize, reference: &ObjMesh, source: &[u32], scale: f32) -> Result<Vec<[f32; 3]>> {
    let obj_vertices = reference.positions.len();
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
