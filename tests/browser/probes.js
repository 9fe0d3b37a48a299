// Measurements that the benchmarks and browser tests load into a page of a built site
// (`dist::add_probes` puts this file in `probes/` and the bench build of the wasm in
// `pkg/bench/`, only where they ask for them): the shipped player carries none of it.
//
// - decodeRate(character, codec, ms, how): video decoding speed in this browser (WebCodecs), on
//   the chunk that holds frame 0 of the character's default motion at its largest level of
//   `codec`, in the page or on a worker.
// - geometryRate(character): geometry decoding speed in this browser's wasm.
// - still(character, motion, frame): one frame as `surfcast render` draws it.

import { blobWorker, feed } from '../video.js';

/** The bench build (the renderer-less build with its probes), loaded once. */
let bench = null;
export function benchBuild() {
  bench ??= (async () => {
    const m = await import('../pkg/bench/surfcast_client.js');
    await m.default({ module_or_path: new URL('../pkg/bench/surfcast_client_bg.wasm', import.meta.url) });
    return m;
  })();
  return bench;
}

const fetchBytes = async (url, range = null) => {
  const r = await fetch(url, range ? { headers: { Range: `bytes=${range[0]}-${range[1] - 1}` } } : {});
  if (!r.ok) throw new Error(`${url}: HTTP ${r.status}`);
  return new Uint8Array(await r.arrayBuffer());
};

/** A character's manifest and topology, and the packs `packs` names (their indices, or 'all')
 * whole; the others empty. */
export async function characterFiles(name, packs = []) {
  const m = await benchBuild();
  const url = (p) => new URL(`../characters/${name}/${p}`, import.meta.url);
  const manifest = await fetchBytes(url('manifest.bin'));
  const paths = JSON.parse(m.pack_paths(manifest));
  const topology = await fetchBytes(url(m.topology_path(manifest)));
  const got = await Promise.all(paths.map((p, i) => (packs === 'all' || packs.includes(i) ? fetchBytes(url(p)) : new Uint8Array(0))));
  return { m, manifest, topology, packs: got, url };
}

/**
 * Frames per second this browser decodes `units` (one chunk's temporal units, from its key
 * frame) at, over about `ms` milliseconds of repeated decoding; each frame is closed at once
 * (with `bitmaps` made an ImageBitmap first, with `rgba` copied out first). It names only
 * `feed` and what workers have too: measureDecodeRateInWorker runs its source in a worker.
 */
export async function measureDecodeRate(codec, units, ms = 1000, bitmaps = false, rgba = false) {
  let frames = 0;
  const pending = [];
  let buf = null;
  const output = bitmaps
    ? (f) => { pending.push(createImageBitmap(f).then((b) => { frames++; b.close(); }, () => {}).finally(() => f.close())); }
    : rgba
      ? (f) => {
        const options = { format: 'RGBA', colorSpace: 'srgb' };
        buf ??= new Uint8Array(f.allocationSize(options));
        pending.push(f.copyTo(buf, options).then(() => { frames++; }, () => {}).finally(() => f.close()));
      }
      : (f) => { frames++; f.close(); };
  const decoder = new VideoDecoder({ output, error: () => {} });
  decoder.configure({ codec, optimizeForLatency: true });
  const t0 = performance.now();
  while (performance.now() - t0 < ms) {
    feed(decoder, units);
    await decoder.flush();
    await Promise.all(pending.splice(0));
  }
  const rate = frames / ((performance.now() - t0) / 1000);
  decoder.close();
  return rate;
}

/** A worker's source that runs measureDecodeRate itself (with `feed`) on a thread of its own,
 * away from the page's drawing. */
const RATE_WORKER = `${feed}\n${measureDecodeRate}\nonmessage = async ({ data: { codec, units, ms, bitmaps, rgba } }) => postMessage(await measureDecodeRate(codec, units, ms, bitmaps, rgba));`;

/** measureDecodeRate in a DedicatedWorker (`blobWorker`). */
export async function measureDecodeRateInWorker(codec, units, ms = 1000, bitmaps = false, rgba = false) {
  const worker = blobWorker(RATE_WORKER);
  try {
    return await new Promise((resolve, reject) => {
      worker.onmessage = (e) => resolve(e.data);
      worker.onerror = (e) => reject(new Error(e.message));
      worker.postMessage({ codec, units, ms, bitmaps, rgba });
    });
  } finally {
    worker.terminate();
  }
}

/** Video decoding speed of a character's `codec` ('av1' or 'h264') here: frames/s over `ms` of
 * repeated decoding, with the level's size; `worker`: on a worker's thread; `bitmaps` / `rgba`:
 * each frame made an ImageBitmap / copied out, as the page does before drawing. Null when the
 * character has no such ladder. */
export async function decodeRate(name, codec, ms = 1000, { bitmaps = false, rgba = false, worker = false } = {}) {
  const { m, manifest, topology, url } = await characterFiles(name);
  const range = JSON.parse(m.probe_chunk_range(manifest, topology, codec));
  if (!range) return null;
  const chunk = await fetchBytes(url(range[0]), [range[1], range[2]]);
  const [codecString, width, units] = m.probe_chunk_units(manifest, topology, codec, chunk);
  const rate = worker ? await measureDecodeRateInWorker(codecString, units, ms, bitmaps, rgba) : await measureDecodeRate(codecString, units, ms, bitmaps, rgba);
  return { frames_per_s: rate, codec_string: codecString, width, frames: units.length, bitmaps, rgba, worker };
}

/** Geometry decoding speed in this browser's wasm (frames/s): every geometry chunk, verified
 * and decoded, the median of 5 runs. */
export async function geometryRate(name) {
  const { m, manifest, topology, packs } = await characterFiles(name, [0]);
  return m.decode_rate(manifest, topology, packs[0]);
}

/** One frame as `surfcast render` draws it: `[stream, jpeg, level]` (see `still` in
 * client-wasm's web/probes.rs). */
export async function still(name, motion, frame) {
  const { m, manifest, topology, packs } = await characterFiles(name, 'all');
  return m.still(manifest, topology, packs, motion, frame);
}
