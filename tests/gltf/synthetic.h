// Builds small glTF files for the gltf tests: JSON with nlohmann, binary data appended by hand, written
// as .gltf with a data: URI, .gltf with a sibling .bin, or .glb. Independent of the code under test.
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace pinnbake::test {

inline std::string base64(const std::string& bytes) {
  static const char* abc = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  std::size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const std::uint32_t v = std::uint32_t(std::uint8_t(bytes[i])) << 16 | std::uint32_t(std::uint8_t(bytes[i + 1])) << 8 |
                            std::uint8_t(bytes[i + 2]);
    out += abc[v >> 18 & 63], out += abc[v >> 12 & 63], out += abc[v >> 6 & 63], out += abc[v & 63];
  }
  if (i + 1 == bytes.size()) {
    const std::uint32_t v = std::uint32_t(std::uint8_t(bytes[i])) << 16;
    out += abc[v >> 18 & 63], out += abc[v >> 12 & 63], out += "==";
  } else if (i + 2 == bytes.size()) {
    const std::uint32_t v = std::uint32_t(std::uint8_t(bytes[i])) << 16 | std::uint32_t(std::uint8_t(bytes[i + 1])) << 8;
    out += abc[v >> 18 & 63], out += abc[v >> 12 & 63], out += abc[v >> 6 & 63], out += '=';
  }
  return out;
}

inline void write_bytes(const std::filesystem::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

constexpr int BYTE = 5120, UBYTE = 5121, SHORT = 5122, USHORT = 5123, UINT = 5125, FLOAT = 5126;

struct Gltf {
  nlohmann::json doc = {{"asset", {{"version", "2.0"}}}};
  std::string bin;

  // Appends raw bytes on a 4-byte boundary; returns their offset in the buffer.
  std::size_t append(const void* data, std::size_t n) {
    while (bin.size() % 4) bin.push_back('\0');
    const std::size_t at = bin.size();
    bin.append(static_cast<const char*>(data), n);
    return at;
  }
  template <typename T>
  std::size_t append(const std::vector<T>& v) {
    return append(v.data(), v.size() * sizeof(T));
  }
  int view(std::size_t offset, std::size_t length, std::size_t stride = 0) {
    nlohmann::json v = {{"buffer", 0}, {"byteLength", length}};
    if (offset) v["byteOffset"] = offset;
    if (stride) v["byteStride"] = stride;
    doc["bufferViews"].push_back(v);
    return static_cast<int>(doc["bufferViews"].size()) - 1;
  }
  // Tightly packed view holding `v`.
  template <typename T>
  int view_of(const std::vector<T>& v) {
    const std::size_t at = append(v);
    return view(at, v.size() * sizeof(T));
  }
  int accessor(int view, int component_type, const std::string& type, std::size_t count, std::size_t byte_offset = 0,
               bool normalized = false) {
    nlohmann::json a = {{"componentType", component_type}, {"type", type}, {"count", count}};
    if (view >= 0) a["bufferView"] = view;
    if (byte_offset) a["byteOffset"] = byte_offset;
    if (normalized) a["normalized"] = true;
    doc["accessors"].push_back(a);
    return static_cast<int>(doc["accessors"].size()) - 1;
  }
  // FLOAT SCALAR times with min/max, as animation inputs need.
  int times(const std::vector<float>& t) {
    const int a = accessor(view_of(t), FLOAT, "SCALAR", t.size());
    doc["accessors"][a]["min"] = {t.front()};
    doc["accessors"][a]["max"] = {t.back()};
    return a;
  }
  int node(nlohmann::json n = nlohmann::json::object()) {
    doc["nodes"].push_back(n);
    return static_cast<int>(doc["nodes"].size()) - 1;
  }
  // A new animation with one sampler and one channel; returns the animation index.
  int animate(int node, const std::string& path, int input, int output, const std::string& interpolation = "LINEAR") {
    doc["animations"].push_back({{"samplers", {{{"input", input}, {"output", output}, {"interpolation", interpolation}}}},
                                 {"channels", {{{"sampler", 0}, {"target", {{"node", node}, {"path", path}}}}}}});
    return static_cast<int>(doc["animations"].size()) - 1;
  }

  // Makes accessor `a` sparse: `indices` (UNSIGNED_BYTE/SHORT/INT per index_type) replace the elements
  // at those indices with `values` (the accessor's own element layout, raw bytes).
  template <typename I, typename V>
  void sparse(int a, const std::vector<I>& indices, int index_type, const std::vector<V>& values) {
    const int iv = view_of(indices);
    const int vv = view_of(values);
    doc["accessors"][a]["sparse"] = {{"count", indices.size()},
                                     {"indices", {{"bufferView", iv}, {"componentType", index_type}}},
                                     {"values", {{"bufferView", vv}}}};
  }
  // A node showing a one-triangle mesh with `targets` morph targets (0: a plain mesh).
  int morph_node(int targets) {
    const std::vector<float> p = {0, 0, 0, 1, 0, 0, 0, 1, 0};
    const int pos = accessor(view_of(p), FLOAT, "VEC3", 3);
    doc["accessors"][pos]["min"] = {0, 0, 0};
    doc["accessors"][pos]["max"] = {1, 1, 0};
    nlohmann::json prim = {{"attributes", {{"POSITION", pos}}}};
    for (int i = 0; i < targets; ++i) prim["targets"].push_back({{"POSITION", pos}});
    doc["meshes"].push_back({{"primitives", {prim}}});
    return node({{"mesh", static_cast<int>(doc["meshes"].size()) - 1}});
  }

  nlohmann::json with_buffer(const std::string& uri) const {
    nlohmann::json d = doc;
    if (!bin.empty()) {
      d["buffers"] = nlohmann::json::array();
      d["buffers"].push_back({{"byteLength", bin.size()}});
      if (!uri.empty()) d["buffers"][0]["uri"] = uri;
    }
    return d;
  }
  // .gltf with the buffer as a data: URI.
  void write_embedded(const std::filesystem::path& p) const {
    write_bytes(p, with_buffer("data:application/octet-stream;base64," + base64(bin)).dump());
  }
  // .gltf with a sibling .bin named `bin_name`.
  void write_external(const std::filesystem::path& p, const std::string& bin_name = "data.bin") const {
    write_bytes(p.parent_path() / bin_name, bin);
    write_bytes(p, with_buffer(bin_name).dump());
  }
  // .glb: 12-byte header, JSON chunk padded with spaces, BIN chunk padded with zeros.
  std::string glb() const {
    std::string json = with_buffer("").dump();
    while (json.size() % 4) json.push_back(' ');
    std::string data = bin;
    while (data.size() % 4) data.push_back('\0');
    std::string out;
    const auto u32 = [&](std::uint32_t v) { out.append(reinterpret_cast<const char*>(&v), 4); };
    const std::uint32_t total = 12 + 8 + static_cast<std::uint32_t>(json.size()) + (data.empty() ? 0 : 8 + data.size());
    u32(0x46546C67), u32(2), u32(total);
    u32(static_cast<std::uint32_t>(json.size())), u32(0x4E4F534A);
    out += json;
    if (!data.empty()) {
      u32(static_cast<std::uint32_t>(data.size())), u32(0x004E4942);
      out += data;
    }
    return out;
  }
  void write_glb(const std::filesystem::path& p) const { write_bytes(p, glb()); }
};

}  // namespace pinnbake::test
