//! `cargo xtask bench web`: the web player in headless Chromium on dan, roxanne and ballet at
//! paper scale, cold cache, 8 Mbit/s and 50 ms (CDP throttling), a scripted 60 s session each
//! (`tests/browser/bench.mjs`). Writes `target/bench/web/report.json`.

use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result};

use crate::{bench_play, dist, free_port, npm_tool, run, serve, surfcast_binary};

pub fn run_web_bench(root: &Path) -> Result<()> {
    let bin = surfcast_binary(root)?;
    let presets = ["dan", "roxanne", "ballet"];
    let site = bench_play::paper_site(root, &bin, &presets)?;
    dist::dist(root, &site)?;
    let pw = npm_tool(root, crate::browser::PLAYWRIGHT, "playwright-core/index.mjs")?;
    let port = free_port()?;
    let server = serve(&bin, &site, port)?;
    let out = root.join("target/bench/web");
    std::fs::create_dir_all(&out)?;
    let report = out.join("report.json");
    println!("\nweb player benchmark: headless Chromium (SwiftShader WebGL2), cold cache, 8 Mbit/s, 50 ms, a scripted 60 s session each");
    let result = run(Command::new("node").arg(root.join("tests/browser/bench.mjs")).arg(format!("http://127.0.0.1:{port}")).arg(&report).args(presets).env("PLAYWRIGHT_CORE", &pw));
    drop(server);
    result.context("the web benchmark")?;
    println!("targets: first frame <= 1500 ms including the player's download; 0 stalls; player work per frame median < 4 ms; ballet JS heap + wasm memory < 300 MB");
    println!("wrote {}", report.display());
    Ok(())
}
