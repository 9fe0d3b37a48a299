//! AV1 texture levels: the coding settings chosen per level by measurement, and the chunk
//! decoder shared with inspect and the renderer's stills.
//!
//! Quality is chosen as for JPEG: per level, against the capture's texture brought to that
//! level's size, RGB PSNR of the worst sampled frame must reach the target. Both chroma
//! formats are tried (4:2:0, which every AV1 decoder takes, and 4:4:4, which software decoders
//! take); for each, the coarsest quantizer that reaches the target is found by bisection on
//! the encoder's reconstruction; the format that needs fewer bytes wins. Textures extracted from
//! cameras have sharp seams and fill edges that 4:2:0 blurs, so 4:4:4 wins there at high
//! targets; smooth atlases may go either way.

use image::RgbImage;
use rayon::prelude::*;
use surfcast_protocol::texture::{ImageFormat, TextureChunk};
use surfcast_video::{Chroma, EncodeSettings, VideoError};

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

/// Per level, the settings that reach `target` dB in the fewest bytes on the sampled chunks
/// (`samples[chunk][level]` = that chunk's frames at the level's size).
pub fn choose(samples: &[Vec<Vec<RgbImage>>], levels: usize, target: f64, speed: u8) -> Result<Vec<Av1Choice>> {
    (0..levels)
        .map(|l| {
            let mut best: Option<Av1Choice> = None;
            for chroma in [Chroma::Yuv420, Chroma::Yuv444] {
                let c = search(samples, l, target, speed, chroma)?;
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
fn search(samples: &[Vec<Vec<RgbImage>>], level: usize, target: f64, speed: u8, chroma: Chroma) -> Result<Av1Choice> {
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
                        let (sse, n) = levels::squared_error_raw(f.as_raw(), rec);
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
