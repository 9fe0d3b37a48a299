//! `cargo xtask bench scale-out`: a baked site is immutable static files, so any static server,
//! CDN or object store can carry it. This serves the paper-scale site from a plain nginx (with
//! the cache and CORS headers a CDN needs, `NGINX_SITE` below) beside `surfcast serve`, plays
//! the same seeded sessions headless from both, and compares what the player saw.

use std::process::Command;

use anyhow::{Result, bail};
use serde_json::{Value, json};

use crate::bench::Ctx;
use crate::bench_server::Nginx;
use crate::{bench_play, bench_server, free_port, output, serve};

/// The nginx server block for a site of baked characters, as a CDN origin would be set up:
/// content-addressed files (a 16-hex-digit hash in the name) cached for a year as immutable,
/// `manifest.bin` revalidated on every use, byte ranges (nginx's default), the precompressed
/// page and player (`gzip_static`), and CORS so that players on other sites can read ranges.
pub const NGINX_SITE: &str = r#"server {
  listen 127.0.0.1:PORT;
  root SITE;
  gzip_static on;
  location ~ "\.[0-9a-f]{16}\.(bin|pack)$" {
    add_header Cache-Control "public, max-age=31536000, immutable" always;
    add_header Access-Control-Allow-Origin "*" always;
    add_header Access-Control-Expose-Headers "Content-Range, Content-Length, ETag, Accept-Ranges" always;
  }
  location / {
    add_header Cache-Control "no-cache" always;
    add_header Access-Control-Allow-Origin "*" always;
    add_header Access-Control-Expose-Headers "Content-Range, Content-Length, ETag, Accept-Ranges" always;
  }
}"#;

pub fn run(ctx: &Ctx) -> Result<Value> {
    bench_server::ensure_tools()?;
    let presets: &[&str] = if ctx.quick { &["dan"] } else { &["dan", "roxanne", "ballet"] };
    let site = bench_play::paper_site(&ctx.root, &ctx.bin, presets)?;
    let work = ctx.work.join("scale-out");
    std::fs::create_dir_all(&work)?;
    let (ours, theirs) = (free_port()?, free_port()?);
    let server_block = NGINX_SITE.replace("PORT", &theirs.to_string()).replace("SITE", &site.display().to_string());
    let surfcast = serve(&ctx.bin, &site, ours)?;
    let nginx = Nginx::start(
        &work,
        &format!("  include /etc/nginx/mime.types;\n  default_type application/octet-stream;\n{server_block}"),
        theirs,
    )?;
    let result = (|| -> Result<Vec<Value>> {
        let mut rows = Vec::new();
        for preset in presets {
            let mut reports = Vec::new();
            for port in [ours, theirs] {
                let text = output(Command::new(&ctx.bin).args([
                    "play",
                    &format!("http://127.0.0.1:{port}/characters/{preset}/"),
                    "--bandwidth",
                    "8mbit",
                    "--rtt",
                    "50ms",
                    "--random",
                    "42",
                    "--duration",
                    "60s",
                    "--json",
                ]))?;
                reports.push(serde_json::from_str::<Value>(&text)?);
            }
            let keys = ["ttff_ms", "stalls", "frames_played", "requests"];
            let same = keys.iter().all(|k| reports[0][k] == reports[1][k]) && reports[0]["bytes"]["total"] == reports[1]["bytes"]["total"];
            println!(
                "{preset}: from surfcast serve ttff {} ms, {} stalls, {} bytes, {} requests; from nginx ttff {} ms, {} stalls, {} bytes, {} requests: {}",
                reports[0]["ttff_ms"],
                reports[0]["stalls"],
                reports[0]["bytes"]["total"],
                reports[0]["requests"],
                reports[1]["ttff_ms"],
                reports[1]["stalls"],
                reports[1]["bytes"]["total"],
                reports[1]["requests"],
                if same { "the same session" } else { "DIFFERENT" }
            );
            rows.push(json!({ "character": preset, "surfcast": reports[0], "nginx": reports[1], "same": same }));
        }
        Ok(rows)
    })();
    drop(nginx);
    drop(surfcast);
    let rows = result?;
    if let Some(r) = rows.iter().find(|r| r["same"] != true) {
        bail!("the player streamed {} differently from nginx than from surfcast serve", r["character"]);
    }
    Ok(json!({ "nginx_server_block": NGINX_SITE, "rows": rows }))
}
