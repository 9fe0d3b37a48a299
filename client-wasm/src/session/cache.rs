//! Decoded geometry of recent chunks, least recently used out first, within a byte budget.
//!
//! A byte budget over a few dozen entries: a queue scanned in order is all it needs (an LRU crate
//! counts entries, and would need the same loop over its eviction to count bytes).

use super::Session;
use crate::stream::DecodedGeometry;
use std::collections::VecDeque;

/// Decoded geometry of recent chunks, least recently used out first.
#[derive(Debug)]
pub(super) struct GeometryCache {
    chunks: VecDeque<((u16, u32), DecodedGeometry)>,
    bytes: usize,
    budget: usize,
}

impl GeometryCache {
    pub(super) fn new(budget: usize) -> GeometryCache {
        GeometryCache { chunks: VecDeque::new(), bytes: 0, budget }
    }

    pub(super) fn insert(&mut self, key: (u16, u32), g: DecodedGeometry) {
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

impl Session {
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
}
