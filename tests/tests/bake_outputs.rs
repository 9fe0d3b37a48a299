use std::path::Path;

use surfcast_bake::capture::LoadOptions;
use surfcast_bake::synth::{self, Preset, Scale, SynthOptions};
use surfcast_bake::{BakeOptions, Capture, bake, inspect};
use surfcast_client::stream::{Character, ChunkError};
use surfcast_protocol::Limits;
use surfcast_protocol::manifest::MANIFEST_FILE;
use surfcast_tests::{morph_gltf, shared_data, tempdir, tiny_capture};

fn quick() -> BakeOptions {
    BakeOptions { texture_levels: vec![256, 128], ..BakeOptions::default() }
}

fn bake_and_measure(capture_path: &Path, out: &Path, options: &BakeOptions) -> inspect::Report {
    let capture = Capture::load(capture_path, &LoadOptions::default()).expect("capture loads");
    bake(&capture, out, options).expect("bakes");
    let baked = inspect::Baked::open(out).expect("opens");
    let mut report = inspect::report(&baked).expect("measures");
    inspect::compare(&baked, &capture, &mut report).expect("compares");
    report
}

#[test]
fn synth_dan_small_bakes_within_the_error_bound_and_the_texture_target() {
    let tmp = tempdir();
    let cap = tmp.path().join("dan");
    let r = synth::synth(&SynthOptions::new(Preset::Dan, Scale::Small), &cap).expect("synth");
    assert_eq!((r.motions, r.texture_size), (8, 256));
    let report = bake_and_measure(&cap, &tmp.path().join("site/characters/dan"), &quick());
    assert_eq!(report.motions.len(), 8);
    assert_eq!(report.frames, r.frames as u64);
    let max = report.max_error_mm.expect("measured");
    assert!(max <= 0.5 + 1e-3, "max error {max} mm");
    assert!(max > 0.05, "max error {max} mm is suspiciously small: is the capture compared at all?");
    let psnr = report.texture_psnr_db.expect("measured");
    // The JPEG fallback (4:4:4) reaches the 38.5 dB target; the video levels are 4:2:0, which
    // keeps this small saturated atlas's colour edges only to about 32 dB at 256, and aim 1.5 dB
    // under that.
    assert!(psnr["256-jpeg"] >= 38.0, "{psnr:?}");
    assert!(psnr["256"] >= 29.0 && psnr["256-h264"] >= 29.0, "{psnr:?}");
    // The AV1 ladder is AV1 Main (4:2:0), which every engine and hardware decoder takes; the
    // JPEG fallback follows it.
    let av1: Vec<&String> = report.texture_codecs.iter().filter(|c| c.starts_with("av01.")).collect();
    assert_eq!(av1.len(), 2, "{:?}", report.texture_codecs);
    assert!(av1.iter().all(|c| c.starts_with("av01.0.")), "{:?}", report.texture_codecs);
    assert_eq!(report.texture_codecs.last().map(String::as_str), Some("image/jpeg"));
    // Bits per vertex per frame: far under raw 96 bits, even with short small-scale motions.
    assert!(report.geometry_bpvf < 20.0, "{}", report.geometry_bpvf);
    // Every chunk's first frame is predicted from the rest pose the topology carries (the first
    // frame of the first motion): version 3 chunks, and within the bound (checked above).
    let baked = inspect::Baked::open(&tmp.path().join("site/characters/dan")).expect("opens");
    assert_eq!(baked.manifest.geometry.codec_version, 3);
    assert!(baked.topology.rest_pose.is_some(), "the topology has no rest pose");
    for c in baked.manifest.motions.iter().flat_map(|m| &m.geometry) {
        let h = surfcast_protocol::geometry::read_header(baked.chunk(c).expect("chunk")).expect("header");
        assert_eq!(h.version, 3);
    }
    let rest = baked.traversal().expect("the rest pose decodes");
    let capture = Capture::load(&cap, &LoadOptions::default()).expect("capture loads");
    let (q, mut metres) = (baked.quantizer(), Vec::new());
    q.dequantize(rest.rest_pose().expect("decoded"), &mut metres);
    let worst = capture.motions[0].frames[0]
        .iter()
        .zip(metres.chunks(3))
        .map(|(p, d)| (0..3).map(|a| (f64::from(p[a]) - f64::from(d[a])).powi(2)).sum::<f64>().sqrt())
        .fold(0.0, f64::max);
    assert!(worst <= 0.0005 * (1.0 + 1e-5), "the rest pose is {worst} m off the first frame");
}

#[test]
fn a_coarser_error_bound_gives_fewer_bits_and_stays_within_it() {
    let tmp = tempdir();
    let cap = tmp.path().join("rox");
    synth::synth(&SynthOptions::new(Preset::Roxanne, Scale::Small), &cap).expect("synth");
    let fine = bake_and_measure(&cap, &tmp.path().join("fine"), &quick());
    let coarse = bake_and_measure(&cap, &tmp.path().join("coarse"), &BakeOptions { max_error_mm: 2.0, ..quick() });
    // Four times the bound: at least a tenth fewer bits (a quarter, at the time of writing).
    assert!(coarse.geometry_bpvf < 0.9 * fine.geometry_bpvf, "{} vs {}", coarse.geometry_bpvf, fine.geometry_bpvf);
    assert!(coarse.max_error_mm.expect("measured") <= 2.0 + 1e-3);
}

#[test]
fn sydney_bakes_and_inspect_reports_its_error_within_the_bound() {
    let sydney = shared_data().join("sydney");
    let tmp = tempdir();
    let report = bake_and_measure(&sydney, &tmp.path().join("sydney"), &BakeOptions::default());
    assert_eq!((report.motions.len(), report.frames, report.vertices, report.triangles), (16, 198, 342, 679));
    assert!(report.render_vertices > report.vertices, "UV seams share positions");
    assert!(report.max_error_mm.expect("measured") <= 0.5 + 1e-3);
    // One shared texture, capped at its source size 308x193.
    assert_eq!(report.texture_levels[0], [308, 193]);
    assert!(report.texture_psnr_db.expect("measured")["308"] >= 38.0);
}

#[test]
fn rigged_figure_gltf_bakes_as_one_clip() {
    let gltf = shared_data().join("gltf/RiggedFigure/RiggedFigure.gltf");
    let tmp = tempdir();
    let report = bake_and_measure(&gltf, &tmp.path().join("rigged"), &quick());
    assert_eq!(report.motions.len(), 1, "19 unnamed animations over one time range are one clip");
    assert_eq!(report.frames, 32, "1.25 s at 25 fps");
    assert!(report.max_error_mm.expect("measured") <= 0.5 + 1e-3);
    // The figure stands on the floor about 1.5 m tall: skinning and node transforms are applied.
    let [lo, hi] = report.bounds_m;
    assert!((1.2..1.8).contains(&(hi[1] - lo[1])), "{lo:?}..{hi:?}");
}

#[test]
fn gltf_morph_targets_and_named_clips_are_sampled() {
    let tmp = tempdir();
    let path = morph_gltf(tmp.path());
    let c = Capture::load(&path, &LoadOptions { gltf_fps: 10.0, ..LoadOptions::default() }).expect("loads");
    let names: Vec<&str> = c.motions.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(names, ["morph", "lift"], "named animations are motions of their own");
    assert_eq!(c.motions[0].frames.len(), 11, "1 s at 10 fps, both ends");
    assert_eq!(c.motions[1].frames.len(), 5, "0.4 s at 10 fps");
    // Position 0 is the vertex the morph target moves: 0.5 m along z at full weight.
    let p0 = c.topology.position_of[0] as usize;
    let z: Vec<f32> = c.motions[0].frames.iter().map(|f| f[p0][2]).collect();
    assert!((z[0]).abs() < 1e-6 && (z[5] - 0.25).abs() < 1e-5 && (z[10] - 0.5).abs() < 1e-5, "{z:?}");
    // The lift moves every vertex up by the node's translation.
    let y_end: Vec<f32> = c.motions[1].frames[4].iter().map(|p| p[1]).collect();
    let y_start: Vec<f32> = c.motions[1].frames[0].iter().map(|p| p[1]).collect();
    assert!(y_end.iter().zip(&y_start).all(|(a, b)| (a - b - 1.0).abs() < 1e-5), "{y_start:?} -> {y_end:?}");
    // And it bakes.
    let report = bake_and_measure(&path, &tmp.path().join("tri"), &quick());
    assert_eq!(report.frames, 26 + 11, "25 fps by default");
}

#[test]
fn synth_is_deterministic_for_a_seed() {
    let tmp = tempdir();
    let a = tmp.path().join("a");
    let b = tmp.path().join("b");
    let opts = SynthOptions::new(Preset::Ballet, Scale::Small);
    synth::synth(&opts, &a).expect("synth");
    synth::synth(&opts, &b).expect("synth");
    for f in ["character.toml", "topology.obj", "motions/plie/0010.obj", "textures/fouette/0003.jpg"] {
        assert_eq!(std::fs::read(a.join(f)).expect("read"), std::fs::read(b.join(f)).expect("read"), "{f}");
    }
    let c = tmp.path().join("c");
    synth::synth(&SynthOptions { seed: 2, ..opts }, &c).expect("synth");
    assert_ne!(
        std::fs::read(a.join("motions/plie/0010.obj")).expect("read"),
        std::fs::read(c.join("motions/plie/0010.obj")).expect("read")
    );
}

#[test]
fn ballet_segments_start_and_end_in_the_neutral_pose() {
    let ch = synth::Character::new(&SynthOptions::new(Preset::Ballet, Scale::Paper));
    let neutral = synth::body::skin(&ch.mesh, &ch.skeleton, &synth::body::Pose::neutral());
    for m in 0..9 {
        let frames = if m == 8 { 365 } else { 367 };
        for f in [0, frames - 1] {
            let p = synth::body::skin(&ch.mesh, &ch.skeleton, &ch.pose(m, f));
            let worst = p.iter().zip(&neutral).map(|(a, b)| (*a - *b).length()).fold(0.0, f32::max);
            assert!(worst < 0.01, "segment {m} frame {f}: {worst} m from neutral");
        }
        // And in between it really dances.
        let mid = synth::body::skin(&ch.mesh, &ch.skeleton, &ch.pose(m, frames / 2));
        let moved = mid.iter().zip(&neutral).map(|(a, b)| (*a - *b).length()).fold(0.0, f32::max);
        assert!(moved > 0.1, "segment {m} barely moves: {moved} m");
    }
}

#[test]
fn paper_scale_presets_match_table_1() {
    for (preset, motions, frames, triangles) in
        [(Preset::Dan, 8, 254, 5330), (Preset::Roxanne, 10, 432, 4950), (Preset::Ballet, 9, 3301, 9996)]
    {
        let ch = synth::Character::new(&SynthOptions::new(preset, Scale::Paper));
        let (m, f) = ch.motion_counts();
        assert_eq!((m, f), (motions, frames), "{preset:?}");
        let t = ch.mesh.triangles.len() as f64;
        assert!((t / triangles as f64 - 1.0).abs() < 0.03, "{preset:?}: {t} triangles for {triangles}");
    }
}

#[test]
fn a_frame_fraction_shrinks_every_motion_and_names_itself_in_the_stamp() {
    let full = SynthOptions::new(Preset::Ballet, Scale::Paper);
    let quarter = SynthOptions { frame_fraction: 0.25, ..SynthOptions::new(Preset::Ballet, Scale::Paper) };
    let (m, f) = synth::Character::new(&quarter).motion_counts();
    assert_eq!(m, 9);
    assert!((f as f64 - 3301.0 / 4.0).abs() < 9.0, "{f} frames");
    // Paper-scale captures made before the option existed stay current.
    assert!(!synth::stamp(&full).contains("fraction"));
    assert!(synth::stamp(&quarter).contains("frame-fraction 0.25"));
}

#[test]
fn player_decodes_every_chunk_and_rejects_damaged_ones() {
    let tmp = tempdir();
    let cap = tmp.path().join("tiny");
    tiny_capture(&cap);
    let out = tmp.path().join("site/characters/tiny");
    let capture = Capture::load(&cap, &LoadOptions::default()).expect("loads");
    let report = bake(&capture, &out, &BakeOptions { chunk_frames: 2, ..quick() }).expect("bakes");
    let m = &report.manifest;
    let manifest = std::fs::read(out.join(MANIFEST_FILE)).expect("manifest");
    let topology = std::fs::read(out.join(&m.topology.path)).expect("topology");
    let ch = Character::load(&manifest, &topology, Limits::default()).expect("player loads");
    let geo_pack = std::fs::read(out.join(&m.packs[0].path)).expect("pack");
    let q = ch.quantizer();
    for (mi, mo) in m.motions.iter().enumerate() {
        for (ci, r) in mo.geometry.iter().enumerate() {
            let bytes = &geo_pack[r.offset as usize..(r.offset + u64::from(r.length)) as usize];
            let g = ch.decode_geometry(mi, ci, bytes).expect("decodes");
            for (k, frame) in g.positions.iter().enumerate() {
                let src = &capture.motions[mi].frames[g.first_frame as usize + k];
                for (p, s) in src.iter().enumerate() {
                    let d = (0..3).map(|a| (frame[p * 3 + a] - s[a]).powi(2)).sum::<f32>().sqrt();
                    assert!(d <= 0.0005 * 1.001 + q.step * 1e-3, "motion {mi} frame {k} position {p}: {d} m off");
                }
            }
            // Every truncation and every bit flip of a chunk is rejected before decoding.
            for len in 0..bytes.len() {
                assert!(matches!(ch.decode_geometry(mi, ci, &bytes[..len]), Err(ChunkError::Length { .. })));
            }
            for bit in 0..bytes.len() * 8 {
                let mut b = bytes.to_vec();
                b[bit / 8] ^= 1 << (bit % 8);
                assert!(matches!(ch.decode_geometry(mi, ci, &b), Err(ChunkError::Checksum { .. })), "bit {bit}");
            }
        }
    }
    let shared = m.textures.shared[0];
    let tex_pack = std::fs::read(out.join(&m.packs[1].path)).expect("pack");
    let bytes = &tex_pack[shared.offset as usize..(shared.offset + u64::from(shared.length)) as usize];
    let images = ch.texture_images(&shared, 0, bytes).expect("texture chunk");
    assert_eq!(images.len(), 1);
    assert!(images[0].starts_with(&[0xFF, 0xD8]));
    // A topology that is not the manifest's is refused.
    let mut bad = topology.clone();
    bad[20] ^= 1;
    assert!(Character::load(&manifest, &bad, Limits::default()).is_err());
    // So is one without the rest pose that version 3 chunks are predicted from, even where the
    // manifest names it.
    let mut plain = surfcast_protocol::Topology::decode(&topology, &Limits::default()).expect("decodes");
    plain.rest_pose = None;
    let plain = plain.encode().expect("encodes");
    let mut m2 = m.clone();
    m2.topology.length = plain.len() as u32;
    m2.topology.crc32 = surfcast_protocol::bytes::crc32(&plain);
    match Character::load(&m2.encode().expect("encodes"), &plain, Limits::default()) {
        Ok(_) => panic!("a version 3 character without a rest pose loaded"),
        Err(e) => assert!(e.to_string().contains("rest pose"), "{e}"),
    }
}

#[test]
fn catalog_lists_published_characters_and_never_the_one_being_written() {
    let tmp = tempdir();
    let cap = tmp.path().join("tiny");
    tiny_capture(&cap);
    let site = tmp.path().join("site");
    let capture = Capture::load(&cap, &LoadOptions::default()).expect("loads");
    bake(&capture, &site.join("characters/tiny"), &quick()).expect("bakes");
    // A half-written bake looks like this while it runs.
    let staging = site.join("characters").join(format!("{}tiny2-77", surfcast_bake::output::STAGING_PREFIX));
    std::fs::create_dir_all(&staging).expect("mkdir");
    std::fs::copy(site.join("characters/tiny").join(MANIFEST_FILE), staging.join(MANIFEST_FILE)).expect("copy");
    let (entries, skipped) = surfcast_server::scan(&site).expect("scan");
    assert!(skipped.is_empty(), "{skipped:?}");
    assert_eq!(entries.len(), 1);
    let e = &entries[0];
    assert_eq!((e.name.as_str(), e.frames, e.motions.clone()), ("tiny", 5, vec!["idle".to_string(), "wave".to_string()]));
    assert_eq!(e.manifest_url, "/characters/tiny/manifest.bin");
    // What a player may fetch: every file but the graph.xml exported for people.
    let on_disk: u64 = std::fs::read_dir(site.join("characters/tiny"))
        .expect("ls")
        .map(|f| f.expect("entry"))
        .filter(|f| f.file_name() != surfcast_bake::pipeline::GRAPH_XML)
        .map(|f| f.metadata().expect("meta").len())
        .sum();
    assert_eq!(e.total_bytes, on_disk);
}

#[test]
fn rebaking_is_byte_identical() {
    let tmp = tempdir();
    let cap = tmp.path().join("tiny");
    tiny_capture(&cap);
    let capture = Capture::load(&cap, &LoadOptions::default()).expect("loads");
    bake(&capture, &tmp.path().join("a"), &quick()).expect("bakes");
    bake(&capture, &tmp.path().join("b"), &quick()).expect("bakes");
    let names = |d: &Path| {
        let mut v: Vec<String> =
            std::fs::read_dir(d).expect("ls").map(|e| e.expect("e").file_name().to_string_lossy().into_owned()).collect();
        v.sort();
        v
    };
    assert_eq!(names(&tmp.path().join("a")), names(&tmp.path().join("b")));
    for n in names(&tmp.path().join("a")) {
        assert_eq!(
            std::fs::read(tmp.path().join("a").join(&n)).expect("a"),
            std::fs::read(tmp.path().join("b").join(&n)).expect("b"),
            "{n}"
        );
    }
}
