// The one way the browser tests and benchmarks start Debian's Chromium (through playwright-core):
// headless, no sandbox (root), no network of its own beyond the page's, and WebGL2 drawn by
// SwiftShader (`webgl`), or WebGPU through SwiftShader's Vulkan (`webgpu`). Figures name these
// flags next to them.

const { chromium } = await import(process.env.PLAYWRIGHT_CORE || 'playwright-core');

export const BASE_FLAGS = ['--no-sandbox', '--disable-quic', '--no-first-run', '--disable-background-networking', '--disable-component-update', '--disable-sync', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'];

/** Flags for `backend`: 'webgl' (no GPU process features, WebGL2 in SwiftShader) or 'webgpu'. */
export function flagsFor(backend = 'webgl', extra = []) {
  const gpu = backend === 'webgpu' ? ['--enable-unsafe-webgpu', '--enable-features=Vulkan', '--use-vulkan=swiftshader'] : ['--disable-gpu'];
  return [...BASE_FLAGS, ...gpu, ...extra];
}

/** A headless Chromium with the flags of `backend`. */
export function launch(backend = 'webgl', extra = []) {
  return chromium.launch({ executablePath: process.env.CHROMIUM || '/usr/bin/chromium', args: flagsFor(backend, extra) });
}
