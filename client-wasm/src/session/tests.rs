use std::collections::VecDeque;

use super::*;
use crate::engine::{Placement, Sample};
use crate::stream::Part;
use crate::testing::{VirtualLink, dan, drive};

fn session(images: Images) -> Session {
    let b = dan();
    Session::new(&b.manifest, &b.topology, SessionConfig { images, ..SessionConfig::default() }, 0.0).expect("session")
}

/// Lets `s` fetch until its first frame could be drawn (chunks in), without stepping it.
fn fill(s: &mut Session, link: &mut VirtualLink, until: f64) {
    let b = dan();
    let mut t = 0.0;
    while t < until {
        t += 0.01;
        for e in link.poll(t) {
            match e {
                crate::stream::FetchEvent::Data { id, bytes, .. } => {
                    s.on_data(id, &bytes);
                }
                crate::stream::FetchEvent::Done { id, first_byte_s, .. } => s.on_done(id, Ok(first_byte_s), t),
                crate::stream::FetchEvent::Failed { id, .. } => s.on_done(id, Err(()), t),
            }
        }
        for req in s.plan(t).start {
            link.start(b, &req, t);
        }
    }
}

fn sample(motion: u16, frame: u32, weight: f32) -> Sample {
    Sample { motion, frame, weight, placement: Placement::default() }
}

#[test]
fn a_headless_session_draws_each_frame_once_its_chunks_are_in_and_counts_stalls_after_the_first() {
    let b = dan();
    let mut s = session(Images::Immediate);
    let mut link = VirtualLink::new(2e6, 0.05);
    let steps = drive(&mut s, &mut link, b, 0.0, 10.0);
    let first = steps.iter().position(|(_, st)| matches!(st, Step::Drew(_))).expect("a frame was drawn");
    // Nothing before the chunks of frame 0 came: waiting for the first frame is not a stall.
    assert!(steps[..first].iter().all(|(_, st)| *st == Step::Stalled));
    let r = s.report(10.0);
    assert_eq!(r.stalls, 0, "{r:?}");
    assert!(r.ttff_ms.is_some_and(|t| t > 50.0 && t < 1000.0), "{r:?}");
    // One engine frame per display frame from then on, each counted at a level.
    assert_eq!(r.frames_played as usize, steps.len() - first);
    assert_eq!(r.texture_level_histogram.iter().sum::<u64>(), r.frames_played);
    assert!((r.duration_s - (10.0 - steps[first].0)).abs() < 0.05, "{r:?}");
    // Geometry of the frame drawn is at hand, decoded: three coordinates per position.
    let tick = s.current().expect("drawn").tick.clone();
    let positions = s.character().topology.positions as usize;
    assert_eq!(s.positions(tick.samples[0].motion, tick.samples[0].frame).map(<[f32]>::len), Some(positions * 3));
}

#[test]
fn a_link_too_slow_for_the_character_stalls_waiting_for_chunks_not_images() {
    let b = dan();
    let mut s = session(Images::Immediate);
    let mut link = VirtualLink::new(5e3, 0.05);
    drive(&mut s, &mut link, b, 0.0, 30.0);
    let r = s.report(30.0);
    assert!(r.frames_played > 0 && r.stalls > 0, "{r:?}");
    assert_eq!(r.image_stalls, 0, "{r:?}");
}

#[test]
fn decoded_images_gate_the_first_frame_and_the_nearest_one_stands_in_while_the_next_decodes() {
    let mut s = session(Images::Decoded);
    let mut link = VirtualLink::new(2e6, 0.05);
    fill(&mut s, &mut link, 1.0);
    // The chunks are in but no image is decoded: no first frame.
    assert_eq!(s.step(1.0), Step::Stalled);
    assert!(s.current().is_none());
    let wanted = s.images_to_decode(12);
    assert!(!wanted.is_empty());
    // Asked for once: being decoded, not asked again.
    assert!(s.images_to_decode(12).iter().all(|w| !wanted.contains(w)));
    let first = wanted[0];
    s.image_decoded(first);
    assert_eq!(s.step(1.0), Step::Drew(1));
    let f = s.current().expect("drawn");
    assert_eq!(f.images.as_deref(), Some(&[first][..]));
    assert!(f.rebind);
    // The next frame's image is not decoded: the one a frame earlier stands in, and as the GPU
    // holds it already, it is not bound again.
    assert_eq!(s.step(1.04), Step::Drew(1));
    let f = s.current().expect("drawn");
    assert_eq!(f.tick.samples[0].frame, first.frame + 1);
    assert_eq!(f.images.as_deref(), Some(&[first][..]));
    assert!(!f.rebind);
    // Three frames on, nothing within two frames is decoded: the GPU keeps its images for
    // MAX_STALE frames, then the session waits (a stall).
    let mut t = 1.04;
    let mut kept = 0;
    loop {
        t += 0.04;
        match s.step(t) {
            Step::Drew(1) if s.current().is_some_and(|f| f.images.is_none()) => kept += 1,
            Step::Drew(1) => {}
            Step::Stalled => break,
            other => panic!("{other:?} at {t}"),
        }
        assert!(t < 2.0, "never stalled");
    }
    assert_eq!(kept, MAX_STALE);
    assert_eq!(s.report(t).stale_frames, u64::from(MAX_STALE));
    assert_eq!(s.report(t).stalls, 1);
    // It waited for an image, not a chunk.
    assert_eq!(s.report(t).image_stalls, 1);
    // Images decoded for the frames due end the stall.
    for w in wanted.into_iter().chain(s.images_to_decode(12)) {
        s.image_decoded(w);
    }
    assert_eq!(s.step(t + 0.04), Step::Drew(1));
}

#[test]
fn in_a_blend_the_lighter_sample_borrows_the_heavier_ones_image_but_never_the_heavier_the_lighters() {
    let mut s = session(Images::Decoded);
    let mut link = VirtualLink::new(4e6, 0.02);
    fill(&mut s, &mut link, 3.0);
    let a = s.graph().default_motion;
    assert!(s.stream().ready(s.character(), a, 0));
    let g = s.graph().clone();
    let (b, fb) = (0..g.motions.len() as u16)
        .filter(|&m| m != a)
        .flat_map(|m| (0..g.motions[usize::from(m)].frames).map(move |f| (m, f)))
        .find(|&(m, f)| s.stream().ready(s.character(), m, f))
        .expect("another motion's chunk is in after 3 s");
    let level = |s: &Session, motion, frame| s.stream().texture_level(s.character(), motion, frame).expect("held");
    let ia = ImageRef { motion: a, frame: 0, level: level(&s, a, 0) };
    s.image_decoded(ia);
    let blend = |wa: f32| Tick {
        tick: 0,
        samples: vec![sample(a, 0, wa), sample(b, fb, 1.0 - wa)],
        node: crate::engine::Node::Motion(a),
        parameter: None,
    };
    // Motion a weighs more: b borrows a's image.
    assert_eq!(s.images_of(&blend(0.7)), Some(vec![ia, ia]));
    // b weighs more and has no image: wait.
    assert_eq!(s.images_of(&blend(0.3)), None);
    // Equal weights: the lighter is not lighter than a half; wait.
    assert_eq!(s.images_of(&blend(0.5)), None);
    let ib = ImageRef { motion: b, frame: fb, level: level(&s, b, fb) };
    s.image_decoded(ib);
    assert_eq!(s.images_of(&blend(0.3)), Some(vec![ia, ib]));
}

#[test]
fn a_slow_page_catches_up_at_most_three_frames_a_call_and_keeps_the_characters_rate() {
    let mut s = session(Images::Immediate);
    let mut link = VirtualLink::new(4e6, 0.02);
    fill(&mut s, &mut link, 3.0);
    assert_eq!(s.step(3.0), Step::Drew(1));
    // Called again within the frame: nothing due.
    assert_eq!(s.step(3.01), Step::Idle);
    // 0.1 s later (2.5 frames at 25 fps): two frames due.
    assert_eq!(s.step(3.1), Step::Drew(2));
    assert!(!s.behind(3.1));
    // 0.3 s later: more than three due; three now, the rest at the next call.
    assert_eq!(s.step(3.4), Step::Drew(MAX_CATCH_UP));
    assert!(s.behind(3.4));
    assert!(matches!(s.step(3.4), Step::Drew(_)));
}

#[test]
fn the_report_serialises_with_the_fields_every_platform_shows() {
    let b = dan();
    let mut s = session(Images::Immediate);
    let mut link = VirtualLink::new(2e6, 0.05);
    drive(&mut s, &mut link, b, 0.0, 3.0);
    let names: Vec<String> = s.graph().motions.iter().map(|m| m.name.clone()).collect();
    s.request(1, 3.0);
    drive(&mut s, &mut link, b, 3.0, 8.0);
    let v = serde_json::to_value(s.report(8.0)).expect("serialises");
    for k in [
        "character",
        "policy",
        "duration_s",
        "ttff_ms",
        "stalls",
        "stall_ms",
        "image_stalls",
        "stale_frames",
        "decode_downgrades",
        "decode_cap",
        "bytes",
        "requests",
        "peak_cache_bytes",
        "cache_bytes",
        "buffered_s",
        "frames_played",
        "transition_latency_ms",
        "ideal_transition_latency_ms",
        "texture_level_histogram",
        "displayed_texture_psnr_db",
        "texture_chunks_fetched",
        "current_motion",
        "parameter",
    ] {
        assert!(v.get(k).is_some(), "{k} missing: {v}");
    }
    assert_eq!(v["character"], serde_json::json!(s.character().manifest.name));
    // The displayed quality: within the levels' range, and the best level's when every frame
    // was drawn at it.
    let levels = &s.character().manifest.textures.levels;
    let psnr = v["displayed_texture_psnr_db"].as_f64().expect("the bake measured the levels");
    let (best, worst) = (f64::from(levels[0].psnr_db), f64::from(levels[levels.len() - 1].psnr_db));
    assert!(best > worst && psnr <= best + 1e-6 && psnr >= worst - 1e-6, "{psnr} outside {worst}..{best}");
    assert_eq!(v["transition_latency_ms"]["count"], 1, "{v}");
    // No stall: the click was answered when an engine that never waits would answer it.
    assert_eq!(v["stalls"], 0);
    let (lat, ideal) =
        (v["transition_latency_ms"]["mean"].as_f64().unwrap_or(-1.0), v["ideal_transition_latency_ms"]["mean"].as_f64().unwrap_or(-2.0));
    assert!((lat - ideal).abs() < 1.0, "{lat} vs {ideal} ({names:?})");
}

#[test]
fn an_image_decoded_unasked_never_replaces_a_better_one() {
    let mut s = session(Images::Decoded);
    let mut link = VirtualLink::new(2e6, 0.05);
    fill(&mut s, &mut link, 1.0);
    let wanted = s.images_to_decode(12);
    let first = wanted[0];
    assert!(s.image_decoded(ImageRef { level: 0, ..first }), "asked-for or better images are kept");
    // A video decoder hands out a frame at a worse level that nobody asked for: refused.
    assert!(!s.image_decoded(ImageRef { level: 2, ..first }));
    // The next frame of the chunk, not asked for yet, is kept: playback comes to it.
    let next = ImageRef { frame: first.frame + 1, ..first };
    assert!(s.image_decoded(next));
    assert_eq!(s.step(1.0), Step::Drew(1));
    assert_eq!(s.step(1.04), Step::Drew(1));
    assert_eq!(s.current().expect("drawn").images.as_deref(), Some(&[next][..]));
}

#[test]
fn images_to_decode_marks_the_frames_ahead_certain_and_lists_them_first() {
    let mut s = session(Images::Decoded);
    let mut link = VirtualLink::new(2e6, 0.05);
    fill(&mut s, &mut link, 3.0);
    let marked = s.images_to_decode_marked(12);
    assert!(marked.first().is_some_and(|(_, certain)| *certain), "{marked:?}");
    let first_alternative = marked.iter().position(|(_, c)| !c).unwrap_or(marked.len());
    assert!(marked[first_alternative..].iter().all(|(_, c)| !c), "certain ones first: {marked:?}");
    // The certain ones are the frames of the motion playing (the default one: nothing clicked).
    let playing = s.report(3.0).current_motion;
    assert!(marked[..first_alternative].iter().all(|(i, _)| i.motion == playing), "{marked:?}");
}

/// Drives `s` over `link` from `from` to `to` seconds as a page whose platform decodes one
/// image at a time, `cost(now, level)` seconds each, the frames due before what a click would
/// show (as the video decoders give the certain ones first), keeping few images besides those
/// wanted (so that a loop's are decoded each time round); a click every three seconds, each
/// motion in turn. Returns each frame's step.
fn drive_decoding(s: &mut Session, link: &mut VirtualLink, from: f64, to: f64, cost: impl Fn(f64, u8) -> f64) -> Vec<(f64, Step)> {
    let b = dan();
    let motions = s.graph().motions.len() as u16;
    let dt = 1.0 / s.fps();
    let mut queue: VecDeque<(ImageRef, bool)> = VecDeque::new();
    let mut doing: Option<(ImageRef, f64)> = None;
    let mut free_at = from;
    let mut out = Vec::new();
    for k in 0u32.. {
        let now = from + f64::from(k) * dt;
        if now >= to {
            break;
        }
        for e in link.poll(now) {
            match e {
                crate::stream::FetchEvent::Data { id, bytes, .. } => {
                    s.on_data(id, &bytes);
                }
                crate::stream::FetchEvent::Done { id, first_byte_s, .. } => s.on_done(id, Ok(first_byte_s), now),
                crate::stream::FetchEvent::Failed { id, .. } => s.on_done(id, Err(()), now),
            }
        }
        if k > 0 && k % 75 == 0 {
            s.request((k / 75) as u16 % motions, now);
        }
        let plan = s.plan(now);
        for id in plan.cancel {
            link.cancel(id);
        }
        for req in &plan.start {
            link.start(b, req, now);
        }
        for (image, certain) in s.images_to_decode_marked(12) {
            let at = if certain { queue.iter().position(|(_, c)| !c).unwrap_or(queue.len()) } else { queue.len() };
            queue.insert(at, (image, certain));
        }
        loop {
            if let Some((image, done)) = doing {
                if done > now {
                    break;
                }
                s.image_decoded(image);
                free_at = done;
                doing = None;
            }
            let Some((image, _)) = queue.pop_front() else { break };
            doing = Some((image, free_at.max(now - dt) + cost(now, image.level)));
        }
        s.images_to_drop(0);
        out.push((now, s.step(now)));
    }
    out
}

/// A platform that decodes every level of the fixture (128, 64, 32) in time: seconds per image.
const FAST: [f64; 3] = [0.01, 0.003, 0.001];

#[test]
fn a_platform_that_decodes_in_time_keeps_the_top_level() {
    let mut s = session(Images::Decoded);
    let mut link = VirtualLink::new(2e6, 0.05);
    drive_decoding(&mut s, &mut link, 0.0, 60.0, |_, l| FAST[usize::from(l)]);
    let r = s.report(60.0);
    assert_eq!((r.stalls, r.decode_downgrades, r.decode_cap), (0, 0, 0), "{r:?}");
    assert!(r.texture_level_histogram[0] * 10 >= r.frames_played * 9, "{r:?}");
}

/// Fetches for 5 s over a fast link (the chunks upgraded to the top level), draws the first
/// frame with the one image decoded, then decodes nothing until the session stalls for
/// images. Returns when.
fn stall_for_images(s: &mut Session, link: &mut VirtualLink) -> f64 {
    fill(s, link, 5.0);
    let first = s.images_to_decode(12)[0];
    assert_eq!(first.level, 0, "the fixture's chunks are in at the top level");
    s.image_decoded(first);
    let mut t = 5.0;
    assert_eq!(s.step(t), Step::Drew(1));
    while s.step(t) != Step::Stalled {
        t += 0.04;
        assert!(t < 6.0, "never stalled");
    }
    t
}

/// The texture level held for the frame due next.
fn level_due(s: &mut Session) -> Option<u8> {
    let tick = s.engine.peek();
    s.stream().texture_level(s.character(), tick.samples[0].motion, tick.samples[0].frame)
}

#[test]
fn a_stall_for_images_at_the_top_level_fetches_the_frames_due_a_level_down() {
    let b = dan();
    let mut s = session(Images::Decoded);
    let mut link = VirtualLink::new(2e6, 0.05);
    let t = stall_for_images(&mut s, &mut link);
    let r = s.report(t);
    assert_eq!((r.image_stalls, r.decode_downgrades, r.decode_cap), (1, 1, 1), "{r:?}");
    assert_eq!(level_due(&mut s), Some(0));
    // The chunks held at the top level are fetched again a level down, soonest first.
    let plan = s.plan(t);
    assert!(plan.start.iter().all(|r| r.chunks.iter().all(|(k, l, _)| k.part == Part::Texture && *l == 1)), "{plan:?}");
    assert!(!plan.start.is_empty());
    for req in &plan.start {
        link.start(b, req, t);
    }
    let mut now = t;
    while level_due(&mut s) != Some(1) {
        now += 0.01;
        assert!(now < t + 1.0, "never fetched a level down");
        for e in link.poll(now) {
            if let crate::stream::FetchEvent::Data { id, bytes, .. } = e {
                s.on_data(id, &bytes);
            }
        }
    }
    // Its image, asked for at the top level and still decoding there, is asked for again at
    // the level now held (the platform decodes it sooner), and drawn.
    let tick = s.engine.peek();
    let again = s.images_to_decode(12);
    let due = again.iter().find(|i| i.motion == tick.samples[0].motion && i.frame == tick.samples[0].frame).copied();
    assert_eq!(due.map(|i| i.level), Some(1), "{again:?}");
    for i in again {
        s.image_decoded(i);
    }
    assert!(matches!(s.step(now + 0.04), Step::Drew(_)));
    // Nothing missing is fetched better than the limit while it holds.
    let levels: Vec<u8> = s
        .plan(now + 0.04)
        .start
        .iter()
        .flat_map(|r| r.chunks.iter().filter(|(k, _, _)| k.part == Part::Texture).map(|(_, l, _)| *l))
        .collect();
    assert!(levels.iter().all(|&l| l >= 1), "{levels:?}");
}

#[test]
fn the_level_lowered_for_decoding_is_tried_again_after_the_hold() {
    let mut s = session(Images::Decoded);
    let mut link = VirtualLink::new(2e6, 0.05);
    let t = stall_for_images(&mut s, &mut link);
    assert_eq!(s.report(t).decode_cap, 1);
    // From now on the platform decodes at once.
    drive_decoding(&mut s, &mut link, t, t + DECODE_HOLD_S - 1.0, |_, _| 0.0);
    assert_eq!(s.report(t + DECODE_HOLD_S - 1.0).decode_cap, 1, "held for DECODE_HOLD_S");
    drive_decoding(&mut s, &mut link, t + DECODE_HOLD_S - 1.0, t + DECODE_HOLD_S + 10.0, |_, _| 0.0);
    let r = s.report(t + DECODE_HOLD_S + 10.0);
    assert_eq!((r.decode_cap, r.decode_downgrades, r.image_stalls), (0, 1, 1), "{r:?}");
    // The top level is fetched and drawn again.
    assert_eq!(level_due(&mut s), Some(0), "{r:?}");
}
