// One-property mutations of a glTF file, for the input checks (src/gltf/schema.h): each mutation breaks
// one rule of the glTF 2.0 schema in one property of the first object of its kind (a wrong type, a
// fraction, a value below the minimum, a value outside the enum, a wrong array length, a required
// property removed), so that pinnbake must refuse it with exit 2 and a message naming the object and the
// property - or, for objects pinnbake passes through unread (materials, texture samplers), either refuse
// it so or write an output with no validator error the mutated input did not have.
// Used by tools/gen_mutations.cpp (the fuzzer's seeds) and tests/tools/cli_mutations_test.cpp.
// Self-contained files: a .gltf's external buffers become data: URIs (images stay beside it), a .glb
// keeps its BIN chunk.
#pragma once

#include <nlohmann/json.hpp>

#include <cctype>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "diag/html.h"

namespace pinnbake::mutations {

struct Mutation {
  std::string name;     // "accessors[0].byteOffset = -4"
  std::string expect;   // what the message names: "accessors[0].byteOffset" or "accessors[0]: property 'count'"
  bool passthrough = false;  // an object pinnbake passes through unread: a bake may also succeed
  nlohmann::json doc;
};

// How a property is made invalid.
enum class Kind {
  index,          // "1", -1, 1.5
  unsigned_int,   // "12", -4, 1.5 (minimum 0)
  positive_int,   // "12", 0, 1.5 (minimum 1)
  enum_int,       // `bad`, 5126.5, "5126"
  boolean,        // "yes"
  string,         // 5
  string_enum,    // `bad`, 5
  vec,            // `size` numbers: one fewer, a string entry, not an array
  numbers,        // at least one number: empty, a string entry
  index_list,     // at least one index: empty, a negative entry, not an array
  number,         // "0.5", -1
  positive_number,  // "0.5", 0 (exclusive minimum 0)
  object,         // 5
};

struct Property {
  const char* path;  // below the object: "byteOffset", "sparse.count", "channels[0].target.node"
  Kind kind;
  bool required = false;
  nlohmann::json bad = nullptr;  // enum_int, string_enum: a value outside the enum
  std::size_t size = 0;          // vec
};

struct ObjectKind {
  const char* array;  // root array
  bool passthrough;
  std::vector<Property> properties;
};

inline const std::vector<ObjectKind>& kinds() {
  using K = Kind;
  static const std::vector<ObjectKind> k = {
      {"accessors", false,
       {{"bufferView", K::index},
        {"byteOffset", K::unsigned_int},
        {"componentType", K::enum_int, true, 5127},
        {"normalized", K::boolean},
        {"count", K::positive_int, true},
        {"type", K::string_enum, true, "VEC5"},
        {"max", K::numbers},
        {"min", K::numbers},
        {"name", K::string},
        {"extensions", K::object},
        {"sparse", K::object},
        {"sparse.count", K::positive_int, true},
        {"sparse.indices", K::object, true},
        {"sparse.indices.bufferView", K::index, true},
        {"sparse.indices.byteOffset", K::unsigned_int},
        {"sparse.indices.componentType", K::enum_int, true, 5126},
        {"sparse.values", K::object, true},
        {"sparse.values.bufferView", K::index, true},
        {"sparse.values.byteOffset", K::unsigned_int}}},
      {"bufferViews", false,
       {{"buffer", K::index, true},
        {"byteOffset", K::unsigned_int},
        {"byteLength", K::positive_int, true},
        {"byteStride", K::enum_int, false, 6},
        {"target", K::enum_int, false, 34964},
        {"name", K::string}}},
      {"buffers", false, {{"byteLength", K::positive_int, true}, {"uri", K::string}, {"name", K::string}}},
      {"animations", false,
       {{"channels", K::object, true},
        {"channels[0].sampler", K::index, true},
        {"channels[0].target", K::object, true},
        {"channels[0].target.node", K::index},
        {"channels[0].target.path", K::string, true},
        {"samplers", K::object, true},
        {"samplers[0].input", K::index, true},
        {"samplers[0].output", K::index, true},
        {"samplers[0].interpolation", K::string},
        {"name", K::string}}},
      {"nodes", false,
       {{"children", K::index_list},
        {"mesh", K::index},
        {"skin", K::index},
        {"camera", K::index},
        {"translation", K::vec, false, nullptr, 3},
        {"rotation", K::vec, false, nullptr, 4},
        {"scale", K::vec, false, nullptr, 3},
        {"name", K::string},
        {"extensions", K::object}}},
      {"skins", false, {{"joints", K::index_list, true}, {"inverseBindMatrices", K::index}, {"skeleton", K::index}}},
      {"meshes", false,
       {{"primitives", K::object, true},
        {"primitives[0].attributes", K::object, true},
        {"primitives[0].attributes.POSITION", K::index},
        {"primitives[0].indices", K::index},
        {"primitives[0].material", K::index},
        {"primitives[0].mode", K::enum_int, false, 7},
        {"weights", K::numbers},
        {"name", K::string}}},
      {"scenes", false, {{"nodes", K::index_list}, {"name", K::string}}},
      {"images", false, {{"uri", K::string}, {"mimeType", K::string}, {"name", K::string}}},
      {"textures", false, {{"sampler", K::index}, {"source", K::index}, {"name", K::string}}},
      {"materials", true,
       {{"alphaMode", K::string_enum, false, "SOMETIMES"},
        {"alphaCutoff", K::number},
        {"doubleSided", K::boolean},
        {"emissiveFactor", K::vec, false, nullptr, 3},
        {"pbrMetallicRoughness.baseColorFactor", K::vec, false, nullptr, 4},
        {"pbrMetallicRoughness.metallicFactor", K::number},
        {"name", K::string}}},
      {"cameras", false,
       {{"type", K::string_enum, true, "fisheye"},
        {"perspective", K::object},
        {"perspective.yfov", K::positive_number, true},
        {"perspective.znear", K::positive_number, true},
        {"perspective.aspectRatio", K::positive_number},
        {"perspective.zfar", K::positive_number},
        {"orthographic.xmag", K::number, true},
        {"orthographic.zfar", K::positive_number, true},
        {"name", K::string}}},
      {"samplers", true, {{"magFilter", K::enum_int, false, 9999}, {"wrapS", K::enum_int, false, 1}, {"name", K::string}}},
  };
  return k;
}

// "channels[0].target.node" -> {"channels", 0, "target", "node"} as JSON pointer tokens.
inline std::vector<std::string> tokens(const std::string& path) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : path) {
    if (c == '.' || c == '[' || c == ']') {
      if (!cur.empty()) out.push_back(cur), cur.clear();
    } else {
      cur += c;
    }
  }
  if (!cur.empty()) out.push_back(cur);
  return out;
}

// The values that break `p`'s rules, each with what it breaks.
inline std::vector<std::pair<std::string, nlohmann::json>> bad_values(const Property& p, const nlohmann::json& current) {
  using nlohmann::json;
  switch (p.kind) {
    case Kind::index: return {{"type", "1"}, {"negative", -1}, {"fraction", 1.5}};
    case Kind::unsigned_int: return {{"type", "12"}, {"negative", -4}, {"fraction", 1.5}};
    case Kind::positive_int: return {{"type", "12"}, {"minimum", 0}, {"negative", -8}};
    case Kind::enum_int: return {{"enum", p.bad}, {"fraction", 5126.5}, {"type", "5126"}};
    case Kind::boolean: return {{"type", "yes"}};
    case Kind::string: return {{"type", 5}};
    case Kind::string_enum: return {{"enum", p.bad}, {"type", 5}};
    case Kind::vec: {
      json shorter = json::array(), text = json::array();
      for (std::size_t i = 0; i < p.size; ++i) text.push_back(i == 0 ? json("x") : json(0.0));
      for (std::size_t i = 0; i + 1 < p.size; ++i) shorter.push_back(0.0);
      return {{"length", shorter}, {"entry type", text}, {"type", 5}};
    }
    case Kind::numbers: {
      json text = current.is_array() && !current.empty() ? current : json::array({0.0});
      text[0] = "x";
      return {{"empty", json::array()}, {"entry type", text}};
    }
    case Kind::index_list: {
      json negative = current.is_array() && !current.empty() ? current : json::array({0});
      negative[0] = -1;
      return {{"empty", json::array()}, {"entry", negative}, {"type", 5}};
    }
    case Kind::number: return {{"type", "0.5"}, {"negative", -1.0}};
    case Kind::positive_number: return {{"type", "0.5"}, {"minimum", 0.0}};
    case Kind::object: return {{"type", 5}};
  }
  return {};
}

// Every mutation of `doc`: per object kind present in the file, per property and rule, one document.
inline std::vector<Mutation> of(const nlohmann::json& doc) {
  using nlohmann::json;
  std::vector<Mutation> out;
  for (const ObjectKind& k : kinds()) {
    if (!doc.contains(k.array) || !doc[k.array].is_array() || doc[k.array].empty()) continue;
    for (const Property& p : k.properties) {
      std::vector<std::string> t = tokens(p.path);
      const std::string key = t.back();
      // The first object whose parent of the property exists as an object (a sparse accessor's sparse, a
      // perspective camera's perspective).
      json::json_pointer parent;
      std::string owner;
      for (std::size_t o = 0; o < doc[k.array].size() && owner.empty(); ++o) {
        json::json_pointer ptr("/" + std::string(k.array) + "/" + std::to_string(o));
        for (std::size_t i = 0; i + 1 < t.size(); ++i) ptr /= t[i];
        if (!doc.contains(ptr) || !doc[ptr].is_object()) continue;
        parent = ptr;
        owner = std::string(k.array) + "[" + std::to_string(o) + "]";
        for (std::size_t i = 0; i + 1 < t.size(); ++i)
          owner += std::isdigit(static_cast<unsigned char>(t[i][0])) ? "[" + t[i] + "]" : "." + t[i];
      }
      if (owner.empty()) continue;
      const json current = doc[parent].contains(key) ? doc[parent][key] : json();
      for (const auto& [rule, value] : bad_values(p, current)) {
        Mutation m{owner + "." + key + " = " + value.dump() + " (" + rule + ")", owner + "." + key, k.passthrough, doc};
        m.doc[parent][key] = value;
        out.push_back(std::move(m));
      }
      if (p.required && doc[parent].contains(key)) {
        Mutation m{owner + "." + key + " removed", owner + ": property '" + key + "'", k.passthrough, doc};
        m.doc[parent].erase(key);
        out.push_back(std::move(m));
      }
    }
  }
  return out;
}

// A file as a self-contained document: the glTF JSON (a .gltf's external buffers inlined as data: URIs)
// and, for a .glb, its BIN chunk (empty when it has none).
struct Source {
  nlohmann::json doc;
  std::string bin_chunk;
  bool glb = false;
};

inline std::string read_file(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

inline std::uint32_t u32(const std::string& b, std::size_t at) {
  std::uint32_t v = 0;
  std::memcpy(&v, b.data() + at, 4);  // GLB is little-endian, as the machines this runs on
  return v;
}

inline Source read_source(const std::filesystem::path& file) {
  Source s;
  const std::string bytes = read_file(file);
  if (bytes.size() >= 20 && bytes.compare(0, 4, "glTF") == 0) {
    s.glb = true;
    const std::uint32_t json_length = u32(bytes, 12);
    s.doc = nlohmann::json::parse(bytes.substr(20, json_length));
    if (bytes.size() > 20 + json_length + 8) s.bin_chunk = bytes.substr(20 + json_length + 8, u32(bytes, 20 + json_length));
    return s;
  }
  s.doc = nlohmann::json::parse(bytes);
  if (s.doc.contains("buffers"))
    for (auto& b : s.doc["buffers"])
      if (b.contains("uri") && b["uri"].is_string() && b["uri"].get<std::string>().rfind("data:", 0) != 0)
        b["uri"] = "data:application/octet-stream;base64," + diag::base64(read_file(file.parent_path() / b["uri"].get<std::string>()));
  return s;
}

// The bytes of `doc` in the source's form: JSON text, or a GLB with the source's BIN chunk.
inline std::string bytes(const Source& s, const nlohmann::json& doc) {
  std::string text = doc.dump();
  if (!s.glb) return text;
  while (text.size() % 4) text += ' ';
  std::string out = "glTF";
  const auto put = [&](std::uint32_t v) { out.append(reinterpret_cast<const char*>(&v), 4); };
  const std::size_t total = 12 + 8 + text.size() + (s.bin_chunk.empty() ? 0 : 8 + s.bin_chunk.size());
  put(2), put(static_cast<std::uint32_t>(total));
  put(static_cast<std::uint32_t>(text.size())), put(0x4E4F534A), out += text;
  if (!s.bin_chunk.empty()) put(static_cast<std::uint32_t>(s.bin_chunk.size())), put(0x004E4942), out += s.bin_chunk;
  return out;
}

}  // namespace pinnbake::mutations
