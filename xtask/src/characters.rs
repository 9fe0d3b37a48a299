//! Synthetic characters, made and baked once: the one synth-and-bake loop of the demo, the
//! browser tests and the benchmarks. A capture is made again only when its options changed
//! (`surfcast synth --if-changed`), a bake only when it is stale (see [`bake_if_stale`]).

use std::path::Path;
use std::process::Command;

use anyhow::Result;

use crate::process::run;

/// The manifest version `surfcast bake` writes now: a bake of an older version is stale.
pub const MANIFEST_VERSION: u16 = 5;

/// The chunk versions `surfcast bake` writes now, kept in a bake's options stamp: a bake with
/// other chunks (an older geometry codec) is stale.
pub const CHUNK_VERSIONS: &str = "geometry 2, texture 3, padded atlases";

/// Cameras that film a synthetic capture (bake then extracts its textures from them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cameras {
    pub count: u32,
    /// Each camera image's side, pixels.
    pub size: u32,
    /// Sensor noise (`--camera-noise`), with a per-frame calibration error; None: clean.
    pub noise: Option<u32>,
}

/// The options of one `surfcast synth`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Synth {
    pub preset: &'static str,
    /// `small` or `paper`.
    pub scale: &'static str,
    /// A share of each segment's frames (`--frames-fraction`).
    pub frames_fraction: Option<f32>,
    pub cameras: Option<Cameras>,
}

impl Synth {
    /// A preset at a scale, all its frames, its textures given.
    pub fn new(preset: &'static str, scale: &'static str) -> Synth {
        Synth { preset, scale, frames_fraction: None, cameras: None }
    }

    pub fn fraction(self, f: f32) -> Synth {
        Synth { frames_fraction: Some(f), ..self }
    }

    pub fn cameras(self, cameras: Cameras) -> Synth {
        Synth { cameras: Some(cameras), ..self }
    }

    fn args(&self) -> Vec<String> {
        let mut a = vec!["--preset".to_string(), self.preset.into(), "--scale".into(), self.scale.into()];
        if let Some(f) = self.frames_fraction {
            a.extend(["--frames-fraction".into(), f.to_string()]);
        }
        if let Some(c) = self.cameras {
            a.extend(["--cameras".into(), c.count.to_string(), "--camera-size".into(), c.size.to_string()]);
            if let Some(n) = c.noise {
                a.extend(["--camera-noise".into(), n.to_string()]);
            }
        }
        a
    }

    /// Makes the capture into `dir` with `bin` (`surfcast`), again only when its options
    /// changed; `quiet`: without its progress bars.
    pub fn make(&self, bin: &Path, dir: &Path, quiet: bool) -> Result<()> {
        run(Command::new(bin).args(["synth", "--if-changed"]).args(quiet.then_some("-q")).args(self.args()).arg("--out").arg(dir))
    }
}

/// Bakes `capture` into `out` with bake's options `extra`.
pub fn bake(bin: &Path, capture: &Path, out: &Path, extra: &[&str]) -> Result<()> {
    run(Command::new(bin).arg("bake").arg(capture).arg("--out").arg(out).args(extra))
}

/// [`bake`] quietly, unless the bake in `out` is newer than the capture, of this build's manifest
/// version, chunk versions ([`CHUNK_VERSIONS`]) and options (kept beside it in
/// `.OUT.bake-options`). Returns whether it baked. For the benchmarks' paper-scale characters,
/// which take minutes each: a new build of `surfcast` alone does not make them stale.
pub fn bake_if_stale(bin: &Path, capture: &Path, out: &Path, extra: &[&str]) -> Result<bool> {
    bake_if_stale_showing(bin, capture, out, extra, &["-q"])
}

/// [`bake_if_stale`] with `shown`: bake's options for how it shows its progress (`-q`,
/// `--progress-file FILE`), which do not make a bake stale.
pub fn bake_if_stale_showing(bin: &Path, capture: &Path, out: &Path, extra: &[&str], shown: &[&str]) -> Result<bool> {
    let stamp_path = out.with_file_name(format!(".{}.bake-options", out.file_name().and_then(|n| n.to_str()).unwrap_or("bake")));
    let options = format!("{CHUNK_VERSIONS}; {}", extra.join(" "));
    let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let manifest = out.join("manifest.bin");
    let version = std::fs::read(&manifest).ok().and_then(|m| m.get(4..6).map(|v| u16::from_le_bytes([v[0], v[1]])));
    let made = modified(&manifest);
    // A synthetic capture's stamp; a real capture's character.toml.
    let source = modified(&capture.join("synth.stamp")).or_else(|| modified(&capture.join("character.toml")));
    let fresh = made.is_some()
        && source <= made
        && version == Some(MANIFEST_VERSION)
        && std::fs::read_to_string(&stamp_path).unwrap_or_default() == options;
    if fresh {
        eprintln!("{} is up to date", out.display());
        return Ok(false);
    }
    let _ = std::fs::remove_file(&stamp_path);
    bake(bin, capture, out, &[shown, extra].concat())?;
    std::fs::write(&stamp_path, options)?;
    Ok(true)
}
