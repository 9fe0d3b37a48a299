// surfcast-player/core: one character's session without a renderer (the renderer-less build,
// its fetches and images), for a page that draws the mesh itself.

export { boot } from './builds.js';
export { Playback, fetchCharacter, now } from './playback.js';
