//! The tools the steps need, installed where missing: Rust targets, npm packages under
//! `target/tools`, Debian packages, Chromium, and the release build of `surfcast`.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

use crate::process::{cargo, output, run};

/// playwright-core, which drives Chromium in the browser tests and the web benchmark.
pub const PLAYWRIGHT: &str = "playwright-core@1.66.0";

/// puppeteer-core, which drives Firefox over WebDriver BiDi (`tests/browser/drivers.mjs`).
pub const PUPPETEER: &str = "puppeteer-core@25.16.0";

/// A Rust target, added with rustup when missing.
pub fn ensure_target(target: &str) -> Result<()> {
    let installed = output(Command::new("rustup").args(["target", "list", "--installed"])).unwrap_or_default();
    if !installed.lines().any(|l| l.trim() == target) {
        run(Command::new("rustup").args(["target", "add", target]))?;
    }
    Ok(())
}

/// `file` of npm package `package` (name@version), installed once under `target/tools`.
pub fn npm_tool(root: &Path, package: &str, file: &str) -> Result<PathBuf> {
    let tools = root.join("target/tools");
    let path = tools.join("node_modules").join(file);
    if !path.exists() {
        std::fs::create_dir_all(&tools)?;
        run(Command::new("npm").args(["install", "--no-audit", "--no-fund", "--silent", "--prefix"]).arg(&tools).arg(package))?;
    }
    Ok(path)
}

/// The system packages the workspace builds with: nasm (rav1e's assembly) and libdav1d with
/// pkg-config (the AV1 decoder that inspect and render use). Installed with apt-get where
/// missing, as the README's set-up promises.
pub fn build_packages() -> Result<()> {
    let has = |cmd: &str, args: &[&str]| Command::new(cmd).args(args).output().is_ok_and(|o| o.status.success());
    if has("nasm", &["-v"]) && has("pkg-config", &["--exists", "dav1d"]) {
        return Ok(());
    }
    eprintln!("installing the build's system packages: nasm, libdav1d-dev, pkg-config");
    run(Command::new("apt-get").args(["update", "-qq"]))?;
    run(Command::new("apt-get").args(["install", "-y", "-qq", "nasm", "libdav1d-dev", "pkg-config"]))
        .context("installing nasm, libdav1d-dev and pkg-config (run as root, or install them yourself)")
}

/// Debian's Chromium, the browser the tests and the web benchmark drive; installed when
/// `install` and missing.
pub fn chromium(install: bool) -> Result<PathBuf> {
    let found = || ["/usr/bin/chromium", "/usr/bin/chromium-browser"].into_iter().map(PathBuf::from).find(|c| c.exists());
    if let Some(c) = found() {
        return Ok(c);
    }
    if install {
        eprintln!("installing chromium (Debian)");
        run(Command::new("apt-get").args(["install", "-y", "-qq", "chromium"]))?;
        if let Some(c) = found() {
            return Ok(c);
        }
    }
    bail!("Chromium is needed: apt-get install -y chromium (.ci/run installs it)")
}

/// The engines besides Chromium and the display they run on: Debian's Firefox ESR, WebKitGTK's
/// WebDriver (with its MiniBrowser) and Xvfb (`xvfb-run`, which needs xauth); installed when
/// `install` and missing.
pub fn other_engines(install: bool) -> Result<()> {
    const NEEDED: [(&str, &str); 4] = [
        ("/usr/bin/firefox-esr", "firefox-esr"),
        ("/usr/bin/WebKitWebDriver", "webkit2gtk-driver"),
        ("/usr/bin/xvfb-run", "xvfb"),
        ("/usr/bin/xauth", "xauth"),
    ];
    let missing: Vec<&str> = NEEDED.iter().filter(|(path, _)| !Path::new(path).exists()).map(|(_, package)| *package).collect();
    if missing.is_empty() {
        return Ok(());
    }
    if !install {
        bail!("the browser tests need {} (apt-get install -y {}; .ci/run installs them)", missing.join(", "), missing.join(" "));
    }
    eprintln!("installing {} (Debian)", missing.join(", "));
    run(Command::new("apt-get").args(["install", "-y", "-qq"]).args(&missing))
        .with_context(|| format!("installing {} (run as root, or install them yourself)", missing.join(" ")))
}

/// The release build of `surfcast`, built (or found up to date) now.
pub fn surfcast_binary(root: &Path) -> Result<PathBuf> {
    run(cargo().current_dir(root).args(["build", "--release", "--locked", "-p", "surfcast"]))?;
    Ok(root.join("target/release/surfcast"))
}
