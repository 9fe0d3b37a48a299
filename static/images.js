// Texture images: the session says which to decode and which to free; they decode here with
// createImageBitmap, off the main thread. Which image a frame draws with is the session's rule
// (client-wasm's session module), not this file's.

export class Images {
  /** player: () => the WebPlayer now. */
  constructor(player) {
    this.player = player;
    this.bitmaps = new Map(); // "motion:frame" -> ImageBitmap
  }

  /** Starts decoding what the session wants next; frees what it no longer wants. */
  decode() {
    const p = this.player();
    for (const [m, f, level] of JSON.parse(p.images_to_decode(12))) {
      const jpeg = p.texture_jpeg(m, f);
      if (!jpeg) { p.image_failed(m, f); continue; }
      createImageBitmap(new Blob([jpeg], { type: 'image/jpeg' })).then((bitmap) => {
        if (p !== this.player()) { bitmap.close(); return; }
        const key = `${m}:${f}`;
        this.bitmaps.get(key)?.close();
        this.bitmaps.set(key, bitmap);
        p.image_decoded(m, f, level);
      }, () => { if (p === this.player()) p.image_failed(m, f); });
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
    bitmaps.forEach((b, slot) => p.set_texture(slot, b));
  }

  clear() {
    for (const b of this.bitmaps.values()) b.close();
    this.bitmaps.clear();
  }
}
