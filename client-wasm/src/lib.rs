//! The surfcast player. Platform-free parts (no IO; time and network come in as inputs) so they
//! run natively in tests and in the browser from the same code:
//!
//! - [`stream`]: the character as the player holds it, and the checked path from fetched bytes to
//!   decoded frames. The scheduler, cache and eviction grow here.
//!
//! The engine (motion graph traversal), renderer (wgpu) and web glue (the only code that touches
//! wasm-bindgen / web-sys) come as their own modules.

pub mod engine;
#[cfg(feature = "render")]
pub mod render;
pub mod stream;
#[cfg(all(feature = "web", target_arch = "wasm32"))]
pub mod web;
