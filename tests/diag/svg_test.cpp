#include "diag/svg.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <limits>
#include <regex>
#include <sstream>

#include "test_util.h"

namespace pinnbake::diag {
namespace {

constexpr double kPi = 3.14159265358979323846;

// A small independent well-formedness check: prolog, root element with the SVG namespace,
// balanced and properly nested tags.
::testing::AssertionResult well_formed(const std::string& s) {
  if (s.rfind("<?xml", 0) != 0 && s.rfind("<svg", 0) != 0) return ::testing::AssertionFailure() << "bad start";
  if (s.find("<svg xmlns=\"http://www.w3.org/2000/svg\"") == std::string::npos)
    return ::testing::AssertionFailure() << "no SVG xmlns";
  std::vector<std::string> stack;
  int roots = 0;
  for (std::size_t i = s.find('<'); i != std::string::npos; i = s.find('<', i + 1)) {
    const std::size_t end = s.find('>', i);
    if (end == std::string::npos) return ::testing::AssertionFailure() << "unterminated tag at " << i;
    const std::string tag = s.substr(i + 1, end - i - 1);
    if (tag.empty()) return ::testing::AssertionFailure() << "empty tag";
    if (tag[0] == '?' || tag[0] == '!') continue;
    if (tag[0] == '/') {
      const std::string name = tag.substr(1);
      if (stack.empty() || stack.back() != name)
        return ::testing::AssertionFailure() << "</" << name << "> closes " << (stack.empty() ? "nothing" : stack.back());
      stack.pop_back();
      continue;
    }
    const std::string name = tag.substr(0, tag.find_first_of(" \t\n/"));
    if (stack.empty()) ++roots;
    if (tag.back() != '/') stack.push_back(name);
  }
  if (!stack.empty()) return ::testing::AssertionFailure() << "unclosed <" << stack.back() << ">";
  if (roots != 1) return ::testing::AssertionFailure() << roots << " root elements";
  return ::testing::AssertionSuccess();
}

// libxml2, when installed, as a second opinion.
void expect_xmllint_ok(const std::string& svg) {
  if (test::run("command -v xmllint").exit_code != 0) return;
  test::TempDir dir;
  const std::string path = (dir / "plot.svg").string();
  { std::ofstream(path, std::ios::binary) << svg; }
  const test::RunResult r = test::run("xmllint --noout " + test::quote(path));
  EXPECT_EQ(r.exit_code, 0) << r.err;
}

int count(const std::string& s, const std::string& what) {
  int n = 0;
  for (std::size_t i = s.find(what); i != std::string::npos; i = s.find(what, i + 1)) ++n;
  return n;
}

bool has_nonfinite_text(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s.find("nan") != std::string::npos || s.find("inf") != std::string::npos;
}

struct Seg {
  double x1, y1, x2, y2;
  std::string color;
};
std::vector<Seg> segments(const std::string& s) {
  static const std::regex re(
      "<line class=\"seg\" x1=\"([-0-9.]+)\" y1=\"([-0-9.]+)\" x2=\"([-0-9.]+)\" y2=\"([-0-9.]+)\" "
      "stroke=\"(#[0-9a-f]{6})\"");
  std::vector<Seg> out;
  for (auto it = std::sregex_iterator(s.begin(), s.end(), re); it != std::sregex_iterator(); ++it)
    out.push_back({std::stod((*it)[1]), std::stod((*it)[2]), std::stod((*it)[3]), std::stod((*it)[4]), (*it)[5]});
  return out;
}

struct Extent {
  double w, h;
};
Extent extent(const std::vector<Seg>& segs) {
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  for (const Seg& g : segs) {
    x0 = std::min({x0, g.x1, g.x2});
    x1 = std::max({x1, g.x1, g.x2});
    y0 = std::min({y0, g.y1, g.y2});
    y1 = std::max({y1, g.y1, g.y2});
  }
  return {x1 - x0, y1 - y0};
}

PlotData helix(int n, int nkeys) {
  PlotData d;
  d.title = "Cube";
  d.subtitle = "spring exact  w=1.00 rad/s  max key miss 0";
  for (int i = 0; i < n; ++i) {
    const double t = 2.0 * i / (n - 1);
    d.times.push_back(t);
    d.baked.push_back({std::cos(t), std::sin(t), 0.2 * t});
    d.original.push_back({std::cos(t) * 1.05, std::sin(t) * 1.05, 0.2 * t});
  }
  for (int k = 0; k < nkeys; ++k) d.keys.push_back(d.baked[static_cast<std::size_t>(k * (n - 1) / (nkeys - 1))]);
  return d;
}

int channel_distance(const std::string& a, unsigned b) {
  const unsigned v = static_cast<unsigned>(std::stoul(a.substr(1), nullptr, 16));
  int d = 0;
  for (int s = 0; s <= 16; s += 8) d = std::max(d, std::abs(static_cast<int>((v >> s) & 255) - static_cast<int>((b >> s) & 255)));
  return d;
}

TEST(PlotSvg, KeysSegmentsAndOriginal) {
  const PlotData d = helix(50, 4);
  const std::string svg = plot_svg(d);
  EXPECT_TRUE(well_formed(svg));
  expect_xmllint_ok(svg);
  EXPECT_EQ(count(svg, "<circle class=\"key\""), 4);
  EXPECT_EQ(count(svg, "<circle"), 4);
  EXPECT_EQ(count(svg, "fill=\"#d62728\""), 4);  // red
  EXPECT_EQ(segments(svg).size(), 49u);
  EXPECT_EQ(count(svg, "<line class=\"seg\""), 49);
  EXPECT_EQ(count(svg, "<polyline class=\"original\""), 1);
  EXPECT_NE(svg.find("stroke-dasharray"), std::string::npos);
  EXPECT_NE(svg.find(">Cube</text>"), std::string::npos);
  EXPECT_NE(svg.find(d.subtitle), std::string::npos);
  EXPECT_FALSE(has_nonfinite_text(svg));
  EXPECT_EQ(svg.find("http://", svg.find("xmlns=\"http://www.w3.org/2000/svg\"") + 10), std::string::npos)
      << "external reference";
  // Colored by time along viridis: dark purple first, yellow last (matplotlib's endpoints).
  const auto segs = segments(svg);
  EXPECT_LE(channel_distance(segs.front().color, 0x440154), 8) << segs.front().color;
  EXPECT_LE(channel_distance(segs.back().color, 0xfde725), 8) << segs.back().color;
  // Colorbar labels: the time range.
  EXPECT_NE(svg.find(">0.000 s<"), std::string::npos);
  EXPECT_NE(svg.find(">2.000 s<"), std::string::npos);
}

// The path drawn is the baked path itself under one drawing map: for a straight motion at constant speed
// the segments join end to end, lie on one line and are equally long. Fails if a segment is drawn from
// the wrong sample (an off-by-one in the loop) or the two axes are scaled differently along the path.
TEST(PlotSvg, StraightMotionDrawsEqualCollinearJoinedSegments) {
  PlotData d;
  d.title = "Line";
  for (int i = 0; i <= 10; ++i) {
    const double t = 0.1 * i;
    d.times.push_back(t);
    d.baked.push_back({1 + 2 * t, -1 + t, 0.5});
    d.original.push_back(d.baked.back());
  }
  d.keys = {d.baked.front(), d.baked.back()};
  const std::vector<Seg> s = segments(plot_svg(d));
  ASSERT_EQ(s.size(), 10u);
  const double dx = s[0].x2 - s[0].x1, dy = s[0].y2 - s[0].y1, len = std::hypot(dx, dy);
  ASSERT_GT(len, 1.0);  // pixels: the path spans the plot
  constexpr double kPixel = 0.05;  // the SVG's coordinates are written to 0.01 px
  for (std::size_t i = 0; i < s.size(); ++i) {
    SCOPED_TRACE(i);
    EXPECT_NEAR(std::hypot(s[i].x2 - s[i].x1, s[i].y2 - s[i].y1), len, kPixel);
    EXPECT_NEAR((s[i].x2 - s[0].x1) * dy - (s[i].y2 - s[0].y1) * dx, 0.0, kPixel * len);  // on the first's line
    if (i > 0) {
      EXPECT_NEAR(s[i].x1, s[i - 1].x2, 1e-9);
      EXPECT_NEAR(s[i].y1, s[i - 1].y2, 1e-9);
    }
  }
}

TEST(PlotSvg, EscapesTitle) {
  PlotData d = helix(5, 2);
  d.title = "A<&>\"'B";
  d.subtitle = "x < y & z";
  const std::string svg = plot_svg(d);
  EXPECT_TRUE(well_formed(svg));
  expect_xmllint_ok(svg);
  EXPECT_NE(svg.find("A&lt;&amp;&gt;&quot;&apos;B"), std::string::npos);
  EXPECT_EQ(svg.find("A<&"), std::string::npos);
  EXPECT_NE(svg.find("x &lt; y &amp; z"), std::string::npos);
}

TEST(PlotSvg, DegenerateInputsStayValid) {
  PlotData one;
  one.title = "one";
  one.times = {0.5};
  one.baked = {{1, 2, 3}};
  one.original = {{1, 2, 3}};
  one.keys = {{1, 2, 3}};

  PlotData constant;
  constant.title = "constant";
  for (int i = 0; i < 10; ++i) {
    constant.times.push_back(0.1 * i);
    constant.baked.push_back({4, 5, 6});
    constant.original.push_back({4, 5, 6});
  }
  constant.keys = {{4, 5, 6}, {4, 5, 6}};

  PlotData empty;
  empty.title = "empty";

  PlotData with_nan = helix(20, 2);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  with_nan.baked[5] = {nan, 0, 0};
  with_nan.original[7] = {0, std::numeric_limits<double>::infinity(), 0};
  with_nan.keys.push_back({nan, nan, nan});
  with_nan.times[10] = nan;

  for (const PlotData* d : {&one, &constant, &empty, &with_nan}) {
    const std::string svg = plot_svg(*d);
    EXPECT_TRUE(well_formed(svg)) << d->title;
    expect_xmllint_ok(svg);
    EXPECT_FALSE(has_nonfinite_text(svg)) << d->title;
  }
  EXPECT_EQ(segments(plot_svg(one)).size(), 0u);
  EXPECT_EQ(count(plot_svg(one), "<circle class=\"key\""), 1);
  EXPECT_EQ(segments(plot_svg(constant)).size(), 9u);
  EXPECT_EQ(count(plot_svg(constant), "<circle class=\"key\""), 2);
  EXPECT_EQ(segments(plot_svg(with_nan)).size(), 17u);  // 19 minus the two touching sample 5
  EXPECT_EQ(count(plot_svg(with_nan), "<circle class=\"key\""), 2);
  EXPECT_EQ(count(plot_svg(with_nan), "<polyline class=\"original\""), 2);  // broken at sample 7
}

TEST(PlotSvg, LineAlongZIsSpreadAlongOneAxis) {
  // Straight motion along z at fixed x, y: a plain x-y view would collapse it to a point.
  PlotData d;
  d.title = "z line";
  for (int i = 0; i < 30; ++i) {
    d.times.push_back(i / 29.0);
    d.baked.push_back({1, 2, 3.0 * i / 29.0});
  }
  const Extent e = extent(segments(plot_svg(d)));
  EXPECT_GT(e.w, 300);
  EXPECT_LT(e.h, 0.02);
}

TEST(PlotSvg, EllipseInXzPlaneKeepsEqualAspect) {
  // Semi-axes 2 (along x) and 1 (along z), no y motion: the plane of motion is x-z, and an equal
  // aspect shows the 2:1 ratio on screen.
  PlotData d;
  d.title = "ellipse";
  const int n = 401;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * kPi * i / (n - 1);
    d.times.push_back(a);
    d.baked.push_back({2 * std::cos(a), 0.5, std::sin(a)});
  }
  const Extent e = extent(segments(plot_svg(d)));
  ASSERT_GT(e.h, 100);
  EXPECT_NEAR(e.w / e.h, 2.0, 0.01);

  // Tilted out of every world plane (rotated 45 degrees about x): still a 2:1 ellipse on screen.
  for (auto& p : d.baked) {
    const double y = p[1], z = p[2];
    p = {p[0], (y - z) / std::sqrt(2.0), (y + z) / std::sqrt(2.0)};
  }
  const Extent t = extent(segments(plot_svg(d)));
  EXPECT_NEAR(t.w / t.h, 2.0, 0.01);
}

// The polylines of class `cls` ("baked x", ...) as (time, value) pairs, read back from their points.
std::vector<std::vector<std::pair<double, double>>> series(const std::string& s, const std::string& cls) {
  const std::regex re("<polyline class=\"" + cls + "\" points=\"([^\"]*)\"");
  std::vector<std::vector<std::pair<double, double>>> out;
  for (auto it = std::sregex_iterator(s.begin(), s.end(), re); it != std::sregex_iterator(); ++it) {
    out.emplace_back();
    std::istringstream in((*it)[1].str());
    std::string pair;
    while (in >> pair) {
      const std::size_t comma = pair.find(',');
      out.back().emplace_back(std::stod(pair.substr(0, comma)), std::stod(pair.substr(comma + 1)));
    }
  }
  return out;
}

// Rotation plots: each axis against time, the curves' points the data to 9 digits, keys per axis, a
// non-finite value breaking its line only.
TEST(TimePlotSvg, EachAxisAgainstTimeInDataUnits) {
  PlotData d;
  d.title = "Arm";
  constexpr int kN = 41;
  for (int i = 0; i < kN; ++i) {
    const double t = 0.05 * i;
    d.times.push_back(t);
    d.baked.push_back({std::sin(3 * t), 0.5 * std::cos(3 * t), -0.25 * t});
    d.original.push_back({std::sin(3 * t) + 0.01, 0.5 * std::cos(3 * t), -0.25 * t});
  }
  for (int k = 0; k < kN; k += 10) {
    d.key_times.push_back(d.times[static_cast<std::size_t>(k)]);
    d.keys.push_back(d.baked[static_cast<std::size_t>(k)]);
  }
  d.baked[20][1] = NAN;
  const std::string svg = time_plot_svg(d, "rotation vector (rad)");
  EXPECT_TRUE(well_formed(svg));
  expect_xmllint_ok(svg);
  EXPECT_FALSE(has_nonfinite_text(svg));
  EXPECT_NE(svg.find("rotation vector (rad)"), std::string::npos);
  EXPECT_NE(svg.find("time (s)"), std::string::npos);
  const char* names[3] = {"x", "y", "z"};
  for (int j = 0; j < 3; ++j) {
    SCOPED_TRACE(names[j]);
    const auto baked = series(svg, std::string("baked ") + names[j]);
    ASSERT_EQ(baked.size(), j == 1 ? 2u : 1u);  // y broken at the NaN
    std::size_t i = 0;
    for (const auto& line : baked)
      for (const auto& [t, v] : line) {
        if (j == 1 && i == 20) ++i;
        ASSERT_LT(i, d.times.size());
        EXPECT_NEAR(t, d.times[i], 1e-9);
        EXPECT_NEAR(v, d.baked[i][static_cast<std::size_t>(j)], 1e-9);
        ++i;
      }
    EXPECT_EQ(i, d.times.size());
    ASSERT_EQ(series(svg, std::string("original ") + names[j]).size(), 1u);
    EXPECT_EQ(count(svg, std::string("class=\"key ") + names[j] + "\""), 5);
  }
}

TEST(TimePlotSvg, EmptyAndConstantDataStillDraw) {
  PlotData d;
  d.times = {0, 1};
  d.baked = {{0.5, 0.5, 0.5}, {0.5, 0.5, 0.5}};
  for (const PlotData& p : {PlotData{}, d}) {
    const std::string svg = time_plot_svg(p, "rad");
    EXPECT_TRUE(well_formed(svg));
    EXPECT_FALSE(has_nonfinite_text(svg));
  }
}

// The page (diag/html.h) escapes with it too: every markup character, forbidden controls, bad UTF-8.
TEST(XmlEscape, MarkupControlsAndInvalidUtf8) {
  EXPECT_EQ(xml_escape("a<b>&\"c'"), "a&lt;b&gt;&amp;&quot;c&apos;");
  EXPECT_EQ(xml_escape(std::string("x\x01y\tz", 5)), "xy\tz");
  EXPECT_EQ(xml_escape("\xC3\xA9\xFF"), "\xC3\xA9\xEF\xBF\xBD");  // e-acute kept, 0xFF replaced
}

// Each cell carries its own value; the colours span viridis from the smallest value (dark purple,
// viridis(0) = #440154) to the largest (yellow, viridis(1) = #fde725); a NaN is a grey "n/a" cell.
TEST(HeatmapSvg, CellsCarryValuesAndColourEnds) {
  HeatMap m;
  m.title = "weights <grid>";
  m.rows = {"a", "b"};
  m.columns = {"x", "y", "z"};
  m.values = {-3, 0, 1.5, std::numeric_limits<double>::quiet_NaN(), 2, 5};
  m.value_label = "log10 error";
  const std::string svg = heatmap_svg(m);
  EXPECT_TRUE(well_formed(svg));
  EXPECT_NE(svg.find("weights &lt;grid&gt;"), std::string::npos);
  const std::regex cell("<rect class=\"cell\" data-row=\"(\\d+)\" data-col=\"(\\d+)\" data-value=\"([^\"]+)\"[^>]*fill=\"(#[0-9a-f]{6})\"");
  std::vector<std::string> values, fills;
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), cell); it != std::sregex_iterator(); ++it) {
    const std::size_t r = std::stoul((*it)[1]), c = std::stoul((*it)[2]);
    EXPECT_EQ(r * 3 + c, values.size());  // row-major order
    values.push_back((*it)[3]);
    fills.push_back((*it)[4]);
  }
  ASSERT_EQ(values.size(), 6u);
  EXPECT_EQ(values[0], "-3");
  EXPECT_EQ(values[2], "1.5");
  EXPECT_EQ(values[3], "nan");
  EXPECT_EQ(values[5], "5");
  EXPECT_EQ(fills[0], "#440154");  // smallest
  EXPECT_EQ(fills[5], "#fde725");  // largest
  EXPECT_EQ(fills[3], "#d0d0d0");  // no value
  EXPECT_NE(svg.find(">n/a</text>"), std::string::npos);
}

TEST(HeatmapSvg, ShapeMismatchThrowsAndEmptyDraws) {
  HeatMap m;
  m.rows = {"a"};
  m.columns = {"x", "y"};
  m.values = {1};
  EXPECT_THROW(heatmap_svg(m), std::invalid_argument);
  m.values = {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN()};
  EXPECT_TRUE(well_formed(heatmap_svg(m)));
  EXPECT_TRUE(well_formed(heatmap_svg(HeatMap{})));
}

}  // namespace
}  // namespace pinnbake::diag
