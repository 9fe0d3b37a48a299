use super::*;
use surfcast_protocol::manifest::Parametric;

fn t(from_frame: u32, to_frame: u32, half_window: u16) -> Transition {
    Transition { from_frame, to_frame, half_window, cost: 0.0, yaw: 0.0, offset: [0.0, 0.0] }
}

fn node(name: &str, frames: u32, looping: bool) -> MotionNode {
    MotionNode { name: name.into(), frames, fps: 25.0, looping }
}

/// idle (0, loop, 20) <-> walk (1, loop, 20) -> run (2, loop, 20); jump (3, non-loop, 10) from
/// and back to idle; jog (4, loop, 20) with walk in a parametric node "speed".
fn graph() -> Arc<MotionGraph> {
    let motions =
        vec![node("idle", 20, true), node("walk", 20, true), node("run", 20, true), node("jump", 10, false), node("jog", 20, true)];
    let mut out = vec![Vec::new(); 5];
    out[0].push((1, vec![t(5, 4, 2), t(15, 4, 2)]));
    out[0].push((3, vec![t(10, 2, 1)]));
    out[1].push((0, vec![t(8, 6, 2)]));
    out[1].push((2, vec![t(10, 10, 2)]));
    out[3].push((0, vec![t(7, 3, 1)]));
    Arc::new(MotionGraph { motions, out, default_motion: 0, parametric: Vec::new(), member_of: vec![None; 5] })
}

fn with_speed_node() -> Arc<MotionGraph> {
    let mut g = (*graph()).clone();
    let phase: Vec<f32> = (0..20).map(|f| f as f32 / 20.0).collect();
    g.parametric.push(Parametric {
        name: "locomotion".into(),
        parameter: "speed".into(),
        motions: vec![1, 4],
        values: vec![1.4, 3.0],
        phase: vec![phase.clone(), phase],
    });
    g.member_of[1] = Some(0);
    g.member_of[4] = Some(0);
    Arc::new(g)
}

fn frames(ticks: &[Tick]) -> Vec<(u16, u32)> {
    ticks.iter().map(|t| (t.samples[0].motion, t.samples[0].frame)).collect()
}

#[test]
fn a_loop_motion_keeps_playing_when_the_queue_is_empty() {
    let mut e = Engine::new(graph(), None);
    let ticks: Vec<Tick> = (0..45).map(|_| e.step()).collect();
    let expected: Vec<(u16, u32)> = (0..45).map(|i| (0, i % 20)).collect();
    assert_eq!(frames(&ticks), expected);
    assert!(ticks.iter().all(|t| t.samples.len() == 1 && t.samples[0].weight == 1.0));
}

#[test]
fn a_request_starts_at_the_soonest_reachable_transition_and_blends_its_window() {
    let mut e = Engine::new(graph(), None);
    for _ in 0..7 {
        e.step();
    }
    // At frame 7 the window of the transition at 5 (starting at 3) has passed: the one at 15
    // (starting at 13) is the soonest.
    e.request(1);
    let ticks: Vec<Tick> = (0..20).map(|_| e.step()).collect();
    let start = e.log().iter().find_map(|l| match l.event {
        Event::TransitionStart { from: 0, to: 1, from_frame, .. } => Some((l.tick, from_frame)),
        _ => None,
    });
    assert_eq!(start, Some((13, 15)), "started when idle reached frame 13");
    // Ticks 13..=17 blend idle 13..=17 into walk 2..=6, walk's weight rising.
    let blend = &ticks[6..11];
    for (k, tick) in blend.iter().enumerate() {
        assert_eq!(tick.samples.len(), 2);
        assert_eq!((tick.samples[0].motion, tick.samples[0].frame), (0, 13 + k as u32));
        assert_eq!((tick.samples[1].motion, tick.samples[1].frame), (1, 2 + k as u32));
        let w = tick.samples[1].weight;
        assert!((w - (k as f32 + 1.0) / 6.0).abs() < 1e-6, "weight {w} at step {k}");
        assert!((tick.samples[0].weight + w - 1.0).abs() < 1e-6);
    }
    assert_eq!(frames(&ticks[11..13]), vec![(1, 7), (1, 8)], "walk plays on after the window");
    assert!(e.log().iter().any(|l| l.event == Event::Arrived { motion: 1 } && l.tick == 17));
}

#[test]
fn a_non_loop_motion_returns_to_the_default_through_a_transition() {
    let mut e = Engine::new(graph(), Some(3));
    let ticks: Vec<Tick> = (0..12).map(|_| e.step()).collect();
    // jump 0..=5, the window 6..=8 into idle 2..=4, then idle 5...
    assert_eq!(frames(&ticks[..6]), (0..6).map(|f| (3, f)).collect::<Vec<_>>());
    assert_eq!(ticks[6].samples.len(), 2);
    assert_eq!(frames(&ticks[9..12]), vec![(0, 5), (0, 6), (0, 7)]);
    assert!(!e.log().iter().any(|l| matches!(l.event, Event::Cut { .. })));
}

#[test]
fn a_request_without_an_edge_walks_the_shortest_path() {
    let mut e = Engine::new(graph(), None);
    e.request(2);
    let _: Vec<Tick> = (0..80).map(|_| e.step()).collect();
    let starts: Vec<(u16, u16)> = e
        .log()
        .iter()
        .filter_map(|l| match l.event {
            Event::TransitionStart { from, to, .. } => Some((from, to)),
            _ => None,
        })
        .collect();
    assert_eq!(starts, vec![(0, 1), (1, 2)]);
    assert_eq!(e.current_motion(), 2);
    assert_eq!(e.queue().count(), 0);
    // run has no way back: a request for idle is unreachable and dropped.
    e.request(0);
    e.step();
    assert!(e.log().iter().any(|l| l.event == Event::Unreachable { motion: 0 }));
}

#[test]
fn a_parameter_change_takes_effect_on_the_next_frame_and_leaving_moves_it_to_the_exit_value() {
    let g = with_speed_node();
    let mut e = Engine::new(g, Some(1));
    let first = e.step();
    assert_eq!(first.node, Node::Parametric(0));
    assert_eq!(first.parameter, Some(1.4));
    assert_eq!(first.samples.len(), 1);
    e.set_parameter(0, 2.2);
    let next = e.step();
    assert_eq!(next.parameter, Some(2.2));
    assert_eq!(next.samples.len(), 2);
    assert!((next.samples[0].weight - 0.5).abs() < 1e-5 && (next.samples[1].weight - 0.5).abs() < 1e-5);
    assert_eq!((next.samples[0].motion, next.samples[1].motion), (1, 4));
    assert_eq!(next.samples[0].frame, next.samples[1].frame, "members blend at equal phase");
    // Out of range is clamped.
    e.set_parameter(0, 99.0);
    assert_eq!(e.step().parameter, Some(3.0));
    // Leaving for idle: only walk (1.4) has an edge there, so the parameter goes down first.
    e.request(0);
    let mut params = Vec::new();
    for _ in 0..80 {
        let tick = e.step();
        if let Some(p) = tick.parameter {
            params.push(p);
        }
    }
    assert!(params.windows(2).all(|w| w[1] <= w[0] + 1e-6), "the parameter only falls: {params:?}");
    assert!((params[params.len() - 1] - 1.4).abs() < 1e-5, "reached walk's value before leaving");
    assert_eq!(e.current_motion(), 0);
    let idle_at = e.log().iter().find(|l| l.event == Event::Arrived { motion: 0 } && l.tick > 0).map(|l| l.tick);
    assert!(idle_at.is_some());
}

#[test]
fn sequence_mode_plays_segments_in_order() {
    let mut e = Engine::new(graph(), None);
    e.sequence(&[3, 0, 1, 0]);
    let _: Vec<Tick> = (0..150).map(|_| e.step()).collect();
    let arrived: Vec<u16> = e
        .log()
        .iter()
        .filter(|l| l.tick > 0)
        .filter_map(|l| match l.event {
            Event::Arrived { motion } => Some(motion),
            _ => None,
        })
        .collect();
    assert_eq!(arrived, vec![3, 0, 1, 0]);
}

#[test]
fn the_same_timed_input_gives_the_same_log() {
    let run = || {
        let mut e = Engine::new(with_speed_node(), None);
        for i in 0..300u32 {
            if i % 37 == 5 {
                e.request((i % 5) as u16);
            }
            if i % 53 == 7 {
                e.set_parameter(0, 1.0 + (i % 3) as f32);
            }
            e.step();
        }
        e.log().to_vec()
    };
    let a = run();
    assert!(a.len() > 10);
    assert_eq!(a, run());
}

#[test]
fn every_drawn_frame_is_inside_its_motion_and_weights_sum_to_one() {
    let g = with_speed_node();
    let mut e = Engine::new(g.clone(), None);
    let mut state = 12345u32;
    for _ in 0..2000 {
        state = state.wrapping_mul(1_103_515_245).wrapping_add(12345);
        match (state >> 16) % 40 {
            0 => e.request(((state >> 8) % 5) as u16),
            1 => e.set_parameter(0, ((state >> 4) % 40) as f32 / 10.0),
            _ => {}
        }
        let tick = e.step();
        let sum: f32 = tick.samples.iter().map(|s| s.weight).sum();
        assert!((sum - 1.0).abs() < 1e-5, "{tick:?}");
        for s in &tick.samples {
            assert!(s.frame < g.motions[usize::from(s.motion)].frames, "{tick:?}");
        }
    }
}

#[test]
fn plan_puts_the_continuation_first_and_alternatives_after_transitions() {
    let e = Engine::new(graph(), None);
    let needs = e.plan(30, 8);
    let certain: Vec<&Need> = needs.iter().filter(|n| n.likelihood == 1.0).collect();
    assert_eq!(certain.len(), 30);
    assert!(certain.iter().all(|n| n.motion == 0));
    // walk's first frames after the soonest idle->walk transition (window starts at frame 3).
    let walk: Vec<&Need> = needs.iter().filter(|n| n.motion == 1).collect();
    assert!(!walk.is_empty() && walk.iter().all(|n| n.likelihood < 1.0));
    assert_eq!(walk.iter().map(|n| n.ticks_ahead).min(), Some(3));
    assert_eq!(walk.iter().map(|n| n.frame).min(), Some(2));
    assert!(needs.iter().any(|n| n.motion == 3), "jump is an alternative too");
}
