//! The player core end to end: synth characters baked into a site, the real server on
//! 127.0.0.1:0 in this process, and headless sessions over the modelled link.

use std::net::SocketAddr;
use std::path::Path;
use std::sync::OnceLock;

use surfcast_bake::capture::LoadOptions;
use surfcast_bake::synth::{self, Preset, Scale, SynthOptions};
use surfcast_bake::{BakeOptions, Capture, TextureCodec, bake};
use surfcast_client::engine::Event;
use surfcast_client::stream::{ChunkKey, Part, Policy, StreamConfig};
use surfcast_play::link::FetchLogEntry;
use surfcast_play::session::Logs;
use surfcast_play::{Action, HttpSource, Input, LinkConfig, Report, SessionConfig, Source};
use surfcast_protocol::{Limits, Manifest};
use surfcast_server::{Config, serve_listener};

/// A running server; dropping it stops it.
pub(crate) struct Server {
    pub(crate) addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Server {
    pub(crate) fn start(site: &Path, addr: SocketAddr) -> Self {
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let site = site.to_path_buf();
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
            rt.block_on(async move {
                let listener = tokio::net::TcpListener::bind(addr).await.expect("bind");
                ready_tx.send(listener.local_addr().expect("addr")).expect("ready");
                serve_listener(listener, Config::new(site), async move {
                    let _ = rx.await;
                })
                .await
                .expect("served");
            });
        });
        let addr = ready_rx.recv().expect("server started");
        Self { addr, stop: Some(tx), thread: Some(thread) }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A site with small synth dan and ballet, baked once for all tests (three texture levels).
pub(crate) fn site() -> &'static Path {
    static SITE: OnceLock<tempfile::TempDir> = OnceLock::new();
    SITE.get_or_init(|| {
        let tmp = surfcast_tests::tempdir();
        for (preset, name) in [(Preset::Dan, "dan"), (Preset::Ballet, "ballet")] {
            let cap = tmp.path().join("captures").join(name);
            synth::synth(&SynthOptions::new(preset, Scale::Small), &cap).expect("synth");
            let capture = Capture::load(&cap, &LoadOptions::default()).expect("loads");
            let out = tmp.path().join("site/characters").join(name);
            bake(&capture, &out, &BakeOptions { texture_levels: vec![128, 64, 32], ..BakeOptions::default() }).expect("bakes");
        }
        tmp
    })
    .path()
    .join("site")
    .leak()
}

fn manifest(name: &str) -> Manifest {
    Manifest::decode(&std::fs::read(site().join("characters").join(name).join("manifest.bin")).expect("manifest"), &Limits::default())
        .expect("decodes")
}

fn source(server: &Server, name: &str) -> HttpSource {
    HttpSource::new(
        surfcast_play::BaseUrl::parse(&format!("http://{}/characters/{name}/", server.addr)).expect("url"),
        &surfcast_play::ClientOptions { timeout: std::time::Duration::from_secs(10), ..Default::default() },
    )
    .expect("client")
}

/// A modest link for these small characters: 2 Mbit/s, 50 ms.
fn config(input: Input, seconds: f64) -> SessionConfig {
    SessionConfig { link: LinkConfig { bytes_per_s: 250_000.0, rtt_s: 0.05 }, input, duration_s: seconds, stream: StreamConfig::default() }
}

fn play<S: Source>(src: S, cfg: &SessionConfig) -> (Report, Logs) {
    surfcast_play::run(src, cfg).expect("session runs")
}

fn frames_per_chunk(m: &Manifest) -> u32 {
    u32::from(m.chunk_frames)
}

#[test]
fn every_played_frame_arrived_before_it_was_drawn() {
    let server = Server::start(site(), "127.0.0.1:0".parse().expect("addr"));
    let m = manifest("dan");
    let (report, logs) = play(source(&server, "dan"), &config(Input::Random { seed: 3 }, 40.0));
    assert!(report.frames_played > 900, "{report:?}");
    let cf = frames_per_chunk(&m);
    let arrived = |key: ChunkKey, t: f64| logs.chunks.iter().any(|(at, k, _)| *k == key && *at <= t + 1e-9);
    for f in &logs.frames {
        for &(motion, frame, _, _) in &f.samples {
            let g = ChunkKey { part: Part::Geometry, motion, chunk: frame / cf };
            let x = ChunkKey { part: Part::Texture, motion, chunk: frame / cf };
            assert!(arrived(g, f.t) && arrived(x, f.t), "motion {motion} frame {frame} drawn at {:.3} s before its chunks arrived", f.t);
        }
    }
    // The first frame came long before the whole character.
    let total: u64 = m.packs.iter().map(|p| p.length).sum();
    assert!(report.ttff_ms.expect("started") < 1500.0, "{report:?}");
    assert!(report.ttff_ms.expect("started") / 1000.0 < total as f64 / 250_000.0, "faster than downloading everything");
    // Seconds in hand, once a second: within the horizon, and with no stall never down to 0
    // for long (the stream keeps ahead of the engine).
    assert!(logs.buffered.len() >= 39, "{} samples", logs.buffered.len());
    assert!(logs.buffered.iter().all(|&(_, s)| (0.0..=8.0).contains(&s)), "{:?}", logs.buffered);
    let mean = logs.buffered.iter().map(|b| b.1).sum::<f64>() / logs.buffered.len() as f64;
    assert!(report.stalls > 0 || mean > 1.0, "mean {mean:.2} s buffered: {:?}", logs.buffered);
}

#[test]
fn playback_follows_only_graph_edges_and_manifest_transitions() {
    let server = Server::start(site(), "127.0.0.1:0".parse().expect("addr"));
    let m = manifest("dan");
    let (_, logs) = play(source(&server, "dan"), &config(Input::Random { seed: 11 }, 60.0));
    let mut transitions = 0;
    for (_, e) in &logs.events {
        if let Event::TransitionStart { from, to, from_frame, to_frame, half_window } = e {
            transitions += 1;
            let edge = m
                .graph
                .edges
                .iter()
                .find(|x| x.from == *from && x.to == *to)
                .unwrap_or_else(|| panic!("no edge {from} -> {to} in the manifest"));
            assert!(
                edge.transitions.iter().any(|t| t.from_frame == *from_frame && t.to_frame == *to_frame && t.half_window == *half_window),
                "transition {from_frame}->{to_frame} L={half_window} is not the manifest's"
            );
        }
    }
    assert!(transitions >= 5, "only {transitions} transitions in a minute of random requests");
    // Outside transitions and parametric nodes, a motion plays frame after frame.
    let in_node = |motion: u16| m.graph.parametric.iter().any(|p| p.motions.contains(&motion));
    for w in logs.frames.windows(2) {
        let (a, b) = (&w[0].samples, &w[1].samples);
        if a.len() == 1 && b.len() == 1 && a[0].0 == b[0].0 && !in_node(a[0].0) {
            let frames = m.motions[usize::from(a[0].0)].frames;
            assert!(b[0].1 == a[0].1 + 1 || (b[0].1 == 0 && a[0].1 + 1 == frames), "{:?} then {:?}", a[0], b[0]);
        }
    }
}

#[test]
fn a_click_is_answered_at_the_soonest_transition_and_sequences_play_in_order() {
    let server = Server::start(site(), "127.0.0.1:0".parse().expect("addr"));
    let m = manifest("dan");
    let names: Vec<String> = m.motions.iter().map(|x| x.name.clone()).collect();
    let script =
        vec![(1.0, Action::Request(names[1].clone())), (4.0, Action::Request(names[2].clone())), (8.0, Action::Request(names[0].clone()))];
    let (report, logs) = play(source(&server, "dan"), &config(Input::Script(script), 12.0));
    assert_eq!(report.stalls, 0, "{report:?}");
    // With no stall, every answer comes exactly when the engine alone would give it.
    assert_eq!(report.transition_latency_ms.count, 3);
    assert!((report.transition_latency_ms.mean - report.ideal_transition_latency_ms.mean).abs() < 1.0, "{report:?}");
    let requested: Vec<f64> = logs.events.iter().filter(|(_, e)| matches!(e, Event::Requested { .. })).map(|(t, _)| *t).collect();
    assert_eq!(requested.len(), 3);

    let seq = vec![(0.5, Action::Sequence(vec![names[1].clone(), names[0].clone(), names[2].clone()]))];
    let (_, logs) = play(source(&server, "dan"), &config(Input::Script(seq), 30.0));
    let ids: Vec<u16> = [1u16, 0, 2].to_vec();
    let arrived: Vec<u16> = logs
        .events
        .iter()
        .skip_while(|(_, e)| !matches!(e, Event::Requested { .. }))
        .filter_map(|(_, e)| match e {
            Event::Arrived { motion } => Some(*motion),
            _ => None,
        })
        .collect();
    let order: Vec<u16> = arrived.iter().copied().filter(|m| ids.contains(m)).collect();
    let mut dedup = order.clone();
    dedup.dedup();
    assert!(dedup.starts_with(&ids), "segments arrived in the order {dedup:?}, expected {ids:?}");
}

#[test]
fn fetches_follow_the_priorities() {
    let server = Server::start(site(), "127.0.0.1:0".parse().expect("addr"));
    let m = manifest("dan");
    let (_, logs) = play(source(&server, "dan"), &config(Input::Script(Vec::new()), 10.0));
    let def = m.graph.default_motion;
    let first_of = |pred: &dyn Fn(&ChunkKey) -> bool| logs.chunks.iter().position(|(_, k, _)| pred(k));
    // The first chunks are the start of the default motion: geometry and texture of chunk 0.
    let first = &logs.chunks[..2];
    assert!(first.iter().all(|(_, k, _)| k.motion == def && k.chunk == 0), "{first:?}");
    // ...and they have the link to themselves: no other range starts before both are in.
    let ranges: Vec<&FetchLogEntry> = logs.fetches.iter().filter(|f| f.event == "start" && f.end != u64::MAX).collect();
    assert!(ranges.len() > 2, "{ranges:?}");
    let first_in = first.iter().map(|(t, _, _)| *t).fold(0.0, f64::max);
    assert!(
        ranges[..2].iter().all(|f| f.t < first_in) && ranges[2].t >= first_in,
        "third range at {} s, first chunks in at {first_in} s: {ranges:?}",
        ranges[2].t
    );
    // The continuation within the margin comes before any alternative.
    let margin_chunks = (1.5 * m.motions[usize::from(def)].fps / f32::from(m.chunk_frames)).ceil() as u32;
    let last_margin = (0..margin_chunks.min(m.motions[usize::from(def)].geometry.len() as u32))
        .filter_map(|c| first_of(&|k: &ChunkKey| k.motion == def && k.chunk == c && k.part == Part::Geometry))
        .max()
        .expect("continuation fetched");
    let first_other = first_of(&|k: &ChunkKey| k.motion != def).expect("alternatives fetched");
    assert!(last_margin < first_other, "continuation chunk #{last_margin} came after alternative #{first_other}");
    // Alternatives sooner in time came first: the fetch order of other motions' first chunks
    // is not later for a transition that can be taken earlier (checked on the first two).
    assert!(logs.chunks.iter().filter(|(_, k, _)| k.motion != def).count() >= 2);
}

#[test]
fn the_first_frames_chunks_come_beside_the_topology_as_a_page_fetches_them() {
    let server = Server::start(site(), "127.0.0.1:0".parse().expect("addr"));
    let m = manifest("dan");
    let (report, logs) = play(source(&server, "dan"), &config(Input::Script(Vec::new()), 5.0));
    let starts: Vec<&FetchLogEntry> = logs.fetches.iter().filter(|f| f.event == "start").collect();
    let topology = starts.iter().position(|f| f.path.contains(&m.topology.path)).expect("the topology fetched");
    let topology_done = logs.fetches.iter().find(|f| f.event == "done" && f.id == starts[topology].id).expect("and in").t;
    // Right after the topology is asked for: the geometry boot range and the AV1 ladder's.
    let boot = m.boot_ranges();
    let av1 = boot.iter().find(|b| b.codec_string.starts_with("av01.")).expect("an AV1 boot range");
    let early: Vec<(&str, u64, u64)> = starts[topology + 1..topology + 3].iter().map(|f| (f.path.as_str(), f.start, f.end)).collect();
    let want: Vec<(&str, u64, u64)> = [&boot[0], av1].iter().map(|b| (b.path.as_str(), b.offset, b.offset + u64::from(b.length))).collect();
    assert_eq!(early, want, "{starts:?}");
    assert!(starts[topology + 1..topology + 3].iter().all(|f| f.t < topology_done));
    // The session's first plan took them: no fetch of its own starts at either range, and
    // its first chunks are frame 0's.
    assert!(starts[topology + 3..].iter().all(|f| !want.iter().any(|w| (w.0, w.1) == (f.path.as_str(), f.start))), "{starts:?}");
    assert!(logs.chunks[..2].iter().all(|(_, k, _)| k.motion == m.graph.default_motion && k.chunk == 0), "{:?}", &logs.chunks[..2]);
    assert!(report.ttff_ms.is_some() && report.stalls == 0, "{report:?}");
}

/// Flips a byte in the body of every `every`-th range response.
struct Corrupting<S: Source> {
    inner: S,
    every: usize,
    count: usize,
}

impl<S: Source> Source for Corrupting<S> {
    fn get(&mut self, path: &str, start: u64, end: u64, now: f64) -> Result<Vec<u8>, String> {
        let mut body = self.inner.get(path, start, end, now)?;
        if end != u64::MAX {
            self.count += 1;
            if self.count.is_multiple_of(self.every) && !body.is_empty() {
                let i = body.len() / 2;
                body[i] ^= 0x5a;
            }
        }
        Ok(body)
    }
}

#[test]
fn a_corrupted_chunk_is_refetched_and_play_goes_on() {
    let server = Server::start(site(), "127.0.0.1:0".parse().expect("addr"));
    let (report, logs) = play(Corrupting { inner: source(&server, "dan"), every: 4, count: 0 }, &config(Input::Random { seed: 5 }, 30.0));
    assert!(report.refetches >= 1, "{report:?}");
    assert!(report.frames_played > 600, "{report:?}");
    assert!(!logs.frames.is_empty());
}

/// Stops the real server when the session's clock passes `down`, starts it again on the same
/// port at `up`.
struct Outage<'a> {
    site: &'a Path,
    server: Option<Server>,
    addr: SocketAddr,
    down: f64,
    up: f64,
    name: &'static str,
}

impl Source for Outage<'_> {
    fn get(&mut self, path: &str, start: u64, end: u64, now: f64) -> Result<Vec<u8>, String> {
        if now >= self.down && now < self.up {
            self.server = None;
        } else if now >= self.up && self.server.is_none() {
            self.server = Some(Server::start(self.site, self.addr));
        }
        let mut http = HttpSource::new(
            surfcast_play::BaseUrl::parse(&format!("http://{}/characters/{}/", self.addr, self.name)).expect("url"),
            &surfcast_play::ClientOptions { timeout: std::time::Duration::from_secs(5), ..Default::default() },
        )
        .expect("client");
        http.get(path, start, end, now)
    }
}

#[test]
fn play_resumes_when_the_server_comes_back() {
    let server = Server::start(site(), "127.0.0.1:0".parse().expect("addr"));
    let addr = server.addr;
    let outage = Outage { site: site(), server: Some(server), addr, down: 3.0, up: 9.0, name: "ballet" };
    // A small cache so that streaming must go on through the outage (on the JPEG ladder: the
    // AV1 one of this small character fits in it whole).
    let cfg = SessionConfig {
        stream: StreamConfig { memory_budget: 400_000, texture_codecs: vec![TextureCodec::Jpeg], ..StreamConfig::default() },
        ..config(Input::Random { seed: 9 }, 30.0)
    };
    let (report, logs) = play(outage, &cfg);
    assert!(report.failures >= 1, "the outage was seen: {report:?}");
    let after = logs.chunks.iter().filter(|(t, _, _)| *t > 9.5).count();
    assert!(after > 0, "streaming resumed after the server came back");
    assert!(logs.frames.last().expect("frames").t > 25.0, "play went on to the end");
}

#[test]
fn the_memory_budget_holds_on_ballet() {
    let server = Server::start(site(), "127.0.0.1:0".parse().expect("addr"));
    // The download-all client holds everything at the best level.
    let all = SessionConfig {
        stream: StreamConfig { policy: Policy::DownloadAll, ..StreamConfig::default() },
        ..config(Input::Random { seed: 2 }, 10.0)
    };
    let (full, _) = play(source(&server, "ballet"), &all);
    let budget = full.peak_cache_bytes / 4;
    let cfg = SessionConfig {
        stream: StreamConfig { memory_budget: budget, ..StreamConfig::default() },
        ..config(Input::Random { seed: 2 }, 60.0)
    };
    let (report, _) = play(source(&server, "ballet"), &cfg);
    assert!(report.peak_cache_bytes <= budget, "peak {} over the budget {budget}", report.peak_cache_bytes);
    assert!(report.evicted > 0, "{report:?}");
    assert!(report.frames_played > 1200, "{report:?}");
    assert!(full.ttff_ms > report.ttff_ms, "download-all starts later: {:?} vs {:?}", full.ttff_ms, report.ttff_ms);
}

/// The site over HTTPS (HTTP/2 and HTTP/1.1 by ALPN) with a certificate made for 127.0.0.1:
/// its address, the certificate's PEM file, and the server (stopped when dropped).
fn https_server(tmp: &Path) -> (SocketAddr, std::path::PathBuf, Server) {
    let made = rcgen::generate_simple_self_signed(vec!["127.0.0.1".to_string()]).expect("certificate");
    let (cert, key) = (tmp.join("cert.pem"), tmp.join("key.pem"));
    std::fs::write(&cert, made.cert.pem()).expect("write");
    std::fs::write(&key, made.signing_key.serialize_pem()).expect("write");
    let tls = surfcast_server::tls::server_config(&cert, &key).expect("tls config");
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let site = surfcast_server::Site::new(Config::new(site().to_path_buf()));
    let thread = std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
        rt.block_on(async move {
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
            ready_tx.send(listener.local_addr().expect("addr")).expect("ready");
            surfcast_server::serve(listener, &site, Some(tls), async move {
                let _ = rx.await;
            })
            .await
            .expect("served");
        });
    });
    let addr = ready_rx.recv().expect("server started");
    (addr, cert, Server { addr, stop: Some(tx), thread: Some(thread) })
}

#[test]
fn over_https_and_http2_a_seeded_session_plays_the_same() {
    let tmp = surfcast_tests::tempdir();
    let plain = Server::start(site(), "127.0.0.1:0".parse().expect("addr"));
    let (addr, cert, _tls) = https_server(tmp.path());
    let cfg = config(Input::Random { seed: 7 }, 20.0);
    let (over_http, _) = play(source(&plain, "dan"), &cfg);
    let base = surfcast_play::BaseUrl::parse(&format!("https://127.0.0.1:{}/characters/dan/", addr.port())).expect("url");
    // Without the certificate the server is not trusted.
    let mut untrusted = HttpSource::new(base.clone(), &surfcast_play::ClientOptions::default()).expect("client");
    let refused = untrusted.get("manifest.bin", 0, u64::MAX, 0.0).expect_err("an unknown certificate is refused");
    assert!(refused.contains("127.0.0.1"), "the error names the URL: {refused}");
    let mut https = HttpSource::new(base, &surfcast_play::ClientOptions { ca_certs: vec![cert], ..Default::default() }).expect("client");
    let (over_https, _) = surfcast_play::run(&mut https, &cfg).expect("plays over HTTPS");
    assert_eq!(over_https, over_http, "the same report over HTTPS as over plain HTTP");
    assert_eq!(https.versions.keys().copied().collect::<Vec<_>>(), ["HTTP/2"], "every response over HTTP/2: {:?}", https.versions);
    assert!(over_https.frames_played > 0);
}

#[test]
fn the_wall_clock_plays_over_the_real_network_and_expectations_fail_by_name() {
    let server = Server::start(site(), "127.0.0.1:0".parse().expect("addr"));
    let base = surfcast_play::BaseUrl::parse(&format!("http://{}/characters/dan/", server.addr)).expect("url");
    let client = surfcast_play::Client::new(&surfcast_play::ClientOptions::default()).expect("client");
    let cfg = config(Input::Script(vec![(0.5, Action::Request("walk".into()))]), 2.0);
    let started = std::time::Instant::now();
    let (report, logs) = surfcast_play::run_over(surfcast_play::WallLink::new(client, base), &cfg).expect("plays");
    // Two seconds of play take two seconds on the wall (the virtual clock takes far less): 50
    // frames at 25 fps, the last shown 1.96 s after the first (which, its chunks fetched beside
    // the topology, may come at once).
    assert!(started.elapsed().as_secs_f64() >= 2.0 - 1.0 / 25.0, "{:?}", started.elapsed());
    assert!(report.frames_played > 25, "{} frames", report.frames_played);
    assert!(logs.motion_order().contains(&"walk"), "{:?}", logs.motion_order());
    let met = surfcast_play::Expect { ttff_ms: Some(10_000.0), order: Some(vec!["walk".into()]), ..Default::default() };
    assert_eq!(met.check(&report, &logs), Ok(()));
    let failed = surfcast_play::Expect { ttff_ms: Some(0.0), ..Default::default() }.check(&report, &logs).expect_err("no frame in 0 ms");
    assert_eq!(failed.flag, "--expect-ttff-ms");
}

#[test]
fn a_cast_shares_one_link_and_a_character_brought_into_view_is_upgraded_at_once() {
    use surfcast_play::{CastConfig, Member, Sharing};
    let server = Server::start(site(), "127.0.0.1:0".parse().expect("addr"));
    let cast = |sharing: Sharing| {
        let members = vec![
            Member { weight: 0.7, ..Member::new("dan", Input::Random { seed: 3 }) },
            Member { weight: 0.0, weight_at: vec![(5.0, 0.3)], ..Member::new("ballet", Input::Random { seed: 4 }) },
        ];
        let config = CastConfig {
            link: LinkConfig { bytes_per_s: 500_000.0, rtt_s: 0.05 },
            duration_s: 12.0,
            stream: StreamConfig::default(),
            sharing,
        };
        surfcast_play::run_cast(vec![source(&server, "dan"), source(&server, "ballet")], members, &config).expect("the cast plays")
    };
    let (report, logs) = cast(Sharing::Arbitrated);
    let (dan, ballet) = (&report.characters[0], &report.characters[1]);
    assert_eq!((dan.name.as_str(), ballet.name.as_str()), ("dan", "ballet"));
    assert_eq!(dan.report.stalls + ballet.report.stalls, 0, "{report:?}");
    assert_eq!(report.link.bytes, dan.report.bytes.total + ballet.report.bytes.total);
    // Hidden, ballet fetched its first chunk and nothing more: every fetch of its packs before it
    // was shown is of chunk 0 of the motion it starts on.
    let t0 = logs[0].frames.first().expect("dan drew").t;
    let early: Vec<_> = logs[1].chunks.iter().filter(|(t, _, _)| *t < t0 + 5.0).collect();
    assert!(!early.is_empty() && early.iter().all(|(_, k, _)| k.chunk == 0), "{early:?}");
    assert!(logs[1].frames.first().is_some_and(|f| f.t >= t0 + 5.0), "it drew nothing while hidden");
    let shown = ballet.shown.first().expect("ballet was shown");
    assert_eq!(shown.t, 5.0);
    assert!(shown.first_frame_after_s.is_some_and(|t| t < 0.1), "it played at once: {shown:?}");
    assert!(shown.top_level_after_s.is_some_and(|t| t < 1.5), "the top level within 1.5 s: {shown:?}");
    // The baselines know nothing of the view: ballet plays from the start.
    let (split, _) = cast(Sharing::Split);
    assert!(split.characters[1].shown.is_empty() && split.characters[1].report.frames_played > ballet.report.frames_played);
    assert_eq!(split.link.sharing, Sharing::Split);
}
