//! The scheduler: which chunks to fetch next, at which texture level, what to cancel, what to
//! evict. No IO: the player hands it the engine and the time, starts the fetches it asks for
//! through its `Fetch`, and hands back what arrived.
//!
//! Order (DESIGN.md, "The scheduler"): the continuation of the current motion up to a safety
//! margin; then the first chunks after each reachable transition, likelier and sooner first;
//! then the rest of the continuation up to the horizon; then deeper alternatives. Texture levels
//! follow the measured bandwidth, as adaptive video players choose bitrates: the best level whose
//! bitrate fits, the smallest one when the buffer runs low, upgrades when there is slack.

use std::collections::{BTreeMap, HashMap};

use surfcast_protocol::manifest::ChunkRef;

use super::character::Character;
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
}

impl Default for StreamConfig {
    fn default() -> Self {
        Self { policy: Policy::Stream, memory_budget: 256 << 20, horizon_s: 8.0, margin_s: 1.5, max_in_flight: 4, max_range_bytes: 1 << 20 }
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
/// anything was in flight, over that busy time, in windows of half a second (so that several
/// transfers sharing the link add up); exponentially weighted.
#[derive(Debug, Clone, Copy)]
pub struct Estimate {
    pub bytes_per_s: f64,
    pub rtt_s: f64,
    samples: u32,
    window_bytes: u64,
    window_busy_s: f64,
    last: Option<f64>,
}

impl Estimate {
    fn new() -> Self {
        Self { bytes_per_s: 0.0, rtt_s: 0.1, samples: 0, window_bytes: 0, window_busy_s: 0.0, last: None }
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
        if self.window_busy_s >= 0.5 || (!busy && self.window_busy_s >= 0.05 && self.window_bytes > 0) {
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
        self.rtt_s = self.rtt_s * 0.8 + first_byte_s * 0.2;
    }

    pub fn known(&self) -> bool {
        self.samples > 0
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
}

/// A fetch under way: the request and the bytes of its range received so far, of which the
/// first `handed` chunks have been verified and stored.
#[derive(Debug)]
struct InFlight {
    req: FetchRequest,
    received: Vec<u8>,
    handed: usize,
}

/// A chunk wanted now, with its place in the order.
#[derive(Debug, Clone, Copy)]
struct Want {
    key: ChunkKey,
    level: u8,
    class: u8,
    ticks: u32,
}

impl Stream {
    pub fn new(character: &Character, config: StreamConfig) -> Self {
        let m = &character.manifest;
        let frames: u64 = m.motions.iter().map(|x| u64::from(x.frames)).sum::<u64>().max(1);
        let levels = m.textures.levels.len();
        let level_bytes_per_frame = (0..levels)
            .map(|l| {
                if m.textures.per_frame {
                    m.motions.iter().flat_map(|x| x.textures.get(l).into_iter().flatten()).map(|c| c.length as f64).sum::<f64>() / frames as f64
                } else {
                    0.0
                }
            })
            .collect();
        let geometry_bytes_per_frame = m.motions.iter().flat_map(|x| &x.geometry).map(|c| c.length as f64).sum::<f64>() / frames as f64;
        let fps = m.motions.first().map_or(25.0, |x| x.fps.max(1.0));
        Self { config, store: HashMap::new(), in_flight: BTreeMap::new(), retry_at: HashMap::new(), next_id: 1, cached: 0, estimate: Estimate::new(), stats: StreamStats { texture_levels: vec![0; levels], ..StreamStats::default() }, level_bytes_per_frame, geometry_bytes_per_frame, fps }
    }

    pub fn cached_bytes(&self) -> u64 {
        self.cached
    }

    pub fn in_flight(&self) -> usize {
        self.in_flight.len()
    }

    fn texture_key(c: &Character, motion: u16, frame: u32) -> ChunkKey {
        if c.manifest.textures.per_frame {
            ChunkKey { part: Part::Texture, motion, chunk: frame / u32::from(c.manifest.chunk_frames.max(1)) }
        } else {
            ChunkKey { part: Part::Texture, motion: SHARED, chunk: 0 }
        }
    }

    fn geometry_key(c: &Character, motion: u16, frame: u32) -> ChunkKey {
        ChunkKey { part: Part::Geometry, motion, chunk: frame / u32::from(c.manifest.chunk_frames.max(1)) }
    }

    /// Whether frame `frame` of `motion` can be drawn: its geometry and a texture level are in.
    pub fn ready(&self, c: &Character, motion: u16, frame: u32) -> bool {
        self.store.contains_key(&Self::geometry_key(c, motion, frame)) && self.store.contains_key(&Self::texture_key(c, motion, frame))
    }

    /// Seconds of playback in hand: from the next frame on, how many of the frames the engine
    /// will draw as things stand (up to the horizon) have their chunks in, at the character's
    /// rate.
    pub fn buffered_s(&self, c: &Character, engine: &Engine) -> f64 {
        let horizon = (self.config.horizon_s * self.fps) as u32;
        let mut certain: Vec<(u32, bool)> = engine.plan(horizon, 1).into_iter().filter(|n| n.likelihood >= 1.0).map(|n| (n.ticks_ahead, self.ready(c, n.motion, n.frame))).collect();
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

    fn chunk_ref<'a>(c: &'a Character, key: ChunkKey, level: u8) -> Option<&'a ChunkRef> {
        let t = &c.manifest.textures;
        match key.part {
            Part::Geometry => c.manifest.motions.get(usize::from(key.motion))?.geometry.get(key.chunk as usize),
            Part::Texture if key.motion == SHARED => t.shared.get(usize::from(level)),
            Part::Texture => c.manifest.motions.get(usize::from(key.motion))?.textures.get(usize::from(level))?.get(key.chunk as usize),
        }
    }

    /// The level for a texture chunk needed in `ticks` frames: the best whose bitrate fits the
    /// bandwidth (with room for geometry and a margin), the smallest before any estimate or
    /// when it is needed within the margin.
    fn level_for(&self, ticks: u32, certain: bool, levels: usize) -> u8 {
        let smallest = (levels.max(1) - 1) as u8;
        if self.config.policy == Policy::DownloadAll {
            return 0;
        }
        if !self.estimate.known() || (ticks as f32) < self.config.margin_s * self.fps {
            return smallest;
        }
        // Alternatives share the link with the continuation: budget them a smaller rate.
        let share = if certain { 0.7 } else { 0.35 };
        let budget = self.estimate.bytes_per_s * share;
        for l in 0..levels {
            let rate = (self.level_bytes_per_frame[l] + self.geometry_bytes_per_frame) * f64::from(self.fps);
            if rate <= budget {
                return l as u8;
            }
        }
        smallest
    }

    /// The wanted chunks in fetch order.
    fn wants(&self, c: &Character, engine: &Engine) -> Vec<Want> {
        let levels = c.manifest.textures.levels.len();
        if self.config.policy == Policy::DownloadAll {
            return all_chunks(c).into_iter().enumerate().map(|(i, key)| Want { key, level: 0, class: 0, ticks: i as u32 }).collect();
        }
        let horizon = (self.config.horizon_s * self.fps) as u32;
        let margin = (self.config.margin_s * self.fps) as u32;
        let window = u32::from(c.manifest.chunk_frames).max(8);
        let mut best: HashMap<ChunkKey, Want> = HashMap::new();
        for need in engine.plan(horizon, window) {
            let class = match (need.likelihood >= 1.0, need.ticks_ahead <= margin) {
                (true, true) => 0,
                (false, _) if need.ticks_ahead <= horizon / 2 => 1,
                (true, false) => 2,
                (false, _) => 3,
            };
            for key in [Self::geometry_key(c, need.motion, need.frame), Self::texture_key(c, need.motion, need.frame)] {
                let level = if key.part == Part::Texture { self.level_for(need.ticks_ahead, need.likelihood >= 1.0, levels) } else { 0 };
                let w = Want { key, level, class, ticks: need.ticks_ahead };
                best.entry(key).and_modify(|b| {
                    if (w.class, w.ticks) < (b.class, b.ticks) {
                        *b = w;
                    }
                }).or_insert(w);
            }
        }
        let mut v: Vec<Want> = best.into_values().collect();
        v.sort_by_key(|w| (w.class, w.ticks, w.key));
        v
    }

    fn wanted_now(&self, w: &Want, now: f64) -> bool {
        if let Some(s) = self.store.get(&w.key) {
            // Held: fetch again only to upgrade a texture with time to spare.
            if w.key.part == Part::Geometry || s.level <= w.level || w.class == 0 || self.in_flight.len() >= self.config.max_in_flight / 2 {
                return false;
            }
        }
        if self.retry_at.get(&w.key).is_some_and(|&(_, at)| at > now) {
            return false;
        }
        !self.in_flight.values().any(|f| f.req.chunks.iter().any(|(k, _, _)| *k == w.key))
    }

    /// What to start and cancel now.
    pub fn plan(&mut self, c: &Character, engine: &Engine, now: f64) -> Plan {
        self.estimate.tick(now, !self.in_flight.is_empty());
        let mut wants = self.wants(c, engine);
        let mut plan = Plan::default();
        // Cancel fetches whose chunks are no longer wanted at all.
        let wanted: std::collections::HashSet<ChunkKey> = wants.iter().map(|w| w.key).collect();
        let stale: Vec<u64> = self.in_flight.iter().filter(|(_, f)| f.req.chunks.iter().all(|(k, _, _)| !wanted.contains(k))).map(|(id, _)| *id).collect();
        for id in stale {
            self.in_flight.remove(&id);
            self.stats.cancelled += 1;
            plan.cancel.push(id);
        }
        // While the frame due now is not in (the start, a stall), only its own chunks are
        // started, so that they have the whole link instead of sharing it with later ones.
        let due = |w: &Want| w.class == 0 && w.ticks == 0;
        if wants.iter().any(|w| due(w) && !self.store.contains_key(&w.key)) {
            wants.retain(due);
        }
        let mut i = 0;
        while i < wants.len() && self.in_flight.len() < self.config.max_in_flight {
            let w = wants[i];
            i += 1;
            if !self.wanted_now(&w, now) {
                continue;
            }
            let Some(first) = Self::chunk_ref(c, w.key, w.level).copied() else { continue };
            let mut chunks = vec![(w.key, w.level, first)];
            // The continuation in one range: the following chunks of the motion that are
            // wanted too and lie next in the same pack.
            if w.class != 1 && w.class != 3 {
                while let Some(next) = wants.get(i).copied() {
                    let Some((_, _, last)) = chunks.last() else { break };
                    let fits = next.key.part == w.key.part && next.key.motion == w.key.motion && next.key.chunk == chunks.len() as u32 + w.key.chunk && next.level == w.level;
                    let Some(r) = Self::chunk_ref(c, next.key, next.level) else { break };
                    if !fits || r.pack != last.pack || r.offset != last.offset + u64::from(last.length) || r.offset + u64::from(r.length) - first.offset > self.config.max_range_bytes || !self.wanted_now(&next, now) {
                        break;
                    }
                    chunks.push((next.key, next.level, *r));
                    i += 1;
                }
            }
            let (start, end) = (first.offset, chunks.last().map_or(first.offset, |(_, _, r)| r.offset + u64::from(r.length)));
            let id = self.next_id;
            self.next_id += 1;
            let req = FetchRequest { id, pack: first.pack, start, end, chunks };
            self.stats.requests += 1;
            self.in_flight.insert(id, InFlight { req: req.clone(), received: Vec::new(), handed: 0 });
            plan.start.push(req);
        }
        plan
    }

    /// Bytes of fetch `id` arrived, in order. Each chunk of the range is handed over as soon as
    /// its last byte is in: verified and decoded before it is kept (a bad one is fetched
    /// again). Returns the chunks handed over now, with their texture level; bytes of a fetch
    /// that was cancelled or is over are ignored.
    pub fn on_data(&mut self, c: &Character, id: u64, bytes: &[u8], engine: &Engine) -> Vec<(ChunkKey, u8)> {
        let Some(f) = self.in_flight.get_mut(&id) else { return Vec::new() };
        f.received.extend_from_slice(bytes);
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
        whole.into_iter().map(|(key, level, r, data)| {
            self.take_chunk(c, key, level, &r, data, engine);
            (key, level)
        }).collect()
    }

    fn take_chunk(&mut self, c: &Character, key: ChunkKey, level: u8, r: &ChunkRef, bytes: Vec<u8>, engine: &Engine) {
        let ok = match key.part {
            Part::Geometry => c.decode_geometry(usize::from(key.motion), key.chunk as usize, &bytes).is_ok(),
            Part::Texture => c.texture_images(r, usize::from(level), &bytes).is_ok(),
        };
        if !ok {
            self.stats.refetches += 1;
            self.retry_at.remove(&key);
            return;
        }
        self.retry_at.remove(&key);
        self.estimate.arrived(bytes.len() as u64);
        match key.part {
            Part::Geometry => self.stats.geometry_bytes += bytes.len() as u64,
            Part::Texture => {
                self.stats.texture_bytes += bytes.len() as u64;
                if let Some(h) = self.stats.texture_levels.get_mut(usize::from(level)) {
                    *h += 1;
                }
            }
        }
        self.cached += bytes.len() as u64;
        if let Some(old) = self.store.insert(key, Stored { level, data: bytes }) {
            self.cached -= old.data.len() as u64;
        }
        if self.cached > self.config.memory_budget && self.config.policy == Policy::Stream {
            self.evict(c, engine);
        }
        self.stats.peak_cache_bytes = self.stats.peak_cache_bytes.max(self.cached);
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
        let rank: HashMap<ChunkKey, (u8, u32)> = wants.iter().map(|w| (w.key, (w.class, w.ticks))).collect();
        let here = engine.current_motion();
        let graph = engine.graph();
        let distance = |m: u16| if m == SHARED { 0 } else { graph.path(here, m).map_or(u32::MAX, |p| p.len() as u32) };
        let mut victims: Vec<(u8, u32, u32, ChunkKey)> = self
            .store
            .keys()
            .filter_map(|k| match rank.get(k) {
                Some(&(0, _)) => None,
                Some(&(class, ticks)) => Some((1, u32::from(class), ticks, *k)),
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
