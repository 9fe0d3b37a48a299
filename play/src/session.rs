//! One headless session: boot (manifest, topology), then a display frame every 1/fps seconds of
//! virtual time: hand fetched chunks to the stream, apply due input, let the scheduler start
//! and cancel fetches, and draw the engine's next frame if everything it needs is in (a stall
//! otherwise).

use serde::Serialize;
use surfcast_client::engine::{Event, MotionGraph};
use surfcast_client::stream::StreamConfig;
use thiserror::Error;

use crate::cast::{CastConfig, Member, Sharing};
use crate::link::{FetchLogEntry, Link, LinkConfig, Source, Transport};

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
    Random {
        seed: u64,
    },
}

#[derive(Debug, Clone)]
pub struct SessionConfig {
    pub link: LinkConfig,
    pub input: Input,
    pub duration_s: f64,
    pub stream: StreamConfig,
}

/// `surfcast play`'s report: the session's figures (the same struct as the web player's
/// `stats()`) and the modelled link's settings.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Report {
    #[serde(flatten)]
    pub session: surfcast_client::session::Report,
    pub bandwidth_bytes_per_s: f64,
    pub rtt_ms: f64,
}

impl std::ops::Deref for Report {
    type Target = surfcast_client::session::Report;
    fn deref(&self) -> &Self::Target {
        &self.session
    }
}

impl Report {
    /// The report as `surfcast play` prints it without `--json`.
    pub fn summary(&self) -> String {
        let mb = |b: u64| b as f64 / 1e6;
        let over = if self.bandwidth_bytes_per_s > 0.0 {
            format!("over {:.1} Mbit/s, {:.0} ms round trip", self.bandwidth_bytes_per_s * 8.0 / 1e6, self.rtt_ms)
        } else {
            "over the real network".to_owned()
        };
        let mut out = format!("{} ({}) {over}, {:.0} s of play:\n", self.character, self.policy, self.duration_s);
        match self.ttff_ms {
            Some(t) => out += &format!("  first frame after {t:.0} ms\n"),
            None => out += "  no frame could be drawn\n",
        }
        out += &format!("  {} frames played, {} stalls ({:.0} ms)\n", self.frames_played, self.stalls, self.stall_ms);
        out += &format!(
            "  {:.2} MB fetched in {} requests (geometry {:.2} MB, textures {:.2} MB); cache peak {:.1} MB\n",
            mb(self.bytes.total),
            self.requests,
            mb(self.bytes.geometry),
            mb(self.bytes.texture),
            mb(self.peak_cache_bytes)
        );
        let l = &self.transition_latency_ms;
        out += &format!(
            "  transition latency: mean {:.0} ms, p95 {:.0} ms, max {:.0} ms over {} requests (ideal mean {:.0} ms)\n",
            l.mean, l.p95, l.max, l.count, self.ideal_transition_latency_ms.mean
        );
        out += &format!(
            "  texture levels drawn (best first): {:?}; refetched {} bad chunks, {} failed fetches\n",
            self.texture_level_histogram, self.refetches, self.failures
        );
        out
    }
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
    /// (time, motion) of every fetch started for a motion's chunks (the shared ones aside).
    pub motion_fetches: Vec<(f64, String)>,
}

impl Logs {
    /// The motions in the order their first chunk was asked for.
    pub fn motion_order(&self) -> Vec<&str> {
        let mut seen = Vec::new();
        for (_, m) in &self.motion_fetches {
            if !seen.contains(&m.as_str()) {
                seen.push(m.as_str());
            }
        }
        seen
    }

    /// The logs as JSON lines (`surfcast play --log`): `{"log": "fetch" | "engine" | "frame" |
    /// "buffered", "t": seconds, ...}`.
    pub fn to_json_lines(&self) -> String {
        let mut out = String::new();
        let mut line = |v: serde_json::Value| {
            out.push_str(&v.to_string());
            out.push('\n');
        };
        for f in &self.fetches {
            line(
                serde_json::json!({ "log": "fetch", "t": f.t, "id": f.id, "event": f.event, "path": f.path, "start": f.start, "end": f.end, "detail": f.detail }),
            );
        }
        for (t, e) in &self.events {
            line(serde_json::json!({ "log": "engine", "t": t, "event": format!("{e:?}") }));
        }
        for f in &self.frames {
            line(serde_json::json!({ "log": "frame", "t": f.t, "tick": f.tick, "samples": f.samples }));
        }
        for (t, s) in &self.buffered {
            line(serde_json::json!({ "log": "buffered", "t": t, "seconds": s }));
        }
        out
    }
}

/// The random session's actions: a request every 2-5 s for a motion other than the last one
/// asked for; one time in four a parameter change instead, where the character has parametric
/// nodes.
pub fn random_actions(graph: &MotionGraph, seed: u64, duration_s: f64) -> Vec<(f64, Action)> {
    // The random session's only source of randomness.
    let mut rng = surfcast_rng::Rng::new(seed);
    let mut t = 0.0;
    let mut out = Vec::new();
    let mut last = usize::from(graph.default_motion);
    loop {
        t += 2.0 + 3.0 * rng.unit();
        if t >= duration_s {
            return out;
        }
        if !graph.parametric.is_empty() && rng.below(4) == 0 {
            let p = &graph.parametric[rng.below(graph.parametric.len() as u64) as usize];
            let (lo, hi) = (p.values[0], p.values[p.values.len() - 1]);
            out.push((t, Action::Parameter(p.name.clone(), lo + (hi - lo) * rng.unit() as f32)));
            continue;
        }
        let n = graph.motions.len();
        let mut m = rng.below(n as u64) as usize;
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
        let t: f64 = parts
            .first()
            .and_then(|t| t.trim_end_matches('s').parse().ok())
            .filter(|t: &f64| t.is_finite() && *t >= 0.0)
            .ok_or_else(|| err("expected a time in seconds first"))?;
        let action = match parts.get(1..) {
            Some(["request", m]) => Action::Request((*m).to_string()),
            Some(["parameter", node, v]) => {
                Action::Parameter((*node).to_string(), v.parse().map_err(|_| err("the value is not a number"))?)
            }
            Some(["sequence", list]) => Action::Sequence(list.split(',').map(str::to_string).collect()),
            _ => return Err(err("expected `request MOTION`, `parameter NODE VALUE` or `sequence A,B,C`")),
        };
        out.push((t, action));
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(out)
}

/// The motion, node or motions an action names, checked against the graph.
pub(crate) fn resolve(graph: &MotionGraph, action: &Action) -> Result<Resolved, PlayError> {
    let motion = |name: &str| graph.motion(name).ok_or_else(|| PlayError::Motion(name.into()));
    Ok(match action {
        Action::Request(m) => Resolved::Request(motion(m)?),
        Action::Parameter(node, v) => Resolved::Parameter(
            graph.parametric.iter().position(|p| &p.name == node || &p.parameter == node).ok_or_else(|| PlayError::Motion(node.clone()))?,
            *v,
        ),
        Action::Sequence(list) => Resolved::Sequence(list.iter().map(|m| motion(m)).collect::<Result<Vec<u16>, _>>()?),
    })
}

pub(crate) enum Resolved {
    Request(u16),
    Parameter(usize, f32),
    Sequence(Vec<u16>),
}

/// Runs a session against `source` over the modelled link of `config`, on the virtual clock.
pub fn run<S: Source>(source: S, config: &SessionConfig) -> Result<(Report, Logs), PlayError> {
    run_over(Link::new(source, config.link), config)
}

/// Runs a session over `link` (the modelled link, or the real network on real time): a cast of
/// one ([`crate::cast`]).
pub fn run_over<T: Transport>(link: T, config: &SessionConfig) -> Result<(Report, Logs), PlayError> {
    let cast =
        CastConfig { link: config.link, duration_s: config.duration_s, stream: config.stream.clone(), sharing: Sharing::Independent };
    crate::cast::run_one(link, Member::new("", config.input.clone()), &cast)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scripts_parse_in_time_order_and_errors_name_the_line() {
        let s = parse_script("# a dance\n2.5 request walk\n1 parameter speed 2.2\n\n3s sequence a,b,c # then\n").expect("valid");
        assert_eq!(
            s,
            vec![
                (1.0, Action::Parameter("speed".into(), 2.2)),
                (2.5, Action::Request("walk".into())),
                (3.0, Action::Sequence(vec!["a".into(), "b".into(), "c".into()]))
            ]
        );
        let e = parse_script("1 request walk\nsoon request run\n").expect_err("bad time").to_string();
        assert!(e.contains("line 2"), "{e}");
        assert!(parse_script("1 jump\n").is_err());
        assert!(parse_script("1 parameter speed fast\n").is_err());
    }

    #[test]
    fn random_sessions_are_seeded_and_paced_2_to_5_seconds() {
        let graph = MotionGraph {
            motions: vec![
                surfcast_client::engine::MotionNode { name: "idle".into(), frames: 10, fps: 25.0, looping: true },
                surfcast_client::engine::MotionNode { name: "walk".into(), frames: 10, fps: 25.0, looping: true },
            ],
            out: vec![Vec::new(), Vec::new()],
            default_motion: 0,
            parametric: Vec::new(),
            member_of: vec![None, None],
        };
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
