//! Video texture chunks: a run of RGB frames coded as one closed group of pictures, AV1 (rav1e,
//! decoded back to RGB by libdav1d) or H.264 ([`h264`], openh264 both ways), with the colour
//! conversion every side shares.
//!
//! Every chunk is its own encoder session: a key frame with its sequence header first, then
//! inter frames, so a chunk depends on no other. The output is one temporal unit per shown frame
//! (hidden frames are joined to the shown frame that follows them), which is what a WebCodecs
//! `VideoDecoder` takes as one `EncodedVideoChunk`. The stream signals BT.709 primaries, the
//! sRGB transfer and BT.709 YCbCr at full range, so a browser's conversion to RGB is the inverse
//! of [`rgb_to_ycbcr`] and needs no colour management.

mod colour;
mod decode;
mod encode;
pub mod h264;

pub use colour::{rgb_to_ycbcr, ycbcr_to_rgb};
pub use decode::decode_chunk;
pub use encode::{EncodeSettings, EncodedChunk, encode_chunk};

/// How the two chroma planes are sampled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Chroma {
    /// Half resolution both ways (AV1 main profile, which every AV1 decoder takes).
    Yuv420,
    /// Full resolution (AV1 high profile, which software decoders such as Chromium's take).
    Yuv444,
}

impl Chroma {
    /// The AV1 `seq_profile` that carries this sampling at 8 bits.
    pub fn profile(self) -> u8 {
        match self {
            Chroma::Yuv420 => 0,
            Chroma::Yuv444 => 1,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Chroma::Yuv420 => "4:2:0",
            Chroma::Yuv444 => "4:4:4",
        }
    }
}

/// The smallest AV1 level (its `seq_level_idx`) whose picture size holds `width x height` at up
/// to 30 frames per second (AV1 specification, annex A.3).
pub fn level_idx(width: u32, height: u32) -> u8 {
    // (seq_level_idx, MaxPicSize, MaxHSize, MaxVSize)
    const LEVELS: [(u8, u64, u32, u32); 6] = [
        (0, 147_456, 2048, 1152),
        (1, 278_784, 2816, 1584),
        (4, 665_856, 4352, 2448),
        (5, 1_065_024, 5504, 3096),
        (8, 2_359_296, 6144, 3456),
        (12, 8_912_896, 8192, 4352),
    ];
    let size = u64::from(width) * u64::from(height);
    LEVELS.iter().find(|l| size <= l.1 && width <= l.2 && height <= l.3).map_or(31, |l| l.0)
}

/// The codec string of a stream (ISO BMFF binding of AV1, section 5): `av01.P.LLT.DD` with
/// profile, level and main tier, 8 bits. This is what `VideoDecoder.isConfigSupported` takes.
pub fn codec_string(chroma: Chroma, width: u32, height: u32) -> String {
    format!("av01.{}.{:02}M.08", chroma.profile(), level_idx(width, height))
}

/// Why a chunk could not be encoded or decoded.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    #[error("{0}")]
    Encode(String),
    #[error("video frame {frame}: {message}")]
    Decode { frame: usize, message: String },
    #[error("{0}")]
    Invalid(String),
}

/// Frames for the tests: a moving gradient.
#[cfg(test)]
mod testing {
    pub fn frames(w: usize, h: usize, n: usize) -> Vec<Vec<u8>> {
        (0..n)
            .map(|t| {
                let mut f = Vec::with_capacity(w * h * 3);
                for y in 0..h {
                    for x in 0..w {
                        f.extend_from_slice(&[(x * 3 + t) as u8, (y * 4) as u8, (x + y) as u8]);
                    }
                }
                f
            })
            .collect()
    }

    pub fn psnr(a: &[u8], b: &[u8]) -> f64 {
        let sse: f64 = a.iter().zip(b).map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2)).sum();
        10.0 * (255.0f64.powi(2) / (sse / a.len() as f64).max(1e-9)).log10()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codec_strings_name_profile_and_level() {
        assert_eq!(codec_string(Chroma::Yuv444, 1024, 1024), "av01.1.05M.08");
        assert_eq!(codec_string(Chroma::Yuv420, 512, 512), "av01.0.01M.08");
        assert_eq!(codec_string(Chroma::Yuv420, 256, 256), "av01.0.00M.08");
        assert_eq!(level_idx(2048, 2048), 12);
    }
}
