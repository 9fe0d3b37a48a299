//! The browser tests (part of `cargo xtask test`): the web player built by `dist` into a site
//! under `target/browser-site` with small synth dan and ballet, served by `surfcast serve` on a
//! free port of 127.0.0.1, `tests/browser/player.mjs` driving Debian's Chromium through
//! playwright-core, and `tests/browser/engines.mjs` the same site in Firefox ESR and WebKitGTK
//! under `xvfb-run`. Screenshots go to `target/screenshots/`.

use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result};

use xtask::characters::{self, Synth};
use xtask::dist;
use xtask::process::{cargo, free_port, run};
use xtask::serve::{serve, serve_tls, test_certificate};
use xtask::tools::{PLAYWRIGHT, PUPPETEER, chromium, npm_tool, other_engines};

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
    let result = run(Command::new("node")
        .arg(root.join("tests/browser/player.mjs"))
        .arg(format!("http://127.0.0.1:{port}"))
        .arg(root.join("target/screenshots"))
        .arg(&site)
        .env("PLAYWRIGHT_CORE", &pw)
        .env("CHROMIUM", &chromium)
        .env("SURFCAST", &bin)
        .env("SURFCAST_HTTPS", format!("https://127.0.0.1:{tls_port}")))
    .context("browser tests in Chromium");
    // Firefox and WebKit run headful, on a virtual display.
    let others = run(Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1280x1024x24", "node"])
        .arg(root.join("tests/browser/engines.mjs"))
        .arg(format!("http://127.0.0.1:{port}"))
        .arg(root.join("target/screenshots"))
        .env("PUPPETEER_CORE", &puppeteer))
    .context("browser tests in Firefox and WebKit");
    drop((server, tls_server));
    result.and(others)
}
