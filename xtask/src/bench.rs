//! `cargo xtask bench [NAME] [--quick]`: the benchmarks behind the issues' targets. Each part
//! prints its figures next to their targets and writes `target/bench/NAME.json`; `cargo xtask
//! bench` runs every part and then writes the report, `bench/REPORT.md` with its plots (with
//! `--quick`: a small version into `target/bench/quick/`, leaving the real report alone). A part
//! that cannot run fails the whole run: the report is never written with a missing or old figure.
//!
//! Parts: `codec` (geometry rate against the error bound, decoding speed, texture levels),
//! `extract` (texture extraction from cameras against camera count and cameras blended),
//! `graph` (both similarity methods, k = 1 against the default, bake time against frames),
//! `play` (the headless player), `web` (the web player in Chromium), `server` (against nginx),
//! `scale-out` (the player streaming from a plain nginx).

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};
use serde_json::{Value, json};

use crate::{bench_extract, bench_play, bench_scale, bench_server, bench_web, output, report, surfcast_binary};

pub const PARTS: [&str; 7] = ["codec", "extract", "graph", "play", "web", "server", "scale-out"];

/// What every part gets: the command, where to work, whether to run small.
pub struct Ctx {
    pub root: PathBuf,
    pub bin: PathBuf,
    pub work: PathBuf,
    pub quick: bool,
}

impl Ctx {
    /// A synthetic capture (made again only when its options changed).
    pub fn capture(&self, preset: &str, scale: &str, fraction: Option<f32>) -> Result<PathBuf> {
        let name = match fraction {
            Some(f) => format!("{preset}-{scale}-{f}"),
            None => format!("{preset}-{scale}"),
        };
        let dir = self.work.join("captures").join(name);
        let mut cmd = Command::new(&self.bin);
        cmd.args(["synth", "--if-changed", "--preset", preset, "--scale", scale, "-q", "--out"]).arg(&dir);
        if let Some(f) = fraction {
            cmd.args(["--frames-fraction", &f.to_string()]);
        }
        crate::run(&mut cmd)?;
        Ok(dir)
    }

    pub fn inspect(&self, dir: &Path, capture: Option<&Path>) -> Result<Value> {
        let mut cmd = Command::new(&self.bin);
        cmd.arg("inspect").arg(dir).arg("--json");
        if let Some(c) = capture {
            cmd.arg("--capture").arg(c);
        }
        Ok(serde_json::from_str(&output(&mut cmd)?)?)
    }

    pub fn bake(&self, capture: &Path, out: &Path, extra: &[&str]) -> Result<Value> {
        let text = output(Command::new(&self.bin).arg("bake").arg(capture).arg("--out").arg(out).args(["-q", "--json"]).args(extra))?;
        Ok(serde_json::from_str(&text)?)
    }
}

pub fn run(root: &Path, args: &[String]) -> Result<()> {
    let quick = args.iter().any(|a| a == "--quick");
    let names: Vec<&String> = args.iter().filter(|a| !a.starts_with("--")).collect();
    let options: Vec<&String> = args.iter().filter(|a| a.starts_with("--") && *a != "--quick").collect();
    let usage = format!("usage: cargo xtask bench [{}] [--quick]", PARTS.join(" | "));
    if names.len() > 1 || names.iter().any(|n| !PARTS.contains(&n.as_str())) {
        bail!("{usage}");
    }
    if let Some(o) = options.first() {
        bail!("unknown option {o}; {usage}");
    }
    let ctx = Ctx { root: root.to_path_buf(), bin: surfcast_binary(root)?, work: root.join("target/bench"), quick };
    std::fs::create_dir_all(&ctx.work)?;
    let parts: Vec<&str> = match names.first() {
        Some(n) => vec![n.as_str()],
        None => PARTS.to_vec(),
    };
    let mut results = serde_json::Map::new();
    for part in &parts {
        let started = std::time::Instant::now();
        eprintln!("\n== bench {part}{} ==", if quick { " (quick)" } else { "" });
        let v = match *part {
            "codec" => codec(&ctx),
            "extract" => bench_extract::run(&ctx),
            "graph" => graph(&ctx),
            "play" => bench_play::run(&ctx),
            "web" => bench_web::run(&ctx),
            "server" => bench_server::run(&ctx),
            "scale-out" => bench_scale::run(&ctx),
            _ => unreachable!(),
        }
        .with_context(|| format!("bench {part}"))?;
        let path = ctx.work.join(format!("{part}{}.json", if quick { "-quick" } else { "" }));
        std::fs::write(&path, serde_json::to_string_pretty(&v)?).with_context(|| path.display().to_string())?;
        eprintln!("bench {part}: {:.0} s; figures in {}", started.elapsed().as_secs_f64(), path.display());
        results.insert(part.to_string(), v);
    }
    if names.is_empty() {
        let dir = if quick { ctx.work.join("quick") } else { root.join("bench") };
        report::write(&ctx, &dir, &results)?;
        println!("\nwrote {}", dir.join("REPORT.md").display());
    }
    Ok(())
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// Geometry rate against the error bound, decoding speed, texture levels (dan at paper scale),
/// and sydney, the real capture.
fn codec(ctx: &Ctx) -> Result<Value> {
    let dan = ctx.capture("dan", "paper", None)?;
    let bounds: &[&str] = if ctx.quick { &["0.5", "2"] } else { &["0.25", "0.5", "1", "2"] };
    let mut curve = Vec::new();
    for mm in bounds {
        let out = ctx.work.join(format!("baked/dan-geometry-{mm}"));
        ctx.bake(&dan, &out, &["--max-error-mm", mm, "--texture-levels", "64"])?;
        let r = ctx.inspect(&out, Some(&dan))?;
        println!(
            "geometry dan paper @ {mm} mm: {:.2} bits/vertex/frame (target <= 6 at 0.5 mm), max error {:.3} mm, rms {:.3} mm",
            f(&r["geometry_bpvf"]),
            f(&r["max_error_mm"]),
            f(&r["rms_error_mm"])
        );
        curve.push(json!({ "bound_mm": mm.parse::<f64>()?, "bpvf": r["geometry_bpvf"], "max_error_mm": r["max_error_mm"], "rms_error_mm": r["rms_error_mm"], "bytes": r["bytes"]["geometry"], "frames": r["frames"], "vertices": r["vertices"] }));
    }
    let mut chunking = Vec::new();
    if !ctx.quick {
        for cf in ["8", "16", "32"] {
            let out = ctx.work.join(format!("baked/dan-geometry-cf{cf}"));
            ctx.bake(&dan, &out, &["--chunk-frames", cf, "--texture-levels", "64"])?;
            let r = ctx.inspect(&out, None)?;
            println!("geometry dan paper @ 0.5 mm, {cf} frames per chunk: {:.2} bits/vertex/frame", f(&r["geometry_bpvf"]));
            chunking.push(json!({ "chunk_frames": cf.parse::<u32>()?, "bpvf": r["geometry_bpvf"] }));
        }
    }
    // Decoding speed on one core (median of 5 runs); in wasm, `bench web` measures it.
    let mut decode = serde_json::Map::new();
    let ballet = ctx.capture("ballet", if ctx.quick { "small" } else { "paper" }, None)?;
    for (name, c) in [("dan", &dan), ("ballet", &ballet)] {
        let out = ctx.work.join(format!("baked/{name}-decode"));
        ctx.bake(c, &out, &["--texture-levels", "64"])?;
        let r: Value = serde_json::from_str(&output(Command::new(&ctx.bin).arg("inspect").arg(&out).args(["--json", "--decode"]))?)?;
        println!(
            "decode {name} ({} vertices): {:.0} frames/s on one core, median of 5 runs (target >= 1000 for 5000 vertices)",
            r["vertices"],
            f(&r["decode_frames_per_s"])
        );
        decode.insert(name.into(), json!({ "vertices": r["vertices"], "frames_per_s": r["decode_frames_per_s"] }));
    }
    // Textures: both codecs at three PSNR targets, on the clean dan and on the capture-like dan
    // (its textures extracted from noisy cameras), every level against the capture.
    let textures = texture_codecs(ctx)?;
    let sydney_dir = ctx.root.join("../shared/data/sydney");
    let sydney = if sydney_dir.join("character.toml").exists() {
        let out = ctx.work.join("baked/sydney");
        ctx.bake(&sydney_dir, &out, &[])?;
        let r = ctx.inspect(&out, Some(&sydney_dir))?;
        println!(
            "sydney: max error {:.3} mm (bound 0.5), {:.2} bits/vertex/frame, texture PSNR {}",
            f(&r["max_error_mm"]),
            f(&r["geometry_bpvf"]),
            r["texture_psnr_db"]
        );
        json!({ "max_error_mm": r["max_error_mm"], "bpvf": r["geometry_bpvf"], "psnr_db": r["texture_psnr_db"], "total_bytes": r["bytes"]["total"], "frames": r["frames"], "vertices": r["vertices"] })
    } else {
        Value::Null
    };
    Ok(json!({ "geometry_curve": curve, "chunking": chunking, "decode_native": decode, "textures": textures, "sydney": sydney }))
}

/// Bytes per frame against PSNR for both texture codecs, every level: the clean dan at paper
/// scale and a quarter of the capture-like dan's frames (8 noisy cameras of 1024 pixels), each
/// baked with `--texture-codec C --texture-psnr-db T` and read back against its capture. The
/// ratio compares AV1 with JPEG at equal PSNR: AV1's bytes interpolated (log bytes, linear in
/// dB) at each JPEG point's PSNR.
fn texture_codecs(ctx: &Ctx) -> Result<Value> {
    let targets: &[&str] = if ctx.quick { &["40"] } else { &["38", "40", "42"] };
    let clean = ctx.capture("dan", "paper", None)?;
    let noisy = ctx.work.join("captures/dan-cameras-0.25");
    crate::run(
        Command::new(&ctx.bin)
            .args([
                "synth",
                "--if-changed",
                "-q",
                "--preset",
                "dan",
                "--scale",
                "paper",
                "--frames-fraction",
                "0.25",
                "--cameras",
                "8",
                "--camera-size",
                "1024",
                "--camera-noise",
                "3",
                "--out",
            ])
            .arg(&noisy),
    )?;
    let mut out = Vec::new();
    for (name, cap) in [("dan", &clean), ("dan-cameras", &noisy)] {
        let mut points: Vec<Value> = Vec::new();
        for codec in ["av1", "jpeg"] {
            for t in targets {
                let dir = ctx.work.join(format!("baked/textures-{name}-{codec}-{t}"));
                let b = ctx.bake(cap, &dir, &["--texture-codec", codec, "--texture-psnr-db", t])?;
                let r = ctx.inspect(&dir, Some(cap))?;
                // The ladder of this codec: AV1 levels are named by side, the JPEG fallback of
                // an AV1 bake by "side-jpeg" (left out here).
                for (level, db) in r["texture_psnr_db"].as_object().into_iter().flatten() {
                    let Ok(side) = level.parse::<u32>() else { continue };
                    let per_frame = f(&r["texture_bytes_per_frame"][level]);
                    println!(
                        "textures {name} {codec} @ {t} dB target, level {side}: {:.2} KiB per frame, PSNR {:.2} dB (worst frame {:.2})",
                        per_frame / 1024.0,
                        f(db),
                        f(&r["texture_psnr_min_db"][level])
                    );
                    points.push(json!({ "codec": codec, "target_db": t.parse::<f64>()?, "level": side, "bytes_per_frame": per_frame, "psnr_db": db, "psnr_min_db": r["texture_psnr_min_db"][level], "bake_s": b["stages"]["textures_s"], "total_bytes": r["bytes"]["total"] }));
                }
            }
        }
        // AV1 against JPEG at equal PSNR, per level, at each JPEG point of 38 dB or more.
        let mut ratios = Vec::new();
        let levels: std::collections::BTreeSet<u64> = points.iter().filter_map(|p| p["level"].as_u64()).collect();
        for level in levels {
            let curve = |codec: &str| -> Vec<(f64, f64)> {
                let mut c: Vec<(f64, f64)> = points
                    .iter()
                    .filter(|p| p["codec"] == codec && p["level"].as_u64() == Some(level))
                    .map(|p| (f(&p["psnr_db"]), f(&p["bytes_per_frame"])))
                    .collect();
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
                    ratios.push(json!({ "level": level, "psnr_db": db, "av1_bytes_per_frame": av1_bytes, "jpeg_bytes_per_frame": jpeg_bytes, "ratio": ratio }));
                }
            }
        }
        out.push(json!({ "character": name, "points": points, "equal_psnr": ratios }));
    }
    println!("targets: at equal PSNR (>= 38 dB) AV1 <= 1/4 of JPEG's bytes on the capture-like dan; clean dan <= 4 KiB per 1024 frame");
    Ok(Value::Array(out))
}

/// `y` at `x` on a curve of (x, y) points sorted by x, interpolating log y linearly; None
/// outside the curve (no extrapolation).
fn interpolate_log(curve: &[(f64, f64)], x: f64) -> Option<f64> {
    let i = curve.windows(2).position(|w| w[0].0 <= x && x <= w[1].0)?;
    let (a, b) = (curve[i], curve[i + 1]);
    let t = if b.0 > a.0 { (x - a.0) / (b.0 - a.0) } else { 0.0 };
    Some((a.1.ln() + t * (b.1.ln() - a.1.ln())).exp())
}

/// The motion graph with both similarity methods (smoothness, responsiveness at k = 1 and the
/// default k), and bake time against frames (ballet at three sizes).
fn graph(ctx: &Ctx) -> Result<Value> {
    let mut subjects: Vec<(String, PathBuf)> =
        vec![("dan".into(), ctx.capture("dan", "paper", None)?), ("roxanne".into(), ctx.capture("roxanne", "paper", None)?)];
    if !ctx.quick {
        subjects.push(("ballet".into(), ctx.capture("ballet", "paper", None)?));
    }
    let sydney = ctx.root.join("../shared/data/sydney");
    if sydney.join("character.toml").exists() {
        subjects.push(("sydney".into(), sydney));
    }
    let mut graphs = Vec::new();
    for (name, c) in &subjects {
        // The histogram method compares every pair of frames with an EMD: on ballet's 3301
        // frames that is hours, so ballet has the vertex method only.
        let methods: &[&str] = if name == "ballet" { &["vertex"] } else { &["vertex", "histogram"] };
        for method in methods {
            let out = ctx.work.join(format!("baked/{name}-graph-{method}"));
            let method = *method;
            let b = ctx.bake(c, &out, &["--similarity", method, "--texture-levels", "64", "--jpeg-quality", "50"])?;
            let r = ctx.inspect(&out, None)?;
            let (sm, rs) = (&r["graph"]["smoothness"], &r["graph"]["responsiveness"]);
            let (k1, dk) = (f(&rs["k1_mean_frames"]), f(&rs["default_mean_frames"]));
            println!(
                "graph {name} {method}: {:.2} s for {} frames; smoothness median {:.2} worst {:.2} (naive cut {:.2} / {:.2}; targets 2.0 / 4.0); responsiveness k=1 {k1:.1} frames, default k {dk:.1} ({:.0}% fewer; target 30% on dan)",
                f(&b["stages"]["graph_s"]),
                b["frames"],
                f(&sm["median"]),
                f(&sm["worst"]),
                f(&sm["naive_median"]),
                f(&sm["naive_worst"]),
                100.0 * (1.0 - dk / k1)
            );
            graphs.push(json!({ "character": name, "method": method, "graph_s": b["stages"]["graph_s"], "frames": b["frames"], "smoothness": sm, "responsiveness": rs }));
        }
    }
    // Bake time against frames: ballet at a quarter, half and all of the paper's frames (5, 10
    // and 20% with --quick), default options, one run each.
    let sizes: &[(&str, Option<f32>)] = if ctx.quick {
        &[("paper", Some(0.05)), ("paper", Some(0.1)), ("paper", Some(0.2))]
    } else {
        &[("paper", Some(0.25)), ("paper", Some(0.5)), ("paper", None)]
    };
    let mut bake_time = Vec::new();
    for &(scale, fraction) in sizes {
        let c = ctx.capture("ballet", scale, fraction)?;
        let b = ctx.bake(&c, &ctx.work.join("baked/ballet-bake-time"), &[])?;
        let s = &b["stages"];
        println!(
            "bake ballet {scale}{} ({} frames, one run): geometry {:.2} s, textures {:.2} s, graph {:.2} s, total {:.2} s (target < 300 s at paper scale)",
            fraction.map_or(String::new(), |f| format!(" x{f}")),
            b["frames"],
            f(&s["geometry_s"]),
            f(&s["textures_s"]),
            f(&s["graph_s"]),
            f(&b["total_s"])
        );
        bake_time.push(json!({ "frames": b["frames"], "stages": s, "total_s": b["total_s"] }));
    }
    Ok(json!({ "graphs": graphs, "bake_time_ballet": bake_time }))
}
