// surfcast-player: the web player. Importing it defines <surfcast-player>.

import type { Graph, Stats } from './stats.js';
export type { Bytes, Fetch, Graph, Latency, Motion, ParametricNode, Stats, VideoStats } from './stats.js';

/** Options of {@link open}. */
export interface OpenOptions {
  /** A document (or shadow root) whose #motions, #keys, #parameters, #buffer, #stats, #status and #dance the player fills. */
  ui?: Document | DocumentFragment | null;
  /** 'webgpu' (wgpu's renderer) or 'webgl' (the page's WebGL2 renderer); by default WebGPU where the browser has it. */
  backend?: 'webgpu' | 'webgl';
  /** Bytes of chunks held (default 256 MB). */
  budget?: number;
  /** 'download-all': everything first, the paper's client, for comparisons. */
  policy?: 'stream' | 'download-all';
  /** 'jpeg', 'av1' or 'h264': that texture ladder only (then JPEG). */
  textures?: 'jpeg' | 'av1' | 'h264';
  /** Called with the motion's name when it changes. */
  onMotion?: (motion: string) => void;
  /** false: no `window.surfcast`. */
  global?: boolean;
}

/** A character playing in a canvas, as {@link open} gives it. */
export interface Character {
  readonly graph: Graph;
  stats(): Stats;
  /** Asks for a motion by name; false when the character has none of that name. */
  request(motion: string): boolean;
  /** Sets a parametric node's parameter (the node by index, name or parameter name). */
  setParameter(node: number | string, value: number): boolean;
  /** Plays these motions in turn. */
  sequence(motions: string[]): void;
  /** Stops drawing and fetching for good, and frees the session. */
  dispose(): void;
}

/** Opens the character whose folder is `base` (a URL ending in '/') in `canvas`. */
export function open(canvas: HTMLCanvasElement, base: string, options?: OpenOptions): Promise<Character>;

/** Names of the characters the site's server lists (`base`: the site, ending in '/'). */
export function catalog(base?: string): Promise<string[]>;

/** `motionchange`'s detail. */
export interface MotionChangeDetail {
  motion: string;
}

/**
 * `<surfcast-player src="https://HOST/characters/dan/" width="640" height="400" motion="walk"
 * controls>`: a character on any page, in its own shadow DOM.
 */
export interface SurfcastPlayerElement extends HTMLElement {
  /** The character's graph once it plays; rejects when it cannot load. */
  readonly ready: Promise<Graph>;
  /** Asks for a motion by name; false before `ready` or when the character has none of that name. */
  play(motion: string): boolean;
  setParameter(node: number | string, value: number): boolean;
  sequence(motions: string[]): void;
  /** The figures so far; null before `ready`. */
  stats(): Stats | null;
  /** Stops drawing and fetching for good. */
  dispose(): void;
  addEventListener<K extends keyof SurfcastPlayerEventMap>(
    type: K,
    listener: (this: SurfcastPlayerElement, ev: SurfcastPlayerEventMap[K]) => unknown,
    options?: boolean | AddEventListenerOptions,
  ): void;
  addEventListener(type: string, listener: EventListenerOrEventListenerObject, options?: boolean | AddEventListenerOptions): void;
}

export interface SurfcastPlayerEventMap extends HTMLElementEventMap {
  ready: Event;
  motionchange: CustomEvent<MotionChangeDetail>;
}

declare global {
  interface HTMLElementTagNameMap {
    'surfcast-player': SurfcastPlayerElement;
  }
}
