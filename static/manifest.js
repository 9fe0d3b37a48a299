// What the page reads of a manifest before the player has loaded.

/**
 * The topology's file name, from the manifest's stable prefix (protocol/SPEC.md section 2: in
 * every version the body opens with the name, chunk_frames and the topology's file name), so
 * that the topology downloads beside the wasm. The wasm checks the manifest and the topology's
 * CRC-32 in full; null when anything looks off, and then the wasm's reading is used.
 */
export function topologyName(m) {
  if (m.length < 12 || String.fromCharCode(...m.subarray(0, 4)) !== 'SCMF') return null;
  let i = 12;
  const varint = () => {
    let v = 0;
    for (let shift = 0; shift < 35 && i < m.length; shift += 7) {
      const b = m[i++];
      v += (b & 0x7f) * 2 ** shift;
      if (b < 0x80) return v;
    }
    return -1;
  };
  const string = () => {
    const n = varint();
    if (n < 0 || i + n > m.length) return null;
    i += n;
    return new TextDecoder().decode(m.subarray(i - n, i));
  };
  if (string() === null || varint() < 0) return null;
  const path = string();
  return path && /^[A-Za-z0-9_-][A-Za-z0-9._-]{0,127}$/.test(path) ? path : null;
}
