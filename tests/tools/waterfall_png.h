// The waterfall PNGs of `pinnbake diag --png`, decoded with libpng (independently of pinnbake's encoder)
// and checked against the EXR they came from, read through OpenEXR itself. Shared by the demo's tests and
// README command 1's.
#pragma once

#include <ImfChannelList.h>
#include <ImfHeader.h>
#include <ImfMultiPartInputFile.h>
#include <gtest/gtest.h>
#include <png.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <set>
#include <string>
#include <vector>

#include "cli_util.h"
#include "diag/png.h"

namespace pinnbake::test::cli {

// The waterfall channels (the names without a '.') of the layer's part, read through OpenEXR itself.
inline std::vector<std::string> terms_of(const fs::path& exr, const std::string& layer) {
  Imf::MultiPartInputFile f(exr.string().c_str());
  std::vector<std::string> terms;
  for (int p = 0; p < f.parts(); ++p) {
    if (f.header(p).name() != layer) continue;
    for (auto c = f.header(p).channels().begin(); c != f.header(p).channels().end(); ++c)
      if (std::string(c.name()).find('.') == std::string::npos) terms.push_back(c.name());
  }
  return terms;
}

// Per layer of a bake's EXR, its PNG decoded: the size the layout gives, not one colour, and how the total
// panel's first (start of training) and last waterfall rows differ: the mean absolute difference of their
// pixels' luminance (0 to 255). A layer solved in closed form (diag --json's solver) has no waterfall: its
// PNG is the title and the note (png_closed_form_height), the note's box behind its first line.
struct PanelRows {
  std::string layer;
  double change = 0;
  bool closed_form = false;
};
inline std::vector<PanelRows> check_pngs(const fs::path& exr, const fs::path& png_dir, const std::string& stem) {
  std::vector<PanelRows> out;
  const nlohmann::json diag = nlohmann::json::parse(pinnbake("diag --json " + quote(exr.string())).out);
  for (const auto& node : diag["nodes"]) {
    const std::string layer = node["layer"];
    SCOPED_TRACE(layer);
    const std::string bytes = slurp(png_dir / (stem + ".loss." + layer + ".png"));
    png_image image{};
    image.version = PNG_IMAGE_VERSION;
    if (!png_image_begin_read_from_memory(&image, bytes.data(), bytes.size())) {
      ADD_FAILURE() << image.message;
      continue;
    }
    image.format = PNG_FORMAT_RGB;
    std::vector<unsigned char> rgb(PNG_IMAGE_SIZE(image));
    if (!png_image_finish_read(&image, nullptr, rgb.data(), 0, nullptr)) {
      ADD_FAILURE() << image.message;
      continue;
    }
    const std::vector<std::string> terms = terms_of(exr, layer);
    EXPECT_EQ(static_cast<int>(image.width), diag::png_layout::kPngWidth);
    if (node.value("solver", "") == "closed-form") {
      EXPECT_EQ(static_cast<int>(image.height), diag::png_closed_form_height(static_cast<int>(terms.size())));
      const std::size_t box = (static_cast<std::size_t>(diag::png_layout::kTitleHeight + 4) * image.width + 10) * 3;
      EXPECT_EQ((std::array<unsigned char, 3>{rgb[box], rgb[box + 1], rgb[box + 2]}), (std::array<unsigned char, 3>{233, 236, 239}));
      out.push_back({layer, 0, true});
      continue;
    }
    EXPECT_EQ(static_cast<int>(image.height), diag::png_height(static_cast<int>(terms.size())));
    std::set<std::array<unsigned char, 3>> colours;
    for (std::size_t i = 0; i + 2 < rgb.size(); i += 3) colours.insert({rgb[i], rgb[i + 1], rgb[i + 2]});
    EXPECT_GE(colours.size(), 50u);
    const auto total = std::find(terms.begin(), terms.end(), "total");
    if (total == terms.end()) {
      ADD_FAILURE() << "no total term";
      continue;
    }
    using namespace diag::png_layout;
    const int top = kTitleHeight + static_cast<int>(total - terms.begin()) * kPanelHeight + kPlotTop;
    auto luma = [&](int x, int y) {
      const std::size_t i = (static_cast<std::size_t>(y) * image.width + x) * 3;
      return 0.2126 * rgb[i] + 0.7152 * rgb[i + 1] + 0.0722 * rgb[i + 2];
    };
    double change = 0;
    for (int x = kPlotLeft; x < kPlotLeft + kPlotWidth; ++x) change += std::abs(luma(x, top) - luma(x, top + kPlotHeight - 1));
    out.push_back({layer, change / kPlotWidth});
  }
  return out;
}

}  // namespace pinnbake::test::cli
