// One character's playback in a page: its WebPlayer (the session: engine, scheduler, the
// drawing rules, the figures), its fetches (fetcher.js) and its images (images.js), stepped by
// tick() from the page's own frame loop; stats() and the control calls. The page's player
// (surfcast.js, the wgpu renderer) and the three.js adapter (surfcast-three.js, the page's scene)
// both drive it: what differs is only what draws.

import { readPrefix } from './manifest.js';
import { Fetcher, linkSeen } from './fetcher.js';
import { EarlyChunk, Images } from './images.js';
import { decodableLadders } from './video.js';

export const now = () => performance.now() / 1000;

// The page's one link per wasm build: every Playback of the page joins it (one throughput
// estimate, one order of fetches across the characters, one budget of bytes held).
const links = new WeakMap();
const linkOf = (wasm) => {
  if (!links.has(wasm)) links.set(wasm, new wasm.mod.WebLink());
  return links.get(wasm);
};
// The page's playbacks, hidden together with the tab.
const live = new Set();
if (typeof document !== 'undefined') document.addEventListener('visibilitychange', () => { for (const p of live) p.applyWeight(); });

async function bytes(url, range = null, signal = undefined) {
  const res = await fetch(url, { headers: range ? { Range: `bytes=${range.start}-${range.end - 1}` } : {}, signal });
  if (!res.ok || (range && res.status !== 206)) throw new Error(`${url}: HTTP ${res.status}`);
  return new Uint8Array(await res.arrayBuffer());
}

const ladderOf = (codec) => (codec.startsWith('av01.') ? 'av1' : codec.startsWith('avc1.') ? 'h264' : 'jpeg');

/**
 * Starts fetching the character in folder `baseUrl` (ending in '/') while the wasm downloads:
 * its manifest, then at once its topology and the chunks its first frame needs (both named in
 * the manifest's stable prefix; the texture chunk of the ladder this browser will take, as far
 * as the smallest level's codec string tells). `loaded(wasm)` then gives what a `Playback`
 * needs of them: the manifest, the topology (the one the manifest names, where its prefix did
 * not tell), the texture codecs to ask for, preferred first (the video ladders WebCodecs
 * decodes, `decodableLadders`: in hardware first, then AV1 before H.264; then JPEG), and the
 * early chunk fetches (`[{ path, start, end, body, abort }]`, for the Fetcher). `textures`
 * 'jpeg' asks for JPEG only, 'av1' or 'h264' for that video ladder only (then JPEG); `loaded`
 * may be given another (the early texture chunk is then of no use if its ladder differs).
 * `decodeEarly`: a video texture chunk starts decoding as soon as it is in (its range's
 * `pictures`), for a page that shows the character at once; not where it may be out of view.
 */
export function fetchCharacter(baseUrl, textures = null, { decodeEarly = false } = {}) {
  const manifestP = bytes(`${baseUrl}manifest.bin`);
  const prefixP = manifestP.then(readPrefix);
  const topologyP = prefixP.then((p) => (p ? bytes(`${baseUrl}${p.topology}`) : null));
  topologyP.catch(() => {});
  const earlyP = prefixP.then(async (p) => {
    if (!p || !p.boot.length || p.boot[0].codec !== '') return [];
    const byLadder = p.boot.slice(1).filter((r) => !textures || textures === ladderOf(r.codec) || ladderOf(r.codec) === 'jpeg');
    const video = textures === 'jpeg' ? [] : await decodableLadders(byLadder.filter((r) => ladderOf(r.codec) !== 'jpeg').map((r) => [ladderOf(r.codec), [r.codec]]));
    const texture = byLadder.find((r) => ladderOf(r.codec) === (video[0] || 'jpeg'));
    return [p.boot[0], texture].filter(Boolean).map((r) => {
      const controller = new AbortController();
      const body = bytes(`${baseUrl}${r.path}`, r, controller.signal);
      body.catch(() => {});
      const pictures = decodeEarly && r === texture && ladderOf(r.codec) !== 'jpeg' ? new EarlyChunk(body, r.codec) : null;
      return { ...r, body, pictures, abort: () => { controller.abort(); pictures?.close(); } };
    });
  }).catch(() => []);
  return {
    /** Settles once the topology and the first chunks are asked for (work that holds the
     * page's thread up should wait for it). */
    asked: earlyP.then(() => {}),
    async loaded(wasm, only = textures) {
      const manifest = await manifestP;
      const ladders = JSON.parse(wasm.mod.video_codec_strings(manifest)).filter(([codec]) => !only || only === codec);
      const video = only === 'jpeg' ? [] : await decodableLadders(ladders);
      const topology = (await topologyP) || await bytes(`${baseUrl}${wasm.mod.topology_path(manifest)}`);
      return { manifest, topology, codecs: [...video, 'jpeg'].join(','), early: await earlyP };
    },
  };
}

export class Playback {
  /**
   * wasm: a build from builds.js; baseUrl: the character's folder; manifest, topology, codecs,
   * early: from `fetchCharacter(baseUrl).loaded(wasm)`; budget: bytes of chunks held; downloadAll: the paper's client;
   * bindTexture(slot, bitmap): puts a decoded image in texture slot 0 (the frame) or 1 (a
   * blend's other frame), for whatever draws; shown: false where the owner learns whether the
   * character is in view only at its first setWeight or tick (a scene's camera): nothing is
   * decoded before then, so a character made behind the camera decodes nothing at all.
   */
  constructor({ wasm, baseUrl, manifest, topology, codecs, early = [], budget = 256e6, downloadAll = false, bindTexture, shown = true }) {
    this.wasm = wasm;
    this.args = [manifest, topology, budget, downloadAll, codecs];
    this.bindTexture = bindTexture;
    this.player = new wasm.mod.WebPlayer(...this.args, now());
    this.player.join(linkOf(wasm));
    // The first plan picks levels by what the boot's downloads showed of the link.
    const seen = linkSeen();
    if (seen) this.player.seed_link(seen.bytes, seen.busy_s, seen.rtt_s);
    this.weight = 1;
    this.applied = 1;
    live.add(this);
    this.graph = JSON.parse(this.player.graph());
    const pictures = early.find((e) => e.pictures)?.pictures || null;
    this.images = new Images(() => this.player, this.graph, (slot, bitmap) => this.bindTexture(slot, bitmap), pictures);
    this.decoding = shown;
    this.fetcher = new Fetcher(baseUrl, () => this.player, () => this.decoding && this.images.decode(), early);
    this.fetcher.plan();
    this.firstFrameAt = null; // page clock, ms
    this.fpsWindow = [];
    this.frameMs = []; // the player's own work per engine frame (not the GPU's)
    this.lastMotion = -1;
    this.disposed = false;
  }

  /** The same session from another build (the WebGPU build could not draw here): fetches and
   * images start again with a new player. */
  rebuild(wasm) {
    this.fetcher.abortAll();
    this.player.free();
    this.images.clear();
    this.wasm = wasm;
    this.player = new wasm.mod.WebPlayer(...this.args, now());
    this.player.join(linkOf(wasm));
    this.applied = 1;
    this.applyWeight();
    this.fetcher.plan();
  }

  /** The share of the page's view the character takes, 0 to 1 (the part of the viewport its
   * bounds cover): the link's order and the texture levels go by it. 0 (out of view, or the tab
   * hidden) pauses it: it holds its frame, decodes nothing and keeps only its current chunk;
   * shown again, it plays on at once. */
  setWeight(weight) {
    this.weight = Math.min(1, Math.max(0, Number(weight) || 0));
    this.applyWeight();
    this.decoding = true;
  }

  applyWeight() {
    if (this.disposed) return;
    const w = typeof document !== 'undefined' && document.visibilityState === 'hidden' ? 0 : this.weight;
    // Small moves of a visible character's share are not worth a message each frame.
    if (w === this.applied || (w > 0 && this.applied > 0 && Math.abs(w - this.applied) < 0.02)) return;
    this.applied = w;
    this.player.set_weight(w, now());
    if (w === 0) this.images.pause();
  }

  /** Plans and decodes, and plays the frames due (catching up when drawing is slow); true when
   * a new frame was played: its geometry is ready and its images bound. */
  tick() {
    if (this.disposed) return false;
    const work = performance.now();
    this.decoding = true;
    this.fetcher.plan();
    this.images.decode();
    const before = this.player.frames_played();
    const played = this.player.step(now()) === 1;
    if (played) this.images.bind();
    const steps = this.player.frames_played() - before;
    this.frameMs.push((performance.now() - work) / Math.max(1, steps));
    if (this.frameMs.length > 1200) this.frameMs.splice(0, 600);
    return played;
  }

  /** The page drew a frame of the character (for the frame rate and the time to first frame). */
  drawn() {
    this.fpsWindow.push(performance.now());
    if (this.firstFrameAt === null) {
      this.firstFrameAt = performance.now();
      performance.mark('surfcast:first-frame');
    }
  }

  /** The motion's name when it changed since the last call, else null. */
  motionChange() {
    const current = this.player.current_motion();
    if (current === this.lastMotion) return null;
    this.lastMotion = current;
    return this.graph.motions[current].name;
  }

  /** The session's report (the fields of `surfcast play --json`) with the page's own figures. */
  stats() {
    const s = JSON.parse(this.player.stats(now()));
    const t = performance.now();
    this.fpsWindow = this.fpsWindow.filter((x) => t - x < 1000);
    const sorted = this.frameMs.slice(-600).sort((a, b) => a - b);
    const heap = performance.memory ? performance.memory.usedJSHeapSize : null;
    // The link's figures are the headless player's settings; a page cannot know them.
    return { ...s, duration_s: now(), bandwidth_bytes_per_s: null, rtt_ms: null, ttff_ms: this.firstFrameAt, fps: this.fpsWindow.length, frame_ms_median: sorted.length ? sorted[sorted.length >> 1] : null, js_heap_bytes: heap, wasm_memory_bytes: this.wasm.memory.buffer.byteLength, video: this.images.videoStats(), fetch_log: this.fetcher.log.slice(), error: this.fetcher.error || null };
  }

  /** Asks for a motion by name; false when the character has none of that name. */
  request(name) {
    const i = this.graph.motions.findIndex((m) => m.name === name);
    if (i >= 0) this.player.request(i, now());
    return i >= 0;
  }

  /** Sets a parametric node's parameter (the node by index, name or parameter name). */
  setParameter(node, value) {
    const i = typeof node === 'number' ? node : this.graph.parametric.findIndex((p) => p.name === node || p.parameter === node);
    if (i >= 0) this.player.set_parameter(i, value);
    return i >= 0;
  }

  /** Queues motions by name, played in order through the graph. */
  sequence(names) {
    this.player.sequence(Uint16Array.from(names.map((n) => this.graph.motions.findIndex((m) => m.name === n)).filter((i) => i >= 0)), now());
  }

  /** Stops fetching and decoding for good and frees the session. */
  dispose() {
    if (this.disposed) return;
    this.disposed = true;
    live.delete(this);
    this.fetcher.abortAll();
    this.images.dispose();
    this.player.free();
  }
}
