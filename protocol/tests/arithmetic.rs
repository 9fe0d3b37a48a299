//! Decoder arithmetic on hostile counts: each test is a case that was found by reading the
//! decoders and that failed before its fix (see the test names).

mod common;

use std::time::Instant;

use surfcast_protocol::geometry::{self, Traversal};
use surfcast_protocol::{DecodeError, Limits, Topology};

#[test]
fn a_topology_claiming_positions_no_vertex_uses_is_rejected() {
    // 24 bytes: header, 4 M positions, no vertices, no triangles (and the CRC). Before the fix it
    // decoded, and `Traversal::new` then allocated for 4 M positions.
    let t = Topology { positions: 0, position_of: vec![], uvs: vec![], triangles: vec![], rest_pose: None };
    let mut bytes = t.encode().expect("an empty topology encodes");
    bytes[8..12].copy_from_slice(&(4u32 << 20).to_le_bytes());
    let body = bytes.len() - 4;
    let crc = surfcast_protocol::bytes::crc32(&bytes[..body]);
    bytes[body..].copy_from_slice(&crc.to_le_bytes());
    assert_eq!(bytes.len(), 24);
    let e = Topology::decode(&bytes, &Limits::default()).expect_err("positions without vertices");
    assert!(matches!(e, DecodeError::Invalid { offset: 8, .. }), "{e}");
    // The encoder refuses to write one, too.
    let unused = Topology { positions: 7, ..common::topology() };
    assert!(unused.encode().is_err());
    // A real topology still decodes.
    let ok = common::topology();
    assert_eq!(Topology::decode(&ok.encode().expect("encodes"), &Limits::default()).expect("decodes"), ok);
}

#[test]
fn a_geometry_chunk_decoding_to_more_values_than_the_limit_is_rejected_before_allocating() {
    // Before the fix the count was `frames * positions * 3` in usize, unchecked: on wasm32,
    // 1024 frames x 2^22 positions x 3 wraps to 0 and the decoder indexed out of bounds; natively
    // a 25 MB chunk could ask for 51 GB. Now it is counted in u64 against a limit.
    let chunk = common::geometry_chunk();
    let trav = Traversal::new(&common::topology());
    let values = 3 * 6 * 3; // frames x positions x coordinates
    let at = |max_decoded_values| Limits { max_decoded_values, ..Limits::default() };
    assert!(geometry::decode(&chunk, &trav, common::GRID, &at(values)).is_ok());
    let e = geometry::decode(&chunk, &trav, common::GRID, &at(values - 1)).expect_err("over the limit");
    assert!(matches!(e, DecodeError::LimitExceeded { .. }), "{e}");
    // The default limit keeps the largest chunk the other limits allow (1024 frames of 2^22
    // positions) out, whatever the pointer width.
    let d = Limits::default();
    assert!(d.max_chunk_frames * d.max_positions * 3 > d.max_decoded_values);
    assert!(d.max_decoded_values * 4 <= 1 << 30, "a decoded chunk fits a browser's wasm memory");
}

#[test]
fn a_fan_topology_builds_its_traversal_in_linear_time() {
    // Every triangle shares position 0: before the fix, finding each position's parallelogram
    // scanned all of position 0's triangles, so the traversal was quadratic (200 000 triangles:
    // 4e10 steps, minutes). Linear, it takes milliseconds; the bound is two orders looser.
    let n: u32 = 200_000;
    let positions = n + 2;
    let position_of: Vec<u32> = (0..positions).collect();
    let uvs = vec![[0u16, 0u16]; positions as usize];
    let triangles: Vec<[u32; 3]> = (0..n).map(|i| [0, i + 1, i + 2]).collect();
    let t = Topology { positions, position_of, uvs, triangles, rest_pose: None };
    let start = Instant::now();
    let trav = Traversal::new(&t);
    let took = start.elapsed();
    assert_eq!(trav.positions(), positions as usize);
    assert!(took.as_secs_f64() < 5.0, "{took:?} for a fan of {n} triangles");
}
