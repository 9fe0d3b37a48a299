// What the page reads of a manifest before the player has loaded.

/**
 * The manifest's stable prefix (protocol/SPEC.md section 2): in every version the body opens
 * with the name, chunk_frames and the topology's file name, so that the topology downloads
 * beside the wasm; since version 6 the boot ranges follow, the chunks the first frame needs
 * (`[{ path, start, end, codec }]`: the geometry chunk with codec '', then the first texture
 * chunk of each ladder's smallest level with its codec string), so that they download beside
 * it too. The wasm checks the manifest, the topology's CRC-32 and every chunk's in full; null
 * when anything looks off, and then the wasm's reading is used.
 */
export function readPrefix(m) {
  if (m.length < 12 || String.fromCharCode(...m.subarray(0, 4)) !== 'SCMF') return null;
  const version = m[4] | (m[5] << 8);
  let i = 12;
  const varint = () => {
    let v = 0;
    for (let shift = 0; shift < 53 && i < m.length; shift += 7) {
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
  const safe = (path) => path && /^[A-Za-z0-9_-][A-Za-z0-9._-]{0,127}$/.test(path);
  if (string() === null || varint() < 0) return null;
  const topology = string();
  if (!safe(topology)) return null;
  const boot = [];
  if (version >= 6 && varint() >= 0 && varint() >= 0) {
    const n = varint();
    for (let k = 0; k < n && k < 16; k++) {
      const path = string();
      const start = varint();
      const length = varint();
      const codec = string();
      if (!safe(path) || start < 0 || length <= 0 || codec === null) return { topology, boot: [] };
      boot.push({ path, start, end: start + length, codec });
    }
  }
  return { topology, boot };
}
