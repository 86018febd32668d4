#include "gltf/write.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include "core/error.h"
#include "gltf/evaluate.h"
#include "gltf/extract.h"
#include "gltf/validate.h"
#include "synthetic.h"
#include "test_util.h"

namespace pinnbake::gltf {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// A written number is the float32 nearest the double asked for: half an ulp, 2^-24 relative, is 6e-8.
constexpr double kFloat32Tolerance = 1e-6;  // relative to max(1, |value|)
// Dense resampling rate of the round-trip tests.
constexpr double kResampleFps = 60.0;
// Padding the writer may put before a view (keeping its 4-byte phase) and after the last one.
constexpr std::size_t kMaxPadPerView = 3;

std::uint32_t u32(const std::string& s, std::size_t at) {
  std::uint32_t v = 0;
  for (int i = 3; i >= 0; --i) v = v << 8 | static_cast<unsigned char>(s[at + i]);
  return v;
}

// The JSON of a .gltf or of a .glb's first chunk, read without the code under test.
json json_of(const fs::path& p) {
  const std::string bytes = test::slurp(p);
  if (bytes.size() >= 20 && bytes.compare(0, 4, "glTF") == 0) return json::parse(bytes.substr(20, u32(bytes, 12)));
  return json::parse(bytes);
}

// The Khronos validator reports, per input, run once.
const test::ValidatorReport& input_report(const fs::path& p) {
  static std::map<std::string, test::ValidatorReport> cache;
  auto it = cache.find(p.string());
  if (it == cache.end()) it = cache.emplace(p.string(), test::validate_with_khronos(p)).first;
  return it->second;
}

// Raw element bytes of an accessor (byteStride honoured), or, for sparse / view-less accessors, the
// decoded numbers' bytes: what "bit-identical" compares.
std::string raw_elements(const tinygltf::Model& m, int index) {
  const auto& a = m.accessors.at(index);
  if (a.bufferView < 0 || a.sparse.isSparse) {
    const std::vector<double> v = read_accessor(m, index);
    return std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(double));
  }
  const auto& view = m.bufferViews.at(a.bufferView);
  const auto& data = m.buffers.at(view.buffer).data;
  const std::size_t elem = element_byte_size(a.type, a.componentType);
  const std::size_t stride = view.byteStride ? view.byteStride : elem;
  std::string out;
  for (std::size_t i = 0; i < a.count; ++i) {
    const std::size_t at = view.byteOffset + a.byteOffset + i * stride;
    out.append(reinterpret_cast<const char*>(data.data() + at), elem);
  }
  return out;
}

// o[key], or an empty value of the same kind when absent (a reference: safe in range-for chains).
const json& member(const json& o, const char* key, bool object = false) {
  static const json empty_array = json::array(), empty_object = json::object();
  const auto it = o.find(key);
  return it != o.end() ? *it : object ? empty_object : empty_array;
}

// `j` without members that only spell out a schema default (tinygltf 2.7 drops some and writes
// others, e.g. texture wrap modes) and without empty `extensions` / `extras` objects, so that two
// documents meaning the same compare equal. A non-default value on either side still differs.
json without_defaults(json j) {
  static const std::multimap<std::string, json> defaults = {
      {"texCoord", 0},           {"wrapS", 10497},          {"wrapT", 10497},
      {"emissiveFactor", {0, 0, 0}}, {"alphaMode", "OPAQUE"}, {"alphaCutoff", 0.5},
      {"doubleSided", false},    {"metallicFactor", 1},     {"roughnessFactor", 1},
      {"baseColorFactor", {1, 1, 1, 1}}, {"scale", 1},      {"strength", 1},
      {"scale", {1, 1, 1}},      {"rotation", {0, 0, 0, 1}}, {"translation", {0, 0, 0}},
      {"mode", 4},               {"extensions", json::object()}, {"extras", json::object()}};
  if (j.is_array()) {
    for (auto& e : j) e = without_defaults(e);
  } else if (j.is_object()) {
    json out = json::object();
    for (auto& [key, value] : j.items()) {
      json v = without_defaults(value);
      bool is_default = false;
      for (auto [it, end] = defaults.equal_range(key); it != end; ++it) is_default |= it->second == v;
      if (!is_default && !(key == "pbrMetallicRoughness" && v.empty())) out[key] = std::move(v);
    }
    j = std::move(out);
  }
  return j;
}

// {key: o[key]}, or {} when o has no such member.
json pick(const json& o, const char* key) {
  json r = json::object();
  if (o.contains(key)) r[key] = o[key];
  return r;
}

// Accessors and bufferViews nothing in the document points at, counted from the JSON.
struct Unreferenced {
  int accessors = 0, views = 0;
};
Unreferenced unreferenced(const json& j) {
  std::set<int> acc, views;
  for (const auto& mesh : member(j, "meshes"))
    for (const auto& p : member(mesh, "primitives")) {
      for (const auto& [k, v] : member(p, "attributes", true).items()) acc.insert(v.get<int>());
      if (p.contains("indices")) acc.insert(p["indices"].get<int>());
      for (const auto& t : member(p, "targets"))
        for (const auto& [k, v] : t.items()) acc.insert(v.get<int>());
    }
  for (const auto& s : member(j, "skins"))
    if (s.contains("inverseBindMatrices")) acc.insert(s["inverseBindMatrices"].get<int>());
  for (const auto& a : member(j, "animations"))
    for (const auto& s : member(a, "samplers")) acc.insert(s["input"].get<int>()), acc.insert(s["output"].get<int>());
  for (const auto& a : member(j, "accessors")) {
    if (a.contains("bufferView")) views.insert(a["bufferView"].get<int>());
    if (a.contains("sparse")) {
      views.insert(a["sparse"]["indices"]["bufferView"].get<int>());
      views.insert(a["sparse"]["values"]["bufferView"].get<int>());
    }
  }
  for (const auto& im : member(j, "images"))
    if (im.contains("bufferView")) views.insert(im["bufferView"].get<int>());
  Unreferenced u;
  u.accessors = static_cast<int>(member(j, "accessors").size() - acc.size());
  u.views = static_cast<int>(member(j, "bufferViews").size() - views.size());
  return u;
}

// Bytes of one element of a tightly packed accessor (glTF 2.0 spec 3.6.2.4: matrix columns start on
// 4-byte boundaries), from the JSON's type and componentType.
std::size_t packed_element_bytes(const std::string& type, int component_type) {
  const std::size_t c = component_type == test::BYTE || component_type == test::UBYTE    ? 1
                        : component_type == test::SHORT || component_type == test::USHORT ? 2
                                                                                           : 4;
  const std::map<std::string, std::pair<std::size_t, std::size_t>> shape = {  // columns, rows
      {"SCALAR", {1, 1}}, {"VEC2", {1, 2}}, {"VEC3", {1, 3}}, {"VEC4", {1, 4}},
      {"MAT2", {2, 2}},   {"MAT3", {3, 3}}, {"MAT4", {4, 4}}};
  const auto [cols, rows] = shape.at(type);
  return cols == 1 ? rows * c : cols * ((rows * c + 3) / 4 * 4);
}

// Bytes of bufferViews that something reads but that neither an accessor nor a sparse part reads:
// views with a byteStride or read by an image count as read whole; views nothing reads are not counted.
std::size_t unread_view_bytes(const json& j) {
  const json& views = member(j, "bufferViews");
  std::vector<std::vector<std::pair<std::size_t, std::size_t>>> reads(views.size());
  std::vector<char> whole(views.size(), 0);
  for (const auto& im : member(j, "images"))
    if (im.contains("bufferView")) whole[im["bufferView"].get<std::size_t>()] = 1;
  const auto read = [&](const json& ref, std::size_t count, std::size_t elem) {
    const std::size_t v = ref["bufferView"].get<std::size_t>(), at = ref.value("byteOffset", std::size_t{0});
    if (views[v].contains("byteStride")) whole[v] = 1;
    reads[v].push_back({at, at + count * elem});
  };
  for (const auto& a : member(j, "accessors")) {
    const std::size_t elem = packed_element_bytes(a["type"], a["componentType"]);
    if (a.contains("bufferView")) read(a, a["count"], elem);
    if (a.contains("sparse")) {
      const json& sp = a["sparse"];
      read(sp["indices"], sp["count"], packed_element_bytes("SCALAR", sp["indices"]["componentType"]));
      read(sp["values"], sp["count"], elem);
    }
  }
  std::size_t unread = 0;
  for (std::size_t v = 0; v < views.size(); ++v) {
    if (whole[v] || reads[v].empty()) continue;
    std::sort(reads[v].begin(), reads[v].end());
    std::size_t covered = 0, end = 0;
    for (const auto& [b, e] : reads[v]) {
      if (e > std::max(b, end)) covered += e - std::max(b, end);
      end = std::max(end, e);
    }
    unread += views[v]["byteLength"].get<std::size_t>() - covered;
  }
  return unread;
}

// A dense stand-in for `t`: the key times plus a kResampleFps grid over the key range, values from the
// spec evaluation of the original; STEP stays STEP, anything else becomes LINEAR.
Track resample(const Track& t) {
  std::vector<double> times = t.times;
  const double t0 = t.times.front(), t1 = t.times.back();
  for (int k = 1; t0 + k / kResampleFps < t1; ++k) times.push_back(t0 + k / kResampleFps);
  std::sort(times.begin(), times.end());
  // Distinct in float32, as written.
  std::vector<double> kept;
  for (double x : times)
    if (kept.empty() || static_cast<float>(x) > static_cast<float>(kept.back())) kept.push_back(x);
  Track r = t;
  r.times = kept;
  r.interpolation = t.interpolation == Interpolation::step ? Interpolation::step : Interpolation::linear;
  r.in_tangents.clear();
  r.out_tangents.clear();
  r.values.clear();
  for (double x : kept) {
    const std::vector<double> v = evaluate(t, x);
    r.values.insert(r.values.end(), v.begin(), v.end());
  }
  return r;
}

bool near(double want, double got) { return std::abs(want - got) <= kFloat32Tolerance * std::max(1.0, std::abs(want)); }

std::vector<fs::path> round_trip_inputs() {
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(test::testdata("")))
    if (e.path().extension() == ".gltf" || e.path().extension() == ".glb") files.push_back(e.path());
  if (test::have_assets()) {
    for (const auto& e : fs::recursive_directory_iterator(test::assets_dir())) {
      const auto ext = e.path().extension();
      if ((ext != ".gltf" && ext != ".glb") || e.path().string().find("ValidatorTests") != std::string::npos) continue;
      files.push_back(e.path());
    }
  }
  std::sort(files.begin(), files.end());
  return files;
}

enum class Which { translation, all };

// Replaces tracks of `input`, writes it as .glb, .gltf + .bin and embedded .gltf, and checks each output.
void round_trip(const fs::path& input, Which which) {
  const Asset in = load(input.string());
  const std::vector<Track> tracks = extract_tracks(in);
  std::vector<Track> reps;
  for (const Track& t : tracks)
    if (which == Which::all || t.path == Path::translation) reps.push_back(resample(t));
  std::set<std::pair<int, int>> replaced;
  for (const Track& r : reps) replaced.insert({r.animation, r.channel});

  const json in_json = json_of(input);
  const Unreferenced in_unref = unreferenced(in_json);
  const test::ValidatorReport& in_report = input_report(input);
  const std::string in_bytes = test::slurp(input);
  std::size_t in_buffer_bytes = 0, baked_bytes = 0;
  for (const auto& b : in.model.buffers) in_buffer_bytes += b.data.size();
  for (const Track& r : reps) baked_bytes += (r.times.size() + r.values.size() + r.in_tangents.size() + r.out_tangents.size()) * sizeof(float);

  struct Form {
    const char* name;
    WriteOptions options;
  };
  for (const Form& form : {Form{"out.glb", {}}, Form{"out.gltf", {}}, Form{"embedded.gltf", {true, false, nullptr, {}}}}) {
    SCOPED_TRACE(form.name);
    test::TempDir dir;
    const fs::path out = dir / form.name;
    const std::vector<std::string> written = write(in, reps, out.string(), form.options);
    ASSERT_FALSE(written.empty());
    EXPECT_EQ(written[0], out.string());
    EXPECT_EQ(test::slurp(input), in_bytes) << "the input changed";

    const bool external_bin = std::string(form.name) == "out.gltf";
    EXPECT_EQ(fs::exists(dir / "out.bin"), external_bin && !in.model.buffers.empty());
    for (const auto& e : fs::directory_iterator(dir.path))
      EXPECT_TRUE(std::find(written.begin(), written.end(), e.path().string()) != written.end())
          << "not reported as written: " << e.path();

    const json j = json_of(out);
    if (j.contains("buffers")) {
      ASSERT_EQ(j["buffers"].size(), 1u);
      const json& b = j["buffers"][0];
      const std::string uri = b.value("uri", "");
      // .glb: no uri (the BIN chunk); .gltf: the sibling file; embedded: a base64 data URI (prefix only).
      const bool embedded = std::string(form.name) == "embedded.gltf";
      const std::string want_uri = std::string(form.name) == "out.glb" ? ""
                                   : embedded                         ? "data:application/octet-stream;base64,"
                                                                      : "out.bin";
      EXPECT_EQ(embedded ? uri.substr(0, want_uri.size()) : uri, want_uri);
      // No dead bytes: the buffer is the views plus alignment padding.
      std::size_t sum = 0;
      for (const auto& v : j["bufferViews"]) sum += v["byteLength"].get<std::size_t>();
      const std::size_t len = b["byteLength"].get<std::size_t>();
      EXPECT_EQ(len % 4, 0u);
      EXPECT_GE(len, sum);
      EXPECT_LE(len, sum + kMaxPadPerView * (j["bufferViews"].size() + 1));
      // Nor inside a view: the replaced samplers' bytes left even a view that kept channels still read.
      EXPECT_EQ(unread_view_bytes(j), 0u);
      // A GLB also holds the images the input references by file URI.
      std::size_t image_bytes = 0;
      if (std::string(form.name) == "out.glb")
        for (const auto& im : in.model.images)
          if (!im.uri.empty() && im.uri.rfind("data:", 0) != 0) image_bytes += kMaxPadPerView + fs::file_size(fs::path(in.dir) / url_decode(im.uri));
      EXPECT_LE(len, in_buffer_bytes + baked_bytes + image_bytes + kMaxPadPerView * (in.model.buffers.size() + 1));
    }
    const Unreferenced out_unref = unreferenced(j);
    EXPECT_EQ(out_unref.accessors, in_unref.accessors);
    EXPECT_EQ(out_unref.views, in_unref.views);
    for (const auto& anim : member(j, "animations"))
      for (const auto& s : member(anim, "samplers")) {
        const json& a = j["accessors"][s["input"].get<int>()];
        EXPECT_TRUE(a.contains("min") && a.contains("max")) << "sampler input without bounds: " << a.dump();
      }
    for (const char* key : {"nodes", "meshes", "materials", "images", "textures", "samplers", "cameras", "skins", "scenes"})
      EXPECT_EQ(j.value(key, json::array()).size(), in_json.value(key, json::array()).size()) << key;
    for (const char* key : {"nodes", "materials", "textures", "samplers", "cameras", "scenes", "scene", "extras",
                            "extensions", "extensionsUsed", "extensionsRequired"})
      EXPECT_EQ(without_defaults(pick(j, key)), without_defaults(pick(in_json, key))) << key;
    EXPECT_EQ(without_defaults(j["asset"]), without_defaults(in_json["asset"]));

    const Asset back = load(out.string());
    // Meshes and skins: the same JSON but for accessor numbers, and bit-identical accessor data.
    auto same_data = [&](int a_in, int a_out) {
      EXPECT_TRUE(raw_elements(back.model, a_out) == raw_elements(in.model, a_in)) << "accessor " << a_in;
      const json& ai = in_json["accessors"][a_in];
      const json& ao = j["accessors"][a_out];
      for (const char* k : {"type", "componentType", "count", "normalized", "min", "max", "name"})
        EXPECT_EQ(ao.value(k, json()), ai.value(k, json())) << "accessor " << a_in << " " << k;
    };
    ASSERT_EQ(back.model.meshes.size(), in.model.meshes.size());
    for (std::size_t i = 0; i < in.model.meshes.size(); ++i) {
      json mi = in_json["meshes"][i], mo = j["meshes"][i];
      const auto& pi = in.model.meshes[i].primitives;
      const auto& po = back.model.meshes[i].primitives;
      ASSERT_EQ(po.size(), pi.size());
      for (std::size_t p = 0; p < pi.size(); ++p) {
        ASSERT_EQ(po[p].attributes.size(), pi[p].attributes.size());
        for (const auto& [name, a] : pi[p].attributes) same_data(a, po[p].attributes.at(name));
        ASSERT_EQ(po[p].indices >= 0, pi[p].indices >= 0);
        if (pi[p].indices >= 0) same_data(pi[p].indices, po[p].indices);
        ASSERT_EQ(po[p].targets.size(), pi[p].targets.size());
        for (std::size_t t = 0; t < pi[p].targets.size(); ++t)
          for (const auto& [name, a] : pi[p].targets[t]) same_data(a, po[p].targets[t].at(name));
        for (json* m : {&mi, &mo})
          for (const char* k : {"attributes", "indices", "targets"}) (*m)["primitives"][p].erase(k);
      }
      EXPECT_EQ(without_defaults(mo), without_defaults(mi)) << "meshes[" << i << "]";
    }
    ASSERT_EQ(back.model.skins.size(), in.model.skins.size());
    for (std::size_t i = 0; i < in.model.skins.size(); ++i) {
      json si = in_json["skins"][i], so = j["skins"][i];
      if (in.model.skins[i].inverseBindMatrices >= 0)
        same_data(in.model.skins[i].inverseBindMatrices, back.model.skins[i].inverseBindMatrices);
      si.erase("inverseBindMatrices"), so.erase("inverseBindMatrices");
      EXPECT_EQ(without_defaults(so), without_defaults(si)) << "skins[" << i << "]";
    }

    EXPECT_NO_THROW(require_valid(back));
    // Animations: names, extras and channel targets as they were; only sampler numbers may move.
    for (std::size_t a = 0; a < in_json.value("animations", json::array()).size(); ++a) {
      json ai = in_json["animations"][a], ao = j["animations"][a];
      for (json* x : {&ai, &ao}) {
        x->erase("samplers");
        for (auto& ch : (*x)["channels"]) ch.erase("sampler");
      }
      EXPECT_EQ(without_defaults(ao), without_defaults(ai)) << "animations[" << a << "]";
    }
    ASSERT_EQ(back.model.animations.size(), in.model.animations.size());
    const std::vector<Track> got = extract_tracks(back);
    ASSERT_EQ(got.size(), tracks.size());
    std::size_t r = 0;
    for (std::size_t i = 0; i < tracks.size(); ++i) {
      const Track& orig = tracks[i];
      const Track& g = got[i];
      SCOPED_TRACE(orig.where());
      ASSERT_EQ(g.animation, orig.animation);
      ASSERT_EQ(g.channel, orig.channel);
      EXPECT_EQ(g.node, orig.node);
      EXPECT_EQ(g.path, orig.path);
      const auto& och = in.model.animations[orig.animation].channels[orig.channel];
      const auto& gch = back.model.animations[g.animation].channels[g.channel];
      const auto& os = in.model.animations[orig.animation].samplers[och.sampler];
      const auto& gs = back.model.animations[g.animation].samplers[gch.sampler];
      if (!replaced.count({orig.animation, orig.channel})) {
        EXPECT_EQ(gs.interpolation, os.interpolation);
        EXPECT_TRUE(raw_elements(back.model, gs.input) == raw_elements(in.model, os.input)) << "input not bit-identical";
        EXPECT_TRUE(raw_elements(back.model, gs.output) == raw_elements(in.model, os.output)) << "output not bit-identical";
        continue;
      }
      const Track& rep = reps[r++];
      ASSERT_EQ(g.key_count(), rep.key_count());
      EXPECT_EQ(g.interpolation, rep.interpolation);
      // The original at the asked time (the written time is that time in float32).
      std::vector<double> want(orig.components);
      for (int k = 0; k < g.key_count(); ++k) {
        EXPECT_EQ(g.times[k], static_cast<double>(static_cast<float>(rep.times[k]))) << "key " << k;
        evaluate(orig, rep.times[k], want.data());
        for (int c = 0; c < orig.components; ++c)
          EXPECT_PRED2(near, want[c], g.values[k * orig.components + c]) << "key " << k << " component " << c;
      }
    }

    if (test::node_tools("the Khronos validator check")) {
      const test::ValidatorReport rep = test::validate_with_khronos(out);
      EXPECT_EQ(rep.errors, 0) << rep.raw;
      for (const auto& code : rep.warning_codes)
        EXPECT_NE(std::find(in_report.warning_codes.begin(), in_report.warning_codes.end(), code),
                  in_report.warning_codes.end())
            << "new warning " << code << "\n"
            << rep.raw;
    }
  }
}

TEST(WriteRoundTrip, TranslationTracksOfEveryFile) {
  for (const fs::path& f : round_trip_inputs()) {
    SCOPED_TRACE(f.string());
    try {
      round_trip(f, Which::translation);
    } catch (const std::exception& e) {
      ADD_FAILURE() << f << ": " << e.what();
    }
  }
  PINNBAKE_SKIP_UNLESS(test::have_assets(), "testdata checked; " << test::assets_dir() << " absent, real assets skipped");
}

TEST(WriteRoundTrip, AllTracksOfEveryFile) {
  for (const fs::path& f : round_trip_inputs()) {
    SCOPED_TRACE(f.string());
    try {
      round_trip(f, Which::all);
    } catch (const std::exception& e) {
      ADD_FAILURE() << f << ": " << e.what();
    }
  }
  PINNBAKE_SKIP_UNLESS(test::have_assets(), "testdata checked; " << test::assets_dir() << " absent, real assets skipped");
}

// ---- hand-computed bytes

// One node, one LINEAR translation channel over 3 keys; nothing else in the buffer.
test::Gltf one_channel() {
  test::Gltf g;
  const int n = g.node();
  const int in = g.times({0.f, 1.f, 2.f});
  const int out = g.accessor(g.view_of(std::vector<float>{0, 0, 0, 1, 2, 3, 4, 5, 6}), test::FLOAT, "VEC3", 3);
  g.doc["accessors"][out]["min"] = {0, 0, 0};
  g.doc["accessors"][out]["max"] = {4, 5, 6};
  g.animate(n, "translation", in, out);
  return g;
}

Track replacement(int animation, int channel, std::vector<double> times, std::vector<double> values) {
  Track t;
  t.animation = animation;
  t.channel = channel;
  t.path = Path::translation;
  t.interpolation = Interpolation::linear;
  t.components = 3;
  t.times = std::move(times);
  t.values = std::move(values);
  return t;
}

std::string floats(std::initializer_list<float> f) {
  std::string s(f.size() * 4, '\0');
  std::memcpy(s.data(), std::data(f), s.size());
  return s;
}

TEST(Write, GlbHoldsExactlyTheNewDataAndNothingOld) {
  test::TempDir dir;
  one_channel().write_external(dir / "in.gltf");
  const Asset in = load((dir / "in.gltf").string());
  const auto written =
      write(in, {replacement(0, 0, {0.0, 0.5, 1.5, 2.0}, {1, 2, 3, -1, -2, -3, 0.25, 0.5, 0.75, 7, 8, 9})},
            (dir / "out.glb").string());
  EXPECT_EQ(written, std::vector<std::string>{(dir / "out.glb").string()});
  const std::string glb = test::slurp(dir / "out.glb");
  ASSERT_GE(glb.size(), 20u);
  EXPECT_EQ(glb.substr(0, 4), "glTF");
  EXPECT_EQ(u32(glb, 4), 2u);
  EXPECT_EQ(u32(glb, 8), glb.size());
  const std::uint32_t json_len = u32(glb, 12);
  EXPECT_EQ(json_len % 4, 0u);
  EXPECT_EQ(glb.substr(16, 4), "JSON");
  const std::size_t bin_at = 20 + json_len;
  ASSERT_EQ(glb.size(), bin_at + 8 + 64);
  EXPECT_EQ(u32(glb, bin_at), 64u);
  EXPECT_EQ(glb.substr(bin_at + 4, 4), std::string("BIN\0", 4));
  // Times (4 floats) then values (12 floats): the old 12 + 36 bytes are gone.
  EXPECT_EQ(glb.substr(bin_at + 8), floats({0, 0.5f, 1.5f, 2}) + floats({1, 2, 3, -1, -2, -3, 0.25f, 0.5f, 0.75f, 7, 8, 9}));

  const json j = json::parse(glb.substr(20, json_len));
  ASSERT_EQ(j["accessors"].size(), 2u);
  ASSERT_EQ(j["bufferViews"].size(), 2u);
  EXPECT_EQ(j["buffers"][0]["byteLength"], 64);
  const json& s = j["animations"][0]["samplers"][0];
  const json& ti = j["accessors"][s["input"].get<int>()];
  const json& to = j["accessors"][s["output"].get<int>()];
  EXPECT_EQ(ti["min"], json::array({0.0}));
  EXPECT_EQ(ti["max"], json::array({2.0}));
  EXPECT_EQ(ti["count"], 4);
  EXPECT_EQ(to["min"], json::array({-1.0, -2.0, -3.0}));
  EXPECT_EQ(to["max"], json::array({7.0, 8.0, 9.0}));
  EXPECT_EQ(to["type"], "VEC3");
  EXPECT_EQ(j["bufferViews"][ti["bufferView"].get<int>()].value("byteOffset", 0), 0);
  EXPECT_EQ(j["bufferViews"][to["bufferView"].get<int>()]["byteOffset"], 16);
}

// Regression: the replaced sampler's bytes stayed in the output when its accessors shared a
// bufferView with a channel the bake left alone, so an output could be larger than the input plus the
// baked samples.
TEST(Write, DeadBytesInAViewSharedWithAnUnchangedChannelAreDropped) {
  test::Gltf g;
  const int na = g.node(), nb = g.node();
  const std::vector<float> a_times = {0, 1, 2, 3}, b_times = {0, 0.5f, 4};
  const std::vector<float> a_values = {0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3}, b_values = {5, 6, 7, 8, 9, 10, -1, -2, -3};
  // One view, the replaced channel's data interleaved with the kept one's: A times, B times, A values, B values.
  const std::size_t at_a_times = g.append(a_times), at_b_times = g.append(b_times), at_a_values = g.append(a_values),
                    at_b_values = g.append(b_values);
  const int view = g.view(at_a_times, g.bin.size() - at_a_times);
  const auto accessor = [&](std::size_t at, const char* type, std::size_t count) {
    return g.accessor(view, test::FLOAT, type, count, at - at_a_times);
  };
  const int ai = accessor(at_a_times, "SCALAR", 4), bi = accessor(at_b_times, "SCALAR", 3);
  const int ao = accessor(at_a_values, "VEC3", 4), bo = accessor(at_b_values, "VEC3", 3);
  g.doc["accessors"][ai]["min"] = {0}, g.doc["accessors"][ai]["max"] = {3};
  g.doc["accessors"][bi]["min"] = {0}, g.doc["accessors"][bi]["max"] = {4};
  g.doc["animations"] = {{{"samplers", {{{"input", ai}, {"output", ao}}, {{"input", bi}, {"output", bo}}}},
                          {"channels", {{{"sampler", 0}, {"target", {{"node", na}, {"path", "translation"}}}},
                                        {{"sampler", 1}, {"target", {{"node", nb}, {"path", "translation"}}}}}}}};
  test::TempDir dir;
  g.write_glb(dir / "in.glb");
  const Asset in = load((dir / "in.glb").string());
  const Track baked = replacement(0, 0, {0, 0.5, 1, 2, 3}, {0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4});
  const std::size_t baked_bytes = (5 + 15) * sizeof(float);
  write(in, {baked}, (dir / "out.glb").string());

  // The buffers (the JSON grows by the new accessors' few lines): the BIN chunk holds B's times and values
  // (12 + 36 bytes), then the baked times and values, nothing else.
  const std::string glb = test::slurp(dir / "out.glb");
  const std::size_t bin_at = 20 + u32(glb, 12);
  ASSERT_GE(glb.size(), bin_at + 8);
  EXPECT_LE(u32(glb, bin_at), g.bin.size() + baked_bytes);
  EXPECT_EQ(glb.substr(bin_at + 8), floats({0, 0.5f, 4}) + floats({5, 6, 7, 8, 9, 10, -1, -2, -3}) + floats({0, 0.5f, 1, 2, 3}) +
                                        floats({0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4}));
  const json j = json::parse(glb.substr(20, u32(glb, 12)));
  const json& kept_view = j["bufferViews"][0];
  EXPECT_EQ(kept_view["byteLength"], 48);
  EXPECT_EQ(unread_view_bytes(j), 0u);

  const Asset back = load((dir / "out.glb").string());
  const auto& s = back.model.animations.at(0).samplers.at(static_cast<std::size_t>(back.model.animations[0].channels.at(1).sampler));
  EXPECT_EQ(raw_elements(back.model, s.input), raw_elements(in.model, bi));
  EXPECT_EQ(raw_elements(back.model, s.output), raw_elements(in.model, bo));
  EXPECT_EQ(extract_tracks(back).at(0).values, baked.values);
  if (test::node_tools("the Khronos validator check")) {
    const auto rin = test::validate_with_khronos(dir / "in.glb"), rout = test::validate_with_khronos(dir / "out.glb");
    EXPECT_EQ(rin.errors, 0) << rin.raw;
    EXPECT_EQ(rout.errors, 0) << rout.raw;
    EXPECT_EQ(rout.warning_codes, rin.warning_codes) << rout.raw;
  }
}

// Regression: as above on a real asset. BoxAnimated's view 2 holds both samplers' times; RiggedSimple's
// view 5 the translation and the scale values. Baking the translation leaves the other channel's bytes alone.
TEST(Write, DeadBytesOfRealAssetsSharedViewsAreDropped) {
  PINNBAKE_SKIP_UNLESS(test::have_assets(), test::assets_dir() << " absent");
  for (const char* name : {"BoxAnimated/BoxAnimated.glb", "RiggedSimple/RiggedSimple.gltf"}) {
    const fs::path input = test::assets_dir() / name;
    SCOPED_TRACE(input.string());
    PINNBAKE_SKIP_UNLESS(fs::exists(input), input << " absent");
    const Asset in = load(input.string());
    std::vector<Track> reps;
    for (const Track& t : extract_tracks(in))
      if (t.path == Path::translation) reps.push_back(resample(t));
    ASSERT_EQ(reps.size(), 1u);
    std::size_t in_bytes = 0, baked_bytes = (reps[0].times.size() + reps[0].values.size()) * sizeof(float);
    for (const auto& b : in.model.buffers) in_bytes += b.data.size();
    test::TempDir dir;
    write(in, reps, (dir / "out.glb").string());
    const json j = json_of(dir / "out.glb");
    EXPECT_EQ(unread_view_bytes(j), 0u);  // 16 and 600 bytes before the fix
    EXPECT_LE(j["buffers"][0]["byteLength"].get<std::size_t>(), in_bytes + baked_bytes);
    const Asset back = load((dir / "out.glb").string());
    for (const Track& t : extract_tracks(in)) {
      if (t.path == Path::translation) continue;
      const auto& os = in.model.animations[t.animation].samplers[in.model.animations[t.animation].channels[t.channel].sampler];
      const auto& gs = back.model.animations[t.animation].samplers[back.model.animations[t.animation].channels[t.channel].sampler];
      EXPECT_EQ(raw_elements(back.model, gs.input), raw_elements(in.model, os.input)) << t.where();
      EXPECT_EQ(raw_elements(back.model, gs.output), raw_elements(in.model, os.output)) << t.where();
    }
    if (test::node_tools("the Khronos validator check")) {
      const auto rout = test::validate_with_khronos(dir / "out.glb");
      EXPECT_EQ(rout.errors, 0) << rout.raw;
      for (const auto& code : rout.warning_codes)
        EXPECT_NE(std::find(input_report(input).warning_codes.begin(), input_report(input).warning_codes.end(), code),
                  input_report(input).warning_codes.end())
            << "new warning " << code << "\n" << rout.raw;
    }
  }
}

TEST(Write, SeparateBinIsNamedAfterTheOutputStem) {
  test::TempDir dir;
  one_channel().write_external(dir / "in.gltf");
  const Asset in = load((dir / "in.gltf").string());
  const auto written = write(in, {replacement(0, 0, {0, 1}, {1, 1, 1, 2, 2, 2})}, (dir / "my scene.gltf").string());
  ASSERT_EQ(written.size(), 2u);
  EXPECT_EQ(written[1], (dir / "my scene.bin").string());
  EXPECT_EQ(test::slurp(dir / "my scene.bin"), floats({0, 1}) + floats({1, 1, 1, 2, 2, 2}));
  EXPECT_EQ(json_of(dir / "my scene.gltf")["buffers"][0]["uri"], "my%20scene.bin");
  EXPECT_EQ(extract_tracks(load((dir / "my scene.gltf").string()))[0].values, (std::vector<double>{1, 1, 1, 2, 2, 2}));
}

TEST(Write, EmbedWritesOneFileWithADataUri) {
  test::TempDir dir;
  one_channel().write_external(dir / "in.gltf");
  const Asset in = load((dir / "in.gltf").string());
  WriteOptions o;
  o.embed = true;
  const auto written = write(in, {replacement(0, 0, {0, 1}, {1, 1, 1, 2, 2, 2})}, (dir / "e.gltf").string(), o);
  EXPECT_EQ(written, std::vector<std::string>{(dir / "e.gltf").string()});
  EXPECT_FALSE(fs::exists(dir / "e.bin"));
  const json j = json_of(dir / "e.gltf");
  EXPECT_EQ(j["buffers"][0]["uri"], "data:application/octet-stream;base64," + test::base64(floats({0, 1, 1, 1, 1, 2, 2, 2})));
  EXPECT_EQ(j["buffers"][0]["byteLength"], 32);
}

TEST(Write, RepeatedTimesShareOneInputAccessor) {
  const Asset in = load(test::testdata("passthrough.gltf").string());
  const std::vector<Track> tracks = extract_tracks(in);
  ASSERT_EQ(tracks.size(), 5u);
  const std::size_t static_accessors = in.model.accessors.size() - 1 - 5;  // passthrough: one shared input + 5 outputs

  auto count_inputs = [](const json& j) {
    std::set<int> inputs;
    for (const auto& s : j["animations"][0]["samplers"]) inputs.insert(s["input"].get<int>());
    return inputs.size();
  };
  test::TempDir dir;
  std::vector<Track> same;
  for (const Track& t : tracks) same.push_back(resample(t));
  write(in, same, (dir / "same.glb").string());
  const json a = json_of(dir / "same.glb");
  EXPECT_EQ(count_inputs(a), 1u);
  EXPECT_EQ(a["accessors"].size(), static_accessors + 1 + 5);

  // Two time grids: two input accessors, whichever channels carry them.
  std::vector<Track> two = same;
  for (std::size_t i = 0; i < two.size(); i += 2) {
    for (double& t : two[i].times) t *= 0.5;
  }
  write(in, two, (dir / "two.glb").string());
  const json b = json_of(dir / "two.glb");
  EXPECT_EQ(count_inputs(b), 2u);
  EXPECT_EQ(b["accessors"].size(), static_accessors + 2 + 5);

  // Only some channels replaced: the original shared input stays for the others, used once more.
  std::vector<Track> some{same[0], same[1]};
  write(in, some, (dir / "some.glb").string());
  const json c = json_of(dir / "some.glb");
  EXPECT_EQ(count_inputs(c), 2u);
  EXPECT_EQ(c["accessors"].size(), static_accessors + 1 + 3 + 1 + 2);
}

TEST(Write, KeepOriginalAddsTheBakedAnimationBesideTheOriginal) {
  const Asset in = load(test::testdata("multi_anim.glb").string());
  const std::vector<Track> tracks = extract_tracks(in);
  ASSERT_EQ(tracks.size(), 2u);
  test::TempDir dir;
  WriteOptions o;
  o.keep_original = true;
  write(in, {resample(tracks[1])}, (dir / "k.glb").string(), o);
  const Asset back = load((dir / "k.glb").string());
  ASSERT_EQ(back.model.animations.size(), 3u);
  EXPECT_EQ(back.model.animations[2].name, in.model.animations[1].name + " (pinnbake)");
  const std::vector<Track> got = extract_tracks(back);
  ASSERT_EQ(got.size(), 3u);
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(got[i].times, tracks[i].times);
    EXPECT_EQ(got[i].values, tracks[i].values);
  }
  EXPECT_EQ(got[2].node, tracks[1].node);
  EXPECT_EQ(got[2].key_count(), resample(tracks[1]).key_count());
  if (test::node_tools("the Khronos validator check")) {
    const auto rep = test::validate_with_khronos(dir / "k.glb");
    EXPECT_EQ(rep.errors, 0) << rep.raw;
    EXPECT_EQ(rep.warnings, 0) << rep.raw;
  }
}

// channel -1 adds a channel: the rope animates chain nodes the input left unanimated.
TEST(Write, NewChannelAnimatesANodeTheInputLeftStill) {
  const Asset in = load(test::testdata("spring_linear.gltf").string());
  const std::vector<Track> tracks = extract_tracks(in);
  ASSERT_EQ(tracks.size(), 1u);
  Track added;
  added.animation = 0;
  added.channel = -1;
  added.node = tracks[0].node;
  added.path = Path::rotation;
  added.interpolation = Interpolation::linear;
  added.components = 4;
  added.times = {0, 1};
  added.values = {0, 0, 0, 1, 0, 0, std::sin(0.25), std::cos(0.25)};
  test::TempDir dir;
  write(in, {added}, (dir / "n.glb").string());
  const std::vector<Track> got = extract_tracks(load((dir / "n.glb").string()));
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[0].values, tracks[0].values);
  EXPECT_EQ(got[1].node, added.node);
  EXPECT_EQ(got[1].path, Path::rotation);
  EXPECT_EQ(got[1].channel, 1);
  ASSERT_EQ(got[1].values.size(), 8u);
  EXPECT_NEAR(got[1].values[6], std::sin(0.25), 1e-7);
  if (test::have_node_tools()) {
    const auto rep = test::validate_with_khronos(dir / "n.glb");
    EXPECT_EQ(rep.errors, 0) << rep.raw;
  }
  // A new channel for what the animation already animates, or twice, is rejected.
  Track dup = added;
  dup.path = Path::translation;
  dup.components = 3;
  dup.values = {0, 0, 0, 1, 1, 1};
  EXPECT_THROW(write(in, {dup}, (dir / "d.glb").string()), Error);
  EXPECT_THROW(write(in, {added, added}, (dir / "d.glb").string()), Error);
  EXPECT_FALSE(fs::exists(dir / "d.glb"));
}

TEST(Write, NonFiniteReplacementWritesNothingAndKeepsTheExistingOutput) {
  const Asset in = load(test::testdata("spring_linear.gltf").string());
  const Track good = resample(extract_tracks(in)[0]);
  for (const char* name : {"o.gltf", "o.glb"}) {
    SCOPED_TRACE(name);
    test::TempDir dir;
    write(in, {good}, (dir / name).string());
    std::map<std::string, std::string> before;
    for (const auto& e : fs::directory_iterator(dir.path)) before[e.path().filename().string()] = test::slurp(e.path());
    for (double bad : {std::nan(""), std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(),
                       1e39 /* finite, but inf in float32 */}) {
      for (int where = 0; where < 2; ++where) {
        Track t = good;
        (where == 0 ? t.values[4] : t.times[2]) = bad;
        try {
          write(in, {t}, (dir / name).string());
          ADD_FAILURE() << "no error for " << bad;
        } catch (const Error& e) {
          EXPECT_EQ(e.code(), Exit::bad_input) << e.what();
          EXPECT_NE(std::string(e.what()).find("animations[0].channels[0]"), std::string::npos) << e.what();
        }
        std::map<std::string, std::string> after;
        for (const auto& e : fs::directory_iterator(dir.path)) after[e.path().filename().string()] = test::slurp(e.path());
        EXPECT_TRUE(after == before) << "the folder changed";
      }
    }
  }
}

TEST(Write, BadReplacementsAreRejectedBeforeAnythingIsWritten) {
  const Asset in = load(test::testdata("spring_linear.gltf").string());
  const Track good = resample(extract_tracks(in)[0]);
  std::vector<std::pair<const char*, Track>> cases;
  Track t = good;
  t.channel = 1;
  cases.push_back({"no channel", t});
  t = good;
  t.animation = 3;
  cases.push_back({"no animation", t});
  t = good;
  t.path = Path::scale;
  cases.push_back({"wrong path", t});
  t = good;
  t.values.pop_back();
  cases.push_back({"short values", t});
  t = good;
  std::swap(t.times[1], t.times[2]);
  cases.push_back({"decreasing times", t});
  t = good;
  ASSERT_GT(t.times.size(), 61u);
  ASSERT_GE(t.times[60], 1.0);
  t.times[61] = t.times[60] + 1e-9;  // distinct in double, equal in float32 (ulp at 1 s: 1.2e-7 s)
  cases.push_back({"times equal in float32", t});
  t = good;
  t.times[0] = -0.5;
  cases.push_back({"negative time", t});
  for (const auto& [what, rep] : cases) {
    SCOPED_TRACE(what);
    test::TempDir dir;
    EXPECT_THROW(
        {
          try {
            write(in, {rep}, (dir / "o.glb").string());
          } catch (const Error& e) {
            EXPECT_EQ(e.code(), Exit::bad_input) << e.what();
            throw;
          }
        },
        Error);
    EXPECT_TRUE(fs::is_empty(dir.path));
  }
  test::TempDir dir;
  EXPECT_THROW(write(in, {good, good}, (dir / "o.glb").string()), Error);  // the same channel twice
  EXPECT_TRUE(fs::is_empty(dir.path));
}

TEST(Write, NeverOverwritesItsInput) {
  test::TempDir dir;
  one_channel().write_external(dir / "in.gltf", "in.bin");
  const std::string gltf = test::slurp(dir / "in.gltf"), bin = test::slurp(dir / "in.bin");
  const Asset in = load((dir / "in.gltf").string());
  const Track r = replacement(0, 0, {0, 1}, {1, 1, 1, 2, 2, 2});
  EXPECT_THROW(write(in, {r}, (dir / "in.gltf").string()), Error);
  // A different output whose sibling .bin is in.bin, the input's buffer: only the .bin guard can refuse it.
  const fs::path other = dir / "in.GLTF";
  try {
    write(in, {r}, other.string());
    ADD_FAILURE() << "overwrote the input's .bin";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find((dir / "in.bin").string() + ": refusing to overwrite"), std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(fs::exists(other));  // case-sensitive file systems only: in.GLTF is a name of its own
  EXPECT_EQ(test::slurp(dir / "in.gltf"), gltf);
  EXPECT_EQ(test::slurp(dir / "in.bin"), bin);
}

TEST(Write, ExternalImagesAreCopiedBesideAGltfOutput) {
  const Asset in = load(test::testdata("passthrough.gltf").string());
  const std::string png = test::slurp(test::testdata("checker.png"));
  ASSERT_FALSE(png.empty());
  const Track r = resample(extract_tracks(in)[0]);
  test::TempDir dir;
  const fs::path out = dir.path / "deeper" / "a.gltf";
  fs::create_directories(out.parent_path());
  const auto written = write(in, {r}, out.string());
  EXPECT_NE(std::find(written.begin(), written.end(), (out.parent_path() / "checker.png").string()), written.end());
  EXPECT_EQ(test::slurp(out.parent_path() / "checker.png"), png);
  const json j = json_of(out);
  ASSERT_EQ(j["images"].size(), 1u);
  EXPECT_EQ(j["images"][0]["uri"], "checker.png");
  EXPECT_EQ(j["textures"], json_of(test::testdata("passthrough.gltf"))["textures"]);
  if (test::node_tools("the Khronos validator check")) {
    const auto rep = test::validate_with_khronos(out);
    EXPECT_EQ(rep.errors, 0) << rep.raw;
    EXPECT_EQ(rep.warnings, 0) << rep.raw;
  }
}

// Regression: a .glb baked from a .gltf with external images referenced them by URI and wrote them beside
// it, so the GLB alone (a page's embedded model, a file sent on) came out untextured.
TEST(Write, GlbOutputHoldsExternalImagesInItsBinChunk) {
  const Asset in = load(test::testdata("passthrough.gltf").string());
  const std::string png = test::slurp(test::testdata("checker.png"));
  ASSERT_FALSE(png.empty());
  const Track r = resample(extract_tracks(in)[0]);
  test::TempDir dir;
  const fs::path out = dir.path / "deeper" / "a.glb";
  fs::create_directories(out.parent_path());
  const auto written = write(in, {r}, out.string());
  EXPECT_EQ(written, std::vector<std::string>{out.string()});
  EXPECT_FALSE(fs::exists(out.parent_path() / "checker.png"));
  const json j = json_of(out);
  ASSERT_EQ(j["images"].size(), 1u);
  EXPECT_FALSE(j["images"][0].contains("uri"));
  EXPECT_EQ(j["images"][0]["mimeType"], "image/png");
  EXPECT_EQ(j["textures"], json_of(test::testdata("passthrough.gltf"))["textures"]);
  const Asset back = load(out.string());
  const auto& im = back.model.images[0];
  ASSERT_GE(im.bufferView, 0);
  const auto& v = back.model.bufferViews[static_cast<std::size_t>(im.bufferView)];
  const auto& data = back.model.buffers[static_cast<std::size_t>(v.buffer)].data;
  EXPECT_EQ(v.byteOffset % 4, 0u);
  EXPECT_EQ(std::string(data.begin() + static_cast<std::ptrdiff_t>(v.byteOffset),
                        data.begin() + static_cast<std::ptrdiff_t>(v.byteOffset + v.byteLength)),
            png);
  // The baked samplers still read back (the image went after every accessor's view).
  EXPECT_EQ(extract_tracks(back).size(), extract_tracks(in).size());
  if (test::node_tools("the Khronos validator check")) {
    const auto rep = test::validate_with_khronos(out);
    EXPECT_EQ(rep.errors, 0) << rep.raw;
    EXPECT_EQ(rep.warnings, 0) << rep.raw;
    EXPECT_EQ(rep.raw.find("\"storage\":\"external\""), std::string::npos) << "an external resource: " << rep.raw;
  }
}

// A GLB image's mimeType says what its bytes are; an unknown signature keeps what the input declared.
TEST(Write, EmbeddedImageMimeTypeFollowsItsBytes) {
  test::TempDir dir;
  test::Gltf g = one_channel();
  g.doc["images"] = json::array({{{"uri", "a.png"}}, {{"uri", "b.png"}}, {{"uri", "c.bin"}, {"mimeType", "image/png"}}});
  g.write_external(dir / "in.gltf");
  test::write_bytes(dir / "a.png", "\x89PNG\r\n\x1a\nrest");
  test::write_bytes(dir / "b.png", "\xff\xd8\xff\xe0 a JPEG named .png");
  test::write_bytes(dir / "c.bin", "unknown");
  write(load((dir / "in.gltf").string()), {}, (dir / "out.glb").string());
  const json j = json_of(dir / "out.glb");
  EXPECT_EQ(j["images"][0]["mimeType"], "image/png");
  EXPECT_EQ(j["images"][1]["mimeType"], "image/jpeg");
  EXPECT_EQ(j["images"][2]["mimeType"], "image/png");
}

TEST(Write, BufferViewImagesStayInTheBuffer) {
  // A GLB whose image lives in a bufferView (a 1-byte stand-in: pixels are never decoded).
  test::Gltf g = one_channel();
  const std::string pixels = "\x89PNG-not-really";
  const std::size_t at = g.append(pixels.data(), pixels.size());
  const int view = g.view(at, pixels.size());
  g.doc["images"] = json::array({{{"bufferView", view}, {"mimeType", "image/png"}}});
  test::TempDir dir;
  g.write_glb(dir / "in.glb");
  const Asset in = load((dir / "in.glb").string());
  for (const char* name : {"o.glb", "o.gltf"}) {
    SCOPED_TRACE(name);
    write(in, {replacement(0, 0, {0, 1}, {1, 1, 1, 2, 2, 2})}, (dir / name).string());
    const Asset back = load((dir / name).string());
    ASSERT_EQ(back.model.images.size(), 1u);
    const auto& im = back.model.images[0];
    EXPECT_EQ(im.mimeType, "image/png");
    ASSERT_GE(im.bufferView, 0);
    const auto& v = back.model.bufferViews[im.bufferView];
    const auto& data = back.model.buffers[v.buffer].data;
    EXPECT_EQ(std::string(data.begin() + v.byteOffset, data.begin() + v.byteOffset + v.byteLength), pixels);
  }
}

TEST(Write, ExtensionsAndExtrasTinygltfDropsAreKept) {
  test::Gltf g = one_channel();
  const json ext = {{"EXT_pinnbake_test", {{"k", 1}}}};
  g.doc["accessors"][0]["extensions"] = ext;  // the time accessor: nothing is replaced, so it stays
  g.doc["accessors"][1]["extras"] = {{"x", 2}};
  g.doc["bufferViews"][0]["extensions"] = ext;
  g.doc["animations"][0]["samplers"][0]["extras"] = {{"a", 3}};
  const int n2 = g.node({{"name", "static"}});
  const int skin_ibm = g.accessor(g.view_of(std::vector<float>{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}), test::FLOAT,
                                  "MAT4", 1);
  g.doc["skins"] = json::array({{{"joints", {n2}}, {"inverseBindMatrices", skin_ibm}, {"extensions", ext}, {"extras", {{"s", 1}}}}});
  g.doc["extensionsUsed"] = {"EXT_pinnbake_test"};
  test::TempDir dir;
  g.write_external(dir / "in.gltf");
  const Asset in = load((dir / "in.gltf").string());
  // Replace nothing: every object survives with its extensions.
  write(in, {}, (dir / "o.gltf").string());
  const json j = json_of(dir / "o.gltf");
  EXPECT_EQ(j["accessors"][0]["extensions"], ext);
  EXPECT_EQ(j["accessors"][1]["extras"], json({{"x", 2}}));
  EXPECT_EQ(j["bufferViews"][0]["extensions"], ext);
  EXPECT_EQ(j["animations"][0]["samplers"][0]["extras"], json({{"a", 3}}));
  EXPECT_EQ(j["skins"][0]["extensions"], ext);
  EXPECT_EQ(j["skins"][0]["extras"], json({{"s", 1}}));
  EXPECT_EQ(j["accessors"][j["skins"][0]["inverseBindMatrices"].get<int>()]["type"], "MAT4");
}

// Regression: a channel whose target has no node (legal glTF; how KHR_animation_pointer channels
// look) was written as "node": -1 and the pointer extension was dropped.
TEST(Write, ChannelsWithoutANodeAndExtensionsUsedPassThroughVerbatim) {
  test::Gltf g = one_channel();
  const json pointer = {{"sampler", 0},
                        {"target", {{"path", "pointer"},
                                    {"extensions", {{"KHR_animation_pointer", {{"pointer", "/nodes/0/translation"}}}}}}},
                        {"extras", {{"why", "kept"}}}};
  g.doc["animations"][0]["channels"].push_back(pointer);
  g.doc["animations"][0]["channels"][0]["extensions"] = {{"EXT_pinnbake_channel", {{"k", 1}}}};
  g.doc["extensionsUsed"] = {"KHR_animation_pointer", "EXT_pinnbake_channel"};
  test::TempDir dir;
  g.write_external(dir / "in.gltf");
  const Asset in = load((dir / "in.gltf").string());
  for (bool keep : {false, true}) {
    SCOPED_TRACE(keep);
    WriteOptions o;
    o.keep_original = keep;
    write(in, {replacement(0, 0, {0, 1, 2}, {1, 1, 1, 2, 2, 2, 3, 3, 3})}, (dir / "out.gltf").string(), o);
    const json j = json_of(dir / "out.gltf");
    EXPECT_EQ(j["extensionsUsed"], g.doc["extensionsUsed"]);
    for (std::size_t a = 0; a < j["animations"].size(); ++a) {
      const json& ch = j["animations"][a]["channels"];
      ASSERT_EQ(ch.size(), 2u);
      json expected = pointer;
      expected["sampler"] = ch[1]["sampler"];
      EXPECT_EQ(ch[1], expected);
      EXPECT_EQ(ch[0]["extensions"], g.doc["animations"][0]["channels"][0]["extensions"]);
      EXPECT_EQ(ch[0]["target"], g.doc["animations"][0]["channels"][0]["target"]);
      // The pointer channel still plays the original curve: its sampler reads the original accessors.
      const json& s = j["animations"][a]["samplers"][ch[1]["sampler"].get<int>()];
      EXPECT_EQ(j["accessors"][s["input"].get<int>()]["count"], 3);
    }
    if (test::node_tools("the Khronos validator check")) {
      const auto rin = test::validate_with_khronos(dir / "in.gltf"), rout = test::validate_with_khronos(dir / "out.gltf");
      EXPECT_EQ(rout.errors, rin.errors) << rout.raw;
      EXPECT_EQ(rout.warning_codes, rin.warning_codes) << rout.raw;
    }
  }
}

// tinygltf 2.7 keeps root extensions as tinygltf::Value but writes an empty array inside one as nothing
// ("joints": [] disappeared): the root extensions are written as the input's JSON has them (compared as JSON
// values). root_extensions replaces one, or removes it from extensionsUsed too.
TEST(Write, RootExtensionsSurviveAndCanBeReplacedOrRemoved) {
  test::Gltf g = one_channel();
  const json spring = {{"specVersion", "1.0"},
                       {"colliders", json::array({{{"node", 0}, {"shape", {{"sphere", {{"offset", {0, 1.5, 0.25}}, {"radius", 0.1}}}}}}})},
                       {"springs", json::array({{{"name", "a"}, {"joints", json::array({{{"node", 0}, {"dragForce", 0.4}}})}},
                                                {{"name", "b"}, {"joints", json::array()}}})}};
  const json other = {{"k", 1}, {"s", "x"}, {"f", 0.1}};
  g.doc["extensions"] = {{"VRMC_springBone", spring}, {"EXT_pinnbake_root", other}};
  g.doc["extensionsUsed"] = {"VRMC_springBone", "EXT_pinnbake_root"};
  test::TempDir dir;
  g.write_external(dir / "in.gltf");
  const Asset in = load((dir / "in.gltf").string());
  write(in, {}, (dir / "same.gltf").string());
  json j = json_of(dir / "same.gltf");
  EXPECT_EQ(j["extensions"]["VRMC_springBone"], spring);
  EXPECT_EQ(j["extensions"]["EXT_pinnbake_root"], other);

  WriteOptions o;
  json fewer = spring;
  fewer["springs"].erase(0);
  o.root_extensions["VRMC_springBone"] = fewer;
  write(in, {}, (dir / "fewer.gltf").string(), o);
  j = json_of(dir / "fewer.gltf");
  EXPECT_EQ(j["extensions"]["VRMC_springBone"], fewer);
  EXPECT_EQ(j["extensionsUsed"], g.doc["extensionsUsed"]);

  o.root_extensions["VRMC_springBone"] = nullptr;
  write(in, {}, (dir / "none.gltf").string(), o);
  j = json_of(dir / "none.gltf");
  EXPECT_FALSE(j["extensions"].contains("VRMC_springBone"));
  EXPECT_EQ(j["extensions"]["EXT_pinnbake_root"], other);
  EXPECT_EQ(j["extensionsUsed"], json({"EXT_pinnbake_root"}));
}

TEST(Write, SerializeIsWhatWriteWrites) {
  const Asset in = load(test::testdata("spring_linear.gltf").string());
  const Track r = resample(extract_tracks(in)[0]);
  test::TempDir dir;
  write(in, {r}, (dir / "o.glb").string());
  EXPECT_EQ(serialize(in, {r}, "o.glb").main, test::slurp(dir / "o.glb"));
  write(in, {r}, (dir / "o.gltf").string());
  const Serialized s = serialize(in, {r}, (dir / "o.gltf").string());
  EXPECT_EQ(s.main, test::slurp(dir / "o.gltf"));
  EXPECT_EQ(s.bin, test::slurp(dir / "o.bin"));
  EXPECT_EQ(output_format("X.GLB"), ".glb");
  EXPECT_EQ(output_format("x.Gltf"), ".gltf");
  EXPECT_EQ(output_format("x.glb.bak"), "");
}

// Regression: two inputs baked into one folder that both reference checker.png (different
// files) ended up sharing the second input's image.
TEST(Write, ClaimsKeepOneFolderOfOutputsFromOverwritingEachOther) {
  test::TempDir dir;
  fs::create_directories(dir / "a");
  fs::create_directories(dir / "b");
  fs::create_directories(dir / "out");
  for (const char* sub : {"a", "b"}) {
    fs::copy_file(test::testdata("passthrough.gltf"), dir / sub / (std::string(sub) + ".gltf"));
    fs::copy_file(test::testdata("passthrough.bin"), dir / sub / "passthrough.bin");
  }
  test::write_bytes(dir / "a" / "checker.png", "image of a");
  test::write_bytes(dir / "b" / "checker.png", "image of b");
  fs::copy_file(dir / "a" / "checker.png", dir / "out" / "other.png");
  OutputClaims claims;
  WriteOptions o;
  o.claims = &claims;
  const Asset a = load((dir / "a" / "a.gltf").string()), b = load((dir / "b" / "b.gltf").string());
  write(a, {}, (dir / "out" / "a.gltf").string(), o);
  const std::string msg =
      test::error_message([&] { write(b, {}, (dir / "out" / "b.gltf").string(), o); }, Exit::io);
  EXPECT_NE(msg.find("checker.png: written for " + a.path), std::string::npos) << msg;
  EXPECT_NE(msg.find(b.path + " would overwrite it"), std::string::npos) << msg;
  EXPECT_EQ(test::slurp(dir / "out" / "checker.png"), "image of a");
  EXPECT_FALSE(fs::exists(dir / "out" / "b.gltf"));
  // The same source image again is no conflict.
  fs::copy_file(dir / "a" / "a.gltf", dir / "a" / "c.gltf");
  EXPECT_NO_THROW(write(load((dir / "a" / "c.gltf").string()), {}, (dir / "out" / "c.gltf").string(), o));
}

}  // namespace
}  // namespace pinnbake::gltf
