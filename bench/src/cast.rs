//! Part `play`'s cast: dan, roxanne, ballet and sydney (the real capture) together on one
//! modelled link, with shares of the view of 0.5, 0.3, 0.2 and 0 (sydney out of view), seeded
//! 120 s sessions by `surfcast play URL URL URL URL --view ... --json`: the page's arbitrated
//! link at 8, 3 and 1.5 Mbit/s side by side with the baselines that know nothing of the view
//! (one link with each session planning alone; a link each of a quarter of the rate), and
//! sydney brought into view at 30 s.

use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use xtask::process::output;

use crate::ctx::Ctx;
use crate::figures::{Played, level_shares};

/// The cast, in the order of its URLs, and its shares of the view.
pub const CAST: [(&str, f32); 4] = [("dan", 0.5), ("roxanne", 0.3), ("ballet", 0.2), ("sydney", 0.0)];
/// (bandwidth, round trip, sharing, a change of view): the links of the single sessions' table.
const RUNS: [(&str, &str, &str, Option<&str>); 9] = [
    ("8mbit", "50ms", "arbitrated", None),
    ("8mbit", "50ms", "independent", None),
    ("8mbit", "50ms", "split", None),
    ("3mbit", "100ms", "arbitrated", None),
    ("3mbit", "100ms", "independent", None),
    ("3mbit", "100ms", "split", None),
    ("1.5mbit", "150ms", "arbitrated", None),
    ("1.5mbit", "150ms", "independent", None),
    ("8mbit", "50ms", "arbitrated", Some("sydney=0.3")),
];
/// When the change of view comes, seconds from the cast's first frame.
pub const SHOWN_AT: &str = "30s";

/// One run of the cast.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CastRow {
    pub bandwidth: String,
    pub rtt: String,
    pub sharing: String,
    /// The change of view at `SHOWN_AT`, if any.
    pub view_at: Option<String>,
    pub report: CastPlayed,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CastPlayed {
    pub link: CastLink,
    pub characters: Vec<CastCharacter>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CastLink {
    pub bytes: u64,
    pub requests: u64,
    pub stalls: u64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CastCharacter {
    pub name: String,
    pub fetches_after_first_chunk: u64,
    pub shown: Vec<CastShown>,
    #[serde(flatten)]
    pub report: Played,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CastShown {
    pub t: f64,
    pub first_frame_after_s: Option<f64>,
    pub top_level_after_s: Option<f64>,
}

impl CastShown {
    /// "at 30 s: frame after 0.00 s, top level after 0.10 s".
    pub fn describe(&self) -> String {
        let secs = |x: Option<f64>| x.map_or("never".into(), |t| format!("{t:.2} s"));
        format!("at {:.0} s: frame after {}, top level after {}", self.t, secs(self.first_frame_after_s), secs(self.top_level_after_s))
    }
}

impl CastCharacter {
    /// Percent of its frames drawn at the top level.
    pub fn top_pct(&self) -> f64 {
        level_shares(&self.report.texture_level_histogram).0
    }
}

/// Every run of the cast against the server at `port` serving `site` (which must hold the four).
pub fn run(ctx: &Ctx, port: u16, seed: &str) -> Result<Vec<CastRow>> {
    let urls: Vec<String> = CAST.iter().map(|(c, _)| format!("http://127.0.0.1:{port}/characters/{c}/")).collect();
    let view: Vec<String> = CAST.iter().map(|(c, w)| format!("{c}={w}")).collect();
    let mut rows = Vec::new();
    for (bandwidth, rtt, sharing, view_at) in RUNS {
        let mut cmd = Command::new(&ctx.bin);
        cmd.arg("play").args(&urls).args(["--view", &view.join(","), "--sharing", sharing]);
        cmd.args(["--bandwidth", bandwidth, "--rtt", rtt, "--random", seed, "--duration", "120s", "--json"]);
        if let Some(v) = view_at {
            cmd.args(["--view-at", SHOWN_AT, v]);
        }
        let text = output(&mut cmd)?;
        let report: CastPlayed = serde_json::from_str(&text).context("surfcast play URL... --json")?;
        rows.push(CastRow {
            bandwidth: bandwidth.into(),
            rtt: rtt.into(),
            sharing: sharing.into(),
            view_at: view_at.map(String::from),
            report,
        });
    }
    print_table(&rows);
    Ok(rows)
}

/// Whether the site holds every character of the cast.
pub fn complete(site: &Path) -> bool {
    CAST.iter().all(|(c, _)| site.join("characters").join(c).join("manifest.bin").exists())
}

fn print_table(rows: &[CastRow]) {
    let weights: Vec<String> = CAST.iter().map(|(c, w)| format!("{c} {w}")).collect();
    println!("\ncast: four characters on one link, shares of the view {}, seeded 120 s sessions", weights.join(", "));
    println!(
        "{:<7} {:<12} {:<11} {:<9} {:>9} {:>7} {:>7} {:>8} {:>7} {:>9}",
        "link", "sharing", "view at 30s", "char", "ttff ms", "stalls", "top %", "PSNR dB", "MB", "fetches*"
    );
    for row in rows {
        for c in &row.report.characters {
            let r = &c.report;
            println!(
                "{:<7} {:<12} {:<11} {:<9} {:>9.0} {:>7} {:>7.1} {:>8.2} {:>7.2} {:>9}",
                row.bandwidth,
                row.sharing,
                row.view_at.as_deref().unwrap_or("-"),
                c.name,
                r.ttff_ms.unwrap_or(f64::NAN),
                r.stalls,
                c.top_pct(),
                r.displayed_texture_psnr_db.unwrap_or(f64::NAN),
                r.bytes.total as f64 / 1e6,
                c.fetches_after_first_chunk
            );
            for s in &c.shown {
                let secs = |x: Option<f64>| x.map_or("never".into(), |t| format!("{t:.2} s"));
                println!(
                    "        shown at {:.0} s: a frame after {}, the top level after {}",
                    s.t,
                    secs(s.first_frame_after_s),
                    secs(s.top_level_after_s)
                );
            }
        }
    }
    println!(
        "(* fetches after the first chunk.) targets: at 8 Mbit/s arbitrated no stall, dan (the largest) >= 95% at the top level, sydney no fetch after its first chunk; at 3 Mbit/s no stall in the three in view; sydney brought into view at the top level within 1.5 s"
    );
}
