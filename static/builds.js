// The player's wasm builds, each loaded once: 'webgpu' draws on its own canvas (wgpu's renderer),
// 'core' has no renderer (the page's WebGL2 renderer or the three.js adapter draws its mesh).
// Loading one does not load the other. Each build's module and wasm are named by literal paths
// beside this module, so that a bundler (Vite, webpack, esbuild) finds both and emits them with
// the page; served as they are, they resolve the same way.

const BUILDS = {
  webgpu: () => Promise.all([import('./pkg/webgpu/surfcast_client.js'), new URL('./pkg/webgpu/surfcast_client_bg.wasm', import.meta.url)]),
  core: () => Promise.all([import('./pkg/core/surfcast_client.js'), new URL('./pkg/core/surfcast_client_bg.wasm', import.meta.url)]),
};

const booted = new Map();

/** The wasm module of a build, loaded once: { backend, mod, memory }. */
export function boot(backend) {
  if (!booted.has(backend)) {
    const build = BUILDS[backend];
    if (!build) return Promise.reject(new Error(`surfcast: no build named ${backend}`));
    booted.set(backend, build().then(async ([mod, wasm]) => {
      const w = await mod.default({ module_or_path: wasm });
      return { backend, mod, memory: w.memory };
    }));
  }
  return booted.get(backend);
}
