//! The scheduler on a virtual clock, without HTTP: a session over the in-memory link.

use std::sync::Arc;

use super::levels::Missing;
use super::plan::{Flight, Want};
use super::*;
use crate::engine::{Engine, MotionGraph};
use crate::session::{Images, Session, SessionConfig};
use crate::testing::{VirtualLink, dan, dan_av1, drive};

fn session(config: StreamConfig) -> Session {
    let b = dan();
    Session::new(&b.manifest, &b.topology, SessionConfig { stream: config, images: Images::Immediate, ..SessionConfig::default() }, 0.0)
        .expect("session")
}

/// A link `factor` times what playing at `level` takes.
fn link_for(s: &Session, factor: f64, level: usize) -> VirtualLink {
    VirtualLink::new(s.stream().level_rate(level) * factor, 0.05)
}

#[test]
fn the_first_plan_asks_only_for_frame_zero_at_the_smallest_level() {
    let mut s = session(StreamConfig::default());
    let plan = s.plan(0.0);
    let smallest = (s.character().manifest.textures.levels.len() - 1) as u8;
    let def = s.graph().default_motion;
    assert_eq!(plan.start.len(), 2, "{:?}", plan.start);
    for r in &plan.start {
        assert_eq!(r.chunks.len(), 1);
        let (key, level, _) = r.chunks[0];
        assert_eq!((key.motion, key.chunk), (def, 0));
        if key.part == Part::Texture {
            assert_eq!(level, smallest);
        }
    }
}

#[test]
fn the_estimate_follows_the_links_throughput() {
    let b = dan();
    let mut s = session(StreamConfig::default());
    let mut link = link_for(&s, 3.0, 0);
    drive(&mut s, &mut link, b, 0.0, 15.0);
    let (est, real) = (s.stream().estimate.bytes_per_s, link.bytes_per_s);
    assert!(est > real * 0.5 && est < real * 1.2, "estimate {est:.0} B/s on a {real:.0} B/s link");
}

#[test]
fn with_headroom_a_loop_shorter_than_the_margin_is_upgraded_to_the_best_level() {
    let b = dan();
    let mut s = session(StreamConfig::default());
    let mut link = link_for(&s, 3.0, 0);
    drive(&mut s, &mut link, b, 0.0, 30.0);
    let c = s.character();
    let here = s.engine().current_motion();
    let m = &c.manifest.motions[usize::from(here)];
    assert!(m.looping);
    let frames = m.frames;
    assert!(f64::from(frames) / c.fps() < 8.0);
    for f in (0..frames).step_by(usize::from(c.manifest.chunk_frames)) {
        assert_eq!(s.stream().texture_level(c, here, f), Some(0), "frame {f} of the loop");
    }
    let r = s.report(30.0);
    assert_eq!(r.stalls, 0, "{r:?}");
    let h = &r.texture_level_histogram;
    assert!(h[0] as f64 >= 0.8 * r.frames_played as f64, "{h:?}");
    // Upgrades: more texture chunks came than the loop has, some of them at other levels first.
    assert!(r.texture_chunks_fetched.iter().skip(1).sum::<u64>() > 0, "{r:?}");
}

#[test]
fn without_headroom_the_level_degrades_and_play_never_stalls() {
    let b = dan();
    let mut s = session(StreamConfig::default());
    let smallest = s.character().manifest.textures.levels.len() - 1;
    // A little more than the smallest level takes: the best level would not keep up.
    let mut link = link_for(&s, 1.3, smallest);
    assert!(link.bytes_per_s < s.stream().level_rate(0));
    let mut t = 0.0;
    for k in 0..10 {
        let names: Vec<u16> = (0..s.graph().motions.len() as u16).collect();
        drive(&mut s, &mut link, b, t, t + 4.0);
        t += 4.0;
        s.request(names[(k * 3 + 1) % names.len()], t);
    }
    let r = s.report(t);
    assert_eq!(r.stalls, 0, "{r:?}");
    // Some frames at the smallest level, not all at the best: it degraded instead of stalling.
    let h = &r.texture_level_histogram;
    assert!(h[smallest] > 0 && h[0] < r.frames_played, "{h:?}");
}

#[test]
fn consecutive_chunks_of_the_continuation_share_one_range() {
    let b = dan();
    let mut s = session(StreamConfig::default());
    let mut link = link_for(&s, 4.0, 0);
    drive(&mut s, &mut link, b, 0.0, 5.0);
    let multi: Vec<&FetchRequest> = link.started.iter().map(|(_, r)| r).filter(|r| r.chunks.len() > 1).collect();
    assert!(!multi.is_empty(), "no range held more than one chunk");
    for r in multi {
        let mut at = r.start;
        for (key, level, c) in &r.chunks {
            assert_eq!(c.offset, at, "chunks of one range lie next to each other");
            assert_eq!((key.part, key.motion, *level), (r.chunks[0].0.part, r.chunks[0].0.motion, r.chunks[0].1));
            at += u64::from(c.length);
        }
        assert_eq!(at, r.end);
        assert!(r.end - r.start <= s.stream().config.max_range_bytes);
    }
}

#[test]
fn fetches_that_no_longer_lead_anywhere_wanted_are_cancelled() {
    let b = dan();
    let c = b.character();
    let graph = Arc::new(MotionGraph::from_manifest(&c.manifest));
    let mut stream = Stream::new(&c, StreamConfig::default());
    let here = Engine::new(graph.clone(), None);
    let started = stream.plan(&c, &here, 0.0).start;
    assert!(!started.is_empty());
    // The player is somewhere else now, far from what it asked for (no path back within the
    // horizon would need frame 0 of the default motion first).
    let elsewhere = (0..graph.motions.len() as u16).map(|m| Engine::new(graph.clone(), Some(m))).find(|e| {
        let wanted: Vec<ChunkKey> = stream.wants(&c, e).into_iter().map(|w| w.key).collect();
        started.iter().all(|r| r.chunks.iter().all(|(k, _, _)| !wanted.contains(k)))
    });
    let Some(elsewhere) = elsewhere else { panic!("every motion of dan leads back to frame 0 of the default one within the horizon") };
    let plan = stream.plan(&c, &elsewhere, 0.1);
    let mut cancelled = plan.cancel.clone();
    cancelled.sort_unstable();
    let mut ids: Vec<u64> = started.iter().map(|r| r.id).collect();
    ids.sort_unstable();
    assert_eq!(cancelled, ids);
    assert_eq!(stream.stats.cancelled, ids.len() as u64);
    // Bytes of a cancelled fetch are ignored.
    let r = &started[0];
    let bytes = &b.packs[usize::from(r.pack)][r.start as usize..r.end as usize];
    assert!(stream.on_data(&c, r.id, bytes, &elsewhere, true).is_empty());
}

#[test]
fn over_the_memory_budget_what_the_plan_does_not_reach_goes_first_and_the_imminent_stays() {
    let b = dan();
    let full = {
        let mut s = session(StreamConfig::default());
        let mut link = link_for(&s, 4.0, 0);
        drive(&mut s, &mut link, b, 0.0, 20.0);
        s.report(20.0).peak_cache_bytes
    };
    let budget = full / 3;
    let mut s = session(StreamConfig { memory_budget: budget, ..StreamConfig::default() });
    let mut link = link_for(&s, 4.0, 0);
    let mut t = 0.0;
    for m in [1u16, 2, 3, 0] {
        drive(&mut s, &mut link, b, t, t + 5.0);
        t += 5.0;
        // What plays next is always held.
        let c = s.character();
        let e = s.engine();
        let margin = (s.stream().config.margin_s * s.stream().fps) as u32;
        for need in e.plan(margin, 1).into_iter().filter(|n| n.likelihood >= 1.0 && n.ticks_ahead <= margin / 2) {
            assert!(
                s.stream().ready(c, need.motion, need.frame),
                "motion {} frame {} due in {} frames is not held",
                need.motion,
                need.frame,
                need.ticks_ahead
            );
        }
        s.request(m % s.graph().motions.len() as u16, t);
    }
    let r = s.report(t);
    assert!(r.peak_cache_bytes <= budget + full / 10, "peak {} over the budget {budget}", r.peak_cache_bytes);
    assert!(r.evicted > 0, "{r:?}");
    assert_eq!(r.stalls, 0, "{r:?}");
}

#[test]
fn the_av1_ladder_plays_where_the_platform_decodes_it_and_the_fallback_elsewhere() {
    let b = dan_av1();
    let all = surfcast_protocol::Manifest::decode(&b.manifest, &surfcast_protocol::Limits::default()).expect("manifest");
    assert_eq!(all.textures.levels.len(), 7, "three AV1 levels, three H.264 and one JPEG");
    let open = |codecs: Vec<TextureCodec>| {
        let config = StreamConfig { texture_codecs: codecs, ..StreamConfig::default() };
        Session::new(&b.manifest, &b.topology, SessionConfig { stream: config, images: Images::Immediate, ..SessionConfig::default() }, 0.0)
    };
    let mut av1 = open(vec![TextureCodec::Av1, TextureCodec::Jpeg]).expect("session");
    assert_eq!(av1.character().manifest.textures.levels.len(), 3);
    assert!(av1.character().manifest.motions.iter().all(|m| m.textures.len() == 3));
    // A platform without AV1 plays the H.264 ladder, the same rungs.
    let h264 = open(vec![TextureCodec::H264, TextureCodec::Jpeg]).expect("session");
    let rungs = &h264.character().manifest.textures.levels;
    assert!(rungs.len() == 3 && rungs.iter().all(|l| l.codec == TextureCodec::H264), "{rungs:?}");
    assert!(h264.character().manifest.motions.iter().all(|m| m.textures.len() == 3));
    let jpeg = open(vec![TextureCodec::Jpeg]).expect("session");
    let levels = &jpeg.character().manifest.textures.levels;
    assert_eq!((levels.len(), levels[0].codec, levels[0].width), (1, TextureCodec::Jpeg, 32));
    assert!(matches!(open(vec![]), Err(crate::stream::LoadError::NoLadder(_))));
    // The AV1 top level costs less than the JPEG fallback: at twice its rate it plays on top.
    assert!(av1.stream().level_rate(0) < jpeg.stream().level_rate(0), "{} vs {}", av1.stream().level_rate(0), jpeg.stream().level_rate(0));
    let mut link = VirtualLink::new(av1.stream().level_rate(0) * 2.0, 0.05);
    drive(&mut av1, &mut link, b, 0.0, 20.0);
    let r = av1.report(20.0);
    assert_eq!((r.stalls, r.texture_codec), (0, "av1"), "{r:?}");
    assert!(r.texture_level_histogram[0] as f64 >= 0.8 * r.frames_played as f64, "{:?}", r.texture_level_histogram);
}

/// A page busy starting up (compiling its wasm, bringing up its GPU) takes its first bytes
/// late: those samples must not keep the round trip long once prompt ones come, or fewer
/// chunks look timely at the better levels than the link allows.
#[test]
fn late_first_bytes_at_the_start_do_not_keep_the_round_trip_long() {
    let mut e = Estimate::new();
    for late in [1.2, 1.5, 0.9, 1.1] {
        e.record_rtt(late);
    }
    assert!(e.rtt_s() >= 0.9, "{}", e.rtt_s());
    e.record_rtt(0.06);
    assert!((e.rtt_s() - 0.06).abs() < 1e-9, "{}", e.rtt_s());
    // After RTT_SAMPLES later transfers the prompt sample is forgotten: the link may have slowed.
    for _ in 0..RTT_SAMPLES {
        e.record_rtt(0.3);
    }
    assert!((e.rtt_s() - 0.3).abs() < 1e-9, "{}", e.rtt_s());
    e.record_rtt(f64::NAN);
    assert!((e.rtt_s() - 0.3).abs() < 1e-9, "{}", e.rtt_s());
}

#[test]
fn the_chunks_within_the_margin_reach_the_best_level_before_farther_ones_start() {
    // The chunk due first comes at the smallest level (before the link is measured), and so
    // do the ones its transfer's tail asks for; with headroom, those are upgraded while still
    // ahead, before the continuation beyond the margin is fetched: about the first two chunks
    // are drawn below the best level (when the farther chunks went first, five were).
    let b = dan();
    let mut s = session(StreamConfig::default());
    let mut link = link_for(&s, 3.0, 0);
    let steps = drive(&mut s, &mut link, b, 0.0, 4.0);
    let first = steps.iter().find(|(_, st)| matches!(st, crate::session::Step::Drew(_))).map(|(t, _)| *t).expect("a frame");
    let r = s.report(first + 3.0);
    let h = &r.texture_level_histogram;
    let below: u64 = h.iter().skip(1).sum();
    let chunk = u64::from(s.character().manifest.chunk_frames);
    assert!(below <= 2 * chunk, "{below} frames below the best level (one chunk is {chunk}): {h:?}");
    assert_eq!(r.stalls, 0, "{r:?}");
}

#[test]
fn a_seed_is_the_first_sample_and_only_the_first() {
    let mut e = Estimate::new();
    e.seed(0, 1.0, 0.05);
    e.seed(1000, f64::NAN, 0.05);
    assert!(!e.known(), "nothing flowed: no estimate");
    e.seed(600_000, 0.5, 0.05);
    assert!(e.known());
    assert!((e.bytes_per_s - 1.2e6).abs() < 1.0, "{}", e.bytes_per_s);
    assert!((e.rtt_s() - 0.05).abs() < 1e-9, "{}", e.rtt_s());
    // A second session's boot on a link already measured changes nothing.
    e.seed(1000, 1.0, 0.5);
    assert!((e.bytes_per_s - 1.2e6).abs() < 1.0, "{}", e.bytes_per_s);
    // The first window of the session's own transfers replaces the seed, the next ones blend.
    e.tick(0.0, true);
    e.arrived(1_000_000);
    e.tick(0.5, true);
    assert!((e.bytes_per_s - 2e6).abs() < 1.0, "{}", e.bytes_per_s);
    e.arrived(500_000);
    e.tick(1.0, true);
    assert!((e.bytes_per_s - (0.7 * 2e6 + 0.3 * 1e6)).abs() < 1.0, "{}", e.bytes_per_s);
}

/// What a seeded session draws below the best level over its first seconds on `link`, and in
/// how many frames.
fn below_best_at_the_start(seed: Option<f64>) -> (u64, u64) {
    let b = dan();
    let mut s = session(StreamConfig::default());
    let mut link = link_for(&s, 3.0, 0);
    if let Some(rate) = seed {
        s.seed_link((rate * 0.3) as u64, 0.3, 0.05);
    }
    let steps = drive(&mut s, &mut link, b, 0.0, 5.0);
    let first = steps.iter().find(|(_, st)| matches!(st, crate::session::Step::Drew(_))).map(|(t, _)| *t).expect("a frame");
    let r = s.report(first + 4.0);
    assert_eq!(r.stalls, 0, "{r:?}");
    (r.texture_level_histogram.iter().skip(1).sum(), r.frames_played)
}

#[test]
fn a_link_seeded_by_the_boot_takes_the_best_level_from_the_second_chunk_on() {
    // The first chunk still comes at the smallest level (the first frame waits for nothing
    // larger), but what follows it no longer waits for the link to be measured by chunks.
    let mut s = session(StreamConfig::default());
    let rate = link_for(&s, 3.0, 0).bytes_per_s;
    s.seed_link((rate * 0.3) as u64, 0.3, 0.05);
    let plan = s.plan(0.0);
    let def = s.graph().default_motion;
    let smallest = (s.character().manifest.textures.levels.len() - 1) as u8;
    let textures: Vec<_> = plan.start.iter().flat_map(|r| r.chunks.iter()).filter(|(k, _, _)| k.part == Part::Texture).collect();
    assert_eq!(textures.iter().map(|(k, l, _)| (k.motion, k.chunk, *l)).collect::<Vec<_>>(), [(def, 0, smallest)]);

    let chunk = u64::from(s.character().manifest.chunk_frames);
    let (seeded, frames) = below_best_at_the_start(Some(rate));
    let (unseeded, _) = below_best_at_the_start(None);
    assert!(seeded <= chunk && seeded < unseeded, "seeded {seeded}, unseeded {unseeded} of {frames} frames below the best level");
}

#[test]
fn bytes_fetched_ahead_are_taken_but_not_counted_by_the_estimate() {
    // A page hands the first plan's ranges over from its boot fetches, all at once: as chunks
    // they count, as a measure of the link they would say it is infinitely fast.
    let b = dan();
    for ahead in [true, false] {
        let mut s = session(StreamConfig::default());
        let plan = s.plan(0.0);
        assert!(!plan.start.is_empty());
        for r in &plan.start {
            let bytes = &b.packs[usize::from(r.pack)][r.start as usize..r.end as usize];
            let got = if ahead { s.on_data_ahead(r.id, bytes) } else { s.on_data(r.id, bytes) };
            assert_eq!(got.len(), r.chunks.len(), "every chunk of the range is taken");
        }
        s.plan(0.01);
        for r in &plan.start {
            s.on_done(r.id, Ok(f64::NAN), 0.02);
        }
        s.plan(0.03);
        assert_eq!(s.stream().estimate.rate_now().is_some(), !ahead, "ahead {ahead}: {:?}", s.stream().estimate);
    }
}

#[test]
fn with_every_chunk_ahead_and_no_seed_what_waits_for_a_measure_still_starts() {
    // A page that could not measure its boot (a warm cache, timings hidden) hands the session
    // its ranges from the boot, and here every later range comes as fast: no transfer of the
    // session's own ever measures the link. What waits for a measure (other motions'
    // chunks, upgrades) must still start once the link is idle, or it waits for ever.
    let b = dan();
    let mut s = session(StreamConfig::default());
    let def = s.graph().default_motion;
    let smallest = (s.character().manifest.textures.levels.len() - 1) as u8;
    let mut probed = false;
    for k in 0..100 {
        let t = f64::from(k) * 0.04;
        let plan = s.plan(t);
        for r in &plan.start {
            probed |= r.chunks.iter().any(|(key, level, _)| key.motion != def || (key.part == Part::Texture && *level < smallest));
            s.on_data_ahead(r.id, &b.packs[usize::from(r.pack)][r.start as usize..r.end as usize]);
            s.on_done(r.id, Ok(f64::NAN), t);
        }
        s.step(t);
    }
    assert!(!s.stream().estimate.known(), "nothing measured the link");
    assert!(probed, "only the default motion's chunks at the smallest level were asked for");
}

#[test]
fn a_best_level_that_would_make_a_sooner_chunk_late_waits_for_it_if_it_still_comes_in_time() {
    let b = dan();
    let mut s = session(StreamConfig::default());
    let mut link = link_for(&s, 3.0, 0);
    drive(&mut s, &mut link, b, 0.0, 2.0);
    let (st, c) = (s.stream(), s.character());
    assert!(st.measured());
    let key = Stream::texture_key(c, s.graph().default_motion, 8);
    let best = Stream::bytes_at(c, key, 0) as f64;
    let (rate, rtt, now) = (st.safe_rate(), st.estimate.rtt_s(), 10.0);
    // A transfer under way as large as the chunk, due just after it would be in alone: the
    // chunk at the best level beside it now would make it late.
    let flight = Flight { rest: best, marks: vec![(best, now + best / rate + 0.01)], certain: true };
    let flights = [flight];
    let ticks_for = |s: f64| ((s + st.config.decode_lead_s) * f64::from(st.fps)).ceil() as u32 + 1;
    // Drawn late enough for both to come one after the other: it waits for the best level.
    let later = ticks_for(rtt + 2.0 * best / rate);
    let want = Want { key, priority: Priority::Imminent, ticks: later, last_ticks: later };
    let choice = st.level_for_missing(c, &want, &flights, now);
    assert_eq!(choice, Missing::WaitForBest);
    assert_ne!(choice, Missing::Start(0), "the best level would have started beside it");
    // Drawn too soon for that: it takes what the level choice gives now.
    let sooner = ticks_for(rtt + best / rate) - 1;
    let want = Want { ticks: sooner, last_ticks: sooner, ..want };
    assert_ne!(st.level_for_missing(c, &want, &flights, now), Missing::WaitForBest);
    // The frame due now never waits.
    let due = Want { ticks: 0, last_ticks: 0, ..want };
    assert_ne!(st.level_for_missing(c, &due, &flights, now), Missing::WaitForBest);
    // An alternative (not drawn for certain) never waits for it either.
    let alternative = Want { priority: Priority::Alternative, ticks: later, last_ticks: later, ..want };
    assert_ne!(st.level_for_missing(c, &alternative, &flights, now), Missing::WaitForBest);
}
