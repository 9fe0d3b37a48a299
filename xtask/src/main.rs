//! `cargo xtask <step>`: the build steps a Makefile would hold.
//!
//! - `test`: every test of the workspace, the protocol crate built for wasm32, and the web
//!   player in Chromium (`test browser`: only that part).
//! - `demo`: builds `surfcast` and the player (when stale), serves `site/` on 127.0.0.1:8080 as
//!   soon as the first demo character is baked, and bakes the others meanwhile (`demo.rs`).
//! - `dist [--site DIR | --release]`: the web player (both backends' builds) into a site folder;
//!   with `--release`, also the release build of `surfcast` carrying it, archived under
//!   `target/dist/`.
//! - `bench [PART | report] [--quick]`: the benchmarks behind the issue targets, the
//!   `surfcast-bench` crate in `bench/` (its `main.rs` lists the parts); all of them write
//!   `bench/REPORT.md` with its plots.
//! - `fuzz [--seconds N] [TARGET]`: the decoders' fuzz targets under libFuzzer.

mod browser;
mod demo;
mod deps;
mod fuzz;
mod sizes;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use xtask::dist;
use xtask::process::{cargo, run, workspace_root};
use xtask::tools::{build_packages, ensure_target};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = workspace_root();
    if matches!(args.first().map(String::as_str), Some("test" | "demo" | "dist" | "bench")) {
        build_packages()?;
    }
    match args.first().map(String::as_str) {
        Some("test") if args.get(1).map(String::as_str) == Some("browser") => browser::run_browser_tests(&root),
        Some("test") => test(&root),
        Some("demo") => demo::run(&root, &args[1..]),
        Some("dist") => {
            let (site, release) = match &args[1..] {
                [] => (root.join("site"), false),
                [flag] if flag == "--release" => (root.join("site"), true),
                [flag, dir] if flag == "--site" => (PathBuf::from(dir), false),
                _ => bail!("usage: cargo xtask dist [--site DIR | --release]"),
            };
            dist::dist(&root, &site)?;
            if release {
                release_archive(&root)?;
            }
            Ok(())
        }
        // The benchmarks are their own crate (`bench/`); this runs it.
        Some("bench") => {
            run(cargo().current_dir(&root).args(["run", "--quiet", "--locked", "-p", "surfcast-bench", "--"]).args(&args[1..]))
        }
        Some("fuzz") => fuzz::run(&root, &args[1..]),
        _ => {
            eprintln!(
                "usage: cargo xtask <test | demo [--scale small|paper] | dist [--site DIR] | bench [--quick] | bench PART [--quick] | fuzz [--seconds N] [TARGET]>"
            );
            bail!("unknown or missing step")
        }
    }
}

/// `cargo xtask dist --release`: `surfcast` built for release, carrying the player just built
/// (`target/player/`) and naming its commit (both by `cli/build.rs`), then archived
/// (`dist::archive`).
fn release_archive(root: &Path) -> Result<()> {
    // The player just built, and git's commit, whatever the shell has set.
    run(cargo()
        .current_dir(root)
        .args(["build", "--release", "--locked", "-p", "surfcast"])
        .env("SURFCAST_PLAYER_DIR", dist::player_dir(root))
        .env_remove("SURFCAST_COMMIT"))?;
    let bin = root.join("target/release/surfcast");
    let version = xtask::process::output(std::process::Command::new(&bin).arg("--version"))?;
    eprintln!("{}", version.trim());
    let number = version.split_whitespace().nth(1).context("surfcast --version names no version")?;
    let tarball = dist::archive(root, &bin, number, &root.join("target/dist"))?;
    let size = |p: &Path| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
    eprintln!("release archive: {} ({} bytes; the binary {} bytes before strip)", tarball.display(), size(&tarball), size(&bin));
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
    sizes::check(root)?;
    run(cargo().current_dir(root).args(["clippy", "--workspace", "--all-targets", "--locked", "--", "-D", "warnings"]))
        .context("clippy found something (cargo clippy --workspace --all-targets)")?;
    run(cargo().current_dir(root).args(["test", "--workspace", "--locked"]))?;
    ensure_target("wasm32-unknown-unknown")?;
    run(cargo().current_dir(root).args(["build", "--locked", "-p", "surfcast-protocol", "--target", "wasm32-unknown-unknown"]))?;
    wasm32_decoder_tests(root)?;
    browser::run_browser_tests(root)?;
    eprintln!(
        "all tests passed: the workspace, the protocol for wasm32 (its damage tests on Node), the web player in Chromium, Firefox and WebKit"
    );
    Ok(())
}
