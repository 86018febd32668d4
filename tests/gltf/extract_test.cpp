#include "gltf/extract.h"

#include <gtest/gtest.h>

#include <cmath>

#include "../../tools/testdata_motions.h"
#include "core/error.h"
#include "gltf/validate.h"
#include "synthetic.h"
#include "test_util.h"

namespace pinnbake::gltf {
namespace {

using test::Gltf;

std::vector<Track> tracks_of(const Gltf& g) {
  test::TempDir dir;
  g.write_glb(dir / "a.glb");
  const Asset a = load((dir / "a.glb").string());
  EXPECT_TRUE(validate(a).empty()) << format(a, validate(a).front());
  return extract_tracks(a);
}

std::vector<double> d(std::initializer_list<double> v) { return v; }

TEST(Extract, TrackMetadataAndTightLayout) {
  Gltf g;
  g.node();
  const int n = g.node({{"name", "N"}});
  const int in = g.times({0.f, 0.5f, 2.f});
  const int out = g.accessor(g.view_of(std::vector<float>{1, 2, 3, 4, 5, 6, 7, 8, 9}), test::FLOAT, "VEC3", 3);
  g.animate(n, "scale", in, out, "STEP");
  g.animate(n, "translation", in, out);
  const auto t = tracks_of(g);
  ASSERT_EQ(t.size(), 2u);
  EXPECT_EQ(t[0].animation, 0);
  EXPECT_EQ(t[0].channel, 0);
  EXPECT_EQ(t[0].sampler, 0);
  EXPECT_EQ(t[0].node, 1);
  EXPECT_EQ(t[0].path, Path::scale);
  EXPECT_EQ(t[0].interpolation, Interpolation::step);
  EXPECT_EQ(t[0].components, 3);
  EXPECT_EQ(t[0].times, d({0.0, 0.5, 2.0}));
  EXPECT_EQ(t[0].values, d({1, 2, 3, 4, 5, 6, 7, 8, 9}));
  EXPECT_TRUE(t[0].in_tangents.empty());
  EXPECT_EQ(t[1].animation, 1);
  EXPECT_EQ(t[1].path, Path::translation);
  EXPECT_EQ(t[1].interpolation, Interpolation::linear);
  EXPECT_EQ(t[1].where(), "animations[1].channels[0]");
}

TEST(Extract, AccessorByteOffset) {
  Gltf g;
  const int n = g.node();
  const int in = g.times({0.f, 1.f});
  // Two junk floats precede the data inside the view.
  const int v = g.view_of(std::vector<float>{-9, -9, 1, 2, 3, 4, 5, 6});
  g.animate(n, "translation", in, g.accessor(v, test::FLOAT, "VEC3", 2, 8));
  EXPECT_EQ(tracks_of(g).at(0).values, d({1, 2, 3, 4, 5, 6}));
}

TEST(Extract, InterleavedByteStride) {
  Gltf g;
  const int n = g.node();
  const int in = g.times({0.f, 1.f});
  // translation and scale interleaved per key: t0 s0 t1 s1, stride 24 bytes.
  const std::vector<float> data = {1, 2, 3, 10, 20, 30, 4, 5, 6, 40, 50, 60};
  const int v = g.view(g.append(data), data.size() * 4, 24);
  g.animate(n, "translation", in, g.accessor(v, test::FLOAT, "VEC3", 2, 0));
  g.animate(n, "scale", in, g.accessor(v, test::FLOAT, "VEC3", 2, 12));
  const auto t = tracks_of(g);
  EXPECT_EQ(t.at(0).values, d({1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(t.at(1).values, d({10, 20, 30, 40, 50, 60}));
}

TEST(Extract, StrideWiderThanElementWithPadding) {
  Gltf g;
  const int n = g.node();
  const int in = g.times({0.f, 1.f, 2.f});
  const std::vector<float> data = {1, 2, 3, -1, 4, 5, 6, -1, 7, 8, 9};  // the last key needs no padding
  const int v = g.view(g.append(data), data.size() * 4, 16);
  g.animate(n, "translation", in, g.accessor(v, test::FLOAT, "VEC3", 3));
  EXPECT_EQ(tracks_of(g).at(0).values, d({1, 2, 3, 4, 5, 6, 7, 8, 9}));
}

TEST(Extract, SparseOverABufferViewWithEachIndexType) {
  for (int index_type : {test::UBYTE, test::USHORT, test::UINT}) {
    SCOPED_TRACE(index_type);
    Gltf g;
    const int n = g.node();
    const int in = g.times({0.f, 1.f, 2.f, 3.f});
    const int out = g.accessor(g.view_of(std::vector<float>{1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4}), test::FLOAT, "VEC3", 4);
    const std::vector<float> sv = {-1, -2, -3, -7, -8, -9};
    if (index_type == test::UBYTE) g.sparse(out, std::vector<std::uint8_t>{1, 3}, index_type, sv);
    if (index_type == test::USHORT) g.sparse(out, std::vector<std::uint16_t>{1, 3}, index_type, sv);
    if (index_type == test::UINT) g.sparse(out, std::vector<std::uint32_t>{1, 3}, index_type, sv);
    g.animate(n, "translation", in, out);
    EXPECT_EQ(tracks_of(g).at(0).values, d({1, 1, 1, -1, -2, -3, 3, 3, 3, -7, -8, -9}));
  }
}

TEST(Extract, SparseWithoutBufferViewStartsFromZeros) {
  Gltf g;
  const int n = g.node();
  const int in = g.times({0.f, 1.f, 2.f});
  const int out = g.accessor(-1, test::FLOAT, "VEC3", 3);
  g.sparse(out, std::vector<std::uint16_t>{2}, test::USHORT, std::vector<float>{5, 6, 7});
  g.animate(n, "translation", in, out);
  EXPECT_EQ(tracks_of(g).at(0).values, d({0, 0, 0, 0, 0, 0, 5, 6, 7}));
}

TEST(Extract, SparseTimes) {
  Gltf g;
  const int n = g.node();
  const int in = g.times({0.f, 9.f, 2.f});
  g.sparse(in, std::vector<std::uint8_t>{1}, test::UBYTE, std::vector<float>{1.5f});
  g.animate(n, "translation", in, g.accessor(-1, test::FLOAT, "VEC3", 3));
  EXPECT_EQ(tracks_of(g).at(0).times, d({0.0, 1.5, 2.0}));
}

// Normalized integers decode per spec 3.11: signed max(c / (2^(n-1) - 1), -1), unsigned c / (2^n - 1).
TEST(Extract, NormalizedRotations) {
  Gltf g;
  const int in = g.times({0.f, 1.f});
  const int i8 = g.accessor(g.view_of(std::vector<std::int8_t>{0, 0, 0, 127, -128, -127, 64, 1}), test::BYTE, "VEC4", 2, 0, true);
  const int u8 = g.accessor(g.view_of(std::vector<std::uint8_t>{0, 0, 0, 255, 128, 1, 0, 0}), test::UBYTE, "VEC4", 2, 0, true);
  const int i16 = g.accessor(g.view_of(std::vector<std::int16_t>{0, 0, 0, 32767, -32768, -32767, 16384, 0}), test::SHORT,
                             "VEC4", 2, 0, true);
  const int u16 = g.accessor(g.view_of(std::vector<std::uint16_t>{0, 0, 0, 65535, 65535, 0, 0, 0}), test::USHORT, "VEC4", 2,
                             0, true);
  for (int out : {i8, u8, i16, u16}) g.animate(g.node(), "rotation", in, out);
  test::TempDir dir;
  g.write_glb(dir / "a.glb");
  // Keys 1 of BYTE/SHORT are not unit length: extraction does not need validate().
  const auto t = extract_tracks(load((dir / "a.glb").string()));
  ASSERT_EQ(t.size(), 4u);
  EXPECT_EQ(t[0].values, d({0, 0, 0, 1, -1, -1, 64 / 127.0, 1 / 127.0}));
  EXPECT_EQ(t[1].values, d({0, 0, 0, 1, 128 / 255.0, 1 / 255.0, 0, 0}));
  EXPECT_EQ(t[2].values, d({0, 0, 0, 1, -1, -1, 16384 / 32767.0, 0}));
  EXPECT_EQ(t[3].values, d({0, 0, 0, 1, 1, 0, 0, 0}));
}

TEST(Extract, NormalizedWeightsLinearAndCubic) {
  Gltf g;
  const int n = g.morph_node(2);
  const int in = g.times({0.f, 1.f});
  // LINEAR: key-major, one number per morph target.
  g.animate(n, "weights", in, g.accessor(g.view_of(std::vector<std::uint8_t>{255, 0, 51, 102}), test::UBYTE, "SCALAR", 4, 0, true));
  // CUBICSPLINE: per key (in-tangents of all targets, values, out-tangents).
  const std::vector<std::int16_t> c = {1, 2, 32767, 0, 3, 4, /*key 1*/ 5, 6, 0, -32767, 7, 8};
  g.animate(n, "weights", in, g.accessor(g.view_of(c), test::SHORT, "SCALAR", 12, 0, true), "CUBICSPLINE");
  const auto t = tracks_of(g);
  ASSERT_EQ(t.size(), 2u);
  EXPECT_EQ(t[0].components, 2);
  EXPECT_EQ(t[0].values, d({1, 0, 51 / 255.0, 102 / 255.0}));
  EXPECT_EQ(t[1].components, 2);
  const double s = 32767.0;
  EXPECT_EQ(t[1].in_tangents, d({1 / s, 2 / s, 5 / s, 6 / s}));
  EXPECT_EQ(t[1].values, d({1, 0, 0, -1}));
  EXPECT_EQ(t[1].out_tangents, d({3 / s, 4 / s, 7 / s, 8 / s}));
}

TEST(Extract, CubicTranslationSplitsTangents) {
  Gltf g;
  const int n = g.node();
  const int in = g.times({0.f, 1.f});
  const std::vector<float> v = {1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14, 15, 16, 17, 18, 19};
  g.animate(n, "translation", in, g.accessor(g.view_of(v), test::FLOAT, "VEC3", 6), "CUBICSPLINE");
  const auto t = tracks_of(g).at(0);
  EXPECT_EQ(t.interpolation, Interpolation::cubic);
  EXPECT_EQ(t.in_tangents, d({1, 2, 3, 11, 12, 13}));
  EXPECT_EQ(t.values, d({4, 5, 6, 14, 15, 16}));
  EXPECT_EQ(t.out_tangents, d({7, 8, 9, 17, 18, 19}));
}

TEST(Extract, ReadAccessorNamesTheAccessorWhenOutOfBounds) {
  Gltf g;
  const int n = g.node();
  const int in = g.times({0.f, 1.f});
  g.animate(n, "translation", in, g.accessor(g.view_of(std::vector<float>(6, 0.f)), test::FLOAT, "VEC3", 2, 4));
  test::TempDir dir;
  g.write_glb(dir / "a.glb");
  const Asset a = load((dir / "a.glb").string());
  try {
    read_accessor(a.model, 1);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), Exit::bad_input);
    EXPECT_EQ(std::string(e.what()), "accessors[1]: data runs past the end of its bufferView");
  }
}

// --- testdata: key values are the analytic motion rounded to float32 (testdata/README.md) ---

void expect_float_of(double stored, double analytic, const std::string& what) {
  EXPECT_EQ(stored, static_cast<double>(static_cast<float>(analytic))) << what;
}

// A LINEAR-or-STEP track holding key i's value key(i) at k.time(i).
template <class KeyValue>
void expect_keyed_track(const Track& t, const testdata::Keys& k, KeyValue key) {
  ASSERT_EQ(t.key_count(), k.count);
  ASSERT_EQ(t.components, 3);
  for (int i = 0; i < k.count; ++i) {
    expect_float_of(t.times[static_cast<std::size_t>(i)], k.time(i), "time " + std::to_string(i));
    const testdata::Vec3 x = key(i);
    for (int c = 0; c < 3; ++c)
      expect_float_of(t.values[static_cast<std::size_t>(3 * i + c)], x[static_cast<std::size_t>(c)],
                      "key " + std::to_string(i) + " component " + std::to_string(c));
  }
}

void expect_spring_track(const Track& t, const testdata::Spring& s, const testdata::Keys& k) {
  expect_keyed_track(t, k, [&](int i) { return s.position(k.time(i)); });
}

TEST(ExtractTestdata, SpringFilesHoldTheAnalyticKeys) {
  struct Case {
    const char* file;
    const testdata::Spring& spring;
    const testdata::Keys& keys;
    Interpolation interpolation;
  };
  for (const Case& c : {Case{"spring_linear.gltf", testdata::appendix_a, testdata::linear_keys, Interpolation::linear},
                        Case{"spring_step.gltf", testdata::appendix_a, testdata::linear_keys, Interpolation::step},
                        Case{"spring_cubic.glb", testdata::appendix_a, testdata::cubic_keys, Interpolation::cubic},
                        Case{"spring_keys5.gltf", testdata::keys5_spring, testdata::keys5_keys, Interpolation::linear},
                        Case{"spring_damped.gltf", testdata::damped_spring, testdata::damped_keys, Interpolation::linear},
                        Case{"spring_sparse.gltf", testdata::appendix_a, testdata::sparse_keys, Interpolation::linear},
                        Case{"spring_embedded.gltf", testdata::appendix_a, testdata::embedded_keys, Interpolation::linear}}) {
    SCOPED_TRACE(c.file);
    const auto t = extract_tracks(load(test::testdata(c.file).string()));
    ASSERT_EQ(t.size(), 1u);
    EXPECT_EQ(t[0].node, 1);
    EXPECT_EQ(t[0].path, Path::translation);
    EXPECT_EQ(t[0].interpolation, c.interpolation);
    expect_spring_track(t[0], c.spring, c.keys);
  }
}

TEST(ExtractTestdata, CubicTangentsAreTheExactVelocity) {
  const auto t = extract_tracks(load(test::testdata("spring_cubic.glb").string())).at(0);
  for (int i = 0; i < testdata::cubic_keys.count; ++i) {
    const auto v = testdata::appendix_a.velocity(testdata::cubic_keys.time(i));
    for (int c = 0; c < 3; ++c) {
      const auto at = static_cast<std::size_t>(3 * i + c);
      expect_float_of(t.in_tangents[at], v[static_cast<std::size_t>(c)], "in " + std::to_string(i));
      expect_float_of(t.out_tangents[at], v[static_cast<std::size_t>(c)], "out " + std::to_string(i));
    }
  }
}

TEST(ExtractTestdata, MultiAnimAndChainAndDemo) {
  const auto m = extract_tracks(load(test::testdata("multi_anim.glb").string()));
  ASSERT_EQ(m.size(), 2u);
  EXPECT_EQ(m[0].animation, 0);
  EXPECT_EQ(m[1].animation, 1);
  expect_spring_track(m[0], testdata::bounce_spring, testdata::bounce_keys);
  expect_spring_track(m[1], testdata::sway_spring, testdata::sway_keys);

  const auto c = extract_tracks(load(test::testdata("chain.gltf").string()));
  ASSERT_EQ(c.size(), static_cast<std::size_t>(testdata::chain_links));
  for (int i = 0; i < testdata::chain_links; ++i) {
    SCOPED_TRACE(i);
    EXPECT_EQ(c[static_cast<std::size_t>(i)].node, i + 1);
    expect_spring_track(c[static_cast<std::size_t>(i)], testdata::chain_spring(i), testdata::chain_keys);
  }

  const auto dm = extract_tracks(load(test::testdata("demo.gltf").string()));
  ASSERT_EQ(dm.size(), 3u);
  expect_spring_track(dm[0], testdata::demo_spring.spring, testdata::demo_spring.keys);
  expect_keyed_track(dm[1], testdata::demo_bounce_keys, testdata::demo_bounce_key);
  expect_keyed_track(dm[2], testdata::demo_sway_keys, [](int i) { return testdata::demo_sway_position(testdata::demo_sway_keys.time(i)); });
}

TEST(ExtractTestdata, PassthroughEveryPath) {
  const auto t = extract_tracks(load(test::testdata("passthrough.gltf").string()));
  ASSERT_EQ(t.size(), 5u);
  const auto& k = testdata::passthrough_keys;
  expect_spring_track(t[0], testdata::appendix_a, k);
  ASSERT_EQ(t[1].path, Path::scale);
  ASSERT_EQ(t[2].path, Path::rotation);
  ASSERT_EQ(t[3].path, Path::rotation);
  ASSERT_EQ(t[3].interpolation, Interpolation::cubic);
  ASSERT_EQ(t[4].path, Path::weights);
  ASSERT_EQ(t[4].components, 2);
  for (int i = 0; i < k.count; ++i) {
    const double time = k.time(i);
    const auto si = static_cast<std::size_t>(i);
    const auto sc = testdata::passthrough_scale.position(time);
    for (std::size_t c = 0; c < 3; ++c) expect_float_of(t[1].values[3 * si + c], 1.0 + sc[c], "scale");
    const auto q = testdata::passthrough_rotation(time);
    const auto dq = testdata::passthrough_rotation_rate(time);
    for (std::size_t c = 0; c < 4; ++c) {
      expect_float_of(t[2].values[4 * si + c], q[c], "rotation");
      expect_float_of(t[3].values[4 * si + c], q[c], "cubic rotation");
      expect_float_of(t[3].in_tangents[4 * si + c], dq[c], "cubic rotation in-tangent");
      expect_float_of(t[3].out_tangents[4 * si + c], dq[c], "cubic rotation out-tangent");
    }
    const auto w = testdata::passthrough_weights(time);
    for (std::size_t c = 0; c < 2; ++c) expect_float_of(t[4].values[2 * si + c], w[c], "weights");
  }
}

}  // namespace
}  // namespace pinnbake::gltf
