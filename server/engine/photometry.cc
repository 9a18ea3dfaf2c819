// The photometric web: validation, bilinear lookup and the exact integral of
// the bilinear interpolant (so the reported flux is the flux that Intensity
// distributes). The file parsers are photometry_ies.cc and
// photometry_eulumdat.cc.
#include "server/engine/photometry.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace relight::engine {
namespace {

constexpr double kDeg = std::numbers::pi / 180;

std::string Where(const PhotometricTable& t) {
  return t.source_name.empty() ? std::string("photometry") : t.source_name;
}

// Index k with a[k] <= x <= a[k + 1] (clamped to the ends) and the weight of
// a[k + 1]. REQUIRES a.size() >= 2, ascending.
std::pair<std::size_t, double> Bracket(const std::vector<double>& a, double x) {
  if (x <= a.front()) return {0, 0.0};
  if (x >= a.back()) return {a.size() - 2, 1.0};
  const std::size_t k =
      static_cast<std::size_t>(std::upper_bound(a.begin(), a.end(), x) - a.begin()) - 1;
  const double span = a[k + 1] - a[k];
  return {k, span > 0 ? (x - a[k]) / span : 0.0};
}

Status CheckAscending(const std::vector<double>& a, double lo, double hi, const std::string& where,
                      const char* what) {
  if (a.empty()) return InvalidArgumentError(where + ": no " + what + " angles");
  for (std::size_t k = 0; k < a.size(); ++k) {
    if (!std::isfinite(a[k]) || a[k] < lo - 1e-9 || a[k] > hi + 1e-9) {
      return InvalidArgumentError(where + ": " + what + " angle " + std::to_string(k) + " = " +
                                  std::to_string(a[k]) + " is outside [" + std::to_string(lo) +
                                  ", " + std::to_string(hi) + "]");
    }
    if (k > 0 && !(a[k] > a[k - 1])) {
      return InvalidArgumentError(where + ": " + what + " angles are not ascending at index " +
                                  std::to_string(k) + " (" + std::to_string(a[k - 1]) + ", " +
                                  std::to_string(a[k]) + ")");
    }
  }
  return OkStatus();
}

// integral over [g0, g1] of the linear f (f0 at g0, f1 at g1) times sin(g)
// (type C) or cos(g) (type B), exactly. Angles in radians.
double LinearTimesSin(double g0, double g1, double f0, double f1) {
  const double h = g1 - g0;
  if (h <= 0) return 0;
  const double b = (f1 - f0) / h;
  // int (f0 + b (g - g0)) sin g dg = f0 (cos g0 - cos g1)
  //   + b (-(g1 - g0) cos g1 + sin g1 - sin g0)
  return f0 * (std::cos(g0) - std::cos(g1)) + b * (-h * std::cos(g1) + std::sin(g1) - std::sin(g0));
}
double LinearTimesCos(double g0, double g1, double f0, double f1) {
  const double h = g1 - g0;
  if (h <= 0) return 0;
  const double b = (f1 - f0) / h;
  // int (f0 + b (g - g0)) cos g dg = f0 (sin g1 - sin g0)
  //   + b ((g1 - g0) sin g1 + cos g1 - cos g0)
  return f0 * (std::sin(g1) - std::sin(g0)) + b * (h * std::sin(g1) + std::cos(g1) - std::cos(g0));
}

}  // namespace

Photometry::Photometry(PhotometricTable table) : table_(std::move(table)) {
  max_cd_ = table_.cd.empty() ? 0 : *std::max_element(table_.cd.begin(), table_.cd.end());
  flux_lm_ = Integrate();
}

StatusOr<Photometry> Photometry::FromTable(PhotometricTable t) {
  const std::string where = Where(t);
  const bool c = t.type == PhotometricType::kC;
  RELIGHT_RETURN_IF_ERROR(
      CheckAscending(t.planes_deg, c ? 0 : -180, c ? 360 : 180, where, c ? "C" : "H"));
  RELIGHT_RETURN_IF_ERROR(
      CheckAscending(t.angles_deg, c ? 0 : -90, c ? 180 : 90, where, c ? "gamma" : "V"));
  if (!c && t.planes_deg.size() < 2) {
    return InvalidArgumentError(where + ": type B needs at least two H angles");
  }
  if (t.angles_deg.size() < 2 && !(c && t.angles_deg.size() == 1)) {
    return InvalidArgumentError(where + ": needs at least two vertical angles");
  }
  const std::size_t want = t.planes_deg.size() * t.angles_deg.size();
  if (t.cd.size() != want) {
    return InvalidArgumentError(where + ": " + std::to_string(t.cd.size()) +
                                " candela values for " + std::to_string(t.planes_deg.size()) +
                                " planes x " + std::to_string(t.angles_deg.size()) + " angles");
  }
  for (std::size_t k = 0; k < t.cd.size(); ++k) {
    if (!std::isfinite(t.cd[k]) || t.cd[k] < 0) {
      return InvalidArgumentError(where + ": candela value " + std::to_string(k) + " (plane " +
                                  std::to_string(t.planes_deg[k / t.angles_deg.size()]) +
                                  ", angle " +
                                  std::to_string(t.angles_deg[k % t.angles_deg.size()]) +
                                  ") = " + std::to_string(t.cd[k]) + " is negative or not finite");
    }
  }
  if (t.tilt_deg.size() != t.tilt_factor.size()) {
    return InvalidArgumentError(where + ": TILT has " + std::to_string(t.tilt_deg.size()) +
                                " angles but " + std::to_string(t.tilt_factor.size()) + " factors");
  }
  if (!t.tilt_deg.empty()) {
    RELIGHT_RETURN_IF_ERROR(CheckAscending(t.tilt_deg, 0, 180, where, "TILT"));
    for (double f : t.tilt_factor) {
      if (!std::isfinite(f) || f < 0) {
        return InvalidArgumentError(where + ": TILT factor " + std::to_string(f) +
                                    " is negative or not finite");
      }
    }
  }
  const LuminousOpening& o = t.opening;
  for (double v : {o.length_m, o.width_m, o.height_m}) {
    if (!std::isfinite(v) || v < 0) {
      return InvalidArgumentError(where + ": luminous opening dimension " + std::to_string(v) +
                                  " is negative or not finite");
    }
  }
  // Finite candela can still integrate to an infinite flux (values near
  // DBL_MAX), which would turn every illuminance into inf or NaN.
  Photometry p(std::move(t));
  if (!std::isfinite(p.flux_lm_)) {
    return InvalidArgumentError(where + ": the candela values are too large (the flux overflows)");
  }
  return p;
}

Photometry Photometry::Isotropic(double lumens) {
  PhotometricTable t;
  t.type = PhotometricType::kC;
  t.planes_deg = {0};
  t.angles_deg = {0, 180};
  const double cd = lumens / (4 * std::numbers::pi);
  t.cd = {cd, cd};
  t.stated_lumens = lumens;
  t.format = "isotropic";
  t.source_name = "isotropic:" + std::to_string(lumens);
  return Photometry(std::move(t));
}

double Photometry::IntensityAt(double plane_deg, double angle_deg) const {
  const std::vector<double>& planes = table_.planes_deg;
  const std::vector<double>& angles = table_.angles_deg;
  const std::size_t na = angles.size();
  constexpr double kEps = 1e-9;
  // One angle: constant along the plane (as Integrate takes it), not a
  // spike at that one angle.
  if (na > 1 && (angle_deg < angles.front() - kEps || angle_deg > angles.back() + kEps)) return 0;
  // Along one plane p: linear in the angle.
  auto along = [&](std::size_t p) {
    if (na == 1) return table_.cd[p];
    const auto [k, w] = Bracket(angles, angle_deg);
    return (1 - w) * table_.cd[p * na + k] + w * table_.cd[p * na + k + 1];
  };
  if (planes.size() == 1) return along(0);
  if (table_.type == PhotometricType::kB) {
    if (plane_deg < planes.front() - kEps || plane_deg > planes.back() + kEps) return 0;
    const auto [k, w] = Bracket(planes, plane_deg);
    return (1 - w) * along(k) + w * along(k + 1);
  }
  // Type C: periodic in C.
  double c = std::fmod(plane_deg, 360.0);
  if (c < 0) c += 360;
  if (c < planes.front()) c += 360;  // a table not starting at 0 wraps
  if (c <= planes.back()) {
    const auto [k, w] = Bracket(planes, c);
    return (1 - w) * along(k) + w * along(k + 1);
  }
  // Between the last plane and the first + 360.
  const double span = planes.front() + 360 - planes.back();
  const double w = span > 0 ? (c - planes.back()) / span : 0;
  return (1 - w) * along(planes.size() - 1) + w * along(0);
}

double Photometry::Intensity(Vec3 d) const {
  const double w = std::clamp(d.z, -1.0, 1.0);
  if (table_.type == PhotometricType::kB) {
    const double h = std::atan2(d.x, d.z) / kDeg;
    const double v = std::asin(std::clamp(d.y, -1.0, 1.0)) / kDeg;
    return IntensityAt(h, v);
  }
  const double gamma = std::acos(w) / kDeg;
  // A rotationally symmetric table (one plane) needs no C angle; the direct
  // pass spends most of its time in these lookups.
  if (table_.planes_deg.size() == 1) return IntensityAt(0, gamma);
  const double c = (d.x == 0 && d.y == 0) ? 0.0 : std::atan2(d.y, d.x) / kDeg;
  return IntensityAt(c, gamma);
}

double Photometry::TiltFactor(double tilt_deg) const {
  if (table_.tilt_deg.empty()) return 1;
  if (table_.tilt_deg.size() == 1) return table_.tilt_factor[0];
  const auto [k, w] = Bracket(table_.tilt_deg, tilt_deg);
  return (1 - w) * table_.tilt_factor[k] + w * table_.tilt_factor[k + 1];
}

double Photometry::Integrate() const {
  const std::vector<double>& planes = table_.planes_deg;
  const std::vector<double>& angles = table_.angles_deg;
  const std::size_t na = angles.size();
  const bool c = table_.type == PhotometricType::kC;
  auto weight = c ? LinearTimesSin : LinearTimesCos;
  // integral over the angle of plane p's profile times sin / cos.
  auto profile = [&](std::size_t p) {
    if (na == 1) {
      // One gamma: taken as constant over the sphere (a degenerate table).
      return table_.cd[p] * 2.0;
    }
    double s = 0;
    for (std::size_t a = 0; a + 1 < na; ++a) {
      s += weight(angles[a] * kDeg, angles[a + 1] * kDeg, table_.cd[p * na + a],
                  table_.cd[p * na + a + 1]);
    }
    return s;
  };
  if (planes.size() == 1) return 2 * std::numbers::pi * profile(0);
  // The interpolant is linear in the plane angle between neighbouring planes,
  // so each plane interval contributes its width times the mean of its two
  // profiles (exact).
  double flux = 0;
  for (std::size_t p = 0; p + 1 < planes.size(); ++p) {
    flux += (planes[p + 1] - planes[p]) * kDeg * 0.5 * (profile(p) + profile(p + 1));
  }
  if (c) {
    const double wrap = planes.front() + 360 - planes.back();
    if (wrap > 0) flux += wrap * kDeg * 0.5 * (profile(planes.size() - 1) + profile(0));
  }
  return flux;
}

}  // namespace relight::engine
