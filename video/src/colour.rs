//! BT.709 YCbCr at full range, 8 bits: the conversion the encoder applies and its inverse, which
//! the native decoder applies and which a browser applies to the stream's signalled colour.

use crate::Chroma;

const KR: f32 = 0.2126;
const KB: f32 = 0.0722;
const KG: f32 = 1.0 - KR - KB;

fn clamp(v: f32) -> u8 {
    v.round().clamp(0.0, 255.0) as u8
}

/// The three planes of packed RGB (`width * height * 3` bytes); chroma planes are
/// `ceil(width / 2) x ceil(height / 2)` for 4:2:0 (each sample the mean of its 2x2 block).
pub fn rgb_to_ycbcr(rgb: &[u8], width: usize, height: usize, chroma: Chroma) -> [Vec<u8>; 3] {
    let n = width * height;
    let mut y = vec![0u8; n];
    let mut cb = vec![0f32; n];
    let mut cr = vec![0f32; n];
    for (i, p) in rgb.chunks_exact(3).take(n).enumerate() {
        let (r, g, b) = (f32::from(p[0]), f32::from(p[1]), f32::from(p[2]));
        let l = KR * r + KG * g + KB * b;
        y[i] = clamp(l);
        cb[i] = (b - l) / (2.0 * (1.0 - KB)) + 128.0;
        cr[i] = (r - l) / (2.0 * (1.0 - KR)) + 128.0;
    }
    match chroma {
        Chroma::Yuv444 => [y, cb.into_iter().map(clamp).collect(), cr.into_iter().map(clamp).collect()],
        Chroma::Yuv420 => {
            let (cw, ch) = (width.div_ceil(2), height.div_ceil(2));
            let half = |plane: &[f32]| -> Vec<u8> {
                let mut out = Vec::with_capacity(cw * ch);
                for j in 0..ch {
                    for i in 0..cw {
                        let (mut sum, mut count) = (0.0, 0.0);
                        for (x, yy) in [(2 * i, 2 * j), (2 * i + 1, 2 * j), (2 * i, 2 * j + 1), (2 * i + 1, 2 * j + 1)] {
                            if x < width && yy < height {
                                sum += plane[yy * width + x];
                                count += 1.0;
                            }
                        }
                        out.push(clamp(sum / count));
                    }
                }
                out
            };
            [y, half(&cb), half(&cr)]
        }
    }
}

/// Packed RGB from three planes with their strides. 4:2:0 chroma is upsampled bilinearly, each
/// chroma sample at the centre of its 2x2 block of luma (where [`rgb_to_ycbcr`] puts it), as a
/// GPU samples a chroma plane: this is the picture a visitor sees.
pub fn ycbcr_to_rgb(planes: [&[u8]; 3], strides: [usize; 3], width: usize, height: usize, chroma: Chroma) -> Vec<u8> {
    let mut out = Vec::with_capacity(width * height * 3);
    // For 4:2:0, per luma column: the two chroma columns it lies between and the second's
    // weight (chroma sample i sits at luma coordinate 2i + 0.5, so luma x at chroma x/2 - 0.25).
    let (cw, ch) = (width.div_ceil(2).max(1), height.div_ceil(2).max(1));
    let taps = |i: usize, n: usize| -> (usize, usize, f32) {
        let c = i as f32 / 2.0 - 0.25;
        let lo = c.floor();
        let t = c - lo;
        let a = (lo.max(0.0) as usize).min(n - 1);
        let b = ((lo + 1.0).max(0.0) as usize).min(n - 1);
        (a, b, t)
    };
    let columns: Vec<(usize, usize, f32)> = (0..width).map(|i| taps(i, cw)).collect();
    for j in 0..height {
        let yr = j * strides[0];
        let (r0, r1, ty) = match chroma {
            Chroma::Yuv444 => (j, j, 0.0),
            Chroma::Yuv420 => taps(j, ch),
        };
        for i in 0..width {
            let l = f32::from(planes[0][yr + i]);
            let sample = |p: usize| -> f32 {
                let plane = planes[p];
                let s = strides[p];
                match chroma {
                    Chroma::Yuv444 => f32::from(plane[j * s + i]),
                    Chroma::Yuv420 => {
                        let (c0, c1, tx) = columns[i];
                        let top = f32::from(plane[r0 * s + c0]) * (1.0 - tx) + f32::from(plane[r0 * s + c1]) * tx;
                        let bottom = f32::from(plane[r1 * s + c0]) * (1.0 - tx) + f32::from(plane[r1 * s + c1]) * tx;
                        top * (1.0 - ty) + bottom * ty
                    }
                }
            };
            let u = sample(1) - 128.0;
            let v = sample(2) - 128.0;
            let r = l + 2.0 * (1.0 - KR) * v;
            let b = l + 2.0 * (1.0 - KB) * u;
            let g = (l - KR * r - KB * b) / KG;
            out.extend_from_slice(&[clamp(r), clamp(g), clamp(b)]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_range_round_trip_is_within_rounding() {
        let (w, h) = (7, 5);
        let rgb: Vec<u8> = (0..w * h * 3).map(|i| (i * 37 % 256) as u8).collect();
        let p = rgb_to_ycbcr(&rgb, w, h, Chroma::Yuv444);
        let back = ycbcr_to_rgb([&p[0], &p[1], &p[2]], [w, w, w], w, h, Chroma::Yuv444);
        let worst = rgb.iter().zip(&back).map(|(&a, &b)| (i32::from(a) - i32::from(b)).abs()).max().unwrap();
        assert!(worst <= 2, "{worst}");
        let q = rgb_to_ycbcr(&rgb, w, h, Chroma::Yuv420);
        assert_eq!((q[0].len(), q[1].len(), q[2].len()), (35, 12, 12));
        // A flat colour survives subsampling.
        let flat: Vec<u8> = [200u8, 40, 90].repeat(w * h);
        let q = rgb_to_ycbcr(&flat, w, h, Chroma::Yuv420);
        let back = ycbcr_to_rgb([&q[0], &q[1], &q[2]], [w, 4, 4], w, h, Chroma::Yuv420);
        assert!(flat.iter().zip(&back).all(|(&a, &b)| (i32::from(a) - i32::from(b)).abs() <= 2));
    }

    #[test]
    fn chroma_420_is_upsampled_bilinearly_between_block_centres() {
        // Two chroma columns, 100 and 200: luma column 1 lies a quarter of the way from the
        // first sample to the second, column 2 three quarters; the outer columns clamp.
        let (w, h) = (4, 2);
        let y = vec![128u8; w * h];
        let cb = vec![100u8, 200];
        let cr = vec![128u8, 128];
        let rgb = ycbcr_to_rgb([&y, &cb, &cr], [w, 2, 2], w, h, Chroma::Yuv420);
        let blue: Vec<f32> = (0..w).map(|i| f32::from(rgb[i * 3 + 2])).collect();
        let expect = |c: f32| 128.0 + 2.0 * (1.0 - KB) * (c - 128.0);
        for (i, c) in [100.0, 125.0, 175.0, 200.0].into_iter().enumerate() {
            assert!((blue[i] - expect(c).clamp(0.0, 255.0)).abs() <= 1.0, "column {i}: {} against {}", blue[i], expect(c));
        }
    }
}
