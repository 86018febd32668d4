#include "gltf/write.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <system_error>

#include "core/error.h"
#include "core/fs.h"
#include "gltf/extract.h"

namespace pinnbake::gltf {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Largest |length - 1| of a replacement rotation, dimensionless. Deliberately tighter than the Khronos
// validator's 0.00769 (unitLengthThresholdVec4, see validate.cpp), which exists to admit byte-quantized
// quaternions: replacements are written as float32, so any larger error is a caller's bug, not rounding.
constexpr double kUnitQuaternionTolerance = 5e-4;
// Views start on a multiple of this many bytes (the largest glTF component size).
constexpr std::size_t kViewAlignment = 4;

// Extensions whose JSON holds accessor or bufferView indices this writer does not renumber: a file
// using them would come out silently corrupted after accessors are dropped.
const char* const kUnsupportedExtensions[] = {"KHR_draco_mesh_compression", "EXT_meshopt_compression",
                                              "KHR_meshopt_compression", "EXT_structural_metadata",
                                              "EXT_feature_metadata"};

[[noreturn]] void bad(const std::string& file, const std::string& object, const std::string& reason) {
  fail(Exit::bad_input, file + ": " + object + ": " + reason);
}

void check_numbers(const std::string& file, const std::string& where, const char* what, const std::vector<double>& v) {
  for (std::size_t i = 0; i < v.size(); ++i) {
    // A finite double past FLT_MAX becomes inf in the float32 accessor.
    if (!std::isfinite(v[i]) || std::abs(v[i]) > std::numeric_limits<float>::max())
      bad(file, where, std::string(what) + "[" + std::to_string(i) + "] is not a finite float32 number");
  }
}

void check_replacements(const Asset& in, const std::vector<Track>& reps) {
  const auto& m = in.model;
  std::set<std::pair<int, int>> seen, new_channels;
  for (const Track& t : reps) {
    const std::string where = t.where();
    if (t.animation < 0 || t.animation >= static_cast<int>(m.animations.size()))
      bad(in.path, where, "replacement names no animation");
    const auto& anim = m.animations[t.animation];
    // channel -1: a new channel of the animation for (node, path), which no channel of it targets yet.
    tinygltf::AnimationChannel added;
    if (t.channel == -1) {
      if (t.node < 0 || t.node >= static_cast<int>(m.nodes.size())) bad(in.path, where, "new channel names no node");
      for (const auto& ch : anim.channels)
        if (ch.target_node == t.node && ch.target_path == to_string(t.path))
          bad(in.path, where, "new channel for a node and path the animation already animates");
      if (!new_channels.insert({t.animation, t.node * 4 + static_cast<int>(t.path)}).second)
        bad(in.path, where, "new channel added twice");
      added.target_node = t.node;
      added.target_path = to_string(t.path);
    } else if (t.channel < 0 || t.channel >= static_cast<int>(anim.channels.size())) {
      bad(in.path, where, "replacement names no channel");
    }
    if (t.channel >= 0 && !seen.insert({t.animation, t.channel}).second) bad(in.path, where, "replaced twice");
    const auto& ch = t.channel >= 0 ? anim.channels[t.channel] : added;
    if (t.channel >= 0 && (ch.sampler < 0 || ch.sampler >= static_cast<int>(anim.samplers.size())))
      bad(in.path, where + ".sampler", "unresolved reference");
    const std::optional<Path> parsed = parse_path(ch.target_path);
    if (!parsed) bad(in.path, where + ".target.path", "unsupported path '" + ch.target_path + "'");
    const Path path = *parsed;
    if (path != t.path)
      bad(in.path, where, std::string("replacement is for path ") + to_string(t.path) + ", the channel targets " +
                              ch.target_path);
    if (t.node >= 0 && t.node != ch.target_node)
      bad(in.path, where, "replacement is for node " + std::to_string(t.node) + ", the channel targets node " +
                              std::to_string(ch.target_node));
    const int comps = path_components(m, path, ch.target_node);
    if (comps <= 0 || t.components != comps)
      bad(in.path, where, "replacement has " + std::to_string(t.components) + " components per key, the channel needs " +
                              std::to_string(comps));
    const std::size_t n = t.times.size(), want = n * static_cast<std::size_t>(comps);
    if (n == 0) bad(in.path, where, "replacement has no keys");
    if (t.interpolation == Interpolation::cubic && n < 2) bad(in.path, where, "CUBICSPLINE replacement needs at least 2 keys");
    if (t.values.size() != want)
      bad(in.path, where, "replacement has " + std::to_string(t.values.size()) + " values for " + std::to_string(n) +
                              " keys of " + std::to_string(comps));
    const bool cubic = t.interpolation == Interpolation::cubic;
    if (cubic && (t.in_tangents.size() != want || t.out_tangents.size() != want))
      bad(in.path, where, "CUBICSPLINE replacement needs in and out tangents for every key");
    if (!cubic && (!t.in_tangents.empty() || !t.out_tangents.empty()))
      bad(in.path, where, std::string("tangents given for a ") + to_string(t.interpolation) + " replacement");
    check_numbers(in.path, where, "times", t.times);
    check_numbers(in.path, where, "values", t.values);
    check_numbers(in.path, where, "in_tangents", t.in_tangents);
    check_numbers(in.path, where, "out_tangents", t.out_tangents);
    if (t.times[0] < 0) bad(in.path, where, "negative key time " + std::to_string(t.times[0]));
    for (std::size_t i = 1; i < n; ++i) {
      // Strictly increasing as written (float32), not only as given.
      if (!(static_cast<float>(t.times[i]) > static_cast<float>(t.times[i - 1])))
        bad(in.path, where, "times not strictly increasing (in float32) at key " + std::to_string(i));
    }
    if (path == Path::rotation) {
      for (std::size_t k = 0; k < n; ++k) {
        const double* q = &t.values[4 * k];
        const double len = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
        if (std::abs(len - 1.0) > kUnitQuaternionTolerance)
          bad(in.path, where, "rotation at key " + std::to_string(k) + " is not a unit quaternion (length " +
                                  std::to_string(len) + ")");
      }
    }
  }
}

void check_extensions(const Asset& in) {
  const auto& m = in.model;
  std::set<std::string> used(m.extensionsUsed.begin(), m.extensionsUsed.end());
  used.insert(m.extensionsRequired.begin(), m.extensionsRequired.end());
  for (std::size_t i = 0; i < m.meshes.size(); ++i)
    for (std::size_t p = 0; p < m.meshes[i].primitives.size(); ++p)
      for (const auto& [name, value] : m.meshes[i].primitives[p].extensions) used.insert(name);
  for (const auto& v : m.bufferViews)
    for (const auto& [name, value] : v.extensions) used.insert(name);
  for (const char* ext : kUnsupportedExtensions)
    if (used.count(ext))
      bad(in.path, "extensionsUsed", std::string(ext) + " holds accessor/bufferView references pinnbake cannot rewrite");
}

// ---- references to accessors and bufferViews, visited in one place so marking and renumbering
// cannot disagree.

template <class F>
void for_each_instancing_attribute(tinygltf::Node& node, F&& f) {
  auto it = node.extensions.find("EXT_mesh_gpu_instancing");
  if (it == node.extensions.end() || !it->second.IsObject()) return;
  auto& obj = it->second.Get<tinygltf::Value::Object>();
  auto attrs = obj.find("attributes");
  if (attrs == obj.end() || !attrs->second.IsObject()) return;
  for (auto& [name, v] : attrs->second.Get<tinygltf::Value::Object>()) {
    if (!v.IsNumber()) continue;
    int a = v.GetNumberAsInt();
    f(a);
    v = tinygltf::Value(a);
  }
}

// f(int& accessor) for every accessor reference outside animations.
template <class F>
void for_each_static_accessor_ref(tinygltf::Model& m, F&& f) {
  for (auto& mesh : m.meshes) {
    for (auto& p : mesh.primitives) {
      for (auto& [name, a] : p.attributes) f(a);
      if (p.indices >= 0) f(p.indices);
      for (auto& target : p.targets)
        for (auto& [name, a] : target) f(a);
    }
  }
  for (auto& skin : m.skins)
    if (skin.inverseBindMatrices >= 0) f(skin.inverseBindMatrices);
  for (auto& node : m.nodes) for_each_instancing_attribute(node, f);
}

template <class F>
void for_each_view_ref(tinygltf::Model& m, F&& f) {
  for (auto& a : m.accessors) {
    if (a.bufferView >= 0) f(a.bufferView);
    if (a.sparse.isSparse) {
      f(a.sparse.indices.bufferView);
      f(a.sparse.values.bufferView);
    }
  }
  for (auto& img : m.images)
    if (img.bufferView >= 0) f(img.bufferView);
}

std::vector<char> used_accessors(tinygltf::Model& m) {
  std::vector<char> used(m.accessors.size(), 0);
  auto mark = [&](int& a) {
    if (a >= 0 && a < static_cast<int>(used.size())) used[a] = 1;
  };
  for_each_static_accessor_ref(m, mark);
  // Every sampler counts, channel or not: a sampler the input already left unused is kept, and so
  // must be the accessors it names (the ones this writer orphans are gone before this is asked).
  for (auto& anim : m.animations)
    for (auto& s : anim.samplers) mark(s.input), mark(s.output);
  return used;
}

std::vector<char> used_views(tinygltf::Model& m, const std::vector<char>& accessor_kept) {
  std::vector<char> used(m.bufferViews.size(), 0);
  auto mark = [&](int v) {
    if (v >= 0 && v < static_cast<int>(used.size())) used[v] = 1;
  };
  for (std::size_t i = 0; i < m.accessors.size(); ++i) {
    if (!accessor_kept[i]) continue;
    const auto& a = m.accessors[i];
    mark(a.bufferView);
    if (a.sparse.isSparse) mark(a.sparse.indices.bufferView), mark(a.sparse.values.bufferView);
  }
  for (const auto& img : m.images) mark(img.bufferView);
  return used;
}

// ---- the bytes each kept view's users read

// One reader of a byte range [begin, end) of a view: an accessor's elements or one sparse part, with
// the offset field that moves when the range does.
struct Use {
  std::size_t begin = 0, end = 0;
  std::size_t* accessor_offset = nullptr;  // accessor.byteOffset
  int* sparse_offset = nullptr;            // sparse indices/values byteOffset
};

struct ViewUses {
  // An image (it reads the view whole), a byteStride (interleaved vertex data) or a range that does not
  // fit the view: every byte stays where it is.
  bool whole = false;
  std::vector<Use> uses;
};

std::vector<ViewUses> view_uses(tinygltf::Model& m) {
  std::vector<ViewUses> out(m.bufferViews.size());
  const auto add = [&](int view, std::size_t offset, std::size_t count, std::size_t elem, Use use) {
    if (view < 0 || view >= static_cast<int>(out.size())) return;
    ViewUses& v = out[static_cast<std::size_t>(view)];
    const auto& bv = m.bufferViews[static_cast<std::size_t>(view)];
    if (bv.byteStride != 0 || elem == 0 || offset > bv.byteLength ||
        (count > 0 && (bv.byteLength - offset) / elem < count)) {
      v.whole = true;
      return;
    }
    use.begin = offset;
    use.end = offset + count * elem;
    v.uses.push_back(use);
  };
  for (auto& a : m.accessors) {
    const std::size_t elem = element_byte_size(a.type, a.componentType);
    if (a.bufferView >= 0) add(a.bufferView, a.byteOffset, a.count, elem, {0, 0, &a.byteOffset, nullptr});
    if (a.sparse.isSparse) {
      const std::size_t n = a.sparse.count < 0 ? 0 : static_cast<std::size_t>(a.sparse.count);
      const auto offset = [](int o) { return o < 0 ? std::numeric_limits<std::size_t>::max() : static_cast<std::size_t>(o); };
      add(a.sparse.indices.bufferView, offset(a.sparse.indices.byteOffset), n,
          static_cast<std::size_t>(component_byte_size(a.sparse.indices.componentType)),
          {0, 0, nullptr, &a.sparse.indices.byteOffset});
      add(a.sparse.values.bufferView, offset(a.sparse.values.byteOffset), n, elem,
          {0, 0, nullptr, &a.sparse.values.byteOffset});
    }
  }
  for (const auto& img : m.images)
    if (img.bufferView >= 0 && img.bufferView < static_cast<int>(out.size())) out[static_cast<std::size_t>(img.bufferView)].whole = true;
  return out;
}

// Appends to `bytes` the parts of the view `src` (len bytes) its users read, in order, merged where they
// touch or overlap, and moves the users' offsets with them. Each part keeps its offset modulo
// kViewAlignment, so every accessor stays aligned to its component size; a part lands no later than
// it was, so a view never grows. A view its users read whole is copied as it was.
void append_view(std::vector<unsigned char>& bytes, const unsigned char* src, std::size_t len, ViewUses& v) {
  const std::size_t start = bytes.size();
  if (v.whole || v.uses.empty()) {
    bytes.insert(bytes.end(), src, src + len);
    return;
  }
  std::sort(v.uses.begin(), v.uses.end(), [](const Use& a, const Use& b) { return a.begin < b.begin; });
  std::size_t i = 0;
  while (i < v.uses.size()) {
    std::size_t end = v.uses[i].end, j = i + 1;
    while (j < v.uses.size() && v.uses[j].begin <= end) end = std::max(end, v.uses[j].end), ++j;
    const std::size_t begin = v.uses[i].begin;
    while ((bytes.size() - start) % kViewAlignment != begin % kViewAlignment) bytes.push_back(0);
    const std::size_t at = bytes.size() - start;
    bytes.insert(bytes.end(), src + begin, src + end);
    for (std::size_t k = i; k < j; ++k) {
      Use& u = v.uses[k];
      if (u.accessor_offset) *u.accessor_offset = *u.accessor_offset - begin + at;
      if (u.sparse_offset) *u.sparse_offset = static_cast<int>(static_cast<std::size_t>(*u.sparse_offset) - begin + at);
    }
    i = j;
  }
}

// ---- new accessor data

struct NewView {
  int index;  // into the working model's bufferViews
  std::string bytes;
};

class Builder {
 public:
  explicit Builder(tinygltf::Model& m) : m_(m) {}

  int add_float_accessor(const std::vector<float>& f, int components) {
    tinygltf::BufferView view;
    view.buffer = 0;
    view.byteLength = f.size() * sizeof(float);
    const int vi = static_cast<int>(m_.bufferViews.size());
    m_.bufferViews.push_back(view);
    NewView nv{vi, std::string(f.size() * sizeof(float), '\0')};
    std::memcpy(nv.bytes.data(), f.data(), nv.bytes.size());  // glTF and every supported host are little-endian
    new_views_.push_back(std::move(nv));

    tinygltf::Accessor a;
    a.bufferView = vi;
    a.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
    a.count = f.size() / components;
    a.type = components == 1   ? TINYGLTF_TYPE_SCALAR
             : components == 2 ? TINYGLTF_TYPE_VEC2
             : components == 3 ? TINYGLTF_TYPE_VEC3
                               : TINYGLTF_TYPE_VEC4;
    // min/max of the stored float32 values: the validator compares them exactly.
    a.minValues.assign(components, std::numeric_limits<double>::infinity());
    a.maxValues.assign(components, -std::numeric_limits<double>::infinity());
    for (std::size_t i = 0; i < f.size(); ++i) {
      const std::size_t c = i % components;
      a.minValues[c] = std::min(a.minValues[c], static_cast<double>(f[i]));
      a.maxValues[c] = std::max(a.maxValues[c], static_cast<double>(f[i]));
    }
    m_.accessors.push_back(a);
    return static_cast<int>(m_.accessors.size()) - 1;
  }

  const std::vector<NewView>& new_views() const { return new_views_; }

 private:
  tinygltf::Model& m_;
  std::vector<NewView> new_views_;
};

std::vector<float> to_float(const std::vector<double>& v) {
  std::vector<float> f(v.size());
  std::transform(v.begin(), v.end(), f.begin(), [](double x) { return static_cast<float>(x); });
  return f;
}

// Weights tracks keep a SCALAR layout whatever the target count; others use VECn.
int accessor_components(const Track& t) { return t.path == Path::weights ? 1 : t.components; }

int output_accessor(Builder& b, const Track& t) {
  if (t.interpolation != Interpolation::cubic) return b.add_float_accessor(to_float(t.values), accessor_components(t));
  std::vector<float> f;
  f.reserve(3 * t.values.size());
  const std::size_t c = static_cast<std::size_t>(t.components);
  for (std::size_t k = 0; k < t.times.size(); ++k) {
    for (const auto* src : {&t.in_tangents, &t.values, &t.out_tangents})
      for (std::size_t i = 0; i < c; ++i) f.push_back(static_cast<float>((*src)[k * c + i]));
  }
  return b.add_float_accessor(f, accessor_components(t));
}

// Applies the replacements of one animation to `anim` (the original or its keep_original copy).
void apply(Builder& b, tinygltf::Animation& anim, const std::vector<const Track*>& reps) {
  std::vector<std::pair<const std::vector<double>*, int>> inputs;  // shared time accessors
  for (const Track* t : reps) {
    int input = -1;
    for (const auto& [times, acc] : inputs)
      if (*times == t->times) input = acc;
    if (input < 0) {
      input = b.add_float_accessor(to_float(t->times), 1);
      inputs.push_back({&t->times, input});
    }
    tinygltf::AnimationSampler s;
    s.input = input;
    s.output = output_accessor(b, *t);
    s.interpolation = to_string(t->interpolation);
    if (t->channel < 0) {
      anim.samplers.push_back(s);
      tinygltf::AnimationChannel added;
      added.sampler = static_cast<int>(anim.samplers.size()) - 1;
      added.target_node = t->node;
      added.target_path = to_string(t->path);
      anim.channels.push_back(added);
      continue;
    }
    auto& ch = anim.channels[t->channel];
    int users = 0;
    for (const auto& other : anim.channels) users += other.sampler == ch.sampler;
    if (users == 1) {
      // The sampler's own extras/extensions describe the curve, which is gone; start clean.
      anim.samplers[ch.sampler] = s;
    } else {
      anim.samplers.push_back(s);
      ch.sampler = static_cast<int>(anim.samplers.size()) - 1;
    }
  }
}

// Drops samplers no channel uses, except those already unused in the input (they are not ours to drop).
void drop_unused_samplers(tinygltf::Animation& anim, const std::vector<char>& droppable) {
  std::vector<char> used(anim.samplers.size(), 0);
  for (const auto& ch : anim.channels)
    if (ch.sampler >= 0 && ch.sampler < static_cast<int>(used.size())) used[ch.sampler] = 1;
  std::vector<int> map(anim.samplers.size(), -1);
  std::vector<tinygltf::AnimationSampler> kept;
  for (std::size_t s = 0; s < anim.samplers.size(); ++s) {
    const bool may_drop = s >= droppable.size() || droppable[s];
    if (used[s] || !may_drop) {
      map[s] = static_cast<int>(kept.size());
      kept.push_back(std::move(anim.samplers[s]));
    }
  }
  anim.samplers = std::move(kept);
  for (auto& ch : anim.channels)
    if (ch.sampler >= 0 && ch.sampler < static_cast<int>(map.size())) ch.sampler = map[ch.sampler];
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

std::string percent_encode(const std::string& s) {
  static const char* hex = "0123456789ABCDEF";
  std::string r;
  for (unsigned char c : s) {
    if (std::isalnum(c) || c == '-' || c == '.' || c == '_' || c == '~') {
      r += static_cast<char>(c);
    } else {
      r += '%', r += hex[c >> 4], r += hex[c & 15];
    }
  }
  return r;
}

std::string base64(const std::vector<unsigned char>& in) {
  static const char* a = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((in.size() + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const unsigned v = unsigned{in[i]} << 16 | unsigned{in[i + 1]} << 8 | in[i + 2];
    out += a[v >> 18 & 63], out += a[v >> 12 & 63], out += a[v >> 6 & 63], out += a[v & 63];
  }
  if (i + 1 == in.size()) {
    const unsigned v = unsigned{in[i]} << 16;
    out += a[v >> 18 & 63], out += a[v >> 12 & 63], out += "==";
  } else if (i + 2 == in.size()) {
    const unsigned v = unsigned{in[i]} << 16 | unsigned{in[i + 1]} << 8;
    out += a[v >> 18 & 63], out += a[v >> 12 & 63], out += a[v >> 6 & 63], out += '=';
  }
  return out;
}

bool is_data_uri(const std::string& uri) { return uri.rfind("data:", 0) == 0; }

// The bytes of images[i], an external file inside the asset's folder (load() checked the URI).
std::string image_file(const Asset& in, std::size_t i) {
  const fs::path file = (in.dir.empty() ? fs::path(".") : fs::path(in.dir)) / fs::path(url_decode(in.model.images[i].uri)).lexically_normal();
  std::error_code ec;
  if (!fs::is_regular_file(file, ec)) bad(in.path, "images[" + std::to_string(i) + "].uri", "file not found: " + file.string());
  return read_file(file.string());
}

// An embedded image's mimeType: what its bytes are (PNG and JPEG signatures), else what the input declared,
// else what its file name says.
std::string image_mime_type(const std::string& data, const std::string& uri, const std::string& declared) {
  if (data.rfind("\x89PNG\r\n\x1a\n", 0) == 0) return "image/png";
  if (data.rfind("\xff\xd8\xff", 0) == 0) return "image/jpeg";
  if (data.size() >= 12 && data.compare(0, 4, "RIFF") == 0 && data.compare(8, 4, "WEBP") == 0) return "image/webp";
  if (!declared.empty()) return declared;
  const std::string ext = lower(fs::path(uri).extension().string());
  if (ext == ".ktx2") return "image/ktx2";
  return ext == ".jpg" || ext == ".jpeg" ? "image/jpeg" : "image/png";
}

// tinygltf drops images it cannot re-encode from pixels (pinnbake never decodes them); this writer
// keeps each image exactly as the input referenced it.
bool keep_image_uri(const std::string*, const std::string*, const tinygltf::Image* image, bool, std::string* out_uri,
                    void*) {
  *out_uri = image->uri;
  return true;
}

template <class T>
void restore(const std::vector<T>& objects, json& array, bool extensions = true) {
  if (!array.is_array() || array.size() != objects.size()) return;
  for (std::size_t i = 0; i < objects.size(); ++i) {
    if (extensions && !objects[i].extensions.empty()) {
      json e = json::object();
      for (const auto& [name, value] : objects[i].extensions) e[name] = to_json(value);
      array[i]["extensions"] = std::move(e);
    }
    if (objects[i].extras.Type() != tinygltf::NULL_TYPE && !array[i].contains("extras"))
      array[i]["extras"] = to_json(objects[i].extras);
  }
}

// tinygltf 2.7 writes an object with no members as null ("nodes": [null]); glTF has no null values
// outside extras, so every null is an empty object.
void nulls_to_empty_objects(json& j) {
  if (j.is_null()) {
    j = json::object();
  } else if (j.is_array()) {
    for (auto& e : j) nulls_to_empty_objects(e);
  } else if (j.is_object()) {
    for (auto& [key, value] : j.items())
      if (key != "extras") nulls_to_empty_objects(value);
  }
}

// tinygltf 2.7 serializes no `extensions` on these objects (and no `extras` on some). Animation
// samplers' extensions cannot be restored: tinygltf 2.7 parses them from the animation object.
void restore_lost_properties(const tinygltf::Model& m, json& j) {
  auto member = [](json& o, const char* key) -> json* {
    auto it = o.find(key);
    return it == o.end() ? nullptr : &*it;
  };
  if (json* asset = member(j, "asset"); asset && !m.asset.minVersion.empty()) (*asset)["minVersion"] = m.asset.minVersion;
  if (json* a = member(j, "accessors")) restore(m.accessors, *a);
  if (json* a = member(j, "bufferViews")) restore(m.bufferViews, *a);
  if (json* a = member(j, "buffers")) restore(m.buffers, *a);
  if (json* a = member(j, "skins")) restore(m.skins, *a);
  if (json* a = member(j, "samplers")) restore(m.samplers, *a);
  if (json* anims = member(j, "animations"); anims && anims->size() == m.animations.size())
    for (std::size_t a = 0; a < m.animations.size(); ++a)
      if (json* samplers = member((*anims)[a], "samplers")) restore(m.animations[a].samplers, *samplers, false);
}

// Channels are written as the input has them, only their sampler renumbered: tinygltf 2.7 writes a
// target without a node as "node": -1 and drops what it does not know. extensionsUsed/Required and the root
// extensions likewise.
void restore_verbatim(const Asset& in, const std::vector<int>& source_animation, json& j) {
  if (json* anims = j.contains("animations") ? &j["animations"] : nullptr; anims && anims->size() == source_animation.size())
    for (std::size_t a = 0; a < anims->size(); ++a) {
      const std::size_t src = static_cast<std::size_t>(source_animation[a]);
      json* channels = (*anims)[a].contains("channels") ? &(*anims)[a]["channels"] : nullptr;
      if (src >= in.channels_json.size() || !channels || channels->size() != in.channels_json[src].size()) continue;
      for (std::size_t c = 0; c < channels->size(); ++c) {
        json original = in.channels_json[src][c];
        original["sampler"] = (*channels)[c]["sampler"];
        (*channels)[c] = std::move(original);
      }
    }
  if (!in.extensions_used.is_null()) j["extensionsUsed"] = in.extensions_used;
  if (!in.extensions_required.is_null()) j["extensionsRequired"] = in.extensions_required;
  if (!in.extensions.is_null()) j["extensions"] = in.extensions;
}

void replace_root_extensions(const std::map<std::string, json>& replaced, json& j) {
  for (const auto& [name, value] : replaced) {
    if (!value.is_null()) {
      j["extensions"][name] = value;
      continue;
    }
    if (j.contains("extensions")) {
      j["extensions"].erase(name);
      if (j["extensions"].empty()) j.erase("extensions");
    }
    for (const char* list : {"extensionsUsed", "extensionsRequired"}) {
      if (!j.contains(list) || !j[list].is_array()) continue;
      json kept = json::array();
      for (const json& e : j[list])
        if (e != name) kept.push_back(e);
      if (kept.empty()) j.erase(list);
      else j[list] = std::move(kept);
    }
  }
}

void put_u32(std::string& out, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out += static_cast<char>(v >> (8 * i) & 0xff);
}

// GLB container (spec 4.4): JSON chunk padded with spaces, BIN chunk padded with zeros.
std::string glb(const std::string& path, std::string json_text, const std::vector<unsigned char>& bin) {
  while (json_text.size() % 4) json_text += ' ';
  std::string b(bin.begin(), bin.end());
  while (b.size() % 4) b += '\0';
  std::string out;
  const std::size_t total = 12 + 8 + json_text.size() + (b.empty() ? 0 : 8 + b.size());
  if (total > std::numeric_limits<std::uint32_t>::max()) fail(Exit::bad_input, path + ": GLB output would exceed 4 GiB");
  out.reserve(total);
  out += "glTF";
  put_u32(out, 2);
  put_u32(out, static_cast<std::uint32_t>(total));
  put_u32(out, static_cast<std::uint32_t>(json_text.size()));
  out += "JSON";
  out += json_text;
  if (!b.empty()) {
    put_u32(out, static_cast<std::uint32_t>(b.size()));
    out += std::string("BIN\0", 4);
    out += b;
  }
  return out;
}
}  // namespace

std::string output_format(const std::string& out_path) {
  const std::string ext = lower(fs::path(out_path).extension().string());
  return ext == ".glb" || ext == ".gltf" ? ext : "";
}

Serialized serialize(const Asset& in, const std::vector<Track>& replacements, const std::string& out_path,
                     const WriteOptions& options) {
  const std::string ext = output_format(out_path);
  if (ext.empty()) fail(Exit::usage, out_path + ": the output must end in .gltf or .glb");
  const bool binary = ext == ".glb";
  const bool embed = options.embed && !binary;
  const std::string bin_name = fs::path(out_path).stem().string() + ".bin";
  check_extensions(in);
  check_replacements(in, replacements);

  // ---- the new model
  tinygltf::Model m = in.model;
  const tinygltf::Model& orig = in.model;
  // The spec requires min/max on every sampler input; files without them load (the data decodes the same)
  // and leave with them, untouched channels included. Only the bounds are added: the bytes stay identical.
  for (const auto& anim : orig.animations)
    for (const auto& sampler : anim.samplers) {
      if (sampler.input < 0 || sampler.input >= static_cast<int>(orig.accessors.size())) continue;
      tinygltf::Accessor& acc = m.accessors[static_cast<std::size_t>(sampler.input)];
      if (!acc.minValues.empty() && !acc.maxValues.empty()) continue;
      const std::vector<double> t = read_accessor(orig, sampler.input);
      if (t.empty()) continue;
      acc.minValues = {*std::min_element(t.begin(), t.end())};
      acc.maxValues = {*std::max_element(t.begin(), t.end())};
    }
  // Usage in the input, measured on the untouched copy.
  const std::vector<char> orig_accessor_used = used_accessors(m);
  const std::vector<char> orig_view_used = used_views(m, std::vector<char>(m.accessors.size(), 1));
  const std::size_t orig_accessors = m.accessors.size(), orig_views = m.bufferViews.size();

  std::map<int, std::vector<const Track*>> by_animation;
  for (const Track& t : replacements) by_animation[t.animation].push_back(&t);

  std::vector<std::vector<char>> droppable_samplers(m.animations.size());
  for (std::size_t a = 0; a < m.animations.size(); ++a) {
    const auto& anim = m.animations[a];
    droppable_samplers[a].assign(anim.samplers.size(), 0);
    for (const auto& ch : anim.channels)
      if (ch.sampler >= 0 && ch.sampler < static_cast<int>(anim.samplers.size())) droppable_samplers[a][ch.sampler] = 1;
  }

  Builder builder(m);
  std::vector<int> source_animation(m.animations.size());  // per output animation: the input's it came from
  for (std::size_t a = 0; a < source_animation.size(); ++a) source_animation[a] = static_cast<int>(a);
  for (const auto& [a, reps] : by_animation) {
    if (options.keep_original) {
      source_animation.push_back(a);
      tinygltf::Animation copy = m.animations[a];
      copy.name = (copy.name.empty() ? "animation " + std::to_string(a) : copy.name) + " (pinnbake)";
      apply(builder, copy, reps);
      // In the copy every sampler is ours: whatever no channel uses goes.
      drop_unused_samplers(copy, {});
      m.animations.push_back(std::move(copy));
    } else {
      apply(builder, m.animations[a], reps);
      drop_unused_samplers(m.animations[a], droppable_samplers[a]);
    }
  }

  // ---- drop accessors and views that lost their last user, renumber the rest
  const std::vector<char> now_used = used_accessors(m);
  std::vector<char> keep_accessor(m.accessors.size(), 1);
  for (std::size_t i = 0; i < orig_accessors; ++i)
    if (orig_accessor_used[i] && !now_used[i]) keep_accessor[i] = 0;
  std::vector<int> accessor_map(m.accessors.size(), -1);
  {
    const std::vector<char> views_now = used_views(m, keep_accessor);
    std::vector<tinygltf::Accessor> kept;
    for (std::size_t i = 0; i < m.accessors.size(); ++i) {
      if (!keep_accessor[i]) continue;
      accessor_map[i] = static_cast<int>(kept.size());
      kept.push_back(std::move(m.accessors[i]));
    }
    m.accessors = std::move(kept);
    auto remap = [&](int& a) {
      if (a >= 0 && a < static_cast<int>(accessor_map.size())) a = accessor_map[a];
    };
    for_each_static_accessor_ref(m, remap);
    for (auto& anim : m.animations)
      for (auto& s : anim.samplers) remap(s.input), remap(s.output);

    std::vector<int> view_map(m.bufferViews.size(), -1);
    std::vector<std::pair<const tinygltf::BufferView*, const std::string*>> sources;  // new view order
    std::vector<tinygltf::BufferView> kept_views;
    std::map<int, const std::string*> new_bytes;
    for (const auto& nv : builder.new_views()) new_bytes[nv.index] = &nv.bytes;
    for (std::size_t v = 0; v < m.bufferViews.size(); ++v) {
      if (v < orig_views && orig_view_used[v] && !views_now[v]) continue;
      view_map[v] = static_cast<int>(kept_views.size());
      kept_views.push_back(m.bufferViews[v]);
      sources.push_back({v < orig_views ? &orig.bufferViews[v] : nullptr, v < orig_views ? nullptr : new_bytes.at(v)});
    }
    for_each_view_ref(m, [&](int& v) {
      if (v >= 0 && v < static_cast<int>(view_map.size())) v = view_map[v];
    });
    m.bufferViews = kept_views;
    std::vector<ViewUses> uses = view_uses(m);

    // ---- one buffer: the kept views in their original order, then the new ones
    std::vector<unsigned char> bytes;
    for (std::size_t k = 0; k < kept_views.size(); ++k) {
      auto& view = kept_views[k];
      const unsigned char* src = nullptr;
      std::size_t len = 0;
      // Keep each view's offset modulo the alignment, so accessor offsets that were aligned through
      // the view offset stay aligned.
      std::size_t phase = 0;
      if (sources[k].first) {
        const auto& ov = *sources[k].first;
        if (ov.buffer < 0 || ov.buffer >= static_cast<int>(in.model.buffers.size()))
          bad(in.path, "bufferViews[" + std::to_string(&ov - orig.bufferViews.data()) + "].buffer", "unresolved reference");
        const auto& data = in.model.buffers[ov.buffer].data;
        if (ov.byteOffset > data.size() || ov.byteLength > data.size() - ov.byteOffset)
          bad(in.path, "bufferViews[" + std::to_string(&ov - orig.bufferViews.data()) + "]", "runs past its buffer");
        src = data.data() + ov.byteOffset;
        len = ov.byteLength;
        phase = ov.byteOffset % kViewAlignment;
      } else {
        src = reinterpret_cast<const unsigned char*>(sources[k].second->data());
        len = sources[k].second->size();
      }
      while (bytes.size() % kViewAlignment != phase) bytes.push_back(0);
      view.buffer = 0;
      view.byteOffset = bytes.size();
      append_view(bytes, src, len, uses[k]);
      view.byteLength = bytes.size() - view.byteOffset;
    }
    // A GLB is one file: each image the input references by a file URI moves into the BIN chunk, as a
    // bufferView with a mimeType (glTF 2.0 3.8.4.1), so nothing beside the output is needed.
    if (binary)
      for (std::size_t i = 0; i < m.images.size(); ++i) {
        auto& img = m.images[i];
        if (img.uri.empty() || is_data_uri(img.uri) || img.bufferView >= 0) continue;
        const std::string data = image_file(in, i);
        while (bytes.size() % kViewAlignment) bytes.push_back(0);
        tinygltf::BufferView view;
        view.buffer = 0;
        view.byteOffset = bytes.size();
        view.byteLength = data.size();
        bytes.insert(bytes.end(), data.begin(), data.end());
        img.mimeType = image_mime_type(data, img.uri, img.mimeType);
        img.uri.clear();
        img.bufferView = static_cast<int>(kept_views.size());
        kept_views.push_back(std::move(view));
      }
    while (bytes.size() % kViewAlignment) bytes.push_back(0);
    m.bufferViews = std::move(kept_views);

    tinygltf::Buffer buffer;
    if (!in.model.buffers.empty()) {
      buffer.name = in.model.buffers[0].name;
      buffer.extras = in.model.buffers[0].extras;
      buffer.extensions = in.model.buffers[0].extensions;
    }
    buffer.data = std::move(bytes);
    m.buffers.clear();
    if (!buffer.data.empty()) m.buffers.push_back(std::move(buffer));
  }

  // ---- serialize in memory: tinygltf writes the JSON (its buffer left empty, so it base64-encodes
  // nothing), then the parts tinygltf 2.7 loses are put back and the buffer is attached by hand.
  std::vector<unsigned char> buffer_bytes;
  if (!m.buffers.empty()) buffer_bytes = std::move(m.buffers[0].data);
  tinygltf::TinyGLTF writer;
  writer.SetImageWriter(&keep_image_uri, nullptr);
  std::ostringstream stream;
  if (!writer.WriteGltfSceneToStream(&m, stream, false, false))
    fail(Exit::internal, out_path + ": tinygltf could not serialize the asset");
  json j = json::parse(stream.str(), nullptr, false);
  if (j.is_discarded()) fail(Exit::internal, out_path + ": tinygltf wrote JSON that does not parse");
  nulls_to_empty_objects(j);
  restore_lost_properties(m, j);
  restore_verbatim(in, source_animation, j);
  replace_root_extensions(options.root_extensions, j);
  if (!m.buffers.empty()) {
    auto& b = j["buffers"][0];
    b["byteLength"] = buffer_bytes.size();
    if (binary)
      b.erase("uri");
    else
      b["uri"] = embed ? "data:application/octet-stream;base64," + base64(buffer_bytes) : percent_encode(bin_name);
  }
  Serialized out;
  out.main = binary ? glb(out_path, j.dump(), buffer_bytes) : j.dump(2) + "\n";
  if (!binary && !embed && !m.buffers.empty()) out.bin.assign(buffer_bytes.begin(), buffer_bytes.end());
  return out;
}

std::vector<std::string> write(const Asset& in, const std::vector<Track>& replacements, const std::string& out_path,
                               const WriteOptions& options, std::string* main) {
  const fs::path out(out_path);
  const std::string ext = output_format(out_path);
  if (ext.empty())
    fail(Exit::usage, out_path + ": the output must end in .gltf or .glb");
  const bool binary = ext == ".glb";
  const bool embed = options.embed && !binary;

  // ---- the files read and the files to write: never one for the other.
  const fs::path in_dir = in.dir.empty() ? fs::path(".") : fs::path(in.dir);
  const fs::path out_dir = out.has_parent_path() ? out.parent_path() : fs::path(".");
  std::vector<fs::path> inputs{fs::path(in.path)};
  for (const std::string& f : in.buffer_files)
    if (!f.empty()) inputs.push_back(f);
  // A GLB holds its images (serialize); a .gltf keeps referencing them, copied beside it when needed.
  const bool copy_images = !binary && !same_file(in_dir.string(), out_dir.string());
  std::vector<std::pair<fs::path, fs::path>> image_copies;  // from, to
  std::set<std::string> image_targets;
  for (std::size_t i = 0; i < in.model.images.size(); ++i) {
    const auto& uri = in.model.images[i].uri;
    if (uri.empty() || is_data_uri(uri)) continue;
    const fs::path rel = fs::path(url_decode(uri)).lexically_normal();
    inputs.push_back(in_dir / rel);
    if (!copy_images || !image_targets.insert(rel.string()).second) continue;
    std::error_code ec;
    if (!fs::is_regular_file(in_dir / rel, ec))
      bad(in.path, "images[" + std::to_string(i) + "].uri", "file not found: " + (in_dir / rel).string());
    image_copies.push_back({in_dir / rel, out_dir / rel});
  }
  const std::string bin_name = out.stem().string() + ".bin";
  const fs::path bin_path = out_dir / bin_name;
  const bool separate_bin = !binary && !embed;
  for (const auto& p : inputs) {
    if (same_file(p.string(), out.string())) fail(Exit::bad_input, out_path + ": refusing to overwrite the input file " + p.string());
    if (separate_bin && same_file(p.string(), bin_path.string()))
      fail(Exit::bad_input, bin_path.string() + ": refusing to overwrite the input file " + p.string());
  }
  for (const auto& [from, to] : image_copies)
    if (same_file(to.string(), out.string()) || (separate_bin && same_file(to.string(), bin_path.string())))
      fail(Exit::bad_input, to.string() + ": an image of the input would overwrite the output");

  Serialized bytes = serialize(in, replacements, out_path, options);

  // ---- claims: nothing another input's write produced is replaced by something else.
  std::vector<std::pair<std::string, OutputClaims::Claim>> claims;
  if (options.claims) {
    const auto canonical = [](const fs::path& p) {
      std::error_code ec;
      const fs::path c = fs::weakly_canonical(fs::absolute(p, ec), ec);
      return ec ? fs::absolute(p).lexically_normal().string() : c.string();
    };
    claims.push_back({canonical(out), {"", in.path}});
    if (!bytes.bin.empty()) claims.push_back({canonical(bin_path), {"", in.path}});
    for (const auto& [from, to] : image_copies) claims.push_back({canonical(to), {canonical(from), in.path}});
    for (const auto& [target, claim] : claims) {
      auto it = options.claims->files.find(target);
      if (it == options.claims->files.end()) continue;
      const auto& prior = it->second;
      if (!claim.source.empty() && claim.source == prior.source) continue;  // the same image copied again
      fail(Exit::io, target + ": written for " + prior.input + (prior.source.empty() ? "" : " (from " + prior.source + ")") +
                         "; " + in.path + " would overwrite it" + (claim.source.empty() ? "" : " with " + claim.source) +
                         ": bake these inputs into different folders");
    }
  }

  // ---- write: images and .bin first, the main file last, so a reader never sees a main file whose
  // resources are missing.
  std::vector<std::string> written{out_path};
  for (const auto& [from, to] : image_copies) {
    if (same_file(from.string(), to.string())) continue;
    std::error_code ec;
    fs::create_directories(to.parent_path(), ec);
    if (ec) fail(Exit::io, to.string() + ": cannot create folder: " + ec.message());
    write_file_atomic(to.string(), read_file(from.string()));
    written.push_back(to.string());
  }
  if (!bytes.bin.empty()) {
    write_file_atomic(bin_path.string(), bytes.bin);
    written.push_back(bin_path.string());
  }
  write_file_atomic(out_path, bytes.main);
  if (options.claims)
    for (auto& [target, claim] : claims) options.claims->files.emplace(target, std::move(claim));
  if (main) *main = std::move(bytes.main);
  return written;
}

}  // namespace pinnbake::gltf
