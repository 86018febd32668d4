// Every real asset in /work/shared/assets (see its MANIFEST.md): loads, validates, extracts and
// evaluates to its stored keys; the Khronos validator's deliberately broken animation inputs give the
// findings listed below, never a crash.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <algorithm>
#include <map>
#include <utility>

#include "core/error.h"
#include "gltf/evaluate.h"
#include "gltf/extract.h"
#include "gltf/validate.h"
#include "test_util.h"

namespace pinnbake::gltf {
namespace {

namespace fs = std::filesystem;

constexpr const char* validator_folder = "ValidatorTests-animation";

std::vector<fs::path> asset_files(bool validator_tests) {
  std::vector<fs::path> out;
  for (const auto& e : fs::recursive_directory_iterator(test::assets_dir())) {
    const auto ext = e.path().extension();
    if (!e.is_regular_file() || (ext != ".gltf" && ext != ".glb")) continue;
    const bool in_validator = e.path().parent_path().filename() == validator_folder;
    if (in_validator == validator_tests) out.push_back(e.path());
  }
  std::sort(out.begin(), out.end());
  return out;
}

TEST(Assets, EverySampleLoadsValidatesExtractsAndEvaluatesToItsKeys) {
  PINNBAKE_SKIP_UNLESS(test::have_assets(), "no real assets at " << test::assets_dir());
  const auto files = asset_files(false);
  EXPECT_GE(files.size(), 16u);
  for (const auto& f : files) {
    SCOPED_TRACE(f.string());
    const Asset a = load(f.string());
    const auto findings = validate(a);
    for (const auto& x : findings) ADD_FAILURE() << format(a, x);
    const auto tracks = extract_tracks(a);
    for (const Track& t : tracks) {
      SCOPED_TRACE(t.where());
      const std::size_t c = static_cast<std::size_t>(t.components);
      for (int k = 0; k < t.key_count(); ++k) {
        const auto v = evaluate(t, t.times[static_cast<std::size_t>(k)]);
        std::vector<double> want(t.values.begin() + static_cast<std::ptrdiff_t>(k * c),
                                 t.values.begin() + static_cast<std::ptrdiff_t>((k + 1) * c));
        // A CUBICSPLINE rotation is normalised after evaluation, the stored key need not be exactly.
        if (t.interpolation == Interpolation::cubic && t.path == Path::rotation && k > 0 && k + 1 < t.key_count()) {
          double len = 0;
          for (double x : want) len += x * x;
          for (double& x : want) x /= std::sqrt(len);
        }
        for (std::size_t i = 0; i < c; ++i) {
          ASSERT_TRUE(std::isfinite(v[i])) << "key " << k;
          EXPECT_DOUBLE_EQ(v[i], want[i]) << "key " << k << " component " << i;
        }
      }
    }
  }
}

// What each of the Khronos validator's animation inputs must give: a load error (its message after
// "FILE: "), or exactly these findings. Where pinnbake and the validator's expected report differ, why:
//  - Accessors without a bufferView read as zeros. The validator skips their data, pinnbake checks
//    the effective data, so zero input times [0, 0] are "not strictly increasing" (valid.gltf and the
//    quaternion files), and zero quaternions are not unit (sampler_too_few_cubic_frames).
//  - invalid_input_values holds times [-1, 0, 1, 1]: the negative first key and the repeat at key 3.
//    (The validator also reports key 1, as 0 <= 0: it compares against the clamped previous value.)
//  - custom_property (unknown properties: warnings) and sampler_input_no_bounds (missing min/max: the
//    data decodes the same) are clean loads.
//  - sampler_bufferview_bytestride has a buffer without uri in a .gltf, which load() refuses first.
//  - sampler_output_count_invalid's second animation has a channel without target.node: ignored.
struct Expected {
  std::string load_error;
  std::vector<std::pair<std::string, std::string>> findings;
};

const std::map<std::string, Expected>& expected_validator_results() {
  static const std::map<std::string, Expected> m = {
      {"channel_duplicate_targets.gltf", {"", {{"animations[0].channels[1].target", "same node and path as channels[0]"}}}},
      {"channel_node_matrix.gltf",
       {"", {{"animations[0].channels[0].target.node", "node 0 has a matrix; scale cannot animate it"}}}},
      {"channel_node_no_morphs.gltf",
       {"", {{"animations[0].channels[0].target.node", "node 0 has no morph targets for a weights channel"}}}},
      {"custom_property.gltf", {"", {}}},
      {"empty_array.gltf", {"animations: empty array (omit the property instead)", {}}},
      {"empty_objects.gltf", {"animations[0]: property 'channels' must be defined", {}}},
      {"invalid_input_values.gltf",
       {"",
        {{"animations[0].samplers[0].input", "time at key 0 is negative (-1)"},
         {"animations[0].samplers[0].input", "times not strictly increasing at key 3 (1 after 1)"}}}},
      {"quaternion_cubic_non_unit_values.gltf",
       {"",
        {{"animations[0].samplers[0].input", "times not strictly increasing at key 1 (0 after 0)"},
         {"animations[0].channels[0].sampler", "rotation at key 1 is not a unit quaternion (length 0.54772257)"}}}},
      {"quaternion_non_unit_values.gltf",
       {"",
        {{"animations[0].samplers[0].input", "times not strictly increasing at key 1 (0 after 0)"},
         {"animations[0].channels[0].sampler", "rotation at key 1 is not a unit quaternion (length 0.54772257)"}}}},
      {"sampler_bufferview_bytestride.gltf", {"buffers[0]: no uri (only the first buffer of a .glb may omit it)", {}}},
      {"sampler_input_format_invalid.gltf",
       {"", {{"animations[0].samplers[0].input", "accessor 0 is SCALAR UNSIGNED_INT; times must be SCALAR FLOAT"}}}},
      {"sampler_input_no_bounds.gltf", {"", {}}},
      {"sampler_output_count_invalid.gltf",
       {"", {{"animations[0].channels[0].sampler", "output accessor 1 has 2 elements; expected 1 (1 keys)"}}}},
      {"sampler_output_format_invalid.gltf",
       {"", {{"animations[0].channels[0].sampler", "output accessor 1 is VEC4 FLOAT; scale needs VEC3 FLOAT"}}}},
      {"sampler_too_few_cubic_frames.gltf",
       {"",
        {{"animations[0].samplers[0].input", "CUBICSPLINE needs at least 2 keys, has 1"},
         {"animations[0].channels[0].sampler", "rotation at key 0 is not a unit quaternion (length 0)"}}}},
      {"unresolved_channel_sampler.gltf",
       {"", {{"animations[0].channels[0].sampler", "unresolved reference 1 (1 samplers)"}}}},
      {"unresolved_channel_target.gltf",
       {"", {{"animations[0].channels[0].target.node", "unresolved reference 0 (0 nodes)"}}}},
      {"unresolved_sampler_input.gltf",
       {"", {{"animations[0].samplers[0].input", "unresolved reference 1 (1 accessors)"}}}},
      {"unresolved_sampler_output.gltf",
       {"", {{"animations[0].samplers[0].output", "unresolved reference 1 (1 accessors)"}}}},
      {"valid.gltf", {"", {{"animations[0].samplers[0].input", "times not strictly increasing at key 1 (0 after 0)"}}}},
  };
  return m;
}

TEST(Assets, KhronosValidatorAnimationInputsGiveTheExpectedFindings) {
  PINNBAKE_SKIP_UNLESS(test::have_assets(), "no real assets at " << test::assets_dir());
  const auto files = asset_files(true);
  EXPECT_EQ(files.size(), expected_validator_results().size());
  for (const auto& f : files) {
    const std::string name = f.filename().string();
    SCOPED_TRACE(name);
    const auto it = expected_validator_results().find(name);
    if (it == expected_validator_results().end()) {
      ADD_FAILURE() << "no expectation for this file";
      continue;
    }
    const Expected& want = it->second;
    try {
      const Asset a = load(f.string());
      EXPECT_TRUE(want.load_error.empty()) << "loaded, expected: " << want.load_error;
      const auto got = validate(a);
      ASSERT_EQ(got.size(), want.findings.size()) << (got.empty() ? "" : format(a, got.front()));
      for (std::size_t i = 0; i < got.size(); ++i) {
        EXPECT_EQ(got[i].object, want.findings[i].first);
        EXPECT_EQ(got[i].reason, want.findings[i].second);
      }
      if (got.empty()) {
        for (const Track& t : extract_tracks(a))
          for (double time : t.times)
            for (double v : evaluate(t, time)) EXPECT_TRUE(std::isfinite(v));
      } else {
        EXPECT_THROW(require_valid(a), Error);
      }
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), Exit::bad_input);
      EXPECT_EQ(std::string(e.what()), f.string() + ": " + want.load_error);
    }
  }
}

}  // namespace
}  // namespace pinnbake::gltf
