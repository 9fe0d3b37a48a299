// The surfcast web player, the browser side of client-wasm's WebPlayer: the wasm holds the
// session (character, engine, scheduler, the drawing rules, the figures) and the renderer; the
// page does what the browser does best, in modules named after what they hold:
//   backend.js  which build (WebGPU or WebGL2) and its download
//   manifest.js what the page reads of a manifest before the wasm is in
//   fetcher.js  fetch() with byte ranges, bodies handed over as they arrive
//   images.js   the images the session asks for: JPEGs by createImageBitmap, AV1 by video.js
//   video.js    AV1 texture chunks through WebCodecs' VideoDecoder
//   controls.js motion buttons, parameter sliders and keys, the dance queue, the camera
//   panel.js    buffer bars and the stats line
//   element.js  the <surfcast-player> custom element
// This one opens a character: open() ties them together on requestAnimationFrame.

import { boot, preferred } from './backend.js';
import { topologyName } from './manifest.js';
import { Fetcher } from './fetcher.js';
import { Images } from './images.js';
import { decodesAll, measureDecodeRate, measureDecodeRateInWorker } from './video.js';

// Off the way to the first frame: the controls and the panel are loaded while the wasm and the
// character download (open() awaits them once the GPU is up), the custom element after this
// module has run (elements on the page upgrade when it is defined).
const uiModules = Promise.all([import('./controls.js'), import('./panel.js')]);
import('./element.js');

/** Names of the characters the site's server lists (empty on a plain static host). */
export async function catalog(base = '') {
  const res = await fetch(`${base}api/characters`);
  if (!res.ok) throw new Error(`HTTP ${res.status}`);
  return (await res.json()).map((c) => c.name);
}

async function bytes(url) {
  const res = await fetch(url);
  if (!res.ok) throw new Error(`${url}: HTTP ${res.status}`);
  return new Uint8Array(await res.arrayBuffer());
}

const now = () => performance.now() / 1000;

/**
 * Opens the character whose folder is `base` (a URL ending in '/') in `canvas`.
 * Options: ui (a document whose #motions, #keys, #parameters, #buffer, #stats, #status, #dance
 * elements the player fills), backend ('webgl' or 'webgpu'; by default WebGPU where the browser
 * has it), budget (bytes of chunks held), policy ('stream', or 'download-all': the paper's
 * client, for comparisons), onMotion (called with the motion's name when it changes), global
 * (false: no window.surfcast).
 */
export async function open(canvas, base, options = {}) {
  const ui = options.ui || null;
  const status = ui ? ui.getElementById('status') : null;
  const say = (text) => { if (status) status.textContent = text; };
  const baseUrl = new URL(base, location.href).href;
  say('loading the player…');
  // The manifest and the topology come while the wasm downloads and compiles.
  const manifestP = bytes(`${baseUrl}manifest.bin`);
  const topologyP = manifestP.then((m) => { const t = topologyName(m); return t ? bytes(`${baseUrl}${t}`) : null; });
  topologyP.catch(() => {});
  const backend = options.backend || await preferred;
  // The WebGL2 context comes up while the wasm downloads (wgpu takes this one: same options).
  if (backend === 'webgl') canvas.getContext('webgl2', { antialias: false });
  let wasm = await boot(backend);
  performance.mark('surfcast:wasm-ready');
  say('loading the character…');
  const manifest = await manifestP;
  // AV1 where WebCodecs decodes every AV1 level, else the JPEG ladder (options.textures: 'jpeg'
  // forces it).
  const av1 = options.textures !== 'jpeg' && await decodesAll(JSON.parse(wasm.mod.av1_codec_strings(manifest)));
  const codecs = av1 ? 'av1,jpeg' : 'jpeg';
  const topology = (await topologyP) || await bytes(`${baseUrl}${wasm.mod.topology_path(manifest)}`);
  performance.mark('surfcast:topology');
  const dpr = Math.min(window.devicePixelRatio || 1, 2);
  const fit = () => {
    const r = canvas.getBoundingClientRect();
    return [Math.max(1, Math.round(r.width * dpr)), Math.max(1, Math.round(r.height * dpr))];
  };
  [canvas.width, canvas.height] = fit();
  let firstFrameAt = null;
  let fpsWindow = [];
  let lastMotion = -1;
  const frameMs = []; // time in the player's own work per engine frame (not the GPU)
  // The player plans and fetches at once; the GPU comes up while the first chunks download.
  const budget = options.budget || 256e6;
  const downloadAll = options.policy === 'download-all';
  let player = new wasm.mod.WebPlayer(manifest, topology, budget, downloadAll, codecs, now());
  performance.mark('surfcast:player-created');
  const images = new Images(() => player, JSON.parse(player.graph()));
  const fetcher = new Fetcher(baseUrl, () => player, () => images.decode());
  fetcher.plan();
  let gpu;
  try {
    gpu = await wasm.mod.Gpu.create(canvas);
  } catch (e) {
    if (wasm.backend !== 'webgpu' || options.backend === 'webgpu') throw e;
    // An adapter but no device or surface: WebGL2 it is, from its own build, on a fresh canvas
    // (one that gave out a WebGPU context gives no other), with a player of that build.
    fetcher.abortAll();
    const fresh = canvas.cloneNode();
    canvas.replaceWith(fresh);
    canvas = fresh;
    player.free();
    images.clear();
    wasm = await boot('webgl');
    player = new wasm.mod.WebPlayer(manifest, topology, budget, downloadAll, codecs, now());
    fetcher.plan();
    gpu = await wasm.mod.Gpu.create(canvas);
  }
  player.attach(gpu);
  // The floor, while the character's first chunks come (this also readies the pipelines).
  player.draw();
  performance.mark('surfcast:gpu-ready');
  const graph = JSON.parse(player.graph());
  const [{ controls }, { panel }] = await uiModules;
  const ctl = controls(ui, canvas, graph, () => player, now);
  const shown = panel(ui, graph);

  function stats() {
    const s = JSON.parse(player.stats(now()));
    const t = performance.now();
    fpsWindow = fpsWindow.filter((x) => t - x < 1000);
    const sorted = frameMs.slice(-600).sort((a, b) => a - b);
    const heap = performance.memory ? performance.memory.usedJSHeapSize : null;
    // The link's figures are the headless player's settings; a page cannot know them.
    return { ...s, duration_s: now(), bandwidth_bytes_per_s: null, rtt_ms: null, ttff_ms: firstFrameAt, fps: fpsWindow.length, frame_ms_median: sorted.length ? sorted[sorted.length >> 1] : null, js_heap_bytes: heap, wasm_memory_bytes: wasm.memory.buffer.byteLength, video: images.videoStats(), fetch_log: fetcher.log.slice(), error: fetcher.error || null };
  }

  function updateUi() {
    const current = player.current_motion();
    if (current !== lastMotion) {
      lastMotion = current;
      options.onMotion?.(graph.motions[current].name);
      canvas.dispatchEvent(new CustomEvent('motionchange', { detail: { motion: graph.motions[current].name } }));
    }
    ctl.update(current);
    shown.update(player, stats());
    say(fetcher.error || (firstFrameAt === null ? 'buffering…' : `${graph.name}: ${graph.motions[current].name}`));
  }

  let uiTick = 0;
  // Set while decodeRate measures the decoder alone: the page neither plans, decodes nor draws.
  let held = false;
  // Whether the picture is out of date; the camera moves by pointer, wheel and keys.
  let needsDraw = true;
  for (const type of ['pointermove', 'pointerdown', 'wheel']) canvas.addEventListener(type, () => { needsDraw = true; }, { passive: true });
  window.addEventListener('keydown', () => { needsDraw = true; });
  function frame() {
    if (held) {
      requestAnimationFrame(frame);
      return;
    }
    try {
      const work = performance.now();
      fetcher.plan();
      images.decode();
      // The session plays the frames due (catching up when drawing is slow).
      const before = player.frames_played();
      if (player.step(now()) === 1) {
        images.bind();
        needsDraw = true;
      }
      const steps = player.frames_played() - before;
      frameMs.push((performance.now() - work) / Math.max(1, steps));
      if (frameMs.length > 1200) frameMs.splice(0, 600);
      const [w, h] = fit();
      if (w !== canvas.width || h !== canvas.height) { canvas.width = w; canvas.height = h; player.resize(w, h); needsDraw = true; }
      // Drawn when something changed (a new frame played, the size, the camera): the canvas
      // keeps its last picture meanwhile, and a display refreshing at 60 Hz does not redraw a
      // 25 fps character two times in three for nothing.
      if (player.playing() && needsDraw) {
        needsDraw = false;
        player.draw();
        fpsWindow.push(performance.now());
        if (firstFrameAt === null) {
          firstFrameAt = performance.now();
          performance.mark('surfcast:first-frame');
        }
      }
      if (++uiTick % 6 === 0) updateUi();
    } catch (e) {
      fetcher.error = String(e.message || e);
    }
    requestAnimationFrame(frame);
  }
  requestAnimationFrame(frame);

  const api = {
    stats,
    graph,
    request: (name) => { const i = graph.motions.findIndex((m) => m.name === name); if (i >= 0) player.request(i, now()); return i >= 0; },
    setParameter: (node, value) => { const i = typeof node === 'number' ? node : graph.parametric.findIndex((p) => p.name === node || p.parameter === node); if (i >= 0) player.set_parameter(i, value); return i >= 0; },
    /** AV1 decoding speed here (frames/s, with its level's size): the chunk of the motion
     * playing that holds frame 0, at the level held, decoded over and over for `ms`. With
     * `alone`, the page stops playing meanwhile, so the decoder has the machine to itself; with
     * `bitmaps`, each frame is also made an ImageBitmap, as the page does before drawing. */
    decodeRate: async (ms = 1000, { alone = false, bitmaps = false, rgba = false, worker = false } = {}) => {
      if (graph.texture_codec !== 'av1') return null;
      const m = player.current_motion();
      const units = player.texture_units(m, 0);
      const level = player.texture_level(m, 0);
      if (!units.length || level < 0) return null;
      const l = graph.levels[level];
      held = alone;
      try {
        const rate = worker ? await measureDecodeRateInWorker(l.codec_string, units, ms, bitmaps, rgba) : await measureDecodeRate(l.codec_string, units, ms, bitmaps, rgba);
        return { frames_per_s: rate, width: l.width, height: l.height, frames: units.length, alone, bitmaps, rgba, worker };
      } finally {
        held = false;
      }
    },
    sequence: (names) => player.sequence(Uint16Array.from(names.map((n) => graph.motions.findIndex((m) => m.name === n)).filter((i) => i >= 0)), now()),
  };
  if (options.global !== false) window.surfcast = api;
  return api;
}
