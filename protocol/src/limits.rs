//! Explicit limits every decoder takes, so that a hostile file cannot make a decoder allocate or
//! loop without bound. The defaults are generous for real characters; players may tighten them.

/// Upper bounds checked by the decoders before they allocate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Largest manifest file, in bytes.
    pub max_manifest_bytes: u64,
    /// Most motions in a manifest.
    pub max_motions: u64,
    /// Most frames in one motion.
    pub max_frames_per_motion: u64,
    /// Most frames in one chunk.
    pub max_chunk_frames: u64,
    /// Most distinct 3D positions in a topology.
    pub max_positions: u64,
    /// Most render vertices (position + UV) in a topology.
    pub max_vertices: u64,
    /// Most triangles in a topology.
    pub max_triangles: u64,
    /// Largest quantisation grid along one axis.
    pub max_grid: u64,
    /// Largest texture side in pixels.
    pub max_texture_side: u64,
    /// Largest chunk, in bytes.
    pub max_chunk_bytes: u64,
    /// Most values (frames x positions x 3 coordinates) one geometry chunk may decode to.
    pub max_decoded_values: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_manifest_bytes: 16 << 20,
            max_motions: 4096,
            max_frames_per_motion: 1 << 20,
            max_chunk_frames: 1024,
            max_positions: 1 << 22,
            max_vertices: 1 << 22,
            max_triangles: 1 << 23,
            max_grid: 1 << 24,
            max_texture_side: 8192,
            max_chunk_bytes: 256 << 20,
            max_decoded_values: 1 << 25,
        }
    }
}
