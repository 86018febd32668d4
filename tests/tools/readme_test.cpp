// The README is documentation users copy from: its settings table must be the one the code prints, and
// CI must run its test command verbatim.
#include <gtest/gtest.h>

#include <string>

#include "bake/options.h"
#include "core/fs.h"
#include "test_util.h"

namespace pinnbake {
namespace {

std::string source(const std::string& name) { return read_file(std::string(PINNBAKE_SOURCE_DIR) + "/" + name); }

TEST(Readme, SettingsTableIsTheOneTheCodePrints) {
  const std::string readme = source("README.md");
  const std::string begin = "<!-- settings-table:begin -->\n", end = "<!-- settings-table:end -->";
  const auto a = readme.find(begin), b = readme.find(end);
  ASSERT_NE(a, std::string::npos);
  ASSERT_NE(b, std::string::npos);
  EXPECT_EQ(readme.substr(a + begin.size(), b - a - begin.size()), bake::settings_markdown())
      << "update README.md from `pinnbake options`";
}

TEST(Readme, LimitsTableIsTheOneTheCodePrints) {
  const std::string readme = source("README.md");
  const std::string begin = "<!-- limits-table:begin -->\n", end = "<!-- limits-table:end -->";
  const auto a = readme.find(begin), b = readme.find(end);
  ASSERT_NE(a, std::string::npos);
  ASSERT_NE(b, std::string::npos);
  EXPECT_EQ(readme.substr(a + begin.size(), b - a - begin.size()), bake::limits_markdown())
      << "update README.md from `pinnbake options --limits`";
}

// The README's first two shell blocks are the demo and test commands; .ci/run must contain the second.
TEST(Readme, CiRunsTheReadmeTestCommand) {
  const std::string readme = source("README.md");
  std::vector<std::string> blocks;
  for (size_t at = readme.find("```sh\n"); at != std::string::npos && blocks.size() < 2; at = readme.find("```sh\n", at)) {
    at += 6;
    const auto close = readme.find("```", at);
    blocks.push_back(readme.substr(at, close - at));
    at = close + 3;
  }
  ASSERT_EQ(blocks.size(), 2u);
  EXPECT_NE(blocks[0].find("pinnbake bake testdata/demo.gltf"), std::string::npos);
  EXPECT_NE(blocks[1].find("ctest"), std::string::npos);
  EXPECT_NE(source(".ci/run").find(blocks[1]), std::string::npos) << blocks[1];
}

}  // namespace
}  // namespace pinnbake
