// Video texture chunks (AV1, H.264) through WebCodecs: each chunk is one closed group of pictures, fed to a
// VideoDecoder from its key frame on a worker's thread; the frames the session wants (and, while
// the chunk plays, those after them at the page's pace) come to the page and become
// ImageBitmaps, and every VideoFrame is closed as soon as it is copied (a decoded 1024 frame
// holds 1.5 MB or more).

/** Feeds a chunk's temporal units to `decoder`, the key frame first; timestamps are indices. */
export function feed(decoder, units) {
  units.forEach((data, i) => decoder.decode(new EncodedVideoChunk({ type: i === 0 ? 'key' : 'delta', timestamp: i, data })));
}

// What this browser said of each codec string and acceleration (the boot's texture range and
// the player's ladder ask of the same strings).
const asked = new Map();

/**
 * Of `ladders` (`[[codec, [codec string, ...]], ...]`, the manifest's video ladders in its
 * order), the codecs whose every string this browser's WebCodecs decodes, preferred first:
 * those it decodes in hardware (`hardwareAcceleration: 'prefer-hardware'`), then those it
 * decodes at all, each group in the manifest's order (AV1, then H.264).
 */
export async function decodableLadders(ladders) {
  if (typeof VideoDecoder === 'undefined' || typeof EncodedVideoChunk === 'undefined') return [];
  const decodes = (codec, hardwareAcceleration) => {
    const key = `${codec} ${hardwareAcceleration}`;
    const support = () => VideoDecoder.isConfigSupported({ codec, optimizeForLatency: true, hardwareAcceleration });
    if (!asked.has(key)) asked.set(key, Promise.resolve().then(support).then((r) => r.supported === true, () => false));
    return asked.get(key);
  };
  const every = async (strings, how) => strings.length > 0 && (await Promise.all(strings.map((c) => decodes(c, how)))).every(Boolean);
  const rated = await Promise.all(ladders.map(async ([codec, strings]) => ({
    codec,
    hardware: await every(strings, 'prefer-hardware'),
    any: await every(strings, 'no-preference'),
  })));
  return [...rated.filter((r) => r.hardware), ...rated.filter((r) => !r.hardware && r.any)].map((r) => r.codec);
}

/**
 * The decoding side of VideoChunks. Takes `{ id, codec, first, from, want, certain, stride,
 * units }` (decode a chunk whose first frame is `first`: of its frames from index `from` on,
 * those in `want` are handed over and, while `certain`, as playback moves forward through
 * them, those whose number is a multiple of `stride`), `{ id, want, certain, stride }` (more
 * frames wanted), `{ close: id }`, and `{ warm: codec }` (a decoder configured now, for the
 * next chunk to take) or `{ cool: true }` (that one closed). Answers through `post`:
 * `{ id, index, frame }` per frame handed over (the VideoFrame transferred), then
 * `{ id, done, decoded }` after the chunk's last frame, or `{ id, failed, decoded }`. It names
 * only `feed` and what workers have too: it runs in a worker of its own where the page may start
 * one, else in the page.
 */
function chunkDecoder(post) {
  const jobs = new Map(); // id -> { decoder, from, want, certain, decoded }
  // A decoder configured ahead of the first chunk (a browser's first decoder takes tens of
  // milliseconds to come up), with the handlers its job will give it.
  let spare = null;
  const configure = (decoder, codec) => { decoder.configure({ codec, optimizeForLatency: true }); return decoder; };
  const fresh = (codec, output, error) => {
    const taken = spare?.decoder.state === 'configured' ? spare : null;
    spare = null;
    if (!taken) return configure(new VideoDecoder({ output, error }), codec);
    Object.assign(taken, { output, error });
    return taken.codec === codec ? taken.decoder : configure(taken.decoder, codec);
  };
  return ({ warm, cool, close, id, codec, first, from, want, certain, stride, units }) => {
    if (warm !== undefined || cool) {
      if (spare && spare.decoder.state !== 'closed') spare.decoder.close();
      spare = null;
      if (warm === undefined) return;
      try {
        const s = { codec: warm, output: (f) => f.close(), error: () => { if (spare === s) spare = null; } };
        s.decoder = configure(new VideoDecoder({ output: (f) => s.output(f), error: (e) => s.error(e) }), warm);
        spare = s;
      } catch {
        spare = null;
      }
      return;
    }
    if (close !== undefined) {
      const job = jobs.get(close);
      jobs.delete(close);
      if (job?.decoder && job.decoder.state !== 'closed') job.decoder.close();
      return;
    }
    const held = jobs.get(id);
    if (held || !units) {
      // More frames wanted of a chunk decoding (or done already: nothing to do).
      for (const i of want) held?.want.add(i);
      if (held) Object.assign(held, { certain: held.certain || certain, stride });
      return;
    }
    const job = { decoder: null, first, from, want: new Set(want), certain, stride, decoded: 0 };
    jobs.set(id, job);
    const live = () => jobs.get(id) === job;
    const fail = () => {
      if (!live()) return;
      jobs.delete(id);
      if (job.decoder && job.decoder.state !== 'closed') job.decoder.close();
      post({ id, failed: true, decoded: job.decoded });
    };
    const output = (frame) => {
      job.decoded += 1;
      const index = frame.timestamp;
      const wanted = job.want.has(index) || (job.certain && (job.first + index) % job.stride === 0);
      if (index < job.from || !wanted || !live()) { frame.close(); return; }
      post({ id, index, frame }, [frame]);
    };
    try {
      job.decoder = fresh(codec, output, fail);
      feed(job.decoder, units);
    } catch {
      fail();
      return;
    }
    job.decoder.flush().then(() => {
      if (!live()) return;
      jobs.delete(id);
      job.decoder.close();
      post({ id, done: true, decoded: job.decoded });
    }, () => {});
  };
}

/** A DedicatedWorker running `source`, started from a blob URL (which an embedding page of
 * another origin may start too). Throws where the page may not start one. */
export function blobWorker(source) {
  const url = URL.createObjectURL(new Blob([source], { type: 'text/javascript' }));
  try {
    return new Worker(url);
  } finally {
    URL.revokeObjectURL(url);
  }
}

// The worker says it is up; one without WebCodecs throws at its first message (the page then
// decodes itself).
const DECODER_WORKER = `${feed}\n${chunkDecoder}
const take = chunkDecoder((m, transfer) => postMessage(m, transfer));
onmessage = ({ data }) => {
  if (typeof VideoDecoder === 'undefined') throw new Error('no WebCodecs in workers');
  take(data);
};
postMessage({ up: true });`;

/** Where chunks decode: a worker (`blobWorker`), started once the page has decoded its first chunk and used once it is up; the page
 * itself until then (starting a worker takes a core for a while: not while the first frame
 * loads) and for good where a content policy refuses the worker or it fails (`lost()` hears of
 * that, the jobs sent to it being gone). A job stays where it started. */
function decodingThread(answer, lost) {
  const where = new Map(); // job id -> 'worker' | 'page'
  const thread = { worker: false, stop: () => {} }; // worker: the worker is up and used
  let worker = null;
  const start = () => {
    try {
      worker = blobWorker(DECODER_WORKER);
    } catch {
      return;
    }
    thread.stop = () => worker.terminate();
    worker.onmessage = ({ data }) => {
      if (data.up) thread.worker = true; else told(data);
    };
    worker.onerror = (e) => {
      e.preventDefault();
      worker.terminate();
      thread.worker = false;
      for (const [id, side] of where) if (side === 'worker') where.set(id, 'page');
      lost();
    };
  };
  const told = (m) => {
    if (m.done || m.failed) where.delete(m.id);
    if (m.done && worker === null) start();
    answer(m);
  };
  const page = chunkDecoder(told);
  thread.send = (m) => {
    const id = m.close ?? m.id;
    if (m.units) where.set(id, thread.worker ? 'worker' : 'page');
    const side = where.get(id);
    if (m.close !== undefined) where.delete(id);
    if (side === 'worker') worker.postMessage(m); else page(m);
  };
  return thread;
}

/**
 * Decoded chunks: a chunk that plays is fed whole to its own VideoDecoder (a key frame, then
 * the rest), one that only a click would show up to the frame wanted, and flushed, so that no
 * frame waits in the decoder for input that is not coming. Of the frames from the first one
 * wanted on, those the session asked for become ImageBitmaps and, in a chunk that plays, one in
 * `strideOf()` (the session's image stride: every one while the page keeps up) of the rest, as
 * playback moves forward through them; the others are closed unseen. The decoders run on a
 * worker's thread (`chunkDecoder`), so that a page busy drawing does not hold them up (on the
 * page's thread their output waits for the page's turns: a few frames a second where the page
 * draws in software); this side keeps the books and makes the bitmaps. At most `maxDecoders` chunks decode at once (the current motion and a
 * blend's other one, with room).
 */
export class VideoChunks {
  /**
   * codecOf(level) names a level's codec string; ready(motion, frame, level, bitmap) takes a
   * decoded image; failed(motion, frame) is told of each wanted frame of a chunk that did not
   * decode, cancelled(motion, frame) of each one given up (too many decoders, or a frame the
   * decoder had already passed: it is asked for again); strideOf() is the session's image
   * stride.
   */
  constructor(codecOf, ready, failed, cancelled, strideOf = () => 1, maxDecoders = 4) {
    this.codecOf = codecOf;
    this.strideOf = strideOf;
    this.ready = ready;
    this.failed = failed;
    this.cancelled = cancelled;
    this.maxDecoders = maxDecoders;
    this.jobs = new Map(); // job id -> job (at most maxDecoders)
    this.nextId = 1;
    this.decoded = 0; // frames out of the decoders
    this.decodeMs = 0; // wall time of whole chunks, summed (per frame: divide by decoded)
    this.thread = decodingThread((m) => this.answer(m), () => this.clear());
  }

  /** Decodes frame `frame` of motion `motion` at `level`, whose chunk starts at frame `first`
   * and holds the temporal units `units` (from the key frame). `certain`: the frame is drawn
   * soon (not only if a click comes): with every decoder busy, it takes the place of the oldest
   * chunk that is only a click's alternative. */
  want(motion, frame, level, first, units, certain = true) {
    const index = frame - first;
    if (index < 0 || index >= units.length) { this.cancelled(motion, frame); return; }
    const job = [...this.jobs.values()].find((j) => j.motion === motion && j.first === first && j.level === level);
    if (job) {
      // Frames from job.from up to what it was fed are coming; another waits for the next
      // decode of the chunk.
      if (index < job.from || index >= job.fed) { this.cancelled(motion, frame); return; }
      if (!job.want.has(index) || (certain && !job.certain)) this.thread.send({ id: job.id, want: [index], certain, stride: this.strideOf() });
      job.want.add(index);
      job.certain ||= certain;
      return;
    }
    if (this.jobs.size >= this.maxDecoders && certain) {
      let oldest = null;
      for (const j of this.jobs.values()) if (!j.certain && (!oldest || j.started < oldest.started)) oldest = j;
      if (oldest) this.end(oldest, this.cancelled);
    }
    if (this.jobs.size >= this.maxDecoders) { this.cancelled(motion, frame); return; }
    // What plays is fed to the chunk's end; what a click would show, up to the frame wanted.
    const fed = certain ? units : units.slice(0, index + 1);
    const started = { id: this.nextId++, motion, first, level, from: index, fed: fed.length, certain, want: new Set([index]), started: performance.now() };
    this.jobs.set(started.id, started);
    this.thread.send({ id: started.id, codec: this.codecOf(level), first, from: index, want: [index], certain, stride: this.strideOf(), units: fed });
  }

  /** What the decoding side said of a job. */
  answer({ id, index, frame, done, failed, decoded }) {
    const job = this.jobs.get(id);
    if (!job) { frame?.close(); return; }
    if (index !== undefined) {
      const f = job.first + index;
      job.want.delete(index);
      createImageBitmap(frame).then((bitmap) => {
        frame.close();
        this.ready(job.motion, f, job.level, bitmap);
      }, () => {
        frame.close();
        this.failed(job.motion, f);
      });
      return;
    }
    this.decoded += decoded;
    if (done) this.decodeMs += performance.now() - job.started;
    // A wanted frame that never came out is asked for again.
    this.end(job, failed ? this.failed : this.cancelled, false);
  }

  /** Ends a chunk's decoding (done, given up or failed): `tell` (cancelled or failed) hears of
   * each wanted frame that did not come out; `close` stops its decoder. */
  end(job, tell, close = true) {
    this.jobs.delete(job.id);
    if (close) this.thread.send({ close: job.id });
    for (const index of job.want) tell(job.motion, job.first + index);
    job.want.clear();
  }

  /** Brings a decoder for `codec` up ahead of the first chunk, which then only decodes. */
  warm(codec) {
    if (codec && typeof VideoDecoder !== 'undefined') this.thread.send({ warm: codec });
  }

  clear() {
    for (const job of [...this.jobs.values()]) this.end(job, this.cancelled);
    this.thread.send({ cool: true });
  }

  /** Stops the decoding thread for good. */
  dispose() {
    this.clear();
    this.thread.stop();
  }
}
