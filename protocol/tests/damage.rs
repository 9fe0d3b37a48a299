//! Every decoder against every truncation and every single-bit flip of a valid structure: each
//! must return an error (structures with their own checksum) or at least never panic (chunks,
//! whose checksum lives in the manifest: flipped chunks are caught by the checked path in the
//! player, tested there).

mod common;

use surfcast_protocol::geometry;
use surfcast_protocol::{Limits, Manifest, Topology, texture};

fn each_damage(bytes: &[u8], mut check: impl FnMut(&[u8], &str)) {
    for len in 0..bytes.len() {
        check(&bytes[..len], &format!("truncated to {len}"));
    }
    for i in 0..bytes.len() * 8 {
        let mut b = bytes.to_vec();
        b[i / 8] ^= 1 << (i % 8);
        check(&b, &format!("bit {i} flipped"));
    }
    let mut long = bytes.to_vec();
    long.push(0);
    check(&long, "one trailing byte");
}

#[test]
fn manifest_rejects_every_truncation_and_bit_flip() {
    let bytes = common::manifest().encode().expect("encodes");
    each_damage(&bytes, |b, what| assert!(Manifest::decode(b, &Limits::default()).is_err(), "{what} decoded"));
}

#[test]
fn topology_rejects_every_truncation_and_bit_flip() {
    for t in [common::topology(), common::topology_v2()] {
        let bytes = t.encode().expect("encodes");
        each_damage(&bytes, |b, what| assert!(Topology::decode(b, &Limits::default()).is_err(), "{what} decoded"));
    }
}

/// Which byte a damage description names, for flips.
fn flipped_byte(what: &str) -> Option<usize> {
    what.strip_prefix("bit ")?.split(' ').next()?.parse::<usize>().ok().map(|bit| bit / 8)
}

#[test]
fn geometry_rejects_every_truncation_and_header_flip_and_never_panics_on_payload_flips() {
    // With the rest pose: every version decodes, so a version flip reads the payload another way.
    let trav = common::traversal_v2();
    let l = Limits::default();
    for bytes in [common::geometry_chunk_v1(), common::geometry_chunk(), common::geometry_chunk_v3_and_frames().0] {
        let mut decoded_flips = 0;
        each_damage(&bytes, |b, what| {
            let r = geometry::decode(b, &trav, common::GRID, &l);
            match flipped_byte(what) {
                // A flip of the version byte between 1, 2 and 3 reads the payload another way.
                Some(byte) if byte >= 17 || (byte == 4 && (1..=3).contains(&b[4])) => decoded_flips += usize::from(r.is_ok()),
                _ => assert!(r.is_err(), "{what} decoded"),
            }
        });
        // Most flips of an entropy-coded payload break it; the rest are caught by the chunk CRC.
        assert!(decoded_flips < bytes.len() * 8 / 2, "{decoded_flips} of {} flips decoded", bytes.len() * 8);
    }
}

#[test]
fn texture_rejects_every_truncation_and_framing_flip() {
    let bytes = common::texture_chunk();
    let l = Limits::default();
    // Header 16 bytes, 2 lengths, then images of 8 and 9 bytes starting FF D8 FF.
    let first = 16 + 8;
    let second = first + 8;
    each_damage(&bytes, |b, what| {
        let r = texture::decode(b, &l);
        match flipped_byte(what) {
            // Width and height are checked against the manifest by the player, not here.
            Some(8..=11) => {}
            // Every later version holds JPEG too (version 1 flipped to 3 reads the same images).
            Some(4) if (1..=texture::TEXTURE_VERSION).contains(&u16::from(b[4])) => {}
            // Image bodies are the image decoder's business (and the chunk CRC's).
            Some(byte) if (first + 3..second).contains(&byte) || byte >= second + 3 => {}
            _ => assert!(r.is_err(), "{what} decoded"),
        }
    });
}

#[test]
fn video_textures_reject_every_truncation_and_never_panic_on_flips() {
    let l = Limits::default();
    for (codec, bytes) in [("AV1", common::texture_chunk_av1()), ("H.264", common::texture_chunk_h264())] {
        let mut decoded = 0;
        each_damage(&bytes, |b, what| {
            let r = texture::decode(b, &l);
            match flipped_byte(what) {
                // Width and height are the manifest's to check; payload bytes inside an OBU or a
                // NAL unit are the video decoder's (and the chunk CRC's).
                Some(_) => decoded += usize::from(r.is_ok()),
                None => assert!(r.is_err(), "{codec}: {what} decoded"),
            }
        });
        // Header, length and framing flips are caught; only the sizes and payloads pass.
        assert!(decoded < bytes.len() * 8 / 2, "{codec}: {decoded} of {} flips decoded", bytes.len() * 8);
    }
}

#[test]
fn random_bytes_never_panic_any_decoder() {
    let trav = common::traversal_v2();
    let l = Limits::default();
    let mut rng = surfcast_rng::Rng::new(0x1234_5678_9abc_def0);
    for round in 0..3000 {
        let len = (round % 97) + 1;
        let mut b = vec![0; len];
        rng.fill(&mut b);
        // Give some inputs a valid magic and version so that decoders get past the header.
        let magics: [&[u8; 4]; 4] = [b"SCMF", b"SCTP", b"SCGC", b"SCTX"];
        if round % 2 == 0 && len >= 6 {
            b[..4].copy_from_slice(magics[round % 4]);
            b[4] = 1 + (round / 4 % 3) as u8;
            b[5] = 0;
        }
        let _ = Manifest::decode(&b, &l);
        let _ = Topology::decode(&b, &l);
        let _ = geometry::decode(&b, &trav, common::GRID, &l);
        let _ = texture::decode(&b, &l);
    }
}

/// Found by `cargo xtask fuzz` (texture): a JPEG chunk under version 2 decodes (SPEC.md allows
/// format 1 in version 2, though encoders write JPEG as version 1) to the images version 1
/// holds, and a version 1 chunk may not claim AV1.
#[test]
fn a_jpeg_chunk_under_version_2_decodes_as_version_1_and_av1_needs_version_2() {
    let v1 = common::texture_chunk();
    let mut v2 = v1.clone();
    v2[4..6].copy_from_slice(&2u16.to_le_bytes());
    let l = Limits::default();
    let (a, b) = (texture::decode(&v1, &l).expect("version 1"), texture::decode(&v2, &l).expect("version 2"));
    assert_eq!((a.width, a.height, a.format, &a.images), (b.width, b.height, b.format, &b.images));
    let mut av1_in_v1 = v1.clone();
    av1_in_v1[12] = 2;
    assert!(texture::decode(&av1_in_v1, &l).is_err());
}

/// Found by `cargo xtask fuzz` (texture): version 3 holds AV1 too (SPEC.md: formats 1 to 3), so
/// an AV1 chunk under version 3 decodes to the units version 2 holds; H.264 needs version 3.
#[test]
fn an_av1_chunk_under_version_3_decodes_as_version_2_and_h264_needs_version_3() {
    let l = Limits::default();
    let v2 = common::texture_chunk_av1();
    let mut v3 = v2.clone();
    v3[4..6].copy_from_slice(&3u16.to_le_bytes());
    let (a, b) = (texture::decode(&v2, &l).expect("version 2"), texture::decode(&v3, &l).expect("version 3"));
    assert_eq!((a.width, a.height, a.format, &a.images), (b.width, b.height, b.format, &b.images));
    let mut h264_in_v2 = common::texture_chunk_h264();
    h264_in_v2[4..6].copy_from_slice(&2u16.to_le_bytes());
    assert!(texture::decode(&h264_in_v2, &l).is_err());
}
