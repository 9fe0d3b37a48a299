//! `cargo xtask bench`: measures what the issues set targets for, prints each figure next to
//! its target, and writes them all to `target/bench/report.json`. Timings are medians of
//! repeated runs where a run is short; long runs (whole bakes) are single and say so.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result};
use serde_json::{Value, json};

use crate::{output, surfcast_binary};

pub fn run(root: &Path, args: &[String]) -> Result<()> {
    let quick = args.iter().any(|a| a == "--quick");
    let bin = surfcast_binary(root)?;
    let work = root.join("target/bench");
    std::fs::create_dir_all(&work)?;
    let mut report = serde_json::Map::new();
    let mut lines = Vec::new();

    // Captures.
    let cap = |preset: &str, scale: &str| -> Result<std::path::PathBuf> {
        let dir = work.join("captures").join(format!("{preset}-{scale}"));
        crate::run(Command::new(&bin).args(["synth", "--if-changed", "--preset", preset, "--scale", scale, "-q", "--out"]).arg(&dir))?;
        Ok(dir)
    };
    let inspect = |dir: &Path, capture: &Path| -> Result<Value> {
        let text = output(Command::new(&bin).arg("inspect").arg(dir).arg("--json").arg("--capture").arg(capture))?;
        Ok(serde_json::from_str(&text)?)
    };
    let bake = |capture: &Path, out: &Path, extra: &[&str]| -> Result<Value> {
        let text = output(Command::new(&bin).arg("bake").arg(capture).arg("--out").arg(out).args(["-q", "--json"]).args(extra))?;
        Ok(serde_json::from_str(&text)?)
    };

    // 1. Geometry rate and error on dan at paper scale.
    let dan = cap("dan", "paper")?;
    let mut geo = serde_json::Map::new();
    for mm in ["0.5", "1.0"] {
        let out = work.join(format!("baked/dan-geometry-{mm}"));
        bake(&dan, &out, &["--max-error-mm", mm, "--texture-levels", "64"])?;
        let r = inspect(&out, &dan)?;
        lines.push(format!(
            "geometry dan paper @ {mm} mm: {:.2} bits/vertex/frame (target <= 6 at 0.5 mm), max error {:.3} mm, rms {:.3} mm, {} KiB for {} frames",
            r["geometry_bpvf"].as_f64().unwrap_or(f64::NAN),
            r["max_error_mm"].as_f64().unwrap_or(f64::NAN),
            r["rms_error_mm"].as_f64().unwrap_or(f64::NAN),
            r["bytes"]["geometry"].as_u64().unwrap_or(0) / 1024,
            r["frames"]
        ));
        geo.insert(format!("dan_{mm}mm"), json!({ "bpvf": r["geometry_bpvf"], "max_error_mm": r["max_error_mm"], "rms_error_mm": r["rms_error_mm"], "bytes": r["bytes"]["geometry"] }));
    }
    for cf in ["8", "32"] {
        let out = work.join(format!("baked/dan-geometry-cf{cf}"));
        bake(&dan, &out, &["--chunk-frames", cf, "--texture-levels", "64"])?;
        let r = inspect(&out, &dan)?;
        lines.push(format!("geometry dan paper @ 0.5 mm, {cf} frames per chunk: {:.2} bits/vertex/frame", r["geometry_bpvf"].as_f64().unwrap_or(f64::NAN)));
        geo.insert(format!("dan_0.5mm_chunk{cf}"), json!({ "bpvf": r["geometry_bpvf"] }));
    }
    report.insert("geometry".into(), Value::Object(geo));

    // 2. Decoding speed on one core: ballet's 5000-vertex mesh (its first segments, baked
    //    without textures) and dan's.
    let mut dec = serde_json::Map::new();
    let ballet_small_geometry = cap("ballet", if quick { "small" } else { "paper" })?;
    for (name, c) in [("ballet", &ballet_small_geometry), ("dan", &dan)] {
        let out = work.join(format!("baked/{name}-decode"));
        bake(c, &out, &["--texture-levels", "64"])?;
        let text = output(Command::new(&bin).arg("inspect").arg(&out).args(["--json", "--decode"]))?;
        let r: Value = serde_json::from_str(&text)?;
        lines.push(format!(
            "decode {name} ({} vertices): {:.0} frames/s on one core, median of 5 runs (target >= 1000 for 5000 vertices)",
            r["vertices"], r["decode_frames_per_s"].as_f64().unwrap_or(f64::NAN)
        ));
        dec.insert(name.into(), json!({ "vertices": r["vertices"], "frames_per_s": r["decode_frames_per_s"] }));
    }
    report.insert("decode".into(), Value::Object(dec));

    // 3. Textures: a full default bake of dan.
    let out = work.join("baked/dan");
    let b = bake(&dan, &out, &[])?;
    let r = inspect(&out, &dan)?;
    for (level, db) in r["texture_psnr_db"].as_object().into_iter().flatten() {
        lines.push(format!(
            "textures dan @ {level}: PSNR {:.2} dB (worst frame {:.2}; target >= 38 at the top level), {:.1} KiB per frame",
            db.as_f64().unwrap_or(f64::NAN),
            r["texture_psnr_min_db"][level].as_f64().unwrap_or(f64::NAN),
            r["texture_bytes_per_frame"][level].as_f64().unwrap_or(f64::NAN) / 1024.0
        ));
    }
    lines.push(format!("dan baked total: {:.1} MiB (the paper's client downloaded 39-51 MB before the first frame); JPEG quality per level {}", r["bytes"]["total"].as_f64().unwrap_or(0.0) / 1048576.0, b["jpeg_qualities"]));
    report.insert("textures".into(), json!({ "dan": { "psnr_db": r["texture_psnr_db"], "psnr_min_db": r["texture_psnr_min_db"], "bytes_per_frame": r["texture_bytes_per_frame"], "jpeg_qualities": b["jpeg_qualities"], "total_bytes": r["bytes"]["total"] } }));

    // 4. Bake time by stage, small and paper ballet.
    let mut times = serde_json::Map::new();
    let scales: &[&str] = if quick { &["small"] } else { &["small", "paper"] };
    for scale in scales {
        let t = Instant::now();
        let c = cap("ballet", scale)?;
        let synth_s = t.elapsed().as_secs_f64();
        let b = bake(&c, &work.join(format!("baked/ballet-{scale}")), &[])?;
        let s = &b["stages"];
        lines.push(format!(
            "bake ballet {scale} ({} frames, single run): reading {:.2} s, geometry {:.2} s (target < 30 s at paper scale), textures {:.2} s, writing {:.2} s, total {:.2} s (target < 300 s)",
            b["frames"],
            s["reading_s"].as_f64().unwrap_or(f64::NAN),
            s["geometry_s"].as_f64().unwrap_or(f64::NAN),
            s["textures_s"].as_f64().unwrap_or(f64::NAN),
            s["writing_s"].as_f64().unwrap_or(f64::NAN),
            b["total_s"].as_f64().unwrap_or(f64::NAN)
        ));
        times.insert(scale.to_string(), json!({ "frames": b["frames"], "stages": s, "total_s": b["total_s"], "synth_s_if_made_now": synth_s }));
    }
    report.insert("bake_time_ballet".into(), Value::Object(times));

    // 5. Motion graph: both similarity methods on every preset and sydney.
    let mut graphs = serde_json::Map::new();
    let sydney_dir = root.join("../shared/data/sydney");
    let mut subjects: Vec<(String, std::path::PathBuf)> = vec![("dan".into(), dan.clone()), ("roxanne".into(), cap("roxanne", "paper")?), ("ballet-small".into(), cap("ballet", "small")?)];
    if !quick {
        subjects.push(("ballet-paper".into(), cap("ballet", "paper")?));
    }
    if sydney_dir.exists() {
        subjects.push(("sydney".into(), sydney_dir.clone()));
    }
    for (name, c) in &subjects {
        for method in ["vertex", "histogram"] {
            let out = work.join(format!("baked/{name}-graph-{method}"));
            let b = bake(c, &out, &["--similarity", method, "--texture-levels", "64", "--jpeg-quality", "50"])?;
            let text = output(Command::new(&bin).arg("inspect").arg(&out).arg("--json"))?;
            let r: Value = serde_json::from_str(&text)?;
            let g = &r["graph"];
            let (sm, rs) = (&g["smoothness"], &g["responsiveness"]);
            let k1 = rs["k1_mean_frames"].as_f64().unwrap_or(f64::NAN);
            let dk = rs["default_mean_frames"].as_f64().unwrap_or(f64::NAN);
            lines.push(format!(
                "graph {name} {method}: {:.2} s for {} frames; smoothness median {:.2} worst {:.2} (naive cut {:.2} / {:.2}; targets 2.0 / 4.0); responsiveness k=1 {:.1} frames, k=3 {:.1} ({:.0}% fewer; target 30% on dan)",
                b["stages"]["graph_s"].as_f64().unwrap_or(f64::NAN),
                b["frames"],
                sm["median"].as_f64().unwrap_or(f64::NAN),
                sm["worst"].as_f64().unwrap_or(f64::NAN),
                sm["naive_median"].as_f64().unwrap_or(f64::NAN),
                sm["naive_worst"].as_f64().unwrap_or(f64::NAN),
                k1,
                dk,
                100.0 * (1.0 - dk / k1)
            ));
            graphs.insert(format!("{name}_{method}"), json!({ "graph_s": b["stages"]["graph_s"], "frames": b["frames"], "smoothness": sm, "responsiveness": rs }));
        }
    }
    report.insert("graph".into(), Value::Object(graphs));

    // 6. Sydney, the real capture.
    let sydney = root.join("../shared/data/sydney");
    if sydney.exists() {
        let out = work.join("baked/sydney");
        bake(&sydney, &out, &[])?;
        let r = inspect(&out, &sydney)?;
        lines.push(format!(
            "sydney: max error {:.3} mm (bound 0.5), {:.2} bits/vertex/frame, texture PSNR {}",
            r["max_error_mm"].as_f64().unwrap_or(f64::NAN),
            r["geometry_bpvf"].as_f64().unwrap_or(f64::NAN),
            r["texture_psnr_db"]
        ));
        report.insert("sydney".into(), json!({ "max_error_mm": r["max_error_mm"], "bpvf": r["geometry_bpvf"], "psnr_db": r["texture_psnr_db"], "total_bytes": r["bytes"]["total"] }));
    }

    println!("\nsurfcast benchmarks\n");
    for l in &lines {
        println!("  {l}");
    }
    let path = work.join("report.json");
    std::fs::write(&path, serde_json::to_string_pretty(&Value::Object(report))?).with_context(|| path.display().to_string())?;
    println!("\nfigures written to {}", path.display());
    Ok(())
}
