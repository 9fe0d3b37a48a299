//! `cargo xtask bench [PART | report] [--quick]`: the benchmarks behind the issues' targets.
//! Each part prints its figures next to their targets and writes `target/bench/PART.json` (with
//! `--quick`: `PART-quick.json`); `cargo xtask bench` runs every part and then writes the
//! report, `bench/REPORT.md` with its plots (with `--quick`: a small version into
//! `target/bench/quick/`, leaving the real report alone). `cargo xtask bench report` writes the
//! report again from the figures the parts last wrote, without running them. A part that cannot
//! run fails the whole run: the report is never written with a missing or old figure.
//!
//! Every part's figures are a typed struct ([`Results`] holds them all), read by the report
//! field by field: a figure a part stops giving fails to compile, not to print.
//!
//! Parts: `codec` (geometry rate against the error bound, decoding speed, texture levels),
//! `extract` (texture extraction from cameras against camera count and cameras blended),
//! `graph` (both similarity methods, k = 1 against the default, bake time against frames),
//! `play` (the headless player), `web` (the web player in Chromium), `server` (against nginx),
//! `scale-out` (the player streaming from a plain nginx).

mod codec;
mod ctx;
mod extract;
mod figures;
mod graph;
mod nginx;
mod play;
mod plot;
mod report;
mod scale_out;
mod server;
mod web;

use std::path::Path;

use anyhow::{Context, Result, bail};
use serde::Serialize;
use serde::de::DeserializeOwned;

use ctx::Ctx;

/// The parts, in the order `cargo xtask bench` runs them.
pub const PARTS: [&str; 7] = ["codec", "extract", "graph", "play", "web", "server", "scale-out"];

/// The figures of every part: what the report is written from.
#[derive(Debug)]
pub struct Results {
    pub codec: codec::Codec,
    pub extract: extract::Extract,
    pub graph: graph::GraphPart,
    pub play: play::Play,
    pub web: web::Web,
    pub server: server::Server,
    pub scale_out: scale_out::ScaleOut,
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    run(&xtask::process::workspace_root(), &args)
}

fn figures_path(ctx: &Ctx, part: &str) -> std::path::PathBuf {
    ctx.work.join(format!("{part}{}.json", if ctx.quick { "-quick" } else { "" }))
}

/// Runs one part, prints how long it took and writes its figures.
fn part<T: Serialize>(ctx: &Ctx, name: &str, run: impl FnOnce(&Ctx) -> Result<T>) -> Result<T> {
    let started = std::time::Instant::now();
    eprintln!("\n== bench {name}{} ==", if ctx.quick { " (quick)" } else { "" });
    let figures = run(ctx).with_context(|| format!("bench {name}"))?;
    let path = figures_path(ctx, name);
    std::fs::write(&path, serde_json::to_string_pretty(&figures)?).with_context(|| path.display().to_string())?;
    eprintln!("bench {name}: {:.0} s; figures in {}", started.elapsed().as_secs_f64(), path.display());
    Ok(figures)
}

/// The figures a part last wrote.
fn saved<T: DeserializeOwned>(ctx: &Ctx, name: &str) -> Result<T> {
    let path = figures_path(ctx, name);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("{}: no figures of part {name} (run cargo xtask bench {name} first)", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not the figures this build's part {name} writes", path.display()))
}

fn run(root: &Path, args: &[String]) -> Result<()> {
    let quick = args.iter().any(|a| a == "--quick");
    let names: Vec<&String> = args.iter().filter(|a| !a.starts_with("--")).collect();
    let options: Vec<&String> = args.iter().filter(|a| a.starts_with("--") && *a != "--quick").collect();
    let usage = format!("usage: cargo xtask bench [{} | report] [--quick]", PARTS.join(" | "));
    let report_only = names.first().is_some_and(|n| *n == "report");
    if names.len() > 1 || names.iter().any(|n| !PARTS.contains(&n.as_str()) && *n != "report") {
        bail!("{usage}");
    }
    if let Some(o) = options.first() {
        bail!("unknown option {o}; {usage}");
    }
    let work = root.join("target/bench");
    std::fs::create_dir_all(&work)?;
    let bin = if report_only { root.join("target/release/surfcast") } else { xtask::tools::surfcast_binary(root)? };
    let ctx = Ctx { root: root.to_path_buf(), bin, work, quick };
    let dir = if quick { ctx.work.join("quick") } else { root.join("bench") };
    if report_only {
        let results = Results {
            codec: saved(&ctx, "codec")?,
            extract: saved(&ctx, "extract")?,
            graph: saved(&ctx, "graph")?,
            play: saved(&ctx, "play")?,
            web: saved(&ctx, "web")?,
            server: saved(&ctx, "server")?,
            scale_out: saved(&ctx, "scale-out")?,
        };
        report::write(&ctx, &dir, &results)?;
        println!("wrote {}", dir.join("REPORT.md").display());
        return Ok(());
    }
    match names.first().map(|n| n.as_str()) {
        Some("codec") => {
            part(&ctx, "codec", codec::run)?;
        }
        Some("extract") => {
            part(&ctx, "extract", extract::run)?;
        }
        Some("graph") => {
            part(&ctx, "graph", graph::run)?;
        }
        Some("play") => {
            part(&ctx, "play", play::run)?;
        }
        Some("web") => {
            part(&ctx, "web", web::run)?;
        }
        Some("server") => {
            part(&ctx, "server", server::run)?;
        }
        Some("scale-out") => {
            part(&ctx, "scale-out", scale_out::run)?;
        }
        Some(_) => unreachable!("names are checked above"),
        None => {
            let results = Results {
                codec: part(&ctx, "codec", codec::run)?,
                extract: part(&ctx, "extract", extract::run)?,
                graph: part(&ctx, "graph", graph::run)?,
                play: part(&ctx, "play", play::run)?,
                web: part(&ctx, "web", web::run)?,
                server: part(&ctx, "server", server::run)?,
                scale_out: part(&ctx, "scale-out", scale_out::run)?,
            };
            report::write(&ctx, &dir, &results)?;
            println!("\nwrote {}", dir.join("REPORT.md").display());
        }
    }
    Ok(())
}
