// The network side of the player: the fetches the session plans, as fetch() with a byte range,
// each response body handed over as it arrives.

const now = () => performance.now() / 1000;

/**
 * What the page's own downloads so far show of the link (Resource Timing: the page, its modules,
 * the wasm, the manifest and topology): `{ bytes, busy_s, rtt_s }`, the bytes over the time they
 * were flowing (the union of the responses' bodies) and the least wait for a first byte; null
 * when too little came over the network to tell (a warm cache, a cross-origin host that hides
 * its timings).
 */
export function linkSeen() {
  if (typeof performance === 'undefined' || !performance.getEntriesByType) return null;
  const seen = [...performance.getEntriesByType('navigation'), ...performance.getEntriesByType('resource')]
    .filter((e) => e.transferSize > 0 && e.responseStart > 0 && e.responseEnd > e.responseStart)
    .sort((a, b) => a.responseStart - b.responseStart);
  let bytes = 0;
  let busy = 0;
  let end = -Infinity;
  let rtt = Infinity;
  for (const e of seen) {
    bytes += e.transferSize;
    busy += Math.max(0, e.responseEnd - Math.max(e.responseStart, end));
    end = Math.max(end, e.responseEnd);
    if (e.requestStart > 0) rtt = Math.min(rtt, e.responseStart - e.requestStart);
  }
  if (bytes < 32768 || busy < 10) return null;
  return { bytes, busy_s: busy / 1000, rtt_s: Number.isFinite(rtt) ? rtt / 1000 : NaN };
}

export class Fetcher {
  /**
   * base: the character's folder (a URL ending in '/'); player: () => the WebPlayer now;
   * onDone: called when a fetch is whole (its textures can start decoding); early: ranges
   * fetched before the player was up (`[{ path, start, end, body, abort }]`, body a promise of
   * the bytes): a planned fetch that starts where one of them does takes its bytes, and only
   * what lies past it comes over the network. The first plan takes them or never will (those
   * it leaves are aborted).
   */
  constructor(base, player, onDone, early = []) {
    this.base = base;
    this.player = player;
    this.onDone = onDone;
    this.early = early;
    this.inflight = new Map();
    this.log = [];
    this.error = '';
  }

  /** Starts and cancels what the session asks for now. */
  plan() {
    const p = JSON.parse(this.player().plan(now()));
    for (const id of p.cancel) {
      this.inflight.get(id)?.abort();
      this.inflight.delete(id);
      this.log.push({ t: now(), id, event: 'cancel' });
    }
    for (const r of p.start) this.start(r);
    for (const e of this.early) e.abort?.();
    this.early = [];
  }

  /** Drops every fetch (the player is being replaced). */
  abortAll() {
    for (const c of this.inflight.values()) c.abort();
    this.inflight.clear();
  }

  start(r) {
    const controller = new AbortController();
    const started = now();
    const player = this.player();
    this.inflight.set(r.id, controller);
    this.log.push({ t: started, id: r.id, event: 'start', path: r.path, start: r.start, end: r.end });
    const i = this.early.findIndex((e) => e.path === r.path && e.start === r.start && e.end <= r.end);
    const early = i >= 0 ? this.early.splice(i, 1)[0] : null;
    (async () => {
      let first = null;
      try {
        let from = r.start;
        const ahead = early ? await early.body.catch(() => null) : null;
        if (controller.signal.aborted) return;
        if (ahead) {
          player.data_ahead(r.id, ahead);
          from += ahead.length;
          this.log.push({ t: now(), id: r.id, event: 'early', bytes: ahead.length });
        }
        if (from < r.end) {
          const res = await fetch(`${this.base}${r.path}`, { headers: { Range: `bytes=${from}-${r.end - 1}` }, signal: controller.signal });
          if (res.status !== 206) throw new Error(`${r.path}: HTTP ${res.status}`);
          const reader = res.body.getReader();
          for (;;) {
            const { done, value } = await reader.read();
            if (done) break;
            if (first === null) first = now() - started;
            player.data(r.id, value);
          }
        }
        this.inflight.delete(r.id);
        this.log.push({ t: now(), id: r.id, event: 'done' });
        // No wait for a first byte was seen of a range wholly fetched early.
        player.done(r.id, true, now(), first ?? NaN);
        this.error = '';
        this.onDone();
      } catch (e) {
        if (controller.signal.aborted) return;
        this.inflight.delete(r.id);
        this.error = `${e.message || e}; playing on with what is loaded`;
        this.log.push({ t: now(), id: r.id, event: 'failed', detail: String(e.message || e) });
        player.done(r.id, false, now(), 0);
      }
    })();
  }
}
