// Opens a page in headless Chromium, waits for the player's first frame, prints its stats and
// saves a screenshot. Usage: node shot.mjs URL OUT.png [seconds] (env BACKEND: webgl or webgpu)
import { launch } from './chromium.mjs';
const [url, out, secs = '6'] = process.argv.slice(2);
const browser = await launch(process.env.BACKEND || 'webgl');
const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
page.on('console', (m) => console.log('console:', m.text()));
page.on('pageerror', (e) => console.log('pageerror:', e.message));
await page.goto(url);
await page.waitForFunction(() => window.surfcast && window.surfcast.stats().ttff_ms !== null, null, { timeout: 20000 }).catch((e) => console.log('no first frame:', e.message));
await page.waitForTimeout(Number(secs) * 1000);
const s = await page.evaluate(() => window.surfcast ? window.surfcast.stats() : null);
if (s) { delete s.fetch_log; s.playback_log = s.playback_log.slice(-5); }
console.log(JSON.stringify(s, null, 1));
console.log(await page.evaluate(() => document.getElementById('status').textContent));
await page.screenshot({ path: out });
await browser.close();
