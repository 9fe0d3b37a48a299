//! Geometry chunk version 2 (SPEC.md section 4.2): a position's three coordinates predicted
//! together and coded with contexts of space and time; the encoder picks, of the values within
//! the error bound, the one that costs least.
//!
//! Prediction: the first frame of a chunk is predicted over the mesh (parallelogram, else the
//! mean of the references). A later frame, by the chunk's kind: the position's previous frame
//! plus its references' mean motion in this frame (they are coded before it), turned by the
//! motion gradient the chunk sends for the position's region ([`Kind::Gradient`]: a limb that
//! turns moves its sides apart), or not turned ([`Kind::Mean`]), or second order
//! ([`Kind::Second`]). Each residual is coded under a context of its axis, whether the frame is
//! the first, the bit length of the first reference's residual on that axis in this frame, and of
//! the position's own residual on that axis in the frame before. A frame may give an axis a
//! lattice (the captured coordinates lie on one of their own, coarser than a step); residuals on
//! it count lattice points.
//!
//! What makes version 2 cheap is on the encoder's side: a captured position may be represented
//! by any value within the error bound of it, not only the nearest. The encoder takes the one
//! whose residuals cost least, so a position that moves as predicted stays on its prediction and
//! costs almost nothing. The decoder does not know which rule chose the values.

use super::residual::{self, Model, bucket};
use super::{NONE, ONE, Payload, Quantizer, Traversal, mean};
use crate::error::DecodeError;
use crate::rangecoder::{self, Prob};

/// Context classes of a bit length: 0, 1, 2, 3, 4 and more.
const CLASSES: usize = 5;
const MODES: usize = 2;

#[inline]
fn class(k: u8) -> usize {
    usize::from(k).min(CLASSES - 1)
}

#[inline]
fn model_index(mode: usize, axis: usize, parent: u8, previous: u8) -> usize {
    ((mode * 3 + axis) * CLASSES + class(parent)) * CLASSES + class(previous)
}

/// The step where encoding and decoding differ: given one position's predictions, produce its
/// coordinates (decoder, or encoder choosing them) and code or read the residuals; and the
/// regions' motion gradients of each frame.
trait Coder {
    /// Returns the residuals.
    fn position(&mut self, models: &mut [Model], step: &Step<'_>, value: &mut [i32]) -> Result<[i64; 3], DecodeError>;
    /// Frame t's lattices, coded against the frame before's.
    fn lattices(
        &mut self,
        models: &mut LatticeModels,
        t: usize,
        previous: &[Option<Lattice>; 3],
    ) -> Result<[Option<Lattice>; 3], DecodeError>;
    /// The gradients of frame t >= 1 (9 per region, row-major, 2^-GRADIENT_BITS units), each
    /// coded against the region's in the frame before: `g` holds those and receives these.
    fn gradients(&mut self, model: &mut Model, t: usize, g: &mut [i64]) -> Result<(), DecodeError>;
}

/// What the loop knows of a position when it comes to code it: each axis's model and
/// prediction, the frame's lattices, and the position's index in the chunk (frame * P + p).
#[derive(Clone, Copy)]
struct Step<'l> {
    ctx: [usize; 3],
    prediction: [i64; 3],
    lattices: &'l [Option<Lattice>; 3],
    at: usize,
}

/// The captured positions the encoder represents, each within `bound` metres.
#[derive(Clone, Copy)]
pub(super) struct Source<'a> {
    pub positions: &'a [[f32; 3]],
    pub quantizer: &'a Quantizer,
    pub bound: f64,
}

struct Encode<'a> {
    out: rangecoder::Encoder,
    source: Source<'a>,
    /// Each frame's lattices.
    lattices: &'a [[Option<Lattice>; 3]],
    /// Each frame's gradients, 9 per region (kind 0; none in frame 0).
    gradients: &'a [Vec<i64>],
}

/// The models of the lattices: whether an axis has one, and the changes of its spacing and offset.
#[derive(Default)]
struct LatticeModels {
    present: [Prob; 3],
    spacing: Model,
    offset: Model,
}

/// Version 2 codes the second mantissa bit adaptively.
const SECOND: bool = true;

/// About the bits a residual costs (an Elias-gamma-like count): what the encoder's choice of grid
/// point minimises.
#[inline]
fn cost(r: i64) -> u32 {
    if r == 0 { 0 } else { 1 + 2 * u32::from(bucket(r)) }
}

/// A frame's lattice on one axis, where the captured coordinates lie on one coarser than a grid
/// step (a capture that came through a format of its own, MD2's 8-bit vertices say): the values
/// `(offset + spacing * k) / 2^LATTICE_BITS` sub-steps, rounded, for whole k.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Lattice {
    spacing: i64,
    offset: i64,
}

const LATTICE_BITS: u32 = 8;
/// Lattices finer than a step and a half are not worth sending.
const LATTICE_MIN: i64 = (ONE * 3 / 2) << LATTICE_BITS;
const LATTICE_MAX: i64 = 1 << 24;

impl Lattice {
    /// The index of the point nearest a predicted value (sub-steps), as the decoder finds it.
    #[inline]
    fn nearest(self, prediction: i64) -> i64 {
        (2 * ((prediction << LATTICE_BITS) - self.offset) + self.spacing).div_euclid(2 * self.spacing)
    }

    /// The index of the point nearest a captured coordinate (sub-steps), for the encoder.
    fn nearest_to(self, x: f64) -> i64 {
        ((x * f64::from(1u32 << LATTICE_BITS) - self.offset as f64) / self.spacing as f64).round() as i64
    }

    /// Point k, rounded to sub-steps.
    #[inline]
    fn point(self, k: i64) -> i64 {
        (self.offset + self.spacing * k + (1 << (LATTICE_BITS - 1))) >> LATTICE_BITS
    }
}

/// The value of residual `r` against `prediction` on an axis: whole steps from the prediction, or
/// lattice points from the one nearest the prediction.
#[inline]
fn reconstruct(prediction: i64, r: i64, lattice: Option<Lattice>) -> i64 {
    match lattice {
        None => prediction + r * ONE,
        Some(l) => l.point(l.nearest(prediction) + r),
    }
}

/// The residuals within `bound` of `p` that cost least against `prediction` (ties: the nearest to
/// `p`): per axis the value nearest `p` and one a step (or lattice point) either side. The
/// nearest is within half a step per axis, so within the quantiser's own bound: there is always
/// one (and it is taken where nothing is within `bound`).
fn choose(q: &Quantizer, p: [f32; 3], prediction: [i64; 3], lattices: &[Option<Lattice>; 3], bound: f64) -> [i64; 3] {
    let sub = q.substep();
    let mut cand = [[(0i64, 0f64); 3]; 3];
    for a in 0..3 {
        let target = (f64::from(p[a]) - f64::from(q.origin[a])) / f64::from(sub);
        let r0 = match lattices[a] {
            None => ((target - prediction[a] as f64) / ONE as f64).round() as i64,
            Some(l) => l.nearest_to(target) - l.nearest(prediction[a]),
        };
        for (j, dr) in [0i64, -1, 1].into_iter().enumerate() {
            let v = reconstruct(prediction[a], r0 + dr, lattices[a]);
            let x = q.origin[a] + v as f32 * sub;
            cand[a][j] = (r0 + dr, (f64::from(x) - f64::from(p[a])).powi(2));
        }
    }
    let b2 = bound * bound;
    let mut best = [cand[0][0].0, cand[1][0].0, cand[2][0].0];
    let mut best_cost = u32::MAX;
    let mut best_d = f64::INFINITY;
    for &(rx, dx) in &cand[0] {
        for &(ry, dy) in &cand[1] {
            for &(rz, dz) in &cand[2] {
                let d = dx + dy + dz;
                if d > b2 {
                    continue;
                }
                let k = cost(rx) + cost(ry) + cost(rz);
                if k < best_cost || (k == best_cost && d < best_d) {
                    best = [rx, ry, rz];
                    best_cost = k;
                    best_d = d;
                }
            }
        }
    }
    best
}

/// The lattice one frame's coordinates on one axis (`u`, in sub-steps) lie on, if they lie on one
/// coarser than [`LATTICE_MIN`] to within a sub-step: the coarsest whose spacing divides the
/// smallest gap between distinct values (an occupied lattice has neighbours that gap apart).
fn detect_lattice(u: &[f64]) -> Option<Lattice> {
    let mut sorted: Vec<f64> = u.to_vec();
    sorted.sort_by(f64::total_cmp);
    let mut distinct: Vec<f64> = Vec::new();
    for &x in &sorted {
        if distinct.last().is_none_or(|&l| x - l > 0.5) {
            distinct.push(x);
        }
    }
    if distinct.len() < 4 {
        return None;
    }
    let gap = distinct.windows(2).map(|w| w[1] - w[0]).fold(f64::INFINITY, f64::min);
    let least = (LATTICE_MIN >> LATTICE_BITS) as f64;
    (1..=16).map(|m| gap / f64::from(m)).take_while(|&s| s >= least).find_map(|s| fit_lattice(u, &distinct, s))
}

/// The lattice of spacing about `spacing` through the distinct values, grown from the lowest up
/// (spacing and offset refitted by least squares as each joins), if every value of `u` is within
/// a sub-step of it as the decoder computes its points.
fn fit_lattice(u: &[f64], distinct: &[f64], mut spacing: f64) -> Option<Lattice> {
    let mut offset = distinct[0];
    let (mut n, mut sk, mut su, mut skk, mut sku) = (0f64, 0f64, 0f64, 0f64, 0f64);
    for &x in distinct {
        let k = ((x - offset) / spacing).round();
        if (x - offset - k * spacing).abs() > 0.25 * spacing {
            return None;
        }
        (n, sk, su, skk, sku) = (n + 1.0, sk + k, su + x, skk + k * k, sku + k * x);
        let var = n * skk - sk * sk;
        if var > 0.0 {
            spacing = (n * sku - sk * su) / var;
            offset = (su - spacing * sk) / n;
        }
    }
    let scale = f64::from(1u32 << LATTICE_BITS);
    let fixed = (spacing * scale).round() as i64;
    if !(LATTICE_MIN..=LATTICE_MAX).contains(&fixed) {
        return None;
    }
    let l = Lattice { spacing: fixed, offset: ((offset * scale).round() as i64).rem_euclid(fixed) };
    u.iter().all(|&x| (l.point(l.nearest_to(x)) as f64 - x).abs() <= 1.0).then_some(l)
}

/// Each frame's lattices, per axis, for the encoder.
fn detect_lattices(positions: &[[f32; 3]], n: usize, q: &Quantizer) -> Vec<[Option<Lattice>; 3]> {
    let sub = f64::from(q.substep());
    positions
        .chunks(n.max(1))
        .map(|frame| {
            [0, 1, 2].map(|a| {
                let u: Vec<f64> = frame.iter().map(|p| (f64::from(p[a]) - f64::from(q.origin[a])) / sub).collect();
                detect_lattice(&u)
            })
        })
        .collect()
}

/// The least-squares linear map of a region's motion from frame t - 1 to t about its centroid,
/// in 2^-GRADIENT_BITS units: what the encoder sends for the region.
fn fit_gradient(positions: &[[f32; 3]], trav: &Traversal, t: usize, region: std::ops::Range<usize>) -> [i64; 9] {
    let n = trav.positions();
    let len = region.len() as f64;
    let at = |f: usize, s: usize| {
        let p = positions[f * n + trav.order[s] as usize];
        [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]
    };
    let (mut cx, mut cm) = ([0f64; 3], [0f64; 3]);
    for s in region.clone() {
        let (x, y) = (at(t - 1, s), at(t, s));
        for k in 0..3 {
            cx[k] += x[k] / len;
            cm[k] += (y[k] - x[k]) / len;
        }
    }
    let (mut xx, mut mx) = ([[0f64; 3]; 3], [[0f64; 3]; 3]);
    for s in region {
        let (x, y) = (at(t - 1, s), at(t, s));
        let d = [x[0] - cx[0], x[1] - cx[1], x[2] - cx[2]];
        let m = [y[0] - x[0] - cm[0], y[1] - x[1] - cm[1], y[2] - x[2] - cm[2]];
        for r in 0..3 {
            for c in 0..3 {
                xx[r][c] += d[r] * d[c];
                mx[r][c] += m[r] * d[c];
            }
        }
    }
    let Some(inv) = invert(xx) else { return [0; 9] };
    let mut g = [0i64; 9];
    for r in 0..3 {
        for c in 0..3 {
            let v: f64 = (0..3).map(|k| mx[r][k] * inv[k][c]).sum();
            g[r * 3 + c] = (v * f64::from(1u32 << GRADIENT_BITS)).round().clamp(-GRADIENT_MAX as f64, GRADIENT_MAX as f64) as i64;
        }
    }
    g
}

/// The inverse of a 3x3 matrix, unless it is (nearly) singular.
fn invert(m: [[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let c = |r: usize, k: usize| {
        m[(r + 1) % 3][(k + 1) % 3] * m[(r + 2) % 3][(k + 2) % 3] - m[(r + 1) % 3][(k + 2) % 3] * m[(r + 2) % 3][(k + 1) % 3]
    };
    let det = m[0][0] * c(0, 0) + m[0][1] * c(0, 1) + m[0][2] * c(0, 2);
    let scale = m[0][0] + m[1][1] + m[2][2];
    if !det.is_finite() || det.abs() <= 1e-9 * scale.powi(3) {
        return None;
    }
    // The adjugate over the determinant: entry (k, r) is the cofactor (r, k).
    Some([0, 1, 2].map(|k| [0, 1, 2].map(|r| c(r, k) / det)))
}

impl Coder for Encode<'_> {
    #[inline]
    fn position(&mut self, models: &mut [Model], step: &Step<'_>, value: &mut [i32]) -> Result<[i64; 3], DecodeError> {
        let Step { ctx, prediction, lattices, at } = *step;
        let s = &self.source;
        let r = choose(s.quantizer, s.positions[at], prediction, lattices, s.bound);
        for a in 0..3 {
            residual::write(&mut self.out, &mut models[ctx[a]], r[a], SECOND);
            value[a] = reconstruct(prediction[a], r[a], lattices[a]) as i32;
        }
        Ok(r)
    }

    fn lattices(
        &mut self,
        models: &mut LatticeModels,
        t: usize,
        previous: &[Option<Lattice>; 3],
    ) -> Result<[Option<Lattice>; 3], DecodeError> {
        let out = self.lattices[t];
        for a in 0..3 {
            self.out.bit(&mut models.present[a], out[a].is_some());
            if let Some(l) = out[a] {
                let p = previous[a].unwrap_or(Lattice { spacing: 0, offset: 0 });
                residual::write(&mut self.out, &mut models.spacing, l.spacing - p.spacing, SECOND);
                residual::write(&mut self.out, &mut models.offset, l.offset - p.offset, SECOND);
            }
        }
        Ok(out)
    }

    fn gradients(&mut self, model: &mut Model, t: usize, g: &mut [i64]) -> Result<(), DecodeError> {
        for (previous, &fit) in g.iter_mut().zip(&self.gradients[t]) {
            residual::write(&mut self.out, model, fit - *previous, SECOND);
            *previous = fit;
        }
        Ok(())
    }
}

struct Decode<'a> {
    input: rangecoder::Decoder<'a>,
    max: [i64; 3],
}

impl Coder for Decode<'_> {
    #[inline]
    fn position(&mut self, models: &mut [Model], step: &Step<'_>, value: &mut [i32]) -> Result<[i64; 3], DecodeError> {
        let Step { ctx, prediction, lattices, .. } = *step;
        let mut rs = [0i64; 3];
        for a in 0..3 {
            let r = residual::read(&mut self.input, &mut models[ctx[a]], SECOND);
            rs[a] = r;
            let v = reconstruct(prediction[a], r, lattices[a]);
            if !(-ONE..=self.max[a]).contains(&v) || self.input.overrun() {
                return Err(DecodeError::Invalid { what: "geometry residual", offset: self.input.position() });
            }
            value[a] = v as i32;
        }
        Ok(rs)
    }

    fn lattices(
        &mut self,
        models: &mut LatticeModels,
        _t: usize,
        previous: &[Option<Lattice>; 3],
    ) -> Result<[Option<Lattice>; 3], DecodeError> {
        let mut out = [None; 3];
        for a in 0..3 {
            out[a] = if self.input.bit(&mut models.present[a]) {
                let p = previous[a].unwrap_or(Lattice { spacing: 0, offset: 0 });
                let spacing = p.spacing + residual::read(&mut self.input, &mut models.spacing, SECOND);
                let offset = p.offset + residual::read(&mut self.input, &mut models.offset, SECOND);
                if !(LATTICE_MIN..=LATTICE_MAX).contains(&spacing) || !(0..spacing).contains(&offset) || self.input.overrun() {
                    return Err(DecodeError::Invalid { what: "geometry lattice", offset: self.input.position() });
                }
                Some(Lattice { spacing, offset })
            } else {
                None
            };
        }
        Ok(out)
    }

    fn gradients(&mut self, model: &mut Model, _t: usize, g: &mut [i64]) -> Result<(), DecodeError> {
        for out in g.iter_mut() {
            let v = *out + residual::read(&mut self.input, model, SECOND);
            if !(-GRADIENT_MAX..=GRADIENT_MAX).contains(&v) || self.input.overrun() {
                return Err(DecodeError::Invalid { what: "geometry motion gradient", offset: self.input.position() });
            }
            *out = v;
        }
        Ok(())
    }
}

/// Fixed-point bits of [`reciprocal`].
const RECIPROCAL_BITS: u32 = 24;

/// `2^24 / k`, rounded: what [`average`] multiplies by (no division in the decoder's loop).
#[inline]
fn reciprocal(k: usize) -> i64 {
    let k = k as i64;
    ((1 << RECIPROCAL_BITS) + k / 2) / k
}

/// The mean of k values whose sum is `sum`, by `reciprocal(k)`: `(sum * r + 2^23) >> 24`.
#[inline]
fn average(sum: i64, reciprocal: i64) -> i64 {
    (sum * reciprocal + (1 << (RECIPROCAL_BITS - 1))) >> RECIPROCAL_BITS
}

/// Fixed-point bits of a motion gradient's entries.
const GRADIENT_BITS: u32 = 10;
const GRADIENT_MAX: i64 = 1 << 14;

/// How a chunk predicts the frames after its first, chosen by the encoder per chunk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// The references' mean motion, turned by the region's coded motion gradient.
    Gradient = 0,
    /// The references' mean motion.
    Mean = 1,
    /// Second order: the position's own velocity, plus the references' mean acceleration.
    Second = 2,
}

const KINDS: [Kind; 3] = [Kind::Gradient, Kind::Mean, Kind::Second];
/// The largest region a gradient is sent for, in slots of the coding order.
const REGION_SLOTS: usize = 256;

/// The prediction loop shared by encoder and decoder, over frames `first..frames` of `data`
/// (version 3 starts at 1, after the rest pose given in frame 0).
fn run<C: Coder>(
    coder: &mut C,
    kind: Kind,
    trav: &Traversal,
    (first, frames): (usize, usize),
    data: &mut [i32],
    grid_max: [u32; 3],
) -> Result<(), DecodeError> {
    let n = trav.positions();
    let regions = if kind == Kind::Gradient { trav.regions(REGION_SLOTS) } else { Vec::new() };
    let mut region_of = vec![0u32; if kind == Kind::Gradient { n } else { 0 }];
    for (k, r) in regions.iter().enumerate() {
        for s in r.clone() {
            region_of[s] = k as u32;
        }
    }
    let reciprocals: Vec<i64> = (0..n).map(|i| reciprocal((trav.ref_start[i + 1] - trav.ref_start[i]).max(1) as usize)).collect();
    let mut models = vec![Model::default(); MODES * 3 * CLASSES * CLASSES];
    let mut gradient_model = Model::default();
    let mut lattice_models = LatticeModels::default();
    let mut previous_lattices = [None; 3];
    let mut gradients = vec![0i64; regions.len() * 9];
    // Bit lengths of each position's residuals in the frame before and in this one.
    let mut before = vec![0u8; n * 3];
    let mut now = vec![0u8; n * 3];
    // Each position's motion into this frame once it is coded, into the frame before until then;
    // and into the frame before (second order only).
    let mut motion = vec![0i64; n * 3];
    let mut motion_before = vec![0i64; if kind == Kind::Second { n * 3 } else { 0 }];
    // The decoded range: the grid, and a step beyond it on either side (a position within the
    // bound of one on the grid's edge).
    let max = grid_max.map(|g| (i64::from(g) + 1) * ONE);
    for t in first..frames {
        let mode = t.min(1);
        let cur = t * n * 3;
        let lattices = coder.lattices(&mut lattice_models, t, &previous_lattices)?;
        previous_lattices = lattices;
        if t > 0 && kind == Kind::Gradient {
            coder.gradients(&mut gradient_model, t, &mut gradients)?;
        }
        if kind == Kind::Second {
            motion_before.copy_from_slice(&motion);
        }
        for (i, &v) in trav.order.iter().enumerate() {
            let refs = &trav.refs[trav.ref_start[i] as usize..trav.ref_start[i + 1] as usize];
            let vi = v as usize;
            let k = refs.len() as i64;
            let mut prediction = [0i64; 3];
            if t == 0 {
                let [a, b, c] = trav.parallelogram[i];
                for (axis, p) in prediction.iter_mut().enumerate() {
                    let at = |q: u32| i64::from(data[cur + q as usize * 3 + axis]);
                    *p = if a != NONE {
                        (at(a) + at(b) - at(c)).clamp(0, max[axis])
                    } else if refs.is_empty() {
                        i64::from(grid_max[axis] / 2) * ONE
                    } else {
                        mean(refs.iter().map(|&u| at(u)).sum(), k)
                    };
                }
            } else {
                let prev = cur - n * 3;
                let old = [0, 1, 2].map(|axis| i64::from(data[prev + vi * 3 + axis]));
                if refs.is_empty() {
                    for (axis, p) in prediction.iter_mut().enumerate() {
                        *p = old[axis] + motion[vi * 3 + axis];
                    }
                } else {
                    // One pass over the references: their motion into this frame, this
                    // position's offset from them in the frame before, their acceleration.
                    let (mut moved, mut offset, mut accel) = ([0i64; 3], [0i64; 3], [0i64; 3]);
                    for &u in refs {
                        let u = u as usize * 3;
                        for axis in 0..3 {
                            moved[axis] += motion[u + axis];
                            if kind == Kind::Gradient {
                                offset[axis] += old[axis] - i64::from(data[prev + u + axis]);
                            }
                            if kind == Kind::Second {
                                accel[axis] += motion[u + axis] - motion_before[u + axis];
                            }
                        }
                    }
                    let recip = reciprocals[i];
                    let moved = moved.map(|s| average(s, recip));
                    match kind {
                        Kind::Gradient => {
                            let offset = offset.map(|s| average(s, recip));
                            let g = &gradients[region_of[i] as usize * 9..][..9];
                            for (axis, p) in prediction.iter_mut().enumerate() {
                                let turn = g[axis * 3] * offset[0] + g[axis * 3 + 1] * offset[1] + g[axis * 3 + 2] * offset[2];
                                *p = old[axis] + moved[axis] + ((turn + (1 << (GRADIENT_BITS - 1))) >> GRADIENT_BITS);
                            }
                        }
                        Kind::Mean => {
                            for (axis, p) in prediction.iter_mut().enumerate() {
                                *p = old[axis] + moved[axis];
                            }
                        }
                        Kind::Second => {
                            for (axis, p) in prediction.iter_mut().enumerate() {
                                *p = old[axis] + motion[vi * 3 + axis] + average(accel[axis], recip);
                            }
                        }
                    }
                }
            }
            let mut ctx = [0usize; 3];
            for (axis, c) in ctx.iter_mut().enumerate() {
                let parent = refs.first().map_or(0, |&u| now[u as usize * 3 + axis]);
                *c = model_index(mode, axis, parent, before[vi * 3 + axis]);
            }
            let step = Step { ctx, prediction, lattices: &lattices, at: t * n + vi };
            let r = coder.position(&mut models, &step, &mut data[cur + vi * 3..cur + vi * 3 + 3])?;
            for axis in 0..3 {
                let value = i64::from(data[cur + vi * 3 + axis]);
                now[vi * 3 + axis] = bucket(r[axis]);
                if t > 0 {
                    motion[vi * 3 + axis] = value - i64::from(data[cur - n * 3 + vi * 3 + axis]);
                }
            }
        }
        std::mem::swap(&mut before, &mut now);
    }
    Ok(())
}

/// The payload of `source`'s positions (checked by the caller) in frames `first..frames`: each
/// kind of prediction tried, the smallest kept; `data` holds the frames before `first` and
/// receives the values it chose, in sub-steps.
pub(super) fn encode_payload(
    frames: usize,
    first: usize,
    data: &mut [i32],
    trav: &Traversal,
    grid_max: [u32; 3],
    source: Source<'_>,
) -> Result<Vec<u8>, DecodeError> {
    let mut best: Option<(Vec<u8>, Vec<i32>)> = None;
    let lattices = detect_lattices(source.positions, trav.positions(), source.quantizer);
    let regions = trav.regions(REGION_SLOTS);
    let gradients: Vec<Vec<i64>> = (0..frames)
        .map(
            |t| if t == 0 { Vec::new() } else { regions.iter().flat_map(|r| fit_gradient(source.positions, trav, t, r.clone())).collect() },
        )
        .collect();
    for kind in KINDS {
        let mut coder = Encode { out: rangecoder::Encoder::new(), source, lattices: &lattices, gradients: &gradients };
        coder.out.direct(kind as u32, 2);
        let mut values = data.to_vec();
        run(&mut coder, kind, trav, (first, frames), &mut values, grid_max)?;
        let bytes = coder.out.finish();
        if best.as_ref().is_none_or(|(b, _)| bytes.len() < b.len()) {
            best = Some((bytes, values));
        }
    }
    let (bytes, values) = best.unwrap_or_default();
    data.copy_from_slice(&values);
    Ok(bytes)
}

/// Decodes a payload into frames `first..` of `data` (frames x positions x 3), which holds the
/// frames before `first`.
pub(super) fn decode_payload(p: &Payload<'_>, first: usize, trav: &Traversal, data: &mut [i32]) -> Result<(), DecodeError> {
    let (base, frames, grid_max) = (p.base, p.frames, p.grid_max);
    let mut coder = Decode { input: rangecoder::Decoder::new(p.bytes, base)?, max: grid_max.map(|g| (i64::from(g) + 1) * ONE) };
    let kind = match coder.input.direct(2) {
        0 => Kind::Gradient,
        1 => Kind::Mean,
        2 => Kind::Second,
        _ => return Err(DecodeError::Invalid { what: "geometry prediction kind", offset: base + 1 }),
    };
    run(&mut coder, kind, trav, (first, frames), data, grid_max)?;
    coder.input.finish("geometry payload")
}
