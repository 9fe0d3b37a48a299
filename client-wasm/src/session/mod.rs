//! One playback session: the loop that every platform drives (the web player on the page's
//! clock, `surfcast play` on a virtual one). It owns the character, the engine, the stream, the
//! decoded geometry it keeps, the texture images the platform has decoded, the stall and latency
//! accounting and the report. No IO: time comes in as seconds, bytes through [`Session::on_data`],
//! and the platform starts the fetches [`Session::plan`] asks for.
//!
//! The drawing rules, shared by every platform:
//! - A frame is drawn when its geometry and texture chunks are in; the engine moves at the
//!   character's rate, and a platform that draws slower catches up (up to [`MAX_CATCH_UP`]
//!   engine frames per call), so the character keeps real time.
//! - Texture images that the platform decodes (JPEG through createImageBitmap) may lag their
//!   chunk: a frame draws with the nearest decoded image of the same motion up to two frames
//!   away; in a blend, the lighter sample (weight under a half) borrows the heavier one's image;
//!   and when no image is decoded, the images on the GPU stay for up to [`MAX_STALE`] pictures
//!   (the same character, the same UV layout: invisible after a cut, where a stall is not).
//! - The images asked for follow the page's pace: a page that draws one frame in every two or
//!   three (it catches up) is asked for the images of every second or third frame only
//!   ([`Session::image_stride`]), each frame it draws being within two of one of them; decoding
//!   every frame would take the time the page has too little of.
//!
//! Its parts: [`clock`] plays the engine on the platform's time (stepping, catching up, stalls),
//! [`images`] tracks the texture images the platform decodes and picks those a frame draws with,
//! [`report`] keeps the figures, and [`cache`] the decoded geometry.

mod cache;
mod clock;
mod images;
mod report;

use std::collections::{HashMap, HashSet};
use std::sync::Arc;

use serde::Serialize;
use surfcast_protocol::Limits;

use crate::engine::{Engine, Event, MotionGraph, Tick};
use crate::stream::{Arrival, Character, ChunkKey, LoadError, Plan, SharedLink, Stream, StreamConfig};
use cache::GeometryCache;
pub use clock::{MAX_CATCH_UP, MAX_STALE};
use images::ImageState;
pub use images::MAX_ALTERNATIVE_IMAGES;
use report::Counters;
pub use report::{Bytes, Report};

/// Where texture images come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Images {
    /// Drawable as soon as the chunk is in (a headless player decodes no images).
    Immediate,
    /// The platform decodes them and says when each is ready ([`Session::image_decoded`]).
    Decoded,
}

#[derive(Debug, Clone)]
pub struct SessionConfig {
    pub stream: StreamConfig,
    pub images: Images,
    /// Bytes of decoded geometry kept (dequantised positions of recent chunks).
    pub geometry_cache_bytes: usize,
}

impl Default for SessionConfig {
    fn default() -> Self {
        Self { stream: StreamConfig::default(), images: Images::Immediate, geometry_cache_bytes: 32 << 20 }
    }
}

/// A texture image: frame `frame` of motion `motion` at texture level `level`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub struct ImageRef {
    pub motion: u16,
    pub frame: u32,
    pub level: u8,
}

/// What a step drew: the engine's tick, and per sample the image it is drawn with (`None`: the
/// images on the GPU, an earlier frame's, kept while this one's decode).
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub tick: Tick,
    pub images: Option<Vec<ImageRef>>,
    /// Whether the platform must bind `images` (false: they are on the GPU already, or kept).
    pub rebind: bool,
    /// The texture level each sample is drawn with.
    pub levels: Vec<u8>,
}

/// What [`Session::step`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// No frame was due yet (or the download-all client is still downloading).
    Idle,
    /// This many engine frames were played (more than one when catching up).
    Drew(usize),
    /// A frame was due but its chunks or images were not in.
    Stalled,
}

#[derive(Debug)]
pub struct Session {
    character: Character,
    engine: Engine,
    stream: Stream,
    config: SessionConfig,
    fps: f64,
    /// The time of the session's first request (the first frame is counted from there).
    started_s: f64,
    geometry: GeometryCache,
    images: HashMap<(u16, u32), ImageState>,
    /// Images wanted at the last `images_to_decode`, kept from `images_to_drop`.
    wanted_images: HashSet<(u16, u32)>,
    current: Option<Frame>,
    /// The images on the GPU, per slot.
    bound: Vec<ImageRef>,
    /// Pictures in a row drawn with the GPU's images while theirs decode.
    stale: u32,
    /// Engine frames a drawing call plays, on average (1: the page keeps up; up to
    /// MAX_CATCH_UP: it catches up).
    cadence: f64,
    last_step: Option<f64>,
    first_frame_s: Option<f64>,
    in_stall: bool,
    counts: Counters,
    /// (time s, engine tick) of each request; the engine's events with the time of the frame
    /// they happened at.
    requests: Vec<(f64, u64)>,
    events: Vec<(f64, u64, Event)>,
    seen: usize,
    start_bytes: (u64, u64),
}

impl Session {
    /// A session from the bytes of a character's manifest and topology, started at `now`
    /// seconds (the time of its first request: the first frame is counted from there).
    pub fn new(manifest: &[u8], topology: &[u8], config: SessionConfig, now: f64) -> Result<Self, LoadError> {
        let mut character = Character::load(manifest, topology, Limits::default())?;
        if character.keep_ladder(&config.stream.texture_codecs).is_none() {
            let has: Vec<&str> = character.manifest.textures.levels.iter().map(|l| l.codec.name()).collect();
            return Err(LoadError::NoLadder(format!("the character's textures are {}; this player decodes none of them", has.join(", "))));
        }
        let graph = Arc::new(MotionGraph::from_manifest(&character.manifest));
        let engine = Engine::new(graph, None);
        let stream = Stream::new(&character, config.stream.clone());
        let fps = character.fps();
        let levels = character.manifest.textures.levels.len().max(1);
        let geometry = GeometryCache::new(config.geometry_cache_bytes);
        Ok(Self {
            character,
            engine,
            stream,
            config,
            fps,
            started_s: now,
            geometry,
            images: HashMap::new(),
            wanted_images: HashSet::new(),
            current: None,
            bound: Vec::new(),
            stale: 0,
            cadence: 1.0,
            last_step: None,
            first_frame_s: None,
            in_stall: false,
            counts: Counters::new(levels),
            requests: Vec::new(),
            events: Vec::new(),
            seen: 0,
            start_bytes: (manifest.len() as u64, topology.len() as u64),
        })
    }

    pub fn character(&self) -> &Character {
        &self.character
    }

    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    pub fn graph(&self) -> &Arc<MotionGraph> {
        self.engine.graph()
    }

    pub fn stream(&self) -> &Stream {
        &self.stream
    }

    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// The frame drawn last.
    pub fn current(&self) -> Option<&Frame> {
        self.current.as_ref()
    }

    /// The engine's events so far, with the time of the frame they happened at.
    pub fn events(&self) -> &[(f64, u64, Event)] {
        &self.events
    }

    pub fn frames_played(&self) -> u64 {
        self.counts.frames_played
    }

    pub fn first_frame_s(&self) -> Option<f64> {
        self.first_frame_s
    }

    /// The path of a pack (relative to the character's folder).
    pub fn pack_path(&self, pack: u16) -> &str {
        self.character.manifest.packs.get(usize::from(pack)).map_or("", |p| p.path.as_str())
    }

    /// The fetches to start and cancel now.
    pub fn plan(&mut self, now: f64) -> Plan {
        self.stream.plan(&self.character, &self.engine, now)
    }

    /// Bytes of fetch `id`, in order: the chunks they complete, verified (geometry decoded
    /// once, here, and kept).
    pub fn on_data(&mut self, id: u64, bytes: &[u8]) -> Vec<(ChunkKey, u8)> {
        self.receive(id, bytes, true)
    }

    /// [`Session::on_data`] for bytes of fetch `id` that came before it was planned (a page
    /// fetched the manifest's boot ranges beside its player): the link's estimate does not
    /// count them.
    pub fn on_data_ahead(&mut self, id: u64, bytes: &[u8]) -> Vec<(ChunkKey, u8)> {
        self.receive(id, bytes, false)
    }

    fn receive(&mut self, id: u64, bytes: &[u8], measured: bool) -> Vec<(ChunkKey, u8)> {
        let arrivals = self.stream.on_data(&self.character, id, bytes, &self.engine, measured);
        arrivals
            .into_iter()
            .map(|Arrival { key, level, geometry }| {
                if let Some(g) = geometry {
                    self.geometry.insert((key.motion, key.chunk), g);
                }
                (key, level)
            })
            .collect()
    }

    /// Fetches over `link` with the other sessions there (a page's characters, a cast of
    /// `surfcast play`): one estimate, one order, one budget of bytes held.
    pub fn join(&mut self, link: &SharedLink) {
        self.stream.join(link);
    }

    /// What the boot's downloads showed of the link, before the first chunk (`bytes` over the
    /// `busy_s` they flowed, a first byte after `first_byte_s`): the first plan then picks
    /// levels by it, where otherwise it waits for its own transfers to measure the link.
    pub fn seed_link(&mut self, bytes: u64, busy_s: f64, first_byte_s: f64) {
        self.stream.seed_link(bytes, busy_s, first_byte_s);
    }

    /// The share of the view the character takes at `now`, 0 to 1: the link's order and the
    /// level choice go by it. 0 hides it: the engine holds its frame (no stall is counted),
    /// no image is decoded, and only its current chunk is kept coming; shown again, it plays
    /// on from the same frame at once.
    pub fn set_weight(&mut self, weight: f32, now: f64) {
        let was_hidden = self.hidden();
        self.stream.set_weight(weight);
        if was_hidden && !self.hidden() {
            // The next frame is due now, on a grid from here (the hidden time is not skipped).
            self.last_step = self.last_step.map(|_| now - 1.0 / self.fps);
            self.in_stall = false;
        }
    }

    /// Whether the character is out of view (weight 0).
    pub fn hidden(&self) -> bool {
        self.stream.hidden()
    }

    /// Fetch `id` ended: whole (`Ok`, with the seconds it waited for its first byte) or failed.
    pub fn on_done(&mut self, id: u64, result: Result<f64, ()>, now: f64) {
        self.stream.on_done(id, result, now);
    }

    /// Asks for a motion at `now` (for the latency figures).
    pub fn request(&mut self, motion: u16, now: f64) {
        self.requests.push((now, self.engine.tick()));
        self.engine.request(motion);
    }

    pub fn set_parameter(&mut self, node: usize, value: f32) {
        self.engine.set_parameter(node, value);
    }

    pub fn sequence(&mut self, motions: &[u16], now: f64) {
        self.requests.push((now, self.engine.tick()));
        self.engine.sequence(motions);
    }

    /// Per motion, per chunk: the texture level held where the chunk can be drawn (geometry
    /// and texture in), for the buffer bars.
    pub fn buffer(&self) -> Vec<Vec<Option<u8>>> {
        let (c, m) = (&self.character, &self.character.manifest);
        m.motions
            .iter()
            .enumerate()
            .map(|(i, x)| {
                (0..x.chunk_count(m.chunk_frames) as u32)
                    .map(|k| c.chunk_start(k))
                    .map(|f| if self.stream.ready(c, i as u16, f) { self.stream.texture_level(c, i as u16, f) } else { None })
                    .collect()
            })
            .collect()
    }

    /// Seconds of playback in hand.
    pub fn buffered_s(&self) -> f64 {
        self.stream.buffered_s(&self.character, &self.engine)
    }
}

#[cfg(test)]
mod tests;
