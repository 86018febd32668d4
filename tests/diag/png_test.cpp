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

// A fit solved in closed form trained nothing: its PNG is the title and a note saying so with the final
// loss, not a waterfall of one row repeated (nor a colour bar): no pixel of viridis' ends, the note's box
// with ink on it, and a shorter image. Files without a solver attribute tell it by their rows, all at
// iteration 0. Drawing the panels whatever the solver fails the height and colour checks.
TEST(WaterfallPng, ClosedFormFitIsANoteNotAWaterfall) {
  LayerLosses l = two_by_two({"keys", "momentum", "total"});
  l.iterations = {0, 0};
  l.solver = "closed-form";
  for (const std::string solver : {"closed-form", ""}) {
    SCOPED_TRACE(solver);
    l.solver = solver;
    const Image im = decode(waterfall_png(l));
    EXPECT_EQ(im.width, kPngWidth);
    EXPECT_EQ(im.height, png_closed_form_height(3));
    EXPECT_LT(im.height, png_height(3) / 4);
    int ink = 0, box = 0;
    for (int y = 0; y < im.height; ++y)
      for (int x = 0; x < im.width; ++x) {
        const Rgb c = im.at(x, y);
        EXPECT_NE(c, viridis(0));
        EXPECT_NE(c, viridis(1));
        if (y >= kTitleHeight) box += c == Rgb{233, 236, 239}, ink += c == Rgb{40, 40, 40};
      }
    EXPECT_GT(box, 1000);  // the note's box
    EXPECT_GT(ink, 200);   // its two lines of text: "closed form: no training", the final loss
  }
  // A trained fit keeps its panels.
  l.solver = "trained";
  l.iterations = {0, 100};
  EXPECT_EQ(decode(waterfall_png(l)).height, png_height(3));
}

// Labels are drawn in a font with lower case: a name in lower case is not drawn as its upper case (the
// old 3x5 font drew both alike), and a capital is 7 strokes of 2 pixels tall.
TEST(WaterfallPng, LabelsHaveLowerCase) {
  LayerLosses lower = two_by_two({"a"}), upper = lower;
  lower.name = "spring", upper.name = "SPRING";
  const Image a = decode(waterfall_png(lower)), b = decode(waterfall_png(upper));
  int differ = 0, top = kTitleHeight, bottom = 0;
  for (int y = 0; y < kTitleHeight; ++y)
    for (int x = 0; x < 70; ++x) {  // "SPRING" and "spring", not the layer that follows
      differ += a.at(x, y) != b.at(x, y);
      if (b.at(x, y) != Rgb{255, 255, 255}) top = std::min(top, y), bottom = std::max(bottom, y);
    }
  EXPECT_GT(differ, 50);
  EXPECT_EQ(bottom - top + 1, 14);  // "SPRING": capitals only, no descender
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
