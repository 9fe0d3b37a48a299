//! The first frame's chunks fetched as a page fetches them: beside the topology, from the
//! manifest's boot ranges (version 6 and later), and handed to the session's first plan, which
//! asks for exactly those ranges; the bytes of a range wholly fetched early are taken without
//! counting in the link's estimate, and a planned range that goes past one fetches only the rest.

use surfcast_client::stream::{FetchEvent, ladder_for};
use surfcast_protocol::Manifest;
use surfcast_protocol::manifest::TextureCodec;

use crate::cast::LOCAL_ID;
use crate::link::Transport;

/// Local ids of early ranges: `EARLY_ID - k` (below the manifest's and topology's).
const EARLY_ID: u64 = LOCAL_ID - 16;

enum State {
    Coming,
    Done,
    Failed,
}

struct Range {
    id: u64,
    path: String,
    start: u64,
    end: u64,
    bytes: Vec<u8>,
    state: State,
    /// The session's fetch that took it: its id and end.
    claimed: Option<(u64, u64)>,
    /// Its body's time on the clock: from (about) its first byte to its last.
    body: Option<(f64, f64)>,
}

/// A range handed to the session: `bytes` of its fetch `id` (taken as fetched ahead), then
/// `rest` to fetch over the link (none: the fetch is whole).
pub(crate) struct Handover {
    pub id: u64,
    pub bytes: Vec<u8>,
    pub rest: Option<(String, u64, u64)>,
}

/// The early ranges of one character.
#[derive(Default)]
pub(crate) struct Early {
    ranges: Vec<Range>,
    planned: bool,
}

impl Early {
    /// Starts what a page fetches of `manifest` (its bytes `raw`) beside the topology: the
    /// geometry boot range and the texture one of the ladder `codecs` takes, over `link` as
    /// seat `seat` (paths under `prefix`). Nothing before manifest version 6: a page cannot
    /// read the ranges there.
    pub(crate) fn start<T: Transport>(raw: &[u8], m: &Manifest, codecs: &[TextureCodec], link: &mut T, seat: u64, prefix: &str) -> Self {
        let mut out = Early::default();
        if raw.get(4).is_none_or(|&v| v < 6) {
            return out;
        }
        let boot = m.boot_ranges();
        let levels = &m.textures.levels;
        let ladder = ladder_for(levels, codecs);
        let texture = boot.iter().skip(1).find(|b| levels.iter().any(|l| Some(l.codec) == ladder && l.codec_string == b.codec_string));
        for (k, b) in boot.first().into_iter().chain(texture).enumerate() {
            let id = EARLY_ID - k as u64;
            let end = b.offset + u64::from(b.length);
            link.start(seat << 48 | id, &format!("{prefix}{}", b.path), b.offset, end);
            out.ranges.push(Range {
                id,
                path: b.path.clone(),
                start: b.offset,
                end,
                bytes: Vec::new(),
                state: State::Coming,
                claimed: None,
                body: None,
            });
        }
        out
    }

    /// Takes an event of one of its ranges, seen at `now` (true); any other is left to the
    /// caller.
    pub(crate) fn take(&mut self, e: &FetchEvent, now: f64) -> bool {
        let id = match e {
            FetchEvent::Data { id, .. } | FetchEvent::Done { id, .. } | FetchEvent::Failed { id, .. } => id & LOCAL_ID,
        };
        let Some(r) = self.ranges.iter_mut().find(|r| r.id == id) else { return false };
        match e {
            FetchEvent::Data { bytes, .. } => {
                r.bytes.extend_from_slice(bytes);
                r.body.get_or_insert((now, now)).1 = now;
            }
            FetchEvent::Done { seconds, first_byte_s, .. } => {
                r.state = State::Done;
                r.body = Some((now - (seconds - first_byte_s).max(0.0), now));
            }
            FetchEvent::Failed { .. } => r.state = State::Failed,
        }
        true
    }

    /// What its ranges showed of the link by `now`: each body's time on the clock, and its
    /// bytes (those still coming, so far).
    pub(crate) fn seen(&self, now: f64) -> Vec<(f64, f64, u64)> {
        let upto = |r: &Range, end: f64| if matches!(r.state, State::Coming) { now } else { end };
        self.ranges.iter().filter_map(|r| r.body.map(|(from, end)| (from, upto(r, end), r.bytes.len() as u64))).collect()
    }

    /// The session planned fetch `id` of `start..end` of pack `path`: true when an early range
    /// starts there and ends within it, which it takes (the caller starts nothing on the link).
    pub(crate) fn claim(&mut self, id: u64, path: &str, start: u64, end: u64) -> bool {
        if self.planned {
            return false;
        }
        let Some(r) = self.ranges.iter_mut().find(|r| r.claimed.is_none() && r.path == path && r.start == start && r.end <= end) else {
            return false;
        };
        r.claimed = Some((id, end));
        true
    }

    /// After the first plan: the ranges it did not take are cancelled. Returns how many.
    pub(crate) fn settle<T: Transport>(&mut self, link: &mut T, seat: u64) -> u64 {
        if self.planned {
            return 0;
        }
        self.planned = true;
        let mut dropped = 0;
        self.ranges.retain(|r| {
            if r.claimed.is_some() {
                return true;
            }
            if matches!(r.state, State::Coming) {
                link.cancel(seat << 48 | r.id);
            }
            dropped += 1;
            false
        });
        dropped
    }

    /// The claimed ranges that are over, to hand to the session (a failed one hands nothing
    /// and its whole range is fetched again, as a page's fetch would be).
    pub(crate) fn ready(&mut self) -> Vec<Handover> {
        let mut out = Vec::new();
        self.ranges.retain_mut(|r| {
            let Some((id, end)) = r.claimed else { return true };
            let (bytes, from) = match r.state {
                State::Coming => return true,
                State::Done => (std::mem::take(&mut r.bytes), r.end),
                State::Failed => (Vec::new(), r.start),
            };
            out.push(Handover { id, bytes, rest: (from < end).then(|| (r.path.clone(), from, end)) });
            false
        });
        out
    }
}

/// Bytes over the time any of the transfers `(body start, body end, bytes)` was flowing (the
/// union of their bodies): what a page's Resource Timing shows of the link.
pub(crate) fn busy_union(transfers: impl IntoIterator<Item = (f64, f64, u64)>) -> (u64, f64) {
    let mut t: Vec<(f64, f64, u64)> = transfers.into_iter().collect();
    t.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut bytes, mut busy, mut end) = (0, 0.0, f64::NEG_INFINITY);
    for (from, to, b) in t {
        bytes += b;
        busy += (to - from.max(end)).max(0.0);
        end = end.max(to);
    }
    (bytes, busy)
}

#[cfg(test)]
mod tests {
    use super::busy_union;

    #[test]
    fn overlapping_bodies_count_their_time_once() {
        let (bytes, busy) = busy_union([(0.0, 0.1, 100), (0.2, 0.5, 300), (0.3, 0.4, 50), (0.45, 0.6, 50)]);
        assert_eq!(bytes, 500);
        assert!((busy - 0.5).abs() < 1e-9, "{busy}");
        assert_eq!(busy_union([]), (0, 0.0));
    }
}
