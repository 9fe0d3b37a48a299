//! Geometry chunk version 1: each coordinate predicted on its own (parallelogram in the first
//! frame, first order in the second, second order after) and its residual range coded with a
//! context of the mode, the axis and the first reference's residual. Kept for decoding
//! characters baked before version 2, and for tests.

use super::residual::{self, Model};
use super::{Frames, NONE, Payload, Traversal, check_grid, check_input, chunk, mean};
use crate::error::{DecodeError, EncodeError};
use crate::rangecoder;

const MODES: usize = 3;
const PARENT_CTX: usize = 12;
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
        residual::write(&mut self.0, model, r, false);
        Ok(residual::bucket(r))
    }
}

struct Decode<'a>(rangecoder::Decoder<'a>);

impl Residual for Decode<'_> {
    #[inline]
    fn step(&mut self, model: &mut Model, prediction: i64, value: &mut i32, max: i64) -> Result<u8, DecodeError> {
        let r = residual::read(&mut self.0, model, false);
        let v = prediction + r;
        if !(0..=max).contains(&v) || self.0.overrun() {
            return Err(DecodeError::Invalid { what: "geometry residual", offset: self.0.position() });
        }
        *value = v as i32;
        Ok(residual::bucket(r))
    }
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

/// Encodes frames of quantised positions as a version 1 chunk: what bakes wrote before version 2,
/// kept so that tests can make version 1 chunks of any frames.
pub fn encode(frames: &Frames, trav: &Traversal, grid_max: [u32; 3]) -> Result<Vec<u8>, EncodeError> {
    check_input(frames.frames, frames.positions, frames.data.len(), trav, grid_max)?;
    check_grid(&frames.data, grid_max)?;
    let mut data = frames.data.clone();
    let mut coder = Encode(rangecoder::Encoder::new());
    run(&mut coder, trav, frames.frames, &mut data, grid_max).map_err(|e| EncodeError::Invalid(e.to_string()))?;
    Ok(chunk(1, frames.frames, frames.positions, &coder.0.finish()))
}

/// Decodes a payload into `data` (frames x positions x 3, zeroed).
pub(super) fn decode_payload(p: &Payload<'_>, trav: &Traversal, data: &mut [i32]) -> Result<(), DecodeError> {
    let mut coder = Decode(rangecoder::Decoder::new(p.bytes, p.base)?);
    run(&mut coder, trav, p.frames, data, p.grid_max)?;
    coder.0.finish("geometry payload")
}
