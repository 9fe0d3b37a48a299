//! The section part `graph` measures: the motion graph.

use super::*;

/// The report's section on the motion graph.
pub(super) fn graph(d: &mut Doc, dir: &Path, r: &Results) -> Result<()> {
    let graph = &r.graph;
    // Motion graph.
    d.line("## Motion graph");
    d.line("");
    d.line("Part `graph`: each character baked with `--similarity vertex` and `--similarity histogram`; smoothness is the largest per-frame jump through a transition against the motions' own frame-to-frame motion (median and worst over transitions; a naive cut for comparison), responsiveness the mean frames from a request to the transition's start with one transition per edge (k = 1) and with the default k.");
    d.line("");
    let rows: Vec<Vec<String>> = graph
        .graphs
        .iter()
        .map(|g| {
            let (sm, rs) = (&g.smoothness, &g.responsiveness);
            let (k1, dk) = (rs.k1_mean_frames, rs.default_mean_frames);
            vec![
                g.character.clone(),
                g.method.clone(),
                format!("{:.2} s", g.graph_s),
                format!("{:.2} / {:.2}", sm.median, sm.worst),
                format!("{:.2} / {:.2}", sm.naive_median, sm.naive_worst),
                format!("{k1:.1}"),
                format!("{dk:.1}"),
                format!("{:.0}%", 100.0 * (1.0 - dk / k1)),
            ]
        })
        .collect();
    d.table(
        &[
            "character",
            "similarity",
            "graph time",
            "smoothness median / worst",
            "naive cut",
            "frames to respond, k = 1",
            "default k",
            "fewer",
        ],
        &rows,
    );
    let bt = &graph.bake_time_ballet;
    let rows: Vec<Vec<String>> = bt
        .iter()
        .map(|b| {
            vec![
                format!("{}", b.frames),
                format!("{:.1}", b.stages.geometry_s),
                format!("{:.1}", b.stages.textures_s),
                format!("{:.1}", b.stages.graph_s),
                format!("{:.1}", b.total_s),
            ]
        })
        .collect();
    d.line("Bake time against frames: ballet (paper scale, a share of each segment's frames with `surfcast synth --frames-fraction`), default options, one run each, seconds:");
    d.line("");
    d.table(&["frames", "geometry", "textures", "graph", "total"], &rows);
    let stage = |name: &str, pick: fn(&crate::figures::Stages) -> f64| -> Series {
        (name.into(), bt.iter().map(|b| (b.frames as f64, pick(&b.stages))).collect())
    };
    plot::lines(
        &dir.join("bake_time.png"),
        "Bake time against frames (ballet)",
        "frames",
        "seconds",
        &[
            ("total".into(), bt.iter().map(|b| (b.frames as f64, b.total_s)).collect()),
            stage("geometry", |s| s.geometry_s),
            stage("textures", |s| s.textures_s),
            stage("graph", |s| s.graph_s),
        ],
    )?;
    d.line("![bake time against frames](bake_time.png)");
    d.line("");
    Ok(())
}
