//! The browser player's bindings: the only code that touches wasm-bindgen and web-sys. The
//! playback loop, its rules and its figures are the [`Session`]'s (the same one `surfcast play`
//! drives); this side adds the GPU (the renderer on a canvas, with feature `render`) and turns
//! calls from JavaScript into session calls. Without `render` (the renderer-less build) the page
//! draws the mesh itself: the topology's triangles and UVs once (`mesh_indices`, `mesh_uvs`),
//! and after each frame played its samples' streams (`frame_stream`) and their blend. JavaScript (the page's modules) does what the browser does best: fetch() with
//! byte ranges, createImageBitmap off the main thread, requestAnimationFrame and the DOM; they
//! exchange small JSON messages and byte arrays.
//!
//! Its parts: [`player`] the `WebPlayer` the page drives, [`link`] the `WebLink` the players of
//! a page share, [`messages`] the JSON it exchanges,
//! [`manifest`] the helpers a page calls before it has a player, [`gpu`] the canvas and renderer
//! (feature `render`), and [`probes`] the measurements the benchmarks and tests load (feature
//! `bench`: not in the shipped player).

#[cfg(feature = "render")]
mod gpu;
mod link;
mod manifest;
mod messages;
mod player;
#[cfg(feature = "bench")]
mod probes;

use serde::Serialize;
use wasm_bindgen::prelude::*;

pub(crate) fn js_err(e: impl std::fmt::Display) -> JsValue {
    JsValue::from_str(&e.to_string())
}

/// A message to the page (serde_json's serializer only: no `Value` in the build, which keeps it
/// small).
pub(crate) fn json(v: &impl Serialize) -> String {
    serde_json::to_string(v).unwrap_or_default()
}
