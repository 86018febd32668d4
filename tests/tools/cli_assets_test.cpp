// The real assets in /work/shared/assets (see its MANIFEST.md) through the CLI: every sample model
// bakes with `--paths all --method resample` and with the default spring on translation tracks, and the
// Khronos validator passes each output with 0 errors and no warning the input did not have. The
// validator's own animation test inputs (ValidatorTests-animation) that it reports errors for must be
// refused with exit 2 and one line naming the file, and nothing written.
#include <gtest/gtest.h>

#include <chrono>

#include "cli_util.h"

namespace pinnbake::test::cli {
namespace {

constexpr int kBadInput = 2;
const char* const kValidatorTests = "ValidatorTests-animation";

std::vector<fs::path> sample_models() {
  std::vector<fs::path> files;
  for (const auto& dir : fs::directory_iterator(assets_dir())) {
    if (!dir.is_directory() || dir.path().filename() == kValidatorTests) continue;
    for (const auto& f : fs::directory_iterator(dir.path()))
      if (f.path().extension() == ".gltf" || f.path().extension() == ".glb") files.push_back(f.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

// The validator checks need node (expect_validator_clean fails in CI or marks the test skipped without
// it); the exit code, the report and the unchanged structure are checked whatever is installed.
TEST(Assets, EverySampleModelBakesValidatorClean) {
  PINNBAKE_SKIP_UNLESS(have_assets(), "no assets at " << assets_dir() << " (see /work/shared/assets/MANIFEST.md)");
  const std::vector<fs::path> files = sample_models();
  ASSERT_FALSE(files.empty());
  TempDir tmp;
  int baked_tracks = 0;
  for (const fs::path& in : files) {
    const std::string label = in.parent_path().filename().string() + "/" + in.filename().string();
    for (const char* mode : {"resample", "spring"}) {
      SCOPED_TRACE(label + " " + mode);
      // One folder per input file: OUT.report.json and OUT.bin would collide between X.gltf and X.glb.
      const fs::path dir = tmp / (in.parent_path().filename().string() + in.extension().string() + "_" + mode);
      fs::create_directories(dir);
      const fs::path out = dir / in.filename();
      const std::string args = std::string(mode) == "resample" ? " --paths all --method resample" : "";
      const RunResult r = bake(quote(in.string()) + " -o " + quote(out.string()) + args);
      ASSERT_EQ(r.exit_code, 0) << r.err;
      ASSERT_TRUE(fs::exists(out));
      expect_validator_clean(out, in);
      const nlohmann::json rep = read_json(fs::path(out).replace_extension(".report.json"));
      for (const auto& n : rep["files"][0]["nodes"]) {
        EXPECT_NE(n["status"], "fell-back") << n.dump();
        ++baked_tracks;
      }
      // Nothing but animation data changes.
      const Loaded a = load(in), b = load(out);
      EXPECT_EQ(a.asset.model.nodes.size(), b.asset.model.nodes.size());
      EXPECT_EQ(a.asset.model.meshes.size(), b.asset.model.meshes.size());
      EXPECT_EQ(a.asset.model.skins.size(), b.asset.model.skins.size());
      EXPECT_EQ(a.asset.model.materials.size(), b.asset.model.materials.size());
      EXPECT_EQ(a.tracks.size(), b.tracks.size());
    }
  }
  EXPECT_GT(baked_tracks, 0);
}

// The expected report the validator's authors ship beside each input says whether it is invalid.
int expected_errors(const fs::path& gltf) {
  const fs::path rep = fs::path(gltf.string() + ".report.json");
  return fs::exists(rep) ? read_json(rep)["issues"]["numErrors"].get<int>() : -1;
}

TEST(Assets, ValidatorTestInputsWithErrorsAreRefusedWithOneLine) {
  PINNBAKE_SKIP_UNLESS(have_assets(), "no assets at " << assets_dir() << " (see /work/shared/assets/MANIFEST.md)");
  const fs::path dir = assets_dir() / kValidatorTests;
  ASSERT_TRUE(fs::is_directory(dir));
  TempDir tmp;
  int refused = 0, baked = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    const fs::path in = e.path();
    if (in.extension() != ".gltf") continue;
    const std::string name = in.filename().string();
    SCOPED_TRACE(name);
    const int errors = expected_errors(in);
    ASSERT_GE(errors, 0) << "no expected report beside " << in;
    // valid.gltf passes the validator only because it never reads accessors without a bufferView; their
    // data is all zeros (spec 3.6.2), so its two key times are 0, 0: not strictly increasing, which pinnbake
    // must refuse like any other non-increasing input.
    // sampler_input_no_bounds only lacks the input accessor's min/max, which pinnbake always writes:
    // like gltfpack, it repairs that instead of refusing (src/gltf/validate.cpp), so the bake must be clean.
    const bool repaired = name == "sampler_input_no_bounds.gltf";
    const bool invalid = (errors > 0 && !repaired) || name == "valid.gltf";
    const fs::path out = tmp / (in.stem().string() + ".glb");
    const RunResult r = bake(quote(in.string()) + " -o " + quote(out.string()) + " --paths all --method resample");
    if (invalid) {
      EXPECT_EQ(r.exit_code, kBadInput) << "validator expects " << errors << " errors; pinnbake said: " << r.err;
      EXPECT_TRUE(one_line(r.err)) << r.err;
      EXPECT_NE(r.err.find(name), std::string::npos) << r.err;
      EXPECT_FALSE(fs::exists(out));
      ++refused;
    } else {
      EXPECT_EQ(r.exit_code, 0) << r.err;
      ASSERT_TRUE(fs::exists(out));
      expect_validator_clean(out, in);
      ++baked;
    }
  }
  EXPECT_GT(refused, 0);
  EXPECT_GT(baked, 0);
}

// Regression: valid.gltf was refused by the default bake (translations) for its scale channel's
// all-zero times, a channel that bake does not select: an unbaked channel never makes pinnbake refuse.
TEST(Assets, UnselectedBrokenChannelDoesNotRefuseTheFile) {
  PINNBAKE_SKIP_UNLESS(have_assets(), "no assets at " << assets_dir() << " (see /work/shared/assets/MANIFEST.md)");
  const fs::path in = assets_dir() / kValidatorTests / "valid.gltf";
  ASSERT_TRUE(fs::exists(in));
  TempDir tmp;
  const RunResult r = bake(quote(in.string()) + " -o " + quote((tmp / "v.gltf").string()));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  expect_validator_clean(tmp / "v.gltf", in);
  const RunResult all = bake(quote(in.string()) + " -o " + quote((tmp / "w.glb").string()) + " --paths all");
  EXPECT_EQ(all.exit_code, kBadInput) << all.err;
}

// Every sample model's rotations through the rotational spring: validator-clean, every key of
// every rotation track within 1e-6 rad as written (float32), STEP rotations kept as STEP, dense tracks
// kept as their key interpolant (which passes through every key). Prints each file's bake time.
TEST(Assets, EverySampleModelBakesRotationsWithTheRotationalSpring) {
  PINNBAKE_SKIP_UNLESS(have_assets(), "no assets at " << assets_dir() << " (see /work/shared/assets/MANIFEST.md)");
  const std::vector<fs::path> files = sample_models();
  ASSERT_FALSE(files.empty());
  TempDir tmp;
  int rotation_tracks = 0;
  for (const fs::path& in : files) {
    const std::string label = in.parent_path().filename().string() + "/" + in.filename().string();
    SCOPED_TRACE(label);
    const fs::path dir = tmp / (in.parent_path().filename().string() + in.extension().string());
    fs::create_directories(dir);
    const fs::path out = dir / in.filename();
    const auto start = std::chrono::steady_clock::now();
    const RunResult r = bake(quote(in.string()) + " -o " + quote(out.string()) + " --paths rotation --method spring");
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    ASSERT_EQ(r.exit_code, 0) << r.err;
    expect_validator_clean(out, in);
    const Loaded a = load(in), b = load(out);
    ASSERT_EQ(a.tracks.size(), b.tracks.size());
    int fitted = 0;
    double worst = 0;
    for (const gltf::Track& t : a.tracks) {
      if (t.path != gltf::Path::rotation || t.key_count() < 2) continue;
      const gltf::Track* w = find_track(b, t.node, t.path, t.animation);
      ASSERT_NE(w, nullptr);
      if (t.interpolation == gltf::Interpolation::step) {
        EXPECT_EQ(w->interpolation, gltf::Interpolation::step) << t.where();
      } else {
        ++fitted;
      }
      for (int k = 0; k < t.key_count(); ++k) {
        const std::vector<double> want(t.values.begin() + 4 * k, t.values.begin() + 4 * k + 4);
        worst = std::max(worst, rotation_angle(gltf::evaluate(*w, t.times[static_cast<size_t>(k)]), want));
      }
      ++rotation_tracks;
    }
    EXPECT_LE(worst, 1e-6);
    const nlohmann::json rep = read_json(fs::path(out).replace_extension(".report.json"));
    for (const auto& n : rep["files"][0]["nodes"]) EXPECT_NE(n["status"], "fell-back") << n.dump();
    std::printf("  observed %-45s %3d rotation tracks fitted, worst key %.2e rad, %.2f s\n", label.c_str(), fitted, worst,
                seconds);
  }
  EXPECT_GT(rotation_tracks, 0);
}

}  // namespace
}  // namespace pinnbake::test::cli

namespace pinnbake::test::cli {
namespace {

// Every translation and rotation track of every sample model baked with the springs, as three.js plays the
// original and the bake at 60 fps: each stays within half its extent of its original curve (rotations:
// max(20 degrees, half the extent)), BoxAnimated's lid within 10 degrees of its keyed slerp, and the
// report's max_deviation is what the runtime shows. Before the stiffness was held where two or three keys
// cannot decide it, the lid spun up to 179 degrees away and SimpleSkin's bone 140 degrees, all reported ok.
// Both paths run here: closed form (the lid, AnimatedCube) and trained (InterpolationTest, SimpleSkin).
TEST(Assets, EveryTrackStaysNearItsOriginalAsThreeJsPlaysIt) {
  PINNBAKE_SKIP_UNLESS(have_assets(), "no assets at " << assets_dir() << " (see /work/shared/assets/MANIFEST.md)");
  if (!node_tools("three.js playback of the sample models")) return;
  TempDir tmp;
  int checked = 0;
  for (const fs::path& in : sample_models()) {
    const std::string label = in.parent_path().filename().string() + "/" + in.filename().string();
    SCOPED_TRACE(label);
    const Loaded a = load(in);
    std::map<std::pair<int, gltf::Path>, int> per_target;
    for (const gltf::Track& t : a.tracks) ++per_target[{t.node, t.path}];
    if (std::none_of(a.tracks.begin(), a.tracks.end(), [](const gltf::Track& t) {
          return t.path == gltf::Path::translation || t.path == gltf::Path::rotation;
        }))
      continue;
    const fs::path dir = tmp / (in.parent_path().filename().string() + in.extension().string());
    fs::create_directories(dir);
    const fs::path out = dir / (in.stem().string() + ".glb");
    const RunResult r = bake(quote(in.string()) + " -o " + quote(out.string()) + " --paths translation,rotation --method spring");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    double end = 0;
    for (const gltf::Track& t : a.tracks) end = std::max(end, t.times.back());
    std::vector<double> times;
    for (int i = 0; i <= static_cast<int>(std::ceil(end * 60)); ++i) times.push_back(std::min(end, i / 60.0));
    const Playback po = play(in, times), pb = play(out, times);
    const nlohmann::json rep = read_json(dir / (in.stem().string() + ".report.json"));
    for (const gltf::Track& t : a.tracks) {
      if (t.path != gltf::Path::translation && t.path != gltf::Path::rotation) continue;
      const bool rotation = t.path == gltf::Path::rotation;
      const char* prop = rotation ? "rotation" : "translation";
      const std::string key = std::to_string(t.node);
      ASSERT_TRUE(po.nodes.contains(key) && pb.nodes.contains(key)) << key;
      const nlohmann::json &o = po.nodes[key][prop], &b = pb.nodes[key][prop];
      auto dist = [&](const nlohmann::json& x, const nlohmann::json& y) {
        const std::vector<double> u = x.get<std::vector<double>>(), v = y.get<std::vector<double>>();
        return rotation ? rotation_angle(u, v) : distance(u, v);
      };
      double worst = 0, extent = 0;
      for (size_t i = 0; i < times.size(); ++i) {
        worst = std::max(worst, dist(o[i], b[i]));
        for (size_t j = i + 1; j < times.size(); j += 3) extent = std::max(extent, dist(o[i], o[j]));
      }
      const double bound = rotation ? std::max(20 * M_PI / 180, 0.5 * extent) : 0.5 * extent;
      EXPECT_LE(worst, bound) << t.where() << " node " << t.node << " " << prop << ": extent " << extent;
      if (label.rfind("BoxAnimated/", 0) == 0 && rotation) {
        EXPECT_LE(worst, 10 * M_PI / 180) << "the lid";
      }
      // The report's figure is the runtime's (one clip per node and path: three blends several).
      if (per_target[{t.node, t.path}] == 1)
        for (const auto& n : rep["files"][0]["nodes"])
          if (n["node"] == t.node && n["path"] == prop && !n["max_deviation"].is_null()) {
            const double reported = n["max_deviation"]["value"].get<double>() * (rotation ? M_PI / 180 : 1);
            EXPECT_NEAR(reported, worst, 1e-3 * std::max(extent, 1e-3)) << t.where();
          }
      std::printf("  observed %-40s node %2d %-11s %.3g of extent %.3g (%s)\n", label.c_str(), t.node, prop,
                  extent > 0 ? worst / extent : 0.0, rotation ? extent * 180 / M_PI : extent, rotation ? "deg" : "units");
      ++checked;
    }
  }
  EXPECT_GT(checked, 5);
}

}  // namespace
}  // namespace pinnbake::test::cli
