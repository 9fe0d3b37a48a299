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
