// surfcast-player/core: one character's session without a renderer, for a page that draws it
// itself. The element and the three.js adapter are built on it.

import type { Graph, Stats } from './stats.js';
export type { Graph, Stats } from './stats.js';

/** The renderer-less build, loaded once per page. */
export interface Build {
  backend: 'core';
  mod: unknown;
  memory: WebAssembly.Memory;
}

/** Loads the renderer-less build (once). */
export function boot(backend: 'core'): Promise<Build>;

/** A range fetched before the player was up (the chunks the first frame needs). */
export interface EarlyRange {
  path: string;
  start: number;
  end: number;
  body: Promise<Uint8Array>;
  /** Stops its download (the first plan did not take it). */
  abort?: () => void;
  /** The texture chunk's pictures, decoding since it came (`decodeEarly`); Playback takes them. */
  pictures?: unknown;
}

/** The character's manifest, topology and first chunks, fetched while the wasm downloads. */
export interface CharacterFetch {
  /** `textures` defaults to `fetchCharacter`'s. */
  loaded(wasm: Build, textures?: 'jpeg' | 'av1' | 'h264'): Promise<{ manifest: Uint8Array; topology: Uint8Array; codecs: string; early: EarlyRange[] }>;
}

/** Starts fetching the character in folder `baseUrl` (ending in '/'); `textures` limits the
 * texture ladders (JPEG stays the fallback). `decodeEarly`: the first video texture chunk
 * decodes as soon as it is in, before the player is up (for a page that shows the character at
 * once; leave it off where it may be out of view). Default false. */
export function fetchCharacter(baseUrl: string, textures?: 'jpeg' | 'av1' | 'h264', options?: { decodeEarly?: boolean }): CharacterFetch;

export interface PlaybackOptions {
  wasm: Build;
  baseUrl: string;
  manifest: Uint8Array;
  topology: Uint8Array;
  codecs: string;
  /** From `loaded`: a planned fetch that starts where one of these does takes its bytes. */
  early?: EarlyRange[];
  budget?: number;
  downloadAll?: boolean;
  /** Called with each decoded image and the slot (0 or 1) it is drawn in. */
  bindTexture: (slot: number, image: ImageBitmap | VideoFrame) => void;
  /** false where whether the character is in view is known only at its first setWeight or
   * tick (a scene's camera): nothing is decoded before then. Default true. */
  shown?: boolean;
}

/** One character's session, fetches and images, stepped from the page's frame loop. */
export class Playback {
  constructor(options: PlaybackOptions);
  readonly graph: Graph;
  /** The wasm player (its mesh and frame accessors). */
  readonly player: unknown;
  /** Steps the session; true when a new frame was played. */
  tick(): boolean;
  /** Says the frame played was drawn. */
  drawn(): void;
  /** The new motion's name when it changed since the last call, else null. */
  motionChange(): string | null;
  stats(): Stats;
  request(motion: string): boolean;
  setParameter(node: number | string, value: number): boolean;
  sequence(motions: string[]): void;
  dispose(): void;
}

/** Seconds on the page's clock. */
export function now(): number;
