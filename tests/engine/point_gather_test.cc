// Point-to-patch factors and the gather against closed forms: the Howell
// factor of a parallel rectangle (centre, corner, outside, 10 mm from a
// wall), closure inside a closed box, a plate's shadow, and a uniformly
// emitting floor seen from the ceiling. Expected values come from the
// formulas, never from earlier output.
#include "server/engine/point_gather.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <utility>
#include <vector>

#include "server/engine/calc_grid.h"
#include "server/engine/form_factors.h"
#include "server/engine/mesher.h"
#include "tests/engine/test_scenes.h"

namespace relight::engine {
namespace {

using testing::SceneBuilder;
constexpr double kPi = std::numbers::pi;

// Howell C-11: differential area to a parallel rectangle a x b at distance
// c, the normal through one corner.
double CornerFactor(double a, double b, double c) {
  const double A = a / c, B = b / c;
  const double sa = std::sqrt(1 + A * A), sb = std::sqrt(1 + B * B);
  return (A / sa * std::atan(B / sa) + B / sb * std::atan(A / sb)) / (2 * kPi);
}

// The rectangle [x0, x1] x [y0, y1] at distance c from (px, py), parallel:
// the signed sum over the four corner rectangles (also for points outside
// the projection).
double RectangleFactor(double x0, double x1, double y0, double y1, double px, double py, double c) {
  auto sgn = [](double t) { return t < 0 ? -1.0 : 1.0; };
  // F(u, v): the signed corner factor of the rectangle from the foot of the
  // normal to corner (u, v); the rectangle is the signed sum of four.
  auto corner = [&](double u, double v) {
    return sgn(u - px) * sgn(v - py) * CornerFactor(std::abs(u - px), std::abs(v - py), c);
  };
  return corner(x1, y1) - corner(x0, y1) - corner(x1, y0) + corner(x0, y0);
}

struct Rig {
  Mesh mesh;
  EmbreeDevice device;
  EmbreeScene rtc;
};

Rig Build(const Scene& scene, const MeshOptions& mo) {
  EXPECT_TRUE(ValidateScene(scene).ok()) << ValidateScene(scene).ToString();
  StatusOr<Mesh> mesh = MeshScene(scene, mo);
  EXPECT_TRUE(mesh.ok()) << mesh.status().ToString();
  StatusOr<EmbreeDevice> device = EmbreeDevice::Create();
  EXPECT_TRUE(device.ok()) << device.status().ToString();
  StatusOr<EmbreeScene> rtc = EmbreeScene::BuildFromMesh(*device, *mesh);
  EXPECT_TRUE(rtc.ok()) << rtc.status().ToString();
  return {std::move(*mesh), std::move(*device), std::move(*rtc)};
}

std::vector<float> Factors(const Rig& rig, const std::vector<CalcPoint>& points,
                           PointFactorStats* stats = nullptr) {
  StatusOr<std::vector<float>> f = ComputePointFactors(rig.rtc, rig.mesh, points, {}, {}, stats);
  EXPECT_TRUE(f.ok()) << f.status().ToString();
  EXPECT_EQ(f->size(), points.size() * rig.mesh.patches.size());
  return std::move(*f);
}

// Row i's sum over the patches for which keep(patch) holds.
template <typename Keep>
double RowSum(const Rig& rig, const std::vector<float>& f, std::size_t i, Keep&& keep) {
  const std::size_t n = rig.mesh.patches.size();
  double s = 0;
  for (std::size_t j = 0; j < n; ++j) {
    if (keep(rig.mesh.patches[j])) s += f[i * n + j];
  }
  return s;
}
double RowSum(const Rig& rig, const std::vector<float>& f, std::size_t i) {
  return RowSum(rig, f, i, [](const Patch&) { return true; });
}

// The unit square [0, 1]^2 at z = 1, facing down.
Scene CeilingSquare() {
  SceneBuilder b;
  b.Quad("panel", {0, 0, 1}, {0, 1, 1}, {1, 1, 1}, {1, 0, 1});
  return b.Build();
}

TEST(HowellFormulaTest, UnitSquareOneBelowItsCentreIs0239456) {
  EXPECT_NEAR(RectangleFactor(0, 1, 0, 1, 0.5, 0.5, 1), 0.239456, 1e-6);
  EXPECT_NEAR(4 * CornerFactor(0.5, 0.5, 1), 0.239456, 1e-6);
}

TEST(PointGatherTest, ParallelRectangleMatchesHowellUnderCentreCornerAndBeyond) {
  const Rig rig = Build(CeilingSquare(), {.max_edge_m = 0.1});
  const std::vector<CalcPoint> points = {
      {{0.5, 0.5, 0}, {0, 0, 1}},  // under the centre
      {{0, 0, 0}, {0, 0, 1}},      // under a corner
      {{0.2, 0.7, 0}, {0, 0, 1}},  // off centre
      {{1.4, 0.3, 0}, {0, 0, 1}},  // beyond the edge
      {{0.5, 0.5, 0.9}, {0, 0, 1}},
  };
  const std::vector<float> f = Factors(rig, points);
  double worst = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Vec3 x = points[i].position_m;
    const double want = RectangleFactor(0, 1, 0, 1, x.x, x.y, 1 - x.z);
    const double got = RowSum(rig, f, i);
    EXPECT_NEAR(got, want, 1e-4 * want) << "point " << x.ToString();
    worst = std::max(worst, std::abs(got / want - 1));
  }
  EXPECT_NEAR(RowSum(rig, f, 0), 0.239456, 1e-5);
  std::printf("parallel square, 100 patches: worst of 5 points %.2e relative\n", worst);
}

// A 2 x 2 m wall in the plane y = 0 facing +y, meshed into 10 cm patches.
Scene Wall() {
  SceneBuilder b;
  b.Quad("wall", {-1, 0, 0}, {-1, 0, 2}, {1, 0, 2}, {1, 0, 0});
  return b.Build();
}

TEST(PointGatherTest, TenMillimetresFromAWallTheSumIsTheWholeWallsFactor) {
  const Rig rig = Build(Wall(), {.max_edge_m = 0.1});
  ASSERT_EQ(rig.mesh.num_patches(), 400);
  const std::vector<CalcPoint> points = {
      {{0, 0.01, 1}, {0, -1, 0}},                     // facing the wall, opposite a patch corner
      {{0.33, 0.01, 0.47}, {0, -1, 0}},               // facing it, inside a patch's projection
      {{0.33, 0.01, 0.47}, Normalize({1, -1, 0.5})},  // at a slant: patches straddle its plane
      {{0.2, 0.01, 1.3}, {1, 0, 0}},                  // perpendicular: half the wall, clipped
  };
  const std::vector<float> f = Factors(rig, points);
  const Vec3 wall[4] = {{-1, 0, 0}, {-1, 0, 2}, {1, 0, 2}, {1, 0, 0}};
  double worst = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const CalcPoint& c = points[i];
    double want = ClippedPointToPolygonFactor(c.position_m, c.normal, wall, 4);
    if (i < 2) {
      // Facing the wall: the Howell rectangle, an independent check.
      const double howell = RectangleFactor(-1, 1, 0, 2, c.position_m.x, c.position_m.z, 0.01);
      EXPECT_NEAR(want, howell, 1e-9);
      want = howell;
    }
    const double got = RowSum(rig, f, i);
    EXPECT_NEAR(got, want, 0.005 * want) << "point " << i;
    worst = std::max(worst, std::abs(got / want - 1));
  }
  std::printf("10 mm from a 400-patch wall: worst of 4 points %.2e relative (F %.5f facing)\n",
              worst, RowSum(rig, f, 0));
}

TEST(PointGatherTest, ClosureInsideAClosedBoxForAnyNormal) {
  const Rig rig = Build(testing::UnitCubeInside(), {.max_edge_m = 0.1});
  std::vector<CalcPoint> points;
  const Vec3 normals[] = {
      {0, 0, 1}, {0, 0, -1}, {1, 0, 0}, Normalize({1, 2, 3}), Normalize({-0.3, 0.1, -0.9})};
  const Vec3 positions[] = {
      {0.5, 0.5, 0.5}, {0.1, 0.8, 0.3}, {0.5, 0.5, 0.01}, {0.99, 0.02, 0.5}, {0.37, 0.61, 0.95}};
  for (const Vec3& p : positions) {
    for (const Vec3& n : normals) points.push_back({p, n});
  }
  PointFactorStats stats;
  const std::vector<float> f = Factors(rig, points, &stats);
  double worst = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const double s = RowSum(rig, f, i);
    EXPECT_NEAR(s, 1, 0.005) << "point " << points[i].position_m.ToString() << " normal "
                             << points[i].normal.ToString();
    worst = std::max(worst, std::abs(s - 1));
  }
  std::printf("closure in a 600-patch box, 25 points x normals: worst |sum - 1| %.2e; %s\n", worst,
              stats.ToString().c_str());
}

TEST(PointGatherTest, APlateBlocksItsPartOfTheEmitter) {
  // The square [-0.5, 0.5]^2 at z = 1 facing down over a point at the origin;
  // a plate at z = 0.5 over x < 0 (facing up: the point sees its back) hides
  // exactly the emitter's x < 0 half.
  SceneBuilder b;
  b.Quad("panel", {-0.5, -0.5, 1}, {-0.5, 0.5, 1}, {0.5, 0.5, 1}, {0.5, -0.5, 1});
  b.Quad("plate", {-2, -2, 0.5}, {0, -2, 0.5}, {0, 2, 0.5}, {-2, 2, 0.5});
  const Rig rig = Build(b.Build(), {.max_edge_m = 0.1});
  const std::vector<CalcPoint> points = {{{0, 0, 0}, {0, 0, 1}}, {{0.2, 0.1, 0}, {0, 0, 1}}};
  const std::vector<float> f = Factors(rig, points);
  auto panel = [](const Patch& p) { return p.centroid_m.z > 0.9; };
  auto plate = [](const Patch& p) { return p.centroid_m.z < 0.9; };
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Vec3 x = points[i].position_m;
    // Seen from x, the plate's edge x = 0 at half the height hides the
    // emitter up to x = -x.x (a patch boundary for both points).
    const double want = RectangleFactor(-x.x, 0.5, -0.5, 0.5, x.x, x.y, 1);
    const double got = RowSum(rig, f, i, panel);
    EXPECT_NEAR(got, want, 0.005 * want) << "point " << i;
    EXPECT_EQ(RowSum(rig, f, i, plate), 0.0) << "the plate shows the point its back";
    std::printf("plate shadow, point %zu: F %.6f, analytic %.6f (%+.3f%%), unblocked %.6f\n", i,
                got, want, 100 * (got / want - 1),
                RectangleFactor(-0.5, 0.5, -0.5, 0.5, x.x, x.y, 1));
  }
}

TEST(PointGatherTest, AShadowEdgeAcrossPatchesIsResolvedByTheirRays) {
  // As above, but the shadow edge (x = -0.05 seen from x = 0.05) halves a
  // column of 10 cm patches: their visible fraction comes from the rays
  // alone, k x k of them (one ray per patch at visibility_density 2: off by 10%; k = 4 at the
  // default 8).
  SceneBuilder b;
  b.Quad("panel", {-0.5, -0.5, 1}, {-0.5, 0.5, 1}, {0.5, 0.5, 1}, {0.5, -0.5, 1});
  b.Quad("plate", {-2, -2, 0.5}, {0, -2, 0.5}, {0, 2, 0.5}, {-2, 2, 0.5});
  const Rig rig = Build(b.Build(), {.max_edge_m = 0.1});
  const std::vector<CalcPoint> points = {{{0.05, 0, 0}, {0, 0, 1}}};
  const double want = RectangleFactor(-0.05, 0.5, -0.5, 0.5, 0.05, 0, 1);
  for (double density : {2.0, 8.0}) {
    StatusOr<std::vector<float>> f =
        ComputePointFactors(rig.rtc, rig.mesh, points, {.visibility_density = density});
    ASSERT_TRUE(f.ok());
    double got = 0;
    for (std::size_t j = 0; j < rig.mesh.patches.size(); ++j) got += (*f)[j];
    const double err = got / want - 1;
    std::printf("shadow edge mid-patch, visibility_density %g: %+.3f%%\n", density, 100 * err);
    EXPECT_LT(std::abs(err), density > 4 ? 0.01 : 0.1);
  }
}

TEST(PointGatherTest, GatherOfAUniformFloorIsExitanceTimesTheFactor) {
  SceneBuilder b;
  b.Quad("floor", {0, 0, 0}, {2, 0, 0}, {2, 2, 0}, {0, 2, 0});
  const Rig rig = Build(b.Build(), {.max_edge_m = 0.1});
  const std::vector<CalcPoint> points = {{{0.7, 1.1, 1}, {0, 0, -1}},
                                         {{2.5, 0.3, 1.5}, {0, 0, -1}}};
  const std::vector<float> f = Factors(rig, points);
  const int n = rig.mesh.num_patches();
  const float m[3] = {100, 50, 25};
  std::vector<float> radiosity;
  for (int j = 0; j < n; ++j) radiosity.insert(radiosity.end(), m, m + 3);
  StatusOr<std::vector<float>> e =
      GatherIlluminance(f, static_cast<int>(points.size()), n, radiosity);
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  ASSERT_EQ(e->size(), 6u);
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Vec3 x = points[i].position_m;
    const double factor = RectangleFactor(0, 2, 0, 2, x.x, x.y, x.z);
    for (int c = 0; c < 3; ++c) {
      const double want = m[c] * factor;
      EXPECT_NEAR((*e)[3 * i + c], want, 1e-4 * want) << "point " << i << " channel " << c;
    }
    std::printf("floor of M = 100 seen from %s: E %.4f lx, analytic %.4f\n", x.ToString().c_str(),
                (*e)[3 * i], 100 * factor);
  }
  EXPECT_FALSE(GatherIlluminance(f, 3, n, radiosity).ok());
  EXPECT_FALSE(GatherIlluminance(f, 2, n, std::span<const float>(radiosity).first(3)).ok());
}

TEST(PointGatherTest, BadInputsCancelAndProgress) {
  const Rig rig = Build(CeilingSquare(), {.max_edge_m = 0.25});
  std::vector<CalcPoint> points(40, {{0.5, 0.5, 0}, {0, 0, 1}});
  EXPECT_EQ(
      ComputePointFactors(rig.rtc, rig.mesh, points, {.max_visibility_grid = 0}).status().code(),
      StatusCode::kInvalidArgument);
  std::vector<CalcPoint> bad = points;
  bad[7].normal = {0, 0, 2};
  StatusOr<std::vector<float>> r = ComputePointFactors(rig.rtc, rig.mesh, bad);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("points[7]"), std::string::npos) << r.status().ToString();

  CancellationToken token;
  token.Cancel();
  EXPECT_EQ(
      ComputePointFactors(rig.rtc, rig.mesh, points, {}, {.progress = nullptr, .cancel = &token})
          .status()
          .code(),
      StatusCode::kCancelled);
  std::vector<double> seen;
  ASSERT_TRUE(ComputePointFactors(rig.rtc, rig.mesh, points, {.num_threads = 1},
                                  {.progress = [&](double p) { seen.push_back(p); }})
                  .ok());
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.back(), 1.0);
  for (std::size_t k = 1; k < seen.size(); ++k) EXPECT_GE(seen[k], seen[k - 1]);
}

// The rate case of the brief: a 10 x 8 x 3 m room of about 8000 patches and
// a work-plane grid of about 1000 points at 0.8 m. Checks closure at every
// point (a closed room) and prints the pair rate; with
// RELIGHT_POINT_BENCH_COUPLING=1 also the form-factor stage's on the same
// mesh (tens of seconds on two cores). No timing assertion.
// Closure at every point of a work-plane grid in a closed room: what a point
// sees of the room's patches sums to 1. (Sized for a timed test; the rate at
// 8000 patches and 1000 points belongs to the benchmark.)
TEST(PointGatherTest, WorkPlaneGridInAClosedRoomSeesTheWholeRoom) {
  SceneBuilder b;
  b.FaceToward({5, 4, 1.5});
  const double X = 10, Y = 8, Z = 3;
  b.Quad("floor", {0, 0, 0}, {X, 0, 0}, {X, Y, 0}, {0, Y, 0});
  b.Quad("ceiling", {0, 0, Z}, {X, 0, Z}, {X, Y, Z}, {0, Y, Z});
  b.Quad("wall", {0, 0, 0}, {X, 0, 0}, {X, 0, Z}, {0, 0, Z});
  b.Quad("wall", {0, Y, 0}, {X, Y, 0}, {X, Y, Z}, {0, Y, Z});
  b.Quad("wall", {0, 0, 0}, {0, Y, 0}, {0, Y, Z}, {0, 0, Z});
  b.Quad("wall", {X, 0, 0}, {X, Y, 0}, {X, Y, Z}, {X, 0, Z});
  const Scene scene = b.Build();
  const Rig rig = Build(scene, {.target_patches = 2000});
  StatusOr<CalcGrid> grid = HorizontalGrid(0, 0, X, Y, 0.8, 0.8);
  ASSERT_TRUE(grid.ok()) << grid.status().ToString();
  PointFactorStats stats;
  const std::vector<float> f = Factors(rig, grid->points, &stats);
  double worst = 0;
  for (std::size_t i = 0; i < grid->points.size(); ++i) {
    worst = std::max(worst, std::abs(RowSum(rig, f, i) - 1));
  }
  EXPECT_LT(worst, 0.005);
  std::printf("room: %d patches x %s: %s; closure worst %.2e\n", rig.mesh.num_patches(),
              grid->ToString().c_str(), stats.ToString().c_str(), worst);

  // A work plane never sees the floor below it: those columns go, and the
  // gather over the columns kept is the gather over all.
  const int m = static_cast<int>(grid->points.size()), n = rig.mesh.num_patches();
  const std::vector<int32_t> seen = SeenColumns(f, m, n);
  std::vector<uint8_t> kept(static_cast<std::size_t>(n), 0);
  for (int32_t j : seen) kept[static_cast<std::size_t>(j)] = 1;
  for (int j = 0; j < n; ++j) {
    const Patch& p = rig.mesh.patches[static_cast<std::size_t>(j)];
    if (p.centroid_m.z < 0.8) {
      EXPECT_FALSE(kept[static_cast<std::size_t>(j)]) << "patch " << j;
    }
    if (p.centroid_m.z > 0.8 + 1e-6 && p.normal.z < 0) {
      EXPECT_TRUE(kept[static_cast<std::size_t>(j)]) << "patch " << j;
    }
  }
  std::vector<float> rad(3 * static_cast<std::size_t>(n));
  for (std::size_t v = 0; v < rad.size(); ++v) rad[v] = static_cast<float>(1 + (v * 7919) % 13);
  StatusOr<std::vector<float>> full = GatherIlluminance(f, m, n, rad);
  ASSERT_TRUE(full.ok());
  std::vector<float> compact = f;
  KeepColumns(&compact, m, n, seen);
  ASSERT_EQ(compact.size(), std::size_t(m) * seen.size());
  std::vector<float> bk;
  for (int32_t j : seen) {
    bk.insert(bk.end(), &rad[3 * std::size_t(j)], &rad[3 * std::size_t(j)] + 3);
  }
  std::vector<float> e(3 * std::size_t(m));
  ASSERT_TRUE(GatherInto(compact, m, static_cast<int>(seen.size()), bk, 3, e).ok());
  for (std::size_t v = 0; v < e.size(); ++v) EXPECT_NEAR(e[v], (*full)[v], 1e-5 * (*full)[v]);
  std::printf("work plane sees %zu of %d patches\n", seen.size(), n);
}

// GatherInto against a plain double-precision loop, for every width the
// streaming kernel takes (1 to 6) and one it leaves to the GEMM (7), with
// point and column counts that leave tails (odd rows, k not a multiple of 8).
TEST(PointGatherTest, GatherIntoMatchesAPlainSum) {
  for (auto [m, k] : {std::pair{1, 1}, std::pair{7, 13}, std::pair{101, 4001}}) {
    std::vector<float> f(std::size_t(m) * std::size_t(k));
    for (std::size_t v = 0; v < f.size(); ++v) f[v] = float((v * 2654435761u) % 1000) * 1e-3f;
    for (int width = 1; width <= 7; ++width) {
      std::vector<float> values(std::size_t(k) * std::size_t(width));
      for (std::size_t v = 0; v < values.size(); ++v) values[v] = float(1 + (v * 7919) % 17);
      std::vector<float> out(std::size_t(m) * std::size_t(width), -1.0f);
      ASSERT_TRUE(GatherInto(f, m, k, values, width, out).ok());
      for (int i = 0; i < m; ++i) {
        for (int c = 0; c < width; ++c) {
          double want = 0;
          for (int j = 0; j < k; ++j) {
            want += double(f[std::size_t(i) * std::size_t(k) + std::size_t(j)]) *
                    values[std::size_t(j) * std::size_t(width) + std::size_t(c)];
          }
          EXPECT_NEAR(out[std::size_t(i) * std::size_t(width) + std::size_t(c)], want,
                      1e-5 * want + 1e-6)
              << m << " x " << k << ", width " << width << ", point " << i << ", column " << c;
        }
      }
    }
  }
  std::vector<float> out(3);
  EXPECT_EQ(GatherInto(std::vector<float>(5), 1, 4, std::vector<float>(12), 3, out).code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace relight::engine
