//! The texture images the platform decodes: which to decode next, which a frame draws with (a
//! neighbour's, a borrowed one in a blend), and which to free.

use super::{ImageRef, Images, Session};
use crate::engine::Tick;
use crate::stream::Stream;

/// Images of alternatives (what a click would show first) decoded ahead, the soonest: a video
/// decoder goes from its chunk's key frame to each, and the few a click can take next are enough
/// (at a transition's start the lighter sample borrows the heavier one's image meanwhile).
pub const MAX_ALTERNATIVE_IMAGES: usize = 4;

/// A texture image as the platform holds it: decoded at a level, or being decoded.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct ImageState {
    pub(super) ready: Option<u8>,
    pub(super) pending: Option<u8>,
}

impl Session {
    /// The image to draw frame `frame` of `motion` with, if one can be drawn now.
    pub(super) fn image_for(&self, motion: u16, frame: u32) -> Option<ImageRef> {
        let level = self.stream.texture_level(&self.character, motion, frame)?;
        if self.config.images == Images::Immediate {
            return Some(ImageRef { motion, frame, level });
        }
        let frames = self.engine.graph().motions.get(usize::from(motion))?.frames;
        // The nearest image within two frames at the level held (or better), else the nearest
        // at any level: a frame's own image from before its chunk was upgraded must not outrank
        // a neighbour's at the level held (a slow page asks only for every `image_stride`-th
        // frame, so the others' old images would stay for good).
        let mut nearest = None;
        for d in [0i64, -1, 1, -2, 2] {
            let Some(f) = u32::try_from(i64::from(frame) + d).ok().filter(|&f| f < frames) else { continue };
            let Some(ready) = self.images.get(&(motion, f)).and_then(|s| s.ready) else { continue };
            let image = ImageRef { motion, frame: f, level: ready };
            if ready <= level {
                return Some(image);
            }
            nearest.get_or_insert(image);
        }
        nearest
    }

    /// The images for a tick's samples, or None when it cannot be drawn with its own images
    /// (the blend borrow applied).
    pub(super) fn images_of(&self, tick: &Tick) -> Option<Vec<ImageRef>> {
        let got: Vec<Option<ImageRef>> = tick.samples.iter().map(|s| self.image_for(s.motion, s.frame)).collect();
        if got.len() == 2 && got.iter().any(Option::is_none) {
            let heavy = usize::from(tick.samples[1].weight > tick.samples[0].weight);
            let image = got[heavy]?;
            if tick.samples[1 - heavy].weight >= 0.5 {
                return None;
            }
            return Some(vec![image; 2]);
        }
        got.into_iter().collect::<Option<Vec<_>>>().filter(|v| !v.is_empty())
    }

    /// The images the platform should start decoding now (`Images::Decoded`): the next `ahead`
    /// frames' (those whose number is a multiple of [`Session::image_stride`]) and then what a
    /// click would show first, at the level of the chunk held, that are neither decoded at that
    /// level nor being decoded. Each is marked as being decoded.
    pub fn images_to_decode(&mut self, ahead: u32) -> Vec<ImageRef> {
        self.images_to_decode_marked(ahead).into_iter().map(|(i, _)| i).collect()
    }

    /// [`Session::images_to_decode`], each marked true when it is certain to be drawn (the
    /// frames ahead) and false for what a click would show first: a platform with few decoders
    /// gives them to the certain ones first. A hidden session asks for none (and keeps those
    /// it has, to draw at once when shown).
    pub fn images_to_decode_marked(&mut self, ahead: u32) -> Vec<(ImageRef, bool)> {
        if self.hidden() {
            return Vec::new();
        }
        let mut wanted: Vec<(u16, u32)> = Vec::new();
        let mut alternatives: Vec<(u32, u16, u32)> = Vec::new();
        let stride = self.image_stride();
        for need in self.engine.plan(ahead * 4, 3) {
            if need.likelihood >= 1.0 {
                if need.ticks_ahead <= ahead && need.frame % stride == 0 {
                    wanted.push((need.motion, need.frame));
                }
            } else {
                alternatives.push((need.ticks_ahead, need.motion, need.frame));
            }
        }
        // What a click would show first, soonest first, after the certain frames: a few images
        // (decoding a 1024 JPEG costs milliseconds of a core; most alternatives are never taken).
        alternatives.sort_unstable();
        let certain = wanted.len();
        for (_, m, f) in alternatives {
            if wanted.len() >= certain + MAX_ALTERNATIVE_IMAGES {
                break;
            }
            wanted.push((m, f));
        }
        let mut out = Vec::new();
        self.wanted_images.clear();
        for (k, (motion, frame)) in wanted.into_iter().enumerate() {
            let Some(level) = self.stream.texture_level(&self.character, motion, frame) else { continue };
            if !self.wanted_images.insert((motion, frame)) {
                continue;
            }
            let s = self.images.entry((motion, frame)).or_default();
            if s.ready.is_some_and(|r| r <= level) || s.pending.is_some() {
                continue;
            }
            s.pending = Some(level);
            out.push((ImageRef { motion, frame, level }, k < certain));
        }
        out
    }

    /// The encoded image (JPEG) of a frame's texture at the level held, for the platform to
    /// decode.
    pub fn encoded_image(&self, motion: u16, frame: u32) -> Option<(u8, &[u8])> {
        let (level, first, images) = self.encoded_chunk(motion, frame)?;
        let i = (frame - first) as usize;
        images.get(i.min(images.len().saturating_sub(1))).map(|j| (level, *j))
    }

    /// The platform decoded an image: it replaces the one it held for the same frame, unless
    /// that one is better and this one was not asked for (a video decoder gives out the frames
    /// after those asked for too). Returns whether the image is kept.
    pub fn image_decoded(&mut self, image: ImageRef) -> bool {
        let s = self.images.entry((image.motion, image.frame)).or_default();
        if s.pending != Some(image.level) && s.ready.is_some_and(|r| r < image.level) {
            return false;
        }
        if s.pending.is_some_and(|p| p >= image.level) {
            s.pending = None;
        }
        s.ready = Some(image.level);
        true
    }

    /// The platform could not decode an image: the chunk that holds it is dropped and fetched
    /// again (as one with a bad checksum), and the image is asked for once it is back.
    pub fn image_failed(&mut self, motion: u16, frame: u32) {
        if let Some(s) = self.images.get_mut(&(motion, frame)) {
            s.pending = None;
        }
        self.stream.reject_texture(&self.character, motion, frame);
    }

    /// The platform gave up decoding an image (not the bytes' fault): it is asked for again.
    pub fn image_cancelled(&mut self, motion: u16, frame: u32) {
        if let Some(s) = self.images.get_mut(&(motion, frame)) {
            s.pending = None;
        }
    }

    /// Every temporal unit (or image) of the texture chunk holding a frame, at the level held,
    /// with the chunk's first frame: a video decoder starts at the chunk's key frame.
    pub fn encoded_chunk(&self, motion: u16, frame: u32) -> Option<(u8, u32, Vec<&[u8]>)> {
        let (key, level, bytes) = self.stream.texture_chunk(&self.character, motion, frame)?;
        let r = Stream::chunk_ref(&self.character, key, level)?;
        let images = self.character.texture_images(r, usize::from(level), bytes).ok()?;
        // A shared texture is one image, whichever frame asks.
        let first = if self.character.manifest.textures.per_frame { self.character.chunk_start(key.chunk) } else { frame };
        Some((level, first, images))
    }

    /// Decoded images the platform should free: beyond `keep` held, those not wanted at the
    /// last [`Session::images_to_decode`].
    pub fn images_to_drop(&mut self, keep: usize) -> Vec<(u16, u32)> {
        let cap = keep.max(self.wanted_images.len() + 16);
        let ready: Vec<(u16, u32)> = self.images.iter().filter(|(_, s)| s.ready.is_some()).map(|(k, _)| *k).collect();
        let mut excess = ready.len().saturating_sub(cap);
        let mut out = Vec::new();
        for k in ready {
            if excess == 0 {
                break;
            }
            if !self.wanted_images.contains(&k) {
                self.images.remove(&k);
                out.push(k);
                excess -= 1;
            }
        }
        out
    }
}
