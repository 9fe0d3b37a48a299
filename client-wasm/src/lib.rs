//! The surfcast player. Platform-free parts (no IO; time and network come in as inputs) so they
//! run natively in tests and in the browser from the same code:
//!
//! - [`engine`]: the character animation engine (motion graph traversal, requests, blends).
//! - [`stream`]: the character as the player holds it, the checked path from fetched bytes to
//!   decoded frames, and the scheduler (what to fetch, at which texture level, what to evict).
//! - [`session`]: the one playback loop every platform drives: stalls, latency, the texture
//!   rules and the report.
//! - [`mesh`]: the mesh as drawn (placed positions with normals per render vertex, UVs), for
//!   the renderer and for a page's own scene alike.
//!
//! The renderer (`render`, wgpu) and the web bindings (`web`, the only code that touches
//! wasm-bindgen / web-sys) are features; `web` without `render` is the renderer-less build, whose
//! page draws the mesh itself (the three.js adapter).

pub mod engine;
pub mod mesh;
#[cfg(feature = "render")]
pub mod render;
pub mod session;
pub mod stream;
#[cfg(test)]
mod testing;
#[cfg(all(feature = "web", target_arch = "wasm32"))]
pub mod web;
