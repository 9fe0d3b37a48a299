// surfcast in a three.js scene: a streamed, interactive character as a three.js Mesh, drawn by
// the site's own renderer with its lights, shadows, camera and post-processing. three.js is the
// site's and is passed in; this module loads the renderer-less build of the player (pkg/core:
// the session, engine, stream and decoders, no wgpu) and draws what it plays:
//
//   import * as THREE from 'three';
//   import { SurfcastCharacter } from './surfcast-three.js';
//   const dan = new SurfcastCharacter({ src: '/characters/dan/', three: THREE });
//   scene.add(dan);
//   renderer.setAnimationLoop((t) => { dan.update(t, camera); renderer.render(scene, camera); });
//
// Characters of one page share one link: the fetches of those in view come first, the larger on
// screen first; one out of view (update's camera) pauses and fetches only its current chunk.
//
// (update() says whether the character changed, for a page that draws only then.)
//
// The mesh's geometry holds the topology (indices, UVs) once and, per frame played, each sample's
// placed positions and normals; a blend of two frames is mixed in the vertex shader, and their
// two textures in the fragment shader, of the material the scene lights (MeshStandardMaterial by
// default, through onBeforeCompile), and of the depth material its shadows are drawn with.
// Methods: play(name), setParameter(node, value), sequence(names), stats() (the fields of the
// page's stats), update(time, camera), dispose(); event: 'motionchange' (three's dispatchEvent, with
// `motion`). `ready` is a promise of the character's graph; `hasFrame` is true once it has a
// frame to draw; `inView` is false while it is out of view (paused).

import { boot } from './builds.js';
import { Playback, fetchCharacter } from './playback.js';

/** Rewrites a three.js shader to draw the blend of two frames: positions and normals from the
 * attributes of both samples (`position`/`normal` and `positionB`/`normalB`), and with `map`
 * the two textures, mixed by `blend`. */
function blending(uniforms, textures) {
  return (shader) => {
    Object.assign(shader.uniforms, uniforms);
    shader.vertexShader = 'attribute vec3 positionB;\nattribute vec3 normalB;\nuniform float surfcastBlend;\n' + shader.vertexShader
      .replace('#include <beginnormal_vertex>', 'vec3 objectNormal = normalize(mix(normal, normalB, surfcastBlend));\n#ifdef USE_TANGENT\nvec3 objectTangent = vec3(tangent.xyz);\n#endif')
      .replace('#include <begin_vertex>', 'vec3 transformed = mix(position, positionB, surfcastBlend);\n#ifdef USE_ALPHAHASH\nvPosition = vec3(position);\n#endif');
    if (textures) {
      shader.fragmentShader = 'uniform sampler2D surfcastMapB;\nuniform float surfcastBlend;\n' + shader.fragmentShader
        .replace('#include <map_fragment>', '#ifdef USE_MAP\ndiffuseColor *= mix(texture2D(map, vMapUv), texture2D(surfcastMapB, vMapUv), surfcastBlend);\n#endif');
    }
  };
}

/** Starts a character's playback: its manifest, topology and first chunks, the renderer-less
 * build, and the session, which plans and fetches at once. */
async function start(baseUrl, { budget, policy, textures } = {}) {
  const character = fetchCharacter(baseUrl, textures);
  const wasm = await boot('core');
  performance.mark('surfcast:wasm-ready');
  const loaded = await character.loaded(wasm);
  // Whether it is in view is known at its first update (the camera): until then it decodes
  // nothing, or a character behind the camera would decode its first chunk.
  const playback = new Playback({ wasm, baseUrl, ...loaded, budget, downloadAll: policy === 'download-all', bindTexture: () => {}, shown: false });
  performance.mark('surfcast:player-created');
  return playback;
}

const started = new Map(); // the character's folder -> [promises of a Playback]

/**
 * Starts loading the character in folder `src` now, before three.js or the scene is up (a page
 * calls it from a small module script of its own, which runs as soon as this module is in); the
 * next `new SurfcastCharacter` with this `src` takes it over (the options are this call's).
 */
export function preload(src, options = {}) {
  const url = new URL(src, location.href).href;
  const p = start(url, options);
  p.catch(() => {});
  started.set(url, [...(started.get(url) || []), p]);
  return p.then(() => undefined);
}

const classes = new WeakMap();

/** The share of the view a world-space box takes through `camera`: the part of the screen its
 * projection covers (a box reaching behind the camera counts as the whole), 0 outside the view
 * frustum. `scratch`: { frustum, matrix, point } of the three.js module, reused. */
function viewShare(box, camera, { frustum, matrix, point }) {
  camera.updateMatrixWorld();
  frustum.setFromProjectionMatrix(matrix.multiplyMatrices(camera.projectionMatrix, camera.matrixWorldInverse));
  if (!frustum.intersectsBox(box)) return 0;
  let [x0, y0, x1, y1] = [Infinity, Infinity, -Infinity, -Infinity];
  for (let i = 0; i < 8; i++) {
    point.set(i & 1 ? box.max.x : box.min.x, i & 2 ? box.max.y : box.min.y, i & 4 ? box.max.z : box.min.z).applyMatrix4(camera.matrixWorldInverse);
    if (point.z >= 0) return 1;
    point.applyMatrix4(camera.projectionMatrix);
    [x0, y0, x1, y1] = [Math.min(x0, point.x), Math.min(y0, point.y), Math.max(x1, point.x), Math.max(y1, point.y)];
  }
  const w = Math.min(1, x1) - Math.max(-1, x0);
  const h = Math.min(1, y1) - Math.max(-1, y0);
  return Math.min(1, Math.max(0.001, (Math.max(0, w) * Math.max(0, h)) / 4));
}

/** The Mesh class for a three.js module (made once per module passed in). */
function characterClass(three) {
  if (classes.has(three)) return classes.get(three);
  class Character extends three.Mesh {
    constructor({ src, material, budget, policy, textures }) {
      const geometry = new three.BufferGeometry();
      const own = material || new three.MeshStandardMaterial({ roughness: 0.85, metalness: 0 });
      super(geometry, own);
      this.type = 'SurfcastCharacter';
      // It casts a shadow by default; receiving one (its own, on itself) is the scene's choice.
      this.castShadow = true;
      this.blendUniform = { value: 0 };
      // Until the first images come, a white texel in both slots: the shaders are compiled with
      // their maps from the start (while the first chunks download), never again at the first
      // frame.
      const white = new three.DataTexture(new Uint8Array([255, 255, 255, 255]), 1, 1);
      white.colorSpace = three.SRGBColorSpace;
      white.needsUpdate = true;
      this.placeholder = white;
      if (!own.map) own.map = white;
      this.mapBUniform = { value: white };
      this.textures = [null, null];
      const uniforms = { surfcastBlend: this.blendUniform, surfcastMapB: this.mapBUniform };
      own.onBeforeCompile = blending(uniforms, true);
      own.customProgramCacheKey = () => 'surfcast';
      this.customDepthMaterial = new three.MeshDepthMaterial({ depthPacking: three.RGBADepthPacking });
      this.customDepthMaterial.onBeforeCompile = blending(uniforms, false);
      this.customDistanceMaterial = new three.MeshDistanceMaterial();
      this.customDistanceMaterial.onBeforeCompile = blending(uniforms, false);
      this.playback = null;
      this.played = false;
      // The camera the scene is drawn with, for the character's share of the view when update()
      // is given none.
      this.viewScratch = { frustum: new three.Frustum(), matrix: new three.Matrix4(), point: new three.Vector3(), box: new three.Box3() };
      this.seenBy = null;
      this.onBeforeRender = (_renderer, _scene, camera) => { this.seenBy = camera; };
      this.onAfterRender = () => {
        if (this.played) {
          this.played = false;
          this.playback?.drawn();
        }
      };
      this.ready = this.load(new URL(src, location.href).href, { budget, policy, textures });
      this.ready.catch((e) => { this.error = String(e.message || e); });
    }

    async load(baseUrl, options) {
      const waiting = started.get(baseUrl);
      const playback = await (waiting?.length ? waiting.shift() : start(baseUrl, options));
      if (this.disposed) {
        playback.dispose();
        throw new Error('disposed');
      }
      playback.bindTexture = (slot, bitmap) => this.setTexture(slot, bitmap);
      this.playback = playback;
      const p = playback.player;
      const g = this.geometry;
      g.setIndex(new three.BufferAttribute(p.mesh_indices(), 1));
      g.setAttribute('uv', new three.BufferAttribute(p.mesh_uvs(), 2));
      const vertices = p.mesh_uvs().length / 2;
      // Each sample's stream: per render vertex its placed position, then its normal.
      this.streams = [0, 1].map(() => new three.InterleavedBuffer(new Float32Array(vertices * 6), 6).setUsage(three.DynamicDrawUsage));
      g.setAttribute('position', new three.InterleavedBufferAttribute(this.streams[0], 3, 0));
      g.setAttribute('normal', new three.InterleavedBufferAttribute(this.streams[0], 3, 3));
      g.setAttribute('positionB', new three.InterleavedBufferAttribute(this.streams[1], 3, 0));
      g.setAttribute('normalB', new three.InterleavedBufferAttribute(this.streams[1], 3, 3));
      // The box its frames lie in, widened for the placements of motions that travel.
      const b = p.bounds();
      g.boundingBox = new three.Box3(new three.Vector3(b[0], b[1], b[2]), new three.Vector3(b[3], b[4], b[5]));
      g.boundingSphere = g.boundingBox.getBoundingSphere(new three.Sphere());
      this.frustumCulled = false;
      // Nothing drawn until the first frame is played; the scene's renderer compiles the
      // programs meanwhile.
      g.setDrawRange(0, 0);
      return playback.graph;
    }

    /** A decoded image into texture slot 0 (the frame drawn) or 1 (a blend's other frame). */
    setTexture(slot, bitmap) {
      let t = this.textures[slot];
      if (!t || t.image.width !== bitmap.width || t.image.height !== bitmap.height) {
        t?.dispose();
        t = new three.Texture(bitmap);
        t.flipY = false;
        t.colorSpace = three.SRGBColorSpace;
        t.generateMipmaps = false;
        t.minFilter = three.LinearFilter;
        this.textures[slot] = t;
        if (slot === 0) this.material.map = t;
        else this.mapBUniform.value = t;
      }
      t.image = bitmap;
      t.needsUpdate = true;
    }

    /** Plays what is due (on the page's clock, performance.now(), whatever time the loop
     * passes): call it from the render loop, before drawing. True when the character changed
     * (a new frame is to be drawn): a page that draws only when something changed uses it.
     * `camera` (else the one it was last drawn with): its share of the view is the part of the
     * screen its box covers through it, which orders the page's fetches; out of view (or not
     * visible) it pauses, fetching nothing but its current chunk. */
    update(_time, camera) {
      const pb = this.playback;
      if (!pb) return false;
      const eye = camera || this.seenBy;
      if (eye) {
        const g = this.geometry;
        let shown = g.boundingBox !== null;
        for (let o = this; o && shown; o = o.parent) shown = o.visible;
        this.updateWorldMatrix(true, false);
        pb.setWeight(shown ? viewShare(this.viewScratch.box.copy(g.boundingBox).applyMatrix4(this.matrixWorld), eye, this.viewScratch) : 0);
      }
      let changed = false;
      if (pb.tick()) {
        const p = pb.player;
        const a = p.frame_stream(0);
        if (a) {
          this.streams[0].array.set(a);
          this.streams[0].needsUpdate = true;
          const b = p.frame_stream(1);
          this.streams[1].array.set(b || a);
          this.streams[1].needsUpdate = true;
          this.blendUniform.value = p.blend();
          if (this.textures[0]) {
            if (this.geometry.drawRange.count === 0) this.geometry.setDrawRange(0, Infinity);
            if (this.mapBUniform.value === this.placeholder) this.mapBUniform.value = this.textures[0];
            // The frame counts as drawn once the scene's renderer has drawn it (onAfterRender).
            this.played = true;
            changed = true;
          }
        }
      }
      const motion = pb.motionChange();
      if (motion !== null) this.dispatchEvent({ type: 'motionchange', motion });
      return changed;
    }

    get graph() { return this.playback?.graph ?? null; }
    /** False while it is out of the view (or the tab is hidden): paused. */
    get inView() { return (this.playback?.applied ?? 1) > 0; }
    /** True once the character has a frame to draw (until then it draws nothing). */
    get hasFrame() { return !this.disposed && this.geometry.drawRange.count > 0; }
    play(name) { return this.playback?.request(name) ?? false; }
    setParameter(node, value) { return this.playback?.setParameter(node, value) ?? false; }
    sequence(names) { this.playback?.sequence(names); }
    stats() { return this.playback?.stats() ?? null; }

    /** Stops fetching for good and frees the GPU resources and the session. */
    dispose() {
      this.disposed = true;
      this.playback?.dispose();
      this.playback = null;
      for (const t of this.textures) t?.dispose();
      this.placeholder.dispose();
      this.textures = [null, null];
      this.geometry.dispose();
      this.material.dispose();
      this.customDepthMaterial.dispose();
      this.customDistanceMaterial.dispose();
      this.removeFromParent();
    }
  }
  classes.set(three, Character);
  return Character;
}

/**
 * A character for a three.js scene: `new SurfcastCharacter({ src, three })` is a three.js Mesh
 * (add it to the scene, move it, light it). Options: src (the character's folder, a URL ending
 * in '/'), three (the three.js module), material (a material of the scene's own to draw with; a
 * MeshStandardMaterial by default), budget (bytes of chunks held), textures ('jpeg' forces the
 * JPEG ladder), policy ('download-all': the paper's client, for comparisons).
 */
export class SurfcastCharacter {
  constructor(options) {
    if (!options?.three?.Mesh) throw new Error('SurfcastCharacter needs { three }: the three.js module');
    const Character = characterClass(options.three);
    return new Character(options);
  }
}
