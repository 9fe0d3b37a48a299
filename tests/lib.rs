//! Helpers for the end-to-end tests: temporary folders and tiny hand-made captures.

use std::path::{Path, PathBuf};

/// Where the shared real test data lives (`../shared/data` beside the repository).
pub fn shared_data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data")
}

pub fn tempdir() -> tempfile::TempDir {
    tempfile::Builder::new().prefix("surfcast-test-").tempdir().expect("create a temporary folder")
}

/// A tetrahedron with a UV layout, as OBJ text, moved by `t`.
pub fn tetra_obj(t: f32) -> String {
    let mut s = String::new();
    for v in [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]] {
        s.push_str(&format!("v {} {} {}\n", v[0] + t, v[1] + 0.5 * t, v[2]));
    }
    s.push_str("vt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\n");
    s.push_str("f 1/1 3/3 2/2\nf 1/1 2/2 4/4\nf 1/1 4/4 3/3\nf 2/2 3/3 4/4\n");
    s
}

/// A capture folder: motions `idle` (3 frames, loop) and `wave` (2 frames), a 16x16 texture.
pub fn tiny_capture(dir: &Path) {
    std::fs::create_dir_all(dir).expect("mkdir");
    std::fs::write(
        dir.join("character.toml"),
        "name = \"tiny\"\nfps = 10\ntexture = \"texture.png\"\n\n[[motion]]\nname = \"idle\"\nframes = \"motions/idle\"\nloop = true\n\n[[motion]]\nname = \"wave\"\nframes = \"motions/wave\"\n",
    )
    .expect("write toml");
    for (m, n) in [("idle", 3), ("wave", 2)] {
        let d = dir.join("motions").join(m);
        std::fs::create_dir_all(&d).expect("mkdir");
        for f in 0..n {
            std::fs::write(d.join(format!("{f:04}.obj")), tetra_obj(f as f32 * 0.01)).expect("write obj");
        }
    }
    write_png(&dir.join("texture.png"), 16, 16);
}

pub fn write_png(path: &Path, w: u32, h: u32) {
    let img = image::RgbImage::from_fn(w, h, |x, y| image::Rgb([(x * 13) as u8, (y * 17) as u8, ((x + y) * 7) as u8]));
    img.save(path).expect("write png");
}

/// A glTF file with one triangle, a morph target and two named animations: `morph` (weight
/// 0 -> 1 over 1 s) and `lift` (the node moves up 1 m over 0.4 s). Returns the .gltf path.
pub fn morph_gltf(dir: &Path) -> PathBuf {
    let mut bin: Vec<u8> = Vec::new();
    let f32s = |bin: &mut Vec<u8>, v: &[f32]| v.iter().for_each(|x| bin.extend_from_slice(&x.to_le_bytes()));
    f32s(&mut bin, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]); // 0: positions
    f32s(&mut bin, &[0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]); // 36: morph deltas
    for i in [0u16, 1, 2, 0] {
        bin.extend_from_slice(&i.to_le_bytes()); // 72: indices (+ padding)
    }
    f32s(&mut bin, &[0.0, 1.0]); // 80: morph times
    f32s(&mut bin, &[0.0, 1.0]); // 88: morph weights
    f32s(&mut bin, &[0.0, 0.4]); // 96: lift times
    f32s(&mut bin, &[0.0, 0.0, 0.0, 0.0, 1.0, 0.0]); // 104: lift translations
    std::fs::write(dir.join("tri.bin"), &bin).expect("write bin");
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],
"nodes":[{{"mesh":0}}],
"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":2,"targets":[{{"POSITION":1}}]}}],"weights":[0.0]}}],
"buffers":[{{"uri":"tri.bin","byteLength":{len}}}],
"bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":72}},{{"buffer":0,"byteOffset":72,"byteLength":6}},{{"buffer":0,"byteOffset":80,"byteLength":48}}],
"accessors":[
 {{"bufferView":0,"byteOffset":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}},
 {{"bufferView":0,"byteOffset":36,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[0,0,0.5]}},
 {{"bufferView":1,"componentType":5123,"count":3,"type":"SCALAR"}},
 {{"bufferView":2,"byteOffset":0,"componentType":5126,"count":2,"type":"SCALAR","min":[0],"max":[1]}},
 {{"bufferView":2,"byteOffset":8,"componentType":5126,"count":2,"type":"SCALAR"}},
 {{"bufferView":2,"byteOffset":16,"componentType":5126,"count":2,"type":"SCALAR","min":[0],"max":[0.4]}},
 {{"bufferView":2,"byteOffset":24,"componentType":5126,"count":2,"type":"VEC3"}}],
"animations":[
 {{"name":"morph","channels":[{{"sampler":0,"target":{{"node":0,"path":"weights"}}}}],"samplers":[{{"input":3,"output":4,"interpolation":"LINEAR"}}]}},
 {{"name":"lift","channels":[{{"sampler":0,"target":{{"node":0,"path":"translation"}}}}],"samplers":[{{"input":5,"output":6,"interpolation":"LINEAR"}}]}}]}}"#,
        len = bin.len()
    );
    let path = dir.join("tri.gltf");
    std::fs::write(&path, json).expect("write gltf");
    path
}
