// The CLI explaining itself: usage for no or an unknown command, the grouped `bake --help`
// with defaults and ranges from the settings table, every written path printed, `diag` errors on files
// that are not diagnostics, and `diag --png` images decoded with libpng.
#include <gtest/gtest.h>
#include <map>

#include "bake/options.h"
#include "cli_util.h"
#include "waterfall_png.h"

namespace pinnbake::test::cli {
namespace {

constexpr int kUsage = 1, kBadInput = 2;
const std::vector<std::string> kCommands{"inspect", "bake", "diag", "view", "explore", "options"};

void expect_usage(const std::string& text) {
  EXPECT_NE(text.find("usage: pinnbake COMMAND"), std::string::npos) << text;
  for (const std::string& c : kCommands) EXPECT_NE(text.find("\n  " + c + " "), std::string::npos) << c << "\n" << text;
}

TEST(CliUsage, NoArgumentsPrintsTheCommandsAndExitsOne) {
  const RunResult r = pinnbake("");
  EXPECT_EQ(r.exit_code, kUsage);
  EXPECT_EQ(r.out, "");
  expect_usage(r.err);
}

TEST(CliUsage, VersionPrintsTheProjectVersion) {
  const RunResult r = pinnbake("--version");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_EQ(r.out, "pinnbake " PINNBAKE_VERSION "\n");
  EXPECT_EQ(r.err, "");
  // With more arguments the parser reads it, as before: the version still, whatever follows.
  const RunResult more = pinnbake("--version --fps 3");
  EXPECT_EQ(more.exit_code, 0);
  EXPECT_EQ(more.out, r.out);
}

TEST(CliUsage, UnknownCommandIsNamedThenTheUsageExitOne) {
  const RunResult r = pinnbake("frobnicate --fps 3");
  EXPECT_EQ(r.exit_code, kUsage);
  EXPECT_EQ(r.err.rfind("pinnbake: error: unknown command 'frobnicate'\n", 0), 0u) << r.err;
  EXPECT_EQ(r.err.find("subcommand is required"), std::string::npos) << r.err;
  expect_usage(r.err);
}

TEST(CliUsage, HelpIsTheUsageOnStdoutExitZero) {
  const RunResult r = pinnbake("--help");
  EXPECT_EQ(r.exit_code, 0);
  expect_usage(r.out);
}

// Each command's options are made only when that command runs (process start): every command
// must still show and accept its own, and none of another command's.
TEST(CliUsage, EachCommandHasItsOwnOptionsAndNoneOfAnothers) {
  const std::map<std::string, std::vector<std::string>> own{
      {"view", {"--original", "--html-embed-bytes"}},
      {"explore", {"--study", "--quick"}},
      {"bake", {"--shard", "--max-samples", "--" + bake::setting_specs().front().name}},
      {"diag", {"--png"}},
      {"options", {"--limits"}}};
  for (const auto& [command, options] : own) {
    const RunResult r = pinnbake(command + " --help");
    ASSERT_EQ(r.exit_code, 0) << command << ": " << r.err;
    for (const std::string& o : options) EXPECT_NE(r.out.find(o), std::string::npos) << command << " " << o << "\n" << r.out;
    for (const auto& [other, others] : own) {
      if (other == command) continue;
      for (const std::string& o : others) {
        if (o == "--html-embed-bytes" && command == "bake") continue;  // a limit of both bake and view
        EXPECT_EQ(r.out.find(o + " "), std::string::npos) << command << " shows " << other << "'s " << o;
      }
    }
  }
  const RunResult bad = pinnbake("diag --study grid x.exr");
  EXPECT_EQ(bad.exit_code, kUsage) << bad.err;
  EXPECT_NE(bad.err.find("--study"), std::string::npos) << bad.err;
}

// The help text from the heading `group:` up to the next blank line.
std::string help_section(const std::string& help, const std::string& group) {
  const auto at = help.find("\n" + group + ":\n");
  if (at == std::string::npos) return "";
  const auto end = help.find("\n\n", at + 1);
  return help.substr(at, end == std::string::npos ? std::string::npos : end - at);
}

TEST(CliUsage, BakeHelpGroupsTheOptionsInOrder) {
  const RunResult r = pinnbake("bake --help");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::size_t last = 0;
  for (const char* g : {"Input/output", "Selection", "Model", "Keys", "Training", "Output sampling", "Diagnostics", "Batch"}) {
    const auto at = r.out.find(std::string("\n") + g + ":\n");
    ASSERT_NE(at, std::string::npos) << g << "\n" << r.out;
    EXPECT_GT(at, last) << g << " out of order";
    last = at;
  }
  for (const char* o : {"-o OUT", "--config FILE"}) EXPECT_NE(help_section(r.out, "Input/output").find(o), std::string::npos) << o;
  for (const char* o : {"--nodes", "--paths"}) EXPECT_NE(help_section(r.out, "Selection").find(o), std::string::npos) << o;
  for (const char* o : {"--report", "--plots", "--strict", "--quiet"})
    EXPECT_NE(help_section(r.out, "Diagnostics").find(o), std::string::npos) << o;
  const std::string batch = help_section(r.out, "Batch");
  EXPECT_NE(batch.find("--jobs N"), std::string::npos) << batch;
  EXPECT_NE(batch.find("range " + bake::kJobsRange.text()), std::string::npos) << batch;
  // Per-run options are not marked as per-node settings.
  for (const char* g : {"Input/output", "Selection", "Diagnostics", "Batch"})
    EXPECT_EQ(help_section(r.out, g).find("[per node]"), std::string::npos) << g;
}

TEST(CliUsage, BakeHelpShowsEverySettingInItsGroupWithDefaultRangeAndMark) {
  const RunResult r = pinnbake("bake --help");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const bake::NodeSettings defaults;
  for (const bake::SettingSpec& s : bake::setting_specs()) {
    SCOPED_TRACE(s.name);
    const std::string section = help_section(r.out, s.group);
    const auto at = section.find("  --" + s.name + " ");
    ASSERT_NE(at, std::string::npos) << section;
    // The option's text runs to the next option of the section (CLI11 may wrap a long name).
    const auto next = section.find("\n  --", at + 1);
    const std::string entry = section.substr(at, next == std::string::npos ? std::string::npos : next - at);
    EXPECT_NE(entry.find("(default " + s.show(defaults)), std::string::npos) << entry;
    if (s.range) {
      EXPECT_NE(entry.find(", range " + s.range->text() + ")"), std::string::npos) << entry;
    }
    EXPECT_NE(entry.find("[per node]"), std::string::npos) << entry;
  }
  EXPECT_NE(r.out.find("Options marked [per node] are settings"), std::string::npos);
}

// The range in an error is the range the help and docs/cli.md show.
TEST(CliUsage, OutOfRangeValuesQuoteTheRangeTheHelpShows) {
  TempDir dir;
  const std::string in = quote(testdata("spring_keys5.gltf").string()), out = quote((dir / "o.glb").string());
  RunResult r = pinnbake("bake -q " + in + " -o " + out + " --tolerance 0");
  EXPECT_EQ(r.exit_code, kUsage);
  EXPECT_EQ(r.err, "pinnbake: error: --tolerance: 0 is out of range (0, 1e12]\n");
  r = pinnbake("bake -q " + in + " -o " + out + " --jobs 999");
  EXPECT_EQ(r.exit_code, kUsage);
  EXPECT_NE(r.err.find("--jobs: 999 is out of range " + bake::kJobsRange.text()), std::string::npos) << r.err;
  EXPECT_TRUE(one_line(r.err)) << r.err;
}

// demo.gltf baked once (not quiet) with plots and rendered to PNG, shared by the tests below.
class DemoOutputs : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir;
    bake_ = new RunResult(pinnbake("bake --jobs 2 " + quote(testdata("demo.gltf").string()) + " -o " +
                                   quote((*dir_ / "demo.glb").string()) + " --plots " + quote((*dir_ / "plots").string())));
    png_ = new RunResult(pinnbake("diag " + quote(exr().string()) + " --png " + quote(png_dir().string())));
  }
  static void TearDownTestSuite() {
    delete bake_;
    delete png_;
    delete dir_;
  }
  void SetUp() override { ASSERT_EQ(bake_->exit_code, 0) << bake_->err; }
  static fs::path exr() { return *dir_ / "demo.loss.exr"; }
  static fs::path png_dir() { return *dir_ / "png"; }
  static TempDir* dir_;
  static RunResult *bake_, *png_;
};
TempDir* DemoOutputs::dir_ = nullptr;
RunResult* DemoOutputs::bake_ = nullptr;
RunResult* DemoOutputs::png_ = nullptr;

std::set<std::string> wrote_lines(const std::string& err) {
  std::set<std::string> paths;
  std::istringstream lines(err);
  for (std::string line; std::getline(lines, line);)
    if (line.rfind("  wrote ", 0) == 0) paths.insert(line.substr(8));
  return paths;
}

std::set<std::string> files_under(const fs::path& dir) {
  std::set<std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) files.insert(e.path().string());
  return files;
}

TEST_F(DemoOutputs, BakeAndDiagPrintEveryPathTheyWrote) {
  ASSERT_EQ(png_->exit_code, 0) << png_->err;
  std::set<std::string> printed = wrote_lines(bake_->err);
  EXPECT_EQ(printed.size(), 6u) << bake_->err;  // glb, exr, report, three plots
  for (const std::string& p : wrote_lines(png_->err)) printed.insert(p);
  EXPECT_EQ(printed, files_under(dir_->path));
}

TEST_F(DemoOutputs, DiagPngWritesADecodableWaterfallPerLayer) {
  ASSERT_EQ(png_->exit_code, 0) << png_->err;
  const std::vector<PanelRows> rows = check_pngs(exr(), png_dir(), "demo");
  ASSERT_EQ(rows.size(), 3u);
  // Spring's keys lie on a spring: the closed form answers it untrained, and its PNG says so (a note, no
  // waterfall of one row repeated). Bounce and Sway train: the loss over time changes from the first row
  // to the last, a waterfall of more than one row.
  EXPECT_EQ(rows[0].layer, "Spring");
  EXPECT_TRUE(rows[0].closed_form);
  for (int i : {1, 2}) {
    EXPECT_FALSE(rows[i].closed_form) << rows[i].layer;
    EXPECT_GT(rows[i].change, 10.0) << rows[i].layer;
    std::printf("  observed %s: first and last waterfall rows differ by %.1f of 255 on average\n", rows[i].layer.c_str(), rows[i].change);
  }
}

TEST_F(DemoOutputs, DiagOnNonExrOrTruncatedExrIsExitTwoNamingTheFile) {
  const std::string exr_bytes = slurp(exr());
  const fs::path text = dir_->path / "notes.exr", cut = dir_->path / "cut.exr";
  spit(text, "not an image\n");
  for (const auto& [file, bytes] : std::vector<std::pair<fs::path, std::string>>{
           {text, "not an image\n"}, {cut, exr_bytes.substr(0, 200)}, {cut, exr_bytes.substr(0, exr_bytes.size() / 2)}}) {
    spit(file, bytes);
    for (const std::string& extra : {std::string(), std::string(" --png ") + quote((dir_->path / "cutpng").string())}) {
      const RunResult r = pinnbake("diag " + quote(file.string()) + extra);
      EXPECT_EQ(r.exit_code, kBadInput) << r.err;
      EXPECT_TRUE(one_line(r.err)) << r.err;
      EXPECT_EQ(r.err.rfind("pinnbake: error: " + file.string() + ": ", 0), 0u) << r.err;
      EXPECT_EQ(r.err.find("(string)"), std::string::npos) << r.err;
    }
  }
  EXPECT_FALSE(fs::exists(dir_->path / "cutpng"));
  const RunResult glb = pinnbake("diag " + quote((dir_->path / "demo.glb").string()));
  EXPECT_EQ(glb.exit_code, kBadInput);
  EXPECT_NE(glb.err.find("not an OpenEXR file"), std::string::npos) << glb.err;
}

}  // namespace
}  // namespace pinnbake::test::cli
