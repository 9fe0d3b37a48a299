//! `cargo xtask bench web`: the web player in headless Chromium on dan, roxanne and ballet at
//! paper scale, cold cache, CDP throttling (`tests/browser/bench.mjs`): time to first frame over
//! cold loads at 8 Mbit/s 50 ms and 50 Mbit/s 20 ms, a scripted 60 s session each, the paper's
//! client (download everything first) for dan and roxanne, decoding speed in wasm, and dan over
//! plain HTTP/1.1 against HTTPS + HTTP/2 side by side.

use std::process::Command;

use anyhow::{Context, Result};
use serde_json::{Value, json};

use crate::bench::Ctx;
use crate::{bench_play, dist, free_port, npm_tool, serve};

pub fn run(ctx: &Ctx) -> Result<Value> {
    if !std::path::Path::new("/usr/bin/chromium").exists() {
        eprintln!("installing chromium (Debian) for the web benchmark");
        crate::run(Command::new("apt-get").args(["install", "-y", "-qq", "chromium"]))?;
    }
    let presets: &[&str] = if ctx.quick { &["dan"] } else { &["dan", "roxanne", "ballet"] };
    let site = bench_play::paper_site(&ctx.root, &ctx.bin, presets)?;
    dist::dist(&ctx.root, &site)?;
    let pw = npm_tool(&ctx.root, crate::browser::PLAYWRIGHT, "playwright-core/index.mjs")?;
    let port = free_port()?;
    let server = serve(&ctx.bin, &site, port)?;
    // The same site over TLS (HTTP/2 by ALPN), for the side-by-side of the two protocols.
    let tls_port = free_port()?;
    let tls = crate::test_certificate(&ctx.work.join("tls"))?;
    let tls_server = crate::serve_tls(&ctx.bin, &site, tls_port, &tls)?;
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
        .env("HTTPS_SITE", format!("https://127.0.0.1:{tls_port}"));
    if ctx.quick {
        cmd.env("COLD_LOADS", "2").env("SESSION_SECONDS", "20").env("DOWNLOAD_ALL", "dan");
    }
    let result = crate::run(&mut cmd);
    drop((server, tls_server));
    result.context("the web benchmark")?;
    println!(
        "targets: first frame <= 1500 ms at 8 Mbit/s including the player's download; 0 stalls; player work per frame median < 4 ms; ballet JS heap + wasm memory < 300 MB"
    );
    let protocols: Value = serde_json::from_str(&std::fs::read_to_string(out.join("rows-protocols.json"))?)?;
    let rows: Value = serde_json::from_str(&std::fs::read_to_string(&rows)?)?;
    let chromium = crate::output(Command::new("/usr/bin/chromium").arg("--version")).unwrap_or_default().trim().to_string();
    Ok(
        json!({ "browser": chromium, "session_s": if ctx.quick { 20 } else { 60 }, "player_download_bytes": dist::player_bytes(&site)?, "rows": rows, "protocols": protocols }),
    )
}
