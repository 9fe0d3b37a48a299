//! `cargo xtask bench extract`: texture extraction from cameras (the paper's section 3.1.2) on
//! dan at paper scale (1024x1024 textures, six frames of each motion), rendered by `surfcast
//! synth --cameras 16 --camera-size 1024`: PSNR against the true textures over the texels seen,
//! and seconds per texture, for 4, 8 and 16 of the cameras and 1, 3 and 5 blended per texel.

use std::path::Path;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use xtask::characters::{Cameras, Synth};

use crate::ctx::Ctx;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Extract {
    /// The textures' side, pixels.
    pub texture: u32,
    pub camera_size: u32,
    pub rows: Vec<ExtractRow>,
}

/// Extraction from `cameras` cameras blending `best` per texel, over the frames measured.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ExtractRow {
    pub cameras: usize,
    pub best: usize,
    pub psnr_median_db: f64,
    pub psnr_worst_db: f64,
    pub seconds_median: f64,
    pub seconds_max: f64,
    /// The share of texels some camera sees, mean over the frames.
    pub seen: f64,
    pub frames: usize,
}

/// A capture beside `full` that uses a `1/step` share of its cameras and blends `best` per texel
/// (links to the frames, textures and camera images; its own calibration and character.toml).
fn variant(full: &Path, dir: &Path, step: usize, best: usize) -> Result<()> {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir.join("cameras"))?;
    for entry in ["motions", "textures", "topology.obj"] {
        std::os::unix::fs::symlink(full.join(entry), dir.join(entry))?;
    }
    let toml = std::fs::read_to_string(full.join("character.toml"))?;
    std::fs::write(dir.join("character.toml"), format!("extract_best = {best}\n{toml}"))?;
    let cams = std::fs::read_to_string(full.join("cameras/cameras.toml"))?;
    let blocks: Vec<&str> = cams.split("[[camera]]").skip(1).collect();
    // The ring alternates low and high cameras: keep every step-th, one position on every
    // other time, so that a subset alternates too.
    let kept: String = (0..blocks.len() / step)
        .filter_map(|k| blocks.get(k * step + (k % 2) * usize::from(step > 1)))
        .map(|b| format!("[[camera]]{b}"))
        .collect();
    std::fs::write(dir.join("cameras/cameras.toml"), kept)?;
    for e in std::fs::read_dir(full.join("cameras"))? {
        let e = e?;
        if e.file_type()?.is_dir() {
            std::os::unix::fs::symlink(e.path(), dir.join("cameras").join(e.file_name()))?;
        }
    }
    Ok(())
}

pub fn run(ctx: &Ctx) -> Result<Extract> {
    let work = ctx.work.join("extract");
    std::fs::create_dir_all(&work)?;
    let (cameras, fraction) = (16u32, 0.03f32);
    let full = work.join("dan-cameras");
    Synth::new("dan", "paper")
        .fraction(fraction)
        .cameras(Cameras { count: cameras, size: 1024, noise: None })
        .make(&ctx.bin, &full, true)?;
    // A baked character for inspect to open: the same frames from texture files (quick to bake;
    // the textures measured are extracted again by inspect).
    let plain = ctx.capture(Synth::new("dan", "paper").fraction(fraction))?;
    let baked = work.join("baked");
    ctx.bake(&plain, &baked, &["--texture-levels", "64"])?;
    let counts: &[usize] = if ctx.quick { &[8] } else { &[4, 8, 16] };
    let bests: &[usize] = if ctx.quick { &[1, 3] } else { &[1, 3, 5] };
    let mut rows = Vec::new();
    for &count in counts {
        for &best in bests {
            let dir = work.join(format!("c{count}-n{best}"));
            variant(&full, &dir, cameras as usize / count, best)?;
            let r = ctx.inspect(&baked, Some(&dir))?;
            let figures = r.extraction_psnr_db.filter(|f| !f.is_empty()).context("inspect gave no extraction figures")?;
            let mut db: Vec<f64> = figures.iter().map(|f| f.psnr_db).collect();
            let mut secs: Vec<f64> = figures.iter().map(|f| f.seconds).collect();
            let seen: f64 = figures.iter().map(|f| f.seen).sum::<f64>() / figures.len() as f64;
            db.sort_by(f64::total_cmp);
            secs.sort_by(f64::total_cmp);
            let (median, worst, s) = (db[db.len() / 2], db[0], secs[secs.len() / 2]);
            println!(
                "extraction dan 1024x1024 from {count} cameras of 1024x1024, best {best}: PSNR median {median:.2} dB, worst {worst:.2} dB over {} frames (target >= 30 dB at 8 cameras); {s:.2} s per texture, median (target < 1 s); {:.0}% of texels seen",
                db.len(),
                seen * 100.0
            );
            rows.push(ExtractRow {
                cameras: count,
                best,
                psnr_median_db: median,
                psnr_worst_db: worst,
                seconds_median: s,
                seconds_max: secs[secs.len() - 1],
                seen,
                frames: db.len(),
            });
        }
    }
    Ok(Extract { texture: 1024, camera_size: 1024, rows })
}
