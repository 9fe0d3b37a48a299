//! The paper's eq. 1: a shape-colour histogram per frame, compared by the Earth Mover's Distance,
//! minimised over rotation about the vertical axis.
//!
//! Each triangle is a sample: its centroid, its area as mass, and the colour of the frame's
//! texture at its UV centroid. Spatial bins are cylindrical around the vertical axis through the
//! frame's centroid (radius x height x angle); each spatial bin holds the distribution of its
//! colours. Rotation follows the paper: a histogram 10 times finer in angle is shifted by fine
//! steps and re-binned coarse; the shift used is the one whose angular mass profile (a circular
//! comparison of 1D profiles, every fine shift) best matches, then scored by the full EMD.
//!
//! Long motion pairs are compared on a grid of every s-th frame (s chosen so that at most
//! `PAIR_BUDGET` pairs are solved) and the matrix is interpolated between grid points.

use rayon::prelude::*;

use super::emd::emd;
use crate::capture::{Capture, TextureSource};
use crate::error::Result;

const RADIAL: usize = 2;
const HEIGHT: usize = 6;
const ANGLE: usize = 8;
const FINE: usize = ANGLE * 10;
/// Colour levels per channel.
const LEVELS: usize = 2;
/// Metres of ground distance per unit of colour difference (channels in 0..1).
const COLOUR_SCALE: f32 = 0.5;
/// Most frame pairs solved exactly per pair of motions.
pub const PAIR_BUDGET: usize = 8192;

/// The histogram of one frame: fine entries (to rotate), the coarse histogram, its angular
/// profile, and the centre it was built around.
#[derive(Debug, Clone)]
pub struct FrameHistogram {
    /// (spatial bin without angle, fine angle, colour, mass).
    fine: Vec<(u16, u16, u8, f32)>,
    profile: [f32; FINE],
    centre: [f32; 2],
}

#[derive(Debug, Clone)]
pub struct HistogramFeatures {
    pub frames: Vec<FrameHistogram>,
    /// Metres per radial and height bin, and the floor height: shared by every frame of the capture.
    scale: (f32, f32, f32),
}

impl HistogramFeatures {
    pub fn scale(&self) -> (f32, f32, f32) {
        self.scale
    }
}

/// The UV centroid of every triangle.
pub fn triangle_uvs(topo: &surfcast_protocol::Topology) -> Vec<[f32; 2]> {
    topo.triangles
        .iter()
        .map(|t| {
            let mut uv = [0f32; 2];
            for &c in t {
                for (acc, &x) in uv.iter_mut().zip(&topo.uvs[c as usize]) {
                    *acc += f32::from(x) / surfcast_protocol::topology::UV_SCALE / 3.0;
                }
            }
            uv
        })
        .collect()
}

/// The texture's colour at each UV.
pub fn sample_colours(img: &image::RgbImage, uvs: &[[f32; 2]]) -> Vec<[u8; 3]> {
    let (w, h) = img.dimensions();
    uvs.iter()
        .map(|uv| {
            let x = ((uv[0] * (w - 1) as f32).round() as u32).min(w - 1);
            let y = ((uv[1] * (h - 1) as f32).round() as u32).min(h - 1);
            img.get_pixel(x, y).0
        })
        .collect()
}

/// Colour of every triangle in every frame (`[motion][frame][triangle]`), from the textures.
pub fn triangle_colours(capture: &Capture) -> Result<Vec<Vec<Vec<[u8; 3]>>>> {
    let uvs = triangle_uvs(&capture.topology);
    let sample = |img: &image::RgbImage| sample_colours(img, &uvs);
    match &capture.textures {
        TextureSource::Shared(img) => {
            let c = sample(&img.load()?);
            Ok(capture.motions.iter().map(|m| vec![c.clone(); m.frames.len()]).collect())
        }
        TextureSource::PerFrame(per) => per.iter().map(|frames| frames.par_iter().map(|img| Ok(sample(&img.load()?))).collect()).collect(),
    }
}

/// Histograms of every frame of every motion.
pub fn features(capture: &Capture, colours: &[Vec<Vec<[u8; 3]>>]) -> Vec<HistogramFeatures> {
    let tris: Vec<[u32; 3]> = capture.topology.position_triangles().collect();
    let (lo, hi) = capture.bounds();
    // Radius bins cover the widest reach of the capture about a frame's own centre.
    let radius = capture
        .motions
        .par_iter()
        .flat_map(|m| m.frames.par_iter())
        .map(|f| {
            let c = centroid(f, &tris);
            tris.iter()
                .map(|t| {
                    let p = tri_centre(f, t);
                    ((p[0] - c[0]).powi(2) + (p[2] - c[1]).powi(2)).sqrt()
                })
                .fold(0.0f32, f32::max)
        })
        .reduce(|| 0.0, f32::max)
        .max(1e-3);
    let scale = (radius / RADIAL as f32, ((hi[1] - lo[1]) / HEIGHT as f32).max(1e-3), lo[1]);
    capture
        .motions
        .iter()
        .zip(colours)
        .map(|(m, cols)| HistogramFeatures {
            frames: m.frames.par_iter().zip(cols).map(|(f, c)| frame_histogram(f, &tris, c, scale)).collect(),
            scale,
        })
        .collect()
}

fn tri_centre(f: &[[f32; 3]], t: &[u32; 3]) -> [f32; 3] {
    let (a, b, c) = (f[t[0] as usize], f[t[1] as usize], f[t[2] as usize]);
    [0, 1, 2].map(|k| (a[k] + b[k] + c[k]) / 3.0)
}

fn area(f: &[[f32; 3]], t: &[u32; 3]) -> f32 {
    let (a, b, c) = (f[t[0] as usize], f[t[1] as usize], f[t[2] as usize]);
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
    0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
}

fn centroid(f: &[[f32; 3]], tris: &[[u32; 3]]) -> [f32; 2] {
    let (mut x, mut z, mut w) = (0.0, 0.0, 0.0);
    for t in tris {
        let (p, a) = (tri_centre(f, t), area(f, t));
        x += p[0] * a;
        z += p[2] * a;
        w += a;
    }
    if w > 0.0 { [x / w, z / w] } else { [0.0, 0.0] }
}

fn frame_histogram(f: &[[f32; 3]], tris: &[[u32; 3]], colours: &[[u8; 3]], scale: (f32, f32, f32)) -> FrameHistogram {
    let centre = centroid(f, tris);
    let mut acc: std::collections::BTreeMap<(u16, u16, u8), f32> = std::collections::BTreeMap::new();
    let mut profile = [0f32; FINE];
    for (t, col) in tris.iter().zip(colours) {
        let a = area(f, t);
        if a <= 0.0 {
            continue;
        }
        let p = tri_centre(f, t);
        let (dx, dz) = (p[0] - centre[0], p[2] - centre[1]);
        let r = (((dx * dx + dz * dz).sqrt() / scale.0) as usize).min(RADIAL - 1);
        let h = (((p[1] - scale.2) / scale.1).max(0.0) as usize).min(HEIGHT - 1);
        let ang = dz.atan2(dx).rem_euclid(std::f32::consts::TAU);
        let fine = ((ang / std::f32::consts::TAU * FINE as f32) as usize).min(FINE - 1);
        let c = col.map(|x| (usize::from(x) * LEVELS / 256) as u8);
        let colour = (c[0] as usize * LEVELS + c[1] as usize) * LEVELS + c[2] as usize;
        *acc.entry(((r * HEIGHT + h) as u16, fine as u16, colour as u8)).or_default() += a;
        profile[fine] += a;
    }
    let total: f32 = acc.values().sum::<f32>().max(1e-12);
    for p in &mut profile {
        *p /= total;
    }
    FrameHistogram { fine: acc.into_iter().map(|((s, a, c), m)| (s, a, c, m / total)).collect(), profile, centre }
}

/// Coarse histogram of a frame rotated by `shift` fine steps: (bin, mass), bins sorted.
fn coarse(h: &FrameHistogram, shift: usize) -> Vec<(u32, f64)> {
    let mut acc: std::collections::BTreeMap<u32, f64> = std::collections::BTreeMap::new();
    for &(s, a, c, m) in &h.fine {
        let ang = ((a as usize + shift) % FINE) / (FINE / ANGLE);
        let bin = ((u32::from(s) * ANGLE as u32 + ang as u32) << 8) | u32::from(c);
        *acc.entry(bin).or_default() += f64::from(m);
    }
    acc.into_iter().collect()
}

/// Centre of a coarse bin in the ground-distance space: (x, y, z) metres and scaled colour.
fn bin_point(bin: u32, scale: (f32, f32, f32)) -> [f32; 6] {
    let colour = (bin & 0xff) as usize;
    let spatial = (bin >> 8) as usize;
    let ang = spatial % ANGLE;
    let rh = spatial / ANGLE;
    let (r, h) = (rh / HEIGHT, rh % HEIGHT);
    let rad = (r as f32 + 0.5) * scale.0;
    let phi = (ang as f32 + 0.5) / ANGLE as f32 * std::f32::consts::TAU;
    let level = |k: usize| (k as f32 + 0.5) / LEVELS as f32 * COLOUR_SCALE;
    [
        rad * phi.cos(),
        (h as f32 + 0.5) * scale.1,
        rad * phi.sin(),
        level(colour / (LEVELS * LEVELS)),
        level((colour / LEVELS) % LEVELS),
        level(colour % LEVELS),
    ]
}

fn histogram_emd(a: &[(u32, f64)], b: &[(u32, f64)], scale: (f32, f32, f32)) -> f64 {
    let pa: Vec<[f32; 6]> = a.iter().map(|x| bin_point(x.0, scale)).collect();
    let pb: Vec<[f32; 6]> = b.iter().map(|x| bin_point(x.0, scale)).collect();
    let mut cost = Vec::with_capacity(a.len() * b.len());
    for p in &pa {
        for q in &pb {
            cost.push(f64::from((0..6).map(|k| (p[k] - q[k]).powi(2)).sum::<f32>().sqrt()));
        }
    }
    let ma: Vec<f64> = a.iter().map(|x| x.1).collect();
    let mb: Vec<f64> = b.iter().map(|x| x.1).collect();
    emd(&ma, &mb, &cost)
}

/// The fine shift of `b` whose angular profile best matches `a`'s.
fn best_shift(a: &FrameHistogram, b: &FrameHistogram) -> usize {
    (0..FINE)
        .map(|s| ((0..FINE).map(|k| (a.profile[k] - b.profile[(k + FINE - s) % FINE]).abs()).sum::<f32>(), s))
        .min_by(|x, y| x.0.total_cmp(&y.0))
        .map_or(0, |x| x.1)
}

/// Eq. 1 for two frames: the EMD at the best rotation, and that rotation's shift.
pub fn distance(a: &FrameHistogram, b: &FrameHistogram, scale: (f32, f32, f32)) -> (f32, usize) {
    let s = best_shift(a, b);
    (histogram_emd(&coarse(a, 0), &coarse(b, s), scale) as f32, s)
}

fn grid(n: usize, stride: usize) -> Vec<usize> {
    let mut g: Vec<usize> = (0..n).step_by(stride).collect();
    if g.last() != Some(&(n - 1)) {
        g.push(n - 1);
    }
    g
}

/// `matrix[i * nb + j]`, exact on a grid of frames and interpolated between.
pub fn matrix(a: &HistogramFeatures, b: &HistogramFeatures) -> Vec<f32> {
    let (na, nb) = (a.frames.len(), b.frames.len());
    let stride = ((na * nb) as f64 / PAIR_BUDGET as f64).sqrt().ceil().max(1.0) as usize;
    let (gi, gj) = (grid(na, stride), grid(nb, stride));
    let exact: Vec<Vec<f32>> =
        gi.par_iter().map(|&i| gj.iter().map(|&j| distance(&a.frames[i], &b.frames[j], a.scale).0).collect()).collect();
    let locate = |g: &[usize], x: usize| -> (usize, f32) {
        let k = g.partition_point(|&v| v <= x).saturating_sub(1).min(g.len().saturating_sub(2));
        if g.len() < 2 {
            return (0, 0.0);
        }
        (k, (x - g[k]) as f32 / (g[k + 1] - g[k]) as f32)
    };
    let mut out = vec![0f32; na * nb];
    for i in 0..na {
        let (ki, ti) = locate(&gi, i);
        for j in 0..nb {
            let (kj, tj) = locate(&gj, j);
            let at = |r: usize, c: usize| exact[r.min(gi.len() - 1)][c.min(gj.len() - 1)];
            let top = at(ki, kj) + (at(ki, kj + 1) - at(ki, kj)) * tj;
            let bottom = at(ki + 1, kj) + (at(ki + 1, kj + 1) - at(ki + 1, kj)) * tj;
            out[i * nb + j] = top + (bottom - top) * ti;
        }
    }
    out
}

/// Yaw and floor offset drawing frame `fb` of the target in the place of frame `fa`.
pub fn alignment(a: &HistogramFeatures, fa: usize, b: &HistogramFeatures, fb: usize) -> (f32, [f32; 2]) {
    let (_, shift) = distance(&a.frames[fa], &b.frames[fb], a.scale);
    let yaw = shift as f32 / FINE as f32 * std::f32::consts::TAU;
    let (ca, cb) = (a.frames[fa].centre, b.frames[fb].centre);
    let (s, c) = yaw.sin_cos();
    (yaw, [ca[0] - (cb[0] * c - cb[1] * s), ca[1] - (cb[0] * s + cb[1] * c)])
}
