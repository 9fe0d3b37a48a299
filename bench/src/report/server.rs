//! The sections parts `server` and `scale-out` measure.

use super::*;

/// The report's section on the server.
pub(super) fn server(d: &mut Doc, dir: &Path, r: &Results) -> Result<()> {
    let server = &r.server;
    // Server.
    d.line("## Server");
    d.line("");
    d.line(format!(
        "Part `server`: `surfcast serve` and nginx {} on the same 64 MiB file, 64 KiB ranges over 64 connections in three ways (over TLS with HTTP/2 by {}, one request in flight per connection and one range per run; over TLS with HTTP/1.1 and plain HTTP/1.1 by `wrk -t2 -c64`, random ranges), {} alternating rounds of {} s each per way (each server's medians, and the median of the rounds' ratios), then a {} s soak of surfcast alone over TLS and HTTP/2.",
        server.nginx_version, server.h2load_version, server.rounds, server.round_seconds, server.soak_seconds
    ));
    d.line("");
    let mut rows = Vec::new();
    for m in &server.modes {
        let (s, n) = (&m.surfcast, &m.nginx);
        for (who, x) in [("surfcast", s), ("nginx", n)] {
            rows.push(vec![
                m.name.clone(),
                who.into(),
                format!("{:.0}", x.rps),
                format!("{:.2}", x.p99_ms),
                format!("{:.1}", x.cpu_us_per_request),
            ]);
        }
        rows.push(vec![
            m.name.clone(),
            "ratio (median of the rounds')".into(),
            format!("{:.2}x", m.round_ratio(|r| r.rps)),
            format!("{:.2}x", m.round_ratio(|r| r.p99_ms)),
            format!("{:.2}x", m.round_ratio(|r| r.cpu_us_per_request)),
        ]);
    }
    d.table(&["way", "server", "requests/s", "p99, ms", "CPU per request, us"], &rows);
    d.line("Targets: requests/s at least nginx's in every way, p99 at most nginx's over TLS, and plain HTTP/1.1's CPU per request at most 1.2x nginx's. surfcast answers plain HTTP/1.1 file requests with sendfile (`server/src/h1.rs`); over TLS hyper serves them, reading the file through a buffer.");
    d.line("");
    let fifo = &server.fifo;
    d.line(format!(
        "The FIFO case: while two requests ask for a FIFO under the root, the slowest of 50 requests for the page took {:.1} ms (target under 100 ms); SIGTERM to exit {:.0} ms with `--shutdown-timeout {}`.",
        fifo.worst_ms, fifo.sigterm_exit_ms, fifo.shutdown_timeout_s
    ));
    d.line("");
    let step = f64::from(server.soak_sample_seconds);
    let mem: Vec<(f64, f64)> = server.soak_rss_kib.iter().enumerate().map(|(i, &v)| ((i + 1) as f64 * step, v as f64 / 1024.0)).collect();
    plot::lines(
        &dir.join("server_memory.png"),
        "surfcast serve: resident size under load",
        "seconds of load (soak)",
        "MiB resident",
        &[("surfcast serve".into(), mem)],
    )?;
    d.line(format!("Resident size under load: spread {:.1}% (target at most 10%).", server.rss_spread_percent));
    d.line("");
    d.line("![resident size over time](server_memory.png)");
    d.line("");
    Ok(())
}

/// The report's section on scale-out.
pub(super) fn scale_out(d: &mut Doc, _: &Path, r: &Results) -> Result<()> {
    let scale = &r.scale_out;
    // Scale-out.
    d.line("## Scale-out");
    d.line("");
    d.line("A baked character is a folder of immutable static files (content-addressed packs and topology) plus one small `manifest.bin`, so a deployment grows past one machine by putting the site folder behind a CDN or in an object store; `surfcast serve` is one origin among others. What the origin (or the CDN's rules) must send:");
    d.line("");
    d.line("- byte ranges (`Accept-Ranges: bytes`, `206` with `Content-Range`), single ranges only;");
    d.line("- `Cache-Control: public, max-age=31536000, immutable` for files with a 16-hex-digit hash in their name, and `no-cache` (revalidate with the ETag) for `manifest.bin` and the page;");
    d.line("- CORS for players on other sites: `Access-Control-Allow-Origin` (`*` or the embedding origins) and `Access-Control-Expose-Headers: Content-Range, Content-Length, ETag, Accept-Ranges`; a single-range `Range` header is CORS-safelisted, so no preflight is needed;");
    d.line("- `application/wasm` for the player's wasm (streaming compilation), and the precompressed `.gz` (or `.br`) siblings `cargo xtask dist` writes.");
    d.line("");
    d.line("Part `scale-out` serves the same site folder from a plain nginx with this server block and plays the same seeded sessions headless from it and from `surfcast serve` (8 Mbit/s, 50 ms, 60 s):");
    d.line("");
    d.line("```nginx");
    d.line(&scale.nginx_server_block);
    d.line("```");
    d.line("");
    let rows: Vec<Vec<String>> = scale
        .rows
        .iter()
        .map(|x| {
            let (a, b) = (&x.surfcast, &x.nginx);
            vec![
                x.character.clone(),
                format!("{} / {}", ms(a.ttff_ms), ms(b.ttff_ms)),
                format!("{} / {}", a.stalls, b.stalls),
                format!("{} / {}", a.frames_played, b.frames_played),
                format!("{} / {}", mb(a.bytes.total as f64), mb(b.bytes.total as f64)),
                if x.same { "yes".into() } else { "no".into() },
            ]
        })
        .collect();
    d.table(&["character", "first frame, ms (surfcast / nginx)", "stalls", "frames played", "MB fetched", "the same session"], &rows);
    d.line("The page itself also runs from a plain static host (no `/api/characters`): `cargo xtask test` checks it in Chromium against a bare range-serving static server.");
    Ok(())
}
