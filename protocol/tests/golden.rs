//! Golden vectors: the bytes of every version of every structure, checked in. Decoding them must give
//! the known structures, and encoding the structures must give the same bytes. A change that
//! breaks this is a format change: bump the version and add a new folder of vectors instead.
//! `SURFCAST_BLESS=1 cargo test -p surfcast-protocol --test golden` writes missing vectors.

mod common;

use std::path::PathBuf;

use surfcast_protocol::geometry::{self, Traversal};
use surfcast_protocol::{Limits, Manifest, Topology, texture};

/// The stored bytes of `version/name`; they must equal what this build writes.
fn golden(version: &str, name: &str, fresh: &[u8]) -> Vec<u8> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden").join(version).join(name);
    if !path.exists() && std::env::var_os("SURFCAST_BLESS").is_some() {
        std::fs::write(&path, fresh).expect("write golden vector");
    }
    let stored = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e} (run with SURFCAST_BLESS=1 to create)", path.display()));
    assert_eq!(stored, fresh, "{version}/{name}: the encoder no longer writes these bytes");
    stored
}

/// A version this build no longer writes: the stored bytes must still decode.
fn old_golden(version: &str, name: &str) -> Vec<u8> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden").join(version).join(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn manifest_v1_golden_bytes_still_decode() {
    let bytes = old_golden("v1", "manifest.bin");
    assert_eq!(&bytes[..6], b"SCMF\x01\x00");
    assert_eq!(Manifest::decode(&bytes, &Limits::default()).expect("decodes"), common::manifest_v1());
}

#[test]
fn manifest_v2_golden_bytes_still_decode() {
    let bytes = old_golden("v2", "manifest.bin");
    assert_eq!(&bytes[..6], b"SCMF\x02\x00");
    assert_eq!(Manifest::decode(&bytes, &Limits::default()).expect("decodes"), common::manifest_v2());
}

#[test]
fn manifest_v3_golden_bytes_still_decode() {
    let bytes = old_golden("v3", "manifest.bin");
    assert_eq!(&bytes[..6], b"SCMF\x03\x00");
    assert_eq!(Manifest::decode(&bytes, &Limits::default()).expect("decodes"), common::manifest_v3());
}

#[test]
fn manifest_v4_golden_bytes_still_decode() {
    let bytes = old_golden("v4", "manifest.bin");
    assert_eq!(&bytes[..6], b"SCMF\x04\x00");
    assert_eq!(Manifest::decode(&bytes, &Limits::default()).expect("decodes"), common::manifest_v4());
}

#[test]
fn manifest_v5_golden_bytes_still_decode() {
    let bytes = old_golden("v5", "manifest.bin");
    assert_eq!(&bytes[..6], b"SCMF\x05\x00");
    assert_eq!(Manifest::decode(&bytes, &Limits::default()).expect("decodes"), common::manifest());
}

#[test]
fn manifest_v6_golden_bytes_decode_to_the_known_manifest() {
    let m = common::manifest();
    let bytes = golden("v6", "manifest.bin", &m.encode().expect("encodes"));
    assert_eq!(&bytes[..6], b"SCMF\x06\x00");
    assert_eq!(Manifest::decode(&bytes, &Limits::default()).expect("decodes"), m);
}

/// `body` under a manifest header of `version`, its checksum good.
fn framed(version: u8, body: &[u8]) -> Vec<u8> {
    let mut bytes = b"SCMF".to_vec();
    bytes.extend_from_slice(&[version, 0, 0, 0]);
    bytes.extend_from_slice(&(body.len() as u32).to_le_bytes());
    bytes.extend_from_slice(body);
    let crc = surfcast_protocol::bytes::crc32(&bytes);
    bytes.extend_from_slice(&crc.to_le_bytes());
    bytes
}

#[test]
fn a_version_4_manifest_may_not_name_h264() {
    // The version 5 body (no boot ranges) under a version 4 header: H.264 came with 5.
    let v5 = old_golden("v5", "manifest.bin");
    let body = &v5[12..v5.len() - 4];
    let e = Manifest::decode(&framed(4, body), &Limits::default()).expect_err("rejected");
    assert!(e.to_string().contains("H.264"), "{e}");
    assert!(Manifest::decode(&framed(5, body), &Limits::default()).is_ok());
}

#[test]
fn boot_ranges_that_disagree_with_the_chunk_table_are_rejected() {
    // The golden manifest with its first geometry chunk one byte longer: the chunk table and
    // so the boot ranges the encoder writes say 101 bytes; put back the boot range of 100.
    let good = common::manifest().encode().expect("encodes");
    let mut longer = common::manifest();
    longer.motions[0].geometry[0].length += 1;
    let bytes = longer.encode().expect("encodes");
    let (_, boot) = boot_from_prefix(&bytes).expect("a prefix");
    assert_eq!(boot[0].2, 101);
    let mut body = bytes[12..bytes.len() - 4].to_vec();
    // The geometry boot range's length is the varint after its path and offset: 101 -> 100.
    let (_, good_boot) = boot_from_prefix(&good).expect("a prefix");
    assert_eq!(good_boot[0].2, 100);
    let len_at = boot[0].3 - 12;
    assert_eq!(body[len_at], 101);
    body[len_at] = 100;
    let e = Manifest::decode(&framed(6, &body), &Limits::default()).expect_err("rejected");
    assert!(e.to_string().contains("boot ranges"), "{e}");
}

/// The stable prefix (SPEC.md section 2): a body opens with the name, chunk_frames and the
/// topology's file name, in every version, so that a page can fetch the topology before the
/// player is loaded; since version 6 the topology's length and CRC-32 and the boot ranges
/// follow. Read here as `static/manifest.js` reads it.
fn varint(m: &[u8], i: &mut usize) -> Option<u64> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let b = *m.get(*i)?;
        *i += 1;
        v |= u64::from(b & 0x7f) << shift;
        if b < 0x80 {
            return Some(v);
        }
    }
    None
}

fn string(m: &[u8], i: &mut usize) -> Option<String> {
    let n = varint(m, i)? as usize;
    let s = String::from_utf8(m.get(*i..*i + n)?.to_vec()).ok()?;
    *i += n;
    Some(s)
}

fn topology_name_from_prefix(m: &[u8]) -> Option<String> {
    if m.len() < 12 || &m[..4] != b"SCMF" {
        return None;
    }
    let mut i = 12;
    string(m, &mut i)?;
    varint(m, &mut i)?;
    string(m, &mut i)
}

/// The boot ranges of a version 6 manifest's prefix: where they start, and each as (path,
/// offset, length, the offset of its length, codec string).
#[allow(clippy::type_complexity)]
fn boot_from_prefix(m: &[u8]) -> Option<(usize, Vec<(String, u64, u64, usize, String)>)> {
    if m.len() < 12 || &m[..4] != b"SCMF" || m[4] < 6 {
        return None;
    }
    let mut i = 12;
    string(m, &mut i)?;
    varint(m, &mut i)?;
    string(m, &mut i)?;
    varint(m, &mut i)?;
    varint(m, &mut i)?;
    let at = i;
    let n = varint(m, &mut i)?;
    let mut out = Vec::new();
    for _ in 0..n {
        let path = string(m, &mut i)?;
        let offset = varint(m, &mut i)?;
        let len_at = i;
        let length = varint(m, &mut i)?;
        out.push((path, offset, length, len_at, string(m, &mut i)?));
    }
    Some((at, out))
}

#[test]
fn the_topology_name_stays_in_the_manifests_stable_prefix_in_every_version() {
    for (version, bytes) in [
        ("v1", old_golden("v1", "manifest.bin")),
        ("v2", old_golden("v2", "manifest.bin")),
        ("v3", old_golden("v3", "manifest.bin")),
        ("v4", old_golden("v4", "manifest.bin")),
        ("v5", old_golden("v5", "manifest.bin")),
        ("v6", common::manifest().encode().expect("encodes")),
    ] {
        let decoded = Manifest::decode(&bytes, &Limits::default()).expect("decodes");
        assert_eq!(topology_name_from_prefix(&bytes).as_deref(), Some(decoded.topology.path.as_str()), "{version}");
    }
}

#[test]
fn the_boot_ranges_in_the_prefix_are_the_default_motions_first_chunks_at_each_ladders_smallest_level() {
    let m = common::manifest();
    let bytes = m.encode().expect("encodes");
    let (_, boot) = boot_from_prefix(&bytes).expect("a version 6 prefix");
    let def = &m.motions[usize::from(m.graph.default_motion)];
    let path = |c: &surfcast_protocol::manifest::ChunkRef| m.packs[usize::from(c.pack)].path.clone();
    let g = def.geometry[0];
    let mut want = vec![(path(&g), g.offset, u64::from(g.length), String::new())];
    let levels = &m.textures.levels;
    for (i, l) in levels.iter().enumerate() {
        if levels[i + 1..].iter().all(|n| n.codec != l.codec) {
            let c = def.textures[i][0];
            want.push((path(&c), c.offset, u64::from(c.length), l.codec_string.clone()));
        }
    }
    assert!(want.len() >= 3, "the golden manifest has several ladders: {want:?}");
    let got: Vec<_> = boot.into_iter().map(|(p, o, l, _, c)| (p, o, l, c)).collect();
    assert_eq!(got, want);
    let ranges: Vec<_> = m.boot_ranges().into_iter().map(|b| (b.path, b.offset, u64::from(b.length), b.codec_string)).collect();
    assert_eq!(ranges, want);
}

#[test]
fn topology_v1_golden_bytes_decode_to_the_known_topology() {
    let t = common::topology();
    let bytes = golden("v1", "topology.bin", &t.encode().expect("encodes"));
    assert_eq!(Topology::decode(&bytes, &Limits::default()).expect("decodes"), t);
}

#[test]
fn topology_v2_golden_bytes_decode_to_the_known_topology_and_rest_pose() {
    let t = common::topology_v2();
    let bytes = golden("v2", "topology.bin", &t.encode().expect("encodes"));
    assert_eq!(&bytes[..6], b"SCTP\x02\x00");
    let back = Topology::decode(&bytes, &Limits::default()).expect("decodes");
    assert_eq!(back, t);
    let trav = Traversal::with_rest_pose(&back, common::GRID, &Limits::default()).expect("the rest pose decodes");
    assert_eq!(trav.rest_pose().map(<[i32]>::len), Some(18));
}

#[test]
fn geometry_v1_golden_bytes_decode_to_the_known_frames_in_sub_steps() {
    // Version 1 is still written, by `geometry::v1::encode`, for tests like this one.
    let bytes = golden("v1", "geometry.bin", &common::geometry_chunk_v1());
    assert_eq!(&bytes[..6], b"SCGC\x01\x00");
    let trav = Traversal::new(&common::topology());
    let frames = geometry::decode(&bytes, &trav, common::GRID, &Limits::default()).expect("decodes");
    let known: Vec<i32> = common::frames().data.iter().map(|c| c << geometry::SUBSTEP_BITS).collect();
    assert_eq!(frames.data, known);
}

/// Every decoded position within 0.5 mm of `common::positions()`, the ones encoded.
fn assert_within_the_bound(frames: &geometry::Frames) {
    let (q, mut out) = (common::quantizer(), Vec::new());
    q.dequantize(&frames.data, &mut out);
    for (p, d) in common::positions().iter().zip(out.chunks(3)) {
        let e = (0..3).map(|a| (f64::from(p[a]) - f64::from(d[a])).powi(2)).sum::<f64>().sqrt();
        assert!(e <= 0.0005 * (1.0 + 1e-6), "{p:?} decoded {e} m away");
    }
}

#[test]
fn geometry_v2_golden_bytes_decode_to_what_the_encoder_chose_within_the_bound() {
    let (fresh, chosen) = common::geometry_chunk_and_frames();
    let bytes = golden("v2", "geometry.bin", &fresh);
    assert_eq!(&bytes[..6], b"SCGC\x02\x00");
    let trav = Traversal::new(&common::topology());
    let frames = geometry::decode(&bytes, &trav, common::GRID, &Limits::default()).expect("decodes");
    assert_eq!(frames, chosen);
    assert_within_the_bound(&frames);
}

#[test]
fn geometry_v3_golden_bytes_decode_from_the_rest_pose_within_the_bound() {
    let (fresh, chosen) = common::geometry_chunk_v3_and_frames();
    let bytes = golden("v3", "geometry.bin", &fresh);
    assert_eq!(&bytes[..6], b"SCGC\x03\x00");
    let frames = geometry::decode(&bytes, &common::traversal_v2(), common::GRID, &Limits::default()).expect("decodes");
    assert_eq!(frames, chosen);
    assert_within_the_bound(&frames);
    // The chunk needs its rest pose.
    let plain = Traversal::new(&common::topology());
    assert!(geometry::decode(&bytes, &plain, common::GRID, &Limits::default()).is_err());
}

#[test]
fn texture_v1_golden_bytes_decode_to_the_known_images() {
    let bytes = golden("v1", "texture.bin", &common::texture_chunk());
    let c = texture::decode(&bytes, &Limits::default()).expect("decodes");
    assert_eq!((c.width, c.height, c.images.len()), (32, 16, 2));
    assert_eq!(c.images[1], &[0xFF, 0xD8, 0xFF, 0xDB, 0x01, 0x02, 0x03, 0xFF, 0xD9]);
}

#[test]
fn texture_v2_golden_bytes_decode_to_the_known_units() {
    let bytes = golden("v2", "texture.bin", &common::texture_chunk_av1());
    assert_eq!(&bytes[..6], b"SCTX\x02\x00");
    let c = texture::decode(&bytes, &Limits::default()).expect("decodes");
    assert_eq!((c.width, c.height, c.images.len(), c.format), (32, 16, 3, texture::ImageFormat::Av1));
    assert_eq!(c.images[1], &[0x12, 0x00, 0x32, 0x02, 0x00, 0x25]);
}

#[test]
fn texture_v3_golden_bytes_decode_to_the_known_units() {
    let bytes = golden("v3", "texture.bin", &common::texture_chunk_h264());
    assert_eq!(&bytes[..6], b"SCTX\x03\x00");
    let c = texture::decode(&bytes, &Limits::default()).expect("decodes");
    assert_eq!((c.width, c.height, c.images.len(), c.format), (32, 16, 3, texture::ImageFormat::H264));
    assert_eq!(c.images[1], &[0x00, 0x00, 0x00, 0x01, 0x41, 0x1D, 0x3B, 0x57]);
}
