// Opens a page in headless Chromium, waits for the player's first frame, prints its stats and
// saves a screenshot. Usage: node shot.mjs URL OUT.png [seconds] (env BACKEND: webgl or webgpu).
// On three.html it waits for every character of the three.js scene and prints theirs.
import { launch } from './chromium.mjs';
const [url, out, secs = '6'] = process.argv.slice(2);
const browser = await launch(process.env.BACKEND || 'webgl');
const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
page.on('console', (m) => console.log('console:', m.text()));
page.on('pageerror', (e) => console.log('pageerror:', e.message));
await page.goto(url);
const all = () => (window.surfcastThree ? window.surfcastThree.stats() : window.surfcast ? [window.surfcast.stats()] : []);
await page.waitForFunction((f) => { const s = eval(f)(); return s.length > 0 && s.every((x) => x && x.ttff_ms !== null); }, all.toString(), { timeout: 20000 }).catch((e) => console.log('no first frame:', e.message));
await page.waitForTimeout(Number(secs) * 1000);
for (const s of await page.evaluate((f) => eval(f)(), all.toString())) {
  if (s) { delete s.fetch_log; s.playback_log = s.playback_log.slice(-5); }
  console.log(JSON.stringify(s, null, 1));
}
console.log(await page.evaluate(() => document.getElementById('status')?.textContent));
await page.screenshot({ path: out });
await browser.close();
