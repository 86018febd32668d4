// Regenerates testdata/ with pinnbake_gen_testdata into a fresh folder and requires every committed file
// to be reproduced byte for byte, and no file to appear that is not committed: the committed files are
// the generator's output, never hand edits.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>

#include "test_util.h"

namespace pinnbake::test {
namespace {

namespace fs = std::filesystem;

// The files the generator owns: everything in testdata/ except the hand-written README.
std::set<std::string> generated_files(const fs::path& dir) {
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file() && e.path().filename() != "README.md") names.insert(e.path().filename().string());
  return names;
}

TEST(Testdata, GeneratorReproducesTheCommittedFilesByteForByte) {
  TempDir out;
  const RunResult r = run(quote(PINNBAKE_GEN_EXE) + " " + quote(out.path.string()));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const fs::path committed = testdata("");
  const std::set<std::string> want = generated_files(committed);
  const std::set<std::string> got = generated_files(out.path);
  ASSERT_FALSE(want.empty());
  EXPECT_EQ(got, want) << "run `pinnbake_gen_testdata testdata` and commit the result";
  for (const std::string& name : want) {
    SCOPED_TRACE(name);
    if (!got.count(name)) continue;
    const std::string a = slurp(committed / name), b = slurp(out.path / name);
    EXPECT_EQ(a.size(), b.size());
    EXPECT_TRUE(a == b) << name << " differs from the generator's output";
  }
}

TEST(Testdata, GeneratorRefusesAMissingOutputFolderArgument) {
  const RunResult r = run(quote(PINNBAKE_GEN_EXE));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("usage"), std::string::npos);
}

}  // namespace
}  // namespace pinnbake::test
