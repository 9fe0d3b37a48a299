import { boot } from './builds.js';

// Which build of the player: WebGPU where the browser offers it (it hands our WGSL to the
// browser as it is, so that build is small), WebGL2 otherwise. The page may insist with ?webgl
// or ?webgpu. The choice and the download start as this module loads, before any character is
// opened.

async function chooseBackend() {
  const q = new URLSearchParams(typeof location === 'undefined' ? '' : location.search);
  if (q.has('webgl')) return 'webgl';
  if (!navigator.gpu) return 'webgl';
  if (q.has('webgpu')) return 'webgpu';
  try {
    return (await navigator.gpu.requestAdapter()) ? 'webgpu' : 'webgl';
  } catch {
    return 'webgl';
  }
}

export { boot };

/** The build this browser gets. The site's own page chose already (its head starts the
 * download); other pages choose here. */
export const preferred = globalThis.surfcastBackend ?? chooseBackend();
// Without WebGPU the page draws the core build with its own WebGL2 renderer.
preferred.then((backend) => boot(backend === 'webgl' ? 'core' : backend));
