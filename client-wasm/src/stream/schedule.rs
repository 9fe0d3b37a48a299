//! The scheduler: which chunks to fetch next, at which texture level, what to cancel, what to
//! evict. No IO: the player hands it the engine and the time, starts the fetches it asks for
//! through its `Fetch`, and hands back what arrived.
//!
//! Order (DESIGN.md, "The scheduler"): the continuation of the current motion up to a safety
//! margin; then the first chunks after each reachable transition, likelier and sooner first;
//! then the rest of the continuation up to the horizon; then deeper alternatives ([`Priority`]).
//!
//! Texture levels are chosen as adaptive video players choose bitrates (throughput- and
//! buffer-based, as dash.js and BOLA do), quality first: a missing chunk gets the best level
//! whose bitrate the measured throughput sustains *and* whose bytes, behind everything already
//! in flight, arrive before the chunk is drawn (so a short buffer degrades the level instead of
//! stalling); a chunk already held is upgraded when the link has slack and the better level
//! arrives while the chunk is still to be drawn (a loop's chunks are drawn again and again, so
//! they are upgraded too). The first frame comes first: before any estimate, the smallest level.

use std::collections::{BTreeMap, HashMap};

use surfcast_protocol::manifest::{ChunkRef, TextureCodec};

use super::character::Character;
use super::chunk::DecodedGeometry;
use crate::engine::Engine;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Part {
    Geometry,
    Texture,
}

/// One chunk of the character: geometry or texture of chunk `chunk` of motion `motion` (for
/// textures shared by every frame, motion `u16::MAX`, chunk 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ChunkKey {
    pub part: Part,
    pub motion: u16,
    pub chunk: u32,
}

pub const SHARED: u16 = u16::MAX;

/// A range of one pack, covering one or more consecutive chunks.
#[derive(Debug, Clone, PartialEq)]
pub struct FetchRequest {
    pub id: u64,
    pub pack: u16,
    pub start: u64,
    pub end: u64,
    /// The chunks in the range, in order, with their texture level.
    pub chunks: Vec<(ChunkKey, u8, ChunkRef)>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    /// Fetch along the likely paths, play as soon as the first frame is in.
    Stream,
    /// The paper's client: everything at the best level first, then play.
    DownloadAll,
}

#[derive(Debug, Clone)]
pub struct StreamConfig {
    pub policy: Policy,
    /// Bytes of chunks held at most (verified, still compressed).
    pub memory_budget: u64,
    /// Seconds of the continuation fetched ahead.
    pub horizon_s: f32,
    /// Seconds of the continuation fetched before any alternative.
    pub margin_s: f32,
    /// Fetches in flight at once.
    pub max_in_flight: usize,
    /// Longest range for a run of consecutive chunks.
    pub max_range_bytes: u64,
    /// Seconds the platform needs between a chunk's arrival and drawing it (decoding its
    /// images): deadlines come that much sooner. 0 for a headless player.
    pub decode_lead_s: f64,
    /// Texture codecs the platform decodes, preferred first: the session plays the first ladder
    /// the character has (AV1 where the browser decodes it, else the JPEG fallback).
    pub texture_codecs: Vec<TextureCodec>,
}

impl Default for StreamConfig {
    fn default() -> Self {
        Self {
            policy: Policy::Stream,
            memory_budget: 256 << 20,
            horizon_s: 8.0,
            margin_s: 1.5,
            max_in_flight: 4,
            max_range_bytes: 1 << 20,
            decode_lead_s: 0.0,
            texture_codecs: vec![TextureCodec::Av1, TextureCodec::H264, TextureCodec::Jpeg],
        }
    }
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct StreamStats {
    pub requests: u64,
    pub geometry_bytes: u64,
    pub texture_bytes: u64,
    /// Chunks that failed their checksum or decode and were fetched again.
    pub refetches: u64,
    pub failures: u64,
    pub cancelled: u64,
    pub evicted: u64,
    pub peak_cache_bytes: u64,
    /// Texture chunks received, by level.
    pub texture_levels: Vec<u64>,
}

/// A verified chunk as fetched (still compressed: geometry is decoded and JPEGs are decoded by
/// the platform when drawn).
#[derive(Debug)]
struct Stored {
    level: u8,
    data: Vec<u8>,
}

/// Throughput and latency from the player's own transfers. Throughput is what arrived while
/// bytes were flowing, over that busy time (round trips waiting for a first byte left out), in
/// windows of half a second (so that several transfers sharing the link add up); exponentially
/// weighted. The round trip is the least time to a first byte of the last `RTT_SAMPLES`
/// transfers: a page busy starting up (compiling the wasm, bringing up its GPU) sees its first
/// bytes late, and those late samples alone would keep every upgrade from looking timely.
#[derive(Debug, Clone, Copy)]
pub struct Estimate {
    pub bytes_per_s: f64,
    /// The last first-byte times, newest at `rtt_next - 1` (a ring).
    rtt_ring: [f64; RTT_SAMPLES],
    rtt_next: usize,
    samples: u32,
    window_bytes: u64,
    window_busy_s: f64,
    last: Option<f64>,
}

impl Estimate {
    fn new() -> Self {
        Self { bytes_per_s: 0.0, rtt_ring: [0.0; RTT_SAMPLES], rtt_next: 0, samples: 0, window_bytes: 0, window_busy_s: 0.0, last: None }
    }

    /// Time passes; `busy` when fetches were in flight since the last call.
    fn tick(&mut self, now: f64, busy: bool) {
        let dt = self.last.map_or(0.0, |l| (now - l).max(0.0));
        self.last = Some(now);
        if busy {
            self.window_busy_s += dt;
        }
        // A full window, or the link falling idle after a short burst (fast links finish a
        // whole plan in less than a window).
        // The first burst counts however short, so that a fast start is measured at all.
        let burst = if self.samples == 0 { 0.0 } else { 0.05 };
        if self.window_busy_s >= 0.5 || (!busy && self.window_busy_s > burst && self.window_bytes > 0) {
            let rate = self.window_bytes as f64 / self.window_busy_s;
            let a = if self.samples == 0 { 1.0 } else { 0.3 };
            self.bytes_per_s = self.bytes_per_s * (1.0 - a) + rate * a;
            self.samples += 1;
            self.window_bytes = 0;
            self.window_busy_s = 0.0;
        }
    }

    fn arrived(&mut self, bytes: u64) {
        self.window_bytes += bytes;
    }

    /// A finished transfer's time to first byte.
    pub fn record_rtt(&mut self, first_byte_s: f64) {
        if !(first_byte_s.is_finite() && first_byte_s >= 0.0) {
            return;
        }
        self.rtt_ring[self.rtt_next % RTT_SAMPLES] = first_byte_s;
        self.rtt_next += 1;
    }

    /// The round trip: the least of the last first-byte times (0.1 s before any).
    pub fn rtt_s(&self) -> f64 {
        let seen = self.rtt_next.min(RTT_SAMPLES);
        if seen == 0 { 0.1 } else { self.rtt_ring[..seen].iter().copied().fold(f64::INFINITY, f64::min) }
    }

    pub fn known(&self) -> bool {
        self.samples > 0
    }

    /// The throughput now: the estimate, or before one, what the bytes flowing so far show.
    pub fn rate_now(&self) -> Option<f64> {
        if self.known() {
            Some(self.bytes_per_s)
        } else if self.window_busy_s >= 0.02 && self.window_bytes > 0 {
            Some(self.window_bytes as f64 / self.window_busy_s)
        } else {
            None
        }
    }
}

/// What the player should do now.
#[derive(Debug, Default)]
pub struct Plan {
    pub start: Vec<FetchRequest>,
    pub cancel: Vec<u64>,
}

#[derive(Debug)]
pub struct Stream {
    pub config: StreamConfig,
    store: HashMap<ChunkKey, Stored>,
    in_flight: BTreeMap<u64, InFlight>,
    retry_at: HashMap<ChunkKey, (u32, f64)>,
    next_id: u64,
    cached: u64,
    pub estimate: Estimate,
    pub stats: StreamStats,
    /// Average bytes per frame of each texture level, and of geometry.
    level_bytes_per_frame: Vec<f64>,
    geometry_bytes_per_frame: f64,
    fps: f32,
    /// Whether bytes flowed since the last plan (for the throughput estimate: time waiting for
    /// a first byte is not the link's throughput).
    busy: bool,
}

/// A fetch under way: the request and the bytes of its range received so far, of which the
/// first `handed` chunks have been verified and stored.
#[derive(Debug)]
struct InFlight {
    req: FetchRequest,
    received: Vec<u8>,
    handed: usize,
    /// Fetched to replace a chunk held at a worse level.
    upgrade: bool,
    /// When each chunk is first drawn (seconds on the player's clock; infinite for upgrades).
    deadlines: Vec<f64>,
    /// Drawn for certain (the continuation), not only if the user acts.
    certain: bool,
}

impl InFlight {
    /// The transfer as the level choice sees it.
    fn flight(&self) -> Flight {
        let got = self.received.len() as f64;
        let rest = ((self.req.end - self.req.start) as f64 - got).max(0.0);
        let marks = self
            .req
            .chunks
            .iter()
            .zip(&self.deadlines)
            .skip(self.handed)
            .map(|((_, _, r), &d)| (((r.offset + u64::from(r.length) - self.req.start) as f64 - got).max(0.0), d))
            .collect();
        Flight { rest, marks, certain: self.certain }
    }
}

/// A transfer under way (or about to start): bytes still to come and, for each chunk not yet
/// whole, the bytes until it is and when it is first drawn.
#[derive(Debug, Clone)]
struct Flight {
    rest: f64,
    marks: Vec<(f64, f64)>,
    certain: bool,
}

impl Flight {
    /// Whether a chunk of this transfer drawn at `mine` goes before one drawn at `deadline`
    /// (`certain` or not): the continuation before what a click might need, then the sooner.
    fn before(&self, mine: f64, deadline: f64, certain: bool) -> bool {
        (self.certain && !certain) || (self.certain == certain && mine < deadline)
    }
}

/// Why a chunk is wanted, in fetch order (earlier variants first).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Priority {
    /// The continuation within the margin: drawn next, certainly. Never evicted.
    Imminent,
    /// The first chunks after a transition a click could take, within half the horizon.
    Alternative,
    /// The rest of the continuation, up to the horizon.
    Continuation,
    /// Alternatives farther ahead.
    Distant,
}

impl Priority {
    fn certain(self) -> bool {
        matches!(self, Priority::Imminent | Priority::Continuation)
    }
}

/// A chunk wanted now, with its place in the order: first drawn in `ticks` display frames,
/// last drawn (as things stand, within the horizon) in `last_ticks`.
#[derive(Debug, Clone, Copy)]
struct Want {
    key: ChunkKey,
    priority: Priority,
    ticks: u32,
    last_ticks: u32,
}

/// A chunk handed over by [`Stream::on_data`]: verified, and for geometry decoded (so the
/// player need not decode it again).
#[derive(Debug)]
pub struct Arrival {
    pub key: ChunkKey,
    pub level: u8,
    pub geometry: Option<DecodedGeometry>,
}

/// Share of the measured throughput the level choice counts on (the rest absorbs its error).
const SAFE_SHARE: f64 = 0.7;
/// Upgrade fetches in flight at once (each one chunk), so that a chunk that goes missing finds
/// the link almost free.
const MAX_UPGRADES: usize = 2;

/// First-byte times the round-trip estimate keeps (it takes their least).
const RTT_SAMPLES: usize = 8;

impl Stream {
    pub fn new(character: &Character, config: StreamConfig) -> Self {
        let m = &character.manifest;
        let frames: u64 = m.motions.iter().map(|x| u64::from(x.frames)).sum::<u64>().max(1);
        let levels = m.textures.levels.len();
        // Each level's rate: the manifest's bitrate where it gives one, else the chunks' bytes.
        let fps = character.fps();
        let level_bytes_per_frame = (0..levels)
            .map(|l| {
                let given = m.textures.levels[l].bits_per_s;
                if m.textures.per_frame && given > 0 {
                    f64::from(given) / 8.0 / fps
                } else if m.textures.per_frame {
                    m.motions.iter().flat_map(|x| x.textures.get(l).into_iter().flatten()).map(|c| c.length as f64).sum::<f64>()
                        / frames as f64
                } else {
                    0.0
                }
            })
            .collect();
        let geometry_bytes_per_frame = m.motions.iter().flat_map(|x| &x.geometry).map(|c| c.length as f64).sum::<f64>() / frames as f64;
        let fps = fps as f32;
        Self {
            config,
            store: HashMap::new(),
            in_flight: BTreeMap::new(),
            retry_at: HashMap::new(),
            next_id: 1,
            cached: 0,
            estimate: Estimate::new(),
            stats: StreamStats { texture_levels: vec![0; levels], ..StreamStats::default() },
            level_bytes_per_frame,
            geometry_bytes_per_frame,
            fps,
            busy: false,
        }
    }

    pub fn cached_bytes(&self) -> u64 {
        self.cached
    }

    pub fn in_flight(&self) -> usize {
        self.in_flight.len()
    }

    pub fn texture_key(c: &Character, motion: u16, frame: u32) -> ChunkKey {
        if c.manifest.textures.per_frame {
            ChunkKey { part: Part::Texture, motion, chunk: c.chunk_of(frame) }
        } else {
            ChunkKey { part: Part::Texture, motion: SHARED, chunk: 0 }
        }
    }

    pub fn geometry_key(c: &Character, motion: u16, frame: u32) -> ChunkKey {
        ChunkKey { part: Part::Geometry, motion, chunk: c.chunk_of(frame) }
    }

    /// Whether frame `frame` of `motion` can be drawn: its geometry and a texture level are in.
    pub fn ready(&self, c: &Character, motion: u16, frame: u32) -> bool {
        self.store.contains_key(&Self::geometry_key(c, motion, frame)) && self.store.contains_key(&Self::texture_key(c, motion, frame))
    }

    /// Seconds of playback in hand: from the next frame on, how many of the frames the engine
    /// will draw as things stand (up to the horizon) have their chunks in, at the character's
    /// rate.
    pub fn buffered_s(&self, c: &Character, engine: &Engine) -> f64 {
        let horizon = self.frames_in(self.config.horizon_s);
        let mut certain: Vec<(u32, bool)> = engine
            .plan(horizon, 1)
            .into_iter()
            .filter(|n| n.likelihood >= 1.0)
            .map(|n| (n.ticks_ahead, self.ready(c, n.motion, n.frame)))
            .collect();
        certain.sort_unstable();
        let held = certain.iter().position(|&(_, ready)| !ready).map_or(horizon, |i| certain[i].0);
        f64::from(held) / f64::from(self.fps)
    }

    /// The bytes and texture level of the geometry chunk holding a frame.
    pub fn geometry_chunk(&self, c: &Character, motion: u16, frame: u32) -> Option<(ChunkKey, &[u8])> {
        let key = Self::geometry_key(c, motion, frame);
        self.store.get(&key).map(|s| (key, s.data.as_slice()))
    }

    /// The bytes and level of the texture chunk holding a frame.
    /// Forgets the texture chunk holding a frame because the platform could not decode its
    /// images (a video decoder's error): it is fetched again, as a chunk with a bad checksum is.
    pub fn reject_texture(&mut self, c: &Character, motion: u16, frame: u32) {
        if let Some(s) = self.store.remove(&Self::texture_key(c, motion, frame)) {
            self.cached -= s.data.len() as u64;
            self.stats.failures += 1;
            self.stats.refetches += 1;
        }
    }

    pub fn texture_chunk(&self, c: &Character, motion: u16, frame: u32) -> Option<(ChunkKey, u8, &[u8])> {
        let key = Self::texture_key(c, motion, frame);
        self.store.get(&key).map(|s| (key, s.level, s.data.as_slice()))
    }

    /// The texture level held for a frame.
    pub fn texture_level(&self, c: &Character, motion: u16, frame: u32) -> Option<u8> {
        self.store.get(&Self::texture_key(c, motion, frame)).map(|s| s.level)
    }

    /// Every chunk at the best level is in (the download-all client's start condition).
    pub fn complete(&self, c: &Character) -> bool {
        all_chunks(c).iter().all(|k| self.store.get(k).is_some_and(|s| s.level == 0))
    }

    /// Where a chunk lies at a level (the manifest's reference), if the manifest has it.
    pub fn chunk_ref(c: &Character, key: ChunkKey, level: u8) -> Option<&ChunkRef> {
        let t = &c.manifest.textures;
        match key.part {
            Part::Geometry => c.manifest.motions.get(usize::from(key.motion))?.geometry.get(key.chunk as usize),
            Part::Texture if key.motion == SHARED => t.shared.get(usize::from(level)),
            Part::Texture => c.manifest.motions.get(usize::from(key.motion))?.textures.get(usize::from(level))?.get(key.chunk as usize),
        }
    }

    /// Bytes per second that playing at texture level `level` takes, geometry included, on
    /// average over the character.
    fn level_rate(&self, level: usize) -> f64 {
        (self.level_bytes_per_frame[level] + self.geometry_bytes_per_frame) * f64::from(self.fps)
    }

    /// The best level whose bitrate (with geometry) fits `share` of the throughput counted on.
    fn sustainable_level(&self, levels: usize, share: f64) -> u8 {
        let budget = self.safe_rate() * share;
        (0..levels).find(|&l| self.level_rate(l) <= budget).unwrap_or(levels.max(1) - 1) as u8
    }

    /// Bytes per second the level choice counts on (before an estimate, what the bytes
    /// flowing so far show; a guess of 1 MB/s before any byte, which only `eta` and `harms`
    /// see, and they are consulted only with a measured rate).
    fn safe_rate(&self) -> f64 {
        (self.estimate.rate_now().unwrap_or(1e6) * SAFE_SHARE).max(1.0)
    }

    fn measured(&self) -> bool {
        self.estimate.rate_now().is_some()
    }

    /// When the first `bytes` of a new transfer would be in, the link shared evenly with the
    /// transfers `flights` (each takes its share until it is over).
    fn eta(&self, flights: &[Flight], now: f64, bytes: f64) -> f64 {
        now + self.estimate.rtt_s() + (flights.iter().map(|f| f.rest.min(bytes)).sum::<f64>() + bytes) / self.safe_rate()
    }

    /// Whether a new transfer of `bytes`, first drawn at `deadline` (`certain` or not), would
    /// make one under way that goes before it late: sharing the link delays it by up to `bytes`
    /// at the rate. One already late (the frame due now, whose stall rules apply) is not counted.
    fn harms(&self, flights: &[Flight], now: f64, bytes: f64, deadline: f64, certain: bool) -> bool {
        let rate = self.safe_rate();
        flights.iter().any(|f| {
            f.marks.iter().filter(|&&(upto, due)| f.before(due, deadline, certain) && upto > 0.0 && due > now).any(|&(upto, due)| {
                let eta = now + flights.iter().map(|g| g.rest.min(upto)).sum::<f64>() / rate;
                eta + bytes.min(upto) / rate > due
            })
        })
    }

    fn bytes_at(c: &Character, key: ChunkKey, level: u8) -> u64 {
        Self::chunk_ref(c, key, level).map_or(u64::MAX / 4, |r| u64::from(r.length))
    }

    /// Display frames in `seconds`.
    fn frames_in(&self, seconds: f32) -> u32 {
        (seconds * self.fps) as u32
    }

    fn deadline(&self, now: f64, ticks: u32) -> f64 {
        now + f64::from(ticks) / f64::from(self.fps) - self.config.decode_lead_s
    }

    /// The level to fetch a missing chunk at, beside the transfers `flights`: the best the
    /// throughput sustains whose bytes arrive before the chunk is drawn without making a
    /// sooner transfer late; the smallest when none arrives in time, before any estimate, or
    /// for the frame due now. None: wait, starting it now would make a sooner chunk late.
    fn level_for_missing(&self, c: &Character, w: &Want, flights: &[Flight], now: f64) -> Option<u8> {
        let levels = c.manifest.textures.levels.len();
        let smallest = (levels.max(1) - 1) as u8;
        let urgent = w.priority == Priority::Imminent && w.ticks == 0;
        if self.config.policy == Policy::DownloadAll || !self.measured() {
            return Some(if self.config.policy == Policy::DownloadAll || w.key.part == Part::Geometry { 0 } else { smallest });
        }
        let deadline = self.deadline(now, w.ticks);
        let ok = |l: u8| {
            let bytes = Self::bytes_at(c, w.key, l) as f64;
            urgent || !self.harms(flights, now, bytes, deadline, w.priority.certain())
        };
        if w.key.part == Part::Geometry || levels <= 1 {
            return ok(0).then_some(0);
        }
        let cap = self.sustainable_level(levels, if w.priority.certain() { 1.0 } else { 0.5 });
        (cap..smallest)
            .find(|&l| ok(l) && self.eta(flights, now, Self::bytes_at(c, w.key, l) as f64) <= deadline)
            .or_else(|| ok(smallest).then_some(smallest))
    }

    /// The level to upgrade a held texture chunk to: the best that arrives before the chunk is
    /// last drawn without making any transfer under way late, if better than the one held.
    fn level_for_upgrade(&self, c: &Character, w: &Want, held: u8, flights: &[Flight], now: f64) -> Option<u8> {
        if self.config.policy == Policy::DownloadAll || w.key.part == Part::Geometry || !self.estimate.known() || held == 0 {
            return None;
        }
        let last = self.deadline(now, w.last_ticks);
        (0..held).find(|&l| {
            let bytes = Self::bytes_at(c, w.key, l) as f64;
            self.eta(flights, now, bytes) <= last && !self.harms(flights, now, bytes, f64::INFINITY, false)
        })
    }

    /// The wanted chunks in fetch order.
    fn wants(&self, c: &Character, engine: &Engine) -> Vec<Want> {
        if self.config.policy == Policy::DownloadAll {
            return all_chunks(c)
                .into_iter()
                .enumerate()
                .map(|(i, key)| Want { key, priority: Priority::Imminent, ticks: i as u32, last_ticks: i as u32 })
                .collect();
        }
        let horizon = self.frames_in(self.config.horizon_s);
        let margin = self.frames_in(self.config.margin_s);
        let window = u32::from(c.manifest.chunk_frames).max(8);
        let mut best: HashMap<ChunkKey, Want> = HashMap::new();
        for need in engine.plan(horizon, window) {
            let priority = match (need.likelihood >= 1.0, need.ticks_ahead <= margin) {
                (true, true) => Priority::Imminent,
                (false, _) if need.ticks_ahead <= horizon / 2 => Priority::Alternative,
                (true, false) => Priority::Continuation,
                (false, _) => Priority::Distant,
            };
            for key in [Self::geometry_key(c, need.motion, need.frame), Self::texture_key(c, need.motion, need.frame)] {
                let w = Want { key, priority, ticks: need.ticks_ahead, last_ticks: need.ticks_ahead };
                best.entry(key)
                    .and_modify(|b| {
                        let last = b.last_ticks.max(w.last_ticks);
                        if (w.priority, w.ticks) < (b.priority, b.ticks) {
                            *b = w;
                        }
                        b.last_ticks = last;
                    })
                    .or_insert(w);
            }
        }
        let mut v: Vec<Want> = best.into_values().collect();
        v.sort_by_key(|w| (w.priority, w.ticks, w.key));
        v
    }

    fn fetching(&self, key: ChunkKey) -> bool {
        self.in_flight.values().any(|f| f.req.chunks.iter().any(|(k, _, _)| *k == key))
    }

    fn backing_off(&self, key: ChunkKey, now: f64) -> bool {
        self.retry_at.get(&key).is_some_and(|&(_, at)| at > now)
    }

    /// Whether a missing chunk can start now.
    fn startable(&self, w: &Want, now: f64) -> bool {
        !self.store.contains_key(&w.key) && !self.backing_off(w.key, now) && !self.fetching(w.key)
    }

    fn start(
        &mut self,
        chunks: Vec<(ChunkKey, u8, ChunkRef)>,
        deadlines: Vec<f64>,
        certain: bool,
        upgrade: bool,
        plan: &mut Plan,
    ) -> Flight {
        let (first, last) = (chunks[0].2, chunks[chunks.len() - 1].2);
        let (start, end) = (first.offset, last.offset + u64::from(last.length));
        let id = self.next_id;
        self.next_id += 1;
        let req = FetchRequest { id, pack: first.pack, start, end, chunks };
        self.stats.requests += 1;
        let f = InFlight { req: req.clone(), received: Vec::new(), handed: 0, upgrade, deadlines, certain };
        let flight = f.flight();
        self.in_flight.insert(id, f);
        plan.start.push(req);
        flight
    }

    /// What to start and cancel now.
    pub fn plan(&mut self, c: &Character, engine: &Engine, now: f64) -> Plan {
        self.estimate.tick(now, self.busy);
        let mut wants = self.wants(c, engine);
        let mut plan = Plan::default();
        // Cancel fetches whose chunks are no longer wanted at all.
        let wanted: std::collections::HashSet<ChunkKey> = wants.iter().map(|w| w.key).collect();
        let stale: Vec<u64> =
            self.in_flight.iter().filter(|(_, f)| f.req.chunks.iter().all(|(k, _, _)| !wanted.contains(k))).map(|(id, _)| *id).collect();
        for id in stale {
            self.in_flight.remove(&id);
            self.stats.cancelled += 1;
            plan.cancel.push(id);
        }
        // While the frame due now is not in (the start, a stall), only its own chunks are
        // started, so that they have the whole link instead of sharing it with later ones.
        let due = |w: &Want| w.priority == Priority::Imminent && w.ticks == 0;
        // Once their last bytes are less than a round trip away, what plays next is asked for,
        // so that its first byte comes as theirs end.
        let stalled = wants.iter().any(|w| due(w) && !self.store.contains_key(&w.key));
        if stalled {
            let missing: Vec<ChunkKey> = wants.iter().filter(|w| due(w) && !self.store.contains_key(&w.key)).map(|w| w.key).collect();
            let flights: Vec<&InFlight> =
                self.in_flight.values().filter(|f| f.req.chunks.iter().any(|(k, _, _)| missing.contains(k))).collect();
            let all_coming = missing.iter().all(|k| self.fetching(*k));
            let rest: f64 = flights.iter().map(|f| f.flight().rest).sum();
            let tail = all_coming && self.estimate.rate_now().is_some_and(|r| rest / r <= 0.5 * self.estimate.rtt_s());
            wants.retain(|w| due(w) || (tail && w.priority == Priority::Imminent));
        }
        let mut flights: Vec<Flight> = self.in_flight.values().map(InFlight::flight).collect();
        // Missing chunks first, in order.
        let index: HashMap<ChunkKey, usize> = wants.iter().enumerate().map(|(i, w)| (w.key, i)).collect();
        let mut taken: std::collections::HashSet<ChunkKey> = std::collections::HashSet::new();
        let mut missing_left = false;
        for i in 0..wants.len() {
            let w = wants[i];
            if taken.contains(&w.key) || !self.startable(&w, now) {
                continue;
            }
            if self.in_flight.len() >= self.config.max_in_flight {
                missing_left = true;
                break;
            }
            // Until the link is measured, nothing speculative shares it with what plays next.
            if !self.estimate.known() && !w.priority.certain() {
                missing_left = true;
                continue;
            }
            let Some(level) = self.level_for_missing(c, &w, &flights, now) else {
                missing_left = true;
                continue;
            };
            let Some(first) = Self::chunk_ref(c, w.key, level).copied() else { continue };
            let first_deadline = self.deadline(now, w.ticks);
            let mut chunks = vec![(w.key, level, first)];
            let mut deadlines = vec![first_deadline];
            // The continuation in one range: the following chunks of the motion that are
            // wanted for certain too, lie next in the same pack, and arrive in time at the
            // same level without making a sooner transfer late.
            if w.priority.certain() {
                while let Some(&(last_key, _, last)) = chunks.last() {
                    let key = ChunkKey { chunk: last_key.chunk + 1, ..last_key };
                    let Some(next) = index.get(&key).map(|&j| wants[j]) else { break };
                    if !next.priority.certain() || taken.contains(&key) || !self.startable(&next, now) {
                        break;
                    }
                    let Some(r) = Self::chunk_ref(c, key, level) else { break };
                    let bytes = (r.offset + u64::from(r.length)).saturating_sub(first.offset);
                    if r.pack != last.pack || r.offset != last.offset + u64::from(last.length) || bytes > self.config.max_range_bytes {
                        break;
                    }
                    let deadline = self.deadline(now, next.ticks);
                    if self.measured()
                        && (self.eta(&flights, now, bytes as f64) > deadline
                            || self.harms(&flights, now, bytes as f64, first_deadline, true))
                    {
                        break;
                    }
                    chunks.push((key, level, *r));
                    deadlines.push(deadline);
                }
            }
            taken.extend(chunks.iter().map(|(k, _, _)| *k));
            flights.push(self.start(chunks, deadlines, w.priority.certain(), false, &mut plan));
        }
        // Then upgrades of what is held, when the link has slack: one chunk each, soonest
        // first, never more than a few at once.
        if !stalled && !missing_left {
            let mut upgrades = self.in_flight.values().filter(|f| f.upgrade).count();
            for w in &wants {
                if upgrades >= MAX_UPGRADES || self.in_flight.len() >= self.config.max_in_flight {
                    break;
                }
                let Some(held) = self.store.get(&w.key).map(|s| s.level) else { continue };
                if self.fetching(w.key) || self.backing_off(w.key, now) {
                    continue;
                }
                let Some(level) = self.level_for_upgrade(c, w, held, &flights, now) else { continue };
                let Some(r) = Self::chunk_ref(c, w.key, level).copied() else { continue };
                // Never at the price of evicting something else.
                let held_bytes = self.store.get(&w.key).map_or(0, |s| s.data.len() as u64);
                if self.cached + u64::from(r.length) > self.config.memory_budget.saturating_add(held_bytes) {
                    continue;
                }
                flights.push(self.start(vec![(w.key, level, r)], vec![f64::INFINITY], false, true, &mut plan));
                upgrades += 1;
            }
        }
        // The next interval counts as busy when a transfer is in its body (its first byte came);
        // bytes arriving in the interval make it busy too (`on_data`).
        self.busy = self.in_flight.values().any(|f| !f.received.is_empty());
        plan
    }

    /// Bytes of fetch `id` arrived, in order. Each chunk of the range is handed over as soon as
    /// its last byte is in: verified and decoded before it is kept (a bad one is fetched
    /// again). Returns the chunks handed over now, with their texture level; bytes of a fetch
    /// that was cancelled or is over are ignored.
    pub fn on_data(&mut self, c: &Character, id: u64, bytes: &[u8], engine: &Engine) -> Vec<Arrival> {
        let Some(f) = self.in_flight.get_mut(&id) else { return Vec::new() };
        f.received.extend_from_slice(bytes);
        self.estimate.arrived(bytes.len() as u64);
        self.busy |= !bytes.is_empty();
        let mut whole = Vec::new();
        while let Some(&(key, level, r)) = f.req.chunks.get(f.handed) {
            let start = (r.offset - f.req.start) as usize;
            let end = start + r.length as usize;
            if f.received.len() < end {
                break;
            }
            whole.push((key, level, r, f.received[start..end].to_vec()));
            f.handed += 1;
        }
        whole.into_iter().filter_map(|(key, level, r, data)| self.take_chunk(c, key, level, &r, data, engine)).collect()
    }

    /// Verifies and decodes a chunk and keeps it (a better level held stays).
    fn take_chunk(&mut self, c: &Character, key: ChunkKey, level: u8, r: &ChunkRef, bytes: Vec<u8>, engine: &Engine) -> Option<Arrival> {
        let geometry = match key.part {
            Part::Geometry => c.decode_geometry(usize::from(key.motion), key.chunk as usize, &bytes).map(Some),
            Part::Texture => c.texture_images(r, usize::from(level), &bytes).map(|_| None),
        };
        self.retry_at.remove(&key);
        let Ok(geometry) = geometry else {
            self.stats.refetches += 1;
            return None;
        };
        match key.part {
            Part::Geometry => self.stats.geometry_bytes += bytes.len() as u64,
            Part::Texture => {
                self.stats.texture_bytes += bytes.len() as u64;
                if let Some(h) = self.stats.texture_levels.get_mut(usize::from(level)) {
                    *h += 1;
                }
            }
        }
        if self.store.get(&key).is_some_and(|s| s.level < level) {
            return None;
        }
        self.cached += bytes.len() as u64;
        if let Some(old) = self.store.insert(key, Stored { level, data: bytes }) {
            self.cached -= old.data.len() as u64;
        }
        if self.cached > self.config.memory_budget && self.config.policy == Policy::Stream {
            self.evict(c, engine);
        }
        self.stats.peak_cache_bytes = self.stats.peak_cache_bytes.max(self.cached);
        Some(Arrival { key, level, geometry })
    }

    /// Fetch `id` is over: all its bytes came (`Ok`, with the seconds it waited for its first
    /// byte), or it failed and its missing chunks wait for a retry with backoff.
    pub fn on_done(&mut self, id: u64, result: Result<f64, ()>, now: f64) {
        let Some(InFlight { req, .. }) = self.in_flight.remove(&id) else { return };
        match result {
            Ok(first_byte_s) => self.estimate.record_rtt(first_byte_s),
            Err(()) => {
                self.stats.failures += 1;
                for (key, level, _) in req.chunks {
                    if self.store.get(&key).is_some_and(|s| s.level <= level) {
                        continue;
                    }
                    let tries = self.retry_at.get(&key).map_or(0, |t| t.0) + 1;
                    let wait = (0.25 * f64::from(1u32 << tries.min(5))).min(8.0);
                    self.retry_at.insert(key, (tries, now + wait));
                }
            }
        }
    }

    /// Frees what lies farthest from the engine's state until the cache fits the budget: chunks
    /// of motions the plan does not reach, farthest in the graph first, then the latest-needed
    /// of the plan's. The continuation within the margin is never evicted.
    fn evict(&mut self, c: &Character, engine: &Engine) {
        let wants = self.wants(c, engine);
        let rank: HashMap<ChunkKey, (Priority, u32)> = wants.iter().map(|w| (w.key, (w.priority, w.ticks))).collect();
        let here = engine.current_motion();
        let graph = engine.graph();
        let distance = |m: u16| if m == SHARED { 0 } else { graph.path(here, m).map_or(u32::MAX, |p| p.len() as u32) };
        let mut victims: Vec<(u8, u32, u32, ChunkKey)> = self
            .store
            .keys()
            .filter_map(|k| match rank.get(k) {
                Some(&(Priority::Imminent, _)) => None,
                Some(&(priority, ticks)) => Some((1, priority as u32, ticks, *k)),
                None => Some((2, distance(k.motion), k.chunk, *k)),
            })
            .collect();
        // Farthest first.
        victims.sort_by(|a, b| b.cmp(a));
        for (_, _, _, key) in victims {
            if self.cached <= self.config.memory_budget {
                break;
            }
            if let Some(s) = self.store.remove(&key) {
                self.cached -= s.data.len() as u64;
                self.stats.evicted += 1;
            }
        }
    }
}

/// Every chunk of the character, geometry then textures, motion by motion.
fn all_chunks(c: &Character) -> Vec<ChunkKey> {
    let m = &c.manifest;
    let mut v = Vec::new();
    for (i, x) in m.motions.iter().enumerate() {
        for chunk in 0..x.geometry.len() {
            v.push(ChunkKey { part: Part::Geometry, motion: i as u16, chunk: chunk as u32 });
        }
        if m.textures.per_frame {
            for chunk in 0..x.textures.first().map_or(0, Vec::len) {
                v.push(ChunkKey { part: Part::Texture, motion: i as u16, chunk: chunk as u32 });
            }
        }
    }
    if !m.textures.per_frame && !m.textures.shared.is_empty() {
        v.push(ChunkKey { part: Part::Texture, motion: SHARED, chunk: 0 });
    }
    v
}

#[cfg(test)]
mod tests;
