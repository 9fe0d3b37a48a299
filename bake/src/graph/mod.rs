//! The motion graph (the paper's section 3.1.1): which motion may follow which is given by the
//! user (`[[edge]]` in character.toml, all pairs by default, or a `graph.xml`); bake finds where
//! and how: frame similarity ([`similarity`]), transitions by eq. 2 ([`transitions`]), loop
//! closures, and the phase alignment of parametric nodes ([`parametric`]). [`metrics`] measures
//! the result; [`xml`] reads and writes `graph.xml`.

pub mod emd;
pub mod histogram;
pub mod metrics;
pub mod parametric;
pub mod similarity;
pub mod transitions;
pub mod xml;

use std::collections::HashMap;

use rayon::prelude::*;
use surfcast_protocol::manifest::{Edge, Graph, Parametric, Transition};

use crate::capture::Capture;
pub use crate::capture::{EdgeSpec, GraphSpec, ParametricSpec};
use crate::error::{BakeError, Result};
use similarity::VertexFeatures;
use transitions::Search;

/// How frames are compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Similarity {
    /// Per-vertex distance after the best rotation about the vertical and floor translation,
    /// with a velocity term. Needs one topology (which every surfcast capture has).
    Vertex,
    /// The paper's eq. 1: shape-colour histograms compared by Earth Mover's Distance.
    Histogram,
}

impl Similarity {
    pub fn name(self) -> &'static str {
        match self {
            Similarity::Vertex => "vertex",
            Similarity::Histogram => "histogram",
        }
    }
}

impl std::str::FromStr for Similarity {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "vertex" => Ok(Similarity::Vertex),
            "histogram" => Ok(Similarity::Histogram),
            _ => Err(format!("unknown similarity '{s}' (vertex, histogram)")),
        }
    }
}

#[derive(Debug, Clone)]
pub struct GraphOptions {
    pub similarity: Similarity,
    pub search: Search,
}

impl Default for GraphOptions {
    fn default() -> Self {
        Self { similarity: Similarity::Vertex, search: Search { min_half_window: 2, max_half_window: 6, per_edge: 3 } }
    }
}

/// Per-motion features of the chosen similarity method.
enum Features {
    Vertex(Vec<VertexFeatures>),
    Histogram(Vec<histogram::HistogramFeatures>),
}

impl Features {
    fn matrix(&self, a: usize, b: usize) -> Vec<f32> {
        match self {
            Features::Vertex(f) => similarity::vertex_matrix(&f[a], &f[b]),
            Features::Histogram(f) => histogram::matrix(&f[a], &f[b]),
        }
    }

    fn alignment(&self, a: usize, fa: usize, b: usize, fb: usize) -> (f32, [f32; 2]) {
        match self {
            Features::Vertex(f) => similarity::vertex_alignment(&f[a], fa, &f[b], fb),
            Features::Histogram(f) => histogram::alignment(&f[a], fa, &f[b], fb),
        }
    }
}

/// Checks hand-given transitions against the motions they join.
fn check_fixed(capture: &Capture, e: &EdgeSpec) -> Result<()> {
    let (a, b) = (&capture.motions[e.from], &capture.motions[e.to]);
    for t in &e.fixed {
        let l = t.half_window as usize;
        let fits = |f: u32, n: usize| (f as usize) >= l && (f as usize) + l < n;
        if !fits(t.from_frame, a.frames.len()) || !fits(t.to_frame, b.frames.len()) {
            return Err(BakeError::Invalid(format!(
                "edge {} -> {}: the transition at frames {} -> {} with half window {l} does not fit (the motions have {} and {} frames)",
                a.name,
                b.name,
                t.from_frame,
                t.to_frame,
                a.frames.len(),
                b.frames.len()
            )));
        }
    }
    Ok(())
}

/// Eq. 2 places the transition; its blend length is then the one, within the search range,
/// whose blend measures smoothest on the captured frames (ties to the lower eq. 2 cost).
fn refine_window(t: Transition, a: &metrics::Frames, b: &metrics::Frames, c: &[f32], nb: usize, search: &Search) -> Transition {
    let (m, n) = (t.from_frame as usize, t.to_frame as usize);
    let room = m.min(n).min(a.len() - 1 - m).min(b.len() - 1 - n);
    let mut best = (metrics::smoothness(a, b, &t).0, t.cost, t);
    for l in search.min_half_window.max(1)..=search.max_half_window.min(room) {
        let cost = transitions::window_cost(c, nb, m, n, l, &transitions::weights(l));
        let cand = Transition { half_window: l as u16, cost, ..t };
        let s = metrics::smoothness(a, b, &cand).0;
        if s < best.0 - 1e-4 || (s <= best.0 + 1e-4 && cost < best.1) {
            best = (s, cost, cand);
        }
    }
    best.2
}

/// Builds the graph of a capture (reading its textures again if the histogram method needs
/// their colours; `build_with` takes them from a caller that has them).
pub fn build(capture: &Capture, options: &GraphOptions) -> Result<Graph> {
    let colours = match options.similarity {
        Similarity::Histogram => Some(histogram::triangle_colours(capture)?),
        Similarity::Vertex => None,
    };
    build_with(capture, options, colours.as_deref())
}

/// As `build`, with each triangle's colour per frame (`[motion][frame][triangle]`) given.
pub fn build_with(capture: &Capture, options: &GraphOptions, colours: Option<&[Vec<Vec<[u8; 3]>>]>) -> Result<Graph> {
    let spec = &capture.graph;
    let n = capture.motions.len();
    let mut edges: Vec<EdgeSpec> = spec.edges.clone();
    for e in &edges {
        if e.from >= n || e.to >= n {
            return Err(BakeError::Invalid(format!("graph edge {} -> {} names a motion that does not exist", e.from, e.to)));
        }
        check_fixed(capture, e)?;
    }
    for (i, m) in capture.motions.iter().enumerate() {
        if m.looping && !edges.iter().any(|e| e.from == i && e.to == i) {
            edges.push(EdgeSpec { from: i, to: i, fixed: vec![] });
        }
    }
    let features = match options.similarity {
        Similarity::Vertex => {
            let samples = similarity::sample_indices(capture.topology.positions as usize);
            Features::Vertex(capture.motions.par_iter().map(|m| VertexFeatures::new(&m.frames, m.looping, &samples)).collect())
        }
        Similarity::Histogram => {
            let owned;
            let colours = match colours {
                Some(c) => c,
                None => {
                    owned = histogram::triangle_colours(capture)?;
                    &owned
                }
            };
            Features::Histogram(histogram::features(capture, colours))
        }
    };
    // Every matrix needed, each unordered pair once.
    let mut pairs: Vec<(usize, usize)> =
        edges.iter().filter(|e| e.fixed.is_empty()).map(|e| (e.from.min(e.to), e.from.max(e.to))).collect();
    for p in &spec.parametric {
        pairs.extend(p.motions[1..].iter().map(|&m| (p.motions[0].min(m), p.motions[0].max(m))));
    }
    pairs.sort_unstable();
    pairs.dedup();
    let matrices: HashMap<(usize, usize), Vec<f32>> = pairs.iter().map(|&(a, b)| ((a, b), features.matrix(a, b))).collect();
    let matrix = |a: usize, b: usize| -> Vec<f32> {
        if a <= b {
            matrices[&(a, b)].clone()
        } else {
            let (na, nb) = (capture.motions[a].frames.len(), capture.motions[b].frames.len());
            let m = &matrices[&(b, a)];
            let mut t = vec![0f32; na * nb];
            for i in 0..na {
                for j in 0..nb {
                    t[i * nb + j] = m[j * na + i];
                }
            }
            t
        }
    };
    let mut out_edges = Vec::with_capacity(edges.len());
    for e in &edges {
        let transitions = if !e.fixed.is_empty() {
            e.fixed.clone()
        } else {
            let (na, nb) = (capture.motions[e.from].frames.len(), capture.motions[e.to].frames.len());
            let c = matrix(e.from, e.to);
            let found = transitions::best(&c, na, nb, &options.search, e.from == e.to);
            if found.is_empty() {
                return Err(BakeError::Invalid(format!(
                    "edge {} -> {}: no transition fits these motions",
                    capture.motions[e.from].name, capture.motions[e.to].name
                )));
            }
            let (a, b) = (&capture.motions[e.from].frames, &capture.motions[e.to].frames);
            found
                .into_iter()
                .map(|t| {
                    let (yaw, offset) = features.alignment(e.from, t.m, e.to, t.n);
                    let tr =
                        Transition { from_frame: t.m as u32, to_frame: t.n as u32, half_window: t.l as u16, cost: t.cost, yaw, offset };
                    if t.l == 0 { tr } else { refine_window(tr, a, b, &c, nb, &options.search) }
                })
                .collect()
        };
        out_edges.push(Edge { from: e.from as u16, to: e.to as u16, transitions });
    }
    let parametric = spec
        .parametric
        .iter()
        .map(|p| {
            let phase = parametric::align(&p.motions, &capture.motions, &|a, b| matrix(a, b));
            Parametric {
                name: p.name.clone(),
                parameter: p.parameter.clone(),
                motions: p.motions.iter().map(|&m| m as u16).collect(),
                values: p.values.clone(),
                phase,
            }
        })
        .collect();
    Ok(Graph { default_motion: capture.default_motion as u16, similarity: options.similarity.name().into(), edges: out_edges, parametric })
}
