//! `surfcast synth`, `bake` and `inspect`.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use surfcast_bake::TextureCodec;
use surfcast_bake::capture::LoadOptions;
use surfcast_bake::graph::transitions::Search;
use surfcast_bake::graph::{GraphOptions, Similarity};
use surfcast_bake::synth::{self, Preset, Scale, SynthOptions};
use surfcast_bake::{BakeOptions, Capture, inspect};

use crate::units::{parse_fraction, parse_noise};

/// A list of level sizes, `none` for none.
#[derive(Debug, Clone)]
struct Levels(Vec<u32>);

/// `--h264-levels`: sizes separated by commas, or `none`.
fn parse_levels(s: &str) -> Result<Levels, String> {
    if s.trim() == "none" {
        return Ok(Levels(Vec::new()));
    }
    s.split(',')
        .map(|p| p.trim().parse::<u32>().map_err(|_| format!("{p:?} is not a size (sizes like 1024,512 or none)")))
        .collect::<Result<_, _>>()
        .map(Levels)
}

/// `--av1-chroma`: a chroma format by its digits.
fn parse_chroma(s: &str) -> Result<surfcast_bake::Chroma, String> {
    match s.trim() {
        "420" => Ok(surfcast_bake::Chroma::Yuv420),
        "444" => Ok(surfcast_bake::Chroma::Yuv444),
        other => Err(format!("unknown chroma format {other:?} (420 or 444)")),
    }
}

/// `--texture-codec` and `--textures`: a codec by its name.
pub(crate) fn parse_codec(s: &str) -> Result<TextureCodec, String> {
    TextureCodec::from_name(s).ok_or_else(|| {
        let names: Vec<&str> = TextureCodec::ALL.iter().map(|c| c.name()).collect();
        format!("{s}: expected one of {}", names.join(", "))
    })
}

#[derive(clap::Args)]
pub(crate) struct SynthArgs {
    /// Which character: dan (8 motions), roxanne (10 motions) or ballet (9 dance segments).
    #[arg(long)]
    preset: Preset,
    /// small: a few frames per motion, ~1000 triangles, 256px textures (for tests);
    /// paper: the motions, frames and triangles of the paper's Table 1, 1024px textures.
    #[arg(long, default_value = "paper")]
    scale: Scale,
    /// Seed of every random choice (the output is identical for the same seed).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// JPEG quality of the written textures (1-100).
    #[arg(long, default_value_t = 90, value_parser = clap::value_parser!(u8).range(1..=100))]
    jpeg_quality: u8,
    /// Keep this share of each motion's frames (0 < F <= 1, at least 6): smaller captures of
    /// the same character, for measuring how bake time grows with frames.
    #[arg(long, default_value_t = 1.0, value_parser = parse_fraction)]
    frames_fraction: f32,
    /// Also render every frame from this many virtual cameras around the character (lit as
    /// captured) with their calibration, so that bake extracts the textures from them.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=64))]
    cameras: u32,
    /// Side of each camera image in pixels (default: the texture's size).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=8192))]
    camera_size: u32,
    /// Sensor noise of the camera images (standard deviation in 8-bit levels, new every frame),
    /// with a small per-frame calibration error: textures extracted from them change from frame
    /// to frame as a real capture's do.
    #[arg(long, default_value_t = 0.0, requires = "cameras", value_parser = parse_noise)]
    camera_noise: f32,
    /// Capture folder to write (replaced if it exists).
    #[arg(long)]
    out: PathBuf,
    /// Leave OUT alone if it already holds this generator's capture for these options.
    #[arg(long)]
    if_changed: bool,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(clap::Args)]
pub(crate) struct BakeArgs {
    /// Capture folder (with character.toml) or a .gltf / .glb file.
    capture: PathBuf,
    /// Baked character folder to write, e.g. SITE/characters/NAME (replaced atomically).
    #[arg(long)]
    out: PathBuf,
    /// Largest position error, in millimetres.
    #[arg(long, default_value_t = 0.5)]
    max_error_mm: f32,
    /// Frames per chunk (each chunk decodes on its own).
    #[arg(long, default_value_t = 16)]
    chunk_frames: u16,
    /// Longest side of each texture level, comma-separated; capped at the source size.
    #[arg(long, value_delimiter = ',', default_value = "1024,512,256")]
    texture_levels: Vec<u32>,
    /// JPEG quality of the texture levels (1-100). Without it, each level gets the lowest
    /// quality that reaches --texture-psnr-db on sampled frames.
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=100))]
    jpeg_quality: Option<u8>,
    /// Target texture PSNR in dB for the automatic quality choice (JPEG quality, AV1
    /// quantizer and chroma format, H.264 QP), per level on sampled frames, over the texels the
    /// mesh samples; a video level aims at most 1.5 dB under what its chroma format shows at all.
    #[arg(long, default_value_t = 38.5)]
    texture_psnr_db: f32,
    /// How per-frame textures are coded: av1 (each chunk one AV1 group of pictures, decoded by
    /// the browser's WebCodecs, plus the JPEG --fallback-levels) or jpeg (one JPEG per frame).
    #[arg(long, default_value = "av1", value_parser = parse_codec)]
    texture_codec: TextureCodec,
    /// Longest side of each JPEG level an AV1 bake adds for browsers without AV1 decoding.
    #[arg(long, value_delimiter = ',', default_value = "256")]
    fallback_levels: Vec<u32>,
    /// AV1 encoder speed, 0 (slowest, smallest) to 10 (fastest).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u8).range(0..=10))]
    av1_speed: u8,
    /// Chroma formats the AV1 levels may take: 420 (AV1 Main, which every browser engine and
    /// hardware decoder takes) or 444 (High, Chromium only); with both, each level takes the
    /// one that reaches the target in fewer bytes.
    #[arg(long, value_delimiter = ',', default_value = "420", value_parser = parse_chroma)]
    av1_chroma: Vec<surfcast_bake::Chroma>,
    /// Longest side of each H.264 level an AV1 bake adds beside its AV1 ladder, for browsers
    /// that decode H.264 but not AV1 (Safari without AV1 hardware), or `none`; by default the
    /// --texture-levels (every rung gets an H.264 variant).
    #[arg(long, value_parser = parse_levels)]
    h264_levels: Option<Levels>,
    /// How frames are compared to find transitions.
    #[arg(long, default_value = "vertex")]
    similarity: Similarity,
    /// Transitions kept per edge of the motion graph (at frames far enough apart).
    #[arg(long, default_value_t = 3)]
    transitions_per_edge: usize,
    /// Range of the blend's half window L, in frames: a transition blends 2L+1 frames.
    #[arg(long, value_delimiter = ',', num_args = 2, default_values_t = [2, 6])]
    half_window: Vec<usize>,
    /// A graph.xml to use instead of the capture's edges: its transitions are kept as given,
    /// edges without transitions get them computed.
    #[arg(long)]
    graph: Option<PathBuf>,
    /// Rate at which glTF clips are sampled, in frames per second (capture folders give their own).
    #[arg(long, default_value_t = 25.0)]
    fps: f32,
    /// No progress bars.
    #[arg(long, short)]
    quiet: bool,
    /// Print the stage timings as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// Keep FILE up to date with the stage under way and its count, as JSON
    /// (`{"stage": "textures", "done": 120, "total": 3301}`), for another program to show.
    #[arg(long, value_name = "FILE")]
    progress_file: Option<PathBuf>,
}

#[derive(clap::Args)]
pub(crate) struct InspectArgs {
    /// Baked character folder (with manifest.bin).
    dir: PathBuf,
    /// Emit one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// The capture the character was baked from: adds measured position error and texture PSNR.
    #[arg(long)]
    capture: Option<PathBuf>,
    /// Also measure geometry decoding speed on one core (frames per second, median of 5 runs).
    #[arg(long)]
    decode: bool,
    /// Write the capture's positions as bake reads them, with the character's grid, to FILE
    /// (needs --capture), for coding them with other codecs at the same error bound. All
    /// little-endian: u32s "SCCP", version 1, positions, chunk frames, motions, each motion's
    /// frames; f32s: the grid's origin (x, y, z) and step, then every coordinate (metres; x, y,
    /// z per position, frame after frame).
    #[arg(long, value_name = "FILE", requires = "capture")]
    positions: Option<PathBuf>,
}

/// `surfcast synth`.
pub(crate) fn synth(a: SynthArgs) -> Result<()> {
    let mut o = SynthOptions::new(a.preset, a.scale);
    o.seed = a.seed;
    o.jpeg_quality = a.jpeg_quality;
    o.frame_fraction = a.frames_fraction;
    o.cameras = a.cameras;
    o.camera_size = a.camera_size;
    o.camera_noise = a.camera_noise;
    o.progress = !a.quiet;
    if a.if_changed && synth::is_current(&o, &a.out) {
        eprintln!("{} is up to date", a.out.display());
        return Ok(());
    }
    let t = Instant::now();
    let r = synth::synth(&o, &a.out).with_context(|| format!("synth into {}", a.out.display()))?;
    eprintln!(
        "wrote {}: {} motions, {} frames, {} triangles, {} vertices, {}x{} textures in {:.1} s",
        a.out.display(),
        r.motions,
        r.frames,
        r.triangles,
        r.positions,
        r.texture_size,
        r.texture_size,
        t.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `surfcast bake`.
pub(crate) fn bake(a: BakeArgs) -> Result<()> {
    let t = Instant::now();
    surfcast_bake::progress::report_to(a.progress_file.as_deref());
    let load = LoadOptions { gltf_fps: a.fps, progress: !a.quiet };
    let mut capture = Capture::load(&a.capture, &load).with_context(|| format!("reading capture {}", a.capture.display()))?;
    if let Some(g) = &a.graph {
        let text = std::fs::read_to_string(g).with_context(|| format!("reading {}", g.display()))?;
        let names: Vec<&str> = capture.motions.iter().map(|m| m.name.as_str()).collect();
        let read = surfcast_bake::graph::xml::read(&text, g, &names)?;
        capture.graph = read.spec;
        if let Some(d) = read.default_motion {
            capture.default_motion = d;
        }
    }
    let reading = t.elapsed();
    let graph = GraphOptions {
        similarity: a.similarity,
        search: Search { min_half_window: a.half_window[0], max_half_window: a.half_window[1], per_edge: a.transitions_per_edge },
    };
    let options = BakeOptions {
        max_error_mm: a.max_error_mm,
        chunk_frames: a.chunk_frames,
        texture_levels: a.texture_levels,
        jpeg_quality: a.jpeg_quality,
        texture_psnr_db: a.texture_psnr_db,
        texture_codec: a.texture_codec,
        fallback_levels: a.fallback_levels,
        av1_speed: a.av1_speed,
        av1_chromas: a.av1_chroma,
        h264_levels: a.h264_levels.map(|l| l.0),
        graph,
        progress: !a.quiet,
    };
    let report = surfcast_bake::bake(&capture, &a.out, &options)
        .with_context(|| format!("baking {} into {}", a.capture.display(), a.out.display()))?;
    let mut stages = vec![("reading", reading)];
    stages.extend(report.stages.iter().copied());
    if a.json {
        let obj: serde_json::Map<String, serde_json::Value> =
            stages.iter().map(|(k, d)| (format!("{k}_s"), serde_json::json!(d.as_secs_f64()))).collect();
        println!(
            "{}",
            serde_json::json!({ "name": capture.name, "frames": capture.total_frames(), "stages": obj, "total_s": t.elapsed().as_secs_f64(), "jpeg_qualities": report.jpeg_qualities, "av1": av1_json(&report.av1), "h264": h264_json(&report.h264) })
        );
    } else {
        let times: Vec<String> = stages.iter().map(|(k, d)| format!("{k} {:.2} s", d.as_secs_f64())).collect();
        eprintln!(
            "baked '{}' ({} motions, {} frames) into {}: {}; total {:.2} s; JPEG quality per level {:?}{}{}",
            capture.name,
            capture.motions.len(),
            capture.total_frames(),
            a.out.display(),
            times.join(", "),
            t.elapsed().as_secs_f64(),
            report.jpeg_qualities,
            per_level(
                "AV1",
                report.av1.iter().map(|c| (format!("q{} {}", c.settings.quantizer, c.settings.chroma.name()), c.psnr_db, c.meets_target))
            ),
            per_level("H.264", report.h264.iter().map(|c| (format!("QP {}", c.qp), c.psnr_db, c.meets_target)))
        );
    }
    Ok(())
}

/// `surfcast inspect`.
pub(crate) fn inspect_cmd(a: InspectArgs) -> Result<()> {
    let baked = inspect::Baked::open(&a.dir).with_context(|| format!("opening {}", a.dir.display()))?;
    let mut report = inspect::report(&baked).context("measuring the character")?;
    if let Some(c) = &a.capture {
        // A glTF capture is sampled at the rate it was baked at.
        let load = LoadOptions { gltf_fps: baked.manifest.motions[0].fps, progress: false };
        let capture = Capture::load(c, &load).with_context(|| format!("reading capture {}", c.display()))?;
        inspect::compare(&baked, &capture, &mut report).with_context(|| format!("comparing with {}", c.display()))?;
        if let Some(out) = &a.positions {
            inspect::write_positions(&baked, &capture, out).with_context(|| format!("writing {}", out.display()))?;
        }
        report.extraction_psnr_db =
            inspect::extraction(&capture).with_context(|| format!("extracting the textures of {} again", c.display()))?;
    }
    if a.decode {
        inspect::decode_speed(&baked, &mut report).context("measuring decoding speed")?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_report(&report);
    }
    Ok(())
}

fn print_report(r: &inspect::Report) {
    println!(
        "{}: {} motions, {} frames, {} vertices ({} with UV seams), {} triangles",
        r.name,
        r.motions.len(),
        r.frames,
        r.vertices,
        r.render_vertices,
        r.triangles
    );
    for m in &r.motions {
        println!("  {:<16} {:>5} frames  {:>5.1} fps{}", m.name, m.frames, m.fps, if m.looping { "  loop" } else { "" });
    }
    println!("chunks: {} ({} frames each)", r.chunks, r.chunk_frames);
    let kb = |b: u64| b as f64 / 1024.0;
    println!(
        "bytes: manifest {:.1} KiB, topology {:.1} KiB, geometry {:.1} KiB, total {:.1} KiB",
        kb(r.bytes.manifest),
        kb(r.bytes.topology),
        kb(r.bytes.geometry),
        kb(r.bytes.total)
    );
    // Ladder by ladder (the first codec's, then a fallback's "SIDE-CODEC"), largest first.
    let mut levels: Vec<(&String, &u64)> = r.bytes.textures.iter().collect();
    levels.sort_by_key(|(level, _)| {
        let side: u32 = level.split('-').next().and_then(|s| s.parse().ok()).unwrap_or(0);
        (level.contains('-'), std::cmp::Reverse(side))
    });
    for (level, b) in levels {
        println!("  textures {level:>5}: {:.1} KiB ({:.1} KiB per frame)", kb(*b), r.texture_bytes_per_frame[level] / 1024.0);
    }
    for (((size, psnr), bits), codec) in
        r.texture_levels.iter().zip(&r.texture_displayed_psnr_db).zip(&r.texture_bits_per_s).zip(&r.texture_codecs)
    {
        if *psnr > 0.0 {
            println!(
                "  level {}x{} {codec}: {:.2} Mbit/s at the character's rate, displayed PSNR {psnr:.2} dB",
                size[0],
                size[1],
                f64::from(*bits) / 1e6
            );
        }
    }
    println!("geometry: {:.2} bits per vertex per frame", r.geometry_bpvf);
    if let Some(fps) = r.decode_frames_per_s {
        println!("decoding: {fps:.0} frames per second on one core");
    }
    if let (Some(max), Some(rms)) = (r.max_error_mm, r.rms_error_mm) {
        println!("position error against the capture: max {max:.3} mm, rms {rms:.3} mm");
    }
    if let Some(x) = &r.extraction_psnr_db {
        let mut db: Vec<f64> = x.iter().map(|e| e.psnr_db).collect();
        db.sort_by(f64::total_cmp);
        let secs: f64 = x.iter().map(|e| e.seconds).sum::<f64>() / x.len().max(1) as f64;
        println!(
            "texture extraction from the cameras: PSNR over the texels seen median {:.2} dB, worst {:.2} dB over {} frames; {:.2} s per frame",
            db[db.len() / 2],
            db[0],
            x.len(),
            secs
        );
    }
    let g = &r.graph;
    let transitions: usize = g.edges.iter().map(|e| e.transitions.len()).sum();
    println!("graph ({} similarity): {} edges, {transitions} transitions", g.similarity, g.edges.len());
    for e in &g.edges {
        let ts: Vec<String> = e
            .transitions
            .iter()
            .map(|t| format!("{}->{} L={} cost {:.4} smooth {:.2} (cut {:.2})", t.m, t.n, t.l, t.cost, t.smoothness, t.naive_smoothness))
            .collect();
        println!("  {:>14} -> {:<14} {}", e.from, e.to, ts.join("; "));
    }
    for p in &g.parametric {
        println!("  parametric {p}");
    }
    let s = &g.smoothness;
    println!(
        "smoothness: median {:.2}, worst {:.2} (naive cut: median {:.2}, worst {:.2}; 1.0 = as smooth as the capture)",
        s.median, s.worst, s.naive_median, s.naive_worst
    );
    let q = &g.responsiveness;
    println!(
        "responsiveness: frames from a request to a transition: k=1 mean {:.1} worst {}; default k mean {:.1} worst {}",
        q.k1_mean_frames, q.k1_worst_frames, q.default_mean_frames, q.default_worst_frames
    );
    if let Some(p) = &r.texture_psnr_db {
        for (level, db) in p {
            let min = r.texture_psnr_min_db.as_ref().and_then(|m| m.get(level)).copied().unwrap_or(f64::NAN);
            println!("texture PSNR {level:>5}: {db:.2} dB (worst frame {min:.2} dB)");
        }
    }
}

/// The H.264 settings per level, as bake's JSON report gives them.
fn h264_json(choices: &[surfcast_bake::h264::H264Choice]) -> serde_json::Value {
    choices
        .iter()
        .map(|c| serde_json::json!({ "qp": c.qp, "target_db": c.target_db, "psnr_db": c.psnr_db, "bytes_per_frame": c.bytes_per_frame, "meets_target": c.meets_target }))
        .collect()
}

/// The AV1 settings per level, as bake's JSON report gives them.
fn av1_json(choices: &[surfcast_bake::av1::Av1Choice]) -> serde_json::Value {
    choices
        .iter()
        .map(|c| {
            serde_json::json!({
                "quantizer": c.settings.quantizer,
                "target_db": c.target_db,
                "chroma": c.settings.chroma.name(),
                "speed": c.settings.speed,
                "psnr_db": c.psnr_db,
                "bytes_per_frame": c.bytes_per_frame,
                "meets_target": c.meets_target,
            })
        })
        .collect()
}

/// "; CODEC per level SETTINGS (PSNR dB), ..." for the bake's summary line ("" for none):
/// each level's (settings, PSNR, whether it meets the target).
fn per_level(codec: &str, levels: impl Iterator<Item = (String, f64, bool)>) -> String {
    let each: Vec<String> = levels
        .map(|(settings, psnr, meets)| format!("{settings} ({psnr:.1} dB{})", if meets { "" } else { ", below the target" }))
        .collect();
    if each.is_empty() { String::new() } else { format!("; {codec} per level {}", each.join(", ")) }
}
