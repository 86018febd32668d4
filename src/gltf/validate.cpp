#include "gltf/validate.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>
#include <utility>

#include "core/error.h"
#include "gltf/extract.h"

// Decisions where the spec leaves room or pinnbake differs from the Khronos validator (documented in
// validate.h):
//  - A channel without target.node is ignored (spec 3.11: the target MAY then be defined by an
//    extension), so it gets no path or node findings and extract_tracks() skips it.
//  - CUBICSPLINE needs >= 2 keys, as the Khronos validator demands (ANIMATION_SAMPLER_INPUT_ACCESSOR_
//    TOO_FEW_ELEMENTS); STEP and LINEAR need >= 1.
//  - Input times: finite, time[0] >= 0 and strictly increasing (spec 3.11 "time[0] >= 0.0, and
//    strictly increasing values").
//  - Missing input min/max and byteStride on sampler bufferViews are spec errors that do not change
//    the decoded data; pinnbake decodes them correctly, so they are not findings.
//  - Each data check reports its first offending key only: a broken 10^5-key track is one finding.
//  - Data checks read the effective data (a missing bufferView reads as zeros, sparse substituted),
//    unlike the Khronos validator, which skips accessors without a bufferView. Their findings carry the
//    sampler, so a bake refuses the file only when it bakes a channel of that sampler.

namespace pinnbake::gltf {

namespace {

// Khronos glTF-Validator's unitLengthThresholdVec4, applied like it (|sqrt(x²+y²+z²+w²) - 1| on the
// decoded values): slightly above the largest length error of a unit quaternion quantized to
// normalized signed bytes. Dimensionless. The writer checks its float32 replacements more tightly.
constexpr double unit_quaternion_tolerance = 0.00769;

std::string idx(const std::string& array, std::size_t i) { return array + "[" + std::to_string(i) + "]"; }

std::string type_name(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR: return "SCALAR";
    case TINYGLTF_TYPE_VEC2: return "VEC2";
    case TINYGLTF_TYPE_VEC3: return "VEC3";
    case TINYGLTF_TYPE_VEC4: return "VEC4";
    case TINYGLTF_TYPE_MAT2: return "MAT2";
    case TINYGLTF_TYPE_MAT3: return "MAT3";
    case TINYGLTF_TYPE_MAT4: return "MAT4";
    default: return "type " + std::to_string(type);
  }
}

std::string component_name(int ct, bool normalized) {
  std::string s;
  switch (ct) {
    case TINYGLTF_COMPONENT_TYPE_BYTE: s = "BYTE"; break;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: s = "UNSIGNED_BYTE"; break;
    case TINYGLTF_COMPONENT_TYPE_SHORT: s = "SHORT"; break;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: s = "UNSIGNED_SHORT"; break;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: s = "UNSIGNED_INT"; break;
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return "FLOAT";
    default: return "componentType " + std::to_string(ct);
  }
  return normalized ? "normalized " + s : s;
}

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}

bool in_range(int i, std::size_t n) { return i >= 0 && static_cast<std::size_t>(i) < n; }

std::string unresolved(int i, std::size_t n, const char* what) {
  return "unresolved reference " + std::to_string(i) + " (" + std::to_string(n) + " " + what + ")";
}

struct Checker {
  const tinygltf::Model& m;
  std::vector<Finding> out;
  std::map<int, bool> accessor_ok;  // accessor index -> its layout checks passed (checked once)
  std::set<int> views_checked;

  // Set while the key data of one sampler is checked: its findings refuse the file only when it is baked.
  int data_animation = -1, data_sampler = -1;
  void add(std::string object, std::string reason) {
    out.push_back({std::move(object), std::move(reason), data_animation, data_sampler});
  }

  // bufferView `v` (already known to resolve) lies inside its buffer.
  bool view_ok(int v) {
    const auto& bv = m.bufferViews[static_cast<std::size_t>(v)];
    const std::string where = idx("bufferViews", static_cast<std::size_t>(v));
    const bool first = views_checked.insert(v).second;
    if (!in_range(bv.buffer, m.buffers.size())) {
      if (first) add(where + ".buffer", unresolved(bv.buffer, m.buffers.size(), "buffers"));
      return false;
    }
    const std::size_t size = m.buffers[static_cast<std::size_t>(bv.buffer)].data.size();
    if (bv.byteOffset > size || bv.byteLength > size - bv.byteOffset) {
      if (first)
        add(where, "bytes " + std::to_string(bv.byteOffset) + ".." + std::to_string(bv.byteOffset + bv.byteLength) +
                       " run past the end of buffers[" + std::to_string(bv.buffer) + "] (" + std::to_string(size) +
                       " bytes)");
      return false;
    }
    return true;
  }

  // `count` items of `elem` bytes, `stride` (>= elem > 0) apart from `offset`, inside bufferView `v` of
  // `view_bytes`.
  bool data_fits(const std::string& where, std::size_t offset, std::size_t stride, std::size_t count, std::size_t elem,
                 std::size_t view_bytes, int v) {
    if (count == 0) return true;
    // Each step is guarded so a hostile count or stride cannot overflow the comparison.
    const bool ok = offset <= view_bytes && elem <= view_bytes - offset &&
                    count - 1 <= (view_bytes - offset - elem) / stride;
    if (!ok)
      add(where, "data runs past the end of bufferViews[" + std::to_string(v) + "]: byteOffset " +
                     std::to_string(offset) + " + stride " + std::to_string(stride) + " x " + std::to_string(count - 1) +
                     " + element " + std::to_string(elem) + " bytes > byteLength " + std::to_string(view_bytes));
    return ok;
  }

  // Layout checks of one accessor: references, bounds, sparse part. True when read_accessor() can
  // decode it.
  bool accessor(int a) {
    if (auto it = accessor_ok.find(a); it != accessor_ok.end()) return it->second;
    bool& ok = accessor_ok[a] = true;
    const auto& acc = m.accessors[static_cast<std::size_t>(a)];
    const std::string where = idx("accessors", static_cast<std::size_t>(a));
    const std::size_t elem = element_byte_size(acc.type, acc.componentType);
    if (component_count(acc.type) == 0) {
      add(where + ".type", "unknown " + type_name(acc.type));
      return ok = false;
    }
    if (elem == 0 || acc.componentType == TINYGLTF_COMPONENT_TYPE_INT) {
      // 5124 (INT) is not a glTF 2.0 accessor componentType.
      add(where + ".componentType", "unknown componentType " + std::to_string(acc.componentType));
      return ok = false;
    }
    if (acc.bufferView >= 0) {
      if (!in_range(acc.bufferView, m.bufferViews.size())) {
        add(where + ".bufferView", unresolved(acc.bufferView, m.bufferViews.size(), "bufferViews"));
        ok = false;
      } else if (!view_ok(acc.bufferView)) {
        ok = false;
      } else {
        const auto& bv = m.bufferViews[static_cast<std::size_t>(acc.bufferView)];
        const std::size_t stride = bv.byteStride != 0 ? bv.byteStride : elem;
        if (stride < elem) {
          add(idx("bufferViews", static_cast<std::size_t>(acc.bufferView)) + ".byteStride",
              std::to_string(stride) + " is smaller than the " + std::to_string(elem) + "-byte elements of " + where);
          ok = false;
        } else if (!data_fits(where, acc.byteOffset, stride, acc.count, elem, bv.byteLength, acc.bufferView)) {
          ok = false;
        }
      }
    }
    if (acc.sparse.isSparse && !sparse(acc, where, elem)) ok = false;
    return ok;
  }

  bool sparse(const tinygltf::Accessor& acc, const std::string& where, std::size_t elem) {
    const auto& sp = acc.sparse;
    if (sp.count < 1 || static_cast<std::size_t>(sp.count) > acc.count) {
      add(where + ".sparse.count", std::to_string(sp.count) + " is not in 1.." + std::to_string(acc.count));
      return false;
    }
    const std::size_t n = static_cast<std::size_t>(sp.count);
    const int ic = sp.indices.componentType;
    if (ic != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE && ic != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
        ic != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT) {
      add(where + ".sparse.indices.componentType", component_name(ic, false) + " is not an unsigned integer type");
      return false;
    }
    bool ok = true;
    const auto part = [&](const std::string& w, int view, int offset, std::size_t item) {
      if (!in_range(view, m.bufferViews.size())) {
        add(w + ".bufferView", unresolved(view, m.bufferViews.size(), "bufferViews"));
        return false;
      }
      if (!view_ok(view)) return false;
      if (offset < 0) {
        add(w + ".byteOffset", "negative");
        return false;
      }
      return data_fits(w, static_cast<std::size_t>(offset), item, n, item,
                       m.bufferViews[static_cast<std::size_t>(view)].byteLength, view);
    };
    const std::size_t ib = static_cast<std::size_t>(component_byte_size(ic));
    const bool indices_ok = part(where + ".sparse.indices", sp.indices.bufferView, sp.indices.byteOffset, ib);
    if (!part(where + ".sparse.values", sp.values.bufferView, sp.values.byteOffset, elem)) ok = false;
    if (!indices_ok) return false;

    // The indices themselves, decoded here rather than by read_accessor so the finding can say which.
    const auto& bv = m.bufferViews[static_cast<std::size_t>(sp.indices.bufferView)];
    const unsigned char* p =
        m.buffers[static_cast<std::size_t>(bv.buffer)].data.data() + bv.byteOffset + sp.indices.byteOffset;
    std::uint64_t prev = 0;
    for (std::size_t s = 0; s < n; ++s) {
      std::uint64_t v = 0;
      for (std::size_t b = 0; b < ib; ++b) v |= std::uint64_t{p[s * ib + b]} << (8 * b);
      if (v >= acc.count) {
        add(where + ".sparse.indices", "index " + std::to_string(v) + " at " + std::to_string(s) +
                                           " is not below count " + std::to_string(acc.count));
        return false;
      }
      if (s > 0 && v <= prev) {
        add(where + ".sparse.indices", "not strictly increasing at " + std::to_string(s) + " (" + std::to_string(v) +
                                           " after " + std::to_string(prev) + ")");
        return false;
      }
      prev = v;
    }
    return ok;
  }

  // Input times of a sampler whose input accessor has passed its layout checks.
  void times(const std::string& where, int a) {
    const std::vector<double> t = read_accessor(m, a);
    for (std::size_t k = 0; k < t.size(); ++k) {
      if (!std::isfinite(t[k])) {
        add(where, "time at key " + std::to_string(k) + " is not finite (" + num(t[k]) + ")");
        return;
      }
    }
    if (!t.empty() && t[0] < 0.0) add(where, "time at key 0 is negative (" + num(t[0]) + ")");
    for (std::size_t k = 1; k < t.size(); ++k) {
      if (!(t[k] > t[k - 1])) {
        add(where, "times not strictly increasing at key " + std::to_string(k) + " (" + num(t[k]) + " after " +
                       num(t[k - 1]) + ")");
        return;
      }
    }
  }

  void values_finite(const std::string& where, int a) {
    const auto& acc = m.accessors[static_cast<std::size_t>(a)];
    if (acc.componentType != TINYGLTF_COMPONENT_TYPE_FLOAT) return;  // integers are always finite
    const std::vector<double> v = read_accessor(m, a);
    const std::size_t n = static_cast<std::size_t>(component_count(acc.type));
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (!std::isfinite(v[i])) {
        add(where, "value not finite at element " + std::to_string(i / n) + " component " + std::to_string(i % n) +
                       " (" + num(v[i]) + ")");
        return;
      }
    }
  }
};

bool float_or_normalized(const tinygltf::Accessor& acc) {
  if (acc.componentType == TINYGLTF_COMPONENT_TYPE_FLOAT) return true;
  const int ct = acc.componentType;
  return acc.normalized && (ct == TINYGLTF_COMPONENT_TYPE_BYTE || ct == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE ||
                            ct == TINYGLTF_COMPONENT_TYPE_SHORT || ct == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT);
}

// Every index between the top-level objects that pinnbake or its writer follows resolves, and the nodes
// form a forest (spec 3.5.3: no loops, at most one parent, scene roots have none).
void scene_graph(Checker& ck) {
  const auto& m = ck.m;
  const std::size_t n = m.nodes.size();
  const auto ref = [&](const std::string& where, int i, std::size_t size, const char* what) {
    if (i >= 0 && !in_range(i, size)) ck.add(where, unresolved(i, size, what));
  };
  std::vector<int> parent(n, -1);
  for (std::size_t i = 0; i < n; ++i) {
    const auto& node = m.nodes[i];
    const std::string w = idx("nodes", i);
    ref(w + ".mesh", node.mesh, m.meshes.size(), "meshes");
    ref(w + ".skin", node.skin, m.skins.size(), "skins");
    ref(w + ".camera", node.camera, m.cameras.size(), "cameras");
    for (std::size_t c = 0; c < node.children.size(); ++c) {
      const int child = node.children[c];
      const std::string wc = w + idx(".children", c);
      if (!in_range(child, n)) {
        ck.add(wc, unresolved(child, n, "nodes"));
      } else if (parent[static_cast<std::size_t>(child)] >= 0) {
        ck.add(wc, "node " + std::to_string(child) + " already has the parent nodes[" +
                       std::to_string(parent[static_cast<std::size_t>(child)]) + "]: the scene graph must be a forest");
      } else {
        parent[static_cast<std::size_t>(child)] = static_cast<int>(i);
      }
    }
  }
  // With at most one parent each, a loop is a parent chain that comes back to where it started.
  std::vector<char> state(n, 0);  // 0 unvisited, 1 on the chain being walked, 2 done
  for (std::size_t i = 0; i < n; ++i) {
    if (state[i]) continue;
    std::vector<std::size_t> chain;
    for (std::size_t at = i;;) {
      state[at] = 1;
      chain.push_back(at);
      const int p = parent[at];
      if (p < 0 || state[static_cast<std::size_t>(p)] == 2) break;
      if (state[static_cast<std::size_t>(p)] == 1) {
        ck.add(idx("nodes", static_cast<std::size_t>(p)), "is its own ancestor (a loop through nodes[" +
                                                              std::to_string(at) + "]): the scene graph must be a forest");
        break;
      }
      at = static_cast<std::size_t>(p);
    }
    for (std::size_t c : chain) state[c] = 2;
  }
  for (std::size_t s = 0; s < m.scenes.size(); ++s) {
    std::set<int> roots;
    for (std::size_t k = 0; k < m.scenes[s].nodes.size(); ++k) {
      const int r = m.scenes[s].nodes[k];
      const std::string w = idx("scenes", s) + idx(".nodes", k);
      if (!in_range(r, n)) ck.add(w, unresolved(r, n, "nodes"));
      else if (parent[static_cast<std::size_t>(r)] >= 0)
        ck.add(w, "node " + std::to_string(r) + " is not a root (its parent is nodes[" +
                      std::to_string(parent[static_cast<std::size_t>(r)]) + "])");
      else if (!roots.insert(r).second)
        ck.add(w, "node " + std::to_string(r) + " is listed twice");
    }
  }
  if (m.defaultScene >= 0 && !in_range(m.defaultScene, m.scenes.size()))
    ck.add("scene", unresolved(m.defaultScene, m.scenes.size(), "scenes"));
  for (std::size_t s = 0; s < m.skins.size(); ++s) {
    const auto& skin = m.skins[s];
    const std::string w = idx("skins", s);
    ref(w + ".skeleton", skin.skeleton, n, "nodes");
    ref(w + ".inverseBindMatrices", skin.inverseBindMatrices, m.accessors.size(), "accessors");
    for (std::size_t j = 0; j < skin.joints.size(); ++j)
      if (!in_range(skin.joints[j], n)) ck.add(w + idx(".joints", j), unresolved(skin.joints[j], n, "nodes"));
  }
  for (std::size_t i = 0; i < m.meshes.size(); ++i)
    for (std::size_t p = 0; p < m.meshes[i].primitives.size(); ++p) {
      const auto& prim = m.meshes[i].primitives[p];
      const std::string w = idx("meshes", i) + idx(".primitives", p);
      for (const auto& [name, a] : prim.attributes) ref(w + ".attributes." + name, a, m.accessors.size(), "accessors");
      ref(w + ".indices", prim.indices, m.accessors.size(), "accessors");
      ref(w + ".material", prim.material, m.materials.size(), "materials");
      for (std::size_t t = 0; t < prim.targets.size(); ++t)
        for (const auto& [name, a] : prim.targets[t])
          ref(w + idx(".targets", t) + "." + name, a, m.accessors.size(), "accessors");
    }
  // Accessors and views the animation checks already looked at have their findings.
  for (std::size_t i = 0; i < m.accessors.size(); ++i)
    if (!ck.accessor_ok.count(static_cast<int>(i)))
      ref(idx("accessors", i) + ".bufferView", m.accessors[i].bufferView, m.bufferViews.size(), "bufferViews");
  for (std::size_t i = 0; i < m.bufferViews.size(); ++i)
    if (!ck.views_checked.count(static_cast<int>(i)))
      ref(idx("bufferViews", i) + ".buffer", m.bufferViews[i].buffer, m.buffers.size(), "buffers");
  for (std::size_t i = 0; i < m.textures.size(); ++i) {
    ref(idx("textures", i) + ".source", m.textures[i].source, m.images.size(), "images");
    ref(idx("textures", i) + ".sampler", m.textures[i].sampler, m.samplers.size(), "samplers");
  }
}

}  // namespace

std::vector<Finding> validate(const Asset& asset) {
  const auto& m = asset.model;
  Checker ck{m, {}, {}, {}};
  for (std::size_t ai = 0; ai < m.animations.size(); ++ai) {
    const auto& anim = m.animations[ai];
    const std::string aw = idx("animations", ai);

    // Samplers: what holds whatever the channels make of them.
    std::vector<bool> output_ok(anim.samplers.size(), false);
    for (std::size_t si = 0; si < anim.samplers.size(); ++si) {
      const auto& s = anim.samplers[si];
      const std::string sw = aw + idx(".samplers", si);
      const std::string& ip = s.interpolation;
      const bool interp_ok = ip == "LINEAR" || ip == "STEP" || ip == "CUBICSPLINE";
      if (!interp_ok) ck.add(sw + ".interpolation", "unknown interpolation '" + ip + "'");
      if (!in_range(s.input, m.accessors.size())) {
        ck.add(sw + ".input", unresolved(s.input, m.accessors.size(), "accessors"));
      } else {
        const auto& acc = m.accessors[static_cast<std::size_t>(s.input)];
        const bool layout = ck.accessor(s.input);
        if (acc.type != TINYGLTF_TYPE_SCALAR || acc.componentType != TINYGLTF_COMPONENT_TYPE_FLOAT) {
          ck.add(sw + ".input", "accessor " + std::to_string(s.input) + " is " + type_name(acc.type) + " " +
                                    component_name(acc.componentType, acc.normalized) + "; times must be SCALAR FLOAT");
        } else if (acc.count == 0) {
          ck.add(sw + ".input", "no keys (accessor " + std::to_string(s.input) + " has count 0)");
        } else if (ip == "CUBICSPLINE" && acc.count < 2) {
          ck.add(sw + ".input", "CUBICSPLINE needs at least 2 keys, has " + std::to_string(acc.count));
        } else if (layout) {
          ck.data_animation = static_cast<int>(ai), ck.data_sampler = static_cast<int>(si);
          ck.times(sw + ".input", s.input);
          ck.data_animation = ck.data_sampler = -1;
        }
      }
      if (!in_range(s.output, m.accessors.size())) {
        ck.add(sw + ".output", unresolved(s.output, m.accessors.size(), "accessors"));
      } else if (ck.accessor(s.output)) {
        output_ok[si] = true;
        ck.data_animation = static_cast<int>(ai), ck.data_sampler = static_cast<int>(si);
        ck.values_finite(sw + ".output", s.output);
        ck.data_animation = ck.data_sampler = -1;
      }
    }

    std::map<std::pair<int, std::string>, std::size_t> targets;
    for (std::size_t ci = 0; ci < anim.channels.size(); ++ci) {
      const auto& ch = anim.channels[ci];
      const std::string cw = aw + idx(".channels", ci);
      const bool sampler_ok = in_range(ch.sampler, anim.samplers.size());
      if (!sampler_ok) ck.add(cw + ".sampler", unresolved(ch.sampler, anim.samplers.size(), "samplers"));
      if (ch.target_node < 0) continue;  // no node: an extension's target, ignored (see top)
      if (!in_range(ch.target_node, m.nodes.size())) {
        ck.add(cw + ".target.node", unresolved(ch.target_node, m.nodes.size(), "nodes"));
        continue;
      }
      const std::string& path = ch.target_path;
      const std::optional<Path> parsed = parse_path(path);
      if (!parsed) {
        ck.add(cw + ".target.path", "unknown path '" + path + "'");
        continue;
      }
      const bool trs = *parsed != Path::weights;
      if (auto [it, fresh] = targets.emplace(std::make_pair(ch.target_node, path), ci); !fresh)
        ck.add(cw + ".target", "same node and path as channels[" + std::to_string(it->second) + "]");
      const auto& node = m.nodes[static_cast<std::size_t>(ch.target_node)];
      // Spec 3.5.2: a node targeted by an animation MUST NOT have a matrix.
      if (trs && !node.matrix.empty())
        ck.add(cw + ".target.node", "node " + std::to_string(ch.target_node) + " has a matrix; " + path +
                                        " cannot animate it");
      const int width = path_components(m, *parsed, ch.target_node);
      if (!trs) {
        if (width <= 0) {
          ck.add(cw + ".target.node",
                 "node " + std::to_string(ch.target_node) + (width < 0 ? " has an unresolved mesh" : " has no morph targets") +
                     " for a weights channel");
          continue;
        }
      }
      if (!sampler_ok) continue;
      const auto& s = anim.samplers[static_cast<std::size_t>(ch.sampler)];
      if (!in_range(s.output, m.accessors.size()) || !in_range(s.input, m.accessors.size())) continue;
      const auto& out = m.accessors[static_cast<std::size_t>(s.output)];
      const auto& in = m.accessors[static_cast<std::size_t>(s.input)];
      const std::string sw = cw + ".sampler";

      const char* need = nullptr;
      bool format_ok = false;
      if (path == "translation" || path == "scale") {
        need = "VEC3 FLOAT";
        format_ok = out.type == TINYGLTF_TYPE_VEC3 && out.componentType == TINYGLTF_COMPONENT_TYPE_FLOAT;
      } else if (path == "rotation") {
        need = "VEC4 FLOAT or normalized BYTE/UNSIGNED_BYTE/SHORT/UNSIGNED_SHORT";
        format_ok = out.type == TINYGLTF_TYPE_VEC4 && float_or_normalized(out);
      } else {
        need = "SCALAR FLOAT or normalized BYTE/UNSIGNED_BYTE/SHORT/UNSIGNED_SHORT";
        format_ok = out.type == TINYGLTF_TYPE_SCALAR && float_or_normalized(out);
      }
      if (!format_ok) {
        ck.add(sw, "output accessor " + std::to_string(s.output) + " is " + type_name(out.type) + " " +
                       component_name(out.componentType, out.normalized) + "; " + path + " needs " + need);
        continue;
      }
      const bool cubic = s.interpolation == "CUBICSPLINE";
      const std::size_t per_key = (cubic ? 3u : 1u) * (path == "weights" ? static_cast<std::size_t>(width) : 1u);
      if (out.count != in.count * per_key) {
        std::string why = std::to_string(in.count) + " keys";
        if (cubic) why += " x 3 (CUBICSPLINE)";
        if (path == "weights") why += " x " + std::to_string(width) + " morph targets";
        ck.add(sw, "output accessor " + std::to_string(s.output) + " has " + std::to_string(out.count) +
                       " elements; expected " + std::to_string(in.count * per_key) + " (" + why + ")");
        continue;
      }
      if (path == "rotation" && output_ok[static_cast<std::size_t>(ch.sampler)]) {
        const std::vector<double> q = read_accessor(m, s.output);
        const std::size_t stride = cubic ? 12 : 4, first = cubic ? 4 : 0;  // cubic: (in, value, out) per key
        for (std::size_t k = 0; k < in.count; ++k) {
          const double* v = q.data() + k * stride + first;
          const double len = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + v[3] * v[3]);
          if (!(std::abs(len - 1.0) <= unit_quaternion_tolerance)) {
            ck.data_animation = static_cast<int>(ai), ck.data_sampler = ch.sampler;
            ck.add(sw, "rotation at key " + std::to_string(k) + " is not a unit quaternion (length " + num(len) + ")");
            ck.data_animation = ck.data_sampler = -1;
            break;
          }
        }
      }
    }
  }
  scene_graph(ck);
  return std::move(ck.out);
}

std::string format(const Asset& asset, const Finding& f) { return asset.path + ": " + f.object + ": " + f.reason; }


void require_valid(const Asset& asset, const std::vector<std::pair<int, int>>* baked) {
  std::vector<Finding> findings = validate(asset);
  if (baked) {
    std::set<std::pair<int, int>> baked_samplers;  // (animation, sampler) of every baked channel
    for (const auto& [a, c] : *baked)
      if (a >= 0 && static_cast<std::size_t>(a) < asset.model.animations.size() && c >= 0 &&
          static_cast<std::size_t>(c) < asset.model.animations[a].channels.size())
        baked_samplers.insert({a, asset.model.animations[a].channels[c].sampler});
    std::erase_if(findings, [&](const Finding& f) {
      return f.sampler >= 0 && !baked_samplers.count({f.animation, f.sampler});
    });
  }
  require_none(asset.path, findings);
}

void require_none(const std::string& path, const std::vector<Finding>& findings) {
  if (findings.empty()) return;
  std::string msg = path + ": " + findings.front().object + ": " + findings.front().reason;
  if (findings.size() > 1) msg += " (and " + std::to_string(findings.size() - 1) + " more)";
  fail(Exit::bad_input, msg);
}

}  // namespace pinnbake::gltf
