//! The scheduler: which chunks to fetch next, at which texture level, what to cancel, what to
//! evict. No IO: the player hands it the engine and the time, starts the fetches it asks for
//! through its `Fetch`, and hands back what arrived.
//!
//! Order (ARCHITECTURE.md, the scheduler): the continuation of the current motion up to a safety
//! margin; then the first chunks after each reachable transition, likelier and sooner first;
//! then the rest of the continuation up to the horizon; then deeper alternatives ([`Priority`]).
//!
//! Texture levels are chosen as adaptive video players choose bitrates (throughput- and
//! buffer-based, as dash.js and BOLA do), quality first: a missing chunk gets the best level
//! whose bitrate the measured throughput sustains *and* whose bytes, behind everything already
//! in flight, arrive before the chunk is drawn (so a short buffer degrades the level instead of
//! stalling); where that level would make a sooner transfer late but still arrives in time
//! after it, a chunk of the continuation waits for it, and no later chunk of its phase starts
//! first; a chunk already held is upgraded when the link has slack and the better level
//! arrives while the chunk is still to be drawn (those within the margin before any farther
//! chunk is fetched) (a loop's chunks are drawn again and again, so
//! they are upgraded too). The first frame comes first: before any estimate, the smallest level.
//!
//! Its parts: [`plan`] decides what to fetch (the wants, the level choice, the phases of a
//! plan), [`levels`] the texture level a chunk gets, [`estimate`] measures the link from the
//! player's own transfers, [`arrivals`] verifies and stores what comes and evicts, and this
//! module holds the types and the store's queries.

mod arrivals;
mod estimate;
mod levels;
mod plan;
mod shared;

use std::collections::{BTreeMap, HashMap};

use surfcast_protocol::manifest::{ChunkRef, TextureCodec};

use super::character::Character;
use super::chunk::DecodedGeometry;
use crate::engine::Engine;
pub use estimate::Estimate;
#[cfg(test)]
use estimate::RTT_SAMPLES;
use plan::InFlight;
pub use plan::Priority;
use shared::Others;
pub use shared::{LINK_MAX_IN_FLIGHT, MAX_UPGRADES, SharedLink};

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
    /// The link's estimate as of the last plan.
    pub estimate: Estimate,
    pub stats: StreamStats,
    /// The link it fetches over (its own, or one it joined), its place there, and its weight:
    /// the share of the view its character takes (0: hidden).
    link: SharedLink,
    member: u32,
    weight: f32,
    /// The other sessions of the link as of the last plan, and the first turn this one could
    /// not take in it.
    others: Others,
    pending: Option<shared::Turn>,
    /// Average bytes per frame of each texture level, and of geometry.
    level_bytes_per_frame: Vec<f64>,
    geometry_bytes_per_frame: f64,
    fps: f32,
}

impl Drop for Stream {
    fn drop(&mut self) {
        self.link.leave(self.member);
    }
}

/// A chunk handed over by [`Stream::on_data`]: verified, and for geometry decoded (so the
/// player need not decode it again).
#[derive(Debug)]
pub struct Arrival {
    pub key: ChunkKey,
    pub level: u8,
    pub geometry: Option<DecodedGeometry>,
}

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
        let link = SharedLink::new();
        let member = link.enter(1.0);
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
            link,
            member,
            weight: 1.0,
            others: Others::none(),
            pending: None,
        }
    }

    /// Fetches over `link` from now on, with the other sessions there: one estimate, one
    /// order of turns, one budget of bytes held ([`shared`]).
    pub fn join(&mut self, link: &SharedLink) {
        if self.link.same(link) {
            return;
        }
        self.link.leave(self.member);
        self.member = link.enter(self.weight);
        self.link = link.clone();
        self.estimate = link.estimate();
    }

    pub fn link(&self) -> &SharedLink {
        &self.link
    }

    /// The share of the view the character takes, 0 to 1 (0: out of view, so that it keeps its
    /// current chunk and fetches nothing more).
    /// The link as seen before the first transfer ([`Estimate::seed`]).
    pub fn seed_link(&mut self, bytes: u64, busy_s: f64, first_byte_s: f64) {
        self.link.seed(bytes, busy_s, first_byte_s);
        self.estimate = self.link.estimate();
    }

    pub fn set_weight(&mut self, weight: f32) {
        self.weight = if weight.is_finite() { weight.clamp(0.0, 1.0) } else { 0.0 };
        let w = self.weight;
        self.link.with_member(self.member, |m| {
            m.weight = w;
            // Hidden, it waits for nothing the others should yield to.
            if w <= 0.0 {
                (m.due_waiting, m.pending) = (false, None);
            }
        });
    }

    pub fn weight(&self) -> f32 {
        self.weight
    }

    /// Whether its character is out of view (weight 0).
    pub fn hidden(&self) -> bool {
        self.weight <= 0.0
    }

    /// The bytes of chunks it may hold: its share of the budget among the link's sessions.
    pub(super) fn allowance(&self) -> u64 {
        let share = self.others.memory_share(self.weight);
        if share >= 1.0 { self.config.memory_budget } else { (self.config.memory_budget as f64 * share) as u64 }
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
}

/// Every chunk of the character, geometry then textures, motion by motion.
pub(super) fn all_chunks(c: &Character) -> Vec<ChunkKey> {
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
mod shared_tests;
#[cfg(test)]
mod tests;
