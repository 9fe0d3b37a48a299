//! H.264 texture chunks: a run of RGB frames as one closed group of pictures in Constrained
//! Baseline (openh264), the variant for browsers whose WebCodecs has no AV1 (Safari without AV1
//! hardware); H.264 is decoded in hardware wherever WebCodecs runs.
//!
//! Every chunk is its own encoder session: the first access unit holds the sequence and picture
//! parameter sets and an IDR picture, the rest are P pictures. Each access unit is Annex B (start
//! codes), which a WebCodecs `VideoDecoder` configured without a `description` takes. The video
//! usability information signals BT.709 primaries and matrix, the sRGB transfer and full range,
//! as the AV1 levels do, so a browser's conversion is the inverse of [`rgb_to_ycbcr`]. The
//! reconstruction is measured by decoding the chunk again (openh264's decoder).
//!
//! [`rgb_to_ycbcr`]: crate::rgb_to_ycbcr

use openh264::OpenH264API;
use openh264::decoder::Decoder;
use openh264::encoder::{
    BitRate, ColorPrimaries, Complexity, Encoder, EncoderConfig, FrameRate, IntraFramePeriod, Level, MatrixCoefficients, Profile, QpRange,
    RateControlMode, TransferCharacteristics, UsageType, VuiConfig,
};
use openh264::formats::{YUVSlices, YUVSource};

use crate::{Chroma, EncodedChunk, VideoError, colour};

/// The largest H.264 quantization parameter (coarsest).
pub const MAX_QP: u8 = 51;

fn failed(e: impl std::fmt::Display) -> VideoError {
    VideoError::Encode(format!("H.264 encoder: {e}"))
}

/// The smallest level (H.264 table A-1) whose frame size and macroblock rate hold `width x
/// height` at 30 frames per second, with its largest bitrate (bits/s, Baseline).
fn level_for(width: usize, height: usize) -> (Level, u32) {
    // (level, MaxMBPS, MaxFS, MaxBR kbit/s)
    const LEVELS: [(Level, u64, u64, u32); 10] = [
        (Level::Level_2_1, 19_800, 792, 4_000),
        (Level::Level_2_2, 20_250, 1_620, 4_000),
        (Level::Level_3_0, 40_500, 1_620, 10_000),
        (Level::Level_3_1, 108_000, 3_600, 14_000),
        (Level::Level_3_2, 216_000, 5_120, 20_000),
        (Level::Level_4_0, 245_760, 8_192, 20_000),
        (Level::Level_4_2, 522_240, 8_704, 50_000),
        (Level::Level_5_0, 589_824, 22_080, 135_000),
        (Level::Level_5_1, 983_040, 36_864, 240_000),
        (Level::Level_5_2, 2_073_600, 36_864, 240_000),
    ];
    let (mw, mh) = (width.div_ceil(16) as u64, height.div_ceil(16) as u64);
    let fs = mw * mh;
    let (level, _, _, br) = LEVELS
        .iter()
        .copied()
        .find(|&(_, mbps, max_fs, _)| fs <= max_fs && fs * 30 <= mbps && mw.max(mh).pow(2) <= 8 * max_fs)
        .unwrap_or(LEVELS[9]);
    (level, br * 1000)
}

fn check_frames(frames: &[&[u8]], width: u32, height: u32) -> Result<(usize, usize), VideoError> {
    let (w, h) = (width as usize, height as usize);
    if frames.is_empty() || w < 16 || h < 16 || w > 3840 || h > 2160 || w % 2 == 1 || h % 2 == 1 {
        return Err(VideoError::Invalid(format!(
            "cannot code {} frames of {width}x{height} as H.264 (even sides from 16 to 3840x2160)",
            frames.len()
        )));
    }
    if let Some(i) = frames.iter().position(|f| f.len() != w * h * 3) {
        return Err(VideoError::Invalid(format!("frame {i} has {} bytes, not {}", frames[i].len(), w * h * 3)));
    }
    Ok((w, h))
}

/// Codes `frames` (packed RGB, `width * height * 3` bytes each, even sides) as one closed group
/// of pictures at quantization parameter `qp` (0 best ..= 51), one thread. With `reconstruct`,
/// the reconstruction is the chunk decoded again, as a browser shows it; without, it is empty
/// (decoding costs about as much as coding, and a bake measures only sampled chunks).
pub fn encode_chunk(frames: &[&[u8]], width: u32, height: u32, qp: u8, reconstruct: bool) -> Result<EncodedChunk, VideoError> {
    let (w, h) = check_frames(frames, width, height)?;
    let qp = qp.min(MAX_QP);
    // Buffer-based rate control clamped to one QP is a fixed quantizer (and, unlike the
    // bitrate modes, says nothing on stderr about frames it may not skip); no frame is ever
    // skipped, and the only intra picture is the first (the chunk's length is the period).
    let (level, max_bitrate) = level_for(w, h);
    let config = EncoderConfig::new()
        .usage_type(UsageType::CameraVideoRealTime)
        .profile(Profile::Baseline)
        .level(level)
        .rate_control_mode(RateControlMode::Bufferbased)
        .bitrate(BitRate::from_bps(max_bitrate))
        .max_frame_rate(FrameRate::from_hz(25.0))
        .qp(QpRange::new(qp, qp))
        .skip_frames(false)
        .scene_change_detect(false)
        .adaptive_quantization(false)
        .background_detection(false)
        .complexity(Complexity::High)
        .intra_frame_period(IntraFramePeriod::from_num_frames(frames.len().max(2) as u32 + 1))
        .num_threads(1)
        .vui(
            VuiConfig::new()
                .color_primaries(ColorPrimaries::Bt709)
                .transfer_characteristics(TransferCharacteristics::Srgb)
                .matrix_coefficients(MatrixCoefficients::Bt709)
                .full_range(true),
        );
    let mut encoder = Encoder::with_api_config(OpenH264API::from_source(), config).map_err(failed)?;
    let mut units = Vec::with_capacity(frames.len());
    for rgb in frames {
        let [y, u, v] = colour::rgb_to_ycbcr(rgb, w, h, Chroma::Yuv420);
        let (cw, _) = (w.div_ceil(2), h.div_ceil(2));
        let source = YUVSlices::new((&y, &u, &v), (w, h), (w, cw, cw));
        let unit = encoder.encode(&source).map_err(failed)?.to_vec();
        if unit.is_empty() {
            return Err(VideoError::Encode("H.264 encoder: a frame was skipped".into()));
        }
        units.push(unit);
    }
    let reconstruction = if reconstruct {
        let refs: Vec<&[u8]> = units.iter().map(Vec::as_slice).collect();
        decode_chunk(&refs, None)?.into_iter().map(|(_, _, rgb)| rgb).collect()
    } else {
        Vec::new()
    };
    Ok(EncodedChunk { frames: units, reconstruction })
}

/// Decodes a chunk's access units (the first with its parameter sets and an IDR picture) to
/// packed RGB frames, as many as `upto` (all when `None`); each unit must give one picture.
pub fn decode_chunk(units: &[&[u8]], upto: Option<usize>) -> Result<Vec<(u32, u32, Vec<u8>)>, VideoError> {
    let mut decoder = Decoder::new().map_err(|e| VideoError::Decode { frame: 0, message: e.to_string() })?;
    let want = upto.unwrap_or(units.len()).min(units.len());
    let mut out = Vec::with_capacity(want);
    for (i, unit) in units.iter().take(want).enumerate() {
        let err = |message: String| VideoError::Decode { frame: i, message };
        let picture = decoder.decode(unit).map_err(|e| err(e.to_string()))?.ok_or_else(|| err("the access unit gave no picture".into()))?;
        let (w, h) = picture.dimensions();
        let (sy, su, sv) = picture.strides();
        out.push((w as u32, h as u32, colour::ycbcr_to_rgb([picture.y(), picture.u(), picture.v()], [sy, su, sv], w, h, Chroma::Yuv420)));
    }
    Ok(out)
}

/// The codec string of a chunk (RFC 6381, `avc1.PPCCLL`: profile_idc, the constraint flags
/// byte and level_idc in hex), read from the sequence parameter set in its first access unit.
/// This is what `VideoDecoder.isConfigSupported` takes.
pub fn codec_string(first_unit: &[u8]) -> Option<String> {
    nal_units(first_unit).find(|n| n.first().is_some_and(|b| b & 0x1F == 7)).and_then(|sps| {
        let (profile, constraints, level) = (*sps.get(1)?, *sps.get(2)?, *sps.get(3)?);
        Some(format!("avc1.{profile:02X}{constraints:02X}{level:02X}"))
    })
}

/// The NAL units of an Annex B stream (between start codes, without them).
pub fn nal_units(stream: &[u8]) -> impl Iterator<Item = &[u8]> {
    let mut starts = Vec::new();
    let mut i = 0;
    while i + 3 <= stream.len() {
        if stream[i] == 0 && stream[i + 1] == 0 && stream[i + 2] == 1 {
            starts.push(i + 3);
            i += 3;
        } else {
            i += 1;
        }
    }
    let ends: Vec<usize> = starts
        .iter()
        .skip(1)
        .map(|&s| {
            // The next start code, with a leading zero byte of a four-byte one.
            let e = s - 3;
            if e > 0 && stream[e - 1] == 0 { e - 1 } else { e }
        })
        .chain(std::iter::once(stream.len()))
        .collect();
    starts.into_iter().zip(ends).map(move |(s, e)| &stream[s..e.max(s)])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{frames, psnr};

    #[test]
    fn a_chunk_round_trips_as_one_closed_group() {
        let src = frames(64, 48, 6);
        let refs: Vec<&[u8]> = src.iter().map(Vec::as_slice).collect();
        let chunk = encode_chunk(&refs, 64, 48, 20, true).expect("encodes");
        assert_eq!(chunk.frames.len(), 6);
        // The first unit: parameter sets and an IDR picture; the rest: no IDR.
        let types = |u: &[u8]| nal_units(u).map(|n| n[0] & 0x1F).collect::<Vec<u8>>();
        let first = types(&chunk.frames[0]);
        assert!(first.contains(&7) && first.contains(&8) && first.contains(&5), "{first:?}");
        assert!(chunk.frames[1..].iter().all(|u| !types(u).contains(&5)), "a later IDR");
        let s = codec_string(&chunk.frames[0]).expect("an SPS");
        // Constrained Baseline at level 2.1 (a 64x48 picture).
        assert!(s.starts_with("avc1.42") && s.ends_with("15"), "{s}");
        // The reconstruction is what decoding gives, and close to the source.
        let back = decode_chunk(&chunk.frames.iter().map(Vec::as_slice).collect::<Vec<_>>(), None).expect("decodes");
        assert_eq!(back.len(), 6);
        for ((w, h, rgb), (rec, s)) in back.iter().zip(chunk.reconstruction.iter().zip(&src)) {
            assert_eq!((*w, *h), (64, 48));
            assert_eq!(rgb, rec);
            assert!(psnr(rgb, s) > 30.0, "{}", psnr(rgb, s));
        }
    }

    #[test]
    fn a_coarser_qp_gives_fewer_bytes() {
        let src = frames(64, 64, 4);
        let refs: Vec<&[u8]> = src.iter().map(Vec::as_slice).collect();
        let fine = encode_chunk(&refs, 64, 64, 18, false).expect("encodes");
        // Without the reconstruction the same units come out, and no pictures.
        let with = encode_chunk(&refs, 64, 64, 18, true).expect("encodes");
        assert_eq!((fine.frames.as_slice(), fine.reconstruction.len(), with.reconstruction.len()), (with.frames.as_slice(), 0, 4));
        let fine = fine.bytes();
        let coarse = encode_chunk(&refs, 64, 64, 40, false).expect("encodes").bytes();
        assert!(coarse < fine, "{coarse} against {fine}");
    }

    #[test]
    fn levels_hold_the_picture_at_30_frames_per_second() {
        assert!(matches!(level_for(256, 256), (Level::Level_2_1, 4_000_000)));
        assert!(matches!(level_for(512, 512), (Level::Level_3_0, 10_000_000)));
        assert!(matches!(level_for(1024, 1024), (Level::Level_3_2, 20_000_000)));
        assert!(matches!(level_for(1920, 1080), (Level::Level_4_0, _)));
    }

    #[test]
    fn odd_sizes_and_damaged_units_are_errors() {
        let src = frames(63, 48, 1);
        assert!(encode_chunk(&[&src[0]], 63, 48, 20, false).is_err());
        assert!(decode_chunk(&[&[0, 0, 1, 0x65, 0xFF, 0x00]], None).is_err());
    }
}
