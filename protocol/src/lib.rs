//! The surfcast baked-character format: types and codecs, no IO. Builds for wasm32.
//!
//! A baked character is a folder of static files: `manifest.bin` (see [`manifest`]), a topology
//! file ([`topology`]), and pack files of geometry chunks ([`geometry`]) and texture chunks
//! ([`texture`]). `SPEC.md` beside this crate is the normative byte-level description.

pub mod bytes;
pub mod error;
pub mod geometry;
pub mod limits;
pub mod manifest;
pub mod rangecoder;
pub mod texture;
pub mod topology;

pub use error::{DecodeError, EncodeError};
pub use limits::Limits;
pub use manifest::Manifest;
pub use topology::Topology;
