//! Texture chunks: the images of a run of frames at one level of detail, framed one by one so a
//! decoder is fed frame by frame. Version 1 holds complete JPEGs; version 2 adds AV1: the chunk's
//! frames are one closed group of pictures, one temporal unit per frame (low-overhead bitstream
//! format, every OBU with its size), the first a key frame with its sequence header; version 3
//! adds H.264: one Annex B access unit per frame, the first with its sequence and picture
//! parameter sets and an IDR picture. The container only frames them and checks their
//! structure; it never decodes pixels.

use crate::bytes::{Reader, check_limit, put_u16, put_u32};
use crate::error::{DecodeError, EncodeError};
use crate::limits::Limits;

pub const TEXTURE_MAGIC: [u8; 4] = *b"SCTX";
/// The newest version this build writes (H.264 chunks); every chunk is written as the first
/// version that holds its format (JPEG 1, AV1 2), so older players read what they can.
pub const TEXTURE_VERSION: u16 = 3;
const HEADER_BYTES: usize = 16;

/// Image codecs a texture chunk may hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    Jpeg = 1,
    Av1 = 2,
    H264 = 3,
}

impl ImageFormat {
    /// The first container version that holds this format.
    pub fn version(self) -> u16 {
        match self {
            ImageFormat::Jpeg => 1,
            ImageFormat::Av1 => 2,
            ImageFormat::H264 => 3,
        }
    }
}

/// OBU type of a sequence header (AV1 specification, section 6.2.2).
const OBU_SEQUENCE_HEADER: u8 = 1;

/// Walks the OBUs of one AV1 temporal unit: each has its size field and they tile the unit
/// exactly. Returns whether a sequence header is among them. `base` is the unit's offset in
/// the chunk (for errors).
fn check_temporal_unit(unit: &[u8], base: usize) -> Result<bool, DecodeError> {
    let mut at = 0usize;
    let mut sequence_header = false;
    if unit.is_empty() {
        return Err(DecodeError::Invalid { what: "empty AV1 temporal unit", offset: base });
    }
    while at < unit.len() {
        let header = unit[at];
        if header & 0x80 != 0 || header & 0x02 == 0 {
            return Err(DecodeError::Invalid { what: "AV1 OBU header (forbidden bit set or no size field)", offset: base + at });
        }
        let kind = (header >> 3) & 0x0F;
        sequence_header |= kind == OBU_SEQUENCE_HEADER;
        at += 1 + usize::from(header & 0x04 != 0);
        // leb128 size, at most 8 bytes, value below 2^32.
        let mut size: u64 = 0;
        let mut i = 0;
        loop {
            let Some(&b) = unit.get(at) else {
                return Err(DecodeError::Truncated { what: "AV1 OBU size", offset: base + at, needed: 1 });
            };
            size |= u64::from(b & 0x7F) << (7 * i);
            at += 1;
            i += 1;
            if b & 0x80 == 0 {
                break;
            }
            if i == 8 {
                return Err(DecodeError::Invalid { what: "AV1 OBU size (leb128 longer than 8 bytes)", offset: base + at });
            }
        }
        let left = (unit.len() - at) as u64;
        if size > left {
            return Err(DecodeError::Invalid { what: "AV1 OBU size past the end of its temporal unit", offset: base + at });
        }
        at += size as usize;
    }
    Ok(sequence_header)
}

/// NAL unit types (H.264, table 7-1): an IDR slice, a sequence and a picture parameter set.
const NAL_IDR: u8 = 5;
const NAL_SPS: u8 = 7;
const NAL_PPS: u8 = 8;

/// Walks the NAL units of one H.264 access unit in Annex B: it starts with a start code, no NAL
/// unit is empty, and none has its forbidden bit set. Returns whether it holds a sequence
/// parameter set, a picture parameter set and an IDR slice. `base` is the unit's offset in the
/// chunk (for errors).
fn check_access_unit(unit: &[u8], base: usize) -> Result<bool, DecodeError> {
    let start = if unit.starts_with(&[0, 0, 0, 1]) {
        4
    } else if unit.starts_with(&[0, 0, 1]) {
        3
    } else {
        return Err(DecodeError::Invalid { what: "H.264 access unit start code", offset: base });
    };
    let (mut sps, mut pps, mut idr) = (false, false, false);
    let mut at = start;
    loop {
        // This NAL unit runs to the next start code (0 0 1) or the end.
        let end = unit[at..].windows(3).position(|w| w == [0, 0, 1]).map_or(unit.len(), |p| at + p);
        let Some(&header) = unit.get(at) else {
            return Err(DecodeError::Truncated { what: "H.264 NAL unit header", offset: base + at, needed: 1 });
        };
        if end == at || header & 0x80 != 0 {
            return Err(DecodeError::Invalid { what: "H.264 NAL unit (empty or forbidden bit set)", offset: base + at });
        }
        match header & 0x1F {
            NAL_SPS => sps = true,
            NAL_PPS => pps = true,
            NAL_IDR => idr = true,
            _ => {}
        }
        if end == unit.len() {
            return Ok(sps && pps && idr);
        }
        at = end + 3;
    }
}

/// A decoded texture chunk: borrowed slices of its images.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TextureChunk<'a> {
    pub width: u16,
    pub height: u16,
    pub format: ImageFormat,
    pub images: Vec<&'a [u8]>,
}

/// A JPEG chunk (version 1): every image a complete JPEG.
pub fn encode(width: u16, height: u16, images: &[Vec<u8>]) -> Result<Vec<u8>, EncodeError> {
    encode_as(ImageFormat::Jpeg, width, height, images)
}

/// An AV1 chunk (version 2): one temporal unit per frame, the first with the sequence header.
pub fn encode_av1(width: u16, height: u16, units: &[Vec<u8>]) -> Result<Vec<u8>, EncodeError> {
    encode_as(ImageFormat::Av1, width, height, units)
}

/// An H.264 chunk (version 3): one Annex B access unit per frame, the first with its parameter
/// sets and an IDR picture.
pub fn encode_h264(width: u16, height: u16, units: &[Vec<u8>]) -> Result<Vec<u8>, EncodeError> {
    encode_as(ImageFormat::H264, width, height, units)
}

fn encode_as(format: ImageFormat, width: u16, height: u16, images: &[Vec<u8>]) -> Result<Vec<u8>, EncodeError> {
    if images.is_empty() || images.len() > usize::from(u16::MAX) {
        return Err(EncodeError::TooLarge { what: "images in a texture chunk", value: images.len() as u64, limit: u64::from(u16::MAX) });
    }
    let total: usize = images.iter().map(Vec::len).sum();
    let mut out = Vec::with_capacity(HEADER_BYTES + 4 * images.len() + total);
    out.extend_from_slice(&TEXTURE_MAGIC);
    put_u16(&mut out, format.version());
    put_u16(&mut out, images.len() as u16);
    put_u16(&mut out, width);
    put_u16(&mut out, height);
    out.extend_from_slice(&[format as u8, 0, 0, 0]);
    for (i, img) in images.iter().enumerate() {
        match format {
            ImageFormat::Jpeg if !img.starts_with(&[0xFF, 0xD8, 0xFF]) => {
                return Err(EncodeError::Invalid("texture image is not a JPEG".into()));
            }
            ImageFormat::Av1 => match check_temporal_unit(img, 0) {
                Ok(seq) if i > 0 || seq => {}
                Ok(_) => return Err(EncodeError::Invalid("the first AV1 temporal unit has no sequence header".into())),
                Err(e) => return Err(EncodeError::Invalid(format!("AV1 temporal unit {i}: {e}"))),
            },
            ImageFormat::H264 => match check_access_unit(img, 0) {
                Ok(key) if i > 0 || key => {}
                Ok(_) => return Err(EncodeError::Invalid("the first H.264 access unit lacks its parameter sets or IDR picture".into())),
                Err(e) => return Err(EncodeError::Invalid(format!("H.264 access unit {i}: {e}"))),
            },
            ImageFormat::Jpeg => {}
        }
        put_u32(
            &mut out,
            u32::try_from(img.len()).map_err(|_| EncodeError::TooLarge {
                what: "image bytes",
                value: img.len() as u64,
                limit: u64::from(u32::MAX),
            })?,
        );
    }
    for img in images {
        out.extend_from_slice(img);
    }
    Ok(out)
}

pub fn decode<'a>(data: &'a [u8], limits: &Limits) -> Result<TextureChunk<'a>, DecodeError> {
    check_limit("texture chunk bytes", data.len() as u64, limits.max_chunk_bytes)?;
    let mut r = Reader::new(data);
    let version = r.header(TEXTURE_MAGIC, "texture chunk header")?;
    if !(1..=TEXTURE_VERSION).contains(&version) {
        return Err(DecodeError::UnsupportedVersion { what: "texture chunk", found: version, supported: "1 to 3" });
    }
    let count = r.u16("texture chunk header")?;
    let width = r.u16("texture chunk header")?;
    let height = r.u16("texture chunk header")?;
    let format = r.u8("texture chunk header")?;
    let reserved = r.take(3, "texture chunk header")?;
    if count == 0 {
        return Err(DecodeError::Invalid { what: "texture chunk image count", offset: 6 });
    }
    check_limit("images in a texture chunk", count.into(), limits.max_chunk_frames)?;
    if width == 0 || height == 0 {
        return Err(DecodeError::Invalid { what: "texture size", offset: 8 });
    }
    check_limit("texture side", width.max(height).into(), limits.max_texture_side)?;
    let format = match format {
        1 => ImageFormat::Jpeg,
        2 if version >= 2 => ImageFormat::Av1,
        3 if version >= 3 => ImageFormat::H264,
        _ => return Err(DecodeError::Invalid { what: "texture image format", offset: 12 }),
    };
    if reserved != [0, 0, 0] {
        return Err(DecodeError::Invalid { what: "texture chunk reserved bytes", offset: 13 });
    }
    let mut lengths = Vec::with_capacity(usize::from(count));
    for _ in 0..count {
        lengths.push(r.u32("texture image length")? as usize);
    }
    let mut images = Vec::with_capacity(lengths.len());
    for len in lengths {
        let off = r.offset();
        let img = r.take(len, "texture image")?;
        match format {
            ImageFormat::Jpeg if !img.starts_with(&[0xFF, 0xD8, 0xFF]) => {
                return Err(DecodeError::Invalid { what: "JPEG start of image", offset: off });
            }
            ImageFormat::Av1 => {
                if !check_temporal_unit(img, off)? && images.is_empty() {
                    return Err(DecodeError::Invalid { what: "AV1 sequence header in the first temporal unit", offset: off });
                }
            }
            ImageFormat::H264 => {
                if !check_access_unit(img, off)? && images.is_empty() {
                    return Err(DecodeError::Invalid {
                        what: "H.264 parameter sets and IDR picture in the first access unit",
                        offset: off,
                    });
                }
            }
            ImageFormat::Jpeg => {}
        }
        images.push(img);
    }
    r.finish("texture chunk")?;
    Ok(TextureChunk { width, height, format, images })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fake_jpeg(n: u8) -> Vec<u8> {
        vec![0xFF, 0xD8, 0xFF, 0xE0, n, n, 0xFF, 0xD9]
    }

    #[test]
    fn round_trips_and_rejects_damage() {
        let imgs = vec![fake_jpeg(1), fake_jpeg(2), fake_jpeg(3)];
        let bytes = encode(64, 32, &imgs).unwrap();
        let c = decode(&bytes, &Limits::default()).unwrap();
        assert_eq!((c.width, c.height), (64, 32));
        assert_eq!(c.images, imgs.iter().map(Vec::as_slice).collect::<Vec<_>>());
        assert!(decode(&bytes[..bytes.len() - 1], &Limits::default()).is_err());
        let mut long = bytes.clone();
        long.push(0);
        assert!(matches!(decode(&long, &Limits::default()), Err(DecodeError::TrailingBytes { .. })));
        let mut bad = bytes.clone();
        bad[12] = 9;
        assert!(decode(&bad, &Limits::default()).is_err());
        // Version 1 holds only JPEG.
        let mut av1_in_v1 = bytes.clone();
        av1_in_v1[12] = 2;
        assert!(decode(&av1_in_v1, &Limits::default()).is_err());
    }

    /// A temporal unit of OBUs with size fields: temporal delimiter, then (first) a sequence
    /// header, then a frame OBU of `n` bytes.
    fn fake_unit(first: bool, n: u8) -> Vec<u8> {
        let mut u = vec![0x12, 0x00];
        if first {
            u.extend_from_slice(&[0x0A, 0x02, 0xAA, 0xBB]);
        }
        u.extend_from_slice(&[0x32, n]);
        u.extend(std::iter::repeat_n(n, usize::from(n)));
        u
    }

    #[test]
    fn av1_units_are_checked_for_structure() {
        let units = vec![fake_unit(true, 5), fake_unit(false, 3), fake_unit(false, 100)];
        let bytes = encode_av1(256, 256, &units).unwrap();
        assert_eq!(u16::from_le_bytes([bytes[4], bytes[5]]), 2);
        let c = decode(&bytes, &Limits::default()).unwrap();
        assert_eq!(c.format, ImageFormat::Av1);
        assert_eq!(c.images, units.iter().map(Vec::as_slice).collect::<Vec<_>>());
        // The first unit must carry the sequence header.
        assert!(encode_av1(256, 256, &units[1..]).is_err());
        // An OBU that runs past its unit.
        let mut long = units.clone();
        long[1][3] = 9;
        assert!(encode_av1(256, 256, &long).is_err());
        // The size field is required.
        let mut sizeless = units.clone();
        sizeless[2][2] = 0x30;
        assert!(encode_av1(256, 256, &sizeless).is_err());
        // A JPEG chunk is still version 1, byte for byte.
        let jpeg = encode(8, 8, &[fake_jpeg(1)]).unwrap();
        assert_eq!(u16::from_le_bytes([jpeg[4], jpeg[5]]), 1);
    }

    /// An access unit: (first) SPS, PPS and an IDR slice, else a non-IDR slice, `n` payload
    /// bytes each, with four-byte start codes first and three-byte ones after.
    fn fake_access_unit(first: bool, n: u8) -> Vec<u8> {
        let mut u = Vec::new();
        let nals: &[u8] = if first { &[0x67, 0x68, 0x65] } else { &[0x41] };
        for (i, &h) in nals.iter().enumerate() {
            u.extend_from_slice(if i == 0 { &[0, 0, 0, 1][..] } else { &[0, 0, 1][..] });
            u.push(h);
            u.extend(std::iter::repeat_n(n.max(1), usize::from(n)));
        }
        u
    }

    #[test]
    fn h264_units_are_checked_for_structure() {
        let units = vec![fake_access_unit(true, 6), fake_access_unit(false, 4), fake_access_unit(false, 50)];
        let bytes = encode_h264(64, 64, &units).unwrap();
        assert_eq!(u16::from_le_bytes([bytes[4], bytes[5]]), 3);
        let c = decode(&bytes, &Limits::default()).unwrap();
        assert_eq!(c.format, ImageFormat::H264);
        assert_eq!(c.images, units.iter().map(Vec::as_slice).collect::<Vec<_>>());
        // The first unit must carry the parameter sets and an IDR picture.
        assert!(encode_h264(64, 64, &units[1..]).is_err());
        // No start code; a forbidden bit; an empty NAL unit.
        let mut bare = units.clone();
        bare[1].remove(0);
        bare[1].remove(0);
        assert!(encode_h264(64, 64, &bare).is_err());
        let mut forbidden = units.clone();
        forbidden[2][4] = 0xC1;
        assert!(encode_h264(64, 64, &forbidden).is_err());
        assert!(encode_h264(64, 64, &[fake_access_unit(true, 6), vec![0, 0, 1]]).is_err());
        // Version 2 holds no H.264.
        let mut in_v2 = bytes.clone();
        in_v2[4] = 2;
        assert!(decode(&in_v2, &Limits::default()).is_err());
    }
}
