//! `cargo xtask bench web`: the web player in headless Chromium on dan, roxanne and ballet at
//! paper scale, cold cache, CDP throttling (`tests/browser/bench.mjs`): time to first frame over
//! cold loads at 8 Mbit/s 50 ms and 50 Mbit/s 20 ms, a scripted 60 s session each, the paper's
//! client (download everything first) for dan and roxanne, decoding speed in wasm, dan over
//! plain HTTP/1.1 against HTTPS + HTTP/2 side by side, the three.js example (dan alone over
//! cold loads; two characters in one scene over the scripted session), and sydney (the real
//! capture, where `../shared/data` has it) against its three.js peer: a glb of morph targets
//! behind nginx with gzip (`tests/browser/peer.mjs`).

use std::collections::BTreeMap;
use std::process::Command;

use anyhow::{Context, Result};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use xtask::dist::{self, PlayerBytes};
use xtask::process::{free_port, run as run_command};
use xtask::serve::{serve, serve_tls, test_certificate};
use xtask::tools::{PLAYWRIGHT, PUPPETEER, chromium, npm_tool, other_engines};

use crate::ctx::Ctx;
use crate::play::paper_site;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Web {
    /// Chromium's version line.
    pub browser: String,
    /// The scripted session's length.
    pub session_s: u32,
    pub player_download_bytes: PlayerBytes,
    pub rows: Vec<WebRow>,
    pub protocols: Protocols,
    /// The three.js example (absent from figures of builds before it).
    #[serde(default)]
    pub three: Option<Three>,
    /// sydney in the page against its three.js peer (absent without `../shared/data/sydney`).
    #[serde(default)]
    pub peer: Option<Peer>,
    /// The page in each engine behind one modelled link (empty in figures of builds before it).
    #[serde(default)]
    pub engines: Vec<EngineRow>,
    /// Four characters in three.html on one link, one behind the camera (absent without
    /// sydney's capture, and in `--quick`).
    #[serde(default)]
    pub cast: Option<WebCast>,
}

/// A cast in three.html (`bench.mjs`'s CAST): first frames over cold loads, a scripted session,
/// and the page's memory against the heaviest character alone.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct WebCast {
    pub characters: Vec<String>,
    pub behind: String,
    pub session_s: u32,
    /// Per cold load, each character's first frame (None: out of view, never drawn).
    pub first_frames_ms: Vec<Vec<Option<f64>>>,
    pub session: Vec<CastWebRow>,
    /// JS heap plus wasm memory at the end of the session.
    pub page_memory_bytes: f64,
    pub alone: CastAlone,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CastWebRow {
    pub character: String,
    pub weight: f64,
    pub ttff_ms: Option<f64>,
    pub stalls: u64,
    pub frames_played: u64,
    pub texture_level_histogram: Vec<u64>,
    pub displayed_texture_psnr_db: Option<f64>,
    pub requests: u64,
    pub fetches_after_first_chunk: u64,
    #[serde(flatten)]
    pub other: Map<String, Value>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CastAlone {
    pub character: String,
    pub page_memory_bytes: f64,
}

/// One character's scripted session in one engine (`tests/browser/bench-engines.mjs`): Chromium,
/// Firefox ESR and WebKitGTK behind the same modelled link, 8 Mbit/s 50 ms, cold.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EngineRow {
    pub engine: String,
    #[serde(default)]
    pub version: Option<String>,
    pub character: String,
    /// Why the session did not run (then the figures are absent).
    #[serde(default)]
    pub error: Option<String>,
    #[serde(default)]
    pub session_s: f64,
    #[serde(default)]
    pub ttff_ms: Option<f64>,
    #[serde(default)]
    pub stalls: u64,
    #[serde(default)]
    pub stall_ms: f64,
    #[serde(default)]
    pub frames_per_s: f64,
    #[serde(default)]
    pub top_level_share: f64,
    #[serde(default)]
    pub texture_codec: String,
    /// The codec strings of the ladder the page took, largest first.
    #[serde(default)]
    pub codec_strings: Vec<String>,
    #[serde(default)]
    pub texture_level_histogram: Vec<u64>,
    #[serde(default)]
    pub displayed_texture_psnr_db: Option<f64>,
    #[serde(default)]
    pub page_errors: Vec<String>,
    #[serde(flatten)]
    pub other: Map<String, Value>,
}

/// A character's first frame in the page and in its three.js peer, over cold loads.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Peer {
    pub character: String,
    pub ours: Spread,
    pub peer: Spread,
}

/// The peer's page and glb for the capture in `capture` (peer.mjs), with three.js and the glTF
/// loader beside them, in `dir`.
fn peer_site(ctx: &Ctx, capture: &std::path::Path, dir: &std::path::Path) -> Result<()> {
    run_command(Command::new("node").arg(ctx.root.join("tests/browser/peer.mjs")).arg(capture).arg(dir))?;
    xtask::dist::copy_three(&ctx.root, &dir.join("three"), &["loaders/GLTFLoader.js", "utils/BufferGeometryUtils.js"])?;
    Ok(())
}

/// The three.js example page: its first character alone, then two together.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Three {
    pub character: String,
    /// First frame on the page clock over cold loads, three.js itself answered locally.
    pub ttff_8mbit_ms: Spread,
    /// Of the same loads, the main thread's time in three.js's own start before the first
    /// frame: its evaluation, and `new WebGLRenderer` (absent from figures of builds before it).
    #[serde(default)]
    pub three_evaluation_ms: Option<Spread>,
    #[serde(default)]
    pub three_renderer_ms: Option<Spread>,
    pub pair: ThreePair,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ThreePair {
    pub session_s: u32,
    pub rows: Vec<ThreeRow>,
}

/// One character of the two in the scene, at the end of the session.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ThreeRow {
    pub character: String,
    pub ttff_ms: Option<f64>,
    pub stalls: u64,
    pub stall_ms: f64,
    pub frames_played: u64,
    pub texture_level_histogram: Vec<u64>,
    pub displayed_texture_psnr_db: Option<f64>,
    pub bytes: u64,
    pub backend: String,
}

/// Median, least and most of a figure over runs, and the runs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Spread {
    pub median: f64,
    pub min: f64,
    pub max: f64,
    pub runs: Vec<f64>,
}

/// One character in Chromium: its cold loads, and the page's `stats()` at the end of its
/// scripted session with what `bench.mjs` measured beside them.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct WebRow {
    pub character: String,
    pub ttff_8mbit_ms: Spread,
    pub ttff_50mbit_ms: Spread,
    /// The paper's client by link, for the characters `DOWNLOAD_ALL` names.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub download_all: Option<BTreeMap<String, DownloadAll>>,
    pub stalls: u64,
    pub stall_ms: f64,
    pub js_heap_bytes: Option<f64>,
    pub wasm_memory_bytes: Option<f64>,
    /// Geometry decoding in this browser's wasm.
    pub decode_frames_per_s: f64,
    pub texture_level_histogram: Vec<u64>,
    pub displayed_texture_psnr_db: Option<f64>,
    /// (seconds since the first frame, seconds of playback in hand).
    pub buffered_s_series: Vec<(f64, f64)>,
    /// The page's steps to its first frame at 8 Mbit/s (its marks and resource timings, ms on
    /// the page clock), medians over the cold loads, soonest first (absent from figures of
    /// builds before them).
    #[serde(default)]
    pub steps_8mbit_ms: BTreeMap<String, f64>,
    #[serde(flatten)]
    pub other: Map<String, Value>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct DownloadAll {
    pub ttff_ms: Option<f64>,
    #[serde(flatten)]
    pub other: Map<String, Value>,
}

/// The first character over plain HTTP/1.1 and over HTTPS + HTTP/2.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Protocols {
    pub character: String,
    pub rows: Vec<ProtocolRow>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ProtocolRow {
    pub way: String,
    /// The protocols the page's resource timings name for the character's files.
    pub next_hop_protocols: Vec<String>,
    pub ttff_8mbit_ms: Spread,
    pub stalls: u64,
    pub stall_ms: f64,
    /// The share of frames drawn at the top level.
    pub top_level_share: f64,
    #[serde(flatten)]
    pub other: Map<String, Value>,
}

fn read<T: DeserializeOwned>(path: &std::path::Path) -> Result<T> {
    let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
    serde_json::from_str(&text).with_context(|| format!("{}: not what bench.mjs writes", path.display()))
}

pub fn run(ctx: &Ctx) -> Result<Web> {
    let chromium = chromium(true)?;
    let presets: &[&str] = if ctx.quick { &["dan"] } else { &["dan", "roxanne", "ballet"] };
    let site = paper_site(ctx, presets)?;
    // sydney and its peer, where the real capture is at hand.
    let sydney = ctx.root.join("../shared/data/sydney");
    let peer = if sydney.join("character.toml").exists() {
        xtask::characters::bake_if_stale(&ctx.bin, &sydney, &site.join("characters/sydney"), &[])?;
        let dir = ctx.work.join("web/peer");
        peer_site(ctx, &sydney, &dir)?;
        let port = free_port()?;
        let server = format!(
            "  include /etc/nginx/mime.types;\n  default_type application/octet-stream;\n  gzip on;\n  gzip_types model/gltf-binary application/octet-stream text/javascript application/javascript;\n  server {{ listen 127.0.0.1:{port}; root {}; }}",
            dir.display()
        );
        crate::nginx::ensure_tools()?;
        Some((crate::nginx::Nginx::start(&ctx.work.join("web"), &server, port)?, port))
    } else {
        None
    };
    dist::dist(&ctx.root, &site)?;
    dist::add_probes(&ctx.root, &site)?;
    let pw = npm_tool(&ctx.root, PLAYWRIGHT, "playwright-core/index.mjs")?;
    let port = free_port()?;
    let server = serve(&ctx.bin, &site, port)?;
    // The same site over TLS (HTTP/2 by ALPN), for the side-by-side of the two protocols.
    let tls_port = free_port()?;
    let tls = test_certificate(&ctx.work.join("tls"))?;
    let tls_server = serve_tls(&ctx.bin, &site, tls_port, &tls)?;
    let out = ctx.work.join("web");
    std::fs::create_dir_all(&out)?;
    let rows = out.join("rows.json");
    println!("\nweb player benchmark: headless Chromium (SwiftShader WebGL2), cold cache, CDP throttling");
    let mut cmd = Command::new("node");
    cmd.arg(ctx.root.join("tests/browser/bench.mjs"))
        .arg(format!("http://127.0.0.1:{port}"))
        .arg(&rows)
        .args(presets)
        .env("PLAYWRIGHT_CORE", &pw)
        .env("CHROMIUM", &chromium)
        .env("HTTPS_SITE", format!("https://127.0.0.1:{tls_port}"))
        // Two characters in one scene: dan with roxanne (dan twice where the run has no other).
        .env("THREE", format!("{},{}", presets[0], presets.get(1).unwrap_or(&presets[0])));
    if let Some((_, port)) = &peer {
        cmd.env("PEER", format!("http://127.0.0.1:{port}/index.html")).env("PEER_CHARACTER", "sydney");
    }
    // The cast: dan, roxanne, ballet in view and sydney behind the camera, against ballet alone.
    let cast = !ctx.quick && crate::cast::complete(&site);
    if cast {
        let names: Vec<&str> = crate::cast::CAST.iter().map(|(c, _)| *c).collect();
        cmd.env("CAST", names.join(",")).env("BEHIND", "sydney").env("CAST_ALONE", "ballet");
    }
    if ctx.quick {
        cmd.env("COLD_LOADS", "2").env("SESSION_SECONDS", "20").env("DOWNLOAD_ALL", "dan");
    }
    let result = run_command(&mut cmd).context("the web benchmark");
    // Every engine behind the same modelled link, side by side.
    let engines = out.join("engines.json");
    let engine_result = result.and_then(|()| {
        other_engines(true)?;
        let puppeteer = npm_tool(&ctx.root, PUPPETEER, "puppeteer-core/lib/puppeteer/puppeteer-core.js")?;
        println!("\nthe page per engine: Chromium (headless, SwiftShader WebGL2; also with AV1 refused), Firefox ESR and WebKitGTK (headful on Xvfb), one modelled link of 8 Mbit/s and 50 ms");
        run_command(
            Command::new("xvfb-run")
                .args(["-a", "-s", "-screen 0 1280x1024x24", "node"])
                .arg(ctx.root.join("tests/browser/bench-engines.mjs"))
                .arg(format!("http://127.0.0.1:{port}"))
                .arg(&engines)
                .args(presets)
                .env("PLAYWRIGHT_CORE", &pw)
                .env("PUPPETEER_CORE", &puppeteer)
                .env("CHROMIUM", &chromium)
                // Chromium with AV1 refused too: the non-AV1 variant a browser without AV1 takes.
                .env("ENGINES", "chromium,chromium-no-av1,firefox,webkit")
                .env("SESSION_SECONDS", "20"),
        )
        .context("the web benchmark per engine")
    });
    let peered = peer.is_some();
    drop((server, tls_server, peer));
    engine_result?;
    println!(
        "targets: first frame <= 1500 ms at 8 Mbit/s including the player's download; 0 stalls; player work per frame median < 4 ms; ballet JS heap + wasm memory < 300 MB; three.js example: first frame <= 1000 ms, two characters 0 stalls; the adapter's download <= 150 KB"
    );
    let version = xtask::process::output(Command::new(&chromium).arg("--version")).unwrap_or_default();
    Ok(Web {
        browser: version.trim().to_string(),
        session_s: if ctx.quick { 20 } else { 60 },
        player_download_bytes: dist::player_bytes(&site)?,
        rows: read(&rows)?,
        protocols: read(&out.join("rows-protocols.json"))?,
        three: Some(read(&out.join("rows-three.json"))?),
        peer: if peered { Some(read(&out.join("rows-peer.json"))?) } else { None },
        engines: read(&engines)?,
        cast: if cast { Some(read(&out.join("rows-cast.json"))?) } else { None },
    })
}
