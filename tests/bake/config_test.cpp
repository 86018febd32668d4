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

TEST(Config, ErrorsNameTheKeyAndWhereItCameFrom) {
  TempDir dir;
  const std::string c = (dir / "c.json").string();
  EXPECT_EQ(error_of([&] { config_file(dir, R"({"defaults": {"fsp": 3}})"); }, Exit::usage),
            c + ": defaults: unknown setting 'fsp'");
  EXPECT_EQ(error_of([&] { config_file(dir, R"({"nodes": {"Arm*": {"fps": -1}}})"); }, Exit::usage),
            c + ": nodes.Arm*: fps: -1 is out of range (0, 1000]");
  EXPECT_EQ(error_of([&] { config_file(dir, R"({"default": {}})"); }, Exit::usage),
            c + ": unknown key 'default' (expected \"defaults\" or \"nodes\")");
  EXPECT_NE(error_of([&] { config_file(dir, "{ nope"); }, Exit::bad_input).find(c + ": not valid JSON"), std::string::npos);
  EXPECT_NE(error_of([&] { config_file(dir, "[1]"); }, Exit::bad_input).find("expected a JSON object"), std::string::npos);
  EXPECT_NE(error_of([&] { load_config((dir / "missing.json").string()); }, Exit::io).find("missing.json"), std::string::npos);

  const gltf::Asset a = two_nodes(dir, {{"keys", "hard"}});
  EXPECT_EQ(error_of([&] { resolve_settings(Config{}, a, 0, {}); }, Exit::usage),
            a.path + ": nodes[0].extras.pinnbake: keys: expected exact|soft, got \"hard\"");
  TempDir dir2;
  const gltf::Asset b = two_nodes(dir2, json(3));
  EXPECT_EQ(error_of([&] { node_extras(b, 0); }, Exit::bad_input), b.path + ": nodes[0].extras.pinnbake: expected an object");
}

}  // namespace
}  // namespace pinnbake::bake
