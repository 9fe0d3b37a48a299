//! Errors of bake, each naming the file, line or frame where the input went wrong.

use std::path::PathBuf;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum BakeError {
    #[error("{path}: {error}")]
    Io { path: PathBuf, error: std::io::Error },
    #[error("{path}: {message}")]
    Config { path: PathBuf, message: String },
    #[error("{path}:{line}: {message}")]
    Obj { path: PathBuf, line: usize, message: String },
    #[error("{path}: frame {frame} of motion '{motion}': {message}")]
    Frame { path: PathBuf, motion: String, frame: usize, message: String },
    #[error("{path}: {message}")]
    Texture { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Gltf { path: PathBuf, message: String },
    /// A camera calibration that cannot be used (`line` 0: the file as a whole).
    #[error("{}{}: {message}", path.display(), if *line > 0 { format!(":{line}") } else { String::new() })]
    Calibration { path: PathBuf, line: usize, message: String },
    #[error("motion '{motion}' has no frames (looked in {path})")]
    EmptyMotion { motion: String, path: PathBuf },
    #[error("{0}")]
    Invalid(String),
    #[error("{path}: not a baked character: {message}")]
    Baked { path: PathBuf, message: String },
    #[error("{path}: {error}")]
    Decode { path: PathBuf, error: surfcast_protocol::DecodeError },
    #[error("encoding failed: {0}")]
    Encode(#[from] surfcast_protocol::EncodeError),
    /// A video codec (AV1 or H.264) refused to code or decode a chunk.
    #[error("{0}")]
    Video(#[from] surfcast_video::VideoError),
}

pub type Result<T, E = BakeError> = std::result::Result<T, E>;

pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> BakeError {
    let path = path.into();
    move |error| BakeError::Io { path, error }
}
