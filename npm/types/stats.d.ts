// The figures a playing character reports: the element's, `open()`'s and the three.js
// adapter's `stats()`, and (the page's fields aside) `surfcast play --json`.

/** Request-to-answer times of motion requests, in milliseconds. */
export interface Latency {
  count: number;
  mean: number;
  p95: number;
  max: number;
}

/** Bytes received, by what they were. */
export interface Bytes {
  manifest: number;
  topology: number;
  geometry: number;
  texture: number;
  total: number;
}

/** One fetch of the session, as the page made it. */
export interface Fetch {
  path: string;
  start: number;
  end: number;
  [field: string]: unknown;
}

/** What the page's WebCodecs decoding did (null without a video ladder). */
export interface VideoStats {
  frames: number;
  mean_decode_ms: number | null;
  decoders: number;
  worker: boolean;
  /** Pictures of the first texture chunk, decoded as it came (before the player was up), that
   * the session took. */
  early: number;
}

export interface Stats {
  /** The character's name (its manifest's). */
  character: string;
  policy: 'stream' | 'download-all';
  /** Seconds from the first frame to now (the page: since the page's start). */
  duration_s: number;
  /** From the session's first request to its first frame drawn; null before it. */
  ttff_ms: number | null;
  stalls: number;
  stall_ms: number;
  /** Of the stalls, those that waited for images whose chunks were in. */
  image_stalls: number;
  stale_frames: number;
  neighbour_image_frames: number;
  skipped_ms: number;
  bytes: Bytes;
  requests: number;
  peak_cache_bytes: number;
  cache_bytes: number;
  /** Seconds of playback in hand now. */
  buffered_s: number;
  frames_played: number;
  transition_latency_ms: Latency;
  ideal_transition_latency_ms: Latency;
  refetches: number;
  failures: number;
  evicted: number;
  /** The player's estimate of the link's throughput, bytes per second. */
  estimated_bytes_per_s: number;
  /** The texture ladder played: 'av1', 'h264' or 'jpeg'. */
  texture_codec: string;
  /** Frames drawn, by the texture level of their heaviest sample (0: the top level). */
  texture_level_histogram: number[];
  /** Mean displayed PSNR of the levels the frames were drawn with; null where the manifest gives none. */
  displayed_texture_psnr_db: number | null;
  texture_chunks_fetched: number[];
  current_motion: number;
  parameter: number | null;
  /** Its share of the page's view, 0 to 1 (0: out of view, paused). */
  weight: number;
  /** The characters on the page's link (one throughput estimate, one order of fetches). */
  link_sessions: number;
  /** 'BrowserWebGpu' (wgpu's renderer) or 'WebGL2' (the page's); the adapter has none. */
  backend?: string;
  /** Always null in a page: only the headless player models the link. */
  bandwidth_bytes_per_s: null;
  rtt_ms: null;
  /** Frames drawn in the last second. */
  fps: number;
  frame_ms_median: number | null;
  js_heap_bytes: number | null;
  wasm_memory_bytes: number;
  video: VideoStats | null;
  fetch_log: Fetch[];
  /** The last fetch error, if any. */
  error: string | null;
}

/** A motion of the character's graph. */
export interface Motion {
  name: string;
  frames: number;
  looping: boolean;
}

/** A parametric node: motions blended by one parameter. */
export interface ParametricNode {
  name: string;
  parameter: string;
  min: number;
  max: number;
  motions: string[];
}

/** What a character offers: its motions, parametric nodes and texture levels. */
export interface Graph {
  name: string;
  fps: number;
  chunk_frames: number;
  texture_codec: string;
  /** Index of the motion it starts with. */
  default: number;
  motions: Motion[];
  parametric: ParametricNode[];
  levels: unknown[];
}
