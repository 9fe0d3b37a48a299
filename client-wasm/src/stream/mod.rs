//! Streaming: from fetched bytes to what the renderer draws.
//!
//! - [`character`]: the manifest and topology as the player holds them; checked decoding.
//! - [`chunk`]: checksums before any decoder sees a byte.
//! - [`schedule`]: what to fetch next and at which texture level, what to cancel and evict.
//! - [`fetch`]: the trait through which a platform fetches byte ranges.

pub mod character;
pub mod chunk;
pub mod fetch;
pub mod schedule;

pub use character::{Character, FramePlace, LoadError, chunk_bytes, ladder_for};
pub use chunk::{ChunkError, DecodedGeometry, verify};
pub use fetch::{Fetch, FetchEvent};
pub use schedule::{
    Arrival, ChunkKey, FetchRequest, LINK_MAX_IN_FLIGHT, MAX_UPGRADES, Part, Plan, Policy, Priority, SHARED, SharedLink, Stream,
    StreamConfig, StreamStats,
};
