//! `cargo xtask bench play`: the headless player on dan, roxanne and ballet at the paper's
//! scale and on the capture-like dan (textures extracted from 8 noisy cameras), served by
//! `surfcast serve`, over modelled links (1.5 Mbit/s with 150 ms, 3 with 100, 8 with 50, 20 with
//! 30, 50 with 20), a seeded 120 s random session each, streamed on the AV1 ladder; on the H.264
//! ladder (a browser with WebCodecs but no AV1) and the JPEG fallback (one without WebCodecs) at
//! 8 and 50 Mbit/s; and downloaded whole (the paper's client) there too, side by side in one
//! run. Each row gives the texture levels drawn and the displayed PSNR, the figures a visitor sees. Then the cast: four characters on one link
//! ([`crate::cast`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use xtask::characters::{Cameras, Synth, bake_if_stale};
use xtask::process::output;
use xtask::serve::serve;

use crate::ctx::Ctx;
use crate::figures::{Inspect, Played, level_shares};

const PORT: u16 = 18092;
const SEED: &str = "7";
/// (bandwidth, round trip, whether the download-all client and the H.264 and JPEG ladders run
/// there too).
const LINKS: [(&str, &str, bool); 5] =
    [("1.5mbit", "150ms", false), ("3mbit", "100ms", false), ("8mbit", "50ms", true), ("20mbit", "30ms", false), ("50mbit", "20ms", true)];

/// The capture-like character: dan's paper capture seen by 8 cameras of 1024 pixels with sensor
/// noise (3 levels) and a per-frame calibration error; bake extracts its textures.
pub const CAMERA_DAN: &str = "dan-cameras";

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Play {
    pub seed: String,
    pub session_s: u32,
    /// What each character's set holds, by name.
    pub characters: BTreeMap<String, Inspect>,
    pub rows: Vec<PlayRow>,
    /// The cast on one link (not in `--quick`; absent where sydney's capture is not at hand).
    #[serde(default)]
    pub cast: Vec<crate::cast::CastRow>,
}

/// One session: a character on a link by a player.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PlayRow {
    pub character: String,
    pub bandwidth: String,
    pub rtt: String,
    /// `stream` (the AV1 ladder), `stream-h264` (the H.264 ladder), `stream-jpeg` (the JPEG
    /// fallback) or `download-all`.
    pub policy: String,
    pub report: Played,
    /// (seconds on the session's clock, seconds of playback in hand), from the log.
    pub buffered: Vec<(f64, f64)>,
}

impl Play {
    /// The session of `character` on `bandwidth` by `policy`.
    pub fn row(&self, character: &str, bandwidth: &str, policy: &str) -> Option<&PlayRow> {
        self.rows.iter().find(|x| x.character == character && x.bandwidth == bandwidth && x.policy == policy)
    }
}

/// The synth options of a benchmark character.
fn synth(name: &str) -> Synth {
    match name {
        CAMERA_DAN => Synth::new("dan", "paper").cameras(Cameras { count: 8, size: 1024, noise: Some(3) }),
        "dan" => Synth::new("dan", "paper"),
        "roxanne" => Synth::new("roxanne", "paper"),
        _ => Synth::new("ballet", "paper"),
    }
}

/// The capture folder of a benchmark character.
fn capture_dir(work: &Path, name: &str) -> PathBuf {
    work.join("captures").join(if name == CAMERA_DAN { name.to_string() } else { format!("{name}-paper") })
}

/// The paper-scale characters baked into `target/bench/play/site` (again only when stale).
pub fn paper_site(ctx: &Ctx, presets: &[&str]) -> Result<PathBuf> {
    let site = ctx.work.join("play/site");
    std::fs::create_dir_all(site.join("characters"))?;
    for preset in presets {
        let cap = capture_dir(&ctx.work, preset);
        synth(preset).make(&ctx.bin, &cap, true)?;
        bake_if_stale(&ctx.bin, &cap, &site.join("characters").join(preset), &[])?;
    }
    Ok(site)
}

/// The texture ladder (`surfcast play --textures`) a row's policy streams: `stream` the AV1
/// ladder, `stream-h264` the H.264 one, `stream-jpeg` the JPEG fallback; None for
/// `download-all`.
pub fn streamed_ladder(policy: &str) -> Option<&'static str> {
    match policy {
        "stream" => Some("av1"),
        "stream-h264" => Some("h264"),
        "stream-jpeg" => Some("jpeg"),
        _ => None,
    }
}

/// One seeded session of `preset` over a link, and seconds in hand over it from its log.
fn session(ctx: &Ctx, preset: &str, (bandwidth, rtt): (&str, &str), policy: &str) -> Result<PlayRow> {
    let log = ctx.work.join("play").join(format!("{preset}-{bandwidth}-{policy}.log"));
    let (policy_arg, textures) = streamed_ladder(policy).map_or((policy, "av1"), |ladder| ("stream", ladder));
    let url = format!("http://127.0.0.1:{PORT}/characters/{preset}/");
    let text = output(
        Command::new(&ctx.bin)
            .args(["play", &url, "--bandwidth", bandwidth, "--rtt", rtt, "--random", SEED, "--duration", "120s"])
            .args(["--policy", policy_arg, "--textures", textures, "--json", "--log"])
            .arg(&log),
    )?;
    let report: Played = serde_json::from_str(&text).context("surfcast play --json")?;
    #[derive(Deserialize)]
    struct Line {
        log: String,
        #[serde(default)]
        t: f64,
        #[serde(default)]
        seconds: f64,
    }
    let mut buffered = Vec::new();
    for (i, l) in std::fs::read_to_string(&log)?.lines().enumerate() {
        let line: Line = serde_json::from_str(l).with_context(|| format!("{} line {}", log.display(), i + 1))?;
        if line.log == "buffered" {
            buffered.push((line.t, line.seconds));
        }
    }
    Ok(PlayRow { character: preset.into(), bandwidth: bandwidth.into(), rtt: rtt.into(), policy: policy.into(), report, buffered })
}

pub fn run(ctx: &Ctx) -> Result<Play> {
    let presets: &[&str] = if ctx.quick { &["dan", "roxanne"] } else { &["dan", "roxanne", "ballet", CAMERA_DAN] };
    let site = paper_site(ctx, presets)?;
    let mut characters = BTreeMap::new();
    for preset in presets {
        let r = ctx.inspect(&site.join("characters").join(preset), None)?;
        let levels: Vec<String> = r.bytes.textures.iter().map(|(level, b)| format!("{level} {:.1} MB", *b as f64 / 1e6)).collect();
        println!(
            "set {preset}: {:.1} MB in all (geometry {:.1} MB; textures by level: {}; target for ballet: <= 100 MB, every variant included)",
            r.bytes.total as f64 / 1e6,
            r.bytes.geometry as f64 / 1e6,
            levels.join(", ")
        );
        characters.insert(preset.to_string(), r);
    }
    std::fs::create_dir_all(ctx.work.join("play"))?;
    // The cast's fourth character: sydney, the real capture.
    let sydney = ctx.root.join("../shared/data/sydney");
    if !ctx.quick && sydney.join("character.toml").exists() {
        bake_if_stale(&ctx.bin, &sydney, &site.join("characters/sydney"), &[])?;
    }
    let server = serve(&ctx.bin, &site, PORT)?;
    let result = (|| -> Result<(Vec<PlayRow>, Vec<crate::cast::CastRow>)> {
        let mut rows = Vec::new();
        for preset in presets {
            for (bandwidth, rtt, whole) in LINKS {
                for policy in if whole { &["stream", "stream-h264", "stream-jpeg", "download-all"][..] } else { &["stream"][..] } {
                    rows.push(session(ctx, preset, (bandwidth, rtt), policy)?);
                }
            }
        }
        let cast = if !ctx.quick && crate::cast::complete(&site) { crate::cast::run(ctx, PORT, SEED)? } else { Vec::new() };
        Ok((rows, cast))
    })();
    drop(server);
    let (rows, cast) = result?;
    let play = Play { seed: SEED.into(), session_s: 120, characters, rows, cast };
    print_table(&play, presets);
    Ok(play)
}

fn print_table(play: &Play, presets: &[&str]) {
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
    for row in &play.rows {
        let r = &row.report;
        let (top, second) = level_shares(&r.texture_level_histogram);
        println!(
            "{:<12} {:<7} {:<13} {:>9.0} {:>7} {:>9.0} {:>10.2} {:>10.2} {:>12.0} {:>12.0} {:>9.0} {:>6.1} {:>6.1} {:>8.2}  {:?}",
            row.character,
            row.bandwidth,
            row.policy,
            r.ttff_ms.unwrap_or(f64::NAN),
            r.stalls,
            r.stall_ms,
            r.bytes.total as f64 / 1e6,
            r.peak_cache_bytes as f64 / 1e6,
            r.transition_latency_ms.mean,
            r.ideal_transition_latency_ms.mean,
            r.transition_latency_ms.p95,
            top,
            second,
            r.displayed_texture_psnr_db.unwrap_or(f64::NAN),
            r.texture_level_histogram
        );
    }
    println!(
        "targets (AV1 ladder): 0 stalls on every link; ttff <= 400 ms at 8 Mbit/s; dan, roxanne and ballet >= 98% of frames at the top level at 8 Mbit/s, >= 95% at 3 Mbit/s, >= 80% at 1.5 Mbit/s; ballet peak cache <= 256 MB; the ratio to download-all:"
    );
    for preset in presets {
        for (bandwidth, _, _) in LINKS.iter().filter(|l| l.2) {
            let ttff = |policy: &str| play.row(preset, bandwidth, policy).and_then(|r| r.report.ttff_ms);
            if let (Some(s), Some(d)) = (ttff("stream"), ttff("download-all")) {
                println!("  {preset} {bandwidth}: ttff {s:.0} ms streamed vs {d:.0} ms downloading everything: {:.1}x sooner", d / s);
            }
        }
    }
}
