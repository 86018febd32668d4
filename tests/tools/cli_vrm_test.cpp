// VRMC_springBone through the CLI: testdata/vrm_springs.gltf (two springs, a collider) baked with --method
// rope on the keyed spring's first joint; the output's extension loses that spring and keeps the rest.
#include <gtest/gtest.h>

#include <cmath>

#include "cli_util.h"

namespace pinnbake::test::cli {
namespace {

using nlohmann::json;

json spring_bone(const json& doc) { return doc["extensions"]["VRMC_springBone"]; }

TEST(CliVrm, BakedSpringLeavesTheExtensionTheRestStays) {
  TempDir dir;
  const fs::path in = testdata("vrm_springs.gltf");
  const RunResult r = bake(quote(in.string()) + " -o " + quote((dir / "out.gltf").string()) + " --nodes Hair --method rope");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  expect_validator_clean(dir / "out.gltf", in);
  // The spring carried a collider group a rope does not model: said once (in the report, as -q), naming it.
  const json rep = read_json(dir / "out.report.json");
  const std::string warnings = rep["files"][0]["warnings"].dump();
  EXPECT_NE(warnings.find("extensions.VRMC_springBone.springs[0]: baked without its colliderGroups"), std::string::npos) << warnings;

  const json before = read_json(in), after = read_json(dir / "out.gltf");
  const json b = spring_bone(before), a = spring_bone(after);
  ASSERT_TRUE(a.is_object()) << after.dump();
  EXPECT_EQ(a["springs"], json::array({b["springs"][1]}));
  EXPECT_EQ(a["colliders"], b["colliders"]);
  EXPECT_EQ(a["colliderGroups"], b["colliderGroups"]);
  EXPECT_EQ(a["specVersion"], b["specVersion"]);
  EXPECT_EQ(after["extensionsUsed"], before["extensionsUsed"]);

  // The chain is the spring's joints, animated by rotation channels (the last joint is only a tail).
  const Loaded out = load(dir / "out.gltf");
  for (const char* name : {"Hair", "HairLink1", "HairLink2"}) EXPECT_NE(find_track(out, name, gltf::Path::rotation), nullptr) << name;
  EXPECT_EQ(find_track(out, "HairLink3", gltf::Path::rotation), nullptr);
  EXPECT_EQ(find_track(out, "Tail", gltf::Path::rotation), nullptr);
  EXPECT_NE(rep.dump().find("chain: Hair, HairLink1, HairLink2, HairLink3 (extensions.VRMC_springBone.springs[0])"), std::string::npos);
  // The joints' settings as the rope's physics (bake/vrm.h): drag 0.4 per frame at 60 fps is
  // gamma = -60 ln 0.6; stiffness 0.5 along the rest direction -y plus gravity 1 along -y, times gamma / 0.4.
  const json& p = rep["files"][0]["nodes"][0]["parameters"];
  const double gamma = -60 * std::log(1 - testdata::vrm_drag_force);
  EXPECT_NEAR(p["damping"]["value"].get<double>(), gamma, 1e-12 * gamma);
  const double g = (testdata::vrm_stiffness + testdata::vrm_gravity_power) * gamma / testdata::vrm_drag_force;
  EXPECT_NEAR(p["gravity"]["value"][1].get<double>(), -g, 1e-12 * g);
  EXPECT_FALSE(p.contains("wave_speed"));  // inextensible
  // and the chain follows the reference integrator with that physics (% of the chain length).
  EXPECT_LE(p["integrator_distance"]["value"].get<double>(), 1.5);
}

TEST(CliVrm, TheLastBakedSpringTakesTheExtensionWithIt) {
  TempDir dir;
  const fs::path src = copy_testdata("vrm_springs.gltf", dir.path);
  json j = read_json(src);
  j["extensions"]["VRMC_springBone"]["springs"].erase(1);
  j["extensionsUsed"].push_back("KHR_materials_emissive_strength");
  spit(src, j.dump());
  const RunResult r = bake(quote(src.string()) + " -o " + quote((dir / "out.gltf").string()) + " --nodes Hair --method rope");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json after = read_json(dir / "out.gltf");
  EXPECT_FALSE(after.contains("extensions") && after["extensions"].contains("VRMC_springBone")) << after.dump();
  EXPECT_EQ(after["extensionsUsed"], json::array({"KHR_materials_emissive_strength"}));
}

TEST(CliVrm, WithoutARopeTheExtensionPassesThrough) {
  TempDir dir;
  const fs::path in = testdata("vrm_springs.gltf");
  const RunResult r = bake(quote(in.string()) + " -o " + quote((dir / "out.gltf").string()) + " --nodes Hair --method resample");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(spring_bone(read_json(dir / "out.gltf")), spring_bone(read_json(in)));
}

TEST(CliVrm, BadSpringIsOneLineExitTwoNamingTheJoint) {
  TempDir dir;
  const fs::path src = copy_testdata("vrm_springs.gltf", dir.path);
  json j = read_json(src);
  j["extensions"]["VRMC_springBone"]["springs"][1]["joints"][1]["node"] = 42;
  spit(src, j.dump());
  const RunResult r = bake(quote(src.string()) + " -o " + quote((dir / "out.glb").string()) + " --nodes Hair --method rope");
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_TRUE(one_line(r.err)) << r.err;
  EXPECT_NE(r.err.find("extensions.VRMC_springBone.springs[1].joints[1].node"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "out.glb"));
}

}  // namespace
}  // namespace pinnbake::test::cli
