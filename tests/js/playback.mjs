// Plays a glTF file with three.js (GLTFLoader + AnimationMixer) in Node and prints, for each sample
// time, every node's local position, scale, quaternion and morph weights as JSON:
//   node playback.mjs FILE.glb|FILE.gltf T0,T1,...
//   -> {"times": [...], "nodes": {"<node index>": {"name": ..., "translation": [[x,y,z], ...],
//       "rotation": [[x,y,z,w], ...], "scale": [[x,y,z], ...], "weights": [[...], ...]}}}
// Every clip plays at once, from time 0, once (clamped at its end), as a viewer starts an asset.
// No DOM: images are never decoded (pinnbake's tests look only at animation), so textures and images are
// removed before three sees the file. Exit 0 with the JSON, 2 when loading failed.
import { readFile } from 'node:fs/promises';
import path from 'node:path';
import { pathToFileURL } from 'node:url';

const jsDir = process.env.PINNBAKE_JS_DIR;
const three = path.join(jsDir, 'node_modules', 'three');
// GLTFLoader imports the bare 'three', which resolves to build/three.module.js: importing the same file
// here gives one module instance (one AnimationMixer class, one Object3D class).
const THREE = await import(pathToFileURL(path.join(three, 'build', 'three.module.js')).href);
const { GLTFLoader } = await import(pathToFileURL(path.join(three, 'examples', 'jsm', 'loaders', 'GLTFLoader.js')).href);

const file = process.argv[2];
const times = (process.argv[3] ?? '').split(',').filter((s) => s.length).map(Number);

// GLB: JSON chunk + BIN chunk (glTF 2.0 section 4.4); .gltf: JSON text with external or data URIs.
function splitGlb(bytes) {
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  if (view.getUint32(0, true) !== 0x46546c67) return null;
  const jsonLength = view.getUint32(12, true);
  const json = JSON.parse(new TextDecoder().decode(bytes.subarray(20, 20 + jsonLength)));
  let bin = null;
  const binStart = 20 + jsonLength;
  if (binStart + 8 <= bytes.byteLength) {
    const binLength = view.getUint32(binStart, true);
    bin = bytes.subarray(binStart + 8, binStart + 8 + binLength);
  }
  return { json, bin };
}

// three would fetch URIs through FileLoader, which needs browser globals (ProgressEvent) Node lacks, so
// the file is re-packed as one GLB (one BIN from every buffer: a GLB chunk, data URIs or files beside the
// glTF) and parsed from an ArrayBuffer.
// Every buffer of the file as one BIN (buffers after the first appended at 4-byte alignment, their
// bufferViews moved along), so that files with several .bin files play too.
async function oneBuffer(json, glbBin, dir) {
  const buffers = json.buffers ?? [];
  if (buffers.length === 0) return null;
  const parts = [];
  const offsets = [];
  let size = 0;
  for (let i = 0; i < buffers.length; ++i) {
    const b = buffers[i];
    const bytes =
      i === 0 && b.uri === undefined ? glbBin
      : b.uri.startsWith('data:') ? Buffer.from(b.uri.slice(b.uri.indexOf(',') + 1), 'base64')
      : await readFile(path.resolve(dir, decodeURIComponent(b.uri)));
    size += (4 - (size % 4)) % 4;
    offsets.push(size);
    parts.push(bytes.subarray(0, b.byteLength));
    size += b.byteLength;
  }
  const bin = new Uint8Array(size);
  parts.forEach((p, i) => bin.set(p, offsets[i]));
  for (const v of json.bufferViews ?? []) {
    v.byteOffset = (v.byteOffset ?? 0) + offsets[v.buffer];
    v.buffer = 0;
  }
  json.buffers = [{ byteLength: size }];
  return bin;
}

function packGlb(json, bin) {
  const pad = (n) => (4 - (n % 4)) % 4;
  const text = new TextEncoder().encode(JSON.stringify(json));
  const jsonChunk = new Uint8Array(text.length + pad(text.length)).fill(0x20);
  jsonChunk.set(text);
  const binChunk = bin ? new Uint8Array(bin.length + pad(bin.length)) : null;
  if (bin) binChunk.set(bin);
  const total = 12 + 8 + jsonChunk.length + (bin ? 8 + binChunk.length : 0);
  const out = new Uint8Array(total);
  const v = new DataView(out.buffer);
  v.setUint32(0, 0x46546c67, true);
  v.setUint32(4, 2, true);
  v.setUint32(8, total, true);
  v.setUint32(12, jsonChunk.length, true);
  v.setUint32(16, 0x4e4f534a, true);
  out.set(jsonChunk, 20);
  if (bin) {
    const at = 20 + jsonChunk.length;
    v.setUint32(at, binChunk.length, true);
    v.setUint32(at + 4, 0x004e4942, true);
    out.set(binChunk, at + 8);
  }
  return out.buffer;
}

// Images would need a DOM (ImageLoader) or createImageBitmap: drop the textures' images so the loader
// never tries; materials then simply have no maps.
function dropImages(json) {
  delete json.images;
  delete json.textures;
  delete json.samplers;
  for (const m of json.materials ?? []) {
    const pbr = m.pbrMetallicRoughness ?? {};
    delete pbr.baseColorTexture;
    delete pbr.metallicRoughnessTexture;
    delete m.normalTexture;
    delete m.occlusionTexture;
    delete m.emissiveTexture;
  }
}

try {
  const bytes = new Uint8Array(await readFile(file));
  const glb = splitGlb(bytes);
  const json = glb ? glb.json : JSON.parse(new TextDecoder().decode(bytes));
  const bin = await oneBuffer(json, glb?.bin ?? null, path.dirname(file));
  dropImages(json);

  const gltf = await new Promise((resolve, reject) => new GLTFLoader().parse(packGlb(json, bin), '', resolve, reject));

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
