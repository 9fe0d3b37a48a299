// Texture images: the session says which to decode and which to free; they decode here, JPEGs
// with createImageBitmap and video chunks (AV1, H.264) with WebCodecs (video.js), off the main
// thread. Which
// image a frame draws with is the session's rule (client-wasm's session module), not this file's.

import { VideoChunks } from './video.js';

export class Images {
  /** player: () => the WebPlayer now; graph: its graph() (texture codec, levels, chunk frames);
   * bindTexture(slot, bitmap): puts an image where the frame is drawn from. */
  constructor(player, graph, bindTexture) {
    this.player = player;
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

  /** Frames the video decoders gave out, and their mean time from input to output (ms). */
  videoStats() {
    if (!this.video) return null;
    return { frames: this.video.decoded, mean_decode_ms: this.video.decoded ? this.video.decodeMs / this.video.decoded : null, decoders: this.video.jobs.size, worker: this.video.thread.worker };
  }

  /** Stops decoding, the images kept (a character out of view decodes nothing: its decoders
   * go to those in view). */
  pause() {
    this.video?.clear();
  }

  /** Stops decoding and frees every image (the session goes on: it asks for them again). */
  clear() {
    this.video?.clear();
    for (const b of this.bitmaps.values()) b.close();
    this.bitmaps.clear();
  }

  /** clear(), and the decoders' thread stopped for good. */
  dispose() {
    this.clear();
    this.video?.dispose();
  }
}
