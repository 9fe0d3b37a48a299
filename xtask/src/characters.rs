//! Synthetic characters, made and baked once: the one synth-and-bake loop of the demo, the
//! browser tests and the benchmarks. A capture is made again only when its options changed
//! (`surfcast synth --if-changed`), a bake only when its capture's content or options changed
//! ([`bake_key`]: see [`bake_if_stale`] and [`bake_json_cached`]).

use std::path::Path;
use std::process::Command;

use anyhow::Result;

use crate::process::{output, run};

/// The manifest version `surfcast bake` writes now: a bake of an older version is stale.
pub const MANIFEST_VERSION: u16 = 6;

/// The chunk versions `surfcast bake` writes now, kept in a bake's options stamp: a bake with
/// other chunks (an older geometry codec) is stale.
pub const CHUNK_VERSIONS: &str = "geometry 3, topology 2, texture 3, padded atlases";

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

/// The code that makes a bake, as one digest: every source file of the crates bake's output
/// depends on (bake, video, protocol) and Cargo.lock (the encoders' versions). A change to what
/// bake writes that bumps no format version (a quality search, a default) changes it too.
fn bake_code() -> Result<&'static str> {
    static DIGEST: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    if let Some(d) = DIGEST.get() {
        return Ok(d);
    }
    let root = crate::process::workspace_root();
    let mut files = vec![root.join("Cargo.lock")];
    for krate in ["bake", "video", "protocol"] {
        files.extend(crate::tree::files_beneath(&root.join(krate).join("src"))?);
    }
    let mut h = blake3::Hasher::new();
    crate::tree::hash_files(&mut h, &root, &files)?;
    Ok(DIGEST.get_or_init(|| h.finalize().to_hex().to_string()))
}

/// What a bake is made from, as one hex digest: every file of the capture folder (its path
/// inside the folder and its bytes; for a glTF file, every file of the folder it is in, where
/// its buffers and images lie), bake's options `extra`, this build's manifest and chunk
/// versions, and the code that bakes ([`bake_code`]). Two bakes with the same key are the same
/// bytes (a bake is deterministic).
pub fn bake_key(capture: &Path, extra: &[&str]) -> Result<String> {
    let capture = if capture.is_file() { capture.parent().unwrap_or(Path::new(".")) } else { capture };
    let mut h = blake3::Hasher::new();
    h.update(format!("manifest {MANIFEST_VERSION}; {CHUNK_VERSIONS}; code {}; options {}\n", bake_code()?, extra.join(" ")).as_bytes());
    crate::tree::hash_files(&mut h, capture, &crate::tree::files_beneath(capture)?)?;
    Ok(h.finalize().to_hex().to_string())
}

/// A bake's [`bake_key`] and where it is kept beside the bake (hidden: `.OUT.bake-key`), with
/// what `bake --json` printed (`.OUT.bake.json`) where that is kept too.
struct Stamp {
    key: String,
    key_path: std::path::PathBuf,
    printed_path: std::path::PathBuf,
}

impl Stamp {
    fn of(capture: &Path, out: &Path, extra: &[&str]) -> Result<Stamp> {
        let beside = |what: &str| out.with_file_name(format!(".{}.{what}", out.file_name().and_then(|n| n.to_str()).unwrap_or("bake")));
        Ok(Stamp { key: bake_key(capture, extra)?, key_path: beside("bake-key"), printed_path: beside("bake.json") })
    }

    /// Whether the bake in `out` was made from this key.
    fn current(&self, out: &Path) -> bool {
        out.join("manifest.bin").is_file() && std::fs::read_to_string(&self.key_path).is_ok_and(|k| k == self.key)
    }

    /// Bakes with `bake_it` (what it returns: what bake printed, to keep), the old key gone
    /// first so that a bake that fails is not taken for current.
    fn bake(&self, bake_it: impl FnOnce() -> Result<Option<String>>) -> Result<Option<String>> {
        let _ = std::fs::remove_file(&self.key_path);
        let printed = bake_it()?;
        if let Some(text) = &printed {
            std::fs::write(&self.printed_path, text)?;
        }
        std::fs::write(&self.key_path, &self.key)?;
        Ok(printed)
    }
}

/// [`bake`] quietly, unless the bake in `out` was made from this capture's content with these
/// options ([`bake_key`], kept beside it in `.OUT.bake-key`). Returns whether it baked. For the
/// paper-scale characters, which take minutes each: a new build of `surfcast` alone does not
/// make them stale.
pub fn bake_if_stale(bin: &Path, capture: &Path, out: &Path, extra: &[&str]) -> Result<bool> {
    bake_if_stale_showing(bin, capture, out, extra, &["-q"])
}

/// [`bake_if_stale`] with `shown`: bake's options for how it shows its progress (`-q`,
/// `--progress-file FILE`), which do not make a bake stale.
pub fn bake_if_stale_showing(bin: &Path, capture: &Path, out: &Path, extra: &[&str], shown: &[&str]) -> Result<bool> {
    let stamp = Stamp::of(capture, out, extra)?;
    if stamp.current(out) {
        eprintln!("{} is up to date", out.display());
        return Ok(false);
    }
    stamp.bake(|| bake(bin, capture, out, &[shown, extra].concat()).map(|()| None))?;
    Ok(true)
}

/// `surfcast bake CAPTURE --out OUT -q --json EXTRA`, or when the bake in `out` was made from
/// the same capture content and options ([`bake_key`]), what that bake printed then (its stage
/// times included): the benchmarks' bakes, cached.
pub fn bake_json_cached(bin: &Path, capture: &Path, out: &Path, extra: &[&str]) -> Result<String> {
    let stamp = Stamp::of(capture, out, extra)?;
    if stamp.current(out)
        && let Ok(text) = std::fs::read_to_string(&stamp.printed_path)
    {
        eprintln!("{} is up to date (the bake of this capture and options, cached)", out.display());
        return Ok(text);
    }
    let printed = stamp
        .bake(|| output(Command::new(bin).arg("bake").arg(capture).arg("--out").arg(out).args(["-q", "--json"]).args(extra)).map(Some))?;
    Ok(printed.unwrap_or_default())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bake_key_follows_the_captures_content_and_the_options() {
        let dir = std::env::temp_dir().join(format!("surfcast-bake-key-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("motions/walk")).expect("folders");
        std::fs::write(dir.join("character.toml"), "name = \"a\"\n").expect("write");
        std::fs::write(dir.join("motions/walk/0000.obj"), "v 0 0 0\n").expect("write");
        let key = |extra: &[&str]| bake_key(&dir, extra).expect("hashes");
        let first = key(&[]);
        assert_eq!(first, key(&[]), "the same content and options give the same key");
        assert_ne!(first, key(&["--texture-levels", "64"]));
        std::fs::write(dir.join("motions/walk/0000.obj"), "v 0 0 1\n").expect("write");
        let moved = key(&[]);
        assert_ne!(first, moved, "a frame's bytes changed");
        std::fs::rename(dir.join("motions/walk/0000.obj"), dir.join("motions/walk/0001.obj")).expect("rename");
        assert_ne!(moved, key(&[]), "a file renamed");
        // A capture that is a file (glTF) is keyed by its folder.
        std::fs::write(dir.join("a.gltf"), "{}").expect("write");
        assert_eq!(bake_key(&dir.join("a.gltf"), &[]).expect("hashes"), key(&[]));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
