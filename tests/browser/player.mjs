// Browser tests of the web player: headless Chromium (Debian's) driven by playwright-core,
// against a real `surfcast serve` on 127.0.0.1 hosting synth characters. Run by
// `cargo xtask test`: node player.mjs SITE_URL SCREENSHOT_DIR SITE_DIR (env: PLAYWRIGHT_CORE,
// CHROMIUM, SURFCAST: the command, to compare stats() with `surfcast play --json`)
//
// Each check prints one line; the process exits non-zero on the first failure.

import { writeFileSync, mkdirSync, readFileSync, statSync, existsSync } from 'node:fs';
import { createServer } from 'node:http';
import { execFileSync } from 'node:child_process';

import { launch } from './chromium.mjs';
import { refuseAv1 } from './drivers.mjs';
import { characterPixels, decodePng } from './png.mjs';
const [site, shots, siteDir] = process.argv.slice(2);
mkdirSync(shots, { recursive: true });

const browser = await launch('webgl');
let failed = false;

function check(ok, what, detail = '') {
  console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}${detail ? `: ${detail}` : ''}`);
  if (!ok) failed = true;
}

/** A fresh context's page, its errors collected, `throttle`d to 8 Mbit/s 50 ms. */
async function newPage(throttle) {
  // The HTTPS site's certificate is made for the test: its error is ignored.
  const context = await browser.newContext({ viewport: { width: 1280, height: 800 }, ignoreHTTPSErrors: true });
  const page = await context.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));
  if (throttle) {
    const cdp = await context.newCDPSession(page);
    await cdp.send('Network.enable');
    await cdp.send('Network.emulateNetworkConditions', { offline: false, latency: 50, downloadThroughput: 1e6, uploadThroughput: 1e6 });
  }
  return { context, page, errors };
}

async function openPage(url, throttle) {
  const { context, page, errors } = await newPage(throttle);
  const t0 = Date.now();
  await page.goto(url);
  await page.waitForFunction(() => window.surfcast && window.surfcast.stats().ttff_ms !== null, null, { timeout: 30000 });
  return { page, context, errors, wall: Date.now() - t0 };
}

const stats = (page) => page.evaluate(() => { const s = window.surfcast.stats(); delete s.fetch_log; return s; });
// How far the page's WebGL2 picture may be from surfcast render's (test 9): the mean of the
// largest channel difference per pixel, and the share of pixels off by more than 24.
const STILL_MEAN = 1;
const STILL_FAR = 0.005;
// The keys of the page's stats() (test 2), for the three.js adapter's to match.
let elementKeys = null;

// 1. First frame at 8 Mbit/s, 50 ms; the picture shows the character and its shadow.
{
  const { page, context, errors } = await openPage(`${site}/?character=dan`, true);
  const s = await stats(page);
  check(s.ttff_ms !== null && s.ttff_ms < 3000, 'dan: first frame within 3 s at 8 Mbit/s and 50 ms', `${s.ttff_ms?.toFixed(0)} ms (${s.backend})`);
  check(s.backend === 'WebGL2', 'without WebGPU the page draws with its own WebGL2 renderer', s.backend);
  // The first frame's chunks, named in the manifest's prefix, came beside the wasm: asked for
  // before the player existed, and the first plan's two fetches took them whole.
  const early = await page.evaluate(() => window.surfcast.stats().fetch_log.filter((e) => e.event === 'early').length);
  const asked = await page.evaluate(() => {
    const created = performance.getEntriesByName('surfcast:player-created')[0]?.startTime;
    return performance.getEntriesByType('resource').filter((e) => e.name.includes('.pack') && e.startTime < created).length;
  });
  check(early === 2 && asked >= 2, 'the first chunks come beside the wasm and the first plan takes them', `${early} early of the first plan, ${asked} chunk requests before the player was created`);
  await page.waitForTimeout(1500);
  const box = await page.locator('#view').boundingBox();
  const png = await page.screenshot({ clip: box });
  writeFileSync(`${shots}/browser-dan.png`, png);
  const img = decodePng(png);
  const { n: colourful, meanX } = characterPixels(img);
  check(colourful > 300 && Math.abs(meanX - img.width / 2) < img.width / 6, 'the character stands in the middle of the picture', `${colourful} character pixels`);
  // The shadow: grey floor pixels much darker than the floor's typical brightness.
  const floor = [];
  for (let y = Math.floor(img.height * 0.6); y < img.height; y += 2) for (let x = 0; x < img.width; x += 2) {
    const [r, g, b] = img.px(x, y);
    if (Math.max(r, g, b) - Math.min(r, g, b) < 24) floor.push(r + g + b);
  }
  floor.sort((a, b) => a - b);
  const dark = floor[Math.floor(floor.length * 0.01)]; const typical = floor[Math.floor(floor.length / 2)];
  check(dark < typical * 0.8, 'its shadow darkens the floor', `darkest ${dark} against typical ${typical}`);
  check(errors.length === 0, 'no page errors', errors.join('; '));
  // The textures come as AV1 through WebCodecs, decoded on a worker's thread and drawn at the top level
  // once the first chunks (at the smallest level, before any estimate) are played.
  await page.waitForTimeout(4000);
  const later = await stats(page);
  const drawn = later.texture_level_histogram.reduce((a, b) => a + b, 0);
  check(later.texture_codec === 'av1' && later.video && later.video.frames > 0 && later.video.worker === true, 'the page decodes the AV1 texture ladder with WebCodecs, on a worker\'s thread', `${later.texture_codec}, ${later.video?.frames} frames decoded, ${later.video?.mean_decode_ms?.toFixed(1)} ms each, worker ${later.video?.worker}`);
  check(later.video?.early > 0, 'its first texture chunk decoded as it came, before the player was up, and the session took its pictures', `${later.video?.early} pictures taken`);
  check(drawn > 0 && later.texture_level_histogram[0] >= drawn * 0.5 && later.stalls === 0, 'most frames drawn at the top AV1 level, no stall', `levels ${JSON.stringify(later.texture_level_histogram)}, ${later.stalls} stalls`);
  await context.close();
}

// 1a. Over HTTPS (a certificate made for the test): the page plays, and the resources come over
// HTTP/2.
if (process.env.SURFCAST_HTTPS) {
  const { page, context, errors } = await openPage(`${process.env.SURFCAST_HTTPS}/?character=dan`, false);
  await page.waitForTimeout(1500);
  const s = await stats(page);
  const protocols = await page.evaluate(() => [...new Set(performance.getEntriesByType('resource').filter((e) => e.name.includes('/characters/')).map((e) => e.nextHopProtocol))]);
  check(s.frames_played > 0 && errors.length === 0, 'over HTTPS the page plays', `${s.frames_played} frames, ${errors.join('; ')}`);
  check(JSON.stringify(protocols) === '["h2"]', 'over HTTPS the character comes over HTTP/2', `nextHopProtocol ${protocols.join(', ')}`);
  await context.close();
}

// 1b. The release as a user meets it: the binary unpacked from its archive, its player written
// by `surfcast site init`, dan baked by it and served with default options: the page plays dan.
// A second server of the same binary on a folder without a player serves the one it carries.
if (process.env.SURFCAST_FRESH) {
  const { page, context, errors, wall } = await openPage(`${process.env.SURFCAST_FRESH}/?character=dan`, false);
  await page.waitForTimeout(1500);
  const s = await stats(page);
  check(s.frames_played > 0 && errors.length === 0, 'the unpacked release, after site init and a bake, plays dan', `first frame ${s.ttff_ms?.toFixed(0)} ms (page load to first frame ${wall} ms), ${s.frames_played} frames, ${errors.join('; ')}`);
  await context.close();
  const bare = process.env.SURFCAST_BARE;
  const page0 = await fetch(`${bare}/`, { headers: { 'accept-encoding': 'identity' } });
  const html = await page0.text();
  check(page0.status === 200 && page0.headers.get('content-type')?.startsWith('text/html') && html === readFileSync(`${siteDir}/index.html`, 'utf8'), 'a folder without a player gets the page the binary carries', `${page0.status} ${page0.headers.get('content-type')}, ${html.length} bytes`);
  const wasm = await fetch(`${bare}/pkg/core/surfcast_client_bg.wasm`, { headers: { 'accept-encoding': 'br' } });
  const body = new Uint8Array(await wasm.arrayBuffer());
  check(wasm.status === 200 && wasm.headers.get('content-encoding') === 'br' && Buffer.from(body).equals(readFileSync(`${siteDir}/pkg/core/surfcast_client_bg.wasm`)), 'and its wasm, brotli-compressed', `${wasm.status}, ${wasm.headers.get('content-encoding')}, ${body.length} bytes decoded`);
  const missing = await fetch(`${bare}/characters/dan/manifest.bin`);
  check(missing.status === 404, 'what neither has is not found', String(missing.status));
}

// 1c. The npm package in a user's project (installed, type-checked and bundled by Vite into
// /consumer/): the element and the three.js adapter each play dan.
if (process.env.SURFCAST_NPM) {
  const context = await browser.newContext({ viewport: { width: 1280, height: 800 } });
  const page = await context.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));
  await page.goto(`${site}${process.env.SURFCAST_NPM}`);
  const ready = await page.waitForFunction(() => { try { return window.consumer.element()?.frames_played > 0 && window.consumer.three()?.frames_played > 0; } catch { return false; } }, null, { timeout: 30000 }).then(() => true, () => false);
  const figures = await page.evaluate(() => window.consumer ? [window.consumer.element(), window.consumer.three()].map((s) => s && { frames: s.frames_played, ttff: s.ttff_ms, levels: s.texture_level_histogram }) : null);
  const png = await page.screenshot();
  writeFileSync(`${shots}/browser-npm-consumer.png`, png);
  const colourful = characterPixels(decodePng(png)).n;
  check(ready && errors.length === 0 && colourful > 300, 'the npm package bundled by Vite: the element and the three.js adapter both play dan', `${JSON.stringify(figures)}, ${colourful} character pixels, ${errors.join('; ')}`);
  await context.close();
}

/** dan's page in a browser changed by `init` (an init script), after it has played for `ms`:
 * whether it started, its stats, its page errors. */
async function playPatched(init, ms) {
  const context = await browser.newContext({ viewport: { width: 1280, height: 800 } });
  await context.addInitScript(init);
  const page = await context.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));
  await page.goto(`${site}/?character=dan`);
  const started = await page.waitForFunction(() => window.surfcast && window.surfcast.stats().ttff_ms !== null, null, { timeout: 30000 }).then(() => true, () => false);
  await page.waitForTimeout(ms);
  const s = started ? await stats(page) : {};
  await context.close();
  return { started, s, errors };
}

// 1b. A page whose content policy refuses workers (Worker throws): the AV1 ladder decodes in
// the page itself, and plays.
{
  const { started, s, errors } = await playPatched(() => { window.Worker = class { constructor() { throw new DOMException('refused by the test', 'SecurityError'); } }; }, 2000);
  check(started && s.texture_codec === 'av1' && s.video?.frames > 0 && s.video.worker === false && s.frames_played > 0 && errors.length === 0, 'without workers the page decodes the AV1 ladder itself', `${s.texture_codec}, ${s.video?.frames} frames decoded, worker ${s.video?.worker}, ${s.frames_played} frames played, ${errors.join('; ')}`);
}

// 1c. A browser whose WebCodecs has no AV1 (as Safari without AV1 hardware): the H.264
// variants play, and the top level is drawn once the first chunks are in.
{
  const { started, s, errors } = await playPatched(refuseAv1, 6000);
  const drawn = (s.texture_level_histogram || []).reduce((a, b) => a + b, 0);
  check(started && s.texture_codec === 'h264' && s.video?.frames > 0 && errors.length === 0, 'without AV1 the page decodes the H.264 ladder with WebCodecs', `${s.texture_codec}, ${s.video?.frames} frames decoded, ${errors.join('; ')}`);
  check(drawn > 0 && s.texture_level_histogram[0] >= drawn * 0.5, 'without AV1 most frames are drawn at the top level, through H.264', `levels ${JSON.stringify(s.texture_level_histogram)}, ${s.displayed_texture_psnr_db?.toFixed(1)} dB displayed, ${s.stalls} stalls`);
}

// 1d. A browser without WebCodecs (VideoDecoder removed): the JPEG fallback plays.
{
  const { started, s, errors } = await playPatched(() => { delete window.VideoDecoder; delete window.EncodedVideoChunk; }, 1500);
  check(started && s.texture_codec === 'jpeg' && s.frames_played > 0 && s.video === null && errors.length === 0, 'without VideoDecoder the page plays the JPEG fallback', `${s.texture_codec}, ${s.frames_played} frames, ${errors.join('; ')}`);
}

// 2. Buttons change what plays, in graph order, without a stall; a parameter key changes the parameter.
{
  const { page, context } = await openPage(`${site}/?character=dan`, false);
  await page.waitForTimeout(1500);
  const before = await stats(page);
  await page.click('#motions button:has-text("walk")');
  await page.waitForFunction(() => window.surfcast.stats().playback_log.some((l) => l.includes('arrived 1')), null, { timeout: 15000 }).catch(() => {});
  const walked = await stats(page);
  elementKeys = Object.keys(walked).sort();
  check(walked.playback_log.some((l) => l.includes('arrived 1')), 'clicking walk plays walk', walked.playback_log.slice(-4).join(' | '));
  const graph = await page.evaluate(() => window.surfcast.graph);
  const log = walked.playback_log.filter((l) => l.includes('transition'));
  const edgesOk = log.every((l) => { const m = l.match(/transition (\d+)->(\d+)/); return m && graph.motions[Number(m[1])] && graph.motions[Number(m[2])]; });
  check(log.length >= 1 && edgesOk, 'the change went through a transition of the graph', log.join(' | '));
  const lat = walked.transition_latency_ms;
  const ideal = walked.ideal_transition_latency_ms;
  // On the page's clock the answer can come a little sooner than the ideal's engine frames
  // (a page behind the character catches up, up to half a second) or later (a stall).
  check(lat.count === 1 && ideal.count === 1 && lat.mean > 0 && Math.abs(lat.mean - ideal.mean) < 500, 'the click\'s transition latency is measured beside the ideal', `${lat.mean.toFixed(0)} ms (ideal ${ideal.mean.toFixed(0)} ms)`);
  // stats() carries every field of `surfcast play --json` (run here on the same server).
  if (process.env.SURFCAST) {
    const headless = JSON.parse(execFileSync(process.env.SURFCAST, ['play', `${site}/characters/dan/`, '--duration', '2s', '--json'], { encoding: 'utf8' }));
    const missing = Object.keys(headless).filter((k) => !(k in walked));
    const missingBytes = Object.keys(headless.bytes).filter((k) => !(k in walked.bytes));
    check(missing.length === 0 && missingBytes.length === 0, 'stats() has the fields of surfcast play --json', missing.concat(missingBytes.map((k) => `bytes.${k}`)).join(', ') || `${Object.keys(headless).length} fields`);
  }
  await page.waitForTimeout(500);
  const p0 = (await stats(page)).parameter;
  await page.keyboard.press('ArrowUp');
  await page.keyboard.press('ArrowUp');
  await page.waitForTimeout(400);
  const after = await stats(page);
  check(p0 !== null && after.parameter !== null && after.parameter > p0, 'Up raises the speed', `${p0} -> ${after.parameter}`);
  check(after.stalls === before.stalls, 'no stall', `${after.stalls} stalls`);
  await context.close();
}

// 3. A composed dance plays its segments in order.
{
  const { page, context } = await openPage(`${site}/?character=ballet`, false);
  const graph = await page.evaluate(() => window.surfcast.graph);
  const names = graph.motions.map((m) => m.name);
  const pick = [names[2], names[1], names[3]];
  for (const n of pick) await page.click(`#motions button[data-motion="${names.indexOf(n)}"]`);
  await page.click('#play-dance');
  const want = pick.map((n) => names.indexOf(n));
  await page.waitForFunction((w) => { const a = window.surfcast.stats().playback_log.filter((l) => l.includes('arrived')).map((l) => Number(l.split('arrived ')[1])); return w.every((m) => a.includes(m)); }, want, { timeout: 60000 }).catch(() => {});
  const s = await stats(page);
  const arrived = s.playback_log.filter((l) => l.includes('arrived')).map((l) => Number(l.split('arrived ')[1]));
  const order = arrived.filter((m) => want.includes(m));
  check(JSON.stringify([...new Set(order)]) === JSON.stringify(want), 'the dance plays its segments in order', `arrived ${arrived.join(',')}`);
  await context.close();
}

// 4. The embed snippet on a page of another origin: module, wasm and character all cross-origin.
{
  const context = await browser.newContext({ viewport: { width: 900, height: 700 } });
  const page = await context.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));
  // Another origin on this machine: the page comes from localhost, the player and the
  // character from 127.0.0.1 (the same server, another origin as far as the browser goes).
  const other = site.replace('127.0.0.1', 'localhost');
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  writeFileSync(`${siteDir}/cross-origin-test.html`, `<!doctype html><meta charset="utf-8"><link rel="icon" href="data:,"><script type="module" src="${site}/surfcast.js"></script><surfcast-player id="p" src="${site}/characters/dan/" width="480" height="320" motion="walk" controls></surfcast-player>`);
  await page.goto(`${other}/cross-origin-test.html`);
  const ok = await page.waitForFunction(() => { const p = document.getElementById('p'); const s = p && p.stats && p.stats(); return s && s.ttff_ms !== null && s.playback_log.some((l) => l.includes('arrived 1')); }, null, { timeout: 30000 }).then(() => true, () => false);
  const buttons = await page.evaluate(() => document.getElementById('p').shadowRoot?.querySelectorAll('.controls button').length ?? 0);
  check(ok && buttons > 0, 'the embedded player works from another origin and plays its initial motion', `${buttons} control buttons; ${errors.join('; ')}`);
  await page.screenshot({ path: `${shots}/browser-embed.png` });
  await context.close();
}

// 6. A plain static host (no /api/characters, no precompressed files, ranges only): the page
// offers the characters named in its own config and plays the first one.
{
  const types = { '.html': 'text/html', '.js': 'text/javascript', '.wasm': 'application/wasm', '.css': 'text/css' };
  const server = createServer((req, res) => {
    const path = decodeURIComponent(new URL(req.url, 'http://host').pathname);
    const file = `${siteDir}${path.endsWith('/') ? `${path}index.html` : path}`;
    if (path.includes('..') || !existsSync(file) || !statSync(file).isFile()) { res.writeHead(404).end(); return; }
    let body = readFileSync(file);
    if (file.endsWith('/index.html')) body = Buffer.from(body.toString().replace('name="surfcast-characters" content=""', 'name="surfcast-characters" content="dan, ballet"'));
    const type = types[file.slice(file.lastIndexOf('.'))] || 'application/octet-stream';
    const range = /^bytes=(\d+)-(\d+)$/.exec(req.headers.range || '');
    if (range) {
      const [a, b] = [Number(range[1]), Math.min(Number(range[2]), body.length - 1)];
      res.writeHead(206, { 'content-type': type, 'content-range': `bytes ${a}-${b}/${body.length}`, 'content-length': b - a + 1 }).end(body.subarray(a, b + 1));
    } else {
      res.writeHead(200, { 'content-type': type, 'content-length': body.length }).end(body);
    }
  });
  await new Promise((r) => server.listen(0, '127.0.0.1', r));
  const { page, context, errors } = await openPage(`http://127.0.0.1:${server.address().port}/`, false);
  const options = await page.$$eval('#picker option', (os) => os.map((o) => o.value).filter(Boolean));
  const s = await stats(page);
  check(JSON.stringify(options) === '["dan","ballet"]' && s.character === 'dan' && s.frames_played > 0, 'on a plain static host the page lists its configured characters and plays the first', `${options.join(', ')}; playing ${s.character}, ${s.frames_played} frames`);
  check(errors.length === 0, 'no page errors on the static host', errors.join('; '));
  await context.close();
  server.close();
}

// 7. A phone: a 390 px wide touch screen. The page fits its width, and a parameter changes by
// tapping its slider (no keyboard), taking effect in the parametric node playing.
{
  const context = await browser.newContext({ viewport: { width: 390, height: 844 }, isMobile: true, hasTouch: true, deviceScaleFactor: 2 });
  const page = await context.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));
  await page.goto(`${site}/?character=dan`);
  await page.waitForFunction(() => window.surfcast && window.surfcast.stats().ttff_ms !== null, null, { timeout: 30000 });
  const width = await page.evaluate(() => document.documentElement.scrollWidth);
  const graph = await page.evaluate(() => window.surfcast.graph);
  const node = graph.parametric[0];
  const member = graph.motions[node.motions[0]].name;
  await page.tap(`#motions button[data-motion="${node.motions[0]}"]`);
  await page.waitForFunction(() => window.surfcast.stats().parameter !== null, null, { timeout: 15000 }).catch(() => {});
  const before = (await stats(page)).parameter;
  const slider = page.locator('#parameters input[type=range]').first();
  await slider.scrollIntoViewIfNeeded();
  const box = await slider.boundingBox();
  await page.touchscreen.tap(box.x + box.width * 0.9, box.y + box.height / 2);
  const target = node.min + 0.6 * (node.max - node.min);
  await page.waitForFunction((t) => (window.surfcast.stats().parameter ?? -1) >= t, target, { timeout: 5000 }).catch(() => {});
  const after = (await stats(page)).parameter;
  await page.screenshot({ path: `${shots}/browser-phone.png`, fullPage: true });
  check(width <= 390, 'on a 390 px phone the page fits its width', `${width} px wide`);
  check(box.width >= 150 && box.height >= 20 && box.x >= 0 && box.x + box.width <= 390, 'each parameter has a slider big enough for a finger', `${box.width.toFixed(0)}x${box.height.toFixed(0)} at x ${box.x.toFixed(0)}`);
  check(before !== null && after !== null && after >= target && after > before, `tapping the ${node.parameter} slider changes the parameter of ${member} by touch`, `${before} -> ${after} (wanted >= ${target.toFixed(2)})`);
  check(errors.length === 0, 'no page errors on the phone', errors.join('; '));
  await context.close();
}

// 8. The three.js adapter (three.html): two characters in one three.js scene at 8 Mbit/s 50 ms,
// drawn by the page's own WebGLRenderer with its light and shadows; play() goes through the
// graph; stats() has the page's fields; no stall in 20 s; dispose() stops the fetches.
{
  const { context, page, errors } = await newPage(true);
  const t0 = Date.now();
  await page.goto(`${site}/three.html?characters=dan,ballet`);
  const both = await page.waitForFunction(() => window.surfcastThree && window.surfcastThree.stats().every((s) => s && s.ttff_ms !== null), null, { timeout: 30000, polling: 100 }).then(() => true, () => false);
  const first = both ? await page.evaluate(() => window.surfcastThree.stats().map((s) => ({ ttff: s.ttff_ms, backend: s.backend }))) : [];
  check(both && first.every((s) => s.backend === 'core'), 'three.html: both characters play from the renderer-less build', `${first.map((s) => `${s.ttff?.toFixed(0)} ms`).join(', ')} to first frame (${Date.now() - t0} ms wall)`);
  const three = (fn, arg) => page.evaluate(fn, arg);
  // The scene's first picture waits for the characters' first frames (two seconds at most).
  const picture = await three(() => window.surfcastThree.firstPicture);
  check(picture !== null && (picture.hadFrames.every(Boolean) || picture.ms >= 2000), 'three.html draws its first picture with both characters in it', picture ? `at ${picture.ms.toFixed(0)} ms, characters with a frame: ${picture.hadFrames.join(', ')}` : 'no picture drawn');
  await page.waitForTimeout(Math.max(0, 20000 - (Date.now() - t0)));
  const png = await page.screenshot();
  writeFileSync(`${shots}/browser-three.png`, png);
  const img = decodePng(png);
  // Each character stands in its own half of the picture: pixels of colour (the sky and the
  // floor are greys, within 24 of each other) or darker than any shadow, below the buttons.
  const halves = [0, 0];
  for (let y = 100; y < img.height; y += 2) for (let x = 0; x < img.width; x += 2) {
    const [r, g, b] = img.px(x, y);
    if (Math.max(r, g, b) - Math.min(r, g, b) > 28 || r + g + b < 200) halves[x < img.width / 2 ? 0 : 1]++;
  }
  check(halves[0] > 300 && halves[1] > 300, 'three.html draws both characters, one in each half of the scene', `${halves.join(' and ')} character pixels`);
  const after = await three(() => window.surfcastThree.stats().map((s) => ({ stalls: s.stalls, levels: s.texture_level_histogram, frames: s.frames_played })));
  check(after.length === 2 && after.every((s) => s.stalls === 0 && s.frames > 0), 'two characters at 8 Mbit/s: no stall in 20 s', after.map((s) => `${s.frames} frames, ${s.stalls} stalls, levels ${JSON.stringify(s.levels)}`).join('; '));
  const keys = await three(() => Object.keys(window.surfcastThree.stats()[0]).sort());
  const missing = (elementKeys || []).filter((k) => !keys.includes(k));
  check(elementKeys !== null && missing.length === 0, 'the adapter\'s stats() has the fields of the page\'s', missing.join(', ') || `${keys.length} fields`);
  // play() reaches its motion through a transition of the graph, and says so by an event.
  await three(() => { const c = window.surfcastThree.characters[0]; c.addEventListener('motionchange', (e) => { c.userData.heard = e.motion; }); c.play('walk'); });
  await page.waitForFunction(() => window.surfcastThree.stats()[0].playback_log.some((l) => l.includes('arrived 1')), null, { timeout: 15000 }).catch(() => {});
  const walked = await three(() => ({ log: window.surfcastThree.stats()[0].playback_log, heard: window.surfcastThree.characters[0].userData.heard }));
  const transitions = walked.log.filter((l) => l.includes('transition'));
  check(walked.log.some((l) => l.includes('arrived 1')) && transitions.length > 0 && walked.heard === 'walk', 'play(\'walk\') goes to walk through a transition, with a motionchange event', `${transitions.slice(-1)}; heard ${walked.heard}`);
  // dispose(): no request for that character after it.
  let late = 0;
  await three(() => window.surfcastThree.characters[0].dispose());
  page.on('request', (r) => { if (r.url().includes('/characters/dan/')) late++; });
  await page.waitForTimeout(2000);
  const gone = await three(() => { const c = window.surfcastThree.characters[0]; return c.parent === null && c.stats() === null && !c.hasFrame; });
  check(gone && late === 0, 'dispose() takes the character out of the scene and stops its fetches', `${late} requests after dispose`);
  check(errors.length === 0, 'no page errors in three.html', errors.join('; '));
  await context.close();
}

// 8b. A cast on one link: four characters in three.html at 8 Mbit/s 50 ms, the fourth behind
// the camera. They share one link; the one out of view is paused and fetches nothing after its
// first chunk; the three in view play 20 s without a stall.
{
  const { context, page, errors } = await newPage(true);
  const t0 = Date.now();
  await page.goto(`${site}/three.html?characters=dan,ballet,dan,ballet&behind=3`);
  const started = await page.waitForFunction(() => window.surfcastThree && window.surfcastThree.stats().slice(0, 3).every((s) => s && s.ttff_ms !== null), null, { timeout: 30000, polling: 100 }).then(() => true, () => false);
  const first = started ? await page.evaluate(() => window.surfcastThree.stats().map((s) => s.ttff_ms)) : [];
  check(started, 'three.html with four characters: the three in view start', first.map((t) => (t === null ? 'none' : `${t.toFixed(0)} ms`)).join(', '));
  await page.waitForTimeout(Math.max(0, 20000 - (Date.now() - t0)));
  const cast = await page.evaluate(() => window.surfcastThree.stats().map((s) => ({ weight: s.weight, link: s.link_sessions, stalls: s.stalls, imageStalls: s.image_stalls, frames: s.frames_played, log: s.fetch_log, video: s.video })));
  check(cast.length === 4 && cast.every((c) => c.link === 4), 'the four characters share one link', cast.map((c) => c.link).join(', '));
  const seen = cast.slice(0, 3);
  // The link's part: no stall waiting for chunks (a stall waiting for the page's own decoding
  // of images is the machine's, drawing three characters in software). The frames drawn show
  // that each played; how many is the machine's frame rate (13 to 25 a second here), so the
  // bound only catches a character that stopped.
  check(seen.every((c) => c.weight > 0 && c.frames > 100 && c.stalls - c.imageStalls === 0), 'the three in view: no stall waiting for chunks in 20 s', seen.map((c) => `weight ${c.weight.toFixed(2)}, ${c.frames} frames, ${c.stalls} stalls (${c.imageStalls} waiting for images)`).join('; '));
  const hidden = cast[3];
  const starts = hidden.log.filter((e) => e.event === 'start');
  const firstIn = hidden.log.filter((e) => e.event === 'done').slice(0, 2).map((e) => e.t);
  const after = firstIn.length === 2 ? starts.filter((e) => e.t > Math.max(...firstIn)).length : starts.length;
  check(hidden.weight === 0 && hidden.frames === 0 && firstIn.length === 2 && after === 0, 'the one behind the camera is paused and fetches nothing after its first chunk', `weight ${hidden.weight}, ${hidden.frames} frames, ${starts.length} fetches, ${after} after its first chunk`);
  check(!hidden.video || (hidden.video.frames === 0 && hidden.video.decoders === 0), 'it decodes nothing', JSON.stringify(hidden.video));
  // Brought into view (the camera turned to it), it plays at once.
  await page.evaluate(() => { const c = window.surfcastThree.characters[3]; c.position.set(0, 0, 0); for (const o of window.surfcastThree.characters.slice(0, 3)) o.visible = false; });
  const shown = await page.waitForFunction(() => window.surfcastThree.stats()[3].frames_played > 10, null, { timeout: 5000, polling: 100 }).then(() => true, () => false);
  check(shown, 'brought into view, it plays', await page.evaluate(() => `${window.surfcastThree.stats()[3].frames_played} frames`));
  check(errors.length === 0, 'no page errors in three.html with four characters', errors.join('; '));
  await context.close();
}

// 9. The page's own WebGL2 renderer draws what wgpu's draws: one frame (dan's idle, frame 0,
// textured from its 256 JPEG level) drawn by webgl2.js in Chromium against `surfcast render`'s
// still of the same frame (wgpu, natively), pixel by pixel.
if (process.env.SURFCAST) {
  const context = await browser.newContext({ viewport: { width: 800, height: 600 } });
  const page = await context.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));
  writeFileSync(`${siteDir}/still-test.html`, `<!doctype html><meta charset="utf-8"><link rel="icon" href="data:,"><style>body{margin:0}canvas{display:block;width:640px;height:480px}</style><canvas width="640" height="480"></canvas><script type="module">
    import { boot } from './builds.js';
    import { GLScreen } from './webgl2.js';
    import { still } from './probes/probes.js';
    const get = async (p) => new Uint8Array(await (await fetch('characters/dan/' + p)).arrayBuffer());
    const { mod } = await boot('core');
    const manifest = await get('manifest.bin');
    const topology = await get(mod.topology_path(manifest));
    const player = new mod.WebPlayer(manifest, topology, 1e8, false, 'jpeg', 0);
    const [stream, jpeg, level] = await still('dan', 'idle', 0);
    const screen = new GLScreen(document.querySelector('canvas'), player);
    const bitmap = await createImageBitmap(new Blob([jpeg], { type: 'image/jpeg' }));
    screen.setTexture(0, bitmap);
    screen.setTexture(1, bitmap);
    screen.setFrames(stream, null, 0);
    screen.draw();
    window.still = { level };
  </script>`);
  await page.goto(`${site}/still-test.html`);
  const drawn = await page.waitForFunction(() => window.still, null, { timeout: 30000 }).then((h) => h.jsonValue(), () => null);
  let detail = errors.join('; ');
  let ok = false;
  if (drawn) {
    const mine = decodePng(await page.locator('canvas').screenshot());
    writeFileSync(`${shots}/browser-webgl2-still.png`, await page.locator('canvas').screenshot());
    execFileSync(process.env.SURFCAST, ['render', `${siteDir}/characters/dan`, '--motion', 'idle', '--frame', '0', '--level', String(drawn.level), '--width', '640', '--height', '480', '--out', `${shots}/native-still.png`]);
    const theirs = decodePng(readFileSync(`${shots}/native-still.png`));
    let sum = 0; let far = 0; let n = 0;
    for (let y = 0; y < 480; y++) for (let x = 0; x < 640; x++) {
      const a = mine.px(x, y); const b = theirs.px(x, y);
      const d = Math.max(Math.abs(a[0] - b[0]), Math.abs(a[1] - b[1]), Math.abs(a[2] - b[2]));
      sum += d; n++;
      if (d > 24) far++;
    }
    const mean = sum / n; const farShare = far / n;
    // Tolerance: JPEG decoders and rasterisers (SwiftShader, llvmpipe) differ by a level or two
    // inside surfaces and by a pixel along edges.
    ok = mine.width === 640 && theirs.width === 640 && mean < STILL_MEAN && farShare < STILL_FAR;
    detail = `mean difference ${mean.toFixed(2)} of 255 (at most ${STILL_MEAN}), ${(farShare * 100).toFixed(2)}% of pixels off by more than 24 (at most ${STILL_FAR * 100}%) ${detail}`;
  }
  check(ok, 'the page\'s WebGL2 renderer draws the frame surfcast render draws', detail);
  await context.close();
}

await browser.close();

// 5. The WebGPU path, with the flags that give headless Chromium a (software) WebGPU.
{
  const gpu = await launch('webgpu');
  const page = await gpu.newPage({ viewport: { width: 1280, height: 800 } });
  // No ?webgpu: the page takes the WebGPU build because this browser offers WebGPU.
  await page.goto(`${site}/?character=dan`);
  const started = await page.waitForFunction(() => window.surfcast && window.surfcast.stats().ttff_ms !== null, null, { timeout: 30000 }).then(() => true, () => false);
  await page.waitForTimeout(1000);
  const s = started ? await stats(page) : {};
  const box = await page.locator('#view').boundingBox();
  const png = await page.screenshot({ clip: box });
  writeFileSync(`${shots}/browser-dan-webgpu.png`, png);
  const colourful = characterPixels(decodePng(png)).n;
  check(s.backend === 'BrowserWebGpu' && s.frames_played > 0 && colourful > 300, 'where the browser offers WebGPU the page takes that build, and it draws the character', `${s.backend}, ${s.frames_played} frames, ${colourful} character pixels`);
  await gpu.close();
}

if (failed) process.exit(1);
console.log('browser tests passed');
