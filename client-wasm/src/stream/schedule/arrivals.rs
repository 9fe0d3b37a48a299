//! What arrives: each chunk of a range verified (and geometry decoded) as soon as it is whole,
//! then stored; fetches that end or fail; and eviction within the memory budget.

use super::*;

impl Stream {
    /// Bytes of fetch `id` arrived, in order. Each chunk of the range is handed over as soon as
    /// its last byte is in: verified and decoded before it is kept (a bad one is fetched
    /// again). Returns the chunks handed over now, with their texture level; bytes of a fetch
    /// that was cancelled or is over are ignored.
    /// `measured`: the bytes came over the link just now (else they were fetched before the
    /// fetch was planned, a page's boot: the estimate does not count them).
    pub fn on_data(&mut self, c: &Character, id: u64, bytes: &[u8], engine: &Engine, measured: bool) -> Vec<Arrival> {
        let Some(f) = self.in_flight.get_mut(&id) else { return Vec::new() };
        f.received.extend_from_slice(bytes);
        if measured {
            self.link.arrived(bytes.len() as u64);
        }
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
        if self.cached > self.allowance() && self.config.policy == Policy::Stream {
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
            Ok(first_byte_s) => self.link.record_rtt(first_byte_s),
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
        let allowance = self.allowance();
        for (_, _, _, key) in victims {
            if self.cached <= allowance {
                break;
            }
            if let Some(s) = self.store.remove(&key) {
                self.cached -= s.data.len() as u64;
                self.stats.evicted += 1;
            }
        }
    }
}
