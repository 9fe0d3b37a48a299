//! Texture chunks: the images of a run of frames at one level of detail, each a complete JPEG
//! that a browser decodes natively. The container only frames them; it never decodes pixels.

use crate::bytes::{Reader, check_limit, put_u16, put_u32};
use crate::error::{DecodeError, EncodeError};
use crate::limits::Limits;

pub const TEXTURE_MAGIC: [u8; 4] = *b"SCTX";
pub const TEXTURE_VERSION: u16 = 1;
const HEADER_BYTES: usize = 16;

/// Image codecs a texture chunk may hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    Jpeg = 1,
}

/// A decoded texture chunk: borrowed slices of its images.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TextureChunk<'a> {
    pub width: u16,
    pub height: u16,
    pub format: ImageFormat,
    pub images: Vec<&'a [u8]>,
}

pub fn encode(width: u16, height: u16, images: &[Vec<u8>]) -> Result<Vec<u8>, EncodeError> {
    if images.is_empty() || images.len() > usize::from(u16::MAX) {
        return Err(EncodeError::TooLarge { what: "images in a texture chunk", value: images.len() as u64, limit: u64::from(u16::MAX) });
    }
    let total: usize = images.iter().map(Vec::len).sum();
    let mut out = Vec::with_capacity(HEADER_BYTES + 4 * images.len() + total);
    out.extend_from_slice(&TEXTURE_MAGIC);
    put_u16(&mut out, TEXTURE_VERSION);
    put_u16(&mut out, images.len() as u16);
    put_u16(&mut out, width);
    put_u16(&mut out, height);
    out.extend_from_slice(&[ImageFormat::Jpeg as u8, 0, 0, 0]);
    for img in images {
        if !img.starts_with(&[0xFF, 0xD8, 0xFF]) {
            return Err(EncodeError::Invalid("texture image is not a JPEG".into()));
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
    if version != TEXTURE_VERSION {
        return Err(DecodeError::UnsupportedVersion { what: "texture chunk", found: version, supported: "1" });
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
        if !img.starts_with(&[0xFF, 0xD8, 0xFF]) {
            return Err(DecodeError::Invalid { what: "JPEG start of image", offset: off });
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
    }
}
