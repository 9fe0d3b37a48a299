//! Every kind of bad input gets a clear error naming the file, line or frame, and nothing is
//! half-written: an existing character survives a failed bake, and no temporary folder remains.

use std::path::Path;

use surfcast_bake::capture::LoadOptions;
use surfcast_bake::{BakeOptions, Capture, bake};
use surfcast_protocol::manifest::MANIFEST_FILE;
use surfcast_tests::{tempdir, tetra_obj, tiny_capture, write_png};

fn load_err(dir: &Path) -> String {
    Capture::load(dir, &LoadOptions::default()).expect_err("bad capture must not load").to_string()
}

fn with_tiny(edit: impl FnOnce(&Path)) -> (tempfile::TempDir, String) {
    let tmp = tempdir();
    let cap = tmp.path().join("cap");
    tiny_capture(&cap);
    edit(&cap);
    let e = load_err(&cap);
    (tmp, e)
}

#[test]
fn tiny_capture_itself_loads() {
    let tmp = tempdir();
    tiny_capture(tmp.path());
    let c = Capture::load(tmp.path(), &LoadOptions::default()).expect("loads");
    assert_eq!((c.motions.len(), c.total_frames(), c.topology.positions), (2, 5, 4));
}

#[test]
fn missing_capture_folder_is_named() {
    let e = Capture::load(Path::new("/nonexistent/capture"), &LoadOptions::default()).expect_err("missing").to_string();
    assert!(e.contains("/nonexistent/capture") && e.contains("no such"), "{e}");
}

#[test]
fn unknown_key_in_character_toml_is_named() {
    let (_t, e) = with_tiny(|c| {
        let toml = std::fs::read_to_string(c.join("character.toml")).expect("read");
        std::fs::write(c.join("character.toml"), toml.replace("fps = 10", "fps = 10\nframerate = 25")).expect("write");
    });
    assert!(e.contains("character.toml") && e.contains("framerate"), "{e}");
}

#[test]
fn motion_with_no_frames_is_named() {
    let (_t, e) = with_tiny(|c| {
        for f in std::fs::read_dir(c.join("motions/wave")).expect("ls") {
            std::fs::remove_file(f.expect("entry").path()).expect("rm");
        }
    });
    assert!(e.contains("'wave'") && e.contains("no frames"), "{e}");
}

#[test]
fn unreadable_frame_is_named() {
    let (_t, e) = with_tiny(|c| std::fs::write(c.join("motions/idle/0001.obj"), [0xff, 0xfe, 0x00, 0x41]).expect("write"));
    assert!(e.contains("motions/idle/0001.obj") && e.contains("UTF-8"), "{e}");
}

#[test]
fn malformed_obj_line_is_named_with_its_line_number() {
    let (_t, e) =
        with_tiny(|c| std::fs::write(c.join("motions/idle/0002.obj"), tetra_obj(0.0).replacen("v 0 0 0", "v 0 zero 0", 1)).expect("write"));
    assert!(e.contains("motions/idle/0002.obj:1") && e.contains("zero"), "{e}");
}

#[test]
fn vertex_count_different_from_frame_0_names_the_frame() {
    let (_t, e) = with_tiny(|c| std::fs::write(c.join("motions/wave/0001.obj"), format!("v 5 5 5\n{}", tetra_obj(0.0))).expect("write"));
    assert!(e.contains("motions/wave/0001.obj") && e.contains("frame 1 of motion 'wave'") && e.contains("5 vertices"), "{e}");
}

#[test]
fn face_count_different_from_frame_0_names_the_frame() {
    let (_t, e) =
        with_tiny(|c| std::fs::write(c.join("motions/idle/0002.obj"), format!("{}f 1/1 2/2 3/3\n", tetra_obj(0.0))).expect("write"));
    assert!(e.contains("frame 2 of motion 'idle'") && e.contains("5 faces"), "{e}");
}

#[test]
fn nan_and_infinite_coordinates_are_named() {
    for bad in ["nan", "inf", "-inf"] {
        let (_t, e) = with_tiny(|c| {
            std::fs::write(c.join("motions/idle/0001.obj"), tetra_obj(0.0).replacen("v 1 0 0", &format!("v 1 {bad} 0"), 1)).expect("write")
        });
        assert!(e.contains("motions/idle/0001.obj:2") && e.contains("not finite"), "{bad}: {e}");
    }
}

#[test]
fn uvs_out_of_range_are_named() {
    let (_t, e) =
        with_tiny(|c| std::fs::write(c.join("motions/idle/0000.obj"), tetra_obj(0.0).replace("vt 1 1", "vt 1.5 1")).expect("write"));
    assert!(e.contains("motions/idle/0000.obj") && e.contains("outside 0..1"), "{e}");
}

#[test]
fn texture_of_the_wrong_size_is_named() {
    let tmp = tempdir();
    let cap = tmp.path().join("cap");
    tiny_capture(&cap);
    // Per-frame textures: drop the shared one and give each frame its own, one of them too small.
    let toml = std::fs::read_to_string(cap.join("character.toml")).expect("read");
    std::fs::write(cap.join("character.toml"), toml.replace("texture = \"texture.png\"\n", "")).expect("write");
    for (m, n) in [("idle", 3), ("wave", 2)] {
        let d = cap.join("textures").join(m);
        std::fs::create_dir_all(&d).expect("mkdir");
        for f in 0..n {
            let size = if (m, f) == ("wave", 1) { 8 } else { 16 };
            write_png(&d.join(format!("{f:04}.png")), size, size);
        }
    }
    assert!(Capture::load(&cap, &LoadOptions::default()).is_err());
    let e = load_err(&cap);
    assert!(e.contains("textures/wave/0001.png") && e.contains("8x8") && e.contains("16x16"), "{e}");
    // And a missing per-frame texture names the frame.
    std::fs::remove_file(cap.join("textures/idle/0002.png")).expect("rm");
    let e = load_err(&cap);
    assert!(e.contains("frame 2 of motion 'idle'") && e.contains("texture missing"), "{e}");
}

#[test]
fn missing_shared_texture_is_named() {
    let (_t, e) = with_tiny(|c| std::fs::remove_file(c.join("texture.png")).expect("rm"));
    assert!(e.contains("texture.png") && e.contains("not found"), "{e}");
}

#[test]
fn failed_bake_leaves_the_old_character_intact_and_no_temporary_folder() {
    let tmp = tempdir();
    let cap = tmp.path().join("cap");
    tiny_capture(&cap);
    let out = tmp.path().join("site/characters/tiny");
    let capture = Capture::load(&cap, &LoadOptions::default()).expect("loads");
    bake(&capture, &out, &BakeOptions::default()).expect("bakes");
    let before = std::fs::read(out.join(MANIFEST_FILE)).expect("manifest");
    // A texture that cannot be decoded fails the bake half-way (after geometry).
    std::fs::write(cap.join("texture.png"), b"\x89PNG\r\n\x1a\n broken").expect("write");
    let capture = surfcast_bake::Capture {
        textures: surfcast_bake::capture::TextureSource::Shared(surfcast_bake::capture::Image::File(cap.join("texture.png"))),
        ..capture
    };
    let e = bake(&capture, &out, &BakeOptions { max_error_mm: 0.1, ..BakeOptions::default() }).expect_err("broken texture").to_string();
    assert!(e.contains("texture.png"), "{e}");
    assert_eq!(std::fs::read(out.join(MANIFEST_FILE)).expect("manifest"), before, "old character replaced");
    let left: Vec<_> = std::fs::read_dir(out.parent().expect("parent")).expect("ls").map(|e| e.expect("e").file_name()).collect();
    assert_eq!(left, vec![std::ffi::OsString::from("tiny")], "temporary folders left behind");
}

#[test]
fn bad_bake_options_are_refused_before_any_work() {
    let tmp = tempdir();
    let cap = tmp.path().join("cap");
    tiny_capture(&cap);
    let capture = Capture::load(&cap, &LoadOptions::default()).expect("loads");
    for (o, needle) in [
        (BakeOptions { max_error_mm: 0.0, ..BakeOptions::default() }, "--max-error-mm"),
        (BakeOptions { chunk_frames: 0, ..BakeOptions::default() }, "--chunk-frames"),
        (BakeOptions { texture_levels: vec![], ..BakeOptions::default() }, "--texture-levels"),
    ] {
        let e = bake(&capture, &tmp.path().join("out"), &o).expect_err("refused").to_string();
        assert!(e.contains(needle), "{e}");
        assert!(!tmp.path().join("out").exists());
    }
}
