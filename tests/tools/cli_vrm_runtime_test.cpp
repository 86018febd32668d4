// The VRM runtime as the oracle: three-vrm (@pixiv/three-vrm, tests/js/vrm_play.mjs) plays the generated
// avatars (testdata/vrm_avatar*.gltf, vrm0_avatar.gltf: a hair spring on a head that turns +-40 degrees,
// nods, and on hips that sway; vrm_avatar_scaled.gltf the colliders' avatar under a head scaled 2) at 60
// fps with its spring bones; pinnbake bakes them with the defaults (the springs found by themselves) and
// three.js plays the bake (the same script: the springs have left the extension, so nothing simulates them
// again). Every hair joint must be within max(3 %, twice the runtime's
// own 30-vs-60 fps spread) of the chain length of three-vrm at 60 fps, and no joint deeper in a collider than
// the runtime's deepest plus 2 mm.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "cli_util.h"
#include "gltf/scene.h"
#include "gltf/vrm.h"

namespace pinnbake::test::cli {
namespace {

using nlohmann::json;

bool have_three_vrm() { return have_node_tools() && fs::is_directory(fs::path(PINNBAKE_JS_DIR) / "node_modules" / "@pixiv" / "three-vrm"); }

// tests/js/vrm_play.mjs's JSON for FILE's clip at fps over the avatar clip.
json vrm_play(const fs::path& file, int fps, int clip) {
  const auto script = fs::path(PINNBAKE_JS_SCRIPTS) / "vrm_play.mjs";
  const RunResult r = run("PINNBAKE_JS_DIR=" + quote(PINNBAKE_JS_DIR) + " node " + quote(script.string()) + " " +
                          quote(fs::absolute(file).string()) + " " + std::to_string(fps) + " " +
                          std::to_string(testdata::avatar_clip) + " " + std::to_string(clip));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  json j = json::parse(r.out, nullptr, false);
  if (j.is_discarded()) ADD_FAILURE() << "vrm_play.mjs printed no JSON: " << r.out << r.err;
  return j;
}

Eigen::Vector3d at(const json& play, int node, std::size_t frame) {
  const auto v = play["nodes"][std::to_string(node)][frame].get<std::vector<double>>();
  return {v[0], v[1], v[2]};
}

// The largest distance of the hair's joints below the root between two plays, over the frames of `a`
// (b played at `ratio` times a's frame rate).
double hair_distance(const json& a, const json& b, const std::vector<int>& hair, std::size_t ratio) {
  double d = 0;
  for (std::size_t k = 0; k < a["times"].size(); ++k)
    for (std::size_t i = 1; i < hair.size(); ++i) d = std::max(d, (at(a, hair[i], k) - at(b, hair[i], k * ratio)).norm());
  return d;
}

// The deepest entry of the hair's joints below the root into the head's colliders in a play, as three-vrm
// measures it (the joint's hit radius; sphere: from the offset centre, capsule: from its segment; offsets
// through the head's scale, `scale` its world scale at rest: no clip animates a scale, radii unscaled).
double deepest(const json& play, const std::vector<int>& hair, int head, const std::vector<gltf::VrmCollider>& colliders, double hit,
               const Eigen::Vector3d& scale) {
  double out = 0;
  for (std::size_t k = 0; k < play["times"].size(); ++k) {
    const auto q = play["rotations"][std::to_string(head)][k].get<std::vector<double>>();
    const Eigen::Quaterniond r(q[3], q[0], q[1], q[2]);
    const Eigen::Vector3d o = at(play, head, k);
    for (const gltf::VrmCollider& c : colliders)
      for (std::size_t i = 1; i < hair.size(); ++i) {
        const Eigen::Vector3d x = at(play, hair[i], k), a = o + r * scale.cwiseProduct(c.offset);
        Eigen::Vector3d d = x - a;
        if (c.capsule) {
          const Eigen::Vector3d axis = o + r * scale.cwiseProduct(c.tail) - a;
          d = x - (a + std::clamp(axis.dot(x - a) / axis.squaredNorm(), 0.0, 1.0) * axis);
        }
        out = std::max(out, c.radius + hit - d.norm());
      }
  }
  return out;
}

// Bakes `in` into `out` (the defaults, then `options`), checks the output with the validator and returns the
// input's springs; `err`: the bake's stderr.
std::vector<gltf::VrmSpring> bake_avatar(const fs::path& in, const fs::path& out, const std::string& options = "", std::string* err = nullptr) {
  const RunResult r = bake(quote(in.string()) + " -o " + quote(out.string()) + options);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  if (err) *err = r.err;
  if (r.exit_code != 0) return {};
  expect_validator_clean(out, in);
  Diagnostics diag;
  return gltf::read_springs(load(in).asset, diag);
}

class CliVrmRuntime : public ::testing::TestWithParam<const char*> {};

TEST_P(CliVrmRuntime, BakedSpringsPlayAsThreeVrmPlaysTheOriginal) {
  PINNBAKE_SKIP_UNLESS(have_three_vrm(), "node, three.js or @pixiv/three-vrm missing in " << PINNBAKE_JS_DIR << ": no runtime comparison");
  TempDir dir;
  const fs::path in = testdata(std::string(GetParam()) + ".gltf"), out = dir / "out.gltf";
  // The defaults: no --nodes, no --method; the spring is found and baked by itself.
  const std::vector<gltf::VrmSpring> springs = bake_avatar(in, out);
  ASSERT_EQ(springs.size(), 1u);
  const Loaded input = load(in);
  const std::vector<int> hair = springs[0].nodes();
  ASSERT_EQ(static_cast<int>(hair.size()), testdata::avatar_hair_joints);
  const json rep = read_json(dir / "out.report.json");
  const json& nodes = rep["files"][0]["nodes"];
  int ropes = 0;
  for (const json& n : nodes)
    if (n["model"] == "rope") {
      ++ropes;
      EXPECT_EQ(n["status"], "ok") << n.dump();  // trained to its end, not capped
    }
  EXPECT_EQ(ropes, 3) << nodes.dump();  // one per clip
  // The baked spring left the extension: a VRM viewer does not simulate it again (checked below too: the
  // runtime finds no joint in the output).
  const json after = read_json(out);
  if (springs[0].v0) EXPECT_TRUE(after["extensions"]["VRM"]["secondaryAnimation"]["boneGroups"].empty()) << after["extensions"].dump();
  else EXPECT_FALSE(after.contains("extensions") && after["extensions"].contains("VRMC_springBone"));

  const double L = testdata::avatar_hair_segment * (testdata::avatar_hair_joints - 1);
  const int head = node_index(input, "Head");
  const Eigen::Vector3d head_scale = gltf::rest_world_matrix(input.asset.model, head).topLeftCorner<3, 3>().colwise().norm();
  for (int clip = 0; clip < 3; ++clip) {
    SCOPED_TRACE("clip " + input.asset.model.animations[static_cast<std::size_t>(clip)].name);
    const json runtime = vrm_play(in, 60, clip), slow = vrm_play(in, 30, clip), fast = vrm_play(in, 120, clip);
    const json baked = vrm_play(out, 60, clip);
    ASSERT_TRUE(runtime.contains("times") && baked.contains("times") && slow.contains("times") && fast.contains("times"));
    EXPECT_EQ(runtime["springs"].get<int>(), testdata::avatar_hair_joints - (springs[0].v0 ? 0 : 1));
    EXPECT_EQ(baked["springs"].get<int>(), 0);
    const double spread = hair_distance(slow, runtime, hair, 2), spread120 = hair_distance(runtime, fast, hair, 2);
    const double distance = hair_distance(runtime, baked, hair, 1);
    // The hair really swings in the head's frame (a chain fixed to the head would not pass by luck).
    double swing = 0;
    const auto in_head = [&](std::size_t k) {
      const auto q = runtime["rotations"][std::to_string(head)][k].get<std::vector<double>>();
      return Eigen::Vector3d(Eigen::Quaterniond(q[3], q[0], q[1], q[2]).conjugate() * (at(runtime, hair.back(), k) - at(runtime, head, k)));
    };
    for (std::size_t k = 0; k < runtime["times"].size(); ++k) swing = std::max(swing, (in_head(k) - in_head(0)).norm());
    const double bound = std::max(0.03, 2 * spread / L);
    const double depth_runtime = deepest(runtime, hair, head, springs[0].colliders, testdata::avatar_hit_radius, head_scale);
    const double depth_baked = deepest(baked, hair, head, springs[0].colliders, testdata::avatar_hit_radius, head_scale);
    std::printf("  observed %s clip %d: bake %.2f %% of the chain length from three-vrm at 60 fps (bound %.2f %%); runtime "
                "30-vs-60 fps %.2f %%, 60-vs-120 %.2f %%; tip swings %.1f %% in the head's frame; deepest collider entry: runtime "
                "%.2f mm, bake %.2f mm\n",
                GetParam(), clip, 100 * distance / L, 100 * bound, 100 * spread / L, 100 * spread120 / L, 100 * swing / L, 1000 * std::max(0.0, depth_runtime),
                1000 * std::max(0.0, depth_baked));
    EXPECT_LE(distance, bound * L);
    EXPECT_GT(swing, 0.1 * L);
    EXPECT_LE(depth_baked, std::max(0.0, depth_runtime) + 0.002);
  }
}

INSTANTIATE_TEST_SUITE_P(Avatars, CliVrmRuntime, ::testing::Values("vrm_avatar", "vrm_avatar_colliders", "vrm_avatar_scaled", "vrm0_avatar"));

// A VRM 0.x leaf swings its virtual tail (7 cm, no node): with --rope-output translation the bake writes the
// chain's translations and the leaf's rotation too, so the tail points where three-vrm's does. Without the
// leaf's rotation it stays at rest under its parent and the tail misses by the leaf's swing.
TEST(CliVrmRuntimeLeaf, TranslationOutputTurnsTheVrm0LeafAsThreeVrm) {
  PINNBAKE_SKIP_UNLESS(have_three_vrm(), "node, three.js or @pixiv/three-vrm missing in " << PINNBAKE_JS_DIR << ": no runtime comparison");
  TempDir dir;
  const fs::path in = testdata("vrm0_avatar.gltf"), out = dir / "out.gltf";
  const std::vector<gltf::VrmSpring> springs = bake_avatar(in, out, " --rope-output translation");
  ASSERT_EQ(springs.size(), 1u);
  const Loaded input = load(in);
  ASSERT_TRUE(springs[0].has_virtual_tail);
  const std::vector<int> hair = springs[0].nodes();
  const double L = testdata::avatar_hair_segment * (testdata::avatar_hair_joints - 1);
  const auto tail = [&](const json& play, std::size_t k) {
    const auto q = play["rotations"][std::to_string(hair.back())][k].get<std::vector<double>>();
    return Eigen::Vector3d(at(play, hair.back(), k) + Eigen::Quaterniond(q[3], q[0], q[1], q[2]) * springs[0].virtual_tail);
  };
  for (int clip = 0; clip < 3; ++clip) {
    SCOPED_TRACE("clip " + input.asset.model.animations[static_cast<std::size_t>(clip)].name);
    const json runtime = vrm_play(in, 60, clip), slow = vrm_play(in, 30, clip), baked = vrm_play(out, 60, clip);
    ASSERT_TRUE(runtime.contains("times") && baked.contains("times") && slow.contains("times"));
    double miss = 0, spread = 0, swing = 0;
    for (std::size_t k = 0; k < runtime["times"].size(); ++k) {
      miss = std::max(miss, (tail(runtime, k) - tail(baked, k)).norm());
      if (k % 2 == 0) spread = std::max(spread, (tail(runtime, k) - tail(slow, k / 2)).norm());
      swing = std::max(swing, (tail(runtime, k) - tail(runtime, 0)).norm());
    }
    const double bound = std::max(0.03, 2 * spread / L);
    std::printf("  observed clip %d: the leaf's virtual tail %.2f %% of the chain length from three-vrm's (bound %.2f %%); joints %.2f %%\n",
                clip, 100 * miss / L, 100 * bound, 100 * hair_distance(runtime, baked, hair, 1) / L);
    EXPECT_LE(miss, bound * L);
    EXPECT_LE(hair_distance(runtime, baked, hair, 1), bound * L);
    EXPECT_GT(swing, 0.1 * L);
  }
}

// A spring with `center` on the hips (testdata/vrm_avatar_center.gltf, vrm0_avatar_center.gltf): three-vrm
// keeps the tails in the hips' space, so when the hips sway and turn the hair moves with them. The bake
// must play as three-vrm does (the same bound as above) and, in Sway, differ from the same file baked
// without `center` (world space) by several times that bound: a bake that ignores `center` fails here.
class CliVrmCenter : public ::testing::TestWithParam<const char*> {};

TEST_P(CliVrmCenter, BakedCenterSpringPlaysAsThreeVrm) {
  PINNBAKE_SKIP_UNLESS(have_three_vrm(), "node, three.js or @pixiv/three-vrm missing in " << PINNBAKE_JS_DIR << ": no runtime comparison");
  TempDir dir;
  const std::string name = std::string(GetParam()) + ".gltf";
  const fs::path in = testdata(name), out = dir / "out.gltf", world = dir / "world" / name, world_out = dir / "world_out.gltf";
  fs::create_directories(world.parent_path());
  copy_testdata(name, world.parent_path());
  json stripped = read_json(world);
  json& ext = stripped["extensions"];
  if (ext.contains("VRMC_springBone")) {
    ASSERT_TRUE(ext["VRMC_springBone"]["springs"][0].contains("center"));
    ext["VRMC_springBone"]["springs"][0].erase("center");
  } else {
    ASSERT_TRUE(ext["VRM"]["secondaryAnimation"]["boneGroups"][0].contains("center"));
    ext["VRM"]["secondaryAnimation"]["boneGroups"][0].erase("center");
  }
  spit(world, stripped.dump());
  std::string err;
  const std::vector<gltf::VrmSpring> springs = bake_avatar(in, out, "", &err);
  ASSERT_EQ(springs.size(), 1u);
  EXPECT_EQ(err.find("center"), std::string::npos) << err;  // modelled: no warning
  ASSERT_EQ(bake_avatar(world, world_out).size(), 1u);
  const Loaded input = load(in);
  EXPECT_EQ(springs[0].center, node_index(input, "Hips"));
  const std::vector<int> hair = springs[0].nodes();
  const double L = testdata::avatar_hair_segment * (testdata::avatar_hair_joints - 1);
  for (int clip = 0; clip < 3; ++clip) {
    const std::string clip_name = input.asset.model.animations[static_cast<std::size_t>(clip)].name;
    SCOPED_TRACE("clip " + clip_name);
    const json runtime = vrm_play(in, 60, clip), slow = vrm_play(in, 30, clip), baked = vrm_play(out, 60, clip),
               worldly = vrm_play(world_out, 60, clip);
    ASSERT_TRUE(runtime.contains("times") && baked.contains("times") && slow.contains("times") && worldly.contains("times"));
    EXPECT_EQ(baked["springs"].get<int>(), 0);
    const double spread = hair_distance(slow, runtime, hair, 2), distance = hair_distance(runtime, baked, hair, 1);
    const double apart = hair_distance(worldly, baked, hair, 1);
    const double bound = std::max(0.03, 2 * spread / L);
    std::printf("  observed %s clip %d: bake %.2f %% of the chain length from three-vrm at 60 fps (bound %.2f %%); runtime "
                "30-vs-60 fps %.2f %%; world-space bake %.2f %% from the bake with center\n",
                GetParam(), clip, 100 * distance / L, 100 * bound, 100 * spread / L, 100 * apart / L);
    EXPECT_LE(distance, bound * L);
    // The hips sway and turn only in Sway: there `center` carries the hair with them.
    if (clip_name == "Sway") {
      EXPECT_GT(apart, 3 * bound * L);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Avatars, CliVrmCenter, ::testing::Values("vrm_avatar_center", "vrm0_avatar_center"));

}  // namespace
}  // namespace pinnbake::test::cli
