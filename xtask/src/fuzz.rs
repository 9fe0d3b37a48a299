//! `cargo xtask fuzz [--seconds N] [TARGET]`: the decoders' fuzz targets (`protocol/fuzz`) under
//! libFuzzer, each for N seconds (60 by default), one after another. Installs what it needs when
//! missing: a nightly toolchain (rustup, minimal profile) and cargo-fuzz (into `target/tools`).
//! Each target's corpus lives in `target/fuzz/corpus/TARGET`, seeded from the golden vectors
//! (`protocol/tests/golden`) and kept between runs; crashes land in
//! `target/fuzz/artifacts/TARGET`. Prints executions and crashes per target, and fails when a
//! target crashed: each crash is to become a case of `protocol/tests/damage.rs`.
//! Not part of `cargo xtask test` (too long for every run).

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};
use xtask::process::{self, cargo, output};

/// The targets of `protocol/fuzz/Cargo.toml`, and the golden files that seed each.
pub const TARGETS: [(&str, &str); 4] =
    [("manifest", "manifest.bin"), ("topology", "topology.bin"), ("geometry", "geometry.bin"), ("texture", "texture.bin")];

fn usage() -> String {
    format!("usage: cargo xtask fuzz [--seconds N] [{}]", TARGETS.map(|t| t.0).join(" | "))
}

/// cargo-fuzz under `target/tools`, installed there once.
fn cargo_fuzz(root: &Path) -> Result<PathBuf> {
    let tools = root.join("target/tools");
    let bin = tools.join("bin/cargo-fuzz");
    if !bin.exists() {
        eprintln!("installing cargo-fuzz into {}", tools.display());
        process::run(cargo().args(["install", "--locked", "cargo-fuzz", "--root"]).arg(&tools))?;
    }
    Ok(bin)
}

fn ensure_nightly() -> Result<()> {
    let list = output(Command::new("rustup").args(["toolchain", "list"]))?;
    if !list.lines().any(|l| l.starts_with("nightly")) {
        eprintln!("installing a nightly toolchain (cargo-fuzz builds with it)");
        process::run(Command::new("rustup").args(["toolchain", "install", "nightly", "--profile", "minimal"]))?;
    }
    Ok(())
}

/// Seeds `corpus` with every golden file named `file` (all versions).
fn seed(root: &Path, corpus: &Path, file: &str) -> Result<usize> {
    std::fs::create_dir_all(corpus)?;
    let mut n = 0;
    let golden = root.join("protocol/tests/golden");
    for version in std::fs::read_dir(&golden).with_context(|| golden.display().to_string())? {
        let src = version?.path().join(file);
        if src.is_file() {
            let name = format!("golden-{}-{file}", src.parent().and_then(|p| p.file_name()).and_then(|n| n.to_str()).unwrap_or("v"));
            std::fs::copy(&src, corpus.join(name))?;
            n += 1;
        }
    }
    Ok(n)
}

/// (executions, seconds) from libFuzzer's closing line "Done N runs in S second(s)".
fn done_line(text: &str) -> Option<(u64, u64)> {
    let line = text.lines().rev().find(|l| l.starts_with("Done ") && l.contains(" runs in "))?;
    let mut words = line.split_whitespace();
    let runs = words.nth(1)?.parse().ok()?;
    let secs = words.nth(2)?.parse().ok()?;
    Some((runs, secs))
}

pub fn run(root: &Path, args: &[String]) -> Result<()> {
    let mut seconds = 60u64;
    let mut only = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--seconds" => seconds = it.next().and_then(|v| v.parse().ok()).filter(|&s| s > 0).with_context(usage)?,
            t if TARGETS.iter().any(|x| x.0 == t) => only = Some(t.to_string()),
            _ => bail!("{}", usage()),
        }
    }
    ensure_nightly()?;
    let fuzz = cargo_fuzz(root)?;
    let work = root.join("target/fuzz");
    let mut rows = Vec::new();
    let mut crashed = Vec::new();
    for (target, golden) in TARGETS.iter().filter(|t| only.as_deref().is_none_or(|o| o == t.0)) {
        let corpus = work.join("corpus").join(target);
        let seeds = seed(root, &corpus, golden)?;
        let artifacts = work.join("artifacts").join(target);
        std::fs::create_dir_all(&artifacts)?;
        let before = std::fs::read_dir(&artifacts)?.count();
        eprintln!("fuzzing {target} for {seconds} s ({seeds} golden seeds, corpus {})", corpus.display());
        let out = Command::new(&fuzz)
            .current_dir(root.join("protocol/fuzz"))
            .args(["fuzz", "run", "--target-dir"])
            .arg(work.join("build"))
            .arg(target)
            .arg(&corpus)
            .arg("--")
            .arg(format!("-max_total_time={seconds}"))
            .arg(format!("-artifact_prefix={}/", artifacts.display()))
            .env("RUSTUP_TOOLCHAIN", "nightly")
            .output()
            .with_context(|| format!("running cargo fuzz run {target}"))?;
        let text = String::from_utf8_lossy(&out.stderr);
        let found = std::fs::read_dir(&artifacts)?.count() - before;
        let (runs, secs) = done_line(&text).unwrap_or((0, 0));
        if !out.status.success() && found == 0 {
            bail!(
                "cargo fuzz run {target} failed without a crash artifact:\n{}",
                text.lines().rev().take(30).collect::<Vec<_>>().into_iter().rev().collect::<Vec<_>>().join("\n")
            );
        }
        let corpus_files = std::fs::read_dir(&corpus)?.count();
        println!("{target}: {runs} executions in {secs} s, {found} crashes, corpus {corpus_files} inputs");
        rows.push((target.to_string(), runs, secs, found));
        if found > 0 {
            crashed.push(format!("{target} ({})", artifacts.display()));
        }
    }
    if !crashed.is_empty() {
        bail!("crashes found: {} (make each a case of protocol/tests/damage.rs)", crashed.join(", "));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn libfuzzers_closing_line_is_read() {
        let text = "#1024 pulse cov: 10\nDone 123456 runs in 61 second(s)\n";
        assert_eq!(done_line(text), Some((123_456, 61)));
        assert_eq!(done_line("no such line"), None);
    }

    #[test]
    fn every_target_of_the_fuzz_crate_is_listed_and_seeded() {
        let root = xtask::process::workspace_root();
        let manifest = std::fs::read_to_string(root.join("protocol/fuzz/Cargo.toml")).expect("fuzz Cargo.toml");
        let bins = manifest.matches("[[bin]]").count();
        assert_eq!(bins, TARGETS.len(), "protocol/fuzz has {bins} targets");
        for (t, golden) in TARGETS {
            assert!(manifest.contains(&format!("name = \"{t}\"")), "{t}");
            assert!(root.join("protocol/tests/golden/v1").join(golden).exists(), "{golden}");
        }
    }
}
