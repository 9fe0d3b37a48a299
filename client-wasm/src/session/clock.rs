//! The play clock: engine frames on the platform's time, caught up when the page draws slower
//! than the character's rate, and stalls counted when a frame due cannot be drawn.

use super::{Frame, ImageRef, Session, Step};
use crate::stream::Policy;

/// Engine frames one [`Session::step`] may play to catch up with real time.
pub const MAX_CATCH_UP: usize = 3;
/// Pictures in a row that may be drawn with an earlier frame's images while the exact one
/// decodes (the report counts the engine frames, `stale_frames`): this many engine frames while
/// the page keeps up, [`Session::image_stride`] times as many while it catches up (the frames
/// between its pictures are never shown).
pub const MAX_STALE: u32 = 3;

impl Session {
    /// Whether another engine frame is already due at `now`.
    pub fn behind(&self, now: f64) -> bool {
        self.last_step.is_some_and(|l| now - l >= 1.0 / self.fps - 1e-4)
    }

    /// Plays the engine frames due at `now` whose chunks are in: at most [`MAX_CATCH_UP`].
    /// A hidden session holds its frame ([`Session::set_weight`]).
    pub fn step(&mut self, now: f64) -> Step {
        if self.hidden() {
            return Step::Idle;
        }
        if self.current.is_none() && self.stream.config.policy == Policy::DownloadAll && !self.stream.complete(&self.character) {
            return Step::Idle;
        }
        if self.last_step.is_some_and(|l| now - l < 1.0 / self.fps - 1e-4) {
            return Step::Idle;
        }
        let mut drawn = 0;
        while drawn < MAX_CATCH_UP {
            let tick = self.engine.peek();
            let chunks_in = !tick.samples.is_empty() && tick.samples.iter().all(|s| self.stream.ready(&self.character, s.motion, s.frame));
            let images = if chunks_in { self.images_of(&tick) } else { None };
            let keep = images.is_none() && chunks_in && self.current.is_some() && self.stale < MAX_STALE * self.image_stride();
            if images.is_none() && !keep {
                if drawn == 0 {
                    self.stall(now, chunks_in);
                    return Step::Stalled;
                }
                break;
            }
            self.play(now, images);
            drawn += 1;
            if !self.behind(now) {
                break;
            }
        }
        // Over about the last five drawing calls.
        self.cadence += (drawn as f64 - self.cadence) * 0.2;
        Step::Drew(drawn)
    }

    /// One frame in how many whose images are asked for ([`Session::images_to_decode`]): 1
    /// while the page keeps up, up to [`MAX_CATCH_UP`] while it catches up (frames whose number
    /// is a multiple of the stride, so that the choice holds from one call to the next).
    pub fn image_stride(&self) -> u32 {
        (self.cadence.round() as u32).clamp(1, MAX_CATCH_UP as u32)
    }

    /// The frame due cannot be drawn: its chunks are not in, or (`chunks_in`) its images are
    /// not decoded.
    fn stall(&mut self, now: f64, chunks_in: bool) {
        if self.current.is_none() {
            return;
        }
        if !self.in_stall {
            self.counts.stalls += 1;
            self.counts.image_stalls += u64::from(chunks_in);
            self.in_stall = true;
        }
        self.counts.stall_s += self.last_step.map_or(0.0, |l| (now - l).clamp(0.0, 1.0 / self.fps));
        self.last_step = Some(now);
    }

    fn play(&mut self, now: f64, images: Option<Vec<ImageRef>>) {
        let tick = self.engine.step();
        for l in &self.engine.log()[self.seen..] {
            self.events.push((now, l.tick, l.event.clone()));
        }
        self.seen = self.engine.log().len();
        // An image the GPU holds already is not uploaded again (a 1024 texture is 4 MB a slot).
        let rebind = match &images {
            Some(v) => {
                self.stale = 0;
                let fresh = *v != self.bound;
                self.bound.clone_from(v);
                fresh
            }
            None => {
                self.stale += 1;
                self.counts.stale_frames += 1;
                false
            }
        };
        let levels: Vec<u8> = (0..tick.samples.len()).map(|i| self.bound.get(i).or(self.bound.first()).map_or(0, |x| x.level)).collect();
        let heavy = tick.samples.iter().enumerate().max_by(|a, b| a.1.weight.total_cmp(&b.1.weight)).map_or(0, |(i, _)| i);
        if let (Some(image), Some(sample)) = (images.as_ref().and_then(|v| v.get(heavy)), tick.samples.get(heavy))
            && (image.motion, image.frame) != (sample.motion, sample.frame)
        {
            self.counts.neighbour_image_frames += 1;
        }
        if let Some(h) = levels.get(heavy).and_then(|&l| self.counts.level_histogram.get_mut(usize::from(l))) {
            *h += 1;
        }
        self.in_stall = false;
        self.counts.frames_played += 1;
        if self.first_frame_s.is_none() {
            self.first_frame_s = Some(now);
        }
        // On the character's grid while keeping up; a page that fell far behind (a hidden
        // tab) starts again from now.
        self.last_step = Some(match self.last_step {
            None => now,
            Some(l) if now - l > 0.5 => {
                self.counts.skipped_s += now - l - 1.0 / self.fps;
                now
            }
            Some(l) => l + 1.0 / self.fps,
        });
        self.current = Some(Frame { tick, images, rebind, levels });
    }
}
