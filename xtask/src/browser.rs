//! The browser tests (part of `cargo xtask test`): the web player built by `dist` into a site
//! under `target/browser-site` with small synth dan and ballet, served by `surfcast serve` on a
//! free port of 127.0.0.1, and `tests/browser/player.mjs` driving Debian's Chromium through
//! playwright-core. Screenshots go to `target/screenshots/`.

use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result};

use xtask::characters::{self, Synth};
use xtask::dist;
use xtask::process::{cargo, free_port, run};
use xtask::serve::{serve, serve_tls, test_certificate};
use xtask::tools::{PLAYWRIGHT, chromium, npm_tool};

pub fn run_browser_tests(root: &Path) -> Result<()> {
    let chromium = chromium(false)?;
    let site = root.join("target/browser-site");
    dist::dist(root, &site)?;
    // The characters: small synth ones, baked by the debug build of the command.
    run(cargo().current_dir(root).args(["build", "--locked", "-p", "surfcast"]))?;
    let bin = root.join("target/debug/surfcast");
    for preset in ["dan", "ballet"] {
        let cap = root.join("target/browser-captures").join(preset);
        Synth::new(preset, "small").make(&bin, &cap, true)?;
        characters::bake(&bin, &cap, &site.join("characters").join(preset), &["-q", "--texture-levels", "256,128"])?;
    }
    let pw = npm_tool(root, PLAYWRIGHT, "playwright-core/index.mjs")?;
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
        .env("SURFCAST_HTTPS", format!("https://127.0.0.1:{tls_port}")));
    drop((server, tls_server));
    result.context("browser tests")
}
