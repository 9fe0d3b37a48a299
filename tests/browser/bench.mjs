// `cargo xtask bench web`: the web player in headless Chromium, cold cache, CDP throttling.
// Per character: the time to first frame over cold loads at 8 Mbit/s 50 ms (COLD_LOADS, default
// 5, plus the session's own: median, min, max) and at 50 Mbit/s 20 ms (3 loads); a scripted
// session at 8 Mbit/s (SESSION_SECONDS, default 60; a motion button every 2-5 s, from a seed)
// with the player's own figures; the paper's client (?policy=download-all) for the characters
// named in DOWNLOAD_ALL (default dan,roxanne: ballet's 520 MB would take 9 minutes at 8 Mbit/s);
// and geometry decoding speed in this browser's wasm. With HTTPS_SITE (the same site over TLS and
// HTTP/2), the first character's cold loads and session are run again over both, side by side:
// plain HTTP/1.1 against HTTPS + HTTP/2, written to OUT-protocols.json. With THREE (two names,
// comma-separated), the three.js example (three.html): the first character alone over cold
// loads at 8 Mbit/s 50 ms, and both together over a scripted session, written to OUT-three.json;
// three.js itself is served from the page's side (it is the site's, not the player's download).
// With CAST (and THREE), several characters in three.html on one link (BEHIND: those placed
// behind the camera), against CAST_ALONE alone, written to OUT-cast.json.
// With PEER (the three.js peer's page, peer.mjs) and PEER_CHARACTER, the character's first frame
// in the page against the peer's over cold loads, both at 8 Mbit/s 50 ms, written to
// OUT-peer.json.
// Usage: node bench.mjs SITE_URL OUT.json NAME...
import { writeFileSync } from 'node:fs';

import { launch } from './chromium.mjs';
const [site, out, ...names] = process.argv.slice(2);
const seconds = Number(process.env.SESSION_SECONDS || 60);
const loads = Number(process.env.COLD_LOADS || 5);
const downloadAll = (process.env.DOWNLOAD_ALL ?? 'dan,roxanne').split(',').filter(Boolean);
const browser = await launch('webgl', ['--enable-precise-memory-info']);
const links = { '8mbit': { latency: 50, bytes: 1e6 }, '50mbit': { latency: 20, bytes: 6.25e6 } };
const median = (v) => { const s = [...v].sort((a, b) => a - b); return s[s.length >> 1]; };
const spread = (v) => ({ median: median(v), min: Math.min(...v), max: Math.max(...v), runs: v });

/** A fresh context's page at `url`, throttled to `link` with the cache off; `prepare(context)`
 * runs before the page opens (routes and the like). */
async function openPage(url, link, prepare) {
  // The HTTPS site's certificate is made for the benchmark: its error is ignored.
  const context = await browser.newContext({ viewport: { width: 1280, height: 800 }, ignoreHTTPSErrors: true });
  if (prepare) await prepare(context);
  const page = await context.newPage();
  if (link) {
    const cdp = await context.newCDPSession(page);
    await cdp.send('Network.enable');
    await cdp.send('Network.setCacheDisabled', { cacheDisabled: true });
    await cdp.send('Network.emulateNetworkConditions', { offline: false, latency: links[link].latency, downloadThroughput: links[link].bytes, uploadThroughput: links[link].bytes });
  }
  await page.goto(url);
  return { context, page };
}

async function coldTtff(name, link, policy = 'stream', base = site) {
  const { context, page } = await openPage(`${base}/?character=${name}&policy=${policy}`, link);
  await page.waitForFunction(() => window.surfcast && window.surfcast.stats().ttff_ms !== null, null, { timeout: 900000, polling: 100 });
  const s = await page.evaluate(() => { const s = window.surfcast.stats(); return { ttff_ms: s.ttff_ms, bytes: s.bytes.total, js_heap_bytes: s.js_heap_bytes, wasm_memory_bytes: s.wasm_memory_bytes }; });
  s.steps = await page.evaluate(steps);
  await context.close();
  return s;
}

/** The page's steps to its first frame (page clock, ms): its own marks, and when the wasm, the
 * manifest, the topology and the first chunks were in (their resource timings). */
function steps() {
  const out = {};
  for (const m of performance.getEntriesByType('mark')) if (m.name.startsWith('surfcast:') && !(m.name in out)) out[m.name] = m.startTime;
  const res = performance.getEntriesByType('resource');
  const end = (test) => { const e = res.filter((r) => test(r.name)).map((r) => r.responseEnd); return e.length ? Math.min(...e) : null; };
  out['wasm in'] = end((n) => n.endsWith('_bg.wasm'));
  out['manifest in'] = end((n) => n.endsWith('/manifest.bin'));
  out['topology in'] = end((n) => n.includes('/topology'));
  const chunks = res.filter((r) => r.name.endsWith('.pack'));
  out['first chunks asked'] = chunks.length ? Math.min(...chunks.map((r) => r.startTime)) : null;
  // The geometry's and the texture's first responses, both in.
  const first = (kind) => chunks.filter((r) => r.name.includes(kind)).map((r) => r.responseEnd)[0] ?? null;
  const g = first('/geometry');
  const t = first('/texture');
  out['first chunks in'] = g !== null && t !== null ? Math.max(g, t) : null;
  return out;
}

/** Per step, its median over runs (`runs`: steps() of each). */
function stepMedians(runs) {
  const keys = [...new Set(runs.flatMap((r) => Object.keys(r)))];
  return Object.fromEntries(keys.map((k) => [k, median(runs.map((r) => r[k]).filter((v) => v !== null && v !== undefined))]).filter(([, v]) => v !== undefined).sort((a, b) => a[1] - b[1]));
}

/** A scripted session of `seconds` at 8 Mbit/s on `base`: a motion button every 2-5 s, from a
 * fixed seed. The page stays open for more measurements. */
async function session(name, base) {
  const { context, page } = await openPage(`${base}/?character=${name}`, '8mbit');
  await page.waitForFunction(() => window.surfcast && window.surfcast.stats().ttff_ms !== null, null, { timeout: 120000 });
  let state = 42;
  const rand = () => { state = (state * 1103515245 + 12345) % 2147483648; return state / 2147483648; };
  const startedAt = Date.now();
  const clicks = [];
  const buffered = [];
  let nextSample = 0;
  while (Date.now() - startedAt < seconds * 1000) {
    const wait = 2000 + 3000 * rand();
    const until = Date.now() + wait;
    while (Date.now() < until) {
      if (Date.now() - startedAt >= nextSample * 1000) {
        buffered.push([nextSample, await page.evaluate(() => window.surfcast.stats().buffered_s)]);
        nextSample += 1;
      }
      await page.waitForTimeout(Math.min(250, Math.max(1, until - Date.now())));
    }
    const enabled = await page.$$eval('#motions button', (bs) => bs.map((b, i) => (b.disabled ? -1 : i)).filter((i) => i >= 0));
    if (enabled.length === 0) continue;
    const pick = enabled[Math.floor(rand() * enabled.length)];
    await page.click(`#motions button[data-motion="${pick}"]`);
    clicks.push(pick);
  }
  return { context, page, clicks, buffered };
}

const rows = [];
for (const name of names) {
  const ttff8 = [];
  const steps8 = [];
  for (let i = 0; i < loads; i++) {
    const cold = await coldTtff(name, '8mbit');
    ttff8.push(cold.ttff_ms);
    steps8.push(cold.steps);
  }
  const ttff50 = [];
  for (let i = 0; i < 3; i++) ttff50.push((await coldTtff(name, '50mbit')).ttff_ms);

  // The session.
  const { context, page, clicks, buffered } = await session(name, site);
  // The session's figures first: the measurements below hold or load the page.
  const s = await page.evaluate(() => { const s = window.surfcast.stats(); s.requests_made = s.fetch_log.filter((f) => f.event === 'start').length; delete s.fetch_log; s.playback_log = s.playback_log.length; return s; });
  // AV1 decoding speed (WebCodecs, the chunk of frame 0 of the default motion at the top
  // level) in the playing page, then on a worker while it plays, without and with the ImageBitmap
  // made of each frame (probes.js, loaded into the page for the measurement).
  const probe = (codec, how) => page.evaluate(async ([n, c, h]) => (await import('/probes/probes.js')).decodeRate(n, c, 2000, h), [name, codec, how]);
  const av1 = await probe('av1', {});
  const av1Worker = await probe('av1', { worker: true });
  const av1WorkerBitmaps = await probe('av1', { worker: true, bitmaps: true });
  // The decoder alone: the same on a blank page of the site, no player; and the geometry's
  // decoding speed in this browser's wasm (no throttling).
  const blank = await context.newPage();
  await blank.goto(`${site}/probes/`);
  const alone = (how) => blank.evaluate(async ([n, h]) => (await import('/probes/probes.js')).decodeRate(n, 'av1', 2000, h), [name, how]);
  const av1Alone = await alone({});
  const av1AloneBitmaps = await alone({ bitmaps: true });
  s.decode_frames_per_s = await blank.evaluate(async (n) => (await import('/probes/probes.js')).geometryRate(n), name);
  await context.close();
  s.character = name;
  s.av1_decode = av1;
  s.av1_decode_alone = av1Alone;
  s.av1_decode_alone_bitmaps = av1AloneBitmaps;
  s.av1_decode_worker = av1Worker;
  s.av1_decode_worker_bitmaps = av1WorkerBitmaps;
  s.session_ttff_ms = s.ttff_ms;
  s.ttff_8mbit_ms = spread([...ttff8, s.session_ttff_ms]);
  s.ttff_50mbit_ms = spread(ttff50);
  s.steps_8mbit_ms = stepMedians(steps8);
  s.ttff_ms = s.ttff_8mbit_ms.median;
  s.clicks = clicks.length;
  s.buffered_s_series = buffered;
  if (downloadAll.includes(name)) {
    s.download_all = {};
    for (const link of ['8mbit', '50mbit']) {
      const d = await coldTtff(name, link, 'download-all');
      delete d.steps;
      s.download_all[link] = d;
    }
  }
  rows.push(s);
  const t8 = s.ttff_8mbit_ms;
  console.log(`${name}: first frame at 8 Mbit/s median ${t8.median.toFixed(0)} ms of ${t8.runs.length} cold loads (min ${t8.min.toFixed(0)}, max ${t8.max.toFixed(0)}), at 50 Mbit/s ${s.ttff_50mbit_ms.median.toFixed(0)} ms; ${s.stalls} stalls (${s.stall_ms.toFixed(0)} ms; ${s.image_stalls} of them waiting for images; ${s.stale_frames} frames drawn with an earlier frame's images, ${s.neighbour_image_frames} with a neighbouring frame's; ${(s.skipped_ms / 1000).toFixed(1)} s skipped unplayed) in ${seconds} s, ${s.frames_played} frames, player work per frame median ${s.frame_ms_median?.toFixed(2)} ms, JS heap ${(s.js_heap_bytes / 1e6).toFixed(1)} MB + wasm ${(s.wasm_memory_bytes / 1e6).toFixed(1)} MB, cache peak ${(s.peak_cache_bytes / 1e6).toFixed(1)} MB, levels drawn ${JSON.stringify(s.texture_level_histogram)} (displayed PSNR ${s.displayed_texture_psnr_db?.toFixed(2) ?? '-'} dB), ${clicks.length} clicks, decode ${s.decode_frames_per_s.toFixed(0)} frames/s in wasm, textures ${s.texture_codec}${av1 ? ` (AV1 ${av1.width}: ${av1.frames_per_s.toFixed(0)} frames/s decoded in the playing page, ${av1Alone.frames_per_s.toFixed(0)} alone, ${av1AloneBitmaps.frames_per_s.toFixed(0)} alone with ImageBitmaps, ${av1Worker.frames_per_s.toFixed(0)} in a worker while playing, ${av1WorkerBitmaps.frames_per_s.toFixed(0)} with ImageBitmaps)` : ''}, video ${JSON.stringify(s.video)}${s.download_all ? `; download-all first frame ${(s.download_all['8mbit'].ttff_ms / 1000).toFixed(1)} s at 8 Mbit/s, ${(s.download_all['50mbit'].ttff_ms / 1000).toFixed(1)} s at 50 Mbit/s` : ''}`);
}
writeFileSync(out, JSON.stringify(rows, null, 2));

if (process.env.HTTPS_SITE && names.length > 0) {
  const name = names[0];
  const protocols = [];
  for (const [way, base] of [['HTTP/1.1', site], ['HTTPS + HTTP/2', process.env.HTTPS_SITE]]) {
    const ttff = [];
    for (let i = 0; i < loads; i++) ttff.push((await coldTtff(name, '8mbit', 'stream', base)).ttff_ms);
    const { context, page } = await session(name, base);
    const s = await page.evaluate(() => window.surfcast.stats());
    const used = await page.evaluate(() => [...new Set(performance.getEntriesByType('resource').filter((e) => e.name.includes('/characters/')).map((e) => e.nextHopProtocol))]);
    await context.close();
    const drawn = s.texture_level_histogram.reduce((a, b) => a + b, 0);
    const row = { way, next_hop_protocols: used, ttff_8mbit_ms: spread([...ttff, s.ttff_ms]), stalls: s.stalls, stall_ms: s.stall_ms, frames_played: s.frames_played, top_level_share: drawn ? s.texture_level_histogram[0] / drawn : 0, requests: s.fetch_log.filter((f) => f.event === 'start').length };
    protocols.push(row);
    console.log(`${name} over ${way} (${used.join(', ')}): first frame at 8 Mbit/s median ${row.ttff_8mbit_ms.median.toFixed(0)} ms of ${row.ttff_8mbit_ms.runs.length} (min ${row.ttff_8mbit_ms.min.toFixed(0)}, max ${row.ttff_8mbit_ms.max.toFixed(0)}); ${row.stalls} stalls (${row.stall_ms.toFixed(0)} ms) in ${seconds} s, ${(row.top_level_share * 100).toFixed(1)}% at the top level, ${row.requests} requests`);
  }
  writeFileSync(out.replace(/\.json$/, '-protocols.json'), JSON.stringify({ character: name, rows: protocols }, null, 2));
}
// three.js as the site has it already: answered without the network (not throttled).
let threeFiles = null;

/** three.html at 8 Mbit/s with `query` (its characters), once every character (or, with
 * `inView`, those it marks) drew its first frame. */
async function openThree(query, inView = null) {
  if (!threeFiles) {
    threeFiles = new Map();
    for (const f of ['three.module.min.js', 'three.core.min.js', 'addons/controls/OrbitControls.js']) threeFiles.set(f, Buffer.from(await (await fetch(`${site}/vendor/three/${f}`)).arrayBuffer()));
  }
  const local = (context) => context.route('**/vendor/three/**', (route) => {
    const f = new URL(route.request().url()).pathname.split('/vendor/three/')[1];
    route.fulfill({ status: 200, contentType: 'text/javascript', body: threeFiles.get(f) });
  });
  const { context, page } = await openPage(`${site}/three.html?${query}`, '8mbit', local);
  await page.waitForFunction((v) => window.surfcastThree && window.surfcastThree.stats().every((s, i) => s && ((v && !v[i]) || s.ttff_ms !== null)), inView, { timeout: 120000, polling: 100 });
  return { context, page };
}

/** Plays three.html's characters `who` (their indices) for the session's seconds: a motion for
 * one of them every 2-5 s, from a seed. */
async function playThree(page, who) {
  let state = 7;
  const rand = () => { state = (state * 1103515245 + 12345) % 2147483648; return state / 2147483648; };
  const startedAt = Date.now();
  while (Date.now() - startedAt < seconds * 1000) {
    await page.waitForTimeout(2000 + 3000 * rand());
    const i = who[Math.floor(rand() * who.length)];
    const r = rand();
    await page.evaluate(([i, r]) => { const c = window.surfcastThree.characters[i]; const m = c.graph.motions; c.play(m[Math.floor(r * m.length)].name); }, [i, r]);
  }
}

if (process.env.THREE) {
  const pair = process.env.THREE.split(',');
  const alone = [];
  const evaluation = [];
  const renderer = [];
  for (let i = 0; i < loads; i++) {
    const { context, page } = await openThree(`characters=${pair[0]}`);
    const [ttff, start] = await page.evaluate(() => [window.surfcastThree.stats()[0].ttff_ms, window.surfcastThree.threeStart]);
    alone.push(ttff);
    evaluation.push(start.evaluation_ms);
    renderer.push(start.renderer_ms);
    await context.close();
  }
  // Both together, a motion for one of them every 2-5 s (from a seed).
  const { context, page } = await openThree(`characters=${pair.join(',')}`);
  await playThree(page, pair.map((_, i) => i));
  const both = await page.evaluate(() => window.surfcastThree.stats().map((s) => ({ character: s.character, ttff_ms: s.ttff_ms, stalls: s.stalls, stall_ms: s.stall_ms, image_stalls: s.image_stalls, stale_frames: s.stale_frames, neighbour_image_frames: s.neighbour_image_frames, skipped_ms: s.skipped_ms, frames_played: s.frames_played, texture_level_histogram: s.texture_level_histogram, displayed_texture_psnr_db: s.displayed_texture_psnr_db, bytes: s.bytes.total, backend: s.backend })));
  await context.close();
  const three = { character: pair[0], ttff_8mbit_ms: spread(alone), three_evaluation_ms: spread(evaluation), three_renderer_ms: spread(renderer), pair: { session_s: seconds, rows: both } };
  console.log(`three.html: ${pair[0]} alone first frame at 8 Mbit/s median ${three.ttff_8mbit_ms.median.toFixed(0)} ms of ${alone.length} cold loads (min ${three.ttff_8mbit_ms.min.toFixed(0)}, max ${three.ttff_8mbit_ms.max.toFixed(0)}), three.js's download excluded (on the main thread before it, three.js's evaluation median ${three.three_evaluation_ms.median.toFixed(0)} ms and new WebGLRenderer ${three.three_renderer_ms.median.toFixed(0)} ms); together over ${seconds} s: ${both.map((r) => `${r.character} ${r.stalls} stalls (${r.image_stalls} waiting for images), ${r.frames_played} frames (${r.stale_frames} with an earlier frame's images, ${r.neighbour_image_frames} with a neighbouring frame's), ${(r.skipped_ms / 1000).toFixed(1)} s skipped unplayed, levels ${JSON.stringify(r.texture_level_histogram)}, PSNR ${r.displayed_texture_psnr_db?.toFixed(2)} dB`).join('; ')}`);
  writeFileSync(out.replace(/\.json$/, '-three.json'), JSON.stringify(three, null, 2));
}
if (process.env.CAST && process.env.THREE) {
  // A cast in three.html: CAST's characters together at 8 Mbit/s 50 ms, those in BEHIND behind
  // the camera; first frames over cold loads, then a scripted session; and the page's memory
  // (JS heap and wasm) against the heaviest character (CAST_ALONE) alone over the same session.
  const cast = process.env.CAST.split(',');
  const behind = process.env.BEHIND || '';
  const visible = cast.map((n, i) => !behind.split(',').includes(n) && !behind.split(',').includes(String(i)));
  const open = (names) => openThree(`characters=${names.join(',')}&behind=${behind}`, names.length === cast.length ? visible : null);
  const firsts = [];
  for (let i = 0; i < loads; i++) {
    const { context, page } = await open(cast);
    firsts.push(await page.evaluate(() => window.surfcastThree.stats().map((s) => s.ttff_ms)));
    await context.close();
  }
  // A session: a motion for one of those in view every 2-5 s (from a seed); at the end each
  // character's figures and the page's memory.
  const session = async (names, shown) => {
    const { context, page } = await open(names);
    await playThree(page, names.map((_, i) => i).filter((i) => shown[i]));
    const rows = await page.evaluate(() => window.surfcastThree.stats().map((s) => {
      const starts = s.fetch_log.filter((e) => e.event === 'start');
      const dones = s.fetch_log.filter((e) => e.event === 'done').slice(0, 2).map((e) => e.t);
      const after = dones.length === 2 ? starts.filter((e) => e.t > Math.max(...dones)).length : starts.length;
      return { character: s.character, weight: s.weight, ttff_ms: s.ttff_ms, stalls: s.stalls, stall_ms: s.stall_ms, image_stalls: s.image_stalls, frames_played: s.frames_played, texture_level_histogram: s.texture_level_histogram, displayed_texture_psnr_db: s.displayed_texture_psnr_db, bytes: s.bytes.total, requests: starts.length, fetches_after_first_chunk: after, js_heap_bytes: s.js_heap_bytes, wasm_memory_bytes: s.wasm_memory_bytes };
    }));
    await context.close();
    return { rows, page_memory_bytes: (rows[0].js_heap_bytes || 0) + rows[0].wasm_memory_bytes };
  };
  const together = await session(cast, visible);
  const heaviest = process.env.CAST_ALONE || cast[0];
  const alone = await session([heaviest], [true]);
  const result = { characters: cast, behind, session_s: seconds, first_frames_ms: firsts, session: together.rows, page_memory_bytes: together.page_memory_bytes, alone: { character: heaviest, page_memory_bytes: alone.page_memory_bytes, row: alone.rows[0] } };
  console.log(`three.html cast ${cast.join(', ')} (behind the camera: ${behind}): first frames over ${loads} cold loads ${firsts.map((f) => f.map((t) => (t === null ? '-' : t.toFixed(0))).join('/')).join(', ')} ms; over ${seconds} s: ${together.rows.map((r) => `${r.character} weight ${r.weight.toFixed(2)} ${r.stalls} stalls, ${r.frames_played} frames, ${r.fetches_after_first_chunk} fetches after its first chunk`).join('; ')}; page memory ${(together.page_memory_bytes / 1e6).toFixed(1)} MB against ${heaviest} alone ${(alone.page_memory_bytes / 1e6).toFixed(1)} MB`);
  writeFileSync(out.replace(/\.json$/, '-cast.json'), JSON.stringify(result, null, 2));
}
if (process.env.PEER && process.env.PEER_CHARACTER) {
  const name = process.env.PEER_CHARACTER;
  const ours = [];
  const peer = [];
  for (let i = 0; i < loads; i++) {
    ours.push((await coldTtff(name, '8mbit')).ttff_ms);
    const { context, page } = await openPage(process.env.PEER, '8mbit');
    await page.waitForFunction(() => window.peer && window.peer.ttff_ms !== null, null, { timeout: 120000, polling: 50 });
    peer.push(await page.evaluate(() => window.peer.ttff_ms));
    await context.close();
  }
  const row = { character: name, ours: spread(ours), peer: spread(peer) };
  console.log(`${name}: first frame at 8 Mbit/s in the page median ${row.ours.median.toFixed(0)} ms (${row.ours.min.toFixed(0)}-${row.ours.max.toFixed(0)}), the three.js peer (glb of morph targets behind gzip nginx) ${row.peer.median.toFixed(0)} ms (${row.peer.min.toFixed(0)}-${row.peer.max.toFixed(0)}): ${(row.ours.median / row.peer.median).toFixed(2)}x`);
  writeFileSync(out.replace(/\.json$/, '-peer.json'), JSON.stringify(row, null, 2));
}
await browser.close();
