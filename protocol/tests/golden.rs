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
fn manifest_v5_golden_bytes_decode_to_the_known_manifest() {
    let m = common::manifest();
    let bytes = golden("v5", "manifest.bin", &m.encode().expect("encodes"));
    assert_eq!(&bytes[..6], b"SCMF\x05\x00");
    assert_eq!(Manifest::decode(&bytes, &Limits::default()).expect("decodes"), m);
}

#[test]
fn a_version_4_manifest_may_not_name_h264() {
    // The version 5 body under a version 4 header (checksum made good): H.264 came with 5.
    let mut bytes = common::manifest().encode().expect("encodes");
    bytes[4] = 4;
    let end = bytes.len() - 4;
    let crc = surfcast_protocol::bytes::crc32(&bytes[..end]);
    bytes[end..].copy_from_slice(&crc.to_le_bytes());
    let e = Manifest::decode(&bytes, &Limits::default()).expect_err("rejected");
    assert!(e.to_string().contains("H.264"), "{e}");
}

/// The stable prefix (SPEC.md section 2): a body opens with the name, chunk_frames and the
/// topology's file name, in every version, so that a page can fetch the topology before the
/// player is loaded. Read here as `static/manifest.js` reads it.
fn topology_name_from_prefix(m: &[u8]) -> Option<String> {
    fn varint(m: &[u8], i: &mut usize) -> Option<u64> {
        let mut v = 0u64;
        for shift in (0..35).step_by(7) {
            let b = *m.get(*i)?;
            *i += 1;
            v |= u64::from(b & 0x7f) << shift;
            if b < 0x80 {
                return Some(v);
            }
        }
        None
    }
    if m.len() < 12 || &m[..4] != b"SCMF" {
        return None;
    }
    let mut i = 12;
    let name_len = varint(m, &mut i)? as usize;
    i += name_len;
    varint(m, &mut i)?;
    let path_len = varint(m, &mut i)? as usize;
    String::from_utf8(m.get(i..i + path_len)?.to_vec()).ok()
}

#[test]
fn the_topology_name_stays_in_the_manifests_stable_prefix_in_every_version() {
    for (version, bytes) in [
        ("v1", old_golden("v1", "manifest.bin")),
        ("v2", old_golden("v2", "manifest.bin")),
        ("v3", old_golden("v3", "manifest.bin")),
        ("v4", old_golden("v4", "manifest.bin")),
        ("v5", common::manifest().encode().expect("encodes")),
    ] {
        let decoded = Manifest::decode(&bytes, &Limits::default()).expect("decodes");
        assert_eq!(topology_name_from_prefix(&bytes).as_deref(), Some(decoded.topology.path.as_str()), "{version}");
    }
}

#[test]
fn topology_v1_golden_bytes_decode_to_the_known_topology() {
    let t = common::topology();
    let bytes = golden("v1", "topology.bin", &t.encode().expect("encodes"));
    assert_eq!(Topology::decode(&bytes, &Limits::default()).expect("decodes"), t);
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

#[test]
fn geometry_v2_golden_bytes_decode_to_what_the_encoder_chose_within_the_bound() {
    let (fresh, chosen) = common::geometry_chunk_and_frames();
    let bytes = golden("v2", "geometry.bin", &fresh);
    assert_eq!(&bytes[..6], b"SCGC\x02\x00");
    let trav = Traversal::new(&common::topology());
    let frames = geometry::decode(&bytes, &trav, common::GRID, &Limits::default()).expect("decodes");
    assert_eq!(frames, chosen);
    let (q, mut out) = (common::quantizer(), Vec::new());
    q.dequantize(&frames.data, &mut out);
    for (p, d) in common::positions().iter().zip(out.chunks(3)) {
        let e = (0..3).map(|a| (f64::from(p[a]) - f64::from(d[a])).powi(2)).sum::<f64>().sqrt();
        assert!(e <= 0.0005 * (1.0 + 1e-6), "{p:?} decoded {e} m away");
    }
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
