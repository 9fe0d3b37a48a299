//! `cargo xtask bench [PART | report] [--quick]`: the benchmarks behind the issues' targets.
//! Each part prints its figures next to their targets and writes them to `bench/figures/PART.json`,
//! kept in the repository beside the report they are written from (with `--quick`:
//! `target/bench/PART-quick.json`); `cargo xtask bench` runs every part and then writes the
//! report, `bench/REPORT.md` with its plots (with `--quick`: a small version into
//! `target/bench/quick/`, leaving the real report alone). `cargo xtask bench report` writes the
//! report again from the figures the parts last wrote, without running them: so after one part is
//! run again, in any checkout, the report is rewritten from its new figures and the others'
//! committed ones. A part that cannot run fails the whole run: the report is never written with
//! a missing figure.
//!
//! Every part's figures are a typed struct ([`Results`] holds them all), read by the report
//! field by field: a figure a part stops giving fails to compile, not to print.
//!
//! Parts: `codec` (geometry rate against the error bound, decoding speed, texture levels),
//! `extract` (texture extraction from cameras against camera count and cameras blended),
//! `graph` (both similarity methods, k = 1 against the default, bake time against frames),
//! `play` (the headless player), `web` (the web player in Chromium), `server` (against nginx),
//! `scale-out` (the player streaming from a plain nginx).

mod cast;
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

/// Where part `part`'s figures are kept: in the repository, or for `--quick` under `target/bench`.
fn figures_path(ctx: &Ctx, part: &str) -> std::path::PathBuf {
    if ctx.quick { ctx.work.join(format!("{part}-quick.json")) } else { ctx.root.join("bench/figures").join(format!("{part}.json")) }
}

/// Runs one part, prints how long it took and writes its figures.
fn part<T: Serialize>(ctx: &Ctx, name: &str, run: impl FnOnce(&Ctx) -> Result<T>) -> Result<T> {
    let started = std::time::Instant::now();
    eprintln!("\n== bench {name}{} ==", if ctx.quick { " (quick)" } else { "" });
    let figures = run(ctx).with_context(|| format!("bench {name}"))?;
    let path = figures_path(ctx, name);
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
    }
    std::fs::write(&path, serde_json::to_string_pretty(&figures)? + "\n").with_context(|| path.display().to_string())?;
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

/// Where the parts' figures come from: every part run now, only the one named, or what the
/// parts last wrote.
#[derive(Debug, Clone, Copy)]
enum Source<'a> {
    Run,
    Only(&'a str),
    Saved,
}

/// Part `name`'s figures from `source`; None where `source` runs another part only.
fn figures<T: Serialize + DeserializeOwned>(ctx: &Ctx, source: Source, name: &str, run: fn(&Ctx) -> Result<T>) -> Result<Option<T>> {
    match source {
        Source::Saved => saved(ctx, name).map(Some),
        Source::Only(only) if only != name => Ok(None),
        Source::Run | Source::Only(_) => part(ctx, name, run).map(Some),
    }
}

fn run(root: &Path, args: &[String]) -> Result<()> {
    let quick = args.iter().any(|a| a == "--quick");
    let names: Vec<&String> = args.iter().filter(|a| !a.starts_with("--")).collect();
    let options: Vec<&String> = args.iter().filter(|a| a.starts_with("--") && *a != "--quick").collect();
    let usage = format!("usage: cargo xtask bench [{} | report] [--quick]", PARTS.join(" | "));
    if names.len() > 1 || names.iter().any(|n| !PARTS.contains(&n.as_str()) && *n != "report") {
        bail!("{usage}");
    }
    if let Some(o) = options.first() {
        bail!("unknown option {o}; {usage}");
    }
    let work = root.join("target/bench");
    std::fs::create_dir_all(&work)?;
    let source = match names.first() {
        Some(n) if *n == "report" => Source::Saved,
        Some(n) => Source::Only(n.as_str()),
        None => Source::Run,
    };
    // The report from saved figures runs nothing: no build of the command for it.
    let bin = if matches!(source, Source::Saved) { root.join("target/release/surfcast") } else { xtask::tools::surfcast_binary(root)? };
    let ctx = Ctx { root: root.to_path_buf(), bin, work, quick };
    let dir = if quick { ctx.work.join("quick") } else { root.join("bench") };
    // The parts in the order they run; the report once every part's figures are in.
    let all = (
        figures(&ctx, source, "codec", codec::run)?,
        figures(&ctx, source, "extract", extract::run)?,
        figures(&ctx, source, "graph", graph::run)?,
        figures(&ctx, source, "play", play::run)?,
        figures(&ctx, source, "web", web::run)?,
        figures(&ctx, source, "server", server::run)?,
        figures(&ctx, source, "scale-out", scale_out::run)?,
    );
    if let (Some(codec), Some(extract), Some(graph), Some(play), Some(web), Some(server), Some(scale_out)) = all {
        let results = Results { codec, extract, graph, play, web, server, scale_out };
        report::write(&ctx, &dir, &results)?;
        println!("\nwrote {}", dir.join("REPORT.md").display());
    }
    Ok(())
}
