//! Geometry chunks: the quantised positions of a run of frames of one motion, predicted in space
//! and time and range coded. A chunk decodes on its own, from the topology alone: its first frame
//! is predicted from the topology's rest pose (version 3), or over the mesh from itself
//! (parallelogram; versions 1 and 2); later ones from the frames before.
//!
//! Each version ([`v1`], [`v2`]) has one prediction loop that its encoder and decoder share; only
//! the residual step differs, so they cannot drift apart. Version 3 is version 2's loop started
//! after a given frame 0, the rest pose. This module holds what the versions share: the
//! traversal (and the rest pose decoded with it), the header, the checks before decoding and the
//! quantiser.

mod residual;
pub mod v1;
mod v2;

use crate::bytes::{Reader, check_limit, put_u16, put_u32};
use crate::error::{DecodeError, EncodeError};
use crate::limits::Limits;
use crate::topology::Topology;

pub const GEOMETRY_MAGIC: [u8; 4] = *b"SCGC";
/// The version [`encode`] writes with a rest pose ([`encode_rest_pose`]); without, it writes 2.
pub const GEOMETRY_VERSION: u16 = 3;
/// Every version [`decode`] reads.
pub const GEOMETRY_VERSIONS: [u16; 3] = [1, 2, 3];
/// Decoded coordinates are in sub-steps: `2^SUBSTEP_BITS` to a grid step.
pub const SUBSTEP_BITS: u32 = 4;
const ONE: i64 = 1 << SUBSTEP_BITS;
const HEADER_BYTES: usize = 16;
const NONE: u32 = u32::MAX;

/// The coding order of positions and, for each, what it is predicted from. Built from the
/// topology alone, once per character, identically by encoder and decoder.
#[derive(Debug, Clone)]
pub struct Traversal {
    /// Position indices in coding order.
    order: Vec<u32>,
    /// For order slot i, `refs[ref_start[i]..ref_start[i + 1]]` are the positions coded before it
    /// that it is predicted from (its earlier mesh neighbours, or the previous position for the
    /// first position of a disconnected part). The first entry is the context parent.
    ref_start: Vec<u32>,
    refs: Vec<u32>,
    /// For order slot i, (a, b, c) with the parallelogram prediction a + b - c, or NONE.
    parallelogram: Vec<[u32; 3]>,
    /// Slots where each connected part of the mesh starts in the order, and the order's end.
    parts: Vec<u32>,
    /// The rest pose in sub-steps (positions x 3), what version 3 chunks predict their first
    /// frame from.
    rest_pose: Option<Vec<i32>>,
}

impl Traversal {
    /// Breadth-first order over the position graph, from position 0, lowest index first.
    pub fn new(topology: &Topology) -> Self {
        let n = topology.positions as usize;
        let tris: Vec<[u32; 3]> = topology.position_triangles().filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2]).collect();
        let mut adjacency: Vec<Vec<u32>> = vec![Vec::new(); n];
        let mut tris_of: Vec<Vec<u32>> = vec![Vec::new(); n];
        // The triangles on each edge, in index order: what `find_parallelogram` looks across.
        let mut edge_tris: std::collections::HashMap<(u32, u32), Vec<u32>> = std::collections::HashMap::with_capacity(tris.len() * 3 / 2);
        for (ti, t) in tris.iter().enumerate() {
            for k in 0..3 {
                adjacency[t[k] as usize].push(t[(k + 1) % 3]);
                adjacency[t[k] as usize].push(t[(k + 2) % 3]);
                tris_of[t[k] as usize].push(ti as u32);
                edge_tris.entry(edge(t[k], t[(k + 1) % 3])).or_default().push(ti as u32);
            }
        }
        for a in &mut adjacency {
            a.sort_unstable();
            a.dedup();
        }
        let mut slot = vec![NONE; n];
        let mut order = Vec::with_capacity(n);
        let mut queued = vec![false; n];
        let mut queue = std::collections::VecDeque::new();
        let mut ref_start = vec![0u32];
        let mut refs = Vec::new();
        let mut parallelogram = Vec::with_capacity(n);
        let mut parts = Vec::new();
        for root in 0..n {
            if queued[root] {
                continue;
            }
            queued[root] = true;
            queue.push_back(root as u32);
            parts.push(order.len() as u32);
            while let Some(v) = queue.pop_front() {
                let vi = v as usize;
                let before = refs.len();
                for &u in &adjacency[vi] {
                    if slot[u as usize] != NONE {
                        refs.push(u);
                    }
                }
                // The first reference is the earliest-coded neighbour: the context parent.
                refs[before..].sort_by_key(|&u| slot[u as usize]);
                if refs.len() == before
                    && let Some(&prev) = order.last()
                {
                    refs.push(prev);
                }
                ref_start.push(refs.len() as u32);
                parallelogram.push(find_parallelogram(v, &tris, &tris_of, &edge_tris, &slot));
                slot[vi] = order.len() as u32;
                order.push(v);
                for &u in &adjacency[vi] {
                    if !queued[u as usize] {
                        queued[u as usize] = true;
                        queue.push_back(u);
                    }
                }
            }
        }
        parts.push(order.len() as u32);
        Self { order, ref_start, refs, parallelogram, parts, rest_pose: None }
    }

    /// The traversal of `topology` with its rest pose, if it has one, decoded on the grid of
    /// `grid_max`: what a player decodes every chunk with.
    pub fn with_rest_pose(topology: &Topology, grid_max: [u32; 3], limits: &Limits) -> Result<Self, DecodeError> {
        let mut trav = Self::new(topology);
        if let Some(chunk) = &topology.rest_pose {
            // The topology's own check (its fields are public: one built in code is not decoded).
            crate::topology::check_rest_pose(chunk, topology.positions).map_err(|what| DecodeError::Invalid { what, offset: 4 })?;
            trav.rest_pose = Some(decode(chunk, &trav, grid_max, limits)?.data);
        }
        Ok(trav)
    }

    pub fn positions(&self) -> usize {
        self.order.len()
    }

    /// The rest pose, in sub-steps, if the traversal has one.
    pub fn rest_pose(&self) -> Option<&[i32]> {
        self.rest_pose.as_deref()
    }

    /// Regions: runs of at most `size` slots of the order, none across two connected parts.
    fn regions(&self, size: usize) -> Vec<std::ops::Range<usize>> {
        let mut out = Vec::new();
        for w in self.parts.windows(2) {
            let (start, end) = (w[0] as usize, w[1] as usize);
            let count = (end - start).div_ceil(size);
            for k in 0..count {
                out.push(start + (end - start) * k / count..start + (end - start) * (k + 1) / count);
            }
        }
        out
    }
}

/// An undirected edge's key.
fn edge(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// A triangle (v, a, b) with a and b coded, and a coded c across the edge (a, b): the first such
/// in triangle order. The triangles across an edge come from the edge's own list (the same
/// triangles, in the same order, as those of `a` that hold `b`), so that a vertex shared by many
/// triangles (a fan) costs no more than its own triangles.
fn find_parallelogram(
    v: u32,
    tris: &[[u32; 3]],
    tris_of: &[Vec<u32>],
    edge_tris: &std::collections::HashMap<(u32, u32), Vec<u32>>,
    slot: &[u32],
) -> [u32; 3] {
    let coded = |x: u32| slot[x as usize] != NONE;
    for &ti in &tris_of[v as usize] {
        let t = tris[ti as usize];
        let k = t.iter().position(|&x| x == v).unwrap_or(0);
        let (a, b) = (t[(k + 1) % 3], t[(k + 2) % 3]);
        if !(coded(a) && coded(b)) {
            continue;
        }
        for &tj in edge_tris.get(&edge(a, b)).map_or(&[][..], Vec::as_slice) {
            let s = tris[tj as usize];
            if tj == ti {
                continue;
            }
            if let Some(&c) = s.iter().find(|&&x| x != a && x != b)
                && c != v
                && coded(c)
            {
                return [a, b, c];
            }
        }
    }
    [NONE; 3]
}

/// Quantised frames: `data[(frame * positions + p) * 3 + axis]`, in grid steps where a version 1
/// encoder takes them, in sub-steps (`2^SUBSTEP_BITS` to a step) where [`decode`] and
/// [`encode`] give them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frames {
    pub frames: usize,
    pub positions: usize,
    pub data: Vec<i32>,
}

impl Frames {
    pub fn frame(&self, f: usize) -> &[i32] {
        &self.data[f * self.positions * 3..(f + 1) * self.positions * 3]
    }
}

#[inline]
fn mean(sum: i64, n: i64) -> i64 {
    // Rounded to nearest, ties up; identical on every platform.
    (2 * sum + n).div_euclid(2 * n)
}

/// Checks what every encoder needs of its input: the frame count, the positions, the grid.
fn check_input(frames: usize, positions: usize, values: usize, trav: &Traversal, grid_max: [u32; 3]) -> Result<(), EncodeError> {
    if positions != trav.positions() {
        return Err(EncodeError::Invalid(format!("{positions} positions, traversal has {}", trav.positions())));
    }
    if frames == 0 || frames > usize::from(u16::MAX) {
        return Err(EncodeError::TooLarge { what: "frames in a chunk", value: frames as u64, limit: u64::from(u16::MAX) });
    }
    if values != frames * positions * 3 {
        return Err(EncodeError::Invalid("frame data length".into()));
    }
    if let Some(&g) = grid_max.iter().find(|&&g| g >= 1 << 24) {
        return Err(EncodeError::TooLarge { what: "quantisation grid", value: g.into(), limit: 1 << 24 });
    }
    Ok(())
}

fn check_grid(data: &[i32], grid_max: [u32; 3]) -> Result<(), EncodeError> {
    for (i, &c) in data.iter().enumerate() {
        if c < 0 || c as u32 > grid_max[i % 3] {
            return Err(EncodeError::Invalid(format!("coordinate {c} outside the grid 0..={}", grid_max[i % 3])));
        }
    }
    Ok(())
}

/// A chunk's payload as its version's decoder takes it: the bytes, their offset in the chunk (for
/// errors), the frame count and the grid.
struct Payload<'a> {
    bytes: &'a [u8],
    base: usize,
    frames: usize,
    grid_max: [u32; 3],
}

/// A chunk: the header of `version`, then the payload.
fn chunk(version: u16, frames: usize, positions: usize, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_BYTES + payload.len());
    out.extend_from_slice(&GEOMETRY_MAGIC);
    put_u16(&mut out, version);
    put_u16(&mut out, frames as u16);
    put_u32(&mut out, positions as u32);
    put_u32(&mut out, payload.len() as u32);
    out.extend_from_slice(payload);
    out
}

/// Encodes captured positions (`positions[frame * P + p]`, metres) as a version 2 chunk, each
/// represented within `bound` metres of it. A coordinate decodes to its prediction plus a whole
/// number of grid steps; of those within the bound the encoder takes the cheapest, or else the
/// nearest (each coordinate within half a step, so within the quantiser's own bound: `bound`
/// should be at least that). Returns the chunk and the frames it decodes to.
pub fn encode(
    positions: &[[f32; 3]],
    frames: usize,
    trav: &Traversal,
    quantizer: &Quantizer,
    bound: f64,
) -> Result<(Vec<u8>, Frames), EncodeError> {
    let n = trav.positions();
    check_input(frames, positions.len() / frames.max(1), positions.len() * 3, trav, quantizer.grid_max)?;
    if !(bound.is_finite() && bound >= 0.0) {
        return Err(EncodeError::Invalid(format!("error bound {bound} m")));
    }
    if let Some(p) = positions.iter().find(|p| p.iter().any(|c| !c.is_finite())) {
        return Err(EncodeError::Invalid(format!("position {p:?} is not finite")));
    }
    // Version 3 codes the frames after a given frame 0, the rest pose: the loop runs over both.
    let rest = trav.rest_pose.as_deref();
    let given = usize::from(rest.is_some());
    let mut data = vec![0i32; (frames + given) * n * 3];
    let mut all = Vec::new();
    if let Some(rest) = rest {
        data[..n * 3].copy_from_slice(rest);
        let mut metres = Vec::new();
        quantizer.dequantize(rest, &mut metres);
        all.extend(metres.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
        all.extend_from_slice(positions);
    }
    let source = v2::Source { positions: if given == 1 { &all } else { positions }, quantizer, bound };
    let payload = v2::encode_payload(frames + given, given, &mut data, trav, quantizer.grid_max, source)
        .map_err(|e| EncodeError::Invalid(e.to_string()))?;
    data.drain(..given * n * 3);
    // What the decoder accepts: the grid and a step beyond it on either side.
    for (i, &c) in data.iter().enumerate() {
        let max = (i64::from(quantizer.grid_max[i % 3]) + 1) * ONE;
        if !(-ONE..=max).contains(&i64::from(c)) {
            return Err(EncodeError::Invalid(format!("position {:?} is outside the quantiser's bounds", positions[i / 3])));
        }
    }
    Ok((chunk(if given == 1 { 3 } else { 2 }, frames, n, &payload), Frames { frames, positions: n, data }))
}

/// Encodes `pose` (one frame of captured positions, metres) as the rest pose: a one-frame
/// version 2 chunk within `bound`, for [`Topology::rest_pose`]. From then on `trav` holds what
/// it decodes to, and [`encode`] writes version 3 chunks predicted from it.
pub fn encode_rest_pose(pose: &[[f32; 3]], trav: &mut Traversal, quantizer: &Quantizer, bound: f64) -> Result<Vec<u8>, EncodeError> {
    trav.rest_pose = None;
    let (chunk, frames) = encode(pose, 1, trav, quantizer, bound)?;
    trav.rest_pose = Some(frames.data);
    Ok(chunk)
}

/// The header of a geometry chunk, readable without decoding the payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkHeader {
    pub version: u16,
    pub frames: u16,
    pub positions: u32,
    pub payload_bytes: u32,
}

pub fn read_header(data: &[u8]) -> Result<ChunkHeader, DecodeError> {
    let mut r = Reader::new(data);
    let version = r.header(GEOMETRY_MAGIC, "geometry chunk header")?;
    if !GEOMETRY_VERSIONS.contains(&version) {
        return Err(DecodeError::UnsupportedVersion { what: "geometry chunk", found: version, supported: "1, 2, 3" });
    }
    let frames = r.u16("geometry chunk header")?;
    let positions = r.u32("geometry chunk header")?;
    let payload_bytes = r.u32("geometry chunk header")?;
    Ok(ChunkHeader { version, frames, positions, payload_bytes })
}

/// Decodes a geometry chunk into quantised frames.
pub fn decode(data: &[u8], trav: &Traversal, grid_max: [u32; 3], limits: &Limits) -> Result<Frames, DecodeError> {
    check_limit("geometry chunk bytes", data.len() as u64, limits.max_chunk_bytes)?;
    let h = read_header(data)?;
    if h.frames == 0 {
        return Err(DecodeError::Invalid { what: "geometry chunk frame count", offset: 6 });
    }
    check_limit("frames in a geometry chunk", h.frames.into(), limits.max_chunk_frames)?;
    if h.positions as usize != trav.positions() {
        return Err(DecodeError::Invalid { what: "geometry chunk position count", offset: 8 });
    }
    for g in grid_max {
        check_limit("quantisation grid", g.into(), limits.max_grid)?;
    }
    let payload_len = h.payload_bytes as usize;
    let available = data.len() - HEADER_BYTES;
    if payload_len > available {
        return Err(DecodeError::Truncated { offset: data.len(), needed: payload_len - available, what: "geometry payload" });
    }
    if payload_len < available {
        return Err(DecodeError::TrailingBytes {
            offset: HEADER_BYTES + payload_len,
            count: available - payload_len,
            what: "geometry chunk",
        });
    }
    let payload = &data[HEADER_BYTES..];
    // A coordinate costs at least one coded bit, which the adaptive model can make no cheaper
    // than about 0.022 bits: a payload this small cannot hold them (checked before allocating).
    // In u64 and checked: on a 32-bit target the product of two limits can wrap in usize.
    let values = u64::from(h.frames)
        .checked_mul(trav.positions() as u64)
        .and_then(|v| v.checked_mul(3))
        .ok_or(DecodeError::Invalid { what: "geometry chunk size", offset: 6 })?;
    check_limit("decoded geometry values", values, limits.max_decoded_values)?;
    if (payload.len() as u64) * 512 < values {
        return Err(DecodeError::Invalid { what: "geometry payload shorter than its frames", offset: HEADER_BYTES });
    }
    let values = usize::try_from(values).map_err(|_| DecodeError::Invalid { what: "geometry chunk size", offset: 6 })?;
    let frames = usize::from(h.frames);
    let frames_data = match h.version {
        1 => {
            let mut data = vec![0i32; values];
            v1::decode_payload(&Payload { bytes: payload, base: HEADER_BYTES, frames, grid_max }, trav, &mut data)?;
            for c in &mut data {
                *c <<= SUBSTEP_BITS;
            }
            data
        }
        version => {
            // Version 3 is version 2's loop after the rest pose, which the chunk does not hold.
            let given: &[i32] = if version == 3 {
                trav.rest_pose.as_deref().ok_or(DecodeError::Invalid {
                    what: "geometry chunk of version 3 (predicted from a rest pose the topology does not have)",
                    offset: 4,
                })?
            } else {
                &[]
            };
            let first = usize::from(version == 3);
            let mut data = Vec::with_capacity(given.len() + values);
            data.extend_from_slice(given);
            data.resize(given.len() + values, 0);
            v2::decode_payload(&Payload { bytes: payload, base: HEADER_BYTES, frames: frames + first, grid_max }, first, trav, &mut data)?;
            data.drain(..given.len());
            data
        }
    };
    Ok(Frames { frames: usize::from(h.frames), positions: trav.positions(), data: frames_data })
}

/// Uniform quantisation of positions in metres onto a grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quantizer {
    pub origin: [f32; 3],
    pub step: f32,
    pub grid_max: [u32; 3],
}

impl Quantizer {
    /// A grid over `[min, max]` whose worst-case rounding error (half a step along each axis,
    /// so `step * sqrt(3) / 2` in space) is at most `max_error` metres.
    pub fn for_bounds(min: [f32; 3], max: [f32; 3], max_error: f32) -> Result<Self, EncodeError> {
        if !(max_error > 0.0 && max_error.is_finite()) {
            return Err(EncodeError::Invalid(format!("error bound {max_error} must be positive")));
        }
        let step = 2.0 * max_error / 3f32.sqrt();
        let mut grid_max = [0u32; 3];
        for a in 0..3 {
            let extent = f64::from(max[a]) - f64::from(min[a]);
            if !(extent >= 0.0 && extent.is_finite()) {
                return Err(EncodeError::Invalid(format!("bounds {min:?}..{max:?}")));
            }
            let cells = (extent / f64::from(step)).ceil() as u64;
            if cells >= 1 << 24 {
                return Err(EncodeError::TooLarge { what: "quantisation grid", value: cells, limit: 1 << 24 });
            }
            grid_max[a] = cells as u32;
        }
        Ok(Self { origin: min, step, grid_max })
    }

    pub fn quantize(&self, p: [f32; 3]) -> [i32; 3] {
        let mut q = [0i32; 3];
        for a in 0..3 {
            let c = ((f64::from(p[a]) - f64::from(self.origin[a])) / f64::from(self.step)).round();
            q[a] = c.clamp(0.0, f64::from(self.grid_max[a])) as i32;
        }
        q
    }

    /// A sub-step: what a decoded coordinate counts (`step / 2^SUBSTEP_BITS`, exact in f32).
    pub fn substep(&self) -> f32 {
        self.step / ONE as f32
    }

    /// Decoded coordinates (sub-steps, as [`decode`] gives them) to metres.
    pub fn dequantize(&self, q: &[i32], out: &mut Vec<f32>) {
        let sub = self.substep();
        out.clear();
        out.reserve(q.len());
        for (i, &c) in q.iter().enumerate() {
            out.push(self.origin[i % 3] + c as f32 * sub);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A w x h grid of positions as a triangle mesh.
    pub(crate) fn grid(w: u32, h: u32) -> Topology {
        let mut triangles = Vec::new();
        for y in 0..h - 1 {
            for x in 0..w - 1 {
                let i = y * w + x;
                triangles.push([i, i + 1, i + w + 1]);
                triangles.push([i, i + w + 1, i + w]);
            }
        }
        let n = w * h;
        // Renumber in order of first use, as bake does.
        let mut remap = vec![u32::MAX; n as usize];
        let mut next = 0;
        for t in &mut triangles {
            for i in t.iter_mut() {
                if remap[*i as usize] == u32::MAX {
                    remap[*i as usize] = next;
                    next += 1;
                }
                *i = remap[*i as usize];
            }
        }
        Topology { positions: n, position_of: (0..n).collect(), uvs: vec![[0, 0]; n as usize], triangles, rest_pose: None }
    }

    fn wave(topo: &Topology, frames: usize) -> Frames {
        let n = topo.positions as usize;
        let mut data = Vec::new();
        for f in 0..frames {
            for p in 0..n {
                let x = (p % 17) as f64;
                let y = (p / 17) as f64;
                let z = 200.0 + 40.0 * ((x * 0.3 + f as f64 * 0.2).sin() + (y * 0.2).cos());
                data.extend_from_slice(&[(x * 30.0) as i32 + 5, (y * 30.0) as i32 + 5, z as i32]);
            }
        }
        Frames { frames, positions: n, data }
    }

    /// The wave's positions in metres, on a 1 mm grid from the origin, and that grid.
    fn wave_positions(topo: &Topology, frames: usize) -> (Vec<[f32; 3]>, Quantizer) {
        let f = wave(topo, frames);
        let positions: Vec<[f32; 3]> = f.data.chunks(3).map(|c| [0, 1, 2].map(|a| c[a] as f32 * 0.001)).collect();
        let q = Quantizer::for_bounds([0.0; 3], [0.6, 0.6, 0.4], 0.0005).unwrap();
        (positions, q)
    }

    fn worst_error(positions: &[[f32; 3]], frames: &Frames, q: &Quantizer) -> f64 {
        let mut out = Vec::new();
        q.dequantize(&frames.data, &mut out);
        positions
            .iter()
            .zip(out.chunks(3))
            .map(|(p, d)| (0..3).map(|a| (f64::from(p[a]) - f64::from(d[a])).powi(2)).sum::<f64>().sqrt())
            .fold(0.0, f64::max)
    }

    #[test]
    fn decodes_to_what_the_encoder_chose_within_the_bound() {
        let topo = grid(17, 13);
        let trav = Traversal::new(&topo);
        let (positions, q) = wave_positions(&topo, 9);
        let (bytes, chosen) = encode(&positions, 9, &trav, &q, 0.0005).unwrap();
        assert_eq!(&bytes[4..6], &[2, 0]);
        let back = decode(&bytes, &trav, q.grid_max, &Limits::default()).unwrap();
        assert_eq!(back, chosen);
        let worst = worst_error(&positions, &back, &q);
        assert!(worst <= 0.0005 * (1.0 + 1e-6), "worst error {worst} m");
        // Smooth motion must cost far less than the 3 x 10 bits of raw coordinates.
        let bpvf = bytes.len() as f64 * 8.0 / (9.0 * topo.positions as f64);
        assert!(bpvf < 8.0, "{bpvf} bits per vertex per frame");
    }

    #[test]
    fn a_bound_below_the_grid_keeps_each_coordinate_within_half_a_step() {
        let topo = grid(17, 13);
        let trav = Traversal::new(&topo);
        let (positions, q) = wave_positions(&topo, 4);
        let (bytes, chosen) = encode(&positions, 4, &trav, &q, 0.0).unwrap();
        let mut out = Vec::new();
        q.dequantize(&chosen.data, &mut out);
        let worst = positions.iter().flatten().zip(&out).map(|(p, d)| (p - d).abs()).fold(0f32, f32::max);
        assert!(worst <= q.step * 0.5 * 1.0001, "{worst} m off, half a step is {} m", q.step * 0.5);
        assert_eq!(decode(&bytes, &trav, q.grid_max, &Limits::default()).unwrap(), chosen);
    }

    /// A tube of `rings` x `segs` positions (no caps) turning about the x axis, `degrees` a frame.
    fn turning_tube(rings: u32, segs: u32, frames: usize, degrees: f32) -> (Topology, Vec<[f32; 3]>) {
        let mut triangles = Vec::new();
        for r in 0..rings - 1 {
            for i in 0..segs {
                let (a, b) = (r * segs + i, r * segs + (i + 1) % segs);
                triangles.push([a, b, b + segs]);
                triangles.push([a, b + segs, a + segs]);
            }
        }
        let n = rings * segs;
        let topo = Topology { positions: n, position_of: (0..n).collect(), uvs: vec![[0, 0]; n as usize], triangles, rest_pose: None };
        let mut positions = Vec::new();
        for f in 0..frames {
            let turn = (f as f32 * degrees).to_radians();
            for r in 0..rings {
                for i in 0..segs {
                    let th = i as f32 / segs as f32 * std::f32::consts::TAU;
                    let p = [0.05 * th.cos(), 0.02 * r as f32, 0.05 * th.sin()];
                    let (c, s) = (turn.cos(), turn.sin());
                    positions.push([p[0] + 0.5, 0.5 + p[1] * c - p[2] * s, 0.5 + p[1] * s + p[2] * c]);
                }
            }
        }
        (topo, positions)
    }

    #[test]
    fn a_turning_limb_costs_little() {
        // A limb 0.4 m long turning 3 degrees a frame moves up to 21 mm a frame, its parts in
        // different directions: predicted by the turn, each frame after the first costs well
        // under a bit a position.
        let (topo, positions) = turning_tube(20, 16, 16, 3.0);
        let trav = Traversal::new(&topo);
        let q = Quantizer::for_bounds([0.0; 3], [1.0; 3], 0.0005).unwrap();
        let (first, _) = encode(&positions[..320], 1, &trav, &q, 0.0005).unwrap();
        let (bytes, chosen) = encode(&positions, 16, &trav, &q, 0.0005).unwrap();
        assert!(worst_error(&positions, &chosen, &q) <= 0.0005 * (1.0 + 1e-6));
        let later = (bytes.len() - first.len()) as f64 * 8.0 / (15.0 * 320.0);
        assert!(later < 1.0, "{later} bits per position in the frames after the first");
    }

    #[test]
    fn positions_on_a_coarse_lattice_of_their_own_decode_onto_it() {
        // As a capture that came through MD2: each frame's coordinates on a lattice of its own,
        // 4 to 7 mm apart with an offset of its own, per axis.
        let topo = grid(17, 13);
        let trav = Traversal::new(&topo);
        let (smooth, q) = wave_positions(&topo, 6);
        let n = topo.positions as usize;
        let lattice = |f: usize, a: usize| (0.004 + 0.001 * ((f + a) % 4) as f32, 0.0003 * (f * 3 + a) as f32);
        let positions: Vec<[f32; 3]> = smooth
            .iter()
            .enumerate()
            .map(|(i, p)| {
                [0, 1, 2].map(|a| {
                    let (spacing, offset) = lattice(i / n, a);
                    offset + ((p[a] - offset) / spacing).round() * spacing
                })
            })
            .collect();
        let (bytes, chosen) = encode(&positions, 6, &trav, &q, 0.0005).unwrap();
        assert_eq!(decode(&bytes, &trav, q.grid_max, &Limits::default()).unwrap(), chosen);
        // On the lattice, each coordinate is held to within a sub-step or two, where off it the
        // encoder would have used its 0.5 mm.
        let worst = worst_error(&positions, &chosen, &q);
        assert!(worst < 2.0 * f64::from(q.substep()), "worst error {worst} m");
        let jittered: Vec<[f32; 3]> = positions.iter().enumerate().map(|(i, p)| p.map(|c| c + 0.0002 * (i % 5) as f32)).collect();
        let (off, _) = encode(&jittered, 6, &trav, &q, 0.0005).unwrap();
        assert!(bytes.len() < off.len(), "{} bytes on the lattice, {} off it", bytes.len(), off.len());
    }

    #[test]
    fn version_3_predicts_the_first_frame_from_the_rest_pose() {
        let topo = grid(17, 13);
        let mut trav = Traversal::new(&topo);
        let (positions, q) = wave_positions(&topo, 10);
        let n = topo.positions as usize;
        let (plain, _) = encode(&positions[n..], 9, &trav, &q, 0.0005).unwrap();
        // The rest pose is the wave's frame 0; the chunk its frames 1 to 9.
        let rest = encode_rest_pose(&positions[..n], &mut trav, &q, 0.0005).unwrap();
        assert_eq!(&rest[4..8], &[2, 0, 1, 0]);
        let (bytes, chosen) = encode(&positions[n..], 9, &trav, &q, 0.0005).unwrap();
        assert_eq!(&bytes[4..8], &[3, 0, 9, 0]);
        assert!(worst_error(&positions[n..], &chosen, &q) <= 0.0005 * (1.0 + 1e-6));
        // The first frame, a frame's motion from the rest pose, costs less than coded from itself.
        assert!(bytes.len() * 10 < plain.len() * 9, "{} bytes from the rest pose, {} without", bytes.len(), plain.len());
        // A player decodes the rest pose from the topology, then the chunk.
        let with = Topology { rest_pose: Some(rest), ..topo.clone() };
        let decoder = Traversal::with_rest_pose(&with, q.grid_max, &Limits::default()).unwrap();
        assert_eq!(decoder.rest_pose(), trav.rest_pose());
        assert_eq!(decode(&bytes, &decoder, q.grid_max, &Limits::default()).unwrap(), chosen);
        // Without the rest pose, version 3 cannot be decoded: an error, not other positions.
        let without = Traversal::new(&topo);
        assert!(matches!(decode(&bytes, &without, q.grid_max, &Limits::default()), Err(DecodeError::Invalid { offset: 4, .. })));
        // Another rest pose decodes to other positions: the chunk depends on it.
        let mut other = Traversal::new(&topo);
        encode_rest_pose(&positions[5 * n..6 * n], &mut other, &q, 0.0005).unwrap();
        assert_ne!(decode(&bytes, &other, q.grid_max, &Limits::default()).ok(), Some(chosen));
    }

    #[test]
    fn a_rest_pose_must_be_one_frame_of_version_2() {
        let topo = grid(17, 13);
        let trav = Traversal::new(&topo);
        let (positions, q) = wave_positions(&topo, 2);
        let (two, _) = encode(&positions, 2, &trav, &q, 0.0005).unwrap();
        let bad = Topology { rest_pose: Some(two), ..topo.clone() };
        assert!(matches!(bad.encode(), Err(EncodeError::Invalid(_))));
        let one = v1::encode(&Frames { frames: 1, positions: 221, data: vec![7; 663] }, &trav, q.grid_max).unwrap();
        assert!(Topology { rest_pose: Some(one), ..topo }.encode().is_err());
    }

    #[test]
    fn version_1_chunks_still_decode_in_sub_steps() {
        let topo = grid(17, 13);
        let trav = Traversal::new(&topo);
        let frames = wave(&topo, 9);
        let grid_max = [600, 600, 400];
        let bytes = v1::encode(&frames, &trav, grid_max).unwrap();
        assert_eq!(&bytes[4..6], &[1, 0]);
        let back = decode(&bytes, &trav, grid_max, &Limits::default()).unwrap();
        assert_eq!(back.data, frames.data.iter().map(|c| c << SUBSTEP_BITS).collect::<Vec<_>>());
    }

    #[test]
    fn rejects_positions_that_are_not_finite() {
        let topo = grid(5, 5);
        let trav = Traversal::new(&topo);
        let q = Quantizer::for_bounds([0.0; 3], [1.0; 3], 0.0005).unwrap();
        let mut positions = vec![[0.5f32; 3]; 25];
        positions[7][1] = f32::NAN;
        assert!(matches!(encode(&positions, 1, &trav, &q, 0.0005), Err(EncodeError::Invalid(_))));
    }

    #[test]
    fn traversal_covers_every_position_once() {
        let topo = grid(9, 7);
        let trav = Traversal::new(&topo);
        let mut seen = trav.order.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..63).collect::<Vec<_>>());
        // Only the first position has nothing to be predicted from.
        assert_eq!(trav.ref_start[1], 0);
        assert!((1..63).all(|i| trav.ref_start[i + 1] > trav.ref_start[i]));
    }

    #[test]
    fn rejects_truncation_trailing_bytes_and_wrong_position_count() {
        let topo = grid(17, 13);
        let trav = Traversal::new(&topo);
        let (positions, q) = wave_positions(&topo, 4);
        let (bytes, _) = encode(&positions, 4, &trav, &q, 0.0005).unwrap();
        let g = q.grid_max;
        let l = Limits::default();
        assert!(decode(&bytes[..bytes.len() - 1], &trav, g, &l).is_err());
        let mut long = bytes.clone();
        long.push(0);
        assert!(matches!(decode(&long, &trav, g, &l), Err(DecodeError::TrailingBytes { .. })));
        let other = Traversal::new(&grid(5, 5));
        assert!(decode(&bytes, &other, g, &l).is_err());
    }

    #[test]
    fn quantizer_error_is_within_bound() {
        let q = Quantizer::for_bounds([-1.0, 0.0, -0.5], [1.0, 1.8, 0.5], 0.0005).unwrap();
        let mut worst = 0f32;
        let mut out = Vec::new();
        for i in 0..1000 {
            let p = [(i as f32 * 0.0137).sin(), 0.9 + 0.9 * (i as f32 * 0.071).cos(), 0.5 * (i as f32 * 0.031).sin()];
            let c = q.quantize(p).map(|c| c << SUBSTEP_BITS);
            q.dequantize(&c, &mut out);
            let d = ((out[0] - p[0]).powi(2) + (out[1] - p[1]).powi(2) + (out[2] - p[2]).powi(2)).sqrt();
            worst = worst.max(d);
        }
        assert!(worst <= 0.0005 * 1.001, "worst {worst}");
    }
}
