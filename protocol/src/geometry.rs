//! Geometry chunks: the quantised positions of a run of frames of one motion, predicted in space
//! and time and range coded. A chunk decodes on its own: its first frame is predicted only from
//! itself (parallelogram over the mesh), the second from the first, later ones from the two before.
//!
//! The encoder and the decoder run the same prediction loop ([`run`]); only the residual step
//! differs, so they cannot drift apart.

use crate::bytes::{Reader, check_limit, put_u16, put_u32};
use crate::error::{DecodeError, EncodeError};
use crate::limits::Limits;
use crate::rangecoder::{self, Prob};
use crate::topology::Topology;

pub const GEOMETRY_MAGIC: [u8; 4] = *b"SCGC";
pub const GEOMETRY_VERSION: u16 = 1;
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
        for root in 0..n {
            if queued[root] {
                continue;
            }
            queued[root] = true;
            queue.push_back(root as u32);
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
        Self { order, ref_start, refs, parallelogram }
    }

    pub fn positions(&self) -> usize {
        self.order.len()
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

/// Quantised frames: `data[(frame * positions + p) * 3 + axis]`.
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

const MODES: usize = 3;
const PARENT_CTX: usize = 12;
const MAX_BUCKET: usize = 32;

/// Adaptive models for residuals: a unary-coded bit length and the top mantissa bit.
#[derive(Clone)]
struct Model {
    length: [Prob; MAX_BUCKET + 1],
    top: [Prob; MAX_BUCKET + 1],
}

impl Default for Model {
    fn default() -> Self {
        Self { length: [Prob::default(); MAX_BUCKET + 1], top: [Prob::default(); MAX_BUCKET + 1] }
    }
}

struct Models(Vec<Model>);

impl Models {
    fn new() -> Self {
        Models(vec![Model::default(); MODES * 3 * PARENT_CTX])
    }
    #[inline]
    fn get(&mut self, mode: usize, axis: usize, parent_bucket: u8) -> &mut Model {
        let p = (parent_bucket as usize).min(PARENT_CTX - 1);
        &mut self.0[(mode * 3 + axis) * PARENT_CTX + p]
    }
}

/// The one step where encoding and decoding differ: given the prediction, produce the value
/// (decoder) or code the difference (encoder). Returns the residual's bit length.
trait Residual {
    fn step(&mut self, model: &mut Model, prediction: i64, value: &mut i32, max: i64) -> Result<u8, DecodeError>;
}

struct Encode(rangecoder::Encoder);

impl Residual for Encode {
    #[inline]
    fn step(&mut self, model: &mut Model, prediction: i64, value: &mut i32, _max: i64) -> Result<u8, DecodeError> {
        let r = i64::from(*value) - prediction;
        let z = ((r << 1) ^ (r >> 63)) as u64;
        let z = z as u32; // |r| < 2^25 by the grid limit, so z fits
        let k = (32 - z.leading_zeros()) as usize;
        for i in 0..k {
            self.0.bit(&mut model.length[i], true);
        }
        if k < MAX_BUCKET {
            self.0.bit(&mut model.length[k], false);
        }
        if k >= 2 {
            let mantissa = z - (1 << (k - 1));
            self.0.bit(&mut model.top[k], (mantissa >> (k - 2)) & 1 == 1);
            self.0.direct(mantissa, (k - 2) as u32);
        }
        Ok(k as u8)
    }
}

struct Decode<'a>(rangecoder::Decoder<'a>);

impl Residual for Decode<'_> {
    #[inline]
    fn step(&mut self, model: &mut Model, prediction: i64, value: &mut i32, max: i64) -> Result<u8, DecodeError> {
        let mut k = 0usize;
        while k < MAX_BUCKET && self.0.bit(&mut model.length[k]) {
            k += 1;
        }
        let z: u64 = match k {
            0 => 0,
            1 => 1,
            _ => {
                let top = u64::from(self.0.bit(&mut model.top[k]));
                let rest = u64::from(self.0.direct((k - 2) as u32));
                (1u64 << (k - 1)) | (top << (k - 2)) | rest
            }
        };
        let r = ((z >> 1) as i64) ^ -((z & 1) as i64);
        let v = prediction + r;
        if !(0..=max).contains(&v) || self.0.overrun() {
            return Err(DecodeError::Invalid { what: "geometry residual", offset: self.0.position() });
        }
        *value = v as i32;
        Ok(k as u8)
    }
}

#[inline]
fn mean(sum: i64, n: i64) -> i64 {
    // Rounded to nearest, ties up; identical on every platform.
    (2 * sum + n).div_euclid(2 * n)
}

/// The prediction loop shared by encoder and decoder.
fn run<R: Residual>(coder: &mut R, trav: &Traversal, frames: usize, data: &mut [i32], grid_max: [u32; 3]) -> Result<(), DecodeError> {
    let n = trav.positions();
    let mut models = Models::new();
    let mut bucket = vec![0u8; n * 3];
    let max = grid_max.map(i64::from);
    for t in 0..frames {
        let mode = t.min(2);
        let cur = t * n * 3;
        for (i, &v) in trav.order.iter().enumerate() {
            let refs = &trav.refs[trav.ref_start[i] as usize..trav.ref_start[i + 1] as usize];
            let vi = v as usize;
            for axis in 0..3 {
                let at = |f: usize, p: u32| i64::from(data[f * n * 3 + p as usize * 3 + axis]);
                let prediction = match mode {
                    0 => {
                        let [a, b, c] = trav.parallelogram[i];
                        if a != NONE {
                            (at(t, a) + at(t, b) - at(t, c)).clamp(0, max[axis])
                        } else if refs.is_empty() {
                            max[axis] / 2
                        } else {
                            mean(refs.iter().map(|&u| at(t, u)).sum(), refs.len() as i64)
                        }
                    }
                    1 => {
                        let motion =
                            if refs.is_empty() { 0 } else { mean(refs.iter().map(|&u| at(t, u) - at(t - 1, u)).sum(), refs.len() as i64) };
                        at(t - 1, v) + motion
                    }
                    _ => {
                        let accel = if refs.is_empty() {
                            0
                        } else {
                            mean(refs.iter().map(|&u| at(t, u) - 2 * at(t - 1, u) + at(t - 2, u)).sum(), refs.len() as i64)
                        };
                        2 * at(t - 1, v) - at(t - 2, v) + accel
                    }
                };
                let parent = refs.first().map_or(0, |&u| bucket[u as usize * 3 + axis]);
                let model = models.get(mode, axis, parent);
                let k = coder.step(model, prediction, &mut data[cur + vi * 3 + axis], max[axis])?;
                bucket[vi * 3 + axis] = k;
            }
        }
    }
    Ok(())
}

/// Encodes frames of quantised positions (each coordinate in `0..=grid_max[axis]`).
pub fn encode(frames: &Frames, trav: &Traversal, grid_max: [u32; 3]) -> Result<Vec<u8>, EncodeError> {
    if frames.positions != trav.positions() {
        return Err(EncodeError::Invalid(format!("{} positions, traversal has {}", frames.positions, trav.positions())));
    }
    if frames.frames == 0 || frames.frames > usize::from(u16::MAX) {
        return Err(EncodeError::TooLarge { what: "frames in a chunk", value: frames.frames as u64, limit: u64::from(u16::MAX) });
    }
    if frames.data.len() != frames.frames * frames.positions * 3 {
        return Err(EncodeError::Invalid("frame data length".into()));
    }
    for (i, &c) in frames.data.iter().enumerate() {
        if c < 0 || c as u32 > grid_max[i % 3] || grid_max[i % 3] >= 1 << 24 {
            return Err(EncodeError::Invalid(format!("coordinate {c} outside the grid 0..={}", grid_max[i % 3])));
        }
    }
    let mut data = frames.data.clone();
    let mut coder = Encode(rangecoder::Encoder::new());
    run(&mut coder, trav, frames.frames, &mut data, grid_max).map_err(|e| EncodeError::Invalid(e.to_string()))?;
    let payload = coder.0.finish();
    let mut out = Vec::with_capacity(HEADER_BYTES + payload.len());
    out.extend_from_slice(&GEOMETRY_MAGIC);
    put_u16(&mut out, GEOMETRY_VERSION);
    put_u16(&mut out, frames.frames as u16);
    put_u32(&mut out, frames.positions as u32);
    put_u32(&mut out, payload.len() as u32);
    out.extend_from_slice(&payload);
    Ok(out)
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
    if version != GEOMETRY_VERSION {
        return Err(DecodeError::UnsupportedVersion { what: "geometry chunk", found: version, supported: "1" });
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
    let mut frames_data = vec![0i32; values];
    let mut coder = Decode(rangecoder::Decoder::new(payload, HEADER_BYTES)?);
    run(&mut coder, trav, usize::from(h.frames), &mut frames_data, grid_max)?;
    coder.0.finish("geometry payload")?;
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

    pub fn dequantize(&self, q: &[i32], out: &mut Vec<f32>) {
        out.clear();
        out.reserve(q.len());
        for (i, &c) in q.iter().enumerate() {
            out.push(self.origin[i % 3] + c as f32 * self.step);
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
        Topology { positions: n, position_of: (0..n).collect(), uvs: vec![[0, 0]; n as usize], triangles }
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

    #[test]
    fn round_trips_exactly() {
        let topo = grid(17, 13);
        let trav = Traversal::new(&topo);
        let frames = wave(&topo, 9);
        let grid_max = [600, 600, 400];
        let bytes = encode(&frames, &trav, grid_max).unwrap();
        let back = decode(&bytes, &trav, grid_max, &Limits::default()).unwrap();
        assert_eq!(back, frames);
        // Smooth motion must cost far less than the 3 x 10 bits of raw coordinates.
        let bpvf = bytes.len() as f64 * 8.0 / (9.0 * topo.positions as f64);
        assert!(bpvf < 15.0, "{bpvf} bits per vertex per frame");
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
        let frames = wave(&topo, 4);
        let bytes = encode(&frames, &trav, [600, 600, 400]).unwrap();
        let l = Limits::default();
        assert!(decode(&bytes[..bytes.len() - 1], &trav, [600, 600, 400], &l).is_err());
        let mut long = bytes.clone();
        long.push(0);
        assert!(matches!(decode(&long, &trav, [600, 600, 400], &l), Err(DecodeError::TrailingBytes { .. })));
        let other = Traversal::new(&grid(5, 5));
        assert!(decode(&bytes, &other, [600, 600, 400], &l).is_err());
    }

    #[test]
    fn quantizer_error_is_within_bound() {
        let q = Quantizer::for_bounds([-1.0, 0.0, -0.5], [1.0, 1.8, 0.5], 0.0005).unwrap();
        let mut worst = 0f32;
        let mut out = Vec::new();
        for i in 0..1000 {
            let p = [(i as f32 * 0.0137).sin(), 0.9 + 0.9 * (i as f32 * 0.071).cos(), 0.5 * (i as f32 * 0.031).sin()];
            let c = q.quantize(p);
            q.dequantize(&c, &mut out);
            let d = ((out[0] - p[0]).powi(2) + (out[1] - p[1]).powi(2) + (out[2] - p[2]).powi(2)).sqrt();
            worst = worst.max(d);
        }
        assert!(worst <= 0.0005 * 1.001, "worst {worst}");
    }
}
