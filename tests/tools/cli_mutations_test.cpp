// The one-property mutations of every testdata file (tools/mutations.h) through the CLI: each is refused
// with exit 2 and one line naming the file, the object and the property - or, for an object pinnbake
// passes through unread, refused so or baked into a file in which the Khronos validator finds no error the
// mutated input did not have. No message is tinygltf's own.
#include <gtest/gtest.h>

#include <set>

#include "cli_util.h"
#include "mutations.h"

namespace pinnbake::test::cli {
namespace {

constexpr int kBadInput = 2;

// tinygltf 2.7's wording (its Parse*Property and LoadFromString messages), and the loader's fall-back
// for a tinygltf failure no check foresaw: none may reach the user.
const char* const kForeignWording[] = {"property is not", "property is missing", "field is missing", "Failed to",
                                       "Invalid", "not found in", "does not contain an JSON object",
                                       "description not found", "not readable as glTF 2.0"};

std::vector<fs::path> testdata_files() {
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(testdata("")))
    if (e.path().extension() == ".gltf" || e.path().extension() == ".glb") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  return files;
}

TEST(Mutations, EachIsRefusedNamingTheObjectOrPassesThroughValidatorClean) {
  TempDir tmp;
  // Images stay external (passthrough.gltf's checker.png): beside every mutated file.
  fs::copy_file(testdata("checker.png"), tmp / "checker.png");
  std::size_t count = 0, refused = 0, passed = 0;
  // The same pass-through mutation of files that differ only in their animation data takes the same path
  // through the writer: the validator checks the first file's output of each.
  std::set<std::string> validated;
  for (const fs::path& file : testdata_files()) {
    const mutations::Source src = mutations::read_source(file);
    const std::vector<mutations::Mutation> all = mutations::of(src.doc);
    fs::create_directories(tmp / "out");
    EXPECT_FALSE(all.empty()) << file;
    for (std::size_t n = 0; n < all.size(); ++n) {
      const mutations::Mutation& m = all[n];
      SCOPED_TRACE(file.filename().string() + ": " + m.name);
      const std::string name = file.stem().string() + ".m" + std::to_string(n) + (src.glb ? ".glb" : ".gltf");
      const fs::path in = tmp / name, out = tmp / "out" / name;
      spit(in, mutations::bytes(src, m.doc));
      const RunResult r = pinnbake("bake -q --jobs 1 --paths all --method resample " + quote(in.string()) + " -o " + quote(out.string()));
      ++count;
      for (const char* w : kForeignWording) EXPECT_EQ(r.err.find(w), std::string::npos) << r.err;
      if (r.exit_code == kBadInput) {
        ++refused;
        EXPECT_TRUE(one_line(r.err)) << r.err;
        EXPECT_NE(r.err.find(in.string() + ": " + m.expect), std::string::npos) << "expected to name " << m.expect << ": " << r.err;
        EXPECT_FALSE(fs::exists(out));
        continue;
      }
      ASSERT_TRUE(m.passthrough) << "exit " << r.exit_code << " for a judged property: " << r.err;
      ASSERT_EQ(r.exit_code, 0) << r.err;
      ++passed;
      if (!validated.insert(m.name).second && file.filename() != "passthrough.gltf") continue;
      if (!node_tools("the validator check of pass-through mutations")) continue;
      const ValidatorReport vi = validator(in), vo = validator(out);
      ASSERT_GE(vi.errors, 0) << vi.raw;
      ASSERT_GE(vo.errors, 0) << vo.raw;
      const std::set<std::string> had(vi.error_codes.begin(), vi.error_codes.end());
      for (const std::string& code : vo.error_codes) EXPECT_TRUE(had.count(code)) << "new validator error " << code << ": " << vo.raw;
    }
    fs::remove_all(tmp / "out");
  }
  // Every testdata file has judged objects; passthrough.gltf also has materials, a camera and a sampler.
  EXPECT_GT(refused, count / 2);
  EXPECT_GT(passed, 0u);
}

}  // namespace
}  // namespace pinnbake::test::cli
