//! `cargo xtask bench web`: the web player in headless Chromium on dan, roxanne and ballet at
//! paper scale, cold cache, 8 Mbit/s and 50 ms (CDP throttling), a scripted 60 s session each
//! (`tests/browser/bench.mjs`). Writes `target/bench/web/report.json`.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use anyhow::{Context, Result};

use crate::{bench_play, dist, run, surfcast_binary};

pub fn run_web_bench(root: &Path) -> Result<()> {
    let bin = surfcast_binary(root)?;
    let presets = ["dan", "roxanne", "ballet"];
    let site = bench_play::paper_site(root, &bin, &presets)?;
    dist::dist(root, &site)?;
    let tools = root.join("target/tools");
    let pw = tools.join("node_modules/playwright-core/index.mjs");
    if !pw.exists() {
        run(Command::new("npm").args(["install", "--no-audit", "--no-fund", "--silent", "--prefix"]).arg(&tools).arg(crate::browser::PLAYWRIGHT))?;
    }
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    let mut server = Command::new(&bin).args(["serve", "--addr", &format!("127.0.0.1:{port}"), "--root"]).arg(&site).env("RUST_LOG", "warn").stdout(Stdio::null()).stderr(Stdio::null()).spawn()?;
    for _ in 0..100 {
        if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = root.join("target/bench/web");
    std::fs::create_dir_all(&out)?;
    let report = out.join("report.json");
    println!("\nweb player benchmark: headless Chromium (SwiftShader WebGL2), cold cache, 8 Mbit/s, 50 ms, a scripted 60 s session each");
    let result = run(Command::new("node").arg(root.join("tests/browser/bench.mjs")).arg(format!("http://127.0.0.1:{port}")).arg(&report).args(presets).env("PLAYWRIGHT_CORE", &pw));
    let _ = server.kill();
    let _ = server.wait();
    result.context("the web benchmark")?;
    println!("targets: first frame <= 1500 ms including the player's download; 0 stalls; player work per frame median < 4 ms; ballet JS heap + wasm memory < 300 MB");
    println!("wrote {}", report.display());
    Ok(())
}
