//! `WebPlayer`: the session as the page drives it. It turns the page's calls into session calls
//! and the session's answers into JSON and typed arrays.

use wasm_bindgen::prelude::*;

use super::link::WebLink;
use super::messages::{FetchMsg, GraphMsg, MotionMsg, NodeMsg, PlanMsg, StatsMsg, images_json, playback_log};
use super::{js_err, json};
use crate::mesh::frame_vertices;
#[cfg(feature = "render")]
use crate::render::{Camera, Renderer};
use crate::session::{ImageRef, Images, Session, SessionConfig, Step};
use crate::stream::{Policy, StreamConfig};
use surfcast_protocol::manifest::TextureCodec;

/// Seconds between a chunk's arrival and its first frame that a browser needs to decode its images.
const WEB_DECODE_LEAD_S: f64 = 0.2;

#[cfg(feature = "render")]
/// What draws: the renderer on the GPU it was made for.
pub(super) struct Screen {
    pub(super) renderer: Renderer,
    pub(super) surface: wgpu::Surface<'static>,
    pub(super) config: wgpu::SurfaceConfiguration,
    pub(super) view_format: wgpu::TextureFormat,
}

#[wasm_bindgen]
pub struct WebPlayer {
    pub(super) session: Session,
    /// None until `attach`: the session fetches meanwhile; frames step once it can draw them.
    #[cfg(feature = "render")]
    pub(super) screen: Option<Screen>,
    #[cfg(feature = "render")]
    pub(super) camera: Camera,
    /// The drawing backend ("core" in the renderer-less build).
    pub(super) backend: String,
    /// The frame played last: each sample's stream (placed position and normal per render
    /// vertex) and weight.
    pub(super) streams: Vec<(Vec<f32>, f32)>,
}

impl std::fmt::Debug for WebPlayer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WebPlayer").field("character", &self.session.character().manifest.name).field("backend", &self.backend).finish()
    }
}

#[wasm_bindgen]
impl WebPlayer {
    /// A player from the bytes of a character's manifest and topology, started at `now_s`. It
    /// plans and takes data at once; it draws after `attach`.
    /// `download_all`: the paper's client (everything at the best level before the first frame,
    /// no memory budget), for comparisons.
    #[wasm_bindgen(constructor)]
    /// `texture_codecs`: what the page decodes, preferred first, comma-separated (`av1,h264,jpeg`
    /// where `VideoDecoder` takes both video ladders, `h264,jpeg` where it takes only H.264 in
    /// hardware, `jpeg` without WebCodecs).
    pub fn new(
        manifest: Vec<u8>,
        topology: Vec<u8>,
        memory_budget: f64,
        download_all: bool,
        texture_codecs: &str,
        now_s: f64,
    ) -> Result<WebPlayer, JsValue> {
        let texture_codecs: Vec<TextureCodec> = texture_codecs.split(',').filter_map(|c| TextureCodec::from_name(c.trim())).collect();
        // A browser decodes a chunk's JPEGs after it arrives (createImageBitmap, a few ms each at
        // 1024): a chunk is due that much before its first frame.
        let lead = StreamConfig { decode_lead_s: WEB_DECODE_LEAD_S, texture_codecs, ..StreamConfig::default() };
        let stream = if download_all {
            StreamConfig { policy: Policy::DownloadAll, memory_budget: u64::MAX, ..lead }
        } else {
            StreamConfig { memory_budget: memory_budget as u64, ..lead }
        };
        let session =
            Session::new(&manifest, &topology, SessionConfig { stream, images: Images::Decoded, ..SessionConfig::default() }, now_s)
                .map_err(js_err)?;
        #[cfg(feature = "render")]
        let (lo, hi) = session.character().bounds();
        Ok(WebPlayer {
            session,
            #[cfg(feature = "render")]
            screen: None,
            #[cfg(feature = "render")]
            camera: Camera::framing(lo, hi),
            backend: if cfg!(feature = "render") { String::new() } else { "core".into() },
            streams: Vec::new(),
        })
    }

    /// The topology's triangles as render-vertex indices (three per triangle), for a page that
    /// draws the mesh itself.
    #[cfg(not(feature = "render"))]
    pub fn mesh_indices(&self) -> js_sys::Uint32Array {
        let t = &self.session.character().topology;
        let flat: Vec<u32> = t.triangles.iter().flatten().copied().collect();
        js_sys::Uint32Array::from(flat.as_slice())
    }

    /// The topology's UVs per render vertex (u, v in 0..1, v down the image).
    #[cfg(not(feature = "render"))]
    pub fn mesh_uvs(&self) -> js_sys::Float32Array {
        js_sys::Float32Array::from(crate::mesh::uvs(&self.session.character().topology).as_slice())
    }

    /// The box the character's frames lie in: `[min x, y, z, max x, y, z]`, metres.
    #[cfg(not(feature = "render"))]
    pub fn bounds(&self) -> js_sys::Float32Array {
        let (lo, hi) = self.session.character().bounds();
        js_sys::Float32Array::from([lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]].as_slice())
    }

    /// Sample `slot`'s stream of the frame played last (per render vertex: placed position, then
    /// normal; six floats), or nothing (no frame yet, or a frame of one sample and slot 1).
    #[cfg(not(feature = "render"))]
    pub fn frame_stream(&self, slot: usize) -> Option<js_sys::Float32Array> {
        self.streams.get(slot).map(|(v, _)| js_sys::Float32Array::from(v.as_slice()))
    }

    /// The weight of sample 1 in the frame played last (0 when it has one sample).
    #[cfg(not(feature = "render"))]
    pub fn blend(&self) -> f32 {
        self.streams.get(1).map_or(0.0, |s| s.1)
    }

    /// The graph as JSON: motions (name, frames, loop), the default, parametric nodes, and the
    /// texture levels (size, displayed PSNR, bitrate).
    pub fn graph(&self) -> String {
        let g = self.session.graph();
        let m = &self.session.character().manifest;
        json(&GraphMsg {
            name: &m.name,
            fps: self.session.fps(),
            chunk_frames: m.chunk_frames,
            texture_codec: self.session.character().texture_codec().name(),
            default: g.default_motion,
            motions: g.motions.iter().map(|m| MotionMsg { name: &m.name, frames: m.frames, looping: m.looping }).collect(),
            parametric: g
                .parametric
                .iter()
                .map(|p| NodeMsg {
                    name: &p.name,
                    parameter: &p.parameter,
                    min: p.values[0],
                    max: p.values[p.values.len() - 1],
                    motions: &p.motions,
                })
                .collect(),
            levels: &m.textures.levels,
        })
    }

    /// Motions reachable now (a path exists from the current motion), as JSON indices.
    pub fn reachable(&self) -> String {
        let here = self.session.engine().current_motion();
        let g = self.session.graph();
        json(&(0..g.motions.len() as u16).filter(|&m| m != here && g.path(here, m).is_some()).collect::<Vec<u16>>())
    }

    /// The fetches to start and cancel now: `{"start":[{id,path,start,end}], "cancel":[id]}`.
    pub fn plan(&mut self, now_s: f64) -> String {
        let plan = self.session.plan(now_s);
        json(&PlanMsg {
            start: plan
                .start
                .iter()
                .map(|r| FetchMsg { id: r.id, path: self.session.pack_path(r.pack), start: r.start, end: r.end })
                .collect(),
            cancel: plan.cancel,
        })
    }

    /// Bytes of fetch `id`, in order; each chunk is handed to the session when it is whole.
    pub fn data(&mut self, id: f64, bytes: &[u8]) {
        self.session.on_data(id as u64, bytes);
    }

    /// Bytes of fetch `id` the page had before it was planned (the manifest's boot ranges,
    /// fetched beside the player): taken as `data`, not counted in the link's estimate.
    pub fn data_ahead(&mut self, id: f64, bytes: &[u8]) {
        self.session.on_data_ahead(id as u64, bytes);
    }

    /// Fetch `id` ended: whole (`ok`, after `first_byte_s` waiting for its first byte) or failed
    /// (retried later with backoff).
    pub fn done(&mut self, id: f64, ok: bool, now_s: f64, first_byte_s: f64) {
        self.session.on_done(id as u64, if ok { Ok(first_byte_s) } else { Err(()) }, now_s);
    }

    /// The texture images to decode now, as JSON `[[motion, frame, level, certain], ...]`,
    /// soonest first (certain: 1 for the frames ahead, 0 for what a click would show); each is taken as being decoded until `image_decoded` or `image_failed`.
    pub fn images_to_decode(&mut self, ahead: u32) -> String {
        let marked = self.session.images_to_decode_marked(ahead);
        json(&marked.iter().map(|(i, certain)| (i.motion, i.frame, i.level, u8::from(*certain))).collect::<Vec<_>>())
    }

    /// One frame in how many whose images `images_to_decode` asks for (the page's pace): a
    /// video decoder that gives out every frame of a chunk need make images of those only.
    pub fn image_stride(&self) -> u32 {
        self.session.image_stride()
    }

    /// The JPEG of a frame's texture at the level held (for createImageBitmap).
    pub fn texture_jpeg(&self, motion: u16, frame: u32) -> Option<Vec<u8>> {
        self.session.encoded_image(motion, frame).map(|(_, j)| j.to_vec())
    }

    /// Every temporal unit of the AV1 chunk holding a frame (at the level held), from its key
    /// frame: a `VideoDecoder` is fed them in order. Empty when the chunk is not held.
    pub fn texture_units(&self, motion: u16, frame: u32) -> js_sys::Array {
        let out = js_sys::Array::new();
        if let Some((_, _, units)) = self.session.encoded_chunk(motion, frame) {
            for u in units {
                out.push(&js_sys::Uint8Array::from(u));
            }
        }
        out
    }

    /// The texture level held for a frame (-1: none).
    pub fn texture_level(&self, motion: u16, frame: u32) -> i32 {
        self.session.stream().texture_level(self.session.character(), motion, frame).map_or(-1, i32::from)
    }

    /// The page decoded an image; false: the session keeps a better one (close this one).
    pub fn image_decoded(&mut self, motion: u16, frame: u32, level: u8) -> bool {
        self.session.image_decoded(ImageRef { motion, frame, level })
    }

    /// The image did not decode: its chunk is fetched again.
    pub fn image_failed(&mut self, motion: u16, frame: u32) {
        self.session.image_failed(motion, frame);
    }

    /// The page gave up decoding the image (its decoder was closed): it is asked for again.
    pub fn image_cancelled(&mut self, motion: u16, frame: u32) {
        self.session.image_cancelled(motion, frame);
    }

    /// Decoded images to free, as JSON `[[motion, frame], ...]`.
    pub fn images_to_drop(&mut self, keep: usize) -> String {
        json(&self.session.images_to_drop(keep))
    }

    /// Plays the frames due at `now_s` (catching up when the page draws slower than the
    /// character): 0 nothing due, 1 a frame was played (its geometry is on the GPU; bind the
    /// images `current_images` names), 2 a stall.
    pub fn step(&mut self, now_s: f64) -> u8 {
        #[cfg(feature = "render")]
        if self.screen.is_none() {
            return 0;
        }
        match self.session.step(now_s) {
            Step::Idle | Step::Drew(0) => 0,
            Step::Drew(_) => {
                self.make_streams();
                #[cfg(feature = "render")]
                self.upload_geometry();
                1
            }
            Step::Stalled => 2,
        }
    }

    /// The streams of the frame played last, from its samples.
    fn make_streams(&mut self) {
        let Some(tick) = self.session.current().map(|f| f.tick.clone()) else { return };
        self.streams.clear();
        for s in &tick.samples {
            if let Some(p) = self.session.positions(s.motion, s.frame) {
                let p: Vec<[f32; 3]> = p.chunks_exact(3).map(|v| [v[0], v[1], v[2]]).collect();
                self.streams.push((frame_vertices(&self.session.character().topology, &p, s.placement), s.weight));
            }
        }
    }

    /// The images to bind for the frame played last, one per sample, as JSON
    /// `[[motion, frame, level], ...]`; `null` to keep the images on the GPU (the same images,
    /// or an earlier frame's while this one's decode).
    pub fn current_images(&self) -> String {
        self.session.current().filter(|f| f.rebind).and_then(|f| f.images.as_deref()).map_or_else(|| "null".to_string(), images_json)
    }

    /// Engine frames played so far.
    pub fn frames_played(&self) -> f64 {
        self.session.frames_played() as f64
    }

    /// Whether a frame has been played (the canvas shows the character).
    pub fn playing(&self) -> bool {
        self.session.current().is_some()
    }

    /// Asks for a motion at `now_s` (the page's clock, for the latency figures).
    pub fn request(&mut self, motion: u16, now_s: f64) {
        self.session.request(motion, now_s);
    }

    pub fn set_parameter(&mut self, node: usize, value: f32) {
        self.session.set_parameter(node, value);
    }

    pub fn sequence(&mut self, motions: Vec<u16>, now_s: f64) {
        self.session.sequence(&motions, now_s);
    }

    /// The current parameter of the node playing, or NaN.
    pub fn parameter(&self) -> f32 {
        self.session.current().and_then(|f| f.tick.parameter).unwrap_or(f32::NAN)
    }

    pub fn current_motion(&self) -> u16 {
        self.session.engine().current_motion()
    }

    /// Per motion, per chunk: the texture level held (-1: nothing), as JSON, for the buffer bars.
    pub fn buffer(&self) -> String {
        json(&self.session.buffer().iter().map(|row| row.iter().map(|l| l.map_or(-1, i32::from)).collect::<Vec<i32>>()).collect::<Vec<_>>())
    }

    /// Fetches over the page's link from now on, with the other players that joined it: one
    /// throughput estimate, one order of fetches, one budget of bytes held.
    pub fn join(&mut self, link: &WebLink) {
        self.session.join(&link.link);
    }

    /// What the page's downloads so far showed of the link (`bytes` over the `busy_s` seconds
    /// they flowed, the least wait for a first byte): the first plan picks levels by it. Call
    /// after `join` and before the first `plan`; a link already measured keeps its estimate.
    pub fn seed_link(&mut self, bytes: f64, busy_s: f64, first_byte_s: f64) {
        if bytes.is_finite() && bytes > 0.0 {
            self.session.seed_link(bytes as u64, busy_s, first_byte_s);
        }
    }

    /// The share of the page's view the character takes at `now_s`, 0 to 1 (the part of the
    /// viewport its bounds cover). 0 pauses it: it holds its frame, decodes nothing and fetches
    /// only its current chunk; shown again, it plays on at once.
    pub fn set_weight(&mut self, weight: f32, now_s: f64) {
        self.session.set_weight(weight, now_s);
    }

    /// The session's report at `now_s` (the fields of `surfcast play --json`; the page adds
    /// its own ttff_ms, fps and fetch log), with the backend, the level drawn now and the
    /// playback log.
    pub fn stats(&self, now_s: f64) -> String {
        let playback_log = playback_log(self.session.events());
        let texture_level_drawn = self.session.current().and_then(|f| f.levels.first().copied());
        let (weight, link_sessions) = (self.session.stream().weight(), self.session.stream().link().members());
        json(&StatsMsg {
            report: self.session.report(now_s),
            backend: &self.backend,
            texture_level_drawn,
            weight,
            link_sessions,
            playback_log,
        })
    }
}
