// The surfcast web player: the browser side of client-wasm's WebPlayer. This file does what
// the browser does best (fetch() with byte ranges, createImageBitmap, requestAnimationFrame, the
// DOM); the wasm holds the character, the engine, the scheduler and the renderer.

// Two builds of the player: WebGPU where the browser offers it (it hands our WGSL to the browser
// as it is, so that build is small), WebGL2 otherwise. The page may insist with ?webgl or ?webgpu.
// The choice and the download start as this module loads, before any character is opened.
async function chooseBackend() {
  const q = new URLSearchParams(typeof location === 'undefined' ? '' : location.search);
  if (q.has('webgl')) return 'webgl';
  if (!navigator.gpu) return 'webgl';
  if (q.has('webgpu')) return 'webgpu';
  try {
    return (await navigator.gpu.requestAdapter()) ? 'webgpu' : 'webgl';
  } catch {
    return 'webgl';
  }
}

const booted = new Map();
function boot(backend) {
  if (!booted.has(backend)) {
    const dir = new URL(`./pkg/${backend}/`, import.meta.url);
    booted.set(backend, import(new URL('surfcast_client.js', dir).href).then(async (mod) => {
      const w = await mod.default({ module_or_path: new URL('surfcast_client_bg.wasm', dir) });
      return { backend, mod, memory: w.memory };
    }));
  }
  return booted.get(backend);
}
// The site's own page chose already (its head starts the download); other pages choose here.
const preferred = globalThis.surfcastBackend ?? chooseBackend();
preferred.then(boot);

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

// The topology's file name, read from the start of a manifest (protocol/SPEC.md section 2: the
// postcard body opens with name, chunk_frames and the topology's FileRef, in both versions), so
// that the topology downloads beside the wasm. The wasm checks the manifest and the topology's
// CRC-32 in full; null when anything looks off, and then the wasm's reading is used.
function topologyName(m) {
  if (m.length < 12 || String.fromCharCode(...m.subarray(0, 4)) !== 'SCMF') return null;
  let i = 12;
  const varint = () => {
    let v = 0;
    for (let shift = 0; shift < 35 && i < m.length; shift += 7) {
      const b = m[i++];
      v += (b & 0x7f) * 2 ** shift;
      if (b < 0x80) return v;
    }
    return -1;
  };
  const string = () => {
    const n = varint();
    if (n < 0 || i + n > m.length) return null;
    i += n;
    return new TextDecoder().decode(m.subarray(i - n, i));
  };
  if (string() === null || varint() < 0) return null;
  const path = string();
  return path && /^[A-Za-z0-9_-][A-Za-z0-9._-]{0,127}$/.test(path) ? path : null;
}

/**
 * Opens the character whose folder is `base` (a URL ending in '/') in `canvas`.
 * Options: ui (a document whose #motions, #keys, #buffer, #stats, #status, #dance elements the
 * player fills), backend ('webgl' or 'webgpu'; by default WebGPU where the browser has it),
 * budget (bytes of chunks held), policy ('stream', or 'download-all': the paper's client, for
 * comparisons), onMotion (called with
 * the motion's name when it changes).
 */
export async function open(canvas, base, options = {}) {
  const ui = options.ui || null;
  const el = (id) => (ui ? ui.getElementById(id) : null);
  const status = el('status');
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
  const topology = (await topologyP) || await bytes(`${baseUrl}${wasm.mod.topology_path(manifest)}`);
  performance.mark('surfcast:topology');
  const dpr = Math.min(window.devicePixelRatio || 1, 2);
  const fit = () => {
    const r = canvas.getBoundingClientRect();
    return [Math.max(1, Math.round(r.width * dpr)), Math.max(1, Math.round(r.height * dpr))];
  };
  [canvas.width, canvas.height] = fit();
  const fetchLog = [];
  const inflight = new Map();
  const images = new Map(); // "motion:frame" -> { level, bitmap } or { level, pending: true }
  let firstFrameAt = null;
  let lastError = '';
  let frames = 0;
  let staleFrames = 0; // frames drawn in a row with the images of an earlier one
  let fpsWindow = [];
  let lastMotion = -1;
  const frameMs = []; // time in the player's own work per display frame (not the GPU)
  // The player plans and fetches at once; the GPU comes up while the first chunks download.
  const budget = options.budget || 256e6;
  const downloadAll = options.policy === 'download-all';
  let player = new wasm.mod.WebPlayer(manifest, topology, budget, downloadAll);
  performance.mark('surfcast:player-created');
  plan();
  let gpu;
  try {
    gpu = await wasm.mod.Gpu.create(canvas);
  } catch (e) {
    if (wasm.backend !== 'webgpu' || options.backend === 'webgpu') throw e;
    // An adapter but no device or surface: WebGL2 it is, from its own build, on a fresh canvas
    // (one that gave out a WebGPU context gives no other), with a player of that build.
    for (const c of inflight.values()) c.abort();
    inflight.clear();
    const fresh = canvas.cloneNode();
    canvas.replaceWith(fresh);
    canvas = fresh;
    player.free();
    wasm = await boot('webgl');
    player = new wasm.mod.WebPlayer(manifest, topology, budget, downloadAll);
    plan();
    gpu = await wasm.mod.Gpu.create(canvas);
  }
  player.attach(gpu);
  // The floor, while the character's first chunks come (this also readies the pipelines).
  player.draw();
  performance.mark('surfcast:gpu-ready');
  const graph = JSON.parse(player.graph());

  function startFetch(r) {
    const controller = new AbortController();
    const started = now();
    inflight.set(r.id, controller);
    fetchLog.push({ t: started, id: r.id, event: 'start', path: r.path, start: r.start, end: r.end });
    (async () => {
      let first = null;
      try {
        const res = await fetch(`${baseUrl}${r.path}`, { headers: { Range: `bytes=${r.start}-${r.end - 1}` }, signal: controller.signal });
        if (res.status !== 206) throw new Error(`${r.path}: HTTP ${res.status}`);
        const reader = res.body.getReader();
        for (;;) {
          const { done, value } = await reader.read();
          if (done) break;
          if (first === null) first = now() - started;
          player.data(r.id, value);
        }
        inflight.delete(r.id);
        fetchLog.push({ t: now(), id: r.id, event: 'done' });
        player.done(r.id, true, now(), first ?? 0);
        lastError = '';
        // Its textures start decoding now rather than at the next display frame.
        decodeTextures();
      } catch (e) {
        if (controller.signal.aborted) return;
        inflight.delete(r.id);
        lastError = `${e.message || e}; playing on with what is loaded`;
        fetchLog.push({ t: now(), id: r.id, event: 'failed', detail: String(e.message || e) });
        player.done(r.id, false, now(), 0);
      }
    })();
  }

  function plan() {
    const p = JSON.parse(player.plan(now()));
    for (const id of p.cancel) {
      inflight.get(id)?.abort();
      inflight.delete(id);
      fetchLog.push({ t: now(), id, event: 'cancel' });
    }
    for (const r of p.start) startFetch(r);
  }

  function decodeTextures() {
    const wanted = JSON.parse(player.wanted_textures(12));
    const cap = Math.max(64, wanted.length + 16);
    const keep = new Set();
    for (const [m, f, level] of wanted) {
      const key = `${m}:${f}`;
      keep.add(key);
      const have = images.get(key);
      if (have && have.level <= level) continue;
      if (have && have.pending) continue;
      const jpeg = player.texture_jpeg(m, f);
      if (!jpeg) continue;
      images.set(key, { level, pending: true, old: have });
      createImageBitmap(new Blob([jpeg], { type: 'image/jpeg' })).then((bitmap) => {
        images.get(key)?.old?.bitmap?.close();
        images.set(key, { level, bitmap });
      }, () => images.delete(key));
    }
    for (const [key, v] of images) {
      if (!keep.has(key) && v.bitmap && images.size > cap) {
        v.bitmap.close();
        images.delete(key);
      }
    }
  }

  // A frame's decoded texture; while it is still decoding, the nearest decoded one of the same
  // motion up to two frames away (a texture a frame old is invisible, a stall is not).
  const bitmapOf = (m, f) => {
    for (const d of [0, -1, 1, -2, 2]) {
      const v = images.get(`${m}:${f + d}`);
      const b = v && (v.bitmap || v.old?.bitmap);
      if (b) return b;
    }
    return null;
  };

  // The images for a frame's samples ([motion, frame, weight] each), or null to wait. In a blend
  // the lighter sample (weight under a half) borrows the heavier one's image while its own is
  // still decoding: the first frames of a transition, right after a click, show the new motion's
  // shape at once and its texture a few frames later, instead of a stall.
  const texturesOf = (samples) => {
    const got = samples.map(([m, f]) => bitmapOf(m, f));
    if (got.length === 2 && !got.every(Boolean)) {
      const heavy = samples[0][2] >= samples[1][2] ? 0 : 1;
      if (!got[heavy] || samples[1 - heavy][2] >= 0.5) return null;
      got[1 - heavy] = got[heavy];
    }
    return got.length && got.every(Boolean) ? got : null;
  };

  // Controls: buttons per motion, keys per parameter, the dance queue, the camera.
  const buttons = [];
  const motionsEl = el('motions');
  if (motionsEl) {
    graph.motions.forEach((m, i) => {
      const b = ui.createElement('button');
      b.type = 'button';
      b.textContent = m.name.replaceAll('_', ' ');
      b.dataset.motion = String(i);
      b.addEventListener('click', () => {
        if (danceMode) { queue.push(i); drawQueue(); } else player.request(i, now());
      });
      motionsEl.append(b);
      buttons.push(b);
    });
  }
  const keyList = [['ArrowUp', 'ArrowDown'], ['PageUp', 'PageDown'], ['KeyW', 'KeyS']];
  const keysEl = el('keys');
  const paramValue = graph.parametric.map((p) => p.min);
  if (keysEl && graph.parametric.length) {
    keysEl.textContent = graph.parametric.map((p, i) => `${keyList[i % keyList.length].join('/').replaceAll('Arrow', '').replaceAll('Key', '')}: ${p.parameter} (${p.name})`).join(' · ');
  }
  const isDance = graph.parametric.length === 0 && graph.motions.every((m) => !m.loop);
  const danceMode = isDance && !!el('dance');
  const queue = [];
  const drawQueue = () => {
    const q = el('queue');
    if (!q) return;
    q.replaceChildren(...queue.map((i) => { const li = ui.createElement('li'); li.textContent = graph.motions[i].name; return li; }));
  };
  if (danceMode) {
    el('dance').hidden = false;
    el('play-dance').addEventListener('click', () => { if (queue.length) player.sequence(Uint16Array.from(queue)); });
    el('clear-dance').addEventListener('click', () => { queue.length = 0; drawQueue(); });
  }
  window.addEventListener('keydown', (e) => {
    graph.parametric.forEach((p, i) => {
      const [up, down] = keyList[i % keyList.length];
      const step = (p.max - p.min) / 10;
      if (e.code === up || e.code === down) {
        const v = Number.isNaN(player.parameter()) ? paramValue[i] : player.parameter();
        paramValue[i] = Math.min(p.max, Math.max(p.min, v + (e.code === up ? step : -step)));
        player.set_parameter(i, paramValue[i]);
        e.preventDefault();
      }
    });
    if (e.code === 'ArrowLeft') player.orbit(-0.1, 0);
    if (e.code === 'ArrowRight') player.orbit(0.1, 0);
  });
  let drag = null;
  canvas.addEventListener('pointerdown', (e) => { drag = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId); });
  canvas.addEventListener('pointermove', (e) => {
    if (!drag) return;
    player.orbit(-(e.clientX - drag[0]) * 0.01, (e.clientY - drag[1]) * 0.01);
    drag = [e.clientX, e.clientY];
  });
  canvas.addEventListener('pointerup', () => { drag = null; });
  canvas.addEventListener('wheel', (e) => { player.zoom(Math.exp(e.deltaY * 0.001)); e.preventDefault(); }, { passive: false });

  function updateUi() {
    const current = player.current_motion();
    if (current !== lastMotion) {
      lastMotion = current;
      options.onMotion?.(graph.motions[current].name);
      canvas.dispatchEvent(new CustomEvent('motionchange', { detail: { motion: graph.motions[current].name } }));
    }
    if (buttons.length) {
      const reachable = new Set(JSON.parse(player.reachable()));
      buttons.forEach((b, i) => {
        b.classList.toggle('playing', i === current);
        b.classList.toggle('reachable', reachable.has(i));
        b.disabled = !danceMode && i !== current && !reachable.has(i);
      });
    }
    const bufferEl = el('buffer');
    if (bufferEl) {
      const rows = JSON.parse(player.buffer());
      bufferEl.replaceChildren(...rows.map((cells, i) => {
        const row = ui.createElement('div');
        row.className = 'bar';
        const name = ui.createElement('span');
        name.className = 'name';
        name.textContent = graph.motions[i].name;
        const c = ui.createElement('span');
        c.className = 'cells';
        for (const level of cells) {
          const cell = ui.createElement('i');
          if (level >= 0) cell.className = `l${Math.min(level, 2)}`;
          c.append(cell);
        }
        row.append(name, c);
        return row;
      }));
    }
    const s = stats();
    const statsEl = el('stats');
    if (statsEl) {
      statsEl.textContent = `${s.fps.toFixed(0)} fps · ${(s.estimated_bytes_per_s * 8 / 1e6).toFixed(1)} Mbit/s measured · ${(s.cache_bytes / 1e6).toFixed(1)} MB cached · ${s.buffered_s.toFixed(1)} s buffered · first frame ${s.ttff_ms === null ? '…' : `${s.ttff_ms.toFixed(0)} ms`} · ${s.stalls} stalls · ${s.backend}`;
    }
    say(lastError || (firstFrameAt === null ? 'buffering…' : `${graph.name}: ${graph.motions[current].name}`));
  }

  function stats() {
    const s = JSON.parse(player.stats());
    const t = performance.now();
    fpsWindow = fpsWindow.filter((x) => t - x < 1000);
    const sorted = frameMs.slice(-600).sort((a, b) => a - b);
    const heap = performance.memory ? performance.memory.usedJSHeapSize : null;
    // The link's figures are the headless player's settings; a page cannot know them.
    return { ...s, duration_s: now(), bandwidth_bytes_per_s: null, rtt_ms: null, ttff_ms: firstFrameAt, fps: fpsWindow.length, frame_ms_median: sorted.length ? sorted[sorted.length >> 1] : null, js_heap_bytes: heap, wasm_memory_bytes: wasm.memory.buffer.byteLength, fetch_log: fetchLog.slice(), error: lastError || null };
  }

  let uiTick = 0;
  function frame() {
    try {
      const work = performance.now();
      plan();
      decodeTextures();
      // Catch up (up to three frames) when drawing is slower than the character's rate.
      let stepped = false;
      let steps = 0;
      for (let i = 0; i < 3; i++) {
        const peek = JSON.parse(player.peek());
        // A frame whose image is still decoding may keep the images on the GPU for up to
        // three frames (the same character, the same UV layout: after a cut or a click this
        // is invisible, a stall is not).
        const texturesReady = !!texturesOf(peek.samples) || (frames > 0 && staleFrames < 3);
        const r = player.step(now(), texturesReady);
        if (r !== 1) break;
        stepped = true;
        steps += 1;
        if (!player.behind(now())) break;
        decodeTextures();
      }
      if (stepped) {
        const cur = JSON.parse(player.current());
        const bitmaps = texturesOf(cur);
        staleFrames = bitmaps ? 0 : staleFrames + 1;
        (bitmaps || []).forEach((b, slot) => player.set_texture(slot, b));
        if (bitmaps?.length === 1) player.set_texture(1, bitmaps[0]);
      }
      // Per engine frame: a catch-up display frame did several.
      frameMs.push((performance.now() - work) / Math.max(1, steps));
      if (frameMs.length > 1200) frameMs.splice(0, 600);
      const [w, h] = fit();
      if (w !== canvas.width || h !== canvas.height) { canvas.width = w; canvas.height = h; player.resize(w, h); }
      if (JSON.parse(player.current()).length) {
        player.draw();
        frames += 1;
        fpsWindow.push(performance.now());
        if (firstFrameAt === null) {
          firstFrameAt = performance.now();
          performance.mark('surfcast:first-frame');
        }
      }
      if (++uiTick % 6 === 0) updateUi();
    } catch (e) {
      lastError = String(e.message || e);
    }
    requestAnimationFrame(frame);
  }
  requestAnimationFrame(frame);

  const api = {
    stats,
    graph,
    request: (name) => { const i = graph.motions.findIndex((m) => m.name === name); if (i >= 0) player.request(i, now()); return i >= 0; },
    setParameter: (node, value) => { const i = typeof node === 'number' ? node : graph.parametric.findIndex((p) => p.name === node || p.parameter === node); if (i >= 0) player.set_parameter(i, value); return i >= 0; },
    sequence: (names) => player.sequence(Uint16Array.from(names.map((n) => graph.motions.findIndex((m) => m.name === n)).filter((i) => i >= 0))),
  };
  if (options.global !== false) window.surfcast = api;
  return api;
}

/**
 * <surfcast-player src="https://HOST/characters/dan/" width="640" height="400" motion="walk"
 * controls></surfcast-player>: a character on any page. The module and the character may come
 * from another origin (the surfcast server allows cross-origin reads). Methods: play(name),
 * setParameter(node, value), sequence(names), stats(); event: `motionchange` (detail.motion).
 */
class SurfcastPlayer extends HTMLElement {
  static observedAttributes = ['width', 'height'];

  connectedCallback() {
    if (this.shadowRoot) return;
    const root = this.attachShadow({ mode: 'open' });
    root.innerHTML = `<style>
      :host { display: inline-block; position: relative; font: 13px system-ui, sans-serif; }
      canvas { display: block; width: 100%; height: 100%; border-radius: 6px; background: #b9c3d1; touch-action: none; }
      .controls { display: flex; flex-wrap: wrap; gap: 4px; margin-top: 4px; }
      .controls button { padding: 2px 8px; border: 1px solid #9aa6b5; border-radius: 4px; background: #fff; cursor: pointer; }
      .status { position: absolute; left: 8px; top: 6px; color: #1d232b; opacity: 0.8; }
    </style><div class="frame"><canvas></canvas></div><div class="status">loading…</div><div class="controls"></div>`;
    this.size();
    const canvas = root.querySelector('canvas');
    const status = root.querySelector('.status');
    open(canvas, this.getAttribute('src') || '', { global: false, onMotion: (m) => this.dispatchEvent(new CustomEvent('motionchange', { detail: { motion: m } })) }).then((api) => {
      this.api = api;
      status.textContent = '';
      const first = this.getAttribute('motion');
      if (first) api.request(first);
      if (this.hasAttribute('controls')) {
        const bar = root.querySelector('.controls');
        for (const m of api.graph.motions) {
          const b = document.createElement('button');
          b.type = 'button';
          b.textContent = m.name.replaceAll('_', ' ');
          b.addEventListener('click', () => api.request(m.name));
          bar.append(b);
        }
      }
      this.dispatchEvent(new Event('ready'));
    }, (e) => { status.textContent = `could not load: ${e.message || e}`; });
  }

  attributeChangedCallback() { this.size(); }

  size() {
    const frame = this.shadowRoot?.querySelector('.frame');
    if (!frame) return;
    frame.style.width = `${Number(this.getAttribute('width')) || 640}px`;
    frame.style.height = `${Number(this.getAttribute('height')) || 400}px`;
  }

  play(name) { return this.api?.request(name) ?? false; }
  setParameter(node, value) { return this.api?.setParameter(node, value) ?? false; }
  sequence(names) { this.api?.sequence(names); }
  stats() { return this.api?.stats() ?? null; }
}

if (typeof customElements !== 'undefined' && !customElements.get('surfcast-player')) customElements.define('surfcast-player', SurfcastPlayer);
