#include "gltf/validate.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>

#include "core/error.h"
#include "gltf/extract.h"
#include "synthetic.h"
#include "test_util.h"

namespace pinnbake::gltf {
namespace {

using test::Gltf;

constexpr float nan_f = std::numeric_limits<float>::quiet_NaN();
constexpr float inf_f = std::numeric_limits<float>::infinity();

// Writes g as a .gltf with an embedded buffer, loads it, lets `mutate` break what tinygltf would refuse
// to load, and validates.
std::vector<Finding> findings_of(const Gltf& g, const std::function<void(tinygltf::Model&)>& mutate = {}) {
  test::TempDir dir;
  g.write_embedded(dir / "a.gltf");
  Asset a = load((dir / "a.gltf").string());
  if (mutate) mutate(a.model);
  return validate(a);
}

std::string show(const std::vector<Finding>& f) {
  std::string s;
  for (const auto& x : f) s += "\n  " + x.object + ": " + x.reason;
  return s;
}

void expect_only(const std::vector<Finding>& f, const std::string& object, const std::string& reason) {
  ASSERT_EQ(f.size(), 1u) << show(f);
  EXPECT_EQ(f[0].object, object);
  EXPECT_EQ(f[0].reason, reason);
}

// One node, translation over `times` with VEC3 FLOAT `values` (3 per key), LINEAR unless told.
Gltf translation(const std::vector<float>& times, const std::vector<float>& values,
                 const std::string& interpolation = "LINEAR") {
  Gltf g;
  const int n = g.node();
  const int in = g.times(times);
  const int out = g.accessor(g.view_of(values), test::FLOAT, "VEC3", values.size() / 3);
  g.animate(n, "translation", in, out, interpolation);
  return g;
}

Gltf simple() { return translation({0.f, 1.f, 2.f}, {0, 0, 0, 1, 2, 3, 4, 5, 6}); }

TEST(Validate, SimpleAssetAndEveryTestdataFileHaveNoFindings) {
  EXPECT_TRUE(findings_of(simple()).empty()) << show(findings_of(simple()));
  for (const char* name : {"spring_linear.gltf", "spring_step.gltf", "spring_cubic.glb", "spring_keys5.gltf",
                           "spring_damped.gltf", "spring_sparse.gltf", "spring_embedded.gltf", "multi_anim.glb",
                           "chain.gltf", "passthrough.gltf", "demo.gltf"}) {
    SCOPED_TRACE(name);
    const Asset a = load(test::testdata(name).string());
    EXPECT_TRUE(validate(a).empty()) << show(validate(a));
    EXPECT_NO_THROW(require_valid(a));
  }
}

// --- index ranges ---

TEST(Validate, ChannelSamplerOutOfRange) {
  Gltf g = simple();
  g.doc["animations"][0]["channels"][0]["sampler"] = 5;
  expect_only(findings_of(g), "animations[0].channels[0].sampler", "unresolved reference 5 (1 samplers)");
}

TEST(Validate, TargetNodeOutOfRange) {
  Gltf g = simple();
  g.doc["animations"][0]["channels"][0]["target"]["node"] = 7;
  expect_only(findings_of(g), "animations[0].channels[0].target.node", "unresolved reference 7 (1 nodes)");
}

TEST(Validate, SamplerInputOutOfRange) {
  Gltf g = simple();
  g.doc["animations"][0]["samplers"][0]["input"] = 9;
  expect_only(findings_of(g), "animations[0].samplers[0].input", "unresolved reference 9 (2 accessors)");
}

TEST(Validate, SamplerOutputOutOfRange) {
  Gltf g = simple();
  g.doc["animations"][0]["samplers"][0]["output"] = 2;
  expect_only(findings_of(g), "animations[0].samplers[0].output", "unresolved reference 2 (2 accessors)");
}

TEST(Validate, AccessorBufferViewOutOfRange) {
  const auto f = findings_of(simple(), [](tinygltf::Model& m) { m.accessors[1].bufferView = 4; });
  expect_only(f, "accessors[1].bufferView", "unresolved reference 4 (2 bufferViews)");
}

TEST(Validate, BufferViewBufferOutOfRange) {
  const auto f = findings_of(simple(), [](tinygltf::Model& m) { m.bufferViews[0].buffer = 3; });
  expect_only(f, "bufferViews[0].buffer", "unresolved reference 3 (1 buffers)");
}

TEST(Validate, BufferViewPastItsBuffer) {
  // The buffer holds 12 bytes of times then 36 of values: 48 bytes; the values view claims 40.
  const auto f = findings_of(simple(), [](tinygltf::Model& m) { m.bufferViews[1].byteLength = 40; });
  expect_only(f, "bufferViews[1]", "bytes 12..52 run past the end of buffers[0] (48 bytes)");
}

// --- target ---

TEST(Validate, UnknownTargetPath) {
  Gltf g = simple();
  g.doc["animations"][0]["channels"][0]["target"]["path"] = "color";
  expect_only(findings_of(g), "animations[0].channels[0].target.path", "unknown path 'color'");
}

TEST(Validate, ChannelWithoutNodeIsIgnored) {
  // Spec 3.11: without target.node the target may come from an extension; pinnbake leaves it alone.
  Gltf g = simple();
  g.doc["animations"][0]["channels"][0]["target"].erase("node");
  g.doc["animations"][0]["channels"][0]["target"]["path"] = "pointer";
  test::TempDir dir;
  g.write_embedded(dir / "a.gltf");
  const Asset a = load((dir / "a.gltf").string());
  EXPECT_TRUE(validate(a).empty()) << show(validate(a));
  EXPECT_TRUE(extract_tracks(a).empty());
}

TEST(Validate, DuplicateTargetsWithinOneAnimation) {
  Gltf g = simple();
  g.doc["animations"][0]["channels"].push_back(g.doc["animations"][0]["channels"][0]);
  expect_only(findings_of(g), "animations[0].channels[1].target", "same node and path as channels[0]");
}

TEST(Validate, SameTargetInTwoAnimationsIsFine) {
  Gltf g = simple();
  g.doc["animations"].push_back(g.doc["animations"][0]);
  EXPECT_TRUE(findings_of(g).empty()) << show(findings_of(g));
}

TEST(Validate, TrsTargetOnMatrixNode) {
  Gltf g = simple();
  g.doc["nodes"][0]["matrix"] = {2, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  expect_only(findings_of(g), "animations[0].channels[0].target.node",
              "node 0 has a matrix; translation cannot animate it");
}

TEST(Validate, WeightsTargetWithoutMorphTargets) {
  Gltf g;
  const int plain = g.node();
  const int meshed = g.morph_node(0);
  const int in = g.times({0.f, 1.f});
  const int out = g.accessor(g.view_of(std::vector<float>{0, 1}), test::FLOAT, "SCALAR", 2);
  g.animate(plain, "weights", in, out);
  g.animate(meshed, "weights", in, out);
  const auto f = findings_of(g);
  ASSERT_EQ(f.size(), 2u) << show(f);
  EXPECT_EQ(f[0].object, "animations[0].channels[0].target.node");
  EXPECT_EQ(f[0].reason, "node 0 has no morph targets for a weights channel");
  EXPECT_EQ(f[1].object, "animations[1].channels[0].target.node");
  EXPECT_EQ(f[1].reason, "node 1 has no morph targets for a weights channel");
}

// --- accessor formats ---

TEST(Validate, InputMustBeScalarFloat) {
  Gltf g;
  const int n = g.node();
  const int in = g.accessor(g.view_of(std::vector<std::uint32_t>{0, 1}), test::UINT, "SCALAR", 2);
  const int out = g.accessor(g.view_of(std::vector<float>(6, 0.f)), test::FLOAT, "VEC3", 2);
  g.animate(n, "translation", in, out);
  expect_only(findings_of(g), "animations[0].samplers[0].input",
              "accessor 0 is SCALAR UNSIGNED_INT; times must be SCALAR FLOAT");
}

// Output accessor of `type`/`component` (count elements, no bufferView: zeros) animating `path`.
Gltf output_format(const std::string& path, const std::string& type, int component, bool normalized,
                   std::size_t count = 2) {
  Gltf g;
  const int n = path == "weights" ? g.morph_node(1) : g.node();
  const int in = g.times({0.f, 1.f});
  const int out = g.accessor(-1, component, type, count, 0, normalized);
  g.animate(n, path, in, out);
  return g;
}

TEST(Validate, OutputFormatPerPath) {
  const std::string vec3 = "VEC3 FLOAT";
  const std::string norm = " or normalized BYTE/UNSIGNED_BYTE/SHORT/UNSIGNED_SHORT";
  struct Case {
    std::string path, type;
    int component;
    bool normalized;
    std::string got, need;
  };
  const std::vector<Case> bad = {
      {"translation", "VEC4", test::FLOAT, false, "VEC4 FLOAT", vec3},
      {"scale", "VEC3", test::BYTE, true, "VEC3 normalized BYTE", vec3},
      {"rotation", "VEC4", test::SHORT, false, "VEC4 SHORT", "VEC4 FLOAT" + norm},
      {"rotation", "VEC4", test::UINT, true, "VEC4 normalized UNSIGNED_INT", "VEC4 FLOAT" + norm},
      {"rotation", "VEC3", test::FLOAT, false, "VEC3 FLOAT", "VEC4 FLOAT" + norm},
      {"weights", "VEC2", test::FLOAT, false, "VEC2 FLOAT", "SCALAR FLOAT" + norm},
      {"weights", "SCALAR", test::UBYTE, false, "SCALAR UNSIGNED_BYTE", "SCALAR FLOAT" + norm},
  };
  for (const auto& c : bad) {
    SCOPED_TRACE(c.path + " " + c.got);
    expect_only(findings_of(output_format(c.path, c.type, c.component, c.normalized)),
                "animations[0].channels[0].sampler",
                // weights nodes get a mesh first, whose POSITION accessor is accessors[0]
                "output accessor " + std::string(c.path == "weights" ? "2" : "1") + " is " + c.got + "; " + c.path + " needs " + c.need);
  }
}

TEST(Validate, AcceptedOutputFormats) {
  // Zero data: rotations would not be unit quaternions, so they get real keys below.
  for (const auto& [type, ct, normalized] : std::vector<std::tuple<std::string, int, bool>>{
           {"SCALAR", test::FLOAT, false}, {"SCALAR", test::BYTE, true}, {"SCALAR", test::UBYTE, true},
           {"SCALAR", test::SHORT, true}, {"SCALAR", test::USHORT, true}}) {
    SCOPED_TRACE(type + std::to_string(ct));
    const auto f = findings_of(output_format("weights", type, ct, normalized));
    EXPECT_TRUE(f.empty()) << show(f);
  }
  Gltf g;
  const int in = g.times({0.f, 1.f});
  const int i8 = g.accessor(g.view_of(std::vector<std::int8_t>{0, 0, 0, 127, 0, 127, 0, 0}), test::BYTE, "VEC4", 2, 0, true);
  const int u8 = g.accessor(g.view_of(std::vector<std::uint8_t>{0, 0, 0, 255, 0, 255, 0, 0}), test::UBYTE, "VEC4", 2, 0, true);
  const int i16 = g.accessor(g.view_of(std::vector<std::int16_t>{0, 0, 0, 32767, 0, 0, -32767, 0}), test::SHORT, "VEC4",
                             2, 0, true);
  const int u16 = g.accessor(g.view_of(std::vector<std::uint16_t>{0, 0, 0, 65535, 65535, 0, 0, 0}), test::USHORT, "VEC4",
                             2, 0, true);
  for (int out : {i8, u8, i16, u16}) g.animate(g.node(), "rotation", in, out);
  EXPECT_TRUE(findings_of(g).empty()) << show(findings_of(g));
}

// --- counts ---

TEST(Validate, OutputCountLinear) {
  expect_only(findings_of(output_format("translation", "VEC3", test::FLOAT, false, 3)),
              "animations[0].channels[0].sampler", "output accessor 1 has 3 elements; expected 2 (2 keys)");
}

TEST(Validate, OutputCountCubic) {
  Gltf g = translation({0.f, 1.f}, std::vector<float>(3 * 5, 0.f), "CUBICSPLINE");
  expect_only(findings_of(g), "animations[0].channels[0].sampler",
              "output accessor 1 has 5 elements; expected 6 (2 keys x 3 (CUBICSPLINE))");
  EXPECT_TRUE(findings_of(translation({0.f, 1.f}, std::vector<float>(3 * 6, 0.f), "CUBICSPLINE")).empty());
}

TEST(Validate, OutputCountWeightsCountsMorphTargets) {
  Gltf g;
  const int n = g.morph_node(3);
  const int in = g.times({0.f, 1.f});
  const int linear = g.accessor(-1, test::FLOAT, "SCALAR", 2 * 3);
  const int short_cubic = g.accessor(-1, test::FLOAT, "SCALAR", 2 * 3 * 2);
  const int cubic = g.accessor(-1, test::FLOAT, "SCALAR", 2 * 3 * 3);
  g.animate(n, "weights", in, linear);
  g.animate(n, "weights", in, short_cubic, "CUBICSPLINE");
  g.animate(n, "weights", in, cubic, "CUBICSPLINE");
  expect_only(findings_of(g), "animations[1].channels[0].sampler",
              "output accessor 3 has 12 elements; expected 18 (2 keys x 3 (CUBICSPLINE) x 3 morph targets)");
}

// --- interpolation and key counts ---

TEST(Validate, UnknownInterpolation) {
  Gltf g = simple();
  g.doc["animations"][0]["samplers"][0]["interpolation"] = "SMOOTH";
  expect_only(findings_of(g), "animations[0].samplers[0].interpolation", "unknown interpolation 'SMOOTH'");
}

TEST(Validate, AtLeastOneKey) {
  Gltf g;
  const int n = g.node();
  const int in = g.accessor(-1, test::FLOAT, "SCALAR", 1);
  const int out = g.accessor(-1, test::FLOAT, "VEC3", 1);
  g.animate(n, "translation", in, out);
  // The load refuses count 0 in the JSON (gltf/schema.h); the model is emptied after it.
  const auto empty = [](tinygltf::Model& m) {
    for (auto& a : m.accessors) a.count = 0;
  };
  expect_only(findings_of(g, empty), "animations[0].samplers[0].input", "no keys (accessor 0 has count 0)");
}

TEST(Validate, OneKeyIsEnoughForLinearAndStepButNotCubic) {
  EXPECT_TRUE(findings_of(translation({0.5f}, {1, 2, 3})).empty());
  EXPECT_TRUE(findings_of(translation({0.5f}, {1, 2, 3}, "STEP")).empty());
  expect_only(findings_of(translation({0.5f}, {0, 0, 0, 1, 2, 3, 0, 0, 0}, "CUBICSPLINE")),
              "animations[0].samplers[0].input", "CUBICSPLINE needs at least 2 keys, has 1");
}

// --- times ---

TEST(Validate, TimesStrictlyIncreasing) {
  expect_only(findings_of(translation({0.f, 1.f, 1.f}, std::vector<float>(9, 0.f))),
              "animations[0].samplers[0].input", "times not strictly increasing at key 2 (1 after 1)");
  expect_only(findings_of(translation({0.f, 2.f, 1.f, 3.f}, std::vector<float>(12, 0.f))),
              "animations[0].samplers[0].input", "times not strictly increasing at key 2 (1 after 2)");
}

TEST(Validate, TimesNotNegative) {
  expect_only(findings_of(translation({-0.5f, 1.f}, std::vector<float>(6, 0.f))), "animations[0].samplers[0].input",
              "time at key 0 is negative (-0.5)");
}

// The times' min/max are left out: JSON holds a non-finite bound as null, which the load refuses before
// the data is looked at (gltf/schema.h).
Gltf without_bounds(Gltf g) {
  for (auto& a : g.doc["accessors"]) a.erase("min"), a.erase("max");
  return g;
}

TEST(Validate, TimesFinite) {
  expect_only(findings_of(without_bounds(translation({0.f, nan_f, 2.f}, std::vector<float>(9, 0.f)))),
              "animations[0].samplers[0].input", "time at key 1 is not finite (nan)");
  expect_only(findings_of(without_bounds(translation({0.f, 1.f, inf_f}, std::vector<float>(9, 0.f)))),
              "animations[0].samplers[0].input", "time at key 2 is not finite (inf)");
}

// --- values ---

TEST(Validate, ValuesFinite) {
  expect_only(findings_of(translation({0.f, 1.f}, {0, 0, 0, 1, -inf_f, 3})), "animations[0].samplers[0].output",
              "value not finite at element 1 component 1 (-inf)");
}

TEST(Validate, RotationKeysUnitLength) {
  Gltf g;
  const int n = g.node();
  const int in = g.times({0.f, 1.f});
  // Key 1 is the Khronos validator's quaternion_non_unit_values case; its report gives the length as
  // 0.5477225697477194 (the float32 keys), 9 significant digits here.
  const int out = g.accessor(g.view_of(std::vector<float>{0, 0, 0, 1, 0.1f, 0.2f, 0.3f, 0.4f}), test::FLOAT, "VEC4", 2);
  g.animate(n, "rotation", in, out);
  expect_only(findings_of(g), "animations[0].channels[0].sampler",
              "rotation at key 1 is not a unit quaternion (length 0.54772257)");
}

TEST(Validate, CubicRotationChecksValuesNotTangents) {
  Gltf g;
  const int n = g.node();
  const int in = g.times({0.f, 1.f});
  // (in-tangent, value, out-tangent) per key; tangents are derivatives, any length.
  const std::vector<float> ok = {5, 5, 5, 5, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 7, 0, 0, 0};
  g.animate(n, "rotation", in, g.accessor(g.view_of(ok), test::FLOAT, "VEC4", 6), "CUBICSPLINE");
  EXPECT_TRUE(findings_of(g).empty()) << show(findings_of(g));
  std::vector<float> bad = ok;
  bad[4 + 12] = 0.5f;  // key 1's value becomes (0.5, 1, 0, 0), length 1.118
  g.animate(g.node(), "rotation", in, g.accessor(g.view_of(bad), test::FLOAT, "VEC4", 6), "CUBICSPLINE");
  expect_only(findings_of(g), "animations[1].channels[0].sampler",
              "rotation at key 1 is not a unit quaternion (length 1.11803399)");
}

// --- accessor bounds ---

TEST(Validate, AccessorPastItsBufferView) {
  Gltf g;
  const int n = g.node();
  const int in = g.times({0.f, 1.f});
  const int out = g.accessor(g.view_of(std::vector<float>(6, 0.f)), test::FLOAT, "VEC3", 2, 4);
  g.animate(n, "translation", in, out);
  expect_only(findings_of(g), "accessors[1]",
              "data runs past the end of bufferViews[1]: byteOffset 4 + stride 12 x 1 + element 12 bytes > byteLength 24");
}

TEST(Validate, StridedAccessorPastItsBufferView) {
  // Interleaved view (stride 24) holding 2 elements needs 24 + 12 = 36 bytes; it has 32.
  Gltf g;
  const int n = g.node();
  const int in = g.times({0.f, 1.f});
  const int v = g.view(g.append(std::vector<float>(8, 0.f)), 32, 24);
  const int out = g.accessor(v, test::FLOAT, "VEC3", 2);
  g.animate(n, "translation", in, out);
  expect_only(findings_of(g), "accessors[1]",
              "data runs past the end of bufferViews[1]: byteOffset 0 + stride 24 x 1 + element 12 bytes > byteLength 32");
}

TEST(Validate, ByteStrideSmallerThanElement) {
  const auto f = findings_of(simple(), [](tinygltf::Model& m) { m.bufferViews[1].byteStride = 8; });
  expect_only(f, "bufferViews[1].byteStride", "8 is smaller than the 12-byte elements of accessors[1]");
}

// Translation output of 3 keys, base all zeros, with a sparse part of `indices`.
Gltf sparse_translation(const std::vector<std::uint16_t>& indices) {
  Gltf g;
  const int n = g.node();
  const int in = g.times({0.f, 1.f, 2.f});
  const int out = g.accessor(-1, test::FLOAT, "VEC3", 3);
  g.sparse(out, indices, test::USHORT, std::vector<float>(3 * indices.size(), 1.f));
  g.animate(n, "translation", in, out);
  return g;
}

TEST(Validate, SparseIndicesInRange) {
  EXPECT_TRUE(findings_of(sparse_translation({0, 2})).empty());
  expect_only(findings_of(sparse_translation({1, 3})), "accessors[1].sparse.indices", "index 3 at 1 is not below count 3");
}

TEST(Validate, SparseIndicesStrictlyIncreasing) {
  expect_only(findings_of(sparse_translation({2, 1})), "accessors[1].sparse.indices",
              "not strictly increasing at 1 (1 after 2)");
  expect_only(findings_of(sparse_translation({1, 1})), "accessors[1].sparse.indices",
              "not strictly increasing at 1 (1 after 1)");
}

TEST(Validate, SparseCountAtMostCount) {
  expect_only(findings_of(sparse_translation({0, 1, 2, 2})), "accessors[1].sparse.count", "4 is not in 1..3");
}

TEST(Validate, SparseIndicesPastTheirBufferView) {
  const auto f = findings_of(sparse_translation({0, 2}), [](tinygltf::Model& m) { m.accessors[1].sparse.indices.byteOffset = 2; });
  expect_only(f, "accessors[1].sparse.indices",
              "data runs past the end of bufferViews[1]: byteOffset 2 + stride 2 x 1 + element 2 bytes > byteLength 4");
}

// --- scene graph (regression: loops, shared children and an unresolved scene baked with exit 0
// and the output carried the loop)

TEST(Validate, NodeLoopIsRefused) {
  Gltf g = simple();
  g.node();
  g.doc["nodes"][0]["children"] = {1};
  g.doc["nodes"][1]["children"] = {0};
  const auto f = findings_of(g);
  ASSERT_EQ(f.size(), 1u) << show(f);
  EXPECT_EQ(f[0].object, "nodes[0]");
  EXPECT_EQ(f[0].reason, "is its own ancestor (a loop through nodes[1]): the scene graph must be a forest");
}

TEST(Validate, SelfParentIsALoop) {
  Gltf g = simple();
  g.doc["nodes"][0]["children"] = {0};
  expect_only(findings_of(g), "nodes[0]", "is its own ancestor (a loop through nodes[0]): the scene graph must be a forest");
}

TEST(Validate, NodeWithTwoParentsIsRefused) {
  Gltf g = simple();
  g.node();
  g.node();
  g.doc["nodes"][1]["children"] = {0};
  g.doc["nodes"][2]["children"] = {0};
  expect_only(findings_of(g), "nodes[2].children[0]",
              "node 0 already has the parent nodes[1]: the scene graph must be a forest");
}

TEST(Validate, UnresolvedSceneAndSceneNodes) {
  Gltf g = simple();
  g.doc["scenes"] = {{{"nodes", {0}}}};
  g.doc["scene"] = 1;
  expect_only(findings_of(g), "scene", "unresolved reference 1 (1 scenes)");
  g.doc["scene"] = 0;
  g.doc["scenes"][0]["nodes"] = {3};
  expect_only(findings_of(g), "scenes[0].nodes[0]", "unresolved reference 3 (1 nodes)");
}

TEST(Validate, SceneRootsHaveNoParent) {
  Gltf g = simple();
  g.node();
  g.doc["nodes"][1]["children"] = {0};
  g.doc["scenes"] = {{{"nodes", {1, 0}}}};
  expect_only(findings_of(g), "scenes[0].nodes[1]", "node 0 is not a root (its parent is nodes[1])");
}

TEST(Validate, BadIndicesAnywhereAreFound) {
  Gltf g = simple();
  g.doc["nodes"][0]["mesh"] = 2;
  g.doc["nodes"][0]["children"] = {7};
  const auto f = findings_of(g);
  ASSERT_EQ(f.size(), 2u) << show(f);
  EXPECT_EQ(f[0].object, "nodes[0].mesh");
  EXPECT_EQ(f[0].reason, "unresolved reference 2 (0 meshes)");
  EXPECT_EQ(f[1].object, "nodes[0].children[0]");
  EXPECT_EQ(f[1].reason, "unresolved reference 7 (1 nodes)");
}

// Regression: the Khronos validator's valid.gltf (times from an accessor without a bufferView,
// all zeros) was refused although the default bake selects none of its channels.
TEST(Validate, KeyDataFindingsRefuseOnlyWhenTheirSamplerIsBaked) {
  Gltf g = translation({0.f, 1.f, 1.f}, {0, 0, 0, 1, 2, 3, 4, 5, 6});
  const int n2 = g.node();
  const int in = g.times({0.f, 1.f});
  const int out = g.accessor(g.view_of(std::vector<float>{0, 0, 0, 1, 1, 1}), test::FLOAT, "VEC3", 2);
  g.doc["animations"][0]["samplers"].push_back({{"input", in}, {"output", out}});
  g.doc["animations"][0]["channels"].push_back({{"sampler", 1}, {"target", {{"node", n2}, {"path", "translation"}}}});
  test::TempDir dir;
  g.write_embedded(dir / "a.gltf");
  const Asset a = load((dir / "a.gltf").string());
  const auto f = validate(a);
  ASSERT_EQ(f.size(), 1u) << show(f);
  EXPECT_EQ(f[0].animation, 0);
  EXPECT_EQ(f[0].sampler, 0);
  const std::vector<std::pair<int, int>> none, second{{0, 1}}, first{{0, 0}};
  EXPECT_NO_THROW(require_valid(a, &none));
  EXPECT_NO_THROW(require_valid(a, &second));
  EXPECT_NE(test::error_message([&] { require_valid(a, &first); }, Exit::bad_input).find("times not strictly increasing"),
            std::string::npos);
  test::error_message([&] { require_valid(a); }, Exit::bad_input);
  // Structural findings stay errors whatever is baked.
  g.doc["nodes"][0]["children"] = {0};
  g.write_embedded(dir / "b.gltf");
  const Asset b = load((dir / "b.gltf").string());
  EXPECT_NE(test::error_message([&] { require_valid(b, &none); }, Exit::bad_input).find("nodes[0]: is its own ancestor"),
            std::string::npos);
}

// --- require_valid / format ---

TEST(Validate, RequireValidThrowsTheFirstFindingAndCountsTheRest) {
  Gltf g = translation({0.f, 1.f, 1.f}, {0, 0, 0, 1, nan_f, 0, 0, 0, 0});
  g.doc["animations"][0]["channels"][0]["target"]["node"] = 4;
  test::TempDir dir;
  g.write_embedded(dir / "bad.gltf");
  const Asset a = load((dir / "bad.gltf").string());
  const auto f = validate(a);
  ASSERT_EQ(f.size(), 3u) << show(f);
  EXPECT_EQ(format(a, f[0]), a.path + ": animations[0].samplers[0].input: times not strictly increasing at key 2 (1 after 1)");
  try {
    require_valid(a);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), Exit::bad_input);
    EXPECT_EQ(std::string(e.what()),
              a.path + ": animations[0].samplers[0].input: times not strictly increasing at key 2 (1 after 1) (and 2 more)");
  }
}

}  // namespace
}  // namespace pinnbake::gltf
