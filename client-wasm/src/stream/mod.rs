//! Streaming: from fetched bytes to what the renderer draws.

pub mod character;
pub mod chunk;

pub use character::{Character, LoadError};
pub use chunk::{ChunkError, DecodedGeometry, verify};
