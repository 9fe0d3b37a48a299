//! What a page asks of a manifest before it makes a player: the files to fetch and the codec
//! strings to ask its decoders about.

use surfcast_protocol::Limits;
use wasm_bindgen::prelude::*;

use super::{js_err, json};

/// The topology file a manifest names (the page fetches it before creating the player).
#[wasm_bindgen]
pub fn topology_path(manifest: &[u8]) -> Result<String, JsValue> {
    surfcast_protocol::Manifest::decode(manifest, &Limits::default()).map(|m| m.topology.path).map_err(js_err)
}

/// The codec strings of a manifest's video ladders, as JSON: `[[codec, [string, ...]], ...]` in
/// the manifest's order (AV1, then H.264, where baked): the page asks
/// `VideoDecoder.isConfigSupported` about each before it picks a ladder.
#[wasm_bindgen]
pub fn video_codec_strings(manifest: &[u8]) -> Result<String, JsValue> {
    let m = surfcast_protocol::Manifest::decode(manifest, &Limits::default()).map_err(js_err)?;
    let mut ladders: Vec<(&str, Vec<&str>)> = Vec::new();
    for l in m.textures.levels.iter().filter(|l| l.codec.is_video()) {
        match ladders.iter_mut().find(|(c, _)| *c == l.codec.name()) {
            Some((_, strings)) => strings.push(&l.codec_string),
            None => ladders.push((l.codec.name(), vec![&l.codec_string])),
        }
    }
    Ok(json(&ladders))
}

/// The geometry pack a manifest names (pack 0).
#[wasm_bindgen]
pub fn geometry_pack_path(manifest: &[u8]) -> Result<String, JsValue> {
    let m = surfcast_protocol::Manifest::decode(manifest, &Limits::default()).map_err(js_err)?;
    m.packs.first().map(|p| p.path.clone()).ok_or_else(|| js_err("the manifest names no packs"))
}

/// The paths of the packs a manifest names, in order, as JSON.
#[wasm_bindgen]
pub fn pack_paths(manifest: &[u8]) -> Result<String, JsValue> {
    let m = surfcast_protocol::Manifest::decode(manifest, &Limits::default()).map_err(js_err)?;
    Ok(json(&m.packs.iter().map(|p| p.path.as_str()).collect::<Vec<_>>()))
}
