// Runs a wasm32-wasip1 test binary under Node's WASI (cargo's runner for that target, set by
// `cargo xtask test`): the protocol's damage and arithmetic tests on a 32-bit usize.
// Usage: node run.mjs TEST.wasm [ARGS...]
import { readFileSync } from 'node:fs';
import { WASI } from 'node:wasi';

const [wasm, ...args] = process.argv.slice(2);
const wasi = new WASI({ version: 'preview1', args: [wasm, ...args], env: { RUST_BACKTRACE: '0' }, returnOnExit: true });
const instance = await WebAssembly.instantiate(await WebAssembly.compile(readFileSync(wasm)), wasi.getImportObject());
process.exit(wasi.start(instance));
