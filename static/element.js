// <surfcast-player>: a character on any page, in its own shadow DOM.

import { open } from './surfcast.js';

/**
 * <surfcast-player src="https://HOST/characters/dan/" width="640" height="400" motion="walk"
 * controls></surfcast-player>: a character on any page. The module and the character may come
 * from another origin (the surfcast server allows cross-origin reads). Methods: play(name),
 * setParameter(node, value), sequence(names), stats(), dispose(); `ready`, a promise of the
 * character's graph; events: `ready`, `motionchange` (detail.motion).
 */
class SurfcastPlayer extends HTMLElement {
  static observedAttributes = ['width', 'height'];

  constructor() {
    super();
    let settle;
    this.ready = new Promise((resolve, reject) => { settle = { resolve, reject }; });
    this.ready.catch(() => {});
    this.settle = settle;
  }

  connectedCallback() {
    if (this.shadowRoot) return;
    const root = this.attachShadow({ mode: 'open' });
    root.innerHTML = `<style>
      :host { display: inline-block; position: relative; font: 13px system-ui, sans-serif; }
      canvas { display: block; width: 100%; height: 100%; border-radius: 6px; background: #b9c3d1; touch-action: none; }
      .frame { border-radius: 6px; background: #b9c3d1; }
      .controls { display: flex; flex-wrap: wrap; gap: 4px; margin-top: 4px; }
      .controls button { padding: 2px 8px; border: 1px solid #9aa6b5; border-radius: 4px; background: #fff; cursor: pointer; }
      .controls label { display: inline-flex; align-items: center; gap: 4px; }
      .controls input[type=range] { width: 8rem; touch-action: none; }
      .status { position: absolute; left: 8px; top: 6px; color: #1d232b; opacity: 0.8; }
    </style><div class="frame"><canvas></canvas></div><div class="status">loading…</div><div class="controls"></div>`;
    this.size();
    const canvas = root.querySelector('canvas');
    const status = root.querySelector('.status');
    open(canvas, this.getAttribute('src') || '', { global: false, onMotion: (m) => this.dispatchEvent(new CustomEvent('motionchange', { detail: { motion: m } })) }).then((api) => {
      this.api = api;
      status.textContent = '';
      const first = this.getAttribute('motion');
      if (first) api.request(first);
      if (this.hasAttribute('controls')) {
        const bar = root.querySelector('.controls');
        for (const m of api.graph.motions) {
          const b = document.createElement('button');
          b.type = 'button';
          b.textContent = m.name.replaceAll('_', ' ');
          b.addEventListener('click', () => api.request(m.name));
          bar.append(b);
        }
        // A slider per parametric node's parameter (works by touch).
        for (const p of api.graph.parametric) {
          const label = document.createElement('label');
          const input = document.createElement('input');
          Object.assign(input, { type: 'range', min: String(p.min), max: String(p.max), step: String((p.max - p.min) / 100), value: String(p.min) });
          input.addEventListener('input', () => api.setParameter(p.name, Number(input.value)));
          label.append(`${p.parameter} `, input);
          bar.append(label);
        }
      }
      if (this.disposed) api.dispose();
      this.settle.resolve(api.graph);
      this.dispatchEvent(new Event('ready'));
    }, (e) => {
      status.textContent = `could not load: ${e.message || e}`;
      this.settle.reject(e);
    });
  }

  attributeChangedCallback() { this.size(); }

  size() {
    const frame = this.shadowRoot?.querySelector('.frame');
    if (!frame) return;
    frame.style.width = `${Number(this.getAttribute('width')) || 640}px`;
    frame.style.height = `${Number(this.getAttribute('height')) || 400}px`;
  }

  play(name) { return this.api?.request(name) ?? false; }
  setParameter(node, value) { return this.api?.setParameter(node, value) ?? false; }
  sequence(names) { this.api?.sequence(names); }
  stats() { return this.api?.stats() ?? null; }
  /** Stops drawing and fetching for good (the element stays, blank). */
  dispose() {
    this.disposed = true;
    this.api?.dispose();
    this.api = null;
  }
}

if (typeof customElements !== 'undefined' && !customElements.get('surfcast-player')) customElements.define('surfcast-player', SurfcastPlayer);
