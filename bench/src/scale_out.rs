//! `cargo xtask bench scale-out`: a baked site is immutable static files, so any static server,
//! CDN or object store can carry it. This serves the paper-scale site from a plain nginx (with
//! the cache and CORS headers a CDN needs, `NGINX_SITE` below) beside `surfcast serve`, plays
//! the same seeded sessions headless from both, and compares what the player saw.

use std::process::Command;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use xtask::process::{free_port, output};
use xtask::serve::serve;

use crate::ctx::Ctx;
use crate::figures::Played;
use crate::nginx::{Nginx, ensure_tools};
use crate::play::paper_site;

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

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ScaleOut {
    pub nginx_server_block: String,
    pub rows: Vec<ScaleRow>,
}

/// One character's seeded session from each server.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ScaleRow {
    pub character: String,
    pub surfcast: Played,
    pub nginx: Played,
    /// Whether the player saw the same session from both.
    pub same: bool,
}

/// Whether two sessions are the same to the player: first frame, stalls, frames, requests and
/// bytes.
fn same(a: &Played, b: &Played) -> bool {
    a.ttff_ms == b.ttff_ms
        && a.stalls == b.stalls
        && a.frames_played == b.frames_played
        && a.requests == b.requests
        && a.bytes.total == b.bytes.total
}

pub fn run(ctx: &Ctx) -> Result<ScaleOut> {
    ensure_tools()?;
    let presets: &[&str] = if ctx.quick { &["dan"] } else { &["dan", "roxanne", "ballet"] };
    let site = paper_site(ctx, presets)?;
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
    let result = (|| -> Result<Vec<ScaleRow>> {
        let mut rows = Vec::new();
        for preset in presets {
            let mut reports = Vec::new();
            for port in [ours, theirs] {
                let url = format!("http://127.0.0.1:{port}/characters/{preset}/");
                let text = output(Command::new(&ctx.bin).args([
                    "play",
                    &url,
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
                reports.push(serde_json::from_str::<Played>(&text).with_context(|| format!("surfcast play {url} --json"))?);
            }
            let (a, b) = (reports.remove(0), reports.remove(0));
            let same = same(&a, &b);
            println!(
                "{preset}: from surfcast serve ttff {:?} ms, {} stalls, {} bytes, {} requests; from nginx ttff {:?} ms, {} stalls, {} bytes, {} requests: {}",
                a.ttff_ms,
                a.stalls,
                a.bytes.total,
                a.requests,
                b.ttff_ms,
                b.stalls,
                b.bytes.total,
                b.requests,
                if same { "the same session" } else { "DIFFERENT" }
            );
            rows.push(ScaleRow { character: preset.to_string(), surfcast: a, nginx: b, same });
        }
        Ok(rows)
    })();
    drop(nginx);
    drop(surfcast);
    let rows = result?;
    if let Some(r) = rows.iter().find(|r| !r.same) {
        bail!("the player streamed {} differently from nginx than from surfcast serve", r.character);
    }
    Ok(ScaleOut { nginx_server_block: NGINX_SITE.into(), rows })
}
