#![no_main]
use libfuzzer_sys::fuzz_target;
use surfcast_protocol::geometry::{self, Frames, Quantizer, SUBSTEP_BITS, Traversal};
use surfcast_protocol::{Limits, Topology};

fuzz_target!(|data: &[u8]| {
    // A fixed small grid mesh: the fuzzer explores the chunk bytes.
    let (w, h) = (6u32, 5u32);
    let mut triangles = Vec::new();
    for y in 0..h - 1 {
        for x in 0..w - 1 {
            let i = y * w + x;
            triangles.push([i, i + 1, i + w + 1]);
            triangles.push([i, i + w + 1, i + w]);
        }
    }
    let n = w * h;
    let topo = Topology { positions: n, position_of: (0..n).collect(), uvs: vec![[0, 0]; n as usize], triangles, rest_pose: None };
    let grid = [4000, 4000, 4000];
    // A fixed rest pose (a tilted sheet), so that version 3 chunks decode too.
    let mut trav = Traversal::new(&topo);
    let q = Quantizer { origin: [0.0; 3], step: 0.001, grid_max: grid };
    let pose: Vec<[f32; 3]> = (0..n).map(|i| [0.3 * (i % w) as f32, 0.25 * (i / w) as f32, 0.1 + 0.05 * (i % 3) as f32]).collect();
    geometry::encode_rest_pose(&pose, &mut trav, &q, 0.0005).expect("the rest pose encodes");
    if let Ok(frames) = geometry::decode(data, &trav, grid, &Limits::default()) {
        if data[4] == 1 {
            // Version 1 is lossless: its grid values encode to the same frames.
            let grid_values = Frames { data: frames.data.iter().map(|c| c >> SUBSTEP_BITS).collect(), ..frames.clone() };
            let again = geometry::v1::encode(&grid_values, &trav, grid).expect("decoded frames encode");
            assert_eq!(geometry::decode(&again, &trav, grid, &Limits::default()).expect("re-decodes"), frames);
        } else {
            // Versions 2 and 3 hold what they decoded to within half a step per axis (a bound of
            // 0); the encoder writes version 3, from the rest pose.
            let mut metres = Vec::new();
            q.dequantize(&frames.data, &mut metres);
            let positions: Vec<[f32; 3]> = metres.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
            // (A value near the edge of the range may land outside it: the encoder says so.)
            let Ok((again, chosen)) = geometry::encode(&positions, frames.frames, &trav, &q, 0.0) else { return };
            assert_eq!(geometry::decode(&again, &trav, grid, &Limits::default()).expect("re-decodes"), chosen);
            let half = 1 << (SUBSTEP_BITS - 1);
            assert!(chosen.data.iter().zip(&frames.data).all(|(a, b)| (a - b).abs() <= half));
        }
    }
});
