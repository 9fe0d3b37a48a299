//! The sections part `play` measures (with `web`'s Chromium rows beside them): Table 1, streaming, the texture quality drawn, the buffer.

use super::*;

/// The report's section on The paper's Table 1.
pub(super) fn table1(d: &mut Doc, _: &Path, r: &Results) -> Result<()> {
    let play = &r.play;
    let web = &r.web;
    let play_row = |c: &str, bw: &str, policy: &str| play.row(c, bw, policy).map(|x| &x.report);
    let web_row = |c: &str| web.rows.iter().find(|x| x.character == c);
    // Table 1.
    d.line("## Against the paper's Table 1");
    d.line("");
    d.line("Parts `play` and `web`. The characters are surfcast's synthetic ones at the paper's scale (its motions, frames and triangles); the paper's own figures are quoted as it gives them for its client, which downloaded everything before the first frame.");
    d.line("");
    let chars = characters(play);
    let mut rows = Vec::new();
    let paper_load = |c: &str| if c == "ballet" { "over 120 s" } else { "30-60 s" };
    let paper_data = |c: &str| if c == "ballet" { "305 MB" } else { "39-51 MB" };
    for c in &chars {
        let i = &play.characters[*c];
        let b = &i.bytes;
        let tex: f64 = b.textures.values().map(|&v| v as f64).sum();
        let s8 = play_row(c, "8mbit", "stream");
        let w = web_row(c);
        let mem = match (s8, w) {
            (Some(s), Some(w)) => format!(
                "{} MB of chunks held (headless, 8 Mbit/s); browser: {} MB JS heap + {} MB wasm",
                mb(s.peak_cache_bytes as f64),
                mb(given(w.js_heap_bytes)),
                mb(given(w.wasm_memory_bytes))
            ),
            (Some(s), None) => format!("{} MB of chunks held", mb(s.peak_cache_bytes as f64)),
            _ => "not measured".into(),
        };
        let load = match (s8, w) {
            (Some(s), Some(w)) => format!(
                "{} ms headless; {} ms in Chromium (median of {} cold loads, {}-{})",
                ms(s.ttff_ms),
                ms(Some(w.ttff_8mbit_ms.median)),
                w.ttff_8mbit_ms.runs.len(),
                ms(Some(w.ttff_8mbit_ms.min)),
                ms(Some(w.ttff_8mbit_ms.max))
            ),
            (Some(s), None) => format!("{} ms headless", ms(s.ttff_ms)),
            _ => "not measured".into(),
        };
        rows.push(vec![
            c.to_string(),
            format!("{}", i.motions.len()),
            format!("{}", i.frames),
            format!("{}", i.triangles),
            format!(
                "{} geometry + {} textures (all levels) = {} MB; paper: {}",
                mb(b.geometry as f64),
                mb(tex),
                mb(b.total as f64),
                paper_data(c)
            ),
            format!("{mem}; paper: 220 MB to 1.7 GB"),
            format!("first frame {load} at 8 Mbit/s, 50 ms; paper: {}", paper_load(c)),
        ]);
    }
    d.table(&["character", "motions", "frames", "triangles", "processed data", "runtime memory", "load time"], &rows);
    Ok(())
}

/// The report's section on streaming.
pub(super) fn streaming(d: &mut Doc, _: &Path, r: &Results) -> Result<()> {
    let play = &r.play;
    let web = &r.web;
    let play_row = |c: &str, bw: &str, policy: &str| play.row(c, bw, policy).map(|x| &x.report);
    let web_row = |c: &str| web.rows.iter().find(|x| x.character == c);
    let chars = characters(play);
    // Streaming.
    d.line("## Streaming");
    d.line("");
    d.line(format!("Part `play`: `surfcast play URL --bandwidth B --rtt R --random {} --duration 120s --policy P --json` over `surfcast serve`, on a virtual clock (deterministic: one run each). Part `web`: headless Chromium ({}; `--disable-gpu --use-angle=swiftshader`: no WebGPU, so the page draws with its own WebGL2 renderer in SwiftShader), CDP throttling, cold cache; time to first frame over cold loads (median, min-max), stalls over a scripted {} s session at 8 Mbit/s.", play.seed, web.browser, web.session_s));
    d.line("");
    let mut rows = Vec::new();
    for c in &chars {
        for (bw, rtt) in [("8mbit", "50 ms"), ("50mbit", "20 ms")] {
            let (Some(s), Some(a)) = (play_row(c, bw, "stream"), play_row(c, bw, "download-all")) else { continue };
            let set = play.characters[*c].bytes.total as f64;
            let w = web_row(c);
            let browser = w.map_or("-".into(), |w| {
                let t = if bw == "8mbit" { &w.ttff_8mbit_ms } else { &w.ttff_50mbit_ms };
                format!("{} ({}-{})", ms(Some(t.median)), ms(Some(t.min)), ms(Some(t.max)))
            });
            let browser_all =
                w.and_then(|w| w.download_all.as_ref()?.get(bw)?.ttff_ms).map_or("-".into(), |x| format!("{:.1} s", x / 1000.0));
            let stalls = if bw == "8mbit" { w.map_or("-".into(), |w| format!("{}", w.stalls)) } else { "-".into() };
            let (s_ttff, a_ttff) = (given(s.ttff_ms), given(a.ttff_ms));
            rows.push(vec![
                c.to_string(),
                format!("{bw}, {rtt}"),
                ms(s.ttff_ms),
                format!("{:.1} s", a_ttff / 1000.0),
                format!("{:.0}x", a_ttff / s_ttff),
                format!("{}", s.stalls),
                browser,
                browser_all,
                stalls,
                format!("{} of {} ({:.0}%)", mb(s.bytes.total as f64), mb(set), 100.0 * s.bytes.total as f64 / set),
                format!("{:.0} / {:.0}", s.transition_latency_ms.mean, s.ideal_transition_latency_ms.mean),
            ]);
        }
    }
    d.table(
        &[
            "character",
            "link",
            "headless first frame, ms",
            "download-all",
            "sooner",
            "headless stalls",
            "Chromium first frame, ms",
            "Chromium download-all",
            "Chromium stalls",
            "MB fetched of the set (120 s)",
            "transition latency mean / ideal, ms",
        ],
        &rows,
    );
    d.line("Targets: first frame at most 1000 ms headless and 1500 ms in Chromium (player download included) at 8 Mbit/s; no stalls. Chromium's download-all is measured for the characters the part names (ballet's whole set would take minutes at 8 Mbit/s; its headless figure stands).");
    d.line("");
    d.line(format!(
        "{} in Chromium at 8 Mbit/s 50 ms over plain HTTP/1.1 and over HTTPS + HTTP/2 (the same server, site and seeded session):",
        web.protocols.character
    ));
    d.line("");
    let rows: Vec<Vec<String>> = web
        .protocols
        .rows
        .iter()
        .map(|r| {
            let t = &r.ttff_8mbit_ms;
            vec![
                r.way.clone(),
                r.next_hop_protocols.join(", "),
                format!("{:.0} ({:.0}-{:.0})", t.median, t.min, t.max),
                format!("{} ({:.0} ms)", r.stalls, r.stall_ms),
                format!("{:.1}%", r.top_level_share * 100.0),
            ]
        })
        .collect();
    d.table(&["way", "protocol seen", "first frame, ms median (min-max)", "stalls", "top level"], &rows);
    Ok(())
}

/// The report's section on the texture levels drawn and their displayed quality.
pub(super) fn quality(d: &mut Doc, _: &Path, r: &Results) -> Result<()> {
    let play = &r.play;
    let web = &r.web;
    let web_row = |c: &str| web.rows.iter().find(|x| x.character == c);
    let chars = characters(play);
    // What a visitor sees: the texture levels drawn and their displayed quality.
    d.line("### Texture quality drawn");
    d.line("");
    d.line("Frames drawn by texture level (best first) and the mean displayed PSNR (each level's `psnr_db` from the manifest: its images scaled up to the capture's size against the capture), over the same seeded 120 s sessions (headless, the AV1 ladder; at 8 and 50 Mbit/s also the H.264 ladder, as a browser with WebCodecs but without AV1 plays it, and the JPEG fallback, as one without WebCodecs does) and the scripted Chromium session at 8 Mbit/s (part `web`). dan-cameras is the capture-like dan: its textures extracted from 8 cameras with sensor noise and a per-frame calibration error.");
    d.line("");
    let mut rows = Vec::new();
    let with_cameras: Vec<&str> =
        chars.iter().copied().chain(play.rows.iter().any(|x| x.character == "dan-cameras").then_some("dan-cameras")).collect();
    for c in &with_cameras {
        // One row: a session (headless or the page's stats), on a link, by a player.
        let quality_row = |link: String, player: &str, r: Drawn| {
            let (top, second) = level_shares(r.histogram);
            vec![
                c.to_string(),
                link,
                player.into(),
                json(&r.histogram),
                format!("{top:.0}%"),
                format!("{second:.0}%"),
                format!("{:.2}", given(r.psnr_db)),
                format!("{}", r.stalls),
            ]
        };
        for (row, ladder) in
            play.rows.iter().filter(|x| x.character == *c).filter_map(|x| Some((x, crate::play::streamed_ladder(&x.policy)?)))
        {
            let link = format!("{}, {}", row.bandwidth, row.rtt);
            let player = match ladder {
                "h264" => "headless, H.264 ladder",
                "jpeg" => "headless, JPEG ladder",
                _ => "headless",
            };
            rows.push(quality_row(link, player, (&row.report).into()));
        }
        if let Some(w) = web_row(c) {
            rows.push(quality_row("8mbit, 50ms".into(), "Chromium", w.into()));
        }
    }
    d.table(
        &["character", "link", "player", "frames drawn by level", "top level", "second or better", "displayed PSNR, dB", "stalls"],
        &rows,
    );
    d.line("Targets: at 20 Mbit/s dan and roxanne at least 90% at the top level and ballet 90% at the second or better; at 8 Mbit/s dan and roxanne 90% at the second or better and 50% at the top; no stalls on any link.");
    d.line("");
    Ok(())
}

/// The report's section on the buffer over a session (plot).
pub(super) fn buffered(d: &mut Doc, dir: &Path, r: &Results) -> Result<()> {
    let play = &r.play;
    let web = &r.web;
    let web_row = |c: &str| web.rows.iter().find(|x| x.character == c);
    let chars = characters(play);
    let mut series: Vec<Series> = Vec::new();
    for c in &chars {
        if let Some(row) = play.row(c, "8mbit", "stream") {
            let t0 = row.buffered.first().map_or(0.0, |p| p.0);
            series.push((format!("{c} (headless)"), row.buffered.iter().map(|p| (p.0 - t0, p.1)).collect()));
        }
        if let Some(w) = web_row(c) {
            series.push((format!("{c} (Chromium)"), w.buffered_s_series.clone()));
        }
    }
    plot::lines(
        &dir.join("buffered.png"),
        "Seconds of playback in hand, 8 Mbit/s 50 ms, seeded random sessions",
        "seconds since the first frame",
        "buffered seconds",
        &series,
    )?;
    d.line("![buffered seconds over a session](buffered.png)");
    d.line("");
    Ok(())
}
