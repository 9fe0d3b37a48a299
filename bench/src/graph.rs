//! `cargo xtask bench graph`: the motion graph with both similarity methods (smoothness,
//! responsiveness at k = 1 and the default k), and bake time against frames (ballet at three
//! sizes).

use std::path::PathBuf;

use anyhow::Result;
use serde::{Deserialize, Serialize};
use xtask::characters::Synth;

use crate::ctx::Ctx;
use crate::figures::{Responsiveness, Smoothness, Stages};

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GraphPart {
    pub graphs: Vec<GraphRow>,
    pub bake_time_ballet: Vec<BakeTime>,
}

/// One character's graph by one similarity method.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GraphRow {
    pub character: String,
    pub method: String,
    pub graph_s: f64,
    pub frames: u64,
    pub smoothness: Smoothness,
    pub responsiveness: Responsiveness,
}

/// One bake of ballet with default options.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BakeTime {
    pub frames: u64,
    pub stages: Stages,
    pub total_s: f64,
}

pub fn run(ctx: &Ctx) -> Result<GraphPart> {
    let mut subjects: Vec<(String, PathBuf)> =
        vec![("dan".into(), ctx.capture(Synth::new("dan", "paper"))?), ("roxanne".into(), ctx.capture(Synth::new("roxanne", "paper"))?)];
    if !ctx.quick {
        subjects.push(("ballet".into(), ctx.capture(Synth::new("ballet", "paper"))?));
    }
    let sydney = ctx.root.join("../shared/data/sydney");
    if sydney.join("character.toml").exists() {
        subjects.push(("sydney".into(), sydney));
    }
    let mut graphs = Vec::new();
    for (name, c) in &subjects {
        // The histogram method compares every pair of frames with an EMD: on ballet's 3301
        // frames that is hours, so ballet has the vertex method only.
        let methods: &[&str] = if name == "ballet" { &["vertex"] } else { &["vertex", "histogram"] };
        for &method in methods {
            let out = ctx.work.join(format!("baked/{name}-graph-{method}"));
            let b = ctx.bake(c, &out, &["--similarity", method, "--texture-levels", "64", "--jpeg-quality", "50"])?;
            let r = ctx.inspect(&out, None)?;
            let (sm, rs) = (r.graph.smoothness, r.graph.responsiveness);
            let (k1, dk) = (rs.k1_mean_frames, rs.default_mean_frames);
            println!(
                "graph {name} {method}: {:.2} s for {} frames; smoothness median {:.2} worst {:.2} (naive cut {:.2} / {:.2}; targets 2.0 / 4.0); responsiveness k=1 {k1:.1} frames, default k {dk:.1} ({:.0}% fewer; target 30% on dan)",
                b.stages.graph_s,
                b.frames,
                sm.median,
                sm.worst,
                sm.naive_median,
                sm.naive_worst,
                100.0 * (1.0 - dk / k1)
            );
            graphs.push(GraphRow {
                character: name.clone(),
                method: method.into(),
                graph_s: b.stages.graph_s,
                frames: b.frames,
                smoothness: sm,
                responsiveness: rs,
            });
        }
    }
    // Bake time against frames: ballet at a quarter, half and all of the paper's frames (5, 10
    // and 20% with --quick), default options, one run each.
    let sizes: &[Option<f32>] = if ctx.quick { &[Some(0.05), Some(0.1), Some(0.2)] } else { &[Some(0.25), Some(0.5), None] };
    let mut bake_time = Vec::new();
    for &fraction in sizes {
        let synth = Synth { frames_fraction: fraction, ..Synth::new("ballet", "paper") };
        let c = ctx.capture(synth)?;
        let b = ctx.bake(&c, &ctx.work.join("baked/ballet-bake-time"), &[])?;
        let s = b.stages;
        println!(
            "bake ballet paper{} ({} frames, one run): geometry {:.2} s, textures {:.2} s, graph {:.2} s, total {:.2} s (target < 300 s at paper scale)",
            fraction.map_or(String::new(), |f| format!(" x{f}")),
            b.frames,
            s.geometry_s,
            s.textures_s,
            s.graph_s,
            b.total_s
        );
        bake_time.push(BakeTime { frames: b.frames, stages: s, total_s: b.total_s });
    }
    Ok(GraphPart { graphs, bake_time_ballet: bake_time })
}
