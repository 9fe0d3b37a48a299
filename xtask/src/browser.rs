//! The browser tests (part of `cargo xtask test`): the web player built by `dist` into a site
//! under `target/browser-site` with small synth dan and ballet, served by `surfcast serve` on a
//! free port of 127.0.0.1, and `tests/browser/player.mjs` driving Debian's Chromium through
//! playwright-core. Screenshots go to `target/screenshots/`.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use anyhow::{Context, Result, bail};

use crate::{cargo, dist, run};

pub const PLAYWRIGHT: &str = "playwright-core@1.66.0";

fn chromium() -> Result<String> {
    for c in ["/usr/bin/chromium", "/usr/bin/chromium-browser"] {
        if Path::new(c).exists() {
            return Ok(c.to_string());
        }
    }
    bail!("the browser tests need Chromium: apt-get install -y chromium (.ci/run installs it)")
}

pub fn run_browser_tests(root: &Path) -> Result<()> {
    let chromium = chromium()?;
    let site = root.join("target/browser-site");
    dist::dist(root, &site)?;
    // The characters: small synth ones, baked by the debug build of the command.
    run(cargo().current_dir(root).args(["build", "--locked", "-p", "surfcast"]))?;
    let bin = root.join("target/debug/surfcast");
    for preset in ["dan", "ballet"] {
        let cap = root.join("target/browser-captures").join(preset);
        run(Command::new(&bin).args(["synth", "--if-changed", "-q", "--preset", preset, "--scale", "small", "--out"]).arg(&cap))?;
        run(Command::new(&bin).arg("bake").arg(&cap).arg("--out").arg(site.join("characters").join(preset)).args(["-q", "--texture-levels", "256,128"]))?;
    }
    let tools = root.join("target/tools");
    let pw = tools.join("node_modules/playwright-core/index.mjs");
    if !pw.exists() {
        std::fs::create_dir_all(&tools)?;
        run(Command::new("npm").args(["install", "--no-audit", "--no-fund", "--silent", "--prefix"]).arg(&tools).arg(PLAYWRIGHT))?;
    }
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    let mut server = Command::new(&bin).args(["serve", "--addr", &format!("127.0.0.1:{port}"), "--root"]).arg(&site).env("RUST_LOG", "warn").stdout(Stdio::null()).stderr(Stdio::inherit()).spawn().context("starting surfcast serve")?;
    let up = (0..100).any(|_| {
        std::thread::sleep(Duration::from_millis(50));
        std::net::TcpStream::connect(("127.0.0.1", port)).is_ok()
    });
    let result = if up {
        run(Command::new("node").arg(root.join("tests/browser/player.mjs")).arg(format!("http://127.0.0.1:{port}")).arg(root.join("target/screenshots")).arg(&site).env("PLAYWRIGHT_CORE", &pw).env("CHROMIUM", &chromium))
    } else {
        Err(anyhow::anyhow!("surfcast serve did not start on port {port}"))
    };
    let _ = server.kill();
    let _ = server.wait();
    result.context("browser tests")
}
