//! Measurements for the benchmarks and the browser tests (feature `bench`, built into
//! `pkg/bench/` only: the shipped player has none): geometry decoding speed in this browser's
//! wasm, and one frame of a character as `surfcast render` draws it.

use surfcast_protocol::Limits;
use surfcast_protocol::manifest::TextureCodec;
use wasm_bindgen::prelude::*;

use super::js_err;
use crate::mesh::frame_vertices;
use crate::stream::Character;

/// Geometry decoding speed here (frames/s): every geometry chunk of the character, verified,
/// decoded and dequantised, repeated until a run lasts 0.2 s; the median of 5 runs (as
/// `surfcast inspect --decode` measures natively, which skips the CRC check).
#[wasm_bindgen]
pub fn decode_rate(manifest: &[u8], topology: &[u8], pack: &[u8]) -> Result<f64, JsValue> {
    let c = Character::load(manifest, topology, Limits::default()).map_err(js_err)?;
    let mut chunks = Vec::new();
    for (m, motion) in c.manifest.motions.iter().enumerate() {
        for (k, r) in motion.geometry.iter().enumerate() {
            let bytes = usize::try_from(r.offset)
                .ok()
                .and_then(|o| pack.get(o..o + r.length as usize))
                .ok_or_else(|| js_err("the pack is shorter than the manifest says"))?;
            chunks.push((m, k, bytes));
        }
    }
    let now = || js_sys::Date::now() / 1000.0;
    let mut rates = Vec::new();
    for _ in 0..5 {
        let t = now();
        let mut frames = 0usize;
        while frames == 0 || now() - t < 0.2 {
            for &(m, k, bytes) in &chunks {
                frames += c.decode_geometry(m, k, bytes).map_err(js_err)?.positions.len();
            }
        }
        rates.push(frames as f64 / (now() - t));
    }
    rates.sort_by(f64::total_cmp);
    Ok(rates[2])
}

/// One frame of a character as the page's own renderer draws it, for comparing its picture with
/// `surfcast render`'s still of the same frame: `[stream, jpeg, level]`, the frame's stream
/// (placed as a motion's first frame is, per render vertex a position and its normal), the JPEG
/// of its texture at the largest JPEG level, and that level's index in the manifest (`surfcast
/// render --level`). `packs`: every pack the manifest names, in order.
#[cfg(not(feature = "render"))]
#[wasm_bindgen]
pub fn still(manifest: &[u8], topology: &[u8], packs: js_sys::Array, motion: &str, frame: u32) -> Result<js_sys::Array, JsValue> {
    let c = Character::load(manifest, topology, Limits::default()).map_err(js_err)?;
    let packs: Vec<Vec<u8>> = packs.iter().map(|p| js_sys::Uint8Array::new(&p).to_vec()).collect();
    let level = largest_level(&c, TextureCodec::Jpeg).ok_or_else(|| js_err("the character has no JPEG level"))?;
    let place = c.frame_place(motion, frame, level).map_err(js_err)?;
    let bytes = |r| crate::stream::chunk_bytes(&packs, r).map_err(js_err);
    let geo = c.decode_geometry(place.motion, place.chunk, bytes(&place.geometry)?).map_err(js_err)?;
    let positions = geo.points(frame).ok_or_else(|| js_err("the frame is not in its chunk"))?;
    let stream = frame_vertices(&c.topology, &positions, crate::engine::Placement::default());
    let images = c.texture_images(&place.texture, level, bytes(&place.texture)?).map_err(js_err)?;
    let jpeg = images.get(place.image).or(images.last()).ok_or_else(|| js_err("no texture image"))?;
    let out = js_sys::Array::new();
    out.push(&js_sys::Float32Array::from(stream.as_slice()));
    out.push(&js_sys::Uint8Array::from(*jpeg));
    out.push(&JsValue::from(level as u32));
    Ok(out)
}

/// The largest level of `codec` (the first of two of one size).
fn largest_level(c: &Character, codec: TextureCodec) -> Option<usize> {
    let levels = &c.manifest.textures.levels;
    (0..levels.len()).filter(|&i| levels[i].codec == codec).max_by_key(|&i| (levels[i].width, std::cmp::Reverse(i)))
}

/// The largest level of `codec` ("av1" or "h264") and the place of its chunk that holds frame 0
/// of the default motion, for measuring a browser's video decoding apart from the player.
fn probe_chunk(c: &Character, codec: &str) -> Result<Option<(usize, crate::stream::FramePlace)>, JsValue> {
    let m = &c.manifest;
    let Some(level) = TextureCodec::from_name(codec).and_then(|codec| largest_level(c, codec)) else {
        return Ok(None);
    };
    let motion = m.motions.get(usize::from(m.graph.default_motion)).ok_or_else(|| js_err("no default motion"))?;
    Ok(Some((level, c.frame_place(&motion.name, 0, level).map_err(js_err)?)))
}

/// Where that chunk lies, as JSON `[pack path, start, end]` (a byte range), or `null` when the
/// character has no `codec` ladder.
#[wasm_bindgen]
pub fn probe_chunk_range(manifest: &[u8], topology: &[u8], codec: &str) -> Result<String, JsValue> {
    let c = Character::load(manifest, topology, Limits::default()).map_err(js_err)?;
    Ok(match probe_chunk(&c, codec)? {
        None => "null".into(),
        Some((_, p)) => {
            let path = c.manifest.packs.get(usize::from(p.texture.pack)).map_or("", |x| x.path.as_str());
            super::json(&(path, p.texture.offset, p.texture.offset + u64::from(p.texture.length)))
        }
    })
}

/// That chunk's temporal units from its bytes: `[codec string, width, [unit, ...]]`.
#[wasm_bindgen]
pub fn probe_chunk_units(manifest: &[u8], topology: &[u8], codec: &str, chunk: &[u8]) -> Result<js_sys::Array, JsValue> {
    let c = Character::load(manifest, topology, Limits::default()).map_err(js_err)?;
    let (level, place) = probe_chunk(&c, codec)?.ok_or_else(|| js_err(format!("the character has no {codec} ladder")))?;
    let units = js_sys::Array::new();
    for u in c.texture_images(&place.texture, level, chunk).map_err(js_err)? {
        units.push(&js_sys::Uint8Array::from(u));
    }
    let l = &c.manifest.textures.levels[level];
    let out = js_sys::Array::new();
    out.push(&JsValue::from_str(&l.codec_string));
    out.push(&JsValue::from(u32::from(l.width)));
    out.push(&units);
    Ok(out)
}
