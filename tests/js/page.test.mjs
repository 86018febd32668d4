// The HTML page of a bake (src/diag/html.h) in a real browser: Debian's chromium, headless, driven over
// the DevTools protocol on a pipe (--remote-debugging-pipe: no npm driver, nothing downloaded). Bakes
// testdata/demo.gltf with --html, opens the page from file:// and checks that
//   it loads with no console error or exception, and stays under 2 MB;
//   both 3D views render (pixels in each canvas that are not the background colour);
//   at each key time of the original the baked node stands at the key's position (the key values read
//   from the glTF's own accessors here, not from the page or the baked sampler), within 1e-5;
//   the summary table has one row per node of the report.
// And `pinnbake view` of a rotation bake: the page finds the original through the report and loads clean.
// Run by ctest: node page.test.mjs, with PINNBAKE_EXE and PINNBAKE_TESTDATA; CHROMIUM overrides the
// browser; PINNBAKE_SCREENSHOT=FILE.png also saves the page's screenshot (the README's figure). Exit 77
// (skip) without chromium, unless CI=true.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { spawn, execFileSync } from 'node:child_process';
import { existsSync, mkdtempSync, readFileSync, rmSync, statSync, writeFileSync } from 'node:fs';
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

// Pixels off the background in each view's canvas, from a screenshot of the whole page.
async function drawnPixels({ evaluate, send }) {
  const canvases = await evaluate('window.pinnbake.canvases()');
  const shot = await send('Page.captureScreenshot', { format: 'png', captureBeyondViewport: true });
  const image = await decodePng(Buffer.from(shot.data, 'base64'));
  const out = {};
  for (const name of ['original', 'baked']) {
    const r = canvases[name];
    assert.ok(r && r.width > 0 && r.height > 0, `${name} canvas`);
    let drawn = 0, total = 0;
    for (let y = Math.ceil(r.y); y < Math.floor(r.y + r.height) && y < image.height; ++y)
      for (let x = Math.ceil(r.x); x < Math.floor(r.x + r.width) && x < image.width; ++x) {
        const at = (y * image.width + x) * image.channels;
        const d = Math.abs(image.pixels[at] - kBackground[0]) + Math.abs(image.pixels[at + 1] - kBackground[1]) +
                  Math.abs(image.pixels[at + 2] - kBackground[2]);
        drawn += d > 12;
        ++total;
      }
    console.log(`${name} view: ${drawn} of ${total} pixels drawn`);
    assert.ok(total > 0 && drawn > total / 200, `${name} view looks empty: ${drawn} of ${total} pixels drawn`);
    out[name] = drawn;
  }
  return out;
}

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

      // The table: one row per baked node, in the report's order.
      const rows = await evaluate('window.pinnbake.rows()');
      const nodes = report.files[0].nodes;
      assert.equal(rows.length, nodes.length);
      assert.deepEqual(rows.map((r) => r.node), nodes.map((n) => n.name));
      assert.deepEqual(rows.map((r) => r.status), nodes.map((n) => n.status));

      // Both views render, mid-animation.
      await evaluate(`window.pinnbake.seek(${keys[0].times[1] ?? 0})`);
      await new Promise((r) => setTimeout(r, 300));
      await drawnPixels({ evaluate, send });
      if (process.env.PINNBAKE_SCREENSHOT) {
        const clip = await send('Page.captureScreenshot', { format: 'png', clip: { x: 0, y: 0, width: 1280, height: 900, scale: 1 } });
        writeFileSync(process.env.PINNBAKE_SCREENSHOT, Buffer.from(clip.data, 'base64'));
      }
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
