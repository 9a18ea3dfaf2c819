// Pieces shared by the photometric file parsers (photometry_ies.cc,
// photometry_eulumdat.cc); not part of the engine's interface.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdlib>
#include <initializer_list>
#include <string>
#include <string_view>
#include <vector>

#include "server/engine/photometry.h"

namespace relight::engine::photometry_parse {

// Counts above this are refused before anything is allocated for them, so a
// damaged or hostile file cannot ask for gigabytes. Real files stay far below
// (EULUMDAT allows 721 C planes and 361 gamma angles).
inline constexpr int kMaxAngles = 1000;

// All of `s` as a number. strtod, so "inf" and "nan" parse and the caller
// rejects them with the field named.
inline bool ParseNumber(std::string_view s, double& out) {
  if (s.empty() || s.size() > 64) return false;
  const std::string str(s);
  char* end = nullptr;
  out = std::strtod(str.c_str(), &end);
  return end == str.c_str() + str.size();
}

// `s` fit for a message: at most 24 characters, anything unprintable as '?'
// (a file may hold any bytes; the message goes back to a client).
inline std::string Quote(std::string_view s) {
  std::string out = "'";
  for (std::size_t k = 0; k < s.size() && k < 24; ++k) {
    const char c = s[k];
    out += (c >= 0x20 && c < 0x7f) ? c : '?';
  }
  if (s.size() > 24) out += "...";
  return out + "'";
}

inline std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r')) {
    s.remove_prefix(1);
  }
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) {
    s.remove_suffix(1);
  }
  return s;
}

// How a stored C plane is repeated around the circle: C -> offset + sign * C
// (mod 360). {1, 0} keeps the plane itself.
struct Mirror {
  double sign;
  double offset;
};
inline constexpr Mirror kSame{1, 0};
inline constexpr Mirror kAboutC0C180{-1, 360};   // C -> 360 - C
inline constexpr Mirror kAboutC90C270{-1, 180};  // C -> 180 - C
inline constexpr Mirror kHalfTurn{1, 180};       // C -> 180 + C

// Fills t.planes_deg / t.cd with the stored planes `planes` (profiles
// plane-major in `cd`, `na` values each) and their images under `mirrors`,
// sorted over [0, 360). Where two images land on the same angle the first
// mirror's wins (so kSame first keeps the file's own planes). When a plane at
// 0 results, a copy closes the circle at 360, so the table covers 0..360
// explicitly.
inline void ExpandCPlanes(const std::vector<double>& planes, const std::vector<double>& cd,
                          std::size_t na, std::initializer_list<Mirror> mirrors,
                          PhotometricTable& t) {
  struct Image {
    double angle;
    std::size_t order;  // mirror index, then plane: the tie-break
    std::size_t plane;
  };
  std::vector<Image> images;
  std::size_t m = 0;
  for (const Mirror& mirror : mirrors) {
    for (std::size_t p = 0; p < planes.size(); ++p) {
      double a = std::fmod(mirror.offset + mirror.sign * planes[p], 360.0);
      if (a < 0) a += 360;
      // On a 1e-9 degree grid, so images of one angle compare equal exactly.
      a = std::round(a * 1e9) / 1e9;
      if (a >= 360) a = 0;
      images.push_back({a, m * planes.size() + p, p});
    }
    ++m;
  }
  std::sort(images.begin(), images.end(), [](const Image& a, const Image& b) {
    return a.angle < b.angle || (a.angle == b.angle && a.order < b.order);
  });
  t.planes_deg.clear();
  t.cd.clear();
  auto add = [&](double angle, std::size_t p) {
    t.planes_deg.push_back(angle);
    t.cd.insert(t.cd.end(), cd.begin() + static_cast<std::ptrdiff_t>(p * na),
                cd.begin() + static_cast<std::ptrdiff_t>((p + 1) * na));
  };
  for (const Image& im : images) {
    if (!t.planes_deg.empty() && im.angle == t.planes_deg.back()) continue;
    add(im.angle, im.plane);
  }
  if (!images.empty() && images.front().angle == 0) add(360, images.front().plane);
}

}  // namespace relight::engine::photometry_parse
