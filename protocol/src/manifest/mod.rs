//! The manifest: everything a player needs to plan before it fetches anything else. A fixed
//! binary header (magic, version, body length), a postcard body, and a CRC-32 over both.

mod boot;
mod old;

pub use boot::BootRange;
use old::{v1, v2, v3};

use serde::{Deserialize, Serialize};

use crate::bytes::{Reader, check_limit, crc32, put_u16, put_u32};
use crate::error::{DecodeError, EncodeError};
use crate::limits::Limits;
use crate::texture::ImageFormat;

pub const MANIFEST_MAGIC: [u8; 4] = *b"SCMF";
/// The version this build writes. It reads every version from 1 up to this one.
pub const MANIFEST_VERSION: u16 = 6;
/// The manifest's fixed file name inside a baked character folder. Every other file it names
/// carries a content hash in its name.
pub const MANIFEST_FILE: &str = "manifest.bin";

/// A decoded manifest. Its serde form is the body of versions 4 and 5; version 6 writes the
/// boot ranges into it (`boot`), computed from the chunk table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub name: String,
    /// Frames per chunk: chunk `i` of a motion holds frames `i * chunk_frames ..`.
    pub chunk_frames: u16,
    pub topology: FileRef,
    pub geometry: GeometryInfo,
    pub textures: TextureInfo,
    pub packs: Vec<PackRef>,
    pub motions: Vec<Motion>,
    pub graph: Graph,
}

/// A file of the character, by relative name, with its size and CRC-32.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileRef {
    pub path: String,
    pub length: u32,
    pub crc32: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeometryInfo {
    /// Version of the geometry chunk codec (see `geometry`).
    pub codec_version: u16,
    pub positions: u32,
    pub vertices: u32,
    pub triangles: u32,
    /// position = origin + coordinate * step, in metres, y up.
    pub origin: [f32; 3],
    pub step: f32,
    pub grid_max: [u32; 3],
    /// The bound bake was asked to keep, in millimetres.
    pub max_error_mm: f32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TextureInfo {
    /// Version of the texture chunk container (see `texture`).
    pub codec_version: u16,
    /// Levels of detail, largest first.
    pub levels: Vec<TextureLevel>,
    /// True: each motion has texture chunks per level, aligned with its geometry chunks.
    /// False: one texture for every frame, in `shared` (one single-image chunk per level).
    pub per_frame: bool,
    pub shared: Vec<ChunkRef>,
}

/// A texture level of detail, with what a player needs to choose between levels as adaptive
/// video players choose between renditions (quality and bitrate since version 3, older
/// manifests decode with both 0; the codec since version 4, older ones decode as JPEG; H.264
/// since version 5). Levels of one size in several codecs are variants of one rung: a player
/// keeps the ladder of the first codec it decodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TextureLevel {
    pub width: u16,
    pub height: u16,
    /// Quality as displayed: PSNR (dB, RGB) of the level's decoded images, scaled up to the
    /// capture's texture size as a GPU samples them, against the capture's textures. 0: not
    /// measured.
    pub psnr_db: f32,
    /// Mean bits per second of this level's texture chunks at the character's frame rate.
    /// 0: not given.
    pub bits_per_s: u32,
    /// How the level's images are coded.
    pub codec: TextureCodec,
    /// The codec string a browser checks support with (`VideoDecoder.isConfigSupported`), e.g.
    /// `av01.0.05M.08`, `avc1.42C032`; `image/jpeg` for JPEG levels.
    pub codec_string: String,
}

/// How a texture level's images are coded (the texture chunk's image format).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum TextureCodec {
    /// Each frame a complete JPEG.
    Jpeg,
    /// The chunk's frames one closed AV1 group of pictures (texture chunk version 2).
    Av1,
    /// The chunk's frames one closed H.264 group of pictures (texture chunk version 3; manifest
    /// version 5).
    H264,
}

impl TextureCodec {
    pub const ALL: [TextureCodec; 3] = [TextureCodec::Jpeg, TextureCodec::Av1, TextureCodec::H264];

    pub fn name(self) -> &'static str {
        match self {
            TextureCodec::Jpeg => "jpeg",
            TextureCodec::Av1 => "av1",
            TextureCodec::H264 => "h264",
        }
    }

    /// Whether the browser decodes it as video (WebCodecs), not as images.
    pub fn is_video(self) -> bool {
        matches!(self, TextureCodec::Av1 | TextureCodec::H264)
    }

    /// The image format of this codec's texture chunks (whose `version()` is the first chunk
    /// version that holds it).
    pub fn image_format(self) -> ImageFormat {
        match self {
            TextureCodec::Jpeg => ImageFormat::Jpeg,
            TextureCodec::Av1 => ImageFormat::Av1,
            TextureCodec::H264 => ImageFormat::H264,
        }
    }

    /// The codec [`TextureCodec::name`] names.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }
}

/// A pack file: chunks concatenated motion by motion, fetched with range requests.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PackRef {
    pub path: String,
    pub length: u64,
}

/// Where one chunk lies: bytes `offset .. offset + length` of pack `pack`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChunkRef {
    pub pack: u16,
    pub offset: u64,
    pub length: u32,
    pub crc32: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Motion {
    pub name: String,
    pub fps: f32,
    pub frames: u32,
    pub looping: bool,
    pub geometry: Vec<ChunkRef>,
    /// `textures[level][chunk]`; empty when textures are shared.
    pub textures: Vec<Vec<ChunkRef>>,
}

/// The motion graph: which motion may follow which, where and how (version 2; a version 1
/// manifest decodes with edges that have no transitions and no parametric nodes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Graph {
    pub default_motion: u16,
    /// How bake compared frames: "vertex", "histogram", or "none" (no transitions computed).
    pub similarity: String,
    pub edges: Vec<Edge>,
    pub parametric: Vec<Parametric>,
}

/// An allowed edge. `from == to` is a loop motion's loop closure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Edge {
    pub from: u16,
    pub to: u16,
    /// Best first (lowest cost), at source frames far enough apart that a player can take the
    /// soonest one.
    pub transitions: Vec<Transition>,
}

/// Frames `from_frame - half_window ..= from_frame + half_window` of the source are blended into
/// `to_frame - half_window ..= to_frame + half_window` of the target, the target's weight rising
/// linearly; then the target plays on from `to_frame + half_window + 1`. `half_window == 0` is a
/// cut: after source frame `from_frame` comes target frame `to_frame`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transition {
    pub from_frame: u32,
    pub to_frame: u32,
    pub half_window: u16,
    /// The blend-weighted dissimilarity of the two windows (eq. 2 of the paper), in the units of
    /// the similarity method (metres for `vertex`).
    pub cost: f32,
    /// Rigid alignment that brings the target into the source's place: a target position
    /// (x, y, z) is drawn at (x cos(yaw) - z sin(yaw) + offset[0], y, x sin(yaw) + z cos(yaw) + offset[1]).
    pub yaw: f32,
    pub offset: [f32; 2],
}

/// Motions blended by a parameter (walk 1.4 m/s <-> jog 3.0 m/s for speed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Parametric {
    pub name: String,
    pub parameter: String,
    /// Member motions, by increasing value.
    pub motions: Vec<u16>,
    pub values: Vec<f32>,
    /// For each member, the phase (0..1, non-decreasing, wrapping once for loops) of each of its
    /// frames: frames of equal phase are blended together.
    pub phase: Vec<Vec<f32>>,
}

impl TextureLevel {
    /// A JPEG level.
    pub fn jpeg(width: u16, height: u16, psnr_db: f32, bits_per_s: u32) -> Self {
        Self { width, height, psnr_db, bits_per_s, codec: TextureCodec::Jpeg, codec_string: JPEG_CODEC_STRING.into() }
    }
}

/// The codec string of JPEG levels (a media type).
pub const JPEG_CODEC_STRING: &str = "image/jpeg";

impl Motion {
    /// Frame range of chunk `i`.
    pub fn chunk_frames(&self, chunk_frames: u16, i: usize) -> std::ops::Range<u32> {
        let cf = u32::from(chunk_frames);
        let start = (i as u32).saturating_mul(cf).min(self.frames);
        start..(start.saturating_add(cf)).min(self.frames)
    }

    pub fn chunk_count(&self, chunk_frames: u16) -> usize {
        self.frames.div_ceil(u32::from(chunk_frames.max(1))) as usize
    }
}

/// A name safe as a URL path segment and a file name on every system.
pub fn is_safe_file_name(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 128
        && !s.starts_with('.')
        && s.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'.' || b == b'-' || b == b'_')
}

impl Manifest {
    pub fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        self.validate(&Limits::default()).map_err(|e| EncodeError::Invalid(e.to_string()))?;
        let body = postcard::to_allocvec(&boot::BodyOut::from(self)).map_err(|e| EncodeError::Invalid(e.to_string()))?;
        let mut out = Vec::with_capacity(body.len() + 16);
        out.extend_from_slice(&MANIFEST_MAGIC);
        put_u16(&mut out, MANIFEST_VERSION);
        put_u16(&mut out, 0);
        put_u32(&mut out, body.len() as u32);
        out.extend_from_slice(&body);
        let crc = crc32(&out);
        put_u32(&mut out, crc);
        Ok(out)
    }

    pub fn decode(data: &[u8], limits: &Limits) -> Result<Self, DecodeError> {
        check_limit("manifest bytes", data.len() as u64, limits.max_manifest_bytes)?;
        let mut r = Reader::new(data);
        let version = r.header(MANIFEST_MAGIC, "manifest header")?;
        if !(1..=MANIFEST_VERSION).contains(&version) {
            return Err(DecodeError::UnsupportedVersion { what: "manifest", found: version, supported: "1 to 6" });
        }
        let flags = r.u16("manifest header")?;
        if flags != 0 {
            return Err(DecodeError::Invalid { what: "manifest flags", offset: 6 });
        }
        let len = r.u32("manifest header")? as usize;
        let body = r.take(len, "manifest body")?;
        let crc_at = r.offset();
        let expected = r.u32("manifest checksum")?;
        r.finish("manifest")?;
        let computed = crc32(&data[..crc_at]);
        if expected != computed {
            return Err(DecodeError::Checksum { what: "manifest", expected, computed });
        }
        let ((manifest, boot), rest): ((Manifest, Option<Vec<BootRange>>), &[u8]) = match version {
            1 => postcard::take_from_bytes::<v1::Manifest>(body).map(|(m, rest)| ((m.into(), None), rest)),
            2 => postcard::take_from_bytes::<v2::Manifest>(body).map(|(m, rest)| ((m.into(), None), rest)),
            3 => postcard::take_from_bytes::<v3::Manifest>(body).map(|(m, rest)| ((m.into(), None), rest)),
            4 | 5 => postcard::take_from_bytes::<Manifest>(body).map(|(m, rest)| ((m, None), rest)),
            _ => postcard::take_from_bytes::<boot::Body>(body).map(|(b, rest)| {
                let (m, boot) = b.split();
                ((m, Some(boot)), rest)
            }),
        }
        .map_err(|e| DecodeError::Body(e.to_string()))?;
        if !rest.is_empty() {
            return Err(DecodeError::TrailingBytes { offset: crc_at - rest.len(), count: rest.len(), what: "manifest body" });
        }
        if version < 5 && manifest.textures.levels.iter().any(|l| l.codec == TextureCodec::H264) {
            return Err(DecodeError::Invalid { what: "H.264 texture level in a manifest before version 5", offset: 12 });
        }
        manifest.validate(limits)?;
        if boot.is_some_and(|b| b != manifest.boot_ranges()) {
            return Err(DecodeError::Invalid { what: "boot ranges that disagree with the chunk table", offset: 12 });
        }
        Ok(manifest)
    }

    /// Checks every cross-reference, so that a player can index with what the manifest says.
    pub fn validate(&self, limits: &Limits) -> Result<(), DecodeError> {
        let bad = |what: &'static str| DecodeError::Invalid { what, offset: 0 };
        check_limit("motion count", self.motions.len() as u64, limits.max_motions)?;
        check_limit("chunk frames", self.chunk_frames.into(), limits.max_chunk_frames)?;
        check_limit("position count", self.geometry.positions.into(), limits.max_positions)?;
        check_limit("vertex count", self.geometry.vertices.into(), limits.max_vertices)?;
        check_limit("triangle count", self.geometry.triangles.into(), limits.max_triangles)?;
        if self.motions.is_empty() {
            return Err(bad("manifest without motions"));
        }
        if self.chunk_frames == 0 {
            return Err(bad("chunk frame count"));
        }
        if !is_safe_file_name(&self.topology.path) {
            return Err(bad("topology file name"));
        }
        let g = &self.geometry;
        if !(g.step > 0.0 && g.step.is_finite()) || g.origin.iter().any(|c| !c.is_finite()) {
            return Err(bad("quantisation"));
        }
        for c in g.grid_max {
            check_limit("quantisation grid", c.into(), limits.max_grid)?;
        }
        self.validate_levels(limits)?;
        self.validate_chunks(limits)?;
        self.validate_graph()
    }

    /// The texture levels: sizes, PSNR, codec strings, and the order of each codec's ladder.
    fn validate_levels(&self, limits: &Limits) -> Result<(), DecodeError> {
        let bad = |what: &'static str| DecodeError::Invalid { what, offset: 0 };
        let t = &self.textures;
        if t.levels.is_empty() {
            return Err(bad("texture levels"));
        }
        for l in &t.levels {
            if l.width == 0 || l.height == 0 {
                return Err(bad("texture level size"));
            }
            if !(l.psnr_db.is_finite() && (0.0..=99.0).contains(&l.psnr_db)) {
                return Err(bad("texture level PSNR"));
            }
            check_limit("texture side", l.width.max(l.height).into(), limits.max_texture_side)?;
            let string_ok = match l.codec {
                TextureCodec::Jpeg => l.codec_string == JPEG_CODEC_STRING,
                TextureCodec::Av1 => {
                    l.codec_string.len() <= 64
                        && l.codec_string.starts_with("av01.")
                        && l.codec_string.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'.')
                }
                TextureCodec::H264 => {
                    l.codec_string.len() == 11
                        && l.codec_string.starts_with("avc1.")
                        && l.codec_string.bytes().skip(5).all(|b| b.is_ascii_hexdigit())
                }
            };
            if !string_ok {
                return Err(bad("texture level codec string"));
            }
            // A video level needs per-frame textures and the chunk version that holds its codec.
            if l.codec.is_video() && (!t.per_frame || t.codec_version < l.codec.image_format().version()) {
                return Err(bad("video texture level (needs per-frame textures and its codec's texture chunk version)"));
            }
        }
        if t.levels.windows(2).any(|w| w[0].codec == w[1].codec && w[0].width.max(w[0].height) <= w[1].width.max(w[1].height)) {
            return Err(bad("texture levels of one codec must be largest first"));
        }
        Ok(())
    }

    /// The packs, the shared textures and every motion's chunks: each one inside its pack.
    fn validate_chunks(&self, limits: &Limits) -> Result<(), DecodeError> {
        let bad = |what: &'static str| DecodeError::Invalid { what, offset: 0 };
        let t = &self.textures;
        let chunk_ok = |c: &ChunkRef| -> Result<(), DecodeError> {
            let pack = self.packs.get(usize::from(c.pack)).ok_or(bad("chunk pack index"))?;
            if c.offset.checked_add(c.length.into()).is_none_or(|end| end > pack.length) {
                return Err(bad("chunk range past the end of its pack"));
            }
            check_limit("chunk bytes", c.length.into(), limits.max_chunk_bytes)
        };
        for p in &self.packs {
            if !is_safe_file_name(&p.path) {
                return Err(bad("pack file name"));
            }
        }
        if t.per_frame != t.shared.is_empty() || (!t.per_frame && t.shared.len() != t.levels.len()) {
            return Err(bad("shared textures"));
        }
        t.shared.iter().try_for_each(chunk_ok)?;
        let mut names = std::collections::HashSet::new();
        for m in &self.motions {
            if m.name.is_empty() || !names.insert(m.name.as_str()) {
                return Err(bad("motion name"));
            }
            if m.frames == 0 || !(m.fps > 0.0 && m.fps.is_finite()) {
                return Err(bad("motion frames or fps"));
            }
            check_limit("frames in a motion", m.frames.into(), limits.max_frames_per_motion)?;
            let chunks = m.chunk_count(self.chunk_frames);
            if m.geometry.len() != chunks {
                return Err(bad("geometry chunk count"));
            }
            m.geometry.iter().try_for_each(chunk_ok)?;
            let expected_levels = if t.per_frame { t.levels.len() } else { 0 };
            if m.textures.len() != expected_levels || m.textures.iter().any(|l| l.len() != chunks) {
                return Err(bad("texture chunk count"));
            }
            m.textures.iter().flatten().try_for_each(chunk_ok)?;
        }
        Ok(())
    }

    /// The graph: its motion indices, transition windows inside their motions, parametric nodes.
    fn validate_graph(&self) -> Result<(), DecodeError> {
        let bad = |what: &'static str| DecodeError::Invalid { what, offset: 0 };
        let n = self.motions.len();
        if usize::from(self.graph.default_motion) >= n {
            return Err(bad("default motion"));
        }
        let mut seen_edges = std::collections::HashSet::new();
        for e in &self.graph.edges {
            let (Some(from), Some(to)) = (self.motions.get(usize::from(e.from)), self.motions.get(usize::from(e.to))) else {
                return Err(bad("graph edge motion index"));
            };
            if !seen_edges.insert((e.from, e.to)) {
                return Err(bad("graph edge listed twice"));
            }
            for t in &e.transitions {
                let l = u32::from(t.half_window);
                let fits = |frame: u32, frames: u32| frame.checked_sub(l).is_some() && frame.saturating_add(l) < frames;
                if !fits(t.from_frame, from.frames) || !fits(t.to_frame, to.frames) {
                    return Err(bad("transition window outside its motions"));
                }
                if !(t.cost.is_finite() && t.yaw.is_finite() && t.offset.iter().all(|c| c.is_finite())) {
                    return Err(bad("transition values"));
                }
            }
        }
        for p in &self.graph.parametric {
            if p.motions.len() < 2 || p.values.len() != p.motions.len() || p.phase.len() != p.motions.len() {
                return Err(bad("parametric node members"));
            }
            if p.values.windows(2).any(|w| w[0].partial_cmp(&w[1]) != Some(std::cmp::Ordering::Less))
                || p.values.iter().any(|v| !v.is_finite())
            {
                return Err(bad("parametric values (finite, increasing)"));
            }
            for (&m, phase) in p.motions.iter().zip(&p.phase) {
                let motion = self.motions.get(usize::from(m)).ok_or(bad("parametric motion index"))?;
                if phase.len() != motion.frames as usize || phase.iter().any(|x| !x.is_finite()) {
                    return Err(bad("parametric phase per frame"));
                }
            }
        }
        Ok(())
    }

    /// The bounds of every position the grid can hold, in metres.
    pub fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        let g = &self.geometry;
        let max = [0, 1, 2].map(|a| g.origin[a] + g.grid_max[a] as f32 * g.step);
        (g.origin, max)
    }

    pub fn total_frames(&self) -> u64 {
        self.motions.iter().map(|m| u64::from(m.frames)).sum()
    }
}
