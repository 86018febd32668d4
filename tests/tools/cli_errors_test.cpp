// Bad inputs and nonsense options through the CLI: each is one line on stderr naming the file and the
// glTF object (or the option), the documented exit code (src/core/error.h), no output created and an
// existing output left byte-for-byte alone. --strict with a forced fall-back exits 4 yet writes a valid
// file that keeps the original curve.
#include <gtest/gtest.h>

#include <cstring>
#include <functional>
#include <limits>

#include "cli_util.h"
#include "gltf/synthetic.h"

namespace pinnbake::test::cli {
namespace {

constexpr int kUsage = 1, kBadInput = 2, kIo = 3, kStrict = 4;

// spring_linear.gltf's layout (testdata generator): times = accessor 2 at byte 72 of spring_linear.bin,
// translations = accessor 3 at byte 116 (after 11 float times).
constexpr std::size_t kTimesOffset = 72, kValuesOffset = 116;

void put_float(std::string& bytes, std::size_t at, float v) { std::memcpy(&bytes[at], &v, sizeof v); }
float get_float(const std::string& bytes, std::size_t at) {
  float v;
  std::memcpy(&v, &bytes[at], sizeof v);
  return v;
}

struct BadInput {
  std::string name;
  int exit_code;
  std::vector<std::string> mentions;  // substrings the message must hold (the file, the object)
  // Makes TMP/in/bad.gltf (with TMP/in/spring_linear.bin) broken; returns the input path to bake.
  std::function<fs::path(const fs::path& tmp)> make;
};
// ctest shows the parameter: its name, not a byte dump.
void PrintTo(const BadInput& c, std::ostream* os) { *os << c.name; }

// A copy of spring_linear.gltf + .bin in TMP/in, with `edit` applied to the JSON and `edit_bin` to the bin.
fs::path broken_copy(const fs::path& tmp, const std::function<void(nlohmann::json&)>& edit,
                     const std::function<void(std::string&)>& edit_bin = {}) {
  fs::create_directories(tmp / "in");
  nlohmann::json j = read_json(testdata("spring_linear.gltf"));
  std::string bin = slurp(testdata("spring_linear.bin"));
  if (edit) edit(j);
  if (edit_bin) edit_bin(bin);
  spit(tmp / "in" / "bad.gltf", j.dump(1));
  spit(tmp / "in" / "spring_linear.bin", bin);
  return tmp / "in" / "bad.gltf";
}

std::vector<BadInput> bad_inputs() {
  return {
      {"MalformedJson", kBadInput, {"bad.gltf"},
       [](const fs::path& tmp) {
         const fs::path p = broken_copy(tmp, {});
         const std::string text = slurp(p);
         spit(p, text.substr(0, text.size() / 2));
         return p;
       }},
      {"NanKeyValue", kBadInput, {"bad.gltf", "animations[0]"},
       [](const fs::path& tmp) {
         return broken_copy(tmp, [](nlohmann::json& j) { j["accessors"][3].erase("min"), j["accessors"][3].erase("max"); },
                            [](std::string& b) { put_float(b, kValuesOffset + 4 * 4, std::numeric_limits<float>::quiet_NaN()); });
       }},
      {"NonIncreasingTimes", kBadInput, {"bad.gltf", "animations[0].samplers[0].input"},
       [](const fs::path& tmp) {
         return broken_copy(tmp, {}, [](std::string& b) {
           const float t1 = get_float(b, kTimesOffset + 4), t2 = get_float(b, kTimesOffset + 8);
           put_float(b, kTimesOffset + 4, t2);
           put_float(b, kTimesOffset + 8, t1);
         });
       }},
      {"AccessorIndexOutOfRange", kBadInput, {"bad.gltf", "animations[0].samplers[0].output"},
       [](const fs::path& tmp) {
         return broken_copy(tmp, [](nlohmann::json& j) { j["animations"][0]["samplers"][0]["output"] = 99; });
       }},
      {"BufferUriEscapesTheFolder", kBadInput, {"bad.gltf", "buffers[0]"},
       [](const fs::path& tmp) {
         // The escaping target exists, so only the confinement rule can refuse it.
         fs::copy_file(testdata("spring_linear.bin"), tmp / "x.bin");
         return broken_copy(tmp, [](nlohmann::json& j) { j["buffers"][0]["uri"] = "../x.bin"; });
       }},
      {"BufferUriAbsolute", kBadInput, {"bad.gltf", "buffers[0]"},
       [](const fs::path& tmp) {
         fs::copy_file(testdata("spring_linear.bin"), tmp / "x.bin");
         const std::string abs = fs::absolute(tmp / "x.bin").string();
         return broken_copy(tmp, [abs](nlohmann::json& j) { j["buffers"][0]["uri"] = abs; });
       }},
      {"MissingFile", kIo, {"nope.gltf"}, [](const fs::path& tmp) { return tmp / "in" / "nope.gltf"; }},
      {"MissingBufferFile", kIo, {"bad.gltf", "buffers[0]"},
       [](const fs::path& tmp) {
         return broken_copy(tmp, [](nlohmann::json& j) { j["buffers"][0]["uri"] = "gone.bin"; });
       }},
  };
}

class BadInputTest : public ::testing::TestWithParam<BadInput> {};

TEST_P(BadInputTest, OneLineNamingFileAndObjectDocumentedExitNoOutput) {
  const BadInput& c = GetParam();
  TempDir tmp;
  const fs::path in = c.make(tmp.path);
  fs::create_directories(tmp / "out");

  // No output at all.
  RunResult r = bake(quote(in.string()) + " -o " + quote((tmp / "out" / "a.glb").string()));
  EXPECT_EQ(r.exit_code, c.exit_code) << r.err;
  EXPECT_TRUE(one_line(r.err)) << r.err;
  for (const std::string& m : c.mentions) EXPECT_NE(r.err.find(m), std::string::npos) << "'" << m << "' not in: " << r.err;
  EXPECT_TRUE(files_in(tmp / "out").empty()) << "something was written";

  // An existing output (and report) stays byte-for-byte what it was.
  spit(tmp / "out" / "b.glb", "previous bake");
  spit(tmp / "out" / "b.report.json", "previous report");
  r = bake(quote(in.string()) + " -o " + quote((tmp / "out" / "b.glb").string()));
  EXPECT_EQ(r.exit_code, c.exit_code) << r.err;
  EXPECT_EQ(slurp(tmp / "out" / "b.glb"), "previous bake");
  EXPECT_EQ(slurp(tmp / "out" / "b.report.json"), "previous report");
  EXPECT_EQ(files_in(tmp / "out"), (std::set<std::string>{"b.glb", "b.report.json"}));
}

INSTANTIATE_TEST_SUITE_P(Cli, BadInputTest, ::testing::ValuesIn(bad_inputs()),
                         [](const ::testing::TestParamInfo<BadInput>& i) { return i.param.name; });

struct BadOption {
  std::string name;
  std::string args;     // appended to "bake IN -o OUT"
  std::string mention;  // the option or value the message must name
};
// ctest shows the parameter: its name, not a byte dump.
void PrintTo(const BadOption& c, std::ostream* os) { *os << c.name; }

class BadOptionTest : public ::testing::TestWithParam<BadOption> {};

TEST_P(BadOptionTest, ExitsOneWithOneLineNamingTheOption) {
  const BadOption& c = GetParam();
  TempDir tmp;
  const RunResult r = bake(quote(testdata("spring_linear.gltf").string()) + " -o " + quote((tmp / "a.glb").string()) + " " + c.args);
  EXPECT_EQ(r.exit_code, kUsage) << r.err;
  EXPECT_TRUE(one_line(r.err)) << r.err;
  EXPECT_NE(r.err.find(c.mention), std::string::npos) << "'" << c.mention << "' not in: " << r.err;
  EXPECT_TRUE(files_in(tmp.path).empty());
}

INSTANTIATE_TEST_SUITE_P(Cli, BadOptionTest,
                         ::testing::Values(BadOption{"FpsZero", "--fps 0", "--fps"}, BadOption{"FpsNotANumber", "--fps abc", "--fps"},
                                           BadOption{"JobsNegative", "--jobs -1", "--jobs"},
                                           BadOption{"ShardIndexNotBelowCount", "--shard 3/2", "--shard"},
                                           BadOption{"KeysMaybe", "--keys maybe", "--keys"},
                                           BadOption{"UnknownPath", "--paths position", "--paths"},
                                           BadOption{"UnknownOption", "--frobnicate 3", "--frobnicate"},
                                           // Settings are CLI11 options only when named (tools/pinnbake.cpp):
                                           // "--name=VALUE" names one, a longer name that starts like one does not.
                                           BadOption{"FpsZeroAfterEquals", "--fps=0", "--fps: 0 is out of range"},
                                           BadOption{"LongerThanASetting", "--fpsx 3", "not expected: --fpsx"}),
                         [](const ::testing::TestParamInfo<BadOption>& i) { return i.param.name; });

TEST(CliOutput, OutputEqualToInputIsRefusedAndTheInputStaysIntact) {
  TempDir tmp;
  const fs::path in = copy_testdata("spring_linear.gltf", tmp.path);
  const std::string before = slurp(in);
  RunResult r = bake(quote(in.string()) + " -o " + quote(in.string()));
  EXPECT_EQ(r.exit_code, kUsage) << r.err;
  EXPECT_TRUE(one_line(r.err)) << r.err;
  EXPECT_NE(r.err.find("spring_linear.gltf"), std::string::npos) << r.err;
  EXPECT_EQ(slurp(in), before);
  // The same file through another spelling of its path.
  r = bake(quote(in.string()) + " -o " + quote((tmp.path / "." / "spring_linear.gltf").string()));
  EXPECT_EQ(r.exit_code, kUsage) << r.err;
  EXPECT_EQ(slurp(in), before);
  EXPECT_EQ(files_in(tmp.path), (std::set<std::string>{"spring_linear.gltf", "spring_linear.bin"}));
}

TEST(CliOutput, OutputExtensionMustBeGlbOrGltf) {
  TempDir tmp;
  for (const char* name : {"out.txt", "out", "out.GLB.bak"}) {
    const RunResult r = bake(quote(testdata("spring_linear.gltf").string()) + " -o " + quote((tmp / name).string()));
    EXPECT_EQ(r.exit_code, kUsage) << name << ": " << r.err;
    EXPECT_TRUE(one_line(r.err)) << r.err;
    EXPECT_NE(r.err.find(name), std::string::npos) << r.err;
  }
  EXPECT_TRUE(files_in(tmp.path).empty());
}

// Regression: a --nodes pattern matching nothing baked nothing and exited 0.
TEST(CliOutput, NodesMatchingNothingIsExitOneNamingThePattern) {
  TempDir tmp;
  const fs::path out = tmp / "a.glb";
  const RunResult r = bake(quote(testdata("spring_linear.gltf").string()) + " -o " + quote(out.string()) +
                           " --method resample --nodes 'NoSuchNode*'");
  EXPECT_EQ(r.exit_code, kUsage) << r.err;
  EXPECT_TRUE(one_line(r.err)) << r.err;
  EXPECT_NE(r.err.find("--nodes NoSuchNode*: matches no animated node"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

// Regression: -o X.GLB was refused as "not .glb or .gltf".
TEST(CliOutput, UpperCaseExtensionIsFine) {
  TempDir tmp;
  const RunResult r = bake(quote(testdata("spring_linear.gltf").string()) + " -o " + quote((tmp / "X.GLB").string()) +
                           " --method resample");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(slurp(tmp / "X.GLB").substr(0, 4), "glTF");
  expect_validator_clean(tmp / "X.GLB", testdata("spring_linear.gltf"));
}

// --quiet prints nothing on success; warnings become one line pointing at the report, which has each once.
TEST(CliOutput, QuietIsSilentOnSuccessAndWarningsAreOneLine) {
  TempDir tmp;
  const RunResult ok = bake(quote(testdata("spring_linear.gltf").string()) + " -o " + quote((tmp / "a.glb").string()) +
                            " --method resample");
  EXPECT_EQ(ok.exit_code, 0) << ok.err;
  EXPECT_EQ(ok.out, "");
  EXPECT_EQ(ok.err, "");
  // A forced fall-back warns once.
  const RunResult warned = bake(quote(testdata("spring_linear.gltf").string()) + " -o " +
                                quote((tmp / "b.glb").string()) + " --stiffness 1e12 --learn-stiffness off");
  EXPECT_EQ(warned.exit_code, 0) << warned.err;
  EXPECT_EQ(warned.out, "");
  EXPECT_EQ(warned.err, "pinnbake: 1 warning: see " + (tmp / "b.report.json").string() + "\n");
  const nlohmann::json rep = read_json(tmp / "b.report.json");
  EXPECT_EQ(rep["files"][0]["warnings"].size(), 1u);
}

// The soft (penalty) form end to end: with the keys' weight far below the physics', keys are missed,
// the report says so and --strict exits 4 with the file written.
TEST(CliStrict, SoftModeMissedKeysExitFourUnderStrict) {
  TempDir tmp;
  const fs::path in = testdata("spring_linear.gltf");
  const std::string soft = " --keys soft --w-keys 1e-6 --w-momentum 1 --learn-stiffness off --stiffness 1";
  const RunResult lax = bake(quote(in.string()) + " -o " + quote((tmp / "a.glb").string()) + soft);
  EXPECT_EQ(lax.exit_code, 0) << lax.err;
  const nlohmann::json rep = read_json(tmp / "a.report.json");
  const auto& node = rep["files"][0]["nodes"][0];
  EXPECT_EQ(node["status"], "missed-keys") << node.dump();
  EXPECT_EQ(node["mode"], "soft");
  EXPECT_GT(node["max_key_miss"].get<double>(), 1e-4);
  EXPECT_EQ(rep["totals"]["missed_keys"], 1);
  expect_validator_clean(tmp / "a.glb", in);
  const RunResult strict = bake(quote(in.string()) + " -o " + quote((tmp / "b.glb").string()) + soft + " --strict");
  EXPECT_EQ(strict.exit_code, kStrict) << strict.err;
  EXPECT_TRUE(fs::exists(tmp / "b.glb"));
}

// A spring of k = 1e12 N/m with k frozen has omega*T = 3e6 over the 3 s clip, far past the fit's limit:
// the fit falls back, --strict turns that into exit 4, and the file is still written (valid) with the
// node's original keys.
TEST(CliStrict, ForcedFallBackExitsFourWritesValidFileWithTheOriginalCurve) {
  TempDir tmp;
  const fs::path in_path = testdata("spring_linear.gltf");
  const fs::path out = tmp / "a.glb";
  const RunResult r = bake(quote(in_path.string()) + " -o " + quote(out.string()) +
                           " --stiffness 1e12 --learn-stiffness off --strict");
  EXPECT_EQ(r.exit_code, kStrict) << r.err;
  EXPECT_NE(r.err.find("--strict"), std::string::npos) << r.err;
  ASSERT_TRUE(fs::exists(out));
  const Loaded in = load(in_path), baked = load(out);
  ASSERT_EQ(baked.tracks.size(), 1u);
  EXPECT_EQ(baked.tracks[0].interpolation, in.tracks[0].interpolation);
  EXPECT_EQ(baked.tracks[0].times, in.tracks[0].times);
  EXPECT_EQ(baked.tracks[0].values, in.tracks[0].values);
  const nlohmann::json rep = read_json(tmp / "a.report.json");
  EXPECT_EQ(rep["files"][0]["nodes"][0]["status"], "fell-back");
  EXPECT_EQ(rep["totals"]["fell_back"], 1);
  expect_validator_clean(out, in_path);

  // Without --strict the same bake is a success with a warning.
  const RunResult lax = bake(quote(in_path.string()) + " -o " + quote((tmp / "b.glb").string()) +
                             " --stiffness 1e12 --learn-stiffness off");
  EXPECT_EQ(lax.exit_code, 0) << lax.err;
  EXPECT_NE(lax.err.find("1 warning: see"), std::string::npos) << lax.err;
  expect_validator_clean(tmp / "b.glb", in_path);
}

// The file `in` baked with `args` has its one track fall back through the fit itself (not through the
// k = 1e12 check before training): status fell-back with `message`, training ran, exit 0 (4 with
// --strict), the original curve written bit for bit, the output validator-clean.
void expect_trained_fall_back(const fs::path& in, const fs::path& tmp, const std::string& args, const std::string& message) {
  for (const bool strict : {false, true}) {
    SCOPED_TRACE(strict ? "--strict" : "lax");
    const fs::path out = tmp / (strict ? "strict.glb" : "lax.glb");
    const RunResult r = bake(quote(in.string()) + " -o " + quote(out.string()) + " " + args + (strict ? " --strict" : ""));
    EXPECT_EQ(r.exit_code, strict ? kStrict : 0) << r.err;
    ASSERT_TRUE(fs::exists(out)) << r.err;
    const Loaded before = load(in), after = load(out);
    ASSERT_EQ(after.tracks.size(), 1u);
    EXPECT_EQ(after.tracks[0].interpolation, before.tracks[0].interpolation);
    EXPECT_EQ(after.tracks[0].times, before.tracks[0].times);
    EXPECT_EQ(after.tracks[0].values, before.tracks[0].values);
    const nlohmann::json node = read_json(tmp / (strict ? "strict.report.json" : "lax.report.json"))["files"][0]["nodes"][0];
    EXPECT_EQ(node["status"], "fell-back") << node.dump();
    EXPECT_NE(node.value("message", "").find(message), std::string::npos) << node.dump();
    EXPECT_GT(node["iterations"]["lbfgs"].get<int>(), 0) << "no training: " << node.dump();
    expect_validator_clean(out, in);
  }
}

// A real divergence. Gravity 1e9 scene units/s^2 (valid, absurd) pulls the learned stiffness past
// omega T = 1e4 within 100 L-BFGS iterations (observed 3.3e4), from a start the pre-training check accepts.
TEST(CliFallBack, RunawayStiffnessInTrainingKeepsTheOriginalCurve) {
  TempDir tmp;
  expect_trained_fall_back(testdata("spring_linear.gltf"), tmp.path, "--gravity 1e9,0,0 --optimizer lbfgs --lbfgs-iterations 100",
                           "stiffness ran away");
}

// A non-finite sample. Keys near FLT_MAX are a valid file; the fitted curve overshoots float32
// between them, so its samples cannot be written and the track keeps its keys.
TEST(CliFallBack, ACurveBeyondFloat32KeepsTheOriginalCurve) {
  TempDir tmp;
  const float big = 3.0e38f;
  test::Gltf g;
  const int n = g.node({{"name", "N"}});
  const int times = g.times({0, 1, 2, 3});
  const int values = g.accessor(g.view_of(std::vector<float>{0, 0, 0, big, big, big, -big, -big, -big, big, 0, 0}),
                                test::FLOAT, "VEC3", 4);
  g.animate(n, "translation", times, values);
  g.write_embedded(tmp / "big.gltf");
  expect_trained_fall_back(tmp / "big.gltf", tmp.path, "--optimizer lbfgs --lbfgs-iterations 100", "not finite in float32");
}

}  // namespace
}  // namespace pinnbake::test::cli
