//! The texture atlas as the mesh samples it: which texels drawing can reach (`Coverage`), the
//! padding of the rest (gutters filled from the covered texels, so that chroma subsampling,
//! block transforms and bilinear filtering never mix background into the surface), and errors
//! measured over the covered texels only, as a visitor sees them.
//!
//! A texel is covered when its centre lies in a triangle's UV footprint or a triangle's corner
//! lies in it, dilated by one texel: a bilinear sample anywhere on the surface reads only
//! covered texels.

use image::RgbImage;
use surfcast_protocol::topology::{Topology, UV_SCALE};

/// Which texels of a `width x height` atlas drawing the mesh samples, and the order in which
/// padding fills the others.
#[derive(Debug, Clone)]
pub struct Coverage {
    width: u32,
    height: u32,
    sampled: Vec<bool>,
    fill: FillPlan,
}

impl Coverage {
    /// The coverage of `topology`'s UVs in an atlas of `width x height` texels.
    pub fn of(topology: &Topology, width: u32, height: u32) -> Self {
        let (w, h) = (width.max(1), height.max(1));
        let mut inside = vec![false; (w * h) as usize];
        let px = |v: u32| {
            let uv = topology.uvs.get(v as usize).copied().unwrap_or([0, 0]);
            (f64::from(uv[0]) / f64::from(UV_SCALE) * f64::from(w), f64::from(uv[1]) / f64::from(UV_SCALE) * f64::from(h))
        };
        for t in &topology.triangles {
            let corners = t.map(px);
            raster(corners, w, h, |x, y, _| inside[(y * w + x) as usize] = true);
            // Slivers thinner than a texel cover no centre: their corners' texels at least.
            for (x, y) in corners {
                let (x, y) = ((x.max(0.0) as u32).min(w - 1), (y.max(0.0) as u32).min(h - 1));
                inside[(y * w + x) as usize] = true;
            }
        }
        // One texel more for the bilinear filter's footprint.
        let mut sampled = inside.clone();
        for (i, _) in inside.iter().enumerate().filter(|(_, c)| **c) {
            for j in neighbours(i, w, h) {
                sampled[j] = true;
            }
        }
        if !sampled.contains(&true) {
            // No surface at all (no triangles): the whole atlas counts, nothing is padded.
            sampled.iter_mut().for_each(|s| *s = true);
        }
        let fill = FillPlan::new(&sampled, w, h);
        Self { width: w, height: h, sampled, fill }
    }

    pub fn dimensions(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Per texel, row-major: drawing samples it.
    pub fn sampled(&self) -> &[bool] {
        &self.sampled
    }

    /// The share of the atlas drawing samples.
    pub fn fraction(&self) -> f64 {
        self.sampled.iter().filter(|&&s| s).count() as f64 / self.sampled.len().max(1) as f64
    }

    /// Fills every texel drawing does not sample from the covered ones (ring by ring outward,
    /// each the mean of its already known 8-neighbours). Covered texels are left as they are.
    /// An image of another size is left alone.
    pub fn pad(&self, img: &mut RgbImage) {
        if img.dimensions() == (self.width, self.height) {
            self.fill.apply(img);
        }
    }

    /// Sum of squared differences over every channel of the covered texels, and their count of
    /// samples. `a` and `b` are packed RGB of this coverage's size.
    pub fn squared_error(&self, a: &[u8], b: &[u8]) -> (f64, u64) {
        let mut sse = 0.0;
        let mut n = 0u64;
        for ((pa, pb), _) in a.chunks_exact(3).zip(b.chunks_exact(3)).zip(&self.sampled).filter(|(_, s)| **s) {
            sse += pa.iter().zip(pb).map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2)).sum::<f64>();
            n += 3;
        }
        (sse, n)
    }
}

/// The 8-neighbours of texel `i` inside a `w x h` grid.
fn neighbours(i: usize, w: u32, h: u32) -> impl Iterator<Item = usize> {
    let (w, h) = (i64::from(w), i64::from(h));
    let (x, y) = (i as i64 % w, i as i64 / w);
    (-1..=1)
        .flat_map(move |dy| (-1..=1).map(move |dx| (x + dx, y + dy)))
        .filter(move |&(nx, ny)| (nx, ny) != (x, y) && nx >= 0 && ny >= 0 && nx < w && ny < h)
        .map(move |(nx, ny)| (ny * w + nx) as usize)
}

/// The order in which unknown texels are filled, breadth first from the known ones, and for
/// each the neighbours (known, or filled in an earlier ring) whose mean it takes. Made once per
/// mask, applied to every frame.
#[derive(Debug, Clone, Default)]
pub(crate) struct FillPlan {
    /// (texel, how many sources in `sources`), in filling order.
    order: Vec<(u32, u8)>,
    sources: Vec<u32>,
    /// Nothing is known: every texel is mid-grey.
    blank: bool,
}

impl FillPlan {
    pub(crate) fn new(known: &[bool], w: u32, h: u32) -> Self {
        let mut done: Vec<bool> = known.to_vec();
        if !done.contains(&true) {
            return Self { blank: true, ..Self::default() };
        }
        let mut plan = Self::default();
        let mut frontier: Vec<usize> = (0..done.len()).filter(|&i| !done[i] && neighbours(i, w, h).any(|j| done[j])).collect();
        while !frontier.is_empty() {
            let ring: Vec<(usize, Vec<u32>)> = frontier
                .iter()
                .map(|&i| (i, neighbours(i, w, h).filter(|&j| done[j]).map(|j| j as u32).collect::<Vec<u32>>()))
                .filter(|(i, from)| !from.is_empty() && !done[*i])
                .collect();
            for (i, from) in &ring {
                done[*i] = true;
                plan.order.push((*i as u32, from.len() as u8));
                plan.sources.extend_from_slice(from);
            }
            let mut next: Vec<usize> = ring.iter().flat_map(|(i, _)| neighbours(*i, w, h)).filter(|&j| !done[j]).collect();
            next.sort_unstable();
            next.dedup();
            frontier = next;
        }
        plan
    }

    pub(crate) fn apply(&self, img: &mut RgbImage) {
        if self.blank {
            img.pixels_mut().for_each(|p| p.0 = [128; 3]);
            return;
        }
        let raw: &mut [u8] = img;
        let mut k = 0;
        for &(texel, count) in &self.order {
            let mut sum = [0u32; 3];
            for &s in &self.sources[k..k + usize::from(count)] {
                let p = s as usize * 3;
                for c in 0..3 {
                    sum[c] += u32::from(raw[p + c]);
                }
            }
            k += usize::from(count);
            let t = texel as usize * 3;
            let n = u32::from(count);
            for c in 0..3 {
                raw[t + c] = ((sum[c] + n / 2) / n) as u8;
            }
        }
    }
}

/// Calls `f(x, y, [b0, b1, b2])` for every pixel centre (x + 0.5, y + 0.5) inside the triangle
/// `v` (pixel coordinates), within `w` x `h`.
pub(crate) fn raster(v: [(f64, f64); 3], w: u32, h: u32, mut f: impl FnMut(u32, u32, [f64; 3])) {
    let area = (v[1].0 - v[0].0) * (v[2].1 - v[0].1) - (v[2].0 - v[0].0) * (v[1].1 - v[0].1);
    if area.abs() < 1e-12 || !area.is_finite() {
        return;
    }
    let lo_x = v.iter().map(|p| p.0).fold(f64::MAX, f64::min).floor().max(0.0) as u32;
    let hi_x = (v.iter().map(|p| p.0).fold(f64::MIN, f64::max).ceil().min(f64::from(w))) as u32;
    let lo_y = v.iter().map(|p| p.1).fold(f64::MAX, f64::min).floor().max(0.0) as u32;
    let hi_y = (v.iter().map(|p| p.1).fold(f64::MIN, f64::max).ceil().min(f64::from(h))) as u32;
    for y in lo_y..hi_y {
        for x in lo_x..hi_x {
            let (px, py) = (f64::from(x) + 0.5, f64::from(y) + 0.5);
            let e = |a: (f64, f64), b: (f64, f64)| ((b.0 - a.0) * (py - a.1) - (px - a.0) * (b.1 - a.1)) / area;
            let b = [e(v[1], v[2]), e(v[2], v[0]), e(v[0], v[1])];
            // Inclusive edges with a hair of slack, so that shared edges leave no cracks.
            if b.iter().all(|&x| x >= -1e-9) {
                f(x, y, b);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One triangle over the top-left half of the atlas (u + v <= 1/2).
    fn corner_triangle() -> Topology {
        let half = (UV_SCALE / 2.0) as u16;
        Topology {
            positions: 3,
            position_of: vec![0, 1, 2],
            uvs: vec![[0, 0], [half, 0], [0, half]],
            triangles: vec![[0, 1, 2]],
            rest_pose: None,
        }
    }

    #[test]
    fn coverage_is_the_footprint_dilated_by_one_texel() {
        let c = Coverage::of(&corner_triangle(), 16, 16);
        let at = |x: u32, y: u32| c.sampled()[(y * 16 + x) as usize];
        assert!(at(0, 0) && at(3, 3) && at(7, 0));
        // Texel (8, 0) borders the footprint (dilation); (9, 0) and the far corner do not.
        assert!(at(8, 0));
        assert!(!at(9, 0) && !at(15, 15) && !at(8, 8));
        assert!(c.fraction() > 0.1 && c.fraction() < 0.25, "{}", c.fraction());
    }

    #[test]
    fn padding_keeps_covered_texels_and_extends_their_colours() {
        let c = Coverage::of(&corner_triangle(), 16, 16);
        // Red and green on the surface; blue only where no triangle reaches (x + y >= 12).
        let mut img = RgbImage::from_fn(16, 16, |x, y| {
            image::Rgb(if x + y >= 12 {
                [0, 0, 255]
            } else if x < 4 {
                [200, 10, 10]
            } else {
                [10, 200, 10]
            })
        });
        let before = img.clone();
        c.pad(&mut img);
        for (i, s) in c.sampled().iter().enumerate() {
            let (x, y) = (i as u32 % 16, i as u32 / 16);
            if *s {
                assert_eq!(img.get_pixel(x, y), before.get_pixel(x, y));
            }
        }
        // The far corner takes colours of the surface, none of the background's blue.
        assert!(img.get_pixel(15, 15).0[2] < 20, "{:?}", img.get_pixel(15, 15));
        // Left gutter rows continue the surface's red.
        assert!(img.get_pixel(0, 15).0[0] > 150, "{:?}", img.get_pixel(0, 15));
    }

    #[test]
    fn error_counts_only_covered_texels() {
        let c = Coverage::of(&corner_triangle(), 16, 16);
        let a = vec![100u8; 16 * 16 * 3];
        let mut b = a.clone();
        let far = (15 * 16 + 15) * 3;
        b[far] = 0;
        assert_eq!(c.squared_error(&a, &b).0, 0.0);
        b[0] = 90;
        let (sse, n) = c.squared_error(&a, &b);
        assert_eq!(sse, 100.0);
        assert_eq!(n, 3 * c.sampled().iter().filter(|&&s| s).count() as u64);
    }
}
