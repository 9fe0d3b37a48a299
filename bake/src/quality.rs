//! The quality search the video codecs share: per level, the coarsest quantizer whose worst
//! sampled frame reaches the PSNR target, measured on the encoder's reconstruction over the
//! texels the mesh samples (`atlas::Coverage`), found by bisection.
//!
//! A level's target is capped by what its chroma format can show at all: 4:2:0 alone (no
//! coding loss) keeps a saturated atlas's sharp colour edges only to some PSNR, its ceiling, and
//! near the ceiling every tenth of a dB costs many bytes. The target is then `CEILING_MARGIN_DB`
//! under the ceiling.

use image::RgbImage;
use rayon::prelude::*;
use surfcast_video::EncodedChunk;

use surfcast_video::Chroma;

use crate::atlas::Coverage;
use crate::error::Result;
use crate::levels;

/// How far under a level's ceiling its target lies at most, dB.
pub const CEILING_MARGIN_DB: f64 = 1.5;

/// What the search measured at the quantizer it chose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Measured {
    pub quantizer: u8,
    /// The target it aimed at: the one asked for, or under the level's ceiling.
    pub target_db: f64,
    /// Worst sampled frame's PSNR at the level's size, dB.
    pub psnr_db: f64,
    /// Bytes per frame over the sampled chunks.
    pub bytes_per_frame: f64,
}

/// The worst sampled frame's PSNR over `cov` after `chroma` alone: the most a level coded in
/// that format can show.
pub(crate) fn ceiling(samples: &[Vec<Vec<RgbImage>>], level: usize, cov: &Coverage, chroma: Chroma) -> f64 {
    samples
        .par_iter()
        .flat_map(|chunk| chunk[level].par_iter())
        .map(|f| {
            let (w, h) = (f.width() as usize, f.height() as usize);
            let planes = surfcast_video::rgb_to_ycbcr(f.as_raw(), w, h, chroma);
            let c = if chroma == Chroma::Yuv420 { w.div_ceil(2) } else { w };
            let back = surfcast_video::ycbcr_to_rgb([&planes[0], &planes[1], &planes[2]], [w, c, c], w, h, chroma);
            let (sse, n) = cov.squared_error(f.as_raw(), &back);
            levels::psnr(sse, n)
        })
        .reduce(|| f64::INFINITY, f64::min)
}

/// The coarsest quantizer in `range` (larger is coarser) whose worst frame over the sampled
/// chunks (`samples[chunk][level]`, padded) reaches `target` over `cov` (at most
/// `CEILING_MARGIN_DB` under the level's ceiling in `chroma`); the finest of `range` when none
/// does. `encode(frames, quantizer)` codes one chunk's frames.
pub(crate) fn coarsest<E>(
    samples: &[Vec<Vec<RgbImage>>],
    level: usize,
    cov: &Coverage,
    (target, chroma): (f64, Chroma),
    range: std::ops::RangeInclusive<u8>,
    encode: E,
) -> Result<Measured>
where
    E: Fn(&[&RgbImage], u8) -> Result<EncodedChunk> + Sync,
{
    let target = target.min(ceiling(samples, level, cov, chroma) - CEILING_MARGIN_DB);
    let measure = |quantizer: u8| -> Result<Measured> {
        let per: Vec<(f64, usize, usize)> = samples
            .par_iter()
            .map(|chunk| {
                let frames: Vec<&RgbImage> = chunk[level].iter().collect();
                let coded = encode(&frames, quantizer)?;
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
        let psnr_db = per.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
        let bytes: usize = per.iter().map(|p| p.1).sum();
        let frames: usize = per.iter().map(|p| p.2).sum();
        Ok(Measured { quantizer, target_db: target, psnr_db, bytes_per_frame: bytes as f64 / frames.max(1) as f64 })
    };
    // The coarsest quantizer that meets the target lies in lo..=hi (the finest when none does).
    let (mut lo, mut hi, mut at_lo) = (*range.start(), *range.end(), None);
    while lo < hi {
        let mid = lo + (hi - lo).div_ceil(2);
        let m = measure(mid)?;
        if m.psnr_db >= target {
            (lo, at_lo) = (mid, Some(m));
        } else {
            hi = mid - 1;
        }
    }
    match at_lo {
        Some(m) => Ok(m),
        None => measure(lo),
    }
}
