#include "bake/select.h"

#include <gtest/gtest.h>

#include "gltf/extract.h"
#include "test_util.h"

namespace pinnbake::bake {
namespace {

// passthrough.gltf: Mass (translation, scale), Spinner and Spinner2 (rotation), Morph (weights).
struct Passthrough {
  gltf::Asset asset = gltf::load(test::testdata("passthrough.gltf").string());
  std::vector<gltf::Track> tracks = gltf::extract_tracks(asset);
  std::vector<std::string> names(const std::vector<int>& picked) const {
    std::vector<std::string> out;
    for (int i : picked)
      out.push_back(asset.model.nodes[tracks[i].node].name + "/" + gltf::to_string(tracks[i].path));
    return out;
  }
};

TEST(Select, DefaultIsEveryTranslationTrack) {
  Passthrough p;
  Diagnostics d;
  EXPECT_EQ(p.names(select_tracks(p.asset, p.tracks, {}, parse_paths({"translation"}), d)),
            std::vector<std::string>{"Mass/translation"});
  EXPECT_TRUE(d.warnings.empty());
}

TEST(Select, AllPathsAndGlobs) {
  Passthrough p;
  Diagnostics d;
  const auto all = p.names(select_tracks(p.asset, p.tracks, {"Spin*", "Morph"}, parse_paths({"all"}), d));
  EXPECT_EQ(all, (std::vector<std::string>{"Spinner/rotation", "Spinner2/rotation", "Morph/weights"}));
}

// Regression (issue 9): a --nodes pattern matching nothing was a warning and an exit-0 bake of nothing.
TEST(Select, ByIndexAndASelectorMatchingNothingIsAUsageError) {
  Passthrough p;
  Diagnostics d;
  int mass = -1;
  for (size_t i = 0; i < p.asset.model.nodes.size(); ++i)
    if (p.asset.model.nodes[i].name == "Mass") mass = static_cast<int>(i);
  ASSERT_GE(mass, 0);
  const auto picked = select_tracks(p.asset, p.tracks, {std::to_string(mass)}, parse_paths({"translation", "scale"}), d);
  EXPECT_EQ(p.names(picked), (std::vector<std::string>{"Mass/translation", "Mass/scale"}));
  EXPECT_TRUE(d.warnings.empty());
  EXPECT_EQ(test::error_message([&] {
              select_tracks(p.asset, p.tracks, {std::to_string(mass), "Nobody*"}, parse_paths({"translation"}), d);
            }, Exit::usage),
            p.asset.path + ": --nodes Nobody*: matches no animated node");
}

TEST(Select, UnknownPathIsAUsageError) {
  EXPECT_NE(test::error_message([] { parse_paths({"translation", "colour"}); }, Exit::usage).find("'colour'"),
            std::string::npos);
}

}  // namespace
}  // namespace pinnbake::bake

namespace pinnbake::bake {
namespace {

// A rope top takes its chain as one unit; the chain's own selected tracks join it rather than fitting alone.
TEST(Select, RopeTopGroupsItsChain) {
  const gltf::Asset asset = gltf::load(test::testdata("rope_chain.gltf").string());
  const std::vector<gltf::Track> tracks = gltf::extract_tracks(asset);
  Diagnostics d;
  const std::vector<int> selected = select_tracks(asset, tracks, {}, {gltf::Path::translation}, d);
  ASSERT_EQ(selected.size(), 1u);
  std::map<int, NodeSettings> per_node;
  NodeSettings rope;
  rope.method = Method::rope;
  per_node[tracks[static_cast<size_t>(selected[0])].node] = rope;
  const std::vector<FitUnit> units = make_units(asset, tracks, selected, per_node);
  ASSERT_EQ(units.size(), 1u);
  EXPECT_EQ(units[0].method, Method::rope);
  ASSERT_EQ(units[0].nodes.size(), 8u);
  EXPECT_EQ(asset.model.nodes[static_cast<size_t>(units[0].nodes.front())].name, "RopeTop");
  EXPECT_EQ(asset.model.nodes[static_cast<size_t>(units[0].nodes.back())].name, "RopeLink7");
  // rope-end stops the chain at the named node.
  per_node.begin()->second.rope_end = "RopeLink3";
  EXPECT_EQ(make_units(asset, tracks, selected, per_node)[0].nodes.size(), 4u);
}

}  // namespace
}  // namespace pinnbake::bake
