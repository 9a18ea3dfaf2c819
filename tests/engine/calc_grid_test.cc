// EN 12464-1 grids and illuminance statistics: the spacing rule at its
// published points, point counts, the half-cell inset, cell areas, the
// polygon variant, and the statistics of a hand-computed grid.
#include "server/engine/calc_grid.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace relight::engine {
namespace {

TEST(En12464GridSpacingTest, PublishedPointsAndTheCap) {
  EXPECT_NEAR(En12464GridSpacing(1), 0.2, 1e-12);
  EXPECT_NEAR(En12464GridSpacing(10), 1.0, 1e-12);
  EXPECT_NEAR(En12464GridSpacing(100), 5.0, 1e-12);
  EXPECT_NEAR(En12464GridSpacing(2), 0.2 * std::pow(5.0, std::log10(2.0)), 1e-12);  // 0.324
  EXPECT_EQ(En12464GridSpacing(1000), 10.0);  // 25 m by the formula, capped
  EXPECT_EQ(En12464GridSpacing(1e6), 10.0);
  EXPECT_TRUE(std::isnan(En12464GridSpacing(0)));
  EXPECT_TRUE(std::isnan(En12464GridSpacing(-1)));
}

TEST(CalcGridTest, HorizontalGridCountsAndHalfCellInset) {
  // 10 x 6 m at the EN rule: p = 1 m from the longer side, 10 x 6 cells.
  StatusOr<CalcGrid> g = HorizontalGrid(0, 0, 10, 6, 0.8);
  ASSERT_TRUE(g.ok()) << g.status().ToString();
  EXPECT_EQ(g->nu, 10);
  EXPECT_EQ(g->nv, 6);
  ASSERT_EQ(g->points.size(), 60u);
  EXPECT_NEAR(g->spacing_m, 1.0, 1e-12);
  EXPECT_NEAR(g->points[0].position_m.x, 0.5, 1e-12);
  EXPECT_NEAR(g->points[0].position_m.y, 0.5, 1e-12);
  EXPECT_NEAR(g->points[0].position_m.z, 0.8, 1e-12);
  EXPECT_NEAR(g->points.back().position_m.x, 9.5, 1e-12);
  EXPECT_NEAR(g->points.back().position_m.y, 5.5, 1e-12);
  for (std::size_t i = 0; i < g->points.size(); ++i) {
    EXPECT_EQ(g->points[i].normal, (Vec3{0, 0, 1}));
    EXPECT_NEAR(g->area_m2[i], 1.0, 1e-12);
  }

  // 1 m square at the rule: p = 0.2, exactly 5 x 5 (not 6 from rounding).
  g = HorizontalGrid(2, 3, 3, 4, 0);
  ASSERT_TRUE(g.ok());
  EXPECT_EQ(g->nu, 5);
  EXPECT_EQ(g->nv, 5);
  EXPECT_NEAR(g->points[0].position_m.x, 2.1, 1e-12);
  EXPECT_NEAR(g->points[0].position_m.y, 3.1, 1e-12);

  // 7 x 3 m at 2 m: ceil gives 4 x 2 cells of 1.75 x 1.5 m, inset half each.
  g = HorizontalGrid(0, 0, 7, 3, 0, 2.0);
  ASSERT_TRUE(g.ok());
  EXPECT_EQ(g->nu, 4);
  EXPECT_EQ(g->nv, 2);
  EXPECT_NEAR(g->cell_u_m, 1.75, 1e-12);
  EXPECT_NEAR(g->cell_v_m, 1.5, 1e-12);
  EXPECT_NEAR(g->points[0].position_m.x, 0.875, 1e-12);
  EXPECT_NEAR(g->points[0].position_m.y, 0.75, 1e-12);
  double area = 0;
  for (double a : g->area_m2) area += a;
  EXPECT_NEAR(area, 21, 1e-9);
}

TEST(CalcGridTest, PlanarGridOnAWallFacesUCrossV) {
  // A 4 x 2.5 m wall in the plane y = 0, u along +x, v up: normal -y.
  StatusOr<CalcGrid> g = PlanarGrid({0, 0, 0}, {4, 0, 0}, {0, 0, 2.5}, 0.5);
  ASSERT_TRUE(g.ok()) << g.status().ToString();
  EXPECT_EQ(g->points.size(), 8u * 5u);
  EXPECT_NEAR(Length(g->points[0].normal - Vec3{0, -1, 0}), 0, 1e-12);
  EXPECT_NEAR(g->points[0].position_m.x, 0.25, 1e-12);
  EXPECT_NEAR(g->points[0].position_m.z, 0.25, 1e-12);
  EXPECT_NEAR(g->area_m2[0], 0.25, 1e-12);
}

TEST(CalcGridTest, PolygonGridKeepsPointsInside) {
  // An L of 3 x 3 less its 2 x 2 top-right corner (area 5) at 1 m spacing:
  // 5 of the 9 cell centres are inside.
  const std::vector<Vec3> l = {{0, 0, 0}, {3, 0, 0}, {3, 1, 0}, {1, 1, 0}, {1, 3, 0}, {0, 3, 0}};
  StatusOr<CalcGrid> g = PolygonGrid(l, 1.0);
  ASSERT_TRUE(g.ok()) << g.status().ToString();
  EXPECT_EQ(g->nu, 3);
  EXPECT_EQ(g->nv, 3);
  ASSERT_EQ(g->points.size(), 5u);
  double area = 0;
  for (std::size_t i = 0; i < g->points.size(); ++i) {
    const Vec3 p = g->points[i].position_m;
    EXPECT_TRUE(p.x < 1 || p.y < 1) << p.ToString();
    EXPECT_NEAR(Length(g->points[i].normal - Vec3{0, 0, 1}), 0, 1e-12);
    area += g->area_m2[i];
  }
  EXPECT_NEAR(area, 5, 1e-9);
  EXPECT_FALSE(PolygonGrid(std::vector<Vec3>{{0, 0, 0}, {1, 0, 0}}, 1.0).ok());
  EXPECT_FALSE(PolygonGrid(std::vector<Vec3>{{0, 0, 0}, {1, 0, 0}, {1, 1, 0.5}, {0, 1, 0}}).ok());
}

TEST(CalcGridTest, BadGridsAreInvalidArguments) {
  EXPECT_FALSE(HorizontalGrid(1, 0, 0, 1, 0).ok());
  EXPECT_FALSE(HorizontalGrid(0, 0, 1, 1, 0, -1).ok());
  EXPECT_FALSE(PlanarGrid({0, 0, 0}, {1, 0, 0}, {2, 0, 0}).ok());  // parallel
  EXPECT_FALSE(HorizontalGrid(0, 0, 10000, 10000, 0, 1).ok());     // 10^8 points
}

TEST(IlluminanceStatsTest, HandComputedGrid) {
  // Four points, areas 1, 1, 2, 4: Em = (100 + 200 + 2 x 300 + 4 x 50) / 8
  // = 137.5; Emin 50, Emax 300, U0 = 50 / 137.5, Emin / Emax = 1/6.
  const std::vector<float> e = {100, 200, 300, 50};
  const std::vector<double> a = {1, 1, 2, 4};
  StatusOr<IlluminanceStats> s = ComputeIlluminanceStats(e, a);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_NEAR(s->em, 137.5, 1e-12);
  EXPECT_EQ(s->emin, 50);
  EXPECT_EQ(s->emax, 300);
  EXPECT_NEAR(s->u0, 50 / 137.5, 1e-12);
  EXPECT_NEAR(s->emin_over_emax, 1.0 / 6, 1e-12);
  EXPECT_EQ(s->area, 8);
  EXPECT_FALSE(ComputeIlluminanceStats(e, std::vector<double>{1, 1}).ok());
  EXPECT_FALSE(ComputeIlluminanceStats({}, {}).ok());
  EXPECT_FALSE(ComputeIlluminanceStats(e, std::vector<double>{0, 0, 0, 0}).ok());
}

}  // namespace
}  // namespace relight::engine
