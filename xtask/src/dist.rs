//! `cargo xtask dist [--site DIR]`: the web player. Builds `surfcast-client` for wasm32 with the
//! size-tuned `wasm` profile, once per build (`BUILDS`: WebGL2, WebGPU, and the renderer-less
//! core the three.js adapter loads), runs wasm-bindgen (installed under `target/tools` at the
//! version Cargo.lock pins) and wasm-opt (npm's binaryen, under `target/tools`), copies the page
//! from `static/` (its modules minified by npm's esbuild) and three.js from npm (for the three.js
//! example, `vendor/three/`), and
//! precompresses the text and wasm files (gzip and brotli) for the server. `player_is_stale`
//! decides from cargo's dep-info of each build whether a site's player needs building again.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

use crate::process::{cargo, output, run};
use crate::tools::{ensure_target, npm_tool};

/// wasm-bindgen's version in Cargo.lock (the CLI must match it).
fn bindgen_version(root: &Path) -> Result<String> {
    let lock = std::fs::read_to_string(root.join("Cargo.lock"))?;
    let mut lines = lock.lines();
    while let Some(l) = lines.next() {
        if l.trim() == "name = \"wasm-bindgen\""
            && let Some(v) = lines.next().and_then(|v| v.trim().strip_prefix("version = \"")).and_then(|v| v.strip_suffix('"'))
        {
            return Ok(v.to_string());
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
    npm_tool(root, "binaryen@132", ".bin/wasm-opt")
}

/// The page's ES modules, in place, without their comments and spaces (esbuild from npm, its
/// whitespace and syntax passes only: names stay, so video.js's worker, made from its
/// functions' text, still finds them). The sources in `static/` keep their docs; the download
/// is about half as large. Where esbuild cannot be had, they ship as written.
fn minify(root: &Path, modules: &[PathBuf], dir: &Path) {
    let done = npm_tool(root, "esbuild@0.24.2", ".bin/esbuild").and_then(|esbuild| {
        run(Command::new(esbuild)
            .args(modules)
            .arg("--outdir=.")
            .args(["--minify-whitespace", "--minify-syntax", "--allow-overwrite", "--log-level=warning"])
            .current_dir(dir))
    });
    if let Err(e) = done {
        eprintln!("warning: esbuild unavailable ({e:#}); the page's modules ship unminified");
    }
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

/// The three.js adapter's modules (`static/surfcast-three.js` and what it imports): with the
/// core build, its download.
pub const THREE_MODULES: [&str; 7] =
    ["surfcast-three.js", "builds.js", "playback.js", "manifest.js", "fetcher.js", "images.js", "video.js"];

/// three.js from npm, for the example page (a site brings its own).
const THREE: &str = "three@0.172.0";

/// Whether a site file is one of the page's ES modules (part of the player's download whatever
/// draws: the three.js adapter is not, nor the WebGL2 renderer's modules, loaded only without
/// WebGPU).
fn is_page_module(name: &Path) -> bool {
    name.parent() == Some(Path::new(""))
        && name.extension().is_some_and(|e| e == "js")
        && name != Path::new("surfcast-three.js")
        && !is_webgl_module(name)
}

/// Whether a site file is one of the WebGL2 renderer's modules (`webgl2.js` and its parts).
fn is_webgl_module(name: &Path) -> bool {
    name.parent() == Some(Path::new("")) && name.to_str().is_some_and(|n| n.starts_with("webgl2") && n.ends_with(".js"))
}

/// The player's download per backend (brotli bytes): with WebGPU the page's modules and the
/// WebGPU build; without, the page's modules, its WebGL2 renderer and the core build.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlayerBytes {
    pub webgl: u64,
    pub webgpu: u64,
    /// The renderer-less build with the three.js adapter's modules (three.js excluded).
    #[serde(default)]
    pub core: u64,
}

/// The player's download per backend in a built site.
pub fn player_bytes(site: &Path) -> Result<PlayerBytes> {
    let br = |p: PathBuf| -> Result<u64> {
        let mut name = p.into_os_string();
        name.push(".br");
        Ok(std::fs::metadata(&name).with_context(|| format!("{}", Path::new(&name).display()))?.len())
    };
    let (mut modules, mut webgl) = (0, 0);
    for e in std::fs::read_dir(site).with_context(|| format!("reading {}", site.display()))? {
        let p = e?.path();
        match p.strip_prefix(site) {
            Ok(name) if is_page_module(name) => modules += br(p)?,
            Ok(name) if is_webgl_module(name) => webgl += br(p)?,
            _ => {}
        }
    }
    let wasm = |name: &str| -> Result<u64> {
        let pkg = site.join("pkg").join(name);
        Ok(br(pkg.join("surfcast_client.js"))? + br(pkg.join("surfcast_client_bg.wasm"))?)
    };
    let mut adapter = 0;
    for m in THREE_MODULES {
        adapter += br(site.join(m))?;
    }
    let core = wasm("core")?;
    Ok(PlayerBytes { webgl: modules + webgl + core, webgpu: modules + wasm("webgpu")?, core: adapter + core })
}

/// The player's builds, each in `pkg/<name>/`: (name, the client's features). `webgpu` draws with
/// wgpu on its own canvas; `core` has no renderer: the page's WebGL2 renderer (`webgl2.js`) and
/// the three.js adapter draw what it plays.
pub const BUILDS: [(&str, &str); 2] = [("webgpu", "webgpu"), ("core", "web")];

/// Where [`dist`] builds the player before copying it into a site: the folder the `surfcast`
/// command's build script embeds (`cli/build.rs`).
pub fn player_dir(root: &Path) -> PathBuf {
    root.join("target/player")
}

/// Builds the player into [`player_dir`] (the page at `/`, each backend's wasm and its JS under
/// `pkg/<backend>/`, every text and wasm file with its gzip and brotli siblings), then copies
/// it into `site` (the characters there are left alone). The npm package is packed from it too
/// (`npm::pack`).
pub fn dist(root: &Path, site: &Path) -> Result<()> {
    let player = player_dir(root);
    build_player(root, &player)?;
    crate::npm::pack(root, &player)?;
    if site != player {
        let _ = std::fs::remove_dir_all(site.join("pkg"));
        copy_tree(&player, site)?;
    }
    let bytes = player_bytes(site)?;
    for (backend, bytes) in [("webgl", bytes.webgl), ("webgpu", bytes.webgpu)] {
        eprintln!(
            "the player's download with {backend} (the page's modules + wasm + its JS, brotli): {bytes} bytes (target: at most 700 KB)"
        );
    }
    eprintln!(
        "the three.js adapter's download (its modules + the core build's wasm and JS, brotli; three.js excluded): {} bytes (target: at most 150 KB)",
        bytes.core
    );
    Ok(())
}

/// Every file beneath `from` copied to the same place beneath `to`.
fn copy_tree(from: &Path, to: &Path) -> Result<()> {
    for file in crate::tree::files_beneath(from)? {
        crate::tree::copy_file(&file, &to.join(file.strip_prefix(from)?))?;
    }
    Ok(())
}

/// The player built afresh into `dir`.
fn build_player(root: &Path, dir: &Path) -> Result<()> {
    ensure_target("wasm32-unknown-unknown")?;
    let bindgen = wasm_bindgen(root)?;
    let opt = wasm_opt(root);
    if let Err(e) = &opt {
        eprintln!("warning: wasm-opt unavailable ({e:#}); the player is not size-optimised");
    }
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).with_context(|| format!("making {}", dir.display()))?;
    for build in BUILDS {
        build_wasm(root, &bindgen, opt.as_ref().ok(), dir, build)?;
    }
    // The page: every file of static/ (HTML, CSS and the ES modules).
    let mut files = Vec::new();
    let mut page: Vec<PathBuf> = std::fs::read_dir(root.join("static"))
        .context("reading static/")?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    page.sort();
    let mut modules = Vec::new();
    for from in page {
        let Some(name) = from.file_name() else { continue };
        let to = dir.join(name);
        std::fs::copy(&from, &to).with_context(|| format!("copying {}", from.display()))?;
        if to.extension().is_some_and(|e| e == "js") {
            modules.push(PathBuf::from(name));
        }
        files.push(to);
    }
    minify(root, &modules, dir);
    // three.js for the example page (a site brings its own).
    files.extend(copy_three(root, &dir.join("vendor/three"), &["controls/OrbitControls.js"])?);
    let mut total = (0, 0, 0);
    for (backend, _) in BUILDS {
        files.push(dir.join("pkg").join(backend).join("surfcast_client.js"));
        files.push(dir.join("pkg").join(backend).join("surfcast_client_bg.wasm"));
    }
    for f in files {
        let (raw, gz, br) = compress(&f)?;
        total = (total.0 + raw, total.1 + gz, total.2 + br);
        let name = f.strip_prefix(dir).unwrap_or(&f);
        eprintln!("  {:<40} {:>9} bytes, gzip {:>8}, brotli {:>8}", name.display(), raw, gz, br);
    }
    eprintln!("the player in {}: {} bytes, {} gzip, {} brotli", dir.display(), total.0, total.1, total.2);
    Ok(())
}

/// The release archive of `bin` (a `surfcast` built with the player in it) in `out`
/// (`target/dist` for a release): `surfcast-VERSION-TARGET.tar.gz`, which unpacks to
/// `surfcast/` holding the binary (without its debug information, where `strip` is at hand),
/// README.md and LICENSE.
pub fn archive(root: &Path, bin: &Path, version: &str, out: &Path) -> Result<PathBuf> {
    let stage = out.join("stage");
    let _ = std::fs::remove_dir_all(&stage);
    let dir = stage.join("surfcast");
    std::fs::create_dir_all(&dir)?;
    std::fs::copy(bin, dir.join("surfcast")).with_context(|| format!("copying {}", bin.display()))?;
    if run(Command::new("strip").arg("--strip-debug").arg(dir.join("surfcast"))).is_err() {
        eprintln!("warning: strip failed or is missing; the binary keeps its debug information");
    }
    for f in ["README.md", "LICENSE"] {
        std::fs::copy(root.join(f), dir.join(f)).with_context(|| format!("copying {f}"))?;
    }
    let name = format!("surfcast-{version}-{}.tar.gz", std::env::consts::ARCH.to_owned() + "-unknown-linux-gnu");
    let tarball = out.join(&name);
    run(Command::new("tar").arg("czf").arg(&tarball).arg("-C").arg(&stage).arg("surfcast"))?;
    let _ = std::fs::remove_dir_all(&stage);
    Ok(tarball)
}

/// One build of the client for wasm32, `(name, features)`, through wasm-bindgen (and wasm-opt,
/// where it is at hand) into `site/pkg/<name>/`.
fn build_wasm(root: &Path, bindgen: &Path, opt: Option<&PathBuf>, site: &Path, (name, features): (&str, &str)) -> Result<()> {
    run(cargo().current_dir(root).args([
        "build",
        "--locked",
        "-p",
        "surfcast-client",
        "--features",
        features,
        "--target",
        "wasm32-unknown-unknown",
        "--profile",
        "wasm",
    ]))?;
    let wasm = root.join("target/wasm32-unknown-unknown/wasm/surfcast_client.wasm");
    // What this build compiled (cargo's dep-info), kept per build for `player_is_stale`.
    let _ = std::fs::copy(wasm.with_extension("d"), sources_list(root, name));
    let pkg = site.join("pkg").join(name);
    std::fs::create_dir_all(&pkg)?;
    run(Command::new(bindgen).args(["--target", "web", "--no-typescript", "--out-dir"]).arg(&pkg).arg(&wasm))?;
    if let Some(opt) = opt {
        let bg = pkg.join("surfcast_client_bg.wasm");
        run(Command::new(opt)
            .args([
                "-Oz",
                "--strip-debug",
                "--strip-producers",
                "--enable-bulk-memory",
                "--enable-nontrapping-float-to-int",
                "--enable-sign-ext",
                "--enable-mutable-globals",
                "-o",
            ])
            .arg(&bg)
            .arg(&bg))?;
    }
    Ok(())
}

/// Where the dep-info of build `name` is kept: every source file it compiled.
fn sources_list(root: &Path, name: &str) -> PathBuf {
    root.join("target/wasm32-unknown-unknown/wasm").join(format!("surfcast_client-{name}.d"))
}

/// The files a cargo dep-info file lists (`target: file file ...`, spaces in names escaped).
fn dep_info_files(text: &str) -> Vec<PathBuf> {
    let Some(line) = text.lines().next() else { return Vec::new() };
    let Some((_, deps)) = line.split_once(": ") else { return Vec::new() };
    let mut files = Vec::new();
    let mut name = String::new();
    let mut chars = deps.chars();
    while let Some(c) = chars.next() {
        match c {
            '\\' => name.extend(chars.next()),
            ' ' => files.extend((!name.is_empty()).then(|| PathBuf::from(std::mem::take(&mut name)))),
            c => name.push(c),
        }
    }
    files.extend((!name.is_empty()).then(|| PathBuf::from(name)));
    files
}

/// Whether the player in `site` is missing or older than what it is made of: every source file
/// each wasm build compiled (cargo's own dep-info, kept by [`dist`]: the client, the protocol and
/// whatever they come to depend on), the manifests and lock file, and `static/`. Stale too when
/// a build's dep-info is missing.
pub fn player_is_stale(root: &Path, site: &Path) -> bool {
    let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let Some(built) = BUILDS.iter().map(|(name, _)| modified(&site.join("pkg").join(name).join("surfcast_client_bg.wasm"))).min().flatten()
    else {
        return true;
    };
    let mut sources = vec![root.join("Cargo.lock"), root.join("Cargo.toml"), root.join("client-wasm/Cargo.toml")];
    for (name, _) in BUILDS {
        match std::fs::read_to_string(sources_list(root, name)) {
            Ok(text) => sources.extend(dep_info_files(&text)),
            Err(_) => return true,
        }
    }
    if let Ok(entries) = std::fs::read_dir(root.join("static")) {
        sources.extend(entries.filter_map(|e| e.ok().map(|e| e.path())));
    }
    // A source that is gone (a module renamed) changed the build too.
    sources.iter().any(|p| modified(p).is_none_or(|m| m > built))
}

/// The measurements the benchmarks and browser tests load, added to a built site: the bench
/// build (the renderer-less build with feature `bench`: `web::probes`) in `pkg/bench/`, and
/// `tests/browser/probes.js` with a blank page to measure on in `probes/`. Never part of the
/// player `dist` makes.
pub fn add_probes(root: &Path, site: &Path) -> Result<()> {
    let bindgen = wasm_bindgen(root)?;
    build_wasm(root, &bindgen, None, site, ("bench", "bench"))?;
    let probes = site.join("probes");
    std::fs::create_dir_all(&probes)?;
    std::fs::copy(root.join("tests/browser/probes.js"), probes.join("probes.js")).context("copying tests/browser/probes.js")?;
    std::fs::write(
        probes.join("index.html"),
        "<!doctype html><meta charset=\"utf-8\"><link rel=\"icon\" href=\"data:,\"><title>probes</title>\n",
    )?;
    Ok(())
}

/// three.js (npm, under `target/tools`) into `dir`: the module and its core, and each of
/// `addons` (paths under three's `examples/jsm/`) under `addons/`, as three's import maps name
/// them. Returns the files written.
pub fn copy_three(root: &Path, dir: &Path, addons: &[&str]) -> Result<Vec<PathBuf>> {
    let module = npm_tool(root, THREE, "three/build/three.module.min.js")?;
    let package = module.parent().and_then(Path::parent).context("three's package folder")?;
    let core = ["three.module.min.js", "three.core.min.js"].map(|f| (package.join("build").join(f), dir.join(f)));
    let addons = addons.iter().map(|a| (package.join("examples/jsm").join(a), dir.join("addons").join(a)));
    let mut out = Vec::new();
    for (from, to) in core.into_iter().chain(addons) {
        if let Some(parent) = to.parent() {
            std::fs::create_dir_all(parent)?;
        }
        std::fs::copy(&from, &to).with_context(|| format!("copying {}", from.display()))?;
        out.push(to);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dep_info_lists_every_file_with_escaped_spaces() {
        let text = "/t/surfcast_client.wasm: /w/a.rs /w/my\\ dir/b.rs /w/c.rs\n\n/w/a.rs:\n";
        assert_eq!(dep_info_files(text), ["/w/a.rs", "/w/my dir/b.rs", "/w/c.rs"].map(PathBuf::from));
        assert!(dep_info_files("").is_empty());
    }

    #[test]
    fn a_site_without_its_builds_is_stale() {
        let site = std::env::temp_dir().join(format!("surfcast-stale-{}", std::process::id()));
        assert!(player_is_stale(&crate::process::workspace_root(), &site));
    }
}
