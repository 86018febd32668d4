// Stage 1: read a .gltf (embedded data URIs or external files beside it) or .glb into memory.
// External URIs that are absolute, carry a scheme other than data:, or resolve outside the asset's
// folder are refused: pinnbake never reads outside it. Files and element counts are size-limited.
// Images are not decoded (pinnbake never looks at pixels); their URIs / bufferViews are kept so the
// writer can carry them over unchanged.
#pragma once

#include <nlohmann/json.hpp>
#include <tiny_gltf.h>

#include <cstdint>
#include <string>
#include <vector>

namespace pinnbake::gltf {

// Every limit is checked before the data it bounds is parsed, so what is accepted costs time and memory
// linear in the file size; exceeding one is Error(bad_input) naming the limit (docs/cli.md "Limits").
struct LoadLimits {
  std::uintmax_t max_file_bytes = std::uintmax_t{1} << 31;  // 2 GiB, any single file read
  std::size_t max_elements = std::size_t{1} << 24;           // any accessor count, any JSON array length
  std::size_t max_depth = 256;                               // JSON nesting of arrays and objects
  std::size_t max_key_bytes = 4096;                          // a JSON object key
  std::size_t max_string_bytes = std::size_t{1} << 30;       // a JSON string value (data: URIs hold buffers)
};

struct Asset {
  std::string path;     // as given
  std::string dir;      // folder of `path`; every external URI resolves inside it
  bool binary = false;  // read from .glb
  // The main file as it was read (before anything was parsed or trimmed), so that the report identifies
  // the bytes that were baked and the file is read once.
  std::uintmax_t file_bytes = 0;
  std::string file_sha256;
  // Per entry of model.buffers: the canonical path of the external file it was read from, empty for a
  // data: URI or the GLB chunk. Resolved once here so that nothing decodes a uri a second, different way.
  std::vector<std::string> buffer_files;
  // What tinygltf 2.7 loses or rewrites, as the JSON has it, so the writer passes it on verbatim: each
  // animation channel (a target without a node, e.g. KHR_animation_pointer's, and target extensions),
  // the top-level extensionsUsed / extensionsRequired, and the root `extensions` object (tinygltf 2.7 drops
  // empty arrays inside extension values), each null when absent.
  std::vector<std::vector<nlohmann::json>> channels_json;
  nlohmann::json extensions_used, extensions_required, extensions;
  tinygltf::Model model;
};

// Throws Error(bad_input) for malformed or unsafe files ("IN: buffers[0].uri: ..."), Error(io) when the
// file cannot be read. Does not run the animation checks: see validate.h.
Asset load(const std::string& path, const LoadLimits& limits = {});

// The same from bytes in memory (the fuzzer's entry): `name` stands for the path in messages, and every
// external URI is refused (there is no folder to read from).
Asset load_memory(const std::string& bytes, const std::string& name, const LoadLimits& limits = {});

// The largest index glTF JSON may hold: tinygltf stores indices as int.
constexpr std::uint64_t kMaxIndex = 2147483647;

// A relative uri as the path tinygltf opens (tinygltf's own decoding: %XX escapes, '+' as a space);
// a malformed escape becomes '\0', which no file name holds.
std::string url_decode(const std::string& uri);

// An extras / extensions value as JSON (binary values, which JSON extras cannot hold, become null).
nlohmann::json to_json(const tinygltf::Value& value);

}  // namespace pinnbake::gltf
