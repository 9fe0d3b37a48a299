// A user's page of the surfcast-player package: the element and a three.js scene with the
// adapter, both playing the character of `?src=` (default: the site's dan), with the types
// tsc checks. `window.consumer` gives the browser test both players' figures.

import 'surfcast-player';
import type { Graph, Stats, SurfcastPlayerElement } from 'surfcast-player';
import { SurfcastCharacter } from 'surfcast-player/three';
import * as THREE from 'three';

const src: string = new URLSearchParams(location.search).get('src') ?? '../characters/dan/';

const element: SurfcastPlayerElement = document.createElement('surfcast-player');
element.setAttribute('src', src);
element.setAttribute('width', '480');
element.setAttribute('height', '400');
element.addEventListener('motionchange', (e) => console.log(`element: ${e.detail.motion}`));
document.body.append(element);

const canvas = document.querySelector<HTMLCanvasElement>('#scene');
if (!canvas) throw new Error('no #scene canvas');
const renderer = new THREE.WebGLRenderer({ canvas, antialias: false });
const scene = new THREE.Scene();
scene.background = new THREE.Color(0xb9c3d1);
scene.add(new THREE.HemisphereLight(0xffffff, 0x667788, 2.5));
const camera = new THREE.PerspectiveCamera(35, canvas.width / canvas.height, 0.1, 100);
camera.position.set(0, 1.1, 4.5);
camera.lookAt(0, 0.9, 0);
const character = new SurfcastCharacter({ src, three: THREE });
scene.add(character);
renderer.setAnimationLoop((time: number) => {
  character.update(time, camera);
  renderer.render(scene, camera);
});

const graphs: Promise<[Graph, Graph]> = Promise.all([element.ready, character.ready]);
graphs.then(([g]) => {
  const walk = g.motions.find((m) => m.name.includes('walk'));
  if (walk) element.play(walk.name);
});

declare global {
  interface Window {
    consumer: { element: () => Stats | null; three: () => Stats | null; ready: Promise<[Graph, Graph]> };
  }
}
window.consumer = { element: () => element.stats(), three: () => character.stats(), ready: graphs };
