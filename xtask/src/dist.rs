//! `cargo xtask dist [--site DIR]`: the web player. Builds `surfcast-client` for wasm32 with the
//! size-tuned `wasm` profile, runs wasm-bindgen (installed under `target/tools` at the version
//! Cargo.lock pins) and wasm-opt (npm's binaryen, under `target/tools`), copies the page from
//! `static/`, and precompresses the text and wasm files (gzip and brotli) for the server.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

use crate::{cargo, ensure_wasm_target, output, run};

/// wasm-bindgen's version in Cargo.lock (the CLI must match it).
fn bindgen_version(root: &Path) -> Result<String> {
    let lock = std::fs::read_to_string(root.join("Cargo.lock"))?;
    let mut lines = lock.lines();
    while let Some(l) = lines.next() {
        if l.trim() == "name = \"wasm-bindgen\"" {
            if let Some(v) = lines.next().and_then(|v| v.trim().strip_prefix("version = \"")).and_then(|v| v.strip_suffix('"')) {
                return Ok(v.to_string());
            }
        }
    }
    bail!("Cargo.lock has no wasm-bindgen")
}

/// wasm-bindgen-cli at the pinned version, installed once under target/tools.
fn wasm_bindgen(root: &Path) -> Result<PathBuf> {
    let version = bindgen_version(root)?;
    let tools = root.join("target/tools");
    let bin = tools.join("bin/wasm-bindgen");
    let have = output(Command::new(&bin).arg("--version")).unwrap_or_default();
    if !have.contains(&version) {
        eprintln!("installing wasm-bindgen-cli {version} into {} (once; a few minutes)", tools.display());
        run(cargo().args(["install", "wasm-bindgen-cli", "--version", &version, "--root"]).arg(&tools))?;
    }
    Ok(bin)
}

/// npm's binaryen (Debian's wasm-opt writes modules that fail to load), installed once.
fn wasm_opt(root: &Path) -> Result<PathBuf> {
    crate::npm_tool(root, "binaryen@132", ".bin/wasm-opt")
}

fn compress(path: &Path) -> Result<(u64, u64, u64)> {
    let data = std::fs::read(path)?;
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    gz.write_all(&data)?;
    let gz = gz.finish()?;
    let mut br = Vec::new();
    {
        let mut w = brotli::CompressorWriter::new(&mut br, 1 << 16, 11, 22);
        w.write_all(&data)?;
    }
    let sibling = |ext: &str| {
        let mut name = path.as_os_str().to_owned();
        name.push(ext);
        PathBuf::from(name)
    };
    std::fs::write(sibling(".gz"), &gz)?;
    std::fs::write(sibling(".br"), &br)?;
    Ok((data.len() as u64, gz.len() as u64, br.len() as u64))
}

/// Builds the player into `site` (the page at `/`, the wasm and its JS under `pkg/`).
pub fn dist(root: &Path, site: &Path) -> Result<()> {
    ensure_wasm_target()?;
    run(cargo().current_dir(root).args(["build", "--locked", "-p", "surfcast-client", "--features", "web", "--target", "wasm32-unknown-unknown", "--profile", "wasm"]))?;
    let wasm = root.join("target/wasm32-unknown-unknown/wasm/surfcast_client.wasm");
    let bindgen = wasm_bindgen(root)?;
    let pkg = site.join("pkg");
    std::fs::create_dir_all(&pkg)?;
    run(Command::new(&bindgen).args(["--target", "web", "--no-typescript", "--out-dir"]).arg(&pkg).arg(&wasm))?;
    let bg = pkg.join("surfcast_client_bg.wasm");
    match wasm_opt(root) {
        Ok(opt) => run(Command::new(opt).args(["-Oz", "--strip-debug", "--strip-producers", "--enable-bulk-memory", "--enable-nontrapping-float-to-int", "--enable-sign-ext", "--enable-mutable-globals", "-o"]).arg(&bg).arg(&bg))?,
        Err(e) => eprintln!("warning: wasm-opt unavailable ({e:#}); the player is not size-optimised"),
    }
    for f in ["index.html", "embed.html", "surfcast.js", "player.css"] {
        std::fs::copy(root.join("static").join(f), site.join(f)).with_context(|| format!("copying static/{f}"))?;
    }
    let mut total = (0, 0, 0);
    let mut player = 0;
    for f in [site.join("index.html"), site.join("embed.html"), site.join("surfcast.js"), site.join("player.css"), pkg.join("surfcast_client.js"), bg.clone()] {
        let (raw, gz, br) = compress(&f)?;
        total = (total.0 + raw, total.1 + gz, total.2 + br);
        if f.extension().is_some_and(|e| e == "js" || e == "wasm") {
            player += br;
        }
        eprintln!("  {:<40} {:>9} bytes, gzip {:>8}, brotli {:>8}", f.strip_prefix(site).unwrap_or(&f).display(), raw, gz, br);
    }
    eprintln!("site files in {}: {} bytes, {} gzip, {} brotli; the player's download (wasm + JS, brotli): {player} bytes (target: at most 700 KB)", site.display(), total.0, total.1, total.2);
    Ok(())
}
