// The three.js peer of the web benchmark: a mesh-sequence character as a site would put it in
// three.js without surfcast, one glb (every frame a morph target of the first, the texture
// embedded) loaded whole by GLTFLoader and played by setting morph influences, behind nginx with
// gzip. This writes the glb of a capture folder (OBJ frames with one topology, character.toml's
// motions in order, its texture) and the page that plays it.
// Usage: node peer.mjs CAPTURE_DIR OUT_DIR
import { readFileSync, readdirSync, writeFileSync, mkdirSync } from 'node:fs';
import { join } from 'node:path';

const [capture, out] = process.argv.slice(2);
mkdirSync(out, { recursive: true });
const toml = readFileSync(join(capture, 'character.toml'), 'utf8');
const fps = Number(/^fps\s*=\s*([\d.]+)/m.exec(toml)?.[1] || 25);
const texture = /^texture\s*=\s*"([^"]+)"/m.exec(toml)?.[1];
const folders = [...toml.matchAll(/^frames\s*=\s*"([^"]+)"/gm)].map((m) => m[1]);

function parseObj(text) {
  const v = []; const vt = []; const f = [];
  for (const line of text.split('\n')) {
    const p = line.trim().split(/\s+/);
    if (p[0] === 'v') v.push(p.slice(1, 4).map(Number));
    else if (p[0] === 'vt') vt.push(p.slice(1, 3).map(Number));
    else if (p[0] === 'f') f.push(p.slice(1, 4).map((c) => c.split('/').map((i) => Number(i) - 1)));
  }
  return { v, vt, f };
}

// Render vertices: the distinct (position, uv) corners of the first frame's faces.
const frames = folders.flatMap((d) => readdirSync(join(capture, d)).filter((n) => n.endsWith('.obj')).sort().map((n) => parseObj(readFileSync(join(capture, d, n), 'utf8'))));
const first = frames[0];
const corners = new Map();
const order = [];
const index = [];
for (const face of first.f) for (const [pi, ti] of face) {
  const key = `${pi}/${ti}`;
  if (!corners.has(key)) { corners.set(key, order.length); order.push([pi, ti]); }
  index.push(corners.get(key));
}
const n = order.length;
const base = new Float32Array(n * 3);
const uv = new Float32Array(n * 2);
order.forEach(([pi, ti], i) => { base.set(first.v[pi], i * 3); uv.set([first.vt[ti][0], 1 - first.vt[ti][1]], i * 2); });
const targets = frames.map((fr) => { const d = new Float32Array(n * 3); order.forEach(([pi], i) => { for (let k = 0; k < 3; k++) d[i * 3 + k] = fr.v[pi][k] - base[i * 3 + k]; }); return d; });

// One buffer: base positions, UVs, indices, the morph targets, the PNG.
const png = readFileSync(join(capture, texture));
const parts = [];
const views = [];
const accessors = [];
let offset = 0;
function add(bytes, accessor) {
  const pad = (4 - (offset % 4)) % 4;
  if (pad) { parts.push(Buffer.alloc(pad)); offset += pad; }
  views.push({ buffer: 0, byteOffset: offset, byteLength: bytes.byteLength });
  parts.push(Buffer.from(bytes.buffer, bytes.byteOffset, bytes.byteLength));
  offset += bytes.byteLength;
  if (accessor) accessors.push({ bufferView: views.length - 1, ...accessor });
  return (accessor ? accessors : views).length - 1;
}
const range = (a) => { const min = [Infinity, Infinity, Infinity]; const max = [-Infinity, -Infinity, -Infinity]; for (let i = 0; i < a.length; i += 3) for (let k = 0; k < 3; k++) { min[k] = Math.min(min[k], a[i + k]); max[k] = Math.max(max[k], a[i + k]); } return { min, max }; };
const position = add(base, { componentType: 5126, count: n, type: 'VEC3', ...range(base) });
const texcoord = add(uv, { componentType: 5126, count: n, type: 'VEC2' });
const indices = add(Uint32Array.from(index), { componentType: 5125, count: index.length, type: 'SCALAR' });
const morphs = targets.map((t) => ({ POSITION: add(t, { componentType: 5126, count: n, type: 'VEC3', ...range(t) }) }));
const image = add(png);
const json = {
  asset: { version: '2.0', generator: 'surfcast bench peer' },
  scene: 0,
  scenes: [{ nodes: [0] }],
  nodes: [{ mesh: 0, name: 'character' }],
  meshes: [{ primitives: [{ attributes: { POSITION: position, TEXCOORD_0: texcoord }, indices, material: 0, targets: morphs }], weights: targets.map(() => 0) }],
  materials: [{ pbrMetallicRoughness: { baseColorTexture: { index: 0 }, metallicFactor: 0, roughnessFactor: 0.85 } }],
  textures: [{ source: 0, sampler: 0 }],
  samplers: [{ magFilter: 9729, minFilter: 9729 }],
  images: [{ bufferView: image, mimeType: 'image/png' }],
  buffers: [{ byteLength: offset }],
  bufferViews: views,
  accessors,
  extras: { fps, frames: targets.length },
};
const bin = Buffer.concat(parts);
let text = Buffer.from(JSON.stringify(json));
text = Buffer.concat([text, Buffer.alloc((4 - (text.length % 4)) % 4, 0x20)]);
const binPadded = Buffer.concat([bin, Buffer.alloc((4 - (bin.length % 4)) % 4)]);
const header = Buffer.alloc(12);
header.write('glTF', 0); header.writeUInt32LE(2, 4); header.writeUInt32LE(12 + 8 + text.length + 8 + binPadded.length, 8);
const chunk = (type, data) => { const h = Buffer.alloc(8); h.writeUInt32LE(data.length, 0); h.write(type, 4); return Buffer.concat([h, data]); };
writeFileSync(join(out, 'character.glb'), Buffer.concat([header, chunk('JSON', text), chunk('BIN\0', binPadded)]));

// The page: the glb loaded whole, then its frames played in order by morph influences at the
// capture's rate; window.peer.ttff_ms is the page clock at the first frame drawn.
writeFileSync(join(out, 'index.html'), `<!doctype html><meta charset="utf-8"><link rel="icon" href="data:,">
<style>html,body{margin:0;height:100%;background:#b9c3d1}canvas{display:block;width:100%;height:100%}</style>
<script type="importmap">{ "imports": { "three": "./three/three.module.min.js" } }</script>
<script type="module">
import * as THREE from 'three';
import { GLTFLoader } from './three/addons/loaders/GLTFLoader.js';
const renderer = new THREE.WebGLRenderer({ antialias: false });
renderer.setSize(innerWidth, innerHeight);
renderer.shadowMap.enabled = true;
document.body.prepend(renderer.domElement);
const scene = new THREE.Scene();
scene.background = new THREE.Color(0xb9c3d1);
scene.add(new THREE.HemisphereLight(0xe8eef8, 0x6b6358, 1.2));
const sun = new THREE.DirectionalLight(0xffffff, 2.2);
sun.position.set(2.5, 5, 3);
sun.castShadow = true;
scene.add(sun);
const floor = new THREE.Mesh(new THREE.CircleGeometry(6, 64), new THREE.MeshStandardMaterial({ color: 0x9aa3ad, roughness: 0.95 }));
floor.rotation.x = -Math.PI / 2;
floor.receiveShadow = true;
scene.add(floor);
const camera = new THREE.PerspectiveCamera(40, innerWidth / innerHeight, 0.05, 100);
const gltf = await new GLTFLoader().loadAsync('character.glb');
const mesh = gltf.scene.getObjectByProperty('isMesh', true);
// MD2 characters face +x: turned to face the camera.
gltf.scene.rotation.y = -Math.PI / 2;
mesh.castShadow = true;
scene.add(gltf.scene);
const box = new THREE.Box3().setFromObject(gltf.scene);
const h = box.max.y - box.min.y;
camera.position.set(0, box.min.y + h * 0.6, h * 0.68 / Math.tan(Math.PI / 9) + box.max.z);
camera.lookAt(0, box.min.y + h * 0.5, 0);
const { fps, frames } = gltf.parser.json.extras;
window.peer = { ttff_ms: null, bytes: 0 };
const t0 = performance.now();
let last = -1;
renderer.setAnimationLoop(() => {
  const f = Math.floor(((performance.now() - t0) / 1000) * fps) % frames;
  if (f === last) return;
  if (last >= 0) mesh.morphTargetInfluences[last] = 0;
  mesh.morphTargetInfluences[f] = 1;
  last = f;
  renderer.render(scene, camera);
  if (window.peer.ttff_ms === null) window.peer.ttff_ms = performance.now();
});
</script>`);
console.log(`peer: ${targets.length} frames of ${n} vertices, ${offset} bytes of glb buffer, into ${out}`);
