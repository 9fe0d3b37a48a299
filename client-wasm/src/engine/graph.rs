//! The motion graph as the engine walks it: motions, edges with their transitions, parametric
//! nodes, and shortest paths. Built once from the manifest.

use std::collections::VecDeque;

use surfcast_protocol::Manifest;
use surfcast_protocol::manifest::{Parametric, Transition};

#[derive(Debug, Clone, PartialEq)]
pub struct MotionNode {
    pub name: String,
    pub frames: u32,
    pub fps: f32,
    pub looping: bool,
}

#[derive(Debug, Clone)]
pub struct MotionGraph {
    pub motions: Vec<MotionNode>,
    /// `out[m]`: (target, transitions best first) for each edge leaving m, self loops excluded.
    pub out: Vec<Vec<(u16, Vec<Transition>)>>,
    pub default_motion: u16,
    pub parametric: Vec<Parametric>,
    /// The parametric node each motion belongs to, if any.
    pub member_of: Vec<Option<usize>>,
}

impl MotionGraph {
    pub fn from_manifest(m: &Manifest) -> Self {
        let motions: Vec<MotionNode> = m
            .motions
            .iter()
            .map(|x| MotionNode { name: x.name.clone(), frames: x.frames.max(1), fps: x.fps, looping: x.looping })
            .collect();
        let n = motions.len();
        let mut out: Vec<Vec<(u16, Vec<Transition>)>> = vec![Vec::new(); n];
        for e in &m.graph.edges {
            let (from, to) = (usize::from(e.from), usize::from(e.to));
            if from >= n || to >= n || from == to {
                continue;
            }
            // Only transitions whose windows lie inside both motions can be played.
            let playable: Vec<Transition> = e
                .transitions
                .iter()
                .filter(|t| {
                    t.from_frame >= u32::from(t.half_window)
                        && t.from_frame + u32::from(t.half_window) < motions[from].frames
                        && t.to_frame >= u32::from(t.half_window)
                        && t.to_frame + u32::from(t.half_window) < motions[to].frames
                })
                .copied()
                .collect();
            out[from].push((e.to, playable));
        }
        let mut member_of = vec![None; n];
        let parametric: Vec<Parametric> = m
            .graph
            .parametric
            .iter()
            .filter(|p| {
                p.motions.len() >= 2
                    && p.motions.len() == p.values.len()
                    && p.motions.len() == p.phase.len()
                    && p.motions.iter().all(|&x| usize::from(x) < n)
            })
            .cloned()
            .collect();
        for (i, p) in parametric.iter().enumerate() {
            for &x in &p.motions {
                member_of[usize::from(x)] = Some(i);
            }
        }
        let default_motion = if usize::from(m.graph.default_motion) < n { m.graph.default_motion } else { 0 };
        Self { motions, out, default_motion, parametric, member_of }
    }

    pub fn motion(&self, name: &str) -> Option<u16> {
        self.motions.iter().position(|m| m.name == name).map(|i| i as u16)
    }

    /// The transitions of edge `from -> to`, if the edge exists.
    pub fn edge(&self, from: u16, to: u16) -> Option<&[Transition]> {
        self.out.get(usize::from(from))?.iter().find(|(t, _)| *t == to).map(|(_, ts)| ts.as_slice())
    }

    /// The shortest path (fewest edges with playable transitions) from `from` to `to`, both
    /// included; `[from]` when they are equal. Ties go to the edge listed first.
    pub fn path(&self, from: u16, to: u16) -> Option<Vec<u16>> {
        if from == to {
            return Some(vec![from]);
        }
        let n = self.motions.len();
        let mut prev = vec![u16::MAX; n];
        let mut seen = vec![false; n];
        let mut queue = VecDeque::from([from]);
        seen[usize::from(from)] = true;
        while let Some(m) = queue.pop_front() {
            for (t, ts) in &self.out[usize::from(m)] {
                if ts.is_empty() || seen[usize::from(*t)] {
                    continue;
                }
                seen[usize::from(*t)] = true;
                prev[usize::from(*t)] = m;
                if *t == to {
                    let mut path = vec![to];
                    let mut at = to;
                    while at != from {
                        at = prev[usize::from(at)];
                        path.push(at);
                    }
                    path.reverse();
                    return Some(path);
                }
                queue.push_back(*t);
            }
        }
        None
    }
}
