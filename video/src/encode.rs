//! One chunk of RGB frames to AV1 temporal units with rav1e, and the encoder's reconstruction of
//! every shown frame (what a decoder will output), so that quality is measured without decoding.

use rav1e::prelude::*;

use crate::{Chroma, VideoError, colour, level_idx};

/// How a chunk is coded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EncodeSettings {
    /// rav1e's base quantizer index, 0 (best) ..= 255.
    pub quantizer: u8,
    /// rav1e's speed preset, 0 (slowest) ..= 10 (fastest).
    pub speed: u8,
    pub chroma: Chroma,
}

/// A coded chunk: one temporal unit per input frame, in order, and the reconstruction of each
/// (packed RGB), as the decoder outputs it, where it was asked for (else empty).
#[derive(Debug, Clone)]
pub struct EncodedChunk {
    pub frames: Vec<Vec<u8>>,
    pub reconstruction: Vec<Vec<u8>>,
}

impl EncodedChunk {
    pub fn bytes(&self) -> usize {
        self.frames.iter().map(Vec::len).sum()
    }
}

fn failed(e: impl std::fmt::Debug) -> VideoError {
    VideoError::Encode(format!("AV1 encoder: {e:?}"))
}

/// Codes `frames` (packed RGB, `width * height * 3` bytes each) as one closed group of pictures:
/// a key frame, then inter frames. One thread; chunks run in parallel beside each other. With
/// `reconstruct`, each frame's reconstruction is converted to RGB (as a GPU shows it); without,
/// `reconstruction` is empty (a bake measures only sampled chunks).
pub fn encode_chunk(
    frames: &[&[u8]],
    width: u32,
    height: u32,
    settings: EncodeSettings,
    reconstruct: bool,
) -> Result<EncodedChunk, VideoError> {
    let (w, h) = (width as usize, height as usize);
    if frames.is_empty() || w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(VideoError::Invalid(format!("cannot code {} frames of {width}x{height}", frames.len())));
    }
    if let Some(i) = frames.iter().position(|f| f.len() != w * h * 3) {
        return Err(VideoError::Invalid(format!("frame {i} has {} bytes, not {}", frames[i].len(), w * h * 3)));
    }
    let mut enc = EncoderConfig::with_speed_preset(settings.speed.min(10));
    enc.width = w;
    enc.height = h;
    enc.bit_depth = 8;
    enc.chroma_sampling = match settings.chroma {
        Chroma::Yuv420 => ChromaSampling::Cs420,
        Chroma::Yuv444 => ChromaSampling::Cs444,
    };
    enc.chroma_sample_position = ChromaSamplePosition::Unknown;
    enc.pixel_range = PixelRange::Full;
    enc.color_description = Some(ColorDescription {
        color_primaries: ColorPrimaries::BT709,
        transfer_characteristics: TransferCharacteristics::SRGB,
        matrix_coefficients: MatrixCoefficients::BT709,
    });
    enc.level_idx = Some(level_idx(width, height));
    enc.quantizer = usize::from(settings.quantizer);
    enc.min_quantizer = 0;
    enc.bitrate = 0;
    // One key frame at the start and none after it: the chunk is its own closed group.
    let n = frames.len() as u64;
    enc.min_key_frame_interval = n;
    enc.max_key_frame_interval = n.max(1);
    enc.time_base = Rational::new(1, 25);
    enc.still_picture = false;
    let cfg = Config::new().with_encoder_config(enc).with_threads(1);
    let mut ctx: Context<u8> = cfg.new_context().map_err(failed)?;
    let mut out = EncodedChunk { frames: Vec::with_capacity(frames.len()), reconstruction: Vec::with_capacity(frames.len()) };
    let mut pending: Vec<u8> = Vec::new();
    let mut collect = |ctx: &mut Context<u8>, out: &mut EncodedChunk| -> Result<bool, VideoError> {
        loop {
            match ctx.receive_packet() {
                Ok(p) => {
                    pending.extend_from_slice(&p.data);
                    // A temporal unit ends with its shown frame; hidden frames join it.
                    if let Some(rec) = p.rec {
                        out.frames.push(std::mem::take(&mut pending));
                        if !reconstruct {
                            continue;
                        }
                        let pl = &rec.planes;
                        let stride = |i: usize| pl[i].cfg.stride;
                        out.reconstruction.push(colour::ycbcr_to_rgb(
                            [pl[0].data_origin(), pl[1].data_origin(), pl[2].data_origin()],
                            [stride(0), stride(1), stride(2)],
                            w,
                            h,
                            settings.chroma,
                        ));
                    }
                }
                Err(EncoderStatus::Encoded) => {}
                Err(EncoderStatus::NeedMoreData) => return Ok(false),
                Err(EncoderStatus::LimitReached) => return Ok(true),
                Err(e) => return Err(failed(e)),
            }
        }
    };
    for rgb in frames {
        let planes = colour::rgb_to_ycbcr(rgb, w, h, settings.chroma);
        let mut f = ctx.new_frame();
        for (i, plane) in planes.iter().enumerate() {
            let pw = if i == 0 || settings.chroma == Chroma::Yuv444 { w } else { w.div_ceil(2) };
            f.planes[i].copy_from_raw_u8(plane, pw, 1);
        }
        ctx.send_frame(f).map_err(failed)?;
        collect(&mut ctx, &mut out)?;
    }
    ctx.flush();
    while !collect(&mut ctx, &mut out)? {}
    if out.frames.len() != frames.len() || !pending.is_empty() {
        return Err(VideoError::Encode(format!("AV1 encoder: {} frames in, {} temporal units out", frames.len(), out.frames.len())));
    }
    Ok(out)
}
