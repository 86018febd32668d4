// pinnbake_gen_testdata OUTDIR: writes the files of testdata/ from the analytic motions in
// testdata_motions.h. Deliberately independent of pinnbake's own glTF writer (JSON by nlohmann::json,
// bytes by hand) so the files can test that writer. Output is deterministic: no timestamps, no
// version strings, nlohmann's shortest round-trip number formatting.
#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <string>
#include <vector>

#include "testdata_motions.h"

namespace {

using nlohmann::json;
using namespace pinnbake::testdata;
namespace fs = std::filesystem;

constexpr int kFloat = 5126, kUShort = 5123;
constexpr int kArrayBuffer = 34962, kElementArrayBuffer = 34963;

// One glTF document under construction: JSON plus buffer 0's bytes.
class Doc {
 public:
  Doc() {
    j_["asset"] = {{"version", "2.0"}, {"generator", "pinnbake_gen_testdata"}};
    j_["scene"] = 0;
    j_["scenes"] = json::array({json{{"nodes", json::array({0})}}});
    j_["nodes"] = json::array({json{{"name", "Anchor"}}});
  }

  json& root() { return j_; }
  const std::string& bin() const { return bin_; }

  int add_view(const std::string& bytes, int target = 0) {
    while (bin_.size() % 4) bin_.push_back('\0');
    json v{{"buffer", 0}, {"byteOffset", bin_.size()}, {"byteLength", bytes.size()}};
    if (target) v["target"] = target;
    bin_ += bytes;
    return push("bufferViews", std::move(v));
  }

  // Float accessor over a new view, with min/max from the float32 values (the validator checks
  // them bit for bit).
  int add_floats(const std::vector<double>& values, int components, int target = 0) {
    const auto f = to_floats(values);
    const int view = add_view(bytes_of(f), target);
    return add_float_accessor(view, f, components);
  }

  int add_float_accessor(int view, const std::vector<float>& f, int components) {
    json a{{"bufferView", view},
           {"componentType", kFloat},
           {"count", f.size() / components},
           {"type", type_name(components)}};
    set_min_max(a, f, components);
    return push("accessors", std::move(a));
  }

  int add_indices(const std::vector<std::uint16_t>& idx) {
    std::string b(idx.size() * 2, '\0');
    std::memcpy(b.data(), idx.data(), b.size());
    const int view = add_view(b, kElementArrayBuffer);
    return push("accessors", json{{"bufferView", view}, {"componentType", kUShort}, {"count", idx.size()}, {"type", "SCALAR"}});
  }

  int add_node(json node, int parent = 0) {
    const int n = push("nodes", std::move(node));
    j_["nodes"][parent]["children"].push_back(n);
    return n;
  }

  int push(const char* array, json v) {
    auto& a = j_[array];
    if (a.is_null()) a = json::array();
    a.push_back(std::move(v));
    return static_cast<int>(a.size()) - 1;
  }

  static std::vector<float> to_floats(const std::vector<double>& v) {
    std::vector<float> f(v.size());
    for (std::size_t i = 0; i < v.size(); ++i) f[i] = static_cast<float>(v[i]);
    return f;
  }
  static std::string bytes_of(const std::vector<float>& f) {
    std::string b(f.size() * 4, '\0');
    std::memcpy(b.data(), f.data(), b.size());  // the build machines are little-endian like glTF
    return b;
  }
  static const char* type_name(int components) {
    switch (components) {
      case 1: return "SCALAR";
      case 2: return "VEC2";
      case 3: return "VEC3";
      case 4: return "VEC4";
    }
    throw std::runtime_error("bad component count");
  }
  static void set_min_max(json& a, const std::vector<float>& f, int components) {
    json mn = json::array(), mx = json::array();
    for (int c = 0; c < components; ++c) {
      float lo = f[c], hi = f[c];
      for (std::size_t i = c; i < f.size(); i += components) lo = std::min(lo, f[i]), hi = std::max(hi, f[i]);
      mn.push_back(static_cast<double>(lo));
      mx.push_back(static_cast<double>(hi));
    }
    a["min"] = mn;
    a["max"] = mx;
  }

 private:
  json j_;
  std::string bin_;
};

// A regular tetrahedron 0.5 m across, so viewers show each mass.
const std::vector<double> kTetraPositions{0.25, 0.25, 0.25, 0.25, -0.25, -0.25, -0.25, 0.25, -0.25, -0.25, -0.25, 0.25};
const std::vector<std::uint16_t> kTetraIndices{0, 1, 2, 0, 3, 1, 0, 2, 3, 1, 3, 2};

int add_material(Doc& d, const char* name, std::array<double, 4> color) {
  return d.push("materials", json{{"name", name},
                                  {"doubleSided", true},
                                  {"pbrMetallicRoughness",
                                   {{"baseColorFactor", {color[0], color[1], color[2], color[3]}},
                                    {"metallicFactor", 0.0},
                                    {"roughnessFactor", 0.8}}}});
}

int add_tetra_mesh(Doc& d) {
  const int material = add_material(d, "MassMaterial", {0.8, 0.3, 0.1, 1.0});
  const int pos = d.add_floats(kTetraPositions, 3, kArrayBuffer);
  const int idx = d.add_indices(kTetraIndices);
  return d.push("meshes", json{{"name", "Tetra"},
                               {"primitives", json::array({json{{"attributes", {{"POSITION", pos}}},
                                                                {"indices", idx},
                                                                {"material", material}}})}});
}

std::vector<double> key_times(const Keys& k) {
  std::vector<double> t(k.count);
  for (int i = 0; i < k.count; ++i) t[i] = k.time(i);
  return t;
}

std::vector<double> spring_values(const Spring& s, const std::vector<double>& times) {
  std::vector<double> v;
  for (double t : times)
    for (double x : s.position(t)) v.push_back(x);
  return v;
}

// CUBICSPLINE output layout: in-tangent, value, out-tangent per key.
std::vector<double> spring_cubic_values(const Spring& s, const std::vector<double>& times) {
  std::vector<double> v;
  for (double t : times) {
    const Vec3 x = s.position(t), dx = s.velocity(t);
    v.insert(v.end(), dx.begin(), dx.end());
    v.insert(v.end(), x.begin(), x.end());
    v.insert(v.end(), dx.begin(), dx.end());
  }
  return v;
}

struct Channel {
  int node;
  const char* path;
  const char* interpolation;
  int input;
  int output;
};

int add_animation(Doc& d, const std::string& name, const std::vector<Channel>& channels, json extras = nullptr) {
  json a{{"name", name}, {"channels", json::array()}, {"samplers", json::array()}};
  for (const auto& c : channels) {
    const int s = static_cast<int>(a["samplers"].size());
    a["samplers"].push_back({{"input", c.input}, {"output", c.output}, {"interpolation", c.interpolation}});
    a["channels"].push_back({{"sampler", s}, {"target", {{"node", c.node}, {"path", c.path}}}});
  }
  if (!extras.is_null()) a["extras"] = std::move(extras);
  return d.push("animations", std::move(a));
}

// A node named `name` under Anchor showing `mesh`, animated along s at `keys`.
void add_spring_node(Doc& d, int mesh, const char* name, const Spring& s, const Keys& keys, const char* interpolation,
                     std::vector<Channel>& channels, int parent = 0) {
  const auto times = key_times(keys);
  const int node = d.add_node(json{{"name", name}, {"mesh", mesh}}, parent);
  const int input = d.add_floats(times, 1);
  const bool cubic = std::string(interpolation) == "CUBICSPLINE";
  const int output = d.add_floats(cubic ? spring_cubic_values(s, times) : spring_values(s, times), 3);
  channels.push_back({node, "translation", interpolation, input, output});
}

std::string base64(const std::string& in) {
  static const char* a = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  std::size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const unsigned v = (unsigned char)in[i] << 16 | (unsigned char)in[i + 1] << 8 | (unsigned char)in[i + 2];
    out += a[v >> 18 & 63], out += a[v >> 12 & 63], out += a[v >> 6 & 63], out += a[v & 63];
  }
  if (i + 1 == in.size()) {
    const unsigned v = (unsigned char)in[i] << 16;
    out += a[v >> 18 & 63], out += a[v >> 12 & 63], out += "==";
  } else if (i + 2 == in.size()) {
    const unsigned v = (unsigned char)in[i] << 16 | (unsigned char)in[i + 1] << 8;
    out += a[v >> 18 & 63], out += a[v >> 12 & 63], out += a[v >> 6 & 63], out += '=';
  }
  return out;
}

void write_bytes(const fs::path& p, const std::string& bytes) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!f) throw std::runtime_error(p.string() + ": cannot write");
}

enum class Form { separate_bin, data_uri, glb };

void emit(Doc& d, const fs::path& dir, const std::string& stem, Form form) {
  json& j = d.root();
  std::string bin = d.bin();
  while (bin.size() % 4) bin.push_back('\0');
  json buffer{{"byteLength", bin.size()}};
  if (form == Form::separate_bin) buffer["uri"] = stem + ".bin";
  if (form == Form::data_uri) buffer["uri"] = "data:application/octet-stream;base64," + base64(bin);
  j["buffers"] = json::array({buffer});
  if (form == Form::glb) {
    std::string text = j.dump();
    while (text.size() % 4) text.push_back(' ');
    auto u32 = [](std::uint32_t v) {
      std::string s(4, '\0');
      for (int k = 0; k < 4; ++k) s[k] = static_cast<char>(v >> (8 * k) & 0xff);
      return s;
    };
    const std::uint32_t total = 12 + 8 + text.size() + 8 + bin.size();
    write_bytes(dir / (stem + ".glb"), "glTF" + u32(2) + u32(total) + u32(text.size()) + "JSON" + text +
                                           u32(bin.size()) + std::string("BIN\0", 4) + bin);
    return;
  }
  if (form == Form::separate_bin) write_bytes(dir / (stem + ".bin"), bin);
  write_bytes(dir / (stem + ".gltf"), j.dump(2) + "\n");
}

// ---- PNG by hand: stored (uncompressed) deflate blocks, CRC-32 per chunk, Adler-32 over the rows.

std::uint32_t crc32(const std::string& s) {
  std::uint32_t c = 0xffffffffu;
  for (unsigned char b : s) {
    c ^= b;
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xedb88320u & (0u - (c & 1u)));
  }
  return ~c;
}

std::uint32_t adler32(const std::string& s) {
  std::uint32_t a = 1, b = 0;
  for (unsigned char x : s) a = (a + x) % 65521u, b = (b + a) % 65521u;
  return b << 16 | a;
}

std::string be32(std::uint32_t v) {
  std::string s(4, '\0');
  for (int k = 0; k < 4; ++k) s[k] = static_cast<char>(v >> (24 - 8 * k) & 0xff);
  return s;
}

std::string png_chunk(const char* type, const std::string& data) {
  const std::string body = std::string(type, 4) + data;
  return be32(static_cast<std::uint32_t>(data.size())) + body + be32(crc32(body));
}

// An 8x8 RGB checkerboard (2x2-pixel squares).
std::string checker_png() {
  constexpr int n = 8;
  std::string raw;
  for (int y = 0; y < n; ++y) {
    raw.push_back('\0');  // filter type None
    for (int x = 0; x < n; ++x) {
      const bool light = ((x / 2) + (y / 2)) % 2 == 0;
      const char rgb[3] = {static_cast<char>(light ? 0xf0 : 0x20), static_cast<char>(light ? 0xf0 : 0x60),
                           static_cast<char>(light ? 0xf0 : 0xc0)};
      raw.append(rgb, 3);
    }
  }
  // zlib header (deflate, 32K window, no dictionary, check bits), one final stored block.
  std::string z{'\x78', '\x01', '\x01'};
  const auto len = static_cast<std::uint16_t>(raw.size()), nlen = static_cast<std::uint16_t>(~len);
  z += static_cast<char>(len & 0xff), z += static_cast<char>(len >> 8);
  z += static_cast<char>(nlen & 0xff), z += static_cast<char>(nlen >> 8);
  z += raw + be32(adler32(raw));
  std::string ihdr = be32(n) + be32(n);
  ihdr += std::string{'\x08', '\x02', '\x00', '\x00', '\x00'};  // 8-bit RGB, deflate, no filter, no interlace
  return std::string("\x89PNG\r\n\x1a\n", 8) + png_chunk("IHDR", ihdr) + png_chunk("IDAT", z) + png_chunk("IEND", "");
}

// ---- the files

void spring_simple(const fs::path& dir, const std::string& stem, const Spring& s, const Keys& k, const char* interp,
                   Form form) {
  Doc d;
  const int mesh = add_tetra_mesh(d);
  std::vector<Channel> ch;
  add_spring_node(d, mesh, "Mass", s, k, interp, ch);
  add_animation(d, "Spring", ch);
  emit(d, dir, stem, form);
}

void spring_sparse(const fs::path& dir) {
  Doc d;
  const int mesh = add_tetra_mesh(d);
  const int node = d.add_node(json{{"name", "Mass"}, {"mesh", mesh}});
  const auto times = key_times(sparse_keys);
  const int input = d.add_floats(times, 1);
  const auto truth = Doc::to_floats(spring_values(appendix_a, times));
  auto base = truth;
  std::vector<std::uint16_t> odd;
  std::vector<float> odd_values;
  for (int i = 1; i < sparse_keys.count; i += 2) {
    odd.push_back(static_cast<std::uint16_t>(i));
    for (int c = 0; c < 3; ++c) odd_values.push_back(truth[3 * i + c]), base[3 * i + c] = 0.0f;
  }
  const int base_view = d.add_view(Doc::bytes_of(base));
  // min/max describe the effective (sparse-substituted) values.
  const int output = d.add_float_accessor(base_view, truth, 3);
  std::string idx_bytes(odd.size() * 2, '\0');
  std::memcpy(idx_bytes.data(), odd.data(), idx_bytes.size());
  const int idx_view = d.add_view(idx_bytes);
  const int val_view = d.add_view(Doc::bytes_of(odd_values));
  d.root()["accessors"][output]["sparse"] = {{"count", odd.size()},
                                             {"indices", {{"bufferView", idx_view}, {"componentType", kUShort}}},
                                             {"values", {{"bufferView", val_view}}}};
  add_animation(d, "Spring", {{node, "translation", "LINEAR", input, output}});
  emit(d, dir, "spring_sparse", Form::separate_bin);
}

void multi_anim(const fs::path& dir) {
  Doc d;
  const int mesh = add_tetra_mesh(d);
  std::vector<Channel> bounce, sway;
  add_spring_node(d, mesh, "MassA", bounce_spring, bounce_keys, "LINEAR", bounce);
  add_spring_node(d, mesh, "MassB", sway_spring, sway_keys, "LINEAR", sway);
  add_animation(d, "Bounce", bounce);
  add_animation(d, "Sway", sway);
  emit(d, dir, "multi_anim", Form::glb);
}

void chain(const fs::path& dir) {
  Doc d;
  const int mesh = add_tetra_mesh(d);
  std::vector<Channel> ch;
  int parent = 0;
  for (int i = 0; i < chain_links; ++i) {
    add_spring_node(d, mesh, ("Link" + std::to_string(i)).c_str(), chain_spring(i), chain_keys, "LINEAR", ch, parent);
    parent = ch.back().node;
  }
  add_animation(d, "Rope", ch);
  emit(d, dir, "chain", Form::separate_bin);
}

// The rope test chains' top: keyed (LINEAR, rope_top_frames + 1 keys) on rope_top(t) over the clip.
Channel rope_swing(Doc& d, int node) {
  std::vector<double> times, values;
  for (int k = 0; k <= rope_top_frames; ++k) {
    const double t = rope_clip * k / rope_top_frames;
    times.push_back(t);
    const Vec3 x = rope_top(t);
    values.insert(values.end(), {x[0], x[1], x[2]});
  }
  const int input = d.add_floats(times, 1);
  return {node, "translation", "LINEAR", input, d.add_floats(values, 3)};
}

// The rope acceptance chain: RopeTop under Anchor at (0, 2, 0) with seven links 0.25 m apart hanging along
// -y, none animated; the top keyed (LINEAR, 30 fps) swinging sideways x = A (1 - cos(pi t)) over 2 s.
void rope_chain(const fs::path& dir) {
  Doc d;
  int parent = d.add_node(json{{"name", "RopeTop"}, {"translation", {0, 2, 0}}});
  const int top = parent;
  for (int i = 1; i < rope_nodes; ++i)
    parent = d.add_node(json{{"name", "RopeLink" + std::to_string(i)}, {"translation", {0, -rope_segment, 0}}}, parent);
  add_animation(d, "Swing", {rope_swing(d, top)});
  emit(d, dir, "rope_chain", Form::separate_bin);
}

// The joints of a spring from `first` down `links` new links, each at `step` from the previous, the hair's
// settings on every joint that heads a bone (hitRadius as given).
json hair_joints(Doc& d, int first, int links, const json& step, const std::string& name, double hit_radius) {
  json joints = json::array();
  const json settings{{"hitRadius", hit_radius},
                      {"stiffness", vrm_stiffness},
                      {"gravityPower", vrm_gravity_power},
                      {"gravityDir", {0, -1, 0}},
                      {"dragForce", vrm_drag_force}};
  json j{{"node", first}};
  j.update(settings);
  joints.push_back(std::move(j));
  int parent = first;
  for (int i = 1; i <= links; ++i) {
    parent = d.add_node(json{{"name", name + "Link" + std::to_string(i)}, {"translation", step}}, parent);
    json k{{"node", parent}};
    if (i < links) k.update(settings);
    joints.push_back(std::move(k));
  }
  return joints;
}

// The unanimated "Tail" spring of both VRM files: Tail at (0, 1, -0.2), links along -z, schema defaults.
json tail_joints(Doc& d) {
  json joints = json::array();
  int parent = d.add_node(json{{"name", "Tail"}, {"translation", {0, 1, -0.2}}});
  joints.push_back(json{{"node", parent}});
  for (int i = 1; i < vrm_tail_nodes; ++i) {
    parent = d.add_node(json{{"name", "TailLink" + std::to_string(i)}, {"translation", {0, 0, -rope_segment}}}, parent);
    joints.push_back(json{{"node", parent}});
  }
  return joints;
}

// The VRM 1.0 spring file (testdata_motions.h, vrm_springs): "Hair" keyed like the rope chain's top.
void vrm_springs(const fs::path& dir) {
  Doc d;
  const int top = d.add_node(json{{"name", "Hair"}, {"translation", {0, 2, 0}}});
  const json hair = hair_joints(d, top, vrm_hair_nodes - 1, {0, -rope_segment, 0}, "Hair", vrm_hit_radius);
  const json tail = tail_joints(d);
  add_animation(d, "Swing", {rope_swing(d, top)});
  auto& j = d.root();
  j["extensionsUsed"] = json::array({"VRMC_springBone"});
  j["extensions"]["VRMC_springBone"] = {
      {"specVersion", "1.0"},
      {"colliders", json::array({json{{"node", 0}, {"shape", {{"sphere", {{"offset", {0, 1.5, 0.3}}, {"radius", 0.1}}}}}}})},
      {"colliderGroups", json::array({json{{"name", "Body"}, {"colliders", {0}}}})},
      {"springs", json::array({json{{"name", "Hair"}, {"joints", hair}, {"colliderGroups", {0}}},
                               json{{"name", "Tail"}, {"joints", tail}, {"colliderGroups", {0}}}})}};
  emit(d, dir, "vrm_springs", Form::separate_bin);
}

// A VRM 1.0 avatar's hair moved only by its head (testdata_motions.h, vrm_head): the spring's first joint
// carries no keys.
void vrm_head(const fs::path& dir) {
  Doc d;
  const int head = d.add_node(json{{"name", "Head"}, {"translation", {0, 2, 0}}});
  const int hair = d.add_node(
      json{{"name", "HeadHair"}, {"translation", {vrm_hair_offset[0], vrm_hair_offset[1], vrm_hair_offset[2]}}}, head);
  const json hair_spring = hair_joints(d, hair, vrm_hair_nodes - 1, {0, -rope_segment, 0}, "HeadHair", 0);
  const json tail = tail_joints(d);
  const Channel swing = rope_swing(d, head);
  std::vector<double> turn;
  for (int k = 0; k <= rope_top_frames; ++k) {
    const double a = vrm_head_yaw(rope_clip * k / rope_top_frames);
    turn.insert(turn.end(), {0.0, std::sin(a / 2), 0.0, std::cos(a / 2)});
  }
  add_animation(d, "Swing", {swing, {head, "rotation", "LINEAR", swing.input, d.add_floats(turn, 4)}});
  auto& j = d.root();
  j["extensionsUsed"] = json::array({"VRMC_springBone"});
  j["extensions"]["VRMC_springBone"] = {
      {"specVersion", "1.0"},
      {"springs", json::array({json{{"name", "HeadHair"}, {"joints", hair_spring}}, json{{"name", "Tail"}, {"joints", tail}}})}};
  emit(d, dir, "vrm_head", Form::separate_bin);
}

// The avatars of testdata_motions.h (vrm_avatar, vrm_avatar_colliders, vrm_avatar_scaled, vrm0_avatar; with
// `center`: vrm_avatar_center, vrm0_avatar_center): a humanoid whose head turns, nods and whose hips sway, with a hair
// spring on the head.
enum class AvatarKind { vrm1, vrm1_colliders, vrm1_scaled, vrm0 };
void vrm_avatar(const fs::path& dir, const std::string& stem, AvatarKind kind, bool center = false) {
  Doc d;
  const int hips = d.add_node(json{{"name", "Hips"}, {"translation", {0, 1, 0}}});
  const int spine = d.add_node(json{{"name", "Spine"}, {"translation", {0, 0.2, 0}}}, hips);
  // vrm_avatar_scaled: the head scaled, what hangs from it given in its scaled units (the same world pose).
  const double hs = kind == AvatarKind::vrm1_scaled ? avatar_head_scale : 1.0;
  json head_node{{"name", "Head"}, {"translation", {0, avatar_head[1] - 0.2, 0}}};
  if (hs != 1) head_node["scale"] = {hs, hs, hs};
  const int head = d.add_node(head_node, spine);
  const auto vec = [hs](const Vec3& v) { return json::array({v[0] / hs, v[1] / hs, v[2] / hs}); };
  std::map<std::string, int> bones{{"hips", hips}, {"spine", spine}, {"head", head}};
  for (const char* side : {"left", "right"}) {
    const double x = std::string(side) == "left" ? 0.1 : -0.1;
    const std::string S = std::string(side) == "left" ? "Left" : "Right";
    int n = d.add_node(json{{"name", S + "UpperLeg"}, {"translation", {x, -0.05, 0}}}, hips);
    bones[std::string(side) + "UpperLeg"] = n;
    bones[std::string(side) + "LowerLeg"] = n = d.add_node(json{{"name", S + "LowerLeg"}, {"translation", {0, -0.45, 0}}}, n);
    bones[std::string(side) + "Foot"] = d.add_node(json{{"name", S + "Foot"}, {"translation", {0, -0.45, 0}}}, n);
    n = d.add_node(json{{"name", S + "UpperArm"}, {"translation", {2 * x, 0.25, 0}}}, spine);
    bones[std::string(side) + "UpperArm"] = n;
    bones[std::string(side) + "LowerArm"] = n = d.add_node(json{{"name", S + "LowerArm"}, {"translation", {2.5 * x, 0, 0}}}, n);
    bones[std::string(side) + "Hand"] = d.add_node(json{{"name", S + "Hand"}, {"translation", {2.5 * x, 0, 0}}}, n);
  }
  std::vector<int> hair{d.add_node(json{{"name", "HairRoot"}, {"translation", vec(avatar_hair_root)}}, head)};
  for (int i = 1; i < avatar_hair_joints; ++i)
    hair.push_back(d.add_node(json{{"name", "HairLink" + std::to_string(i)}, {"translation", {0, -avatar_hair_segment / hs, 0}}}, hair.back()));

  // The clips: keys at avatar_key_rate over avatar_clip.
  std::vector<double> times;
  for (int k = 0; k <= static_cast<int>(std::lround(avatar_clip * avatar_key_rate)); ++k) times.push_back(k / avatar_key_rate);
  const int input = d.add_floats(times, 1);
  const auto turn = [&](const Vec3& axis, double amplitude) {
    std::vector<double> q;
    for (double t : times) {
      const double a = amplitude * avatar_wave(t);
      q.insert(q.end(), {axis[0] * std::sin(a / 2), axis[1] * std::sin(a / 2), axis[2] * std::sin(a / 2), std::cos(a / 2)});
    }
    return d.add_floats(q, 4);
  };
  std::vector<double> sway;
  for (double t : times) sway.insert(sway.end(), {avatar_sway * avatar_wave(t), 1.0, 0.0});
  add_animation(d, "Turn", {{head, "rotation", "LINEAR", input, turn({0, 1, 0}, avatar_turn)}});
  add_animation(d, "Nod", {{head, "rotation", "LINEAR", input, turn({1, 0, 0}, avatar_nod)}});
  if (center)
    add_animation(d, "Sway", {{hips, "translation", "LINEAR", input, d.add_floats(sway, 3)},
                              {hips, "rotation", "LINEAR", input, turn({0, 1, 0}, avatar_center_yaw)}});
  else
    add_animation(d, "Sway", {{hips, "translation", "LINEAR", input, d.add_floats(sway, 3)}});

  auto& j = d.root();
  if (kind == AvatarKind::vrm0) {
    json human = json::array();
    for (const auto& [bone, node] : bones) human.push_back(json{{"bone", bone}, {"node", node}});
    const auto xyz = [](const Vec3& v) { return json{{"x", v[0]}, {"y", v[1]}, {"z", v[2]}}; };
    // VRM 0.x collider offsets have z flipped against glTF's (three-vrm negates it).
    const Vec3 offset{avatar_sphere_offset[0], avatar_sphere_offset[1], -avatar_sphere_offset[2]};
    j["extensionsUsed"] = json::array({"VRM"});
    j["extensions"]["VRM"] = {
        {"specVersion", "0.0"},
        {"meta", {{"title", stem}, {"author", "pinnbake_gen_testdata"}, {"allowedUserName", "Everyone"}, {"licenseName", "CC0"}}},
        {"humanoid", {{"humanBones", human}}},
        {"secondaryAnimation",
         {{"boneGroups", json::array({json{{"comment", "Hair"},
                                          {"stiffiness", avatar_stiffness},
                                          {"gravityPower", avatar_gravity_power},
                                          {"gravityDir", xyz({0, -1, 0})},
                                          {"dragForce", avatar_drag_force},
                                          {"hitRadius", avatar_hit_radius},
                                          {"bones", {hair.front()}},
                                          {"colliderGroups", {0}}}})},
          {"colliderGroups", json::array({json{{"node", head}, {"colliders", json::array({json{{"offset", xyz(offset)}, {"radius", avatar_sphere_radius}}})}}})}}}};
    if (center) j["extensions"]["VRM"]["secondaryAnimation"]["boneGroups"][0]["center"] = hips;
    emit(d, dir, stem, Form::separate_bin);
    return;
  }
  json human = json::object();
  for (const auto& [bone, node] : bones) human[bone] = json{{"node", node}};
  json joints = json::array();
  for (std::size_t i = 0; i < hair.size(); ++i) {
    json k{{"node", hair[i]}};
    if (i + 1 < hair.size())
      k.update(json{{"hitRadius", avatar_hit_radius},
                    {"stiffness", avatar_stiffness},
                    {"gravityPower", avatar_gravity_power},
                    {"gravityDir", {0, -1, 0}},
                    {"dragForce", avatar_drag_force}});
    joints.push_back(std::move(k));
  }
  json spring{{"name", "Hair"}, {"joints", joints}};
  if (center) spring["center"] = hips;
  json ext{{"specVersion", "1.0"}};
  if (kind == AvatarKind::vrm1_colliders || kind == AvatarKind::vrm1_scaled) {
    ext["colliders"] = json::array(
        {json{{"node", head}, {"shape", {{"sphere", {{"offset", vec(avatar_sphere_offset)}, {"radius", avatar_sphere_radius}}}}}},
         json{{"node", head},
              {"shape", {{"capsule", {{"offset", vec(avatar_capsule_offset)}, {"tail", vec(avatar_capsule_tail)}, {"radius", avatar_capsule_radius}}}}}}});
    ext["colliderGroups"] = json::array({json{{"name", "Head"}, {"colliders", {0, 1}}}});
    spring["colliderGroups"] = {0};
  }
  ext["springs"] = json::array({spring});
  j["extensionsUsed"] = json::array({"VRMC_vrm", "VRMC_springBone"});
  j["extensions"]["VRMC_vrm"] = {
      {"specVersion", "1.0"},
      {"meta", {{"name", stem}, {"authors", {"pinnbake_gen_testdata"}}, {"licenseUrl", "https://vrm.dev/licenses/1.0/"}}},
      {"humanoid", {{"humanBones", human}}}};
  j["extensions"]["VRMC_springBone"] = ext;
  emit(d, dir, stem, Form::separate_bin);
}

void passthrough(const fs::path& dir) {
  Doc d;
  auto& j = d.root();
  // Textured tetrahedron.
  const int pos = d.add_floats(kTetraPositions, 3, kArrayBuffer);
  const int uv = d.add_floats({0, 0, 1, 0, 0, 1, 1, 1}, 2, kArrayBuffer);
  const int idx = d.add_indices(kTetraIndices);
  d.push("samplers", json{{"magFilter", 9728}, {"minFilter", 9728}, {"wrapS", 10497}, {"wrapT", 10497}});
  d.push("images", json{{"uri", "checker.png"}, {"mimeType", "image/png"}, {"name", "Checker"}});
  d.push("textures", json{{"sampler", 0}, {"source", 0}});
  d.push("materials", json{{"name", "Checker"},
                           {"doubleSided", true},
                           {"pbrMetallicRoughness",
                            {{"baseColorTexture", {{"index", 0}}}, {"metallicFactor", 0.0}, {"roughnessFactor", 0.9}}}});
  const int plain = add_material(d, "Plain", {0.2, 0.6, 0.9, 1.0});
  const int textured = d.push(
      "meshes", json{{"name", "CheckerTetra"},
                     {"primitives", json::array({json{{"attributes", {{"POSITION", pos}, {"TEXCOORD_0", uv}}},
                                                      {"indices", idx},
                                                      {"material", 0}}})}});
  // Morph tetrahedron: target 0 lifts the apex, target 1 spreads the base.
  const int t0 = d.add_floats({0, 0.4, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0}, 3, kArrayBuffer);
  const int t1 = d.add_floats({0, 0, 0, 0.2, 0, -0.2, -0.2, 0, -0.2, -0.2, 0, 0.2}, 3, kArrayBuffer);
  const int morph = d.push(
      "meshes", json{{"name", "MorphTetra"},
                     {"weights", {0.0, 0.0}},
                     {"primitives", json::array({json{{"attributes", {{"POSITION", pos}}},
                                                      {"indices", idx},
                                                      {"material", plain},
                                                      {"targets", json::array({json{{"POSITION", t0}},
                                                                               json{{"POSITION", t1}}})}}})}});
  d.push("cameras", json{{"name", "View"},
                         {"type", "perspective"},
                         {"perspective", {{"yfov", 0.8}, {"znear", 0.1}, {"zfar", 100.0}, {"aspectRatio", 1.5}}}});

  const auto times = key_times(passthrough_keys);
  const int input = d.add_floats(times, 1);
  const int mass = d.add_node(json{{"name", "Mass"},
                                   {"mesh", textured},
                                   {"extras", {{"role", "spring mass"}, {"mass_kg", 1.0}}}});
  const int spinner = d.add_node(json{{"name", "Spinner"}, {"mesh", textured}, {"translation", {2.0, 0.0, 0.0}}});
  const int spinner2 = d.add_node(json{{"name", "Spinner2"}, {"mesh", textured}, {"translation", {-2.0, 0.0, 0.0}}});
  const int morph_node = d.add_node(json{{"name", "Morph"}, {"mesh", morph}, {"translation", {0.0, -2.0, 0.0}}});
  d.add_node(json{{"name", "Camera"}, {"camera", 0}, {"translation", {0.0, 1.0, 12.0}}});

  std::vector<double> scale, rot, rot_cubic, weights;
  for (double t : times) {
    for (double x : passthrough_scale.position(t)) scale.push_back(1.0 + x);
    const auto q = passthrough_rotation(t), dq = passthrough_rotation_rate(t);
    rot.insert(rot.end(), q.begin(), q.end());
    rot_cubic.insert(rot_cubic.end(), dq.begin(), dq.end());
    rot_cubic.insert(rot_cubic.end(), q.begin(), q.end());
    rot_cubic.insert(rot_cubic.end(), dq.begin(), dq.end());
    for (double w : passthrough_weights(t)) weights.push_back(w);
  }
  const int out_translation = d.add_floats(spring_values(appendix_a, times), 3);
  const int out_scale = d.add_floats(scale, 3);
  const int out_rot = d.add_floats(rot, 4);
  const int out_rot_cubic = d.add_floats(rot_cubic, 4);
  const int out_weights = d.add_floats(weights, 1);
  add_animation(d, "Everything",
                {{mass, "translation", "LINEAR", input, out_translation},
                 {mass, "scale", "LINEAR", input, out_scale},
                 {spinner, "rotation", "LINEAR", input, out_rot},
                 {spinner2, "rotation", "CUBICSPLINE", input, out_rot_cubic},
                 {morph_node, "weights", "LINEAR", input, out_weights}},
                json{{"author", "pinnbake_gen_testdata"}, {"take", 3}, {"tags", {"spring", "passthrough"}}});
  j["extras"] = {{"purpose", "every object kind the writer must carry over"}};
  emit(d, dir, "passthrough", Form::separate_bin);
  write_bytes(dir / "checker.png", checker_png());
}

void holds(const fs::path& dir) {
  Doc d;
  const int mesh = add_tetra_mesh(d);
  std::vector<Channel> ch;
  {
    std::vector<double> times, values;
    for (std::size_t i = 0; i < hold_y.size(); ++i) {
      times.push_back(static_cast<double>(i));
      values.insert(values.end(), {0.0, hold_y[i], 0.0});
    }
    const int node = d.add_node(json{{"name", "Hold"}, {"mesh", mesh}});
    ch.push_back({node, "translation", "LINEAR", d.add_floats(times, 1), d.add_floats(values, 3)});
  }
  add_spring_node(d, mesh, "Step", appendix_a, step_keys, "STEP", ch);
  {
    const auto times = key_times(still_keys);
    std::vector<double> values;
    for (std::size_t i = 0; i < times.size(); ++i) values.insert(values.end(), still_position.begin(), still_position.end());
    const int node = d.add_node(json{{"name", "Still"}, {"mesh", mesh}});
    ch.push_back({node, "translation", "LINEAR", d.add_floats(times, 1), d.add_floats(values, 3)});
  }
  add_animation(d, "Holds", ch);
  emit(d, dir, "holds", Form::separate_bin);
}

// The README demo (testdata_motions.h, demo_*): Spring on a spring, Bounce and Sway on none.
void demo(const fs::path& dir) {
  Doc d;
  const int mesh = add_tetra_mesh(d);
  std::vector<Channel> ch;
  add_spring_node(d, mesh, demo_spring.name, demo_spring.spring, demo_spring.keys, "LINEAR", ch);
  auto track = [&](const char* name, const std::vector<double>& times, const std::vector<double>& values) {
    const int node = d.add_node(json{{"name", name}, {"mesh", mesh}});
    ch.push_back({node, "translation", "LINEAR", d.add_floats(times, 1), d.add_floats(values, 3)});
  };
  std::vector<double> times = key_times(demo_bounce_keys), values;
  for (int i = 0; i < demo_bounce_keys.count; ++i)
    for (double x : demo_bounce_key(i)) values.push_back(x);
  track("Bounce", times, values);
  times = key_times(demo_sway_keys), values.clear();
  for (double t : times)
    for (double x : demo_sway_position(t)) values.push_back(x);
  track("Sway", times, values);
  add_animation(d, "Demo", ch);
  emit(d, dir, "demo", Form::separate_bin);
}

// Rotational springs: Single (LINEAR), Flipped (the same keys, every other one negated: q and -q),
// Cubic (CUBICSPLINE, exact dq/dt tangents), Stepped (STEP), all about torsion_axis from torsion_rest, and
// Damped (a 3-axis damped rotation vector, LINEAR).
void torsion(const fs::path& dir) {
  Doc d;
  const int mesh = add_tetra_mesh(d);
  const json rest = {torsion_rest[0], torsion_rest[1], torsion_rest[2], torsion_rest[3]};
  const int single = d.add_node(json{{"name", "Single"}, {"mesh", mesh}, {"rotation", rest}, {"translation", {-3.0, 0.0, 0.0}}});
  const int flipped = d.add_node(json{{"name", "Flipped"}, {"mesh", mesh}, {"rotation", rest}, {"translation", {-1.0, 0.0, 0.0}}});
  const int cubic = d.add_node(json{{"name", "Cubic"}, {"mesh", mesh}, {"rotation", rest}, {"translation", {1.0, 0.0, 0.0}}});
  const int stepped = d.add_node(json{{"name", "Stepped"}, {"mesh", mesh}, {"rotation", rest}, {"translation", {3.0, 0.0, 0.0}}});
  const int damped = d.add_node(json{{"name", "Damped"}, {"mesh", mesh}, {"translation", {0.0, 2.0, 0.0}}});
  const auto times = key_times(torsion_keys);
  std::vector<double> rot, flip, rot_cubic;
  for (std::size_t i = 0; i < times.size(); ++i) {
    const Quat q = torsion_rotation(times[i]), dq = torsion_rotation_rate(times[i]);
    const double sign = i % 2 ? -1.0 : 1.0;
    for (double x : q) rot.push_back(x), flip.push_back(sign * x);
    rot_cubic.insert(rot_cubic.end(), dq.begin(), dq.end());
    rot_cubic.insert(rot_cubic.end(), q.begin(), q.end());
    rot_cubic.insert(rot_cubic.end(), dq.begin(), dq.end());
  }
  const auto damped_times = key_times(torsion_damped_keys);
  std::vector<double> rot_damped;
  for (double t : damped_times)
    for (double x : torsion_damped_rotation(t)) rot_damped.push_back(x);
  const int input = d.add_floats(times, 1), damped_input = d.add_floats(damped_times, 1);
  const int out_rot = d.add_floats(rot, 4), out_flip = d.add_floats(flip, 4), out_cubic = d.add_floats(rot_cubic, 4);
  const int out_damped = d.add_floats(rot_damped, 4);
  add_animation(d, "Torsion",
                {{single, "rotation", "LINEAR", input, out_rot},
                 {flipped, "rotation", "LINEAR", input, out_flip},
                 {cubic, "rotation", "CUBICSPLINE", input, out_cubic},
                 {stepped, "rotation", "STEP", input, out_rot},
                 {damped, "rotation", "LINEAR", damped_input, out_damped}});
  emit(d, dir, "torsion", Form::separate_bin);
}

// A rotation track with a hold (torsion_hold_*), sign flips among its keys.
void torsion_holds(const fs::path& dir) {
  Doc d;
  const int mesh = add_tetra_mesh(d);
  const json rest = {torsion_rest[0], torsion_rest[1], torsion_rest[2], torsion_rest[3]};
  const int node = d.add_node(json{{"name", "HeldTurn"}, {"mesh", mesh}, {"rotation", rest}});
  std::vector<double> times, rot;
  for (const double t : torsion_hold_times()) {
    const int k = static_cast<int>(times.size());
    const bool flip = std::find(torsion_hold_flipped.begin(), torsion_hold_flipped.end(), k) != torsion_hold_flipped.end();
    times.push_back(t);
    for (double x : torsion_hold_rotation(t)) rot.push_back(flip ? -x : x);
  }
  add_animation(d, "HeldTurn", {{node, "rotation", "LINEAR", d.add_floats(times, 1), d.add_floats(rot, 4)}});
  emit(d, dir, "torsion_holds", Form::separate_bin);
}

// Tracks with few keys (testdata_motions.h, few_keys): translations and rotations, LINEAR and CUBICSPLINE.
void few_keys(const fs::path& dir) {
  Doc d;
  const int mesh = add_tetra_mesh(d);
  std::vector<Channel> ch;
  auto track = [&](const char* name, const char* path, const char* interpolation, const std::vector<double>& times,
                   const std::vector<double>& values, int components) {
    const int node = d.add_node(json{{"name", name}, {"mesh", mesh}});
    ch.push_back({node, path, interpolation, d.add_floats(times, 1), d.add_floats(values, components)});
  };
  track("FewLift2", "translation", "LINEAR", {0, 1.25}, {0, 0, 0, 0, 1, 0.2}, 3);
  track("FewDrift2", "translation", "LINEAR", {0, 10}, {100, 2, -1, 101, -3, 0.5}, 3);
  track("FewHop3", "translation", "LINEAR", {0, 0.8, 2}, {0, 0, 0, 0.5, 1, 0, 1, 0, 0}, 3);
  track("FewEase2", "translation", "CUBICSPLINE", {0, 1}, {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2, 0, 0, 0, 0, 0}, 3);
  add_spring_node(d, mesh, "FewStiff5", few_stiff, few_stiff_keys, "LINEAR", ch);
  auto about = [](double degrees) {
    const double a = degrees * pi / 180;
    return qexp({few_axis[0] * a, few_axis[1] * a, few_axis[2] * a});
  };
  auto rotations = [&](std::initializer_list<double> degrees) {
    std::vector<double> v;
    for (double a : degrees)
      for (double x : about(a)) v.push_back(x);
    return v;
  };
  track("FewLid2", "rotation", "LINEAR", {1.25, 2.5}, {0, 0, 0, -1, 1, 0, 0, 0}, 4);
  track("FewNod2", "rotation", "LINEAR", {0, 0.5}, rotations({0, 4}), 4);
  track("FewTurn3", "rotation", "LINEAR", {0, 0.6, 2}, rotations({0, 60, 100}), 4);
  std::vector<double> swing(4, 0.0);  // in-tangent, value, out-tangent per key
  for (double a : {0.0, 90.0}) {
    for (double x : about(a)) swing.push_back(x);
    swing.insert(swing.end(), 8, 0.0);
  }
  swing.resize(24);
  track("FewSwing2", "rotation", "CUBICSPLINE", {0, 0.8}, swing, 4);
  add_spring_node(d, mesh, "FewDense", few_stiff, few_dense_keys, "LINEAR", ch);
  add_animation(d, "FewKeys", ch);
  emit(d, dir, "few_keys", Form::separate_bin);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: pinnbake_gen_testdata OUTDIR\n";
    return 1;
  }
  try {
    const fs::path dir = argv[1];
    fs::create_directories(dir);
    spring_simple(dir, "spring_linear", appendix_a, linear_keys, "LINEAR", Form::separate_bin);
    spring_simple(dir, "spring_step", appendix_a, linear_keys, "STEP", Form::separate_bin);
    spring_simple(dir, "spring_cubic", appendix_a, cubic_keys, "CUBICSPLINE", Form::glb);
    spring_simple(dir, "spring_appendix_a", appendix_a, appendix_keys, "CUBICSPLINE", Form::glb);
    spring_simple(dir, "spring_keys5", keys5_spring, keys5_keys, "LINEAR", Form::separate_bin);
    spring_simple(dir, "spring_damped", damped_spring, damped_keys, "LINEAR", Form::separate_bin);
    spring_simple(dir, "spring_long", long_spring, long_keys, "LINEAR", Form::data_uri);
    spring_simple(dir, "spring_damped15", damped15_spring, damped15_keys, "LINEAR", Form::separate_bin);
    holds(dir);
    spring_sparse(dir);
    spring_simple(dir, "spring_embedded", appendix_a, embedded_keys, "LINEAR", Form::data_uri);
    multi_anim(dir);
    chain(dir);
    rope_chain(dir);
    vrm_springs(dir);
    vrm_head(dir);
    vrm_avatar(dir, "vrm_avatar", AvatarKind::vrm1);
    vrm_avatar(dir, "vrm_avatar_colliders", AvatarKind::vrm1_colliders);
    vrm_avatar(dir, "vrm0_avatar", AvatarKind::vrm0);
    vrm_avatar(dir, "vrm_avatar_scaled", AvatarKind::vrm1_scaled);
    vrm_avatar(dir, "vrm_avatar_center", AvatarKind::vrm1, true);
    vrm_avatar(dir, "vrm0_avatar_center", AvatarKind::vrm0, true);
    passthrough(dir);
    demo(dir);
    torsion(dir);
    torsion_holds(dir);
    few_keys(dir);
  } catch (const std::exception& e) {
    std::cerr << "pinnbake_gen_testdata: " << e.what() << "\n";
    return 3;
  }
  return 0;
}
