//! The bodies of manifest versions 1 to 3, kept for decoding: each converts into today's
//! [`super::Manifest`].

/// The version 3 body (texture levels without a codec: JPEG), kept for decoding.
pub(super) mod v3 {
    use serde::Deserialize;

    use super::super::{ChunkRef, FileRef, GeometryInfo, Graph, Motion, PackRef};

    #[derive(Debug, Deserialize)]
    pub struct Manifest {
        pub name: String,
        pub chunk_frames: u16,
        pub topology: FileRef,
        pub geometry: GeometryInfo,
        pub textures: TextureInfo,
        pub packs: Vec<PackRef>,
        pub motions: Vec<Motion>,
        pub graph: Graph,
    }

    #[derive(Debug, Deserialize)]
    pub struct TextureInfo {
        pub codec_version: u16,
        pub levels: Vec<TextureLevel>,
        pub per_frame: bool,
        pub shared: Vec<ChunkRef>,
    }

    #[derive(Debug, Deserialize)]
    pub struct TextureLevel {
        pub width: u16,
        pub height: u16,
        pub psnr_db: f32,
        pub bits_per_s: u32,
    }

    impl From<TextureInfo> for super::super::TextureInfo {
        fn from(t: TextureInfo) -> Self {
            super::super::TextureInfo {
                codec_version: t.codec_version,
                levels: t
                    .levels
                    .into_iter()
                    .map(|l| super::super::TextureLevel::jpeg(l.width, l.height, l.psnr_db, l.bits_per_s))
                    .collect(),
                per_frame: t.per_frame,
                shared: t.shared,
            }
        }
    }

    impl From<Manifest> for super::super::Manifest {
        fn from(m: Manifest) -> Self {
            super::super::Manifest {
                name: m.name,
                chunk_frames: m.chunk_frames,
                topology: m.topology,
                geometry: m.geometry,
                textures: m.textures.into(),
                packs: m.packs,
                motions: m.motions,
                graph: m.graph,
            }
        }
    }
}

/// The version 2 body (texture levels without quality or bitrate), kept for decoding.
pub(super) mod v2 {
    use serde::Deserialize;

    use super::super::{ChunkRef, FileRef, GeometryInfo, Graph, Motion, PackRef};

    #[derive(Debug, Deserialize)]
    pub struct Manifest {
        pub name: String,
        pub chunk_frames: u16,
        pub topology: FileRef,
        pub geometry: GeometryInfo,
        pub textures: TextureInfo,
        pub packs: Vec<PackRef>,
        pub motions: Vec<Motion>,
        pub graph: Graph,
    }

    #[derive(Debug, Deserialize)]
    pub struct TextureInfo {
        pub codec_version: u16,
        pub levels: Vec<TextureLevel>,
        pub per_frame: bool,
        pub shared: Vec<ChunkRef>,
    }

    #[derive(Debug, Deserialize)]
    pub struct TextureLevel {
        pub width: u16,
        pub height: u16,
    }

    impl From<TextureInfo> for super::super::TextureInfo {
        fn from(t: TextureInfo) -> Self {
            super::super::TextureInfo {
                codec_version: t.codec_version,
                levels: t.levels.into_iter().map(|l| super::super::TextureLevel::jpeg(l.width, l.height, 0.0, 0)).collect(),
                per_frame: t.per_frame,
                shared: t.shared,
            }
        }
    }

    impl From<Manifest> for super::super::Manifest {
        fn from(m: Manifest) -> Self {
            super::super::Manifest {
                name: m.name,
                chunk_frames: m.chunk_frames,
                topology: m.topology,
                geometry: m.geometry,
                textures: m.textures.into(),
                packs: m.packs,
                motions: m.motions,
                graph: m.graph,
            }
        }
    }
}

/// The version 1 body, kept for decoding old manifests.
pub(super) mod v1 {
    use serde::Deserialize;

    use super::super::{FileRef, GeometryInfo, Motion, PackRef};
    use super::v2::TextureInfo;

    #[derive(Debug, Deserialize)]
    pub struct Manifest {
        pub name: String,
        pub chunk_frames: u16,
        pub topology: FileRef,
        pub geometry: GeometryInfo,
        pub textures: TextureInfo,
        pub packs: Vec<PackRef>,
        pub motions: Vec<Motion>,
        pub graph: Graph,
    }

    #[derive(Debug, Deserialize)]
    pub struct Graph {
        pub default_motion: u16,
        pub edges: Vec<Edge>,
    }

    #[derive(Debug, Deserialize)]
    pub struct Edge {
        pub from: u16,
        pub to: u16,
    }

    impl From<Manifest> for super::super::Manifest {
        fn from(m: Manifest) -> Self {
            super::super::Manifest {
                name: m.name,
                chunk_frames: m.chunk_frames,
                topology: m.topology,
                geometry: m.geometry,
                textures: m.textures.into(),
                packs: m.packs,
                motions: m.motions,
                graph: super::super::Graph {
                    default_motion: m.graph.default_motion,
                    similarity: "none".into(),
                    edges: m
                        .graph
                        .edges
                        .into_iter()
                        .map(|e| super::super::Edge { from: e.from, to: e.to, transitions: Vec::new() })
                        .collect(),
                    parametric: Vec::new(),
                },
            }
        }
    }
}
