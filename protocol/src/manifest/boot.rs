//! The boot ranges (version 6): the chunks the default motion's first frame needs, named in the
//! manifest's stable prefix so that a page can fetch them beside its player's download. They
//! are a copy of what the chunk table says, computed from it when encoding and checked against
//! it when decoding, so the two never disagree.

use serde::{Deserialize, Serialize};

use super::{ChunkRef, FileRef, GeometryInfo, Graph, Manifest, Motion, PackRef, TextureInfo};

/// One whole chunk, by the name of its pack and its bytes there.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct BootRange {
    /// The pack's file name.
    pub path: String,
    pub offset: u64,
    pub length: u32,
    /// Empty for the geometry chunk; for a texture chunk, its level's codec string (a page
    /// fetches the one of the ladder it will play).
    pub codec_string: String,
}

impl Manifest {
    /// The default motion's first geometry chunk, then, for each codec's ladder in the order
    /// of `textures.levels`, the first texture chunk of its smallest level (a player's first
    /// plan asks for exactly these: frame 0 at the smallest level, before it has measured the
    /// link). Empty where the manifest does not hold them (it fails `validate` then).
    pub fn boot_ranges(&self) -> Vec<BootRange> {
        let Some(m) = self.motions.get(usize::from(self.graph.default_motion)) else { return Vec::new() };
        let range = |c: &ChunkRef, codec_string: &str| {
            self.packs.get(usize::from(c.pack)).map(|p| BootRange {
                path: p.path.clone(),
                offset: c.offset,
                length: c.length,
                codec_string: codec_string.into(),
            })
        };
        let mut out: Vec<BootRange> = m.geometry.first().and_then(|c| range(c, "")).into_iter().collect();
        let levels = &self.textures.levels;
        for (i, l) in levels.iter().enumerate() {
            let smallest = levels[i + 1..].iter().all(|n| n.codec != l.codec);
            if !smallest {
                continue;
            }
            let chunk = if self.textures.per_frame { m.textures.get(i).and_then(|t| t.first()) } else { self.textures.shared.get(i) };
            out.extend(chunk.and_then(|c| range(c, &l.codec_string)));
        }
        out
    }
}

/// The version 6 body as written: the boot ranges after the topology, inside the stable prefix.
#[derive(Serialize)]
pub(super) struct BodyOut<'a> {
    name: &'a str,
    chunk_frames: u16,
    topology: &'a FileRef,
    boot: Vec<BootRange>,
    geometry: &'a GeometryInfo,
    textures: &'a TextureInfo,
    packs: &'a [PackRef],
    motions: &'a [Motion],
    graph: &'a Graph,
}

impl<'a> From<&'a Manifest> for BodyOut<'a> {
    fn from(m: &'a Manifest) -> Self {
        BodyOut {
            name: &m.name,
            chunk_frames: m.chunk_frames,
            topology: &m.topology,
            boot: m.boot_ranges(),
            geometry: &m.geometry,
            textures: &m.textures,
            packs: &m.packs,
            motions: &m.motions,
            graph: &m.graph,
        }
    }
}

/// The version 6 body as read: the manifest, and the boot ranges it names (to be checked).
#[derive(Deserialize)]
pub(super) struct Body {
    name: String,
    chunk_frames: u16,
    topology: FileRef,
    boot: Vec<BootRange>,
    geometry: GeometryInfo,
    textures: TextureInfo,
    packs: Vec<PackRef>,
    motions: Vec<Motion>,
    graph: Graph,
}

impl Body {
    pub(super) fn split(self) -> (Manifest, Vec<BootRange>) {
        let m = Manifest {
            name: self.name,
            chunk_frames: self.chunk_frames,
            topology: self.topology,
            geometry: self.geometry,
            textures: self.textures,
            packs: self.packs,
            motions: self.motions,
            graph: self.graph,
        };
        (m, self.boot)
    }
}
