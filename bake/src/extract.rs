//! Texture extraction from calibrated multi-view images (the paper's section 3.1.2). Per output
//! texel: its surface point and normal (the mesh rasterised in UV space), a depth test in every
//! camera (depth maps rendered from the mesh, with a small bias), the visible cameras sorted by
//! the angle between the normal and the direction to the camera, and the best N blended with
//! weights from those angles. Texels no camera sees are then filled from their neighbours, which
//! also dilates the texture across UV seams so that mip levels and JPEG blocks do not bleed
//! background into the surface.
//!
//! `render_view` is the inverse, for known answers: the textured mesh as a camera sees it.

use glam::{DVec3, Vec3};
use image::{Rgb, RgbImage};
use rayon::prelude::*;
use surfcast_protocol::topology::{Topology, UV_SCALE};

use crate::atlas::{FillPlan, raster};
use crate::cameras::Camera;

#[derive(Debug, Clone)]
pub struct Options {
    /// Output texture side in texels.
    pub size: u32,
    /// Cameras blended per texel (the best by angle).
    pub best: usize,
    /// Depth test slack: a point is visible when it lies at most `depth_bias_m + depth_bias *
    /// depth` behind the depth map.
    pub depth_bias: f64,
    pub depth_bias_m: f64,
}

impl Default for Options {
    fn default() -> Self {
        Self { size: 1024, best: 3, depth_bias: 0.01, depth_bias_m: 0.003 }
    }
}

/// A camera and what it saw in this frame.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    pub camera: &'a Camera,
    pub image: &'a RgbImage,
}

#[derive(Debug, Clone)]
pub struct Extracted {
    pub texture: RgbImage,
    /// Per texel (row-major): at least one camera saw it.
    pub seen: Vec<bool>,
}

fn world(topology: &Topology, p: &[[f32; 3]], v: u32) -> DVec3 {
    Vec3::from(p[topology.position_of[v as usize] as usize]).as_dvec3()
}

/// Calls `f(triangle, x, y, z, w)` for every pixel of `camera` that a triangle wholly in front
/// of it covers: `z` its depth there, `w` the perspective-correct weights of its corners.
fn raster_view(topology: &Topology, positions: &[[f32; 3]], camera: &Camera, mut f: impl FnMut(&[u32; 3], u32, u32, f64, [f64; 3])) {
    for t in &topology.triangles {
        let Some(pr) = t.map(|v| camera.project(world(topology, positions, v))).into_iter().collect::<Option<Vec<_>>>() else { continue };
        let inv = [1.0 / pr[0].2, 1.0 / pr[1].2, 1.0 / pr[2].2];
        raster([(pr[0].0, pr[0].1), (pr[1].0, pr[1].1), (pr[2].0, pr[2].1)], camera.width, camera.height, |x, y, b| {
            // 1/z is linear in screen space.
            let iz = b[0] * inv[0] + b[1] * inv[1] + b[2] * inv[2];
            f(t, x, y, 1.0 / iz, [b[0] * inv[0] / iz, b[1] * inv[1] / iz, b[2] * inv[2] / iz]);
        });
    }
}

/// The camera's depth map: per pixel the nearest depth of the mesh (infinity where empty).
pub fn depth_map(topology: &Topology, positions: &[[f32; 3]], camera: &Camera) -> Vec<f32> {
    let w = camera.width;
    let mut depth = vec![f32::INFINITY; (w * camera.height) as usize];
    raster_view(topology, positions, camera, |_, x, y, z, _| {
        let d = &mut depth[(y * w + x) as usize];
        *d = d.min(z as f32);
    });
    depth
}

fn uv_px(topology: &Topology, v: u32, size: u32) -> (f64, f64) {
    let uv = topology.uvs[v as usize];
    (f64::from(uv[0]) / f64::from(UV_SCALE) * f64::from(size), f64::from(uv[1]) / f64::from(UV_SCALE) * f64::from(size))
}

fn sample(img: &RgbImage, x: f64, y: f64) -> [f32; 3] {
    // Bilinear, pixel centres at half-integers, clamped at the border.
    let (w, h) = (img.width() as i64, img.height() as i64);
    let (fx, fy) = (x - 0.5, y - 0.5);
    let (x0, y0) = (fx.floor() as i64, fy.floor() as i64);
    let (tx, ty) = ((fx - x0 as f64) as f32, (fy - y0 as f64) as f32);
    let px = |x: i64, y: i64| img.get_pixel(x.clamp(0, w - 1) as u32, y.clamp(0, h - 1) as u32).0.map(f32::from);
    let (a, b, c, d) = (px(x0, y0), px(x0 + 1, y0), px(x0, y0 + 1), px(x0 + 1, y0 + 1));
    std::array::from_fn(|i| (a[i] * (1.0 - tx) + b[i] * tx) * (1.0 - ty) + (c[i] * (1.0 - tx) + d[i] * tx) * ty)
}

/// Extracts one frame's texture from the views of it.
pub fn extract(topology: &Topology, positions: &[[f32; 3]], views: &[View<'_>], o: &Options) -> Extracted {
    let size = o.size.max(1);
    let n = (size * size) as usize;
    // 1. Surface point and normal per texel. The angle test takes the triangle's own normal:
    //    normals smoothed across a sharp edge would face cameras that see only the edge.
    let mut surface: Vec<Option<(DVec3, DVec3)>> = vec![None; n];
    for t in &topology.triangles {
        let uv = t.map(|v| uv_px(topology, v, size));
        let p = t.map(|v| world(topology, positions, v));
        let normal = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
        raster(uv, size, size, |x, y, b| {
            let point = p[0] * b[0] + p[1] * b[1] + p[2] * b[2];
            surface[(y * size + x) as usize] = Some((point, normal));
        });
    }
    // 2. Depth maps.
    let depths: Vec<Vec<f32>> = views.par_iter().map(|v| depth_map(topology, positions, v.camera)).collect();
    let centres: Vec<DVec3> = views.iter().map(|v| v.camera.centre()).collect();
    // 3-4. Visible cameras by angle, the best blended.
    let best = o.best.max(1);
    let texels: Vec<Option<[f32; 3]>> = surface
        .par_iter()
        .map(|s| {
            let (point, normal) = (*s)?;
            let mut seen: Vec<(f64, [f32; 3])> = Vec::new();
            for (k, v) in views.iter().enumerate() {
                let Some((x, y, z)) = v.camera.project(point) else { continue };
                let (w, h) = (v.camera.width, v.camera.height);
                if !(x >= 0.0 && y >= 0.0 && x < f64::from(w) && y < f64::from(h)) {
                    continue;
                }
                // Visible in every pixel the sample blends (so not on a silhouette, where
                // the background or a nearer surface would mix in).
                let (fx, fy) = ((x - 0.5).floor().max(0.0) as u32, (y - 0.5).floor().max(0.0) as u32);
                let taps = [(fx, fy), (fx + 1, fy), (fx, fy + 1), (fx + 1, fy + 1)];
                if taps.iter().any(|&(tx, ty)| {
                    let d = f64::from(depths[k][(ty.min(h - 1) * w + tx.min(w - 1)) as usize]);
                    (z - d).abs() > o.depth_bias_m + o.depth_bias * z
                }) {
                    continue;
                }
                let cos = normal.dot((centres[k] - point).normalize_or_zero());
                if cos <= 0.1 {
                    continue;
                }
                seen.push((cos, sample(v.image, x, y)));
            }
            if seen.is_empty() {
                return None;
            }
            seen.sort_by(|a, b| b.0.total_cmp(&a.0));
            seen.truncate(best);
            let total: f64 = seen.iter().map(|s| s.0).sum();
            Some(std::array::from_fn(|i| seen.iter().map(|s| s.0 * f64::from(s.1[i])).sum::<f64>() as f32 / total as f32))
        })
        .collect();
    let seen: Vec<bool> = texels.iter().map(Option::is_some).collect();
    // 5. Fill from neighbours, breadth first from what was seen.
    let mut texture = RgbImage::new(size, size);
    for (i, c) in texels.iter().enumerate() {
        if let Some(c) = c {
            texture.put_pixel(i as u32 % size, i as u32 / size, Rgb(c.map(|x| x.round().clamp(0.0, 255.0) as u8)));
        }
    }
    FillPlan::new(&seen, size, size).apply(&mut texture);
    Extracted { texture, seen }
}

/// The textured mesh as `camera` sees it (no lighting: the texture is the surface's colour as
/// captured), over `background`.
pub fn render_view(topology: &Topology, positions: &[[f32; 3]], texture: &RgbImage, camera: &Camera, background: [u8; 3]) -> RgbImage {
    let (w, h) = (camera.width, camera.height);
    let mut depth = vec![f64::INFINITY; (w * h) as usize];
    let mut out = RgbImage::from_pixel(w, h, Rgb(background));
    let (tw, th) = (f64::from(texture.width()), f64::from(texture.height()));
    let uvs: Vec<(f64, f64)> = (0..topology.uvs.len() as u32).map(|v| uv_px(topology, v, 1)).collect();
    raster_view(topology, positions, camera, |t, x, y, z, wt| {
        let i = (y * w + x) as usize;
        if z >= depth[i] {
            return;
        }
        depth[i] = z;
        // Perspective-correct UV.
        let uv = t.map(|v| uvs[v as usize]);
        let u = wt[0] * uv[0].0 + wt[1] * uv[1].0 + wt[2] * uv[2].0;
        let v = wt[0] * uv[0].1 + wt[1] * uv[1].1 + wt[2] * uv[2].1;
        let c = sample(texture, u * tw, v * th);
        out.put_pixel(x, y, Rgb(c.map(|x| x.round().clamp(0.0, 255.0) as u8)));
    });
    out
}

/// PSNR (dB) of `a` against `b` over the texels where `mask` holds.
pub fn psnr(a: &RgbImage, b: &RgbImage, mask: &[bool]) -> f64 {
    let (mut sum, mut n) = (0.0f64, 0usize);
    for (i, (pa, pb)) in a.pixels().zip(b.pixels()).enumerate() {
        if mask.get(i).copied().unwrap_or(false) {
            for k in 0..3 {
                let d = f64::from(pa.0[k]) - f64::from(pb.0[k]);
                sum += d * d;
            }
            n += 3;
        }
    }
    if n == 0 {
        return f64::NAN;
    }
    let mse = sum / n as f64;
    if mse == 0.0 { f64::INFINITY } else { 10.0 * (255.0 * 255.0 / mse).log10() }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An axis-aligned box from `lo` to `hi` whose six faces each own a cell of a 3x2 atlas in
    /// the UV square `[u0, u0 + du] x [0, 1]`, appended to the mesh.
    fn add_box(t: &mut Topology, p: &mut Vec<[f32; 3]>, lo: Vec3, hi: Vec3, u0: f32, du: f32) {
        let corner =
            |i: usize| [if i & 1 == 0 { lo.x } else { hi.x }, if i & 2 == 0 { lo.y } else { hi.y }, if i & 4 == 0 { lo.z } else { hi.z }];
        let base = p.len() as u32;
        p.extend((0..8).map(corner));
        // Faces as corner indices, counter-clockwise seen from outside.
        let faces = [[0, 4, 6, 2], [1, 3, 7, 5], [0, 1, 5, 4], [2, 6, 7, 3], [0, 2, 3, 1], [4, 5, 7, 6]];
        for (f, q) in faces.iter().enumerate() {
            let (cu, cv) = ((f % 3) as f32, (f / 3) as f32);
            let inset = 0.06;
            let uv = |a: f32, b: f32| {
                [
                    ((u0 + du * (cu + inset + a * (1.0 - 2.0 * inset)) / 3.0) * UV_SCALE) as u16,
                    (((cv + inset + b * (1.0 - 2.0 * inset)) / 2.0) * UV_SCALE) as u16,
                ]
            };
            let first = t.position_of.len() as u32;
            for (k, &c) in q.iter().enumerate() {
                t.position_of.push(base + c as u32);
                t.uvs.push(match k {
                    0 => uv(0.0, 0.0),
                    1 => uv(1.0, 0.0),
                    2 => uv(1.0, 1.0),
                    _ => uv(0.0, 1.0),
                });
            }
            t.triangles.push([first, first + 1, first + 2]);
            t.triangles.push([first, first + 2, first + 3]);
        }
        t.positions = p.len() as u32;
    }

    fn ring(n: usize, size: u32, radius: f64, height: f64) -> Vec<Camera> {
        (0..n)
            .map(|i| {
                let a = i as f64 / n as f64 * std::f64::consts::TAU + 0.3;
                Camera::look_at(
                    &format!("cam{i}.png"),
                    DVec3::new(radius * a.cos(), height, radius * a.sin()),
                    DVec3::new(0.0, 0.5, 0.0),
                    DVec3::Y,
                    size,
                    size,
                    0.9,
                )
            })
            .collect()
    }

    fn smooth_texture(size: u32) -> RgbImage {
        RgbImage::from_fn(size, size, |x, y| {
            let (u, v) = (f64::from(x) / f64::from(size), f64::from(y) / f64::from(size));
            Rgb([
                (128.0 + 90.0 * (u * 9.0).sin()) as u8,
                (128.0 + 90.0 * (v * 7.0).cos()) as u8,
                (100.0 + 80.0 * ((u + v) * 5.0).sin()) as u8,
            ])
        })
    }

    #[test]
    fn extraction_gives_back_the_texture_the_cameras_saw() {
        let mut t = Topology { positions: 0, position_of: Vec::new(), uvs: Vec::new(), triangles: Vec::new(), rest_pose: None };
        let mut p = Vec::new();
        add_box(&mut t, &mut p, Vec3::new(-0.4, 0.0, -0.3), Vec3::new(0.4, 1.0, 0.3), 0.0, 1.0);
        let texture = smooth_texture(128);
        let cams = ring(8, 256, 2.5, 1.6);
        let images: Vec<RgbImage> = cams.iter().map(|c| render_view(&t, &p, &texture, c, [20, 200, 20])).collect();
        let views: Vec<View<'_>> = cams.iter().zip(&images).map(|(camera, image)| View { camera, image }).collect();
        let e = extract(&t, &p, &views, &Options { size: 128, ..Options::default() });
        let seen = e.seen.iter().filter(|&&s| s).count();
        // Five of six faces face the ring (the bottom does not).
        assert!(seen > 128 * 128 / 6 * 5 * 7 / 10, "{seen} texels seen");
        let db = psnr(&e.texture, &texture, &e.seen);
        assert!(db >= 30.0, "PSNR {db:.1} dB over the texels seen");
        // The unseen bottom face was filled from its neighbours, not left black or green.
        assert!(e.texture.pixels().all(|px| px.0 != [0, 0, 0]));
    }

    #[test]
    fn a_camera_behind_another_surface_does_not_contribute() {
        // A red box, and a blue one in front of it as seen from one camera on +z.
        let mut t = Topology { positions: 0, position_of: Vec::new(), uvs: Vec::new(), triangles: Vec::new(), rest_pose: None };
        let mut p = Vec::new();
        add_box(&mut t, &mut p, Vec3::new(-0.5, 0.0, -0.5), Vec3::new(0.5, 1.0, 0.0), 0.0, 0.5);
        add_box(&mut t, &mut p, Vec3::new(-0.2, 0.3, 0.4), Vec3::new(0.2, 0.7, 0.6), 0.5, 0.5);
        let texture = RgbImage::from_fn(128, 128, |x, _| if x < 64 { Rgb([220, 30, 30]) } else { Rgb([30, 30, 220]) });
        let cam = Camera::look_at("front.png", DVec3::new(0.0, 0.5, 3.0), DVec3::new(0.0, 0.5, 0.0), DVec3::Y, 256, 256, 0.7);
        let image = render_view(&t, &p, &texture, &cam, [0, 0, 0]);
        // The blue box hides part of the red one in this view.
        assert!(image.pixels().any(|px| px.0 == [30, 30, 220]));
        let e = extract(&t, &p, &[View { camera: &cam, image: &image }], &Options { size: 128, best: 3, ..Options::default() });
        let mut red_seen = 0;
        for (i, px) in e.texture.pixels().enumerate() {
            let x = i as u32 % 128;
            if x < 64 && e.seen[i] {
                red_seen += 1;
                assert!(px.0[0] > px.0[2], "a texel of the red box took {:?} (the blue box in front)", px.0);
            }
        }
        assert!(red_seen > 500, "{red_seen} texels of the red box seen");
        // Without the depth test the hidden part would have been blue.
        let no_depth = Options { depth_bias: 1e9, depth_bias_m: 1e9, size: 128, best: 3 };
        let e = extract(&t, &p, &[View { camera: &cam, image: &image }], &no_depth);
        let blue = e.texture.pixels().enumerate().filter(|(i, px)| (*i as u32 % 128) < 64 && e.seen[*i] && px.0[2] > px.0[0]).count();
        assert!(blue > 50, "the test would catch a missing depth test ({blue} texels)");
    }
}
