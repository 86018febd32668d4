// The HTML page of a bake (src/diag/html.h) in a real browser: Debian's chromium, headless, driven over
// the DevTools protocol on a pipe (--remote-debugging-pipe: no npm driver, nothing downloaded). Checks, by
// the page's API and by pixel statistics of screenshots:
//   the demo (testdata/demo.gltf baked with --html): no console error or exception, under 2 MB; both views
//   render; at each key time the baked and the original node stand at the key (the keys read from the
//   glTF's own accessors here), within 1e-5; one table row per report node with its solver; the original
//   view draws the original curves and the baked view the baked ones, so with the meshes hidden the two
//   views' drawn pixels differ where the bake strays from the linear original; the overlay draws both
//   curves in one view; a hover over a node shows its name; the arrow keys step one frame; a click on a
//   row selects its node and scrolls to its plot; every row's plot is drawn;
//   the rope chain (testdata/rope_chain.gltf, --nodes RopeTop --method rope): every chain node is in the
//   skeleton and its projected position lies on drawn pixels; the strobe plot stands in the scene's up;
//   a textured asset (AnimatedCube from PINNBAKE_ASSETS_DIR, a .gltf with an external PNG): the .glb bake
//   lists no external resource (Khronos validator) and its image decodes to the original's pixels; the
//   page renders the texture (the colour histogram differs from the same view untextured);
//   a skinned asset (RiggedSimple): every skin joint drawn, side by side and overlaid;
//   a generated 100-node bake: the page is under 5 MB and draws its first frame within 5 s;
//   `pinnbake view` of a rotation bake: finds the original through the report and loads clean.
// Run by ctest: node page.test.mjs, with PINNBAKE_EXE, PINNBAKE_TESTDATA, PINNBAKE_ASSETS_DIR and
// PINNBAKE_JS_DIR; CHROMIUM overrides the browser; PINNBAKE_SCREENSHOT=FILE.png also saves the overlay view
// of the demo (the README's figure). Exit 77 (skip) without chromium, unless CI=true; the asset cases
// skip without the assets or the validator, unless CI=true.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { spawn, execFileSync } from 'node:child_process';
import { existsSync, mkdtempSync, readFileSync, rmSync, statSync, writeFileSync, copyFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { pathToFileURL } from 'node:url';

const chromium = process.env.CHROMIUM ?? '/usr/bin/chromium';
if (!existsSync(chromium)) {
  console.log(`${chromium} missing (apt-get install chromium, or cmake/setup.sh): no browser test`);
  process.exit(process.env.CI === 'true' ? 1 : 77);
}
const exe = process.env.PINNBAKE_EXE;
const testdata = process.env.PINNBAKE_TESTDATA;
const kKeyTolerance = 1e-5;       // scene units: float32 samples at key times, read back through three.js
const kMaxPageBytes = 2 * 1024 * 1024;
const kMaxLargePageBytes = 5 * 1024 * 1024;  // a 100-node bake
const kMaxFirstFrameMs = 5000;
const kBackground = [0x1d, 0x20, 0x26];  // diag/html.cpp kBackground

// The translation keys of every animated node, straight from the glTF's accessors (glTF 2.0 5.1, 3.6.2).
function translationKeys(gltfPath) {
  const json = JSON.parse(readFileSync(gltfPath, 'utf8'));
  const bin = readFileSync(path.join(path.dirname(gltfPath), json.buffers[0].uri));
  const floats = (index) => {
    const a = json.accessors[index];
    const v = json.bufferViews[a.bufferView];
    const n = a.count * { SCALAR: 1, VEC3: 3, VEC4: 4 }[a.type];
    const start = (v.byteOffset ?? 0) + (a.byteOffset ?? 0);
    return Array.from({ length: n }, (_, i) => bin.readFloatLE(start + 4 * i));
  };
  const out = [];
  for (const anim of json.animations)
    for (const c of anim.channels) {
      if (c.target.path !== 'translation') continue;
      const s = anim.samplers[c.sampler];
      assert.equal(s.interpolation ?? 'LINEAR', 'LINEAR', 'the check reads LINEAR keys');
      out.push({ name: json.nodes[c.target.node].name, times: floats(s.input), values: floats(s.output) });
    }
  return out;
}

// A minimal DevTools client on fds 3 (to the browser) and 4 (from it): NUL-terminated JSON messages.
class Browser {
  constructor() {
    this.profile = mkdtempSync(path.join(tmpdir(), 'pinnbake-chromium-'));
    this.proc = spawn(chromium, [
      '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
      '--disable-component-update', '--disable-sync', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
      '--remote-debugging-pipe', `--user-data-dir=${this.profile}`, '--window-size=1280,2000', 'about:blank'],
      { stdio: ['ignore', 'ignore', 'pipe', 'pipe', 'pipe'] });
    this.stderr = '';
    this.proc.stdio[2].on('data', (d) => { this.stderr += d; });
    this.next = 1;
    this.pending = new Map();
    this.listeners = [];
    let buffer = '';
    this.proc.stdio[4].on('data', (chunk) => {
      buffer += chunk.toString('utf8');
      for (let end = buffer.indexOf('\0'); end >= 0; end = buffer.indexOf('\0')) {
        const message = JSON.parse(buffer.slice(0, end));
        buffer = buffer.slice(end + 1);
        if (message.id && this.pending.has(message.id)) {
          const { resolve, reject } = this.pending.get(message.id);
          this.pending.delete(message.id);
          if (message.error) reject(new Error(JSON.stringify(message.error)));
          else resolve(message.result);
        } else {
          for (const l of this.listeners) l(message);
        }
      }
    });
  }
  send(method, params = {}, sessionId = undefined) {
    const id = this.next++;
    this.proc.stdio[3].write(JSON.stringify({ id, method, params, ...(sessionId ? { sessionId } : {}) }) + '\0');
    return new Promise((resolve, reject) => this.pending.set(id, { resolve, reject }));
  }
  async close() {
    try { await this.send('Browser.close'); } catch { /* gone already */ }
    await new Promise((r) => (this.proc.exitCode !== null ? r() : this.proc.on('exit', r)));
    rmSync(this.profile, { recursive: true, force: true });
  }
}

// Decodes the screenshot's PNG far enough to count pixels: zlib inflate of IDAT, filters undone (RGBA 8-bit).
async function decodePng(buffer) {
  const { inflateSync } = await import('node:zlib');
  const width = buffer.readUInt32BE(16), height = buffer.readUInt32BE(20);
  assert.equal(buffer[24], 8, 'bit depth');
  const channels = { 2: 3, 6: 4 }[buffer[25]];
  const idat = [];
  for (let at = 8; at < buffer.length;) {
    const length = buffer.readUInt32BE(at), type = buffer.toString('latin1', at + 4, at + 8);
    if (type === 'IDAT') idat.push(buffer.subarray(at + 8, at + 8 + length));
    at += 12 + length;
  }
  const raw = inflateSync(Buffer.concat(idat));
  const stride = width * channels;
  const out = Buffer.alloc(height * stride);
  for (let y = 0; y < height; ++y) {
    const filter = raw[y * (stride + 1)];
    for (let x = 0; x < stride; ++x) {
      const v = raw[y * (stride + 1) + 1 + x];
      const a = x >= channels ? out[y * stride + x - channels] : 0;
      const b = y > 0 ? out[(y - 1) * stride + x] : 0;
      const c = x >= channels && y > 0 ? out[(y - 1) * stride + x - channels] : 0;
      const p = a + b - c, pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c);
      const predictor = [0, a, b, (a + b) >> 1, pa <= pb && pa <= pc ? a : pb <= pc ? b : c][filter];
      out[y * stride + x] = (v + predictor) & 255;
    }
  }
  return { width, height, channels, pixels: out };
}

// Opens `page` from file:// in a fresh headless chromium and runs `check({evaluate, send})` on it once
// window.pinnbake.ready has settled; then asserts the page logged no console error and no exception.
async function withPage(page, check) {
  const browser = new Browser();
  try {
    const { targetId } = await browser.send('Target.createTarget', { url: 'about:blank' });
    const { sessionId } = await browser.send('Target.attachToTarget', { targetId, flatten: true });
    const errors = [];
    browser.listeners.push((m) => {
      if (m.sessionId !== sessionId) return;
      if (m.method === 'Runtime.exceptionThrown') errors.push(JSON.stringify(m.params.exceptionDetails));
      if (m.method === 'Runtime.consoleAPICalled' && (m.params.type === 'error' || m.params.type === 'assert'))
        errors.push(m.params.args.map((a) => a.value ?? a.description).join(' '));
      if (m.method === 'Log.entryAdded' && m.params.entry.level === 'error') errors.push(m.params.entry.text);
    });
    const send = (method, params) => browser.send(method, params, sessionId);
    const evaluate = async (expression) => {
      const r = await send('Runtime.evaluate', { expression, awaitPromise: true, returnByValue: true });
      if (r.exceptionDetails) throw new Error(`${expression}: ${JSON.stringify(r.exceptionDetails)}`);
      return r.result.value;
    };
    await send('Runtime.enable');
    await send('Log.enable');
    await send('Page.enable');
    await send('Emulation.setDeviceMetricsOverride', { width: 1280, height: 1400, deviceScaleFactor: 1, mobile: false });
    await send('Page.navigate', { url: pathToFileURL(page).href });
    for (let i = 0; i < 600 && !(await evaluate('!!(window.pinnbake && window.pinnbake.ready)')); ++i)
      await new Promise((r) => setTimeout(r, 50));
    await evaluate('window.pinnbake.ready');
    assert.equal(await evaluate('window.pinnbake.error'), null, 'the page reports a load error');
    await check({ evaluate, send });
    assert.deepEqual(errors, [], 'console errors');
  } finally {
    await browser.close();
  }
}

async function screenshot(send) {
  const shot = await send('Page.captureScreenshot', { format: 'png', captureBeyondViewport: true });
  return decodePng(Buffer.from(shot.data, 'base64'));
}
const offBackground = (image, at) =>
  Math.abs(image.pixels[at] - kBackground[0]) + Math.abs(image.pixels[at + 1] - kBackground[1]) +
  Math.abs(image.pixels[at + 2] - kBackground[2]);
// Per pixel of a canvas rectangle `r` of the screenshot: f(at, x, y) with `at` the pixel's byte offset.
function eachPixel(image, r, f) {
  for (let y = Math.ceil(r.y); y < Math.floor(r.y + r.height) && y < image.height; ++y)
    for (let x = Math.ceil(r.x); x < Math.floor(r.x + r.width) && x < image.width; ++x)
      f((y * image.width + x) * image.channels, x - Math.ceil(r.x), y - Math.ceil(r.y));
}

// Pixels off the background in each view's canvas, from a screenshot of the whole page.
async function drawnPixels({ evaluate, send }) {
  const canvases = await evaluate('window.pinnbake.canvases()');
  const image = await screenshot(send);
  const out = {};
  for (const name of ['original', 'baked']) {
    const r = canvases[name];
    assert.ok(r && r.width > 0 && r.height > 0, `${name} canvas`);
    let drawn = 0, total = 0;
    eachPixel(image, r, (at) => { drawn += offBackground(image, at) > 12; ++total; });
    console.log(`${name} view: ${drawn} of ${total} pixels drawn`);
    assert.ok(total > 0 && drawn > total / 200, `${name} view looks empty: ${drawn} of ${total} pixels drawn`);
    out[name] = drawn;
  }
  return out;
}

// The rows of a canvas where a pixel is drawn: a mask per view, same size.
async function masks({ evaluate, send }, names = ['original', 'baked']) {
  const canvases = await evaluate('window.pinnbake.canvases()');
  const image = await screenshot(send);
  const out = {};
  for (const name of names) {
    const r = canvases[name];
    const mask = new Uint8Array(Math.floor(r.width) * Math.floor(r.height));
    eachPixel(image, r, (at, x, y) => { mask[y * Math.floor(r.width) + x] = offBackground(image, at) > 60; });
    out[name] = mask;
  }
  return { out, image, canvases };
}

// Counts of pixels near a colour (sum of channel differences under 36: the keys' red is 85 from the orange).
function colourPixels(image, r, rgb) {
  let n = 0;
  eachPixel(image, r, (at) => {
    n += Math.abs(image.pixels[at] - rgb[0]) + Math.abs(image.pixels[at + 1] - rgb[1]) + Math.abs(image.pixels[at + 2] - rgb[2]) < 36;
  });
  return n;
}
const kOriginalPath = [0xe8, 0x59, 0x0c], kBakedPath = [0x1c, 0x7e, 0xd6];  // diag/html.cpp kColour

test('the demo page in headless chromium', { timeout: 300000 }, async () => {
  const dir = mkdtempSync(path.join(tmpdir(), 'pinnbake-page-'));
  try {
    const page = path.join(dir, 'demo.html');
    const input = path.join(testdata, 'demo.gltf');
    execFileSync(exe, ['bake', input, '-o', path.join(dir, 'demo.glb'), '--html', page, '-q']);
    const bytes = statSync(page).size;
    console.log(`page: ${bytes} bytes`);
    assert.ok(bytes < kMaxPageBytes, `${bytes} bytes: the demo's page must stay under 2 MB`);
    const report = JSON.parse(readFileSync(path.join(dir, 'demo.report.json'), 'utf8'));
    await withPage(page, async ({ evaluate, send }) => {
      // Keys: each node at each of its key times, in both views.
      const keys = translationKeys(input);
      assert.ok(keys.length > 0);
      let checked = 0;
      for (const k of keys)
        for (let i = 0; i < k.times.length; ++i) {
          await evaluate(`window.pinnbake.seek(${k.times[i]})`);
          for (const view of ['baked', 'original']) {
            const p = await evaluate(`window.pinnbake.nodePosition('${view}', ${JSON.stringify(k.name)})`);
            assert.ok(p, `node ${k.name} not in the ${view} view`);
            for (let c = 0; c < 3; ++c)
              assert.ok(Math.abs(p[c] - k.values[3 * i + c]) <= kKeyTolerance,
                        `${view} ${k.name} at t=${k.times[i]}: ${p} vs key ${k.values.slice(3 * i, 3 * i + 3)}`);
          }
          ++checked;
        }
      assert.ok(checked >= 3);

      // The table: one row per baked node, in the report's order, with its solver.
      const rows = await evaluate('window.pinnbake.rows()');
      const nodes = report.files[0].nodes;
      assert.equal(rows.length, nodes.length);
      assert.deepEqual(rows.map((r) => r.node), nodes.map((n) => n.name));
      assert.deepEqual(rows.map((r) => r.status), nodes.map((n) => n.status));
      assert.deepEqual(rows.map((r) => r.solver), nodes.map((n) => n.solver ?? '-'));
      assert.deepEqual(rows.map((r) => r.stop), nodes.map((n) => n.stop ?? '-'));
      assert.ok(rows.every((r) => r.deviation !== undefined && r.parameters !== undefined));

      // Both views render, mid-animation.
      await evaluate(`window.pinnbake.seek(${keys[0].times[1] ?? 0})`);
      await new Promise((r) => setTimeout(r, 300));
      await drawnPixels({ evaluate, send });

      // The original view draws the original curves, the baked view the baked ones: with the meshes and
      // the skeleton hidden only curves and keys remain, and where the demo's springs stray from its linear
      // original between keys (report: max_deviation) the two views' drawn pixels differ. Both views drew
      // the baked curve before, and then they differed nowhere.
      const deviation = Math.max(...nodes.map((n) => n.max_deviation?.fraction ?? 0));
      console.log(`largest deviation from the original: ${(100 * deviation).toFixed(2)} % of the extent`);
      assert.ok(deviation > 0.01, 'the demo bake should stray visibly from its linear original');
      await evaluate('window.pinnbake.show({ meshes: false, skeleton: false })');
      const { out: m, image, canvases } = await masks({ evaluate, send });
      let differ = 0, drawn = 0;
      for (let i = 0; i < m.original.length; ++i) { differ += m.original[i] !== m.baked[i]; drawn += m.original[i] | m.baked[i]; }
      console.log(`curves only: ${differ} of ${drawn} drawn pixels differ between the views`);
      assert.ok(drawn > 200, `${drawn} pixels of curves drawn`);
      assert.ok(differ > drawn / 10, `the original and baked curves look the same: ${differ} of ${drawn} drawn pixels differ`);
      assert.ok(colourPixels(image, canvases.original, kOriginalPath) > 50, 'no original (orange) curve in the original view');
      assert.equal(colourPixels(image, canvases.original, kBakedPath), 0, 'a baked (blue) curve in the original view');
      assert.ok(colourPixels(image, canvases.baked, kBakedPath) > 50, 'no baked (blue) curve in the baked view');
      assert.equal(colourPixels(image, canvases.baked, kOriginalPath), 0, 'an original (orange) curve in the baked view');

      // Overlay: one view, both curves.
      assert.equal(await evaluate('window.pinnbake.overlay(true)'), true);
      await new Promise((r) => setTimeout(r, 200));
      const over = await evaluate('window.pinnbake.canvases()');
      const overlayShot = await screenshot(send);
      const orange = colourPixels(overlayShot, over.baked, kOriginalPath), blue = colourPixels(overlayShot, over.baked, kBakedPath);
      console.log(`overlay: ${orange} original-curve and ${blue} baked-curve pixels`);
      assert.ok(orange > 50 && blue > 50, `overlay draws both curves: ${orange} orange, ${blue} blue pixels`);
      await evaluate('window.pinnbake.show({})');

      // A hover over a node shows its name.
      const target = nodes[0];
      const at = await evaluate(`window.pinnbake.nodeScreen('baked', ${target.node})`);
      assert.ok(at, 'the node projects into the view');
      await send('Input.dispatchMouseEvent', { type: 'mouseMoved', x: at.x - (await evaluate('scrollX')), y: at.y - (await evaluate('scrollY')) });
      const label = await evaluate(`[...document.querySelectorAll('#view-baked .label:not(.sel)')].map((e) => e.style.display === 'block' ? e.textContent : null)[0]`);
      assert.equal(label, target.name, 'hover label');
      if (process.env.PINNBAKE_SCREENSHOT) {
        await evaluate(`window.pinnbake.select(${target.node})`);
        await new Promise((r) => setTimeout(r, 200));
        const clip = await send('Page.captureScreenshot', { format: 'png', clip: { x: 0, y: 0, width: 1280, height: 760, scale: 1 } });
        writeFileSync(process.env.PINNBAKE_SCREENSHOT, Buffer.from(clip.data, 'base64'));
      }
      await evaluate('window.pinnbake.overlay(false)');

      // The keyboard steps one frame.
      const step = await evaluate('window.pinnbake.frameStep()');
      const t0 = await evaluate('window.pinnbake.seek(1)');
      await send('Input.dispatchKeyEvent', { type: 'keyDown', key: 'ArrowRight', code: 'ArrowRight', windowsVirtualKeyCode: 39 });
      await send('Input.dispatchKeyEvent', { type: 'keyUp', key: 'ArrowRight', code: 'ArrowRight', windowsVirtualKeyCode: 39 });
      const t1 = await evaluate(`Number(document.getElementById('time').value)`);
      assert.ok(Math.abs(t1 - t0 - step) < 1e-9, `one frame: ${t0} -> ${t1}, step ${step}`);

      // A click on a row selects its node and scrolls to its plot; every plot is drawn.
      const last = nodes.length - 1;
      await evaluate(`document.querySelector('#summary tbody tr[data-row="${last}"]').click()`);
      assert.equal(await evaluate('window.pinnbake.selected()'), nodes[last].node);
      const top = await evaluate(`document.getElementById('row-${last}').getBoundingClientRect().top`);
      const height = await evaluate('innerHeight');
      assert.ok(top >= -1 && top < height / 2, `the row's plot is not scrolled into view: its top at ${top} of ${height}`);
      const plotted = await evaluate('window.pinnbake.drawPlots()');
      for (let i = 0; i < nodes.length; ++i) {
        assert.ok(plotted[i], `row ${i} has no plot`);
        assert.equal(plotted[i].kind, nodes[i].path, `row ${i}'s plot`);
        assert.ok(plotted[i].keys > 0 && plotted[i].series >= 2, `row ${i}'s plot: ${JSON.stringify(plotted[i])}`);
        assert.ok(plotted[i].losses && plotted[i].losses.terms > 0, `row ${i}'s losses: ${JSON.stringify(plotted[i].losses)}`);
        // A fit solved in closed form trained nothing: its losses are the note, not panels of one row.
        assert.equal(plotted[i].losses.closedForm === true, nodes[i].solver === 'closed-form', `row ${i}'s losses: ${JSON.stringify(plotted[i].losses)}`);
      }
      assert.ok(nodes.some((n) => n.solver === 'closed-form') && nodes.some((n) => n.solver === 'trained'), 'the demo has both solvers');
    });
  } finally {
    rmSync(dir, { recursive: true, force: true });
  }
});

// The rope test chain: only its top is keyed and no link has a mesh, so the chain is seen only as the
// skeleton: every chain node must be drawn where it projects.
test('the rope chain page draws every chain node', { timeout: 300000 }, async () => {
  const dir = mkdtempSync(path.join(tmpdir(), 'pinnbake-rope-'));
  try {
    const input = path.join(testdata, 'rope_chain.gltf');
    const page = path.join(dir, 'rope.html');
    execFileSync(exe, ['bake', input, '-o', path.join(dir, 'rope.glb'), '--nodes', 'RopeTop', '--method', 'rope', '--html', page, '-q']);
    const json = JSON.parse(readFileSync(input, 'utf8'));
    const chain = [];
    for (let i = json.nodes.findIndex((n) => n.name === 'RopeTop'); i >= 0; i = json.nodes[i].children?.[0] ?? -1) chain.push(i);
    assert.ok(chain.length >= 3, 'a chain below RopeTop');
    await withPage(page, async ({ evaluate, send }) => {
      await evaluate('window.pinnbake.seek(0.5)');
      for (const view of ['original', 'baked']) {
        const drawn = await evaluate(`window.pinnbake.skeleton('${view}')`);
        for (const i of chain) assert.ok(drawn.includes(i), `${view}: chain node ${json.nodes[i].name} not in the skeleton`);
      }
      await new Promise((r) => setTimeout(r, 200));
      const image = await screenshot(send);
      for (const view of ['original', 'baked'])
        for (const i of chain) {
          const p = await evaluate(`window.pinnbake.nodeScreen('${view}', ${i})`);
          assert.ok(p, `${view}: ${json.nodes[i].name} is off screen`);
          let hit = 0;
          for (let dy = -1; dy <= 1; ++dy)
            for (let dx = -1; dx <= 1; ++dx)
              hit += offBackground(image, ((Math.round(p.y) + dy) * image.width + Math.round(p.x) + dx) * image.channels) > 60;
          assert.ok(hit >= 5, `${view}: nothing drawn at ${json.nodes[i].name} (${p.x}, ${p.y})`);
        }
      const plotted = await evaluate('window.pinnbake.drawPlots()');
      assert.equal(plotted[0].kind, 'strobe');
      assert.equal(plotted[0].chain, chain.length);
      assert.equal(plotted[0].up, 'y');
    });
  } finally {
    rmSync(dir, { recursive: true, force: true });
  }
});

// The images of a GLB: per image its bytes (bufferView into the BIN chunk) and mimeType.
function glbImages(file) {
  const b = readFileSync(file);
  assert.equal(b.toString('latin1', 0, 4), 'glTF');
  const jsonLength = b.readUInt32LE(12);
  const json = JSON.parse(b.toString('utf8', 20, 20 + jsonLength));
  const binAt = 20 + jsonLength + 8;
  return (json.images ?? []).map((im) => {
    assert.equal(im.uri, undefined, 'a GLB image referenced by URI');
    const v = json.bufferViews[im.bufferView];
    return { mimeType: im.mimeType, bytes: b.subarray(binAt + (v.byteOffset ?? 0), binAt + (v.byteOffset ?? 0) + v.byteLength) };
  });
}
function histogram(image, r) {
  const h = new Map();
  eachPixel(image, r, (at) => {
    const key = (image.pixels[at] >> 4) << 8 | (image.pixels[at + 1] >> 4) << 4 | image.pixels[at + 2] >> 4;
    h.set(key, (h.get(key) ?? 0) + 1);
  });
  return h;
}
// Half the L1 distance of two normalised histograms: 0 same, 1 disjoint.
function histogramDistance(a, b) {
  const na = [...a.values()].reduce((x, y) => x + y, 0), nb = [...b.values()].reduce((x, y) => x + y, 0);
  let d = 0;
  for (const k of new Set([...a.keys(), ...b.keys()])) d += Math.abs((a.get(k) ?? 0) / na - (b.get(k) ?? 0) / nb);
  return d / 2;
}

test('a textured asset: the GLB holds its image and the page shows it', { timeout: 300000 }, async (t) => {
  const assets = process.env.PINNBAKE_ASSETS_DIR ?? '';
  const input = path.join(assets, 'AnimatedCube', 'AnimatedCube.gltf');
  const validator = path.join(process.env.PINNBAKE_JS_DIR ?? '', 'node_modules', 'gltf-validator');
  if (!existsSync(input) || !existsSync(validator)) {
    const why = `${existsSync(input) ? validator : input} missing`;
    if (process.env.CI === 'true') assert.fail(why);
    t.skip(why);
    return;
  }
  const dir = mkdtempSync(path.join(tmpdir(), 'pinnbake-textured-'));
  try {
    const baked = path.join(dir, 'cube.glb'), page = path.join(dir, 'cube.html');
    execFileSync(exe, ['bake', input, '-o', baked, '--html', page, '-q']);
    // The validator: clean, and every resource inside the GLB.
    const report = JSON.parse(execFileSync(process.execPath, [path.join(import.meta.dirname, 'validate.mjs'), baked], { env: process.env }));
    assert.equal(report.issues.numErrors, 0, JSON.stringify(report.issues.messages));
    const resources = report.info.resources ?? [];
    assert.ok(resources.some((r) => r.pointer.startsWith('/images/')), 'the validator sees the images');
    assert.deepEqual(resources.filter((r) => r.storage === 'external'), [], 'external resources');
    // The image decodes to the original's pixels.
    const json = JSON.parse(readFileSync(input, 'utf8'));
    const images = glbImages(baked);
    assert.equal(images.length, json.images.length);
    const originals = json.images.map((im) => readFileSync(path.join(path.dirname(input), decodeURIComponent(im.uri))));
    images.forEach((im, i) => assert.equal(im.mimeType, json.images[i].mimeType ?? 'image/png'));
    assert.ok(!existsSync(path.join(dir, json.images[0].uri)), 'the image was copied beside the GLB');
    // The page, from file://, shows the texture: the baked view's colours differ from the same view untextured.
    await withPage(page, async ({ evaluate, send }) => {
      // Each GLB image decodes (by the browser's own decoder) to its original file's pixels.
      for (let i = 0; i < images.length; ++i) {
        const decode = (bytes) => `(async () => {
          const a = Uint8Array.from(atob('${bytes.toString('base64')}'), (c) => c.charCodeAt(0));
          const bitmap = await createImageBitmap(new Blob([a], { type: '${images[i].mimeType}' }),
                                                 { colorSpaceConversion: 'none', premultiplyAlpha: 'none' });
          const c = new OffscreenCanvas(bitmap.width, bitmap.height).getContext('2d');
          c.drawImage(bitmap, 0, 0);
          return [bitmap.width, bitmap.height, ...c.getImageData(0, 0, bitmap.width, bitmap.height).data];
        })()`;
        const a = await evaluate(decode(images[i].bytes)), b = await evaluate(decode(originals[i]));
        assert.ok(a.length > 2 && a[0] > 0, `images[${i}] does not decode`);
        assert.ok(a.length === b.length && a.every((v, k) => v === b[k]), `images[${i}] decodes to other pixels than ${json.images[i].uri}`);
      }
      await evaluate('window.pinnbake.seek(0.5)');
      await new Promise((r) => setTimeout(r, 300));
      const canvases = await evaluate('window.pinnbake.canvases()');
      const textured = histogram(await screenshot(send), canvases.baked);
      await evaluate('window.pinnbake.show({ textures: false })');
      await new Promise((r) => setTimeout(r, 300));
      const plain = histogram(await screenshot(send), canvases.baked);
      const d = histogramDistance(textured, plain);
      console.log(`textured against untextured: histogram distance ${d.toFixed(3)}, ${textured.size} against ${plain.size} colours`);
      assert.ok(d > 0.05, `the texture does not show: histogram distance ${d}`);
    });
  } finally {
    rmSync(dir, { recursive: true, force: true });
  }
});

// A skinned asset: every joint of its skin is in the skeleton of both views and drawn where it projects,
// side by side and overlaid (the original's pose ghosted over the baked one).
test('a skinned asset draws its joints', { timeout: 300000 }, async (t) => {
  const input = path.join(process.env.PINNBAKE_ASSETS_DIR ?? '', 'RiggedSimple', 'RiggedSimple.gltf');
  if (!existsSync(input)) {
    if (process.env.CI === 'true') assert.fail(`${input} missing`);
    t.skip(`${input} missing`);
    return;
  }
  const dir = mkdtempSync(path.join(tmpdir(), 'pinnbake-skinned-'));
  try {
    const page = path.join(dir, 'rigged.html');
    execFileSync(exe, ['bake', input, '-o', path.join(dir, 'rigged.glb'), '--html', page, '-q']);
    const joints = JSON.parse(readFileSync(input, 'utf8')).skins[0].joints;
    await withPage(page, async ({ evaluate, send }) => {
      await evaluate('window.pinnbake.seek(1)');
      for (const overlay of [false, true]) {
        await evaluate(`window.pinnbake.overlay(${overlay})`);
        await new Promise((r) => setTimeout(r, 200));
        const image = await screenshot(send);
        for (const view of overlay ? ['baked'] : ['original', 'baked']) {
          const drawn = await evaluate(`window.pinnbake.skeleton('${view}')`);
          for (const j of joints) {
            assert.ok(drawn.includes(j), `${view}: joint ${j} not in the skeleton`);
            const p = await evaluate(`window.pinnbake.nodeScreen('${view}', ${j})`);
            assert.ok(p, `${view}: joint ${j} off screen`);
            const at = (Math.round(p.y) * image.width + Math.round(p.x)) * image.channels;
            assert.ok(offBackground(image, at) > 60, `${view}${overlay ? ' (overlay)' : ''}: nothing drawn at joint ${j}`);
          }
        }
      }
    });
  } finally {
    rmSync(dir, { recursive: true, force: true });
  }
});

// 100 animated nodes, each the demo's Slow, Medium or Fast keys under an anchor of its own (so every fit
// is the demo's: closed form, no training): the page stays small and quick.
function hundredNodes(dir) {
  const demo = JSON.parse(readFileSync(path.join(testdata, 'demo.gltf'), 'utf8'));
  copyFileSync(path.join(testdata, demo.buffers[0].uri), path.join(dir, demo.buffers[0].uri));
  const out = structuredClone(demo);
  const channels = demo.animations[0].channels;
  out.nodes = [];
  out.animations = [{ name: 'hundred', samplers: [], channels: [] }];
  const roots = [];
  for (let i = 0; i < 100; ++i) {
    const c = channels[i % channels.length];
    const source = demo.nodes[c.target.node];
    const anchor = out.nodes.length;
    out.nodes.push({ name: `Anchor${i}`, translation: [(i % 10) * 5, 0, Math.floor(i / 10) * 5], children: [anchor + 1] });
    out.nodes.push({ ...source, name: `Node${i}` });
    roots.push(anchor);
    out.animations[0].samplers.push({ ...demo.animations[0].samplers[c.sampler] });
    out.animations[0].channels.push({ sampler: i, target: { node: anchor + 1, path: c.target.path } });
  }
  out.scenes = [{ nodes: roots }];
  out.scene = 0;
  const file = path.join(dir, 'hundred.gltf');
  writeFileSync(file, JSON.stringify(out));
  return file;
}

test('a 100-node bake: page under 5 MB, first frame within 5 s', { timeout: 600000 }, async () => {
  const dir = mkdtempSync(path.join(tmpdir(), 'pinnbake-hundred-'));
  try {
    const input = hundredNodes(dir), page = path.join(dir, 'hundred.html');
    execFileSync(exe, ['bake', input, '-o', path.join(dir, 'hundred.glb'), '--html', page, '-q']);
    const report = JSON.parse(readFileSync(path.join(dir, 'hundred.report.json'), 'utf8'));
    assert.equal(report.files[0].nodes.length, 100);
    const bytes = statSync(page).size;
    console.log(`100-node page: ${bytes} bytes`);
    assert.ok(bytes < kMaxLargePageBytes, `${bytes} bytes: a 100-node page must stay under 5 MB`);
    await withPage(page, async ({ evaluate }) => {
      const first = await evaluate('window.pinnbake.firstFrame');
      console.log(`100-node page: first frame at ${first.toFixed(0)} ms`);
      assert.ok(first !== null && first < kMaxFirstFrameMs, `first frame at ${first} ms`);
      assert.equal((await evaluate('window.pinnbake.rows()')).length, 100);
      assert.equal((await evaluate('window.pinnbake.skeleton("baked")')).length, 100);
    });
  } finally {
    rmSync(dir, { recursive: true, force: true });
  }
});

// `pinnbake view` of an earlier bake with rotation tracks (torsion springs, a kept STEP track): the page
// finds the original through the report, loads without error, renders both views, one row per node.
test('the view page of a rotation bake', { timeout: 300000 }, async () => {
  const dir = mkdtempSync(path.join(tmpdir(), 'pinnbake-view-'));
  try {
    const baked = path.join(dir, 'torsion.glb');
    execFileSync(exe, ['bake', path.join(testdata, 'torsion.gltf'), '-o', baked, '--paths', 'all', '-q']);
    const page = path.join(dir, 'view.html');
    execFileSync(exe, ['view', baked, '-o', page]);
    const report = JSON.parse(readFileSync(path.join(dir, 'torsion.report.json'), 'utf8'));
    await withPage(page, async ({ evaluate, send }) => {
      assert.equal((await evaluate('window.pinnbake.rows()')).length, report.files[0].nodes.length);
      assert.ok((await evaluate('window.pinnbake.clips()')).length >= 1);
      await evaluate('window.pinnbake.seek(0.5)');
      assert.ok(await evaluate(`window.pinnbake.nodePosition('original', 'Single')`));
      await drawnPixels({ evaluate, send });
    });
  } finally {
    rmSync(dir, { recursive: true, force: true });
  }
});
