// The WebGL2 renderer's shaders (webgl2.js): shader.wgsl's, in GLSL ES 3.00.

/** The background, linear RGB (SKY in render/mod.rs); the floor fades into it. */
export const SKY = [0.52, 0.58, 0.68];

const COMMON = `#version 300 es
precision highp float;
precision highp sampler2DShadow;
uniform mat4 view_proj;
uniform mat4 light_view_proj;
uniform vec4 light_dir; // xyz: towards the light; w: shadow map texel size
uniform vec4 params; // x: weight of frame b; y: floor size
`;

export const CHARACTER_VS = `${COMMON}
layout(location = 0) in vec2 uv;
layout(location = 1) in vec3 pos_a;
layout(location = 2) in vec3 nrm_a;
layout(location = 3) in vec3 pos_b;
layout(location = 4) in vec3 nrm_b;
out vec2 v_uv;
out vec3 v_normal;
out vec3 v_world;
void main() {
  vec3 p = mix(pos_a, pos_b, params.x);
  gl_Position = view_proj * vec4(p, 1.0);
  v_uv = uv;
  v_normal = mix(nrm_a, nrm_b, params.x);
  v_world = p;
}`;

export const SHADOW_VS = `${COMMON}
layout(location = 1) in vec3 pos_a;
layout(location = 3) in vec3 pos_b;
void main() { gl_Position = light_view_proj * vec4(mix(pos_a, pos_b, params.x), 1.0); }`;

export const SHADOW_FS = `#version 300 es
precision mediump float;
void main() {}`;

// The fraction of light reaching a point (3x3 comparisons about its place in the shadow map),
// and the sRGB encoding of the default framebuffer (which WebGL2 does not do itself).
const LIGHTING = `
uniform sampler2DShadow shadow_map;
in vec3 v_world;
float lit(vec3 world, float bias) {
  vec4 lp = light_view_proj * vec4(world, 1.0);
  vec3 ndc = lp.xyz / lp.w;
  vec2 uv = ndc.xy * 0.5 + 0.5;
  float depth = ndc.z * 0.5 + 0.5 - bias;
  float texel = light_dir.w;
  float sum = 0.0;
  for (int y = -1; y <= 1; y++) for (int x = -1; x <= 1; x++) sum += texture(shadow_map, vec3(uv + vec2(float(x), float(y)) * texel, depth));
  bool inside = all(greaterThanEqual(uv, vec2(0.0))) && all(lessThanEqual(uv, vec2(1.0))) && depth <= 1.0;
  return inside ? sum / 9.0 : 1.0;
}
vec3 srgb(vec3 c) {
  c = clamp(c, 0.0, 1.0);
  return mix(c * 12.92, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c));
}
out vec4 colour_out;
`;

export const CHARACTER_FS = `${COMMON}${LIGHTING}
uniform sampler2D tex_a;
uniform sampler2D tex_b;
in vec2 v_uv;
in vec3 v_normal;
void main() {
  vec4 colour = mix(texture(tex_a, v_uv), texture(tex_b, v_uv), params.x);
  vec3 n = normalize(v_normal);
  float diffuse = max(dot(n, light_dir.xyz), 0.0);
  float light = 0.45 + 0.75 * diffuse * lit(v_world, 0.004);
  colour_out = vec4(srgb(colour.rgb * light), 1.0);
}`;

export const FLOOR_VS = `${COMMON}
layout(location = 0) in vec3 pos;
out vec2 v_uv;
out vec3 v_world;
void main() {
  gl_Position = view_proj * vec4(pos, 1.0);
  v_uv = pos.xz;
  v_world = pos;
}`;

export const FLOOR_FS = `${COMMON}${LIGHTING}
in vec2 v_uv;
void main() {
  // A quiet checkerboard of half-metre tiles that fades towards the floor's edge.
  int tile = (int(floor(v_uv.x * 2.0)) + int(floor(v_uv.y * 2.0))) & 1;
  vec3 base = tile == 1 ? vec3(0.56, 0.58, 0.61) : vec3(0.62, 0.64, 0.67);
  float fade = clamp(length(v_uv) / params.y, 0.0, 1.0);
  float diffuse = max(light_dir.y, 0.0);
  float light = 0.5 + 0.6 * diffuse * lit(v_world, 0.002);
  colour_out = vec4(srgb(mix(base * light, vec3(${SKY.join(', ')}), fade * fade)), 1.0);
}`;
