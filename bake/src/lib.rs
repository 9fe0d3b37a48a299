//! surfcast bake: captures in, baked characters out, as a library of functions (the `surfcast`
//! command is a thin layer over it). Never async, never HTTP.
//!
//! - [`capture`]: a capture in memory (the model every reader makes and every stage reads).
//! - [`read`]: the readers: capture folders (`character.toml` + OBJ), OBJ, glTF 2.0 clips.
//! - [`synth`]: deterministic synthetic characters written as capture folders.
//! - [`atlas`]: which texels the mesh samples, padding the rest, errors over the covered ones.
//! - [`pipeline`]: the bake itself. [`levels`]: texture levels and JPEG. [`output`]: atomic publish.
//! - [`inspect`]: reading a baked character back, and measuring it against its capture.

pub mod atlas;
pub mod av1;
pub mod cameras;
pub mod capture;
pub mod error;
pub mod extract;
pub mod graph;
pub mod h264;
pub mod inspect;
pub mod levels;
pub mod output;
pub mod pipeline;
pub mod progress;
mod quality;
pub mod read;
pub mod synth;

pub use capture::Capture;
pub use error::BakeError;
pub use pipeline::{BakeOptions, BakeReport, bake};
pub use surfcast_protocol::manifest::TextureCodec;
pub use surfcast_video::Chroma;
