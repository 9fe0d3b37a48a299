//! `cargo xtask bench codec`: geometry rate against the error bound, decoding speed, and the
//! texture codecs' bytes against PSNR (dan at paper scale), and sydney, the real capture.

use std::collections::{BTreeMap, BTreeSet};
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use xtask::characters::{Cameras, Synth};
use xtask::process::output;

use crate::ctx::Ctx;
use crate::figures::Inspect;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Codec {
    pub geometry_curve: Vec<CurvePoint>,
    /// Every capture's geometry against the baseline, at the 0.5 mm bound.
    pub geometry: Vec<GeometryRow>,
    /// Bits per vertex per frame against frames per chunk (none with `--quick`).
    pub chunking: Vec<Chunking>,
    /// By character.
    pub decode_native: BTreeMap<String, NativeDecode>,
    pub textures: Vec<TextureCharacter>,
    /// None where `../shared/data/sydney` is not there.
    pub sydney: Option<Sydney>,
}

/// dan baked with one error bound.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CurvePoint {
    pub bound_mm: f64,
    pub bpvf: f64,
    /// The baseline on the same grid (its largest error is the bound too).
    pub baseline_bpvf: f64,
    pub max_error_mm: f64,
    pub rms_error_mm: f64,
    /// Geometry bytes.
    pub bytes: u64,
    pub frames: u64,
    pub vertices: u32,
}

/// One capture's geometry, baked at the 0.5 mm bound, against the baseline (`bench/baseline.mjs`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GeometryRow {
    pub character: String,
    pub vertices: u32,
    pub frames: u64,
    pub bpvf: f64,
    pub max_error_mm: f64,
    pub rms_error_mm: f64,
    /// The baseline on the character's own grid: the same largest error (0.5 mm).
    pub baseline_bpvf: f64,
    /// The baseline on a 1 mm grid (0.5 mm along each axis, 0.87 mm in space).
    pub baseline_1mm_bpvf: f64,
    /// The baseline without the frame differences, on the character's grid.
    pub baseline_whole_frames_bpvf: f64,
    /// The bake's geometry stage, seconds (both cores).
    pub bake_geometry_s: f64,
    /// Native decoding, one core, median of 5 runs.
    pub decode_frames_per_s: f64,
}

impl GeometryRow {
    pub fn ratio(&self) -> f64 {
        self.bpvf / self.baseline_bpvf
    }

    pub fn ratio_1mm(&self) -> f64 {
        self.bpvf / self.baseline_1mm_bpvf
    }
}

/// What `bench/baseline.mjs` prints.
#[derive(Debug, Clone, Deserialize)]
struct Baseline {
    bpvf: f64,
    whole_frames_bpvf: f64,
}

/// meshoptimizer from npm: the baseline's vertex codec.
const MESHOPTIMIZER: &str = "meshoptimizer@1.3.0";

/// The baseline on the positions `surfcast inspect --positions` wrote: on the character's grid,
/// or on a grid of `step_mm`.
fn baseline(ctx: &Ctx, positions: &Path, step_mm: Option<f64>) -> Result<Baseline> {
    let encoder = xtask::tools::npm_tool(&ctx.root, MESHOPTIMIZER, "meshoptimizer/meshopt_encoder.js")?;
    let mut cmd = Command::new("node");
    cmd.arg(ctx.root.join("bench/baseline.mjs")).arg(positions).env("MESHOPTIMIZER", encoder);
    if let Some(s) = step_mm {
        cmd.arg(s.to_string());
    }
    let text = output(&mut cmd)?;
    serde_json::from_str(&text).with_context(|| format!("bench/baseline.mjs {}: {text}", positions.display()))
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Chunking {
    pub chunk_frames: u32,
    pub bpvf: f64,
}

/// Native decoding speed on one core, median of 5 runs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct NativeDecode {
    pub vertices: u32,
    pub frames_per_s: f64,
}

/// One character's texture levels under both codecs at each PSNR target.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TextureCharacter {
    pub character: String,
    pub points: Vec<TexturePoint>,
    pub equal_psnr: Vec<EqualPsnr>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TexturePoint {
    pub codec: String,
    pub target_db: f64,
    /// The level's side.
    pub level: u32,
    pub bytes_per_frame: f64,
    pub psnr_db: f64,
    pub psnr_min_db: f64,
    pub bake_s: f64,
    pub total_bytes: u64,
}

/// AV1 against JPEG at one JPEG point's PSNR.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EqualPsnr {
    pub level: u32,
    pub psnr_db: f64,
    pub av1_bytes_per_frame: f64,
    pub jpeg_bytes_per_frame: f64,
    pub ratio: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Sydney {
    pub max_error_mm: f64,
    pub bpvf: f64,
    /// By level.
    pub psnr_db: BTreeMap<String, f64>,
    pub total_bytes: u64,
    pub frames: u64,
    pub vertices: u32,
}

/// A figure `inspect --capture` gives.
fn measured<T>(v: Option<T>, what: &str, dir: &Path) -> Result<T> {
    v.with_context(|| format!("surfcast inspect {} --capture gave no {what}", dir.display()))
}

pub fn run(ctx: &Ctx) -> Result<Codec> {
    let dan = ctx.capture(Synth::new("dan", "paper"))?;
    let bounds: &[&str] = if ctx.quick { &["0.5", "2"] } else { &["0.25", "0.5", "1", "2"] };
    let mut curve = Vec::new();
    for mm in bounds {
        let out = ctx.work.join(format!("baked/dan-geometry-{mm}"));
        ctx.bake(&dan, &out, &["--max-error-mm", mm, "--texture-levels", "64"])?;
        let positions = ctx.work.join(format!("baked/dan-geometry-{mm}.positions"));
        let r = ctx.inspect_with(&out, Some(&dan), &[OsStr::new("--positions"), positions.as_os_str()])?;
        let (max, rms) = (measured(r.max_error_mm, "max error", &out)?, measured(r.rms_error_mm, "RMS error", &out)?);
        let base = baseline(ctx, &positions, None)?;
        println!(
            "geometry dan paper @ {mm} mm: {:.2} bits/vertex/frame, baseline {:.2} ({:.3}x), max error {max:.3} mm, rms {rms:.3} mm",
            r.geometry_bpvf,
            base.bpvf,
            r.geometry_bpvf / base.bpvf
        );
        curve.push(CurvePoint {
            bound_mm: mm.parse()?,
            bpvf: r.geometry_bpvf,
            baseline_bpvf: base.bpvf,
            max_error_mm: max,
            rms_error_mm: rms,
            bytes: r.bytes.geometry,
            frames: r.frames,
            vertices: r.vertices,
        });
    }
    let mut chunking = Vec::new();
    if !ctx.quick {
        for cf in ["8", "16", "32"] {
            let out = ctx.work.join(format!("baked/dan-geometry-cf{cf}"));
            ctx.bake(&dan, &out, &["--chunk-frames", cf, "--texture-levels", "64"])?;
            let r = ctx.inspect(&out, None)?;
            println!("geometry dan paper @ 0.5 mm, {cf} frames per chunk: {:.2} bits/vertex/frame", r.geometry_bpvf);
            chunking.push(Chunking { chunk_frames: cf.parse()?, bpvf: r.geometry_bpvf });
        }
    }
    // Every capture against the baseline at 0.5 mm, with the bake's geometry time and native
    // decoding speed on one core (median of 5 runs; in wasm, `bench web` measures it).
    let mut captures: Vec<(String, PathBuf)> = Vec::new();
    for (preset, scale) in [("dan", "paper"), ("roxanne", "paper"), ("ballet", if ctx.quick { "small" } else { "paper" })] {
        captures.push((preset.to_string(), ctx.capture(Synth::new(preset, scale))?));
    }
    for (name, path) in [("sydney", "../shared/data/sydney"), ("RiggedFigure", "../shared/data/gltf/RiggedFigure/RiggedFigure.gltf")] {
        let path = ctx.root.join(path);
        if path.exists() {
            captures.push((name.to_string(), path));
        }
    }
    let mut geometry = Vec::new();
    let mut decode = BTreeMap::new();
    for (name, capture) in &captures {
        let out = ctx.work.join(format!("baked/{name}-geometry"));
        let positions = ctx.work.join(format!("baked/{name}-geometry.positions"));
        let b = ctx.bake(capture, &out, &["--texture-levels", "64"])?;
        let r = ctx.inspect_with(&out, Some(capture), &[OsStr::new("--decode"), OsStr::new("--positions"), positions.as_os_str()])?;
        let (same, mm1) = (baseline(ctx, &positions, None)?, baseline(ctx, &positions, Some(1.0))?);
        let row = GeometryRow {
            character: name.clone(),
            vertices: r.vertices,
            frames: r.frames,
            bpvf: r.geometry_bpvf,
            max_error_mm: measured(r.max_error_mm, "max error", &out)?,
            rms_error_mm: measured(r.rms_error_mm, "RMS error", &out)?,
            baseline_bpvf: same.bpvf,
            baseline_1mm_bpvf: mm1.bpvf,
            baseline_whole_frames_bpvf: same.whole_frames_bpvf,
            bake_geometry_s: b.stages.geometry_s,
            decode_frames_per_s: r.decode_frames_per_s.context("surfcast inspect --decode gave no decoding rate")?,
        };
        println!(
            "geometry {name} ({} vertices, {} frames): {:.2} bits/vertex/frame, baseline {:.2} on the same grid ({:.3}x), {:.2} on a 1 mm grid ({:.3}x), {:.2} without frame differences; max error {:.3} mm; geometry bake {:.1} s; decode {:.0} frames/s on one core",
            row.vertices,
            row.frames,
            row.bpvf,
            row.baseline_bpvf,
            row.ratio(),
            row.baseline_1mm_bpvf,
            row.ratio_1mm(),
            row.baseline_whole_frames_bpvf,
            row.max_error_mm,
            row.bake_geometry_s,
            row.decode_frames_per_s
        );
        decode.insert(name.clone(), NativeDecode { vertices: row.vertices, frames_per_s: row.decode_frames_per_s });
        geometry.push(row);
    }
    // Textures: both codecs at three PSNR targets (AV1 at a fourth, lower one), on the clean dan
    // and on the capture-like dan (its textures extracted from noisy cameras), every level
    // against the capture.
    let textures = texture_codecs(ctx)?;
    let sydney_dir = ctx.root.join("../shared/data/sydney");
    let sydney = if sydney_dir.join("character.toml").exists() {
        let out = ctx.work.join("baked/sydney");
        ctx.bake(&sydney_dir, &out, &[])?;
        let r = ctx.inspect(&out, Some(&sydney_dir))?;
        let s = Sydney {
            max_error_mm: measured(r.max_error_mm, "max error", &out)?,
            bpvf: r.geometry_bpvf,
            psnr_db: measured(r.texture_psnr_db, "texture PSNR", &out)?,
            total_bytes: r.bytes.total,
            frames: r.frames,
            vertices: r.vertices,
        };
        println!(
            "sydney: max error {:.3} mm (bound 0.5), {:.2} bits/vertex/frame, texture PSNR {}",
            s.max_error_mm,
            s.bpvf,
            serde_json::to_string(&s.psnr_db)?
        );
        Some(s)
    } else {
        None
    };
    Ok(Codec { geometry_curve: curve, geometry, chunking, decode_native: decode, textures, sydney })
}

/// The capture-like dan of the texture comparison: a quarter of dan's frames seen by 8 noisy
/// cameras of 1024 pixels.
pub fn noisy_dan() -> Synth {
    Synth::new("dan", "paper").fraction(0.25).cameras(Cameras { count: 8, size: 1024, noise: Some(3) })
}

/// Bytes per frame against PSNR for both texture codecs, every level: the clean dan at paper
/// scale and a quarter of the capture-like dan's frames (8 noisy cameras of 1024 pixels), each
/// baked with `--texture-codec C --texture-psnr-db T` and read back against its capture. The
/// ratio compares AV1 with JPEG at equal PSNR: AV1's bytes interpolated (log bytes, linear in
/// dB) at each JPEG point's PSNR.
fn texture_codecs(ctx: &Ctx) -> Result<Vec<TextureCharacter>> {
    // AV1 also at 37 dB: its search holds the worst frame of whole sampled chunks to the
    // target (JPEG's, the worst of five frames), so its mean lands near a dB above it, and
    // JPEG's 38 dB point would otherwise lie under AV1's curve.
    let targets = |codec: &str| -> &[&str] {
        match (ctx.quick, codec) {
            (true, _) => &["40"],
            (false, "av1") => &["37", "38", "40", "42"],
            (false, _) => &["38", "40", "42"],
        }
    };
    let clean = ctx.capture(Synth::new("dan", "paper"))?;
    let noisy = ctx.capture_in(noisy_dan(), "dan-cameras-0.25")?;
    let mut out = Vec::new();
    for (name, cap) in [("dan", &clean), ("dan-cameras", &noisy)] {
        let mut points = Vec::new();
        for codec in ["av1", "jpeg"] {
            for t in targets(codec) {
                let dir = ctx.work.join(format!("baked/textures-{name}-{codec}-{t}"));
                let b = ctx.bake(cap, &dir, &["--texture-codec", codec, "--texture-psnr-db", t])?;
                let r: Inspect = ctx.inspect(&dir, Some(cap))?;
                let psnr = measured(r.texture_psnr_db.as_ref(), "texture PSNR", &dir)?;
                let worst = measured(r.texture_psnr_min_db.as_ref(), "worst-frame texture PSNR", &dir)?;
                // The ladder of this codec: AV1 levels are named by side, the JPEG fallback of
                // an AV1 bake by "side-jpeg" (left out here).
                for (level, &db) in psnr {
                    let Ok(side) = level.parse::<u32>() else { continue };
                    let per_frame =
                        *r.texture_bytes_per_frame.get(level).with_context(|| format!("no bytes per frame of level {level}"))?;
                    let min = *worst.get(level).with_context(|| format!("no worst frame of level {level}"))?;
                    println!(
                        "textures {name} {codec} @ {t} dB target, level {side}: {:.2} KiB per frame, PSNR {db:.2} dB (worst frame {min:.2})",
                        per_frame / 1024.0,
                    );
                    points.push(TexturePoint {
                        codec: codec.into(),
                        target_db: t.parse()?,
                        level: side,
                        bytes_per_frame: per_frame,
                        psnr_db: db,
                        psnr_min_db: min,
                        bake_s: b.stages.textures_s,
                        total_bytes: r.bytes.total,
                    });
                }
            }
        }
        let ratios = equal_psnr(name, &points);
        out.push(TextureCharacter { character: name.into(), points, equal_psnr: ratios });
    }
    println!("targets: at equal PSNR (>= 38 dB) AV1 <= 1/4 of JPEG's bytes on the capture-like dan; clean dan <= 4 KiB per 1024 frame");
    Ok(out)
}

/// AV1 against JPEG at equal PSNR, per level, at each JPEG point of 38 dB or more.
fn equal_psnr(name: &str, points: &[TexturePoint]) -> Vec<EqualPsnr> {
    let mut ratios = Vec::new();
    let levels: BTreeSet<u32> = points.iter().map(|p| p.level).collect();
    for level in levels {
        let curve = |codec: &str| -> Vec<(f64, f64)> {
            let mut c: Vec<(f64, f64)> =
                points.iter().filter(|p| p.codec == codec && p.level == level).map(|p| (p.psnr_db, p.bytes_per_frame)).collect();
            c.sort_by(|a, b| a.0.total_cmp(&b.0));
            c
        };
        let av1 = curve("av1");
        for (db, jpeg_bytes) in curve("jpeg").into_iter().filter(|p| p.0 >= 38.0) {
            if let Some(av1_bytes) = interpolate_log(&av1, db) {
                let ratio = av1_bytes / jpeg_bytes;
                println!(
                    "textures {name} level {level} at {db:.2} dB: AV1 {:.2} KiB, JPEG {:.2} KiB per frame, ratio {ratio:.3}",
                    av1_bytes / 1024.0,
                    jpeg_bytes / 1024.0
                );
                ratios.push(EqualPsnr { level, psnr_db: db, av1_bytes_per_frame: av1_bytes, jpeg_bytes_per_frame: jpeg_bytes, ratio });
            }
        }
    }
    ratios
}

/// `y` at `x` on a curve of (x, y) points sorted by x, interpolating log y linearly; None
/// outside the curve (no extrapolation).
fn interpolate_log(curve: &[(f64, f64)], x: f64) -> Option<f64> {
    let i = curve.windows(2).position(|w| w[0].0 <= x && x <= w[1].0)?;
    let (a, b) = (curve[i], curve[i + 1]);
    let t = if b.0 > a.0 { (x - a.0) / (b.0 - a.0) } else { 0.0 };
    Some((a.1.ln() + t * (b.1.ln() - a.1.ln())).exp())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_is_linear_in_log_bytes_and_never_extrapolates() {
        let curve = [(38.0, 1000.0), (42.0, 4000.0)];
        let mid = interpolate_log(&curve, 40.0).expect("inside");
        assert!((mid - 2000.0).abs() < 1e-6, "{mid}");
        let end = interpolate_log(&curve, 38.0).expect("at the end");
        assert!((end - 1000.0).abs() < 1e-6, "{end}");
        assert_eq!(interpolate_log(&curve, 43.0), None);
        assert_eq!(interpolate_log(&curve[..1], 38.0), None);
    }
}
