// Calculation grids (EN 12464-1, section 4.4 and annex) and the statistics
// lighting standards ask of them.
//
// A grid divides a planar rectangle (or a polygon's bounding rectangle in
// its plane) into nu x nv equal cells, nu = ceil(side_u / p), nv =
// ceil(side_v / p), p the spacing (0: the EN 12464-1 rule from the longer
// side), and puts one CalcPoint at each cell centre, so the points are
// inset half a cell from the border; each point carries its cell's area,
// the weight of the area-weighted mean.
//
// Thread safety: the functions are pure. Grids are values.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "server/common/status.h"
#include "server/common/vec3.h"
#include "server/engine/calc_point.h"

namespace relight::engine {

// The most points one grid may have: a 1 km^2 plane at 1 m spacing. Callers
// multiply by the patch count for the factor matrix (point_gather.h).
constexpr int64_t kMaxGridPoints = 1'000'000;

// EN 12464-1 maximum grid spacing p = 0.2 x 5^log10(d) m for an area whose
// longer side is d m (d = 1: 0.2, 10: 1, 100: 5), capped at 10 m.
// REQUIRES: longer_side_m > 0 and finite (otherwise returns NaN).
double En12464GridSpacing(double longer_side_m);

struct CalcGrid {
  std::vector<CalcPoint> points;  // row by row: v outer, u inner
  std::vector<double> area_m2;    // per point, its cell's area
  std::vector<uint32_t> cell;     // per point, its cell iv * nu + iu (polygons skip some)
  int nu = 0, nv = 0;             // cells along u and v (polygons: of the bounding rectangle)
  double spacing_m = 0;           // the spacing asked for (or the EN rule's)
  double cell_u_m = 0, cell_v_m = 0;
  // The cells' frame: cell (iu, iv)'s point is origin_m + (iu + 0.5)
  // cell_u_m u_dir + (iv + 0.5) cell_v_m v_dir (u_dir, v_dir unit; for a
  // parallelogram they need not be perpendicular).
  Vec3 origin_m{}, u_dir{}, v_dir{};
  std::string ToString() const;
};

// The grid on the parallelogram origin + s u + t v, s, t in [0, 1], normal
// Normalize(u x v), cells of |u| / nu by |v| / nv (for perpendicular u and v
// a rectangle; a parallelogram's cells are its similar sub-parallelograms).
// spacing_m = 0 takes En12464GridSpacing(max(|u|, |v|)).
// Errors: INVALID_ARGUMENT for non-finite input, u or v zero or parallel, a
// negative or non-finite spacing, or more than kMaxGridPoints points.
StatusOr<CalcGrid> PlanarGrid(Vec3 origin, Vec3 u, Vec3 v, double spacing_m = 0);

// The horizontal work plane [x0, x1] x [y0, y1] at height z, normal +z.
// Errors: those of PlanarGrid, and INVALID_ARGUMENT unless x0 < x1, y0 < y1.
StatusOr<CalcGrid> HorizontalGrid(double x0, double y0, double x1, double y1, double z,
                                  double spacing_m = 0);

// The points of the grid on a planar polygon's bounding rectangle (u along
// its first edge, normal its Newell normal, so counter-clockwise polygons
// face their viewer) that lie inside the polygon (even-odd rule); each
// carries its whole cell's area, so the areas sum to the polygon's area to
// within the cells crossing its border. spacing_m = 0 takes the EN rule
// from the rectangle's longer side.
// Errors: INVALID_ARGUMENT for fewer than 3 or non-finite vertices, a
// degenerate or non-planar polygon (off its plane by more than 1e-6 of its
// size), and as PlanarGrid.
StatusOr<CalcGrid> PolygonGrid(std::span<const Vec3> polygon, double spacing_m = 0);

struct IlluminanceStats {
  double em = 0;              // area-weighted mean, lux
  double emin = 0;            // lux
  double emax = 0;            // lux
  double u0 = 0;              // uniformity Emin / Em (0 where Em is 0)
  double emin_over_emax = 0;  // 0 where Emax is 0
  double area = 0;            // m^2, the sum of the weights
  std::string ToString() const;
};

// Statistics of illuminance values e (one per point) weighted by area_m2.
// Errors: INVALID_ARGUMENT when the sizes differ, there are no points, a
// value is not finite, or a weight is negative, non-finite, or all are 0.
StatusOr<IlluminanceStats> ComputeIlluminanceStats(std::span<const float> e,
                                                   std::span<const double> area_m2);

}  // namespace relight::engine
