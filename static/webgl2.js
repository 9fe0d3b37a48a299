// The page's own WebGL2 renderer, for browsers without WebGPU: it draws what client-wasm's wgpu
// renderer draws (render/ and shader.wgsl, ported here line for line): the character's two
// frames blended in the vertex shader and their two textures in the fragment shader, a floor of
// quiet tiles fading into the sky, and the shadow of a virtual light from a 2048 depth map with
// 3x3 percentage-closer filtering; textures sampled as sRGB, the picture written as sRGB. It
// draws the mesh the renderer-less build hands over (mesh_indices, mesh_uvs, bounds, and each
// frame's streams), so the page's WebGL2 path is that small build and this file, not wgpu and a
// shader translator.

import { Camera, lookAt, multiply, orthographic, unit } from './webgl2-camera.js';
import { CHARACTER_FS, CHARACTER_VS, FLOOR_FS, FLOOR_VS, SHADOW_FS, SHADOW_VS, SKY } from './webgl2-shaders.js';

export { Camera };

const SHADOW_SIZE = 2048;

function program(gl, vs, fs) {
  const p = gl.createProgram();
  for (const [type, source] of [[gl.VERTEX_SHADER, vs], [gl.FRAGMENT_SHADER, fs]]) {
    const s = gl.createShader(type);
    gl.shaderSource(s, source);
    gl.compileShader(s);
    gl.attachShader(p, s);
  }
  gl.linkProgram(p);
  if (!gl.getProgramParameter(p, gl.LINK_STATUS)) {
    const log = gl.getProgramInfoLog(p) + gl.getAttachedShaders(p).map((s) => gl.getShaderInfoLog(s)).join('');
    throw new Error(`WebGL2 shaders: ${log}`);
  }
  const uniforms = {};
  const n = gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS);
  for (let i = 0; i < n; i++) {
    const name = gl.getActiveUniform(p, i).name;
    uniforms[name] = gl.getUniformLocation(p, name);
  }
  return { p, uniforms };
}

// Each context's programs, compiled ahead by `prepare` or by the first GLScreen.
const compiled = new WeakMap();
const programs = (gl) => {
  if (!compiled.has(gl)) compiled.set(gl, [program(gl, CHARACTER_VS, CHARACTER_FS), program(gl, SHADOW_VS, SHADOW_FS), program(gl, FLOOR_VS, FLOOR_FS)]);
  return compiled.get(gl);
};

/** Compiles the renderer's shaders for `canvas`'s WebGL2 context now (a page calls it while it
 * waits for the wasm: compiling takes its thread for a while, in software tens of
 * milliseconds); the GLScreen on that canvas takes them. */
export function prepare(canvas) {
  const gl = canvas.getContext('webgl2');
  if (gl) programs(gl);
}

/** The character on a canvas through WebGL2: `player` is the renderer-less build's WebPlayer
 * (for its mesh and bounds). */
export class GLScreen {
  constructor(canvas, player) {
    const gl = canvas.getContext('webgl2', { antialias: false, alpha: false, depth: true, premultipliedAlpha: false });
    this.backend = 'WebGL2';
    if (!gl) throw new Error('this browser has neither WebGPU nor WebGL2');
    this.gl = gl;
    this.canvas = canvas;
    const b = player.bounds();
    this.camera = new Camera(b);
    [this.character, this.shadow, this.floor] = programs(gl);
    // The topology once: UVs and indices.
    const index = player.mesh_indices();
    this.indexCount = index.length;
    const buffer = (target, data, usage = gl.STATIC_DRAW) => {
      const buf = gl.createBuffer();
      gl.bindBuffer(target, buf);
      gl.bufferData(target, data, usage);
      return buf;
    };
    this.vao = gl.createVertexArray();
    gl.bindVertexArray(this.vao);
    buffer(gl.ARRAY_BUFFER, player.mesh_uvs());
    gl.enableVertexAttribArray(0);
    gl.vertexAttribPointer(0, 2, gl.FLOAT, false, 0, 0);
    const vertices = index.length ? player.mesh_uvs().length / 2 : 0;
    this.frames = [0, 1].map((k) => {
      const buf = buffer(gl.ARRAY_BUFFER, vertices * 24, gl.DYNAMIC_DRAW);
      for (const [loc, offset] of [[1 + 2 * k, 0], [2 + 2 * k, 12]]) {
        gl.enableVertexAttribArray(loc);
        gl.vertexAttribPointer(loc, 3, gl.FLOAT, false, 24, offset);
      }
      return buf;
    });
    buffer(gl.ELEMENT_ARRAY_BUFFER, index);
    gl.bindVertexArray(null);
    // The floor: a square four times the character's largest extent, under its lowest point.
    this.floorSize = Math.max(Math.max(b[3] - b[0], b[4] - b[1], b[5] - b[2]) * 4, 2);
    const [cx, cz, y, s] = [(b[0] + b[3]) / 2, (b[2] + b[5]) / 2, b[1], this.floorSize];
    this.floorVao = gl.createVertexArray();
    gl.bindVertexArray(this.floorVao);
    buffer(gl.ARRAY_BUFFER, new Float32Array([cx - s, y, cz - s, cx + s, y, cz - s, cx + s, y, cz + s, cx - s, y, cz - s, cx + s, y, cz + s, cx - s, y, cz + s]));
    gl.enableVertexAttribArray(0);
    gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 0, 0);
    gl.bindVertexArray(null);
    // The light's view: an orthographic box about the character, looking along the light.
    const centre = [(b[0] + b[3]) / 2, (b[1] + b[4]) / 2, (b[2] + b[5]) / 2];
    const radius = Math.max(Math.hypot(b[3] - b[0], b[4] - b[1], b[5] - b[2]) * 0.5, 0.1) * 1.6;
    this.light = unit([0.45, 1.0, 0.55]);
    const eye = [centre[0] + this.light[0] * radius * 3, centre[1] + this.light[1] * radius * 3, centre[2] + this.light[2] * radius * 3];
    const up = Math.abs(this.light[1]) > 0.99 ? [0, 0, 1] : [0, 1, 0];
    this.lightViewProj = multiply(orthographic(-radius, radius, -radius, radius, radius * 0.5, radius * 6), lookAt(eye, centre, up));
    // The shadow map: a depth texture compared on lookup (linear: 2x2 PCF per tap).
    this.shadowMap = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, this.shadowMap);
    gl.texStorage2D(gl.TEXTURE_2D, 1, gl.DEPTH_COMPONENT32F, SHADOW_SIZE, SHADOW_SIZE);
    for (const [k, v] of [[gl.TEXTURE_MIN_FILTER, gl.LINEAR], [gl.TEXTURE_MAG_FILTER, gl.LINEAR], [gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE], [gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE], [gl.TEXTURE_COMPARE_MODE, gl.COMPARE_REF_TO_TEXTURE], [gl.TEXTURE_COMPARE_FUNC, gl.LEQUAL]]) gl.texParameteri(gl.TEXTURE_2D, k, v);
    this.shadowFbo = gl.createFramebuffer();
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.shadowFbo);
    gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.DEPTH_ATTACHMENT, gl.TEXTURE_2D, this.shadowMap, 0);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    this.textures = [this.texture(), this.texture()];
    this.sizes = [[0, 0], [0, 0]];
    this.weight = 0;
    this.hasFrame = false;
  }

  texture() {
    const gl = this.gl;
    const t = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, t);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.SRGB8_ALPHA8, 1, 1, 0, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array([255, 255, 255, 255]));
    for (const [k, v] of [[gl.TEXTURE_MIN_FILTER, gl.LINEAR], [gl.TEXTURE_MAG_FILTER, gl.LINEAR], [gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE], [gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE]]) gl.texParameteri(gl.TEXTURE_2D, k, v);
    return t;
  }

  /** A decoded image (ImageBitmap) into texture slot 0 (frame a) or 1 (frame b), as sRGB. */
  setTexture(slot, bitmap) {
    const gl = this.gl;
    gl.bindTexture(gl.TEXTURE_2D, this.textures[slot]);
    gl.pixelStorei(gl.UNPACK_FLIP_Y_WEBGL, false);
    gl.pixelStorei(gl.UNPACK_PREMULTIPLY_ALPHA_WEBGL, false);
    gl.pixelStorei(gl.UNPACK_COLORSPACE_CONVERSION_WEBGL, gl.NONE);
    // The storage is made again only when the size changes (a level change); otherwise the
    // image goes into the texture there is.
    const [w, h] = [bitmap.width, bitmap.height];
    if (this.sizes[slot][0] !== w || this.sizes[slot][1] !== h) {
      gl.texImage2D(gl.TEXTURE_2D, 0, gl.SRGB8_ALPHA8, gl.RGBA, gl.UNSIGNED_BYTE, bitmap);
      this.sizes[slot] = [w, h];
    } else {
      gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, gl.RGBA, gl.UNSIGNED_BYTE, bitmap);
    }
  }

  /** The frames to draw: stream `a` (per render vertex a placed position and its normal) and,
   * for a blend, `b` with the weight of b. */
  setFrames(a, b, weight) {
    const gl = this.gl;
    gl.bindBuffer(gl.ARRAY_BUFFER, this.frames[0]);
    gl.bufferSubData(gl.ARRAY_BUFFER, 0, a);
    gl.bindBuffer(gl.ARRAY_BUFFER, this.frames[1]);
    gl.bufferSubData(gl.ARRAY_BUFFER, 0, b || a);
    this.weight = b ? Math.min(Math.max(weight, 0), 1) : 0;
    this.hasFrame = true;
  }

  uniforms(prog, viewProj) {
    const gl = this.gl;
    const u = prog.uniforms;
    gl.useProgram(prog.p);
    if (u.view_proj) gl.uniformMatrix4fv(u.view_proj, false, viewProj);
    if (u.light_view_proj) gl.uniformMatrix4fv(u.light_view_proj, false, this.lightViewProj);
    if (u.light_dir) gl.uniform4f(u.light_dir, this.light[0], this.light[1], this.light[2], 1 / SHADOW_SIZE);
    if (u.params) gl.uniform4f(u.params, this.weight, this.floorSize, 0, 0);
    if (u.shadow_map) { gl.activeTexture(gl.TEXTURE2); gl.bindTexture(gl.TEXTURE_2D, this.shadowMap); gl.uniform1i(u.shadow_map, 2); }
    if (u.tex_a) { gl.activeTexture(gl.TEXTURE0); gl.bindTexture(gl.TEXTURE_2D, this.textures[0]); gl.uniform1i(u.tex_a, 0); }
    if (u.tex_b) { gl.activeTexture(gl.TEXTURE1); gl.bindTexture(gl.TEXTURE_2D, this.textures[1]); gl.uniform1i(u.tex_b, 1); }
  }

  /** Draws the scene: the shadow pass, then the floor and the character. */
  draw() {
    const gl = this.gl;
    const [w, h] = [Math.max(this.canvas.width, 1), Math.max(this.canvas.height, 1)];
    const viewProj = this.camera.viewProj(w / h);
    gl.enable(gl.DEPTH_TEST);
    gl.depthFunc(gl.LEQUAL);
    gl.disable(gl.CULL_FACE);
    // The shadow map (depth only, biased as the wgpu pipeline is: constant 2, slope 2).
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.shadowFbo);
    gl.viewport(0, 0, SHADOW_SIZE, SHADOW_SIZE);
    gl.clearDepth(1);
    gl.clear(gl.DEPTH_BUFFER_BIT);
    if (this.hasFrame) {
      gl.enable(gl.POLYGON_OFFSET_FILL);
      gl.polygonOffset(2, 2);
      this.uniforms(this.shadow, viewProj);
      gl.bindVertexArray(this.vao);
      gl.drawElements(gl.TRIANGLES, this.indexCount, gl.UNSIGNED_INT, 0);
      gl.disable(gl.POLYGON_OFFSET_FILL);
    }
    // The scene, cleared to the sky (sRGB-encoded: the canvas is not an sRGB surface).
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.viewport(0, 0, w, h);
    const enc = (c) => (c <= 0.0031308 ? c * 12.92 : 1.055 * c ** (1 / 2.4) - 0.055);
    gl.clearColor(enc(SKY[0]), enc(SKY[1]), enc(SKY[2]), 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    this.uniforms(this.floor, viewProj);
    gl.bindVertexArray(this.floorVao);
    gl.drawArrays(gl.TRIANGLES, 0, 6);
    if (this.hasFrame) {
      this.uniforms(this.character, viewProj);
      gl.bindVertexArray(this.vao);
      gl.drawElements(gl.TRIANGLES, this.indexCount, gl.UNSIGNED_INT, 0);
    }
    gl.bindVertexArray(null);
  }

  /** A frame was played: its streams from the player. */
  played(player) {
    const a = player.frame_stream(0);
    if (a) this.setFrames(a, player.frame_stream(1), player.blend());
  }

  resize() {} // the canvas's size is read at each draw

  orbit(dyaw, dpitch) { this.camera.orbit(dyaw, dpitch); }
  zoom(factor) { this.camera.zoom(factor); }
}
