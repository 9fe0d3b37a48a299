//! Phase alignment of the members of a parametric node, so that frames of equal phase can be
//! blended (walk and jog with their feet in step; a low and a high jump taking off together).
//!
//! The first member (lowest value) is the reference, with phase i/N (loops) or i/(N-1) (one-shot
//! motions). Another looping member gets the cyclic offset that best matches the reference at
//! equal phase; a one-shot member gets a dynamic time warp against the reference.

use crate::capture::CaptureMotion;

/// Phase of every frame of every member (see `Parametric::phase` in the protocol).
pub fn align(members: &[usize], motions: &[CaptureMotion], matrix: &dyn Fn(usize, usize) -> Vec<f32>) -> Vec<Vec<f32>> {
    let r = members[0];
    let nr = motions[r].frames.len();
    let ref_looping = motions[r].looping;
    let ref_phase = |i: usize| if ref_looping { i as f32 / nr as f32 } else { i as f32 / (nr.max(2) - 1) as f32 };
    let mut out = vec![(0..nr).map(ref_phase).collect::<Vec<f32>>()];
    for &m in &members[1..] {
        let nm = motions[m].frames.len();
        let c = matrix(r, m);
        let phase = if ref_looping && motions[m].looping {
            cyclic(&c, nr, nm)
        } else {
            warp(&c, nr, nm).into_iter().map(|i| ref_phase_from(i, nr, ref_looping)).collect()
        };
        out.push(phase);
    }
    out
}

fn ref_phase_from(x: f32, nr: usize, looping: bool) -> f32 {
    if looping { x / nr as f32 } else { x / (nr.max(2) - 1) as f32 }
}

/// Offset s such that frame (f - s) mod nm of the member has the phase of reference frame f*nr/nm.
fn cyclic(c: &[f32], nr: usize, nm: usize) -> Vec<f32> {
    let mut best = (f32::INFINITY, 0usize);
    for s in 0..nm {
        let cost: f32 = (0..nr).map(|i| c[i * nm + ((i * nm + nr / 2) / nr + s) % nm]).sum();
        if cost < best.0 {
            best = (cost, s);
        }
    }
    let s = best.1;
    (0..nm).map(|f| ((f + nm - s) % nm) as f32 / nm as f32).collect()
}

/// For each member frame, the (fractional) reference frame it matches along the cheapest
/// monotone path from (0, 0) to (nr - 1, nm - 1).
fn warp(c: &[f32], nr: usize, nm: usize) -> Vec<f32> {
    let mut acc = vec![f32::INFINITY; nr * nm];
    acc[0] = c[0];
    for i in 0..nr {
        for j in 0..nm {
            if i == 0 && j == 0 {
                continue;
            }
            let mut best = f32::INFINITY;
            if i > 0 {
                best = best.min(acc[(i - 1) * nm + j]);
            }
            if j > 0 {
                best = best.min(acc[i * nm + j - 1]);
            }
            if i > 0 && j > 0 {
                best = best.min(acc[(i - 1) * nm + j - 1]);
            }
            acc[i * nm + j] = best + c[i * nm + j];
        }
    }
    // Walk back, collecting the reference frames matched to each member frame.
    let mut matched: Vec<Vec<usize>> = vec![Vec::new(); nm];
    let (mut i, mut j) = (nr - 1, nm - 1);
    loop {
        matched[j].push(i);
        if i == 0 && j == 0 {
            break;
        }
        let diag = if i > 0 && j > 0 { acc[(i - 1) * nm + j - 1] } else { f32::INFINITY };
        let up = if i > 0 { acc[(i - 1) * nm + j] } else { f32::INFINITY };
        let left = if j > 0 { acc[i * nm + j - 1] } else { f32::INFINITY };
        if diag <= up && diag <= left {
            i -= 1;
            j -= 1;
        } else if up <= left {
            i -= 1;
        } else {
            j -= 1;
        }
    }
    matched.iter().map(|v| v.iter().sum::<usize>() as f32 / v.len().max(1) as f32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cyclic_offset_is_recovered() {
        // Member frame f looks like reference frame (f + 3) mod 10 (both 10 frames).
        let (nr, nm) = (10, 10);
        let c: Vec<f32> = (0..nr * nm)
            .map(|x| {
                let (i, j) = (x / nm, x % nm);
                let d = (i as i32 - ((j + 3) % 10) as i32).rem_euclid(10);
                d.min(10 - d) as f32
            })
            .collect();
        let p = cyclic(&c, nr, nm);
        // Member frame 0 matches reference frame 3: phase 0.3.
        assert!((p[0] - 0.3).abs() < 1e-6, "{p:?}");
        assert!((p[7] - 0.0).abs() < 1e-6, "{p:?}");
    }

    #[test]
    fn time_warp_follows_a_slower_copy() {
        // The member is the reference played at half speed: member frame j matches j / 2.
        let (nr, nm) = (10, 19);
        let c: Vec<f32> = (0..nr * nm).map(|x| ((x / nm) as f32 - (x % nm) as f32 / 2.0).abs()).collect();
        let w = warp(&c, nr, nm);
        for (j, &i) in w.iter().enumerate() {
            assert!((i - j as f32 / 2.0).abs() <= 0.5, "frame {j}: {i}");
        }
        assert!(w.windows(2).all(|p| p[1] >= p[0]), "monotone");
    }
}
