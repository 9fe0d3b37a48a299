//! The character animation engine (the paper's fig. 5, grown): user input becomes a queue of
//! motion requests, and every display frame `step` walks the motion graph one frame and says
//! what to draw. No clock inside: one `step` is one frame of the character's frame rate, so the
//! same graph, start and timed input always give the same playback log.
//!
//! - A loop motion keeps playing while the queue is empty; a non-loop motion with nothing queued
//!   returns to the graph's default motion through a transition.
//! - A request starts at the soonest reachable transition of the edge (of the k bake kept),
//!   blending its 2L+1 frames, the target's weight rising linearly; a request with no edge from
//!   the current motion walks the shortest path.
//! - In a parametric node the member motions are blended at equal phase by the parameter, which
//!   may change at any frame; leaving the node first moves the parameter to the exit member's
//!   value, then takes that member's transition.
//! - `plan` looks ahead for the scheduler: the frames certainly needed and when, and the first
//!   frames after each transition a click could take.

pub mod graph;
pub mod latency;

use std::collections::VecDeque;
use std::sync::Arc;

use surfcast_protocol::manifest::Transition;

pub use graph::{MotionGraph, MotionNode};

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

#[derive(Debug, Clone, PartialEq)]
enum State {
    Play { motion: u16, frame: u32 },
    Blend { from: u16, to: u16, t: Transition, k: u32 },
    Param { node: usize, phase: f32, value: f32, exit: Option<u16> },
}

/// A frame the engine may need: certainly (`likelihood` 1) or if the user acts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Need {
    pub motion: u16,
    pub frame: u32,
    /// Display frames from now until it is drawn (at the earliest).
    pub ticks_ahead: u32,
    pub likelihood: f32,
}

#[derive(Debug, Clone)]
pub struct Engine {
    graph: Arc<MotionGraph>,
    state: State,
    queue: VecDeque<u16>,
    placement: Placement,
    /// The parameter the user asked for, per parametric node.
    desired: Vec<Option<f32>>,
    tick: u64,
    log: Vec<LogEntry>,
}

impl Engine {
    /// Starts at frame 0 of `start` (the graph's default motion when None).
    pub fn new(graph: Arc<MotionGraph>, start: Option<u16>) -> Self {
        let start = start.filter(|&m| usize::from(m) < graph.motions.len()).unwrap_or(graph.default_motion);
        let desired = vec![None; graph.parametric.len()];
        let mut e = Self {
            graph,
            state: State::Play { motion: start, frame: 0 },
            queue: VecDeque::new(),
            placement: Placement::default(),
            desired,
            tick: 0,
            log: Vec::new(),
        };
        e.enter(start, 0);
        e.note(Event::Arrived { motion: start });
        e
    }

    pub fn graph(&self) -> &Arc<MotionGraph> {
        &self.graph
    }

    pub fn tick(&self) -> u64 {
        self.tick
    }

    pub fn log(&self) -> &[LogEntry] {
        &self.log
    }

    pub fn queue(&self) -> impl Iterator<Item = u16> + '_ {
        self.queue.iter().copied()
    }

    /// The motion playing now (in a blend, the target; in a parametric node, the member with
    /// the most weight).
    pub fn current_motion(&self) -> u16 {
        match &self.state {
            State::Play { motion, .. } => *motion,
            State::Blend { to, .. } => *to,
            State::Param { node, value, .. } => {
                let p = &self.graph.parametric[*node];
                let (i, w) = bracket(&p.values, *value);
                p.motions[if w > 0.5 { i + 1 } else { i }]
            }
        }
    }

    /// Queues a request for `motion`.
    pub fn request(&mut self, motion: u16) {
        if usize::from(motion) >= self.graph.motions.len() {
            return;
        }
        self.queue.push_back(motion);
        self.note(Event::Requested { motion });
    }

    /// Replaces the queue with a sequence of motions, played in order through their
    /// transitions (a dance set).
    pub fn sequence(&mut self, motions: &[u16]) {
        self.queue.clear();
        for &m in motions {
            self.request(m);
        }
    }

    /// Sets parametric node `node`'s parameter (clamped to its range); it takes effect on the
    /// next frame.
    pub fn set_parameter(&mut self, node: usize, value: f32) {
        let Some(p) = self.graph.parametric.get(node) else { return };
        let (lo, hi) = (p.values[0], p.values[p.values.len() - 1]);
        let v = if value.is_finite() { value.clamp(lo.min(hi), hi.max(lo)) } else { lo };
        self.desired[node] = Some(v);
        if let State::Param { node: n, value, exit: None, .. } = &mut self.state
            && *n == node
        {
            *value = v;
        }
        self.note(Event::Parameter { node, value: v });
    }

    /// What `step` would draw now, without moving on (the player checks that it is loaded).
    pub fn peek(&mut self) -> Tick {
        self.decide();
        self.output()
    }

    /// Plays one display frame: what to draw now; then the engine moves on a frame.
    pub fn step(&mut self) -> Tick {
        self.decide();
        let tick = self.output();
        self.advance();
        self.tick += 1;
        tick
    }

    fn note(&mut self, event: Event) {
        self.log.push(LogEntry { tick: self.tick, event });
    }

    /// Where the engine is heading: the queue's head, else (from a non-loop motion) the default.
    fn goal(&self) -> Option<u16> {
        if let Some(&g) = self.queue.front() {
            return Some(g);
        }
        match &self.state {
            State::Play { motion, .. } if !self.graph.motions[usize::from(*motion)].looping && *motion != self.graph.default_motion => {
                Some(self.graph.default_motion)
            }
            _ => None,
        }
    }

    /// The next motion on the way from `from` to `goal`.
    fn hop(&self, from: u16, goal: u16) -> Option<u16> {
        self.graph.path(from, goal).and_then(|p| p.get(1).copied())
    }

    /// Starts a transition, leaves a parametric node or answers a request, as the state allows.
    fn decide(&mut self) {
        for _ in 0..=self.queue.len() + 2 {
            let Some(goal) = self.goal() else { return };
            match self.state.clone() {
                State::Blend { .. } => return,
                State::Play { motion, frame } => {
                    if goal == motion {
                        self.queue.pop_front();
                        self.note(Event::Arrived { motion });
                        continue;
                    }
                    let Some(hop) = self.hop(motion, goal) else {
                        self.queue.pop_front();
                        self.note(Event::Unreachable { motion: goal });
                        continue;
                    };
                    if let Some((0, t)) = self.soonest(motion, hop, frame) {
                        self.state = State::Blend { from: motion, to: hop, t, k: 0 };
                        self.note(Event::TransitionStart {
                            from: motion,
                            to: hop,
                            from_frame: t.from_frame,
                            to_frame: t.to_frame,
                            half_window: t.half_window,
                        });
                    }
                    return;
                }
                State::Param { node, phase, value, .. } => {
                    let p = &self.graph.parametric[node];
                    if let Some(i) = p.motions.iter().position(|&m| m == goal) {
                        // A member of this node: a change of parameter.
                        let v = p.values[i];
                        self.queue.pop_front();
                        self.desired[node] = Some(v);
                        self.state = State::Param { node, phase, value: v, exit: None };
                        self.note(Event::Arrived { motion: goal });
                        continue;
                    }
                    // Leave through the member closest (in edges) to the goal.
                    let exit = p
                        .motions
                        .iter()
                        .copied()
                        .filter_map(|m| self.graph.path(m, goal).map(|path| (path.len(), m)))
                        .min()
                        .map(|(_, m)| m);
                    let Some(exit) = exit else {
                        self.queue.pop_front();
                        self.note(Event::Unreachable { motion: goal });
                        continue;
                    };
                    let i = p.motions.iter().position(|&m| m == exit).unwrap_or(0);
                    if (value - p.values[i]).abs() <= f32::EPSILON {
                        let frame = frame_at_phase(&p.phase[i], phase);
                        self.state = State::Play { motion: exit, frame };
                        continue;
                    }
                    self.state = State::Param { node, phase, value, exit: Some(exit) };
                    return;
                }
            }
        }
    }

    /// The soonest transition of edge `from -> to` whose window starts at or after `frame`
    /// (wrapping for a loop): (frames until it starts, transition).
    fn soonest(&self, from: u16, to: u16, frame: u32) -> Option<(u32, Transition)> {
        let m = &self.graph.motions[usize::from(from)];
        let frame = if m.looping { frame % m.frames } else { frame };
        self.graph
            .edge(from, to)?
            .iter()
            .filter_map(|t| {
                let start = t.from_frame - u32::from(t.half_window);
                let d = if start >= frame {
                    start - frame
                } else if m.looping {
                    start + m.frames - frame
                } else {
                    return None;
                };
                Some((d, *t))
            })
            .min_by_key(|(d, _)| *d)
    }

    fn output(&self) -> Tick {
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

    /// Plays `motion` from `frame` (its parametric node, if it has one).
    fn enter(&mut self, motion: u16, frame: u32) {
        let frames = self.graph.motions[usize::from(motion)].frames;
        let frame = if frame < frames {
            frame
        } else if self.graph.motions[usize::from(motion)].looping {
            frame % frames
        } else {
            frames - 1
        };
        self.state = match self.graph.member_of[usize::from(motion)] {
            Some(node) => {
                let p = &self.graph.parametric[node];
                let i = p.motions.iter().position(|&m| m == motion).unwrap_or(0);
                let phase = p.phase[i].get(frame as usize).copied().unwrap_or(0.0);
                State::Param { node, phase, value: self.desired[node].unwrap_or(p.values[i]), exit: None }
            }
            None => State::Play { motion, frame },
        };
    }

    fn advance(&mut self) {
        match self.state.clone() {
            State::Play { motion, frame } => {
                let m = &self.graph.motions[usize::from(motion)];
                if frame + 1 < m.frames {
                    self.state = State::Play { motion, frame: frame + 1 };
                } else if let Some(next) =
                    self.goal().filter(|_| !m.looping).and_then(|g| if g == motion { None } else { self.hop(motion, g).or(Some(g)) })
                {
                    self.note(Event::Cut { from: motion, to: next });
                    self.arrive(next, 0);
                } else {
                    self.state = State::Play { motion, frame: 0 };
                }
            }
            State::Blend { to, t, k, .. } => {
                let l = u32::from(t.half_window);
                if k < 2 * l {
                    if let State::Blend { k, .. } = &mut self.state {
                        *k += 1;
                    }
                } else {
                    self.placement = self.placement.then(&t);
                    self.arrive(to, if l == 0 { t.to_frame } else { t.to_frame + l + 1 });
                }
            }
            State::Param { node, phase, value, exit } => {
                let p = &self.graph.parametric[node];
                let (i, w) = bracket(&p.values, value);
                let step = |k: usize| {
                    let ph = &p.phase[k];
                    let f = frame_at_phase(ph, phase) as usize;
                    (ph[(f + 1) % ph.len()] - ph[f]).rem_euclid(1.0)
                };
                let d = (1.0 - w) * step(i) + w * step(i + 1);
                let phase = (phase + d).rem_euclid(1.0);
                let value = match exit {
                    Some(e) => {
                        // Toward the exit member's value, the whole range in one second.
                        let target = p.values[p.motions.iter().position(|&m| m == e).unwrap_or(0)];
                        let fps = self.graph.motions[usize::from(e)].fps.max(1.0);
                        let rate = (p.values[p.values.len() - 1] - p.values[0]).abs() / fps;
                        value + (target - value).clamp(-rate, rate)
                    }
                    None => value,
                };
                self.state = State::Param { node, phase, value, exit };
            }
        }
    }

    /// Enters `motion` at `frame` and answers the queue's head if that was the request.
    fn arrive(&mut self, motion: u16, frame: u32) {
        self.enter(motion, frame);
        let node = self.graph.member_of[usize::from(motion)];
        if let Some(&g) = self.queue.front()
            && (g == motion || (node.is_some() && self.graph.member_of[usize::from(g)] == node))
        {
            self.queue.pop_front();
            if node.is_some() && g != motion {
                // Entered the node for another member: that member's value.
                let p = &self.graph.parametric[node.unwrap_or(0)];
                if let Some(i) = p.motions.iter().position(|&m| m == g) {
                    self.desired[node.unwrap_or(0)] = Some(p.values[i]);
                    if let State::Param { value, .. } = &mut self.state {
                        *value = p.values[i];
                    }
                }
            }
            self.note(Event::Arrived { motion: g });
            return;
        }
        self.note(Event::Arrived { motion });
    }

    /// A copy without the log, for looking ahead.
    fn shadow(&self) -> Engine {
        Engine {
            graph: self.graph.clone(),
            state: self.state.clone(),
            queue: self.queue.clone(),
            placement: self.placement,
            desired: self.desired.clone(),
            tick: self.tick,
            log: Vec::new(),
        }
    }

    /// What the next `horizon` display frames need: every sample the engine will draw as
    /// things stand (likelihood 1), and for each edge leaving a motion on that path, the first
    /// `window` frames after its soonest transition, at the time a request made now would reach
    /// them (likelihood: an even share of the motion's edges, halved).
    pub fn plan(&self, horizon: u32, window: u32) -> Vec<Need> {
        let mut needs: Vec<Need> = Vec::new();
        let mut ahead = self.shadow();
        let mut seen_edges: Vec<(u16, u16)> = Vec::new();
        for i in 0..horizon {
            // Where the engine could leave from at this frame: the motion playing, or in a
            // parametric node every member at the current phase (a parameter change may bring
            // any of them in, and any may be the exit).
            let from: Vec<(u16, u32, u32)> = match &ahead.state {
                State::Play { motion, frame } => vec![(*motion, *frame, 0)],
                State::Param { node, phase, .. } => {
                    let p = &self.graph.parametric[*node];
                    let members: Vec<(u16, u32, u32)> = p
                        .motions
                        .iter()
                        .zip(&p.phase)
                        .map(|(&m, ph)| (m, frame_at_phase(ph, *phase), self.graph.motions[usize::from(m)].fps.max(1.0) as u32))
                        .collect();
                    if i % window.max(1) == 0 {
                        let share = 0.5 / members.len() as f32;
                        for &(m, f, _) in &members {
                            let frames = self.graph.motions[usize::from(m)].frames;
                            for k in 0..window {
                                needs.push(Need { motion: m, frame: (f + k) % frames, ticks_ahead: i + k, likelihood: share });
                            }
                        }
                    }
                    members
                }
                State::Blend { .. } => Vec::new(),
            };
            for (motion, frame, delay) in from {
                let edges = &self.graph.out[usize::from(motion)];
                let share = 0.5 / (edges.len().max(1) as f32);
                for (to, _) in edges {
                    if seen_edges.contains(&(motion, *to)) {
                        continue;
                    }
                    if let Some((d, t)) = ahead.soonest(motion, *to, frame + delay) {
                        seen_edges.push((motion, *to));
                        let l = u32::from(t.half_window);
                        let first = t.to_frame - l;
                        let frames = self.graph.motions[usize::from(*to)].frames;
                        for k in 0..window.max(2 * l + 1) {
                            let frame = first + k;
                            if frame >= frames {
                                break;
                            }
                            needs.push(Need { motion: *to, frame, ticks_ahead: i + delay + d + k, likelihood: share });
                        }
                    }
                }
            }
            for s in ahead.step().samples {
                needs.push(Need { motion: s.motion, frame: s.frame, ticks_ahead: i, likelihood: 1.0 });
            }
        }
        needs
    }
}

/// (i, w): `value` lies between `values[i]` and `values[i + 1]`, at fraction w.
fn bracket(values: &[f32], value: f32) -> (usize, f32) {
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
fn frame_at_phase(phases: &[f32], phase: f32) -> u32 {
    let dist = |p: f32| {
        let d = (p - phase).rem_euclid(1.0);
        d.min(1.0 - d)
    };
    phases.iter().enumerate().min_by(|a, b| dist(*a.1).total_cmp(&dist(*b.1))).map_or(0, |(i, _)| i as u32)
}

#[cfg(test)]
mod tests;
