// What the page shows of the player's state: buffer bars (chunks held per motion, by texture
// level) and the stats line (the level drawn now and its quality among them).

/** Wires #buffer and #stats of `ui`; returns { update(player, stats) }. */
export function panel(ui, graph) {
  const el = (id) => (ui ? ui.getElementById(id) : null);
  const levelName = (i) => {
    const l = graph.levels[i];
    return l ? `${Math.max(l.width, l.height)}` : '?';
  };
  return {
    update(player, s) {
      const bufferEl = el('buffer');
      if (bufferEl) {
        const rows = JSON.parse(player.buffer());
        const current = s.current_motion;
        bufferEl.replaceChildren(...rows.map((cells, i) => {
          const row = ui.createElement('div');
          row.className = i === current ? 'bar playing' : 'bar';
          const name = ui.createElement('span');
          name.className = 'name';
          name.textContent = graph.motions[i].name;
          const c = ui.createElement('span');
          c.className = 'cells';
          for (const level of cells) {
            const cell = ui.createElement('i');
            if (level >= 0) { cell.className = `l${Math.min(level, 2)}`; cell.title = levelName(level); }
            c.append(cell);
          }
          row.append(name, c);
          return row;
        }));
      }
      const statsEl = el('stats');
      if (statsEl) {
        const level = s.texture_level_drawn;
        const drawn = level === null ? '' : `drawing the ${levelName(level)} level${graph.levels[level]?.psnr_db ? ` (${graph.levels[level].psnr_db.toFixed(1)} dB)` : ''} · `;
        const shown = s.displayed_texture_psnr_db === null ? '' : ` · ${s.displayed_texture_psnr_db.toFixed(1)} dB on average`;
        statsEl.textContent = `${drawn}${s.fps.toFixed(0)} fps · ${(s.estimated_bytes_per_s * 8 / 1e6).toFixed(1)} Mbit/s measured · ${(s.cache_bytes / 1e6).toFixed(1)} MB cached · ${s.buffered_s.toFixed(1)} s buffered · first frame ${s.ttff_ms === null ? '…' : `${s.ttff_ms.toFixed(0)} ms`} · ${s.stalls} stalls${shown} · ${s.backend}`;
      }
    },
  };
}
