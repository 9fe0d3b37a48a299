//! The sections part `web` measures alone: every engine, the player's download, three.js and its peer.

use super::*;

/// The report's section on every engine.
pub(super) fn engines(d: &mut Doc, _: &Path, r: &Results) -> Result<()> {
    let web = &r.web;
    if !web.engines.is_empty() {
        d.line("### In every engine");
        d.line("");
        d.line("Part `web`: each character cold in Chromium (headless, `--disable-gpu`, SwiftShader WebGL2; `chromium-no-av1` is the same Chromium with AV1 refused to the page, as a browser without AV1, which takes the H.264 variant), Firefox ESR and WebKitGTK's MiniBrowser (Safari's engine; both headful on Xvfb, WebGL2 in Mesa's llvmpipe), each behind the same modelled link (`tests/browser/link.mjs`: 8 Mbit/s shared by the responses, 50 ms to each first byte), over a scripted session (a motion button every 2-5 s from one seed). Frame rates are the page's on this 2-core machine with the engine drawing in software.");
        d.line("");
        let rows: Vec<Vec<String>> = web
            .engines
            .iter()
            .map(|e| match &e.error {
                Some(err) => vec![
                    format!("{} {}", e.engine, e.version.clone().unwrap_or_default()),
                    e.character.clone(),
                    format!("did not run: {err}"),
                ],
                None => vec![
                    format!("{} {}", e.engine, e.version.clone().unwrap_or_default()),
                    e.character.clone(),
                    format!("{} {}", e.texture_codec, e.codec_strings.first().cloned().unwrap_or_default()),
                    ms(e.ttff_ms),
                    format!("{} ({:.0} ms)", e.stalls, e.stall_ms),
                    format!("{:.1}", e.frames_per_s),
                    json(&e.texture_level_histogram),
                    format!("{:.1}%", e.top_level_share * 100.0),
                    format!("{:.2}", given(e.displayed_texture_psnr_db)),
                    format!("{}", e.page_errors.len()),
                ],
            })
            .collect();
        d.table(
            &[
                "engine",
                "character",
                "ladder taken",
                "first frame, ms",
                "stalls",
                "frames/s",
                "frames drawn by level",
                "top level",
                "displayed PSNR, dB",
                "page errors",
            ],
            &rows,
        );
        d.line("Targets: in Firefox and WebKit at least 95% of frames drawn at the top level, at least 38 dB displayed, no stall, no page error; Chromium no worse than before.");
        d.line("");
    }
    Ok(())
}

/// The report's section on the player's download, three.js and its peer.
pub(super) fn three(d: &mut Doc, _: &Path, r: &Results) -> Result<()> {
    let web = &r.web;
    let bytes = &web.player_download_bytes;
    d.line(format!("The player's own download (the page's modules, wasm and its JS, brotli): {} bytes without WebGPU (the renderer-less build drawn by the page's WebGL2 renderer), {} bytes with WebGPU (target: at most 700 KB).", bytes.webgl, bytes.webgpu));
    d.line("");
    if let Some(t) = &web.three {
        d.line("### In a three.js scene");
        d.line("");
        d.line(format!(
            "Part `web`: the three.js example (`three.html`: the page's own WebGLRenderer, light and shadows; three.js answered from the page's side, as a site that has it already). The adapter's download (`surfcast-three.js` and its modules, the renderer-less build's wasm and JS, brotli): {} bytes (target: at most 150 KB). {} alone, first frame on the page clock at 8 Mbit/s 50 ms over {} cold loads: {} ms median ({}-{}; target at most 1000 ms){}. Both characters together over a scripted {} s session at 8 Mbit/s:",
            bytes.core,
            t.character,
            t.ttff_8mbit_ms.runs.len(),
            ms(Some(t.ttff_8mbit_ms.median)),
            ms(Some(t.ttff_8mbit_ms.min)),
            ms(Some(t.ttff_8mbit_ms.max)),
            match (&t.three_evaluation_ms, &t.three_renderer_ms) {
                (Some(e), Some(r)) => format!(
                    ", of which the main thread spent on three.js's own start {} ms evaluating it and {} ms in `new WebGLRenderer` (medians)",
                    ms(Some(e.median)),
                    ms(Some(r.median))
                ),
                _ => String::new(),
            },
            t.pair.session_s
        ));
        d.line("");
        let rows: Vec<Vec<String>> = t
            .pair
            .rows
            .iter()
            .map(|r| {
                let (top, second) = level_shares(&r.texture_level_histogram);
                vec![
                    r.character.clone(),
                    ms(r.ttff_ms),
                    format!("{} ({:.0} ms)", r.stalls, r.stall_ms),
                    json(&r.texture_level_histogram),
                    format!("{top:.0}%"),
                    format!("{second:.0}%"),
                    format!("{:.2}", given(r.displayed_texture_psnr_db)),
                    mb(r.bytes as f64),
                ]
            })
            .collect();
        d.table(
            &[
                "character",
                "first frame, ms",
                "stalls",
                "frames drawn by level",
                "top level",
                "second or better",
                "displayed PSNR, dB",
                "MB fetched",
            ],
            &rows,
        );
        d.line("Target: no stall for either character.");
        d.line("");
    }
    if let Some(p) = &web.peer {
        d.line(format!(
            "{} (the real capture) against its three.js peer (one glb of every frame as a morph target of the first, the texture embedded, behind nginx with gzip, loaded whole by GLTFLoader; three.js part of its download, as the player is of the page's), first frame at 8 Mbit/s 50 ms over {} cold loads each: the page {} ms median ({}-{}), the peer {} ms ({}-{}): {:.2}x the peer's (target at most 0.5x).",
            p.character,
            p.ours.runs.len(),
            ms(Some(p.ours.median)),
            ms(Some(p.ours.min)),
            ms(Some(p.ours.max)),
            ms(Some(p.peer.median)),
            ms(Some(p.peer.min)),
            ms(Some(p.peer.max)),
            p.ours.median / p.peer.median
        ));
        d.line("");
    }
    Ok(())
}

/// The report's section on the page's steps to its first frame.
pub(super) fn steps(d: &mut Doc, _: &Path, r: &Results) -> Result<()> {
    let rows: Vec<&crate::web::WebRow> = r.web.rows.iter().filter(|x| !x.steps_8mbit_ms.is_empty()).collect();
    let Some(first) = rows.first() else { return Ok(()) };
    d.line("### Steps to the first frame in Chromium");
    d.line("");
    d.line("Part `web`: the page's own marks (`surfcast:*`) and the resource timings of the wasm, the manifest, the topology and the first chunks, ms on the page clock from navigation, medians over the cold loads at 8 Mbit/s 50 ms (`?character=NAME`, `--disable-gpu --use-angle=swiftshader`: the WebGL2 page).");
    d.line("");
    let mut order: Vec<(&String, f64)> = first.steps_8mbit_ms.iter().map(|(k, v)| (k, *v)).collect();
    order.sort_by(|a, b| a.1.total_cmp(&b.1));
    let head: Vec<&str> = std::iter::once("step").chain(rows.iter().map(|x| x.character.as_str())).collect();
    let table: Vec<Vec<String>> = order
        .iter()
        .map(|(step, _)| {
            std::iter::once(step.to_string())
                .chain(rows.iter().map(|x| x.steps_8mbit_ms.get(*step).map_or("-".into(), |v| format!("{v:.0}"))))
                .collect()
        })
        .collect();
    d.table(&head, &table);
    Ok(())
}
