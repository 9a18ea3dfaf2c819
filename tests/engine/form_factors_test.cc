// Form factors against closed-form configuration factors (Howell's catalogue,
// "A Catalog of Radiation Heat Transfer Configuration Factors", cases cited
// per test), closure, reciprocity, occlusion and the furnace.
#include "server/engine/form_factors.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numeric>
#include <vector>

#include "server/engine/mesher.h"
#include "server/engine/radiosity_system.h"
#include "server/engine/scene_file.h"
#include "tests/engine/test_scenes.h"

namespace relight::engine {
namespace {

using testing::SceneBuilder;
constexpr double kPi = 3.14159265358979323846;

struct Computed {
  Mesh mesh;
  SymmetricCoupling g;
  FormFactorStats stats;
};

Computed Compute(const Scene& scene, const MeshOptions& mo, const FormFactorOptions& fo = {}) {
  EXPECT_TRUE(ValidateScene(scene).ok()) << ValidateScene(scene).ToString();
  StatusOr<Mesh> mesh = MeshScene(scene, mo);
  EXPECT_TRUE(mesh.ok()) << mesh.status().ToString();
  Computed c{std::move(*mesh), {}, {}};
  StatusOr<SymmetricCoupling> g = ComputeCoupling(scene, c.mesh, fo, {}, &c.stats);
  EXPECT_TRUE(g.ok()) << g.status().ToString();
  c.g = std::move(*g);
  return c;
}

// F from surface a to surface b: sum of G over patch pairs / area of a.
double SurfaceFactor(const Computed& c, int a, int b) {
  double g = 0, area = 0;
  for (int i = 0; i < c.mesh.num_patches(); ++i) {
    const Patch& pi = c.mesh.patches[static_cast<std::size_t>(i)];
    if (pi.surface != a) continue;
    area += pi.area_m2;
    for (int j = 0; j < c.mesh.num_patches(); ++j) {
      if (c.mesh.patches[static_cast<std::size_t>(j)].surface == b) g += c.g.get(i, j);
    }
  }
  return g / area;
}

// Howell C-11: directly opposed parallel rectangles a x b at distance c.
double ParallelRectangles(double a, double b, double c) {
  const double x = a / c, y = b / c;
  const double x1 = 1 + x * x, y1 = 1 + y * y;
  return 2 / (kPi * x * y) *
         (std::log(std::sqrt(x1 * y1 / (x1 + y * y))) +
          x * std::sqrt(y1) * std::atan(x / std::sqrt(y1)) +
          y * std::sqrt(x1) * std::atan(y / std::sqrt(x1)) - x * std::atan(x) - y * std::atan(y));
}

Scene OpposedSquares(double distance) {
  SceneBuilder b;
  b.Surface("bottom");
  b.Surface("top");
  b.Quad("bottom", {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0});  // faces +z
  b.Quad("top", {0, 0, distance}, {0, 1, distance}, {1, 1, distance}, {1, 0, distance});  // -z
  return b.Build();
}

TEST(FormFactorsTest, PointToUnitSquareAtDistanceOne) {
  // Howell B-2 (differential area to a parallel square centred above it):
  // F = 0.239456 for a unit square at distance 1.
  const Vec3 square[4] = {{-0.5, -0.5, 1}, {-0.5, 0.5, 1}, {0.5, 0.5, 1}, {0.5, -0.5, 1}};
  EXPECT_NEAR(PointToPolygonFactor({0, 0, 0}, {0, 0, 1}, square, 4), 0.239456, 1e-6);
}

TEST(FormFactorsTest, FormulaForParallelSquaresMatchesCatalogue) {
  EXPECT_NEAR(ParallelRectangles(1, 1, 1), 0.199825, 1e-6);
}

TEST(FormFactorsTest, ParallelOpposedUnitSquares) {
  const Computed c = Compute(OpposedSquares(1.0), {.max_edge_m = 0.25});
  ASSERT_EQ(c.mesh.num_patches(), 32);
  const double f = SurfaceFactor(c, 0, 1);
  EXPECT_NEAR(f, 0.199825, 0.01 * 0.199825);
  RecordProperty("relative_error", std::to_string(f / 0.199825 - 1));
  std::printf("parallel squares: F = %.6f (exact 0.199825, error %+.4f%%)\n", f,
              100 * (f / 0.199825 - 1));
}

TEST(FormFactorsTest, PerpendicularUnitSquaresSharingAnEdge) {
  // Howell C-14 with both sides 1: F = 0.200044.
  SceneBuilder b;
  b.Surface("floor");
  b.Surface("wall");
  b.Quad("floor", {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0});  // z = 0, faces +z
  b.Quad("wall", {0, 0, 0}, {0, 1, 0}, {0, 1, 1}, {0, 0, 1});   // x = 0, faces +x
  const Computed c = Compute(b.Build(), {.max_edge_m = 0.25});
  const double f = SurfaceFactor(c, 0, 1);
  EXPECT_NEAR(f, 0.200044, 0.01 * 0.200044);
  EXPECT_NEAR(SurfaceFactor(c, 1, 0), f, 1e-6);  // equal areas: reciprocity
  std::printf("perpendicular squares: F = %.6f (exact 0.200044, error %+.4f%%)\n", f,
              100 * (f / 0.200044 - 1));
}

TEST(FormFactorsTest, ParallelRectanglesCloseTogether) {
  // Howell C-11 with a = 2, b = 1, c = 0.5 (X = 4, Y = 2): near pairs dominate.
  SceneBuilder b;
  b.Surface("bottom");
  b.Surface("top");
  b.Quad("bottom", {0, 0, 0}, {2, 0, 0}, {2, 1, 0}, {0, 1, 0});
  b.Quad("top", {0, 0, 0.5}, {0, 1, 0.5}, {2, 1, 0.5}, {2, 0, 0.5});
  const Computed c = Compute(b.Build(), {.max_edge_m = 0.25});
  const double exact = ParallelRectangles(2, 1, 0.5);
  const double f = SurfaceFactor(c, 0, 1);
  EXPECT_NEAR(f, exact, 0.01 * exact);
  std::printf("parallel 2x1 at 0.5: F = %.6f (exact %.6f, error %+.4f%%)\n", f, exact,
              100 * (f / exact - 1));
}

std::vector<double> RowSums(const Computed& c) {
  std::vector<double> f(static_cast<std::size_t>(c.mesh.num_patches()), 0.0);
  for (int i = 0; i < c.mesh.num_patches(); ++i) {
    for (int j = 0; j < c.mesh.num_patches(); ++j) f[static_cast<std::size_t>(i)] += c.g.get(i, j);
    f[static_cast<std::size_t>(i)] /= c.mesh.patches[static_cast<std::size_t>(i)].area_m2;
  }
  return f;
}

TEST(FormFactorsTest, ClosedCubeRowsSumToOne) {
  const Computed c = Compute(testing::UnitCubeInside(), {.max_edge_m = 0.1});
  ASSERT_GE(c.mesh.num_patches(), 600);
  const std::vector<double> f = RowSums(c);
  double worst = 0;
  for (std::size_t i = 0; i < f.size(); ++i) {
    EXPECT_NEAR(f[i], 1.0, 0.02) << "patch " << i;
    worst = std::max(worst, std::abs(f[i] - 1));
  }
  const double mean = std::accumulate(f.begin(), f.end(), 0.0) / double(f.size());
  EXPECT_NEAR(mean, 1.0, 0.005);
  std::printf("cube closure: %d patches, mean row sum %.5f, worst |sum - 1| %.5f\n",
              c.mesh.num_patches(), mean, worst);
  EXPECT_EQ(c.stats.pairs_traced, 0) << "a convex room has no occluders";
}

TEST(FormFactorsTest, CouplingIsIndependentOfPatchOrder) {
  // The estimator depends on the unordered pair only, so listing the faces in
  // reverse (which reverses the patch order within the mesh by faces) gives
  // the same G entries bit for bit: G is symmetric by construction, not by
  // averaging.
  const Scene scene = testing::UnitCubeInside();
  Scene reversed = scene;
  std::reverse(reversed.faces.begin(), reversed.faces.end());
  const Computed a = Compute(scene, {.max_edge_m = 0.25});
  const Computed b = Compute(reversed, {.max_edge_m = 0.25});
  ASSERT_EQ(a.mesh.num_patches(), b.mesh.num_patches());
  const int per_face = a.mesh.num_patches() / 6;
  auto map = [&](int i) { return (5 - i / per_face) * per_face + i % per_face; };
  int nonzero = 0;
  for (int i = 0; i < a.mesh.num_patches(); ++i) {
    for (int j = 0; j < a.mesh.num_patches(); ++j) {
      ASSERT_EQ(a.g.get(i, j), b.g.get(map(i), map(j))) << i << ", " << j;
      nonzero += a.g.get(i, j) > 0;
    }
  }
  EXPECT_GT(nonzero, a.mesh.num_patches() * a.mesh.num_patches() / 2);
}

Scene SquaresWithBlocker(double blocker_x_max) {
  SceneBuilder b = SceneBuilder();
  b.Surface("bottom");
  b.Surface("top");
  b.Surface("blocker");
  b.Quad("bottom", {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0});
  b.Quad("top", {0, 0, 1}, {0, 1, 1}, {1, 1, 1}, {1, 0, 1});
  b.Quad("blocker", {-2, -2, 0.5}, {blocker_x_max, -2, 0.5}, {blocker_x_max, 3, 0.5}, {-2, 3, 0.5});
  return b.Build();
}

TEST(FormFactorsTest, FullBlockerGivesZero) {
  const Computed c = Compute(SquaresWithBlocker(3.0), {.max_edge_m = 0.25});
  EXPECT_EQ(SurfaceFactor(c, 0, 1), 0.0);
  EXPECT_GT(c.stats.rays, 0);
}

TEST(FormFactorsTest, HalfBlockerGivesHalf) {
  // The blocker's edge at x = 0.5 in the mid plane: a segment is blocked iff
  // the mean of its end points' x is below 0.5, and the reflection x -> 1 - x
  // maps blocked onto unblocked pairs with the same weight: exactly half.
  const Computed c = Compute(SquaresWithBlocker(0.5), {.max_edge_m = 0.25});
  const double f = SurfaceFactor(c, 0, 1);
  EXPECT_NEAR(f / 0.199825, 0.5, 0.03);
  std::printf("half blocker: F = %.6f = %.4f of unoccluded\n", f, f / 0.199825);
}

TEST(FormFactorsTest, RayApisAgree) {
  const Scene scene = SquaresWithBlocker(0.5);
  FormFactorOptions single;
  single.ray_api = RayApi::kSingle;
  const Computed a = Compute(scene, {.max_edge_m = 0.25});
  const Computed b = Compute(scene, {.max_edge_m = 0.25}, single);
  ASSERT_EQ(a.g.packed().size(), b.g.packed().size());
  for (std::size_t k = 0; k < a.g.packed().size(); ++k) EXPECT_EQ(a.g.packed()[k], b.g.packed()[k]);
}

TEST(FormFactorsTest, BlocksEqualComputeCoupling) {
  // The distributed backend's ranks compute G block by block
  // (CouplingBlocks); every entry must be ComputeCoupling's, bit for bit. A
  // panel 1 cm under the ceiling of a closed room gives near pairs, partly
  // blocked near and far pairs (second passes) and unblocked ones. Blocks of
  // 37 (not a divisor of n), then one block straddling the diagonal.
  // About 200 patches: cheap under the sanitizers.
  SceneBuilder b;
  testing::RoomInside(b, {1.5, 1.5, 1.2});
  b.Surface("panel", 0.6f);
  testing::BoxOutside(b, "panel", {0.5, 0.5, 1.17}, {1.0, 1.0, 1.19}, true);
  const Scene scene = b.Build();
  const Computed c = Compute(scene, {.max_edge_m = 0.25});
  const int n = c.mesh.num_patches();
  ASSERT_GT(c.stats.pairs_refined, 0);
  StatusOr<CouplingBlocks> blocks = CouplingBlocks::Create(scene, c.mesh);
  ASSERT_TRUE(blocks.ok()) << blocks.status().ToString();
  ASSERT_EQ(blocks->num_patches(), n);
  constexpr float kUntouched = -7.0f;
  int64_t compared = 0;
  auto check_block = [&](int r0, int r1, int c0, int c1) {
    const int64_t ld = r1 - r0 + 3;
    std::vector<float> out(static_cast<std::size_t>(ld * (c1 - c0)), kUntouched);
    ASSERT_TRUE(blocks->ComputeLower(r0, r1, c0, c1, out.data(), ld).ok());
    for (int j = c0; j < c1; ++j) {
      for (int i = r0; i < r1; ++i) {
        const float got = out[static_cast<std::size_t>((i - r0) + (j - c0) * ld)];
        if (j > i) {
          ASSERT_EQ(got, kUntouched) << "(" << i << ", " << j << ") above the diagonal";
        } else {
          ASSERT_EQ(got, c.g.at(i, j)) << "(" << i << ", " << j << ")";
          ++compared;
        }
      }
    }
  };
  constexpr int kBlock = 37;
  for (int r0 = 0; r0 < n; r0 += kBlock) {
    for (int c0 = 0; c0 <= r0; c0 += kBlock) {
      check_block(r0, std::min(n, r0 + kBlock), c0, std::min(n, c0 + kBlock));
    }
  }
  EXPECT_EQ(compared, int64_t(n) * (n + 1) / 2);
  EXPECT_EQ(blocks->stats().pairs, int64_t(n) * (n - 1) / 2);
  EXPECT_EQ(blocks->stats().rays, c.stats.rays);
  check_block(n / 4, n / 2, n / 3, 2 * n / 3);
}

TEST(FormFactorsTest, FurnaceInClosedCube) {
  // rho = 0.5 everywhere and E = 1 on every patch in a closed room: B = E /
  // (1 - rho) = 2 exactly for a closed F.
  const Computed c = Compute(testing::UnitCubeInside(0.5f), {.max_edge_m = 0.1});
  const int n = c.mesh.num_patches();
  std::vector<double> area(static_cast<std::size_t>(n));
  std::vector<Rgb> rho(static_cast<std::size_t>(n), Rgb{0.5f, 0.5f, 0.5f});
  for (int i = 0; i < n; ++i)
    area[static_cast<std::size_t>(i)] = c.mesh.patches[static_cast<std::size_t>(i)].area_m2;
  StatusOr<RadiositySystem> sys = RadiositySystem::Build({area, rho, &c.g});
  ASSERT_TRUE(sys.ok()) << sys.status().ToString();
  std::vector<float> e(static_cast<std::size_t>(n) * 3, 1.0f), b(e.size());
  ASSERT_TRUE(sys->Solve(e, b).ok());
  for (std::size_t k = 0; k < b.size(); ++k) EXPECT_NEAR(b[k], 2.0, 0.02) << "value " << k;
}

// Power absorbed over power emitted, per channel, for the scene's own
// emission: every surface at its emission (RadiositySystem's solve, its
// IncidentFromPatches, AbsorbedOverEmitted).
std::array<double, 3> EnergyBalance(const Scene& scene, const Computed& c) {
  const int n = c.mesh.num_patches();
  std::vector<double> area(static_cast<std::size_t>(n));
  std::vector<Rgb> rho(static_cast<std::size_t>(n));
  std::vector<float> e(3 * static_cast<std::size_t>(n)), b(e.size()), h(e.size());
  for (int i = 0; i < n; ++i) {
    const Patch& p = c.mesh.patches[static_cast<std::size_t>(i)];
    const engine::Surface& s = scene.surfaces[static_cast<std::size_t>(p.surface)];
    area[static_cast<std::size_t>(i)] = p.area_m2;
    rho[static_cast<std::size_t>(i)] = s.reflectance;
    for (int k = 0; k < 3; ++k) e[3 * static_cast<std::size_t>(i) + k] = s.emission_w_m2[k];
  }
  StatusOr<RadiositySystem> sys = RadiositySystem::Build({area, rho, &c.g}, {Scalar::kDouble});
  EXPECT_TRUE(sys.ok()) << sys.status().ToString();
  if (!sys.ok()) return {};
  EXPECT_TRUE(sys->Solve(e, b).ok());
  sys->IncidentFromPatches(area, rho, e, b, h);
  return AbsorbedOverEmitted(area, rho, e, h);
}

void ExpectBalanced(const std::array<double, 3>& balance, double tolerance, const char* what) {
  for (double r : balance) EXPECT_NEAR(r, 1.0, tolerance) << what;
  std::printf("%s: absorbed / emitted = %.5f %.5f %.5f\n", what, balance[0], balance[1],
              balance[2]);
}

TEST(FormFactorsTest, EnergyBalanceOfAClosedCubeIsOne) {
  SceneBuilder b;
  testing::RoomInside(b, {1, 1, 1});
  Scene scene = b.Build();
  scene.surfaces[1].emission_w_m2 = {100, 100, 100};
  const Computed c = Compute(scene, {.max_edge_m = 0.1});
  ExpectBalanced(EnergyBalance(scene, c), 0.005, "closed cube");
}

TEST(FormFactorsTest, PanelFacingItsCeilingOneCentimetreAwayConservesEnergy) {
  // A cove: a 0.6 m light panel (a 2 cm thick box) whose emitting top faces
  // the ceiling 1 cm away, in a closed 3 x 3 x 2.8 m room; server defaults
  // (0.25 m patches, default quality). With one 4 x 4 rule per near pair it
  // kept 0.870 of its light; integrated adaptively, 0.984; with visibility
  // per piece for near, partly blocked pairs, 0.987; with the second pass of
  // far, partly blocked pairs drawn afresh per pair and weighted by the
  // kernel, 0.998 (the ceiling patches across the panel's edge had summed to
  // 0.96-0.97, those it covers to 1.003). Issue #16 asks 0.5 %.
  SceneBuilder b;
  testing::RoomInside(b, {3, 3, 2.8});
  b.Surface("panel_top", 0.7f);
  b.Surface("panel", 0.6f);
  testing::BoxOutside(b, "panel", {1.2, 1.2, 2.77}, {1.8, 1.8, 2.79}, true, "panel_top");
  Scene scene = b.Build();
  scene.surfaces[3].emission_w_m2 = {1000, 1000, 1000};
  ASSERT_TRUE(ValidateScene(scene).ok()) << ValidateScene(scene).ToString();
  const Computed c = Compute(scene, {.max_edge_m = 0.25});
  ExpectBalanced(EnergyBalance(scene, c), 0.005, "panel 1 cm under the ceiling");
}

TEST(FormFactorsTest, BoxesStandingOnTheFloorConserveEnergy) {
  // Furniture: two boxes standing on the floor of a closed room (no bottom
  // faces), the ceiling emitting; server defaults.
  SceneBuilder b;
  testing::RoomInside(b, {4, 3, 2.8});
  b.Surface("boxes", 0.6f);
  testing::BoxOutside(b, "boxes", {0.8, 0.7, 0}, {1.6, 1.5, 0.75}, /*bottom=*/false);
  testing::BoxOutside(b, "boxes", {2.4, 1.2, 0}, {3.0, 1.8, 1.8}, /*bottom=*/false);
  Scene scene = b.Build();
  scene.surfaces[1].emission_w_m2 = {100, 100, 100};
  ASSERT_TRUE(ValidateScene(scene).ok()) << ValidateScene(scene).ToString();
  const Computed c = Compute(scene, {.max_edge_m = 0.25});
  ExpectBalanced(EnergyBalance(scene, c), 0.005, "boxes on the floor");
}

TEST(FormFactorsTest, CancelledBeforeStartReturnsCancelled) {
  const Scene scene = testing::UnitCubeInside();
  const StatusOr<Mesh> mesh = MeshScene(scene, {.max_edge_m = 0.1});
  ASSERT_TRUE(mesh.ok());
  CancellationToken token;
  token.Cancel();
  JobHooks hooks;
  hooks.cancel = &token;
  const StatusOr<SymmetricCoupling> g = ComputeCoupling(scene, *mesh, {}, hooks);
  EXPECT_EQ(g.status().code(), StatusCode::kCancelled);
}

TEST(FormFactorsTest, ProgressIsMonotoneAndEndsAtOne) {
  const Scene scene = testing::UnitCubeInside();
  const StatusOr<Mesh> mesh = MeshScene(scene, {.max_edge_m = 0.1});
  ASSERT_TRUE(mesh.ok());
  std::vector<double> seen;
  JobHooks hooks;
  hooks.progress = [&](double f) { seen.push_back(f); };
  ASSERT_TRUE(ComputeCoupling(scene, *mesh, {}, hooks).ok());
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.back(), 1.0);
  for (std::size_t k = 1; k < seen.size(); ++k) EXPECT_LE(seen[k - 1], seen[k]);
}

TEST(FormFactorsTest, CancelDuringTheJobReturnsCancelled) {
  const Scene scene = testing::UnitCubeInside();
  const StatusOr<Mesh> mesh = MeshScene(scene, {.max_edge_m = 0.1});
  ASSERT_TRUE(mesh.ok());
  CancellationToken token;
  JobHooks hooks;
  hooks.cancel = &token;
  int reports = 0;
  hooks.progress = [&](double) {
    ++reports;
    token.Cancel();
  };
  const StatusOr<SymmetricCoupling> g = ComputeCoupling(scene, *mesh, {}, hooks);
  EXPECT_EQ(g.status().code(), StatusCode::kCancelled);
  EXPECT_GE(reports, 1);
}

TEST(FormFactorsTest, CornellBoxRowsAreClosedOrOpen) {
  // The box is open at the front: every row sum of F is below 1 up to the
  // visibility estimate's error, and the floor under the short block sees
  // nothing at all.
  const StatusOr<Scene> scene = LoadCornellBox();
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  const Computed c = Compute(*scene, {.target_patches = 800});
  const std::vector<double> f = RowSums(c);
  int under_block = 0;
  for (int i = 0; i < c.mesh.num_patches(); ++i) {
    const Patch& p = c.mesh.patches[static_cast<std::size_t>(i)];
    EXPECT_LE(f[static_cast<std::size_t>(i)], 1.01) << "patch " << i;
    if (p.surface != 0) {
      EXPECT_GT(f[static_cast<std::size_t>(i)], 0.0) << "patch " << i;
    }
    // Floor patches entirely inside the short block's footprint (corners
    // (0.13, 0.065), (0.29, 0.114), (0.24, 0.272), (0.082, 0.225)).
    bool inside = p.surface == 0;
    for (int k = 0; k < 4 && inside; ++k) {
      const Vec3 q = p.corners_m[static_cast<std::size_t>(k)];
      const double fx[5] = {0.13, 0.29, 0.24, 0.082, 0.13};
      const double fz[5] = {0.065, 0.114, 0.272, 0.225, 0.065};
      for (int e = 0; e < 4; ++e) {
        const double cross =
            (fx[e + 1] - fx[e]) * (q.z - fz[e]) - (fz[e + 1] - fz[e]) * (q.x - fx[e]);
        inside = inside && cross > 0;
      }
    }
    if (inside) {
      ++under_block;
      EXPECT_EQ(f[static_cast<std::size_t>(i)], 0.0) << "patch " << i << " under the block";
    }
  }
  EXPECT_GT(under_block, 0);
  EXPECT_GT(c.stats.pairs_traced, 0);
  EXPECT_LT(c.stats.pairs_traced, c.stats.pairs_facing);
}

TEST(FormFactorsTest, RejectsBadOptions) {
  const Scene scene = OpposedSquares(1);
  const StatusOr<Mesh> mesh = MeshScene(scene, {.max_edge_m = 0.5});
  ASSERT_TRUE(mesh.ok());
  FormFactorOptions o;
  o.visibility_grid = 0;
  EXPECT_EQ(ComputeCoupling(scene, *mesh, o).status().code(), StatusCode::kInvalidArgument);
  o = {};
  o.near_points = 9;
  EXPECT_EQ(ComputeCoupling(scene, *mesh, o).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace relight::engine
