// The visitor's controls: a button per motion (those reachable now outlined), a slider and a
// pair of keys per parametric node's parameter, the dance queue, and the camera (drag, wheel,
// Left and Right). They work by touch as well as by mouse and keyboard.

const KEYS = [['ArrowUp', 'ArrowDown'], ['PageUp', 'PageDown'], ['KeyW', 'KeyS']];
const keyLabel = (pair) => pair.join('/').replaceAll('Arrow', '').replaceAll('Key', '');

/**
 * Wires the controls in `ui` (a document with #motions, #keys, #parameters, #dance, #queue,
 * #play-dance, #clear-dance; any may be missing) and on `canvas` to `player()`. Returns
 * { update(current) } for the page's UI tick.
 */
export function controls(ui, canvas, graph, player, now) {
  const el = (id) => (ui ? ui.getElementById(id) : null);
  const isDance = graph.parametric.length === 0 && graph.motions.every((m) => !m.loop);
  const danceMode = isDance && !!el('dance');
  const queue = [];
  const drawQueue = () => {
    const q = el('queue');
    if (!q) return;
    q.replaceChildren(...queue.map((i) => { const li = ui.createElement('li'); li.textContent = graph.motions[i].name; return li; }));
  };
  const buttons = [];
  const motionsEl = el('motions');
  if (motionsEl) {
    graph.motions.forEach((m, i) => {
      const b = ui.createElement('button');
      b.type = 'button';
      b.textContent = m.name.replaceAll('_', ' ');
      b.dataset.motion = String(i);
      b.addEventListener('click', () => {
        if (danceMode) { queue.push(i); drawQueue(); } else player().request(i, now());
      });
      motionsEl.append(b);
      buttons.push(b);
    });
  }
  if (danceMode) {
    el('dance').hidden = false;
    el('play-dance').addEventListener('click', () => { if (queue.length) player().sequence(Uint16Array.from(queue), now()); });
    el('clear-dance').addEventListener('click', () => { queue.length = 0; drawQueue(); });
  }

  // Parameters: what the visitor asked for last, per node, moved by its slider or its keys.
  const value = graph.parametric.map((p) => p.min);
  const sliders = [];
  const setParameter = (i, v) => {
    const p = graph.parametric[i];
    value[i] = Math.min(p.max, Math.max(p.min, v));
    player().set_parameter(i, value[i]);
    if (sliders[i]) sliders[i].input.value = String(value[i]);
  };
  const keysEl = el('keys');
  if (keysEl && graph.parametric.length) {
    keysEl.textContent = `keys: ${graph.parametric.map((p, i) => `${keyLabel(KEYS[i % KEYS.length])} ${p.parameter}`).join(' · ')}`;
  }
  const paramsEl = el('parameters');
  if (paramsEl) {
    graph.parametric.forEach((p, i) => {
      const label = ui.createElement('label');
      label.className = 'parameter';
      const name = ui.createElement('span');
      name.textContent = `${p.parameter} (${p.name})`;
      const input = ui.createElement('input');
      Object.assign(input, { type: 'range', min: String(p.min), max: String(p.max), step: String((p.max - p.min) / 100), value: String(p.min) });
      input.dataset.node = String(i);
      const shown = ui.createElement('output');
      shown.textContent = p.min.toFixed(2);
      input.addEventListener('input', () => setParameter(i, Number(input.value)));
      label.append(name, input, shown);
      paramsEl.append(label);
      sliders.push({ input, shown });
    });
  }
  window.addEventListener('keydown', (e) => {
    graph.parametric.forEach((p, i) => {
      const [up, down] = KEYS[i % KEYS.length];
      if (e.code === up || e.code === down) {
        const now = player().parameter();
        setParameter(i, (Number.isNaN(now) ? value[i] : now) + (e.code === up ? 1 : -1) * (p.max - p.min) / 10);
        e.preventDefault();
      }
    });
    if (e.code === 'ArrowLeft') player().orbit(-0.1, 0);
    if (e.code === 'ArrowRight') player().orbit(0.1, 0);
  });

  // The camera: drag (mouse or one finger) turns, the wheel zooms.
  let drag = null;
  canvas.addEventListener('pointerdown', (e) => { drag = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId); });
  canvas.addEventListener('pointermove', (e) => {
    if (!drag) return;
    player().orbit(-(e.clientX - drag[0]) * 0.01, (e.clientY - drag[1]) * 0.01);
    drag = [e.clientX, e.clientY];
  });
  canvas.addEventListener('pointerup', () => { drag = null; });
  canvas.addEventListener('wheel', (e) => { player().zoom(Math.exp(e.deltaY * 0.001)); e.preventDefault(); }, { passive: false });

  return {
    update(current) {
      if (buttons.length) {
        const reachable = new Set(JSON.parse(player().reachable()));
        buttons.forEach((b, i) => {
          b.classList.toggle('playing', i === current);
          b.classList.toggle('reachable', reachable.has(i));
          b.disabled = !danceMode && i !== current && !reachable.has(i);
        });
      }
      // A slider shows the parameter playing (it moves on its own when leaving a node).
      const playing = player().parameter();
      sliders.forEach(({ shown }, i) => {
        const inNode = graph.parametric[i].motions.includes(current) && !Number.isNaN(playing);
        shown.textContent = (inNode ? playing : value[i]).toFixed(2);
      });
    },
  };
}
