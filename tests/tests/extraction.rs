//! Captures that come as meshes + calibrated camera images: texture extraction end to end.

use std::path::Path;

use surfcast_bake::capture::LoadOptions;
use surfcast_bake::synth::{self, Preset, Scale, SynthOptions};
use surfcast_bake::{BakeOptions, Capture, bake, inspect};
use surfcast_client::stream::{Character, StreamConfig};
use surfcast_play::{BaseUrl, HttpSource, Input, LinkConfig, SessionConfig};
use surfcast_protocol::Limits;
use surfcast_tests::tempdir;

fn camera_capture(dir: &Path, cameras: u32, camera_size: u32) {
    let o = SynthOptions { cameras, camera_size, ..SynthOptions::new(Preset::Dan, Scale::Small) };
    synth::synth(&o, dir).expect("synth with cameras");
}

#[test]
fn meshes_and_cameras_bake_into_a_character_whose_textures_match_the_true_ones() {
    let tmp = tempdir();
    let cap = tmp.path().join("dan-cams");
    camera_capture(&cap, 8, 512);
    assert!(
        cap.join("cameras/cameras.toml").is_file()
            && cap.join("cameras/cameras.txt").is_file()
            && cap.join("cameras/idle/0000/cam7.jpg").is_file()
    );
    let capture = Capture::load(&cap, &LoadOptions::default()).expect("capture loads");
    // Extraction against the true textures the synthetic capture keeps, per frame.
    let figures = inspect::extraction(&capture).expect("extracts").expect("a camera capture with true textures is measured");
    assert_eq!(figures.len(), capture.motions.iter().map(|m| m.frames.len()).sum::<usize>());
    for f in &figures {
        eprintln!("{} {}: {:.1} dB, {:.0}% seen", f.motion, f.frame, f.psnr_db, f.seen * 100.0);
        assert!(f.psnr_db >= 30.0, "{} frame {}: {:.1} dB over the texels seen", f.motion, f.frame, f.psnr_db);
        assert!(f.seen > 0.3, "{} frame {}: only {:.0}% of the texels seen", f.motion, f.frame, f.seen * 100.0);
    }
    // And it bakes into a character the player decodes and plays like one baked from textures.
    let out = tmp.path().join("site/characters/dan");
    bake(&capture, &out, &BakeOptions { texture_levels: vec![256, 128], ..BakeOptions::default() }).expect("bakes");
    let baked = inspect::Baked::open(&out).expect("opens");
    let manifest = std::fs::read(out.join("manifest.bin")).expect("manifest");
    let topology = std::fs::read(out.join(&baked.manifest.topology.path)).expect("topology");
    let ch = Character::load(&manifest, &topology, Limits::default()).expect("the player loads it");
    for (m, motion) in baked.manifest.motions.iter().enumerate() {
        for (k, r) in motion.geometry.iter().enumerate() {
            ch.decode_geometry(m, k, baked.chunk(r).expect("chunk")).expect("geometry decodes");
        }
        for (level, chunks) in motion.textures.iter().enumerate() {
            for r in chunks {
                assert!(!ch.texture_images(r, level, baked.chunk(r).expect("chunk")).expect("texture decodes").is_empty());
            }
        }
    }
    let server = crate::play::Server::start(&tmp.path().join("site"), "127.0.0.1:0".parse().expect("addr"));
    let source = HttpSource::new(
        BaseUrl::parse(&format!("http://{}/characters/dan/", server.addr)).expect("url"),
        &surfcast_play::ClientOptions { timeout: std::time::Duration::from_secs(10), ..Default::default() },
    )
    .expect("client");
    let config = SessionConfig {
        link: LinkConfig { bytes_per_s: 250_000.0, rtt_s: 0.05 },
        input: Input::Random { seed: 3 },
        duration_s: 20.0,
        stream: StreamConfig::default(),
    };
    let (report, _) = surfcast_play::run(source, &config).expect("plays");
    assert!(report.ttff_ms.is_some() && report.frames_played >= 490 && report.stalls == 0, "{report:?}");
    assert!(report.transition_latency_ms.count >= 3, "{report:?}");
}

#[test]
fn a_missing_or_wrongly_sized_camera_image_is_named() {
    let tmp = tempdir();
    let cap = tmp.path().join("dan-cams");
    camera_capture(&cap, 4, 128);
    let missing = cap.join("cameras/walk/0002/cam3.jpg");
    std::fs::remove_file(&missing).expect("remove");
    let e = format!("{:#}", Capture::load(&cap, &LoadOptions::default()).unwrap_err());
    assert!(e.contains("cameras/walk/0002/cam3.jpg") && e.contains("frame 2") && e.contains("walk"), "{e}");
    image::RgbImage::new(100, 80).save(&missing).expect("write");
    let e = format!("{:#}", Capture::load(&cap, &LoadOptions::default()).unwrap_err());
    assert!(e.contains("cam3.jpg") && e.contains("100x80") && e.contains("128x128"), "{e}");
}

#[test]
fn a_malformed_calibration_line_is_named() {
    let tmp = tempdir();
    let cap = tmp.path().join("dan-cams");
    camera_capture(&cap, 2, 128);
    // COLMAP's files are read when there is no cameras.toml.
    std::fs::remove_file(cap.join("cameras/cameras.toml")).expect("remove");
    assert!(Capture::load(&cap, &LoadOptions::default()).is_ok(), "COLMAP's text form loads");
    let images = cap.join("cameras/images.txt");
    let text = std::fs::read_to_string(&images).expect("read");
    std::fs::write(&images, text.replacen(" 1 cam0.jpg", " 9 cam0.jpg", 1)).expect("write");
    let e = format!("{:#}", Capture::load(&cap, &LoadOptions::default()).unwrap_err());
    assert!(e.contains("images.txt:") && e.contains("camera 9"), "{e}");
}
