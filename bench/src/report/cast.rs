//! The section on the cast part `play` measures: four characters on one link.

use super::*;
use crate::cast::{CAST, CastShown, SHOWN_AT};

/// The report's section on several characters sharing one link.
pub(super) fn cast(d: &mut Doc, _: &Path, r: &Results) -> Result<()> {
    let rows = &r.play.cast;
    d.line("### A cast on one link");
    d.line("");
    if rows.is_empty() {
        d.line("Not measured: the cast needs sydney's capture (`../shared/data/sydney`), and `--quick` leaves it out.");
        d.line("");
        return Ok(());
    }
    let weights: Vec<String> = CAST.iter().map(|(c, w)| format!("{c}={w}")).collect();
    d.line(format!(
        "Part `play`: `surfcast play URL URL URL URL --view {} --sharing S --random {} --duration 120s --json`, the four characters on one modelled link with those shares of the view (sydney out of view). `arbitrated` is the page's link (one estimate, one order of fetches, a hidden character paused); the baselines know nothing of the view (every character plays): `independent` puts the four on one link each planning as if alone, `split` gives each a link of a quarter of the rate. The last run brings sydney into view ({SHOWN_AT} after the first frame, share 0.3).",
        weights.join(","),
        r.play.seed
    ));
    d.line("");
    let mut table = Vec::new();
    for row in rows {
        for c in &row.report.characters {
            let shown = c.shown.first().map_or("-".to_string(), CastShown::describe);
            let (top, psnr) = drawn(c.report.frames_played, c.top_pct(), c.report.displayed_texture_psnr_db);
            table.push(vec![
                format!("{}, {}", row.bandwidth, row.rtt),
                row.sharing.clone() + row.view_at.as_deref().map_or(String::new(), |v| format!(", {v} at {SHOWN_AT}")).as_str(),
                c.name.clone(),
                c.report.ttff_ms.map_or("-".into(), |t| format!("{t:.0}")),
                c.report.stalls.to_string(),
                top,
                psnr,
                format!("{:.2}", c.report.bytes.total as f64 / 1e6),
                c.fetches_after_first_chunk.to_string(),
                shown,
            ]);
        }
    }
    d.table(
        &[
            "link",
            "sharing",
            "character",
            "first frame, ms",
            "stalls",
            "top level",
            "displayed PSNR, dB",
            "MB",
            "fetches after the first chunk",
            "brought into view",
        ],
        &table,
    );
    d.line("Targets: at 8 Mbit/s (arbitrated) no stall in any, the largest on screen (dan) at least 95% of its frames at the top level, sydney no fetch after its first chunk; at 3 Mbit/s no stall in the three in view; sydney brought into view draws its top level within 1.5 s.");
    d.line("");
    web_cast(d, r);
    Ok(())
}

/// The top level's share and the displayed PSNR of a character's frames ("-" when it drew none).
fn drawn(frames: u64, top_pct: f64, psnr: Option<f64>) -> (String, String) {
    if frames == 0 {
        return ("-".into(), "-".into());
    }
    (format!("{top_pct:.1}%"), format!("{:.2}", given(psnr)))
}

/// Part `web`'s cast: the four in three.html in Chromium.
fn web_cast(d: &mut Doc, r: &Results) {
    let Some(c) = &r.web.cast else { return };
    let alone = r.web.three.as_ref().map(|t| (t.character.clone(), t.ttff_8mbit_ms.median));
    d.line(format!(
        "Part `web`: the same four in `three.html?characters={}&behind={}` (headless Chromium, `--disable-gpu --use-angle=swiftshader`, CDP throttling at 8 Mbit/s 50 ms, cold cache), first frames over {} cold loads, then a scripted {} s session (a motion for one of those in view every 2-5 s).",
        c.characters.join(","),
        c.behind,
        c.first_frames_ms.len(),
        c.session_s
    ));
    d.line("");
    let mut rows = Vec::new();
    for (i, s) in c.session.iter().enumerate() {
        let mut firsts: Vec<f64> = c.first_frames_ms.iter().filter_map(|l| l.get(i).copied().flatten()).collect();
        firsts.sort_by(f64::total_cmp);
        let median = firsts.get(firsts.len() / 2).copied();
        let ratio = match (&alone, median) {
            (Some((_, a)), Some(m)) if *a > 0.0 => format!("{:.2}x", m / a),
            _ => "-".into(),
        };
        let (top, psnr) = drawn(s.frames_played, level_shares(&s.texture_level_histogram).0, s.displayed_texture_psnr_db);
        rows.push(vec![
            s.character.clone(),
            format!("{:.2}", s.weight),
            median.map_or("never drawn".into(), |m| format!("{m:.0}")),
            ratio,
            s.stalls.to_string(),
            top,
            psnr,
            s.requests.to_string(),
            s.fetches_after_first_chunk.to_string(),
        ]);
    }
    let single = alone.as_ref().map_or("a single character".to_string(), |(name, t)| format!("{name} alone in three.html, {t:.0} ms"));
    d.table(
        &[
            "character",
            "share of the view at the end",
            "first frame, median ms",
            &format!("against {single}"),
            "stalls",
            "top level",
            "displayed PSNR, dB",
            "requests",
            "after the first chunk",
        ],
        &rows,
    );
    d.line(format!(
        "Page memory (JS heap plus wasm) at the end of the session: {:.1} MB for the four against {:.1} MB for {} alone over the same session: {:.2}x. Targets: no stall in the three in view; the one behind the camera no request after its first chunk; first frames within 1.3x of a single character's; page memory at most 1.5x {}'s alone.",
        c.page_memory_bytes / 1e6,
        c.alone.page_memory_bytes / 1e6,
        c.alone.character,
        c.page_memory_bytes / c.alone.page_memory_bytes.max(1.0),
        c.alone.character
    ));
    d.line("");
}
