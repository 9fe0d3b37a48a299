// `cargo xtask bench web`, per engine: the page in Chromium, Firefox ESR and WebKitGTK side by
// side, each behind the same modelled link (link.mjs: 8 Mbit/s shared, 50 ms to each response's
// first byte, as CDP's throttling does for Chromium alone), each character cold (a fresh
// browser), over a scripted session of SESSION_SECONDS (default 20; a motion button every 2-5 s,
// from a seed). Runs under xvfb-run (Firefox and WebKit are headful).
// Usage: xvfb-run -a node bench-engines.mjs SITE_URL OUT.json NAME...
import { writeFileSync } from 'node:fs';

import { chromium, chromiumWithoutAv1, firefox, webkit, waitFor } from './drivers.mjs';
import { startLink } from './link.mjs';

const [site, out, ...names] = process.argv.slice(2);
const seconds = Number(process.env.SESSION_SECONDS || 20);
const engines = (process.env.ENGINES || 'chromium,firefox,webkit').split(',');
// `chromium-no-av1`: Chromium as a browser without AV1 (ENGINES=...,chromium-no-av1).
const starts = { chromium, firefox, webkit, 'chromium-no-av1': chromiumWithoutAv1 };
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

const figures = () => {
  const s = window.surfcast.stats();
  return {
    ttff_ms: s.ttff_ms,
    stalls: s.stalls,
    stall_ms: s.stall_ms,
    frames_played: s.frames_played,
    texture_codec: s.texture_codec,
    codec_strings: window.surfcast.graph.levels.map((l) => l.codec_string),
    texture_level_histogram: s.texture_level_histogram,
    displayed_texture_psnr_db: s.displayed_texture_psnr_db,
    bytes: s.bytes.total,
    backend: s.backend,
  };
};

const rows = [];
for (const engineName of engines) {
  for (const name of names) {
    const link = await startLink(site, { latency: 50, bytesPerS: 1e6 });
    const engine = await starts[engineName]();
    try {
      await engine.goto(`${link.url}/?character=${name}`);
      const started = await waitFor(engine, () => window.surfcast && window.surfcast.stats().ttff_ms !== null, 120000);
      if (!started) throw new Error(`${name}: no first frame in 120 s`);
      const at = Date.now();
      let state = 42;
      const rand = () => { state = (state * 1103515245 + 12345) % 2147483648; return state / 2147483648; };
      let clicks = 0;
      while (Date.now() - at < seconds * 1000) {
        await sleep(Math.min(2000 + 3000 * rand(), Math.max(0, seconds * 1000 - (Date.now() - at))));
        const clicked = await engine.run((r) => {
          const enabled = [...document.querySelectorAll('#motions button')].filter((b) => !b.disabled);
          if (!enabled.length) return false;
          enabled[Math.floor(r * enabled.length)].click();
          return true;
        }, rand());
        if (clicked) clicks++;
      }
      const elapsed = (Date.now() - at) / 1000;
      const f = await engine.run(figures);
      const drawn = f.texture_level_histogram.reduce((a, b) => a + b, 0);
      const row = {
        engine: engineName,
        version: engine.version,
        character: name,
        session_s: seconds,
        clicks,
        frames_per_s: f.frames_played / elapsed,
        top_level_share: drawn ? f.texture_level_histogram[0] / drawn : 0,
        page_errors: engine.errors.slice(),
        ...f,
      };
      rows.push(row);
      console.log(`${engineName} ${engine.version} ${name}: first frame ${row.ttff_ms.toFixed(0)} ms, ${row.stalls} stalls (${row.stall_ms.toFixed(0)} ms) in ${seconds} s, ${row.frames_per_s.toFixed(1)} frames/s, ${row.texture_codec} ${row.codec_strings[0]}, top level ${(100 * row.top_level_share).toFixed(1)}% (levels ${JSON.stringify(row.texture_level_histogram)}), displayed ${row.displayed_texture_psnr_db?.toFixed(2)} dB, ${(row.bytes / 1e6).toFixed(2)} MB, ${row.page_errors.length} page errors`);
    } catch (e) {
      rows.push({ engine: engineName, version: engine.version, character: name, error: String(e && e.message || e) });
      console.log(`${engineName} ${name}: ${e && e.message || e}`);
    } finally {
      await engine.close().catch(() => {});
      await link.close();
    }
  }
}
writeFileSync(out, JSON.stringify(rows, null, 2));
