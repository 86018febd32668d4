#include "gltf/schema.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdint>
#include <initializer_list>
#include <limits>
#include <string>
#include <string_view>

#include "gltf/load.h"

// The glTF 2.0 JSON schema (specification 2.0.1, schema/*.schema.json) as a flat list of checks, one
// property and one reason each. Choices:
//  - "integer" is a JSON number written without fraction or exponent (5126.0 is not one), as the
//    Khronos validator reads it; "number" is any finite JSON number.
//  - Index properties are the loader's (check_indices in load.cpp runs first and has the same wording);
//    here only their type and range are repeated so that these checks stand alone.
//  - Values tinygltf narrows to int (sparse count and byte offsets) are also bounded above by kMaxIndex.
//  - anyOf "enum or any string" (animation path, interpolation, image mimeType) is just "string": an
//    unknown value is validate()'s to judge.
//  - Objects pinnbake passes through without reading are not judged; only what makes tinygltf 2.7 fail
//    outright is, so that its own message (which names no object) is never what the user reads.

namespace pinnbake::gltf {

namespace {

using nlohmann::json;

// A value as an error message shows it: short scalars as JSON, anything else by its kind.
std::string describe(const json& v) {
  if (v.is_object()) return "an object";
  if (v.is_array()) return "an array";
  if (v.is_number_float() && !std::isfinite(v.get<double>())) return "a number out of range";
  if (v.is_string() && v.get_ref<const std::string&>().size() > 32)
    return "a string of " + std::to_string(v.get_ref<const std::string&>().size()) + " bytes";
  return v.dump();
}

std::string list_of(std::initializer_list<std::int64_t> values) {
  std::string s;
  for (std::int64_t v : values) s += (s.empty() ? "" : ", ") + std::to_string(v);
  return s;
}
std::string list_of(std::initializer_list<const char*> values) {
  std::string s;
  for (const char* v : values) s += (s.empty() ? "\"" : ", \"") + std::string(v) + "\"";
  return s;
}

std::string shortest(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

std::string item(const std::string& where, std::size_t i) { return where + "[" + std::to_string(i) + "]"; }
std::string at(const std::string& where, const char* key) { return where.empty() ? key : where + "." + key; }

// A JSON integer as unsigned, when it is one and not negative (parsed JSON holds such values as unsigned,
// built JSON as signed).
bool non_negative(const json& v, std::uint64_t* out) {
  if (v.is_number_unsigned()) return *out = v.get<std::uint64_t>(), true;
  if (v.is_number_integer() && v.get<std::int64_t>() >= 0) return *out = static_cast<std::uint64_t>(v.get<std::int64_t>()), true;
  return false;
}

// Where a value is, as a finding names it: `base`, `base.key` or `base.key[index]`, built only when a
// finding needs it (most values pass, and the checks must cost little beside the JSON parse).
struct Where {
  Where(const std::string& b) : base(b) {}  // NOLINT: any built path is a Where
  Where(const std::string& b, std::string_view k, std::size_t i = npos) : base(b), key(k), index(i) {}
  std::string str() const {
    std::string s = key.empty() ? base : base.empty() ? std::string(key) : base + "." + std::string(key);
    return index == npos ? s : s + "[" + std::to_string(index) + "]";
  }
  static constexpr std::size_t npos = static_cast<std::size_t>(-1);
  const std::string& base;
  std::string_view key;
  std::size_t index = npos;
};

const std::string kRoot;  // the document's own properties: "scene", not ".scene"

constexpr std::int64_t kNoMax = std::numeric_limits<std::int64_t>::max();
constexpr std::int64_t kIntMax = static_cast<std::int64_t>(kMaxIndex);

struct Schema {
  std::vector<Finding> out;

  void add(const Where& where, std::string reason) { out.push_back({where.str(), std::move(reason)}); }

  // The member `key` of object `o` (at `where`), or null; a missing required one is a finding.
  const json* get(const json& o, const std::string& where, const char* key, bool required = false) {
    auto it = o.find(key);
    if (it != o.end()) return &*it;
    if (required) add(where, std::string("property '") + key + "' must be defined");
    return nullptr;
  }

  // Type checks of a value at `w`: true when it has the type, else a finding.
  bool is_integer(const json& v, const Where& w) {
    if (v.is_number_integer()) return true;
    add(w, describe(v) + " is not an integer");
    return false;
  }
  bool is_number(const json& v, const Where& w) {
    if (v.is_number() && std::isfinite(v.get<double>())) return true;
    add(w, describe(v) + " is not a number");
    return false;
  }
  bool is_string(const json& v, const Where& w) {
    if (v.is_string()) return true;
    add(w, describe(v) + " is not a string");
    return false;
  }
  bool is_object(const json& v, const Where& w) {
    if (v.is_object()) return true;
    add(w, describe(v) + " is not an object");
    return false;
  }
  bool is_array(const json& v, const Where& w) {
    if (v.is_array()) return true;
    add(w, describe(v) + " is not an array");
    return false;
  }
  // An array of at least one entry.
  bool is_list(const json& v, const Where& w) {
    if (!is_array(v, w)) return false;
    if (!v.empty()) return true;
    add(w, "empty array");
    return false;
  }

  // An integer in [min, max]: "is negative" below 0, "is less than 1" for a minimum of 1.
  void integer(const json& v, const Where& w, std::int64_t min, std::int64_t max = kNoMax) {
    if (!is_integer(v, w)) return;
    if (v.is_number_unsigned() ? v.get<std::uint64_t>() > static_cast<std::uint64_t>(max) : v.get<std::int64_t>() > max) {
      add(w, v.dump() + " exceeds " + std::to_string(max));
    } else if (v.is_number_unsigned() ? v.get<std::uint64_t>() < static_cast<std::uint64_t>(std::max<std::int64_t>(min, 0))
                                      : v.get<std::int64_t>() < min) {
      add(w, v.dump() + (min == 0 ? " is negative" : " is less than " + std::to_string(min)));
    }
  }
  void integer(const json& o, const std::string& where, const char* key, std::int64_t min, bool required = false,
               std::int64_t max = kNoMax) {
    if (const json* v = get(o, where, key, required)) integer(*v, Where{where, key}, min, max);
  }
  void index(const json& v, const Where& w) {
    if (!v.is_number_integer()) {
      add(w, describe(v) + " is not an index (a non-negative integer)");
    } else if (std::uint64_t u = 0; !non_negative(v, &u) || u > kMaxIndex) {
      add(w, "index " + v.dump() + " is out of range [0, " + std::to_string(kMaxIndex) + "]");
    }
  }
  void index(const json& o, const std::string& where, const char* key, bool required = false) {
    if (const json* v = get(o, where, key, required)) index(*v, Where{where, key});
  }
  void int_enum(const json& o, const std::string& where, const char* key, std::initializer_list<std::int64_t> values,
                bool required = false) {
    const json* v = get(o, where, key, required);
    if (!v || !is_integer(*v, Where{where, key})) return;
    std::uint64_t u = 0;
    for (std::int64_t e : values)
      if (non_negative(*v, &u) && u == static_cast<std::uint64_t>(e)) return;
    add(Where{where, key}, v->dump() + " is not one of " + list_of(values));
  }
  void string(const json& o, const std::string& where, const char* key, bool required = false) {
    if (const json* v = get(o, where, key, required)) is_string(*v, Where{where, key});
  }
  void string_enum(const json& o, const std::string& where, const char* key, std::initializer_list<const char*> values,
                   bool required = false) {
    const json* v = get(o, where, key, required);
    if (!v || !is_string(*v, Where{where, key})) return;
    for (const char* e : values)
      if (v->get_ref<const std::string&>() == e) return;
    add(Where{where, key}, describe(*v) + " is not one of " + list_of(values));
  }
  // A number, at least `min`.
  void number(const json& o, const std::string& where, const char* key, bool required = false, double min = -INFINITY) {
    const json* v = get(o, where, key, required);
    if (v && is_number(*v, Where{where, key}) && v->get<double>() < min)
      add(Where{where, key}, v->dump() + (min == 0 ? " is negative" : " is less than " + shortest(min)));
  }
  // A number above 0 (exclusiveMinimum 0).
  void positive(const json& o, const std::string& where, const char* key, bool required = false) {
    const json* v = get(o, where, key, required);
    if (v && is_number(*v, Where{where, key}) && v->get<double>() <= 0) add(Where{where, key}, v->dump() + " is not greater than 0");
  }
  void boolean(const json& o, const std::string& where, const char* key) {
    if (const json* v = get(o, where, key); v && !v->is_boolean()) add(Where{where, key}, describe(*v) + " is not a boolean");
  }
  // An array of numbers, `size` of them (0: at least one), each in [lo, hi].
  void numbers(const json& o, const std::string& where, const char* key, std::size_t size, double lo = -INFINITY,
               double hi = INFINITY) {
    const json* v = get(o, where, key);
    if (!v || !is_list(*v, Where{where, key})) return;
    if (size != 0 && v->size() != size) {
      add(Where{where, key}, std::to_string(v->size()) + " entries, not " + std::to_string(size));
      return;
    }
    for (std::size_t i = 0; i < v->size(); ++i)
      if (is_number((*v)[i], Where{where, key, i}) && ((*v)[i].get<double>() < lo || (*v)[i].get<double>() > hi))
        add(Where{where, key, i}, (*v)[i].dump() + " is outside [" + shortest(lo) + ", " + shortest(hi) + "]");
  }
  // 1 to `max` numbers.
  void bounds(const json& o, const std::string& where, const char* key, std::size_t max) {
    const json* v = get(o, where, key);
    if (!v || !is_list(*v, Where{where, key})) return;
    if (v->size() > max) add(Where{where, key}, std::to_string(v->size()) + " entries, more than " + std::to_string(max));
    for (std::size_t i = 0; i < v->size(); ++i) is_number((*v)[i], Where{where, key, i});
  }
  void indices(const json& o, const std::string& where, const char* key, bool required = false) {
    const json* v = get(o, where, key, required);
    if (!v || !is_list(*v, Where{where, key})) return;
    for (std::size_t i = 0; i < v->size(); ++i) index((*v)[i], Where{where, key, i});
  }
  // `extensions`: an object whose every value is an object (an extension's own contents are not judged).
  void extensions(const json& o, const std::string& where) {
    const json* v = get(o, where, "extensions");
    if (!v || !is_object(*v, Where{where, "extensions"})) return;
    const std::string w = at(where, "extensions");
    for (const auto& [name, e] : v->items()) is_object(e, Where{w, name});
  }
  // name and extensions, which every glTF object may have.
  void common(const json& o, const std::string& where) {
    string(o, where, "name");
    extensions(o, where);
  }

  // Each entry of the root array `key`: an object (tinygltf fails on anything else), then `check`ed;
  // `judged` arrays must also hold at least one entry.
  template <typename F>
  void each(const json& doc, const char* key, bool judged, F&& check) {
    const json* arr = get(doc, "", key);
    if (!arr) return;
    if (!judged) {
      if (!arr->is_array()) return;  // tinygltf skips it and the writer leaves it out
    } else if (!is_list(*arr, Where{kRoot, key})) {
      return;
    }
    for (std::size_t i = 0; i < arr->size(); ++i)
      if (const std::string wi = item(key, i); is_object((*arr)[i], wi)) check((*arr)[i], wi);
  }
  template <typename F>
  void each_in(const json& o, const std::string& where, const char* key, bool required, F&& check) {
    const json* arr = get(o, where, key, required);
    if (!arr || !is_list(*arr, Where{where, key})) return;
    const std::string w = at(where, key);
    for (std::size_t i = 0; i < arr->size(); ++i)
      if (const std::string wi = item(w, i); is_object((*arr)[i], wi)) check((*arr)[i], wi);
  }

  void accessor(const json& a, const std::string& w) {
    index(a, w, "bufferView");
    integer(a, w, "byteOffset", 0);
    if (a.contains("byteOffset") && !a.contains("bufferView")) add(Where{w, "byteOffset"}, "defined without bufferView");
    int_enum(a, w, "componentType", {5120, 5121, 5122, 5123, 5125, 5126}, true);
    boolean(a, w, "normalized");
    integer(a, w, "count", 1, true);
    string_enum(a, w, "type", {"SCALAR", "VEC2", "VEC3", "VEC4", "MAT2", "MAT3", "MAT4"}, true);
    bounds(a, w, "max", 16);
    bounds(a, w, "min", 16);
    if (const json* s = get(a, w, "sparse"); s && is_object(*s, Where{w, "sparse"})) sparse(*s, at(w, "sparse"));
    common(a, w);
  }
  void sparse(const json& s, const std::string& w) {
    integer(s, w, "count", 1, true, kIntMax);
    if (const json* i = get(s, w, "indices", true); i && is_object(*i, Where{w, "indices"})) {
      const std::string wi = at(w, "indices");
      index(*i, wi, "bufferView", true);
      integer(*i, wi, "byteOffset", 0, false, kIntMax);
      int_enum(*i, wi, "componentType", {5121, 5123, 5125}, true);
      extensions(*i, wi);
    }
    if (const json* v = get(s, w, "values", true); v && is_object(*v, Where{w, "values"})) {
      const std::string wv = at(w, "values");
      index(*v, wv, "bufferView", true);
      integer(*v, wv, "byteOffset", 0, false, kIntMax);
      extensions(*v, wv);
    }
    extensions(s, w);
  }
  void buffer_view(const json& v, const std::string& w) {
    index(v, w, "buffer", true);
    integer(v, w, "byteOffset", 0);
    integer(v, w, "byteLength", 1, true);
    if (const json* s = get(v, w, "byteStride"); s && is_integer(*s, Where{w, "byteStride"})) {
      if (std::uint64_t u = 0; non_negative(*s, &u) && u >= 4 && u <= 252) {
        if (u % 4 != 0) add(Where{w, "byteStride"}, s->dump() + " is not a multiple of 4");
      } else {
        add(Where{w, "byteStride"}, s->dump() + " is outside [4, 252]");
      }
    }
    int_enum(v, w, "target", {34962, 34963});
    common(v, w);
  }
  void buffer(const json& b, const std::string& w) {
    string(b, w, "uri");
    integer(b, w, "byteLength", 1, true);
    common(b, w);
    const json* uri = get(b, w, "uri");
    const json* length = get(b, w, "byteLength");
    if (!uri || !uri->is_string() || uri->get_ref<const std::string&>().rfind("data:", 0) != 0) return;
    const std::string& u = uri->get_ref<const std::string&>();
    std::size_t bytes = 0;
    if (!data_uri_bytes(u, {"application/octet-stream", "application/gltf-buffer"}, &bytes)) {
      add(Where{w, "uri"}, "not a base64 data: URI of type application/octet-stream or application/gltf-buffer");
    } else if (std::uint64_t n = 0; length && non_negative(*length, &n) && n > 0 && n != bytes) {
      add(Where{w, "byteLength"}, length->dump() + " is not the " + std::to_string(bytes) + " bytes of its data: URI");
    }
  }
  // The bytes a base64 data: URI of one of `types` decodes to (tinygltf's decoder: it reads up to the first
  // character outside the alphabet); false for another type, a bad character or no data.
  static bool data_uri_bytes(const std::string& u, std::initializer_list<const char*> types, std::size_t* bytes) {
    std::size_t start = std::string::npos;
    for (const char* t : types)
      if (const std::string h = std::string("data:") + t + ";base64,"; u.rfind(h, 0) == 0) start = h.size();
    if (start == std::string::npos) return false;
    const auto b64 = [](unsigned char c) { return std::isalnum(c) || c == '+' || c == '/'; };
    std::size_t n = start;
    while (n < u.size() && b64(static_cast<unsigned char>(u[n]))) ++n;
    std::size_t end = n;
    while (end < u.size() && end - n < 2 && u[end] == '=') ++end;
    if (end != u.size()) return false;
    n -= start;
    *bytes = n / 4 * 3 + (n % 4 == 2 ? 1 : n % 4 == 3 ? 2 : 0);
    return *bytes > 0;
  }
  void animation(const json& a, const std::string& w) {
    each_in(a, w, "channels", true, [&](const json& c, const std::string& wc) {
      index(c, wc, "sampler", true);
      if (const json* t = get(c, wc, "target", true); t && is_object(*t, Where{wc, "target"})) {
        const std::string wt = at(wc, "target");
        index(*t, wt, "node");
        string(*t, wt, "path", true);
        extensions(*t, wt);
      }
      extensions(c, wc);
    });
    each_in(a, w, "samplers", true, [&](const json& s, const std::string& ws) {
      index(s, ws, "input", true);
      string(s, ws, "interpolation");
      index(s, ws, "output", true);
      extensions(s, ws);
    });
    common(a, w);
  }
  void node(const json& n, const std::string& w) {
    index(n, w, "camera");
    indices(n, w, "children");
    index(n, w, "skin");
    numbers(n, w, "matrix", 16);
    index(n, w, "mesh");
    numbers(n, w, "rotation", 4, -1, 1);
    numbers(n, w, "scale", 3);
    numbers(n, w, "translation", 3);
    numbers(n, w, "weights", 0);
    if (n.contains("matrix"))
      for (const char* trs : {"translation", "rotation", "scale"})
        if (n.contains(trs)) add(Where{w, "matrix"}, std::string("defined together with ") + trs);
    if (n.contains("weights") && !n.contains("mesh")) add(Where{w, "weights"}, "defined without mesh");
    common(n, w);
  }
  void skin(const json& s, const std::string& w) {
    index(s, w, "inverseBindMatrices");
    index(s, w, "skeleton");
    indices(s, w, "joints", true);
    common(s, w);
  }
  void mesh(const json& m, const std::string& w, const json* accessors) {
    each_in(m, w, "primitives", true, [&](const json& p, const std::string& wp) {
      if (const json* attrs = get(p, wp, "attributes", true); attrs && is_object(*attrs, Where{wp, "attributes"})) {
        if (attrs->empty()) add(Where{wp, "attributes"}, "empty object");
        const std::string wa = at(wp, "attributes");
        for (const auto& [name, a] : attrs->items()) index(a, Where{wa, name});
      }
      index(p, wp, "indices");
      index(p, wp, "material");
      int_enum(p, wp, "mode", {0, 1, 2, 3, 4, 5, 6});
      each_in(p, wp, "targets", false, [&](const json& t, const std::string& wt) {
        for (const auto& [name, a] : t.items()) index(a, Where{wt, name});
      });
      extensions(p, wp);
      // tinygltf follows indices while it parses, and fails without a name on what it cannot follow.
      const json* ix = get(p, wp, "indices");
      std::uint64_t a = 0;
      if (!ix || !non_negative(*ix, &a)) return;
      const std::size_t n = accessors && accessors->is_array() ? accessors->size() : 0;
      if (a >= n) {
        add(Where{wp, "indices"}, "unresolved reference " + ix->dump() + " (" + std::to_string(n) + " accessors)");
      } else if (!(*accessors)[a].contains("bufferView")) {
        add(Where{wp, "indices"}, "accessors[" + ix->dump() + "] has no bufferView");
      }
    });
    numbers(m, w, "weights", 0);
    common(m, w);
  }
  void scene(const json& s, const std::string& w) {
    indices(s, w, "nodes");
    common(s, w);
  }
  void image(const json& i, const std::string& w) {
    string(i, w, "uri");
    string(i, w, "mimeType");
    index(i, w, "bufferView");
    const bool uri = i.contains("uri"), view = i.contains("bufferView");
    if (uri && view) add(w, "both uri and bufferView defined");
    if (!uri && !view) add(w, "neither uri nor bufferView defined");
    if (view && !i.contains("mimeType")) add(w, "property 'mimeType' must be defined with bufferView");
    const json* u = get(i, w, "uri");
    std::size_t bytes = 0;
    if (u && u->is_string() && u->get_ref<const std::string&>().rfind("data:", 0) == 0 &&
        !data_uri_bytes(u->get_ref<const std::string&>(),
                        {"image/png", "image/jpeg", "image/bmp", "image/gif", "application/octet-stream"}, &bytes))
      add(Where{w, "uri"}, "not a base64 data: URI of type image/png, image/jpeg, image/bmp, image/gif or "
                        "application/octet-stream");
    common(i, w);
  }
  void texture(const json& t, const std::string& w) {
    index(t, w, "sampler");
    index(t, w, "source");
    common(t, w);
  }

  // Passed through unread: only what tinygltf 2.7 refuses to parse.
  void material(const json& m, const std::string& w) {
    const auto length = [&](const json& o, const std::string& wo, const char* key, std::size_t size) {
      const json* v = get(o, wo, key);
      if (v && v->is_array() && v->size() != size &&
          std::all_of(v->begin(), v->end(), [](const json& x) { return x.is_number(); }))
        add(Where{wo, key}, std::to_string(v->size()) + " entries, not " + std::to_string(size));
    };
    length(m, w, "emissiveFactor", 3);
    if (const json* pbr = get(m, w, "pbrMetallicRoughness"); pbr && pbr->is_object())
      length(*pbr, at(w, "pbrMetallicRoughness"), "baseColorFactor", 4);
  }
  // tinygltf writes a camera back from its own fields (an invalid value as its default), so it is judged.
  void camera(const json& c, const std::string& w) {
    string_enum(c, w, "type", {"perspective", "orthographic"}, true);
    if (c.contains("perspective") && c.contains("orthographic")) add(w, "both perspective and orthographic defined");
    const json* type = get(c, w, "type");
    for (const char* t : {"perspective", "orthographic"}) {
      const bool required = type && type->is_string() && type->get_ref<const std::string&>() == t;
      const json* p = get(c, w, t, required);
      if (!p || !is_object(*p, Where{w, t})) continue;
      const std::string wp = at(w, t);
      if (t == std::string("perspective")) {
        positive(*p, wp, "aspectRatio");
        positive(*p, wp, "yfov", true);
        positive(*p, wp, "zfar");
        positive(*p, wp, "znear", true);
      } else {
        number(*p, wp, "xmag", true);
        number(*p, wp, "ymag", true);
        positive(*p, wp, "zfar", true);
        number(*p, wp, "znear", true, 0);
      }
      extensions(*p, wp);
    }
    common(c, w);
  }
  void lights(const json& doc) {
    const json* ext = get(doc, "", "extensions");
    const json* khr = ext && ext->is_object() ? get(*ext, "extensions", "KHR_lights_punctual") : nullptr;
    const json* lights = khr && khr->is_object() ? get(*khr, "", "lights") : nullptr;
    if (!lights || !lights->is_array()) return;
    for (std::size_t i = 0; i < lights->size(); ++i) {
      const std::string w = item("extensions.KHR_lights_punctual.lights", i);
      const json& l = (*lights)[i];
      if (!is_object(l, w)) continue;
      const json* type = get(l, w, "type", true);
      if (type && is_string(*type, Where{w, "type"}) && type->get_ref<const std::string&>() == "spot")
        if (const json* spot = get(l, w, "spot", true)) is_object(*spot, Where{w, "spot"});
    }
  }

  void document(const json& doc) {
    for (const char* list : {"extensionsUsed", "extensionsRequired"})
      if (const json* v = get(doc, kRoot, list); v && is_list(*v, Where{kRoot, list}))
        for (std::size_t i = 0; i < v->size(); ++i) is_string((*v)[i], Where{kRoot, list, i});
    index(doc, "", "scene");
    extensions(doc, "");
    const json* accessors = get(doc, "", "accessors");
    each(doc, "accessors", true, [&](const json& o, const std::string& w) { accessor(o, w); });
    each(doc, "bufferViews", true, [&](const json& o, const std::string& w) { buffer_view(o, w); });
    each(doc, "buffers", true, [&](const json& o, const std::string& w) { buffer(o, w); });
    each(doc, "animations", true, [&](const json& o, const std::string& w) { animation(o, w); });
    each(doc, "nodes", true, [&](const json& o, const std::string& w) { node(o, w); });
    each(doc, "skins", true, [&](const json& o, const std::string& w) { skin(o, w); });
    each(doc, "meshes", true, [&](const json& o, const std::string& w) { mesh(o, w, accessors); });
    each(doc, "scenes", true, [&](const json& o, const std::string& w) { scene(o, w); });
    each(doc, "images", true, [&](const json& o, const std::string& w) { image(o, w); });
    each(doc, "textures", true, [&](const json& o, const std::string& w) { texture(o, w); });
    each(doc, "materials", false, [&](const json& o, const std::string& w) { material(o, w); });
    each(doc, "cameras", true, [&](const json& o, const std::string& w) { camera(o, w); });
    each(doc, "samplers", false, [](const json&, const std::string&) {});
    lights(doc);
  }
};

}  // namespace

std::vector<Finding> check_schema(const nlohmann::json& doc) {
  Schema s;
  if (doc.is_object()) s.document(doc);
  return std::move(s.out);
}

}  // namespace pinnbake::gltf
