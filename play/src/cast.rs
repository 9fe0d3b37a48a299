//! The loop that plays headless sessions, one or a cast of several characters over one modelled
//! link (`surfcast play URL URL...`). Each character boots (manifest, then topology, polled every
//! 5 ms) and then plays on its own grid of display frames: hand fetched chunks to the session,
//! apply due input and view changes, let the scheduler start and cancel fetches, and draw the
//! engine's next frame if everything it needs is in. The links are polled at each moment one of
//! the characters is due, and what arrives waits for its character's next moment, so a cast of
//! one plays exactly as a single session always has.
//!
//! A cast runs `duration_s` from its first frame (the first any character draws); view changes
//! are timed from there, each character's input from its own first frame.

use serde::Serialize;
use surfcast_client::session::{Images, Session, Step};
use surfcast_client::stream::{ChunkKey, FetchEvent, Part, SHARED, SharedLink, StreamConfig};
use surfcast_protocol::{Limits, Manifest};

use crate::early::{Early, busy_union};
use crate::link::{FetchLogEntry, Link, LinkConfig, Source, Transport};
use crate::session::{Input, Logs, PlayError, PlayedFrame, Report, Resolved, random_actions, resolve};

/// How the characters of a cast share the bandwidth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Sharing {
    /// One link, one estimate, and the page's order of turns (what a page of the web player does).
    Arbitrated,
    /// One link, each session planning as if it had the link alone (and every one in view).
    Independent,
    /// A link each, of an equal part of the bandwidth (every one in view).
    Split,
}

impl Sharing {
    pub fn name(self) -> &'static str {
        match self {
            Sharing::Arbitrated => "arbitrated",
            Sharing::Independent => "independent",
            Sharing::Split => "split",
        }
    }
}

/// One character of a cast.
#[derive(Debug, Clone)]
pub struct Member {
    /// Its name in the report (its folder's).
    pub name: String,
    pub input: Input,
    /// Its share of the view at the start (0: out of view).
    pub weight: f32,
    /// Changes of it: (seconds from the cast's first frame, weight), in time order.
    pub weight_at: Vec<(f64, f32)>,
}

impl Member {
    pub fn new(name: &str, input: Input) -> Self {
        Self { name: name.into(), input, weight: 1.0, weight_at: Vec::new() }
    }
}

#[derive(Debug, Clone)]
pub struct CastConfig {
    /// The whole link (each of `Split`'s links takes an equal part of its bandwidth).
    pub link: LinkConfig,
    pub duration_s: f64,
    pub stream: StreamConfig,
    pub sharing: Sharing,
}

/// A character brought into view: when (seconds from the cast's first frame), and how long
/// until it drew a frame and a frame at the top texture level.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Shown {
    pub t: f64,
    pub weight: f32,
    pub first_frame_after_s: Option<f64>,
    pub top_level_after_s: Option<f64>,
}

/// One character's figures in a cast.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CharacterReport {
    pub name: String,
    #[serde(flatten)]
    pub report: Report,
    /// Fetches started once the first geometry and texture chunks were in.
    pub fetches_after_first_chunk: u64,
    pub shown: Vec<Shown>,
}

/// The link's totals over the cast.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LinkTotals {
    pub sharing: Sharing,
    pub bandwidth_bytes_per_s: f64,
    pub rtt_ms: f64,
    pub duration_s: f64,
    pub bytes: u64,
    pub requests: u64,
    pub stalls: u64,
}

/// `surfcast play URL URL... --json`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CastReport {
    pub link: LinkTotals,
    pub characters: Vec<CharacterReport>,
}

impl CastReport {
    /// The report as `surfcast play` prints it without `--json`.
    pub fn summary(&self) -> String {
        let l = &self.link;
        let mut out = format!(
            "{} characters over {:.1} Mbit/s, {:.0} ms round trip ({}), {:.0} s: {:.2} MB in {} requests, {} stalls\n",
            self.characters.len(),
            l.bandwidth_bytes_per_s * 8.0 / 1e6,
            l.rtt_ms,
            l.sharing.name(),
            l.duration_s,
            l.bytes as f64 / 1e6,
            l.requests,
            l.stalls
        );
        for c in &self.characters {
            let top = c.report.texture_level_histogram.first().copied().unwrap_or(0) as f64 / c.report.frames_played.max(1) as f64;
            out += &format!(
                "  {}: first frame {}, {} frames, {} stalls, {:.1}% at the top level, {:.2} MB, {} fetches after the first chunk\n",
                c.name,
                c.report.ttff_ms.map_or("none".into(), |t| format!("after {t:.0} ms")),
                c.report.frames_played,
                c.report.stalls,
                top * 100.0,
                c.report.bytes.total as f64 / 1e6,
                c.fetches_after_first_chunk
            );
            for s in &c.shown {
                out += &format!(
                    "    shown at {:.1} s: a frame after {}, the top level after {}\n",
                    s.t,
                    s.first_frame_after_s.map_or("never".into(), |t| format!("{t:.2} s")),
                    s.top_level_after_s.map_or("never".into(), |t| format!("{t:.2} s"))
                );
            }
        }
        out
    }
}

/// Several characters' sources (the first path segment picks one: `"2/manifest.bin"`).
struct Each<S>(Vec<S>);

impl<S: Source> Source for Each<S> {
    fn get(&mut self, path: &str, start: u64, end: u64, now: f64) -> Result<Vec<u8>, String> {
        let (i, rest) = path.split_once('/').ok_or_else(|| format!("{path}: no character"))?;
        let s = i.parse::<usize>().ok().and_then(|i| self.0.get_mut(i)).ok_or_else(|| format!("{path}: no character {i}"))?;
        s.get(rest, start, end, now)
    }
}

/// Plays `members`, the character folder of each from `sources` (in the same order), over the
/// modelled link of `config`, on the virtual clock. Their weights count where the sharing is
/// `Arbitrated`; the other two are the baselines, sessions that know nothing of the view.
pub fn run_cast<S: Source>(sources: Vec<S>, members: Vec<Member>, config: &CastConfig) -> Result<(CastReport, Vec<Logs>), PlayError> {
    let n = members.len().max(1);
    let link = config.link;
    // The baselines are sessions as they were before a page shared its link: none knows the view.
    let members: Vec<Member> = if config.sharing == Sharing::Arbitrated {
        members
    } else {
        members.into_iter().map(|m| Member { weight: 1.0, weight_at: Vec::new(), ..m }).collect()
    };
    let (seats, played) = match config.sharing {
        Sharing::Split => {
            let part = LinkConfig { bytes_per_s: link.bytes_per_s / n as f64, ..link };
            let mut seats: Vec<Seat> = members.into_iter().enumerate().map(|(i, m)| Seat::new(m, i, i, String::new())).collect();
            let mut links: Vec<Link<S>> = sources.into_iter().map(|s| Link::new(s, part)).collect();
            let played = play_seats(&mut links, part, &mut seats, config, None)?;
            (seats, played)
        }
        Sharing::Arbitrated | Sharing::Independent => {
            let mut seats: Vec<Seat> = members.into_iter().enumerate().map(|(i, m)| Seat::new(m, i, 0, format!("{i}/"))).collect();
            let shared = (config.sharing == Sharing::Arbitrated).then(SharedLink::new);
            let mut links = vec![Link::new(Each(sources), link)];
            let played = play_seats(&mut links, link, &mut seats, config, shared.as_ref())?;
            (seats, played)
        }
    };
    let mut characters = Vec::new();
    let mut logs = Vec::new();
    for (seat, (report, seat_logs)) in seats.into_iter().zip(played) {
        characters.push(CharacterReport {
            name: seat.member.name,
            report,
            fetches_after_first_chunk: seat.fetches_after_first_chunk,
            shown: seat.shown.into_iter().map(|(_, s)| s).collect(),
        });
        logs.push(seat_logs);
    }
    let link = LinkTotals {
        sharing: config.sharing,
        bandwidth_bytes_per_s: link.bytes_per_s,
        rtt_ms: link.rtt_s * 1000.0,
        duration_s: config.duration_s,
        bytes: characters.iter().map(|c| c.report.bytes.total).sum(),
        requests: characters.iter().map(|c| c.report.requests).sum(),
        stalls: characters.iter().map(|c| c.report.stalls).sum(),
    };
    Ok((CastReport { link, characters }, logs))
}

/// Fetch ids on a link carry their character in the bits above these.
pub(crate) const LOCAL_ID: u64 = (1 << 48) - 1;
const MANIFEST_ID: u64 = LOCAL_ID - 1;
const TOPOLOGY_ID: u64 = LOCAL_ID - 2;
/// The boot's polling step, seconds.
const BOOT_STEP: f64 = 0.005;
/// A character that never draws gives up after this much virtual time.
const GIVE_UP_S: f64 = 600.0;

enum Phase {
    /// Fetching the manifest (`None`), then the topology.
    Boot {
        manifest: Option<Vec<u8>>,
        bytes: Vec<u8>,
        started: bool,
        polls: u64,
        /// What the boot's transfers showed of the link: each body's time on the clock and its
        /// bytes, and the least time to a first byte (the session's first plan starts from
        /// it, as a page's does from its own downloads).
        seen: (Vec<(f64, f64, u64)>, f64),
    },
    Play(Box<Playing>),
    Over,
}

struct Playing {
    session: Session,
    graph: std::sync::Arc<surfcast_client::engine::MotionGraph>,
    fps: f64,
    boot_end: f64,
    frame_no: u64,
    first_frame_no: Option<u64>,
    actions: Vec<(f64, Resolved)>,
    next_action: usize,
    next_weight: usize,
}

/// A character being played.
struct Seat {
    member: Member,
    index: u64,
    /// Its link among the cast's, and the prefix of its paths there.
    link: usize,
    prefix: String,
    phase: Phase,
    wake: f64,
    queue: Vec<FetchEvent>,
    logs: Logs,
    /// The first frame's chunks, fetched beside the topology as a page does.
    early: Early,
    /// Early ranges the first plan did not take.
    early_dropped: u64,
    first_chunks: (bool, bool),
    fetches_after_first_chunk: u64,
    /// Each time it was brought into view: (the time on the clock, the figures).
    shown: Vec<(f64, Shown)>,
    report: Option<Report>,
}

/// The cast's first frame: the character that drew it, at which of its frames, when.
type First = Option<(u64, u64, f64)>;

impl Seat {
    /// The character `index` of a cast, on link `link` of the cast's, its paths there under
    /// `prefix`.
    fn new(member: Member, index: usize, link: usize, prefix: String) -> Self {
        Self {
            member,
            index: index as u64,
            link,
            prefix,
            phase: Phase::Boot { manifest: None, bytes: Vec::new(), started: false, polls: 0, seen: (Vec::new(), f64::INFINITY) },
            wake: 0.0,
            queue: Vec::new(),
            logs: Logs::default(),
            early: Early::default(),
            early_dropped: 0,
            first_chunks: (false, false),
            fetches_after_first_chunk: 0,
            shown: Vec::new(),
            report: None,
        }
    }

    /// Whether its time is up at its next moment (checked before the link is polled then).
    fn over(&self, first: First, config: &CastConfig) -> bool {
        let Phase::Play(p) = &self.phase else { return false };
        match first {
            Some((seat, f0, _)) if seat == self.index => p.frame_no >= f0 + (config.duration_s * p.fps).round() as u64,
            Some((_, _, t0)) => self.wake >= t0 + config.duration_s - 1e-9,
            None => p.frame_no as f64 / p.fps >= GIVE_UP_S,
        }
    }

    fn playing(&self) -> bool {
        !matches!(self.phase, Phase::Over)
    }

    fn finish(&mut self, link: LinkConfig) {
        if let Phase::Play(p) = &self.phase {
            let mut report = p.session.report(self.wake);
            // The manifest and the topology were fetched before the session, and the early
            // ranges its first plan did not take.
            report.requests += 2 + self.early_dropped;
            self.report = Some(Report { session: report, bandwidth_bytes_per_s: link.bytes_per_s, rtt_ms: link.rtt_s * 1000.0 });
        }
        self.phase = Phase::Over;
    }

    /// Its moment `now`: what arrived, then what it does.
    fn act<T: Transport>(
        &mut self,
        link: &mut T,
        now: f64,
        config: &CastConfig,
        shared: Option<&SharedLink>,
        first: &mut First,
    ) -> Result<(), PlayError> {
        if let Phase::Boot { .. } = self.phase {
            self.boot(link, now, config, shared)?;
        }
        if matches!(self.phase, Phase::Play(_)) && self.wake == now {
            self.frame(link, now, first);
        }
        Ok(())
    }

    /// A boot step: the manifest, then the topology, then the session (its first frame due at once).
    fn boot<T: Transport>(&mut self, link: &mut T, now: f64, config: &CastConfig, shared: Option<&SharedLink>) -> Result<(), PlayError> {
        let name = if self.prefix.is_empty() { String::new() } else { format!("{}: ", self.member.name) };
        let Phase::Boot { manifest, bytes, started, polls, seen } = &mut self.phase else { return Ok(()) };
        if !*started {
            *started = true;
            link.start(self.index << 48 | MANIFEST_ID, &format!("{}manifest.bin", self.prefix), 0, u64::MAX);
            self.wake = now + BOOT_STEP;
            return Ok(());
        }
        *polls += 1;
        let limits = Limits::default();
        let mut done = false;
        for e in std::mem::take(&mut self.queue) {
            if self.early.take(&e, now) {
                continue;
            }
            match e {
                FetchEvent::Data { bytes: b, .. } => bytes.extend(b),
                FetchEvent::Done { seconds, first_byte_s, .. } => {
                    done = true;
                    seen.0.push((now - (seconds - first_byte_s).max(0.0), now, bytes.len() as u64));
                    seen.1 = seen.1.min(first_byte_s);
                }
                FetchEvent::Failed { reason, .. } => {
                    let what = match manifest {
                        None => format!("{name}manifest.bin"),
                        Some(_) => format!("{name}the topology"),
                    };
                    return Err(PlayError::Boot { what, reason });
                }
            }
        }
        if !done {
            if *polls >= 1_000_000 {
                return Err(PlayError::Boot { what: format!("{name}manifest.bin and the topology"), reason: "never finished".into() });
            }
            self.wake = now + BOOT_STEP;
            return Ok(());
        }
        let got = std::mem::take(bytes);
        let Some(manifest_bytes) = manifest.take() else {
            let m = Manifest::decode(&got, &limits).map_err(|e| PlayError::Load(format!("{name}manifest.bin: {e}")))?;
            let path = m.topology.path.clone();
            link.start(self.index << 48 | TOPOLOGY_ID, &format!("{}{path}", self.prefix), 0, u64::MAX);
            self.early = Early::start(&got, &m, &config.stream.texture_codecs, link, self.index, &self.prefix);
            *manifest = Some(got);
            self.wake = now + BOOT_STEP;
            return Ok(());
        };
        let session_config =
            surfcast_client::session::SessionConfig { stream: config.stream.clone(), images: Images::Immediate, ..Default::default() };
        // The session starts at 0, when the manifest was asked for: its first frame counts the boot.
        let mut session = Session::new(&manifest_bytes, &got, session_config, 0.0).map_err(|e| PlayError::Load(format!("{name}{e}")))?;
        if let Some(l) = shared {
            session.join(l);
        }
        let (bytes, busy_s) = busy_union(seen.0.iter().copied().chain(self.early.seen(now)));
        session.seed_link(bytes, busy_s, seen.1);
        session.set_weight(self.member.weight, now);
        let graph = session.graph().clone();
        let fps = session.fps();
        let actions = match &self.member.input {
            Input::Script(a) => a.clone(),
            Input::Random { seed } => random_actions(&graph, *seed, config.duration_s),
        };
        // Names are checked before the session starts, not when first used.
        let actions = actions.iter().map(|(t, a)| resolve(&graph, a).map(|r| (*t, r))).collect::<Result<Vec<_>, _>>()?;
        self.phase = Phase::Play(Box::new(Playing {
            session,
            graph,
            fps,
            boot_end: now,
            frame_no: 0,
            first_frame_no: None,
            actions,
            next_action: 0,
            next_weight: 0,
        }));
        self.wake = now;
        Ok(())
    }

    /// The early ranges the session's fetches took that are in: their bytes handed over as
    /// fetched ahead, then the rest of each fetch started (or the fetch ended).
    fn hand_over_early<T: Transport>(&mut self, link: &mut T, now: f64) {
        let Phase::Play(p) = &mut self.phase else { return };
        for h in self.early.ready() {
            arrived(&mut self.logs, &mut self.first_chunks, now, p.session.on_data_ahead(h.id, &h.bytes));
            match h.rest {
                Some((path, from, end)) => link.start(self.index << 48 | h.id, &format!("{}{path}", self.prefix), from, end),
                // No wait for a first byte was seen of it.
                None => p.session.on_done(h.id, Ok(f64::NAN), now),
            }
        }
    }

    /// A display frame.
    fn frame<T: Transport>(&mut self, link: &mut T, now: f64, first: &mut First) {
        let Phase::Play(p) = &mut self.phase else { return };
        for e in std::mem::take(&mut self.queue) {
            if self.early.take(&e, now) {
                continue;
            }
            match e {
                FetchEvent::Data { id, bytes, .. } => {
                    arrived(&mut self.logs, &mut self.first_chunks, now, p.session.on_data(id & LOCAL_ID, &bytes));
                }
                FetchEvent::Done { id, first_byte_s, .. } => p.session.on_done(id & LOCAL_ID, Ok(first_byte_s), now),
                FetchEvent::Failed { id, .. } => p.session.on_done(id & LOCAL_ID, Err(()), now),
            }
        }
        if let Some(f0) = p.first_frame_no {
            let elapsed = (p.frame_no - f0) as f64 / p.fps;
            while p.next_action < p.actions.len() && p.actions[p.next_action].0 <= elapsed {
                match &p.actions[p.next_action].1 {
                    Resolved::Request(m) => p.session.request(*m, now),
                    Resolved::Parameter(node, v) => p.session.set_parameter(*node, *v),
                    Resolved::Sequence(list) => p.session.sequence(list, now),
                }
                p.next_action += 1;
            }
        }
        if let Some((_, _, t0)) = *first {
            while let Some(&(at, w)) = self.member.weight_at.get(p.next_weight).filter(|(at, _)| *at <= now - t0) {
                if p.session.hidden() && w > 0.0 {
                    self.shown.push((now, Shown { t: at, weight: w, first_frame_after_s: None, top_level_after_s: None }));
                }
                p.session.set_weight(w, now);
                p.next_weight += 1;
            }
        }
        self.hand_over_early(link, now);
        let Phase::Play(p) = &mut self.phase else { return };
        let plan = p.session.plan(now);
        for id in plan.cancel {
            link.cancel(self.index << 48 | id);
        }
        for req in plan.start {
            if let Some((key, _, _)) = req.chunks.iter().find(|(k, _, _)| k.motion != SHARED) {
                self.logs.motion_fetches.push((now, p.graph.motions[usize::from(key.motion)].name.clone()));
            }
            if self.first_chunks == (true, true) {
                self.fetches_after_first_chunk += 1;
            }
            if self.early.claim(req.id, p.session.pack_path(req.pack), req.start, req.end) {
                continue;
            }
            let path = format!("{}{}", self.prefix, p.session.pack_path(req.pack));
            link.start(self.index << 48 | req.id, &path, req.start, req.end);
        }
        self.early_dropped += self.early.settle(link, self.index);
        self.hand_over_early(link, now);
        let Phase::Play(p) = &mut self.phase else { return };
        let events_before = p.session.events().len();
        if let Step::Drew(_) = p.session.step(now) {
            if p.first_frame_no.is_none() {
                p.first_frame_no = Some(p.frame_no);
            }
            if first.is_none() {
                *first = Some((self.index, p.frame_no, now));
            }
            if let Some(f) = p.session.current() {
                let samples: Vec<(u16, u32, f32, u8)> =
                    f.tick.samples.iter().zip(&f.levels).map(|(s, &l)| (s.motion, s.frame, s.weight, l)).collect();
                let top = f.levels.iter().all(|&l| l == 0);
                if let Some((at, s)) = self.shown.last_mut() {
                    s.first_frame_after_s.get_or_insert(now - *at);
                    if top {
                        s.top_level_after_s.get_or_insert(now - *at);
                    }
                }
                self.logs.frames.push(PlayedFrame { t: now, tick: f.tick.tick, samples });
            }
        }
        if let Some(f0) = p.first_frame_no
            && (p.frame_no - f0).is_multiple_of((p.fps.round() as u64).max(1))
        {
            self.logs.buffered.push((now, p.session.buffered_s()));
        }
        self.logs.events.extend(p.session.events()[events_before..].iter().map(|(t, _, e)| (*t, e.clone())));
        p.frame_no += 1;
        self.wake = p.boot_end + p.frame_no as f64 * (1.0 / p.fps);
    }
}

/// Chunks handed to the session at `now`: logged, and whether a first geometry and texture
/// chunk are in (`first_chunks`).
fn arrived(logs: &mut Logs, first_chunks: &mut (bool, bool), now: f64, chunks: Vec<(ChunkKey, u8)>) {
    for (key, level) in chunks {
        logs.chunks.push((now, key, level));
        match key.part {
            Part::Geometry => first_chunks.0 = true,
            Part::Texture => first_chunks.1 = true,
        }
    }
}

/// The loop: at each moment one of the seats is due, the seats whose time is up end, the links
/// are polled, and the seats due act. Returns each seat's report and logs (which give the link
/// `each` a seat played on).
fn play_seats<T: Transport>(
    links: &mut [T],
    each: LinkConfig,
    seats: &mut [Seat],
    config: &CastConfig,
    shared: Option<&SharedLink>,
) -> Result<Vec<(Report, Logs)>, PlayError> {
    let mut first: First = None;
    loop {
        for s in seats.iter_mut() {
            if s.over(first, config) {
                s.finish(each);
            }
        }
        let Some(now) = seats.iter().filter(|s| s.playing()).map(|s| s.wake).min_by(f64::total_cmp) else { break };
        for (i, link) in links.iter_mut().enumerate() {
            if !seats.iter().any(|s| s.link == i && s.playing()) {
                continue;
            }
            link.wait_until(now);
            for e in link.poll(now) {
                let id = match &e {
                    FetchEvent::Data { id, .. } | FetchEvent::Done { id, .. } | FetchEvent::Failed { id, .. } => *id,
                };
                if let Some(s) = seats.iter_mut().find(|s| s.index == id >> 48 && s.link == i) {
                    s.queue.push(e);
                }
            }
        }
        for s in seats.iter_mut() {
            if s.wake == now && s.playing() {
                s.act(&mut links[s.link], now, config, shared, &mut first)?;
            }
        }
    }
    let mut fetches: Vec<Vec<FetchLogEntry>> = vec![Vec::new(); seats.len()];
    for link in links.iter_mut() {
        for mut e in link.take_log() {
            let seat = (e.id >> 48) as usize;
            e.id &= LOCAL_ID;
            if let Some(f) = fetches.get_mut(seat) {
                f.push(e);
            }
        }
    }
    seats
        .iter_mut()
        .zip(fetches)
        .map(|(s, f)| {
            let mut logs = std::mem::take(&mut s.logs);
            logs.fetches = f;
            let report = s.report.take().ok_or_else(|| PlayError::Load(format!("{}: the session never started", s.member.name)))?;
            Ok((report, logs))
        })
        .collect()
}

/// One session over `link` (the modelled link, or the real network on real time).
pub(crate) fn run_one<T: Transport>(link: T, member: Member, config: &CastConfig) -> Result<(Report, Logs), PlayError> {
    let mut seats = [Seat::new(member, 0, 0, String::new())];
    let mut links = [link];
    let mut out = play_seats(&mut links, config.link, &mut seats, config, None)?;
    Ok(out.remove(0))
}
