#include "diag/html.h"

#include <openssl/evp.h>

#include <cmath>
#include <cstdio>

#include "core/text.h"
#include "diag/svg.h"

namespace pinnbake::diag {

using nlohmann::json;

namespace {

// The views' background; the browser test counts pixels that differ from it.
constexpr const char* kBackground = "#1d2026";


// JSON inside <script>: "</" and "<!--" would end or confuse the script element; "<\/" and "<\u0021--" are
// the same strings to JSON.parse.
std::string script_json(const json& j) {
  const std::string text = j.dump(-1, ' ', false, json::error_handler_t::replace);
  std::string out;
  out.reserve(text.size());
  for (std::size_t i = 0; i < text.size(); ++i) {
    if (text[i] == '<' && i + 1 < text.size() && text[i + 1] == '/') out += "<\\";
    else if (text.compare(i, 4, "<!--") == 0) out += "<\\u0021", i += 1;
    else out += text[i];
  }
  return out;
}

json model_json(const PageModel& m) {
  if (!m.glb.empty()) return {{"label", m.label}, {"glb", base64(m.glb)}};
  if (!m.link.empty()) return {{"label", m.label}, {"link", m.link}};
  return nullptr;
}

const json* find_path(const json& j, std::initializer_list<const char*> keys) {
  const json* at = &j;
  for (const char* k : keys) {
    if (!at->is_object() || !at->contains(k)) return nullptr;
    at = &(*at)[k];
  }
  return at;
}

double number_at(const json& j, std::initializer_list<const char*> keys) {
  const json* v = find_path(j, keys);
  return v && v->is_number() ? v->get<double>() : NAN;
}

std::string text_at(const json& j, const char* key) {
  return j.contains(key) && j[key].is_string() ? j[key].get<std::string>() : std::string();
}

// One table cell: shown text, and the value the column sorts by (numbers numerically; missing ones last).
std::string cell(const std::string& text, const std::string& sort, const std::string& cls = "") {
  return "<td" + (cls.empty() ? "" : " class=\"" + cls + "\"") + " data-v=\"" + xml_escape(sort) + "\">" + xml_escape(text) +
         "</td>";
}
std::string number_cell(double v, const char* f) {
  return std::isfinite(v) ? cell(format_number(f, v), format_number("%.17g", v), "num") : cell("-", "", "num");
}

std::string node_label(const json& n) {
  const std::string name = text_at(n, "name");
  return name.empty() ? "#" + std::to_string(n.value("node", -1)) : name;
}

std::string table(const json& nodes) {
  std::string out =
      "<table id=\"summary\"><thead><tr><th data-k=\"node\">node</th><th data-k=\"path\">path</th><th data-k=\"model\">model</th>"
      "<th data-k=\"status\">status</th><th data-k=\"keys\">keys</th><th data-k=\"key_miss\">key miss</th>"
      "<th data-k=\"residual\">residual</th><th data-k=\"omega\">omega (rad/s)</th><th data-k=\"iterations\">iterations</th>"
      "<th data-k=\"ms\">time (ms)</th></tr></thead><tbody>\n";
  for (const json& n : nodes) {
    const std::string status = text_at(n, "status");
    const double iterations = number_at(n, {"iterations", "adam"}) + number_at(n, {"iterations", "lbfgs"});
    out += "<tr>" + cell(node_label(n), node_label(n)) + cell(text_at(n, "path"), text_at(n, "path")) +
           cell(text_at(n, "model"), text_at(n, "model")) + cell(status, status, "status s-" + status) +
           number_cell(number_at(n, {"keys"}), "%.0f") + number_cell(number_at(n, {"max_key_miss"}), "%.3g") +
           number_cell(number_at(n, {"rms_residual"}), "%.3g") + number_cell(number_at(n, {"parameters", "omega", "value"}), "%.5g") +
           number_cell(iterations, "%.0f") + number_cell(1e3 * number_at(n, {"seconds"}), "%.1f") + "</tr>\n";
  }
  return out + "</tbody></table>\n";
}

std::string sections(const Page& page, const json& nodes) {
  std::string out;
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    const PageNode none;
    const PageNode& p = i < page.nodes.size() ? page.nodes[i] : none;
    const json& n = nodes[i];
    out += "<article class=\"node\"><h3>" + xml_escape(node_label(n)) + " <small>" + xml_escape(text_at(n, "path")) + ", " +
           xml_escape(text_at(n, "model")) + ", " + xml_escape(text_at(n, "status")) + "</small></h3><div class=\"figs\">";
    if (!p.svg.empty()) out += "<img class=\"plot\" alt=\"plot\" src=\"data:image/svg+xml;base64," + base64(p.svg) + "\">";
    if (!p.png.empty()) out += "<img class=\"waterfall\" alt=\"loss waterfall\" src=\"data:image/png;base64," + base64(p.png) + "\">";
    if (p.svg.empty() && p.png.empty()) out += "<p class=\"none\">no plot or loss diagnostics for this node</p>";
    out += "</div></article>\n";
  }
  return out;
}

constexpr const char* kStyle = R"css(
body { font: 14px/1.4 system-ui, sans-serif; margin: 0 auto; max-width: 1200px; padding: 0 16px 32px; color: #222; }
h1 { font-size: 20px; margin: 16px 0 4px; } h2 { font-size: 16px; margin: 24px 0 8px; } h3 small { font-weight: normal; color: #666; }
.meta { color: #555; margin: 0 0 12px; }
.controls { display: flex; flex-wrap: wrap; gap: 12px; align-items: center; margin: 8px 0; }
.controls input[type=range] { flex: 1; min-width: 200px; }
#clock { font-variant-numeric: tabular-nums; min-width: 6em; }
.views { display: grid; grid-template-columns: 1fr 1fr; gap: 8px; }
.views figure { margin: 0; } .views figcaption { font-weight: 600; margin-bottom: 4px; }
.view { height: 360px; background: BACKGROUND; border-radius: 4px; overflow: hidden; color: #ccc; }
.view p { padding: 16px; margin: 0; }
#message { color: #b00; }
table { border-collapse: collapse; width: 100%; } th, td { padding: 3px 8px; border-bottom: 1px solid #ddd; text-align: left; }
th { cursor: pointer; user-select: none; background: #f4f4f4; } th.up::after { content: " \25B2"; } th.down::after { content: " \25BC"; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.s-ok { background: #d8f3dc; } .s-capped { background: #fff3bf; } .s-kept { background: #e9ecef; }
.s-missed-keys, .s-fell-back { background: #ffc9c9; } .s-tolerance-not-met { background: #ffd8a8; }
.figs { display: flex; flex-wrap: wrap; gap: 12px; align-items: flex-start; } .figs img { max-width: 100%; border: 1px solid #eee; }
.legend { color: #666; font-size: 12px; }
)css";

// The page's program: loads three.js from the embedded modules, both glTFs, builds the views and the
// window.pinnbake API (diag/html.h).
constexpr const char* kScript = R"js(
const data = JSON.parse(document.getElementById('pinnbake-data').textContent);
const api = { error: null };
window.pinnbake = api;
const $ = (id) => document.getElementById(id);

function bytes(b64) {
  const s = atob(b64);
  const a = new Uint8Array(s.length);
  for (let i = 0; i < s.length; ++i) a[i] = s.charCodeAt(i);
  return a;
}
function inflate(b64) {
  const stream = new Blob([bytes(b64)]).stream().pipeThrough(new DecompressionStream('gzip'));
  return new Response(stream).text();
}

// Each module imports the others by specifier ('three', './three.core.js', '../utils/X.js'): rewritten
// to the blob: URL of the embedded module of that file name, in dependency order.
async function loadThree() {
  const order = ['three.core.js', 'three.module.js', 'BufferGeometryUtils.js', 'SkeletonUtils.js', 'GLTFLoader.js', 'OrbitControls.js'];
  const urls = {};
  for (const name of order) {
    const source = (await inflate(data.modules[name])).replace(/(\bfrom\s*)(['"])([^'"]+)\2/g, (match, from, q, spec) => {
      const file = spec === 'three' ? 'three.module.js' : spec.startsWith('.') ? spec.split('/').pop() : null;
      return file && urls[file] ? from + q + urls[file] + q : match;
    });
    urls[name] = URL.createObjectURL(new Blob([source], { type: 'text/javascript' }));
  }
  return {
    THREE: await import(urls['three.module.js']),
    GLTFLoader: (await import(urls['GLTFLoader.js'])).GLTFLoader,
    OrbitControls: (await import(urls['OrbitControls.js'])).OrbitControls,
  };
}

async function loadModel(lib, model) {
  if (!model) return null;
  const loader = new lib.GLTFLoader();
  return model.glb ? loader.parseAsync(bytes(model.glb).buffer, '') : loader.loadAsync(model.link);
}

// glTF node index -> Object3D of that view.
function nodeObjects(gltf) {
  const out = new Map();
  gltf.scene.traverse((o) => {
    const a = gltf.parser.associations.get(o);
    if (a && a.nodes !== undefined) out.set(a.nodes, o);
  });
  return out;
}
// The translation tracks of a clip as {node index, times, values (one vec3 per time)}.
function positionTracks(lib, gltf, clip) {
  if (!gltf || !clip) return [];
  const objects = nodeObjects(gltf);
  const index = new Map([...objects].map(([i, o]) => [o, i]));
  const out = [];
  for (const track of clip.tracks) {
    const parsed = lib.THREE.PropertyBinding.parseTrackName(track.name);
    if (parsed.propertyName !== 'position') continue;
    const object = lib.THREE.PropertyBinding.findNode(gltf.scene, parsed.nodeName);
    if (!object || !index.has(object)) continue;
    let values = Array.from(track.values);
    // CUBICSPLINE: in-tangent, value, out-tangent per key; the markers are the values.
    if (values.length === 9 * track.times.length) values = values.filter((_, i) => Math.floor(i / 3) % 3 === 1);
    out.push({ node: index.get(object), times: Array.from(track.times), values });
  }
  return out;
}

function makeView(lib, element, gltf, camera, background) {
  const { THREE } = lib;
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(1);
  renderer.setSize(element.clientWidth, element.clientHeight);
  element.appendChild(renderer.domElement);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(background);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x404040, 2.5));
  const sun = new THREE.DirectionalLight(0xffffff, 2);
  sun.position.set(3, 5, 4);
  scene.add(sun);
  scene.add(gltf.scene);
  const controls = new lib.OrbitControls(camera, renderer.domElement);
  return { gltf, renderer, scene, controls, mixer: new THREE.AnimationMixer(gltf.scene), objects: nodeObjects(gltf),
           actions: [], overlays: [] };
}

// Markers for the original's keys and lines for the baked paths, each in its node's parent space.
function addOverlays(lib, view, keys, paths, size) {
  const { THREE } = lib;
  for (const o of view.overlays) o.removeFromParent();
  view.overlays = [];
  const marker = new THREE.SphereGeometry(size, 12, 8);
  const red = new THREE.MeshBasicMaterial({ color: 0xff3b30 });
  for (const k of keys) {
    const parent = view.objects.get(k.node)?.parent;
    if (!parent) continue;
    for (let i = 0; i < k.times.length; ++i) {
      const m = new THREE.Mesh(marker, red);
      m.position.fromArray(k.values, 3 * i);
      m.name = 'pinnbake-key';
      parent.add(m);
      view.overlays.push(m);
    }
  }
  for (const p of paths) {
    const parent = view.objects.get(p.node)?.parent;
    if (!parent) continue;
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.Float32BufferAttribute(p.values, 3));
    const line = new THREE.Line(g, new THREE.LineBasicMaterial({ color: 0x4dabf7 }));
    line.name = 'pinnbake-path';
    parent.add(line);
    view.overlays.push(line);
  }
}

async function main() {
  const lib = await loadThree();
  const { THREE } = lib;
  const [original, baked] = await Promise.all([loadModel(lib, data.original), loadModel(lib, data.baked)]);
  const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 1000);
  const views = {};
  for (const [name, gltf] of [['original', original], ['baked', baked]]) {
    const element = $('view-' + name);
    if (gltf) views[name] = makeView(lib, element, gltf, camera, data.background);
    else element.innerHTML = '<p>no ' + name + ' glTF' + (name === 'original' ? ': pass --original IN to pinnbake view' : '') + '</p>';
  }
  const clips = (baked ?? original).animations;
  const clipSelect = $('clip');
  clips.forEach((c, i) => clipSelect.add(new Option(c.name || 'animation ' + i, String(i))));

  let clip = 0, time = 0, duration = 0, playing = true, last = performance.now();
  const partner = (i) => {
    const c = clips[i];
    if (!original || !baked) return c;
    return original.animations.find((o) => o.name === c.name || o.name + ' (pinnbake)' === c.name) ?? original.animations[i];
  };
  function apply(t) {
    time = Math.min(Math.max(t, 0), duration);
    for (const v of Object.values(views)) {
      for (const a of v.actions) a.time = time;
      v.mixer.update(0);  // a zero step evaluates every action exactly at its time
    }
    $('time').value = String(time);
    $('clock').textContent = time.toFixed(3) + ' s';
  }
  function render() {
    for (const v of Object.values(views)) v.renderer.render(v.scene, camera);
  }
  function frame(bounds) {
    const sphere = bounds.getBoundingSphere(new THREE.Sphere());
    const r = Math.max(sphere.radius, 1e-3);
    const distance = r / Math.sin(THREE.MathUtils.degToRad(camera.fov / 2)) * 1.15;
    camera.position.copy(sphere.center).add(new THREE.Vector3(0.35, 0.45, 1).normalize().multiplyScalar(distance));
    camera.near = distance / 100;
    camera.far = distance * 100;
    camera.lookAt(sphere.center);
    camera.updateProjectionMatrix();
    for (const v of Object.values(views)) {
      v.controls.target.copy(sphere.center);
      v.controls.update();
    }
  }
  function selectClip(i) {
    clip = i;
    const clipOf = { original: partner(i), baked: clips[i] };
    if (!baked) clipOf.original = clips[i];
    duration = 0;
    for (const [name, v] of Object.entries(views)) {
      v.mixer.stopAllAction();
      v.actions = clipOf[name] ? [v.mixer.clipAction(clipOf[name])] : [];
      for (const a of v.actions) {
        a.setLoop(THREE.LoopOnce, 1);
        a.clampWhenFinished = true;
        a.play();
        duration = Math.max(duration, a.getClip().duration);
      }
    }
    $('time').max = String(duration);
    const keys = positionTracks(lib, original, clipOf.original);
    const paths = positionTracks(lib, baked, clipOf.baked);
    apply(0);
    const bounds = new THREE.Box3();
    for (const v of Object.values(views)) bounds.expandByObject(v.gltf.scene);
    for (const v of Object.values(views)) addOverlays(lib, v, keys, paths, bounds.getSize(new THREE.Vector3()).length() * 0.012);
    for (const v of Object.values(views)) bounds.expandByObject(v.gltf.scene);
    frame(bounds);
    apply(time);
    render();
  }
  function resize() {
    for (const v of Object.values(views)) {
      const el = v.renderer.domElement.parentElement;
      v.renderer.setSize(el.clientWidth, el.clientHeight);
      camera.aspect = el.clientWidth / el.clientHeight;
    }
    camera.updateProjectionMatrix();
    render();
  }
  function setPlaying(p) {
    playing = p;
    $('play').textContent = p ? 'Pause' : 'Play';
    last = performance.now();
  }
  $('play').onclick = () => {
    if (!playing && time >= duration) apply(0);
    setPlaying(!playing);
  };
  $('time').oninput = () => { setPlaying(false); apply(Number($('time').value)); render(); };
  clipSelect.onchange = () => selectClip(Number(clipSelect.value));
  window.addEventListener('resize', resize);
  for (const v of Object.values(views)) v.controls.addEventListener('change', render);

  function tick(now) {
    if (playing && duration > 0) {
      let t = time + (now - last) / 1000 * Number($('speed').value);
      if (t > duration) {
        if ($('loop').checked) t %= duration;
        else { t = duration; setPlaying(false); }
      }
      apply(t);
    }
    last = now;
    render();
    requestAnimationFrame(tick);
  }
  if (clips.length) selectClip(0);
  resize();
  requestAnimationFrame(tick);

  api.clips = () => clips.map((c) => c.name);
  api.selectClip = (i) => { clipSelect.value = String(i); selectClip(i); };
  api.seek = (t) => { setPlaying(false); apply(t); render(); return time; };
  api.nodePosition = (view, name) => {
    const o = views[view] && THREE.PropertyBinding.findNode(views[view].gltf.scene, THREE.PropertyBinding.sanitizeNodeName(name));
    return o ? o.position.toArray() : null;
  };
  api.canvases = () => Object.fromEntries(Object.entries(views).map(([name, v]) => {
    const r = v.renderer.domElement.getBoundingClientRect();
    return [name, { x: r.x + window.scrollX, y: r.y + window.scrollY, width: r.width, height: r.height }];
  }));
}

// The summary table: sortable by any column (numbers numerically, missing values last).
function rows() {
  const keys = [...document.querySelectorAll('#summary th')].map((th) => th.dataset.k);
  return [...document.querySelectorAll('#summary tbody tr')].map((tr) =>
    Object.fromEntries([...tr.children].map((td, i) => [keys[i], td.textContent])));
}
api.rows = rows;
document.querySelectorAll('#summary th').forEach((th, column) => th.addEventListener('click', () => {
  const down = th.classList.contains('up');
  document.querySelectorAll('#summary th').forEach((h) => h.classList.remove('up', 'down'));
  th.classList.add(down ? 'down' : 'up');
  const body = document.querySelector('#summary tbody');
  const value = (tr) => tr.children[column].dataset.v;
  const sorted = [...body.children].sort((a, b) => {
    const x = value(a), y = value(b);
    if (x === '' || y === '') return (x === '') - (y === '');
    const nx = Number(x), ny = Number(y);
    const c = Number.isNaN(nx) || Number.isNaN(ny) ? x.localeCompare(y) : nx - ny;
    return down ? -c : c;
  });
  body.append(...sorted);
}));

api.ready = main().catch((e) => {
  api.error = String(e && e.stack || e);
  $('message').textContent = 'The 3D views failed: ' + e;
  console.error(e);
});
)js";

std::string replace_all(std::string text, const std::string& from, const std::string& to) {
  for (std::size_t at = text.find(from); at != std::string::npos; at = text.find(from, at + to.size())) text.replace(at, from.size(), to);
  return text;
}

}  // namespace

// OpenSSL's encoder (libcrypto is linked for the report's SHA-256 already).
std::string base64(std::string_view bytes) {
  std::string out(4 * ((bytes.size() + 2) / 3) + 1, '\0');  // + the terminating NUL EVP_EncodeBlock writes
  const int n = EVP_EncodeBlock(reinterpret_cast<unsigned char*>(out.data()), reinterpret_cast<const unsigned char*>(bytes.data()),
                                static_cast<int>(bytes.size()));
  out.resize(static_cast<std::size_t>(n));
  return out;
}

std::string html_page(const Page& page) {
  json modules = json::object();
  for (const EmbeddedModule& m : three_modules())
    modules[m.name] = base64(std::string_view(reinterpret_cast<const char*>(m.gz), m.size));
  const json data = {{"modules", modules},
                     {"original", model_json(page.original)},
                     {"baked", model_json(page.baked)},
                     {"background", kBackground}};
  const json empty = json::array();
  const json& nodes = page.file.contains("nodes") && page.file["nodes"].is_array() ? page.file["nodes"] : empty;
  // The input's file name: the bake's working folder (a CI runner's, say) means nothing to the reader.
  const std::string input_path = page.file.contains("input") ? text_at(page.file["input"], "path") : "";
  const std::string input = input_path.substr(input_path.find_last_of('/') + 1);
  std::string out = "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>" + xml_escape(page.title) +
                    "</title>\n<style>" + replace_all(kStyle, "BACKGROUND", kBackground) + "</style>\n</head>\n<body>\n";
  out += "<h1>pinnbake: " + xml_escape(page.title) + "</h1>\n<p class=\"meta\">input " + xml_escape(input.empty() ? "-" : input) +
         ", " + std::to_string(nodes.size()) + " baked track" + (nodes.size() == 1 ? "" : "s") + ", three.js " +
         xml_escape(kThreeVersion) + "</p>\n";
  out += "<div class=\"controls\"><button id=\"play\">Pause</button><input id=\"time\" type=\"range\" min=\"0\" max=\"1\" step=\"any\" "
         "value=\"0\" aria-label=\"time\"><span id=\"clock\">0.000 s</span><label>speed <select id=\"speed\">";
  for (const char* s : {"0.1", "0.25", "0.5", "1", "2", "4"})
    out += std::string("<option") + (std::string(s) == "1" ? " selected" : "") + ">" + s + "</option>";
  out += "</select></label><label><input id=\"loop\" type=\"checkbox\" checked> loop</label><label>clip <select id=\"clip\"></select>"
         "</label></div>\n<div class=\"views\">";
  for (const auto& [id, model] : {std::pair<const char*, const PageModel*>{"original", &page.original}, {"baked", &page.baked}}) {
    out += std::string("<figure><figcaption>") + id + (model->label.empty() ? "" : ": " + xml_escape(model->label)) +
           (model->link.empty() ? "" : " (<a href=\"" + xml_escape(model->link) + "\">linked</a>)") +
           "</figcaption><div class=\"view\" id=\"view-" + id + "\"></div></figure>";
  }
  out += "</div>\n<p class=\"legend\">red dots: the original's translation keys; blue lines: the baked translation paths. "
         "Drag to orbit (both views share the camera).</p><p id=\"message\"></p>\n";
  out += "<h2>Summary</h2>\n" + table(nodes) + "<h2>Nodes</h2>\n" + sections(page, nodes);
  out += "<script type=\"application/json\" id=\"pinnbake-data\">" + script_json(data) + "</script>\n";
  out += std::string("<script type=\"module\">") + kScript + "</script>\n</body>\n</html>\n";
  return out;
}

}  // namespace pinnbake::diag
