// Plays a glTF file with three.js (GLTFLoader + AnimationMixer) in Node and prints, for each sample
// time, every node's local position, scale, quaternion and morph weights as JSON:
//   node playback.mjs FILE.glb|FILE.gltf T0,T1,...
//   -> {"times": [...], "nodes": {"<node index>": {"name": ..., "translation": [[x,y,z], ...],
//       "rotation": [[x,y,z,w], ...], "scale": [[x,y,z], ...], "weights": [[...], ...]}}}
// Every clip plays at once, from time 0, once (clamped at its end), as a viewer starts an asset.
// No DOM: images are never decoded (gltf_bytes.mjs). Exit 0 with the JSON, 2 when loading failed.
import path from 'node:path';
import { pathToFileURL } from 'node:url';
import { packedGltf } from './gltf_bytes.mjs';

const jsDir = process.env.PINNBAKE_JS_DIR;
const three = path.join(jsDir, 'node_modules', 'three');
// GLTFLoader imports the bare 'three', which resolves to build/three.module.js: importing the same file
// here gives one module instance (one AnimationMixer class, one Object3D class).
const THREE = await import(pathToFileURL(path.join(three, 'build', 'three.module.js')).href);
const { GLTFLoader } = await import(pathToFileURL(path.join(three, 'examples', 'jsm', 'loaders', 'GLTFLoader.js')).href);

const file = process.argv[2];
const times = (process.argv[3] ?? '').split(',').filter((s) => s.length).map(Number);

try {
  const { json, glb } = await packedGltf(file);
  const gltf = await new Promise((resolve, reject) => new GLTFLoader().parse(glb, '', resolve, reject));

  // Node index of each three object, from the loader's own association table.
  const objects = new Map();
  gltf.scene.traverse((o) => {
    const a = gltf.parser.associations.get(o);
    if (a && a.nodes !== undefined && !objects.has(a.nodes)) objects.set(a.nodes, o);
  });

  const mixer = new THREE.AnimationMixer(gltf.scene);
  const actions = gltf.animations.map((clip) => {
    const action = mixer.clipAction(clip);
    action.setLoop(THREE.LoopOnce, 1);
    action.clampWhenFinished = true;
    return action;
  });

  const out = { times, nodes: {} };
  for (const [index, o] of objects) out.nodes[index] = { name: json.nodes[index].name ?? '', translation: [], rotation: [], scale: [], weights: [] };
  for (const t of times) {
    // A clip that reached its end pauses itself, and a paused action ignores later setTime(): start every
    // clip afresh for each sample, so each sample is "play from 0 for t seconds".
    for (const a of actions) a.reset().play();
    mixer.setTime(t);
    for (const [index, o] of objects) {
      const n = out.nodes[index];
      n.translation.push(o.position.toArray());
      n.rotation.push(o.quaternion.toArray());
      n.scale.push(o.scale.toArray());
      // A mesh node with morph targets: three puts the weights on the Mesh (or on each primitive's mesh
      // under a Group).
      let mesh = o.morphTargetInfluences ? o : null;
      if (!mesh) for (const c of o.children) if (c.morphTargetInfluences && gltf.parser.associations.get(c)?.nodes === undefined) { mesh = c; break; }
      n.weights.push(mesh ? Array.from(mesh.morphTargetInfluences) : []);
    }
  }
  process.stdout.write(JSON.stringify(out));
} catch (e) {
  process.stderr.write(String(e && e.stack ? e.stack : e) + '\n');
  process.exit(2);
}
