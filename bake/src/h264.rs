//! H.264 texture levels: the variant for browsers whose WebCodecs has no AV1 (Safari without AV1
//! hardware, and any browser where only hardware decoding is wanted). Per level the coarsest
//! quantization parameter whose worst sampled frame reaches the target (the search AV1 uses,
//! `quality`), then every chunk is one closed group of pictures in Constrained Baseline.

use image::RgbImage;
use surfcast_video::{Chroma, h264};

use crate::atlas::Coverage;
use crate::error::Result;
use crate::quality;

/// What the quality search chose for one H.264 level, and what it measured there.
#[derive(Debug, Clone, PartialEq)]
pub struct H264Choice {
    /// The quantization parameter, 0 (best) ..= 51.
    pub qp: u8,
    /// The target the search aimed at (as for AV1: under the 4:2:0 ceiling where that is lower).
    pub target_db: f64,
    /// Worst sampled frame's PSNR at the level's size, dB.
    pub psnr_db: f64,
    /// Bytes per frame over the sampled chunks.
    pub bytes_per_frame: f64,
    /// Whether `psnr_db` reaches `target_db` (false: the best the search reached).
    pub meets_target: bool,
}

/// The finest QP the search tries: below it the bytes grow much faster than the quality.
const FINEST_QP: u8 = 12;

/// Whether a level of `width x height` can be coded as H.264 here (even sides, 16 to 3840x2160).
pub fn codable(width: u32, height: u32) -> bool {
    width.is_multiple_of(2) && height.is_multiple_of(2) && width.min(height) >= 16 && width.max(height) <= 3840 && width.min(height) <= 2160
}

/// Codes one level's frames of a chunk at `qp`: the access units, and with `reconstruct` what
/// a decoder shows of them (empty without).
pub fn encode(frames: &[&RgbImage], qp: u8, reconstruct: bool) -> Result<surfcast_video::EncodedChunk> {
    let (w, h) = frames.first().map_or((0, 0), |f| f.dimensions());
    let raw: Vec<&[u8]> = frames.iter().map(|f| f.as_raw().as_slice()).collect();
    Ok(h264::encode_chunk(&raw, w, h, qp, reconstruct)?)
}

/// For each of `levels`, the coarsest QP that reaches `target` dB on the sampled chunks
/// (`samples[chunk][level]`, padded), measured over `coverage[level]`.
pub fn choose(
    samples: &[Vec<Vec<RgbImage>>],
    coverage: &[Coverage],
    levels: std::ops::Range<usize>,
    target: f64,
) -> Result<Vec<H264Choice>> {
    levels
        .map(|l| {
            let m = quality::coarsest(samples, l, &coverage[l], (target, Chroma::Yuv420), FINEST_QP..=h264::MAX_QP, |frames, qp| {
                encode(frames, qp, true)
            })?;
            Ok(H264Choice {
                qp: m.quantizer,
                target_db: m.target_db,
                psnr_db: m.psnr_db,
                bytes_per_frame: m.bytes_per_frame,
                meets_target: m.psnr_db >= m.target_db,
            })
        })
        .collect()
}
