//! Reading a baked character back: sizes, rates, and, against its capture, the errors it keeps.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::Serialize;
use surfcast_protocol::geometry::{self, Quantizer, Traversal};
use surfcast_protocol::manifest::{ChunkRef, MANIFEST_FILE, Manifest};
use surfcast_protocol::{Limits, Topology, bytes::crc32, texture};

use crate::capture::{Capture, TextureSource};
use crate::error::{BakeError, Result, io};
use crate::levels;

/// A baked character loaded from disk, every chunk checked against its CRC.
#[derive(Debug)]
pub struct Baked {
    pub dir: PathBuf,
    pub manifest: Manifest,
    pub manifest_bytes: u64,
    pub topology: Topology,
    pub packs: Vec<Vec<u8>>,
    /// Every motion's decoded frames, made on first use (report and compare both need them).
    frames: std::sync::OnceLock<Vec<Vec<Vec<[f32; 3]>>>>,
}

impl Baked {
    pub fn open(dir: &Path) -> Result<Self> {
        let limits = Limits::default();
        let mpath = dir.join(MANIFEST_FILE);
        let mbytes = std::fs::read(&mpath).map_err(io(&mpath))?;
        let manifest = Manifest::decode(&mbytes, &limits).map_err(|error| BakeError::Decode { path: mpath.clone(), error })?;
        let tpath = dir.join(&manifest.topology.path);
        let tbytes = std::fs::read(&tpath).map_err(io(&tpath))?;
        if tbytes.len() as u64 != u64::from(manifest.topology.length) || crc32(&tbytes) != manifest.topology.crc32 {
            return Err(BakeError::Baked { path: tpath, message: "size or checksum differs from the manifest".into() });
        }
        let topology = Topology::decode(&tbytes, &limits).map_err(|error| BakeError::Decode { path: tpath.clone(), error })?;
        if topology.positions != manifest.geometry.positions {
            return Err(BakeError::Baked { path: tpath, message: "position count differs from the manifest".into() });
        }
        let mut packs = Vec::new();
        for p in &manifest.packs {
            let path = dir.join(&p.path);
            let bytes = std::fs::read(&path).map_err(io(&path))?;
            if bytes.len() as u64 != p.length {
                return Err(BakeError::Baked { path, message: format!("{} bytes, the manifest says {}", bytes.len(), p.length) });
            }
            packs.push(bytes);
        }
        let baked =
            Self { dir: dir.into(), manifest, manifest_bytes: mbytes.len() as u64, topology, packs, frames: std::sync::OnceLock::new() };
        for c in baked.all_chunks() {
            baked.chunk(&c)?;
        }
        Ok(baked)
    }

    fn all_chunks(&self) -> Vec<ChunkRef> {
        let m = &self.manifest;
        m.textures
            .shared
            .iter()
            .copied()
            .chain(m.motions.iter().flat_map(|mo| mo.geometry.iter().chain(mo.textures.iter().flatten()).copied()))
            .collect()
    }

    /// A chunk's bytes, checked against the manifest's CRC.
    pub fn chunk(&self, c: &ChunkRef) -> Result<&[u8]> {
        let pack = &self.packs[usize::from(c.pack)];
        let bytes = &pack[c.offset as usize..c.offset as usize + c.length as usize];
        if crc32(bytes) != c.crc32 {
            return Err(BakeError::Baked {
                path: self.dir.join(&self.manifest.packs[usize::from(c.pack)].path),
                message: format!("chunk at byte {} fails its checksum", c.offset),
            });
        }
        Ok(bytes)
    }

    pub fn quantizer(&self) -> Quantizer {
        let g = &self.manifest.geometry;
        Quantizer { origin: g.origin, step: g.step, grid_max: g.grid_max }
    }

    /// The traversal every chunk decodes with, the topology's rest pose decoded into it.
    pub fn traversal(&self) -> Result<Traversal> {
        Traversal::with_rest_pose(&self.topology, self.manifest.geometry.grid_max, &Limits::default())
            .map_err(|error| BakeError::Decode { path: self.dir.join(&self.manifest.topology.path), error })
    }

    /// Every frame of a motion, dequantised: `[frame][position * 3 + axis]`.
    pub fn decode_motion(&self, motion: usize, traversal: &Traversal) -> Result<Vec<Vec<f32>>> {
        let q = self.quantizer();
        let mut out = Vec::new();
        for c in &self.manifest.motions[motion].geometry {
            let frames = geometry::decode(self.chunk(c)?, traversal, q.grid_max, &Limits::default())
                .map_err(|error| BakeError::Decode { path: self.dir.clone(), error })?;
            for f in 0..frames.frames {
                let mut v = Vec::new();
                q.dequantize(frames.frame(f), &mut v);
                out.push(v);
            }
        }
        Ok(out)
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct MotionSummary {
    pub name: String,
    pub frames: u32,
    pub fps: f32,
    #[serde(rename = "loop")]
    pub looping: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct Bytes {
    pub manifest: u64,
    /// The topology file, its rest pose included.
    pub topology: u64,
    /// The geometry chunks and the rest pose (counted in `topology` too, which holds it).
    pub geometry: u64,
    /// Texture bytes by level (longest side).
    pub textures: BTreeMap<String, u64>,
    pub total: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub name: String,
    pub motions: Vec<MotionSummary>,
    pub frames: u64,
    /// Distinct 3D positions per frame.
    pub vertices: u32,
    /// Vertices as drawn (UV-seam corners counted apart).
    pub render_vertices: u32,
    pub triangles: u32,
    pub chunks: usize,
    pub chunk_frames: u16,
    pub bytes: Bytes,
    pub geometry_bpvf: f64,
    /// Texture bytes per frame by level (for shared textures: the one image).
    pub texture_bytes_per_frame: BTreeMap<String, f64>,
    pub texture_levels: Vec<[u16; 2]>,
    /// Per level, its codec string (`image/jpeg`, `av01.1.05M.08`).
    pub texture_codecs: Vec<String>,
    /// Per level (as `texture_levels`), the displayed PSNR and the bitrate the manifest gives
    /// (0: not given, before manifest version 3).
    pub texture_displayed_psnr_db: Vec<f32>,
    pub texture_bits_per_s: Vec<u32>,
    pub bounds_m: [[f32; 3]; 2],
    /// Geometry frames decoded (and dequantised) per second on one core, median of 5 runs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub decode_frames_per_s: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_error_mm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rms_error_mm: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub texture_psnr_db: Option<BTreeMap<String, f64>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub texture_psnr_min_db: Option<BTreeMap<String, f64>>,
    /// For a capture whose textures are extracted from cameras and that keeps the true ones
    /// (a synthetic capture): per frame, the PSNR of the extracted texture against the true one
    /// over the texels at least one camera sees, and the share of texels seen.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub extraction_psnr_db: Option<Vec<ExtractionFigure>>,
    /// The motion graph and its figures, measured on the baked geometry.
    pub graph: crate::graph::metrics::GraphFigures,
}

#[derive(Debug, Clone, Serialize)]
pub struct ExtractionFigure {
    pub motion: String,
    pub frame: usize,
    pub psnr_db: f64,
    pub seen: f64,
    pub seconds: f64,
}

/// Extracts every frame's texture of a camera capture again and measures it against the true
/// texture the capture keeps (`extraction_psnr_db`); None for other captures.
pub fn extraction(capture: &Capture) -> Result<Option<Vec<ExtractionFigure>>> {
    let TextureSource::PerFrame(per) = &capture.textures else { return Ok(None) };
    let mut figures = Vec::new();
    for (m, frames) in per.iter().enumerate() {
        for (f, img) in frames.iter().enumerate() {
            let crate::capture::Image::Extract(e) = img else { return Ok(None) };
            let Some(reference) = &e.reference else { continue };
            let truth = crate::capture::Image::File(reference.clone()).load()?;
            let t = std::time::Instant::now();
            let x = e.run()?;
            let seconds = t.elapsed().as_secs_f64();
            let truth = if truth.dimensions() == x.texture.dimensions() {
                truth
            } else {
                image::imageops::resize(&truth, x.texture.width(), x.texture.height(), image::imageops::FilterType::Triangle)
            };
            let seen = x.seen.iter().filter(|&&s| s).count() as f64 / x.seen.len().max(1) as f64;
            figures.push(ExtractionFigure {
                motion: capture.motions[m].name.clone(),
                frame: f,
                psnr_db: round2(crate::extract::psnr(&x.texture, &truth, &x.seen)),
                seen: round2(seen),
                seconds: round2(seconds),
            });
        }
    }
    Ok((!figures.is_empty()).then_some(figures))
}

/// A level's name in reports: its longest side, with `-jpeg` for the JPEG fallback of a
/// character whose first levels are AV1 (so that sides of the two ladders never collide).
fn level_key(m: &Manifest, l: usize) -> String {
    let lv = &m.textures.levels[l];
    let side = lv.width.max(lv.height);
    if m.textures.levels[0].codec == lv.codec { side.to_string() } else { format!("{side}-{}", lv.codec.name()) }
}

impl Baked {
    /// Every motion's frames as the player decodes them: `[motion][frame][position]`, decoded
    /// once per `Baked`.
    pub fn frames(&self) -> Result<&[Vec<Vec<[f32; 3]>>]> {
        if let Some(f) = self.frames.get() {
            return Ok(f);
        }
        let traversal = self.traversal()?;
        let decoded = (0..self.manifest.motions.len())
            .into_par_iter()
            .map(|m| {
                Ok(self
                    .decode_motion(m, &traversal)?
                    .into_iter()
                    .map(|f| f.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
                    .collect())
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(self.frames.get_or_init(|| decoded))
    }
}

pub fn report(baked: &Baked) -> Result<Report> {
    let m = &baked.manifest;
    // The rest pose in the topology is geometry too: what the chunks' first frames are coded from.
    let rest_pose = baked.topology.rest_pose.as_ref().map_or(0, |r| r.len() as u64);
    let geometry: u64 = m.motions.iter().flat_map(|mo| &mo.geometry).map(|c| u64::from(c.length)).sum::<u64>() + rest_pose;
    let mut textures = BTreeMap::new();
    let mut per_frame = BTreeMap::new();
    let frames = m.total_frames();
    for l in 0..m.textures.levels.len() {
        let bytes: u64 = if m.textures.per_frame {
            m.motions.iter().flat_map(|mo| &mo.textures[l]).map(|c| u64::from(c.length)).sum()
        } else {
            u64::from(m.textures.shared[l].length)
        };
        textures.insert(level_key(m, l), bytes);
        let n = if m.textures.per_frame { frames as f64 } else { 1.0 };
        per_frame.insert(level_key(m, l), bytes as f64 / n);
    }
    let total = baked.manifest_bytes + u64::from(m.topology.length) + baked.packs.iter().map(|p| p.len() as u64).sum::<u64>();
    let chunks = m.textures.shared.len()
        + m.motions.iter().map(|mo| mo.geometry.len() + mo.textures.iter().map(Vec::len).sum::<usize>()).sum::<usize>();
    let (lo, hi) = m.bounds();
    let names: Vec<String> = m.motions.iter().map(|mo| mo.name.clone()).collect();
    let looping: Vec<bool> = m.motions.iter().map(|mo| mo.looping).collect();
    let graph = crate::graph::metrics::figures(&m.graph, &names, baked.frames()?, &looping);
    Ok(Report {
        name: m.name.clone(),
        motions: m
            .motions
            .iter()
            .map(|mo| MotionSummary { name: mo.name.clone(), frames: mo.frames, fps: mo.fps, looping: mo.looping })
            .collect(),
        frames,
        vertices: m.geometry.positions,
        render_vertices: m.geometry.vertices,
        triangles: m.geometry.triangles,
        chunks,
        chunk_frames: m.chunk_frames,
        bytes: Bytes { manifest: baked.manifest_bytes, topology: u64::from(m.topology.length), geometry, textures, total },
        geometry_bpvf: geometry as f64 * 8.0 / (frames as f64 * f64::from(m.geometry.positions)),
        texture_bytes_per_frame: per_frame,
        texture_levels: m.textures.levels.iter().map(|l| [l.width, l.height]).collect(),
        texture_codecs: m.textures.levels.iter().map(|l| l.codec_string.clone()).collect(),
        texture_displayed_psnr_db: m.textures.levels.iter().map(|l| l.psnr_db).collect(),
        texture_bits_per_s: m.textures.levels.iter().map(|l| l.bits_per_s).collect(),
        bounds_m: [lo, hi],
        decode_frames_per_s: None,
        max_error_mm: None,
        rms_error_mm: None,
        texture_psnr_db: None,
        texture_psnr_min_db: None,
        extraction_psnr_db: None,
        graph,
    })
}

/// Adds the measured errors against the capture the character was baked from.
/// Fails unless the capture has the baked character's motions and topology.
fn same_character(baked: &Baked, capture: &Capture) -> Result<()> {
    let shared = Topology { rest_pose: None, ..baked.topology.clone() };
    if capture.motions.len() != baked.manifest.motions.len() || capture.topology != shared {
        return Err(BakeError::Invalid(format!(
            "{}: the capture's motions or topology differ from the baked character's",
            baked.dir.display()
        )));
    }
    Ok(())
}

/// The magic of the file [`write_positions`] writes.
pub const POSITIONS_MAGIC: [u8; 4] = *b"SCCP";

/// Writes the capture's positions as bake reads them, with the baked character's grid, for
/// coding them with other codecs at the same error bound: little-endian, u32s: the magic `SCCP`,
/// version 1, positions P, chunk frames, motions M, each motion's frame count; f32s: the grid's
/// origin (x, y, z) and step, in metres; then every motion's frames of P x 3 f32 coordinates
/// (metres), positions in the topology's order. Written to a temporary file renamed into place.
pub fn write_positions(baked: &Baked, capture: &Capture, path: &Path) -> Result<()> {
    let m = &baked.manifest;
    same_character(baked, capture)?;
    let q = baked.quantizer();
    let mut out = Vec::new();
    out.extend_from_slice(&POSITIONS_MAGIC);
    let frames: usize = capture.motions.iter().map(|c| c.frames.len()).sum();
    let mut words = vec![1, baked.topology.positions, u32::from(m.chunk_frames), capture.motions.len() as u32];
    words.extend(capture.motions.iter().map(|c| c.frames.len() as u32));
    out.reserve(words.len() * 4 + 16 + frames * baked.topology.positions as usize * 12);
    for w in words {
        out.extend_from_slice(&w.to_le_bytes());
    }
    for f in q.origin.into_iter().chain([q.step]).chain(capture.motions.iter().flat_map(|c| c.frames.iter().flatten().flatten().copied())) {
        out.extend_from_slice(&f.to_le_bytes());
    }
    let tmp = path.with_extension("partial");
    std::fs::write(&tmp, &out).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

pub fn compare(baked: &Baked, capture: &Capture, report: &mut Report) -> Result<()> {
    let m = &baked.manifest;
    same_character(baked, capture)?;
    let mut max_err = 0f64;
    let mut sse = 0f64;
    let mut n = 0u64;
    for (decoded, cm) in baked.frames()?.iter().zip(&capture.motions) {
        if decoded.len() != cm.frames.len() {
            return Err(BakeError::Invalid(format!("motion '{}': {} frames baked, {} captured", cm.name, decoded.len(), cm.frames.len())));
        }
        for (d, c) in decoded.iter().zip(&cm.frames) {
            for (p, q) in c.iter().enumerate() {
                let e2: f64 = (0..3).map(|a| (f64::from(d[p][a]) - f64::from(q[a])).powi(2)).sum();
                max_err = max_err.max(e2.sqrt());
                sse += e2;
                n += 1;
            }
        }
    }
    report.max_error_mm = Some(max_err * 1000.0);
    report.rms_error_mm = Some((sse / n.max(1) as f64).sqrt() * 1000.0);

    // Texture PSNR per level against the source, each level against the source brought to that
    // level the way bake does it, over the texels the mesh samples.
    let sizes: Vec<(u32, u32)> = m.textures.levels.iter().map(|l| (u32::from(l.width), u32::from(l.height))).collect();
    let source_size = capture.textures.first().dimensions()?;
    let coverage: Vec<crate::atlas::Coverage> = std::iter::once(source_size)
        .chain(sizes.iter().copied())
        .collect::<Vec<_>>()
        .par_iter()
        .map(|&(w, h)| crate::atlas::Coverage::of(&baked.topology, w, h))
        .collect();
    // Per chunk of frames (a shared texture is one chunk of one image): every level's chunk
    // decoded once, each image against the source brought to that level.
    let cf = usize::from(m.chunk_frames);
    let jobs: Vec<(usize, usize)> = match &capture.textures {
        TextureSource::Shared(_) => vec![(0, 0)],
        TextureSource::PerFrame(per) => {
            per.iter().enumerate().flat_map(|(mi, frames)| (0..frames.len().div_ceil(cf)).map(move |c| (mi, c))).collect()
        }
    };
    let per_image: Vec<Vec<(f64, u64)>> = jobs
        .par_iter()
        .map(|&(mi, c)| {
            let sources: Vec<&crate::capture::Image> = match &capture.textures {
                TextureSource::Shared(img) => vec![img],
                TextureSource::PerFrame(per) => per[mi][c * cf..((c + 1) * cf).min(per[mi].len())].iter().collect(),
            };
            let references: Vec<Vec<image::RgbImage>> =
                sources.iter().map(|img| Ok(levels::padded_levels(&img.load()?, &sizes, &coverage))).collect::<Result<_>>()?;
            let mut out = vec![Vec::with_capacity(sizes.len()); sources.len()];
            for l in 0..sizes.len() {
                let chunk_ref = match &capture.textures {
                    TextureSource::Shared(_) => m.textures.shared[l],
                    TextureSource::PerFrame(_) => m.motions[mi].textures[l][c],
                };
                let chunk = texture::decode(baked.chunk(&chunk_ref)?, &Limits::default())
                    .map_err(|error| BakeError::Decode { path: baked.dir.clone(), error })?;
                let decoded = crate::levels::decode_images(&chunk)?;
                if decoded.len() < sources.len() {
                    return Err(BakeError::Invalid("texture chunk has too few images".into()));
                }
                for (i, r) in references.iter().enumerate() {
                    if decoded[i].dimensions() != r[l].dimensions() {
                        return Err(BakeError::Invalid("texture level size differs from the manifest".into()));
                    }
                    out[i].push(coverage[1 + l].squared_error(decoded[i].as_raw(), r[l].as_raw()));
                }
            }
            Ok(out)
        })
        .collect::<Result<Vec<Vec<Vec<(f64, u64)>>>>>()?
        .into_iter()
        .flatten()
        .collect();
    let mut mean = BTreeMap::new();
    let mut min = BTreeMap::new();
    for l in 0..m.textures.levels.len() {
        let (sse, n) = per_image.iter().fold((0.0, 0u64), |(s, k), v| (s + v[l].0, k + v[l].1));
        mean.insert(level_key(m, l), round2(levels::psnr(sse, n)));
        let worst = per_image.iter().map(|v| levels::psnr(v[l].0, v[l].1)).fold(f64::INFINITY, f64::min);
        min.insert(level_key(m, l), round2(worst));
    }
    report.texture_psnr_db = Some(mean);
    report.texture_psnr_min_db = Some(min);
    Ok(())
}

/// Measures decoding speed on the calling thread: every geometry chunk decoded and dequantised,
/// repeated until a run lasts at least 0.2 s; the median of 5 runs.
pub fn decode_speed(baked: &Baked, report: &mut Report) -> Result<()> {
    let traversal = baked.traversal()?;
    let q = baked.quantizer();
    let limits = Limits::default();
    let chunks: Vec<&[u8]> = baked.manifest.motions.iter().flat_map(|m| &m.geometry).map(|c| baked.chunk(c)).collect::<Result<_>>()?;
    let mut out = Vec::new();
    let mut rates = Vec::new();
    for _ in 0..5 {
        let t = std::time::Instant::now();
        let mut frames = 0usize;
        while frames == 0 || t.elapsed().as_secs_f64() < 0.2 {
            for c in &chunks {
                let f = geometry::decode(c, &traversal, q.grid_max, &limits)
                    .map_err(|error| BakeError::Decode { path: baked.dir.clone(), error })?;
                for k in 0..f.frames {
                    q.dequantize(f.frame(k), &mut out);
                }
                frames += f.frames;
            }
        }
        rates.push(frames as f64 / t.elapsed().as_secs_f64());
    }
    rates.sort_by(f64::total_cmp);
    report.decode_frames_per_s = Some(rates[2].round());
    Ok(())
}

fn round2(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}
