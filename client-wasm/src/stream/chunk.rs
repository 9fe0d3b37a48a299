//! The checked path for one chunk: its bytes must have the length and CRC-32 the manifest gives
//! before a decoder sees them. A chunk that fails is refetched by the caller, never used.

use surfcast_protocol::DecodeError;
use surfcast_protocol::bytes::crc32;
use surfcast_protocol::manifest::ChunkRef;
use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ChunkError {
    #[error("chunk at byte {offset} of pack {pack}: {got} bytes, the manifest says {expected}")]
    Length { pack: u16, offset: u64, expected: u32, got: usize },
    #[error("chunk at byte {offset} of pack {pack}: CRC-32 {got:#010x}, the manifest says {expected:#010x}")]
    Checksum { pack: u16, offset: u64, expected: u32, got: u32 },
    #[error("chunk at byte {offset} of pack {pack}: {source}")]
    Decode { pack: u16, offset: u64, source: DecodeError },
    #[error("chunk at byte {offset} of pack {pack}: {what}")]
    Mismatch { pack: u16, offset: u64, what: String },
}

/// Checks a fetched chunk against its manifest entry.
pub fn verify(r: &ChunkRef, bytes: &[u8]) -> Result<(), ChunkError> {
    if bytes.len() != r.length as usize {
        return Err(ChunkError::Length { pack: r.pack, offset: r.offset, expected: r.length, got: bytes.len() });
    }
    let got = crc32(bytes);
    if got != r.crc32 {
        return Err(ChunkError::Checksum { pack: r.pack, offset: r.offset, expected: r.crc32, got });
    }
    Ok(())
}

/// Dequantised frames of one geometry chunk: `positions[frame][position * 3 + axis]`, metres.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedGeometry {
    pub first_frame: u32,
    pub positions: Vec<Vec<f32>>,
}

impl DecodedGeometry {
    /// The positions of motion frame `frame` (one of this chunk's), as points.
    pub fn points(&self, frame: u32) -> Option<Vec<[f32; 3]>> {
        let p = self.positions.get(frame.checked_sub(self.first_frame)? as usize)?;
        Some(p.chunks_exact(3).map(|v| [v[0], v[1], v[2]]).collect())
    }

    /// Bytes this chunk holds in memory, for the cache's budget.
    pub fn memory_bytes(&self) -> usize {
        self.positions.iter().map(|p| p.len() * 4).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_chunks_points_are_found_by_motion_frame() {
        let g = DecodedGeometry { first_frame: 16, positions: vec![vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0], vec![7.0, 8.0, 9.0]] };
        assert_eq!(g.points(16), Some(vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]));
        assert_eq!(g.points(17), Some(vec![[7.0, 8.0, 9.0]]));
        assert_eq!(g.points(15), None, "before the chunk");
        assert_eq!(g.points(18), None, "after the chunk");
    }
}
