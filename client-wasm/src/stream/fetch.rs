//! How bytes reach the player: a platform (fetch() in the browser, an HTTP client natively, a
//! modelled link in `surfcast play`) implements [`Fetch`]; the player starts single-range
//! requests and polls for what happened. Nothing here blocks.

/// What happened to a fetch since the last poll.
#[derive(Debug, Clone, PartialEq)]
pub enum FetchEvent {
    /// Bytes `offset..offset + bytes.len()` of the range, in order.
    Data { id: u64, offset: u64, bytes: Vec<u8> },
    /// The whole range came: `seconds` from start, `first_byte_s` of them before the first byte.
    Done { id: u64, seconds: f64, first_byte_s: f64 },
    /// Failed (HTTP error, timeout, connection lost): the caller retries later.
    Failed { id: u64, reason: String },
}

pub trait Fetch {
    /// Starts fetching bytes `start..end` of `path` (relative to the character's folder).
    fn start(&mut self, id: u64, path: &str, start: u64, end: u64);
    /// Drops a fetch; no more events come for it.
    fn cancel(&mut self, id: u64);
    /// Events up to time `now` (seconds).
    fn poll(&mut self, now: f64) -> Vec<FetchEvent>;
}
