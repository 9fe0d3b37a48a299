//! What to fetch now: the chunks wanted (in [`Priority`] order), the texture level each one
//! gets, and the phases of a plan: cancel what is no longer wanted, start what is missing, then
//! upgrade what is held.

use std::collections::{HashMap, HashSet};

use surfcast_protocol::manifest::ChunkRef;

use super::levels::Missing;
use super::shared::{MAX_UPGRADES, Turn};
use super::{ChunkKey, FetchRequest, Plan, Policy, Stream, all_chunks};
use crate::engine::Engine;
use crate::stream::character::Character;

/// A fetch under way: the request and the bytes of its range received so far, of which the
/// first `handed` chunks have been verified and stored.
#[derive(Debug)]
pub(super) struct InFlight {
    pub(super) req: FetchRequest,
    pub(super) received: Vec<u8>,
    pub(super) handed: usize,
    /// Fetched to replace a chunk held at a worse level.
    pub(super) upgrade: bool,
    /// When each chunk is first drawn (seconds on the player's clock; infinite for upgrades).
    pub(super) deadlines: Vec<f64>,
    /// Drawn for certain (the continuation), not only if the user acts.
    pub(super) certain: bool,
}

impl InFlight {
    /// The transfer as the level choice sees it.
    pub(super) fn flight(&self) -> Flight {
        let got = self.received.len() as f64;
        let rest = ((self.req.end - self.req.start) as f64 - got).max(0.0);
        let marks = self
            .req
            .chunks
            .iter()
            .zip(&self.deadlines)
            .skip(self.handed)
            .map(|((_, _, r), &d)| (((r.offset + u64::from(r.length) - self.req.start) as f64 - got).max(0.0), d))
            .collect();
        Flight { rest, marks, certain: self.certain }
    }
}

/// A transfer under way (or about to start): bytes still to come and, for each chunk not yet
/// whole, the bytes until it is and when it is first drawn.
#[derive(Debug, Clone)]
pub(super) struct Flight {
    pub(super) rest: f64,
    pub(super) marks: Vec<(f64, f64)>,
    pub(super) certain: bool,
}

impl Flight {
    /// Whether a chunk of this transfer drawn at `mine` goes before one drawn at `deadline`
    /// (`certain` or not): the continuation before what a click might need, then the sooner.
    pub(super) fn before(&self, mine: f64, deadline: f64, certain: bool) -> bool {
        (self.certain && !certain) || (self.certain == certain && mine < deadline)
    }
}

/// Why a chunk is wanted, in fetch order (earlier variants first).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Priority {
    /// The continuation within the margin: drawn next, certainly. Never evicted.
    Imminent,
    /// The first chunks after a transition a click could take, within half the horizon.
    Alternative,
    /// The rest of the continuation, up to the horizon.
    Continuation,
    /// Alternatives farther ahead.
    Distant,
}

impl Priority {
    pub(super) fn certain(self) -> bool {
        matches!(self, Priority::Imminent | Priority::Continuation)
    }
}

/// A chunk wanted now, with its place in the order: first drawn in `ticks` display frames,
/// last drawn (as things stand, within the horizon) in `last_ticks`.
#[derive(Debug, Clone, Copy)]
pub(super) struct Want {
    pub(super) key: ChunkKey,
    pub(super) priority: Priority,
    pub(super) ticks: u32,
    pub(super) last_ticks: u32,
}

impl Want {
    /// Whether it is a chunk of the frame due now.
    pub(super) fn due(&self) -> bool {
        self.priority == Priority::Imminent && self.ticks == 0
    }
}

impl Stream {
    /// The wanted chunks in fetch order.
    pub(super) fn wants(&self, c: &Character, engine: &Engine) -> Vec<Want> {
        if self.config.policy == Policy::DownloadAll {
            return all_chunks(c)
                .into_iter()
                .enumerate()
                .map(|(i, key)| Want { key, priority: Priority::Imminent, ticks: i as u32, last_ticks: i as u32 })
                .collect();
        }
        let horizon = self.frames_in(self.config.horizon_s);
        let margin = self.frames_in(self.config.margin_s);
        let window = u32::from(c.manifest.chunk_frames).max(8);
        let mut best: HashMap<ChunkKey, Want> = HashMap::new();
        for need in engine.plan(horizon, window) {
            let priority = match (need.likelihood >= 1.0, need.ticks_ahead <= margin) {
                (true, true) => Priority::Imminent,
                (false, _) if need.ticks_ahead <= horizon / 2 => Priority::Alternative,
                (true, false) => Priority::Continuation,
                (false, _) => Priority::Distant,
            };
            for key in [Self::geometry_key(c, need.motion, need.frame), Self::texture_key(c, need.motion, need.frame)] {
                let w = Want { key, priority, ticks: need.ticks_ahead, last_ticks: need.ticks_ahead };
                best.entry(key)
                    .and_modify(|b| {
                        let last = b.last_ticks.max(w.last_ticks);
                        if (w.priority, w.ticks) < (b.priority, b.ticks) {
                            *b = w;
                        }
                        b.last_ticks = last;
                    })
                    .or_insert(w);
            }
        }
        let mut v: Vec<Want> = best.into_values().collect();
        v.sort_by_key(|w| (w.priority, w.ticks, w.key));
        v
    }

    pub(super) fn fetching(&self, key: ChunkKey) -> bool {
        self.in_flight.values().any(|f| f.req.chunks.iter().any(|(k, _, _)| *k == key))
    }

    pub(super) fn backing_off(&self, key: ChunkKey, now: f64) -> bool {
        self.retry_at.get(&key).is_some_and(|&(_, at)| at > now)
    }

    /// Whether a missing chunk can start now.
    pub(super) fn startable(&self, w: &Want, now: f64) -> bool {
        !self.store.contains_key(&w.key) && !self.backing_off(w.key, now) && !self.fetching(w.key)
    }

    pub(super) fn start(
        &mut self,
        chunks: Vec<(ChunkKey, u8, ChunkRef)>,
        deadlines: Vec<f64>,
        certain: bool,
        upgrade: bool,
        plan: &mut Plan,
    ) -> Flight {
        let (first, last) = (chunks[0].2, chunks[chunks.len() - 1].2);
        let (start, end) = (first.offset, last.offset + u64::from(last.length));
        let id = self.next_id;
        self.next_id += 1;
        let req = FetchRequest { id, pack: first.pack, start, end, chunks };
        self.stats.requests += 1;
        let f = InFlight { req: req.clone(), received: Vec::new(), handed: 0, upgrade, deadlines, certain };
        let flight = f.flight();
        self.in_flight.insert(id, f);
        plan.start.push(req);
        flight
    }

    /// What to start and cancel now, in phases: cancel what is no longer wanted; while the frame
    /// due is not in, keep to its chunks; start what is missing, in order; then, when nothing
    /// missing waits, upgrade what is held. On a shared link, each start is a turn taken only
    /// when no other session posted an earlier one ([`super::shared`]); while another visible
    /// session waits on the frame it is due to draw, only what plays within the margin starts;
    /// a hidden session wants only its current chunk.
    pub fn plan(&mut self, c: &Character, engine: &Engine, now: f64) -> Plan {
        self.estimate = self.link.tick(now);
        self.others = self.link.others(self.member, now);
        self.pending = None;
        let hidden = self.hidden();
        let mut wants = self.wants(c, engine);
        if hidden {
            wants.retain(Want::due);
        }
        let mut plan = Plan::default();
        self.cancel_unwanted(&wants, &mut plan);
        let stalled = self.keep_to_due(&mut wants);
        let yielding = !stalled && self.others.due_waiting;
        if yielding {
            wants.retain(|w| w.priority == Priority::Imminent);
        }
        let mut flights: Vec<Flight> = self.in_flight.values().map(InFlight::flight).chain(self.others.flights.iter().cloned()).collect();
        // What plays within the margin first: its missing chunks, then (unless the frame due
        // waits) the upgrades of those held at a worse level, so that the next seconds reach the
        // best level before anything farther starts; then the rest, and its upgrades last.
        let near = |w: &Want| w.priority == Priority::Imminent;
        let index: HashMap<ChunkKey, usize> = wants.iter().enumerate().map(|(i, w)| (w.key, i)).collect();
        let upgrading = !stalled && !yielding && !hidden;
        let near_left = self.start_missing(c, (&wants, &index), near, &mut flights, now, &mut plan);
        if upgrading && !near_left {
            self.start_upgrades(c, &wants, true, &mut flights, now, &mut plan);
        }
        let far_left = self.start_missing(c, (&wants, &index), |w| !near(w), &mut flights, now, &mut plan);
        if upgrading && !near_left && !far_left {
            self.start_upgrades(c, &wants, false, &mut flights, now, &mut plan);
        }
        self.post(now, stalled && !hidden);
        plan
    }

    /// Cancels the fetches whose chunks are no longer wanted at all.
    /// A hidden session's upgrades are cancelled too.
    pub(super) fn cancel_unwanted(&mut self, wants: &[Want], plan: &mut Plan) {
        let wanted: HashSet<ChunkKey> = wants.iter().map(|w| w.key).collect();
        let hidden = self.hidden();
        let stale: Vec<u64> = self
            .in_flight
            .iter()
            .filter(|(_, f)| (hidden && f.upgrade) || f.req.chunks.iter().all(|(k, _, _)| !wanted.contains(k)))
            .map(|(id, _)| *id)
            .collect();
        for id in stale {
            self.in_flight.remove(&id);
            self.stats.cancelled += 1;
            plan.cancel.push(id);
        }
    }

    /// While the frame due now is not in (the start, a stall), keeps only its own chunks in
    /// `wants`, so that they have the whole link instead of sharing it with later ones; once
    /// their last bytes are less than a round trip away, what plays next is asked for too, so
    /// that its first byte comes as theirs end. Returns whether the frame due is missing.
    pub(super) fn keep_to_due(&self, wants: &mut Vec<Want>) -> bool {
        let missing: Vec<ChunkKey> = wants.iter().filter(|w| w.due() && !self.store.contains_key(&w.key)).map(|w| w.key).collect();
        if missing.is_empty() {
            return false;
        }
        let flights: Vec<&InFlight> =
            self.in_flight.values().filter(|f| f.req.chunks.iter().any(|(k, _, _)| missing.contains(k))).collect();
        let all_coming = missing.iter().all(|k| self.fetching(*k));
        let rest: f64 = flights.iter().map(|f| f.flight().rest).sum();
        let tail = all_coming && self.estimate.rate_now().is_some_and(|r| rest / r <= 0.5 * self.estimate.rtt_s());
        wants.retain(|w| w.due() || (tail && w.priority == Priority::Imminent));
        true
    }

    /// Starts the missing chunks of `wants` that `which` picks, in order (`index`: each want's
    /// place in `wants`), each at the level [`Stream::level_for_missing`] gives it, the
    /// continuation in ranges. Returns whether some missing chunk was left for
    /// later (the link or the fetch limit full, or no level arriving in time).
    pub(super) fn start_missing(
        &mut self,
        c: &Character,
        (wants, index): (&[Want], &HashMap<ChunkKey, usize>),
        which: impl Fn(&Want) -> bool,
        flights: &mut Vec<Flight>,
        now: f64,
        plan: &mut Plan,
    ) -> bool {
        let mut taken: HashSet<ChunkKey> = HashSet::new();
        let mut missing_left = false;
        for w in wants.iter().filter(|w| which(w)) {
            if taken.contains(&w.key) || !self.startable(w, now) {
                continue;
            }
            let turn = Turn::missing(w.priority, self.deadline(now, w.ticks), self.weight);
            let (mine, link) = self.room();
            if !mine {
                return true;
            }
            // The frame a visible session is due to draw (its first, or a stall) goes at once,
            // beyond the link's limit and turns: nothing else on the page is as late.
            let goes_at_once = w.due() && !self.hidden();
            if !goes_at_once && (!link || self.others.yields(turn)) {
                self.wait_for(turn);
                return true;
            }
            // Until the link is measured, nothing speculative shares it with what plays next;
            // on an idle link one goes, and measures it (the first chunks may have come ahead,
            // before a page could measure anything).
            if !self.estimate.known() && !w.priority.certain() && !flights.is_empty() {
                missing_left = true;
                continue;
            }
            let level = match self.level_for_missing(c, w, flights, now) {
                Missing::Start(level) => level,
                Missing::Wait => {
                    self.wait_for(turn);
                    missing_left = true;
                    continue;
                }
                Missing::WaitForBest => {
                    self.wait_for(turn);
                    return true;
                }
            };
            let Some(first) = Self::chunk_ref(c, w.key, level).copied() else { continue };
            let mut chunks = vec![(w.key, level, first)];
            let mut deadlines = vec![self.deadline(now, w.ticks)];
            if w.priority.certain() {
                self.extend_range(c, (wants, index, &taken), flights, now, &mut chunks, &mut deadlines);
            }
            taken.extend(chunks.iter().map(|(k, _, _)| *k));
            flights.push(self.start(chunks, deadlines, w.priority.certain(), false, plan));
        }
        missing_left
    }

    /// The continuation in one range: extends `chunks` (one chunk, at its level) with the
    /// following chunks of the motion that are wanted for certain too, lie next in the same
    /// pack, and arrive in time at the same level without making a sooner transfer late.
    pub(super) fn extend_range(
        &self,
        c: &Character,
        (wants, index, taken): (&[Want], &HashMap<ChunkKey, usize>, &HashSet<ChunkKey>),
        flights: &[Flight],
        now: f64,
        chunks: &mut Vec<(ChunkKey, u8, ChunkRef)>,
        deadlines: &mut Vec<f64>,
    ) {
        let (level, first, first_deadline) = (chunks[0].1, chunks[0].2, deadlines[0]);
        // A range holds its chunks to one level: not on a rate the boot's seed gave (which
        // understates the link), only once the session's own transfers have measured it.
        if self.estimate.seeded() {
            return;
        }
        while let Some(&(last_key, _, last)) = chunks.last() {
            let key = ChunkKey { chunk: last_key.chunk + 1, ..last_key };
            let Some(next) = index.get(&key).map(|&j| wants[j]) else { break };
            if !next.priority.certain() || taken.contains(&key) || !self.startable(&next, now) {
                break;
            }
            let Some(r) = Self::chunk_ref(c, key, level) else { break };
            let bytes = (r.offset + u64::from(r.length)).saturating_sub(first.offset);
            if r.pack != last.pack || r.offset != last.offset + u64::from(last.length) || bytes > self.config.max_range_bytes {
                break;
            }
            let deadline = self.deadline(now, next.ticks);
            if self.measured()
                && (self.eta(flights, now, bytes as f64) > deadline || self.harms(flights, now, bytes as f64, first_deadline, true))
            {
                break;
            }
            chunks.push((key, level, *r));
            deadlines.push(deadline);
        }
    }

    /// Upgrades of what is held (of `wants`, those within the margin or, not `near`, the rest),
    /// when the link has slack: one chunk each, soonest first, never more than [`MAX_UPGRADES`]
    /// at once on the link, never at the price of evicting something else.
    pub(super) fn start_upgrades(
        &mut self,
        c: &Character,
        wants: &[Want],
        near: bool,
        flights: &mut Vec<Flight>,
        now: f64,
        plan: &mut Plan,
    ) {
        let mut upgrades = self.in_flight.values().filter(|f| f.upgrade).count() + self.others.upgrades;
        let allowance = self.allowance();
        for w in wants.iter().filter(|w| (w.priority == Priority::Imminent) == near) {
            let Some(held) = self.store.get(&w.key).map(|s| s.level) else { continue };
            if self.fetching(w.key) || self.backing_off(w.key, now) {
                continue;
            }
            let Some(level) = self.level_for_upgrade(c, w, held, flights, now) else { continue };
            let turn = Turn::upgrade(near, self.deadline(now, w.ticks), self.weight);
            let (mine, link) = self.room();
            if !mine {
                break;
            }
            if upgrades >= MAX_UPGRADES || !link || self.others.yields(turn) {
                self.wait_for(turn);
                break;
            }
            let Some(r) = Self::chunk_ref(c, w.key, level).copied() else { continue };
            let held_bytes = self.store.get(&w.key).map_or(0, |s| s.data.len() as u64);
            if self.cached + u64::from(r.length) > allowance.saturating_add(held_bytes) {
                continue;
            }
            flights.push(self.start(vec![(w.key, level, r)], vec![f64::INFINITY], false, true, plan));
            upgrades += 1;
        }
    }
}
