// A modelled link in front of a site, for engines without CDP's network throttling (Firefox,
// WebKit): an HTTP proxy on 127.0.0.1 that holds each response's first byte for `latency` ms
// and hands every body over at one shared `bytesPerS`, in slices of 16 KiB taken in turn, as
// CDP's emulateNetworkConditions does for Chromium. Request and response heads pass unchanged
// (ranges, validators, compression), and caching is left to the page's headers.
//
// startLink(origin, { latency, bytesPerS }) -> { url, close() }

import http from 'node:http';

const SLICE = 16 * 1024;

export function startLink(origin, { latency = 50, bytesPerS = 1e6 } = {}) {
  const target = new URL(origin);
  const agent = new http.Agent({ keepAlive: true, maxSockets: 64 });
  // Responses with bytes to hand over: each { res, slices, ended, readyAt }; one slice at a
  // time from each in turn (the link shared evenly), at `bytesPerS` in all.
  const active = [];
  let turn = 0;
  let pumping = false;
  let clock = 0;
  const pump = () => {
    if (pumping) return;
    const now = Date.now();
    const ready = active.filter((r) => r.readyAt <= now && (r.slices.length || r.ended));
    if (!ready.length) {
      const next = Math.min(...active.map((r) => r.readyAt).filter((t) => t > now));
      if (Number.isFinite(next)) setTimeout(pump, next - now);
      return;
    }
    const r = ready[turn++ % ready.length];
    if (!r.headSent) { r.res.writeHead(r.status, r.headers); r.headSent = true; }
    const slice = r.slices.shift();
    if (!slice) {
      r.res.end();
      active.splice(active.indexOf(r), 1);
      setImmediate(pump);
      return;
    }
    r.res.write(slice);
    clock = Math.max(clock, now) + (slice.length / bytesPerS) * 1000;
    pumping = true;
    setTimeout(() => { pumping = false; pump(); }, Math.max(0, clock - now));
  };
  const server = http.createServer((req, res) => {
    const upstream = http.request({
      host: target.hostname,
      port: target.port,
      method: req.method,
      path: req.url,
      headers: { ...req.headers, host: target.host },
      agent,
    }, (up) => {
      const r = { res, status: up.statusCode, headers: up.headers, slices: [], ended: false, headSent: false, readyAt: Date.now() + latency };
      active.push(r);
      up.on('data', (data) => {
        for (let i = 0; i < data.length; i += SLICE) r.slices.push(data.subarray(i, i + SLICE));
        pump();
      });
      up.on('end', () => { r.ended = true; pump(); });
      up.on('error', () => { active.splice(active.indexOf(r), 1); res.destroy(); });
      res.on('close', () => {
        const i = active.indexOf(r);
        if (i >= 0) active.splice(i, 1);
        up.destroy();
      });
      setTimeout(pump, latency);
    });
    upstream.on('error', () => { if (!res.headersSent) res.writeHead(502); res.end(); });
    req.pipe(upstream);
  });
  return new Promise((resolve) => {
    server.listen(0, '127.0.0.1', () => {
      const { port } = server.address();
      resolve({ url: `http://127.0.0.1:${port}`, close: () => new Promise((r) => { server.closeAllConnections(); server.close(r); }) });
    });
  });
}
