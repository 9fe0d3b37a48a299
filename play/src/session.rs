//! One headless session: boot (manifest, topology), then a display frame every 1/fps seconds of
//! virtual time: hand fetched chunks to the stream, apply due input, let the scheduler start
//! and cancel fetches, and draw the engine's next frame if everything it needs is in (a stall
//! otherwise).

use std::sync::Arc;

use serde::Serialize;
use surfcast_client::engine::{Engine, Event, MotionGraph, latency};
use surfcast_client::stream::{Character, Fetch, FetchEvent, Policy, Stream, StreamConfig};
use surfcast_protocol::{Limits, Manifest};
use thiserror::Error;

use crate::link::{FetchLogEntry, Link, LinkConfig, Source};

#[derive(Debug, Error)]
pub enum PlayError {
    #[error("fetching {what}: {reason}")]
    Boot { what: String, reason: String },
    #[error("{0}")]
    Load(String),
    #[error("script line {line}: {reason}")]
    Script { line: usize, reason: String },
    #[error("{0}: no such motion in this character")]
    Motion(String),
}

/// A user action at a time (seconds from the session's start).
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    Request(String),
    /// Parametric node (by name) and value.
    Parameter(String, f32),
    Sequence(Vec<String>),
}

#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    Script(Vec<(f64, Action)>),
    /// A request every 2-5 s (and now and then a parameter change), from a seed.
    Random { seed: u64 },
}

#[derive(Debug, Clone)]
pub struct SessionConfig {
    pub link: LinkConfig,
    pub input: Input,
    pub duration_s: f64,
    pub stream: StreamConfig,
}

#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Bytes {
    pub manifest: u64,
    pub topology: u64,
    pub geometry: u64,
    pub texture: u64,
    pub total: u64,
}

#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Latency {
    pub count: usize,
    pub mean: f64,
    pub p95: f64,
    pub max: f64,
}

impl From<latency::Latency> for Latency {
    fn from(l: latency::Latency) -> Self {
        Self { count: l.count, mean: l.mean, p95: l.p95, max: l.max }
    }
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Report {
    pub character: String,
    pub policy: &'static str,
    pub duration_s: f64,
    pub bandwidth_bytes_per_s: f64,
    pub rtt_ms: f64,
    /// First request to the first frame ready to draw.
    pub ttff_ms: Option<f64>,
    pub stalls: u64,
    pub stall_ms: f64,
    pub bytes: Bytes,
    pub requests: u64,
    pub peak_cache_bytes: u64,
    pub frames_played: u64,
    /// Request to the start of the transition that answers it.
    pub transition_latency_ms: Latency,
    /// The same input with every chunk in place (infinite bandwidth).
    pub ideal_transition_latency_ms: Latency,
    pub refetches: u64,
    pub failures: u64,
    pub evicted: u64,
    /// The player's own estimate of the link's throughput at the end.
    pub estimated_bytes_per_s: f64,
    /// Frames drawn, by the texture level they were drawn with (0 = the best).
    pub texture_level_histogram: Vec<u64>,
}

/// One drawn frame, for the playback log.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PlayedFrame {
    pub t: f64,
    pub tick: u64,
    /// (motion, frame, weight, texture level)
    pub samples: Vec<(u16, u32, f32, u8)>,
}

#[derive(Debug, Default)]
pub struct Logs {
    pub fetches: Vec<FetchLogEntry>,
    pub frames: Vec<PlayedFrame>,
    /// The engine's events with the virtual time of the frame they happened at.
    pub events: Vec<(f64, Event)>,
    /// (time, chunk, texture level) of every chunk handed to the stream.
    pub chunks: Vec<(f64, surfcast_client::stream::ChunkKey, u8)>,
    /// (time, seconds of playback in hand), once a second from the first frame.
    pub buffered: Vec<(f64, f64)>,
}

const MANIFEST_ID: u64 = u64::MAX - 1;
const TOPOLOGY_ID: u64 = u64::MAX - 2;

/// Fetches one whole file over the link at time `t`, returning it and the time it is in.
fn fetch_whole<S: Source>(link: &mut Link<S>, id: u64, path: &str, mut t: f64, step: f64, what: &str) -> Result<(Vec<u8>, f64), PlayError> {
    link.start(id, path, 0, u64::MAX);
    let mut bytes = Vec::new();
    for _ in 0..1_000_000 {
        t += step;
        for e in link.poll(t) {
            match e {
                FetchEvent::Data { bytes: b, .. } => bytes.extend(b),
                FetchEvent::Done { .. } => return Ok((bytes, t)),
                FetchEvent::Failed { reason, .. } => return Err(PlayError::Boot { what: what.into(), reason }),
            }
        }
    }
    Err(PlayError::Boot { what: what.into(), reason: "never finished".into() })
}

/// xorshift64*: the random session's only source of randomness.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The random session's actions: a request every 2-5 s for a motion other than the last one
/// asked for; one time in four a parameter change instead, where the character has parametric
/// nodes.
pub fn random_actions(graph: &MotionGraph, seed: u64, duration_s: f64) -> Vec<(f64, Action)> {
    let mut rng = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let mut t = 0.0;
    let mut out = Vec::new();
    let mut last = usize::from(graph.default_motion);
    loop {
        t += 2.0 + 3.0 * rng.unit();
        if t >= duration_s {
            return out;
        }
        if !graph.parametric.is_empty() && rng.next() % 4 == 0 {
            let p = &graph.parametric[(rng.next() % graph.parametric.len() as u64) as usize];
            let (lo, hi) = (p.values[0], p.values[p.values.len() - 1]);
            out.push((t, Action::Parameter(p.name.clone(), lo + (hi - lo) * rng.unit() as f32)));
            continue;
        }
        let n = graph.motions.len();
        let mut m = (rng.next() % n as u64) as usize;
        if m == last && n > 1 {
            m = (m + 1) % n;
        }
        last = m;
        out.push((t, Action::Request(graph.motions[m].name.clone())));
    }
}

/// Reads a script: one action a line, `TIME request MOTION`, `TIME parameter NODE VALUE` or
/// `TIME sequence A,B,C`; times in seconds; `#` starts a comment.
pub fn parse_script(text: &str) -> Result<Vec<(f64, Action)>, PlayError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let err = |reason: &str| PlayError::Script { line: i + 1, reason: reason.into() };
        let parts: Vec<&str> = line.split_whitespace().collect();
        let t: f64 = parts.first().and_then(|t| t.trim_end_matches('s').parse().ok()).filter(|t: &f64| t.is_finite() && *t >= 0.0).ok_or_else(|| err("expected a time in seconds first"))?;
        let action = match parts.get(1..) {
            Some(["request", m]) => Action::Request((*m).to_string()),
            Some(["parameter", node, v]) => Action::Parameter((*node).to_string(), v.parse().map_err(|_| err("the value is not a number"))?),
            Some(["sequence", list]) => Action::Sequence(list.split(',').map(str::to_string).collect()),
            _ => return Err(err("expected `request MOTION`, `parameter NODE VALUE` or `sequence A,B,C`")),
        };
        out.push((t, action));
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(out)
}

fn apply(engine: &mut Engine, graph: &MotionGraph, action: &Action) -> Result<(), PlayError> {
    let motion = |name: &str| graph.motion(name).ok_or_else(|| PlayError::Motion(name.into()));
    match action {
        Action::Request(m) => engine.request(motion(m)?),
        Action::Parameter(node, v) => {
            let i = graph.parametric.iter().position(|p| &p.name == node || &p.parameter == node).ok_or_else(|| PlayError::Motion(node.clone()))?;
            engine.set_parameter(i, *v);
        }
        Action::Sequence(list) => {
            let ids = list.iter().map(|m| motion(m)).collect::<Result<Vec<u16>, _>>()?;
            engine.sequence(&ids);
        }
    }
    Ok(())
}

/// The ideal: the same input with every frame available, one tick every 1/fps.
fn ideal(graph: &Arc<MotionGraph>, actions: &[(f64, Action)], duration_s: f64, fps: f64) -> Result<Latency, PlayError> {
    let mut e = Engine::new(graph.clone(), None);
    let mut next = 0;
    let mut requests = Vec::new();
    let ticks = (duration_s * fps) as u64;
    let mut seen = 0;
    let mut events = Vec::new();
    for k in 0..ticks {
        let now = k as f64 / fps;
        while next < actions.len() && actions[next].0 <= now {
            if matches!(actions[next].1, Action::Request(_)) {
                requests.push((now, e.tick()));
            }
            apply(&mut e, graph, &actions[next].1)?;
            next += 1;
        }
        e.step();
        for l in &e.log()[seen..] {
            events.push((now, l.tick, l.event.clone()));
        }
        seen = e.log().len();
    }
    Ok(latency::Latency::of(latency::latencies(&events, &requests)).into())
}

/// Runs a session against `source`.
pub fn run<S: Source>(source: S, config: &SessionConfig) -> Result<(Report, Logs), PlayError> {
    let mut link = Link::new(source, config.link);
    let limits = Limits::default();
    let step = 0.005;
    let (manifest_bytes, t) = fetch_whole(&mut link, MANIFEST_ID, "manifest.bin", 0.0, step, "manifest.bin")?;
    let manifest = Manifest::decode(&manifest_bytes, &limits).map_err(|e| PlayError::Load(format!("manifest.bin: {e}")))?;
    let (topology_bytes, boot_end) = fetch_whole(&mut link, TOPOLOGY_ID, &manifest.topology.path, t, step, &manifest.topology.path)?;
    let character = Character::load(&manifest_bytes, &topology_bytes, limits).map_err(|e| PlayError::Load(e.to_string()))?;
    let graph = Arc::new(MotionGraph::from_manifest(&character.manifest));
    let fps = f64::from(character.manifest.motions.first().map_or(25.0, |m| m.fps)).max(1.0);
    let mut engine = Engine::new(graph.clone(), None);
    let mut stream = Stream::new(&character, config.stream.clone());
    let actions = match &config.input {
        Input::Script(a) => a.clone(),
        Input::Random { seed } => random_actions(&graph, *seed, config.duration_s),
    };
    // Names are checked before the session starts, not when first used.
    {
        let mut probe = Engine::new(graph.clone(), None);
        for (_, a) in &actions {
            apply(&mut probe, &graph, a)?;
        }
    }
    let packs: Vec<String> = character.manifest.packs.iter().map(|p| p.path.clone()).collect();
    let mut logs = Logs::default();
    let mut ttff = None;
    let (mut stalls, mut stall_ms, mut in_stall, mut frames_played) = (0u64, 0.0f64, false, 0u64);
    let mut level_hist = vec![0u64; character.manifest.textures.levels.len().max(1)];
    let mut next_action = 0;
    let mut requests: Vec<(f64, u64)> = Vec::new();
    let mut events: Vec<(f64, u64, Event)> = Vec::new();
    let mut seen = 0;
    let dt = 1.0 / fps;
    // The session runs `duration_s` from the first frame (input is timed from there too); a
    // character that never starts gives up after ten minutes of virtual time.
    // Time runs on a grid of display frames (integers, so that input lands on the same frame
    // as in the ideal run).
    let mut frame_no: u64 = 0;
    let mut first_frame_no: Option<u64> = None;
    let ticks_per_session = (config.duration_s * fps).round() as u64;
    loop {
        let now = boot_end + frame_no as f64 * dt;
        match first_frame_no {
            Some(f0) if frame_no >= f0 + ticks_per_session => break,
            None if frame_no as f64 * dt >= 600.0 => break,
            _ => {}
        }
        for e in link.poll(now) {
            match e {
                FetchEvent::Data { id, bytes, .. } => {
                    for (key, level) in stream.on_data(&character, id, &bytes, &engine) {
                        logs.chunks.push((now, key, level));
                    }
                }
                FetchEvent::Done { id, first_byte_s, .. } => stream.on_done(id, Ok(first_byte_s), now),
                FetchEvent::Failed { id, .. } => stream.on_done(id, Err(()), now),
            }
        }
        if let Some(f0) = first_frame_no {
            let elapsed = (frame_no - f0) as f64 / fps;
            while next_action < actions.len() && actions[next_action].0 <= elapsed {
                if matches!(actions[next_action].1, Action::Request(_)) {
                    requests.push((now, engine.tick()));
                }
                apply(&mut engine, &graph, &actions[next_action].1)?;
                next_action += 1;
            }
        }
        let plan = stream.plan(&character, &engine, now);
        for id in plan.cancel {
            link.cancel(id);
        }
        for req in plan.start {
            let path = packs.get(usize::from(req.pack)).cloned().unwrap_or_default();
            link.start(req.id, &path, req.start, req.end);
        }
        let tick = engine.peek();
        let ready = match config.stream.policy {
            Policy::DownloadAll if ttff.is_none() => stream.complete(&character),
            _ => tick.samples.iter().all(|s| stream.ready(&character, s.motion, s.frame)),
        };
        if ready {
            if ttff.is_none() {
                ttff = Some(now * 1000.0);
                first_frame_no = Some(frame_no);
            }
            let tick = engine.step();
            let samples: Vec<(u16, u32, f32, u8)> = tick.samples.iter().map(|s| (s.motion, s.frame, s.weight, stream.texture_level(&character, s.motion, s.frame).unwrap_or(0))).collect();
            let best = samples.iter().max_by(|a, b| a.2.total_cmp(&b.2)).map_or(0, |s| usize::from(s.3));
            if let Some(h) = level_hist.get_mut(best) {
                *h += 1;
            }
            logs.frames.push(PlayedFrame { t: now, tick: tick.tick, samples });
            frames_played += 1;
            in_stall = false;
        } else if ttff.is_some() {
            if !in_stall {
                stalls += 1;
                in_stall = true;
            }
            stall_ms += dt * 1000.0;
        }
        if let Some(f0) = first_frame_no {
            if (frame_no - f0) % (fps.round() as u64).max(1) == 0 {
                logs.buffered.push((now, stream.buffered_s(&character, &engine)));
            }
        }
        for l in &engine.log()[seen..] {
            events.push((now, l.tick, l.event.clone()));
            logs.events.push((now, l.event.clone()));
        }
        seen = engine.log().len();
        frame_no += 1;
    }
    let latency = latency::Latency::of(latency::latencies(&events, &requests)).into();
    let ideal = ideal(&graph, &actions, config.duration_s, fps)?;
    logs.fetches = std::mem::take(&mut link.log);
    let st = &stream.stats;
    let bytes = Bytes { manifest: manifest_bytes.len() as u64, topology: topology_bytes.len() as u64, geometry: st.geometry_bytes, texture: st.texture_bytes, total: manifest_bytes.len() as u64 + topology_bytes.len() as u64 + st.geometry_bytes + st.texture_bytes };
    let report = Report {
        character: character.manifest.name.clone(),
        policy: match config.stream.policy {
            Policy::Stream => "stream",
            Policy::DownloadAll => "download-all",
        },
        duration_s: config.duration_s,
        bandwidth_bytes_per_s: config.link.bytes_per_s,
        rtt_ms: config.link.rtt_s * 1000.0,
        ttff_ms: ttff,
        stalls,
        stall_ms,
        bytes,
        requests: st.requests + 2,
        peak_cache_bytes: st.peak_cache_bytes,
        frames_played,
        transition_latency_ms: latency,
        ideal_transition_latency_ms: ideal,
        refetches: st.refetches,
        failures: st.failures,
        evicted: st.evicted,
        estimated_bytes_per_s: stream.estimate.bytes_per_s,
        texture_level_histogram: level_hist,
    };
    Ok((report, logs))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scripts_parse_in_time_order_and_errors_name_the_line() {
        let s = parse_script("# a dance\n2.5 request walk\n1 parameter speed 2.2\n\n3s sequence a,b,c # then\n").expect("valid");
        assert_eq!(s, vec![(1.0, Action::Parameter("speed".into(), 2.2)), (2.5, Action::Request("walk".into())), (3.0, Action::Sequence(vec!["a".into(), "b".into(), "c".into()]))]);
        let e = parse_script("1 request walk\nsoon request run\n").expect_err("bad time").to_string();
        assert!(e.contains("line 2"), "{e}");
        assert!(parse_script("1 jump\n").is_err());
        assert!(parse_script("1 parameter speed fast\n").is_err());
    }

    #[test]
    fn random_sessions_are_seeded_and_paced_2_to_5_seconds() {
        let graph = MotionGraph { motions: vec![surfcast_client::engine::MotionNode { name: "idle".into(), frames: 10, fps: 25.0, looping: true }, surfcast_client::engine::MotionNode { name: "walk".into(), frames: 10, fps: 25.0, looping: true }], out: vec![Vec::new(), Vec::new()], default_motion: 0, parametric: Vec::new(), member_of: vec![None, None] };
        let a = random_actions(&graph, 7, 120.0);
        assert_eq!(a, random_actions(&graph, 7, 120.0));
        assert_ne!(a, random_actions(&graph, 8, 120.0));
        assert!(a.len() >= 120 / 5 - 1 && a.len() <= 120 / 2);
        let mut last = 0.0;
        for (t, _) in &a {
            assert!(t - last >= 2.0 && t - last <= 5.0, "{t} after {last}");
            last = *t;
        }
    }
}
