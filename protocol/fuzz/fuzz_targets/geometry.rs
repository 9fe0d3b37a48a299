#![no_main]
use libfuzzer_sys::fuzz_target;
use surfcast_protocol::geometry::{self, Traversal};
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
    let topo = Topology { positions: n, position_of: (0..n).collect(), uvs: vec![[0, 0]; n as usize], triangles };
    let trav = Traversal::new(&topo);
    if let Ok(frames) = geometry::decode(data, &trav, [4000, 4000, 4000], &Limits::default()) {
        let again = geometry::encode(&frames, &trav, [4000, 4000, 4000]).expect("decoded frames encode");
        assert_eq!(geometry::decode(&again, &trav, [4000, 4000, 4000], &Limits::default()).expect("re-decodes"), frames);
    }
});
