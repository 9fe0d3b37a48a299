//! `WebLink`: the link the characters of one page share ([`SharedLink`]): a page makes one per
//! wasm build and every `WebPlayer` of that build joins it.

use wasm_bindgen::prelude::*;

use crate::stream::SharedLink;

#[wasm_bindgen]
#[derive(Debug, Default)]
pub struct WebLink {
    pub(super) link: SharedLink,
}

#[wasm_bindgen]
impl WebLink {
    #[wasm_bindgen(constructor)]
    pub fn new() -> WebLink {
        WebLink { link: SharedLink::new() }
    }

    /// The sessions on the link now.
    pub fn sessions(&self) -> usize {
        self.link.members()
    }

    /// The link's throughput estimate, bytes per second (0 before one).
    pub fn bytes_per_s(&self) -> f64 {
        self.link.estimate().bytes_per_s
    }
}
