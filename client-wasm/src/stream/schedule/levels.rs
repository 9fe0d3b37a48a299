//! The texture level a chunk gets, as adaptive video players choose bitrates: the best one whose
//! rate the measured throughput sustains and whose bytes, behind what is in flight, arrive
//! before the chunk is drawn; an upgrade only when it too arrives in time.

use super::plan::{Flight, Want};
use super::*;

/// Share of the measured throughput the level choice counts on (the rest absorbs its error).
const SAFE_SHARE: f64 = 0.7;

/// What a missing chunk does now ([`Stream::level_for_missing`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Missing {
    /// Start it at this level.
    Start(u8),
    /// Wait: starting it now would make a sooner chunk late.
    Wait,
    /// Wait for the transfers under way, then start it at the best level: nothing after it in
    /// its phase starts before it.
    WaitForBest,
}

impl Stream {
    /// Bytes per second that playing at texture level `level` takes, geometry included, on
    /// average over the character.
    pub(super) fn level_rate(&self, level: usize) -> f64 {
        (self.level_bytes_per_frame[level] + self.geometry_bytes_per_frame) * f64::from(self.fps)
    }

    /// The best level whose bitrate (with geometry) fits `share` of this session's part of the
    /// throughput counted on (on a shared link, its weight's part of the visible sessions').
    pub(super) fn sustainable_level(&self, levels: usize, share: f64) -> u8 {
        let budget = self.safe_rate() * share * self.others.link_share(self.weight);
        (0..levels).find(|&l| self.level_rate(l) <= budget).unwrap_or(levels.max(1) - 1) as u8
    }

    /// Bytes per second the level choice counts on (before an estimate, what the bytes
    /// flowing so far show; a guess of 1 MB/s before any byte, which only `eta` and `harms`
    /// see, and they are consulted only with a measured rate).
    pub(super) fn safe_rate(&self) -> f64 {
        (self.estimate.rate_now().unwrap_or(1e6) * SAFE_SHARE).max(1.0)
    }

    pub(super) fn measured(&self) -> bool {
        self.estimate.rate_now().is_some()
    }

    /// When the first `bytes` of a new transfer would be in, the link shared evenly with the
    /// transfers `flights` (each takes its share until it is over).
    pub(super) fn eta(&self, flights: &[Flight], now: f64, bytes: f64) -> f64 {
        now + self.estimate.rtt_s() + (flights.iter().map(|f| f.rest.min(bytes)).sum::<f64>() + bytes) / self.safe_rate()
    }

    /// Whether a new transfer of `bytes`, first drawn at `deadline` (`certain` or not), would
    /// make one under way that goes before it late: sharing the link delays it by up to `bytes`
    /// at the rate. One already late (the frame due now, whose stall rules apply) is not counted.
    pub(super) fn harms(&self, flights: &[Flight], now: f64, bytes: f64, deadline: f64, certain: bool) -> bool {
        let rate = self.safe_rate();
        flights.iter().any(|f| {
            f.marks.iter().filter(|&&(upto, due)| f.before(due, deadline, certain) && upto > 0.0 && due > now).any(|&(upto, due)| {
                let eta = now + flights.iter().map(|g| g.rest.min(upto)).sum::<f64>() / rate;
                eta + bytes.min(upto) / rate > due
            })
        })
    }

    pub(super) fn bytes_at(c: &Character, key: ChunkKey, level: u8) -> u64 {
        Self::chunk_ref(c, key, level).map_or(u64::MAX / 4, |r| u64::from(r.length))
    }

    /// Display frames in `seconds`.
    pub(super) fn frames_in(&self, seconds: f32) -> u32 {
        (seconds * self.fps) as u32
    }

    pub(super) fn deadline(&self, now: f64, ticks: u32) -> f64 {
        now + f64::from(ticks) / f64::from(self.fps) - self.config.decode_lead_s
    }

    /// When the first `bytes` of a transfer started once `flights` are over would be in: the
    /// same bytes cross the link as when it shares it with them now.
    fn eta_after(&self, flights: &[Flight], now: f64, bytes: f64) -> f64 {
        now + self.estimate.rtt_s() + (flights.iter().map(|f| f.rest).sum::<f64>() + bytes) / self.safe_rate()
    }

    /// What a missing chunk does now, beside the transfers `flights`: it starts at the best
    /// level the throughput sustains whose bytes arrive before the chunk is drawn without making
    /// a sooner transfer late; at the smallest when none arrives in time, before any estimate,
    /// or for the frame due now. It waits where starting now would make a sooner chunk late;
    /// and a chunk of the continuation waits for the best level in time where that level would
    /// make a sooner transfer late now but arrives in time started after them (taking a worse
    /// level now spends bytes on a chunk that is then upgraded, or drawn worse: a large top
    /// level, as H.264's, at a session's start).
    pub(super) fn level_for_missing(&self, c: &Character, w: &Want, flights: &[Flight], now: f64) -> Missing {
        let levels = c.manifest.textures.levels.len();
        let smallest = (levels.max(1) - 1) as u8;
        let urgent = w.due();
        if self.config.policy == Policy::DownloadAll || !self.measured() {
            return Missing::Start(if self.config.policy == Policy::DownloadAll || w.key.part == Part::Geometry { 0 } else { smallest });
        }
        let deadline = self.deadline(now, w.ticks);
        let bytes = |l: u8| Self::bytes_at(c, w.key, l) as f64;
        let ok = |l: u8| urgent || !self.harms(flights, now, bytes(l), deadline, w.priority.certain());
        let start = |l: Option<u8>| l.map_or(Missing::Wait, Missing::Start);
        if w.key.part == Part::Geometry || levels <= 1 {
            return start(ok(0).then_some(0));
        }
        let cap = self.sustainable_level(levels, if w.priority.certain() { 1.0 } else { 0.5 });
        if w.priority.certain() && !urgent {
            let best = (cap..levels as u8).find(|&l| self.eta(flights, now, bytes(l)) <= deadline);
            if best.is_some_and(|l| !ok(l) && self.eta_after(flights, now, bytes(l)) <= deadline) {
                return Missing::WaitForBest;
            }
        }
        start((cap..smallest).find(|&l| ok(l) && self.eta(flights, now, bytes(l)) <= deadline).or_else(|| ok(smallest).then_some(smallest)))
    }

    /// The level to upgrade a held texture chunk to: the best that arrives before the chunk is
    /// last drawn without making any transfer under way late, if better than the one held.
    /// Before the link is measured, one level better while nothing else is in flight (its
    /// transfer measures the link).
    pub(super) fn level_for_upgrade(&self, c: &Character, w: &Want, held: u8, flights: &[Flight], now: f64) -> Option<u8> {
        if self.config.policy == Policy::DownloadAll || w.key.part == Part::Geometry || held == 0 {
            return None;
        }
        if !self.estimate.known() {
            return flights.is_empty().then(|| held - 1);
        }
        let last = self.deadline(now, w.last_ticks);
        (0..held).find(|&l| {
            let bytes = Self::bytes_at(c, w.key, l) as f64;
            self.eta(flights, now, bytes) <= last && !self.harms(flights, now, bytes, f64::INFINITY, false)
        })
    }
}
