// The README and the reference in docs/ are documentation users copy from: the settings, limits and
// explore tables must be the ones the code prints, CI must run README command 2 verbatim, and every line
// of the README's tour must run as printed.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <iterator>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "explore/explore.h"
#include "bake/options.h"
#include "core/fs.h"
#include "test_util.h"
#include "waterfall_png.h"

namespace pinnbake {
namespace {

std::string source(const std::string& name) { return read_file(std::string(PINNBAKE_SOURCE_DIR) + "/" + name); }

// A document's text between <!-- NAME:begin --> and <!-- NAME:end -->.
std::string marked(const std::string& file, const std::string& name) {
  const std::string text = source(file);
  const std::string begin = "<!-- " + name + ":begin -->\n", end = "<!-- " + name + ":end -->";
  const auto a = text.find(begin), b = text.find(end);
  if (a == std::string::npos || b == std::string::npos) return file + " has no " + name;
  return text.substr(a + begin.size(), b - a - begin.size());
}

TEST(Readme, SettingsTableIsTheOneTheCodePrints) {
  EXPECT_EQ(marked("docs/cli.md", "settings-table"), bake::settings_markdown()) << "update docs/cli.md from `pinnbake options`";
}

TEST(Readme, LimitsTableIsTheOneTheCodePrints) {
  EXPECT_EQ(marked("docs/cli.md", "limits-table"), bake::limits_markdown()) << "update docs/cli.md from `pinnbake options --limits`";
}

TEST(Readme, ExploreOptionsTableIsTheOneTheCodeHas) {
  EXPECT_EQ(marked("docs/explore.md", "explore-table"), explore::explore_markdown()) << "update docs/explore.md from explore::explore_markdown()";
}

// The front door stays short.
TEST(Readme, IsAtMostThreeHundredLines) {
  const std::string readme = source("README.md");
  EXPECT_LE(std::count(readme.begin(), readme.end(), '\n'), 300);
}

// The tour runs as printed: the block between the tour markers as one shell script (set -e), in a scratch
// folder holding testdata/, with the tested build's pinnbake first on PATH after the block's own `export`
// (which names build-demo/, absent there). Fails on any line that exits non-zero, names an option that no
// longer exists or a file the tour did not write before.
TEST(Readme, TourRunsAsPrinted) {
  namespace fs = std::filesystem;
  std::string block = marked("README.md", "tour");
  const auto a = block.find("```sh\n"), b = block.rfind("```");
  ASSERT_NE(a, std::string::npos);
  ASSERT_NE(b, std::string::npos);
  block = block.substr(a + 6, b - a - 6);
  int commands = 0;
  std::istringstream lines(block);
  for (std::string line; std::getline(lines, line);) commands += line.rfind("pinnbake ", 0) == 0;
  EXPECT_GE(commands, 5) << block;  // inspect, bake, diag, view at least
  for (const char* c : {"pinnbake inspect ", "pinnbake bake ", "pinnbake diag ", "pinnbake view "})
    EXPECT_NE(block.find(c), std::string::npos) << c;
  test::TempDir dir;
  fs::create_directory_symlink(PINNBAKE_TESTDATA_DIR, dir / "testdata");
  write_file_atomic((dir / "tour.sh").string(), "set -e\n" + block);
  const std::string bin = fs::path(PINNBAKE_EXE).parent_path().string();
  const test::RunResult r = test::run("cd " + test::quote(dir.path.string()) + " && PATH=" + test::quote(bin) + ":$PATH sh tour.sh");
  ASSERT_EQ(r.exit_code, 0) << block << "\n" << r.out << r.err;
  for (const char* f : {"out/demo.glb", "out/demo.report.json", "out/png/demo.loss.Bounce.png", "out/soft.glb", "out/torsion.glb",
                        "out/rope.glb", "out/demo.html"})
    EXPECT_TRUE(fs::is_regular_file(dir / f)) << f;
}

// The README's first two shell blocks: command 1 (the demo) and command 2 (the test suite).
std::vector<std::string> readme_commands() {
  const std::string readme = source("README.md");
  std::vector<std::string> blocks;
  for (size_t at = readme.find("```sh\n"); at != std::string::npos && blocks.size() < 2; at = readme.find("```sh\n", at)) {
    at += 6;
    const auto close = readme.find("```", at);
    blocks.push_back(readme.substr(at, close - at));
    at = close + 3;
  }
  return blocks;
}

// .ci/run must contain command 2.
TEST(Readme, CiRunsTheReadmeTestCommand) {
  const std::vector<std::string> blocks = readme_commands();
  ASSERT_EQ(blocks.size(), 2u);
  EXPECT_NE(blocks[0].find("pinnbake bake testdata/demo.gltf"), std::string::npos);
  EXPECT_NE(blocks[1].find("ctest"), std::string::npos);
  EXPECT_NE(source(".ci/run").find(blocks[1]), std::string::npos) << blocks[1];
}

// Command 1, run in a fresh clone of this checkout's committed HEAD, configures no test or
// benchmark tree, builds the CLI and nothing else, and prints every file it wrote. A whole build: the
// ReadmeSlow suite has its own label ("slow") and timeout in tests/CMakeLists.txt.
TEST(ReadmeSlow, CommandOneInAFreshCloneBuildsOnlyTheCliAndPrintsEveryWrittenPath) {
  namespace fs = std::filesystem;
  const std::string src = PINNBAKE_SOURCE_DIR;
  PINNBAKE_SKIP_UNLESS(test::run("git -C " + test::quote(src) + " rev-parse --git-dir").exit_code == 0,
                       src << " is not a git checkout: nothing to clone");
  const std::vector<std::string> blocks = readme_commands();
  ASSERT_EQ(blocks.size(), 2u);
  test::TempDir dir;
  const fs::path clone = dir / "clone";
  const test::RunResult cloned = test::run("git clone -q " + test::quote(src) + " " + test::quote(clone.string()));
  ASSERT_EQ(cloned.exit_code, 0) << cloned.err;

  // CCACHE_BASEDIR: with ccache (CMakeLists.txt uses it when present) objects are shared between clones.
  const test::RunResult r = test::run("cd " + test::quote(clone.string()) + " && export CCACHE_BASEDIR=" +
                                      test::quote(clone.string()) + " && " + blocks[0]);
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
  const fs::path build = clone / "build-demo";
  EXPECT_TRUE(fs::is_regular_file(build / "pinnbake"));
  EXPECT_FALSE(fs::exists(build / "pinnbake_gen_testdata"));  // the CLI target only
  EXPECT_FALSE(fs::exists(build / "tests"));                  // not even configured
  EXPECT_FALSE(fs::exists(build / "bench"));
  EXPECT_EQ(r.out.find("_tests"), std::string::npos) << r.out;

  std::set<std::string> printed, written;
  std::istringstream lines(r.err);
  for (std::string line; std::getline(lines, line);)
    if (line.rfind("  wrote ", 0) == 0) printed.insert(line.substr(8));
  for (const auto& e : fs::recursive_directory_iterator(clone / "out"))
    if (e.is_regular_file()) written.insert(fs::relative(e.path(), clone).string());
  EXPECT_EQ(printed, written) << r.err;
  for (const char* f : {"out/demo.glb", "out/demo.loss.exr", "out/demo.report.json", "out/plots/demo.Spring.svg",
                        "out/png/demo.loss.Bounce.png"})
    EXPECT_TRUE(written.count(f)) << f;

  // What command 1 is there to show: the summary names both solvers, at least two nodes trained, and
  // their waterfalls have more than one row (the first and last differ), the closed form's one.
  int trained = 0, closed = 0;
  std::istringstream summary(r.err);
  for (std::string line; std::getline(summary, line);) {
    std::istringstream words(line);
    std::vector<std::string> w{std::istream_iterator<std::string>(words), {}};
    if (w.size() < 4 || w[2] != "spring") continue;
    trained += w[3] == "trained";
    closed += w[3] == "closed-form";
  }
  EXPECT_GE(trained, 2) << r.err;
  EXPECT_GE(closed, 1) << r.err;
  int moving = 0;
  for (const test::cli::PanelRows& p : test::cli::check_pngs(clone / "out/demo.loss.exr", clone / "out/png", "demo"))
    moving += p.change > 10.0;
  EXPECT_EQ(moving, trained);
}

}  // namespace
}  // namespace pinnbake
