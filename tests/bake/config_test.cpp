#include "bake/config.h"

#include <gtest/gtest.h>

#include <functional>

#include "core/error.h"
#include "gltf/synthetic.h"
#include "test_util.h"

namespace pinnbake::bake {
namespace {

using nlohmann::json;
using test::TempDir;

// Two animated nodes, "Arm.L" with extras.pinnbake and "Leg".
gltf::Asset two_nodes(const TempDir& dir, const json& extras) {
  test::Gltf g;
  const int in = g.times({0, 1});
  const int out = g.accessor(g.view_of(std::vector<float>{0, 0, 0, 1, 0, 0}), test::FLOAT, "VEC3", 2);
  json arm = {{"name", "Arm.L"}};
  if (!extras.is_null()) arm["extras"] = {{"pinnbake", extras}};
  g.animate(g.node(arm), "translation", in, out);
  g.animate(g.node({{"name", "Leg"}}), "translation", in, out);
  g.write_embedded(dir / "a.gltf");
  return gltf::load((dir / "a.gltf").string());
}

Config config_file(const TempDir& dir, const std::string& text) {
  test::write_bytes(dir / "c.json", text);
  return load_config((dir / "c.json").string());
}

TEST(Config, GlobsMatchLikeTheShell) {
  EXPECT_TRUE(glob_match("Arm*", "Arm.L"));
  EXPECT_TRUE(glob_match("*.?", "Arm.L"));
  EXPECT_TRUE(glob_match("[AL]*", "Leg"));
  EXPECT_FALSE(glob_match("Arm*", "Leg"));
  EXPECT_FALSE(glob_match("arm*", "Arm.L"));
}

TEST(Config, PrecedenceIsCliThenExtrasThenConfigNodesThenDefaults) {
  TempDir dir;
  const gltf::Asset a = two_nodes(dir, {{"fps", 30}, {"damping", 0.5}});
  const Config c = config_file(dir, R"({"defaults": {"fps": 24, "collocation": 50, "damping": 0.1, "seed": 3},
                                        "nodes": {"Arm*": {"collocation": 70, "seed": 4}, "*.L": {"seed": 5}}})");
  const std::map<std::string, json> cli = {{"damping", 0.75}};
  const NodeSettings arm = resolve_settings(c, a, 0, cli);
  EXPECT_EQ(arm.fps, 30);                // extras beat config defaults
  EXPECT_EQ(arm.fit.collocation, 70);    // config node glob beats config defaults
  EXPECT_EQ(arm.fit.seed, 5u);           // later glob in file order wins
  EXPECT_EQ(arm.fit.damping, 0.75);      // CLI beats extras
  const NodeSettings leg = resolve_settings(c, a, 1, {});
  EXPECT_EQ(leg.fps, 24);
  EXPECT_EQ(leg.fit.collocation, 50);
  EXPECT_EQ(leg.fit.seed, 3u);
  EXPECT_EQ(leg.fit.damping, 0.1);
  EXPECT_EQ(leg.method, Method::spring);  // built-in default
}

TEST(Config, NoConfigMeansBuiltInDefaults) {
  TempDir dir;
  const gltf::Asset a = two_nodes(dir, nullptr);
  EXPECT_EQ(settings_json(resolve_settings(Config{}, a, 1, {})), settings_json(NodeSettings{}));
}

std::string error_of(const std::function<void()>& f, Exit code) { return test::error_message(f, code); }

// "colliders": VRM 1.0's collider shape on a named node; each wrong entry fails alone, naming the file and
// the entry (exit 2: a bad config collider is bad input). Fails when a check is missing or says something else.
TEST(Config, CollidersReadAsVrmShapesOnNamedNodes) {
  TempDir dir;
  const Config c = config_file(dir, R"({"colliders": [
      {"node": "Head", "shape": {"sphere": {"offset": [0, 0.1, 0.02], "radius": 0.09}}},
      {"node": "Arm.L", "shape": {"capsule": {"tail": [0, -0.3, 0], "radius": 0.04}}}]})");
  ASSERT_EQ(c.colliders.size(), 2u);
  EXPECT_EQ(c.colliders[0].node, "Head");
  EXPECT_FALSE(c.colliders[0].capsule);
  EXPECT_EQ(c.colliders[0].offset, Eigen::Vector3d(0, 0.1, 0.02));
  EXPECT_EQ(c.colliders[0].radius, 0.09);
  EXPECT_TRUE(c.colliders[1].capsule);
  EXPECT_EQ(c.colliders[1].offset, Eigen::Vector3d::Zero());  // VRM's default
  EXPECT_EQ(c.colliders[1].tail, Eigen::Vector3d(0, -0.3, 0));
  EXPECT_EQ(c.colliders[1].where, (dir / "c.json").string() + ": colliders[1]");
}

TEST(Config, BadCollidersNameTheFileAndTheEntry) {
  TempDir dir;
  const std::string c = (dir / "c.json").string();
  const auto error = [&](const std::string& colliders) {
    return error_of([&] { config_file(dir, R"({"colliders": )" + colliders + "}"); }, Exit::bad_input);
  };
  const std::string sphere = R"("shape": {"sphere": {"radius": 0.1}})";
  EXPECT_EQ(error(R"({"node": "Head"})"), c + R"(: colliders: expected an array of {"node", "shape"} objects, got {"node":"Head"})");
  EXPECT_EQ(error("[3]"), c + R"(: colliders[0]: expected an object {"node": NAME, "shape": {...}}, got 3)");
  EXPECT_EQ(error(R"([{"node": "Head", )" + sphere + R"(, "radius": 1}])"), c + R"(: colliders[0]: unknown key 'radius' (expected "node" and "shape"))");
  EXPECT_EQ(error("[{" + sphere + "}]"), c + R"(: colliders[0]: "node" is missing (the name of the node it is attached to))");
  EXPECT_EQ(error(R"([{"node": 4, )" + sphere + "}]"), c + ": colliders[0]: node: expected a node's name, got 4");
  EXPECT_EQ(error(R"([{"node": "Head"}])"), c + R"(: colliders[0]: "shape" is missing ({"sphere": {...}} or {"capsule": {...}}))");
  EXPECT_EQ(error(R"([{"node": "Head", "shape": {"plane": {}}}])"),
            c + R"(: colliders[0]: shape: expected exactly one of "sphere" or "capsule", got {"plane":{}})");
  EXPECT_EQ(error(R"([{"node": "Head", "shape": {"sphere": {"radius": 0.1, "tail": [0, 0, 0]}}}])"),
            c + R"(: colliders[0]: shape.sphere: unknown key 'tail' (expected "offset", "radius"))");
  EXPECT_EQ(error(R"([{"node": "Head", "shape": {"sphere": {"offset": [0, 1], "radius": 0.1}}}])"),
            c + ": colliders[0]: shape.sphere.offset: expected 3 finite numbers [x, y, z], got [0,1]");
  EXPECT_EQ(error(R"([{"node": "Head", "shape": {"capsule": {"tail": [0, "a", 0], "radius": 0.1}}}])"),
            c + R"(: colliders[0]: shape.capsule.tail: expected 3 finite numbers [x, y, z], got [0,"a",0])");
  EXPECT_EQ(error(R"([{"node": "Head", "shape": {"sphere": {}}}])"), c + R"(: colliders[0]: shape.sphere: "radius" is missing)");
  EXPECT_EQ(error(R"([{"node": "Head", )" + sphere + R"(}, {"node": "Head", "shape": {"sphere": {"radius": -0.1}}}])"),
            c + ": colliders[1]: shape.sphere.radius: expected a finite number > 0, got -0.1");
}

TEST(Config, ErrorsNameTheKeyAndWhereItCameFrom) {
  TempDir dir;
  const std::string c = (dir / "c.json").string();
  EXPECT_EQ(error_of([&] { config_file(dir, R"({"defaults": {"fsp": 3}})"); }, Exit::usage),
            c + ": defaults: unknown setting 'fsp'");
  EXPECT_EQ(error_of([&] { config_file(dir, R"({"nodes": {"Arm*": {"fps": -1}}})"); }, Exit::usage),
            c + ": nodes.Arm*: fps: -1 is out of range (0, 1000]");
  EXPECT_EQ(error_of([&] { config_file(dir, R"({"default": {}})"); }, Exit::usage),
            c + ": unknown key 'default' (expected \"defaults\", \"nodes\" or \"colliders\")");
  EXPECT_NE(error_of([&] { config_file(dir, "{ nope"); }, Exit::bad_input).find(c + ": not valid JSON"), std::string::npos);
  EXPECT_NE(error_of([&] { config_file(dir, "[1]"); }, Exit::bad_input).find("expected a JSON object"), std::string::npos);
  EXPECT_NE(error_of([&] { load_config((dir / "missing.json").string()); }, Exit::io).find("missing.json"), std::string::npos);

  const gltf::Asset a = two_nodes(dir, {{"keys", "hard"}});
  // The asset's extras are input: a bad value there is a bad input, not a usage error.
  EXPECT_EQ(error_of([&] { resolve_settings(Config{}, a, 0, {}); }, Exit::bad_input),
            a.path + ": nodes[0].extras.pinnbake: keys: expected exact|soft, got \"hard\"");
  TempDir dir2;
  const gltf::Asset b = two_nodes(dir2, json(3));
  EXPECT_EQ(error_of([&] { node_extras(b, 0); }, Exit::bad_input), b.path + ": nodes[0].extras.pinnbake: expected an object");
}

// Regression: node extras asking for width 256 and 16 layers made one track cost 91 s; a file
// cannot raise network size or iteration caps above the run's --max-width/--max-layers/--max-iterations.
TEST(Config, FileBorneSettingsAreCappedAndTheCommandLineIsChecked) {
  TempDir dir;
  const gltf::Asset a = two_nodes(dir, {{"width", 256}, {"hidden-layers", 16}, {"lbfgs-iterations", 1000000}});
  CostLimits limits;
  limits.max_width = 32;
  limits.max_layers = 6;
  limits.max_iterations = 2000;  // the defaults (5 layers, 1000 iterations) stay below the caps
  limits.fit_seconds = 7;
  std::vector<std::string> warnings;
  const NodeSettings s = resolve_settings(Config{}, a, 0, {}, limits, &warnings);
  EXPECT_EQ(s.fit.network.width, 32);
  EXPECT_EQ(s.fit.network.hidden_layers, 6);
  EXPECT_EQ(s.fit.lbfgs_iterations, 2000);
  EXPECT_EQ(s.fit.max_seconds, 7);
  ASSERT_EQ(warnings.size(), 3u);
  EXPECT_EQ(warnings[0], a.path + ": nodes[0] 'Arm.L': width 256 is above --max-width 32: 32 used");
  // Below the caps nothing changes; the command line wins over extras and may use the caps' full range.
  const NodeSettings leg = resolve_settings(Config{}, a, 1, {{"width", json(32)}}, limits, &warnings);
  EXPECT_EQ(leg.fit.network.width, 32);
  EXPECT_EQ(leg.fit.network.hidden_layers, NodeSettings{}.fit.network.hidden_layers);
  EXPECT_EQ(warnings.size(), 3u);
  EXPECT_EQ(error_of([&] { check_cli_caps({{"width", json(33)}}, limits); }, Exit::usage),
            "--width: 33 is above --max-width 32 (raise --max-width)");
  EXPECT_EQ(error_of([&] { check_cli_caps({{"adam-iterations", json(2001)}}, limits); }, Exit::usage),
            "--adam-iterations: 2001 is above --max-iterations 2000 (raise --max-iterations)");
  EXPECT_NO_THROW(check_cli_caps({{"width", json(32)}, {"lbfgs-iterations", json(2000)}}, limits));
}

}  // namespace
}  // namespace pinnbake::bake
