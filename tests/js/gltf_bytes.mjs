// Reading a glTF file for three.js under Node (shared by playback.mjs and vrm_play.mjs): GLTFLoader's
// FileLoader needs browser globals Node lacks, so the file is re-packed as one GLB (every buffer in one BIN)
// and parsed from an ArrayBuffer; images are dropped (no DOM to decode them; the tests look at animation).
//   const { json, glb } = await packedGltf(FILE)  -> the parsed JSON (images removed) and the GLB bytes
import { readFile } from 'node:fs/promises';
import path from 'node:path';

// GLB: JSON chunk + BIN chunk (glTF 2.0 section 4.4); .gltf: JSON text with external or data URIs.
export function splitGlb(bytes) {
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
export async function oneBuffer(json, glbBin, dir) {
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

export function packGlb(json, bin) {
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
export function dropImages(json) {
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

// FILE as { json, glb }: its JSON (images dropped) and one GLB ArrayBuffer of it for GLTFLoader.parse().
export async function packedGltf(file) {
  const bytes = new Uint8Array(await readFile(file));
  const glb = splitGlb(bytes);
  const json = glb ? glb.json : JSON.parse(new TextDecoder().decode(bytes));
  const bin = await oneBuffer(json, glb?.bin ?? null, path.dirname(file));
  dropImages(json);
  return { json, glb: packGlb(json, bin) };
}
