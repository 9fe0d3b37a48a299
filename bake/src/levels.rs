//! Texture levels of detail: which sizes a bake produces from a source texture, how each is made
//! from the one above it, and their JPEG encoding. Inspect uses the same functions to rebuild the
//! reference each level is compared with.

use image::RgbImage;
use image::imageops::FilterType;

use surfcast_protocol::texture::{ImageFormat, TextureChunk};

use crate::atlas::Coverage;
use crate::error::{BakeError, Result};

/// Sizes (width, height) for the requested longest sides, capped at the source size, largest
/// first, without duplicates. The aspect ratio is kept.
pub fn level_sizes(source: (u32, u32), requested: &[u32]) -> Vec<(u32, u32)> {
    let (w, h) = source;
    let longest = w.max(h);
    let mut sides: Vec<u32> = requested.iter().map(|&r| r.clamp(1, longest)).collect();
    sides.sort_unstable_by(|a, b| b.cmp(a));
    sides.dedup();
    sides
        .into_iter()
        .map(|s| {
            let scale = f64::from(s) / f64::from(longest);
            (((f64::from(w) * scale).round() as u32).max(1), ((f64::from(h) * scale).round() as u32).max(1))
        })
        .collect()
}

/// Each level made from the smallest one before it that is at least as large both ways (the
/// source when none is), with a triangle filter: a ladder steps down from level to level, and a
/// level the size of an earlier one (a variant of that rung in another codec) is that one's
/// image.
pub fn build_levels(source: &RgbImage, sizes: &[(u32, u32)]) -> Vec<RgbImage> {
    let mut out: Vec<RgbImage> = Vec::with_capacity(sizes.len());
    for &(w, h) in sizes {
        let above = out
            .iter()
            .filter(|img| img.width() >= w && img.height() >= h)
            .min_by_key(|img| u64::from(img.width()) * u64::from(img.height()))
            .unwrap_or(source);
        let img = if above.dimensions() == (w, h) { above.clone() } else { image::imageops::resize(above, w, h, FilterType::Triangle) };
        out.push(img);
    }
    out
}

pub fn encode_jpeg(img: &RgbImage, quality: u8) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut enc = jpeg_encoder::Encoder::new(&mut out, quality);
    enc.set_sampling_factor(jpeg_encoder::SamplingFactor::R_4_4_4);
    let (w, h) = img.dimensions();
    enc.encode(img.as_raw(), w as u16, h as u16, jpeg_encoder::ColorType::Rgb)
        .map_err(|e| BakeError::Invalid(format!("JPEG encoding of a {w}x{h} texture failed: {e}")))?;
    Ok(out)
}

pub fn decode_jpeg(bytes: &[u8]) -> Result<RgbImage> {
    image::load_from_memory_with_format(bytes, image::ImageFormat::Jpeg)
        .map(|i| i.to_rgb8())
        .map_err(|e| BakeError::Invalid(format!("JPEG does not decode: {e}")))
}

/// Sum of squared differences over all channels, and the number of samples.
pub fn squared_error(a: &RgbImage, b: &RgbImage) -> (f64, u64) {
    squared_error_raw(a.as_raw(), b.as_raw())
}

/// [`squared_error`] of two packed 8-bit sample buffers of one length.
pub fn squared_error_raw(a: &[u8], b: &[u8]) -> (f64, u64) {
    let sse = a.iter().zip(b).map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2)).sum();
    (sse, a.len() as u64)
}

/// The squared error of a level's image as it is displayed: scaled up to the source's size
/// (bilinear, as a GPU samples a smaller texture), against the source, over the texels the
/// mesh samples (`coverage`, of the source's size).
pub fn displayed_error(source: &RgbImage, shown: &RgbImage, coverage: &Coverage) -> (f64, u64) {
    let (w, h) = source.dimensions();
    if shown.dimensions() == (w, h) {
        return coverage.squared_error(source.as_raw(), shown.as_raw());
    }
    coverage.squared_error(source.as_raw(), image::imageops::resize(shown, w, h, FilterType::Triangle).as_raw())
}

/// Each level of `source` as bake codes it: the source padded (`coverage[0]`, of its size),
/// each level made from the one above, and padded at its own size (`coverage[1 + level]`).
pub fn padded_levels(source: &RgbImage, sizes: &[(u32, u32)], coverage: &[Coverage]) -> Vec<RgbImage> {
    let mut src = source.clone();
    if let Some(c) = coverage.first() {
        c.pad(&mut src);
    }
    let mut out = build_levels(&src, sizes);
    for (img, c) in out.iter_mut().zip(coverage.iter().skip(1)) {
        if img.dimensions() != src.dimensions() {
            c.pad(img);
        }
    }
    out
}

/// PSNR in dB of a mean squared error over 8-bit samples (infinite for identical images,
/// reported as 99).
pub fn psnr(sse: f64, samples: u64) -> f64 {
    if sse == 0.0 || samples == 0 {
        return 99.0;
    }
    10.0 * (255.0f64 * 255.0 / (sse / samples as f64)).log10()
}

/// Decodes every image of a texture chunk (JPEG, AV1 or H.264) as RGB.
pub fn decode_images(chunk: &TextureChunk<'_>) -> Result<Vec<RgbImage>> {
    match chunk.format {
        ImageFormat::Jpeg => chunk.images.iter().map(|j| decode_jpeg(j)).collect(),
        ImageFormat::Av1 | ImageFormat::H264 => {
            let decode = if chunk.format == ImageFormat::Av1 { surfcast_video::decode_chunk } else { surfcast_video::h264::decode_chunk };
            decode(&chunk.images, None)?
                .into_iter()
                .map(|(w, h, rgb)| RgbImage::from_raw(w, h, rgb).ok_or_else(|| BakeError::Invalid("video picture size".into())))
                .collect()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_capped_deduplicated_and_keep_aspect() {
        assert_eq!(level_sizes((308, 193), &[1024, 512, 256]), vec![(308, 193), (256, 160)]);
        assert_eq!(level_sizes((1024, 1024), &[256, 1024, 512]), vec![(1024, 1024), (512, 512), (256, 256)]);
    }

    #[test]
    fn a_variant_of_a_rung_is_that_rungs_image_not_one_scaled_back_up() {
        let src = RgbImage::from_fn(64, 64, |x, y| image::Rgb([(x * 4) as u8, (y * 4) as u8, ((x ^ y) * 4) as u8]));
        let lv = build_levels(&src, &[(64, 64), (32, 32), (16, 16), (64, 64), (32, 32), (16, 16)]);
        assert_eq!(lv[3], src);
        assert_eq!(lv[4], lv[1]);
        assert_eq!(lv[5], lv[2]);
    }

    #[test]
    fn jpeg_round_trip_is_close() {
        let img = RgbImage::from_fn(64, 48, |x, y| image::Rgb([(x * 4) as u8, (y * 5) as u8, 128]));
        let back = decode_jpeg(&encode_jpeg(&img, 95).unwrap()).unwrap();
        let (sse, n) = squared_error(&img, &back);
        assert!(psnr(sse, n) > 38.0, "{}", psnr(sse, n));
    }
}
