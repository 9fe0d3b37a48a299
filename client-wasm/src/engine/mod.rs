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
mod lookahead;
mod output;

use std::collections::VecDeque;
use std::sync::Arc;

use surfcast_protocol::manifest::Transition;

pub use graph::{MotionGraph, MotionNode};
pub use lookahead::Need;
pub use output::{Event, LogEntry, Node, Placement, Sample, Tick};
use output::{bracket, frame_at_phase};

#[derive(Debug, Clone, PartialEq)]
enum State {
    Play { motion: u16, frame: u32 },
    Blend { from: u16, to: u16, t: Transition, k: u32 },
    Param { node: usize, phase: f32, value: f32, exit: Option<u16> },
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
}

#[cfg(test)]
mod tests;
