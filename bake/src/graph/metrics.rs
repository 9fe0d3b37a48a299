//! Figures of a motion graph, measured on the frames a player would show.
//!
//! - Smoothness of a transition: the largest per-vertex jump between consecutive displayed frames
//!   through the blend, divided by the median per-frame motion inside the two motions (the larger
//!   of their two medians; 1.0: as smooth as the capture). The naive figure cuts at the same
//!   frames without blending.
//! - Responsiveness: over every frame of every motion and every edge to another motion, frames
//!   from a request to the start of the soonest transition.

use serde::Serialize;
use surfcast_protocol::manifest::{Graph, Transition};

/// Frames of one motion: `[frame][position]`, metres.
pub type Frames = [Vec<[f32; 3]>];

fn step(a: &[[f32; 3]], b: &[[f32; 3]]) -> f32 {
    a.iter().zip(b).map(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()).fold(0.0, f32::max)
}

fn steps(frames: &Frames) -> Vec<f32> {
    frames.windows(2).map(|w| step(&w[0], &w[1])).collect()
}

pub(crate) fn median(mut v: Vec<f32>) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

/// A target frame drawn in the source's place.
pub fn aligned(frame: &[[f32; 3]], t: &Transition) -> Vec<[f32; 3]> {
    let (s, c) = t.yaw.sin_cos();
    frame.iter().map(|p| [p[0] * c - p[2] * s + t.offset[0], p[1], p[0] * s + p[2] * c + t.offset[1]]).collect()
}

/// The target's weight at blend step `k` of `-l..=l`: rising linearly, never 0 or 1 inside.
pub fn blend_weight(k: i64, l: i64) -> f32 {
    (k + l + 1) as f32 / (2 * l + 2) as f32
}

fn mix(a: &[[f32; 3]], b: &[[f32; 3]], w: f32) -> Vec<[f32; 3]> {
    a.iter().zip(b).map(|(p, q)| [0, 1, 2].map(|i| p[i] + (q[i] - p[i]) * w)).collect()
}

/// The frames a player shows through a transition, with the frame before and after it, so that
/// every consecutive pair involves the transition.
pub fn displayed(a: &Frames, b: &Frames, t: &Transition, blend: bool) -> Vec<Vec<[f32; 3]>> {
    let (m, n, l) = (t.from_frame as i64, t.to_frame as i64, i64::from(t.half_window));
    let src = |f: i64| (f >= 0 && (f as usize) < a.len()).then(|| a[f as usize].clone());
    let dst = |f: i64| (f >= 0 && (f as usize) < b.len()).then(|| aligned(&b[f as usize], t));
    let mut out = Vec::new();
    if l == 0 {
        // A cut: after source frame m comes target frame n.
        out.extend([src(m), dst(n)].into_iter().flatten());
        return out;
    }
    if blend {
        out.extend(src(m - l - 1));
        for k in -l..=l {
            if let (Some(s), Some(d)) = (src(m + k), dst(n + k)) {
                out.push(mix(&s, &d, blend_weight(k, l)));
            }
        }
        out.extend(dst(n + l + 1));
    } else {
        out.extend([src(m), dst(n + 1)].into_iter().flatten());
    }
    out
}

/// (smoothness, naive smoothness) of one transition. The typical step is the larger of the two
/// motions' median per-frame motion: a blend from a still pose into a run may move as much per
/// frame as the run does.
pub fn smoothness(a: &Frames, b: &Frames, t: &Transition) -> (f32, f32) {
    let typical = median(steps(a)).max(median(steps(b))).max(1e-6);
    let worst = |frames: Vec<Vec<[f32; 3]>>| frames.windows(2).map(|w| step(&w[0], &w[1])).fold(0.0, f32::max) / typical;
    (worst(displayed(a, b, t, true)), worst(displayed(a, b, t, false)))
}

#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Smoothness {
    pub median: f32,
    pub worst: f32,
    pub naive_median: f32,
    pub naive_worst: f32,
}

#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Responsiveness {
    pub k1_mean_frames: f32,
    pub k1_worst_frames: u32,
    pub default_mean_frames: f32,
    pub default_worst_frames: u32,
}

#[derive(Debug, Clone, Serialize)]
pub struct TransitionFigures {
    pub m: u32,
    pub n: u32,
    #[serde(rename = "L")]
    pub l: u16,
    pub cost: f32,
    pub smoothness: f32,
    pub naive_smoothness: f32,
}

#[derive(Debug, Clone, Serialize)]
pub struct EdgeFigures {
    pub from: String,
    pub to: String,
    pub transitions: Vec<TransitionFigures>,
}

#[derive(Debug, Clone, Serialize)]
pub struct GraphFigures {
    pub similarity: String,
    pub edges: Vec<EdgeFigures>,
    pub smoothness: Smoothness,
    pub responsiveness: Responsiveness,
    pub parametric: Vec<String>,
}

/// Frames from a request at frame `f` of a motion of `frames` frames to the start of the
/// soonest transition in `ts`. A one-shot motion with none ahead waits for its end.
fn wait(f: usize, frames: usize, looping: bool, ts: &[Transition]) -> u32 {
    let mut best = u32::MAX;
    for t in ts {
        let start = t.from_frame.saturating_sub(u32::from(t.half_window)) as usize;
        let w = if start >= f {
            start - f
        } else if looping {
            start + frames - f
        } else {
            frames - f
        };
        best = best.min(w as u32);
    }
    if best == u32::MAX { (frames - f) as u32 } else { best }
}

/// Responsiveness over every frame of every motion and every edge to another motion.
pub fn responsiveness(graph: &Graph, frames: &[usize], looping: &[bool]) -> Responsiveness {
    let mut k1 = (0u64, 0u64, 0u32);
    let mut all = (0u64, 0u64, 0u32);
    for e in graph.edges.iter().filter(|e| e.from != e.to && !e.transitions.is_empty()) {
        let (n, lp) = (frames[usize::from(e.from)], looping[usize::from(e.from)]);
        for f in 0..n {
            let a = wait(f, n, lp, &e.transitions[..1]);
            let b = wait(f, n, lp, &e.transitions);
            k1 = (k1.0 + u64::from(a), k1.1 + 1, k1.2.max(a));
            all = (all.0 + u64::from(b), all.1 + 1, all.2.max(b));
        }
    }
    let mean = |s: (u64, u64, u32)| if s.1 == 0 { 0.0 } else { s.0 as f32 / s.1 as f32 };
    Responsiveness { k1_mean_frames: mean(k1), k1_worst_frames: k1.2, default_mean_frames: mean(all), default_worst_frames: all.2 }
}

/// Every figure of a graph, from the frames of its motions.
pub fn figures(graph: &Graph, names: &[String], motions: &[Vec<Vec<[f32; 3]>>], looping: &[bool]) -> GraphFigures {
    let mut smooth = Vec::new();
    let mut naive = Vec::new();
    let edges = graph
        .edges
        .iter()
        .map(|e| {
            let (a, b) = (&motions[usize::from(e.from)], &motions[usize::from(e.to)]);
            let transitions = e
                .transitions
                .iter()
                .map(|t| {
                    let (s, nv) = smoothness(a, b, t);
                    smooth.push(s);
                    naive.push(nv);
                    TransitionFigures {
                        m: t.from_frame,
                        n: t.to_frame,
                        l: t.half_window,
                        cost: t.cost,
                        smoothness: round3(s),
                        naive_smoothness: round3(nv),
                    }
                })
                .collect();
            EdgeFigures { from: names[usize::from(e.from)].clone(), to: names[usize::from(e.to)].clone(), transitions }
        })
        .collect();
    let worst = |v: &[f32]| v.iter().copied().fold(0.0, f32::max);
    let smoothness = Smoothness {
        median: round3(median(smooth.clone())),
        worst: round3(worst(&smooth)),
        naive_median: round3(median(naive.clone())),
        naive_worst: round3(worst(&naive)),
    };
    let frames: Vec<usize> = motions.iter().map(Vec::len).collect();
    let parametric = graph
        .parametric
        .iter()
        .map(|p| {
            let members: Vec<String> = p.motions.iter().zip(&p.values).map(|(&m, v)| format!("{} = {v}", names[usize::from(m)])).collect();
            format!("{} ({}): {}", p.name, p.parameter, members.join(", "))
        })
        .collect();
    GraphFigures {
        similarity: graph.similarity.clone(),
        edges,
        smoothness,
        responsiveness: responsiveness(graph, &frames, looping),
        parametric,
    }
}

fn round3(x: f32) -> f32 {
    (x * 1000.0).round() / 1000.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use surfcast_protocol::manifest::Edge;

    fn t(m: u32, l: u16) -> Transition {
        Transition { from_frame: m, to_frame: 0, half_window: l, cost: 0.0, yaw: 0.0, offset: [0.0, 0.0] }
    }

    #[test]
    fn more_transitions_answer_sooner() {
        let one = Graph {
            default_motion: 0,
            similarity: "vertex".into(),
            edges: vec![Edge { from: 0, to: 1, transitions: vec![t(10, 2)] }],
            parametric: vec![],
        };
        let r = responsiveness(&one, &[20, 20], &[true, true]);
        // A request at frame f waits (8 - f) mod 20 frames: 0..19, mean 9.5.
        assert_eq!((r.k1_mean_frames, r.k1_worst_frames), (9.5, 19));
        let three = Graph { edges: vec![Edge { from: 0, to: 1, transitions: vec![t(10, 2), t(4, 2), t(16, 2)] }], ..one };
        let r = responsiveness(&three, &[20, 20], &[true, true]);
        assert_eq!(r.k1_mean_frames, 9.5);
        assert!(r.default_mean_frames < 3.5 && r.default_worst_frames <= 7, "{r:?}");
    }

    #[test]
    fn blending_a_jump_is_smoother_than_cutting() {
        // Two motions moving at 1 cm per frame, the second 10 cm away.
        let a: Vec<Vec<[f32; 3]>> = (0..20).map(|f| vec![[f as f32 * 0.01, 0.0, 0.0]]).collect();
        let b: Vec<Vec<[f32; 3]>> = (0..20).map(|f| vec![[f as f32 * 0.01 + 0.1, 0.0, 0.0]]).collect();
        let tr = Transition { from_frame: 10, to_frame: 10, half_window: 4, cost: 0.1, yaw: 0.0, offset: [0.0, 0.0] };
        let (s, naive) = smoothness(&a, &b, &tr);
        assert!((naive - 11.0).abs() < 0.01, "the cut jumps 11 cm at 1 cm a frame: {naive}");
        assert!(s < 2.2 && s > 1.0, "{s}");
    }
}
