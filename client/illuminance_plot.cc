#include "client/illuminance_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>

#include "server/common/vec3.h"

namespace relight::client {

// ------------------------------------------------------------- images --

RgbImage::RgbImage(int w, int h, Rgb8 fill) : width(w), height(h) {
  rgb.resize(3 * static_cast<std::size_t>(std::max(0, w)) *
             static_cast<std::size_t>(std::max(0, h)));
  for (std::size_t i = 0; i < rgb.size(); i += 3) {
    rgb[i] = fill.r;
    rgb[i + 1] = fill.g;
    rgb[i + 2] = fill.b;
  }
}

namespace {

std::size_t PixelIndex(const RgbImage& img, int x, int y) {
  return 3 * (static_cast<std::size_t>(y) * static_cast<std::size_t>(img.width) +
              static_cast<std::size_t>(x));
}

bool Inside(const RgbImage& img, int x, int y) {
  return x >= 0 && y >= 0 && x < img.width && y < img.height;
}

}  // namespace

Rgb8 RgbImage::At(int x, int y) const {
  if (!Inside(*this, x, y)) return {};
  const std::size_t i = PixelIndex(*this, x, y);
  return {rgb[i], rgb[i + 1], rgb[i + 2]};
}

void RgbImage::Set(int x, int y, Rgb8 c) {
  if (!Inside(*this, x, y)) return;
  const std::size_t i = PixelIndex(*this, x, y);
  rgb[i] = c.r;
  rgb[i + 1] = c.g;
  rgb[i + 2] = c.b;
}

void RgbImage::Blend(int x, int y, Rgb8 c, double alpha) {
  if (!Inside(*this, x, y)) return;
  const std::size_t i = PixelIndex(*this, x, y);
  const uint8_t add[3] = {c.r, c.g, c.b};
  for (std::size_t k = 0; k < 3; ++k) {
    rgb[i + k] = static_cast<uint8_t>(
        std::lround(std::clamp((1 - alpha) * rgb[i + k] + alpha * add[k], 0.0, 255.0)));
  }
}

// --------------------------------------------------------- colour map --

Rgb8 ColourMap(double t) {
  // Nine anchors, evenly spaced: violet, indigo, blue, steel blue, teal,
  // sea green, green, yellow-green, yellow. Each has a higher luminance
  // than the one before, and so does every colour between two of them.
  static constexpr std::array<std::array<double, 3>, 9> kAnchors = {{
      {68, 1, 84},
      {72, 36, 117},
      {64, 70, 136},
      {52, 98, 141},
      {38, 128, 142},
      {31, 158, 137},
      {74, 193, 109},
      {160, 218, 57},
      {253, 231, 37},
  }};
  if (!(t > 0)) t = 0;  // also NaN
  t = std::min(t, 1.0);
  const double x = t * (kAnchors.size() - 1);
  const std::size_t k = std::min(kAnchors.size() - 2, static_cast<std::size_t>(x));
  const double f = x - static_cast<double>(k);
  uint8_t c[3];
  for (std::size_t i = 0; i < 3; ++i) {
    c[i] = static_cast<uint8_t>(std::lround((1 - f) * kAnchors[k][i] + f * kAnchors[k + 1][i]));
  }
  return {c[0], c[1], c[2]};
}

// --------------------------------------------------------------- font --

namespace {

struct GlyphEntry {
  char c;
  Glyph rows;
};

// 5 x 7 glyphs, drawn for this project: digits, letters, and the
// punctuation the plots print.
constexpr GlyphEntry kFont[] = {
    {'0', {0b01110, 0b10001, 0b10011, 0b10101, 0b11001, 0b10001, 0b01110}},
    {'1', {0b00100, 0b01100, 0b00100, 0b00100, 0b00100, 0b00100, 0b01110}},
    {'2', {0b01110, 0b10001, 0b00001, 0b00010, 0b00100, 0b01000, 0b11111}},
    {'3', {0b11111, 0b00010, 0b00100, 0b00010, 0b00001, 0b10001, 0b01110}},
    {'4', {0b00010, 0b00110, 0b01010, 0b10010, 0b11111, 0b00010, 0b00010}},
    {'5', {0b11111, 0b10000, 0b11110, 0b00001, 0b00001, 0b10001, 0b01110}},
    {'6', {0b00110, 0b01000, 0b10000, 0b11110, 0b10001, 0b10001, 0b01110}},
    {'7', {0b11111, 0b00001, 0b00010, 0b00100, 0b01000, 0b01000, 0b01000}},
    {'8', {0b01110, 0b10001, 0b10001, 0b01110, 0b10001, 0b10001, 0b01110}},
    {'9', {0b01110, 0b10001, 0b10001, 0b01111, 0b00001, 0b00010, 0b01100}},
    {'A', {0b01110, 0b10001, 0b10001, 0b11111, 0b10001, 0b10001, 0b10001}},
    {'B', {0b11110, 0b10001, 0b10001, 0b11110, 0b10001, 0b10001, 0b11110}},
    {'C', {0b01110, 0b10001, 0b10000, 0b10000, 0b10000, 0b10001, 0b01110}},
    {'D', {0b11100, 0b10010, 0b10001, 0b10001, 0b10001, 0b10010, 0b11100}},
    {'E', {0b11111, 0b10000, 0b10000, 0b11110, 0b10000, 0b10000, 0b11111}},
    {'F', {0b11111, 0b10000, 0b10000, 0b11110, 0b10000, 0b10000, 0b10000}},
    {'G', {0b01110, 0b10001, 0b10000, 0b10111, 0b10001, 0b10001, 0b01111}},
    {'H', {0b10001, 0b10001, 0b10001, 0b11111, 0b10001, 0b10001, 0b10001}},
    {'I', {0b01110, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b01110}},
    {'J', {0b00111, 0b00010, 0b00010, 0b00010, 0b00010, 0b10010, 0b01100}},
    {'K', {0b10001, 0b10010, 0b10100, 0b11000, 0b10100, 0b10010, 0b10001}},
    {'L', {0b10000, 0b10000, 0b10000, 0b10000, 0b10000, 0b10000, 0b11111}},
    {'M', {0b10001, 0b11011, 0b10101, 0b10101, 0b10001, 0b10001, 0b10001}},
    {'N', {0b10001, 0b10001, 0b11001, 0b10101, 0b10011, 0b10001, 0b10001}},
    {'O', {0b01110, 0b10001, 0b10001, 0b10001, 0b10001, 0b10001, 0b01110}},
    {'P', {0b11110, 0b10001, 0b10001, 0b11110, 0b10000, 0b10000, 0b10000}},
    {'Q', {0b01110, 0b10001, 0b10001, 0b10001, 0b10101, 0b10010, 0b01101}},
    {'R', {0b11110, 0b10001, 0b10001, 0b11110, 0b10100, 0b10010, 0b10001}},
    {'S', {0b01111, 0b10000, 0b10000, 0b01110, 0b00001, 0b00001, 0b11110}},
    {'T', {0b11111, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100}},
    {'U', {0b10001, 0b10001, 0b10001, 0b10001, 0b10001, 0b10001, 0b01110}},
    {'V', {0b10001, 0b10001, 0b10001, 0b10001, 0b10001, 0b01010, 0b00100}},
    {'W', {0b10001, 0b10001, 0b10001, 0b10101, 0b10101, 0b10101, 0b01010}},
    {'X', {0b10001, 0b10001, 0b01010, 0b00100, 0b01010, 0b10001, 0b10001}},
    {'Y', {0b10001, 0b10001, 0b10001, 0b01010, 0b00100, 0b00100, 0b00100}},
    {'Z', {0b11111, 0b00001, 0b00010, 0b00100, 0b01000, 0b10000, 0b11111}},
    {'a', {0b00000, 0b00000, 0b01110, 0b00001, 0b01111, 0b10001, 0b01111}},
    {'b', {0b10000, 0b10000, 0b10110, 0b11001, 0b10001, 0b10001, 0b11110}},
    {'c', {0b00000, 0b00000, 0b01110, 0b10000, 0b10000, 0b10001, 0b01110}},
    {'d', {0b00001, 0b00001, 0b01101, 0b10011, 0b10001, 0b10001, 0b01111}},
    {'e', {0b00000, 0b00000, 0b01110, 0b10001, 0b11111, 0b10000, 0b01110}},
    {'f', {0b00110, 0b01001, 0b01000, 0b11100, 0b01000, 0b01000, 0b01000}},
    {'g', {0b00000, 0b01111, 0b10001, 0b10001, 0b01111, 0b00001, 0b01110}},
    {'h', {0b10000, 0b10000, 0b10110, 0b11001, 0b10001, 0b10001, 0b10001}},
    {'i', {0b00100, 0b00000, 0b01100, 0b00100, 0b00100, 0b00100, 0b01110}},
    {'j', {0b00010, 0b00000, 0b00110, 0b00010, 0b00010, 0b10010, 0b01100}},
    {'k', {0b10000, 0b10000, 0b10010, 0b10100, 0b11000, 0b10100, 0b10010}},
    {'l', {0b01100, 0b00100, 0b00100, 0b00100, 0b00100, 0b00100, 0b01110}},
    {'m', {0b00000, 0b00000, 0b11010, 0b10101, 0b10101, 0b10001, 0b10001}},
    {'n', {0b00000, 0b00000, 0b10110, 0b11001, 0b10001, 0b10001, 0b10001}},
    {'o', {0b00000, 0b00000, 0b01110, 0b10001, 0b10001, 0b10001, 0b01110}},
    {'p', {0b00000, 0b00000, 0b11110, 0b10001, 0b11110, 0b10000, 0b10000}},
    {'q', {0b00000, 0b00000, 0b01101, 0b10011, 0b01111, 0b00001, 0b00001}},
    {'r', {0b00000, 0b00000, 0b10110, 0b11001, 0b10000, 0b10000, 0b10000}},
    {'s', {0b00000, 0b00000, 0b01110, 0b10000, 0b01110, 0b00001, 0b11110}},
    {'t', {0b01000, 0b01000, 0b11100, 0b01000, 0b01000, 0b01001, 0b00110}},
    {'u', {0b00000, 0b00000, 0b10001, 0b10001, 0b10001, 0b10011, 0b01101}},
    {'v', {0b00000, 0b00000, 0b10001, 0b10001, 0b10001, 0b01010, 0b00100}},
    {'w', {0b00000, 0b00000, 0b10001, 0b10001, 0b10101, 0b10101, 0b01010}},
    {'x', {0b00000, 0b00000, 0b10001, 0b01010, 0b00100, 0b01010, 0b10001}},
    {'y', {0b00000, 0b00000, 0b10001, 0b10001, 0b01111, 0b00001, 0b01110}},
    {'z', {0b00000, 0b00000, 0b11111, 0b00010, 0b00100, 0b01000, 0b11111}},
    {'.', {0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b01100, 0b01100}},
    {',', {0b00000, 0b00000, 0b00000, 0b00000, 0b01100, 0b00100, 0b01000}},
    {'=', {0b00000, 0b00000, 0b11111, 0b00000, 0b11111, 0b00000, 0b00000}},
    {'/', {0b00000, 0b00001, 0b00010, 0b00100, 0b01000, 0b10000, 0b00000}},
    {'-', {0b00000, 0b00000, 0b00000, 0b11111, 0b00000, 0b00000, 0b00000}},
    {'+', {0b00000, 0b00100, 0b00100, 0b11111, 0b00100, 0b00100, 0b00000}},
    {':', {0b00000, 0b01100, 0b01100, 0b00000, 0b01100, 0b01100, 0b00000}},
    {'_', {0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b00000, 0b11111}},
    {'(', {0b00010, 0b00100, 0b01000, 0b01000, 0b01000, 0b00100, 0b00010}},
    {')', {0b01000, 0b00100, 0b00010, 0b00010, 0b00010, 0b00100, 0b01000}},
    {'%', {0b11000, 0b11001, 0b00010, 0b00100, 0b01000, 0b10011, 0b00011}},
    {'?', {0b01110, 0b10001, 0b00001, 0b00010, 0b00100, 0b00000, 0b00100}},
};

constexpr Glyph kBlank{};

}  // namespace

std::string_view FontCharacters() {
  static const std::string kChars = [] {
    std::string s;
    for (const GlyphEntry& g : kFont) s += g.c;
    return s;
  }();
  return kChars;
}

const Glyph& GlyphOf(char c) {
  static const std::array<const Glyph*, 128> kTable = [] {
    std::array<const Glyph*, 128> t{};
    for (const GlyphEntry& g : kFont) t[static_cast<unsigned char>(g.c)] = &g.rows;
    return t;
  }();
  if (c == ' ') return kBlank;
  const auto i = static_cast<unsigned char>(c);
  if (i < kTable.size() && kTable[i] != nullptr) return *kTable[i];
  return *kTable[static_cast<unsigned char>('?')];
}

int TextWidth(std::string_view text, int scale) {
  if (text.empty()) return 0;
  return (static_cast<int>(text.size()) * kGlyphAdvance - 1) * scale;
}

void DrawText(RgbImage* img, int x, int y, std::string_view text, Rgb8 colour, int scale) {
  for (std::size_t k = 0; k < text.size(); ++k) {
    const Glyph& g = GlyphOf(text[k]);
    const int gx = x + static_cast<int>(k) * kGlyphAdvance * scale;
    for (int row = 0; row < kGlyphHeight; ++row) {
      for (int col = 0; col < kGlyphWidth; ++col) {
        if ((g[static_cast<std::size_t>(row)] >> (kGlyphWidth - 1 - col) & 1) == 0) continue;
        for (int dy = 0; dy < scale; ++dy) {
          for (int dx = 0; dx < scale; ++dx) {
            img->Set(gx + col * scale + dx, y + row * scale + dy, colour);
          }
        }
      }
    }
  }
}

// ----------------------------------------------------------- contours --

double ColourScale::Fraction(double v) const {
  if (!(hi > lo)) return 0;
  return std::clamp((v - lo) / (hi - lo), 0.0, 1.0);
}

namespace {

// Multiples of `step` strictly inside (min, max), by more than rounding
// (27.5 is 1375 x 0.02 = 27.500000000000007: not inside (27.5, 27.6)).
std::vector<double> MultiplesInside(double min, double max, double step) {
  std::vector<double> out;
  const double eps = 1e-9 * (max - min);
  const double first = std::floor(min / step);
  for (double k = first; k * step < max - eps && out.size() < 64; ++k) {
    if (k * step > min + eps) out.push_back(k * step);
  }
  return out;
}

}  // namespace

ColourScale ScaleFor(double min, double max) {
  ColourScale s;
  if (!std::isfinite(min) || !std::isfinite(max)) return s;
  if (!(max > min)) {
    const double v = min;
    if (v == 0) {
      s.lo = 0;
      s.hi = 1;
      s.step = 1;
    } else {
      s.step = std::pow(10.0, std::floor(std::log10(std::abs(v))));
      s.lo = std::floor(v / s.step) * s.step;
      s.hi = s.lo + s.step;
    }
    s.ticks = {s.lo, s.hi};
    return s;
  }
  // Candidate steps around the range's own size, largest first.
  const double decade = std::pow(10.0, std::floor(std::log10(max - min)));
  double best_step = 0;
  std::size_t best_count = 0;
  bool in_range = false;
  for (int e = 1; e >= -2; --e) {
    for (double m : {5.0, 2.5, 2.0, 1.0}) {
      const double step = m * decade * std::pow(10.0, e);
      const std::size_t n = MultiplesInside(min, max, step).size();
      const bool good = n >= 5 && n <= 8;
      if (good && !in_range) {
        best_step = step;
        best_count = n;
        in_range = true;
      } else if (!in_range) {
        const auto off = [](std::size_t c) { return std::abs(static_cast<double>(c) - 6); };
        if (best_step == 0 || off(n) < off(best_count)) {
          best_step = step;
          best_count = n;
        }
      }
    }
  }
  s.step = best_step;
  s.levels = MultiplesInside(min, max, s.step);
  s.lo = std::floor(min / s.step) * s.step;
  s.hi = std::ceil(max / s.step) * s.step;
  const auto first = static_cast<long>(std::llround(s.lo / s.step));
  const auto last = static_cast<long>(std::llround(s.hi / s.step));
  for (long k = first; k <= last; ++k) s.ticks.push_back(static_cast<double>(k) * s.step);
  return s;
}

std::vector<double> ContourLevels(double min, double max) { return ScaleFor(min, max).levels; }

std::vector<ContourSegment> ContourSegments(int nu, int nv, std::span<const double> values,
                                            double level) {
  std::vector<ContourSegment> out;
  if (nu < 2 || nv < 2 || values.size() != static_cast<std::size_t>(nu) * nv) return out;
  auto at = [&](int iu, int iv) {
    return values[static_cast<std::size_t>(iv) * static_cast<std::size_t>(nu) +
                  static_cast<std::size_t>(iu)];
  };
  for (int iv = 0; iv + 1 < nv; ++iv) {
    for (int iu = 0; iu + 1 < nu; ++iu) {
      // Corners counter-clockwise from (iu, iv): a, b, c, d.
      const double v[4] = {at(iu, iv), at(iu + 1, iv), at(iu + 1, iv + 1), at(iu, iv + 1)};
      const double cu[4] = {0, 1, 1, 0}, cv[4] = {0, 0, 1, 1};
      if (std::isnan(v[0]) || std::isnan(v[1]) || std::isnan(v[2]) || std::isnan(v[3])) continue;
      int mask = 0;
      for (int k = 0; k < 4; ++k) mask |= (v[k] >= level ? 1 : 0) << k;
      if (mask == 0 || mask == 15) continue;
      // The crossing on edge e (corners e and e + 1).
      auto cross = [&](int e, double* u, double* w) {
        const int a = e, b = (e + 1) % 4;
        const double t = (level - v[a]) / (v[b] - v[a]);
        *u = iu + cu[a] + t * (cu[b] - cu[a]);
        *w = iv + cv[a] + t * (cv[b] - cv[a]);
      };
      auto segment = [&](int e0, int e1) {
        ContourSegment s;
        cross(e0, &s.u0, &s.v0);
        cross(e1, &s.u1, &s.v1);
        out.push_back(s);
      };
      // Edges: 0 = a-b, 1 = b-c, 2 = c-d, 3 = d-a.
      switch (mask) {
        case 1:
        case 14:
          segment(3, 0);
          break;
        case 2:
        case 13:
          segment(0, 1);
          break;
        case 3:
        case 12:
          segment(3, 1);
          break;
        case 4:
        case 11:
          segment(1, 2);
          break;
        case 6:
        case 9:
          segment(0, 2);
          break;
        case 7:
        case 8:
          segment(2, 3);
          break;
        case 5:
        case 10: {
          // A saddle: the mean says whether the high corners connect.
          const bool centre_high = (v[0] + v[1] + v[2] + v[3]) / 4 >= level;
          const bool cut_around_b_and_d = (mask == 5) == centre_high;
          if (cut_around_b_and_d) {
            segment(0, 1);
            segment(2, 3);
          } else {
            segment(3, 0);
            segment(1, 2);
          }
          break;
        }
        default:
          break;
      }
    }
  }
  return out;
}

// --------------------------------------------------------------- plot --

StatusOr<GridValues> GridValuesOf(const v1::CalcObjectStatus& object, std::span<const float> lux) {
  const std::string& name = object.object().name();
  if (object.nu() == 0 || object.nv() == 0) {
    return InvalidArgumentError(name + " is not a grid (a point set has no cells to plot)");
  }
  const std::size_t cells = static_cast<std::size_t>(object.nu()) * object.nv();
  if (cells > (std::size_t{1} << 26)) {
    return DataLossError(name + ": " + std::to_string(object.nu()) + " x " +
                         std::to_string(object.nv()) + " cells is too many to plot");
  }
  if (static_cast<std::size_t>(object.cells_size()) != lux.size()) {
    return DataLossError(name + ": the server sent " + std::to_string(object.cells_size()) +
                         " cells for " + std::to_string(lux.size()) + " values");
  }
  GridValues g;
  g.nu = static_cast<int>(object.nu());
  g.nv = static_cast<int>(object.nv());
  g.lux.assign(cells, std::numeric_limits<double>::quiet_NaN());
  std::vector<uint8_t> seen(cells, 0);
  for (std::size_t k = 0; k < lux.size(); ++k) {
    const uint32_t c = object.cells(static_cast<int>(k));
    if (c >= cells || seen[c] != 0) {
      return DataLossError(name + ": point " + std::to_string(k) + " has cell " +
                           std::to_string(c) + (c >= cells ? " outside the grid" : " again"));
    }
    seen[c] = 1;
    g.lux[c] = lux[k];
  }
  return g;
}

namespace {

std::string Sig3(double v) {
  char buf[32];
  const double a = std::abs(v);
  if (a >= 100 && a < 1e5) {
    std::snprintf(buf, sizeof buf, "%.0f", v);
  } else if (a >= 10 && a < 100) {
    std::snprintf(buf, sizeof buf, "%.1f", v);
  } else if (a >= 1 && a < 10) {
    std::snprintf(buf, sizeof buf, "%.2f", v);
  } else {
    std::snprintf(buf, sizeof buf, "%.3g", v);
  }
  return buf;
}

std::string TickLabel(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", std::abs(v) < 1e-12 ? 0.0 : v);
  return buf;
}

constexpr int kMargin = 10;
constexpr int kTextScale = 2;
constexpr int kTextHeight = kGlyphHeight * kTextScale;
constexpr int kGap = 8;
constexpr int kLegendGap = 12;
constexpr int kBarWidth = 18;
constexpr int kLabelColumn = 120;
constexpr int kMinLegendHeight = 200;
constexpr Rgb8 kBackground{255, 255, 255};
constexpr Rgb8 kInk{0, 0, 0};
constexpr Rgb8 kContour{20, 20, 20};

// The layout for a main picture of w x h (the map or the view).
PlotLayout LayoutAround(int w, int h, const std::string& stats) {
  PlotLayout l;
  l.map_x = kMargin;
  l.map_y = kMargin + kTextHeight + kGap;
  l.map_width = w;
  l.map_height = h;
  l.legend_x = l.map_x + w + kLegendGap;
  l.legend_y = l.map_y;
  l.legend_height = std::max(h, kMinLegendHeight);
  l.stats_y = l.legend_y + l.legend_height + kGap;
  l.height = l.stats_y + kTextHeight + kMargin;
  l.width = kMargin +
            std::max(w + kLegendGap + kBarWidth + kLabelColumn, TextWidth(stats, kTextScale)) +
            kMargin;
  return l;
}

void DrawLine(RgbImage* img, double x0, double y0, double x1, double y1, Rgb8 c, int thickness,
              const std::function<bool(int, int)>& visible = {}) {
  const double dx = x1 - x0, dy = y1 - y0;
  const int n = static_cast<int>(std::ceil(std::max(std::abs(dx), std::abs(dy)))) + 1;
  if (n > 100000) return;
  for (int i = 0; i <= n; ++i) {
    const double t = static_cast<double>(i) / n;
    const int x = static_cast<int>(std::floor(x0 + t * dx));
    const int y = static_cast<int>(std::floor(y0 + t * dy));
    for (int oy = 0; oy < thickness; ++oy) {
      for (int ox = 0; ox < thickness; ++ox) {
        if (visible && !visible(x + ox, y + oy)) continue;
        img->Set(x + ox, y + oy, c);
      }
    }
  }
}

// Title, legend and statistics around the main picture already drawn at
// (layout.map_x, layout.map_y).
void DrawFrame(RgbImage* img, const PlotLayout& l, const ColourScale& scale,
               const std::string& title, const std::string& stats) {
  DrawText(img, kMargin, kMargin, title, kInk, kTextScale);
  DrawText(img, kMargin, l.stats_y, stats, kInk, kTextScale);
  // The bar, lux rising upwards, framed.
  const int bx = l.legend_x, top = l.legend_y, h = l.legend_height;
  for (int y = 0; y < h; ++y) {
    const double t = h > 1 ? 1.0 - static_cast<double>(y) / (h - 1) : 0.0;
    const Rgb8 c = ColourMap(t);
    for (int x = 0; x < kBarWidth; ++x) img->Set(bx + x, top + y, c);
  }
  for (int x = -1; x <= kBarWidth; ++x) {
    img->Set(bx + x, top - 1, kInk);
    img->Set(bx + x, top + h, kInk);
  }
  for (int y = -1; y <= h; ++y) {
    img->Set(bx - 1, top + y, kInk);
    img->Set(bx + kBarWidth, top + y, kInk);
  }
  auto y_of = [&](double v) {
    return top + static_cast<int>(std::lround((1 - scale.Fraction(v)) * (h - 1)));
  };
  // Isolux levels across the bar.
  for (double level : scale.levels) {
    const int y = y_of(level);
    for (int x = 0; x < kBarWidth; ++x) img->Set(bx + x, y, kContour);
  }
  // Ticks and labels, thinned out so labels never touch; the top one
  // carries the unit.
  const int label_x = bx + kBarWidth + 8;
  std::size_t every = 1;
  if (scale.ticks.size() > 1) {
    const double spacing = static_cast<double>(h - 1) / static_cast<double>(scale.ticks.size() - 1);
    every = static_cast<std::size_t>(std::ceil((kTextHeight + 4) / std::max(spacing, 1.0)));
  }
  for (std::size_t k = 0; k < scale.ticks.size(); ++k) {
    const int y = y_of(scale.ticks[k]);
    for (int x = 0; x < 5; ++x) img->Set(bx + kBarWidth + 1 + x, y, kInk);
    if (k % every != 0) continue;
    const bool top_label = k + every >= scale.ticks.size();
    const int ty = std::clamp(y - kTextHeight / 2, 0, img->height - kTextHeight);
    DrawText(img, label_x, ty, TickLabel(scale.ticks[k]) + (top_label ? " lx" : ""), kInk,
             kTextScale);
  }
}

std::pair<double, double> MinMax(std::span<const double> v) {
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (double x : v) {
    if (std::isnan(x)) continue;
    lo = std::min(lo, x);
    hi = std::max(hi, x);
  }
  if (lo > hi) lo = hi = 0;
  return {lo, hi};
}

}  // namespace

std::string StatsText(const PlotStats& s) {
  char u0[32];
  std::snprintf(u0, sizeof u0, "%.2f", s.u0);
  return "Em " + Sig3(s.em) + " lx  Emin " + Sig3(s.emin) + "  Emax " + Sig3(s.emax) + "  U0 " + u0;
}

PlotLayout LayoutFor(int nu, int nv, const std::string& stats) {
  const int longest = std::max({nu, nv, 1});
  const int s = std::clamp(600 / longest, 2, 48);
  PlotLayout l = LayoutAround(nu * s, nv * s, stats);
  l.cell_px = s;
  return l;
}

StatusOr<RgbImage> IlluminancePlot(const GridValues& grid, const PlotStats& stats,
                                   const std::string& title) {
  if (grid.nu <= 0 || grid.nv <= 0 || grid.nu > 16384 || grid.nv > 16384) {
    return InvalidArgumentError("a plot needs a grid of 1..16384 cells a side, not " +
                                std::to_string(grid.nu) + " x " + std::to_string(grid.nv));
  }
  if (grid.lux.size() != static_cast<std::size_t>(grid.nu) * static_cast<std::size_t>(grid.nv)) {
    return InvalidArgumentError(std::to_string(grid.lux.size()) + " values for a " +
                                std::to_string(grid.nu) + " x " + std::to_string(grid.nv) +
                                " grid");
  }
  const std::string text = StatsText(stats);
  const PlotLayout l = LayoutFor(grid.nu, grid.nv, text);
  const auto [lo, hi] = MinMax(grid.lux);
  const ColourScale scale = ScaleFor(lo, hi);
  RgbImage img(l.width, l.height, kBackground);
  const int s = l.cell_px;
  for (int iv = 0; iv < grid.nv; ++iv) {
    for (int iu = 0; iu < grid.nu; ++iu) {
      const double v = grid.lux[static_cast<std::size_t>(iv) * grid.nu + iu];
      const Rgb8 c = std::isnan(v) ? kNoPointGrey : ColourMap(scale.Fraction(v));
      const int x0 = l.map_x + iu * s, y0 = l.map_y + (grid.nv - 1 - iv) * s;
      for (int y = 0; y < s; ++y) {
        for (int x = 0; x < s; ++x) img.Set(x0 + x, y0 + y, c);
      }
    }
  }
  // Isolines through the cell centres: (u, v) is at the centre of cell
  // (u, v)'s block.
  const int thickness = s >= 12 ? 2 : 1;
  for (double level : scale.levels) {
    for (const ContourSegment& seg : ContourSegments(grid.nu, grid.nv, grid.lux, level)) {
      auto px = [&](double u) { return l.map_x + (u + 0.5) * s; };
      auto py = [&](double v) { return l.map_y + (grid.nv - 0.5 - v) * s; };
      DrawLine(&img, px(seg.u0), py(seg.v0), px(seg.u1), py(seg.v1), kContour, thickness);
    }
  }
  DrawFrame(&img, l, scale, title, text);
  return img;
}

// ------------------------------------------------------------ overlay --

namespace {

Vec3 Point3(const google::protobuf::RepeatedField<double>& v, int k) {
  return {v[3 * k], v[3 * k + 1], v[3 * k + 2]};
}

Vec3 FromProto(const v1::Vec3& v) { return {v.x(), v.y(), v.z()}; }

// Any unit vector perpendicular to n.
Vec3 Tangent(Vec3 n) {
  const Vec3 a = std::abs(n.x) < 0.9 ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
  return Normalize(Cross(n, a));
}

}  // namespace

StatusOr<RgbImage> OverlayIlluminance(const RgbImage& view, std::span<const float> depth,
                                      const Camera& camera, const v1::CalcObjectStatus& object,
                                      std::span<const float> lux, const PlotStats& stats,
                                      const std::string& title) {
  const int w = view.width, h = view.height;
  if (w <= 0 || h <= 0 ||
      view.rgb.size() != 3 * static_cast<std::size_t>(w) * static_cast<std::size_t>(h) ||
      depth.size() != static_cast<std::size_t>(w) * static_cast<std::size_t>(h)) {
    return InvalidArgumentError("overlay: the view's pixels and depths do not match its size");
  }
  const int n = object.positions_m_size() / 3;
  if (object.positions_m_size() != 3 * n || object.normals_size() != 3 * n ||
      lux.size() != static_cast<std::size_t>(n)) {
    return InvalidArgumentError("overlay: " + object.object().name() + " has " +
                                std::to_string(object.positions_m_size()) + " coordinates, " +
                                std::to_string(object.normals_size()) + " normal values and " +
                                std::to_string(lux.size()) + " lux values");
  }
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (float v : lux) {
    lo = std::min(lo, static_cast<double>(v));
    hi = std::max(hi, static_cast<double>(v));
  }
  if (n == 0) lo = hi = 0;
  const ColourScale scale = ScaleFor(lo, hi);
  const std::string text = StatsText(stats);
  const PlotLayout l = LayoutAround(w, h, text);
  RgbImage img(l.width, l.height, kBackground);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) img.Set(l.map_x + x, l.map_y + y, view.At(x, y));
  }
  auto depth_at = [&](int x, int y) {
    return depth[static_cast<std::size_t>(y) * static_cast<std::size_t>(w) +
                 static_cast<std::size_t>(x)];
  };
  constexpr double kAlpha = 0.65;
  const bool grid = object.nu() > 0 && object.nv() > 0 && object.cells_size() == n;
  const Vec3 u_dir = FromProto(object.u_dir()), v_dir = FromProto(object.v_dir());
  for (int k = 0; k < n; ++k) {
    const Vec3 centre = Point3(object.positions_m(), k);
    const Rgb8 colour = ColourMap(scale.Fraction(lux[static_cast<std::size_t>(k)]));
    const std::optional<ProjectedPoint> pc = Project(camera, w, h, centre);
    if (!pc) continue;
    Vec3 hu{}, hv{};
    const double area = k < object.areas_m2_size() ? object.areas_m2(k) : 0.0;
    if (grid && Length(u_dir) > 0.5 && Length(v_dir) > 0.5) {
      hu = 0.5 * object.cell_u_m() * u_dir;
      hv = 0.5 * object.cell_v_m() * v_dir;
    } else if (area > 0) {
      const Vec3 normal = Normalize(Point3(object.normals(), k));
      hu = 0.5 * std::sqrt(area) * Tangent(normal);
      hv = 0.5 * std::sqrt(area) * Normalize(Cross(normal, hu));
    }
    // The test against the picture's depth allows for the cell's own size
    // (a tilted cell is nearer at one end) and float distances.
    const double slack = Length(hu) + Length(hv) + 1e-3 * pc->distance_m + 1e-4;
    auto visible = [&](int x, int y) {
      if (x < 0 || y < 0 || x >= w || y >= h) return false;
      return pc->distance_m <= depth_at(x, y) + slack;
    };
    if (Length(hu) == 0) {  // a point: a disc 7 pixels across
      const int cx = static_cast<int>(std::floor(pc->x)), cy = static_cast<int>(std::floor(pc->y));
      for (int dy = -3; dy <= 3; ++dy) {
        for (int dx = -3; dx <= 3; ++dx) {
          if (dx * dx + dy * dy > 10 || !visible(cx + dx, cy + dy)) continue;
          img.Blend(l.map_x + cx + dx, l.map_y + cy + dy, colour, kAlpha);
        }
      }
      continue;
    }
    const Vec3 corner3[4] = {centre - hu - hv, centre + hu - hv, centre + hu + hv,
                             centre - hu + hv};
    double qx[4], qy[4];
    bool ok = true;
    for (int c = 0; c < 4 && ok; ++c) {
      const std::optional<ProjectedPoint> p = Project(camera, w, h, corner3[c]);
      ok = p.has_value();
      if (ok) {
        qx[c] = p->x;
        qy[c] = p->y;
      }
    }
    if (!ok) continue;
    const int x0 = std::max(0, static_cast<int>(std::floor(*std::min_element(qx, qx + 4))));
    const int x1 = std::min(w - 1, static_cast<int>(std::ceil(*std::max_element(qx, qx + 4))));
    const int y0 = std::max(0, static_cast<int>(std::floor(*std::min_element(qy, qy + 4))));
    const int y1 = std::min(h - 1, static_cast<int>(std::ceil(*std::max_element(qy, qy + 4))));
    if (x1 - x0 > 4 * w || y1 - y0 > 4 * h) continue;
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) {
        // Inside the convex quadrilateral, whichever way it winds.
        const double px = x + 0.5, py = y + 0.5;
        int sign = 0;
        bool inside = true;
        for (int e = 0; e < 4 && inside; ++e) {
          const int f = (e + 1) % 4;
          const double cross = (qx[f] - qx[e]) * (py - qy[e]) - (qy[f] - qy[e]) * (px - qx[e]);
          const int s = cross > 0 ? 1 : (cross < 0 ? -1 : 0);
          if (s != 0 && sign != 0 && s != sign) inside = false;
          if (s != 0) sign = s;
        }
        if (inside && visible(x, y)) img.Blend(l.map_x + x, l.map_y + y, colour, kAlpha);
      }
    }
  }
  if (grid && Length(u_dir) > 0.5 && Length(v_dir) > 0.5) {
    StatusOr<GridValues> values = GridValuesOf(object, lux);
    if (values.ok()) {
      const Vec3 origin = FromProto(object.origin_m());
      auto where = [&](double u, double v) {
        return origin + (u + 0.5) * object.cell_u_m() * u_dir +
               (v + 0.5) * object.cell_v_m() * v_dir;
      };
      for (double level : scale.levels) {
        for (const ContourSegment& seg :
             ContourSegments(values->nu, values->nv, values->lux, level)) {
          const std::optional<ProjectedPoint> a = Project(camera, w, h, where(seg.u0, seg.v0));
          const std::optional<ProjectedPoint> b = Project(camera, w, h, where(seg.u1, seg.v1));
          if (!a || !b) continue;
          const double d = std::max(a->distance_m, b->distance_m);
          const double slack = object.cell_u_m() + object.cell_v_m() + 1e-3 * d;
          DrawLine(&img, l.map_x + a->x, l.map_y + a->y, l.map_x + b->x, l.map_y + b->y, kContour,
                   1, [&](int x, int y) {
                     const int vx = x - l.map_x, vy = y - l.map_y;
                     return vx >= 0 && vy >= 0 && vx < w && vy < h && d <= depth_at(vx, vy) + slack;
                   });
        }
      }
    }
  }
  DrawFrame(&img, l, scale, title, text);
  return img;
}

}  // namespace relight::client
