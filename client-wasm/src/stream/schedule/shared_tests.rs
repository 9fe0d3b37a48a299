//! Sessions sharing one link: the order of turns across them, hidden sessions, upgrades by
//! weight, the budget of bytes held.

use super::shared::Turn;
use super::*;
use crate::session::{Images, Session, SessionConfig, Step};
use crate::testing::{VirtualLink, dan, drive_cast};

fn sessions(n: usize, config: StreamConfig, link: Option<&SharedLink>) -> Vec<Session> {
    let b = dan();
    (0..n)
        .map(|_| {
            let mut s = Session::new(
                &b.manifest,
                &b.topology,
                SessionConfig { stream: config.clone(), images: Images::Immediate, ..SessionConfig::default() },
                0.0,
            )
            .expect("session");
            if let Some(l) = link {
                s.join(l);
            }
            s
        })
        .collect()
}

/// The requests session `i` started on the link, with their times.
fn started(link: &VirtualLink, i: u64) -> Vec<(f64, &FetchRequest)> {
    link.started.iter().filter(|(_, r)| r.id >> 48 == i).map(|(t, r)| (*t, r)).collect()
}

#[test]
fn turns_go_by_deadline_then_weight_and_every_visible_near_chunk_before_any_upgrade() {
    let soon = Turn::missing(Priority::Imminent, 1.0, 0.2);
    let later = Turn::missing(Priority::Imminent, 2.0, 0.9);
    assert!(soon.before(&later) && !later.before(&soon));
    let heavy = Turn::missing(Priority::Imminent, 1.0, 0.9);
    assert!(heavy.before(&soon), "the same deadline: the larger on screen first");
    let upgrade = Turn::upgrade(true, 0.5, 1.0);
    assert!(later.before(&upgrade), "a near chunk of any visible session before an upgrade");
    assert!(Turn::upgrade(false, 9.0, 0.9).before(&Turn::upgrade(false, 1.0, 0.3)), "upgrades: the larger first");
    let far = Turn::missing(Priority::Continuation, 3.0, 0.5);
    assert!(upgrade.before(&far) && far.before(&Turn::upgrade(false, 0.0, 1.0)));
    let hidden = Turn::missing(Priority::Imminent, 0.0, 0.0);
    assert!(Turn::upgrade(false, 100.0, 0.01).before(&hidden), "a hidden session's chunk comes last");
}

#[test]
fn a_hidden_session_keeps_its_first_chunk_and_fetches_nothing_more() {
    let b = dan();
    let shared = SharedLink::new();
    let mut s = sessions(2, StreamConfig::default(), Some(&shared));
    assert_eq!(shared.members(), 2);
    s[1].set_weight(0.0, 0.0);
    let mut link = VirtualLink::new(s[0].stream().level_rate(0) * 4.0, 0.05);
    let steps = drive_cast(&mut s, &mut link, b, (0.0, 20.0), |_, _| {});
    let smallest = (s[1].character().manifest.textures.levels.len() - 1) as u8;
    let hidden = started(&link, 1);
    assert_eq!(hidden.len(), 2, "geometry and texture of the frame due, nothing more: {hidden:?}");
    for (_, r) in &hidden {
        assert_eq!(r.chunks.len(), 1);
        let (key, level, _) = r.chunks[0];
        assert_eq!(key.chunk, 0);
        if key.part == Part::Texture {
            assert_eq!(level, smallest, "the smallest level, never an upgrade");
        }
    }
    assert!(steps.iter().all(|(_, st)| st[1] == Step::Idle), "a hidden session draws nothing and never stalls");
    assert!(s[1].stream().ready(s[1].character(), s[1].engine().current_motion(), 0), "it can start at once when shown");
    let r = s[0].report(20.0);
    assert_eq!(r.stalls, 0, "{r:?}");
    assert!(r.texture_level_histogram[0] as f64 > 0.8 * r.frames_played as f64, "the visible one has the link: {r:?}");
    // Shown, it plays at once from the chunk it kept, and is upgraded.
    s[1].set_weight(1.0, 20.0);
    drive_cast(&mut s, &mut link, b, (20.0, 30.0), |_, _| {});
    let r = s[1].report(30.0);
    assert!(r.ttff_ms.is_some_and(|t| t < 20_100.0), "{r:?}");
    assert_eq!(r.stalls, 0, "{r:?}");
    assert!(r.texture_chunks_fetched[0] > 0, "upgraded once shown: {r:?}");
}

#[test]
fn a_session_leaving_the_view_cancels_its_upgrades_and_starts_no_fetch() {
    let b = dan();
    let shared = SharedLink::new();
    let mut s = sessions(2, StreamConfig::default(), Some(&shared));
    let mut link = VirtualLink::new(s[0].stream().level_rate(0) * 1.5, 0.05);
    drive_cast(&mut s, &mut link, b, (0.0, 10.0), |_, _| {});
    s[1].set_weight(0.0, 10.0);
    let before = started(&link, 1).len();
    drive_cast(&mut s, &mut link, b, (10.0, 25.0), |_, _| {});
    let after: Vec<(f64, &FetchRequest)> = started(&link, 1).into_iter().skip(before).collect();
    // Its frame is held: what it draws when shown is in already, so nothing is fetched.
    assert!(after.is_empty(), "{after:?}");
    assert!(s[1].stream().in_flight() == 0, "its fetches under way were cancelled or ended");
}

#[test]
fn upgrades_go_to_the_larger_on_screen_first() {
    let b = dan();
    // Each session's share of frames drawn at the best level, and the stalls of both, on a link
    // of half what one of them takes at the best level.
    let run = |link: Option<&SharedLink>| {
        let mut s = sessions(2, StreamConfig::default(), link);
        s[0].set_weight(0.8, 0.0);
        s[1].set_weight(0.2, 0.0);
        let mut l = VirtualLink::new(s[0].stream().level_rate(0) * 0.5, 0.05);
        drive_cast(&mut s, &mut l, b, (0.0, 30.0), |_, _| {});
        let top = |i: usize| {
            let r = s[i].report(30.0);
            r.texture_level_histogram[0] as f64 / r.frames_played.max(1) as f64
        };
        (top(0), top(1), s[0].report(30.0).stalls + s[1].report(30.0).stalls)
    };
    let (heavy, light, stalls) = run(Some(&SharedLink::new()));
    let (alone_a, alone_b, alone_stalls) = run(None);
    assert!(heavy > light + 0.02, "shared: {heavy:.3} at the best level against {light:.3}");
    assert!(heavy > alone_a.max(alone_b), "the larger gains over sessions planning alone: {heavy:.3} vs {alone_a:.3}, {alone_b:.3}");
    assert!(stalls <= alone_stalls, "{stalls} stalls shared, {alone_stalls} alone");
}

#[test]
fn the_budget_of_bytes_held_is_shared_out_by_weight() {
    let b = dan();
    let shared = SharedLink::new();
    let budget = 60_000;
    let mut s = sessions(2, StreamConfig { memory_budget: budget, ..StreamConfig::default() }, Some(&shared));
    s[0].set_weight(0.75, 0.0);
    s[1].set_weight(0.25, 0.0);
    let mut link = VirtualLink::new(s[0].stream().level_rate(0) * 6.0, 0.05);
    let mut worst = 0u64;
    drive_cast(&mut s, &mut link, b, (0.0, 30.0), |t, s| {
        if t > 2.0 {
            worst = worst.max(s[0].stream().cached_bytes() + s[1].stream().cached_bytes());
        }
    });
    // A chunk over at most, each: what arrives is kept before what lies farthest is evicted.
    let chunk =
        s[0].character().manifest.motions.iter().flat_map(|m| m.textures.iter().flatten()).map(|c| u64::from(c.length)).max().unwrap_or(0);
    assert!(worst <= budget + 2 * chunk, "{worst} held against a budget of {budget}");
    assert!(s[0].stream().stats.evicted + s[1].stream().stats.evicted > 0, "the budget was reached");
    assert!(s[1].stream().cached_bytes() < s[0].stream().cached_bytes(), "the lighter keeps less");
}

#[test]
fn every_visible_sessions_first_frame_is_asked_for_at_once_beyond_the_links_limit() {
    let shared = SharedLink::new();
    let mut s = sessions(5, StreamConfig::default(), Some(&shared));
    s[4].set_weight(0.0, 0.0);
    // Booted one after another, none of their first fetches ended yet: the first three fill the
    // link, the fourth's first frame goes beyond it.
    const { assert!(3 * 2 >= LINK_MAX_IN_FLIGHT, "the test fills the link") };
    let firsts: Vec<usize> = s[..4].iter_mut().map(|x| x.plan(0.0).start.len()).collect();
    assert_eq!(firsts, vec![2, 2, 2, 2], "geometry and texture of each one's first frame");
    // The hidden one's first chunk waits for room on the link.
    assert!(s[4].plan(0.0).start.is_empty());
}

#[test]
fn what_a_session_posted_goes_stale_when_it_stops_planning() {
    let shared = SharedLink::new();
    let mut s = sessions(2, StreamConfig::default(), Some(&shared));
    // Its first frame is missing: it waits on it, and then is no longer stepped.
    s[0].plan(0.0);
    let other = s[1].stream().member;
    assert!(shared.others(other, 0.5).due_waiting);
    assert!(!shared.others(other, 2.0).due_waiting, "a second later it holds no one back");
    // Hidden, it waits for nothing at once.
    s[0].set_weight(0.0, 0.6);
    assert!(!shared.others(other, 0.6).due_waiting);
}
