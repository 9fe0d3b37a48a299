//! The npm package of the player, `surfcast-player`: the page's modules and both wasm builds
//! from the built player, with `npm/` (package.json, index.js, core.js, README.md and the `.d.ts` types),
//! packed by `npm pack` into `target/npm/surfcast-player-VERSION.tgz`; and [`consumer`], the
//! check a user would make of it (install, bundle with Vite, type-check with tsc).

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

use crate::process::{output, run};
use crate::tree::copy_file;

/// What the consumer check installs besides the package: pinned, so a run is reproducible.
/// three's version is the top of the package's tested peer range; the bottom is the one the
/// site's example page vendors (`dist::THREE`).
pub const CONSUMER_DEPENDENCIES: [&str; 4] = ["vite@8.4.4", "typescript@5.9.3", "three@0.187.0", "@types/three@0.187.0"];

/// The workspace's version (`[workspace.package]` in Cargo.toml).
pub fn workspace_version(root: &Path) -> Result<String> {
    let toml = std::fs::read_to_string(root.join("Cargo.toml")).context("reading Cargo.toml")?;
    let mut in_package = false;
    for line in toml.lines() {
        let line = line.trim();
        if line.starts_with('[') {
            in_package = line == "[workspace.package]";
        } else if in_package && let Some(v) = line.strip_prefix("version = \"").and_then(|v| v.strip_suffix('"')) {
            return Ok(v.to_owned());
        }
    }
    bail!("Cargo.toml has no [workspace.package] version")
}

/// Whether a file of the built player belongs in the package: the modules, the stylesheet and
/// the two builds' module and wasm (not the example pages, three.js, or the compressed siblings,
/// which a bundler makes itself).
fn packaged(rel: &Path) -> bool {
    let name = rel.to_string_lossy();
    let top = rel.parent() == Some(Path::new(""));
    (top && (name.ends_with(".js") || name.ends_with(".css")))
        || crate::dist::BUILDS
            .iter()
            .any(|(b, _)| [format!("pkg/{b}/surfcast_client.js"), format!("pkg/{b}/surfcast_client_bg.wasm")].contains(&name.to_string()))
}

/// Where [`pack`] puts the package.
pub fn tarball(root: &Path) -> Result<PathBuf> {
    Ok(root.join("target/npm").join(format!("surfcast-player-{}.tgz", workspace_version(root)?)))
}

/// Packs the player built in `player` into `target/npm/surfcast-player-VERSION.tgz`.
pub fn pack(root: &Path, player: &Path) -> Result<PathBuf> {
    let version = workspace_version(root)?;
    let out = root.join("target/npm");
    let stage = out.join("package");
    let _ = std::fs::remove_dir_all(&stage);
    for file in crate::tree::files_beneath(player)? {
        let rel = file.strip_prefix(player)?;
        if packaged(rel) {
            copy_file(&file, &stage.join(rel))?;
        }
    }
    for rel in ["README.md", "index.js", "core.js", "types/index.d.ts", "types/three.d.ts", "types/core.d.ts", "types/stats.d.ts"] {
        copy_file(&root.join("npm").join(rel), &stage.join(rel))?;
    }
    copy_file(&root.join("LICENSE"), &stage.join("LICENSE"))?;
    let manifest = std::fs::read_to_string(root.join("npm/package.json")).context("reading npm/package.json")?;
    let manifest = manifest.replacen("\"version\": \"0.0.0\"", &format!("\"version\": \"{version}\""), 1);
    std::fs::write(stage.join("package.json"), manifest)?;
    let tgz = tarball(root)?;
    let _ = std::fs::remove_file(&tgz);
    let name = output(Command::new("npm").current_dir(&stage).args(["pack", "--silent", "--pack-destination"]).arg(&out))?;
    if out.join(name.trim()) != tgz {
        bail!("npm pack wrote {}, not {}", name.trim(), tgz.display());
    }
    let _ = std::fs::remove_dir_all(&stage);
    let size = std::fs::metadata(&tgz).with_context(|| format!("{}", tgz.display()))?.len();
    eprintln!("npm package: {} ({size} bytes)", tgz.display());
    Ok(tgz)
}

/// A user's project, made afresh in `dir`: `npm install` of the package's tarball, three and
/// the tools; `tsc --noEmit` over `tests/npm-consumer/main.ts` (the element, the adapter and
/// their types); and `vite build` of its page into `out` (relative URLs: it can be served from
/// any folder). Returns the seconds each step took.
pub fn consumer(root: &Path, tgz: &Path, dir: &Path, out: &Path) -> Result<[f64; 3]> {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir)?;
    let template = root.join("tests/npm-consumer");
    for f in ["package.json", "tsconfig.json", "vite.config.js", "index.html", "main.ts"] {
        copy_file(&template.join(f), &dir.join(f))?;
    }
    let npm = |args: &[&str]| {
        let mut c = Command::new("npm");
        c.current_dir(dir).args(args).args(["--no-audit", "--no-fund", "--loglevel=error"]);
        c
    };
    let timed = |mut c: Command, what: &str| -> Result<f64> {
        let t = std::time::Instant::now();
        run(&mut c).with_context(|| format!("the npm consumer: {what}"))?;
        Ok(t.elapsed().as_secs_f64())
    };
    let mut install = npm(&["install"]);
    install.arg(tgz).args(CONSUMER_DEPENDENCIES);
    let installed = timed(install, "npm install")?;
    let mut tsc = Command::new(dir.join("node_modules/.bin/tsc"));
    tsc.current_dir(dir).args(["--noEmit", "-p", "tsconfig.json"]);
    let checked = timed(tsc, "tsc --noEmit")?;
    let mut vite = Command::new(dir.join("node_modules/.bin/vite"));
    vite.current_dir(dir).args(["build", "--logLevel", "warn", "--emptyOutDir", "--outDir"]).arg(out);
    let built = timed(vite, "vite build")?;
    Ok([installed, checked, built])
}
