//! Frame similarity: how alike two frames look, as a matrix over the frames of two motions.
//!
//! `vertex` (for temporally consistent meshes): the RMS distance between corresponding vertices
//! after the best rotation about the vertical axis and translation on the floor, over positions
//! and (weighted) velocities, so that blended frames also move alike. The best rotation has a
//! closed form, so every entry is a few dot products.

use rayon::prelude::*;

/// Most vertices sampled per frame.
const MAX_SAMPLES: usize = 512;
/// Weight of the velocity term (velocities are in metres per frame).
pub const VELOCITY_WEIGHT: f32 = 2.0;

/// What the vertex method keeps of one frame: centred floor coordinates, heights and weighted
/// velocities, laid out for dot products.
#[derive(Debug, Clone)]
pub struct VertexFrame {
    x: Vec<f32>,
    z: Vec<f32>,
    y: Vec<f32>,
    norm: f32,
    /// Centroid of the samples on the floor.
    pub centre: [f32; 2],
}

/// Features of every frame of one motion.
#[derive(Debug, Clone)]
pub struct VertexFeatures {
    pub frames: Vec<VertexFrame>,
    samples: usize,
}

/// Samples every `stride`-th position.
pub fn sample_indices(positions: usize) -> Vec<usize> {
    let stride = positions.div_ceil(MAX_SAMPLES).max(1);
    (0..positions).step_by(stride).collect()
}

impl VertexFeatures {
    pub fn new(frames: &[Vec<[f32; 3]>], looping: bool, samples: &[usize]) -> Self {
        let n = frames.len();
        let k = samples.len();
        let out = (0..n)
            .map(|f| {
                let cur = &frames[f];
                let (prev, next) = if n == 1 {
                    (f, f)
                } else if looping {
                    ((f + n - 1) % n, (f + 1) % n)
                } else {
                    (f.saturating_sub(1), (f + 1).min(n - 1))
                };
                let span = if looping || (prev < f && next > f) { 2.0 } else { (next - prev).max(1) as f32 };
                let (mut cx, mut cz) = (0.0, 0.0);
                for &i in samples {
                    cx += cur[i][0];
                    cz += cur[i][2];
                }
                let centre = [cx / k as f32, cz / k as f32];
                let mut fr = VertexFrame {
                    x: Vec::with_capacity(2 * k),
                    z: Vec::with_capacity(2 * k),
                    y: Vec::with_capacity(2 * k),
                    norm: 0.0,
                    centre,
                };
                for &i in samples {
                    fr.x.push(cur[i][0] - centre[0]);
                    fr.z.push(cur[i][2] - centre[1]);
                    fr.y.push(cur[i][1]);
                }
                for &i in samples {
                    let v = [0, 1, 2].map(|a| (frames[next][i][a] - frames[prev][i][a]) / span * VELOCITY_WEIGHT);
                    fr.x.push(v[0]);
                    fr.z.push(v[2]);
                    fr.y.push(v[1]);
                }
                fr.norm = dot(&fr.x, &fr.x) + dot(&fr.z, &fr.z) + dot(&fr.y, &fr.y);
                fr
            })
            .collect();
        Self { frames: out, samples: k }
    }
}

#[inline]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0f32; 8];
    let ca = a.chunks_exact(8);
    let cb = b.chunks_exact(8);
    let tail: f32 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ca.zip(cb) {
        for i in 0..8 {
            acc[i] += x[i] * y[i];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// Distance of two frames (metres, RMS over samples) and the rotation about the vertical axis
/// that carries `a` onto `b`: (x, z) -> (x cos - z sin, x sin + z cos).
pub fn vertex_distance(a: &VertexFrame, b: &VertexFrame, samples: usize) -> (f32, f32) {
    let c = dot(&a.x, &b.x) + dot(&a.z, &b.z);
    let s = dot(&a.x, &b.z) - dot(&a.z, &b.x);
    let y = dot(&a.y, &b.y);
    let d2 = (a.norm + b.norm - 2.0 * (c * c + s * s).sqrt() - 2.0 * y) / samples as f32;
    (d2.max(0.0).sqrt(), s.atan2(c))
}

/// `matrix[i * b.len() + j]`: distance of frame i of `a` to frame j of `b`.
pub fn vertex_matrix(a: &VertexFeatures, b: &VertexFeatures) -> Vec<f32> {
    let nb = b.frames.len();
    let mut out = vec![0f32; a.frames.len() * nb];
    out.par_chunks_mut(nb).zip(&a.frames).for_each(|(row, fa)| {
        for (cell, fb) in row.iter_mut().zip(&b.frames) {
            *cell = vertex_distance(fa, fb, a.samples).0;
        }
    });
    out
}

/// The alignment (yaw, offset) that draws frame `fb` of the target in the place of frame `fa`
/// of the source (see `Transition` in the protocol).
pub fn vertex_alignment(a: &VertexFeatures, fa: usize, b: &VertexFeatures, fb: usize) -> (f32, [f32; 2]) {
    let (_, theta) = vertex_distance(&a.frames[fa], &b.frames[fb], a.samples);
    let yaw = -theta;
    let (ca, cb) = (a.frames[fa].centre, b.frames[fb].centre);
    let (s, c) = yaw.sin_cos();
    let rotated = [cb[0] * c - cb[1] * s, cb[0] * s + cb[1] * c];
    (yaw, [ca[0] - rotated[0], ca[1] - rotated[1]])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blob(t: f32) -> Vec<[f32; 3]> {
        (0..40)
            .map(|i| {
                let a = i as f32 * 0.7 + t;
                [0.3 * a.cos() + 0.05 * (3.0 * a).sin(), 1.0 + 0.02 * i as f32, 0.2 * a.sin()]
            })
            .collect()
    }

    fn turned(frame: &[[f32; 3]], yaw: f32, dx: f32, dz: f32) -> Vec<[f32; 3]> {
        let (s, c) = yaw.sin_cos();
        frame.iter().map(|p| [p[0] * c - p[2] * s + dx, p[1], p[0] * s + p[2] * c + dz]).collect()
    }

    #[test]
    fn rotation_about_the_vertical_and_floor_translation_cost_nothing() {
        let frames: Vec<_> = (0..3).map(|f| blob(f as f32 * 0.1)).collect();
        let moved: Vec<_> = frames.iter().map(|f| turned(f, 1.1, 2.0, -3.0)).collect();
        let idx = sample_indices(40);
        let a = VertexFeatures::new(&frames, false, &idx);
        let b = VertexFeatures::new(&moved, false, &idx);
        let (d, theta) = vertex_distance(&a.frames[1], &b.frames[1], idx.len());
        assert!(d < 1e-4, "{d}");
        assert!((theta - 1.1).abs() < 1e-3, "{theta}");
        // The alignment brings the target back onto the source.
        let (yaw, off) = vertex_alignment(&a, 1, &b, 1);
        let back = turned(&moved[1], yaw, off[0], off[1]);
        for (p, q) in back.iter().zip(&frames[1]) {
            assert!((0..3).all(|k| (p[k] - q[k]).abs() < 1e-3), "{p:?} vs {q:?}");
        }
        // A lift off the floor is not free.
        let lifted: Vec<_> = frames.iter().map(|f| f.iter().map(|p| [p[0], p[1] + 0.1, p[2]]).collect()).collect();
        let c = VertexFeatures::new(&lifted, false, &idx);
        assert!(vertex_distance(&a.frames[1], &c.frames[1], idx.len()).0 > 0.09);
    }
}
