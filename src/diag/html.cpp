#include "diag/html.h"

#include <openssl/evp.h>

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "core/error.h"
#include "core/text.h"
#include "diag/report_fields.h"
#include "diag/svg.h"

// libstb's deflate (stb_image_write.h defines it with its implementation only; libstb exports it).
extern "C" unsigned char* stbi_zlib_compress(unsigned char* data, int data_len, int* out_len, int quality);

namespace pinnbake::diag {

using nlohmann::json;

namespace {

// The views' background; the browser test counts pixels that differ from it.
constexpr const char* kBackground = "#1d2026";
// Height in pixels of one panel of a track's loss canvas (a waterfall, the history); the script's too.
constexpr int kLossPanel = 190;
// A closed-form fit's loss canvas: one line of note instead of panels (closed_form_note).
constexpr int kClosedFormNote = 40;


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
  const std::string name = text_at(n, field::kName);
  return name.empty() ? "#" + std::to_string(n.value(field::kNode, -1)) : name;
}

// The written curve's distance from the original: "0.116 deg (0.064 %)", "-" where not measured.
std::string deviation_text(const json& n) {
  const double v = number_at(n, {field::kMaxDeviation, field::kValue}), f = number_at(n, {field::kMaxDeviation, field::kFraction});
  if (!std::isfinite(v)) return "-";
  const json* unit = find_path(n, {field::kMaxDeviation, field::kUnit});
  const std::string u = unit && unit->is_string() ? unit->get<std::string>() : "";
  return format_number("%.3g", v) + (u == "deg" ? " deg" : "") + (std::isfinite(f) ? " (" + format_number("%.3g", 100 * f) + " %)" : "");
}

// The physics that is not simply given: learned, estimated from the keys or held for want of keys, each
// "name=value unit (source)"; the report's reason in the cell's title.
std::pair<std::string, std::string> parameters_text(const json& n) {
  const json* params = find_path(n, {field::kParameters});
  std::string text, why;
  if (!params || !params->is_object()) return {"-", ""};
  for (const auto& [name, p] : params->items()) {
    const std::string source = text_at(p, field::kSource);
    if (source.empty() || source == "given" || source == "measured" || !p.contains(field::kValue) || !p[field::kValue].is_number()) continue;
    text += (text.empty() ? "" : ", ") + name + "=" + format_number("%.4g", p[field::kValue].get<double>()) +
            (text_at(p, field::kUnit).empty() ? "" : " " + text_at(p, field::kUnit)) + " (" + source + ")";
    if (!text_at(p, field::kWhy).empty()) why += (why.empty() ? "" : "; ") + name + ": " + text_at(p, field::kWhy);
  }
  return {text.empty() ? "-" : text, why};
}

constexpr const char* kColumns[][2] = {
    {"node", "node"},     {"path", "path"},         {"model", "model"},         {"solver", "solver"},
    {"status", "status"}, {"keys", "keys"},         {"key_miss", "key miss"},   {"deviation", "deviation from original"},
    {"parameters", "parameters"}, {"iterations", "iterations"}, {"stop", "stop"}, {"ms", "time (ms)"}};

std::string table(const json& nodes) {
  std::string out = "<table id=\"summary\"><thead><tr>";
  for (const auto& c : kColumns) out += std::string("<th data-k=\"") + c[0] + "\">" + c[1] + "</th>";
  out += "</tr></thead><tbody>\n";
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    const json& n = nodes[i];
    const std::string status = text_at(n, field::kStatus);
    const std::string solver = text_at(n, field::kSolver).empty() ? "-" : text_at(n, field::kSolver);
    // Every optimiser's (a missing one is 0).
    double iterations = 0;
    for (const char* k : {field::kAdam, field::kLbfgs, field::kLm, field::kVarpro}) {
      const double v = number_at(n, {field::kIterations, k});
      if (std::isfinite(v)) iterations += v;
    }
    const std::string stop = text_at(n, field::kStop).empty() ? "-" : text_at(n, field::kStop);
    const auto [params, why] = parameters_text(n);
    const double deviation = number_at(n, {field::kMaxDeviation, field::kFraction});
    out += "<tr data-row=\"" + std::to_string(i) + "\" data-node=\"" + std::to_string(n.value(field::kNode, -1)) + "\">" +
           cell(node_label(n), node_label(n)) + cell(text_at(n, field::kPath), text_at(n, field::kPath)) +
           cell(text_at(n, field::kModel), text_at(n, field::kModel)) + cell(solver, solver) + cell(status, status, "status s-" + status) +
           number_cell(number_at(n, {field::kKeys}), "%.0f") + number_cell(number_at(n, {field::kMaxKeyMiss}), "%.3g") +
           cell(deviation_text(n), std::isfinite(deviation) ? format_number("%.17g", deviation) : "", "num") +
           "<td data-v=\"" + xml_escape(params) + "\"" + (why.empty() ? "" : " title=\"" + xml_escape(why) + "\"") + ">" +
           xml_escape(params) + "</td>" + number_cell(iterations, "%.0f") + cell(stop, stop) +
           number_cell(1e3 * number_at(n, {field::kSeconds}), "%.1f") +
           "</tr>\n";
  }
  return out + "</tbody></table>\n";
}

// A closed-form fit's losses: "closed form: no training; final loss momentum 1.2e-13, keys 0".
std::string closed_form_note(const json& n) {
  std::string loss;
  if (const json* l = find_path(n, {field::kFinalLoss}); l && l->is_object())
    for (const auto& [term, v] : l->items())
      loss += (loss.empty() ? "" : ", ") + term + " " + (v.is_number() ? format_number("%.3g", v.get<double>()) : std::string("-"));
  return std::string(kClosedFormText) + (loss.empty() ? "" : "; final loss " + loss);
}

std::string sections(const Page& page, const json& nodes) {
  std::string out;
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    const json& n = nodes[i];
    const json losses = i < page.nodes.size() ? page.nodes[i].losses : json();
    const std::string solver = text_at(n, field::kSolver);
    out += "<article class=\"node\" id=\"row-" + std::to_string(i) + "\"><h3>" + xml_escape(node_label(n)) + " <small>" +
           xml_escape(text_at(n, field::kPath)) + ", " + xml_escape(text_at(n, field::kModel)) + (solver.empty() ? "" : ", " + xml_escape(solver)) +
           ", " + xml_escape(text_at(n, field::kStatus)) + "</small></h3><div class=\"figs\"><canvas class=\"plot\" data-row=\"" +
           std::to_string(i) + "\" width=\"600\" height=\"260\"></canvas>";
    if (losses.is_object() && text_at(n, field::kSolver) == "closed-form") {
      // Nothing was trained: a waterfall would be one row repeated. The note says so, with the loss.
      const std::string note = closed_form_note(n);
      out += "<canvas class=\"losses closed-form\" data-row=\"" + std::to_string(i) + "\" width=\"600\" height=\"" +
             std::to_string(kClosedFormNote) + "\" data-note=\"" + xml_escape(note) + "\" aria-label=\"" + xml_escape(note) +
             "\"></canvas>";
    } else if (losses.is_object()) {
      const std::size_t panels = losses["terms"].size() + 1 + losses["chain"].size();
      out += "<canvas class=\"losses\" data-row=\"" + std::to_string(i) + "\" width=\"600\" height=\"" +
             std::to_string(kLossPanel * panels + 24) + "\"></canvas>";
    }
    out += "</div></article>\n";
  }
  return out;
}

// What the page's script needs per row, the rest of the report staying in the table: the report's own
// fields (field::kPageFields, under their report names; data.fields tells the script those names), the
// row's label and its losses.
json tracks_json(const Page& page, const json& nodes) {
  json out = json::array();
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    const json& n = nodes[i];
    json t = {{"label", node_label(n)}, {"losses", i < page.nodes.size() ? page.nodes[i].losses : json()}};
    for (const char* f : field::kPageFields) t[f] = n.is_object() && n.contains(f) ? n[f] : json();
    out.push_back(std::move(t));
  }
  return out;
}

// data.fields: the script's name for each report field it reads -> the report's name (report_fields.h).
json page_fields() {
  json out = json::object();
  for (const char* f : field::kPageFields) out[f] = f;
  return out;
}

json rounded(double v) {
  return std::isfinite(v) ? json(std::strtod(format_number("%.4g", v).c_str(), nullptr)) : json(nullptr);
}

// The log10 scale of a layer's planes (html.h): whole decades over every positive value of all of them.
std::pair<int, int> decades(const std::vector<LayerLosses::Term>& terms) {
  constexpr int kMinDecades = 6, kMaxDecades = 16;
  constexpr double kSlack = 1e-6;  // a decade stored as float lies a hair off it
  int lo = 0, hi = 0;
  bool any = false;
  for (const LayerLosses::Term& t : terms)
    for (float v : t.waterfall) {
      if (!(v > 0) || v >= FLT_MAX) continue;
      const double l = std::log10(static_cast<double>(v));
      const int a = static_cast<int>(std::floor(l + kSlack)), b = static_cast<int>(std::ceil(l - kSlack));
      lo = any ? std::min(lo, a) : a;
      hi = any ? std::max(hi, b) : b;
      any = true;
    }
  return {std::max(std::min(lo, hi - kMinDecades), hi - kMaxDecades), hi};
}

// One plane as bytes on the scale [lo, hi] (html.h), appended to `q`.
json plane_json(const LayerLosses::Term& t, std::pair<int, int> scale, std::string& q) {
  const auto [lo, hi] = scale;
  for (const float v : t.waterfall) {
    const double u = v > 0 ? std::clamp((std::log10(static_cast<double>(v)) - lo) / (hi - lo), 0.0, 1.0) : 0;
    q += static_cast<char>(!(v > 0) ? 0 : v >= FLT_MAX ? 255 : 1 + static_cast<int>(std::lround(253 * u)));
  }
  return {{"name", t.name}, {"lo", lo}, {"hi", hi}};
}

// zlib (RFC 1950) with libstb's deflate, which the PNG encoder uses: the page inflates it with the
// browser's DecompressionStream('deflate').
std::string zlib(const std::string& bytes) {
  int n = 0;
  unsigned char* z = stbi_zlib_compress(reinterpret_cast<unsigned char*>(const_cast<char*>(bytes.data())),
                                        static_cast<int>(bytes.size()), &n, 8);
  if (!z) fail(Exit::internal, "stb could not compress the page's loss planes");
  std::string out(reinterpret_cast<const char*>(z), static_cast<std::size_t>(n));
  std::free(z);
  return out;
}



constexpr const char* kStyle = R"css(
body { font: 14px/1.4 system-ui, "DejaVu Sans", sans-serif; margin: 0 auto; max-width: 1240px; padding: 0 16px 32px; color: #222; }
h1 { font-size: 20px; margin: 16px 0 4px; } h2 { font-size: 16px; margin: 24px 0 8px; } h3 small { font-weight: normal; color: #666; }
.meta { color: #555; margin: 0 0 12px; }
.controls { display: flex; flex-wrap: wrap; gap: 12px; align-items: center; margin: 8px 0; }
.controls input[type=range] { flex: 1; min-width: 200px; }
#clock { font-variant-numeric: tabular-nums; min-width: 9em; }
.views { display: grid; grid-template-columns: 1fr 1fr; gap: 8px; }
.views.overlay { grid-template-columns: 1fr; } .views.overlay figure.original { display: none; }
.views figure { margin: 0; } .views figcaption { font-weight: 600; margin-bottom: 4px; }
.view { position: relative; height: 380px; background: BACKGROUND; border-radius: 4px; overflow: hidden; color: #ccc; }
.views.overlay .view { height: 520px; }
.view p { padding: 16px; margin: 0; }
.label { position: absolute; pointer-events: none; background: rgba(0,0,0,.75); color: #fff; font-size: 12px; padding: 1px 6px;
         border-radius: 3px; white-space: nowrap; transform: translate(8px, -120%); display: none; }
.label.sel { background: rgba(120,90,0,.85); }
#message { color: #b00; }
table { border-collapse: collapse; width: 100%; } th, td { padding: 3px 8px; border-bottom: 1px solid #ddd; text-align: left; }
th { cursor: pointer; user-select: none; background: #f4f4f4; } th.up::after { content: " \25B2"; } th.down::after { content: " \25BC"; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
#summary tbody tr { cursor: pointer; } #summary tbody tr:hover { outline: 1px solid #999; } #summary tr.selected td { font-weight: 600; }
.s-ok { background: #d8f3dc; } .s-capped { background: #fff3bf; } .s-kept { background: #e9ecef; }
.s-missed-keys, .s-fell-back, .s-implausible { background: #ffc9c9; } .s-tolerance-not-met { background: #ffd8a8; }
.node.selected h3 { color: #8a6100; }
.figs { display: flex; flex-wrap: wrap; gap: 12px; align-items: flex-start; } .figs img, .figs canvas { max-width: 100%; border: 1px solid #eee; }
.legend { color: #555; font-size: 13px; } .legend b.o { color: #e8590c; } .legend b.b { color: #1c7ed6; } .legend b.k { color: #e03131; }
)css";

// The page's program: loads three.js from the embedded modules, both glTFs, builds the views, draws the
// plots from the glTFs' tracks and sets window.pinnbake (diag/html.h).
constexpr const char* kScript = R"js(
const data = JSON.parse(document.getElementById('pinnbake-data').textContent);
// The report's names of the fields each data.tracks row holds (diag/report_fields.h): the script reads row[F.node].
const F = data.fields;
const api = { error: null, firstFrame: null };
window.pinnbake = api;
const $ = (id) => document.getElementById(id);
const kProperty = { translation: 'position', rotation: 'quaternion', scale: 'scale', weights: 'morphTargetInfluences' };
const kColour = { original: 0xe8590c, baked: 0x1c7ed6, key: 0xe03131, joint: 0xf1f3f5, selected: 0xffd43b, bone: 0xadb5bd };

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

// One name per node: its glTF name, else #index (the table's too).
function nodeLabel(gltf, i) {
  const n = gltf && gltf.parser.json.nodes && gltf.parser.json.nodes[i];
  return n && n.name ? n.name : '#' + i;
}
// glTF node index -> Object3D of that view.
function nodeObjects(gltf) {
  const out = new Map();
  gltf.scene.traverse((o) => {
    const a = gltf.parser.associations.get(o);
    if (a && a.nodes !== undefined && !out.has(a.nodes)) out.set(a.nodes, o);
  });
  return out;
}
// A clip's tracks by "node index:property".
function clipTracks(lib, view, clip) {
  const out = new Map();
  if (!view || !clip) return out;
  const index = new Map([...view.objects].map(([i, o]) => [o, i]));
  for (const track of clip.tracks) {
    const parsed = lib.THREE.PropertyBinding.parseTrackName(track.name);
    const object = lib.THREE.PropertyBinding.findNode(view.gltf.scene, parsed.nodeName);
    if (object && index.has(object)) out.set(index.get(object) + ':' + parsed.propertyName, track);
  }
  return out;
}
// A track's key values (CUBICSPLINE stores in-tangent, value, out-tangent per key).
function keyValues(track) {
  const size = track.getValueSize(), cubic = !!track.createInterpolant.isInterpolantFactoryMethodGLTFCubicSpline;
  const stride = cubic ? size / 3 : size, offset = cubic ? stride : 0;
  return Array.from(track.times, (_, i) => Array.from(track.values.slice(i * size + offset, i * size + offset + stride)));
}
// The track as glTF plays it, at `times`.
function sampleTrack(track, times) {
  const it = track.createInterpolant();
  return times.map((t) => Array.from(it.evaluate(t)));
}
function denseTimes(t0, t1, n) {
  return Array.from({ length: n }, (_, i) => t0 + (t1 - t0) * i / (n - 1));
}

function makeView(lib, name, element, gltf, camera) {
  const { THREE } = lib;
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(1);
  renderer.setSize(element.clientWidth, element.clientHeight);
  element.appendChild(renderer.domElement);
  const label = document.createElement('div'), selLabel = document.createElement('div');
  label.className = 'label';
  selLabel.className = 'label sel';
  element.append(label, selLabel);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(data.background);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x404040, 2.5));
  const sun = new THREE.DirectionalLight(0xffffff, 2);
  sun.position.set(3, 5, 4);
  scene.add(sun);
  scene.add(gltf.scene);
  const controls = new lib.OrbitControls(camera, renderer.domElement);
  const meshes = [];
  gltf.scene.traverse((o) => { if (o.isMesh) meshes.push(o); });
  return { name, element, gltf, renderer, scene, controls, label, selLabel, meshes, mixer: new THREE.AnimationMixer(gltf.scene),
           objects: nodeObjects(gltf), actions: [], overlays: [], joints: [] };
}

async function main() {
  const lib = await loadThree();
  const { THREE } = lib;
  const [original, baked] = await Promise.all([loadModel(lib, data.original), loadModel(lib, data.baked)]);
  const camera = new THREE.PerspectiveCamera(40, 1, 0.01, 1000);
  const views = {};
  for (const [name, gltf] of [['original', original], ['baked', baked]]) {
    const element = $('view-' + name);
    if (gltf) views[name] = makeView(lib, name, element, gltf, camera);
    else element.innerHTML = '<p>no ' + name + ' glTF' + (name === 'original' ? ': pass --original IN to pinnbake view' : '') + '</p>';
  }
  const label = (i) => nodeLabel(baked ?? original, i);
  const clips = (baked ?? original).animations;
  const clipSelect = $('clip');
  clips.forEach((c, i) => clipSelect.add(new Option(c.name || 'animation ' + i, String(i))));

  let time = 0, duration = 0, playing = true, last = performance.now(), frameStep = 1 / 30;
  let overlay = false, selected = -1, joints = [], bones = [], clipOf = {}, tracksOf = {};
  const partner = (i) => {
    const c = clips[i];
    if (!original || !baked) return c;
    return original.animations.find((o) => o.name === c.name || o.name + ' (pinnbake)' === c.name) ?? original.animations[i];
  };
  const world = (v, i) => {
    const o = v.objects.get(i);
    return o ? o.getWorldPosition(new THREE.Vector3()) : null;
  };

  // The line skeleton of a view: a dot per drawn node, a line to its parent where that is drawn too.
  function updateSkeleton(v) {
    if (!v.skeleton) return;
    const p = v.skeleton.points.geometry.attributes.position, l = v.skeleton.lines.geometry.attributes.position;
    joints.forEach((i, k) => { const w = world(v, i); if (w) p.setXYZ(k, w.x, w.y, w.z); });
    bones.forEach(([a, b], k) => {
      const wa = world(v, a), wb = world(v, b);
      if (wa && wb) { l.setXYZ(2 * k, wa.x, wa.y, wa.z); l.setXYZ(2 * k + 1, wb.x, wb.y, wb.z); }
    });
    p.needsUpdate = l.needsUpdate = true;
    v.skeleton.points.geometry.computeBoundingSphere();
    v.skeleton.lines.geometry.computeBoundingSphere();
    const w = selected >= 0 ? world(v, selected) : null;
    v.skeleton.selected.visible = !!w;
    if (w) v.skeleton.selected.position.copy(w);
  }
  function apply(t) {
    time = Math.min(Math.max(t, 0), duration);
    for (const v of Object.values(views)) {
      for (const a of v.actions) a.time = time;
      v.mixer.update(0);  // a zero step evaluates every action exactly at its time
      v.scene.updateMatrixWorld(true);
      updateSkeleton(v);
    }
    $('time').value = String(time);
    $('clock').textContent = time.toFixed(3) + ' s (frame ' + Math.round(time / frameStep) + ')';
  }
  // Overlay: the baked view draws the original's scene over its own, meshes ghosted, background off.
  const ghost = new Map();
  function setGhost(on) {
    const v = views.original;
    if (!v) return;
    for (const m of v.meshes) {
      if (on) {
        if (!ghost.has(m)) ghost.set(m, m.material);
        const mats = Array.isArray(m.material) ? m.material : [m.material];
        const g = mats.map((x) => { const c = x.clone(); c.transparent = true; c.opacity = 0.3; c.depthWrite = false; return c; });
        m.material = Array.isArray(m.material) ? g : g[0];
      } else if (ghost.has(m)) {
        m.material = ghost.get(m);
      }
    }
    if (!on) ghost.clear();
  }
  function render() {
    if (overlay && views.baked && views.original) {
      const r = views.baked.renderer, o = views.original.scene;
      r.autoClear = false;
      r.clear();
      r.render(views.baked.scene, camera);
      const bg = o.background;
      o.background = null;
      r.render(o, camera);
      o.background = bg;
      r.autoClear = true;
    } else {
      for (const v of Object.values(views)) v.renderer.render(v.scene, camera);
    }
    if (api.firstFrame === null) api.firstFrame = performance.now();
    for (const v of Object.values(views)) placeLabel(v, v.selLabel, selected);
  }
  function screenOf(v, i) {
    const w = world(v, i);
    if (!w) return null;
    const p = w.project(camera), r = v.renderer.domElement;
    if (p.z > 1) return null;
    return { x: (p.x + 1) / 2 * r.clientWidth, y: (1 - p.y) / 2 * r.clientHeight };
  }
  function placeLabel(v, el, i) {
    const s = i >= 0 ? screenOf(v, i) : null;
    el.style.display = s ? 'block' : 'none';
    if (!s) return;
    el.textContent = label(i);
    el.style.left = s.x + 'px';
    el.style.top = s.y + 'px';
  }
  function hover(v, event) {
    const r = v.renderer.domElement.getBoundingClientRect();
    let best = -1, d = 14 * 14;
    for (const i of joints) {
      const s = screenOf(v, i);
      if (!s) continue;
      const e = (s.x - event.clientX + r.x) ** 2 + (s.y - event.clientY + r.y) ** 2;
      if (e < d) d = e, best = i;
    }
    placeLabel(v, v.label, best);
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
  // Per view: its own translation curves (the original's in the original view, the baked in the baked),
  // the original's keys in both, each in the node's parent space; and the skeleton.
  function addOverlays(size) {
    const marker = new THREE.SphereGeometry(size, 12, 8);
    const keyMaterial = new THREE.MeshBasicMaterial({ color: kColour.key });
    for (const v of Object.values(views)) {
      for (const o of v.overlays) o.removeFromParent();
      v.overlays = [];
      const put = (i, object) => {
        const parent = v.objects.get(i)?.parent;
        if (!parent) return;
        parent.add(object);
        v.overlays.push(object);
      };
      for (const [key, track] of tracksOf.original) {
        const [i, property] = key.split(':');
        if (property !== 'position') continue;
        for (const value of keyValues(track)) {
          const m = new THREE.Mesh(marker, keyMaterial);
          m.position.fromArray(value);
          m.name = 'pinnbake-key';
          put(Number(i), m);
        }
      }
      for (const [key, track] of tracksOf[v.name]) {
        const [i, property] = key.split(':');
        if (property !== 'position') continue;
        const t = track.times;
        const samples = v.name === 'baked' && t.length > 1 ? Array.from(t) : denseTimes(t[0], t[t.length - 1], Math.min(Math.max(2, 40 * t.length), 4000));
        const g = new THREE.BufferGeometry();
        g.setAttribute('position', new THREE.Float32BufferAttribute(sampleTrack(track, samples).flat(), 3));
        const line = new THREE.Line(g, new THREE.LineBasicMaterial({ color: kColour[v.name] }));
        line.name = 'pinnbake-path-' + v.name;
        put(Number(i), line);
      }
      const dots = new THREE.BufferGeometry(), segments = new THREE.BufferGeometry();
      dots.setAttribute('position', new THREE.Float32BufferAttribute(new Float32Array(3 * joints.length), 3));
      segments.setAttribute('position', new THREE.Float32BufferAttribute(new Float32Array(6 * bones.length), 3));
      const onTop = { depthTest: false, transparent: true };
      const points = new THREE.Points(dots, new THREE.PointsMaterial({ color: kColour.joint, size: 7, sizeAttenuation: false, ...onTop }));
      const lines = new THREE.LineSegments(segments, new THREE.LineBasicMaterial({ color: kColour.bone, ...onTop }));
      const sel = new THREE.Points(new THREE.BufferGeometry().setAttribute('position', new THREE.Float32BufferAttribute([0, 0, 0], 3)),
                                   new THREE.PointsMaterial({ color: kColour.selected, size: 13, sizeAttenuation: false, ...onTop }));
      points.renderOrder = lines.renderOrder = sel.renderOrder = 10;
      points.name = 'pinnbake-joints';
      for (const o of [points, lines, sel]) { v.scene.add(o); v.overlays.push(o); }
      v.skeleton = { points, lines, selected: sel };
    }
  }
  function selectClip(i) {
    clipOf = { original: partner(i), baked: clips[i] };
    if (!baked) clipOf.original = clips[i];
    duration = 0;
    tracksOf = { original: clipTracks(lib, views.original, clipOf.original), baked: clipTracks(lib, views.baked, clipOf.baked) };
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
    // One frame: the baked tracks' sample spacing (a bake writes one rate for every clip, key times added:
    // the median; a kept STEP track's is coarser).
    let fps = 0;
    for (const t of clips.flatMap((c) => c.tracks)) {
      const dt = Array.from(t.times.slice(1), (x, k) => x - t.times[k]).sort((a, b) => a - b);
      if (dt.length && dt[dt.length >> 1] > 0) fps = Math.max(fps, 1 / dt[dt.length >> 1]);
    }
    frameStep = fps > 0 && fps < 1000 ? 1 / Math.round(fps) : 1 / 30;
    $('time').max = String(duration);
    $('time').step = String(frameStep);
    // Drawn as the skeleton: every animated node of either clip and every skin joint.
    const drawn = new Set();
    for (const m of Object.values(tracksOf)) for (const key of m.keys()) drawn.add(Number(key.split(':')[0]));
    for (const skin of (baked ?? original).parser.json.skins ?? []) for (const j of skin.joints) drawn.add(j);
    // ... and what they move: every node below an animated one (a chain's links, keyed or not).
    const nodes = (baked ?? original).parser.json.nodes ?? [];
    const below = (i) => (nodes[i]?.children ?? []).forEach((c) => { if (!drawn.has(c)) { drawn.add(c); below(c); } });
    [...drawn].forEach(below);
    joints = [...drawn].sort((a, b) => a - b);
    bones = [];
    nodes.forEach((n, p) => (n.children ?? []).forEach((c) => { if (drawn.has(p) && drawn.has(c)) bones.push([p, c]); }));
    apply(0);
    const bounds = new THREE.Box3();
    for (const v of Object.values(views)) bounds.expandByObject(v.gltf.scene);
    addOverlays(bounds.getSize(new THREE.Vector3()).length() * 0.01);
    for (const v of Object.values(views)) for (const o of v.overlays) if (o.name !== 'pinnbake-joints') bounds.expandByObject(o);
    frame(bounds);
    apply(time);
    render();
    plots.reset();
  }
  function resize() {
    for (const v of Object.values(views)) {
      const el = v.element;
      if (!el.clientWidth) continue;
      v.renderer.setSize(el.clientWidth, el.clientHeight);
      camera.aspect = el.clientWidth / el.clientHeight;
    }
    camera.updateProjectionMatrix();
    render();
  }
  function setOverlay(on) {
    overlay = !!on && !!views.original && !!views.baked;
    $('overlay').checked = overlay;
    document.querySelector('.views').classList.toggle('overlay', overlay);
    $('caption-baked').textContent = overlay ? 'original (ghosted, orange path) and baked (blue path)' : 'baked';
    setGhost(overlay);
    resize();
  }
  function select(i) {
    selected = i;
    document.querySelectorAll('#summary tbody tr').forEach((tr) => tr.classList.toggle('selected', Number(tr.dataset.node) === i));
    document.querySelectorAll('article.node').forEach((a) => a.classList.toggle('selected', data.tracks[Number(a.id.slice(4))]?.[F.node] === i));
    apply(time);
    render();
  }
  // The clip index (of `clips`) that plays report animation `a`: its "(pinnbake)" copy when kept beside it.
  const clipOfAnimation = (a) => {
    const name = original?.animations[a]?.name;
    const copy = name === undefined ? -1 : clips.findIndex((c) => c.name === name + ' (pinnbake)');
    return copy >= 0 ? copy : a;
  };
  // Per report animation its tracks in both views (plots of every clip, whichever plays).
  const rowTracks = new Map();
  const tracksOfAnimation = (a) => {
    if (!rowTracks.has(a)) {
      const i = clipOfAnimation(a);
      const o = baked ? partner(i) : clips[i];
      rowTracks.set(a, { original: clipTracks(lib, views.original, o), baked: clipTracks(lib, views.baked, baked ? clips[i] : null),
                         clip: i });
    }
    return rowTracks.get(a);
  };
  function setPlaying(p) {
    playing = p;
    $('play').textContent = p ? 'Pause' : 'Play';
    last = performance.now();
  }
  const step = (n) => { setPlaying(false); apply(Math.round(time / frameStep + n) * frameStep); render(); return time; };
  $('play').onclick = () => {
    if (!playing && time >= duration) apply(0);
    setPlaying(!playing);
  };
  $('time').oninput = () => { setPlaying(false); apply(Number($('time').value)); render(); };
  $('overlay').onchange = () => setOverlay($('overlay').checked);
  clipSelect.onchange = () => selectClip(Number(clipSelect.value));
  window.addEventListener('resize', resize);
  document.addEventListener('keydown', (e) => {
    if (e.target.closest && e.target.closest('select, input[type=text], textarea')) return;
    const keys = { ArrowRight: () => step(e.shiftKey ? 10 : 1), ArrowLeft: () => step(e.shiftKey ? -10 : -1),
                   ' ': () => $('play').click(), Home: () => step(-1e9), End: () => step(1e9) };
    if (!keys[e.key]) return;
    e.preventDefault();
    keys[e.key]();
  });
  for (const v of Object.values(views)) {
    v.controls.addEventListener('change', render);
    v.renderer.domElement.addEventListener('mousemove', (e) => hover(v, e));
    v.renderer.domElement.addEventListener('mouseleave', () => placeLabel(v, v.label, -1));
  }
  document.querySelectorAll('#summary tbody tr').forEach((tr) => tr.addEventListener('click', () => {
    const row = data.tracks[Number(tr.dataset.row)];
    const clip = row ? clipOfAnimation(row[F.animation]) : -1;
    if (clip >= 0 && clip < clips.length && String(clip) !== clipSelect.value) { clipSelect.value = String(clip); selectClip(clip); }
    select(Number(tr.dataset.node));
    $('row-' + tr.dataset.row)?.scrollIntoView({ block: 'start' });
  }));

  // The plots, drawn when they scroll into sight (a page of many tracks stays quick to open).
  const plots = makePlots(lib, { views, label, tracks: (row) => tracksOfAnimation(row[F.animation]), current: () => Number(clipSelect.value),
                                 clipOf: () => clipOf, apply: (t) => apply(t), time: () => time });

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
  api.step = step;
  api.frameStep = () => frameStep;
  api.overlay = (on) => { setOverlay(on); return overlay; };
  api.select = (i) => select(i);
  api.selected = () => selected;
  api.skeleton = (view) => (views[view] ? joints.filter((i) => views[view].objects.has(i)) : []);
  api.label = label;
  api.show = ({ meshes = true, textures = true, skeleton = true } = {}) => {
    for (const v of Object.values(views)) {
      if (v.skeleton) for (const k of ['points', 'lines', 'selected']) v.skeleton[k].visible = skeleton && (k !== 'selected' || selected >= 0);
      for (const m of v.meshes) {
        m.visible = meshes;
        for (const x of Array.isArray(m.material) ? m.material : [m.material]) {
          if (x.userData.map === undefined) x.userData.map = x.map ?? null;
          x.map = textures ? x.userData.map : null;
          x.needsUpdate = true;
        }
      }
    }
    apply(time);
    render();
  };
  api.nodePosition = (view, name) => {
    const o = views[view] && THREE.PropertyBinding.findNode(views[view].gltf.scene, THREE.PropertyBinding.sanitizeNodeName(name));
    return o ? o.position.toArray() : null;
  };
  api.nodeScreen = (view, i) => {
    const v = views[view], s = v && screenOf(v, i);
    if (!s) return null;
    const r = v.renderer.domElement.getBoundingClientRect();
    return { x: r.x + window.scrollX + s.x, y: r.y + window.scrollY + s.y };
  };
  api.canvases = () => Object.fromEntries(Object.entries(views).map(([name, v]) => {
    const r = v.renderer.domElement.getBoundingClientRect();
    return [name, { x: r.x + window.scrollX, y: r.y + window.scrollY, width: r.width, height: r.height }];
  }));
  api.plotted = () => plots.drawn();
  api.drawPlots = () => plots.drawAll();
}

// ---- plots: one small canvas 2D renderer for every kind
const kAxis = ['#e03131', '#2f9e44', '#1971c2'];
// About 5 round ticks over [a, b].
function ticks(a, b) {
  if (!(b > a)) return [a];
  const raw = (b - a) / 5, p = 10 ** Math.floor(Math.log10(raw));
  const stepSize = [1, 2, 2.5, 5, 10].map((m) => m * p).find((s) => s >= raw);
  const out = [];
  for (let v = Math.ceil(a / stepSize) * stepSize; v <= b + stepSize * 1e-9; v += stepSize) out.push(Math.abs(v) < stepSize * 1e-9 ? 0 : v);
  return out;
}
const fmt = (v) => (Math.abs(v) >= 1e4 || (Math.abs(v) < 1e-3 && v !== 0) ? v.toExponential(1) : String(Number(v.toPrecision(4))));
// series: [{points: [[x, y]], colour, dash, width}]; dots: [{x, y, colour}]; equal: one scale for x and y.
function drawPlot(canvas, { title, subtitle, xlabel, ylabel, series, dots = [], legend = [], equal = false }) {
  const c = canvas.getContext('2d'), W = canvas.width, H = canvas.height;
  const L = 64, R = 16, T = 46, B = 40;
  c.clearRect(0, 0, W, H);
  c.fillStyle = '#fff';
  c.fillRect(0, 0, W, H);
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  for (const s of series) for (const [x, y] of s.points) { x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y); }
  for (const d of dots) { x0 = Math.min(x0, d.x); x1 = Math.max(x1, d.x); y0 = Math.min(y0, d.y); y1 = Math.max(y1, d.y); }
  if (!isFinite(x0)) { x0 = 0; x1 = 1; y0 = 0; y1 = 1; }
  // A flat curve keeps a range of its own size (rounding noise drawn as a flat line, not as signal).
  const pad = (a, b) => { const r = b - a, m = Math.max(Math.abs(a), Math.abs(b)); return r > 1e-9 * Math.max(m, 1e-12) ? r * 0.05 : Math.max(m * 0.1, 1e-3); };
  let py = pad(y0, y1), px = pad(x0, x1);
  x0 -= equal ? px : 0; x1 += equal ? px : 0; y0 -= py; y1 += py;
  if (equal) {
    const sx = (x1 - x0) / (W - L - R), sy = (y1 - y0) / (H - T - B), s = Math.max(sx, sy);
    const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
    x0 = cx - s * (W - L - R) / 2; x1 = cx + s * (W - L - R) / 2; y0 = cy - s * (H - T - B) / 2; y1 = cy + s * (H - T - B) / 2;
  }
  const X = (x) => L + (x - x0) / (x1 - x0) * (W - L - R), Y = (y) => H - B - (y - y0) / (y1 - y0) * (H - T - B);
  c.font = '12px system-ui, "DejaVu Sans", sans-serif';
  c.strokeStyle = '#e9ecef';
  c.fillStyle = '#495057';
  c.lineWidth = 1;
  c.textAlign = 'center';
  for (const t of ticks(x0, x1)) { c.beginPath(); c.moveTo(X(t), T); c.lineTo(X(t), H - B); c.stroke(); c.fillText(fmt(t), X(t), H - B + 15); }
  c.textAlign = 'right';
  for (const t of ticks(y0, y1)) { c.beginPath(); c.moveTo(L, Y(t)); c.lineTo(W - R, Y(t)); c.stroke(); c.fillText(fmt(t), L - 6, Y(t) + 4); }
  c.strokeStyle = '#868e96';
  c.strokeRect(L, T, W - L - R, H - T - B);
  c.textAlign = 'center';
  c.fillText(xlabel, L + (W - L - R) / 2, H - 6);
  c.save(); c.translate(14, T + (H - T - B) / 2); c.rotate(-Math.PI / 2); c.fillText(ylabel, 0, 0); c.restore();
  c.textAlign = 'left';
  c.fillStyle = '#212529';
  c.font = '600 13px system-ui, "DejaVu Sans", sans-serif';
  c.fillText(title, L, 16);
  c.font = '12px system-ui, "DejaVu Sans", sans-serif';
  c.fillStyle = '#495057';
  c.fillText(subtitle ?? '', L, 32);
  // The legend right-aligned on the title line, measured so it is never cut.
  let lx = W - R;
  for (const item of [...legend].reverse()) {
    lx -= c.measureText(item.text).width;
    c.fillStyle = item.colour;
    c.fillText(item.text, lx, 16);
    lx -= 12;
  }
  c.save();
  c.beginPath(); c.rect(L, T, W - L - R, H - T - B); c.clip();
  for (const s of series) {
    c.strokeStyle = s.colour;
    c.lineWidth = s.width ?? 1.5;
    c.setLineDash(s.dash ? [5, 4] : []);
    c.beginPath();
    s.points.forEach(([x, y], k) => (k ? c.lineTo(X(x), Y(y)) : c.moveTo(X(x), Y(y))));
    c.stroke();
  }
  c.setLineDash([]);
  for (const d of dots) {
    c.fillStyle = d.colour;
    c.beginPath(); c.arc(X(d.x), Y(d.y), 3.5, 0, 2 * Math.PI); c.fill();
    c.strokeStyle = '#212529'; c.lineWidth = 0.75; c.stroke();
  }
  c.restore();
}

// Viridis at 9 stops, interpolated.
const kViridis = [[68, 1, 84], [71, 45, 123], [59, 82, 139], [44, 114, 142], [33, 145, 140], [40, 174, 128], [94, 201, 98], [173, 220, 48], [253, 231, 37]];
function viridis(u) {
  const x = Math.min(Math.max(u, 0), 1) * (kViridis.length - 1), i = Math.min(Math.floor(x), kViridis.length - 2), f = x - i;
  return kViridis[i].map((c, k) => Math.round(c + (kViridis[i + 1][k] - c) * f));
}
const kLossPanel = 190;  // diag/html.cpp kLossPanel
// A track's loss diagnostics: per term its waterfall (time across, training down; a chain's (t, u) map:
// u down), log10 through viridis with a colour bar ticked per decade, then every term's history.
async function drawLosses(canvas, row) {
  const l = row.losses, c = canvas.getContext('2d'), W = canvas.width;
  const planes = new Uint8Array(await new Response(new Blob([bytes(l.z)]).stream().pipeThrough(new DecompressionStream('deflate'))).arrayBuffer());
  let at = 0;
  const L = 64, PW = 440, T = 30, PH = 120;
  c.fillStyle = '#fff';
  c.fillRect(0, 0, W, canvas.height);
  const font = (w) => (c.font = (w ?? '') + ' 12px system-ui, "DejaVu Sans", sans-serif');
  if (canvas.dataset.note) {  // nothing was trained: the note instead of the panels (diag/html.cpp closed_form_note)
    font('600');
    c.fillStyle = '#212529';
    c.textAlign = 'left';
    c.fillText(`${row.label}: ${canvas.dataset.note}`, 8, 24, W - 16);
    return { closedForm: true, terms: l.terms.length, chain: l.chain.length, rows: l.rows, columns: l.columns };
  }
  const times = l.times, t0 = times[0] ?? 0, t1 = times[times.length - 1] ?? 1;
  const X = (t) => L + (t1 > t0 ? (t - t0) / (t1 - t0) : 0) * PW;
  function axes(top, ylabel, yticks) {
    font();
    c.fillStyle = '#495057';
    c.strokeStyle = '#868e96';
    c.strokeRect(L, top + T, PW, PH);
    c.textAlign = 'center';
    for (const t of ticks(t0, t1)) c.fillText(fmt(t), X(t), top + T + PH + 14);
    c.fillText('time (s)', L + PW / 2, top + T + PH + 28);
    c.textAlign = 'right';
    for (const [y, text] of yticks) c.fillText(text, L - 6, top + T + y + 4);
    c.save(); c.translate(14, top + T + PH / 2); c.rotate(-Math.PI / 2); c.textAlign = 'center'; c.fillText(ylabel, 0, 0); c.restore();
  }
  function heat(top, plane, rows, ylabel, yticks) {
    font('600');
    c.fillStyle = '#212529';
    c.textAlign = 'left';
    c.fillText(`${row.label}: ${plane.name} (log10)`, L, top + 18);
    const cols = l.columns, q = planes.subarray(at, at + rows * cols);
    at += rows * cols;
    const img = new ImageData(Math.max(cols, 1), Math.max(rows, 1));
    for (let k = 0; k < q.length; ++k) {
      const rgb = q[k] === 0 ? [222, 226, 230] : q[k] === 255 ? [255, 0, 255] : viridis((q[k] - 1) / 253);
      img.data.set([...rgb, 255], 4 * k);
    }
    const off = new OffscreenCanvas(img.width, img.height);
    off.getContext('2d').putImageData(img, 0, 0);
    c.imageSmoothingEnabled = false;
    c.drawImage(off, L, top + T, PW, PH);
    axes(top, ylabel, yticks);
    // Colour bar: the top decade at the top, a tick and label per decade (at most about 8 labels).
    const bx = L + PW + 16, span = plane.hi - plane.lo, every = Math.ceil(span / 8);
    for (let y = 0; y < PH; ++y) { c.fillStyle = `rgb(${viridis(1 - y / (PH - 1))})`; c.fillRect(bx, top + T + y, 14, 1); }
    c.strokeStyle = '#868e96';
    c.strokeRect(bx, top + T, 14, PH);
    font();
    c.textAlign = 'left';
    c.fillStyle = '#495057';
    for (let d = plane.hi; d >= plane.lo; --d) {
      const y = top + T + (plane.hi - d) / span * PH;
      c.beginPath(); c.moveTo(bx + 14, y); c.lineTo(bx + 18, y); c.stroke();
      if ((plane.hi - d) % every === 0) c.fillText('1e' + d, bx + 21, y + 4);
    }
  }
  const iterTicks = (rows) => {
    const out = [];
    const n = Math.min(rows, 5);
    for (let k = 0; k < n; ++k) {
      const r = n > 1 ? Math.round(k * (rows - 1) / (n - 1)) : 0, text = String(l.iterations[r] ?? r);
      if (!out.length || out[out.length - 1][1] !== text) out.push([(r + 0.5) / rows * PH, text]);
    }
    return out;
  };
  let top = 0;
  for (const term of l.terms) { heat(top, term, l.rows, 'iteration', iterTicks(l.rows)); top += kLossPanel; }
  for (const term of l.chain) {
    const n = l.u.length;
    heat(top, term, n, 'u (along the chain)', n ? [[0.5 / n * PH, fmt(l.u[0])], [(n - 0.5) / n * PH, fmt(l.u[n - 1])]] : []);
    top += kLossPanel;
  }
  // History: each term's mean per row, log10 against the rows' iterations.
  const series = [], dots = [];
  l.terms.forEach((term, k) => {
    const colour = ['#1971c2', '#e8590c', '#2f9e44', '#9c36b5', '#c2255c', '#0c8599'][k % 6];
    const points = [];
    // One point per iteration (a fit solved in closed form repeats its one row).
    term.history.forEach((v, r) => {
      const x = l.iterations[r] ?? r;
      if (v > 0 && (!points.length || points[points.length - 1][0] !== x)) points.push([x, Math.log10(v)]);
    });
    if (points.length > 1) series.push({ points, colour });
    else points.forEach(([x, y]) => dots.push({ x, y, colour }));
  });
  const sub = document.createElement('canvas');
  sub.width = W; sub.height = kLossPanel + 24;
  drawPlot(sub, { title: `${row.label}: loss history`, subtitle: 'mean per row, log10', xlabel: 'iteration', ylabel: 'log10 loss',
                  series, dots, legend: l.terms.map((t, k) => ({ text: t.name, colour: ['#1971c2', '#e8590c', '#2f9e44', '#9c36b5', '#c2255c', '#0c8599'][k % 6] })) });
  c.drawImage(sub, 0, top);
  return { terms: l.terms.length, chain: l.chain.length, rows: l.rows, columns: l.columns };
}

function makePlots(lib, page) {
  const { THREE } = lib;
  const done = new Map();  // row -> what was drawn
  // A rotation as its rotation vector from `q0`, in degrees (the shorter way round).
  const rotationVector = (q0, q) => {
    const r = new THREE.Quaternion(...q0).invert().multiply(new THREE.Quaternion(...q));
    if (r.w < 0) r.set(-r.x, -r.y, -r.z, -r.w);
    const s = Math.sqrt(r.x * r.x + r.y * r.y + r.z * r.z), angle = 2 * Math.atan2(s, r.w);
    const k = s > 1e-12 ? angle / s * 180 / Math.PI : 2 * 180 / Math.PI;
    return [r.x * k, r.y * k, r.z * k];
  };
  function curvePlot(canvas, row) {
    const property = kProperty[row[F.path]];
    const tracks = page.tracks(row);
    const o = tracks.original.get(row[F.node] + ':' + property), b = tracks.baked.get(row[F.node] + ':' + property);
    if (!o && !b) return { kind: 'none' };
    const times = b ? Array.from(b.times) : denseTimes(o.times[0], o.times[o.times.length - 1], 200);
    const key = o ? Array.from(o.times) : [];
    let values = { baked: b ? sampleTrack(b, times) : [], original: o ? sampleTrack(o, times) : [], keys: o ? keyValues(o) : [] };
    let ylabel = row[F.path] + ' (scene units)';
    if (row[F.path] === 'rotation') {
      const q0 = (values.keys[0] ?? values.baked[0]).slice(0, 4);
      // Past half a turn the vector flips to the other side; unwrapped to the nearer equivalent, so a
      // rotation that goes on turning is drawn as one curve.
      const unwrap = (vs) => vs.map((v) => rotationVector(q0, v)).map(function (v) {
        const r = Math.hypot(...v), alt = r > 90 ? v.map((x) => x * (1 - 360 / r)) : v;
        const p = this.last, pick = p && Math.hypot(...alt.map((x, k) => x - p[k])) < Math.hypot(...v.map((x, k) => x - p[k])) ? alt : v;
        this.last = pick;
        return pick;
      }, {});
      for (const k of Object.keys(values)) values[k] = unwrap(values[k]);
      ylabel = 'rotation from the first key (deg)';
    }
    const n = Math.min(3, (values.baked[0] ?? values.original[0] ?? []).length);
    const series = [], dots = [];
    for (let a = 0; a < n; ++a) {
      if (values.original.length) series.push({ points: times.map((t, i) => [t, values.original[i][a]]), colour: kAxis[a], dash: true, width: 1.25 });
      if (values.baked.length) series.push({ points: times.map((t, i) => [t, values.baked[i][a]]), colour: kAxis[a] });
      values.keys.forEach((v, i) => dots.push({ x: key[i], y: v[a], colour: kAxis[a] }));
    }
    drawPlot(canvas, { title: row.label + ' ' + row[F.path], subtitle: row[F.model] + ': solid baked, dashed original, dots the keys',
                       xlabel: 'time (s)', ylabel, series, dots,
                       legend: ['x', 'y', 'z'].slice(0, n).map((t, a) => ({ text: t, colour: kAxis[a] })) });
    return { kind: row[F.path], series: series.length, keys: values.keys.length, samples: times.length };
  }
  // A rope: the chain (its top and the links below it, first child each) at 12 frames, world up upwards.
  function strobePlot(canvas, row) {
    const v = page.views.baked ?? page.views.original;
    const chain = [row[F.node]];
    const json = v.gltf.parser.json.nodes;
    for (let at = json[row[F.node]]?.children?.[0]; at !== undefined; at = json[at].children?.[0]) chain.push(at);
    if (page.tracks(row).clip !== page.current()) {  // the strobe plays the chain: its clip must be the one shown
      drawPlot(canvas, { title: row.label + ' chain', subtitle: 'select its clip (or click its row) to draw the strobe',
                         xlabel: '', ylabel: '', series: [] });
      return { kind: 'strobe', chain: chain.length, frames: 0, clip: page.tracks(row).clip };
    }
    const clip = page.clipOf().baked, saved = page.time();
    const frames = denseTimes(0, clip ? clip.duration : 1, 12).map((t) => {
      page.apply(t);
      return chain.map((i) => v.objects.get(i).getWorldPosition(new THREE.Vector3()));
    });
    const keys = [];
    const ov = page.views.original;
    const top = page.tracks(row).original.get(row[F.node] + ':position');
    if (ov && top) for (const t of top.times) { page.apply(t); keys.push(ov.objects.get(row[F.node]).getWorldPosition(new THREE.Vector3())); }
    page.apply(saved);
    // Across: the horizontal world axis the chain moves along most; up: world +y (glTF's up).
    const spread = (axis) => { const a = frames.flat().map((p) => p[axis]); return Math.max(...a) - Math.min(...a); };
    const across = spread('x') >= spread('z') ? 'x' : 'z';
    const series = frames.map((f, k) => {
      const g = Math.round(200 - 170 * k / (frames.length - 1));
      return { points: f.map((p) => [p[across], p.y]), colour: `rgb(${g},${g},${g})`, width: 1.5 };
    });
    const dots = keys.map((p) => ({ x: p[across], y: p.y, colour: '#e03131' }));
    drawPlot(canvas, { title: row.label + ' chain', subtitle: `rope, ${chain.length} nodes, 12 frames light to dark, dots the top's keys`,
                       xlabel: across + ' (scene units)', ylabel: 'y, up (scene units)', series, dots, equal: true });
    return { kind: 'strobe', chain: chain.length, frames: frames.length, up: 'y', across };
  }
  function draw(canvas) {
    const i = Number(canvas.dataset.row), row = data.tracks[i];
    const losses = canvas.classList.contains('losses');
    if (!row || (losses ? lossesDone.has(i) : done.has(i))) return;
    if (losses) {
      const drawing = drawLosses(canvas, row);
      lossesDone.set(i, drawing);
      return drawing.then((d) => lossesDone.set(i, d));
    }
    try {
      done.set(i, row[F.model] === 'rope' ? strobePlot(canvas, row) : curvePlot(canvas, row));
    } catch (e) {
      done.set(i, { kind: 'error', message: String(e) });
      throw e;
    }
  }
  const lossesDone = new Map();
  const observer = new IntersectionObserver((entries) => entries.forEach((e) => e.isIntersecting && draw(e.target)), { rootMargin: '200px' });
  const canvases = [...document.querySelectorAll('canvas.plot, canvas.losses')];
  return {
    reset() { done.clear(); lossesDone.clear(); canvases.forEach((c) => { observer.unobserve(c); observer.observe(c); }); },
    drawn: () => Object.fromEntries([...done].map(([i, d]) => [i, { ...d, losses: lossesDone.get(i) ?? null }])),
    async drawAll() { canvases.forEach(draw); await Promise.all(lossesDone.values()); return this.drawn(); },
  };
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

json losses_json(const LayerLosses& l) {
  json terms = json::array(), chain = json::array(), times = json::array(), u = json::array();
  std::string q;  // every plane's bytes, terms then chain terms
  const auto scale = decades(l.terms), chain_scale = decades(l.chain_terms);
  for (const LayerLosses::Term& t : l.terms) {
    json j = plane_json(t, scale, q);
    json history = json::array();
    for (float v : t.history) history.push_back(v >= FLT_MAX ? json(nullptr) : rounded(v));
    j["history"] = history;
    terms.push_back(j);
  }
  for (const LayerLosses::Term& t : l.chain_terms) chain.push_back(plane_json(t, chain_scale, q));
  for (double t : l.times) times.push_back(rounded(t));
  for (double x : l.u) u.push_back(rounded(x));
  return {{"rows", l.rows}, {"columns", l.columns}, {"iterations", l.iterations}, {"times", times},
          {"terms", terms}, {"u", u}, {"chain", chain}, {"z", base64(zlib(q))}};
}

std::string html_page(const Page& page) {
  json modules = json::object();
  for (const EmbeddedModule& m : three_modules())
    modules[m.name] = base64(std::string_view(reinterpret_cast<const char*>(m.gz), m.size));
  const json empty = json::array();
  const json& nodes = page.file.contains(field::kNodes) && page.file[field::kNodes].is_array() ? page.file[field::kNodes] : empty;
  const json data = {{"modules", modules},
                     {"original", model_json(page.original)},
                     {"baked", model_json(page.baked)},
                     {"background", kBackground},
                     {"fields", page_fields()},
                     {"tracks", tracks_json(page, nodes)}};
  // The input's file name: the bake's working folder (a CI runner's, say) means nothing to the reader.
  const std::string input_path = page.file.contains(field::kInput) ? text_at(page.file[field::kInput], field::kPath) : "";
  const std::string input = input_path.substr(input_path.find_last_of('/') + 1);
  std::size_t kept = 0;
  for (const json& n : nodes) kept += text_at(n, field::kStatus) == "kept";
  std::string out = "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>" + xml_escape(page.title) +
                    "</title>\n<style>" + replace_all(kStyle, "BACKGROUND", kBackground) + "</style>\n</head>\n<body>\n";
  out += "<h1>pinnbake: " + xml_escape(page.title) + "</h1>\n<p class=\"meta\">input " + xml_escape(input.empty() ? "-" : input) +
         ", " + std::to_string(nodes.size()) + " track" + (nodes.size() == 1 ? "" : "s") + ": " + std::to_string(nodes.size() - kept) +
         " baked, " + std::to_string(kept) + " kept as keyed; three.js " + xml_escape(kThreeVersion) + "</p>\n";
  out += "<div class=\"controls\"><button id=\"play\">Pause</button><input id=\"time\" type=\"range\" min=\"0\" max=\"1\" step=\"any\" "
         "value=\"0\" aria-label=\"time\"><span id=\"clock\">0.000 s</span><label>speed <select id=\"speed\">";
  for (const char* s : {"0.1", "0.25", "0.5", "1", "2", "4"})
    out += std::string("<option") + (std::string(s) == "1" ? " selected" : "") + ">" + s + "</option>";
  out += "</select></label><label><input id=\"loop\" type=\"checkbox\" checked> loop</label><label><input id=\"overlay\" "
         "type=\"checkbox\"> overlay</label><label>clip <select id=\"clip\"></select></label></div>\n<div class=\"views\">";
  for (const auto& [id, model] : {std::pair<const char*, const PageModel*>{"original", &page.original}, {"baked", &page.baked}}) {
    out += std::string("<figure class=\"") + id + "\"><figcaption><span id=\"caption-" + id + "\">" + id + "</span>" +
           (model->label.empty() ? "" : ": " + xml_escape(model->label)) +
           (model->link.empty() ? "" : " (<a href=\"" + xml_escape(model->link) + "\">linked</a>)") +
           "</figcaption><div class=\"view\" id=\"view-" + id + "\"></div></figure>";
  }
  out += "</div>\n<p class=\"legend\"><b class=\"o\">orange</b>: the original translation curves, as glTF plays the keys; "
         "<b class=\"b\">blue</b>: the baked curves; <b class=\"k\">red dots</b>: the original's keys (curves and keys in each "
         "node's parent space; rotation and scale tracks move the nodes below them: see the skeleton and the plots). White dots "
         "and grey lines: every animated node and skin joint, joined to its parent. Hover a dot for its name, click a table row "
         "to select it. Drag to orbit (both views share the camera); keys: left/right one frame (shift: ten), space play/pause, "
         "Home/End.</p><p id=\"message\"></p>\n";
  out += "<h2>Summary</h2>\n" + table(nodes) + "<h2>Tracks</h2>\n" + sections(page, nodes);
  out += "<script type=\"application/json\" id=\"pinnbake-data\">" + script_json(data) + "</script>\n";
  out += std::string("<script type=\"module\">") + kScript + "</script>\n</body>\n</html>\n";
  return out;
}

}  // namespace pinnbake::diag
