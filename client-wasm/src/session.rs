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

use std::collections::{HashMap, HashSet, VecDeque};
use std::sync::Arc;

use serde::Serialize;
use surfcast_protocol::Limits;

use crate::engine::latency::{Latency, latencies};
use crate::engine::{Engine, Event, MotionGraph, Tick};
use crate::stream::{Arrival, Character, ChunkKey, DecodedGeometry, LoadError, Plan, Policy, Stream, StreamConfig};

/// Engine frames one [`Session::step`] may play to catch up with real time.
pub const MAX_CATCH_UP: usize = 3;
/// Pictures in a row that may be drawn with an earlier frame's images while the exact one
/// decodes (the report counts the engine frames, `stale_frames`): this many engine frames while
/// the page keeps up, [`Session::image_stride`] times as many while it catches up (the frames
/// between its pictures are never shown).
pub const MAX_STALE: u32 = 3;
/// Images of alternatives (what a click would show first) decoded ahead, the soonest: a video
/// decoder goes from its chunk's key frame to each, and the few a click can take next are enough
/// (at a transition's start the lighter sample borrows the heavier one's image meanwhile).
pub const MAX_ALTERNATIVE_IMAGES: usize = 4;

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

#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Bytes {
    pub manifest: u64,
    pub topology: u64,
    pub geometry: u64,
    pub texture: u64,
    pub total: u64,
}

/// The session's figures: what `surfcast play --json` prints and the page's `stats()` returns.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Report {
    pub character: String,
    pub policy: &'static str,
    /// Seconds from the first frame to now.
    pub duration_s: f64,
    /// From the session's start (its first request) to the first frame drawn.
    pub ttff_ms: Option<f64>,
    pub stalls: u64,
    pub stall_ms: f64,
    /// Of the stalls, those that waited for the platform's decoding of images whose chunks were
    /// in (the rest waited for chunks).
    pub image_stalls: u64,
    /// Frames drawn with an earlier frame's images (on the GPU still) while theirs decoded.
    pub stale_frames: u64,
    /// Frames drawn with the image of a neighbouring frame of their motion (at most two away):
    /// theirs was still decoding, or the page draws slower than the character's rate and only
    /// every second or third image was decoded.
    pub neighbour_image_frames: u64,
    /// Time the character's clock jumped over, unplayed: the page asked for no frame for over
    /// half a second (a hidden tab, a main thread held up, a page drawing too slowly to catch
    /// up). Not a stall: the chunks were not what it waited for.
    pub skipped_ms: f64,
    pub bytes: Bytes,
    pub requests: u64,
    pub peak_cache_bytes: u64,
    pub cache_bytes: u64,
    /// Seconds of playback in hand now.
    pub buffered_s: f64,
    pub frames_played: u64,
    /// Request to the start of the transition that answers it, on the session's clock.
    pub transition_latency_ms: Latency,
    /// The same requests answered by an engine that never waits: engine frames from the
    /// request to its answer, at the character's rate.
    pub ideal_transition_latency_ms: Latency,
    pub refetches: u64,
    pub failures: u64,
    pub evicted: u64,
    /// The player's estimate of the link's throughput.
    pub estimated_bytes_per_s: f64,
    /// The texture ladder played: "av1" or "jpeg".
    pub texture_codec: &'static str,
    /// Frames drawn, by the texture level of their heaviest sample (0 = the best).
    pub texture_level_histogram: Vec<u64>,
    /// Mean over the frames drawn of the displayed PSNR of the level each was drawn with (the
    /// manifest's `psnr_db`); None when the manifest does not give it.
    pub displayed_texture_psnr_db: Option<f64>,
    /// Texture chunks received, by level (upgrades included).
    pub texture_chunks_fetched: Vec<u64>,
    pub current_motion: u16,
    pub parameter: Option<f32>,
}

/// Decoded geometry of recent chunks, least recently used out first.
#[derive(Debug)]
struct GeometryCache {
    chunks: VecDeque<((u16, u32), DecodedGeometry)>,
    bytes: usize,
    budget: usize,
}

impl GeometryCache {
    fn insert(&mut self, key: (u16, u32), g: DecodedGeometry) {
        self.remove(key);
        self.bytes += g.memory_bytes();
        self.chunks.push_back((key, g));
        while self.bytes > self.budget && self.chunks.len() > 2 {
            if let Some((_, old)) = self.chunks.pop_front() {
                self.bytes -= old.memory_bytes();
            }
        }
    }

    fn remove(&mut self, key: (u16, u32)) {
        if let Some(i) = self.chunks.iter().position(|(k, _)| *k == key)
            && let Some((_, old)) = self.chunks.remove(i)
        {
            self.bytes -= old.memory_bytes();
        }
    }

    fn touch(&mut self, key: (u16, u32)) -> Option<&DecodedGeometry> {
        let i = self.chunks.iter().position(|(k, _)| *k == key)?;
        let entry = self.chunks.remove(i)?;
        self.chunks.push_back(entry);
        self.chunks.back().map(|(_, g)| g)
    }
}

/// A texture image as the platform holds it: decoded at a level, or being decoded.
#[derive(Debug, Clone, Copy, Default)]
struct ImageState {
    ready: Option<u8>,
    pending: Option<u8>,
}

#[derive(Debug)]
pub struct Session {
    character: Character,
    engine: Engine,
    stream: Stream,
    config: SessionConfig,
    fps: f64,
    started_s: f64,
    geometry: GeometryCache,
    images: HashMap<(u16, u32), ImageState>,
    /// Images wanted at the last `images_to_decode`, kept from `images_to_drop`.
    wanted_images: HashSet<(u16, u32)>,
    current: Option<Frame>,
    /// The images on the GPU, per slot.
    bound: Vec<ImageRef>,
    stale: u32,
    stale_frames: u64,
    neighbour_image_frames: u64,
    /// Engine frames a drawing call plays, on average (1: the page keeps up; up to
    /// MAX_CATCH_UP: it catches up).
    cadence: f64,
    skipped_s: f64,
    last_step: Option<f64>,
    first_frame_s: Option<f64>,
    frames_played: u64,
    stalls: u64,
    stall_s: f64,
    image_stalls: u64,
    in_stall: bool,
    /// (time s, engine tick) of each request; the engine's events with the time of the frame
    /// they happened at.
    requests: Vec<(f64, u64)>,
    events: Vec<(f64, u64, Event)>,
    seen: usize,
    level_histogram: Vec<u64>,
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
        let geometry = GeometryCache { chunks: VecDeque::new(), bytes: 0, budget: config.geometry_cache_bytes };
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
            stale_frames: 0,
            neighbour_image_frames: 0,
            cadence: 1.0,
            skipped_s: 0.0,
            last_step: None,
            first_frame_s: None,
            frames_played: 0,
            stalls: 0,
            stall_s: 0.0,
            image_stalls: 0,
            in_stall: false,
            requests: Vec::new(),
            events: Vec::new(),
            seen: 0,
            level_histogram: vec![0; levels],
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
        self.frames_played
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
        let arrivals = self.stream.on_data(&self.character, id, bytes, &self.engine);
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

    /// Whether another engine frame is already due at `now`.
    pub fn behind(&self, now: f64) -> bool {
        self.last_step.is_some_and(|l| now - l >= 1.0 / self.fps - 1e-4)
    }

    /// The image to draw frame `frame` of `motion` with, if one can be drawn now.
    fn image_for(&self, motion: u16, frame: u32) -> Option<ImageRef> {
        let level = self.stream.texture_level(&self.character, motion, frame)?;
        if self.config.images == Images::Immediate {
            return Some(ImageRef { motion, frame, level });
        }
        let frames = self.engine.graph().motions.get(usize::from(motion))?.frames;
        // The nearest image within two frames at the level held (or better), else the nearest
        // at any level: a frame's own image from before its chunk was upgraded must not outrank
        // a neighbour's at the level held (a slow page asks only for every `image_stride`-th
        // frame, so the others' old images would stay for good).
        let mut nearest = None;
        for d in [0i64, -1, 1, -2, 2] {
            let Some(f) = u32::try_from(i64::from(frame) + d).ok().filter(|&f| f < frames) else { continue };
            let Some(ready) = self.images.get(&(motion, f)).and_then(|s| s.ready) else { continue };
            let image = ImageRef { motion, frame: f, level: ready };
            if ready <= level {
                return Some(image);
            }
            nearest.get_or_insert(image);
        }
        nearest
    }

    /// The images for a tick's samples, or None when it cannot be drawn with its own images
    /// (the blend borrow applied).
    fn images_of(&self, tick: &Tick) -> Option<Vec<ImageRef>> {
        let got: Vec<Option<ImageRef>> = tick.samples.iter().map(|s| self.image_for(s.motion, s.frame)).collect();
        if got.len() == 2 && got.iter().any(Option::is_none) {
            let heavy = usize::from(tick.samples[1].weight > tick.samples[0].weight);
            let image = got[heavy]?;
            if tick.samples[1 - heavy].weight >= 0.5 {
                return None;
            }
            return Some(vec![image; 2]);
        }
        got.into_iter().collect::<Option<Vec<_>>>().filter(|v| !v.is_empty())
    }

    /// Plays the engine frames due at `now` whose chunks are in: at most [`MAX_CATCH_UP`].
    pub fn step(&mut self, now: f64) -> Step {
        if self.current.is_none() && self.stream.config.policy == Policy::DownloadAll && !self.stream.complete(&self.character) {
            return Step::Idle;
        }
        if self.last_step.is_some_and(|l| now - l < 1.0 / self.fps - 1e-4) {
            return Step::Idle;
        }
        let mut drawn = 0;
        while drawn < MAX_CATCH_UP {
            let tick = self.engine.peek();
            let chunks_in = !tick.samples.is_empty() && tick.samples.iter().all(|s| self.stream.ready(&self.character, s.motion, s.frame));
            let images = if chunks_in { self.images_of(&tick) } else { None };
            let keep = images.is_none() && chunks_in && self.current.is_some() && self.stale < MAX_STALE * self.image_stride();
            if images.is_none() && !keep {
                if drawn == 0 {
                    self.stall(now, chunks_in);
                    return Step::Stalled;
                }
                break;
            }
            self.play(now, images);
            drawn += 1;
            if !self.behind(now) {
                break;
            }
        }
        // Over about the last five drawing calls.
        self.cadence += (drawn as f64 - self.cadence) * 0.2;
        Step::Drew(drawn)
    }

    /// One frame in how many whose images are asked for ([`Session::images_to_decode`]): 1
    /// while the page keeps up, up to [`MAX_CATCH_UP`] while it catches up (frames whose number
    /// is a multiple of the stride, so that the choice holds from one call to the next).
    pub fn image_stride(&self) -> u32 {
        (self.cadence.round() as u32).clamp(1, MAX_CATCH_UP as u32)
    }

    /// The frame due cannot be drawn: its chunks are not in, or (`chunks_in`) its images are
    /// not decoded.
    fn stall(&mut self, now: f64, chunks_in: bool) {
        if self.current.is_none() {
            return;
        }
        if !self.in_stall {
            self.stalls += 1;
            self.image_stalls += u64::from(chunks_in);
            self.in_stall = true;
        }
        self.stall_s += self.last_step.map_or(0.0, |l| (now - l).clamp(0.0, 1.0 / self.fps));
        self.last_step = Some(now);
    }

    fn play(&mut self, now: f64, images: Option<Vec<ImageRef>>) {
        let tick = self.engine.step();
        for l in &self.engine.log()[self.seen..] {
            self.events.push((now, l.tick, l.event.clone()));
        }
        self.seen = self.engine.log().len();
        // An image the GPU holds already is not uploaded again (a 1024 texture is 4 MB a slot).
        let rebind = match &images {
            Some(v) => {
                self.stale = 0;
                let fresh = *v != self.bound;
                self.bound.clone_from(v);
                fresh
            }
            None => {
                self.stale += 1;
                self.stale_frames += 1;
                false
            }
        };
        let levels: Vec<u8> = (0..tick.samples.len()).map(|i| self.bound.get(i).or(self.bound.first()).map_or(0, |x| x.level)).collect();
        let heavy = tick.samples.iter().enumerate().max_by(|a, b| a.1.weight.total_cmp(&b.1.weight)).map_or(0, |(i, _)| i);
        if let (Some(image), Some(sample)) = (images.as_ref().and_then(|v| v.get(heavy)), tick.samples.get(heavy))
            && (image.motion, image.frame) != (sample.motion, sample.frame)
        {
            self.neighbour_image_frames += 1;
        }
        if let Some(h) = levels.get(heavy).and_then(|&l| self.level_histogram.get_mut(usize::from(l))) {
            *h += 1;
        }
        self.in_stall = false;
        self.frames_played += 1;
        if self.first_frame_s.is_none() {
            self.first_frame_s = Some(now);
        }
        // On the character's grid while keeping up; a page that fell far behind (a hidden
        // tab) starts again from now.
        self.last_step = Some(match self.last_step {
            None => now,
            Some(l) if now - l > 0.5 => {
                self.skipped_s += now - l - 1.0 / self.fps;
                now
            }
            Some(l) => l + 1.0 / self.fps,
        });
        self.current = Some(Frame { tick, images, rebind, levels });
    }

    /// Dequantised positions (`[x, y, z]` per position, metres) of a frame whose geometry chunk
    /// is in; decoded from the stored chunk only when it has left the decoded cache.
    pub fn positions(&mut self, motion: u16, frame: u32) -> Option<&[f32]> {
        let key = (motion, self.character.chunk_of(frame));
        if self.geometry.touch(key).is_none() {
            let (_, bytes) = self.stream.geometry_chunk(&self.character, motion, frame)?;
            let g = self.character.decode_geometry(usize::from(motion), key.1 as usize, bytes).ok()?;
            self.geometry.insert(key, g);
        }
        let g = self.geometry.chunks.back().map(|(_, g)| g)?;
        g.positions.get(frame.checked_sub(g.first_frame)? as usize).map(Vec::as_slice)
    }

    /// The images the platform should start decoding now (`Images::Decoded`): the next `ahead`
    /// frames' (those whose number is a multiple of [`Session::image_stride`]) and then what a
    /// click would show first, at the level of the chunk held, that are neither decoded at that
    /// level nor being decoded. Each is marked as being decoded.
    pub fn images_to_decode(&mut self, ahead: u32) -> Vec<ImageRef> {
        self.images_to_decode_marked(ahead).into_iter().map(|(i, _)| i).collect()
    }

    /// [`Session::images_to_decode`], each marked true when it is certain to be drawn (the
    /// frames ahead) and false for what a click would show first: a platform with few decoders
    /// gives them to the certain ones first.
    pub fn images_to_decode_marked(&mut self, ahead: u32) -> Vec<(ImageRef, bool)> {
        let mut wanted: Vec<(u16, u32)> = Vec::new();
        let mut alternatives: Vec<(u32, u16, u32)> = Vec::new();
        let stride = self.image_stride();
        for need in self.engine.plan(ahead * 4, 3) {
            if need.likelihood >= 1.0 {
                if need.ticks_ahead <= ahead && need.frame % stride == 0 {
                    wanted.push((need.motion, need.frame));
                }
            } else {
                alternatives.push((need.ticks_ahead, need.motion, need.frame));
            }
        }
        // What a click would show first, soonest first, after the certain frames: a few images
        // (decoding a 1024 JPEG costs milliseconds of a core; most alternatives are never taken).
        alternatives.sort_unstable();
        let certain = wanted.len();
        for (_, m, f) in alternatives {
            if wanted.len() >= certain + MAX_ALTERNATIVE_IMAGES {
                break;
            }
            wanted.push((m, f));
        }
        let mut out = Vec::new();
        self.wanted_images.clear();
        for (k, (motion, frame)) in wanted.into_iter().enumerate() {
            let Some(level) = self.stream.texture_level(&self.character, motion, frame) else { continue };
            if !self.wanted_images.insert((motion, frame)) {
                continue;
            }
            let s = self.images.entry((motion, frame)).or_default();
            if s.ready.is_some_and(|r| r <= level) || s.pending.is_some() {
                continue;
            }
            s.pending = Some(level);
            out.push((ImageRef { motion, frame, level }, k < certain));
        }
        out
    }

    /// The encoded image (JPEG) of a frame's texture at the level held, for the platform to
    /// decode.
    pub fn encoded_image(&self, motion: u16, frame: u32) -> Option<(u8, &[u8])> {
        let (level, first, images) = self.encoded_chunk(motion, frame)?;
        let i = (frame - first) as usize;
        images.get(i.min(images.len().saturating_sub(1))).map(|j| (level, *j))
    }

    /// The platform decoded an image: it replaces the one it held for the same frame, unless
    /// that one is better and this one was not asked for (a video decoder gives out the frames
    /// after those asked for too). Returns whether the image is kept.
    pub fn image_decoded(&mut self, image: ImageRef) -> bool {
        let s = self.images.entry((image.motion, image.frame)).or_default();
        if s.pending != Some(image.level) && s.ready.is_some_and(|r| r < image.level) {
            return false;
        }
        if s.pending.is_some_and(|p| p >= image.level) {
            s.pending = None;
        }
        s.ready = Some(image.level);
        true
    }

    /// The platform could not decode an image: the chunk that holds it is dropped and fetched
    /// again (as one with a bad checksum), and the image is asked for once it is back.
    pub fn image_failed(&mut self, motion: u16, frame: u32) {
        if let Some(s) = self.images.get_mut(&(motion, frame)) {
            s.pending = None;
        }
        self.stream.reject_texture(&self.character, motion, frame);
    }

    /// The platform gave up decoding an image (not the bytes' fault): it is asked for again.
    pub fn image_cancelled(&mut self, motion: u16, frame: u32) {
        if let Some(s) = self.images.get_mut(&(motion, frame)) {
            s.pending = None;
        }
    }

    /// Every temporal unit (or image) of the texture chunk holding a frame, at the level held,
    /// with the chunk's first frame: a video decoder starts at the chunk's key frame.
    pub fn encoded_chunk(&self, motion: u16, frame: u32) -> Option<(u8, u32, Vec<&[u8]>)> {
        let (key, level, bytes) = self.stream.texture_chunk(&self.character, motion, frame)?;
        let r = Stream::chunk_ref(&self.character, key, level)?;
        let images = self.character.texture_images(r, usize::from(level), bytes).ok()?;
        // A shared texture is one image, whichever frame asks.
        let first = if self.character.manifest.textures.per_frame { self.character.chunk_start(key.chunk) } else { frame };
        Some((level, first, images))
    }

    /// Decoded images the platform should free: beyond `keep` held, those not wanted at the
    /// last [`Session::images_to_decode`].
    pub fn images_to_drop(&mut self, keep: usize) -> Vec<(u16, u32)> {
        let cap = keep.max(self.wanted_images.len() + 16);
        let ready: Vec<(u16, u32)> = self.images.iter().filter(|(_, s)| s.ready.is_some()).map(|(k, _)| *k).collect();
        let mut excess = ready.len().saturating_sub(cap);
        let mut out = Vec::new();
        for k in ready {
            if excess == 0 {
                break;
            }
            if !self.wanted_images.contains(&k) {
                self.images.remove(&k);
                out.push(k);
                excess -= 1;
            }
        }
        out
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

    /// The figures at `now`.
    pub fn report(&self, now: f64) -> Report {
        let st = &self.stream.stats;
        let (m, t) = self.start_bytes;
        let ideal_events: Vec<(f64, u64, Event)> = self.events.iter().map(|(_, k, e)| (*k as f64 / self.fps, *k, e.clone())).collect();
        let ideal_requests: Vec<(f64, u64)> = self.requests.iter().map(|&(_, k)| (k as f64 / self.fps, k)).collect();
        Report {
            character: self.character.manifest.name.clone(),
            policy: match self.stream.config.policy {
                Policy::Stream => "stream",
                Policy::DownloadAll => "download-all",
            },
            duration_s: self.first_frame_s.map_or(0.0, |f| (now - f).max(0.0)),
            ttff_ms: self.first_frame_s.map(|f| (f - self.started_s) * 1000.0),
            stalls: self.stalls,
            stall_ms: self.stall_s * 1000.0,
            image_stalls: self.image_stalls,
            stale_frames: self.stale_frames,
            neighbour_image_frames: self.neighbour_image_frames,
            skipped_ms: self.skipped_s * 1000.0,
            bytes: Bytes {
                manifest: m,
                topology: t,
                geometry: st.geometry_bytes,
                texture: st.texture_bytes,
                total: m + t + st.geometry_bytes + st.texture_bytes,
            },
            requests: st.requests,
            texture_codec: self.character.texture_codec().name(),
            peak_cache_bytes: st.peak_cache_bytes,
            cache_bytes: self.stream.cached_bytes(),
            buffered_s: self.buffered_s(),
            frames_played: self.frames_played,
            transition_latency_ms: Latency::of(latencies(&self.events, &self.requests)),
            ideal_transition_latency_ms: Latency::of(latencies(&ideal_events, &ideal_requests)),
            refetches: st.refetches,
            failures: st.failures,
            evicted: st.evicted,
            estimated_bytes_per_s: self.stream.estimate.bytes_per_s,
            texture_level_histogram: self.level_histogram.clone(),
            displayed_texture_psnr_db: self.displayed_psnr(),
            texture_chunks_fetched: st.texture_levels.clone(),
            current_motion: self.engine.current_motion(),
            parameter: self.current.as_ref().and_then(|f| f.tick.parameter),
        }
    }

    /// The mean displayed PSNR over the frames drawn, from the level histogram.
    fn displayed_psnr(&self) -> Option<f64> {
        let levels = &self.character.manifest.textures.levels;
        if levels.iter().any(|l| l.psnr_db <= 0.0) || self.frames_played == 0 {
            return None;
        }
        let sum: f64 = self.level_histogram.iter().zip(levels).map(|(&n, l)| n as f64 * f64::from(l.psnr_db)).sum();
        Some(sum / self.level_histogram.iter().sum::<u64>().max(1) as f64)
    }

    /// Seconds of playback in hand.
    pub fn buffered_s(&self) -> f64 {
        self.stream.buffered_s(&self.character, &self.engine)
    }
}

#[cfg(test)]
mod tests;
