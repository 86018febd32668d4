// VRMC_springBone through the CLI: testdata/vrm_springs.gltf (two springs, a collider) baked with --method
// rope on the keyed spring's first joint; the output's extension loses that spring and keeps the rest.
// testdata/vrm_head.gltf: a spring whose first joint has no keys, moved by its animated head.
#include <gtest/gtest.h>

#include <cmath>

#include "cli_util.h"
#include "fit/rope_fit.h"
#include "gltf/evaluate.h"
#include "physics/spring_bone.h"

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
  // The unanimated Tail spring is named, with why (--nodes names Hair only).
  const json rep = read_json(dir / "out.report.json");
  const std::string warnings = rep["files"][0]["warnings"].dump();
  EXPECT_NE(warnings.find("extensions.VRMC_springBone.springs[1]: not baked (--nodes does not name its first joint)"), std::string::npos)
      << warnings;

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
  // gamma = -60 ln 0.6; gravity 1 along -y times gamma / 0.4 (the stiffness acts along each bone's rest
  // direction in its parent's frame, not in `gravity`).
  const json& p = rep["files"][0]["nodes"][0]["parameters"];
  const double gamma = -60 * std::log(1 - testdata::vrm_drag_force);
  EXPECT_NEAR(p["damping"]["value"].get<double>(), gamma, 1e-12 * gamma);
  const double g = testdata::vrm_gravity_power * gamma / testdata::vrm_drag_force;
  EXPECT_NEAR(p["gravity"]["value"][1].get<double>(), -g, 1e-12 * g);
  EXPECT_TRUE(p.contains("wave_speed"));  // the bones' length held by a stiff chain (bake/vrm.h)
  EXPECT_TRUE(p.contains("collider_depth"));  // its collider is modelled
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

// vrm_head.gltf's nodes: Anchor 0, Head 1, HeadHair 2 and its links 3 .. vrm_hair_nodes + 1, then the tail.
std::vector<int> head_and_hair() {
  std::vector<int> path;
  for (int i = 1; i <= testdata::vrm_hair_nodes + 1; ++i) path.push_back(i);
  return path;
}

// The hair's first joint carries no keys; its head's keys move it. As three.js plays the output the
// top is on its world motion composed from the head's keys, and every joint on the reference integrator
// driven by that motion with the spring's physics; the spring leaves the extension. "Tail" (nothing moves
// it) is named in a warning and left to the viewer.
TEST(CliVrm, HairMovedOnlyByItsHeadFollowsTheIntegratorAsThreePlaysIt) {
  PINNBAKE_SKIP_UNLESS(have_node_tools(), "node or three.js missing in " << PINNBAKE_JS_DIR << ": no playback check");
  TempDir dir;
  const fs::path in = testdata("vrm_head.gltf"), out_path = dir / "out.gltf";
  const RunResult r = bake(quote(in.string()) + " -o " + quote(out_path.string()) + " --nodes HeadHair,Tail --method rope");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  expect_validator_clean(out_path, in);

  const Loaded input = load(in), out = load(out_path);
  const json rep = read_json(dir / "out.report.json");
  const std::string warnings = rep["files"][0]["warnings"].dump();
  EXPECT_NE(warnings.find("nodes[" + std::to_string(node_index(input, "Tail")) +
                          "] 'Tail': --method rope: neither the node nor any of its ancestors is animated: nothing baked"),
            std::string::npos)
      << warnings;
  ASSERT_EQ(rep["files"][0]["nodes"].size(), 1u);
  EXPECT_NE(rep.dump().find("chain: HeadHair, HeadHairLink1, HeadHairLink2, HeadHairLink3 (extensions.VRMC_springBone.springs[0])"),
            std::string::npos);
  const json b = spring_bone(read_json(in)), a = spring_bone(read_json(out_path));
  EXPECT_EQ(a["springs"], json::array({b["springs"][1]}));

  // The chain's rotations are new channels of the head's animation; the top's translation is not invented.
  for (const char* name : {"HeadHair", "HeadHairLink1", "HeadHairLink2"})
    EXPECT_NE(find_track(out, name, gltf::Path::rotation, 0), nullptr) << name;
  EXPECT_EQ(find_track(out, "HeadHair", gltf::Path::translation), nullptr);
  EXPECT_EQ(find_track(out, "HeadHairLink3", gltf::Path::rotation), nullptr);

  const std::vector<double> times = chain_frames(testdata::rope_clip);
  const Playback p = play(out_path, times);
  ASSERT_EQ(p.times.size(), times.size());
  const std::vector<int> path = head_and_hair();
  const auto got = world_positions(p, path);

  // The reference: the hair's top where the input's head puts it, the chain at its rest pose under the head at
  // t = 0 moving with it; the spring's joint settings as the continuous model's (docs/vrm.md's table): a
  // following chain, each bone pulled along its rest direction in its parent's frame (the head's for the
  // first) by s gamma / d and along -y by p gamma / d.
  const physics::TopMotion motion = [&input, &path](double t, Eigen::Vector3d* x, Eigen::Vector3d* v) {
    *x = composed_positions(input, path, t)[1];
    *v = (composed_positions(input, path, t + kChainVelocityStep)[1] - composed_positions(input, path, t - kChainVelocityStep)[1]) /
         (2 * kChainVelocityStep);
  };
  const int N = testdata::vrm_hair_nodes;
  const double gamma = -60 * std::log(1 - testdata::vrm_drag_force), gain = gamma / testdata::vrm_drag_force;
  const json& params = rep["files"][0]["nodes"][0]["parameters"];
  auto bones = std::make_shared<physics::SpringBoneChain>();
  for (int j = 0; j + 1 < N; ++j) {
    physics::SpringBoneJoint joint;
    joint.stiffness = testdata::vrm_stiffness * gain;
    bones->joints.push_back(joint);
  }
  const gltf::Track* turn = find_track(input, "Head", gltf::Path::rotation);
  ASSERT_NE(turn, nullptr);
  bones->top_parent = [turn](double t, Eigen::Quaterniond* rotation, Eigen::Vector3d* o) {
    const auto q = gltf::evaluate(*turn, t);
    *rotation = Eigen::Quaterniond(q[3], q[0], q[1], q[2]).normalized();
    o->setZero();
  };
  physics::ChainSpec spec;
  spec.rest.assign(N - 1, testdata::rope_segment);
  spec.wave_speed = params["wave_speed"]["value"].get<double>();
  spec.follow = true;
  spec.damping = gamma;
  spec.gravity = {0, -testdata::vrm_gravity_power * gain, 0};
  spec.external = [bones](double t, const physics::ChainState& st, std::vector<Eigen::Vector3d>* acc) { bones->accelerations(t, st.x, st.v, acc); };
  physics::ChainState start;
  const auto x0 = composed_positions(input, path, 0), x1 = composed_positions(input, path, kChainVelocityStep);
  for (int i = 1; i <= N; ++i) {
    start.x.push_back(x0[static_cast<std::size_t>(i)]);
    start.v.push_back((x1[static_cast<std::size_t>(i)] - x0[static_cast<std::size_t>(i)]) / kChainVelocityStep);
  }
  const ChainMiss miss = chain_miss(got, 1, spec, start, motion, times);
  const double L = testdata::rope_segment * (N - 1), top_miss = miss.top, distance = miss.distance;
  double swing = 0;  // how far the bottom leaves the rigid pose under the head: the chain really swings
  for (std::size_t j = 0; j < times.size(); ++j)
    swing = std::max(swing, (got[j][static_cast<std::size_t>(N)] - composed_positions(input, path, times[j])[static_cast<std::size_t>(N)]).norm());
  std::printf("  observed vrm_head: top %.2g m, distance %.3f %% of length, bottom off the rigid pose by up to %.3f m\n", top_miss,
              100 * distance / L, swing);
  EXPECT_LE(top_miss, kChainTopTolerance);
  EXPECT_LE(distance, kChainDistanceBound * L);
  EXPECT_GT(swing, kChainDistanceBound * L);  // a rigid chain would fail here, not pass the distance check by luck
}

// Every animation that moves the top bakes its own chain (a clip without one would play the hair rigid once
// the spring leaves the extension): two identical clips, two identical bakes, one spring removed.
TEST(CliVrm, EachAnimationMovingTheHeadGetsItsOwnBake) {
  TempDir dir;
  const fs::path src = copy_testdata("vrm_head.gltf", dir.path);
  json j = read_json(src);
  json second = j["animations"][0];
  second["name"] = "Swing2";
  j["animations"].push_back(second);
  spit(src, j.dump());
  const RunResult r = bake(quote(src.string()) + " -o " + quote((dir / "out.gltf").string()) + " --nodes HeadHair --method rope");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json rep = read_json(dir / "out.report.json");
  const json& nodes = rep["files"][0]["nodes"];
  ASSERT_EQ(nodes.size(), 2u) << nodes.dump();
  EXPECT_EQ(nodes[0]["animation"], 0);
  EXPECT_EQ(nodes[1]["animation"], 1);
  EXPECT_NE(nodes[0]["layer"], nodes[1]["layer"]);
  const Loaded out = load(dir / "out.gltf");
  for (const char* name : {"HeadHair", "HeadHairLink1", "HeadHairLink2"}) {
    const gltf::Track* first = find_track(out, name, gltf::Path::rotation, 0);
    const gltf::Track* other = find_track(out, name, gltf::Path::rotation, 1);
    ASSERT_NE(first, nullptr) << name;
    ASSERT_NE(other, nullptr) << name;
    EXPECT_EQ(first->values, other->values) << name;
  }
  EXPECT_EQ(spring_bone(read_json(dir / "out.gltf"))["springs"].size(), 1u);
}

// Without --nodes a joint without keys is a rope top only when its own extras (or a config entry for it) say
// so: here the head is a spring fit of its own and the hair a rope.
TEST(CliVrm, ExtrasMakeAJointWithoutKeysARopeTop) {
  TempDir dir;
  const fs::path src = copy_testdata("vrm_head.gltf", dir.path);
  json j = read_json(src);
  j["nodes"][2]["extras"]["pinnbake"]["method"] = "rope";
  spit(src, j.dump());
  const RunResult r = bake(quote(src.string()) + " -o " + quote((dir / "out.gltf").string()) + " --lbfgs-iterations 50");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json nodes = read_json(dir / "out.report.json")["files"][0]["nodes"];
  ASSERT_EQ(nodes.size(), 2u) << nodes.dump();
  // Ropes come first (bake/select.h make_units).
  EXPECT_EQ(nodes[0]["name"], "HeadHair");
  EXPECT_EQ(nodes[0]["model"], "rope");
  EXPECT_EQ(nodes[0]["channel"], nullptr);
  EXPECT_EQ(nodes[1]["name"], "Head");
  EXPECT_EQ(nodes[1]["model"], "spring");
  EXPECT_EQ(spring_bone(read_json(dir / "out.gltf"))["springs"].size(), 1u);
}

// Without --nodes the springs are found by themselves (--vrm-springs auto); one that nothing moves is named
// with why, and --vrm-springs off leaves every spring to the viewer, each named.
TEST(CliVrm, SpringsBakeByDefaultAndEveryOneNotBakedIsNamed) {
  TempDir dir;
  const fs::path in = testdata("vrm_head.gltf");
  RunResult r = bake(quote(in.string()) + " -o " + quote((dir / "auto.gltf").string()) + " --lbfgs-iterations 50");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  json rep = read_json(dir / "auto.report.json");
  std::string warnings = rep["files"][0]["warnings"].dump();
  EXPECT_NE(rep.dump().find("(extensions.VRMC_springBone.springs[0])"), std::string::npos);
  EXPECT_NE(warnings.find("extensions.VRMC_springBone.springs[1]: not baked (no animation moves its first joint"), std::string::npos)
      << warnings;
  EXPECT_EQ(spring_bone(read_json(dir / "auto.gltf"))["springs"].size(), 1u);

  r = bake(quote(in.string()) + " -o " + quote((dir / "off.gltf").string()) + " --vrm-springs off --lbfgs-iterations 50");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  rep = read_json(dir / "off.report.json");
  warnings = rep["files"][0]["warnings"].dump();
  for (const char* s : {"springs[0]", "springs[1]"})
    EXPECT_NE(warnings.find(std::string("extensions.VRMC_springBone.") + s + ": not baked (--vrm-springs off)"), std::string::npos)
        << warnings;
  for (const json& n : rep["files"][0]["nodes"]) EXPECT_NE(n["model"], "rope") << n.dump();
  EXPECT_EQ(spring_bone(read_json(dir / "off.gltf")), spring_bone(read_json(in)));
}

}  // namespace
}  // namespace pinnbake::test::cli
