//! `cargo xtask bench play`: the headless player on dan, roxanne and ballet at the paper's
//! scale and on the capture-like dan (textures extracted from 8 noisy cameras), served by
//! `surfcast serve`, over modelled links (1.5 Mbit/s with 150 ms, 3 with 100, 8 with 50, 20 with
//! 30, 50 with 20), a seeded 120 s random session each, streamed on the AV1 ladder; on the JPEG
//! fallback at 8 Mbit/s (a browser without AV1); and downloaded whole (the paper's client) at 8
//! and 50 Mbit/s, side by side in one run. Each row gives the texture levels drawn and the
//! displayed PSNR, the figures a visitor sees.

use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result};
use serde_json::{Value, json};

use crate::{output, serve};

const PORT: u16 = 18092;
const SEED: &str = "7";
/// The manifest version `surfcast bake` writes now (bakes of older versions are made again).
const MANIFEST_VERSION: u16 = 4;
/// (bandwidth, round trip, whether the download-all client and the JPEG ladder run there too).
const LINKS: [(&str, &str, bool); 5] =
    [("1.5mbit", "150ms", false), ("3mbit", "100ms", false), ("8mbit", "50ms", true), ("20mbit", "30ms", false), ("50mbit", "20ms", true)];

/// The capture-like character: dan's paper capture seen by 8 cameras of 1024 pixels with sensor
/// noise (3 levels) and a per-frame calibration error; bake extracts its textures.
pub const CAMERA_DAN: &str = "dan-cameras";

/// The synth flags of a benchmark character.
fn synth_args(name: &str) -> Vec<&'static str> {
    match name {
        CAMERA_DAN => vec!["--preset", "dan", "--cameras", "8", "--camera-size", "1024", "--camera-noise", "3"],
        "dan" => vec!["--preset", "dan"],
        "roxanne" => vec!["--preset", "roxanne"],
        _ => vec!["--preset", "ballet"],
    }
}

/// The capture folder of a benchmark character.
pub fn capture_dir(work: &Path, name: &str) -> std::path::PathBuf {
    work.join("captures").join(if name == CAMERA_DAN { name.to_string() } else { format!("{name}-paper") })
}

/// The paper-scale characters baked into `target/bench/play/site` (again only when a capture
/// changed).
pub fn paper_site(root: &Path, bin: &Path, presets: &[&str]) -> Result<std::path::PathBuf> {
    let work = root.join("target/bench");
    let site = work.join("play/site");
    std::fs::create_dir_all(site.join("characters"))?;
    for preset in presets {
        let cap = capture_dir(&work, preset);
        crate::run(
            Command::new(bin).args(["synth", "--if-changed", "--scale", "paper", "-q"]).args(synth_args(preset)).arg("--out").arg(&cap),
        )?;
        let out = site.join("characters").join(preset);
        // Bake again only when the capture is newer than the bake, or the bake is of an older
        // manifest version than this build writes.
        let stamp = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
        let version = std::fs::read(out.join("manifest.bin")).ok().and_then(|m| m.get(4..6).map(|v| u16::from_le_bytes([v[0], v[1]])));
        if stamp(&out.join("manifest.bin")).is_none()
            || stamp(&cap.join("synth.stamp")) > stamp(&out.join("manifest.bin"))
            || version != Some(MANIFEST_VERSION)
        {
            crate::run(Command::new(bin).arg("bake").arg(&cap).arg("--out").arg(&out).arg("-q"))?;
        }
    }
    Ok(site)
}

pub fn run(ctx: &crate::bench::Ctx) -> Result<Value> {
    let (root, bin, work, quick) = (&ctx.root, &ctx.bin, &ctx.work, ctx.quick);
    let presets: &[&str] = if quick { &["dan", "roxanne"] } else { &["dan", "roxanne", "ballet", CAMERA_DAN] };
    let site = paper_site(root, bin, presets)?;
    let mut characters = serde_json::Map::new();
    for preset in presets {
        let r = ctx.inspect(&site.join("characters").join(preset), None)?;
        let levels: Vec<String> = r["bytes"]["textures"]
            .as_object()
            .into_iter()
            .flatten()
            .map(|(level, b)| format!("{level} {:.1} MB", b.as_f64().unwrap_or(f64::NAN) / 1e6))
            .collect();
        println!(
            "set {preset}: {:.1} MB in all (geometry {:.1} MB; textures by level: {}; target for ballet: <= 60 MB, the fallback included)",
            r["bytes"]["total"].as_f64().unwrap_or(f64::NAN) / 1e6,
            r["bytes"]["geometry"].as_f64().unwrap_or(f64::NAN) / 1e6,
            levels.join(", ")
        );
        characters.insert(preset.to_string(), r);
    }
    std::fs::create_dir_all(work.join("play"))?;
    let server = serve(bin, &site, PORT)?;
    let result = (|| -> Result<Vec<Value>> {
        let mut rows = Vec::new();
        for preset in presets {
            for (bandwidth, rtt, whole) in LINKS {
                for policy in if whole { &["stream", "stream-jpeg", "download-all"][..] } else { &["stream"][..] } {
                    let log = work.join("play").join(format!("{preset}-{bandwidth}-{policy}.log"));
                    let (policy_arg, textures) = match *policy {
                        "stream-jpeg" => ("stream", "jpeg"),
                        p => (p, "av1"),
                    };
                    let text = output(
                        Command::new(bin)
                            .args([
                                "play",
                                &format!("http://127.0.0.1:{PORT}/characters/{preset}/"),
                                "--bandwidth",
                                bandwidth,
                                "--rtt",
                                rtt,
                                "--random",
                                SEED,
                                "--duration",
                                "120s",
                                "--policy",
                                policy_arg,
                                "--textures",
                                textures,
                                "--json",
                                "--log",
                            ])
                            .arg(&log),
                    )?;
                    let r: Value = serde_json::from_str(&text).context("surfcast play --json")?;
                    // Seconds in hand over the session, from the log.
                    let buffered: Vec<Value> = std::fs::read_to_string(&log)?
                        .lines()
                        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
                        .filter(|v| v["log"] == "buffered")
                        .map(|v| json!([v["t"], v["seconds"]]))
                        .collect();
                    rows.push(json!({ "character": preset, "bandwidth": bandwidth, "rtt": rtt, "policy": policy, "report": r, "buffered": buffered }));
                }
            }
        }
        Ok(rows)
    })();
    drop(server);
    let rows = result?;
    println!("\nplayer benchmark: seeded 120 s random sessions (seed {SEED}), paper scale, surfcast play over a modelled link");
    println!(
        "{:<12} {:<7} {:<13} {:>9} {:>7} {:>9} {:>10} {:>10} {:>12} {:>12} {:>9} {:>6} {:>6} {:>8}  levels drawn",
        "char",
        "link",
        "policy",
        "ttff ms",
        "stalls",
        "stall ms",
        "MB",
        "peak MB",
        "trans mean",
        "ideal mean",
        "trans p95",
        "top %",
        "2nd+ %",
        "PSNR dB"
    );
    let f = |v: &Value, k: &str| v.get(k).and_then(Value::as_f64).unwrap_or(f64::NAN);
    for row in &rows {
        let r = &row["report"];
        let (top, second) = level_shares(&r["texture_level_histogram"]);
        println!(
            "{:<12} {:<7} {:<13} {:>9.0} {:>7} {:>9.0} {:>10.2} {:>10.2} {:>12.0} {:>12.0} {:>9.0} {:>6.1} {:>6.1} {:>8.2}  {}",
            row["character"].as_str().unwrap_or(""),
            row["bandwidth"].as_str().unwrap_or(""),
            row["policy"].as_str().unwrap_or(""),
            f(r, "ttff_ms"),
            r["stalls"],
            f(r, "stall_ms"),
            f(&r["bytes"], "total") / 1e6,
            f(r, "peak_cache_bytes") / 1e6,
            f(&r["transition_latency_ms"], "mean"),
            f(&r["ideal_transition_latency_ms"], "mean"),
            f(&r["transition_latency_ms"], "p95"),
            top,
            second,
            f(r, "displayed_texture_psnr_db"),
            r["texture_level_histogram"]
        );
    }
    println!(
        "targets (AV1 ladder): 0 stalls on every link; ttff <= 400 ms at 8 Mbit/s; dan, roxanne and ballet >= 98% of frames at the top level at 8 Mbit/s, >= 95% at 3 Mbit/s, >= 80% at 1.5 Mbit/s; ballet peak cache <= 256 MB; the ratio to download-all:"
    );
    for preset in presets {
        for (bandwidth, _, _) in LINKS.iter().filter(|l| l.2) {
            let pick = |policy: &str| {
                rows.iter()
                    .find(|r| r["character"] == *preset && r["bandwidth"] == *bandwidth && r["policy"] == policy)
                    .map(|r| f(&r["report"], "ttff_ms"))
            };
            if let (Some(s), Some(d)) = (pick("stream"), pick("download-all")) {
                println!("  {preset} {bandwidth}: ttff {s:.0} ms streamed vs {d:.0} ms downloading everything: {:.1}x sooner", d / s);
            }
        }
    }
    Ok(json!({ "seed": SEED, "session_s": 120, "characters": characters, "rows": rows }))
}

/// Percent of the frames drawn at the top level, and at the second level or better.
pub fn level_shares(histogram: &Value) -> (f64, f64) {
    let h: Vec<f64> = histogram.as_array().map(|a| a.iter().filter_map(Value::as_f64).collect()).unwrap_or_default();
    let n: f64 = h.iter().sum::<f64>().max(1.0);
    let top = h.first().copied().unwrap_or(0.0);
    (100.0 * top / n, 100.0 * (top + h.get(1).copied().unwrap_or(0.0)) / n)
}
