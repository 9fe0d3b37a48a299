//! `surfcast render`: one frame of a baked character drawn offscreen exactly as the player
//! draws it (the same renderer, blend, floor and shadow), for screenshot tests without a
//! browser and for stills.

use std::path::Path;

use surfcast_client::engine::Placement;
use surfcast_client::render::{Camera, Renderer, frame_vertices, offscreen};
use surfcast_client::stream::{Character, chunk_bytes};
use surfcast_protocol::manifest::TextureCodec;
use surfcast_protocol::{Limits, manifest::ChunkRef};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum StillError {
    #[error("{path}: {reason}")]
    Read { path: String, reason: String },
    #[error("{0}")]
    Character(String),
    #[error("{0}")]
    Gpu(String),
}

/// One frame to draw: motion, frame and (for the second of a blend) its weight.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRef {
    pub motion: String,
    pub frame: u32,
}

#[derive(Debug, Clone)]
pub struct StillOptions {
    pub frame: FrameRef,
    /// A second frame blended in with this weight.
    pub blend: Option<(FrameRef, f32)>,
    pub width: u32,
    pub height: u32,
    pub level: usize,
    /// Camera yaw about the character, radians.
    pub yaw: f32,
}

/// The drawn frame: RGBA8 sRGB pixels, and the adapter that drew it.
#[derive(Debug)]
pub struct Still {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<u8>,
    pub adapter: String,
}

fn read(path: &Path) -> Result<Vec<u8>, StillError> {
    std::fs::read(path).map_err(|e| StillError::Read { path: path.display().to_string(), reason: e.to_string() })
}

/// Positions and texture (RGBA8) of one frame.
fn load_frame(c: &Character, packs: &[Vec<u8>], f: &FrameRef, level: usize) -> Result<(Vec<[f32; 3]>, (u32, u32, Vec<u8>)), StillError> {
    let m = &c.manifest;
    let what = format!("{} frame {}", f.motion, f.frame);
    let level = level.min(m.textures.levels.len().saturating_sub(1));
    let place = c.frame_place(&f.motion, f.frame, level).map_err(StillError::Character)?;
    let bytes = |r: &ChunkRef| chunk_bytes(packs, r).map_err(|e| StillError::Character(format!("{what}: {e}")));
    let geo =
        c.decode_geometry(place.motion, place.chunk, bytes(&place.geometry)?).map_err(|e| StillError::Character(format!("{what}: {e}")))?;
    let positions = geo.points(f.frame).ok_or_else(|| StillError::Character(format!("{what}: not in its chunk")))?;
    let images =
        c.texture_images(&place.texture, level, bytes(&place.texture)?).map_err(|e| StillError::Character(format!("{what}: {e}")))?;
    let index = place.image.min(images.len().saturating_sub(1));
    let img = match m.textures.levels[level].codec {
        TextureCodec::Jpeg => {
            let jpeg = images.get(index).ok_or_else(|| StillError::Character(format!("{what}: no texture image")))?;
            image::load_from_memory(jpeg).map_err(|e| StillError::Character(format!("{what}: texture: {e}")))?.to_rgba8()
        }
        codec @ (TextureCodec::Av1 | TextureCodec::H264) => {
            // A video chunk decodes from its key frame up to the frame drawn.
            let decode = if codec == TextureCodec::Av1 { surfcast_video::decode_chunk } else { surfcast_video::h264::decode_chunk };
            let mut frames = decode(&images, Some(index + 1)).map_err(|e| StillError::Character(format!("{what}: texture: {e}")))?;
            let (w, h, rgb) = frames.pop().ok_or_else(|| StillError::Character(format!("{what}: no texture image")))?;
            let rgb = image::RgbImage::from_raw(w, h, rgb).ok_or_else(|| StillError::Character(format!("{what}: texture size")))?;
            image::DynamicImage::ImageRgb8(rgb).to_rgba8()
        }
    };
    let (w, h) = img.dimensions();
    Ok((positions, (w, h, img.into_raw())))
}

/// Draws a frame of the baked character in `dir`.
pub fn render(dir: &Path, o: &StillOptions) -> Result<Still, StillError> {
    let limits = Limits::default();
    let manifest = read(&dir.join("manifest.bin"))?;
    let m = surfcast_protocol::Manifest::decode(&manifest, &limits)
        .map_err(|e| StillError::Character(format!("{}: {e}", dir.join("manifest.bin").display())))?;
    let topology = read(&dir.join(&m.topology.path))?;
    let c = Character::load(&manifest, &topology, limits).map_err(|e| StillError::Character(format!("{}: {e}", dir.display())))?;
    let packs = c.manifest.packs.iter().map(|p| read(&dir.join(&p.path))).collect::<Result<Vec<_>, _>>()?;
    let (pa, ta) = load_frame(&c, &packs, &o.frame, o.level)?;
    let b = o.blend.as_ref().map(|(f, w)| load_frame(&c, &packs, f, o.level).map(|x| (x, *w))).transpose()?;
    let bounds = c.bounds();
    let (device, queue, adapter) = offscreen::device().map_err(StillError::Gpu)?;
    let mut r = Renderer::new(&device, &queue, offscreen::FORMAT, &c.topology, bounds);
    let va = frame_vertices(&c.topology, &pa, Placement::default());
    r.set_texture_rgba(0, ta.0, ta.1, &ta.2);
    match &b {
        Some(((pb, tb), w)) => {
            let vb = frame_vertices(&c.topology, pb, Placement::default());
            r.set_texture_rgba(1, tb.0, tb.1, &tb.2);
            r.set_frames(&va, Some((&vb, *w)));
        }
        None => {
            r.set_texture_rgba(1, ta.0, ta.1, &ta.2);
            r.set_frames(&va, None);
        }
    }
    let mut camera = Camera::framing(bounds.0, bounds.1);
    camera.orbit(o.yaw, 0.0);
    let rgba = offscreen::render_rgba(&mut r, &camera, o.width, o.height).map_err(StillError::Gpu)?;
    Ok(Still { width: o.width, height: o.height, rgba, adapter })
}
