use super::*;
use crate::engine::{Placement, Sample};
use crate::testing::{VirtualLink, dan, drive};

fn session(images: Images) -> Session {
    let b = dan();
    Session::new(&b.manifest, &b.topology, SessionConfig { images, ..SessionConfig::default() }, 0.0).expect("session")
}

/// Hands `s` what the link delivered by `t` and starts the fetches it plans then.
fn pump(s: &mut Session, link: &mut VirtualLink, t: f64) {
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
        link.start(dan(), &req, t);
    }
}

/// Lets `s` fetch until its first frame could be drawn (chunks in), without stepping it.
fn fill(s: &mut Session, link: &mut VirtualLink, until: f64) {
    let mut t = 0.0;
    while t < until {
        t += 0.01;
        pump(s, link, t);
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
    assert_eq!(s.report(3.4).skipped_ms, 0.0);
}

#[test]
fn a_page_that_asks_for_no_frame_for_seconds_skips_them_and_says_so() {
    let mut s = session(Images::Immediate);
    let mut link = VirtualLink::new(4e6, 0.02);
    fill(&mut s, &mut link, 3.0);
    assert_eq!(s.step(3.0), Step::Drew(1));
    let played = s.frames_played();
    // A hidden tab: no call for two seconds. The character goes on from now (one frame), not
    // from where it stopped, and the two seconds are counted as skipped, not as a stall.
    assert_eq!(s.step(5.0), Step::Drew(1));
    assert_eq!(s.frames_played(), played + 1);
    let r = s.report(5.0);
    assert_eq!(r.stalls, 0);
    assert!((r.skipped_ms - 1960.0).abs() < 1.0, "{r:?}");
    // Back on the grid: the next frame 40 ms on.
    assert_eq!(s.step(5.04), Step::Drew(1));
    assert!((s.report(5.04).skipped_ms - 1960.0).abs() < 1.0);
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
        "neighbour_image_frames",
        "skipped_ms",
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

/// Seen in every engine, most in WebKit: a page drawing slowly is asked only for every third
/// image, so a frame's own image from before its chunk's upgrade was never replaced, and its
/// frame drew at the old level loop after loop.
#[test]
fn a_neighbours_image_at_the_level_held_outranks_a_frames_own_older_one() {
    let mut s = session(Images::Decoded);
    let mut link = VirtualLink::new(2e6, 0.05);
    fill(&mut s, &mut link, 3.0);
    let first = s.images_to_decode(12)[0];
    let levels = s.character().manifest.textures.levels.len() as u8;
    assert!(first.level + 1 < levels, "the fixture holds its first chunk below the top: {first:?}");
    s.image_decoded(first);
    // The next frame holds an image from a worse level, decoded before the upgrade.
    let old = ImageRef { frame: first.frame + 1, level: first.level + 1, ..first };
    assert!(s.image_decoded(old));
    assert_eq!(s.step(3.0), Step::Drew(1));
    assert_eq!(s.step(3.04), Step::Drew(1));
    let f = s.current().expect("drawn");
    assert_eq!(f.tick.samples[0].frame, old.frame);
    assert_eq!(f.images.as_deref(), Some(&[first][..]), "drew with {:?}", f.images);
    // With nothing at the level held within two frames, an older image still stands in.
    let later = ImageRef { frame: first.frame + 4, level: first.level + 1, ..first };
    assert!(s.image_decoded(later));
    let mut t = 3.04;
    while s.current().is_some_and(|f| f.tick.samples[0].frame != later.frame) {
        t += 0.04;
        assert_eq!(s.step(t), Step::Drew(1), "at {t}");
        assert!(t < 3.5, "never drew frame {}", later.frame);
    }
    assert_eq!(s.current().expect("drawn").images.as_deref(), Some(&[later][..]));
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

#[test]
fn a_page_that_draws_slowly_is_asked_for_every_third_image_and_keeps_stale_ones_as_many_pictures() {
    let mut s = session(Images::Decoded);
    let mut link = VirtualLink::new(4e6, 0.02);
    fill(&mut s, &mut link, 3.0);
    // The link runs on; before each drawing call the platform has freed its images (the
    // fixture's motion loops over ten frames: held images would never be asked for again),
    // and every image the session asks for decodes at once; `asked` is each call's list.
    let mut run = |s: &mut Session, from: f64, to: f64, every: f64| {
        let mut asked: Vec<Vec<ImageRef>> = Vec::new();
        let (mut t, mut next) = (from, from);
        while t < to {
            pump(s, &mut link, t);
            if t >= next {
                s.images.clear();
                let wanted: Vec<ImageRef> = s.images_to_decode_marked(12).into_iter().filter(|(_, c)| *c).map(|(i, _)| i).collect();
                for &i in &wanted {
                    s.image_decoded(i);
                }
                asked.push(wanted);
                assert!(matches!(s.step(t), Step::Drew(_)), "stalled at {t}");
                next += every;
            }
            t += 0.005;
        }
        asked
    };
    // At 8 frames a second the page catches up three frames a call: after a few calls, only
    // the frames whose number is a multiple of three are asked for, and every frame drawn is
    // drawn with the image of itself or of a frame beside it, never stale, never stalled.
    let asked = run(&mut s, 3.0, 6.0, 0.125);
    assert_eq!(s.image_stride(), 3);
    let late: Vec<&ImageRef> = asked[8..].iter().flatten().collect();
    assert!(late.len() >= 4, "{asked:?}");
    assert!(late.iter().all(|i| i.frame % 3 == 0), "{late:?}");
    let r = s.report(6.0);
    assert_eq!((r.stalls, r.stale_frames), (0, 0), "{r:?}");
    assert!(r.neighbour_image_frames > 0, "{r:?}");
    let f = s.current().expect("drawn");
    let (image, sample) = (f.images.as_deref().expect("images")[0], f.tick.samples[0]);
    assert!(image.frame.abs_diff(sample.frame) <= 1, "{image:?} for {sample:?}");
    // Its images stop coming (decoding fell behind): the GPU keeps the last ones for
    // MAX_STALE pictures, which at this pace are three times as many engine frames, then the
    // session waits.
    s.images.clear();
    let mut t = 6.0;
    let mut pictures = 0;
    while s.step(t) != Step::Stalled {
        assert!(s.current().is_some_and(|f| f.images.is_none()), "drew with an image at {t}");
        pictures += 1;
        t += 0.125;
        assert!(t < 8.0, "never stalled");
    }
    assert_eq!(pictures, MAX_STALE);
    assert_eq!(s.report(t).stale_frames, u64::from(MAX_STALE * 3));
    // Keeping up again (a call every frame): every frame's image is asked for.
    let asked = run(&mut s, t + 0.04, t + 1.04, 0.04);
    assert_eq!(s.image_stride(), 1);
    assert!(asked.iter().flatten().any(|i| i.frame % 3 != 0), "{asked:?}");
}
