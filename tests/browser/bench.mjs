// `cargo xtask bench web`: the web player in headless Chromium, cold cache, CDP throttling to
// 8 Mbit/s and 50 ms: per character, cold loads for the time to first frame (COLD_LOADS, default
// 5, plus the session's own: median, min, max), then a scripted 60 s session (a motion button
// every 2-5 s, from a seed) and the player's own figures. Usage: node bench.mjs SITE_URL OUT.json NAME...
import { writeFileSync } from 'node:fs';

const { chromium } = await import(process.env.PLAYWRIGHT_CORE || 'playwright-core');
const [site, out, ...names] = process.argv.slice(2);
const seconds = Number(process.env.SESSION_SECONDS || 60);
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM || '/usr/bin/chromium', args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking', '--disable-component-update', '--disable-sync', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--enable-precise-memory-info'] });
const rows = [];
const loads = Number(process.env.COLD_LOADS || 5);
const throttle = async (context, page) => {
  const cdp = await context.newCDPSession(page);
  await cdp.send('Network.enable');
  await cdp.send('Network.setCacheDisabled', { cacheDisabled: true });
  await cdp.send('Network.emulateNetworkConditions', { offline: false, latency: 50, downloadThroughput: 1e6, uploadThroughput: 1e6 });
};
const median = (v) => { const s = [...v].sort((a, b) => a - b); return s[s.length >> 1]; };
for (const name of names) {
  // Time to first frame: cold loads, each in a fresh browser context.
  const ttffs = [];
  for (let i = 0; i < loads; i++) {
    const context = await browser.newContext({ viewport: { width: 1280, height: 800 } });
    const page = await context.newPage();
    await throttle(context, page);
    await page.goto(`${site}/?character=${name}`);
    await page.waitForFunction(() => window.surfcast && window.surfcast.stats().ttff_ms !== null, null, { timeout: 120000 });
    ttffs.push(await page.evaluate(() => window.surfcast.stats().ttff_ms));
    await context.close();
  }
  const context = await browser.newContext({ viewport: { width: 1280, height: 800 } });
  const page = await context.newPage();
  await throttle(context, page);
  await page.goto(`${site}/?character=${name}`);
  await page.waitForFunction(() => window.surfcast && window.surfcast.stats().ttff_ms !== null, null, { timeout: 120000 });
  // The session: seeded clicks on the buttons enabled at the time (the page disables the rest).
  let state = 42;
  const rand = () => { state = (state * 1103515245 + 12345) % 2147483648; return state / 2147483648; };
  const startedAt = Date.now();
  const clicks = [];
  while (Date.now() - startedAt < seconds * 1000) {
    await page.waitForTimeout(2000 + 3000 * rand());
    const enabled = await page.$$eval('#motions button', (bs) => bs.map((b, i) => (b.disabled ? -1 : i)).filter((i) => i >= 0));
    if (enabled.length === 0) continue;
    const pick = enabled[Math.floor(rand() * enabled.length)];
    await page.click(`#motions button[data-motion="${pick}"]`);
    clicks.push(pick);
  }
  const s = await page.evaluate(() => { const s = window.surfcast.stats(); s.requests_made = s.fetch_log.filter((f) => f.event === 'start').length; delete s.fetch_log; s.playback_log = s.playback_log.length; return s; });
  s.character = name;
  s.session_ttff_ms = s.ttff_ms;
  s.cold_ttff_ms = ttffs;
  s.ttff_ms = median([...ttffs, s.session_ttff_ms]);
  s.ttff_min_ms = Math.min(...ttffs, s.session_ttff_ms);
  s.ttff_max_ms = Math.max(...ttffs, s.session_ttff_ms);
  s.clicks = clicks.length;
  rows.push(s);
  console.log(`${name}: first frame median ${s.ttff_ms.toFixed(0)} ms of ${ttffs.length + 1} cold loads (min ${s.ttff_min_ms.toFixed(0)}, max ${s.ttff_max_ms.toFixed(0)}), ${s.stalls} stalls (${s.stall_ms.toFixed(0)} ms), ${s.frames_played} frames, player work per frame median ${s.frame_ms_median?.toFixed(2)} ms, JS heap ${(s.js_heap_bytes / 1e6).toFixed(1)} MB + wasm ${(s.wasm_memory_bytes / 1e6).toFixed(1)} MB, cache peak ${(s.peak_cache_bytes / 1e6).toFixed(1)} MB, levels ${JSON.stringify(s.texture_level_histogram)}, ${clicks.length} clicks`);
  await context.close();
}
await browser.close();
writeFileSync(out, JSON.stringify(rows, null, 2));
