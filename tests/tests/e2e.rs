//! End-to-end tests across crates: capture -> bake -> inspect / catalog / player decode.

mod bad_input;
mod bake_outputs;
mod extraction;
mod graph;
mod play;
mod render;
mod serve;
