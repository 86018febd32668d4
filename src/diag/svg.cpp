#include "diag/svg.h"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <optional>
#include <sstream>
#include <stdexcept>

#include "diag/colour.h"

namespace pinnbake::diag {

namespace {

// Canvas and plot area, pixels. The right margin holds the time colorbar.
constexpr double kWidth = 720, kHeight = 540;
constexpr double kLeft = 80, kRight = 620, kTop = 70, kBottom = 480;
constexpr double kBarX = 650, kBarW = 14, kBarTop = kTop + 20, kBarBottom = kBottom - 20;
// Fraction of the data extent added around it so dots on the border stay whole.
constexpr double kPad = 0.06;
// A total spread below this (relative to the positions' magnitude, scene units) is "no motion":
// PCA has no direction then, and the view falls back to x-y with kEmptySpan scene units of extent.
constexpr double kRelDegenerate = 1e-9;
constexpr double kEmptySpan = 1.0;
// Second principal variance below this fraction of the first: the motion is a line, and the second
// axis is chosen from the world axes rather than from numerical noise.
constexpr double kRelLine = 1e-12;
constexpr int kMaxTicks = 40;  // per axis, a guard for pathological ranges
// Strobe plots: the first frame's grey level and the last's (0-255).
constexpr double kStrobeLight = 210, kStrobeDark = 20;


using Vec3 = Eigen::Vector3d;

bool finite3(const std::array<double, 3>& p) {
  return std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]);
}

// Fixed-point, C-locale-independent enough for %f, and never "-0.00".
std::string num(double v, int decimals = 2) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  std::string s = buf;
  if (s[0] == '-' && s.find_first_not_of("-0.") == std::string::npos) s.erase(0, 1);
  return s;
}

std::string hex_color(unsigned rgb) {
  char buf[8];
  std::snprintf(buf, sizeof buf, "#%06x", rgb & 0xffffffu);
  return buf;
}

std::string viridis_hex(double t) {
  const std::array<unsigned char, 3> c = viridis(t);
  return hex_color(static_cast<unsigned>(c[0]) << 16 | static_cast<unsigned>(c[1]) << 8 | c[2]);
}

}  // namespace

std::string xml_escape(const std::string& s) {
  std::string out;
  for (std::size_t i = 0; i < s.size();) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c < 0x80) {
      switch (c) {
        case '&': out += "&amp;"; break;
        case '<': out += "&lt;"; break;
        case '>': out += "&gt;"; break;
        case '"': out += "&quot;"; break;
        case '\'': out += "&apos;"; break;
        default:
          if (c >= 0x20 || c == '\t' || c == '\n' || c == '\r') out += static_cast<char>(c);
      }
      ++i;
      continue;
    }
    const int len = (c & 0xE0) == 0xC0 ? 2 : (c & 0xF0) == 0xE0 ? 3 : (c & 0xF8) == 0xF0 ? 4 : 0;
    bool ok = len > 0 && c >= 0xC2 && c <= 0xF4 && i + len <= s.size();
    for (int k = 1; ok && k < len; ++k) ok = (static_cast<unsigned char>(s[i + k]) & 0xC0) == 0x80;
    if (ok) {
      out.append(s, i, len);
      i += len;
    } else {
      out += "\xEF\xBF\xBD";
      ++i;
    }
  }
  return out;
}

namespace {
// The XML prolog, the root element (w x h pixels) and the title every figure starts with.
void svg_begin(std::ostream& o, double w, double h, const std::string& title) {
  o << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
    << "<svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\" width=\"" << num(w, 0) << "\" height=\"" << num(h, 0)
    << "\" viewBox=\"0 0 " << num(w, 0) << " " << num(h, 0) << "\">\n";
  o << "<title>" << xml_escape(title) << "</title>\n";
}

// A number in data units, to 9 digits (what tests and scripts read back).
std::string data_num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return std::string(buf);
}

struct Axes {
  Vec3 u = Vec3::UnitX(), v = Vec3::UnitY();
};

// The largest |component| positive, so the orientation does not depend on the eigensolver's sign.
Vec3 canonical_sign(Vec3 e) {
  int k = 0;
  for (int i = 1; i < 3; ++i)
    if (std::abs(e[i]) > std::abs(e[k]) + 1e-12) k = i;
  return e[k] < 0 ? Vec3(-e) : e;
}

Axes plane_of_motion(const std::vector<std::array<double, 3>>& pts) {
  Axes ax;
  std::vector<Vec3> p;
  for (const auto& q : pts)
    if (finite3(q)) p.emplace_back(q[0], q[1], q[2]);
  if (p.size() < 2) return ax;
  Vec3 mean = Vec3::Zero();
  for (const Vec3& q : p) mean += q;
  mean /= static_cast<double>(p.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const Vec3& q : p) cov += (q - mean) * (q - mean).transpose();
  cov /= static_cast<double>(p.size());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  if (es.info() != Eigen::Success) return ax;
  const Eigen::Vector3d lam = es.eigenvalues();  // ascending
  const double scale = kRelDegenerate * std::max(1.0, mean.norm());
  if (!(lam[2] > scale * scale)) return ax;
  ax.u = canonical_sign(es.eigenvectors().col(2));
  if (lam[1] > kRelLine * lam[2]) {
    ax.v = es.eigenvectors().col(1);
  } else {
    int k = 0;
    for (int i = 1; i < 3; ++i)
      if (std::abs(ax.u[i]) < std::abs(ax.u[k])) k = i;
    const Vec3 w = Vec3::Unit(k);
    ax.v = w - w.dot(ax.u) * ax.u;
  }
  ax.v = canonical_sign(ax.v.normalized());
  return ax;
}

std::string axis_label(const Vec3& e) {
  static const char* names[3] = {"x", "y", "z"};
  for (int i = 0; i < 3; ++i)
    if (std::abs(e[i] - 1) < 1e-9) return std::string(names[i]) + " (scene units)";
  return "along (" + num(e[0], 3) + ", " + num(e[1], 3) + ", " + num(e[2], 3) + ") (scene units)";
}

double nice_step(double x) {
  const double e = std::floor(std::log10(x));
  const double b = std::pow(10.0, e);
  const double f = x / b;
  return (f <= 1.5 ? 1 : f <= 3 ? 2 : f <= 7 ? 5 : 10) * b;
}

int tick_decimals(double step) { return std::clamp(static_cast<int>(-std::floor(std::log10(step) + 1e-9)), 0, 9); }

}  // namespace

namespace {

// Scene-space figures (plot_svg, strobe_svg): positions projected on the plane of largest motion of
// `pca`, one scale for both axes fitted to everything in `sets`.
struct SpaceView {
  Axes ax;
  double center[2] = {0, 0}, scale = 1;
  std::optional<std::array<double, 2>> project(const std::array<double, 3>& q) const {
    if (!finite3(q)) return std::nullopt;
    const Vec3 p(q[0], q[1], q[2]);
    const double a = p.dot(ax.u), b = p.dot(ax.v);
    if (!std::isfinite(a) || !std::isfinite(b)) return std::nullopt;
    return std::array<double, 2>{a, b};
  }
  double px(double a) const { return 0.5 * (kLeft + kRight) + (a - center[0]) * scale; }
  double py(double b) const { return 0.5 * (kTop + kBottom) - (b - center[1]) * scale; }
};

SpaceView space_view(const std::vector<std::array<double, 3>>& pca,
                     const std::vector<const std::vector<std::array<double, 3>>*>& sets) {
  SpaceView view;
  view.ax = plane_of_motion(pca);
  // Extent of everything drawn, in projected scene units.
  double lo[2] = {INFINITY, INFINITY}, hi[2] = {-INFINITY, -INFINITY};
  for (const auto* set : sets)
    for (const auto& q : *set)
      if (const auto p = view.project(q))
        for (int k = 0; k < 2; ++k) {
          lo[k] = std::min(lo[k], (*p)[k]);
          hi[k] = std::max(hi[k], (*p)[k]);
        }
  double span = 0;  // largest extent, scene units
  for (int k = 0; k < 2; ++k) {
    if (lo[k] > hi[k]) lo[k] = hi[k] = 0;  // nothing finite
    view.center[k] = 0.5 * (lo[k] + hi[k]);
    span = std::max(span, hi[k] - lo[k]);
  }
  const double magnitude = std::max({1.0, std::abs(view.center[0]), std::abs(view.center[1])});
  double du = kEmptySpan, dv = kEmptySpan;
  if (span > kRelDegenerate * magnitude) {
    // A straight-line motion has no extent across: only the along-track extent sets the scale.
    du = std::max(hi[0] - lo[0], span * 1e-3);
    dv = std::max(hi[1] - lo[1], span * 1e-3);
  }
  // Equal aspect: one scale for both axes, fitted to the tighter direction of the plot area.
  const double pw = kRight - kLeft, ph = kBottom - kTop;
  view.scale = std::min(pw / (du * (1 + 2 * kPad)), ph / (dv * (1 + 2 * kPad)));
  return view;
}

// Background, grid, ticks, axis captions and the plot frame of a scene-space figure.
void space_axes(std::ostream& o, const SpaceView& view) {
  const double pw = kRight - kLeft, ph = kBottom - kTop;
  const double cx = 0.5 * (kLeft + kRight), cy = 0.5 * (kTop + kBottom);
  o << "<rect x=\"0\" y=\"0\" width=\"" << num(kWidth, 0) << "\" height=\"" << num(kHeight, 0)
    << "\" fill=\"#ffffff\"/>\n";
  // Grid and ticks: the same step on both axes, as the aspect is equal.
  const double half_u = 0.5 * pw / view.scale, half_v = 0.5 * ph / view.scale;
  const double step = nice_step(std::max(half_u, half_v) / 4);
  const int dec = tick_decimals(step);
  o << "<g font-family=\"sans-serif\" font-size=\"11\" fill=\"#444444\">\n";
  for (int axis = 0; axis < 2; ++axis) {
    const double a0 = view.center[axis] - (axis == 0 ? half_u : half_v), a1 = view.center[axis] + (axis == 0 ? half_u : half_v);
    const double k0 = std::ceil(a0 / step), k1 = std::floor(a1 / step);
    for (double k = k0; k <= k1 && k - k0 < kMaxTicks; k += 1) {
      const double val = k * step;
      if (axis == 0) {
        const double x = view.px(val);
        o << "<line x1=\"" << num(x) << "\" y1=\"" << num(kTop) << "\" x2=\"" << num(x) << "\" y2=\"" << num(kBottom)
          << "\" stroke=\"#e8e8e8\" stroke-width=\"1\"/>"
          << "<text x=\"" << num(x) << "\" y=\"" << num(kBottom + 16) << "\" text-anchor=\"middle\">" << num(val, dec)
          << "</text>\n";
      } else {
        const double y = view.py(val);
        o << "<line x1=\"" << num(kLeft) << "\" y1=\"" << num(y) << "\" x2=\"" << num(kRight) << "\" y2=\"" << num(y)
          << "\" stroke=\"#e8e8e8\" stroke-width=\"1\"/>"
          << "<text x=\"" << num(kLeft - 6) << "\" y=\"" << num(y + 4) << "\" text-anchor=\"end\">" << num(val, dec)
          << "</text>\n";
      }
    }
  }
  o << "<text x=\"" << num(cx) << "\" y=\"" << num(kBottom + 36) << "\" text-anchor=\"middle\">"
    << xml_escape(axis_label(view.ax.u)) << "</text>\n";
  o << "<text x=\"" << num(kLeft - 56) << "\" y=\"" << num(cy) << "\" text-anchor=\"middle\" transform=\"rotate(-90 "
    << num(kLeft - 56) << " " << num(cy) << ")\">" << xml_escape(axis_label(view.ax.v)) << "</text>\n";
  o << "</g>\n";
  o << "<rect x=\"" << num(kLeft) << "\" y=\"" << num(kTop) << "\" width=\"" << num(pw) << "\" height=\"" << num(ph)
    << "\" fill=\"none\" stroke=\"#999999\" stroke-width=\"1\"/>\n";
}

// Title and subtitle above the plot area.
void space_titles(std::ostream& o, const std::string& title, const std::string& subtitle) {
  o << "<text x=\"" << num(kLeft) << "\" y=\"28\" font-family=\"sans-serif\" font-size=\"18\" font-weight=\"bold\" "
       "fill=\"#222222\">"
    << xml_escape(title) << "</text>\n";
  o << "<text x=\"" << num(kLeft) << "\" y=\"50\" font-family=\"sans-serif\" font-size=\"12\" fill=\"#555555\">"
    << xml_escape(subtitle) << "</text>\n";
}

}  // namespace

std::string plot_svg(const PlotData& data) {
  const SpaceView view = space_view(data.baked, {&data.baked, &data.original, &data.keys});
  auto project = [&](const std::array<double, 3>& q) { return view.project(q); };
  auto px = [&](double a) { return view.px(a); };
  auto py = [&](double b) { return view.py(b); };

  std::ostringstream o;
  svg_begin(o, kWidth, kHeight, data.title);
  o << "<defs><linearGradient id=\"pinnbake-time\" x1=\"0\" y1=\"1\" x2=\"0\" y2=\"0\">";
  for (int i = 0; i < 9; ++i)
    o << "<stop offset=\"" << num(i / 8.0, 3) << "\" stop-color=\"" << viridis_hex(i / 8.0) << "\"/>";
  o << "</linearGradient></defs>\n";
  space_axes(o, view);

  // Original curve, dashed; a non-finite sample breaks the polyline.
  std::string pts;
  auto flush = [&] {
    if (!pts.empty())
      o << "<polyline class=\"original\" points=\"" << pts
        << "\" fill=\"none\" stroke=\"#888888\" stroke-width=\"1.5\" stroke-dasharray=\"6 4\"/>\n";
    pts.clear();
  };
  for (const auto& q : data.original) {
    if (const auto p = project(q)) {
      if (!pts.empty()) pts += ' ';
      pts += num(px((*p)[0])) + "," + num(py((*p)[1]));
    } else {
      flush();
    }
  }
  flush();

  // Baked path as segments, each colored by its mid time.
  double t0 = INFINITY, t1 = -INFINITY;
  for (double t : data.times)
    if (std::isfinite(t)) t0 = std::min(t0, t), t1 = std::max(t1, t);
  const std::size_t n = data.baked.size();
  auto tnorm = [&](std::size_t i) {
    if (i < data.times.size() && std::isfinite(data.times[i]) && t1 > t0) return (data.times[i] - t0) / (t1 - t0);
    return n > 1 ? static_cast<double>(i) / static_cast<double>(n - 1) : 0.0;
  };
  o << "<g fill=\"none\" stroke-width=\"2.5\" stroke-linecap=\"round\">\n";
  for (std::size_t i = 0; i + 1 < n; ++i) {
    const auto a = project(data.baked[i]), b = project(data.baked[i + 1]);
    if (!a || !b) continue;
    o << "<line class=\"seg\" x1=\"" << num(px((*a)[0])) << "\" y1=\"" << num(py((*a)[1])) << "\" x2=\""
      << num(px((*b)[0])) << "\" y2=\"" << num(py((*b)[1])) << "\" stroke=\"" << viridis_hex(0.5 * (tnorm(i) + tnorm(i + 1)))
      << "\"/>\n";
  }
  // A single sample has no segment: show it as a dot in its time color.
  if (n == 1)
    if (const auto a = project(data.baked[0]))
      o << "<circle class=\"sample\" cx=\"" << num(px((*a)[0])) << "\" cy=\"" << num(py((*a)[1]))
        << "\" r=\"3\" fill=\"" << viridis_hex(0) << "\"/>\n";
  o << "</g>\n";

  for (const auto& q : data.keys)
    if (const auto p = project(q))
      o << "<circle class=\"key\" cx=\"" << num(px((*p)[0])) << "\" cy=\"" << num(py((*p)[1]))
        << "\" r=\"4\" fill=\"#d62728\" stroke=\"#ffffff\" stroke-width=\"1\"/>\n";

  space_titles(o, data.title, data.subtitle);

  // Time colorbar.
  const double bt0 = std::isfinite(t0) ? t0 : 0, bt1 = std::isfinite(t1) ? t1 : 0;
  o << "<g font-family=\"sans-serif\" font-size=\"11\" fill=\"#444444\">\n"
    << "<rect x=\"" << num(kBarX) << "\" y=\"" << num(kBarTop) << "\" width=\"" << num(kBarW) << "\" height=\""
    << num(kBarBottom - kBarTop) << "\" fill=\"url(#pinnbake-time)\" stroke=\"#999999\" stroke-width=\"0.5\"/>\n"
    << "<text x=\"" << num(kBarX + kBarW / 2) << "\" y=\"" << num(kBarTop - 8)
    << "\" text-anchor=\"middle\">" << num(bt1, 3) << " s</text>\n"
    << "<text x=\"" << num(kBarX + kBarW / 2) << "\" y=\"" << num(kBarBottom + 16)
    << "\" text-anchor=\"middle\">" << num(bt0, 3) << " s</text>\n"
    << "<text x=\"" << num(kBarX + kBarW / 2) << "\" y=\"" << num(kBarBottom + 32)
    << "\" text-anchor=\"middle\">time</text>\n"
    << "</g>\n";
  o << "</svg>\n";
  return o.str();
}

std::string strobe_svg(const StrobeData& data) {
  std::vector<std::array<double, 3>> all;
  for (const auto& f : data.frames) all.insert(all.end(), f.begin(), f.end());
  const SpaceView view = space_view(all, {&all, &data.keys});
  std::ostringstream o;
  svg_begin(o, kWidth, kHeight, data.title);
  space_axes(o, view);
  const std::size_t n = data.frames.size();
  o << "<g fill=\"none\" stroke-width=\"2\" stroke-linejoin=\"round\">\n";
  for (std::size_t k = 0; k < n; ++k) {
    // Light (early) to dark (late).
    const double a = n > 1 ? static_cast<double>(k) / static_cast<double>(n - 1) : 1.0;
    const int grey = static_cast<int>(std::lround(kStrobeLight + (kStrobeDark - kStrobeLight) * a));
    std::string pts, world;
    for (const auto& q : data.frames[k]) {
      const auto p = view.project(q);
      if (!p) continue;
      pts += (pts.empty() ? "" : " ") + num(view.px((*p)[0])) + "," + num(view.py((*p)[1]));
      world += (world.empty() ? "" : " ") + data_num(q[0]) + "," + data_num(q[1]) + "," + data_num(q[2]);
    }
    o << "<polyline class=\"frame\" data-time=\"" << data_num(k < data.times.size() ? data.times[k] : 0) << "\" data-world=\""
      << world << "\" points=\"" << pts << "\" stroke=\"" << hex_color(static_cast<unsigned>(grey * 0x010101)) << "\"/>\n";
  }
  o << "</g>\n";
  for (const auto& q : data.keys)
    if (const auto p = view.project(q))
      o << "<circle class=\"key\" cx=\"" << num(view.px((*p)[0])) << "\" cy=\"" << num(view.py((*p)[1]))
        << "\" r=\"4\" fill=\"#d62728\" stroke=\"#ffffff\" stroke-width=\"1\"/>\n";
  space_titles(o, data.title, data.subtitle);
  o << "</svg>\n";
  return o.str();
}

std::string time_plot_svg(const PlotData& data, const std::string& value_label) {
  static const char* kAxis[3] = {"x", "y", "z"};
  static const char* kColour[3] = {"#1f77b4", "#2ca02c", "#ff7f0e"};
  // Extents of everything drawn: time over the samples and keys, value over every finite component.
  double t0 = INFINITY, t1 = -INFINITY, v0 = INFINITY, v1 = -INFINITY;
  for (const std::vector<double>* ts : {&data.times, &data.key_times})
    for (double t : *ts)
      if (std::isfinite(t)) t0 = std::min(t0, t), t1 = std::max(t1, t);
  for (const auto* set : {&data.baked, &data.original, &data.keys})
    for (const auto& q : *set)
      for (double v : q)
        if (std::isfinite(v)) v0 = std::min(v0, v), v1 = std::max(v1, v);
  if (t0 > t1) t0 = t1 = 0;
  if (v0 > v1) v0 = v1 = 0;
  if (!(t1 - t0 > kRelDegenerate * std::max(1.0, std::abs(t0)))) t0 -= 0.5, t1 += 0.5;
  if (!(v1 - v0 > kRelDegenerate * std::max(1.0, std::abs(v0)))) v0 -= 0.5 * kEmptySpan, v1 += 0.5 * kEmptySpan;
  const double tpad = kPad * (t1 - t0), vpad = kPad * (v1 - v0);
  t0 -= tpad, t1 += tpad, v0 -= vpad, v1 += vpad;
  const double pw = kRight - kLeft, ph = kBottom - kTop;
  const double sx = pw / (t1 - t0), sy = ph / (v1 - v0);
  auto px = [&](double t) { return kLeft + (t - t0) * sx; };
  auto py = [&](double v) { return kBottom - (v - v0) * sy; };

  std::ostringstream o;
  svg_begin(o, kWidth, kHeight, data.title);
  o << "<rect x=\"0\" y=\"0\" width=\"" << num(kWidth, 0) << "\" height=\"" << num(kHeight, 0) << "\" fill=\"#ffffff\"/>\n";
  o << "<g font-family=\"sans-serif\" font-size=\"11\" fill=\"#444444\">\n";
  for (int axis = 0; axis < 2; ++axis) {
    const double a0 = axis == 0 ? t0 : v0, a1 = axis == 0 ? t1 : v1;
    const double step = nice_step((a1 - a0) / 6);
    const int dec = tick_decimals(step);
    const double k0 = std::ceil(a0 / step), k1 = std::floor(a1 / step);
    for (double k = k0; k <= k1 && k - k0 < kMaxTicks; k += 1) {
      const double val = k * step;
      if (axis == 0)
        o << "<line x1=\"" << num(px(val)) << "\" y1=\"" << num(kTop) << "\" x2=\"" << num(px(val)) << "\" y2=\"" << num(kBottom)
          << "\" stroke=\"#e8e8e8\" stroke-width=\"1\"/><text x=\"" << num(px(val)) << "\" y=\"" << num(kBottom + 16)
          << "\" text-anchor=\"middle\">" << num(val, dec) << "</text>\n";
      else
        o << "<line x1=\"" << num(kLeft) << "\" y1=\"" << num(py(val)) << "\" x2=\"" << num(kRight) << "\" y2=\"" << num(py(val))
          << "\" stroke=\"#e8e8e8\" stroke-width=\"1\"/><text x=\"" << num(kLeft - 6) << "\" y=\"" << num(py(val) + 4)
          << "\" text-anchor=\"end\">" << num(val, dec) << "</text>\n";
    }
  }
  const double cy = 0.5 * (kTop + kBottom);
  o << "<text x=\"" << num(0.5 * (kLeft + kRight)) << "\" y=\"" << num(kBottom + 36) << "\" text-anchor=\"middle\">time (s)</text>\n";
  o << "<text x=\"" << num(kLeft - 56) << "\" y=\"" << num(cy) << "\" text-anchor=\"middle\" transform=\"rotate(-90 "
    << num(kLeft - 56) << " " << num(cy) << ")\">" << xml_escape(value_label) << "</text>\n";
  for (int j = 0; j < 3; ++j)
    o << "<line x1=\"" << num(kRight + 14) << "\" y1=\"" << num(kTop + 10 + 18 * j) << "\" x2=\"" << num(kRight + 34) << "\" y2=\""
      << num(kTop + 10 + 18 * j) << "\" stroke=\"" << kColour[j] << "\" stroke-width=\"2.5\"/><text x=\"" << num(kRight + 40)
      << "\" y=\"" << num(kTop + 14 + 18 * j) << "\">" << kAxis[j] << "</text>\n";
  o << "</g>\n";
  o << "<rect x=\"" << num(kLeft) << "\" y=\"" << num(kTop) << "\" width=\"" << num(pw) << "\" height=\"" << num(ph)
    << "\" fill=\"none\" stroke=\"#999999\" stroke-width=\"1\"/>\n";

  // Curves in data units: pixel = (kLeft + (t - t0) sx, kBottom - (v - v0) sy). A non-finite point breaks a line.
  o << "<g transform=\"matrix(" << data_num(sx) << " 0 0 " << data_num(-sy) << " " << data_num(kLeft - t0 * sx) << " "
    << data_num(kBottom + v0 * sy) << ")\" fill=\"none\">\n";
  for (const auto* set : {&data.original, &data.baked}) {
    const bool baked = set == &data.baked;
    for (int j = 0; j < 3; ++j) {
      std::string pts;
      auto flush = [&] {
        if (!pts.empty())
          o << "<polyline class=\"" << (baked ? "baked " : "original ") << kAxis[j] << "\" points=\"" << pts << "\" stroke=\""
            << kColour[j] << "\" stroke-width=\"" << (baked ? "2.5" : "1.5") << "\""
            << (baked ? "" : " stroke-dasharray=\"6 4\" stroke-opacity=\"0.6\"") << " vector-effect=\"non-scaling-stroke\"/>\n";
        pts.clear();
      };
      for (std::size_t i = 0; i < set->size() && i < data.times.size(); ++i) {
        const double t = data.times[i], v = (*set)[i][static_cast<std::size_t>(j)];
        if (!std::isfinite(t) || !std::isfinite(v)) {
          flush();
          continue;
        }
        if (!pts.empty()) pts += ' ';
        pts += data_num(t) + "," + data_num(v);
      }
      flush();
    }
  }
  o << "</g>\n";
  for (std::size_t k = 0; k < data.keys.size() && k < data.key_times.size(); ++k)
    for (int j = 0; j < 3; ++j) {
      const double t = data.key_times[k], v = data.keys[k][static_cast<std::size_t>(j)];
      if (std::isfinite(t) && std::isfinite(v))
        o << "<circle class=\"key " << kAxis[j] << "\" cx=\"" << num(px(t)) << "\" cy=\"" << num(py(v)) << "\" r=\"3.5\" fill=\""
          << kColour[j] << "\" stroke=\"#222222\" stroke-width=\"1\"/>\n";
    }
  o << "<text x=\"" << num(kLeft) << "\" y=\"28\" font-family=\"sans-serif\" font-size=\"18\" font-weight=\"bold\" "
       "fill=\"#222222\">"
    << xml_escape(data.title) << "</text>\n";
  o << "<text x=\"" << num(kLeft) << "\" y=\"50\" font-family=\"sans-serif\" font-size=\"12\" fill=\"#555555\">"
    << xml_escape(data.subtitle) << "</text>\n";
  o << "</svg>\n";
  return o.str();
}

std::string heatmap_svg(const HeatMap& m) {
  const std::size_t R = m.rows.size(), C = m.columns.size();
  if (m.values.size() != R * C) throw std::invalid_argument("heatmap_svg: values must be rows x columns");
  // Layout, pixels: row labels on the left, column labels above, colour bar on the right.
  constexpr double kCell = 56, kCellH = 26, kLabelW = 170, kTopH = 96, kBarGap = 24, kBarWidth = 14, kRightW = 120;
  const double gx = kLabelW, gy = kTopH;
  const double width = gx + kCell * static_cast<double>(C) + kBarGap + kBarWidth + kRightW;
  const double height = std::max(gy + kCellH * static_cast<double>(R) + 40, gy + 160);
  double lo = INFINITY, hi = -INFINITY;
  for (double v : m.values)
    if (std::isfinite(v)) lo = std::min(lo, v), hi = std::max(hi, v);
  const bool any = lo <= hi;
  auto unit = [&](double v) { return any && hi > lo ? (v - lo) / (hi - lo) : 0.5; };

  std::ostringstream o;
  svg_begin(o, width, height, m.title);
  o << "<rect x=\"0\" y=\"0\" width=\"" << num(width, 0) << "\" height=\"" << num(height, 0) << "\" fill=\"#ffffff\"/>\n";
  o << "<text x=\"12\" y=\"24\" font-family=\"sans-serif\" font-size=\"16\" font-weight=\"bold\" fill=\"#222222\">"
    << xml_escape(m.title) << "</text>\n";
  o << "<text x=\"12\" y=\"44\" font-family=\"sans-serif\" font-size=\"11\" fill=\"#555555\">" << xml_escape(m.subtitle)
    << "</text>\n";
  o << "<g font-family=\"sans-serif\" font-size=\"11\" fill=\"#444444\">\n";
  o << "<text x=\"" << num(gx + 0.5 * kCell * static_cast<double>(C)) << "\" y=\"" << num(gy - 30)
    << "\" text-anchor=\"middle\" font-weight=\"bold\">" << xml_escape(m.column_title) << "</text>\n";
  o << "<text x=\"" << num(gx - 8) << "\" y=\"" << num(gy - 8) << "\" text-anchor=\"end\" font-weight=\"bold\">"
    << xml_escape(m.row_title) << "</text>\n";
  for (std::size_t c = 0; c < C; ++c)
    o << "<text x=\"" << num(gx + kCell * (static_cast<double>(c) + 0.5)) << "\" y=\"" << num(gy - 8)
      << "\" text-anchor=\"middle\">" << xml_escape(m.columns[c]) << "</text>\n";
  for (std::size_t r = 0; r < R; ++r)
    o << "<text x=\"" << num(gx - 8) << "\" y=\"" << num(gy + kCellH * (static_cast<double>(r) + 0.5) + 4)
      << "\" text-anchor=\"end\">" << xml_escape(m.rows[r]) << "</text>\n";
  o << "</g>\n<g font-family=\"sans-serif\" font-size=\"10\" text-anchor=\"middle\">\n";
  for (std::size_t r = 0; r < R; ++r)
    for (std::size_t c = 0; c < C; ++c) {
      const double v = m.values[r * C + c];
      const bool ok = std::isfinite(v);
      const double x = gx + kCell * static_cast<double>(c), y = gy + kCellH * static_cast<double>(r);
      const double t = ok ? unit(v) : 0;
      o << "<rect class=\"cell\" data-row=\"" << r << "\" data-col=\"" << c << "\" data-value=\"" << (ok ? data_num(v) : "nan")
        << "\" x=\"" << num(x) << "\" y=\"" << num(y) << "\" width=\"" << num(kCell) << "\" height=\"" << num(kCellH)
        << "\" fill=\"" << (ok ? viridis_hex(t) : "#d0d0d0") << "\" stroke=\"#ffffff\" stroke-width=\"1\"/>";
      // Light text on the dark end of viridis, dark text on the light end.
      o << "<text x=\"" << num(x + 0.5 * kCell) << "\" y=\"" << num(y + 0.5 * kCellH + 3.5) << "\" fill=\""
        << (ok && t < 0.6 ? "#ffffff" : "#222222") << "\">" << (ok ? num(v, 2) : "n/a") << "</text>\n";
    }
  o << "</g>\n";
  // Colour bar: 32 steps from the largest value (top) to the smallest.
  const double bx = gx + kCell * static_cast<double>(C) + kBarGap, by0 = gy, by1 = gy + std::max(kCellH * static_cast<double>(R), 120.0);
  constexpr int kSteps = 32;
  for (int i = 0; i < kSteps; ++i) {
    const double y = by0 + (by1 - by0) * i / kSteps;
    o << "<rect x=\"" << num(bx) << "\" y=\"" << num(y) << "\" width=\"" << num(kBarWidth) << "\" height=\""
      << num((by1 - by0) / kSteps + 0.5) << "\" fill=\"" << viridis_hex(1 - (i + 0.5) / kSteps) << "\"/>\n";
  }
  o << "<g font-family=\"sans-serif\" font-size=\"11\" fill=\"#444444\">\n";
  if (any) {
    o << "<text x=\"" << num(bx + kBarWidth + 6) << "\" y=\"" << num(by0 + 10) << "\">" << num(hi, 2) << "</text>\n";
    o << "<text x=\"" << num(bx + kBarWidth + 6) << "\" y=\"" << num(by1) << "\">" << num(lo, 2) << "</text>\n";
  }
  const double cy = 0.5 * (by0 + by1), lx = bx + kBarWidth + 60;
  o << "<text x=\"" << num(lx) << "\" y=\"" << num(cy) << "\" text-anchor=\"middle\" transform=\"rotate(-90 " << num(lx) << " "
    << num(cy) << ")\">" << xml_escape(m.value_label) << "</text>\n";
  o << "</g>\n</svg>\n";
  return o.str();
}

}  // namespace pinnbake::diag
