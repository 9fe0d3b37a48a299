// The surfcast web player, the browser side of client-wasm's WebPlayer: the wasm holds the
// session (character, engine, scheduler, the drawing rules, the figures) and the renderer; the
// page does what the browser does best, in modules named after what they hold:
//   backend.js  which build (WebGPU, or the core one with webgl2.js) and its download
//   webgl2.js   the page's own WebGL2 renderer (what wgpu's draws), for browsers without WebGPU
//   playback.js one character's session, fetches and images, stepped from a frame loop
//   manifest.js what the page reads of a manifest before the wasm is in
//   fetcher.js  fetch() with byte ranges, bodies handed over as they arrive
//   images.js   the images the session asks for: JPEGs by createImageBitmap, AV1 by video.js
//   video.js    AV1 texture chunks through WebCodecs' VideoDecoder
//   controls.js motion buttons, parameter sliders and keys, the dance queue, the camera
//   panel.js    buffer bars and the stats line
//   element.js  the <surfcast-player> custom element
// This one opens a character: open() ties them together on requestAnimationFrame, drawn on a
// canvas by wgpu's renderer (WebGPU) or webgl2.js. surfcast-three.js draws the same playback in a three.js scene.

import { boot, preferred } from './backend.js';
import { Playback, fetchCharacter, now } from './playback.js';

// Off the way to the first frame: the controls and the panel are loaded while the wasm and the
// character download (open() awaits them once the GPU is up), the custom element after this
// module has run (elements on the page upgrade when it is defined).
const uiModules = Promise.all([import('./controls.js'), import('./panel.js')]);
import('./element.js');

/** The WebGL2 context's options (the page's renderer takes the context made early with them). */
const GL_OPTIONS = { antialias: false, alpha: false, depth: true, premultipliedAlpha: false };

/** wgpu's renderer in the WebGPU build, behind the page's screen calls. */
function wgpuScreen(player, gpu) {
  player.attach(gpu);
  return {
    backend: null, // the player's own ("BrowserWebGpu")
    setTexture: (slot, bitmap) => player.set_texture(slot, bitmap),
    played: () => {}, // the geometry went up in step()
    draw: () => player.draw(),
    resize: (w, h) => player.resize(w, h),
    orbit: (dyaw, dpitch) => player.orbit(dyaw, dpitch),
    zoom: (factor) => player.zoom(factor),
  };
}

/** Names of the characters the site's server lists (empty on a plain static host). */
export async function catalog(base = '') {
  const res = await fetch(`${base}api/characters`);
  if (!res.ok) throw new Error(`HTTP ${res.status}`);
  return (await res.json()).map((c) => c.name);
}

/**
 * Opens the character whose folder is `base` (a URL ending in '/') in `canvas`.
 * Options: ui (a document whose #motions, #keys, #parameters, #buffer, #stats, #status, #dance
 * elements the player fills), backend ('webgpu': wgpu's renderer, or 'webgl': the page's own
 * WebGL2 renderer on the core build; by default WebGPU where the browser has it), budget (bytes of chunks held), policy ('stream', or 'download-all': the paper's
 * client, for comparisons), onMotion (called with the motion's name when it changes), global
 * (false: no window.surfcast).
 */
export async function open(canvas, base, options = {}) {
  const ui = options.ui || null;
  const status = ui ? ui.getElementById('status') : null;
  const say = (text) => { if (status) status.textContent = text; };
  const baseUrl = new URL(base, location.href).href;
  say('loading the player…');
  // The manifest, the topology and the first chunks come while the wasm downloads and compiles.
  // Its first texture chunk decodes as soon as it is in: the page shows the character at once.
  const character = fetchCharacter(baseUrl, options.textures, { decodeEarly: true });
  const backend = options.backend || await preferred;
  // Without WebGPU the page draws with its own WebGL2 renderer (webgl2.js) from the
  // renderer-less build; with WebGPU, wgpu's renderer from the WebGPU build.
  const ownGl = backend === 'webgl';
  // The WebGL2 context comes up while the wasm downloads (the renderer takes this one). Until
  // its first picture the canvas is hidden (an opaque context shows black), and the frame
  // around it shows the sky's colour.
  canvas.style.visibility = 'hidden';
  // Making the context holds the page's thread for a while (tens of milliseconds where it
  // draws in software): not before the topology and the first chunks are asked for.
  const glModule = ownGl ? import('./webgl2.js') : null;
  const wasmP = boot(ownGl ? 'core' : backend);
  if (ownGl) {
    await character.asked;
    canvas.getContext('webgl2', GL_OPTIONS);
    // Its shaders too compile while the wasm downloads.
    glModule.then((m) => m.prepare(canvas)).catch(() => {});
  }
  let wasm = await wasmP;
  performance.mark('surfcast:wasm-ready');
  say('loading the character…');
  const loaded = await character.loaded(wasm);
  performance.mark('surfcast:topology');
  const dpr = Math.min(window.devicePixelRatio || 1, 2);
  const fit = () => {
    const r = canvas.getBoundingClientRect();
    return [Math.max(1, Math.round(r.width * dpr)), Math.max(1, Math.round(r.height * dpr))];
  };
  [canvas.width, canvas.height] = fit();
  // The player plans and fetches at once; the GPU comes up while the first chunks download.
  let screen = null;
  const playback = new Playback({
    wasm, baseUrl, ...loaded,
    budget: options.budget || 256e6,
    downloadAll: options.policy === 'download-all',
    bindTexture: (slot, bitmap) => screen?.setTexture(slot, bitmap),
  });
  performance.mark('surfcast:player-created');
  // The character's share of the page's view: the part of the viewport its canvas covers (0
  // scrolled out, which pauses it).
  const viewed = typeof IntersectionObserver === 'undefined' ? null : new IntersectionObserver((entries) => {
    const e = entries[entries.length - 1];
    const view = Math.max(1, innerWidth * innerHeight);
    const r = e.intersectionRect;
    playback.setWeight(e.isIntersecting ? Math.max(0.001, (r.width * r.height) / view) : 0);
  }, { threshold: [0, 0.01, 0.1, 0.25, 0.5, 0.75, 1] });
  viewed?.observe(canvas);
  const glScreen = async () => new (await (glModule || import('./webgl2.js'))).GLScreen(canvas, playback.player);
  if (ownGl) {
    screen = await glScreen();
  } else {
    try {
      screen = wgpuScreen(playback.player, await wasm.mod.Gpu.create(canvas));
    } catch (e) {
      if (options.backend === 'webgpu') throw e;
      // An adapter but no device or surface: the page's WebGL2 renderer it is, on a fresh canvas
      // (one that gave out a WebGPU context gives no other), with a player of the core build.
      const fresh = canvas.cloneNode();
      canvas.replaceWith(fresh);
      canvas = fresh;
      viewed?.disconnect();
      viewed?.observe(canvas);
      wasm = await boot('core');
      playback.rebuild(wasm);
      screen = await glScreen();
    }
  }
  const player = playback.player;
  performance.mark('surfcast:gpu-ready');
  // The first picture waits for the character's first frame (two seconds at most, then the
  // floor alone): where drawing is slow (a software rasterizer, whose every frame the
  // compositor reads back), a picture of the floor first holds the first chunks up behind it.
  let floorBy = performance.now() + 2000;
  const graph = playback.graph;
  const [{ controls }, { panel }] = await uiModules;
  // What the controls move: the session, and the camera of whatever draws.
  const control = {
    request: (m, t) => player.request(m, t),
    sequence: (ms, t) => player.sequence(ms, t),
    set_parameter: (i, v) => player.set_parameter(i, v),
    parameter: () => player.parameter(),
    reachable: () => player.reachable(),
    orbit: (dyaw, dpitch) => screen.orbit(dyaw, dpitch),
    zoom: (factor) => screen.zoom(factor),
  };
  const ctl = controls(ui, canvas, graph, () => control, now);
  const shown = panel(ui, graph);
  const stats = () => { const s = playback.stats(); if (screen.backend) s.backend = screen.backend; return s; };

  function updateUi() {
    const changed = playback.motionChange();
    if (changed !== null) {
      options.onMotion?.(changed);
      canvas.dispatchEvent(new CustomEvent('motionchange', { detail: { motion: changed } }));
    }
    const current = player.current_motion();
    ctl.update(current);
    shown.update(player, stats());
    say(playback.fetcher.error || (playback.firstFrameAt === null ? 'buffering…' : `${graph.name}: ${graph.motions[current].name}`));
  }

  let uiTick = 0;
  let disposed = false;
  // Whether the picture is out of date; the camera moves by pointer, wheel and keys.
  let needsDraw = true;
  for (const type of ['pointermove', 'pointerdown', 'wheel']) canvas.addEventListener(type, () => { needsDraw = true; }, { passive: true });
  window.addEventListener('keydown', () => { needsDraw = true; });
  function frame() {
    if (disposed) return;
    try {
      if (playback.tick()) {
        screen.played(player);
        needsDraw = true;
      }
      const [w, h] = fit();
      if (w !== canvas.width || h !== canvas.height) { canvas.width = w; canvas.height = h; screen.resize(w, h); needsDraw = true; }
      // Drawn when something changed (a new frame played, the size, the camera): the canvas
      // keeps its last picture meanwhile, and a display refreshing at 60 Hz does not redraw a
      // 25 fps character two times in three for nothing.
      let drew = false;
      if (player.playing() && needsDraw) {
        needsDraw = false;
        screen.draw();
        playback.drawn();
        drew = true;
      } else if (floorBy !== null && performance.now() >= floorBy) {
        screen.draw();
        drew = true;
      }
      // The first picture shows the canvas, once.
      if (drew && floorBy !== null) {
        floorBy = null;
        canvas.style.visibility = '';
      }
      if (++uiTick % 6 === 0) updateUi();
    } catch (e) {
      playback.fetcher.error = String(e.message || e);
    }
    requestAnimationFrame(frame);
  }
  requestAnimationFrame(frame);

  const api = {
    stats,
    graph,
    request: (name) => playback.request(name),
    setParameter: (node, value) => playback.setParameter(node, value),
    sequence: (names) => playback.sequence(names),
    /** Stops drawing and fetching for good, and frees the session. */
    dispose: () => {
      disposed = true;
      viewed?.disconnect();
      playback.dispose();
      if (window.surfcast === api) delete window.surfcast;
    },
  };
  if (options.global !== false) window.surfcast = api;
  return api;
}
