// surfcast-player/three: a streamed character as a three.js Mesh, drawn by the site's renderer.

import type { Camera, Material, Mesh } from 'three';
import type { Graph, Stats } from './stats.js';
export type { Graph, Stats } from './stats.js';

export interface CharacterOptions {
  /** The character's folder, a URL ending in '/'. */
  src: string;
  /** The three.js module (`import * as THREE from 'three'`). */
  three: typeof import('three');
  /** A material of the scene's own to draw with (a MeshStandardMaterial by default). */
  material?: Material;
  /** Bytes of chunks held (default 256 MB). */
  budget?: number;
  /** 'download-all': everything first, the paper's client, for comparisons. */
  policy?: 'stream' | 'download-all';
  /** 'jpeg', 'av1' or 'h264': that texture ladder only (then JPEG). */
  textures?: 'jpeg' | 'av1' | 'h264';
}

/** Its `motionchange` event (three.js's dispatchEvent). */
export interface MotionChangeEvent {
  type: 'motionchange';
  motion: string;
}

/** A character for a three.js scene: a Mesh to add, move and light. */
export class SurfcastCharacter extends Mesh {
  constructor(options: CharacterOptions);
  /** The character's graph once it plays; rejects when it cannot load. */
  readonly ready: Promise<Graph>;
  /** True once it has a frame to draw. */
  readonly hasFrame: boolean;
  readonly graph: Graph | null;
  /** False while it is out of the view (or the tab is hidden): paused, it fetches only its
   * current chunk. */
  readonly inView: boolean;
  /** Steps the session from the page's frame loop; true when the character changed. `camera`
   * (else the one it was last drawn with) gives its share of the view, which orders the page's
   * fetches across its characters. */
  update(time?: number, camera?: Camera): boolean;
  play(motion: string): boolean;
  setParameter(node: number | string, value: number): boolean;
  sequence(motions: string[]): void;
  stats(): Stats | null;
  /** Stops fetching for good and frees the GPU resources and the session. */
  dispose(): void;
}

/** Starts loading a character before three.js or the scene is up; the next SurfcastCharacter with this src takes it over. */
export function preload(src: string, options?: Omit<CharacterOptions, 'src' | 'three' | 'material'>): Promise<void>;
