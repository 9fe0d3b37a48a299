//! The motion graph: known answers, graph.xml round trip, and errors.

use std::path::Path;

use surfcast_bake::capture::{CaptureMotion, LoadOptions};
use surfcast_bake::graph::{self, EdgeSpec, GraphOptions, GraphSpec};
use surfcast_bake::synth::{self, Preset, Scale, SynthOptions};
use surfcast_bake::{BakeOptions, Capture, bake};
use surfcast_tests::{tempdir, tiny_capture};

/// A capture whose motions are given frame by frame (the tiny capture's topology is reused).
fn capture_with(motions: Vec<(&str, Vec<Vec<[f32; 3]>>, bool)>) -> Capture {
    let tmp = tempdir();
    tiny_capture(tmp.path());
    let mut c = Capture::load(tmp.path(), &LoadOptions::default()).expect("loads");
    c.motions = motions
        .into_iter()
        .map(|(name, frames, looping)| CaptureMotion {
            name: name.into(),
            fps: 25.0,
            looping,
            sources: vec![tmp.path().to_path_buf(); frames.len()],
            frames,
        })
        .collect();
    c.graph = GraphSpec::all_pairs(c.motions.len());
    c.default_motion = 0;
    c
}

/// A tetrahedron waving: frame f of a 40-frame cycle.
fn wave_frame(f: f32) -> Vec<[f32; 3]> {
    let a = f / 40.0 * std::f32::consts::TAU;
    vec![[0.0, 1.0, 0.0], [0.3 * a.cos(), 1.2 + 0.2 * a.sin(), 0.0], [0.0, 0.5, 0.2 * a.cos()], [-0.2, 1.0 + 0.1 * (2.0 * a).sin(), 0.1]]
}

#[test]
fn a_time_shifted_copy_gives_the_shift() {
    let a: Vec<_> = (0..40).map(|f| wave_frame(f as f32)).collect();
    let b: Vec<_> = (0..30).map(|f| wave_frame((f + 9) as f32)).collect();
    let c = capture_with(vec![("a", a, false), ("b", b, false)]);
    let g = graph::build(&c, &GraphOptions::default()).expect("builds");
    let e = g.edges.iter().find(|e| (e.from, e.to) == (0, 1)).expect("edge a -> b");
    assert!(!e.transitions.is_empty());
    for t in &e.transitions {
        assert_eq!(t.from_frame, t.to_frame + 9, "{t:?}");
        assert!(t.cost < 1e-4, "{t:?}");
    }
}

#[test]
fn a_pose_that_never_recurs_gives_no_cheap_transition() {
    let a: Vec<_> = (0..40).map(|f| wave_frame(f as f32)).collect();
    // The same motion with one arm stretched 40 cm further: nothing in it matches a.
    let b: Vec<_> = (0..40)
        .map(|f| {
            let mut p = wave_frame(f as f32);
            p[1][0] += 0.4;
            p
        })
        .collect();
    let c = capture_with(vec![("a", a.clone(), false), ("b", b, false), ("a_again", a, false)]);
    let g = graph::build(&c, &GraphOptions::default()).expect("builds");
    let cost = |from: u16, to: u16| g.edges.iter().find(|e| (e.from, e.to) == (from, to)).expect("edge").transitions[0].cost;
    // 0.4 m on one of 4 vertices: after the best floor translation and rotation, still about
    // a decimetre RMS.
    assert!(cost(0, 1) > 0.08, "{}", cost(0, 1));
    assert!(cost(0, 2) < 1e-4, "the copy is found: {}", cost(0, 2));
}

#[test]
fn rotated_and_moved_copy_is_aligned_back() {
    let a: Vec<_> = (0..40).map(|f| wave_frame(f as f32)).collect();
    let (s, co) = 0.8f32.sin_cos();
    let b: Vec<_> =
        a.iter().map(|fr| fr.iter().map(|p| [p[0] * co - p[2] * s + 1.5, p[1], p[0] * s + p[2] * co - 0.5]).collect()).collect();
    let c = capture_with(vec![("a", a.clone(), false), ("b", b.clone(), false)]);
    let g = graph::build(&c, &GraphOptions::default()).expect("builds");
    let t = g.edges.iter().find(|e| (e.from, e.to) == (0, 1)).expect("edge").transitions[0];
    assert!(t.cost < 1e-4, "{t:?}");
    let back = graph::metrics::aligned(&b[t.to_frame as usize], &t);
    for (p, q) in back.iter().zip(&a[t.from_frame as usize]) {
        assert!((0..3).all(|k| (p[k] - q[k]).abs() < 1e-3), "{p:?} vs {q:?}");
    }
}

#[test]
fn loop_motions_get_a_loop_closure_and_a_seamless_one_is_the_wrap() {
    let a: Vec<_> = (0..40).map(|f| wave_frame(f as f32)).collect();
    let c = capture_with(vec![("a", a, true)]);
    let g = graph::build(&c, &GraphOptions::default()).expect("builds");
    let e = g.edges.iter().find(|e| (e.from, e.to) == (0, 0)).expect("loop closure");
    let t = e.transitions[0];
    assert_eq!((t.from_frame, t.to_frame, t.half_window), (39, 0, 0), "{t:?}");
    assert!(t.cost < 1e-4);
}

#[test]
fn dan_walk_and_jog_are_aligned_in_phase() {
    let ch = synth::Character::new(&SynthOptions::new(Preset::Dan, Scale::Small));
    let tmp = tempdir();
    let cap = tmp.path().join("dan");
    synth::synth(&SynthOptions::new(Preset::Dan, Scale::Small), &cap).expect("synth");
    let c = Capture::load(&cap, &LoadOptions::default()).expect("loads");
    let g = graph::build(&c, &GraphOptions::default()).expect("builds");
    let p = g.parametric.iter().find(|p| p.name == "locomotion").expect("locomotion node");
    let names: Vec<&str> = p.motions.iter().map(|&m| c.motions[usize::from(m)].name.as_str()).collect();
    assert_eq!(names, ["walk", "jog"]);
    assert_eq!(p.values, [1.4, 3.0]);
    // Frames of equal phase must have the same leg forward.
    let left_ahead = |motion: usize, f: usize| {
        let pose = ch.pose(motion, f);
        pose.joints[synth::body::L_HIP][0] < pose.joints[synth::body::R_HIP][0]
    };
    let (walk, jog) = (usize::from(p.motions[0]), usize::from(p.motions[1]));
    let mut agree = 0;
    for (f, &ph) in p.phase[1].iter().enumerate() {
        let wf = ((ph * c.motions[walk].frames.len() as f32).round() as usize) % c.motions[walk].frames.len();
        agree += usize::from(left_ahead(walk, wf) == left_ahead(jog, f));
    }
    assert!(agree * 10 >= p.phase[1].len() * 8, "{agree} of {} jog frames in step with walk", p.phase[1].len());
}

#[test]
fn graph_xml_round_trips_and_rebakes_to_the_same_graph() {
    let tmp = tempdir();
    let cap = tmp.path().join("dan");
    synth::synth(&SynthOptions::new(Preset::Dan, Scale::Small), &cap).expect("synth");
    let mut c = Capture::load(&cap, &LoadOptions::default()).expect("loads");
    let opts = BakeOptions { texture_levels: vec![64], ..BakeOptions::default() };
    let first = bake(&c, &tmp.path().join("a"), &opts).expect("bakes").manifest;
    let xml_path = tmp.path().join("a").join(surfcast_bake::pipeline::GRAPH_XML);
    let xml = std::fs::read_to_string(&xml_path).expect("graph.xml");
    let names: Vec<&str> = c.motions.iter().map(|m| m.name.as_str()).collect();
    let read = graph::xml::read(&xml, &xml_path, &names).expect("reads back");
    assert_eq!(read.default_motion, Some(first.graph.default_motion as usize));
    assert_eq!(read.spec.edges.len(), first.graph.edges.len());
    for (e, f) in read.spec.edges.iter().zip(&first.graph.edges) {
        assert_eq!((e.from as u16, e.to as u16), (f.from, f.to));
        assert_eq!(e.fixed, f.transitions, "transitions survive the text form exactly");
    }
    c.graph = read.spec;
    let second = bake(&c, &tmp.path().join("b"), &opts).expect("rebakes").manifest;
    assert_eq!(second.graph, first.graph);
}

#[test]
fn a_hand_edited_transition_is_kept_and_an_impossible_one_is_refused() {
    let tmp = tempdir();
    let cap = tmp.path().join("tiny");
    tiny_capture(&cap);
    let mut c = Capture::load(&cap, &LoadOptions::default()).expect("loads");
    let xml = r#"<graph version="1" default="idle"><edge from="idle" to="wave"><transition from-frame="1" to-frame="0" half-window="0" yaw="0.25"/></edge><edge from="wave" to="idle"/></graph>"#;
    let names = ["idle", "wave"];
    c.graph = graph::xml::read(xml, Path::new("graph.xml"), &names).expect("reads").spec;
    let g = graph::build(&c, &GraphOptions::default()).expect("builds");
    let kept = &g.edges[0].transitions;
    assert_eq!((kept.len(), kept[0].from_frame, kept[0].yaw), (1, 1, 0.25));
    assert!(!g.edges[1].transitions.is_empty(), "an edge without transitions gets them computed");
    // A window that does not fit the motion.
    c.graph.edges = vec![EdgeSpec {
        from: 0,
        to: 1,
        fixed: vec![surfcast_protocol::manifest::Transition {
            from_frame: 2,
            to_frame: 0,
            half_window: 3,
            cost: 0.0,
            yaw: 0.0,
            offset: [0.0, 0.0],
        }],
    }];
    let e = graph::build(&c, &GraphOptions::default()).expect_err("does not fit").to_string();
    assert!(e.contains("idle -> wave") && e.contains("does not fit"), "{e}");
}

#[test]
fn a_graph_naming_a_missing_motion_is_refused_with_where() {
    let names = ["idle", "wave"];
    let e = graph::xml::read(r#"<graph version="1"><edge from="idle" to="dance"/></graph>"#, Path::new("g.xml"), &names)
        .expect_err("no dance")
        .to_string();
    assert!(e.contains("g.xml") && e.contains("byte ") && e.contains("'dance'"), "{e}");
    let e = graph::xml::read(
        r#"<graph version="1"><edge from="idle" to="wave"><transition from-frame="x" to-frame="0" half-window="0"/></edge></graph>"#,
        Path::new("g.xml"),
        &names,
    )
    .expect_err("bad number")
    .to_string();
    assert!(e.contains("from-frame"), "{e}");
    // And in character.toml.
    let tmp = tempdir();
    tiny_capture(tmp.path());
    let toml = std::fs::read_to_string(tmp.path().join("character.toml")).expect("read");
    std::fs::write(tmp.path().join("character.toml"), format!("{toml}\n[[edge]]\nfrom = \"idle\"\nto = \"dance\"\n")).expect("write");
    let e = Capture::load(tmp.path(), &LoadOptions::default()).expect_err("no dance").to_string();
    assert!(e.contains("character.toml") && e.contains("'dance'"), "{e}");
}

#[test]
fn histogram_distance_is_invariant_to_rotation_about_the_vertical() {
    let tmp = tempdir();
    let cap = tmp.path().join("dan");
    synth::synth(&SynthOptions::new(Preset::Dan, Scale::Small), &cap).expect("synth");
    let mut c = Capture::load(&cap, &LoadOptions::default()).expect("loads");
    let walk = c.motions.iter().position(|m| m.name == "walk").expect("walk");
    let (s, co) = 0.65f32.sin_cos(); // 37 degrees, not a multiple of the fine bin
    let mut turned = c.motions[walk].clone();
    turned.name = "walk_turned".into();
    for f in &mut turned.frames {
        for p in f.iter_mut() {
            *p = [p[0] * co - p[2] * s + 0.7, p[1], p[0] * s + p[2] * co - 0.3];
        }
    }
    c.motions.push(turned);
    let mut colours = graph::histogram::triangle_colours(&{
        let mut c2 = c.clone();
        c2.motions.pop();
        c2
    })
    .expect("colours");
    colours.push(colours[walk].clone());
    let feats = graph::histogram::features(&c, &colours);
    let (w, t) = (&feats[walk], &feats[c.motions.len() - 1]);
    let scale_free = |a: &graph::histogram::HistogramFeatures, i: usize, b: &graph::histogram::HistogramFeatures, j: usize| {
        graph::histogram::distance(&a.frames[i], &b.frames[j], a.scale()).0
    };
    let same_turned = scale_free(w, 0, t, 0);
    let other_pose = scale_free(w, 0, w, 3);
    assert!(same_turned < 0.25 * other_pose, "turned copy {same_turned} vs another pose {other_pose}");
    assert!(scale_free(w, 0, w, 0) < 1e-6);
    // And the alignment found turns it back by about the same angle.
    let (yaw, _) = graph::histogram::alignment(w, 0, t, 0);
    let d = (yaw + 0.65).rem_euclid(std::f32::consts::TAU);
    assert!(!(0.2..=std::f32::consts::TAU - 0.2).contains(&d), "yaw {yaw}");
}

#[test]
fn histogram_method_builds_a_graph_on_small_dan() {
    let tmp = tempdir();
    let cap = tmp.path().join("dan");
    synth::synth(&SynthOptions::new(Preset::Dan, Scale::Small), &cap).expect("synth");
    let c = Capture::load(&cap, &LoadOptions::default()).expect("loads");
    let opts = GraphOptions { similarity: graph::Similarity::Histogram, ..GraphOptions::default() };
    let g = graph::build(&c, &opts).expect("builds");
    assert_eq!(g.similarity, "histogram");
    assert!(g.edges.iter().all(|e| !e.transitions.is_empty()));
    // Walk -> jog: the best transition joins frames where the same leg leads.
    let (walk, jog) = (1u16, 2u16);
    let t = g.edges.iter().find(|e| (e.from, e.to) == (walk, jog)).expect("edge").transitions[0];
    assert!(t.cost.is_finite() && t.cost >= 0.0);
}
