#include "bake/select.h"

#include <gtest/gtest.h>

#include "gltf/extract.h"
#include "gltf/scene.h"
#include "test_util.h"
#include "../../tools/testdata_motions.h"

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

// Regression: a file animating rotations alone (Khronos' AnimatedCube) baked "0 tracks" with the default
// --paths translation and no word on why.
TEST(Select, NothingSelectedForThePathsNamesWhatTheFileAnimates) {
  Passthrough p;
  Diagnostics d;
  EXPECT_TRUE(select_tracks(p.asset, p.tracks, {"Spin*", "Morph"}, parse_paths({"translation", "scale"}), d).empty());
  ASSERT_EQ(d.warnings.size(), 1u);
  // With --nodes the count is the chosen nodes' (the file animates 5 tracks), and the message says so.
  ASSERT_EQ(p.tracks.size(), 5u);
  EXPECT_EQ(d.warnings[0], p.asset.path + ": nothing baked: --paths translation,scale selects none of the 3 tracks "
                           "of --nodes Spin*,Morph (rotation 2, weights 1), left unchanged; --paths all bakes every path");
  Diagnostics one;
  EXPECT_TRUE(select_tracks(p.asset, p.tracks, {"Spinner"}, parse_paths({"weights"}), one).empty());
  ASSERT_EQ(one.warnings.size(), 1u);
  EXPECT_NE(one.warnings[0].find("selects none of the 1 track of --nodes Spinner (rotation 1)"), std::string::npos)
      << one.warnings[0];
  Diagnostics some;  // a track baked: the paths left out are the user's choice, not worth a word
  EXPECT_EQ(select_tracks(p.asset, p.tracks, {}, parse_paths({"weights"}), some).size(), 1u);
  EXPECT_TRUE(some.warnings.empty());
}

// Regression: a --nodes pattern matching nothing was a warning and an exit-0 bake of nothing.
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

// vrm_head.gltf: Head keyed (translation, rotation in "Swing"); HeadHair, its child, heads spring 0 and has
// no keys; Tail heads spring 1 and nothing moves it.
struct VrmHead {
  gltf::Asset asset = gltf::load(test::testdata("vrm_head.gltf").string());
  std::vector<gltf::Track> tracks = gltf::extract_tracks(asset);
  int node(const std::string& name) const { return gltf::find_node(asset.model, name); }
  std::vector<FitUnit> units(const std::vector<int>& tops, Diagnostics& d) const {
    std::map<int, NodeSettings> per_node;
    for (int n : tops) per_node[n].method = Method::rope;
    return make_units(asset, tracks, {}, per_node, gltf::read_springs(asset, d), tops, &d);
  }
};

// A rope top without keys of its own is named by --nodes when its settings say rope (the test);
// otherwise naming it is the usage error it always was.
TEST(Select, ANodeWithoutKeysIsARopeTopWhenTheTestSaysSo) {
  VrmHead v;
  Diagnostics d;
  std::vector<int> tops;
  const RopeTopTest rope = [&](int n) { return n == v.node("HeadHair"); };
  EXPECT_TRUE(select_tracks(v.asset, v.tracks, {"HeadHair"}, {gltf::Path::translation}, d, rope, &tops).empty());
  EXPECT_EQ(tops, std::vector<int>{v.node("HeadHair")});
  tops.clear();
  EXPECT_EQ(test::error_message([&] { select_tracks(v.asset, v.tracks, {"Tail"}, {gltf::Path::translation}, d, rope, &tops); },
                                Exit::usage),
            v.asset.path + ": --nodes Tail: matches no animated node");
  // No selectors: every node without keys the test accepts.
  tops.clear();
  select_tracks(v.asset, v.tracks, {}, {gltf::Path::translation}, d, [](int) { return true; }, &tops);
  EXPECT_EQ(tops.size(), v.asset.model.nodes.size() - 1);  // all but Head
}

TEST(Select, ATopWithoutKeysBakesInTheAnimationOfItsAncestorOverItsWholeRange) {
  VrmHead v;
  Diagnostics d;
  const std::vector<FitUnit> units = v.units({v.node("HeadHair")}, d);
  ASSERT_EQ(units.size(), 1u);
  const FitUnit& u = units[0];
  EXPECT_TRUE(u.tracks.empty());
  EXPECT_EQ(u.method, Method::rope);
  EXPECT_EQ(u.animation, 0);
  EXPECT_EQ(u.start, 0);
  EXPECT_EQ(u.end, static_cast<double>(static_cast<float>(testdata::rope_clip)));
  EXPECT_EQ(u.vrm_spring, 0);
  ASSERT_EQ(u.nodes.size(), static_cast<size_t>(testdata::vrm_hair_nodes));
  EXPECT_EQ(u.nodes.front(), v.node("HeadHair"));
  EXPECT_TRUE(u.settings.rope.follow);  // the spring's physics (bake/vrm.h)
  ASSERT_NE(u.spring, nullptr);
  EXPECT_EQ(u.spring->nodes(), u.nodes);
  EXPECT_TRUE(d.warnings.empty());
}

TEST(Select, EveryAnimationMovingTheTopGetsAUnitAndOneMovingNothingNone) {
  VrmHead v;
  // A second clip moving the head, and a third moving only the tail's chain below its top.
  v.asset.model.animations.push_back(v.asset.model.animations[0]);
  tinygltf::Animation tail = v.asset.model.animations[0];
  tail.channels.resize(1);
  tail.channels[0].target_node = v.node("TailLink1");
  v.asset.model.animations.push_back(tail);
  v.tracks = gltf::extract_tracks(v.asset);
  Diagnostics d;
  const std::vector<FitUnit> units = v.units({v.node("HeadHair"), v.node("Tail")}, d);
  ASSERT_EQ(units.size(), 2u);
  EXPECT_EQ(units[0].animation, 0);
  EXPECT_EQ(units[1].animation, 1);
  EXPECT_EQ(units[1].nodes, units[0].nodes);
  ASSERT_EQ(d.warnings.size(), 1u);
  EXPECT_EQ(d.warnings[0], v.asset.path + ": nodes[" + std::to_string(v.node("Tail")) +
                               "] 'Tail': --method rope: neither the node nor any of its ancestors is animated: nothing baked");
}

// Tops are taken ancestors first: a selected joint inside another top's chain is part of it, not a top.
TEST(Select, AJointInsideAnotherTopsChainIsNotATop) {
  VrmHead v;
  Diagnostics d;
  const std::vector<FitUnit> units = v.units({v.node("HeadHairLink2"), v.node("HeadHair")}, d);
  ASSERT_EQ(units.size(), 1u);
  EXPECT_EQ(units[0].nodes.front(), v.node("HeadHair"));
  EXPECT_TRUE(d.warnings.empty());
}

}  // namespace
}  // namespace pinnbake::bake
