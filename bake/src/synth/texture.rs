//! Synthetic textures: an atlas with cloth patterns (plaid shirt, twill trousers, knit sleeves),
//! skin with a face, and shoes, made once per character; each frame then gets lighting that
//! follows the pose and folds that drift with time, as a captured texture would.

use glam::Vec3;
use image::RgbImage;

use super::body::{Material, Mesh, Part};
use surfcast_rng::Rng;

/// Colours of one character's clothes and skin.
#[derive(Debug, Clone, Copy)]
pub struct Palette {
    pub shirt: [f32; 3],
    pub stripe: [f32; 3],
    pub trousers: [f32; 3],
    pub skin: [f32; 3],
    pub hair: [f32; 3],
    pub shoe: [f32; 3],
}

/// The per-character part of the texture: base colours, and which part each texel belongs to.
#[derive(Debug)]
pub struct Atlas {
    pub size: u32,
    pub base: Vec<[f32; 3]>,
    /// Index of the part each texel belongs to, or u8::MAX for unused atlas space.
    pub part: Vec<u8>,
}

fn hash2(x: i32, y: i32, seed: u32) -> f32 {
    let mut h = (x as u32).wrapping_mul(0x8da6_b343) ^ (y as u32).wrapping_mul(0xd816_3841) ^ seed.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 13;
    h = h.wrapping_mul(0x5bd1_e995);
    h ^= h >> 15;
    (h & 0xffff) as f32 / 65535.0
}

/// Smooth value noise in 0..1 at the given cell size in texels.
fn noise(x: f32, y: f32, cell: f32, seed: u32) -> f32 {
    let (fx, fy) = (x / cell, y / cell);
    let (ix, iy) = (fx.floor() as i32, fy.floor() as i32);
    let (tx, ty) = (fx - ix as f32, fy - iy as f32);
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    let a = hash2(ix, iy, seed) + (hash2(ix + 1, iy, seed) - hash2(ix, iy, seed)) * sx;
    let b = hash2(ix, iy + 1, seed) + (hash2(ix + 1, iy + 1, seed) - hash2(ix, iy + 1, seed)) * sx;
    a + (b - a) * sy
}

/// A band of width `w` repeating every `period`, with soft edges (0..1).
fn band(x: f32, period: f32, w: f32) -> f32 {
    let m = x.rem_euclid(period);
    let d = (m - w * 0.5).abs() - w * 0.5;
    (0.5 - d).clamp(0.0, 1.0)
}

pub fn atlas(size: u32, parts: &[Part], palette: &Palette, seed: u64) -> Atlas {
    let n = (size * size) as usize;
    let mut base = vec![[0.16f32, 0.17, 0.19]; n];
    let mut part = vec![u8::MAX; n];
    let seed32 = (Rng::new(seed).next_u64() & 0xffff_ffff) as u32;
    let px = size as f32 / 1024.0; // pattern scale: the same look at every atlas size
    for (pi, p) in parts.iter().enumerate() {
        let x0 = (p.rect.x * size as f32) as u32;
        let y0 = (p.rect.y * size as f32) as u32;
        let x1 = ((p.rect.x + p.rect.w) * size as f32) as u32;
        let y1 = ((p.rect.y + p.rect.h) * size as f32) as u32;
        for y in y0..y1.min(size) {
            for x in x0..x1.min(size) {
                let (fx, fy) = (x as f32 / px, y as f32 / px);
                // Position inside the part: u around the tube, v from its end (0) to start (1).
                let u = (x - x0) as f32 / (x1 - x0).max(1) as f32;
                let v = (y - y0) as f32 / (y1 - y0).max(1) as f32;
                let grain = 0.06 * (noise(fx, fy, 3.0, seed32) - 0.5) + 0.08 * (noise(fx, fy, 40.0, seed32 ^ 7) - 0.5);
                let c = match p.material {
                    Material::Torso if v > 0.62 => trousers(fx, fy, palette, grain),
                    Material::Torso if v > 0.58 => [0.12, 0.08, 0.05], // belt
                    Material::Torso => plaid(fx, fy, palette, grain),
                    Material::Sleeve => knit(fx, fy, palette.shirt, grain),
                    Material::Trousers => trousers(fx, fy, palette, grain),
                    Material::Shoe => {
                        let stitch = band(fx + fy * 0.3, 24.0, 2.0) * 0.25;
                        mul(palette.shoe, 1.0 + grain - stitch)
                    }
                    Material::Arm => skin(palette, grain * 0.5),
                    Material::Head => head(u, v, palette, grain),
                };
                let i = (y * size + x) as usize;
                base[i] = c;
                part[i] = pi as u8;
            }
        }
    }
    Atlas { size, base, part }
}

fn mul(c: [f32; 3], k: f32) -> [f32; 3] {
    c.map(|x| x * k)
}

fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [0, 1, 2].map(|i| a[i] + (b[i] - a[i]) * t)
}

fn plaid(x: f32, y: f32, pal: &Palette, grain: f32) -> [f32; 3] {
    let s = band(x, 64.0, 10.0).max(band(y, 64.0, 10.0) * 0.85);
    let thin = band(x + 32.0, 64.0, 3.0).max(band(y + 32.0, 64.0, 3.0)) * 0.5;
    let weave = 0.04 * ((x * 1.3).sin() * (y * 1.3).sin());
    let c = mix(pal.shirt, pal.stripe, s);
    mul(mix(c, [0.9, 0.9, 0.85], thin * 0.4), 1.0 + grain + weave)
}

fn trousers(x: f32, y: f32, pal: &Palette, grain: f32) -> [f32; 3] {
    let twill = band(x + y, 7.0, 2.5) * 0.12;
    mul(pal.trousers, 1.0 + grain - twill)
}

fn knit(x: f32, y: f32, c: [f32; 3], grain: f32) -> [f32; 3] {
    let rib = band(x + 1.5 * (y * 0.7).sin(), 9.0, 4.0) * 0.1;
    mul(c, 0.95 + grain - rib)
}

fn skin(pal: &Palette, grain: f32) -> [f32; 3] {
    mul(pal.skin, 1.0 + grain)
}

fn head(u: f32, v: f32, pal: &Palette, grain: f32) -> [f32; 3] {
    // The face looks along +z, which is u = 0.25 around the tube; v = 0 is the top.
    if v < 0.3 || (v < 0.55 && (u - 0.25).abs() > 0.2) {
        return mul(pal.hair, 1.0 + 2.0 * grain);
    }
    let mut c = skin(pal, grain * 0.5);
    let du = u - 0.25;
    for ex in [-0.06f32, 0.06] {
        let d = ((du - ex) / 0.03).powi(2) + ((v - 0.48) / 0.025).powi(2);
        if d < 1.0 {
            c = mix(c, [0.95, 0.95, 0.95], 1.0);
            if d < 0.35 {
                c = [0.2, 0.3, 0.45];
            }
        }
    }
    let mouth = ((du / 0.06).powi(2) + ((v - 0.66) / 0.012).powi(2)) < 1.0;
    if mouth {
        c = mix(c, [0.55, 0.2, 0.2], 0.8);
    }
    c
}

/// The texture of one frame: the atlas lit per part from the part's direction in this pose, with
/// folds that move over time.
pub fn frame(atlas: &Atlas, mesh: &Mesh, positions: &[Vec3], time: f32) -> RgbImage {
    let light = Vec3::new(0.4, 0.8, 0.45).normalize();
    // One light factor per part from the direction of its axis in this frame.
    let mut start = 0usize;
    let mut factors = Vec::with_capacity(mesh.parts.len());
    for p in &mesh.parts {
        let count = 2 + (p.segments * p.rings) as usize;
        let axis = (positions[start + count - 1] - positions[start]).normalize_or_zero();
        let side = axis.cross(Vec3::Y).length();
        factors.push(0.8 + 0.2 * axis.dot(light).abs() + 0.08 * side);
        start += count;
    }
    let size = atlas.size as usize;
    let px = atlas.size as f32 / 1024.0;
    let cols: Vec<f32> = (0..size).map(|x| (x as f32 / px * 0.05 + time * 1.7).sin()).collect();
    let rows: Vec<f32> = (0..size).map(|y| (y as f32 / px * 0.031 - time * 1.1).sin()).collect();
    let mut img = RgbImage::new(atlas.size, atlas.size);
    for (i, px_out) in img.as_mut().chunks_exact_mut(3).enumerate() {
        let (x, y) = (i % size, i / size);
        let part = atlas.part[i];
        let k = if part == u8::MAX { 1.0 } else { factors[part as usize] + 0.07 * cols[x] * rows[y] };
        let c = atlas.base[i];
        for a in 0..3 {
            px_out[a] = (c[a] * k * 255.0).clamp(0.0, 255.0) as u8;
        }
    }
    img
}
