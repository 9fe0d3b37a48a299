//! The surfcast player. Platform-free parts (no IO; time and network come in as inputs) so they
//! run natively in tests and in the browser from the same code:
//!
//! - [`engine`]: the character animation engine (motion graph traversal, requests, blends).
//! - [`stream`]: the character as the player holds it, the checked path from fetched bytes to
//!   decoded frames, and the scheduler (what to fetch, at which texture level, what to evict).
//! - [`session`]: the one playback loop every platform drives: stalls, latency, the texture
//!   rules and the report.
//!
//! The renderer (`render`, wgpu) and the web bindings (`web`, the only code that touches
//! wasm-bindgen / web-sys) are features.

pub mod engine;
#[cfg(feature = "render")]
pub mod render;
pub mod session;
pub mod stream;
#[cfg(test)]
mod testing;
#[cfg(all(feature = "web", target_arch = "wasm32"))]
pub mod web;
