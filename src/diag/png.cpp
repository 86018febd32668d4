#include "diag/png.h"

// stb_image_write from Debian's libstb, which libtinygltf loads anyway: libpng was one more library for
// every process to load (bench/peer.sh measures the start) for this one encoder.
#include <stb_image_write.h>
// A header of static functions; stb_easy_font_height is not used here.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-function"
#include <stb_easy_font.h>
#pragma GCC diagnostic pop

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "core/error.h"
#include "core/fs.h"
#include "core/text.h"
#include "diag/colour.h"

namespace pinnbake::diag {

using namespace png_layout;

namespace {

using Rgb = std::array<unsigned char, 3>;
constexpr Rgb kWhite{255, 255, 255}, kInk{40, 40, 40}, kFrame{150, 150, 150}, kGrid{225, 225, 225};
constexpr Rgb kNote{233, 236, 239};  // the closed-form note's box
// Okabe-Ito: distinguishable for every common colour-vision deficiency; cycled for many terms.
constexpr Rgb kLineColours[] = {{230, 159, 0}, {86, 180, 233}, {0, 158, 115}, {213, 94, 0},
                                {0, 114, 178}, {204, 121, 167}, {240, 228, 66}, {0, 0, 0}};
constexpr int kMaxDecades = 16;   // colour and history scales span at most this many decades below the top
constexpr double kDecadeSlack = 1e-6;  // log10 units: float rounding of an exact decade (float eps ~ 5e-8)
// Labels in stb_easy_font (Debian's libstb, as the encoder): upper and lower case, digits and punctuation
// built from one-unit strokes, drawn at kFontScale pixels per unit, so every stroke is kFontScale pixels wide.
constexpr int kFontScale = 2;
constexpr float kFontSpacing = -0.5f;             // units between glyphs (stb_easy_font's default: 0)
constexpr int kGlyphHeight = 7 * kFontScale;      // cap height: a capital or a digit spans units 0-6
constexpr int kColourBarGap = 12, kColourBarWidth = 14;

// `s` as stb_easy_font takes it: writable, NUL-terminated, printable ASCII only (it indexes its glyph table
// by the byte; anything else, UTF-8 names included, is drawn as '?').
std::vector<char> font_text(const std::string& s) {
  std::vector<char> text;
  for (char ch : s) text.push_back(ch >= 32 && ch <= 126 ? ch : '?');
  text.push_back('\0');
  return text;
}

// The strokes of `s` at the origin, in font units: one box (x0, y0, x1, y1) per quad stb_easy_font emits.
std::vector<std::array<float, 4>> glyph_boxes(const std::string& s) {
  // stb_easy_font writes 4 vertices of 16 bytes per quad.
  std::vector<char> text = font_text(s);
  std::vector<char> vertices(s.size() * 1024 + 64);  // a glyph has at most a dozen strokes
  stb_easy_font_spacing(kFontSpacing);
  const int quads = stb_easy_font_print(0, 0, text.data(), nullptr, vertices.data(), static_cast<int>(vertices.size()));
  std::vector<std::array<float, 4>> out;
  for (int q = 0; q < quads; ++q) {
    float x0 = 1e30f, y0 = 1e30f, x1 = -1e30f, y1 = -1e30f;
    for (int v = 0; v < 4; ++v) {
      float xy[2];
      std::memcpy(xy, vertices.data() + (4 * q + v) * 16, sizeof xy);
      x0 = std::min(x0, xy[0]), x1 = std::max(x1, xy[0]), y0 = std::min(y0, xy[1]), y1 = std::max(y1, xy[1]);
    }
    out.push_back({x0, y0, x1, y1});
  }
  return out;
}

struct Canvas {
  int width, height;
  std::vector<unsigned char> rgb;
  Canvas(int w, int h) : width(w), height(h), rgb(static_cast<std::size_t>(w) * h * 3, 255) {}

  void pixel(int x, int y, const Rgb& c) {
    if (x < 0 || y < 0 || x >= width || y >= height) return;
    std::copy(c.begin(), c.end(), rgb.begin() + (static_cast<std::ptrdiff_t>(y) * width + x) * 3);
  }
  void rect(int x, int y, int w, int h, const Rgb& c) {
    for (int j = y; j < y + h; ++j)
      for (int i = x; i < x + w; ++i) pixel(i, j, c);
  }
  void frame(int x, int y, int w, int h, const Rgb& c) {
    rect(x - 1, y - 1, w + 2, 1, c);
    rect(x - 1, y + h, w + 2, 1, c);
    rect(x - 1, y - 1, 1, h + 2, c);
    rect(x + w, y - 1, 1, h + 2, c);
  }
  // Two pixels thick, so a curve stays visible beside its neighbours.
  void line(int x0, int y0, int x1, int y1, const Rgb& c) {
    const int steps = std::max(std::abs(x1 - x0), std::abs(y1 - y0));
    for (int s = 0; s <= steps; ++s) {
      const double f = steps ? static_cast<double>(s) / steps : 0;
      const int x = static_cast<int>(std::lround(x0 + f * (x1 - x0))), y = static_cast<int>(std::lround(y0 + f * (y1 - y0)));
      rect(x, y, 2, 2, c);
    }
  }
  // Text with its top-left corner (the top of a capital) at (x, y); returns the width drawn.
  int text(int x, int y, const std::string& s, const Rgb& c) {
    for (const auto& [x0, y0, x1, y1] : glyph_boxes(s)) {
      const int px = x + static_cast<int>(std::lround(x0 * kFontScale)), py = y + static_cast<int>(std::lround(y0 * kFontScale));
      rect(px, py, static_cast<int>(std::lround((x1 - x0) * kFontScale)), static_cast<int>(std::lround((y1 - y0) * kFontScale)), c);
    }
    return text_width(s);
  }
  void text_right(int right, int y, const std::string& s, const Rgb& c) { text(right - text_width(s), y, s, c); }
  void text_centred(int centre, int y, const std::string& s, const Rgb& c) { text(centre - text_width(s) / 2, y, s, c); }
  static int text_width(const std::string& s) {
    std::vector<char> text = font_text(s);
    stb_easy_font_spacing(kFontSpacing);
    return static_cast<int>(std::lround((stb_easy_font_width(text.data()) + kFontSpacing) * kFontScale));
  }
};

std::string number_label(double v) { return format_number("%.3g", v); }
std::string decade_label(int d) { return "1e" + std::to_string(d); }

// A log10 scale over whole decades: [lo, hi] covers every finite positive value (at most kMaxDecades
// below the largest); `empty` when there is none (an all-zero term, e.g. keys in exact mode).
struct LogScale {
  int lo = 0, hi = 1;
  bool empty = true;
  void include(float v) {
    if (!(v > 0) || v >= FLT_MAX) return;  // zero, negative, clamped non-finite
    // A decade stored as float (1e-6f) lies a hair off 10^-6; it must not widen the scale by a decade.
    const double l = std::log10(static_cast<double>(v));
    const int dlo = static_cast<int>(std::floor(l + kDecadeSlack)), dhi = static_cast<int>(std::ceil(l - kDecadeSlack));
    if (empty) {
      lo = dlo;
      hi = dhi;
      empty = false;
    }
    lo = std::min(lo, dlo);
    hi = std::max(hi, dhi);
  }
  void finish() {
    if (hi <= lo) hi = lo + 1;
    lo = std::max(lo, hi - kMaxDecades);
  }
  // 0 at the bottom decade, 1 at the top; non-positive values at the bottom, clamped ones at the top.
  double unit(float v) const {
    if (!(v > 0)) return 0;
    return std::clamp((std::log10(static_cast<double>(v)) - lo) / (hi - lo), 0.0, 1.0);
  }
  int step() const { return (hi - lo + 5) / 6; }  // at most about 6 labelled decades
};

// A waterfall (rows: training) or, with `chain`, a (t, u) map (rows: the chain's nodes).
void waterfall_panel(Canvas& c, int top, const LayerLosses& l, const LayerLosses::Term& t, bool chain = false) {
  const int y0 = top + kPlotTop;
  const std::size_t rows = chain ? l.u.size() : static_cast<std::size_t>(l.rows);
  LogScale scale;
  for (float v : t.waterfall) scale.include(v);
  scale.finish();
  c.text(kPlotLeft, top + 4, t.name + (chain ? " (log10; time across, u down the chain)" : " (log10; time across, training down)"), kInk);
  for (int py = 0; py < kPlotHeight; ++py) {
    const std::size_t row = static_cast<std::size_t>(py) * rows / kPlotHeight;
    for (int px = 0; px < kPlotWidth; ++px) {
      const std::size_t col = static_cast<std::size_t>(px) * static_cast<std::size_t>(l.columns) / kPlotWidth;
      c.pixel(kPlotLeft + px, y0 + py, viridis(scale.unit(t.waterfall[row * l.columns + col])));
    }
  }
  c.frame(kPlotLeft, y0, kPlotWidth, kPlotHeight, kFrame);
  if (scale.empty) c.text_centred(kPlotLeft + kPlotWidth / 2, y0 + kPlotHeight / 2 - kGlyphHeight / 2, "all zero", kWhite);

  // x: time at five ticks; y: the iteration of the first, middle and last rows.
  for (int k = 0; k <= 4; ++k) {
    const int px = k * (kPlotWidth - 1) / 4;
    const std::size_t col = static_cast<std::size_t>(px) * static_cast<std::size_t>(l.columns) / kPlotWidth;
    c.rect(kPlotLeft + px, y0 + kPlotHeight + 1, 1, 4, kInk);
    c.text_centred(kPlotLeft + px, y0 + kPlotHeight + 7, number_label(l.times[col]), kInk);
  }
  c.text_centred(kPlotLeft + kPlotWidth / 2, y0 + kPlotHeight + 25, "time (s)", kInk);
  for (int k = 0; k <= 2; ++k) {
    const int py = k * (kPlotHeight - 1) / 2;
    const std::size_t row = static_cast<std::size_t>(py) * rows / kPlotHeight;
    c.rect(kPlotLeft - 5, y0 + py, 4, 1, kInk);
    c.text_right(kPlotLeft - 8, y0 + py - (k == 0 ? 0 : k == 2 ? kGlyphHeight : kGlyphHeight / 2),
                 chain ? number_label(l.u[row]) : std::to_string(l.iterations[row]), kInk);
  }
  c.text_right(kPlotLeft - 8, y0 + kPlotHeight / 2 + kGlyphHeight, chain ? "u" : "iter.", kInk);

  // Colour bar: the top decade at the top.
  const int bx = kPlotLeft + kPlotWidth + kColourBarGap;
  for (int py = 0; py < kPlotHeight; ++py)
    c.rect(bx, y0 + py, kColourBarWidth, 1, viridis(1.0 - static_cast<double>(py) / (kPlotHeight - 1)));
  c.frame(bx, y0, kColourBarWidth, kPlotHeight, kFrame);
  if (scale.empty) return;
  for (int d = scale.hi; d >= scale.lo; d -= scale.step()) {
    const int py = static_cast<int>(std::lround(static_cast<double>(scale.hi - d) / (scale.hi - scale.lo) * (kPlotHeight - 1)));
    c.rect(bx + kColourBarWidth + 1, y0 + py, 3, 1, kInk);
    c.text(bx + kColourBarWidth + 6, std::clamp(y0 + py - kGlyphHeight / 2, y0 - 2, y0 + kPlotHeight - kGlyphHeight + 2),
           decade_label(d), kInk);
  }
}

void history_panel(Canvas& c, int top, const LayerLosses& l) {
  const int y0 = top + kPlotTop;
  LogScale scale;
  for (const LayerLosses::Term& t : l.terms)
    for (float v : t.history) scale.include(v);
  scale.finish();
  c.text(kPlotLeft, top + 4, "loss history (mean per row, log10)", kInk);
  c.frame(kPlotLeft, y0, kPlotWidth, kPlotHeight, kFrame);
  auto y_of = [&](double u) { return y0 + static_cast<int>(std::lround((1.0 - u) * (kPlotHeight - 2))); };
  if (!scale.empty)
    for (int d = scale.hi; d >= scale.lo; d -= scale.step()) {
      const int y = y_of(static_cast<double>(d - scale.lo) / (scale.hi - scale.lo));
      c.rect(kPlotLeft, y, kPlotWidth, 1, kGrid);
      c.text_right(kPlotLeft - 8, std::clamp(y - kGlyphHeight / 2, y0 - 2, y0 + kPlotHeight - kGlyphHeight + 2),
                   decade_label(d), kInk);
    }
  auto x_of = [&](int row) { return kPlotLeft + (l.rows > 1 ? row * (kPlotWidth - 2) / (l.rows - 1) : 0); };
  for (int k = 0; k <= 2; ++k) {
    const int row = k * (l.rows - 1) / 2;
    c.rect(x_of(row), y0 + kPlotHeight + 1, 1, 4, kInk);
    c.text_centred(x_of(row), y0 + kPlotHeight + 7, std::to_string(l.iterations[static_cast<std::size_t>(row)]), kInk);
  }
  c.text_centred(kPlotLeft + kPlotWidth / 2, y0 + kPlotHeight + 25, "iteration (rows as in the waterfalls)", kInk);

  int legend_y = y0;
  for (std::size_t i = 0; i < l.terms.size(); ++i) {
    const LayerLosses::Term& t = l.terms[i];
    const Rgb& colour = kLineColours[i % std::size(kLineColours)];
    if (!scale.empty)
      for (std::size_t r = 1; r < t.history.size(); ++r)
        if (t.history[r - 1] > 0 && t.history[r] > 0)
          c.line(x_of(static_cast<int>(r - 1)), y_of(scale.unit(t.history[r - 1])), x_of(static_cast<int>(r)),
                 y_of(scale.unit(t.history[r])), colour);
    const int lx = kPlotLeft + kPlotWidth + kColourBarGap;
    c.rect(lx, legend_y + 2, 10, 6, colour);
    c.text(lx + 14, legend_y, t.name.substr(0, 10), kInk);
    legend_y += kGlyphHeight + 6;
  }
  if (scale.empty) c.text_centred(kPlotLeft + kPlotWidth / 2, y0 + kPlotHeight / 2, "all zero", kInk);
}

}  // namespace

std::string waterfall_png(const LayerLosses& l) {
  const std::size_t cells = static_cast<std::size_t>(l.rows) * static_cast<std::size_t>(l.columns);
  const std::string who = "layer " + l.layer + ": ";
  if (l.rows < 1 || l.columns < 1 || l.iterations.size() != static_cast<std::size_t>(l.rows) ||
      l.times.size() != static_cast<std::size_t>(l.columns))
    fail(Exit::internal, who + "inconsistent grid for a PNG");
  for (const LayerLosses::Term& t : l.terms)
    if (t.waterfall.size() != cells || (!t.history.empty() && t.history.size() != static_cast<std::size_t>(l.rows)))
      fail(Exit::internal, who + "term " + t.name + " does not match the grid");
  for (const LayerLosses::Term& t : l.chain_terms)
    if (l.u.empty() || t.waterfall.size() != l.u.size() * static_cast<std::size_t>(l.columns))
      fail(Exit::internal, who + "chain term " + t.name + " does not match the grid");

  const int terms = static_cast<int>(l.terms.size()), chain = static_cast<int>(l.chain_terms.size());
  const bool note = closed_form(l);
  Canvas c(kPngWidth, note ? png_closed_form_height(terms, chain) : png_height(terms, chain));
  c.text(8, 6, l.name + "  (layer " + l.layer + ", node " + std::to_string(l.node) + ")", kInk);
  int top = kTitleHeight;
  if (note) {
    // Nothing was trained: a waterfall would be its one row repeated. Say so, with the loss it has.
    const int height = png_note_height(terms);
    c.rect(8, top + 2, kPngWidth - 16, height - 8, kNote);
    c.text(16, top + 8, kClosedFormText, kInk);
    std::string line = "final loss:";
    int y = top + 8 + kNoteLine;
    for (int i = 0; i < terms; ++i) {
      const LayerLosses::Term& t = l.terms[static_cast<std::size_t>(i)];
      const float v = !t.history.empty() ? t.history.back() : t.waterfall.empty() ? 0.f : t.waterfall.back();
      line += " " + t.name + " " + number_label(v) + (i + 1 < terms ? "," : "");
      if ((i + 1) % kNoteTermsPerLine == 0 || i + 1 == terms) {
        c.text(16, y, line, kInk);
        line = "  ";
        y += kNoteLine;
      }
    }
    top += height;
  } else {
    for (int i = 0; i < terms; ++i) waterfall_panel(c, top + i * kPanelHeight, l, l.terms[static_cast<std::size_t>(i)]);
    history_panel(c, top + terms * kPanelHeight, l);
    top += (terms + 1) * kPanelHeight;
  }
  for (int i = 0; i < chain; ++i) waterfall_panel(c, top + i * kPanelHeight, l, l.chain_terms[static_cast<std::size_t>(i)], true);

  std::string bytes;
  const auto append = [](void* out, void* data, int n) { static_cast<std::string*>(out)->append(static_cast<const char*>(data), static_cast<std::size_t>(n)); };
  if (!stbi_write_png_to_func(append, &bytes, c.width, c.height, 3, c.rgb.data(), 3 * c.width) || bytes.empty())
    fail(Exit::internal, who + "stb_image_write could not encode the PNG");
  return bytes;
}

std::vector<std::string> write_waterfall_pngs(const std::string& exr_path, const std::string& dir) {
  const std::vector<LayerLosses> layers = read_loss_layers(exr_path);
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) fail(Exit::io, dir + ": cannot create the PNG folder: " + ec.message());
  const std::string stem = std::filesystem::path(exr_path).stem().string();
  std::vector<std::string> paths;
  for (const LayerLosses& l : layers) {
    paths.push_back((std::filesystem::path(dir) / (stem + "." + l.layer + ".png")).string());
    write_file_atomic(paths.back(), waterfall_png(l));
  }
  return paths;
}

}  // namespace pinnbake::diag
