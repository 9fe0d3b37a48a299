//! The readers of captures into the model (`crate::capture`): capture folders ([`folder`]),
//! OBJ files ([`obj`]), glTF clips ([`gltf`]), and the canonical topology every reader makes
//! ([`topology`]).

pub mod folder;
pub mod gltf;
pub mod obj;
pub mod topology;

use std::path::Path;

use crate::capture::{Capture, LoadOptions};
use crate::error::{BakeError, Result};
use folder::CONFIG_FILE;

impl Capture {
    /// Reads a capture: a folder with `character.toml`, or a `.gltf` / `.glb` file.
    pub fn load(path: &Path, options: &LoadOptions) -> Result<Self> {
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("gltf" | "glb") => {
                let f = options.gltf_fps;
                if !(f > 0.0 && f.is_finite() && f <= 1000.0) {
                    return Err(BakeError::Invalid(format!("glTF sampling rate {f} must be in (0, 1000] frames per second")));
                }
                gltf::load(path, f)
            }
            _ if path.is_dir() => folder::load_folder(path, options.progress),
            _ if !path.exists() => Err(BakeError::Config { path: path.into(), message: "no such file or folder".into() }),
            _ => Err(BakeError::Config {
                path: path.into(),
                message: format!("not a capture: expected a folder with {CONFIG_FILE} or a .gltf/.glb file"),
            }),
        }
    }
}
