// The WebGL2 renderer's camera and matrices (webgl2.js): Camera in render/camera.rs, in GL's
// clip conventions.

// Column-major 4x4 matrices, GL clip conventions (z in -1..1).
export function multiply(a, b) {
  const o = new Float32Array(16);
  for (let c = 0; c < 4; c++) for (let r = 0; r < 4; r++) {
    let s = 0;
    for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
    o[c * 4 + r] = s;
  }
  return o;
}
const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
export const unit = (a) => { const l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l, a[2] / l]; };
export function lookAt(eye, target, up) {
  const f = unit(sub(target, eye));
  const s = unit(cross(f, up));
  const u = cross(s, f);
  return new Float32Array([s[0], u[0], -f[0], 0, s[1], u[1], -f[1], 0, s[2], u[2], -f[2], 0, -dot(s, eye), -dot(u, eye), dot(f, eye), 1]);
}
function perspective(fovY, aspect, near, far) {
  const t = 1 / Math.tan(fovY / 2);
  return new Float32Array([t / aspect, 0, 0, 0, 0, t, 0, 0, 0, 0, (far + near) / (near - far), -1, 0, 0, (2 * far * near) / (near - far), 0]);
}
export function orthographic(l, r, b, t, n, f) {
  return new Float32Array([2 / (r - l), 0, 0, 0, 0, 2 / (t - b), 0, 0, 0, 0, -2 / (f - n), 0, -(r + l) / (r - l), -(t + b) / (t - b), -(f + n) / (f - n), 1]);
}

/** The orbit camera (Camera in render/camera.rs): yaw and pitch about a target, at a distance. */
export class Camera {
  /** Frames a character whose frames lie in the box `b` ([min x, y, z, max x, y, z]): its height
   * fills about three quarters of the view, seen from the front and a little above. */
  constructor(b) {
    const height = Math.max(b[4] - b[1], 0.1);
    this.fovY = (40 * Math.PI) / 180;
    this.yaw = 0;
    this.pitch = (10 * Math.PI) / 180;
    this.distance = (height * 0.68) / Math.tan(this.fovY / 2);
    this.target = [(b[0] + b[3]) / 2, b[1] + height / 2, (b[2] + b[5]) / 2];
  }

  orbit(dyaw, dpitch) {
    const tau = 2 * Math.PI;
    this.yaw = (((this.yaw + dyaw) % tau) + tau) % tau;
    this.pitch = Math.min(Math.max(this.pitch + dpitch, (-5 * Math.PI) / 180), (85 * Math.PI) / 180);
  }

  zoom(factor) {
    if (Number.isFinite(factor) && factor > 0) this.distance = Math.min(Math.max(this.distance * factor, 0.3), 200);
  }

  eye() {
    const [sy, cy, sp, cp] = [Math.sin(this.yaw), Math.cos(this.yaw), Math.sin(this.pitch), Math.cos(this.pitch)];
    return [this.target[0] + sy * cp * this.distance, this.target[1] + sp * this.distance, this.target[2] + cy * cp * this.distance];
  }

  viewProj(aspect) {
    const proj = perspective(this.fovY, Math.max(aspect, 0.01), this.distance * 0.02, this.distance * 20);
    return multiply(proj, lookAt(this.eye(), this.target, [0, 1, 0]));
  }
}
