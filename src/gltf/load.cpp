#include "gltf/load.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <optional>
#include <fstream>
#include <set>
#include <sstream>
#include <system_error>
#include <vector>

#include "core/error.h"
#include "core/fs.h"
#include "gltf/schema.h"

namespace pinnbake::gltf {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr std::uint32_t glb_magic = 0x46546C67;       // "glTF"
constexpr std::uint32_t glb_chunk_json = 0x4E4F534A;  // "JSON"
constexpr std::uint32_t glb_chunk_bin = 0x004E4942;   // "BIN\0"
constexpr std::size_t glb_header_bytes = 12;
constexpr std::size_t glb_chunk_header_bytes = 8;

std::uint32_t read_u32le(const std::string& bytes, std::size_t at) {
  const auto* p = reinterpret_cast<const unsigned char*>(bytes.data() + at);
  return std::uint32_t{p[0]} | std::uint32_t{p[1]} << 8 | std::uint32_t{p[2]} << 16 | std::uint32_t{p[3]} << 24;
}

// What tinygltf's FsCallbacks see: every path it asks about must lie inside `root` after resolving
// symlinks and "..", because tinygltf also tries "./<uri>" relative to the working directory when the
// file is not beside the asset.
struct FsGate {
  fs::path root;  // canonical asset folder
  std::uintmax_t max_file_bytes = 0;
  // Files referenced only as images: tinygltf insists on reading them to hand them to the image
  // loader, which ignores the bytes, so they are never opened (they may be large textures).
  std::set<std::string> image_only;
  std::string refusal;  // first refused read, reported instead of tinygltf's generic message
  // An asset from memory: external buffers were refused before tinygltf runs, so what it asks for can only
  // be an image, which is answered without touching the file system.
  bool from_memory = false;
};

bool inside(const fs::path& root, const fs::path& p) {
  auto r = root.begin();
  auto q = p.begin();
  for (; r != root.end(); ++r, ++q) {
    if (q == p.end() || *r != *q) return false;
  }
  return true;
}

// Canonical form of `p` if it lies inside the gate's root, empty otherwise.
std::string gated(const FsGate& gate, const std::string& p) {
  std::error_code ec;
  const fs::path c = fs::weakly_canonical(fs::absolute(fs::path(p), ec), ec);
  if (ec || !inside(gate.root, c)) return {};
  return c.string();
}

bool gate_file_exists(const std::string& p, void* user) {
  const auto& gate = *static_cast<FsGate*>(user);
  if (gate.from_memory) return true;
  const std::string c = gated(gate, p);
  std::error_code ec;
  return !c.empty() && fs::is_regular_file(c, ec);
}

// tinygltf's default expands "~" and environment variables (wordexp); a URI must mean what it says.
std::string gate_expand(const std::string& p, void*) { return p; }

bool gate_read(std::vector<unsigned char>* out, std::string* err, const std::string& p, void* user) {
  auto& gate = *static_cast<FsGate*>(user);
  if (gate.from_memory) {
    out->assign(1, 0);  // see image_only below
    return true;
  }
  const std::string c = gated(gate, p);
  if (c.empty()) {
    if (gate.refusal.empty()) gate.refusal = "refused to read outside the asset folder: " + p;
    if (err) *err = "outside the asset folder";
    return false;
  }
  if (gate.image_only.count(c)) {
    out->assign(1, 0);  // tinygltf treats an empty file as an error; the image loader ignores the byte
    return true;
  }
  std::error_code ec;
  const auto size = fs::file_size(c, ec);
  if (ec) {
    if (err) *err = ec.message();
    return false;
  }
  if (size > gate.max_file_bytes) {
    if (gate.refusal.empty())
      gate.refusal = p + ": " + std::to_string(size) + " bytes exceeds the limit of " +
                     std::to_string(gate.max_file_bytes);
    if (err) *err = "file too large";
    return false;
  }
  std::ifstream in(c, std::ios::binary);
  if (!in) {
    if (err) *err = "cannot open";
    return false;
  }
  out->resize(static_cast<std::size_t>(size));
  if (size > 0) in.read(reinterpret_cast<char*>(out->data()), static_cast<std::streamsize>(size));
  if (!in) {
    if (err) *err = "read error";
    return false;
  }
  return true;
}

bool gate_write(std::string* err, const std::string&, const std::vector<unsigned char>&, void*) {
  if (err) *err = "pinnbake's loader never writes";
  return false;
}

// Pixels are never decoded: the writer copies images over byte for byte from the original JSON.
bool ignore_image(tinygltf::Image* image, const int, std::string*, std::string*, int, int, const unsigned char*, int,
                  void*) {
  image->image.clear();
  image->as_is = false;
  return true;
}

int hex_digit(unsigned char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}
bool has_scheme(const std::string& uri) {
  // RFC 3986: scheme = ALPHA *( ALPHA / DIGIT / "+" / "-" / "." ) ":" - also catches "C:\".
  if (uri.empty() || !std::isalpha(static_cast<unsigned char>(uri[0]))) return false;
  for (char c : uri) {
    if (c == ':') return true;
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '+' && c != '-' && c != '.') return false;
  }
  return false;
}

// Empty when `uri` is a data: URI or a relative path that stays inside the asset folder.
std::string uri_problem(const std::string& uri) {
  if (uri.rfind("data:", 0) == 0) return {};
  const std::string decoded = url_decode(uri);
  const std::string outside = "refers outside the asset folder: " + uri;
  if (has_scheme(uri) || has_scheme(decoded)) return outside + " (only data: URIs and relative paths are read)";
  if (decoded.find('\0') != std::string::npos) return "malformed percent-encoding: " + uri;
  if (decoded.empty()) return "empty uri";
  if (decoded[0] == '/' || decoded[0] == '\\') return outside;
  int depth = 0;
  std::size_t start = 0;
  while (start <= decoded.size()) {
    std::size_t end = decoded.find_first_of("/\\", start);
    if (end == std::string::npos) end = decoded.size();
    const std::string part = decoded.substr(start, end - start);
    if (part == "..") {
      if (--depth < 0) return outside;
    } else if (!part.empty() && part != ".") {
      ++depth;
    }
    start = end + 1;
  }
  return {};
}

std::string lower_extension(const std::string& path) {
  std::string e = fs::path(path).extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return e;
}

struct Source {
  std::string bytes;  // the whole file
  std::uintmax_t file_bytes = 0;
  std::string file_sha256;
  bool binary = false;
  json doc;  // the glTF JSON (GLB: its JSON chunk)
  std::optional<std::uint32_t> bin_bytes;  // GLB: the BIN chunk's length, when it has one
};

// Linear pre-scan of the raw JSON text before any parser sees it: tinygltf 2.7 walks the document
// recursively (50,000 levels overflow the stack) and copies nested values level by level (quadratic in
// the depth), so depth, key and string lengths and every array's length are bounded here first.
void scan_json(const std::string& path, std::string_view text, const LoadLimits& limits) {
  const auto bad = [&](std::size_t at, const std::string& what, std::size_t limit, const char* unit) {
    fail(Exit::bad_input, path + ": JSON " + what + " at byte " + std::to_string(at) + " exceeds the limit of " +
                              std::to_string(limit) + " " + unit);
  };
  std::vector<std::size_t> commas;  // per open array or object: separators so far
  std::vector<char> open;           // '[' or '{'
  char last = 0;                    // last structural character outside strings ('"' for a string)
  bool in_string = false, escape = false, is_key = false;
  std::size_t string_bytes = 0;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      if (escape) {
        escape = false;
      } else if (c == '\\') {
        escape = true;
      } else if (c == '"') {
        in_string = false;
        last = '"';
        continue;
      }
      if (++string_bytes > (is_key ? limits.max_key_bytes : limits.max_string_bytes))
        bad(i, is_key ? "object key" : "string", is_key ? limits.max_key_bytes : limits.max_string_bytes, "bytes");
      continue;
    }
    switch (c) {
      case '"':
        in_string = true;
        string_bytes = 0;
        is_key = !open.empty() && open.back() == '{' && (last == '{' || last == ',');
        break;
      case '[':
      case '{':
        if (open.size() >= limits.max_depth) bad(i, "nesting", limits.max_depth, "levels");
        open.push_back(c);
        commas.push_back(0);
        break;
      case ']':
      case '}':
        if (!open.empty()) open.pop_back(), commas.pop_back();
        break;
      case ',':
        if (!open.empty() && ++commas.back() >= limits.max_elements)
          bad(i, open.back() == '[' ? "array" : "object", limits.max_elements, "elements");
        break;
      default: break;
    }
    if (c != ' ' && c != '\n' && c != '\r' && c != '\t') last = c;
  }
}

// A .gltf or .glb already in memory; `path` names it in messages.
Source parse_source(const std::string& path, std::string bytes, const LoadLimits& limits) {
  if (bytes.size() > limits.max_file_bytes)
    fail(Exit::bad_input, path + ": " + std::to_string(bytes.size()) + " bytes exceeds the limit of " +
                              std::to_string(limits.max_file_bytes));
  Source s;
  s.file_bytes = bytes.size();
  s.file_sha256 = sha256_hex(bytes);
  s.bytes = std::move(bytes);
  // The magic decides, not the extension: a .glb renamed to .gltf still loads.
  s.binary = s.bytes.size() >= 4 && read_u32le(s.bytes, 0) == glb_magic;
  if (!s.binary && lower_extension(path) == ".glb") fail(Exit::bad_input, path + ": not a GLB file (no glTF magic)");
  std::string_view json_text = s.bytes;
  if (s.binary) {
    if (s.bytes.size() < glb_header_bytes + glb_chunk_header_bytes)
      fail(Exit::bad_input, path + ": truncated GLB: " + std::to_string(s.bytes.size()) + " bytes");
    const std::uint32_t version = read_u32le(s.bytes, 4), length = read_u32le(s.bytes, 8);
    if (version != 2) fail(Exit::bad_input, path + ": GLB version " + std::to_string(version) + " is not 2");
    if (length > s.bytes.size())
      fail(Exit::bad_input, path + ": truncated GLB: header says " + std::to_string(length) + " bytes, file has " +
                                std::to_string(s.bytes.size()));
    if (length < glb_header_bytes + glb_chunk_header_bytes) fail(Exit::bad_input, path + ": GLB length field too small");
    s.bytes.resize(length);  // trailing bytes after the declared length are not part of the asset
    const std::uint32_t chunk_length = read_u32le(s.bytes, 12), chunk_type = read_u32le(s.bytes, 16);
    if (chunk_type != glb_chunk_json) fail(Exit::bad_input, path + ": GLB: first chunk is not JSON");
    if (chunk_length > length - glb_header_bytes - glb_chunk_header_bytes)
      fail(Exit::bad_input, path + ": truncated GLB: JSON chunk runs past the end of the file");
    const std::size_t after_json = glb_header_bytes + glb_chunk_header_bytes + chunk_length;
    // What tinygltf's GLB reader refuses, with the file named: 4-byte chunk alignment, a BIN chunk of 4 or more bytes.
    if (chunk_length == 0 || after_json % 4 != 0)
      fail(Exit::bad_input, path + ": GLB: JSON chunk length " + std::to_string(chunk_length) + " is not a positive multiple of 4");
    if (after_json < length) {
      if (length - after_json < glb_chunk_header_bytes ||
          read_u32le(s.bytes, after_json) > length - after_json - glb_chunk_header_bytes)
        fail(Exit::bad_input, path + ": truncated GLB: BIN chunk runs past the end of the file");
      const std::uint32_t bin = read_u32le(s.bytes, after_json);
      if (bin < 4 || bin % 4 != 0)
        fail(Exit::bad_input, path + ": GLB: BIN chunk length " + std::to_string(bin) + " is not a multiple of 4 of at least 4");
      if (read_u32le(s.bytes, after_json + 4) != glb_chunk_bin) fail(Exit::bad_input, path + ": GLB: second chunk is not BIN");
      s.bin_bytes = bin;
    }
    json_text = std::string_view(s.bytes).substr(glb_header_bytes + glb_chunk_header_bytes, chunk_length);
  }
  scan_json(path, json_text, limits);
  try {
    s.doc = json::parse(json_text.begin(), json_text.end());
  } catch (const json::exception& e) {
    fail(Exit::bad_input, path + ": invalid JSON: " + e.what());
  }
  if (!s.doc.is_object()) fail(Exit::bad_input, path + ": the glTF JSON is not an object");
  return s;
}

Source read_source(const std::string& path, const LoadLimits& limits) {
  std::error_code ec;
  const auto status = fs::status(path, ec);
  if (ec || !fs::exists(status)) fail(Exit::io, path + ": cannot open: no such file");
  if (!fs::is_regular_file(status)) fail(Exit::io, path + ": cannot open: not a regular file");
  const auto size = fs::file_size(path, ec);
  if (ec) fail(Exit::io, path + ": cannot open: " + ec.message());
  if (size > limits.max_file_bytes)
    fail(Exit::bad_input,
         path + ": " + std::to_string(size) + " bytes exceeds the limit of " + std::to_string(limits.max_file_bytes));
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(Exit::io, path + ": cannot open: " + std::strerror(errno));
  std::string bytes(static_cast<std::size_t>(size), '\0');
  if (size > 0) in.read(bytes.data(), static_cast<std::streamsize>(size));
  if (!in) fail(Exit::io, path + ": cannot read");
  return parse_source(path, std::move(bytes), limits);
}

const json* member(const json& o, const char* key) {
  if (!o.is_object()) return nullptr;
  auto it = o.find(key);
  return it == o.end() ? nullptr : &*it;
}

std::string item(const std::string& array, std::size_t i) { return array + "[" + std::to_string(i) + "]"; }

// Object members that hold an index into a top-level array (spec 5.x), and arrays of indices. tinygltf
// narrows them to int, so each is checked in 64 bits first: 4294967297 must not become 1.
bool is_index_key(const std::string& key) {
  static const std::set<std::string> keys{"scene",    "node",   "mesh",   "skin",  "camera",  "skeleton",
                                          "inverseBindMatrices", "indices", "material", "bufferView", "buffer",
                                          "source",   "sampler", "input", "output", "index"};
  return keys.count(key) > 0;
}
bool is_index_array_key(const std::string& key) { return key == "children" || key == "joints" || key == "nodes"; }

void check_index(const std::string& path, const std::string& where, const json& v) {
  if (!v.is_number_integer() || v.is_number_float())
    fail(Exit::bad_input, path + ": " + where + ": " + v.dump() + " is not an index (a non-negative integer)");
  if (v.is_number_unsigned() ? v.get<std::uint64_t>() > kMaxIndex : v.get<std::int64_t>() < 0)
    fail(Exit::bad_input, path + ": " + where + ": index " + v.dump() + " is out of range [0, " +
                              std::to_string(kMaxIndex) + "]");
}

// Every index outside extras and extensions (their contents are not glTF's to type).
void check_indices(const std::string& path, const json& j, const std::string& where) {
  if (j.is_array()) {
    for (std::size_t i = 0; i < j.size(); ++i)
      if (j[i].is_structured()) check_indices(path, j[i], where + "[" + std::to_string(i) + "]");
    return;
  }
  if (!j.is_object()) return;
  for (const auto& [key, v] : j.items()) {
    if (key == "extras" || key == "extensions") continue;
    const std::string w = where.empty() ? key : where + "." + key;
    if (v.is_number() && is_index_key(key)) {
      check_index(path, w, v);
    } else if (v.is_array() && is_index_array_key(key)) {
      for (std::size_t i = 0; i < v.size(); ++i)
        if (v[i].is_number()) check_index(path, w + "[" + std::to_string(i) + "]", v[i]);
      check_indices(path, v, w);
    } else if (key == "attributes" && v.is_object()) {
      for (const auto& [name, a] : v.items()) check_index(path, w + "." + name, a);
    } else if (key == "targets" && v.is_array()) {
      for (std::size_t t = 0; t < v.size(); ++t)
        if (v[t].is_object())
          for (const auto& [name, a] : v[t].items()) check_index(path, w + "[" + std::to_string(t) + "]." + name, a);
    } else if (v.is_structured()) {
      check_indices(path, v, w);
    }
  }
}

// "2.0" -> {2, 0}; nothing unless MAJOR.MINOR in decimal digits (spec 5.2: "<major>.<minor>").
std::optional<std::pair<unsigned long, unsigned long>> parse_version(const std::string& v) {
  const std::size_t dot = v.find('.');
  const auto digits = [](const std::string& d) {
    return !d.empty() && d.size() <= 9 && std::all_of(d.begin(), d.end(), [](unsigned char c) { return std::isdigit(c); });
  };
  if (dot == std::string::npos || !digits(v.substr(0, dot)) || !digits(v.substr(dot + 1))) return std::nullopt;
  return std::make_pair(std::stoul(v.substr(0, dot)), std::stoul(v.substr(dot + 1)));
}

// pinnbake reads glTF 2.x written for a 2.0 reader: asset.version 2.x, asset.minVersion (if any) <= 2.0.
void check_version(const std::string& path, const json& doc) {
  const json* asset = member(doc, "asset");
  if (!asset || !asset->is_object()) fail(Exit::bad_input, path + ": asset: property must be defined as an object");
  const json* version = member(*asset, "version");
  if (!version || !version->is_string()) fail(Exit::bad_input, path + ": asset.version: must be defined as a string");
  const auto v = parse_version(version->get<std::string>());
  if (!v || v->first != 2)
    fail(Exit::bad_input, path + ": asset.version: " + version->dump() + " is not glTF 2.x");
  if (const json* min = member(*asset, "minVersion")) {
    const auto mv = min->is_string() ? parse_version(min->get<std::string>()) : std::nullopt;
    if (!mv) fail(Exit::bad_input, path + ": asset.minVersion: " + min->dump() + " is not MAJOR.MINOR");
    if (*mv > std::make_pair(2ul, 0ul))
      fail(Exit::bad_input, path + ": asset.minVersion: " + min->dump() + " needs a newer reader than glTF 2.0");
  }
}

// The structural checks tinygltf either skips or answers with a message that names no object. They run
// on the raw JSON before tinygltf sees it.
void check_json(const std::string& path, const json& doc, bool binary, const LoadLimits& limits) {
  const auto bad = [&](const std::string& object, const std::string& reason) {
    fail(Exit::bad_input, path + ": " + object + ": " + reason);
  };
  check_version(path, doc);
  check_indices(path, doc, "");
  for (const auto& [key, value] : doc.items())
    if (value.is_array() && value.size() > limits.max_elements)
      bad(key, std::to_string(value.size()) + " entries exceed the limit of " + std::to_string(limits.max_elements));

  if (const json* accessors = member(doc, "accessors"); accessors && accessors->is_array()) {
    for (std::size_t i = 0; i < accessors->size(); ++i) {
      const json* count = member((*accessors)[i], "count");
      if (count && count->is_number_unsigned() && count->get<std::uint64_t>() > limits.max_elements)
        bad(item("accessors", i) + ".count",
            std::to_string(count->get<std::uint64_t>()) + " exceeds the limit of " + std::to_string(limits.max_elements));
    }
  }

  const json* buffers = member(doc, "buffers");
  if (buffers && buffers->is_array()) {
    for (std::size_t i = 0; i < buffers->size(); ++i) {
      const json* uri = member((*buffers)[i], "uri");
      if (!uri) {
        if (!binary || i != 0) bad(item("buffers", i), "no uri (only the first buffer of a .glb may omit it)");
        continue;
      }
      if (!uri->is_string()) bad(item("buffers", i) + ".uri", "not a string");
      if (auto why = uri_problem(uri->get<std::string>()); !why.empty()) bad(item("buffers", i) + ".uri", why);
    }
  }
  const json* views = member(doc, "bufferViews");
  if (const json* images = member(doc, "images"); images && images->is_array()) {
    for (std::size_t i = 0; i < images->size(); ++i) {
      const json& image = (*images)[i];
      if (const json* uri = member(image, "uri")) {
        if (!uri->is_string()) bad(item("images", i) + ".uri", "not a string");
        if (auto why = uri_problem(uri->get<std::string>()); !why.empty()) bad(item("images", i) + ".uri", why);
      }
      // tinygltf hands &buffer.data[view.byteOffset] to the image loader without a bounds check.
      if (const json* bv = member(image, "bufferView")) {
        const std::string where = item("images", i) + ".bufferView";
        if (!bv->is_number_unsigned() || !views || !views->is_array() || bv->get<std::uint64_t>() >= views->size())
          bad(where, "unresolved reference");
        const json& view = (*views)[bv->get<std::size_t>()];
        const json* b = member(view, "buffer");
        const json* off = member(view, "byteOffset");
        const json* len = member(view, "byteLength");
        if (!b || !b->is_number_unsigned() || !buffers || !buffers->is_array() || b->get<std::uint64_t>() >= buffers->size() ||
            !len || !len->is_number_unsigned() || (off && !off->is_number_unsigned()))
          bad(where, "malformed bufferView");
        const json* blen = member((*buffers)[b->get<std::size_t>()], "byteLength");
        const std::uint64_t end = (off ? off->get<std::uint64_t>() : 0) + len->get<std::uint64_t>();
        if (!blen || !blen->is_number_unsigned() || end > blen->get<std::uint64_t>()) bad(where, "bufferView runs past its buffer");
      }
    }
  }

  // tinygltf fails the whole file with an anonymous message on a sampler without input/output and
  // silently accepts empty animations; the Khronos validator calls all of these errors.
  if (const json* animations = member(doc, "animations")) {
    if (!animations->is_array()) bad("animations", "not an array");
    if (animations->empty()) bad("animations", "empty array (omit the property instead)");
    for (std::size_t a = 0; a < animations->size(); ++a) {
      const json& anim = (*animations)[a];
      const std::string where = item("animations", a);
      if (!anim.is_object()) bad(where, "not an object");
      for (const char* key : {"channels", "samplers"}) {
        const json* arr = member(anim, key);
        if (!arr) bad(where, std::string("property '") + key + "' must be defined");
        if (!arr->is_array()) bad(where + "." + key, "not an array");
        if (arr->empty()) bad(where + "." + key, "empty array");
      }
      const json& samplers = anim["samplers"];
      for (std::size_t s = 0; s < samplers.size(); ++s) {
        const std::string ws = where + ".samplers[" + std::to_string(s) + "]";
        if (!samplers[s].is_object()) bad(ws, "not an object");
        for (const char* key : {"input", "output"}) {
          const json* v = member(samplers[s], key);
          if (!v) bad(ws, std::string("property '") + key + "' must be defined");
          if (!v->is_number_integer()) bad(ws + "." + key, "not an integer");
        }
        if (const json* interp = member(samplers[s], "interpolation"); interp && !interp->is_string())
          bad(ws + ".interpolation", "not a string");
      }
      const json& channels = anim["channels"];
      for (std::size_t c = 0; c < channels.size(); ++c) {
        const std::string wc = where + ".channels[" + std::to_string(c) + "]";
        if (!channels[c].is_object()) bad(wc, "not an object");
        const json* target = member(channels[c], "target");
        if (!target) bad(wc, "property 'target' must be defined");
        if (!target->is_object()) bad(wc + ".target", "not an object");
        if (!member(channels[c], "sampler")) bad(wc, "property 'sampler' must be defined");
      }
    }
  }
}

// tinygltf 2.7 silently drops a channel whose target has no "node" (KHR_animation_pointer) or no
// "path", or that has no "sampler", which would shift every later channel index. The channels are
// rebuilt in JSON order; dropped ones come back with -1 / "" so validate() can name them.
void restore_channels(const std::string& path, const json& doc, tinygltf::Model& model) {
  const json* animations = member(doc, "animations");
  const std::size_t n = animations ? animations->size() : 0;
  if (model.animations.size() != n) fail(Exit::bad_input, path + ": animations: could not be parsed");
  for (std::size_t a = 0; a < n; ++a) {
    const json& channels = (*animations)[a]["channels"];
    auto& parsed = model.animations[a].channels;
    std::vector<tinygltf::AnimationChannel> rebuilt;
    std::size_t next = 0;
    for (const json& ch : channels) {
      const json* sampler = member(ch, "sampler");
      const json* target = member(ch, "target");
      const json* node = target ? member(*target, "node") : nullptr;
      const json* tpath = target ? member(*target, "path") : nullptr;
      const bool kept = sampler && sampler->is_number_integer() &&
                        (!target || !target->is_object() ||
                         (node && node->is_number_integer() && tpath && tpath->is_string()));
      if (kept) {
        if (next >= parsed.size()) break;
        rebuilt.push_back(std::move(parsed[next++]));
        continue;
      }
      tinygltf::AnimationChannel c;
      c.sampler = sampler && sampler->is_number_integer() ? sampler->get<int>() : -1;
      c.target_node = node && node->is_number_integer() ? node->get<int>() : -1;
      c.target_path = tpath && tpath->is_string() ? tpath->get<std::string>() : "";
      rebuilt.push_back(std::move(c));
    }
    if (next != parsed.size() || rebuilt.size() != channels.size())
      fail(Exit::bad_input, path + ": " + item("animations", a) + ".channels: could not be parsed");
    parsed = std::move(rebuilt);
  }
}

// tinygltf 2.7 (checked in its ParseImage): for a data: URI it leaves Image::uri empty and sets
// mimeType from the URI's media type; for an external file it keeps the raw (not percent-decoded) uri
// but never parses the JSON mimeType; for a bufferView image it keeps bufferView and mimeType. The
// writer must reproduce images exactly, so uri and mimeType are put back as the JSON has them.
void restore_images(const std::string& path, const json& doc, tinygltf::Model& model) {
  const json* images = member(doc, "images");
  const std::size_t n = images ? images->size() : 0;
  if (model.images.size() != n) fail(Exit::bad_input, path + ": images: could not be parsed");
  for (std::size_t i = 0; i < n; ++i) {
    const json& j = (*images)[i];
    auto& img = model.images[i];
    const json* uri = member(j, "uri");
    const json* mime = member(j, "mimeType");
    img.uri = uri && uri->is_string() ? uri->get<std::string>() : "";
    img.mimeType = mime && mime->is_string() ? mime->get<std::string>() : "";
    img.image.clear();
  }
}

}  // namespace

// The same decoding tinygltf applies (dlib::urldecode) before it opens a file, so the path judged here
// is the path it would read.
std::string url_decode(const std::string& s) {
  std::string r;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '+') {
      r += ' ';
    } else if (s[i] == '%' && i + 2 < s.size()) {
      const int hi = hex_digit(static_cast<unsigned char>(s[i + 1]));
      const int lo = hex_digit(static_cast<unsigned char>(s[i + 2]));
      // tinygltf decodes malformed escapes to garbage bytes; refusing them below is safer than guessing
      r += (hi < 0 || lo < 0) ? '\0' : static_cast<char>(hi << 4 | lo);
      i += 2;
    } else {
      r += s[i];
    }
  }
  return r;
}

namespace {

// `from_memory`: there is no folder, so every external URI is refused.
Asset load_source(const std::string& path, Source src, const LoadLimits& limits, bool from_memory) {
  Asset asset;
  asset.path = path;
  asset.binary = src.binary;
  asset.file_bytes = src.file_bytes;
  asset.file_sha256 = src.file_sha256;
  std::error_code ec;
  const fs::path parent = fs::absolute(fs::path(path), ec).parent_path();
  asset.dir = fs::path(path).parent_path().string();
  if (asset.dir.empty()) asset.dir = ".";

  check_json(path, src.doc, src.binary, limits);
  require_none(path, check_schema(src.doc));
  if (const json* buffers = member(src.doc, "buffers"); src.binary && buffers && !member((*buffers)[0], "uri")) {
    // tinygltf copies the BIN chunk's first byteLength bytes (the chunk may be padded by up to 3 more)
    const json& length = (*buffers)[0]["byteLength"];
    if (!src.bin_bytes) fail(Exit::bad_input, path + ": buffers[0]: no uri, and the GLB has no BIN chunk");
    if (length.get<std::uint64_t>() > *src.bin_bytes)
      fail(Exit::bad_input, path + ": buffers[0].byteLength: " + length.dump() + " exceeds the " +
                                std::to_string(*src.bin_bytes) + " bytes of the GLB's BIN chunk");
  }

  FsGate gate;
  gate.root = fs::weakly_canonical(parent, ec);
  if (ec) fail(Exit::io, path + ": cannot resolve its folder: " + ec.message());
  gate.max_file_bytes = limits.max_file_bytes;
  gate.from_memory = from_memory;
  {
    const auto resolved = [&](const json& uri) { return gated(gate, (parent / url_decode(uri.get<std::string>())).string()); };
    const auto external = [](const json* uri) {
      return uri && uri->is_string() && uri->get<std::string>().rfind("data:", 0) != 0;
    };
    std::set<std::string> buffer_files;
    if (const json* buffers = member(src.doc, "buffers"); buffers && buffers->is_array()) {
      asset.buffer_files.resize(buffers->size());
      for (std::size_t i = 0; i < buffers->size(); ++i) {
        const json* uri = member((*buffers)[i], "uri");
        if (!external(uri)) continue;
        const std::string c = from_memory ? std::string() : resolved(*uri);
        if (c.empty())
          fail(Exit::bad_input, path + ": " + item("buffers", i) + ".uri: refers outside the asset folder: " +
                                    uri->get<std::string>());
        // A missing .bin is an I/O problem, not a malformed asset (tinygltf only says "File not found").
        if (!gate_file_exists(c, &gate))
          fail(Exit::io, path + ": " + item("buffers", i) + ".uri: cannot open " + uri->get<std::string>());
        // tinygltf reads exactly byteLength bytes from the file, or fails without naming the buffer.
        const json* length = member((*buffers)[i], "byteLength");
        if (std::error_code size_ec; !from_memory && length->get<std::uint64_t>() != fs::file_size(c, size_ec) && !size_ec)
          fail(Exit::bad_input, path + ": " + item("buffers", i) + ".byteLength: " + length->dump() + " is not the size of " +
                                    uri->get<std::string>() + " (" + std::to_string(fs::file_size(c, size_ec)) + " bytes)");
        buffer_files.insert(c);
        asset.buffer_files[i] = c;
      }
    }
    if (const json* images = member(src.doc, "images"); images && images->is_array()) {
      for (const json& image : *images) {
        const json* uri = member(image, "uri");
        if (!external(uri)) continue;
        if (const std::string c = resolved(*uri); !c.empty() && !buffer_files.count(c)) gate.image_only.insert(c);
      }
    }
  }

  tinygltf::TinyGLTF loader;
  loader.SetFsCallbacks(tinygltf::FsCallbacks{&gate_file_exists, &gate_expand, &gate_read, &gate_write, &gate});
  loader.SetImageLoader(&ignore_image, nullptr);
  std::string err, warn;
  bool ok = false;
  const std::string base_dir = parent.string();
  if (src.binary) {
    ok = loader.LoadBinaryFromMemory(&asset.model, &err, &warn, reinterpret_cast<const unsigned char*>(src.bytes.data()),
                                     static_cast<unsigned int>(src.bytes.size()), base_dir);
  } else {
    ok = loader.LoadASCIIFromString(&asset.model, &err, &warn, src.bytes.data(),
                                    static_cast<unsigned int>(src.bytes.size()), base_dir);
  }
  if (!gate.refusal.empty()) fail(Exit::bad_input, path + ": " + gate.refusal);
  // The checks above are meant to leave tinygltf nothing to refuse; its own message names no object, so it
  // is not shown.
  if (!ok) fail(Exit::bad_input, path + ": not readable as glTF 2.0 (no input check names the cause: please report it)");

  restore_channels(path, src.doc, asset.model);
  restore_images(path, src.doc, asset.model);
  if (const json* animations = member(src.doc, "animations"))
    for (const json& anim : *animations) asset.channels_json.emplace_back(anim["channels"].begin(), anim["channels"].end());
  if (const json* used = member(src.doc, "extensionsUsed")) asset.extensions_used = *used;
  if (const json* required = member(src.doc, "extensionsRequired")) asset.extensions_required = *required;
  if (const json* extensions = member(src.doc, "extensions")) asset.extensions = *extensions;
  return asset;
}

}  // namespace

Asset load(const std::string& path, const LoadLimits& limits) {
  return load_source(path, read_source(path, limits), limits, false);
}

Asset load_memory(const std::string& bytes, const std::string& name, const LoadLimits& limits) {
  return load_source(name, parse_source(name, bytes, limits), limits, true);
}

nlohmann::json to_json(const tinygltf::Value& v) {
  switch (v.Type()) {
    case tinygltf::BOOL_TYPE: return v.Get<bool>();
    case tinygltf::INT_TYPE: return v.Get<int>();
    case tinygltf::REAL_TYPE: return v.Get<double>();
    case tinygltf::STRING_TYPE: return v.Get<std::string>();
    case tinygltf::ARRAY_TYPE: {
      nlohmann::json a = nlohmann::json::array();
      for (const auto& e : v.Get<tinygltf::Value::Array>()) a.push_back(to_json(e));
      return a;
    }
    case tinygltf::OBJECT_TYPE: {
      nlohmann::json o = nlohmann::json::object();
      for (const auto& [k, e] : v.Get<tinygltf::Value::Object>()) o[k] = to_json(e);
      return o;
    }
    default: return nullptr;
  }
}

}  // namespace pinnbake::gltf
