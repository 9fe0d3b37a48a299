//! A character as the player holds it: the manifest, the topology, and the geometry traversal
//! built once from the topology, so that every chunk after that decodes on its own.

use surfcast_protocol::geometry::{self, Quantizer, Traversal};
use surfcast_protocol::manifest::{ChunkRef, TextureCodec, TextureLevel};
use surfcast_protocol::{DecodeError, Limits, Manifest, Topology, bytes::crc32, texture};
use thiserror::Error;

use super::chunk::{ChunkError, DecodedGeometry, verify};

#[derive(Debug, Error)]
pub enum LoadError {
    #[error("manifest: {0}")]
    Manifest(DecodeError),
    #[error("topology: {0}")]
    Topology(DecodeError),
    #[error("topology: {0}")]
    TopologyMismatch(String),
    #[error("textures: {0}")]
    NoLadder(String),
    #[error("this player reads {what} version {supported}, the character uses {found}")]
    Unsupported { what: &'static str, found: u16, supported: u16 },
}

#[derive(Debug)]
pub struct Character {
    pub manifest: Manifest,
    pub topology: Topology,
    traversal: Traversal,
    limits: Limits,
}

/// Where one frame of a character lives: its motion's index, the geometry chunk holding it, and
/// its texture chunk at a level with the frame's index among that chunk's images.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FramePlace {
    pub motion: usize,
    pub chunk: usize,
    pub geometry: ChunkRef,
    pub texture: ChunkRef,
    pub image: usize,
}

/// A chunk's bytes in the packs that hold it (every pack of the manifest, in order).
pub fn chunk_bytes<'a>(packs: &'a [Vec<u8>], r: &ChunkRef) -> Result<&'a [u8], String> {
    let pack = packs.get(usize::from(r.pack)).ok_or_else(|| format!("no pack {}", r.pack))?;
    let a = usize::try_from(r.offset).map_err(|_| format!("offset {} too large", r.offset))?;
    let b = a.saturating_add(r.length as usize);
    pack.get(a..b).ok_or_else(|| format!("bytes {a}..{b} outside pack {}", r.pack))
}

/// The ladder a player that decodes `codecs` (in order of preference) plays of `levels`: the
/// first codec it has levels of (protocol/SPEC.md section 2).
pub fn ladder_for(levels: &[TextureLevel], codecs: &[TextureCodec]) -> Option<TextureCodec> {
    codecs.iter().copied().find(|&c| levels.iter().any(|l| l.codec == c))
}

impl Character {
    /// From the bytes of the manifest and of the topology file it names.
    pub fn load(manifest: &[u8], topology: &[u8], limits: Limits) -> Result<Self, LoadError> {
        let manifest = Manifest::decode(manifest, &limits).map_err(LoadError::Manifest)?;
        if !geometry::GEOMETRY_VERSIONS.contains(&manifest.geometry.codec_version) {
            return Err(LoadError::Unsupported {
                what: "geometry codec",
                found: manifest.geometry.codec_version,
                supported: geometry::GEOMETRY_VERSION,
            });
        }
        if manifest.textures.codec_version > texture::TEXTURE_VERSION {
            return Err(LoadError::Unsupported {
                what: "texture container",
                found: manifest.textures.codec_version,
                supported: texture::TEXTURE_VERSION,
            });
        }
        let t = &manifest.topology;
        if topology.len() != t.length as usize || crc32(topology) != t.crc32 {
            return Err(LoadError::TopologyMismatch(format!(
                "{} bytes with CRC-32 {:#010x}; the manifest says {} bytes, {:#010x}",
                topology.len(),
                crc32(topology),
                t.length,
                t.crc32
            )));
        }
        let topology = Topology::decode(topology, &limits).map_err(LoadError::Topology)?;
        let g = &manifest.geometry;
        if topology.positions != g.positions || topology.vertices() as u32 != g.vertices || topology.triangles.len() as u32 != g.triangles {
            return Err(LoadError::TopologyMismatch("counts differ from the manifest".into()));
        }
        if g.codec_version >= 3 && topology.rest_pose.is_none() {
            return Err(LoadError::TopologyMismatch("geometry chunks of version 3 need a rest pose, and the topology has none".into()));
        }
        let traversal = Traversal::with_rest_pose(&topology, g.grid_max, &limits).map_err(LoadError::Topology)?;
        Ok(Self { manifest, topology, traversal, limits })
    }

    /// Keeps the one texture ladder this platform plays: the first of `codecs` (in order of
    /// preference) that the character has levels of; every level index after this refers to
    /// that ladder (levels, motions' chunks, shared textures). Returns the codec kept, or None
    /// (nothing changed) when the character has none of them.
    pub fn keep_ladder(&mut self, codecs: &[TextureCodec]) -> Option<TextureCodec> {
        let t = &self.manifest.textures;
        let codec = ladder_for(&t.levels, codecs)?;
        let keep: Vec<bool> = t.levels.iter().map(|l| l.codec == codec).collect();
        fn filter<T>(v: &mut Vec<T>, keep: &[bool]) {
            let mut keep = keep.iter();
            v.retain(|_| keep.next().copied().unwrap_or(false));
        }
        let t = &mut self.manifest.textures;
        filter(&mut t.levels, &keep);
        if !t.shared.is_empty() {
            filter(&mut t.shared, &keep);
        }
        for m in &mut self.manifest.motions {
            filter(&mut m.textures, &keep);
        }
        Some(codec)
    }

    /// The codec of the texture levels (after [`Character::keep_ladder`], the one ladder).
    pub fn texture_codec(&self) -> TextureCodec {
        self.manifest.textures.levels.first().map_or(TextureCodec::Jpeg, |l| l.codec)
    }

    /// The box every decoded position lies in (metres): the quantisation grid's corners.
    pub fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        let g = &self.manifest.geometry;
        (g.origin, [0, 1, 2].map(|i| g.origin[i] + g.grid_max[i] as f32 * g.step))
    }

    /// The chunk of a motion that holds `frame`.
    pub fn chunk_of(&self, frame: u32) -> u32 {
        frame / u32::from(self.manifest.chunk_frames.max(1))
    }

    /// Where `frame` lies in its chunk.
    pub fn frame_in_chunk(&self, frame: u32) -> u32 {
        frame % u32::from(self.manifest.chunk_frames.max(1))
    }

    /// The first frame of chunk `chunk`.
    pub fn chunk_start(&self, chunk: u32) -> u32 {
        chunk.saturating_mul(u32::from(self.manifest.chunk_frames.max(1)))
    }

    /// Display frames per second (the first motion's rate; bake gives every motion the same).
    pub fn fps(&self) -> f64 {
        f64::from(self.manifest.motions.first().map_or(25.0, |m| m.fps)).max(1.0)
    }

    pub fn quantizer(&self) -> Quantizer {
        let g = &self.manifest.geometry;
        Quantizer { origin: g.origin, step: g.step, grid_max: g.grid_max }
    }

    /// Where frame `frame` of the motion named `motion` lives, for drawing that one frame (a
    /// still): the errors name the motion and frame.
    pub fn frame_place(&self, motion: &str, frame: u32, level: usize) -> Result<FramePlace, String> {
        let m = &self.manifest;
        let mi = m.motions.iter().position(|x| x.name == motion).ok_or_else(|| {
            format!("no motion {motion:?} (motions: {})", m.motions.iter().map(|x| x.name.as_str()).collect::<Vec<_>>().join(", "))
        })?;
        let mo = &m.motions[mi];
        if frame >= mo.frames {
            return Err(format!("{motion} has {} frames; frame {frame} does not exist", mo.frames));
        }
        if level >= m.textures.levels.len() {
            return Err(format!("no texture level {level}"));
        }
        let cf = u32::from(m.chunk_frames.max(1));
        let chunk = (frame / cf) as usize;
        let (texture, image) =
            if m.textures.per_frame { (mo.textures[level][chunk], (frame % cf) as usize) } else { (m.textures.shared[level], 0) };
        Ok(FramePlace { motion: mi, chunk, geometry: mo.geometry[chunk], texture, image })
    }

    /// Verifies and decodes geometry chunk `chunk` of motion `motion`.
    pub fn decode_geometry(&self, motion: usize, chunk: usize, bytes: &[u8]) -> Result<DecodedGeometry, ChunkError> {
        let m = &self.manifest.motions[motion];
        let r: &ChunkRef = &m.geometry[chunk];
        verify(r, bytes)?;
        let q = self.quantizer();
        let frames = geometry::decode(bytes, &self.traversal, q.grid_max, &self.limits).map_err(|source| ChunkError::Decode {
            pack: r.pack,
            offset: r.offset,
            source,
        })?;
        let range = m.chunk_frames(self.manifest.chunk_frames, chunk);
        if frames.frames != range.len() {
            return Err(ChunkError::Mismatch {
                pack: r.pack,
                offset: r.offset,
                what: format!("{} frames, expected {}", frames.frames, range.len()),
            });
        }
        let positions = (0..frames.frames)
            .map(|f| {
                let mut v = Vec::new();
                q.dequantize(frames.frame(f), &mut v);
                v
            })
            .collect();
        Ok(DecodedGeometry { first_frame: range.start, positions })
    }

    /// Verifies a texture chunk and returns its images, JPEGs or AV1 temporal units (decoded by
    /// the platform).
    pub fn texture_images<'a>(&self, r: &ChunkRef, level: usize, bytes: &'a [u8]) -> Result<Vec<&'a [u8]>, ChunkError> {
        verify(r, bytes)?;
        let c = texture::decode(bytes, &self.limits).map_err(|source| ChunkError::Decode { pack: r.pack, offset: r.offset, source })?;
        let l = self.manifest.textures.levels.get(level).ok_or_else(|| ChunkError::Mismatch {
            pack: r.pack,
            offset: r.offset,
            what: format!("no texture level {level}"),
        })?;
        if c.format != l.codec.image_format() {
            return Err(ChunkError::Mismatch {
                pack: r.pack,
                offset: r.offset,
                what: format!("{:?} images in a {} level", c.format, l.codec.name()),
            });
        }
        if (c.width, c.height) != (l.width, l.height) {
            return Err(ChunkError::Mismatch {
                pack: r.pack,
                offset: r.offset,
                what: format!("{}x{} images in a {}x{} level", c.width, c.height, l.width, l.height),
            });
        }
        Ok(c.images)
    }
}
