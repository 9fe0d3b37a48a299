// AV1 texture chunks through WebCodecs: each chunk is one closed group of pictures, fed to a
// VideoDecoder from its key frame; the frames the session wants become ImageBitmaps, and every
// VideoFrame is closed as soon as it is copied (a decoded 1024 frame holds 1.5 MB or more).

/** Whether this browser decodes every one of `codecs` (AV1 codec strings) with WebCodecs. */
export async function decodesAll(codecs) {
  if (!codecs.length || typeof VideoDecoder === 'undefined' || typeof EncodedVideoChunk === 'undefined') return false;
  try {
    const answers = await Promise.all(codecs.map((codec) => VideoDecoder.isConfigSupported({ codec, optimizeForLatency: true })));
    return answers.every((a) => a.supported);
  } catch {
    return false;
  }
}

/** Streams of decoded chunks: one VideoDecoder per chunk being drawn, the oldest closed first. */
export class VideoChunks {
  /**
   * codecOf(level) names a level's codec string; ready(motion, frame, level, bitmap) takes a
   * decoded image; failed(motion, frame) is told of each wanted frame of a chunk that did not
   * decode, cancelled(motion, frame) of each one given up when its decoder was closed.
   */
  constructor(codecOf, ready, failed, cancelled, maxStreams = 4) {
    this.codecOf = codecOf;
    this.ready = ready;
    this.failed = failed;
    this.cancelled = cancelled;
    this.maxStreams = maxStreams;
    this.streams = new Map(); // "motion:first:level" -> stream
    this.decoded = 0; // frames out of the decoders
    this.decodeMs = 0; // time from feeding a frame to its output, summed
  }

  /** Decodes frame `frame` of motion `motion` at `level`, whose chunk starts at frame `first`
   * and holds the temporal units `units` (from the key frame). */
  want(motion, frame, level, first, units) {
    const key = `${motion}:${first}:${level}`;
    let s = this.streams.get(key);
    const index = frame - first;
    if (index < 0 || index >= units.length) { this.cancelled(motion, frame); return; }
    if (s && index < s.fed && !s.want.has(index)) {
      // Fed past it already (it was not wanted then): start the chunk again.
      this.close(key);
      s = null;
    }
    if (!s) s = this.open(key, motion, first, level);
    if (!s) { this.cancelled(motion, frame); return; }
    s.used = performance.now();
    s.want.add(index);
    while (s.fed <= index) {
      const i = s.fed++;
      s.fedAt.set(i, performance.now());
      s.decoder.decode(new EncodedVideoChunk({ type: i === 0 ? 'key' : 'delta', timestamp: i, data: units[i] }));
    }
    // The whole chunk is in: let the decoder give out what it holds.
    if (s.fed === units.length && !s.flushed) {
      s.flushed = true;
      s.decoder.flush().catch(() => {});
    }
  }

  open(key, motion, first, level) {
    while (this.streams.size >= this.maxStreams) {
      let oldest = null;
      for (const [k, s] of this.streams) if (!oldest || s.used < this.streams.get(oldest).used) oldest = k;
      this.close(oldest);
    }
    const s = { motion, first, level, fed: 0, want: new Set(), fedAt: new Map(), used: performance.now(), flushed: false, decoder: null };
    try {
      s.decoder = new VideoDecoder({
        output: (frame) => this.output(s, frame),
        error: () => this.error(key, s),
      });
      s.decoder.configure({ codec: this.codecOf(level), optimizeForLatency: true });
    } catch {
      return null;
    }
    this.streams.set(key, s);
    return s;
  }

  output(s, frame) {
    const index = frame.timestamp;
    this.decoded += 1;
    const fed = s.fedAt.get(index);
    if (fed !== undefined) this.decodeMs += performance.now() - fed;
    if (!s.want.delete(index)) { frame.close(); return; }
    createImageBitmap(frame).then((bitmap) => {
      frame.close();
      this.ready(s.motion, s.first + index, s.level, bitmap);
    }, () => {
      frame.close();
      this.failed(s.motion, s.first + index);
    });
  }

  error(key, s) {
    if (this.streams.get(key) === s) this.streams.delete(key);
    for (const index of s.want) this.failed(s.motion, s.first + index);
    s.want.clear();
  }

  close(key) {
    const s = this.streams.get(key);
    if (!s) return;
    this.streams.delete(key);
    if (s.decoder.state !== 'closed') s.decoder.close();
    // Frames still wanted from it are asked for again by the session.
    for (const index of s.want) this.cancelled(s.motion, s.first + index);
    s.want.clear();
  }

  clear() {
    for (const key of [...this.streams.keys()]) this.close(key);
  }
}
