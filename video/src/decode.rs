//! AV1 temporal units back to RGB with libdav1d: what `surfcast inspect` and `surfcast render`
//! need of a video-coded level, and what the tests check the encoder against.

use dav1d::{PixelLayout, PlanarImageComponent};

use crate::{Chroma, VideoError, colour};

fn err(frame: usize, e: impl std::fmt::Display) -> VideoError {
    VideoError::Decode { frame, message: e.to_string() }
}

/// Decodes a chunk's temporal units (the first a key frame) to packed RGB frames, as many as
/// `upto` (all when `None`); each unit must give exactly one picture.
pub fn decode_chunk(units: &[&[u8]], upto: Option<usize>) -> Result<Vec<(u32, u32, Vec<u8>)>, VideoError> {
    let mut settings = dav1d::Settings::new();
    settings.set_n_threads(1);
    settings.set_max_frame_delay(1);
    let mut dec = dav1d::Decoder::with_settings(&settings).map_err(|e| err(0, e))?;
    let want = upto.unwrap_or(units.len()).min(units.len());
    let mut out = Vec::with_capacity(want);
    for (i, unit) in units.iter().take(want).enumerate() {
        match dec.send_data(unit.to_vec(), None, None, None) {
            Ok(()) => {}
            Err(dav1d::Error::Again) => {
                // The decoder holds a picture: take it, then the data goes in.
                take(&mut dec, &mut out, i)?;
                dec.send_pending_data().map_err(|e| err(i, e))?;
            }
            Err(e) => return Err(err(i, e)),
        }
        take(&mut dec, &mut out, i)?;
        if out.len() != i + 1 {
            return Err(err(i, "the temporal unit gave no picture"));
        }
    }
    Ok(out)
}

fn take(dec: &mut dav1d::Decoder, out: &mut Vec<(u32, u32, Vec<u8>)>, frame: usize) -> Result<(), VideoError> {
    loop {
        match dec.get_picture() {
            Ok(p) => {
                if p.bit_depth() != 8 {
                    return Err(err(frame, format!("{} bits per sample", p.bit_depth())));
                }
                let chroma = match p.pixel_layout() {
                    PixelLayout::I420 => Chroma::Yuv420,
                    PixelLayout::I444 => Chroma::Yuv444,
                    other => return Err(err(frame, format!("pixel layout {other:?}"))),
                };
                let (w, h) = (p.width(), p.height());
                let (y, u, v) = (p.plane(PlanarImageComponent::Y), p.plane(PlanarImageComponent::U), p.plane(PlanarImageComponent::V));
                let strides = [
                    p.stride(PlanarImageComponent::Y) as usize,
                    p.stride(PlanarImageComponent::U) as usize,
                    p.stride(PlanarImageComponent::V) as usize,
                ];
                out.push((w, h, colour::ycbcr_to_rgb([&y, &u, &v], strides, w as usize, h as usize, chroma)));
            }
            Err(dav1d::Error::Again) => return Ok(()),
            Err(e) => return Err(err(frame, e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::testing::{frames, psnr};
    use crate::{Chroma, EncodeSettings, decode_chunk, encode_chunk};

    #[test]
    fn decoder_output_is_the_encoders_reconstruction() {
        for chroma in [Chroma::Yuv420, Chroma::Yuv444] {
            let src = frames(64, 48, 6);
            let refs: Vec<&[u8]> = src.iter().map(Vec::as_slice).collect();
            let c = encode_chunk(&refs, 64, 48, EncodeSettings { quantizer: 60, speed: 10, chroma }, true).unwrap();
            assert_eq!(c.frames.len(), 6);
            let units: Vec<&[u8]> = c.frames.iter().map(Vec::as_slice).collect();
            let back = decode_chunk(&units, None).unwrap();
            assert_eq!(back.len(), 6);
            for (i, (w, h, rgb)) in back.iter().enumerate() {
                assert_eq!((*w, *h), (64, 48));
                assert_eq!(rgb, &c.reconstruction[i], "{chroma:?} frame {i}");
                assert!(psnr(rgb, &src[i]) > 30.0, "{chroma:?} frame {i}: {}", psnr(rgb, &src[i]));
            }
            // Part of a chunk decodes from its key frame.
            assert_eq!(decode_chunk(&units, Some(2)).unwrap().len(), 2);
            // A chunk that starts without its key frame does not decode.
            assert!(decode_chunk(&units[1..], None).is_err());
            // Without the reconstruction the same units come out, and no pictures.
            let bare = encode_chunk(&refs, 64, 48, EncodeSettings { quantizer: 60, speed: 10, chroma }, false).unwrap();
            assert_eq!((bare.frames.as_slice(), bare.reconstruction.len()), (c.frames.as_slice(), 0));
        }
    }
}
