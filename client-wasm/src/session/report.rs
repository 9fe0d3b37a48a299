//! The session's figures: the counters kept as it plays and the report made of them.

use serde::Serialize;

use super::Session;
use crate::engine::Event;
use crate::engine::latency::{Latency, latencies};
use crate::stream::Policy;

#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Bytes {
    pub manifest: u64,
    pub topology: u64,
    pub geometry: u64,
    pub texture: u64,
    pub total: u64,
}

/// The session's figures: what `surfcast play --json` prints and the page's `stats()` returns.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Report {
    pub character: String,
    pub policy: &'static str,
    /// Seconds from the first frame to now.
    pub duration_s: f64,
    /// From the session's start (its first request) to the first frame drawn.
    pub ttff_ms: Option<f64>,
    pub stalls: u64,
    pub stall_ms: f64,
    /// Of the stalls, those that waited for the platform's decoding of images whose chunks were
    /// in (the rest waited for chunks).
    pub image_stalls: u64,
    /// Frames drawn with an earlier frame's images (on the GPU still) while theirs decoded.
    pub stale_frames: u64,
    /// Frames drawn with the image of a neighbouring frame of their motion (at most two away):
    /// theirs was still decoding, or the page draws slower than the character's rate and only
    /// every second or third image was decoded.
    pub neighbour_image_frames: u64,
    /// Time the character's clock jumped over, unplayed: the page asked for no frame for over
    /// half a second (a hidden tab, a main thread held up, a page drawing too slowly to catch
    /// up). Not a stall: the chunks were not what it waited for.
    pub skipped_ms: f64,
    pub bytes: Bytes,
    pub requests: u64,
    pub peak_cache_bytes: u64,
    pub cache_bytes: u64,
    /// Seconds of playback in hand now.
    pub buffered_s: f64,
    pub frames_played: u64,
    /// Request to the start of the transition that answers it, on the session's clock.
    pub transition_latency_ms: Latency,
    /// The same requests answered by an engine that never waits: engine frames from the
    /// request to its answer, at the character's rate.
    pub ideal_transition_latency_ms: Latency,
    pub refetches: u64,
    pub failures: u64,
    pub evicted: u64,
    /// The player's estimate of the link's throughput.
    pub estimated_bytes_per_s: f64,
    /// The texture ladder played: "av1" or "jpeg".
    pub texture_codec: &'static str,
    /// Frames drawn, by the texture level of their heaviest sample (0 = the best).
    pub texture_level_histogram: Vec<u64>,
    /// Mean over the frames drawn of the displayed PSNR of the level each was drawn with (the
    /// manifest's `psnr_db`); None when the manifest does not give it.
    pub displayed_texture_psnr_db: Option<f64>,
    /// Texture chunks received, by level (upgrades included).
    pub texture_chunks_fetched: Vec<u64>,
    pub current_motion: u16,
    pub parameter: Option<f32>,
}

/// What the session counts as it plays (the [`Report`]'s running figures).
#[derive(Debug, Default)]
pub(super) struct Counters {
    pub(super) frames_played: u64,
    pub(super) stalls: u64,
    pub(super) stall_s: f64,
    pub(super) image_stalls: u64,
    pub(super) stale_frames: u64,
    pub(super) neighbour_image_frames: u64,
    pub(super) skipped_s: f64,
    /// Frames drawn, by the texture level of their heaviest sample.
    pub(super) level_histogram: Vec<u64>,
}

impl Counters {
    pub(super) fn new(levels: usize) -> Counters {
        Counters { level_histogram: vec![0; levels], ..Counters::default() }
    }
}

impl Session {
    /// The figures at `now`.
    pub fn report(&self, now: f64) -> Report {
        let st = &self.stream.stats;
        let (m, t) = self.start_bytes;
        let ideal_events: Vec<(f64, u64, Event)> = self.events.iter().map(|(_, k, e)| (*k as f64 / self.fps, *k, e.clone())).collect();
        let ideal_requests: Vec<(f64, u64)> = self.requests.iter().map(|&(_, k)| (k as f64 / self.fps, k)).collect();
        Report {
            character: self.character.manifest.name.clone(),
            policy: match self.stream.config.policy {
                Policy::Stream => "stream",
                Policy::DownloadAll => "download-all",
            },
            duration_s: self.first_frame_s.map_or(0.0, |f| (now - f).max(0.0)),
            ttff_ms: self.first_frame_s.map(|f| (f - self.started_s) * 1000.0),
            stalls: self.counts.stalls,
            stall_ms: self.counts.stall_s * 1000.0,
            image_stalls: self.counts.image_stalls,
            stale_frames: self.counts.stale_frames,
            neighbour_image_frames: self.counts.neighbour_image_frames,
            skipped_ms: self.counts.skipped_s * 1000.0,
            bytes: Bytes {
                manifest: m,
                topology: t,
                geometry: st.geometry_bytes,
                texture: st.texture_bytes,
                total: m + t + st.geometry_bytes + st.texture_bytes,
            },
            requests: st.requests,
            texture_codec: self.character.texture_codec().name(),
            peak_cache_bytes: st.peak_cache_bytes,
            cache_bytes: self.stream.cached_bytes(),
            buffered_s: self.buffered_s(),
            frames_played: self.counts.frames_played,
            transition_latency_ms: Latency::of(latencies(&self.events, &self.requests)),
            ideal_transition_latency_ms: Latency::of(latencies(&ideal_events, &ideal_requests)),
            refetches: st.refetches,
            failures: st.failures,
            evicted: st.evicted,
            estimated_bytes_per_s: self.stream.estimate.bytes_per_s,
            texture_level_histogram: self.counts.level_histogram.clone(),
            displayed_texture_psnr_db: self.displayed_psnr(),
            texture_chunks_fetched: st.texture_levels.clone(),
            current_motion: self.engine.current_motion(),
            parameter: self.current.as_ref().and_then(|f| f.tick.parameter),
        }
    }

    /// The mean displayed PSNR over the frames drawn, from the level histogram.
    fn displayed_psnr(&self) -> Option<f64> {
        let levels = &self.character.manifest.textures.levels;
        if levels.iter().any(|l| l.psnr_db <= 0.0) || self.counts.frames_played == 0 {
            return None;
        }
        let sum: f64 = self.counts.level_histogram.iter().zip(levels).map(|(&n, l)| n as f64 * f64::from(l.psnr_db)).sum();
        Some(sum / self.counts.level_histogram.iter().sum::<u64>().max(1) as f64)
    }
}
