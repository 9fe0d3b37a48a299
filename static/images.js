// Texture images: the session says which to decode and which to free; they decode here, JPEGs
// with createImageBitmap and video chunks (AV1, H.264) with WebCodecs (video.js), off the main
// thread. Which
// image a frame draws with is the session's rule (client-wasm's session module), not this file's.

import { VideoChunks, feed } from './video.js';

/** The images of a texture chunk container (SCTX, protocol/SPEC.md section 5), or null. */
function chunkImages(bytes) {
  const v = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  if (bytes.length < 16 || String.fromCharCode(...bytes.subarray(0, 4)) !== 'SCTX') return null;
  const count = v.getUint16(6, true);
  let at = 16 + 4 * count;
  const images = [];
  for (let i = 0; i < count && at <= bytes.length; i++) {
    const n = v.getUint32(16 + 4 * i, true);
    images.push(bytes.subarray(at, at + n));
    at += n;
  }
  return count > 0 && at === bytes.length ? images : null;
}

/**
 * A video texture chunk decoded as soon as it is in, before the player is up: the boot's first
 * texture chunk (`body`, a promise of its bytes; `codec`, its level's codec string). Its frames
 * wait as bitmaps for the session to ask for them (`take`), the first frame's picture ready by
 * the time the renderer is.
 */
export class EarlyChunk {
  constructor(body, codec) {
    this.units = null;
    this.frames = new Map(); // index -> promise of an ImageBitmap, or null where it did not decode
    this.closed = false;
    body.then((bytes) => {
      const units = chunkImages(bytes);
      if (!units || this.closed || typeof VideoDecoder === 'undefined') return;
      const waits = units.map(() => { let resolve; const p = new Promise((r) => { resolve = r; }); return { p, resolve }; });
      const none = () => { for (const w of waits) w.resolve(null); };
      const decoder = new VideoDecoder({
        output: (frame) => {
          const w = waits[frame.timestamp];
          createImageBitmap(frame).then((b) => { frame.close(); w.resolve(b); }, () => { frame.close(); w.resolve(null); });
        },
        error: none,
      });
      decoder.configure({ codec, optimizeForLatency: true });
      feed(decoder, units);
      // A frame the decoder never gave out (resolving twice changes nothing).
      decoder.flush().then(() => { decoder.close(); setTimeout(none, 1000); }, none);
      this.units = units;
      waits.forEach((w, i) => this.frames.set(i, w.p));
    }).catch(() => {});
  }

  /** Whether `unit` (a chunk's first unit, as the session gives it) is this chunk's. */
  holds(unit) {
    const mine = this.units?.[0];
    return !!mine && mine.length === unit.length && mine.every((b, i) => b === unit[i]);
  }

  /** The picture of frame `index`, once: a promise of an ImageBitmap (null where it did not
   * decode), or null where there is none (taken already, or not decoding). */
  take(index) {
    const p = this.frames.get(index);
    this.frames.delete(index);
    return p || null;
  }

  /** Frees the pictures no one took. */
  close() {
    this.closed = true;
    for (const p of this.frames.values()) p.then((b) => b?.close());
    this.frames.clear();
  }
}

export class Images {
  /** player: () => the WebPlayer now; graph: its graph() (texture codec, levels, chunk frames);
   * bindTexture(slot, bitmap): puts an image where the frame is drawn from; early: an
   * EarlyChunk (the first chunk, decoding since it came), or null. */
  constructor(player, graph, bindTexture, early = null) {
    this.player = player;
    this.early = early;
    this.earlyTaken = 0; // pictures of the early chunk the session took
    this.bindTexture = bindTexture;
    this.bitmaps = new Map(); // "motion:frame" -> ImageBitmap
    this.coded = graph.texture_codec === 'av1' || graph.texture_codec === 'h264';
    this.chunkFrames = graph.chunk_frames;
    this.video = this.coded
      ? new VideoChunks(
        (level) => graph.levels[level].codec_string,
        (m, f, level, bitmap) => this.decoded(this.player(), m, f, level, bitmap),
        (m, f) => this.player().image_failed(m, f),
        (m, f) => this.player().image_cancelled(m, f),
        () => this.player().image_stride(),
      )
      : null;
    // The first chunk comes at the smallest level.
    this.video?.warm(graph.levels[graph.levels.length - 1]?.codec_string);
  }

  decoded(p, m, f, level, bitmap) {
    if (p !== this.player() || !p.image_decoded(m, f, level)) { bitmap.close(); return; }
    const key = `${m}:${f}`;
    this.bitmaps.get(key)?.close();
    this.bitmaps.set(key, bitmap);
  }

  /** Starts decoding what the session wants next; frees what it no longer wants. */
  decode() {
    const p = this.player();
    for (const [m, f, level, certain] of JSON.parse(p.images_to_decode(12))) {
      if (this.coded) {
        const units = p.texture_units(m, f);
        if (!units.length) { p.image_cancelled(m, f); continue; }
        const first = f - (f % this.chunkFrames);
        // Asked of the early chunk only: a frame of another chunk may have the same index.
        const early = this.early?.holds(units[0]) ? this.early : null;
        const ahead = early?.take(f - first);
        if (ahead) {
          ahead.then((bitmap) => {
            if (!bitmap) { this.video.want(m, f, level, first, units, certain === 1); return; }
            this.earlyTaken += 1;
            this.decoded(p, m, f, level, bitmap);
          });
          continue;
        }
        // Playback has moved past the early chunk: what is left of it goes.
        if (this.early && !early && certain === 1) this.dropEarly();
        this.video.want(m, f, level, first, units, certain === 1);
        continue;
      }
      const jpeg = p.texture_jpeg(m, f);
      if (!jpeg) { p.image_cancelled(m, f); continue; }
      createImageBitmap(new Blob([jpeg], { type: 'image/jpeg' })).then(
        (bitmap) => this.decoded(p, m, f, level, bitmap),
        () => { if (p === this.player()) p.image_failed(m, f); },
      );
    }
    for (const [m, f] of JSON.parse(p.images_to_drop(64))) {
      const key = `${m}:${f}`;
      this.bitmaps.get(key)?.close();
      this.bitmaps.delete(key);
    }
  }

  /** Binds the images the session chose for the frame it played (none: the GPU keeps its own). */
  bind() {
    const p = this.player();
    const chosen = JSON.parse(p.current_images());
    if (!chosen) return;
    const bitmaps = chosen.map(([m, f]) => this.bitmaps.get(`${m}:${f}`));
    if (!bitmaps.every(Boolean)) return;
    // One sample draws from slot 0 only (the blend weight of slot 1 is 0).
    bitmaps.forEach((b, slot) => this.bindTexture(slot, b));
  }

  /** Frames the video decoders gave out, and their mean time from input to output (ms); the
   * early chunk's pictures the session took. */
  videoStats() {
    if (!this.video) return null;
    return { frames: this.video.decoded, mean_decode_ms: this.video.decoded ? this.video.decodeMs / this.video.decoded : null, decoders: this.video.jobs.size, worker: this.video.thread.worker, early: this.earlyTaken };
  }

  /** Stops decoding, the images kept (a character out of view decodes nothing: its decoders
   * go to those in view). */
  pause() {
    this.video?.clear();
    this.dropEarly();
  }

  dropEarly() {
    this.early?.close();
    this.early = null;
  }

  /** Stops decoding and frees every image (the session goes on: it asks for them again). */
  clear() {
    this.video?.clear();
    this.dropEarly();
    for (const b of this.bitmaps.values()) b.close();
    this.bitmaps.clear();
  }

  /** clear(), and the decoders' thread stopped for good. */
  dispose() {
    this.clear();
    this.video?.dispose();
  }
}
