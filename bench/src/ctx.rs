//! What every part gets: the command, where to work, whether to run small; and the commands
//! the parts run most (synth, bake, inspect), their output read into typed figures.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result};
use xtask::characters::Synth;
use xtask::process::output;

use crate::figures::{Baked, Inspect};

pub struct Ctx {
    pub root: PathBuf,
    /// The release build of `surfcast`.
    pub bin: PathBuf,
    /// `target/bench`: captures, bakes, logs, figures.
    pub work: PathBuf,
    pub quick: bool,
}

impl Ctx {
    /// A synthetic capture under `captures/` (made again only when its options changed), in a
    /// folder named after them.
    pub fn capture(&self, synth: Synth) -> Result<PathBuf> {
        let mut name = format!("{}-{}", synth.preset, synth.scale);
        if let Some(f) = synth.frames_fraction {
            name += &format!("-{f}");
        }
        self.capture_in(synth, &name)
    }

    /// A synthetic capture in `captures/NAME`.
    pub fn capture_in(&self, synth: Synth, name: &str) -> Result<PathBuf> {
        let dir = self.work.join("captures").join(name);
        synth.make(&self.bin, &dir, true)?;
        Ok(dir)
    }

    /// `surfcast inspect DIR --json [--capture C] [MORE]`.
    pub fn inspect_with<S: AsRef<std::ffi::OsStr>>(&self, dir: &Path, capture: Option<&Path>, more: &[S]) -> Result<Inspect> {
        let mut cmd = Command::new(&self.bin);
        cmd.arg("inspect").arg(dir).arg("--json");
        if let Some(c) = capture {
            cmd.arg("--capture").arg(c);
        }
        cmd.args(more);
        serde_json::from_str(&output(&mut cmd)?).with_context(|| format!("surfcast inspect {} --json", dir.display()))
    }

    pub fn inspect(&self, dir: &Path, capture: Option<&Path>) -> Result<Inspect> {
        self.inspect_with::<&str>(dir, capture, &[])
    }

    /// `surfcast bake CAPTURE --out OUT -q --json EXTRA`, again only when the capture's
    /// content or the options changed (`bake_json_cached`: a cached bake's stage times are those
    /// it was baked in).
    pub fn bake(&self, capture: &Path, out: &Path, extra: &[&str]) -> Result<Baked> {
        let text = xtask::characters::bake_json_cached(&self.bin, capture, out, extra)?;
        serde_json::from_str(&text).with_context(|| format!("surfcast bake {} --json", capture.display()))
    }
}
