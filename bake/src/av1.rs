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
use surfcast_video::{Chroma, EncodeSettings};

use crate::atlas::Coverage;
use crate::error::{BakeError, Result};
use crate::quality;

/// What the quality search chose for one level, and what it measured there.
#[derive(Debug, Clone, PartialEq)]
pub struct Av1Choice {
    pub settings: EncodeSettings,
    /// The target the search aimed at: the one asked for, or `quality::CEILING_MARGIN_DB` under
    /// what the chroma format shows at all, if that is lower.
    pub target_db: f64,
    /// Worst sampled frame's PSNR at the level's size, dB.
    pub psnr_db: f64,
    /// Bytes per frame over the sampled chunks.
    pub bytes_per_frame: f64,
    /// Whether `psnr_db` reaches `target_db` (false: the best the encoder reached).
    pub meets_target: bool,
}

/// Codes one level's frames of a chunk: the temporal units, and with `reconstruct` what a
/// decoder shows of them (empty without).
pub fn encode(frames: &[&RgbImage], settings: EncodeSettings, reconstruct: bool) -> Result<surfcast_video::EncodedChunk> {
    let (w, h) = frames.first().map_or((0, 0), |f| f.dimensions());
    let raw: Vec<&[u8]> = frames.iter().map(|f| f.as_raw().as_slice()).collect();
    Ok(surfcast_video::encode_chunk(&raw, w, h, settings, reconstruct)?)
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

/// For each of `levels`, the settings that reach the target in the fewest bytes on the sampled
/// chunks (`samples[chunk][level]` = that chunk's frames at the level's size, padded),
/// measured over `coverage[level]`.
pub fn choose(
    samples: &[Vec<Vec<RgbImage>>],
    coverage: &[Coverage],
    levels: std::ops::Range<usize>,
    search_for: Search<'_>,
) -> Result<Vec<Av1Choice>> {
    levels
        .map(|l| {
            let cov = &coverage[l];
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
    let m = quality::coarsest(samples, level, cov, (target, chroma), 0..=255, |frames, quantizer| {
        encode(frames, EncodeSettings { quantizer, speed, chroma }, true)
    })?;
    Ok(Av1Choice {
        settings: EncodeSettings { quantizer: m.quantizer, speed, chroma },
        target_db: m.target_db,
        psnr_db: m.psnr_db,
        bytes_per_frame: m.bytes_per_frame,
        meets_target: m.psnr_db >= m.target_db,
    })
}
