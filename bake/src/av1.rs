//! AV1 texture levels: the coding settings chosen per level by measurement, and the chunk
//! decoder shared with inspect and the renderer's stills.
//!
//! Quality is chosen as for JPEG: per level, against the capture's texture brought to that
//! level's size (padded: see `atlas`), RGB PSNR over the texels the mesh samples, of the worst
//! sampled frame, must reach the target, with 4:2:0 chroma upsampled bilinearly as a GPU does.
//! For each allowed chroma format (4:2:0, AV1's Main profile, which every AV1 decoder takes, by
//! default; 4:4:4, the High profile, which only software decoders such as Chromium's take) the
//! coarsest quantizer that reaches the target is found by bisection on the encoder's
//! reconstruction; of several formats, the one that needs fewer bytes wins.

use image::RgbImage;
use rayon::prelude::*;
use surfcast_protocol::texture::{ImageFormat, TextureChunk};
use surfcast_video::{Chroma, EncodeSettings, VideoError};

use crate::atlas::Coverage;
use crate::error::{BakeError, Result};
use crate::levels;

/// What the quality search chose for one level, and what it measured there.
#[derive(Debug, Clone, PartialEq)]
pub struct Av1Choice {
    pub settings: EncodeSettings,
    /// Worst sampled frame's PSNR at the level's size, dB.
    pub psnr_db: f64,
    /// Bytes per frame over the sampled chunks.
    pub bytes_per_frame: f64,
    /// Whether `psnr_db` reaches the target (false: the best the encoder reached).
    pub meets_target: bool,
}

pub(crate) fn video_error(e: VideoError) -> BakeError {
    BakeError::Invalid(e.to_string())
}

/// Codes one level's frames of a chunk, returning the temporal units and the reconstruction.
pub fn encode(frames: &[&RgbImage], settings: EncodeSettings) -> Result<surfcast_video::EncodedChunk> {
    let (w, h) = frames.first().map_or((0, 0), |f| f.dimensions());
    let raw: Vec<&[u8]> = frames.iter().map(|f| f.as_raw().as_slice()).collect();
    surfcast_video::encode_chunk(&raw, w, h, settings).map_err(video_error)
}

/// The reconstruction's frames as images.
pub fn reconstruction(chunk: &surfcast_video::EncodedChunk, width: u32, height: u32) -> Result<Vec<RgbImage>> {
    chunk
        .reconstruction
        .iter()
        .map(|rgb| RgbImage::from_raw(width, height, rgb.clone()).ok_or_else(|| BakeError::Invalid("AV1 reconstruction size".into())))
        .collect()
}

/// What the search may choose and what it aims at.
#[derive(Debug, Clone, Copy)]
pub struct Search<'a> {
    /// Worst sampled frame's PSNR to reach, dB.
    pub target: f64,
    /// rav1e's speed preset.
    pub speed: u8,
    /// The chroma formats to try.
    pub chromas: &'a [Chroma],
}

/// Per level, the settings that reach the target in the fewest bytes on the sampled chunks
/// (`samples[chunk][level]` = that chunk's frames at the level's size, padded), measured over
/// `coverage[level]`.
pub fn choose(samples: &[Vec<Vec<RgbImage>>], coverage: &[Coverage], search_for: Search<'_>) -> Result<Vec<Av1Choice>> {
    coverage
        .iter()
        .enumerate()
        .map(|(l, cov)| {
            let mut best: Option<Av1Choice> = None;
            for &chroma in search_for.chromas {
                let c = search(samples, l, cov, search_for.target, search_for.speed, chroma)?;
                let better = match &best {
                    None => true,
                    Some(b) => match (c.meets_target, b.meets_target) {
                        (true, true) => c.bytes_per_frame < b.bytes_per_frame,
                        (true, false) => true,
                        (false, true) => false,
                        (false, false) => c.psnr_db > b.psnr_db,
                    },
                };
                if better {
                    best = Some(c);
                }
            }
            best.ok_or_else(|| BakeError::Invalid("no AV1 setting".into()))
        })
        .collect()
}

/// The coarsest quantizer whose worst sampled frame reaches `target` for one chroma format.
fn search(samples: &[Vec<Vec<RgbImage>>], level: usize, cov: &Coverage, target: f64, speed: u8, chroma: Chroma) -> Result<Av1Choice> {
    let measure = |quantizer: u8| -> Result<(f64, f64)> {
        let settings = EncodeSettings { quantizer, speed, chroma };
        let per: Vec<(f64, usize, usize)> = samples
            .par_iter()
            .map(|chunk| {
                let frames: Vec<&RgbImage> = chunk[level].iter().collect();
                let coded = encode(&frames, settings)?;
                let worst = frames
                    .iter()
                    .zip(&coded.reconstruction)
                    .map(|(f, rec)| {
                        let (sse, n) = cov.squared_error(f.as_raw(), rec);
                        levels::psnr(sse, n)
                    })
                    .fold(f64::INFINITY, f64::min);
                Ok((worst, coded.bytes(), frames.len()))
            })
            .collect::<Result<_>>()?;
        let worst = per.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
        let bytes: usize = per.iter().map(|p| p.1).sum();
        let frames: usize = per.iter().map(|p| p.2).sum();
        Ok((worst, bytes as f64 / frames.max(1) as f64))
    };
    let choice = |quantizer: u8, (psnr_db, bytes_per_frame): (f64, f64)| Av1Choice {
        settings: EncodeSettings { quantizer, speed, chroma },
        psnr_db,
        bytes_per_frame,
        meets_target: psnr_db >= target,
    };
    // The coarsest quantizer that meets the target lies in lo..=hi (0 when none does).
    let (mut lo, mut hi, mut at_lo) = (0u8, 255u8, None);
    while lo < hi {
        let mid = lo + (hi - lo).div_ceil(2);
        let m = measure(mid)?;
        if m.0 >= target {
            (lo, at_lo) = (mid, Some(m));
        } else {
            hi = mid - 1;
        }
    }
    let at = match at_lo {
        Some(m) => m,
        None => measure(lo)?,
    };
    Ok(choice(lo, at))
}

/// Decodes every image of a texture chunk (JPEG or AV1) as RGB.
pub fn decode_images(chunk: &TextureChunk<'_>) -> Result<Vec<RgbImage>> {
    match chunk.format {
        ImageFormat::Jpeg => chunk.images.iter().map(|j| levels::decode_jpeg(j)).collect(),
        ImageFormat::Av1 => surfcast_video::decode_chunk(&chunk.images, None)
            .map_err(video_error)?
            .into_iter()
            .map(|(w, h, rgb)| RgbImage::from_raw(w, h, rgb).ok_or_else(|| BakeError::Invalid("AV1 picture size".into())))
            .collect(),
    }
}
