//! The bake: capture in, baked character folder out, stage by stage (reading happens before,
//! in `Capture::load`): geometry here, then [`textures`] (every level of every frame, the
//! quality search, the displayed PSNR), the motion graph, and [`write`] (packs, topology,
//! manifest, published at once).

mod textures;
mod write;

use std::path::Path;
use std::time::{Duration, Instant};

use rayon::prelude::*;
use surfcast_protocol::geometry::{self, Quantizer, Traversal};
use surfcast_protocol::manifest::{Manifest, TextureCodec};
use surfcast_video::Chroma;

use crate::capture::Capture;
use crate::error::{BakeError, Result};
use crate::graph::{self, GraphOptions};
use crate::progress::Progress;
use crate::{av1, h264};

#[derive(Debug, Clone)]
pub struct BakeOptions {
    /// Largest distance between a baked position and the captured one, in millimetres.
    pub max_error_mm: f32,
    /// Frames per chunk.
    pub chunk_frames: u16,
    /// Longest side of each texture level, capped at the source size.
    pub texture_levels: Vec<u32>,
    /// JPEG quality, 1..=100; `None` picks, per level, the lowest quality whose PSNR on sampled
    /// frames reaches `texture_psnr_db`.
    pub jpeg_quality: Option<u8>,
    /// Target PSNR of the automatic quality choice, in dB.
    pub texture_psnr_db: f32,
    /// How per-frame textures are coded: AV1 levels plus a JPEG fallback, or JPEG only.
    /// (A shared texture is always JPEG.)
    pub texture_codec: TextureCodec,
    /// Longest side of each JPEG fallback level of an AV1 bake, for players without AV1.
    pub fallback_levels: Vec<u32>,
    /// rav1e speed preset, 0 (slowest, smallest) ..= 10.
    pub av1_speed: u8,
    /// The chroma formats the AV1 levels may take; of several, each level takes the one that
    /// reaches the target in fewer bytes. 4:2:0 (AV1 Main) is what every engine decodes.
    pub av1_chromas: Vec<Chroma>,
    /// Longest side of each H.264 level an AV1 bake adds beside its AV1 ladder, for browsers
    /// whose WebCodecs decodes H.264 but not AV1: `None` the AV1 ladder's sizes (every rung gets
    /// a variant), an empty list none. Sizes H.264 cannot code (odd sides) are left out.
    pub h264_levels: Option<Vec<u32>>,
    /// How the motion graph is built.
    pub graph: GraphOptions,
    pub progress: bool,
}

impl Default for BakeOptions {
    fn default() -> Self {
        Self {
            max_error_mm: 0.5,
            chunk_frames: 16,
            texture_levels: vec![1024, 512, 256],
            jpeg_quality: None,
            texture_psnr_db: 38.5,
            texture_codec: TextureCodec::Av1,
            fallback_levels: vec![256],
            av1_speed: 10,
            av1_chromas: vec![Chroma::Yuv420],
            h264_levels: None,
            graph: GraphOptions::default(),
            progress: false,
        }
    }
}

/// File name of the exported motion graph in a baked character.
pub const GRAPH_XML: &str = "graph.xml";

/// What a bake did and how long each stage took.
#[derive(Debug, Clone)]
pub struct BakeReport {
    pub manifest: Manifest,
    pub stages: Vec<(&'static str, Duration)>,
    /// JPEG quality used for each JPEG texture level.
    pub jpeg_qualities: Vec<u8>,
    /// The AV1 settings chosen for each AV1 level, with what the search measured.
    pub av1: Vec<av1::Av1Choice>,
    /// The QP chosen for each H.264 level, with what the search measured.
    pub h264: Vec<h264::H264Choice>,
}

/// How one video level is coded.
#[derive(Debug, Clone, Copy)]
pub(crate) enum VideoSetting {
    Av1(surfcast_video::EncodeSettings),
    H264 { qp: u8 },
}

fn check_options(o: &BakeOptions) -> Result<()> {
    if !(o.max_error_mm > 0.0 && o.max_error_mm.is_finite()) {
        return Err(BakeError::Invalid(format!("--max-error-mm {} must be positive", o.max_error_mm)));
    }
    if o.chunk_frames == 0 || o.chunk_frames > 1024 {
        return Err(BakeError::Invalid(format!("--chunk-frames {} must be in 1..=1024", o.chunk_frames)));
    }
    if o.texture_levels.is_empty() || o.texture_levels.iter().any(|&l| l == 0 || l > 8192) {
        return Err(BakeError::Invalid("--texture-levels needs sizes in 1..=8192".into()));
    }
    if o.texture_codec == TextureCodec::Av1 && (o.fallback_levels.is_empty() || o.fallback_levels.iter().any(|&l| l == 0 || l > 8192)) {
        return Err(BakeError::Invalid("--fallback-levels needs sizes in 1..=8192".into()));
    }
    if o.h264_levels.iter().flatten().any(|&l| l == 0 || l > 3840) {
        return Err(BakeError::Invalid("--h264-levels needs sizes in 1..=3840".into()));
    }
    if o.av1_chromas.is_empty() {
        return Err(BakeError::Invalid("--av1-chroma needs at least one of 420, 444".into()));
    }
    if o.av1_speed > 10 {
        return Err(BakeError::Invalid(format!("--av1-speed {} must be in 0..=10", o.av1_speed)));
    }
    if let Some(q) = o.jpeg_quality
        && !(1..=100).contains(&q)
    {
        return Err(BakeError::Invalid(format!("--jpeg-quality {q} must be in 1..=100")));
    }
    let s = &o.graph.search;
    if s.per_edge == 0 || s.per_edge > 64 {
        return Err(BakeError::Invalid(format!("--transitions-per-edge {} must be in 1..=64", s.per_edge)));
    }
    if s.min_half_window > s.max_half_window || s.max_half_window > 1000 {
        return Err(BakeError::Invalid(format!("--half-window {},{} needs MIN <= MAX <= 1000", s.min_half_window, s.max_half_window)));
    }
    if !(o.texture_psnr_db > 10.0 && o.texture_psnr_db < 99.0) {
        return Err(BakeError::Invalid(format!("--texture-psnr-db {} must be in 10..99", o.texture_psnr_db)));
    }
    Ok(())
}

pub fn bake(capture: &Capture, out: &Path, options: &BakeOptions) -> Result<BakeReport> {
    check_options(options)?;
    let mut stages = Vec::new();
    let jobs = chunk_ranges(capture, usize::from(options.chunk_frames));
    let t0 = Instant::now();
    let geometry = code_geometry(capture, options, &jobs)?;
    stages.push(("geometry", t0.elapsed()));
    let t0 = Instant::now();
    let coded = textures::code(capture, options, jobs)?;
    stages.push(("textures", t0.elapsed()));
    crate::progress::stage("graph", 0, 0);
    let t0 = Instant::now();
    let graph = graph::build_with(capture, &options.graph, coded.colours.as_deref())?;
    stages.push(("graph", t0.elapsed()));
    crate::progress::stage("writing", 0, 0);
    let t0 = Instant::now();
    let manifest = write::write(capture, out, options, &geometry, &coded, graph)?;
    stages.push(("writing", t0.elapsed()));
    Ok(BakeReport { manifest, stages, jpeg_qualities: coded.qualities, av1: coded.av1, h264: coded.h264 })
}

/// A character's geometry as coded: its grid, the rest pose the topology carries, and every
/// chunk in pack order.
pub(super) struct CodedGeometry {
    pub quant: Quantizer,
    pub rest_pose: Vec<u8>,
    pub chunks: Vec<Vec<u8>>,
}

/// Every chunk's geometry, coded within the error bound on the capture's grid, each chunk's
/// first frame predicted from the rest pose: the first frame of the first motion.
fn code_geometry(capture: &Capture, options: &BakeOptions, jobs: &[(usize, std::ops::Range<usize>)]) -> Result<CodedGeometry> {
    let (min, max) = capture.bounds();
    let quant = Quantizer::for_bounds(min, max, options.max_error_mm / 1000.0)?;
    // Each position within the bound asked for; the nearest grid point reaches it exactly, so
    // a hair less leaves room for rounding in the measurement.
    let bound = f64::from(options.max_error_mm) / 1000.0 * (1.0 - 1e-5);
    let mut traversal = Traversal::new(&capture.topology);
    let rest_pose = geometry::encode_rest_pose(&capture.motions[0].frames[0], &mut traversal, &quant, bound)?;
    let bar = Progress::new(options.progress, "geometry", jobs.len() as u64);
    let chunks: Vec<Vec<u8>> = jobs
        .par_iter()
        .map(|(m, range)| {
            let frames = &capture.motions[*m].frames[range.clone()];
            let positions: Vec<[f32; 3]> = frames.iter().flatten().copied().collect();
            let r = geometry::encode(&positions, frames.len(), &traversal, &quant, bound).map(|(chunk, _)| chunk);
            bar.inc();
            r
        })
        .collect::<Result<_, _>>()?;
    bar.finish();
    Ok(CodedGeometry { quant, rest_pose, chunks })
}

/// Every motion's chunks as (motion, frame range), in pack order.
fn chunk_ranges(capture: &Capture, cf: usize) -> Vec<(usize, std::ops::Range<usize>)> {
    capture
        .motions
        .iter()
        .enumerate()
        .flat_map(|(m, mo)| (0..mo.frames.len().div_ceil(cf)).map(move |c| (m, c * cf..((c + 1) * cf).min(mo.frames.len()))))
        .collect()
}
