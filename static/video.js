// AV1 texture chunks through WebCodecs: each chunk is one closed group of pictures, fed to a
// VideoDecoder from its key frame; the frames the session wants (and those after them in the
// chunk) become ImageBitmaps, and every VideoFrame is closed as soon as it is copied (a decoded
// 1024 frame holds 1.5 MB or more).

/** Feeds a chunk's temporal units to `decoder`, the key frame first; timestamps are indices. */
function feed(decoder, units) {
  units.forEach((data, i) => decoder.decode(new EncodedVideoChunk({ type: i === 0 ? 'key' : 'delta', timestamp: i, data })));
}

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

/**
 * Decoded chunks: a chunk wanted is fed whole to its own VideoDecoder (a key frame, then the
 * rest) and flushed, so that no frame waits in the decoder for input that is not coming; the
 * frames from the first one wanted to the chunk's end become ImageBitmaps (playback moves
 * forward through them), the earlier ones are closed unseen. At most `maxDecoders` chunks decode
 * at once (the current motion and a blend's other one, with room).
 */
export class VideoChunks {
  /**
   * codecOf(level) names a level's codec string; ready(motion, frame, level, bitmap) takes a
   * decoded image; failed(motion, frame) is told of each wanted frame of a chunk that did not
   * decode, cancelled(motion, frame) of each one given up (too many decoders, or a frame the
   * decoder had already passed: it is asked for again).
   */
  constructor(codecOf, ready, failed, cancelled, maxDecoders = 4) {
    this.codecOf = codecOf;
    this.ready = ready;
    this.failed = failed;
    this.cancelled = cancelled;
    this.maxDecoders = maxDecoders;
    this.jobs = new Map(); // "motion:first:level" -> job
    this.decoded = 0; // frames out of the decoders
    this.decodeMs = 0; // wall time of whole chunks, summed (per frame: divide by decoded)
  }

  /** Decodes frame `frame` of motion `motion` at `level`, whose chunk starts at frame `first`
   * and holds the temporal units `units` (from the key frame). `certain`: the frame is drawn
   * soon (not only if a click comes): with every decoder busy, it takes the place of the oldest
   * chunk that is only a click's alternative. */
  want(motion, frame, level, first, units, certain = true) {
    const key = `${motion}:${first}:${level}`;
    const index = frame - first;
    if (index < 0 || index >= units.length) { this.cancelled(motion, frame); return; }
    const job = this.jobs.get(key);
    if (job) {
      // Frames from job.from on are kept; an earlier one waits for the next decode of the chunk.
      if (index >= job.from) job.want.add(index); else this.cancelled(motion, frame);
      job.certain ||= certain;
      return;
    }
    if (this.jobs.size >= this.maxDecoders && certain) {
      let oldest = null;
      for (const [k, j] of this.jobs) if (!j.certain && (!oldest || j.started < this.jobs.get(oldest).started)) oldest = k;
      if (oldest) this.end(oldest, this.jobs.get(oldest), this.cancelled);
    }
    if (this.jobs.size >= this.maxDecoders) { this.cancelled(motion, frame); return; }
    this.start(key, motion, first, level, index, units, certain);
  }

  start(key, motion, first, level, from, units, certain) {
    const job = { motion, first, level, from, certain, want: new Set([from]), started: performance.now(), decoder: null };
    try {
      job.decoder = new VideoDecoder({ output: (f) => this.output(job, f), error: () => this.end(key, job, this.failed) });
      job.decoder.configure({ codec: this.codecOf(level), optimizeForLatency: true });
      feed(job.decoder, units);
    } catch {
      this.end(key, job, this.failed);
      return;
    }
    this.jobs.set(key, job);
    job.decoder.flush().then(() => {
      this.decodeMs += performance.now() - job.started;
      // A wanted frame that never came out is asked for again.
      this.end(key, job, this.cancelled);
    }, () => this.end(key, job, this.failed));
  }

  output(job, frame) {
    const index = frame.timestamp;
    this.decoded += 1;
    if (index < job.from) { frame.close(); return; }
    createImageBitmap(frame).then((bitmap) => {
      frame.close();
      this.ready(job.motion, job.first + index, job.level, bitmap);
    }, () => {
      frame.close();
      this.failed(job.motion, job.first + index);
    });
    job.want.delete(index);
  }

  /** Ends a chunk's decoding (done, given up or failed): `tell` (cancelled or failed) hears of
   * each wanted frame that did not come out. Closing a decoder rejects its flush, which ends
   * the job again with nothing left to tell. */
  end(key, job, tell) {
    if (this.jobs.get(key) === job) this.jobs.delete(key);
    if (job.decoder && job.decoder.state !== 'closed') job.decoder.close();
    for (const index of job.want) tell(job.motion, job.first + index);
    job.want.clear();
  }

  clear() {
    for (const [key, job] of [...this.jobs]) this.end(key, job, this.cancelled);
  }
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

/** measureDecodeRate in a DedicatedWorker (started from a blob URL, which an embedding page of
 * another origin may start too). */
export async function measureDecodeRateInWorker(codec, units, ms = 1000, bitmaps = false, rgba = false) {
  const url = URL.createObjectURL(new Blob([RATE_WORKER], { type: 'text/javascript' }));
  const worker = new Worker(url);
  try {
    return await new Promise((resolve, reject) => {
      worker.onmessage = (e) => resolve(e.data);
      worker.onerror = (e) => reject(new Error(e.message));
      worker.postMessage({ codec, units, ms, bitmaps, rgba });
    });
  } finally {
    worker.terminate();
    URL.revokeObjectURL(url);
  }
}
