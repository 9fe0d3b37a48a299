//! The link that the sessions of one page (or of one `surfcast play` process) share: one
//! throughput estimate, one count of fetches and upgrades in flight, one budget of bytes held,
//! and a board on which each session posts what it waits for, so that the link is filled in one
//! order across the page: what a visible character draws soonest first (ties to the larger on
//! screen), every visible character's near continuation before any upgrade, upgrades to the
//! largest on screen first, and a hidden character's current chunk last.
//!
//! Each session still plans on its own step; the board is how it sees the others: their
//! transfers (so that the level choice and the lateness checks count the whole link), their
//! weights, whether one waits on the frame it is due to draw, and the first [`Turn`] each could
//! not take. A session takes a turn only when no other posted an earlier one.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::rc::Rc;

use super::Stream;
use super::estimate::Estimate;
use super::plan::{Flight, InFlight, Priority};

/// Fetches in flight at once on the whole link (a browser's connections per host); the chunks
/// of a frame a visible session is due to draw go beyond it.
pub const LINK_MAX_IN_FLIGHT: usize = 6;
/// Upgrade fetches in flight at once on the whole link (each one chunk), so that a chunk that
/// goes missing anywhere finds the link almost free.
pub const MAX_UPGRADES: usize = 2;
/// Seconds after which what a session posted no longer holds the others back (its waits and its
/// turns), should it stop planning without leaving (a character the page no longer steps).
const STALE_S: f64 = 1.0;
/// The least weight a session counts with when the budget of bytes held is shared out, so that
/// a hidden one keeps its current chunk.
const MIN_MEMORY_WEIGHT: f64 = 0.05;

/// A place in the link's order (earlier first): the phase, then two keys within it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Turn {
    phase: u8,
    first: f64,
    second: f64,
}

impl Turn {
    /// A missing chunk of a session of `weight`, first drawn at `deadline`.
    pub(super) fn missing(priority: Priority, deadline: f64, weight: f32) -> Self {
        if weight <= 0.0 {
            return Self { phase: 6, first: deadline, second: 0.0 };
        }
        let phase = match priority {
            Priority::Imminent => 0,
            Priority::Alternative => 2,
            Priority::Continuation => 3,
            Priority::Distant => 4,
        };
        Self { phase, first: deadline, second: -f64::from(weight) }
    }

    /// An upgrade of a held chunk (`near`: drawn within the margin), larger on screen first.
    pub(super) fn upgrade(near: bool, deadline: f64, weight: f32) -> Self {
        Self { phase: if near { 1 } else { 5 }, first: -f64::from(weight), second: deadline }
    }

    pub(super) fn before(&self, other: &Turn) -> bool {
        (self.phase, self.first, self.second).partial_cmp(&(other.phase, other.first, other.second)) == Some(std::cmp::Ordering::Less)
    }
}

/// One session as the others see it.
#[derive(Debug, Clone)]
pub(super) struct Member {
    pub(super) weight: f32,
    pub(super) flights: Vec<Flight>,
    pub(super) upgrades: usize,
    /// A transfer of it is in its body (bytes flowing), as of its last plan.
    pub(super) in_body: bool,
    /// Visible and waiting on the frame it is due to draw (its first, or a stall).
    pub(super) due_waiting: bool,
    /// The first turn it could not take at its last plan.
    pub(super) pending: Option<Turn>,
    /// When it last planned.
    pub(super) posted_at: f64,
}

impl Member {
    fn new(weight: f32) -> Self {
        Self { weight, flights: Vec::new(), upgrades: 0, in_body: false, due_waiting: false, pending: None, posted_at: f64::NEG_INFINITY }
    }
}

#[derive(Debug)]
pub(super) struct Board {
    pub(super) estimate: Estimate,
    /// Bytes arrived since the estimate's last tick.
    flowed: bool,
    members: BTreeMap<u32, Member>,
    next: u32,
}

/// A handle on a link shared by sessions ([`super::Stream::join`]); clones are the same link.
/// A stream made alone has a link of its own.
#[derive(Debug, Clone)]
pub struct SharedLink(Rc<RefCell<Board>>);

impl Default for SharedLink {
    fn default() -> Self {
        Self::new()
    }
}

impl SharedLink {
    pub fn new() -> Self {
        Self(Rc::new(RefCell::new(Board { estimate: Estimate::new(), flowed: false, members: BTreeMap::new(), next: 0 })))
    }

    /// The sessions on the link.
    pub fn members(&self) -> usize {
        self.0.borrow().members.len()
    }

    /// The link's estimate now.
    pub fn estimate(&self) -> Estimate {
        self.0.borrow().estimate
    }

    pub(super) fn enter(&self, weight: f32) -> u32 {
        let mut b = self.0.borrow_mut();
        let id = b.next;
        b.next += 1;
        b.members.insert(id, Member::new(weight));
        id
    }

    pub(super) fn leave(&self, id: u32) {
        self.0.borrow_mut().members.remove(&id);
    }

    pub(super) fn same(&self, other: &SharedLink) -> bool {
        Rc::ptr_eq(&self.0, &other.0)
    }

    /// Time passes for the estimate: the link was busy when bytes flowed, or a transfer of any
    /// session was in its body. Returns the estimate.
    pub(super) fn tick(&self, now: f64) -> Estimate {
        let mut b = self.0.borrow_mut();
        let busy = b.flowed || b.members.values().any(|m| m.in_body);
        b.estimate.tick(now, busy);
        b.flowed = false;
        b.estimate
    }

    pub(super) fn arrived(&self, bytes: u64) {
        let mut b = self.0.borrow_mut();
        b.estimate.arrived(bytes);
        b.flowed |= bytes > 0;
    }

    /// [`Estimate::seed`] for the link (its first session's boot; later ones find it known).
    pub(super) fn seed(&self, bytes: u64, busy_s: f64, first_byte_s: f64) {
        self.0.borrow_mut().estimate.seed(bytes, busy_s, first_byte_s);
    }

    pub(super) fn record_rtt(&self, first_byte_s: f64) {
        self.0.borrow_mut().estimate.record_rtt(first_byte_s);
    }

    pub(super) fn with_member<R>(&self, id: u32, f: impl FnOnce(&mut Member) -> R) -> Option<R> {
        self.0.borrow_mut().members.get_mut(&id).map(f)
    }

    /// What the others post, as `id` sees it at `now` (their transfers always; their waits and
    /// turns while fresh).
    pub(super) fn others(&self, id: u32, now: f64) -> Others {
        let b = self.0.borrow();
        let mut o = Others::none();
        for (&k, m) in &b.members {
            o.weights += f64::from(m.weight.max(0.0));
            o.memory_weights += f64::from(m.weight).max(MIN_MEMORY_WEIGHT);
            if k == id {
                continue;
            }
            o.flights.extend(m.flights.iter().cloned());
            o.in_flight += m.flights.len();
            o.upgrades += m.upgrades;
            if now - m.posted_at > STALE_S {
                continue;
            }
            o.due_waiting |= m.due_waiting && m.weight > 0.0;
            if let Some(t) = m.pending
                && o.first.is_none_or(|f: Turn| t.before(&f))
            {
                o.first = Some(t);
            }
        }
        o
    }
}

/// The other sessions of a link at one plan.
#[derive(Debug, Clone)]
pub(super) struct Others {
    pub(super) flights: Vec<Flight>,
    pub(super) in_flight: usize,
    pub(super) upgrades: usize,
    /// A visible one waits on the frame it is due to draw.
    pub(super) due_waiting: bool,
    /// The earliest turn one of them could not take.
    pub(super) first: Option<Turn>,
    /// The weights of every session, this one's included.
    weights: f64,
    memory_weights: f64,
}

impl Others {
    /// The others' view before any is known (a stream alone).
    pub(super) fn none() -> Self {
        Self { flights: Vec::new(), in_flight: 0, upgrades: 0, due_waiting: false, first: None, weights: 0.0, memory_weights: 0.0 }
    }

    /// Whether a turn must wait for another session's earlier one.
    pub(super) fn yields(&self, turn: Turn) -> bool {
        self.first.is_some_and(|f| f.before(&turn))
    }

    /// The share of the link the level choice counts on for a session of `weight`.
    pub(super) fn link_share(&self, weight: f32) -> f64 {
        if self.weights <= 0.0 { 1.0 } else { (f64::from(weight.max(0.0)) / self.weights).clamp(0.0, 1.0) }
    }

    /// The part of a budget of bytes held that a session of `weight` may keep.
    pub(super) fn memory_share(&self, weight: f32) -> f64 {
        if self.memory_weights <= 0.0 { 1.0 } else { (f64::from(weight).max(MIN_MEMORY_WEIGHT) / self.memory_weights).clamp(0.0, 1.0) }
    }
}

/// A stream's side of the board.
impl Stream {
    /// Posts on the link's board what the others see of this session until its next plan.
    pub(super) fn post(&self, now: f64, due_waiting: bool) {
        let flights: Vec<Flight> = self.in_flight.values().map(InFlight::flight).collect();
        let upgrades = self.in_flight.values().filter(|f| f.upgrade).count();
        // The next interval counts as busy when a transfer is in its body (its first byte came);
        // bytes arriving in the interval make it busy too (`on_data`).
        let in_body = self.in_flight.values().any(|f| !f.received.is_empty());
        let pending = self.pending;
        self.link.with_member(self.member, |m| {
            m.flights = flights;
            m.upgrades = upgrades;
            m.in_body = in_body;
            m.due_waiting = due_waiting;
            (m.pending, m.posted_at) = (pending, now);
        });
    }

    /// Notes a turn this session could not take now.
    pub(super) fn wait_for(&mut self, turn: Turn) {
        if self.pending.is_none_or(|p| turn.before(&p)) {
            self.pending = Some(turn);
        }
    }

    /// Whether the link has room for another fetch of this session (its own limit, then the
    /// link's).
    pub(super) fn room(&self) -> (bool, bool) {
        (self.in_flight.len() < self.config.max_in_flight, self.in_flight.len() + self.others.in_flight < LINK_MAX_IN_FLIGHT)
    }
}
