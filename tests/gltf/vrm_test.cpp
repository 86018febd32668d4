#include "gltf/vrm.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <functional>

#include "test_util.h"
#include "testdata_motions.h"

namespace pinnbake::gltf {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

json testdata_json() { return json::parse(test::slurp(test::testdata("vrm_springs.gltf"))); }

// testdata/vrm_springs.gltf with its JSON edited, beside a copy of its .bin.
Asset edited(const test::TempDir& dir, const std::function<void(json&)>& edit) {
  json j = testdata_json();
  edit(j);
  fs::copy_file(test::testdata("vrm_springs.bin"), dir / "vrm_springs.bin", fs::copy_options::overwrite_existing);
  std::ofstream(dir / "in.gltf") << j.dump();
  return load((dir / "in.gltf").string());
}

json& joints(json& j, int spring) { return j["extensions"]["VRMC_springBone"]["springs"][spring]["joints"]; }

TEST(Vrm, SpringsOfTheTestFileAreItsChainsWithTheirSettings) {
  Diagnostics d;
  const std::vector<VrmSpring> s = read_springs(load(test::testdata("vrm_springs.gltf").string()), d);
  EXPECT_TRUE(d.warnings.empty());
  ASSERT_EQ(s.size(), 2u);
  // Nodes: Anchor 0, Hair 1 and its links 2-4, Tail 5 and its links 6-7 (tools/gen_testdata.cpp).
  EXPECT_EQ(s[0].nodes(), (std::vector<int>{1, 2, 3, 4}));
  EXPECT_EQ(s[1].nodes(), (std::vector<int>{5, 6, 7}));
  EXPECT_EQ(s[0].name, "Hair");
  EXPECT_TRUE(s[0].bakeable && s[1].bakeable);
  // vrm_springs' one sphere collider on Anchor (offset (0, 1.5, 0.3), radius 0.1) through group 0.
  ASSERT_EQ(s[0].colliders.size(), 1u);
  EXPECT_EQ(s[0].colliders[0].node, 0);
  EXPECT_FALSE(s[0].colliders[0].capsule);
  EXPECT_EQ(s[0].colliders[0].offset, Eigen::Vector3d(0, 1.5, 0.3));
  EXPECT_EQ(s[0].colliders[0].radius, 0.1);
  EXPECT_EQ(s[0].center, -1);
  const VrmJoint& j = s[0].joints[0];
  EXPECT_EQ(j.stiffness, testdata::vrm_stiffness);
  EXPECT_EQ(j.gravity_power, testdata::vrm_gravity_power);
  EXPECT_EQ(j.drag_force, testdata::vrm_drag_force);
  EXPECT_EQ(j.hit_radius, testdata::vrm_hit_radius);
  EXPECT_EQ(j.gravity_dir, Eigen::Vector3d(0, -1, 0));
  // The schema's defaults where the file says nothing.
  const VrmJoint& t = s[1].joints[0];
  EXPECT_EQ(t.stiffness, 1);
  EXPECT_EQ(t.gravity_power, 0);
  EXPECT_EQ(t.drag_force, 0.5);
  EXPECT_EQ(t.hit_radius, 0);
  EXPECT_EQ(s[1].where(), "extensions.VRMC_springBone.springs[1]");
}

// The avatar's capsule: offset and tail in the head's frame.
TEST(Vrm, CapsuleCollidersAreRead) {
  Diagnostics d;
  const std::vector<VrmSpring> s = read_springs(load(test::testdata("vrm_avatar_colliders.gltf").string()), d);
  ASSERT_EQ(s.size(), 1u);
  ASSERT_EQ(s[0].colliders.size(), 2u);
  const VrmCollider& c = s[0].colliders[1];
  EXPECT_TRUE(c.capsule);
  EXPECT_EQ(c.offset, Eigen::Vector3d(testdata::avatar_capsule_offset[0], testdata::avatar_capsule_offset[1], testdata::avatar_capsule_offset[2]));
  EXPECT_EQ(c.tail, Eigen::Vector3d(testdata::avatar_capsule_tail[0], testdata::avatar_capsule_tail[1], testdata::avatar_capsule_tail[2]));
  EXPECT_EQ(c.radius, testdata::avatar_capsule_radius);
}

// VRM 0.x: the group's root and its descendants are the joints, each with the group's settings (stiffiness
// [sic]), the leaf's virtual tail 7 cm along its translation, the colliders' z negated.
TEST(Vrm, Vrm0BoneGroupsAreChainsFromTheirRoots) {
  Diagnostics d;
  const Asset a = load(test::testdata("vrm0_avatar.gltf").string());
  const std::vector<VrmSpring> s = read_springs(a, d);
  EXPECT_TRUE(d.warnings.empty());
  ASSERT_EQ(s.size(), 1u);
  EXPECT_TRUE(s[0].v0);
  EXPECT_TRUE(s[0].bakeable);
  EXPECT_EQ(s[0].where(), "extensions.VRM.secondaryAnimation.boneGroups[0].bones[0]");
  ASSERT_EQ(s[0].joints.size(), static_cast<std::size_t>(testdata::avatar_hair_joints));
  for (const VrmJoint& j : s[0].joints) {
    EXPECT_EQ(j.stiffness, testdata::avatar_stiffness);
    EXPECT_EQ(j.drag_force, testdata::avatar_drag_force);
    EXPECT_EQ(j.hit_radius, testdata::avatar_hit_radius);
  }
  EXPECT_EQ(a.model.nodes[static_cast<std::size_t>(s[0].joints[0].node)].name, "HairRoot");
  EXPECT_TRUE(s[0].has_virtual_tail);
  EXPECT_NEAR((s[0].virtual_tail - Eigen::Vector3d(0, -kVrm0TailLength, 0)).norm(), 0, 1e-15);
  ASSERT_EQ(s[0].colliders.size(), 1u);
  EXPECT_EQ(s[0].colliders[0].radius, testdata::avatar_sphere_radius);
  // Removing the baked root removes its group (its only root); the humanoid stays.
  const auto [name, ext] = baked_removed(a, s, {0});
  EXPECT_EQ(name, "VRM");
  EXPECT_TRUE(ext["secondaryAnimation"]["boneGroups"].empty());
  EXPECT_EQ(ext["humanoid"], a.extensions["VRM"]["humanoid"]);
}

// `center`: 1.0's spring.center and a 0.x group's center name the node the tails are kept in (Hips in the
// generated avatars); a 0.x group's -1 (UniVRM's "none") is none, as three-vrm reads it.
TEST(Vrm, CenterIsTheNodeOfTheSpringsSpace) {
  for (const char* file : {"vrm_avatar_center.gltf", "vrm0_avatar_center.gltf"}) {
    SCOPED_TRACE(file);
    Diagnostics d;
    const Asset a = load(test::testdata(file).string());
    const std::vector<VrmSpring> s = read_springs(a, d);
    ASSERT_EQ(s.size(), 1u);
    ASSERT_GE(s[0].center, 0);
    EXPECT_EQ(a.model.nodes[static_cast<std::size_t>(s[0].center)].name, "Hips");
  }
  Diagnostics d;
  EXPECT_EQ(read_springs(load(test::testdata("vrm0_avatar.gltf").string()), d)[0].center, -1);
  test::TempDir dir;
  json j = json::parse(test::slurp(test::testdata("vrm0_avatar_center.gltf")));
  j["extensions"]["VRM"]["secondaryAnimation"]["boneGroups"][0]["center"] = -1;
  fs::copy_file(test::testdata("vrm0_avatar_center.bin"), dir / "vrm0_avatar_center.bin");
  std::ofstream(dir / "in.gltf") << j.dump();
  EXPECT_EQ(read_springs(load((dir / "in.gltf").string()), d)[0].center, -1);
}

TEST(Vrm, NoExtensionNoSprings) {
  Diagnostics d;
  EXPECT_TRUE(read_springs(load(test::testdata("rope_chain.gltf").string()), d).empty());
}

TEST(Vrm, RemovingSpringsKeepsTheRestAsTheInputHasIt) {
  const Asset a = load(test::testdata("vrm_springs.gltf").string());
  const json in = testdata_json()["extensions"]["VRMC_springBone"];
  const json one = springs_removed(a, {0});
  ASSERT_TRUE(one.is_object());
  EXPECT_EQ(one["springs"], json::array({in["springs"][1]}));
  EXPECT_EQ(one["colliders"], in["colliders"]);
  EXPECT_EQ(one["colliderGroups"], in["colliderGroups"]);
  EXPECT_EQ(one["specVersion"], in["specVersion"]);
  EXPECT_EQ(springs_removed(a, {}), in);
  EXPECT_TRUE(springs_removed(a, {0, 1}).is_null());
}

TEST(Vrm, BadSpringsAreOneLineErrorsNamingTheJoint) {
  struct Case {
    const char* what;
    std::function<void(json&)> edit;
    const char* names;
  };
  const std::vector<Case> cases = {
      {"node index out of range", [](json& j) { joints(j, 0)[1]["node"] = 99; },
       "extensions.VRMC_springBone.springs[0].joints[1].node: not a node index"},
      {"negative node", [](json& j) { joints(j, 1)[0]["node"] = -1; }, "springs[1].joints[0].node"},
      {"non-numeric stiffness", [](json& j) { joints(j, 0)[0]["stiffness"] = "stiff"; },
       "extensions.VRMC_springBone.springs[0].joints[0].stiffness: not a finite number"},
      {"boolean drag", [](json& j) { joints(j, 0)[1]["dragForce"] = true; }, "springs[0].joints[1].dragForce"},
      {"drag above 1", [](json& j) { joints(j, 0)[0]["dragForce"] = 1.5; }, "springs[0].joints[0].dragForce: outside [0, 1]"},
      {"negative stiffness", [](json& j) { joints(j, 0)[0]["stiffness"] = -0.5; }, "springs[0].joints[0].stiffness: negative"},
      {"negative hit radius", [](json& j) { joints(j, 0)[1]["hitRadius"] = -1; }, "springs[0].joints[1].hitRadius: negative"},
      {"negative gravity", [](json& j) { joints(j, 1)[0]["gravityPower"] = -2; }, "springs[1].joints[0].gravityPower: negative"},
      {"gravityDir of two", [](json& j) { joints(j, 0)[0]["gravityDir"] = {0, 1}; }, "springs[0].joints[0].gravityDir"},
      {"gravityDir with a string", [](json& j) { joints(j, 0)[1]["gravityDir"] = {0, "down", 0}; },
       "springs[0].joints[1].gravityDir: not three numbers"},
      {"not a path: a sibling chain's node", [](json& j) { joints(j, 0)[2]["node"] = 6; },
       "extensions.VRMC_springBone.springs[0].joints[2]: nodes[6] is not a descendant"},
      {"not a path: upwards", [](json& j) { joints(j, 0)[1]["node"] = 0; }, "springs[0].joints[1]: nodes[0] is not a descendant"},
      {"joints not an array", [](json& j) { j["extensions"]["VRMC_springBone"]["springs"][0]["joints"] = 3; },
       "springs[0].joints: not an array"},
      {"center naming no node", [](json& j) { j["extensions"]["VRMC_springBone"]["springs"][1]["center"] = 99; },
       "extensions.VRMC_springBone.springs[1].center: not a node index"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.what);
    test::TempDir dir;
    const Asset a = edited(dir, c.edit);
    Diagnostics d;
    const std::string m = test::error_message([&] { read_springs(a, d); }, Exit::bad_input);
    EXPECT_NE(m.find(c.names), std::string::npos) << m;
    EXPECT_EQ(m.find('\n'), std::string::npos) << m;
    EXPECT_EQ(m.rfind(a.path + ": ", 0), 0u) << m;
  }
}

TEST(Vrm, ValidSpringsARopeCannotBakeAreWarnings) {
  test::TempDir dir;
  // joints[1] skips HairLink1: VRM allows it (the node in between is not swung), a rope does not.
  const Asset a = edited(dir, [](json& j) { joints(j, 0).erase(1); });
  Diagnostics d;
  const std::vector<VrmSpring> s = read_springs(a, d);
  ASSERT_EQ(s.size(), 2u);
  EXPECT_FALSE(s[0].bakeable);
  EXPECT_TRUE(s[1].bakeable);
  ASSERT_EQ(d.warnings.size(), 1u);
  EXPECT_NE(d.warnings[0].find("extensions.VRMC_springBone.springs[0].joints[1]: nodes[3] is below joints[0] but not its child"),
            std::string::npos)
      << d.warnings[0];

  const Asset b = edited(dir, [](json& j) { joints(j, 1) = json::array({json{{"node", 5}}}); });
  Diagnostics e;
  EXPECT_FALSE(read_springs(b, e)[1].bakeable);
  ASSERT_EQ(e.warnings.size(), 1u);
  EXPECT_NE(e.warnings[0].find("springs[1].joints: fewer than two joints"), std::string::npos) << e.warnings[0];
}

}  // namespace
}  // namespace pinnbake::gltf
