//! surfcast server: hosts baked characters and the player. This crate holds the site model that
//! the HTTP service is built on: where characters live under a site root and what the catalog
//! (`GET /api/characters`) says about them.

pub mod catalog;

pub use catalog::{CatalogEntry, CatalogError, scan};
