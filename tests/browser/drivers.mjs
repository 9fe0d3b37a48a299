// The browser engines besides Chromium, behind one small interface for the tests and the web
// benchmark: Firefox ESR through puppeteer-core over WebDriver BiDi, and WebKitGTK's MiniBrowser
// (Safari's engine) through WebKitWebDriver (W3C WebDriver over HTTP). Both are Debian's and
// both run headful: the process that calls these runs under `xvfb-run` (headless Firefox has no
// WebGL2 here, and MiniBrowser needs a display).
//
// chromium() is the same interface over playwright-core, for side-by-side figures.
//
// An engine: { name, version, goto(url), run(fn, ...args) (fn's source runs in the page; it may
// return a promise), screenshot() (PNG bytes), errors (page errors seen since goto), close() }.

import { spawn } from 'node:child_process';
import { createServer } from 'node:net';

export const FIREFOX = process.env.FIREFOX || '/usr/bin/firefox-esr';
export const MINIBROWSER = process.env.MINIBROWSER || '/usr/lib/x86_64-linux-gnu/webkit2gtk-4.1/MiniBrowser';
export const WEBKIT_DRIVER = process.env.WEBKIT_DRIVER || '/usr/bin/WebKitWebDriver';

// Collects the page's uncaught errors and rejections into window.__errors (WebDriver classic has
// no page-error events); installed after each navigation, so errors before it show as a page
// that never starts.
const COLLECT = `window.__errors = window.__errors || [];
if (!window.__collecting) {
  window.__collecting = true;
  addEventListener('error', (e) => window.__errors.push(String(e.message || e)));
  addEventListener('unhandledrejection', (e) => window.__errors.push(String(e.reason && e.reason.message || e.reason)));
}`;

/** Debian's Chromium with the tests' WebGL2 flags (chromium.mjs), headless, 1280x800; `init`:
 * a script every document runs first. */
export async function chromium(init = null) {
  const { launch } = await import('./chromium.mjs');
  const browser = await launch('webgl');
  const context = await browser.newContext({ viewport: { width: 1280, height: 800 } });
  if (init) await context.addInitScript(init);
  const page = await context.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e.message || e)));
  return {
    name: init ? 'chromium (script)' : 'chromium',
    version: browser.version(),
    errors,
    async goto(url) { errors.length = 0; await page.goto(url); },
    run: (fn, ...args) => page.evaluate(fn, ...args),
    screenshot: () => page.screenshot(),
    close: () => browser.close(),
  };
}

/** Firefox ESR, headful (under xvfb-run), 1280x800. */
export async function firefox() {
  const puppeteer = (await import(process.env.PUPPETEER_CORE || 'puppeteer-core')).default;
  const browser = await puppeteer.launch({
    browser: 'firefox',
    executablePath: FIREFOX,
    headless: false,
    defaultViewport: { width: 1280, height: 800 },
    extraPrefsFirefox: { 'network.http.http3.enable': false },
  });
  const page = await browser.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e.message || e)));
  return {
    name: 'firefox',
    version: await browser.version(),
    errors,
    async goto(url) { errors.length = 0; await page.goto(url); },
    run: (fn, ...args) => page.evaluate(fn, ...args),
    screenshot: async () => Buffer.from(await page.screenshot()),
    close: () => browser.close(),
  };
}

function freePort() {
  return new Promise((resolve, reject) => {
    const s = createServer();
    s.listen(0, '127.0.0.1', () => { const { port } = s.address(); s.close(() => resolve(port)); });
    s.on('error', reject);
  });
}

/** WebKitGTK's MiniBrowser through WebKitWebDriver, headful (under xvfb-run), 1280x800. */
export async function webkit() {
  const port = await freePort();
  const driver = spawn(WEBKIT_DRIVER, [`--port=${port}`], { stdio: ['ignore', 'ignore', 'inherit'] });
  const base = `http://127.0.0.1:${port}`;
  const call = async (method, path, body) => {
    const r = await fetch(base + path, { method, headers: { 'content-type': 'application/json' }, body: body && JSON.stringify(body) });
    const j = await r.json();
    if (j.value && j.value.error) throw new Error(`WebKitWebDriver ${method} ${path}: ${j.value.error}: ${j.value.message}`);
    return j.value;
  };
  let up = false;
  for (let i = 0; i < 100 && !up; i++) {
    try { await fetch(`${base}/status`); up = true; } catch { await new Promise((r) => setTimeout(r, 100)); }
  }
  if (!up) { driver.kill(); throw new Error(`WebKitWebDriver did not answer on port ${port}`); }
  const session = await call('POST', '/session', {
    capabilities: { alwaysMatch: { 'webkitgtk:browserOptions': { binary: MINIBROWSER, args: ['--automation'] } } },
  });
  const id = session.sessionId;
  await call('POST', `/session/${id}/window/rect`, { width: 1280, height: 800 }).catch(() => {});
  const errors = [];
  const run = async (fn, ...args) => {
    const script = `const done = arguments[arguments.length - 1];
      ${COLLECT}
      Promise.resolve().then(() => (${fn})(...Array.from(arguments).slice(0, -1)))
        .then((value) => done({ value, errors: window.__errors.splice(0) }), (e) => done({ thrown: String(e && e.message || e), errors: window.__errors.splice(0) }));`;
    const r = await call('POST', `/session/${id}/execute/async`, { script, args });
    errors.push(...r.errors);
    if (r.thrown !== undefined) throw new Error(r.thrown);
    return r.value;
  };
  return {
    name: 'webkit',
    version: session.capabilities.browserVersion,
    errors,
    async goto(url) {
      errors.length = 0;
      await call('POST', `/session/${id}/url`, { url });
      await run(() => true);
    },
    run,
    screenshot: async () => Buffer.from(await call('GET', `/session/${id}/screenshot`), 'base64'),
    async close() {
      await call('DELETE', `/session/${id}`).catch(() => {});
      driver.kill();
    },
  };
}

/** Polls `fn` in the page until it returns something truthy (or `ms` pass: null). */
export async function waitFor(engine, fn, ms = 30000) {
  const until = Date.now() + ms;
  while (Date.now() < until) {
    const v = await engine.run(fn).catch(() => null);
    if (v) return v;
    await new Promise((r) => setTimeout(r, 250));
  }
  return null;
}

/** A page script that makes the browser one without AV1 decoding: VideoDecoder.isConfigSupported
 * refuses every `av01` codec string (the page then takes the H.264 ladder). */
export function refuseAv1() {
  if (!window.VideoDecoder) return;
  const ask = VideoDecoder.isConfigSupported.bind(VideoDecoder);
  VideoDecoder.isConfigSupported = async (config) => (config.codec.startsWith('av01') ? { supported: false, config } : ask(config));
}

/** Chromium as a browser without AV1 decoding ({@link refuseAv1}). */
export function chromiumWithoutAv1() {
  return chromium(refuseAv1);
}
