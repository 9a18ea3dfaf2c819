#include "server/engine/calc_grid.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace relight::engine {
namespace {

// The cap on p: EN 12464-1 never asks for a coarser grid than 10 m.
constexpr double kMaxSpacingM = 10;

StatusOr<double> SpacingFor(double spacing_m, double longer_side_m) {
  if (!std::isfinite(spacing_m) || spacing_m < 0) {
    return InvalidArgumentError("grid: spacing_m " + std::to_string(spacing_m) +
                                " is negative or not finite");
  }
  return spacing_m > 0 ? spacing_m : En12464GridSpacing(longer_side_m);
}

// Cells along a side of length len at spacing p (at least one).
StatusOr<int> Cells(double len, double p) {
  const double c = std::ceil(len / p);
  // A side that is a whole number of spacings up to rounding gets exactly
  // that many cells (10 m at 1 m spacing: 10, not 11).
  const double exact = std::round(len / p);
  const double cells = std::abs(len / p - exact) < 1e-9 * std::max(1.0, exact) ? exact : c;
  if (!(cells <= double(kMaxGridPoints))) {
    return InvalidArgumentError("grid: more than " + std::to_string(kMaxGridPoints) + " points");
  }
  return std::max(1, static_cast<int>(cells));
}

}  // namespace

double En12464GridSpacing(double longer_side_m) {
  if (!(longer_side_m > 0) || !std::isfinite(longer_side_m)) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  return std::min(kMaxSpacingM, 0.2 * std::pow(5.0, std::log10(longer_side_m)));
}

StatusOr<CalcGrid> PlanarGrid(Vec3 origin, Vec3 u, Vec3 v, double spacing_m) {
  if (!IsFinite(origin) || !IsFinite(u) || !IsFinite(v)) {
    return InvalidArgumentError("grid: origin or edge vectors not finite");
  }
  const double lu = Length(u), lv = Length(v);
  const Vec3 uxv = Cross(u, v);
  if (!(lu > 0) || !(lv > 0) || !(Length(uxv) > 1e-12 * lu * lv)) {
    return InvalidArgumentError("grid: edge vectors " + u.ToString() + " and " + v.ToString() +
                                " are zero or parallel");
  }
  RELIGHT_ASSIGN_OR_RETURN(const double p, SpacingFor(spacing_m, std::max(lu, lv)));
  RELIGHT_ASSIGN_OR_RETURN(const int nu, Cells(lu, p));
  RELIGHT_ASSIGN_OR_RETURN(const int nv, Cells(lv, p));
  if (int64_t(nu) * int64_t(nv) > kMaxGridPoints) {
    return InvalidArgumentError("grid: " + std::to_string(int64_t(nu) * nv) + " points exceed " +
                                std::to_string(kMaxGridPoints));
  }
  CalcGrid g;
  g.nu = nu;
  g.nv = nv;
  g.spacing_m = p;
  g.cell_u_m = lu / nu;
  g.cell_v_m = lv / nv;
  g.origin_m = origin;
  g.u_dir = (1 / lu) * u;
  g.v_dir = (1 / lv) * v;
  const Vec3 normal = Normalize(uxv);
  const double cell_area = Length(uxv) / (double(nu) * double(nv));
  g.points.reserve(std::size_t(nu) * std::size_t(nv));
  g.area_m2.assign(std::size_t(nu) * std::size_t(nv), cell_area);
  g.cell.reserve(std::size_t(nu) * std::size_t(nv));
  for (int b = 0; b < nv; ++b) {
    for (int a = 0; a < nu; ++a) {
      g.points.push_back({origin + ((a + 0.5) / nu) * u + ((b + 0.5) / nv) * v, normal});
      g.cell.push_back(static_cast<uint32_t>(b * nu + a));
    }
  }
  return g;
}

StatusOr<CalcGrid> HorizontalGrid(double x0, double y0, double x1, double y1, double z,
                                  double spacing_m) {
  if (!(x0 < x1) || !(y0 < y1) || !std::isfinite(x0) || !std::isfinite(x1) || !std::isfinite(y0) ||
      !std::isfinite(y1) || !std::isfinite(z)) {
    return InvalidArgumentError("grid: need finite x0 < x1 and y0 < y1");
  }
  return PlanarGrid({x0, y0, z}, {x1 - x0, 0, 0}, {0, y1 - y0, 0}, spacing_m);
}

StatusOr<CalcGrid> PolygonGrid(std::span<const Vec3> polygon, double spacing_m) {
  const int m = static_cast<int>(polygon.size());
  if (m < 3) return InvalidArgumentError("grid: a polygon needs at least 3 vertices");
  Vec3 nsum;
  for (int a = 0; a < m; ++a) {
    if (!IsFinite(polygon[std::size_t(a)])) {
      return InvalidArgumentError("grid: polygon vertex " + std::to_string(a) + " is not finite");
    }
    const Vec3 p = polygon[std::size_t(a)], q = polygon[std::size_t((a + 1) % m)];
    nsum += Vec3{(p.y - q.y) * (p.z + q.z), (p.z - q.z) * (p.x + q.x), (p.x - q.x) * (p.y + q.y)};
  }
  double size = 0;
  for (int a = 1; a < m; ++a) size = std::max(size, Length(polygon[std::size_t(a)] - polygon[0]));
  if (!(Length(nsum) > 1e-12 * size * size)) {
    return InvalidArgumentError("grid: the polygon is degenerate");
  }
  const Vec3 n = Normalize(nsum);
  Vec3 eu;
  for (int a = 1; a < m && !(Length(eu) > 0); ++a) eu = polygon[std::size_t(a)] - polygon[0];
  eu = Normalize(eu - Dot(eu, n) * n);
  const Vec3 ev = Cross(n, eu);
  std::vector<double> pu(polygon.size()), pv(polygon.size());
  double u0 = INFINITY, u1 = -INFINITY, v0 = INFINITY, v1 = -INFINITY;
  for (int a = 0; a < m; ++a) {
    const Vec3 d = polygon[std::size_t(a)] - polygon[0];
    if (std::abs(Dot(d, n)) > 1e-6 * size) {
      return InvalidArgumentError("grid: polygon vertex " + std::to_string(a) +
                                  " is off the polygon's plane");
    }
    pu[std::size_t(a)] = Dot(d, eu);
    pv[std::size_t(a)] = Dot(d, ev);
    u0 = std::min(u0, pu[std::size_t(a)]);
    u1 = std::max(u1, pu[std::size_t(a)]);
    v0 = std::min(v0, pv[std::size_t(a)]);
    v1 = std::max(v1, pv[std::size_t(a)]);
  }
  RELIGHT_ASSIGN_OR_RETURN(CalcGrid rect, PlanarGrid(polygon[0] + u0 * eu + v0 * ev, (u1 - u0) * eu,
                                                     (v1 - v0) * ev, spacing_m));
  CalcGrid g;
  g.nu = rect.nu;
  g.nv = rect.nv;
  g.spacing_m = rect.spacing_m;
  g.cell_u_m = rect.cell_u_m;
  g.cell_v_m = rect.cell_v_m;
  g.origin_m = rect.origin_m;
  g.u_dir = rect.u_dir;
  g.v_dir = rect.v_dir;
  for (std::size_t i = 0; i < rect.points.size(); ++i) {
    const Vec3 d = rect.points[i].position_m - polygon[0];
    const double x = Dot(d, eu), y = Dot(d, ev);
    bool inside = false;  // even-odd crossings of the ray +u from (x, y)
    for (int a = 0, b = m - 1; a < m; b = a++) {
      const double ya = pv[std::size_t(a)], yb = pv[std::size_t(b)];
      if ((ya > y) != (yb > y)) {
        const double xc =
            pu[std::size_t(a)] + (y - ya) / (yb - ya) * (pu[std::size_t(b)] - pu[std::size_t(a)]);
        if (x < xc) inside = !inside;
      }
    }
    if (inside) {
      g.points.push_back(rect.points[i]);
      g.area_m2.push_back(rect.area_m2[i]);
      g.cell.push_back(rect.cell[i]);
    }
  }
  return g;
}

std::string CalcGrid::ToString() const {
  char buf[160];
  std::snprintf(buf, sizeof(buf), "%zu points, %d x %d cells of %.3f x %.3f m (spacing %.3f m)",
                points.size(), nu, nv, cell_u_m, cell_v_m, spacing_m);
  return buf;
}

StatusOr<IlluminanceStats> ComputeIlluminanceStats(std::span<const float> e,
                                                   std::span<const double> area_m2) {
  if (e.size() != area_m2.size() || e.empty()) {
    return InvalidArgumentError("illuminance stats: " + std::to_string(e.size()) + " values and " +
                                std::to_string(area_m2.size()) + " areas");
  }
  IlluminanceStats s;
  s.emin = INFINITY;
  s.emax = -INFINITY;
  double sum = 0;
  for (std::size_t i = 0; i < e.size(); ++i) {
    const double a = area_m2[i], v = e[i];
    if (!std::isfinite(v) || !std::isfinite(a) || a < 0) {
      return InvalidArgumentError("illuminance stats: point " + std::to_string(i) +
                                  " has a non-finite value or a bad area");
    }
    sum += a * v;
    s.area += a;
    s.emin = std::min(s.emin, v);
    s.emax = std::max(s.emax, v);
  }
  if (!(s.area > 0)) return InvalidArgumentError("illuminance stats: the areas sum to 0");
  s.em = sum / s.area;
  s.u0 = s.em != 0 ? s.emin / s.em : 0;
  s.emin_over_emax = s.emax != 0 ? s.emin / s.emax : 0;
  return s;
}

std::string IlluminanceStats::ToString() const {
  char buf[192];
  std::snprintf(buf, sizeof(buf),
                "Em %.4g lx, Emin %.4g, Emax %.4g, U0 %.3f, Emin/Emax %.3f over %.4g m^2", em, emin,
                emax, u0, emin_over_emax, area);
  return buf;
}

}  // namespace relight::engine
