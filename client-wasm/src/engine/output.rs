//! What the engine says each frame: the samples to draw and where, and the events of its log.

use surfcast_protocol::manifest::Transition;

use super::{Engine, State};

/// Where a motion's frames are drawn: a turn about the vertical axis, then a shift on the floor.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Placement {
    pub yaw: f32,
    pub offset: [f32; 2],
}

impl Placement {
    /// This placement after a transition's rigid alignment (the target drawn in the source's
    /// place).
    pub fn then(self, t: &Transition) -> Placement {
        let (s, c) = self.yaw.sin_cos();
        let [x, z] = t.offset;
        Placement { yaw: self.yaw + t.yaw, offset: [self.offset[0] + x * c - z * s, self.offset[1] + x * s + z * c] }
    }

    /// Applies the placement to a position.
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let (s, c) = self.yaw.sin_cos();
        [p[0] * c - p[2] * s + self.offset[0], p[1], p[0] * s + p[2] * c + self.offset[1]]
    }
}

/// One motion frame to draw with a weight (geometry and texture alike).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub motion: u16,
    pub frame: u32,
    pub weight: f32,
    pub placement: Placement,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Node {
    Motion(u16),
    Parametric(usize),
}

/// What one display frame draws: one or two weighted samples (weights add up to 1), the node
/// and, in a parametric node, the parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Tick {
    pub tick: u64,
    pub samples: Vec<Sample>,
    pub node: Node,
    pub parameter: Option<f32>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    Requested {
        motion: u16,
    },
    /// No path leads there from where the engine was: the request is dropped.
    Unreachable {
        motion: u16,
    },
    Parameter {
        node: usize,
        value: f32,
    },
    TransitionStart {
        from: u16,
        to: u16,
        from_frame: u32,
        to_frame: u32,
        half_window: u16,
    },
    /// The motion (or its parametric node) is playing now; a queued request is answered.
    Arrived {
        motion: u16,
    },
    /// A non-loop motion ended with no transition reachable: the next motion starts at frame 0.
    Cut {
        from: u16,
        to: u16,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub struct LogEntry {
    pub tick: u64,
    pub event: Event,
}

impl Engine {
    pub(super) fn output(&self) -> Tick {
        let sample = |motion: u16, frame: u32, weight: f32, placement: Placement| Sample { motion, frame, weight, placement };
        let (samples, node, parameter) = match &self.state {
            State::Play { motion, frame } => (vec![sample(*motion, *frame, 1.0, self.placement)], Node::Motion(*motion), None),
            State::Blend { from, to, t, k } => {
                let l = u32::from(t.half_window);
                if l == 0 {
                    (vec![sample(*from, t.from_frame, 1.0, self.placement)], Node::Motion(*from), None)
                } else {
                    let w = (*k + 1) as f32 / (2 * l + 2) as f32;
                    (
                        vec![
                            sample(*from, t.from_frame - l + k, 1.0 - w, self.placement),
                            sample(*to, t.to_frame - l + k, w, self.placement.then(t)),
                        ],
                        Node::Motion(*to),
                        None,
                    )
                }
            }
            State::Param { node, phase, value, .. } => {
                let p = &self.graph.parametric[*node];
                let (i, w) = bracket(&p.values, *value);
                let a = sample(p.motions[i], frame_at_phase(&p.phase[i], *phase), 1.0 - w, self.placement);
                let b = sample(p.motions[i + 1], frame_at_phase(&p.phase[i + 1], *phase), w, self.placement);
                let samples = if w <= 0.0 {
                    vec![Sample { weight: 1.0, ..a }]
                } else if w >= 1.0 {
                    vec![Sample { weight: 1.0, ..b }]
                } else {
                    vec![a, b]
                };
                (samples, Node::Parametric(*node), Some(*value))
            }
        };
        Tick { tick: self.tick, samples, node, parameter }
    }
}

/// (i, w): `value` lies between `values[i]` and `values[i + 1]`, at fraction w.
pub(super) fn bracket(values: &[f32], value: f32) -> (usize, f32) {
    let n = values.len();
    if n < 2 {
        return (0, 0.0);
    }
    let i = values.windows(2).position(|w| value <= w[1]).unwrap_or(n - 2);
    let (a, b) = (values[i], values[i + 1]);
    let w = if (b - a).abs() > f32::EPSILON { ((value - a) / (b - a)).clamp(0.0, 1.0) } else { 0.0 };
    (i, w)
}

/// The frame whose phase is nearest `phase` (distances wrap around 1).
pub(super) fn frame_at_phase(phases: &[f32], phase: f32) -> u32 {
    let dist = |p: f32| {
        let d = (p - phase).rem_euclid(1.0);
        d.min(1.0 - d)
    };
    phases.iter().enumerate().min_by(|a, b| dist(*a.1).total_cmp(&dist(*b.1))).map_or(0, |(i, _)| i as u32)
}
