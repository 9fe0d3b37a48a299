//! The renderer offscreen (`surfcast render`'s path): a frame of a baked synth character shows
//! the character where it stands and its shadow on the floor; a blend lies between its frames.
//! The pictures are kept under `target/screenshots/`.

use surfcast_play::still::{FrameRef, Still, StillOptions, render};

use crate::play::site;

fn still(motion: &str, frame: u32, blend: Option<(&str, u32, f32)>) -> Still {
    let dir = site().join("characters/dan");
    let o = StillOptions {
        frame: FrameRef { motion: motion.into(), frame },
        blend: blend.map(|(m, f, w)| (FrameRef { motion: m.into(), frame: f }, w)),
        width: 320,
        height: 240,
        level: 0,
        yaw: 0.0,
    };
    render(&dir, &o).expect("renders offscreen")
}

fn keep(s: &Still, name: &str) {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/screenshots");
    let _ = std::fs::create_dir_all(&dir);
    if let Some(img) = image::RgbaImage::from_raw(s.width, s.height, s.rgba.clone()) {
        let _ = img.save(dir.join(name));
    }
}

fn px(s: &Still, x: u32, y: u32) -> [i32; 3] {
    let i = ((y * s.width + x) * 4) as usize;
    [i32::from(s.rgba[i]), i32::from(s.rgba[i + 1]), i32::from(s.rgba[i + 2])]
}

/// Colourful pixels: the character's texture (the floor and the sky are grey-blue).
fn character_pixels(s: &Still) -> Vec<(u32, u32)> {
    let mut v = Vec::new();
    for y in 0..s.height {
        for x in 0..s.width {
            let [r, g, b] = px(s, x, y);
            if r.max(g).max(b) - r.min(g).min(b) > 60 {
                v.push((x, y));
            }
        }
    }
    v
}

#[test]
fn a_frame_shows_the_character_where_it_stands_and_its_shadow_on_the_floor() {
    let s = still("idle", 0, None);
    keep(&s, "render-dan-idle-0.png");
    let body = character_pixels(&s);
    assert!(body.len() > 500, "only {} character pixels", body.len());
    // It stands in the middle of the picture.
    let mean_x = body.iter().map(|p| f64::from(p.0)).sum::<f64>() / body.len() as f64;
    assert!((mean_x - f64::from(s.width) / 2.0).abs() < f64::from(s.width) / 8.0, "centre at x = {mean_x}");
    // The floor near its feet is darker in places (the shadow) than the open floor beside it.
    let feet = body.iter().map(|p| p.1).max().expect("pixels");
    let lum = |p: [i32; 3]| p[0] + p[1] + p[2];
    let row_band = (feet.saturating_sub(20)..(feet + 20).min(s.height - 1)).collect::<Vec<_>>();
    let grey = |p: [i32; 3]| p.iter().max().unwrap_or(&0) - p.iter().min().unwrap_or(&0) < 30;
    let mut near: Vec<i32> = Vec::new();
    for &y in &row_band {
        for x in s.width / 4..s.width * 3 / 4 {
            let p = px(&s, x, y);
            if grey(p) {
                near.push(lum(p));
            }
        }
    }
    near.sort();
    let darkest = near[near.len() / 50];
    let typical = near[near.len() / 2];
    assert!(f64::from(darkest) < f64::from(typical) * 0.8, "no shadow: darkest floor {darkest} against typical {typical}");
}

#[test]
fn a_blend_lies_between_its_two_frames() {
    let a = still("idle", 0, None);
    let b = still("jump_high", 4, None);
    let half = still("idle", 0, Some(("jump_high", 4, 0.5)));
    let full = still("idle", 0, Some(("jump_high", 4, 1.0)));
    keep(&half, "render-dan-blend.png");
    let diff = |x: &Still, y: &Still| x.rgba.iter().zip(&y.rgba).filter(|(p, q)| p.abs_diff(**q) > 24).count();
    assert!(diff(&a, &b) > 500, "the two frames differ");
    assert!(diff(&full, &b) < diff(&a, &b) / 20, "weight 1 draws the second frame");
    assert!(diff(&half, &a) > 100 && diff(&half, &b) > 100, "weight 0.5 is neither frame");
}
