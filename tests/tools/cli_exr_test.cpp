// Every testdata bake's diagnostics EXR through readers independent of pinnbake's (OpenEXRCore): OpenEXR's
// C++ library and Debian's exrinfo. One part per fitted unit, named as the report's layer, with the
// channels docs/exr.md lists for its model, the unit's attributes as the report has them, and each
// history's last row the fit's final loss.
#include <ImfChannelList.h>
#include <ImfFloatVectorAttribute.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputPart.h>
#include <ImfIntAttribute.h>
#include <ImfMultiPartInputFile.h>
#include <ImfStringAttribute.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <set>

#include "cli_util.h"

namespace pinnbake::test::cli {
namespace {

// The history channel's own last row (one column) of the part.
float last_history(Imf::MultiPartInputFile& f, int part, const std::string& term, int row) {
  Imf::InputPart in(f, part);
  const Imath::Box2i dw = in.header().dataWindow();
  const std::size_t w = static_cast<std::size_t>(dw.max.x - dw.min.x + 1);
  std::vector<float> line(w);
  Imf::FrameBuffer fb;
  // The slice's origin is (0, 0): rows other than `row` are never written.
  fb.insert("history." + term, Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(line.data()) - static_cast<std::ptrdiff_t>(row * w * sizeof(float)),
                                          sizeof(float), w * sizeof(float)));
  in.setFrameBuffer(fb);
  in.readPixels(row, row);
  return line[0];
}

bool have_exrinfo() {
  if (run("command -v exrinfo").exit_code == 0) return true;
  const char* ci = std::getenv("CI");
  if (ci && std::string(ci) == "true") ADD_FAILURE() << "exrinfo missing in CI (cmake/setup.sh installs openexr)";
  else std::printf("exrinfo missing: install Debian's openexr (cmake/setup.sh); its check skipped\n");
  return false;
}

TEST(CliExr, EveryTestdataBakesExrOpensWithOpenExrsOwnToolsAsDocumented) {
  TempDir dir;
  const bool exrinfo = have_exrinfo();
  int files = 0;
  for (const auto& e : fs::directory_iterator(testdata(""))) {
    const std::string ext = e.path().extension().string();
    if (ext != ".gltf" && ext != ".glb") continue;
    const std::string stem = e.path().stem().string();
    SCOPED_TRACE(stem);
    const bool rope = stem == "chain" || stem == "rope_chain";  // the rope's channels too
    const fs::path out = dir / (stem + ".glb");
    const RunResult r = bake(quote(e.path().string()) + " -o " + quote(out.string()) + (rope ? " --method rope" : ""));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const fs::path exr = dir / (stem + ".loss.exr");
    const nlohmann::json report = read_json(dir / (stem + ".report.json"));
    std::vector<nlohmann::json> units;  // the report's nodes with a layer, in order
    for (const auto& n : report["files"][0]["nodes"])
      if (n.contains("layer") && n["layer"].is_string() && !n["layer"].get<std::string>().empty()) units.push_back(n);
    if (!fs::exists(exr)) {
      EXPECT_TRUE(units.empty());  // nothing fitted with diagnostics (a resample-only file)
      continue;
    }
    ++files;
    Imf::MultiPartInputFile f(exr.string().c_str());
    ASSERT_EQ(f.parts(), static_cast<int>(units.size()));
    EXPECT_EQ(f.header(0).typedAttribute<Imf::IntAttribute>("pinnbakeUnits").value(), static_cast<int>(units.size()));
    EXPECT_EQ(f.header(0).typedAttribute<Imf::StringAttribute>("pinnbakeInput").value(), e.path().filename().string());
    std::string listed;
    if (exrinfo) {
      const RunResult info = run("exrinfo " + quote(exr.string()));
      EXPECT_EQ(info.exit_code, 0) << info.err;
      listed = info.out;
    }
    for (int p = 0; p < f.parts(); ++p) {
      const nlohmann::json& n = units[static_cast<std::size_t>(p)];
      const Imf::Header& h = f.header(p);
      const std::string model = n["model"];
      SCOPED_TRACE(h.name());
      EXPECT_EQ(h.name(), n["layer"].get<std::string>());
      if (exrinfo) {
        EXPECT_NE(listed.find(": " + h.name() + "\n"), std::string::npos) << listed;
      }
      EXPECT_EQ(h.compression(), Imf::ZIP_COMPRESSION);
      EXPECT_EQ(h.typedAttribute<Imf::IntAttribute>("pinnbakeNode").value(), n["node"].get<int>());
      EXPECT_EQ(h.typedAttribute<Imf::StringAttribute>("pinnbakeModel").value(), model);
      EXPECT_EQ(h.typedAttribute<Imf::StringAttribute>("pinnbakeStatus").value(), n["status"].get<std::string>());
      std::set<std::string> channels, want;
      for (auto c = h.channels().begin(); c != h.channels().end(); ++c) {
        EXPECT_EQ(c.channel().type, Imf::FLOAT) << c.name();
        channels.insert(c.name());
      }
      const std::vector<float> iterations = h.typedAttribute<Imf::FloatVectorAttribute>("pinnbakeIterations").value();
      ASSERT_FALSE(iterations.empty());
      for (const auto& [term, value] : n["final_loss"].items()) {
        want.insert(term);
        want.insert("history." + term);
        // The fit's final loss is its waterfall's last row's.
        if (model == "spring") {
          EXPECT_EQ(last_history(f, p, term, static_cast<int>(iterations.size()) - 1), static_cast<float>(value.get<double>())) << term;
        }
      }
      if (model == "rope") {
        for (const char* t : {"tu.constitutive", "tu.keys", "tu.momentum"}) want.insert(t);
        const std::size_t u = h.typedAttribute<Imf::FloatVectorAttribute>("pinnbakeU").value().size();
        EXPECT_GT(u, 0u);
        EXPECT_LE(u, static_cast<std::size_t>(h.dataWindow().max.y + 1));
      }
      EXPECT_EQ(channels, want);
    }
  }
  EXPECT_GE(files, 10);
}

}  // namespace
}  // namespace pinnbake::test::cli
