//! The engine looking ahead for the scheduler: the frames certainly drawn next and when, and
//! the first frames after each transition a click could take.

use super::{Engine, State, frame_at_phase};

/// A frame the engine may need: certainly (`likelihood` 1) or if the user acts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Need {
    pub motion: u16,
    pub frame: u32,
    /// Display frames from now until it is drawn (at the earliest).
    pub ticks_ahead: u32,
    pub likelihood: f32,
}

impl Engine {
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
