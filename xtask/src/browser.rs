//! The browser tests (part of `cargo xtask test`): the web player built by `dist` into a site
//! under `target/browser-site` with small synth dan and ballet, served by `surfcast serve` on a
//! free port of 127.0.0.1, `tests/browser/player.mjs` driving Debian's Chromium through
//! playwright-core, and `tests/browser/engines.mjs` the same site in Firefox ESR and WebKitGTK
//! under `xvfb-run`. Screenshots go to `target/screenshots/`.

use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result};

use xtask::characters::{self, Synth};
use xtask::process::{Killed, cargo, free_port, run};
use xtask::serve::{serve, serve_defaults, serve_tls, test_certificate};
use xtask::tools::{PLAYWRIGHT, PUPPETEER, chromium, npm_tool, other_engines};
use xtask::{dist, npm};

pub fn run_browser_tests(root: &Path) -> Result<()> {
    let chromium = chromium(false)?;
    other_engines(false)?;
    let site = root.join("target/browser-site");
    dist::dist(root, &site)?;
    dist::add_probes(root, &site)?;
    // The characters: small synth ones, baked by the debug build of the command.
    run(cargo().current_dir(root).args(["build", "--locked", "-p", "surfcast"]))?;
    let bin = root.join("target/debug/surfcast");
    for preset in ["dan", "ballet"] {
        let cap = root.join("target/browser-captures").join(preset);
        Synth::new(preset, "small").make(&bin, &cap, true)?;
        characters::bake(&bin, &cap, &site.join("characters").join(preset), &["-q", "--texture-levels", "256,128"])?;
    }
    let pw = npm_tool(root, PLAYWRIGHT, "playwright-core/index.mjs")?;
    let puppeteer = npm_tool(root, PUPPETEER, "puppeteer-core/lib/puppeteer/puppeteer-core.js")?;
    let port = free_port()?;
    let server = serve(&bin, &site, port)?;
    // The same site over HTTPS, with a certificate made here for 127.0.0.1.
    let tls_port = free_port()?;
    let tls = test_certificate(&root.join("target/browser-tls"))?;
    let tls_server = serve_tls(&bin, &site, tls_port, &tls)?;
    // The npm package as a user's project takes it, its page built into the site.
    let tgz = npm::tarball(root)?;
    let [installed, checked, built] = npm::consumer(root, &tgz, &root.join("target/npm-consumer"), &site.join("consumer"))?;
    eprintln!("npm consumer: npm install {installed:.1} s, tsc --noEmit {checked:.1} s, vite build {built:.1} s");
    let fresh = fresh_machine(root, &bin, &root.join("target/browser-captures/dan"))?;
    let result = run(Command::new("node")
        .arg(root.join("tests/browser/player.mjs"))
        .arg(format!("http://127.0.0.1:{port}"))
        .arg(root.join("target/screenshots"))
        .arg(&site)
        .env("PLAYWRIGHT_CORE", &pw)
        .env("CHROMIUM", &chromium)
        .env("SURFCAST", &bin)
        .env("SURFCAST_HTTPS", format!("https://127.0.0.1:{tls_port}"))
        .env("SURFCAST_NPM", "/consumer/")
        .env("SURFCAST_FRESH", &fresh.site)
        .env("SURFCAST_BARE", &fresh.bare))
    .context("browser tests in Chromium");
    // Firefox and WebKit run headful, on a virtual display.
    let others = run(Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1280x1024x24", "node"])
        .arg(root.join("tests/browser/engines.mjs"))
        .arg(format!("http://127.0.0.1:{port}"))
        .arg(root.join("target/screenshots"))
        .env("PUPPETEER_CORE", &puppeteer))
    .context("browser tests in Firefox and WebKit");
    drop((server, tls_server, fresh));
    result.and(others)
}

/// The servers of [`fresh_machine`]: the unpacked binary serving its initialised site, and the
/// same binary serving a folder without a player (the one it carries answers).
struct Fresh {
    site: String,
    bare: String,
    _servers: [Killed; 2],
}

/// The fresh-machine check of a release, with this build (the debug one, carrying the player
/// `dist` just built): its archive unpacked into an empty folder, `surfcast site init`, dan
/// baked from `capture`, and `surfcast serve` with default options, twice side by side (the
/// second on a folder holding nothing). Prints each step's seconds.
fn fresh_machine(root: &Path, bin: &Path, capture: &Path) -> Result<Fresh> {
    let dir = root.join("target/fresh-machine");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("bare"))?;
    let t = std::time::Instant::now();
    let tarball = dist::archive(root, bin, &npm::workspace_version(root)?, &dir)?;
    run(Command::new("tar").arg("xzf").arg(&tarball).arg("-C").arg(&dir)).context("unpacking the archive")?;
    let unpacked = dir.join("surfcast/surfcast");
    let archived = t.elapsed().as_secs_f64();
    let site = dir.join("site");
    run(Command::new(&unpacked).args(["site", "init"]).arg(&site)).context("surfcast site init")?;
    let inited = t.elapsed().as_secs_f64();
    characters::bake(&unpacked, capture, &site.join("characters/dan"), &["-q", "--texture-levels", "256,128"])?;
    let baked = t.elapsed().as_secs_f64();
    let (port, bare_port) = (free_port()?, free_port()?);
    let servers = [serve_defaults(&unpacked, &site, port)?, serve_defaults(&unpacked, &dir.join("bare"), bare_port)?];
    eprintln!(
        "fresh machine: archived and unpacked at {archived:.1} s, site init at {inited:.1} s, dan baked at {baked:.1} s, two servers with default options up at {:.1} s",
        t.elapsed().as_secs_f64()
    );
    Ok(Fresh { site: format!("http://127.0.0.1:{port}"), bare: format!("http://127.0.0.1:{bare_port}"), _servers: servers })
}
