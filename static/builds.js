// The player's wasm builds, each loaded once: 'webgpu' draws on its own canvas (wgpu's renderer),
// 'core' has no renderer (the page's WebGL2 renderer or the three.js adapter draws its mesh).
// Loading one does not load the other.

const booted = new Map();

/** The wasm module of a build, loaded once: { backend, mod, memory }. */
export function boot(backend) {
  if (!booted.has(backend)) {
    const dir = new URL(`./pkg/${backend}/`, import.meta.url);
    booted.set(backend, import(new URL('surfcast_client.js', dir).href).then(async (mod) => {
      const w = await mod.default({ module_or_path: new URL('surfcast_client_bg.wasm', dir) });
      return { backend, mod, memory: w.memory };
    }));
  }
  return booted.get(backend);
}
