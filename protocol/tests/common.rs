//! Deterministic sample structures of every format version, shared by the golden-vector and
//! the damage tests.

#![allow(dead_code)]

use surfcast_protocol::geometry::{Frames, Quantizer, Traversal};
use surfcast_protocol::manifest::*;
use surfcast_protocol::{Limits, Topology, geometry, texture};

/// Two quads side by side, with a UV seam: 6 positions, 7 vertices, 4 triangles.
pub fn topology() -> Topology {
    Topology {
        positions: 6,
        position_of: vec![0, 1, 2, 3, 4, 5, 2],
        uvs: vec![[0, 0], [32767, 0], [32767, 65535], [0, 65535], [65535, 0], [65535, 65535], [40000, 65535]],
        triangles: vec![[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 6]],
        rest_pose: None,
    }
}

pub const GRID: [u32; 3] = [1000, 2000, 500];

/// Three frames of the topology moving smoothly.
pub fn frames() -> Frames {
    let base = [[0, 0, 10], [400, 0, 20], [400, 900, 30], [0, 900, 40], [800, 0, 50], [800, 900, 60]];
    let mut data = Vec::new();
    for f in 0..3i32 {
        for (p, b) in base.iter().enumerate() {
            data.extend_from_slice(&[b[0] + 7 * f, b[1] + 11 * f * f, b[2] + 3 * f + p as i32]);
        }
    }
    Frames { frames: 3, positions: 6, data }
}

/// The version 1 chunk of `frames()`.
pub fn geometry_chunk_v1() -> Vec<u8> {
    geometry::v1::encode(&frames(), &Traversal::new(&topology()), GRID).expect("encodes")
}

/// The quantiser of the golden manifest's geometry.
pub fn quantizer() -> Quantizer {
    let g = manifest().geometry;
    Quantizer { origin: g.origin, step: g.step, grid_max: g.grid_max }
}

/// `frames()` as captured positions in metres: each off its grid point by up to a third of a
/// step, so that the encoder has choices to make.
pub fn positions() -> Vec<[f32; 3]> {
    let q = quantizer();
    let f = frames();
    f.data
        .chunks(3)
        .enumerate()
        .map(|(i, c)| [0, 1, 2].map(|a| q.origin[a] + (c[a] as f32 + ((i * 3 + a) % 5) as f32 / 6.0 - 0.33) * q.step))
        .collect()
}

/// The version 2 chunk of `positions()` within 0.5 mm, and the frames it decodes to.
pub fn geometry_chunk_and_frames() -> (Vec<u8>, Frames) {
    geometry::encode(&positions(), frames().frames, &Traversal::new(&topology()), &quantizer(), 0.0005).expect("encodes")
}

/// The version 2 chunk of `positions()`.
pub fn geometry_chunk() -> Vec<u8> {
    geometry_chunk_and_frames().0
}

/// The rest pose: `positions()`'s first frame, each moved a little, within 0.5 mm.
pub fn rest_pose() -> Vec<u8> {
    let q = quantizer();
    let pose: Vec<[f32; 3]> = positions()[..6].iter().enumerate().map(|(i, p)| p.map(|c| c + 0.002 * i as f32)).collect();
    geometry::encode_rest_pose(&pose, &mut Traversal::new(&topology()), &q, 0.0005).expect("encodes")
}

/// `topology()` with `rest_pose()`: version 2.
pub fn topology_v2() -> Topology {
    Topology { rest_pose: Some(rest_pose()), ..topology() }
}

/// The traversal a player decodes version 3 chunks of `topology_v2()` with.
pub fn traversal_v2() -> Traversal {
    Traversal::with_rest_pose(&topology_v2(), GRID, &Limits::default()).expect("the rest pose decodes")
}

/// The version 3 chunk of `positions()` within 0.5 mm, predicted from `rest_pose()`, and the
/// frames it decodes to.
pub fn geometry_chunk_v3_and_frames() -> (Vec<u8>, Frames) {
    geometry::encode(&positions(), frames().frames, &traversal_v2(), &quantizer(), 0.0005).expect("encodes")
}

/// Two minimal JPEG-framed images (the container does not decode pixels).
pub fn texture_chunk() -> Vec<u8> {
    let a = vec![0xFF, 0xD8, 0xFF, 0xE0, 0x00, 0x10, 0xFF, 0xD9];
    let b = vec![0xFF, 0xD8, 0xFF, 0xDB, 0x01, 0x02, 0x03, 0xFF, 0xD9];
    texture::encode(32, 16, &[a, b]).expect("encodes")
}

/// The AV1 texture chunk of the version 2 golden vector: three temporal units of OBUs with
/// size fields (temporal delimiter, a sequence header in the first, a frame OBU).
pub fn texture_chunk_av1() -> Vec<u8> {
    let unit = |first: bool, n: u8| {
        let mut u = vec![0x12, 0x00];
        if first {
            u.extend_from_slice(&[0x0A, 0x03, 0x00, 0x00, 0x00]);
        }
        u.extend_from_slice(&[0x32, n]);
        u.extend((0..n).map(|i| i.wrapping_mul(37)));
        u
    };
    texture::encode_av1(32, 16, &[unit(true, 6), unit(false, 2), unit(false, 3)]).expect("encodes")
}

/// The H.264 texture chunk of the version 3 golden vector: three Annex B access units, the
/// first with a sequence and a picture parameter set and an IDR slice, the others P slices.
pub fn texture_chunk_h264() -> Vec<u8> {
    let nal = |start: &[u8], header: u8, n: u8| {
        let mut u = start.to_vec();
        u.push(header);
        u.extend((1..=n).map(|i| i.wrapping_mul(29) | 1));
        u
    };
    let first = [nal(&[0, 0, 0, 1], 0x67, 5), nal(&[0, 0, 1], 0x68, 2), nal(&[0, 0, 1], 0x65, 7)].concat();
    texture::encode_h264(32, 16, &[first, nal(&[0, 0, 0, 1], 0x41, 3), nal(&[0, 0, 0, 1], 0x41, 4)]).expect("encodes")
}

/// A version 5 manifest: the version 4 one with an H.264 ladder beside the AV1 one (variants
/// of one rung), then the JPEG fallback.
pub fn manifest() -> Manifest {
    let mut m = manifest_v4();
    m.textures.codec_version = 3;
    m.textures.levels.insert(
        1,
        TextureLevel {
            width: 32,
            height: 16,
            psnr_db: 39.75,
            bits_per_s: 64_000,
            codec: TextureCodec::H264,
            codec_string: "avc1.42C00D".into(),
        },
    );
    for motion in &mut m.motions {
        let variant = motion.textures[0].clone();
        motion.textures.insert(1, variant);
    }
    m
}

/// A version 4 manifest: the version 3 one with an AV1 ladder and a JPEG fallback level.
pub fn manifest_v4() -> Manifest {
    let mut m = manifest_v3();
    m.textures.codec_version = 2;
    m.textures.levels = vec![
        TextureLevel {
            width: 32,
            height: 16,
            psnr_db: 40.25,
            bits_per_s: 24_000,
            codec: TextureCodec::Av1,
            codec_string: "av01.1.00M.08".into(),
        },
        TextureLevel::jpeg(16, 8, 36.5, 48_000),
    ];
    for motion in &mut m.motions {
        let fallback = motion.textures[0].clone();
        motion.textures.push(fallback);
    }
    m
}

/// The manifest of the version 2 golden vector, as this build decodes it: texture levels
/// without quality or bitrate.
pub fn manifest_v2() -> Manifest {
    let mut m = manifest_v3();
    for l in &mut m.textures.levels {
        (l.psnr_db, l.bits_per_s) = (0.0, 0);
    }
    m
}

/// The manifest of the version 1 golden vector, as this build decodes it.
pub fn manifest_v1() -> Manifest {
    let mut m = manifest_v2();
    m.graph = Graph {
        default_motion: 0,
        similarity: "none".into(),
        edges: vec![Edge { from: 0, to: 1, transitions: vec![] }, Edge { from: 1, to: 0, transitions: vec![] }],
        parametric: vec![],
    };
    m
}

/// A version 3 manifest: transitions, a loop closure, a parametric node, texture levels with
/// their quality and bitrate.
pub fn manifest_v3() -> Manifest {
    let c = |pack: u16, offset: u64, length: u32, crc32: u32| ChunkRef { pack, offset, length, crc32 };
    Manifest {
        name: "golden".into(),
        chunk_frames: 2,
        topology: FileRef { path: "topology.0011223344556677.bin".into(), length: 64, crc32: 0xdead_beef },
        geometry: GeometryInfo {
            codec_version: 1,
            positions: 6,
            vertices: 7,
            triangles: 4,
            origin: [-1.0, 0.0, -0.5],
            step: 0.000_577_35,
            grid_max: GRID,
            max_error_mm: 0.5,
        },
        textures: TextureInfo { codec_version: 1, levels: vec![TextureLevel::jpeg(32, 16, 38.5, 96_000)], per_frame: true, shared: vec![] },
        packs: vec![PackRef { path: "geometry.aa.pack".into(), length: 300 }, PackRef { path: "texture-32.bb.pack".into(), length: 200 }],
        motions: vec![
            Motion {
                name: "idle".into(),
                fps: 25.0,
                frames: 3,
                looping: true,
                geometry: vec![c(0, 0, 100, 1), c(0, 100, 50, 2)],
                textures: vec![vec![c(1, 0, 60, 3), c(1, 60, 40, 4)]],
            },
            Motion {
                name: "wave".into(),
                fps: 30.0,
                frames: 1,
                looping: false,
                geometry: vec![c(0, 150, 150, 5)],
                textures: vec![vec![c(1, 100, 100, 6)]],
            },
        ],
        graph: Graph {
            default_motion: 0,
            similarity: "vertex".into(),
            edges: vec![
                Edge {
                    from: 0,
                    to: 1,
                    transitions: vec![Transition { from_frame: 1, to_frame: 0, half_window: 0, cost: 0.25, yaw: 0.5, offset: [0.1, -0.2] }],
                },
                Edge { from: 1, to: 0, transitions: vec![] },
                Edge {
                    from: 0,
                    to: 0,
                    transitions: vec![Transition { from_frame: 2, to_frame: 0, half_window: 0, cost: 0.0, yaw: 0.0, offset: [0.0, 0.0] }],
                },
            ],
            parametric: vec![Parametric {
                name: "both".into(),
                parameter: "speed".into(),
                motions: vec![0, 1],
                values: vec![1.0, 2.0],
                phase: vec![vec![0.0, 0.33, 0.67], vec![0.0]],
            }],
        },
    }
}
