// The geometry baseline of `cargo xtask bench codec`: a capture's positions (`surfcast inspect
// --positions`) moved to their nearest grid points, each chunk of frames (the character's
// chunking, each motion on its own) coded as a glTF user would ship a morph sequence:
// meshoptimizer's vertex codec over 8-byte vertices (x, y, z as 16-bit integers and 2 bytes of
// padding), the first frame of a chunk whole and every later frame as its difference from the
// frame before, then gzip (level 9). Also the same without the frame differences.
//
// node bench/baseline.mjs POSITIONS_FILE [STEP_MM]
//   (MESHOPTIMIZER: the path of meshoptimizer's meshopt_encoder.js)
// The grid is the baked character's (the file's origin and step), or STEP_MM millimetres from the
// same origin. Prints one JSON object.

import { readFileSync } from 'node:fs';
import { gzipSync } from 'node:zlib';

const [file, stepMm] = process.argv.slice(2);
if (!file || !process.env.MESHOPTIMIZER) {
    console.error('usage: MESHOPTIMIZER=.../meshopt_encoder.js node bench/baseline.mjs POSITIONS_FILE [STEP_MM]');
    process.exit(2);
}
const { MeshoptEncoder } = await import(process.env.MESHOPTIMIZER);
await MeshoptEncoder.ready;

const bytes = readFileSync(file);
const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
if (bytes.toString('latin1', 0, 4) !== 'SCCP' || view.getUint32(4, true) !== 1) {
    throw new Error(`${file}: not a version 1 positions file`);
}
const positions = view.getUint32(8, true);
const chunkFrames = view.getUint32(12, true);
const motions = view.getUint32(16, true);
const framesOf = [];
for (let m = 0; m < motions; m++) framesOf.push(view.getUint32(20 + 4 * m, true));
const grid = 20 + 4 * motions;
const origin = [0, 1, 2].map((a) => view.getFloat32(grid + 4 * a, true));
const step = stepMm ? Number(stepMm) / 1000 : view.getFloat32(grid + 12, true);
const at = grid + 16;
const total = framesOf.reduce((a, b) => a + b, 0);
if (bytes.length !== at + total * positions * 12) {
    throw new Error(`${file}: ${bytes.length} bytes, expected ${at + total * positions * 12}`);
}
const coordinate = (frame, p, axis) =>
    Math.round((view.getFloat32(at + ((frame * positions + p) * 3 + axis) * 4, true) - origin[axis]) / step);

// One chunk: frames [first, first + count) of the file, as one vertex buffer.
function chunk(first, count, differences) {
    const buffer = new Uint8Array(count * positions * 8);
    const out = new DataView(buffer.buffer);
    for (let f = 0; f < count; f++) {
        for (let p = 0; p < positions; p++) {
            for (let axis = 0; axis < 3; axis++) {
                let v = coordinate(first + f, p, axis);
                if (differences && f > 0) v -= coordinate(first + f - 1, p, axis);
                if (v < -32768 || v > 65535 || (f > 0 && differences && v > 32767)) {
                    throw new Error(`frame ${first + f}, position ${p}: ${v} does not fit 16 bits`);
                }
                out.setUint16(((f * positions + p) * 4 + axis) * 2, v & 0xffff, true);
            }
        }
    }
    return gzipSync(MeshoptEncoder.encodeVertexBuffer(buffer, count * positions, 8), { level: 9 }).length;
}

let frame = 0;
let withDifferences = 0;
let whole = 0;
let chunks = 0;
for (const frames of framesOf) {
    for (let start = 0; start < frames; start += chunkFrames) {
        const count = Math.min(chunkFrames, frames - start);
        withDifferences += chunk(frame + start, count, true);
        whole += chunk(frame + start, count, false);
        chunks++;
    }
    frame += frames;
}
const bpvf = (b) => (b * 8) / (total * positions);
console.log(JSON.stringify({
    step_mm: step * 1000,
    positions,
    frames: total,
    chunks,
    bytes: withDifferences,
    bpvf: bpvf(withDifferences),
    whole_frames_bytes: whole,
    whole_frames_bpvf: bpvf(whole),
}));
