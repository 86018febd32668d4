#include "diag/png.h"

#include <gtest/gtest.h>
#include <png.h>

#include <cmath>
#include <set>

#include "core/error.h"
#include "test_util.h"

namespace pinnbake::diag {
namespace {

using namespace png_layout;
using Rgb = std::array<unsigned char, 3>;

// Decoded with libpng's reader (the renderer only calls its writer).
struct Image {
  int width = 0, height = 0;
  std::vector<unsigned char> rgb;
  Rgb at(int x, int y) const {
    const std::size_t i = (static_cast<std::size_t>(y) * width + x) * 3;
    return {rgb[i], rgb[i + 1], rgb[i + 2]};
  }
};
Image decode(const std::string& bytes) {
  png_image image{};
  image.version = PNG_IMAGE_VERSION;
  Image out;
  if (!png_image_begin_read_from_memory(&image, bytes.data(), bytes.size())) {
    ADD_FAILURE() << "not a PNG: " << image.message;
    return out;
  }
  image.format = PNG_FORMAT_RGB;
  out.width = static_cast<int>(image.width);
  out.height = static_cast<int>(image.height);
  out.rgb.resize(PNG_IMAGE_SIZE(image));
  EXPECT_TRUE(png_image_finish_read(&image, nullptr, out.rgb.data(), 0, nullptr)) << image.message;
  return out;
}

// Two time columns, two rows (iteration 0 on top, 100 below); term "a" is 1e-6 everywhere except the
// top-right cell, 1e-2: the colour scale spans exactly the decades 1e-6 .. 1e-2.
LayerLosses two_by_two(std::vector<std::string> terms) {
  LayerLosses l;
  l.layer = "Mass";
  l.name = "Mass";
  l.node = 3;
  l.rows = 2;
  l.columns = 2;
  l.iterations = {0, 100};
  l.times = {0.0, 1.5};
  for (const std::string& t : terms) l.terms.push_back({t, {1e-6f, 1e-2f, 1e-6f, 1e-6f}, {1e-3f, 1e-5f}});
  return l;
}

// Pixel (x, y) inside panel `panel`'s plot area, in plot coordinates.
Rgb plot_pixel(const Image& im, int panel, int x, int y) {
  return im.at(kPlotLeft + x, kTitleHeight + panel * kPanelHeight + kPlotTop + y);
}

TEST(Viridis, EndsAndMiddleAreMatplotlibsAndInputsClamp) {
  EXPECT_EQ(viridis(0), (Rgb{68, 1, 84}));
  EXPECT_EQ(viridis(0.5), (Rgb{33, 145, 140}));
  EXPECT_EQ(viridis(1), (Rgb{253, 231, 37}));
  EXPECT_EQ(viridis(-3), viridis(0));
  EXPECT_EQ(viridis(7), viridis(1));
  EXPECT_EQ(viridis(std::nan("")), viridis(0));
}

TEST(WaterfallPng, SizeFollowsTheTermCount) {
  for (int n : {1, 3, 6}) {
    std::vector<std::string> names;
    for (int i = 0; i < n; ++i) names.push_back("term" + std::to_string(i));
    const Image im = decode(waterfall_png(two_by_two(names)));
    EXPECT_EQ(im.width, kPngWidth);
    EXPECT_EQ(im.height, kTitleHeight + (n + 1) * kPanelHeight) << n;
  }
}

TEST(WaterfallPng, LogScaleTimeAcrossTrainingDown) {
  const Image im = decode(waterfall_png(two_by_two({"a"})));
  const int right = kPlotWidth - 10, bottom = kPlotHeight - 10;
  EXPECT_EQ(plot_pixel(im, 0, 10, 10), viridis(0));        // row 0, t = 0: 1e-6, the bottom decade
  EXPECT_EQ(plot_pixel(im, 0, right, 10), viridis(1));     // row 0, t = 1.5: 1e-2, the top decade
  EXPECT_EQ(plot_pixel(im, 0, right, bottom), viridis(0)); // row 1 (later): 1e-6
  // Colour bar: top decade at the top.
  const int bar = kPlotLeft + kPlotWidth + 12 + 7;
  EXPECT_EQ(im.at(bar, kTitleHeight + kPlotTop), viridis(1));
  EXPECT_EQ(im.at(bar, kTitleHeight + kPlotTop + kPlotHeight - 1), viridis(0));
}

TEST(WaterfallPng, HasTextAxesAndIsNotOneColour) {
  const Image im = decode(waterfall_png(two_by_two({"a", "b"})));
  std::set<Rgb> colours;
  for (int y = 0; y < im.height; ++y)
    for (int x = 0; x < im.width; ++x) colours.insert(im.at(x, y));
  EXPECT_GE(colours.size(), 50u);  // the colour bar alone has a gradient of 160 rows
  // Labels: ink somewhere in the left margin next to each panel (the iteration ticks).
  for (int panel = 0; panel < 3; ++panel) {
    bool ink = false;
    for (int y = 0; y < kPlotHeight && !ink; ++y)
      for (int x = 0; x < kPlotLeft - 8 && !ink; ++x)
        ink = im.at(x, kTitleHeight + panel * kPanelHeight + kPlotTop + y) != Rgb{255, 255, 255};
    EXPECT_TRUE(ink) << "panel " << panel;
  }
}

TEST(WaterfallPng, AllZeroTermIsTheBottomColourNotAnError) {
  LayerLosses l = two_by_two({"keys"});
  for (float& v : l.terms[0].waterfall) v = 0;
  for (float& v : l.terms[0].history) v = 0;
  const Image im = decode(waterfall_png(l));
  EXPECT_EQ(plot_pixel(im, 0, 10, 10), viridis(0));
}

TEST(WaterfallPng, InconsistentGridIsAnInternalError) {
  LayerLosses l = two_by_two({"a"});
  l.terms[0].waterfall.pop_back();
  test::error_message([&] { waterfall_png(l); }, Exit::internal);
  l = two_by_two({"a"});
  l.times.push_back(3);
  test::error_message([&] { waterfall_png(l); }, Exit::internal);
}

}  // namespace
}  // namespace pinnbake::diag
