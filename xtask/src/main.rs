//! `cargo xtask <step>`: the build steps a Makefile would hold.
//!
//! - `test`: every test of the workspace, the protocol crate built for wasm32, and the web
//!   player in Chromium (`test browser`: only that part).
//! - `demo`: builds `surfcast`, makes and bakes the demo characters into `site/`, builds the
//!   player when it is missing or stale, and serves the site on 127.0.0.1:8080.
//! - `dist [--site DIR]`: the web player (both backends' builds) into a site folder.
//! - `bench [PART] [--quick]`: the benchmarks behind the issue targets (`bench.rs` lists the
//!   parts); all of them write `bench/REPORT.md` with its plots.

mod bench;
mod bench_extract;
mod bench_play;
mod bench_scale;
mod bench_server;
mod bench_web;
mod browser;
mod deps;
mod dist;
mod fuzz;
mod plot;
mod report;

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = workspace_root();
    if matches!(args.first().map(String::as_str), Some("test" | "demo" | "dist" | "bench")) {
        build_packages()?;
    }
    match args.first().map(String::as_str) {
        Some("test") if args.get(1).map(String::as_str) == Some("browser") => browser::run_browser_tests(&root),
        Some("test") => test(&root),
        Some("demo") => demo(&root, &args[1..]),
        Some("dist") => {
            let site = match &args[1..] {
                [] => root.join("site"),
                [flag, dir] if flag == "--site" => PathBuf::from(dir),
                _ => bail!("usage: cargo xtask dist [--site DIR]"),
            };
            dist::dist(&root, &site)
        }
        Some("bench") => bench::run(&root, &args[1..]),
        Some("fuzz") => fuzz::run(&root, &args[1..]),
        _ => {
            eprintln!(
                "usage: cargo xtask <test | demo [--scale small|paper] | dist [--site DIR] | bench [--quick] | bench PART [--quick] | fuzz [--seconds N] [TARGET]>"
            );
            bail!("unknown or missing step")
        }
    }
}

pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("xtask lives in the workspace").to_path_buf()
}

pub fn run(cmd: &mut Command) -> Result<()> {
    eprintln!("$ {}", format_command(cmd));
    let status = cmd.status().with_context(|| format!("starting {}", format_command(cmd)))?;
    if !status.success() {
        bail!("{} failed with {status}", format_command(cmd));
    }
    Ok(())
}

pub fn output(cmd: &mut Command) -> Result<String> {
    eprintln!("$ {}", format_command(cmd));
    let out = cmd.output().with_context(|| format!("starting {}", format_command(cmd)))?;
    if !out.status.success() {
        bail!("{} failed with {}: {}", format_command(cmd), out.status, String::from_utf8_lossy(&out.stderr));
    }
    Ok(String::from_utf8(out.stdout)?)
}

fn format_command(cmd: &Command) -> String {
    std::iter::once(cmd.get_program().to_string_lossy().into_owned())
        .chain(cmd.get_args().map(|a| a.to_string_lossy().into_owned()))
        .collect::<Vec<_>>()
        .join(" ")
}

fn cargo() -> Command {
    Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
}

fn ensure_wasm_target() -> Result<()> {
    ensure_target("wasm32-unknown-unknown")
}

fn ensure_target(target: &str) -> Result<()> {
    let installed = output(Command::new("rustup").args(["target", "list", "--installed"])).unwrap_or_default();
    if !installed.lines().any(|l| l.trim() == target) {
        run(Command::new("rustup").args(["target", "add", target]))?;
    }
    Ok(())
}

/// The protocol's damage and arithmetic tests built for wasm32-wasip1 and run under Node's WASI:
/// the player's decoders run on a 32-bit `usize`, where unchecked sizes wrap.
fn wasm32_decoder_tests(root: &Path) -> Result<()> {
    ensure_target("wasm32-wasip1")?;
    run(cargo()
        .current_dir(root)
        .args(["test", "--locked", "-p", "surfcast-protocol", "--target", "wasm32-wasip1", "--test", "damage", "--test", "arithmetic"])
        .env("CARGO_TARGET_WASM32_WASIP1_RUNNER", format!("node --no-warnings {}", root.join("tests/wasi/run.mjs").display())))
    .context("the protocol's damage tests on wasm32 (Node's WASI)")
}

fn test(root: &Path) -> Result<()> {
    // Hygiene first: the tree formatted, no dependency declared in vain, no clippy warning.
    run(cargo().current_dir(root).args(["fmt", "--all", "--", "--check"])).context("the tree is not formatted: run cargo fmt --all")?;
    deps::check(root)?;
    run(cargo().current_dir(root).args(["clippy", "--workspace", "--all-targets", "--locked", "--", "-D", "warnings"]))
        .context("clippy found something (cargo clippy --workspace --all-targets)")?;
    run(cargo().current_dir(root).args(["test", "--workspace", "--locked"]))?;
    ensure_wasm_target()?;
    run(cargo().current_dir(root).args(["build", "--locked", "-p", "surfcast-protocol", "--target", "wasm32-unknown-unknown"]))?;
    wasm32_decoder_tests(root)?;
    browser::run_browser_tests(root)?;
    eprintln!("all tests passed: the workspace, the protocol for wasm32 (its damage tests on Node), the web player in Chromium");
    Ok(())
}

/// A child process that is killed when dropped (the servers benchmarks and tests start).
#[derive(Debug)]
pub struct Killed(pub std::process::Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Waits (up to five seconds) until something accepts connections on 127.0.0.1:`port`.
pub fn wait_for(port: u16) -> Result<()> {
    for _ in 0..100 {
        if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
            return Ok(());
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    bail!("nothing listens on port {port}")
}

/// A port of 127.0.0.1 that is free now.
pub fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

/// `surfcast serve` of `site` on 127.0.0.1:`port`, without the access log, once it accepts
/// connections.
pub fn serve(bin: &Path, site: &Path, port: u16) -> Result<Killed> {
    serve_with(bin, site, port, &[])
}

/// [`serve`] with more arguments (`--tls-cert` and the like).
pub fn serve_with(bin: &Path, site: &Path, port: u16, more: &[&std::ffi::OsStr]) -> Result<Killed> {
    let child = Command::new(bin)
        .args(["serve", "--metrics-addr", "off", "--addr", &format!("127.0.0.1:{port}"), "--root"])
        .arg(site)
        .args(more)
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::null())
        .spawn()
        .context("starting surfcast serve")?;
    let server = Killed(child);
    wait_for(port).with_context(|| format!("surfcast serve {}", site.display()))?;
    Ok(server)
}

/// [`serve`] over HTTPS (HTTP/2 and HTTP/1.1) with a certificate and key from [`test_certificate`].
pub fn serve_tls(bin: &Path, site: &Path, port: u16, (cert, key): &(PathBuf, PathBuf)) -> Result<Killed> {
    serve_with(bin, site, port, &["--tls-cert".as_ref(), cert.as_os_str(), "--tls-key".as_ref(), key.as_os_str()])
}

/// A self-signed certificate for `localhost` and 127.0.0.1 (for tests and benchmarks over
/// HTTPS), written once into `dir`: (certificate PEM, key PEM).
pub fn test_certificate(dir: &Path) -> Result<(PathBuf, PathBuf)> {
    let (cert, key) = (dir.join("cert.pem"), dir.join("key.pem"));
    if !cert.exists() || !key.exists() {
        std::fs::create_dir_all(dir)?;
        let made = rcgen::generate_simple_self_signed(vec!["localhost".to_string(), "127.0.0.1".to_string()])
            .context("making a test certificate")?;
        std::fs::write(&key, made.signing_key.serialize_pem())?;
        std::fs::write(&cert, made.cert.pem())?;
    }
    Ok((cert, key))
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
fn build_packages() -> Result<()> {
    let has = |cmd: &str, args: &[&str]| Command::new(cmd).args(args).output().is_ok_and(|o| o.status.success());
    if has("nasm", &["-v"]) && has("pkg-config", &["--exists", "dav1d"]) {
        return Ok(());
    }
    eprintln!("installing the build's system packages: nasm, libdav1d-dev, pkg-config");
    run(Command::new("apt-get").args(["update", "-qq"]))?;
    run(Command::new("apt-get").args(["install", "-y", "-qq", "nasm", "libdav1d-dev", "pkg-config"]))
        .context("installing nasm, libdav1d-dev and pkg-config (run as root, or install them yourself)")
}

pub fn surfcast_binary(root: &Path) -> Result<PathBuf> {
    run(cargo().current_dir(root).args(["build", "--release", "--locked", "-p", "surfcast"]))?;
    Ok(root.join("target/release/surfcast"))
}

fn demo(root: &Path, args: &[String]) -> Result<()> {
    let scale = match args {
        [] => "paper",
        [flag, s] if flag == "--scale" && (s == "small" || s == "paper") => s.as_str(),
        _ => bail!("usage: cargo xtask demo [--scale small|paper]"),
    };
    let bin = surfcast_binary(root)?;
    let captures = root.join("target/demo-captures").join(scale);
    let site = root.join("site");
    for preset in ["dan", "roxanne", "ballet"] {
        let cap = captures.join(preset);
        run(Command::new(&bin).args(["synth", "--if-changed", "--preset", preset, "--scale", scale, "--out"]).arg(&cap))?;
        run(Command::new(&bin).arg("bake").arg(&cap).arg("--out").arg(site.join("characters").join(preset)))?;
    }
    let sydney = root.join("../shared/data/sydney");
    if sydney.join("character.toml").exists() {
        run(Command::new(&bin).arg("bake").arg(&sydney).arg("--out").arg(site.join("characters/sydney")))?;
    }
    // The web player, built when missing or older than its sources.
    let newest = |dir: &Path| -> Option<std::time::SystemTime> {
        std::fs::read_dir(dir).ok()?.filter_map(|e| e.ok()?.metadata().ok()?.modified().ok()).max()
    };
    let built = std::fs::metadata(site.join("pkg/webgl/surfcast_client_bg.wasm")).and_then(|m| m.modified()).ok();
    let sources = [
        root.join("static"),
        root.join("client-wasm/src"),
        root.join("client-wasm/src/render"),
        root.join("client-wasm/src/engine"),
        root.join("client-wasm/src/stream"),
    ]
    .iter()
    .filter_map(|d| newest(d))
    .max();
    if built.is_none() || sources > built {
        dist::dist(root, &site)?;
    }
    eprintln!("baked characters are in {}; serving them (Ctrl-C stops)", site.display());
    run(Command::new(&bin).arg("serve").arg("--root").arg(&site).args(["--addr", "127.0.0.1:8080"]))
}
