// Browser tests in the engines besides Chromium: Firefox ESR and WebKitGTK (Safari's engine),
// Debian's, driven by drivers.mjs under xvfb-run. In each: the page plays dan with the AV1 Main
// (4:2:0) ladder through WebCodecs, draws the top level, shows the character, and three.html plays
// two characters. Run by `cargo xtask test`: xvfb-run -a node engines.mjs SITE_URL SCREENSHOT_DIR
// (env: PUPPETEER_CORE, FIREFOX, MINIBROWSER, WEBKIT_DRIVER).
//
// Each check prints one line; the process exits non-zero when any failed.

import { mkdirSync, writeFileSync } from 'node:fs';

import { firefox, webkit, waitFor } from './drivers.mjs';
import { characterPixels, decodePng } from './png.mjs';

const [site, shots] = process.argv.slice(2);
mkdirSync(shots, { recursive: true });
let failed = false;

function check(ok, what, detail = '') {
  console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}${detail ? `: ${detail}` : ''}`);
  if (!ok) failed = true;
}

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const sum = (a) => a.reduce((x, y) => x + y, 0);

async function testEngine(engine) {
  const tag = `${engine.name} ${engine.version}`;
  // 1. The page: dan plays with the ladder every engine decodes, at the top level.
  await engine.goto(`${site}/?character=dan`);
  const started = await waitFor(engine, () => window.surfcast && window.surfcast.stats().ttff_ms !== null, 60000);
  const first = started ? await engine.run(() => { const s = window.surfcast.stats(); return { ttff: s.ttff_ms, backend: s.backend }; }) : null;
  check(started !== null, `${tag}: dan reaches its first frame`, first ? `${first.ttff.toFixed(0)} ms, ${first.backend}` : 'no first frame in 60 s');
  if (!started) return;
  // The first chunks come at the smallest level, before any estimate: measured from 3 s on.
  await sleep(3000);
  const levelsOf = () => {
    const s = window.surfcast.stats();
    return {
      codec: s.texture_codec,
      strings: window.surfcast.graph.levels.map((l) => l.codec_string),
      levels: s.texture_level_histogram,
      psnr: s.displayed_texture_psnr_db,
      stalls: s.stalls,
      frames: s.frames_played,
      video: s.video,
    };
  };
  const a = await engine.run(levelsOf);
  await sleep(6000);
  const b = await engine.run(levelsOf);
  const drawn = b.levels.map((n, i) => n - (a.levels[i] || 0));
  const fps = (b.frames - a.frames) / 6;
  check(b.codec === 'av1' && b.strings.every((c) => c.startsWith('av01.0.')) && b.video && b.video.frames > 0,
    `${tag}: the page decodes the AV1 Main (4:2:0) ladder with WebCodecs`, `${b.codec} ${b.strings.join(', ')}, ${b.video?.frames} frames decoded`);
  check(sum(drawn) > 0 && drawn[0] >= sum(drawn) * 0.9, `${tag}: the top level on at least 90% of the frames drawn from 3 s on`,
    `levels ${JSON.stringify(drawn)}, ${b.psnr?.toFixed(1)} dB displayed, ${fps.toFixed(1)} frames/s, ${b.stalls} stalls`);
  const png = await engine.screenshot();
  writeFileSync(`${shots}/${engine.name}-dan.png`, png);
  const px = characterPixels(decodePng(png));
  check(px.n > 300, `${tag}: the character is in the picture`, `${px.n} character pixels`);
  check(engine.errors.length === 0, `${tag}: no page errors`, engine.errors.join('; '));

  // 2. three.html: two characters in one three.js scene, from the renderer-less build.
  await engine.goto(`${site}/three.html?characters=dan,ballet`);
  const both = await waitFor(engine, () => window.surfcastThree && window.surfcastThree.stats().length === 2 && window.surfcastThree.stats().every((s) => s.ttff_ms !== null), 60000);
  check(both !== null, `${tag}: three.html plays both characters`);
  if (both) {
    await sleep(5000);
    const s = await engine.run(() => window.surfcastThree.stats().map((c) => ({ codec: c.texture_codec, frames: c.frames_played, levels: c.texture_level_histogram })));
    check(s.every((c) => c.codec === 'av1' && c.frames > 0), `${tag}: three.html draws both from the AV1 ladder`, s.map((c) => `${c.codec} ${c.frames} frames, levels ${JSON.stringify(c.levels)}`).join('; '));
    const three = await engine.screenshot();
    writeFileSync(`${shots}/${engine.name}-three.png`, three);
    check(characterPixels(decodePng(three)).n > 300, `${tag}: three.html's picture shows the characters`);
    check(engine.errors.length === 0, `${tag}: three.html: no page errors`, engine.errors.join('; '));
  }
}

for (const start of [firefox, webkit]) {
  let engine = null;
  try {
    engine = await start();
    await testEngine(engine);
  } catch (e) {
    check(false, `${start.name}: the engine runs the tests`, String(e && e.stack || e));
  } finally {
    if (engine) await engine.close().catch(() => {});
  }
}
process.exit(failed ? 1 : 0);
