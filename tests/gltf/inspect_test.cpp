#include "gltf/inspect.h"

#include <gtest/gtest.h>

#include <algorithm>

#include "../../tools/testdata_motions.h"
#include "gltf/extract.h"
#include "synthetic.h"
#include "test_util.h"

namespace pinnbake::gltf {
namespace {

using test::Gltf;

TEST(Inspect, SyntheticAssetTextAndJson) {
  Gltf g;
  g.node({{"name", "Root"}});
  const int n = g.node({{"name", "Box"}});
  const int in = g.times({0.5f, 1.f, 2.f});
  const int out = g.accessor(g.view_of(std::vector<float>{1, -2, 0, 3, 4, 0.25f, -1, 0, 8}), test::FLOAT, "VEC3", 3);
  g.animate(n, "translation", in, out, "STEP");
  g.doc["animations"][0]["name"] = "Walk";
  // A second, unnamed animation with a rotation on the unnamed node 2, and an ignored node-less channel.
  const int r = g.node();
  const int rin = g.times({0.f, 4.f});
  const int rout = g.accessor(g.view_of(std::vector<float>{0, 0, 0, 1, 0, 1, 0, 0}), test::FLOAT, "VEC4", 2);
  g.animate(r, "rotation", rin, rout);
  g.doc["animations"][1]["channels"].push_back({{"sampler", 0}, {"target", {{"path", "pointer"}}}});
  test::TempDir dir;
  g.write_glb(dir / "a.glb");
  const Asset a = load((dir / "a.glb").string());
  const Summary s = inspect(a, extract_tracks(a));

  ASSERT_EQ(s.animations.size(), 2u);
  EXPECT_EQ(s.animations[0].name, "Walk");
  EXPECT_EQ(s.animations[1].channels, 2);
  EXPECT_EQ(s.animations[1].tracks, 1);
  ASSERT_EQ(s.tracks.size(), 2u);
  EXPECT_EQ(s.tracks[0].min, (std::vector<double>{-1, -2, 0}));
  EXPECT_EQ(s.tracks[0].max, (std::vector<double>{3, 4, 8}));

  const std::string file = (dir / "a.glb").string();
  EXPECT_EQ(to_text(s),
            file + ": GLB, 3 nodes, 2 animations, 2 tracks\n"
                   "animation 0 \"Walk\": 1 channel, 1 track, 0.5 .. 2 s\n"
                   "animation 1: 2 channels, 1 track, 0 .. 4 s\n"
                   " anim  ch  node              path         interp        keys  time (s)        values [min, max] per component\n"
                   "    0   0  1 Box             translation  STEP             3  0.5 .. 2        [-1, 3] [-2, 4] [0, 8]\n"
                   "    1   0  2                 rotation     LINEAR           2  0 .. 4          [0, 0] [0, 1] [0, 0] [0, 1]\n");

  const nlohmann::json want = {
      {"file", file},
      {"binary", true},
      {"nodes", 3},
      {"animations",
       {{{"index", 0}, {"name", "Walk"}, {"channels", 1}, {"tracks", 1}, {"start", 0.5}, {"end", 2.0}},
        {{"index", 1}, {"name", ""}, {"channels", 2}, {"tracks", 1}, {"start", 0.0}, {"end", 4.0}}}},
      {"tracks",
       {{{"animation", 0}, {"channel", 0}, {"node", 1}, {"node_name", "Box"}, {"path", "translation"},
         {"interpolation", "STEP"}, {"components", 3}, {"keys", 3}, {"start", 0.5}, {"end", 2.0},
         {"min", {-1.0, -2.0, 0.0}}, {"max", {3.0, 4.0, 8.0}}},
        {{"animation", 1}, {"channel", 0}, {"node", 2}, {"node_name", ""}, {"path", "rotation"},
         {"interpolation", "LINEAR"}, {"components", 4}, {"keys", 2}, {"start", 0.0}, {"end", 4.0},
         {"min", {0.0, 0.0, 0.0, 0.0}}, {"max", {0.0, 1.0, 0.0, 1.0}}}}}};
  EXPECT_EQ(to_json(s), want) << to_json(s).dump(2);
}

// Ranges from the analytic motion rounded to float32 (testdata/README.md), not from the file.
void expect_spring_summary(const TrackSummary& t, const testdata::Spring& s, const testdata::Keys& k) {
  std::vector<double> lo(3, 1e300), hi(3, -1e300);
  for (int i = 0; i < k.count; ++i) {
    const auto x = s.position(k.time(i));
    for (std::size_t c = 0; c < 3; ++c) {
      const double v = static_cast<float>(x[c]);
      lo[c] = std::min(lo[c], v), hi[c] = std::max(hi[c], v);
    }
  }
  EXPECT_EQ(t.keys, k.count);
  EXPECT_EQ(t.start, static_cast<double>(static_cast<float>(k.t0)));
  EXPECT_EQ(t.end, static_cast<double>(static_cast<float>(k.t1)));
  EXPECT_EQ(t.min, lo);
  EXPECT_EQ(t.max, hi);
}

// Regression: a column wider than its width (a long node name, Blender's frame-1 start time 0.0416667)
// ran into the next one ("0.0416667 .. 2.04167[0, 0]").
TEST(Inspect, AnOverfullColumnStillLeavesASpace) {
  Gltf g;
  const int n = g.node({{"name", "AVeryLongNodeNameIndeed"}});
  const int in = g.times({1 / 24.f, 49 / 24.f});
  const int out = g.accessor(g.view_of(std::vector<float>{0, 0, 0, 0, 1, 0}), test::FLOAT, "VEC3", 2);
  g.animate(n, "translation", in, out);
  test::TempDir dir;
  g.write_glb(dir / "a.glb");
  const Asset a = load((dir / "a.glb").string());
  const std::string text = to_text(inspect(a, extract_tracks(a)));
  EXPECT_NE(text.find("  0 AVeryLongNodeNameIndeed translation  LINEAR           2  0.0416667 .. 2.04167 [0, 0] [0, 1] [0, 0]\n"),
            std::string::npos)
      << text;
}

TEST(Inspect, TestdataFiles) {
  {
    const Asset a = load(test::testdata("spring_linear.gltf").string());
    const Summary s = inspect(a, extract_tracks(a));
    EXPECT_FALSE(s.binary);
    EXPECT_EQ(s.nodes, 2);
    ASSERT_EQ(s.animations.size(), 1u);
    EXPECT_EQ(s.animations[0].name, "Spring");
    EXPECT_EQ(s.animations[0].channels, 1);
    ASSERT_EQ(s.tracks.size(), 1u);
    EXPECT_EQ(s.tracks[0].node, 1);
    EXPECT_EQ(s.tracks[0].node_name, "Mass");
    EXPECT_EQ(s.tracks[0].path, Path::translation);
    EXPECT_EQ(s.tracks[0].interpolation, Interpolation::linear);
    expect_spring_summary(s.tracks[0], testdata::appendix_a, testdata::linear_keys);
  }
  {
    const Asset a = load(test::testdata("multi_anim.glb").string());
    const Summary s = inspect(a, extract_tracks(a));
    EXPECT_TRUE(s.binary);
    ASSERT_EQ(s.animations.size(), 2u);
    EXPECT_EQ(s.animations[0].name, "Bounce");
    EXPECT_EQ(s.animations[1].name, "Sway");
    EXPECT_EQ(s.animations[1].start, 0.5);
    EXPECT_EQ(s.animations[1].end, 3.5);
    ASSERT_EQ(s.tracks.size(), 2u);
    EXPECT_EQ(s.tracks[0].node_name, "MassA");
    EXPECT_EQ(s.tracks[1].node_name, "MassB");
    expect_spring_summary(s.tracks[0], testdata::bounce_spring, testdata::bounce_keys);
    expect_spring_summary(s.tracks[1], testdata::sway_spring, testdata::sway_keys);
  }
  {
    const Asset a = load(test::testdata("passthrough.gltf").string());
    const Summary s = inspect(a, extract_tracks(a));
    ASSERT_EQ(s.tracks.size(), 5u);
    const char* paths[] = {"translation", "scale", "rotation", "rotation", "weights"};
    const char* interps[] = {"LINEAR", "LINEAR", "LINEAR", "CUBICSPLINE", "LINEAR"};
    const int components[] = {3, 3, 4, 4, 2};
    for (std::size_t i = 0; i < 5; ++i) {
      EXPECT_STREQ(to_string(s.tracks[i].path), paths[i]);
      EXPECT_STREQ(to_string(s.tracks[i].interpolation), interps[i]);
      EXPECT_EQ(s.tracks[i].components, components[i]);
      EXPECT_EQ(s.tracks[i].keys, 9);
    }
    // weights w0 = 0.5 + 0.5 cos(1.5 t) over keys every 0.25 s to 2 s: max at t = 0 (1), min at
    // t = 2 (1.5 t = 3 rad, nearest pi): 0.5 + 0.5 cos 3.
    EXPECT_EQ(s.tracks[4].max[0], 1.0);
    EXPECT_EQ(s.tracks[4].min[0], static_cast<double>(static_cast<float>(0.5 + 0.5 * std::cos(3.0))));
  }
}

}  // namespace
}  // namespace pinnbake::gltf
