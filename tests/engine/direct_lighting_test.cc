// Direct lighting against closed forms (CIE 171:2006, section 5): the
// inverse-square and cosine laws under point and Lambertian sources, flux
// conservation in a closed box, shadows, the luminaire frame, and the near
// field of a diffuse panel against the configuration factor of a rectangle.
// Expected values are computed here from the formulas, never from earlier
// output.
#include "server/engine/direct_lighting.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <vector>

#include "server/engine/mesher.h"
#include "tests/engine/test_scenes.h"

namespace relight::engine {
namespace {

using testing::SceneBuilder;
constexpr double kPi = std::numbers::pi;

struct Lit {
  Mesh mesh;
  std::vector<float> e;
  DirectStats stats;
};

Mesh MeshOf(const Scene& scene, const MeshOptions& mo) {
  EXPECT_TRUE(ValidateScene(scene).ok()) << ValidateScene(scene).ToString();
  StatusOr<Mesh> mesh = MeshScene(scene, mo);
  EXPECT_TRUE(mesh.ok()) << mesh.status().ToString();
  return std::move(*mesh);
}

Lit Light(const Scene& scene, const MeshOptions& mo, const Photometry& ph,
          const LuminairePose& pose, const DirectOptions& options = {}) {
  Lit lit{MeshOf(scene, mo), {}, {}};
  StatusOr<EmbreeDevice> device = EmbreeDevice::Create();
  EXPECT_TRUE(device.ok()) << device.status().ToString();
  StatusOr<EmbreeScene> rtc = EmbreeScene::BuildFromMesh(*device, lit.mesh);
  EXPECT_TRUE(rtc.ok()) << rtc.status().ToString();
  StatusOr<std::vector<float>> e =
      DirectIlluminance(*rtc, lit.mesh, ph, pose, 1.0, options, {}, &lit.stats);
  EXPECT_TRUE(e.ok()) << e.status().ToString();
  lit.e = std::move(*e);
  return lit;
}

// The z = 0 floor [x0, x1] x [y0, y1], facing +z.
Scene Floor(double x0, double y0, double x1, double y1) {
  SceneBuilder b;
  b.Quad("floor", {x0, y0, 0}, {x1, y0, 0}, {x1, y1, 0}, {x0, y1, 0});
  return b.Build();
}

// The exact mean of f over a planar quad patch, by a fine midpoint rule (the
// reference: 64 x 64 cells, far finer than anything under test).
template <typename F>
double PatchMean(const Patch& p, F&& f) {
  constexpr int kCells = 64;
  double sum = 0, wsum = 0;
  const auto& c = p.corners_m;
  for (int a = 0; a < kCells; ++a) {
    for (int b = 0; b < kCells; ++b) {
      const double u = (a + 0.5) / kCells, v = (b + 0.5) / kCells;
      const Vec3 x =
          ((1 - u) * (1 - v)) * c[0] + (u * (1 - v)) * c[1] + (u * v) * c[2] + ((1 - u) * v) * c[3];
      const Vec3 pu = (1 - v) * (c[1] - c[0]) + v * (c[2] - c[3]);
      const Vec3 pv = (1 - u) * (c[3] - c[0]) + u * (c[2] - c[1]);
      const double w = Length(Cross(pu, pv));
      sum += w * f(x);
      wsum += w;
    }
  }
  return sum / wsum;
}

// A rotationally symmetric type C table I0 cos(gamma) for gamma <= 90, 0
// beyond, every degree (the linear interpolant is within 4e-5 of cos).
PhotometricTable CosineTable(double i0) {
  PhotometricTable t;
  t.planes_deg = {0};
  for (int g = 0; g <= 90; ++g) {
    t.angles_deg.push_back(g);
    t.cd.push_back(i0 * std::cos(g * kPi / 180));
  }
  t.cd.back() = 0;  // cos 90, exactly
  t.format = "test cosine";
  return t;
}

// A table with no symmetry, non-zero over the whole sphere (C every 15
// degrees, gamma every 5).
Photometry AsymmetricTable() {
  PhotometricTable t;
  for (int c = 0; c <= 360; c += 15) t.planes_deg.push_back(c);
  for (int g = 0; g <= 180; g += 5) t.angles_deg.push_back(g);
  for (double c : t.planes_deg) {
    for (double g : t.angles_deg) {
      const double cr = c * kPi / 180, gr = g * kPi / 180;
      t.cd.push_back(50 + 300 * std::pow(std::cos(gr / 2), 4) * (1 + 0.6 * std::cos(cr)) +
                     40 * std::sin(gr) * (1 + std::sin(2 * cr)));
    }
  }
  t.format = "test asymmetric";
  StatusOr<Photometry> ph = Photometry::FromTable(std::move(t));
  EXPECT_TRUE(ph.ok()) << ph.status().ToString();
  return std::move(*ph);
}

// Configuration factor from a differential area to a parallel a x b
// rectangle at distance c, the area under one corner (Howell B-3).
double CornerFactor(double a, double b, double c) {
  const double A = a / c, B = b / c;
  const double sa = std::sqrt(1 + A * A), sb = std::sqrt(1 + B * B);
  return 1 / (2 * kPi) * (A / sa * std::atan(B / sa) + B / sb * std::atan(A / sb));
}

// ... and to the rectangle [x0, x1] x [y0, y1] from the point (px, py)
// in a parallel plane: four corner rectangles (CornerFactor is odd in a and
// in b, so a point outside the projection subtracts the rectangles beyond).
double RectangleFactor(double x0, double x1, double y0, double y1, double px, double py, double c) {
  double f = 0;
  for (double a : {px - x0, x1 - px}) {
    for (double b : {py - y0, y1 - py}) f += CornerFactor(a, b, c);
  }
  return f;
}

std::vector<std::size_t> SpreadIndices(std::size_t n, std::size_t count) {
  std::vector<std::size_t> out;
  for (std::size_t k = 0; k < count; ++k) out.push_back((k * 7919 + 13) % n);
  return out;
}

void ExpectOrthonormal(const LuminaireFrame& f) {
  EXPECT_NEAR(Length(f.u), 1, 1e-12);
  EXPECT_NEAR(Length(f.v), 1, 1e-12);
  EXPECT_NEAR(Length(f.w), 1, 1e-12);
  EXPECT_NEAR(Dot(f.u, f.v), 0, 1e-12);
  EXPECT_NEAR(Dot(f.u, f.w), 0, 1e-12);
  EXPECT_NEAR(Dot(f.v, f.w), 0, 1e-12);
  const Vec3 uxw = Cross(f.u, f.w);
  EXPECT_NEAR(Length(uxw - f.v), 0, 1e-12) << "v = u x w";
}

void ExpectVec(Vec3 got, Vec3 want) {
  EXPECT_NEAR(Length(got - want), 0, 1e-12) << got.ToString() << " vs " << want.ToString();
}

TEST(LuminaireFrameTest, DownlightSpinZeroIsTheSceneFrame) {
  const LuminaireFrame f = FrameOf({.position_m = {0, 0, 3}});
  ExpectOrthonormal(f);
  ExpectVec(f.u, {1, 0, 0});
  ExpectVec(f.v, {0, 1, 0});  // seen from above, C90 is +y (photometry.h)
  ExpectVec(f.w, {0, 0, -1});
}

TEST(LuminaireFrameTest, DownlightSpin90TurnsC0ToPlusY) {
  const LuminaireFrame f = FrameOf({.position_m = {0, 0, 3}, .spin_deg = 90});
  ExpectOrthonormal(f);
  ExpectVec(f.u, {0, 1, 0});
  ExpectVec(f.v, {-1, 0, 0});
}

TEST(LuminaireFrameTest, UplightIsTheHalfTurnAboutX) {
  const LuminaireFrame f = FrameOf({.aim = {0, 0, 2}});
  ExpectOrthonormal(f);
  ExpectVec(f.u, {1, 0, 0});
  ExpectVec(f.v, {0, -1, 0});
  ExpectVec(f.w, {0, 0, 1});
}

TEST(LuminaireFrameTest, SidewaysAimsUseTheSmallestRotation) {
  // -z to +x: a quarter turn about y, which takes +x to +z.
  const LuminaireFrame fx = FrameOf({.aim = {3, 0, 0}});
  ExpectOrthonormal(fx);
  ExpectVec(fx.u, {0, 0, 1});
  // -z to +y: a quarter turn about x, which keeps +x.
  const LuminaireFrame fy = FrameOf({.aim = {0, 1, 0}});
  ExpectOrthonormal(fy);
  ExpectVec(fy.u, {1, 0, 0});
  ExpectVec(fy.v, {0, 0, 1});
}

TEST(LuminaireFrameTest, OrthonormalForManyAimsAndSpins) {
  for (int k = 0; k < 200; ++k) {
    const double a = 0.37 * k, b = 0.11 * k;
    const LuminairePose pose{
        .aim = {std::cos(a) * std::sin(b), std::sin(a) * std::sin(b), std::cos(b) + 1e-3 * k},
        .spin_deg = 17.0 * k};
    const LuminaireFrame f = FrameOf(pose);
    ExpectOrthonormal(f);
    ExpectVec(f.w, Normalize(pose.aim));
    // Spin turns u counter-clockwise seen looking along w: towards v.
    const LuminaireFrame f0 = FrameOf({.aim = pose.aim});
    const double s = pose.spin_deg * kPi / 180;
    ExpectVec(f.u, std::cos(s) * f0.u + std::sin(s) * f0.v);
  }
}

TEST(LuminaireFrameTest, IntensityTowardAppliesTheFrameAndTheTilt) {
  PhotometricTable t = CosineTable(100);
  t.tilt_deg = {0, 90};
  t.tilt_factor = {1, 0.5};
  StatusOr<Photometry> ph = Photometry::FromTable(std::move(t));
  ASSERT_TRUE(ph.ok());
  // Aimed down: 100 cd straight down, 100 cos 60 at 60 degrees.
  EXPECT_NEAR(IntensityToward(*ph, {}, {0, 0, -1}), 100, 1e-9);
  EXPECT_NEAR(IntensityToward(*ph, {}, {std::sin(kPi / 3), 0, -0.5}), 50, 0.01);
  // Aimed sideways (+x): tilted 90 degrees from nadir, so half.
  EXPECT_NEAR(IntensityToward(*ph, {.aim = {1, 0, 0}}, {1, 0, 0}), 50, 1e-9);
  EXPECT_NEAR(IntensityToward(*ph, {.aim = {1, 0, 0}}, {0, 0, -1}), 0, 1e-9);
  // Tilted 45 degrees: the factor interpolates to 0.75.
  EXPECT_NEAR(IntensityToward(*ph, {.aim = {1, 0, -1}}, Normalize({1, 0, -1})), 75, 1e-6);
}

TEST(DirectLightingTest, IsotropicPointOverAFloorFollowsTheInverseSquareCosineLaw) {
  // E = I cos(theta) / d^2 = I h / d^3.
  const double intensity = 250, h = 2;
  const Vec3 pos{0.03, -0.02, h};
  const Lit lit = Light(Floor(-4, -4, 4, 4), {.max_edge_m = 0.1},
                        Photometry::Isotropic(4 * kPi * intensity), {.position_m = pos});
  ASSERT_EQ(lit.mesh.num_patches(), 6400);
  double worst = 0;
  for (std::size_t i : SpreadIndices(lit.e.size(), 12)) {
    const Patch& p = lit.mesh.patches[i];
    const double want = PatchMean(p, [&](Vec3 x) {
      const double d = Length(pos - x);
      return intensity * h / (d * d * d);
    });
    EXPECT_NEAR(lit.e[i], want, 0.005 * want) << "patch " << i << " at " << p.centroid_m.ToString();
    worst = std::max(worst, std::abs(lit.e[i] / want - 1));
  }
  std::printf("isotropic point: worst of 12 patches %.4f%%; %s\n", 100 * worst,
              lit.stats.ToString().c_str());
}

TEST(DirectLightingTest, LargePatchesCloseToTheSourceAreAveraged) {
  // 0.5 m patches 0.6 m under the source: the centroid value is 20% off the
  // mean under the source; the receiver grid brings it within about 1%
  // (midpoint rule with k = 4 on a 0.5 m patch at 0.6 m: (s/h)^2 / (4 k^2)).
  const double intensity = 100, h = 0.6;
  const Vec3 pos{0.1, 0.05, h};
  const Lit lit = Light(Floor(-2, -2, 2, 2), {.max_edge_m = 0.5},
                        Photometry::Isotropic(4 * kPi * intensity), {.position_m = pos});
  ASSERT_EQ(lit.mesh.num_patches(), 64);
  double worst = 0;
  for (std::size_t i = 0; i < lit.e.size(); ++i) {
    const Patch& p = lit.mesh.patches[i];
    const double want = PatchMean(p, [&](Vec3 x) {
      const double d = Length(pos - x);
      return intensity * h / (d * d * d);
    });
    EXPECT_NEAR(lit.e[i], want, 0.015 * want) << "patch " << i;
    worst = std::max(worst, std::abs(lit.e[i] / want - 1));
  }
  std::printf("0.5 m patches at 0.6 m: worst %.4f%%\n", 100 * worst);
}

TEST(DirectLightingTest, LambertianDownlightGivesI0HSquaredOverDToTheFourth) {
  const double i0 = 800, h = 1.5;
  const Vec3 pos{-0.2, 0.3, h};
  StatusOr<Photometry> ph = Photometry::FromTable(CosineTable(i0));
  ASSERT_TRUE(ph.ok());
  const Lit lit = Light(Floor(-4, -4, 4, 4), {.max_edge_m = 0.1}, *ph, {.position_m = pos});
  double worst = 0;
  for (std::size_t i : SpreadIndices(lit.e.size(), 12)) {
    const Patch& p = lit.mesh.patches[i];
    const double want = PatchMean(p, [&](Vec3 x) {
      const double d = Length(pos - x);
      return i0 * h * h / (d * d * d * d);
    });
    EXPECT_NEAR(lit.e[i], want, 0.005 * want) << "patch " << i;
    worst = std::max(worst, std::abs(lit.e[i] / want - 1));
  }
  std::printf("Lambertian downlight: worst of 12 patches %.4f%%\n", 100 * worst);
}

TEST(DirectLightingTest, SpinTurnsAnAsymmetricDistribution) {
  // Light only around C90 (C in [60, 120]).
  PhotometricTable t;
  for (int c = 0; c <= 360; c += 30) t.planes_deg.push_back(c);
  t.angles_deg = {0, 80, 90};
  for (double c : t.planes_deg) {
    const double v = (c >= 60 && c <= 120) ? 500 : 0;
    t.cd.insert(t.cd.end(), {v, v, 0});
  }
  StatusOr<Photometry> ph = Photometry::FromTable(std::move(t));
  ASSERT_TRUE(ph.ok());
  const Scene floor = Floor(-3, -3, 3, 3);
  const Vec3 pos{0, 0, 1};
  // The patch whose centroid is (x, y): its mean illuminance, and the
  // expected mean where the distribution gives it the full 500 cd.
  auto at = [](const Lit& lit, double x, double y) {
    for (std::size_t i = 0; i < lit.e.size(); ++i) {
      const Vec3 c = lit.mesh.patches[i].centroid_m;
      if (std::abs(c.x - x) < 0.01 && std::abs(c.y - y) < 0.01) return i;
    }
    ADD_FAILURE() << "no patch at " << x << ", " << y;
    return std::size_t{0};
  };
  auto full = [&](const Lit& lit, std::size_t i) {
    return PatchMean(lit.mesh.patches[i], [&](Vec3 x) {
      const double d = Length(pos - x);
      return 500 * pos.z / (d * d * d);
    });
  };
  // Spin 0: C90 = +y is lit. The patch at (0.1, 1.5) spans C 83..90 and
  // gamma up to 58 degrees: all 500 cd.
  const Lit spin0 = Light(floor, {.max_edge_m = 0.2}, *ph, {.position_m = pos});
  const std::size_t lit0 = at(spin0, 0.1, 1.5);
  EXPECT_NEAR(spin0.e[lit0], full(spin0, lit0), 0.005 * full(spin0, lit0));
  EXPECT_EQ(spin0.e[at(spin0, 0.1, -1.5)], 0);
  EXPECT_EQ(spin0.e[at(spin0, 1.5, 0.1)], 0);
  EXPECT_EQ(spin0.e[at(spin0, -1.5, 0.1)], 0);
  // Spin 90: C0 -> +y, so C90 -> u x w = -x.
  const Lit spin90 = Light(floor, {.max_edge_m = 0.2}, *ph, {.position_m = pos, .spin_deg = 90});
  const std::size_t lit90 = at(spin90, -1.5, 0.1);
  EXPECT_NEAR(spin90.e[lit90], full(spin90, lit90), 0.005 * full(spin90, lit90));
  EXPECT_EQ(spin90.e[at(spin90, 1.5, 0.1)], 0);
  EXPECT_EQ(spin90.e[at(spin90, 0.1, 1.5)], 0);
  EXPECT_EQ(spin90.e[at(spin90, 0.1, -1.5)], 0);
}

// Sum of A_i H_i over a closed box: all of the source's flux.
double FluxOnSurfaces(const Lit& lit) {
  double flux = 0;
  for (std::size_t i = 0; i < lit.e.size(); ++i) flux += lit.mesh.patches[i].area_m2 * lit.e[i];
  return flux;
}

TEST(DirectLightingTest, ClosedBoxReceivesTheFluxOfAnIsotropicSource) {
  const double phi = 1000;
  const Lit lit = Light(testing::UnitCubeInside(), {.max_edge_m = 0.05}, Photometry::Isotropic(phi),
                        {.position_m = {0.3, 0.6, 0.45}});
  const double flux = FluxOnSurfaces(lit);
  EXPECT_NEAR(flux, phi, 0.005 * phi);
  std::printf("isotropic in a box: %.3f lm of %.0f (%+.4f%%); %s\n", flux, phi,
              100 * (flux / phi - 1), lit.stats.ToString().c_str());
}

TEST(DirectLightingTest, ClosedBoxReceivesTheFluxOfAnAsymmetricTiltedSource) {
  const Photometry ph = AsymmetricTable();
  const Lit lit = Light(testing::UnitCubeInside(), {.max_edge_m = 0.05}, ph,
                        {.position_m = {0.55, 0.4, 0.7}, .aim = {0.3, -0.2, -1}, .spin_deg = 30});
  const double flux = FluxOnSurfaces(lit);
  EXPECT_NEAR(flux, ph.flux_lm(), 0.005 * ph.flux_lm());
  std::printf("asymmetric in a box: %.3f lm of %.3f (%+.4f%%)\n", flux, ph.flux_lm(),
              100 * (flux / ph.flux_lm() - 1));
}

TEST(DirectLightingTest, AnOccluderCastsItsShadow) {
  // A 1 m plate at z = 1 under a point at z = 2 shades the floor's
  // [-1, 1]^2 exactly (its projection); everywhere else is fully lit.
  SceneBuilder b;
  b.Quad("floor", {-3, -3, 0}, {3, -3, 0}, {3, 3, 0}, {-3, 3, 0});
  b.Quad("plate", {-0.5, -0.5, 1}, {0.5, -0.5, 1}, {0.5, 0.5, 1}, {-0.5, 0.5, 1});
  const double intensity = 100;
  const Vec3 pos{0, 0, 2};
  const Lit lit = Light(b.Build(), {.max_edge_m = 0.1}, Photometry::Isotropic(4 * kPi * intensity),
                        {.position_m = pos});
  int shaded = 0, lit_full = 0, plate = 0;
  for (std::size_t i = 0; i < lit.e.size(); ++i) {
    const Patch& p = lit.mesh.patches[i];
    const Vec3 c = p.centroid_m;
    const double h = pos.z - c.z;
    const double full = PatchMean(p, [&](Vec3 x) {
      const double d = Length(pos - x);
      return intensity * h / (d * d * d);
    });
    if (c.z > 0.5) {  // the plate's top
      EXPECT_NEAR(lit.e[i], full, 0.005 * full) << "plate patch " << i;
      ++plate;
    } else if (std::max(std::abs(c.x), std::abs(c.y)) < 0.95) {
      EXPECT_EQ(lit.e[i], 0) << "floor patch under the plate at " << c.ToString();
      ++shaded;
    } else if (std::max(std::abs(c.x), std::abs(c.y)) > 1.05) {
      EXPECT_NEAR(lit.e[i], full, 0.005 * full) << "floor patch outside at " << c.ToString();
      ++lit_full;
    }
  }
  EXPECT_EQ(plate, 100);
  std::printf("occluder: %s\n", lit.stats.ToString().c_str());
  EXPECT_GT(shaded, 300);
  EXPECT_GT(lit_full, 3000);
}

// A 1 m x 1 m Lambertian panel (I = L A cos gamma) at height h over a small
// floor patch grid: E = pi L F(point -> rectangle).
struct PanelResult {
  double worst_under = 0;   // relative, over the floor patches under the panel
  double worst_beyond = 0;  // ... and beyond its edge
  double centre = 0;
};

PanelResult PanelOverFloor(double h, const DirectOptions& options) {
  const double lum = 1000;  // cd/m^2
  PhotometricTable t = CosineTable(lum * 1.0);
  t.opening = {.length_m = 1, .width_m = 1};
  StatusOr<Photometry> ph = Photometry::FromTable(std::move(t));
  EXPECT_TRUE(ph.ok());
  // Receivers under the panel, 2 cm patches from the centre to past the edge.
  const Lit lit = Light(Floor(-0.05, -0.05, 0.65, 0.05), {.max_edge_m = 0.02}, *ph,
                        {.position_m = {0, 0, h}}, options);
  PanelResult r;
  for (std::size_t i = 0; i < lit.e.size(); ++i) {
    const Patch& p = lit.mesh.patches[i];
    const double px = p.centroid_m.x, py = p.centroid_m.y;
    const double want = PatchMean(
        p, [&](Vec3 x) { return kPi * lum * RectangleFactor(-0.5, 0.5, -0.5, 0.5, x.x, x.y, h); });
    const double err = lit.e[i] / want - 1;
    if (std::abs(px) < 0.011 && std::abs(py) < 0.011) r.centre = err;
    double& worst = std::abs(px) < 0.5 ? r.worst_under : r.worst_beyond;
    worst = std::max(worst, std::abs(err));
  }
  return r;
}

TEST(DirectLightingTest, NearFieldPanelMatchesTheRectangleFactor) {
  for (double h : {0.2, 0.5, 1.0, 2.0, 3.0, 6.0}) {
    const PanelResult r = PanelOverFloor(h, {});
    // Under the panel: within 1.5% at every height (each opening cell is
    // near_field_factor times its size away, or an eighth of the panel where
    // the opening_grid cap binds). Grazing past the edge at 0.2 m the cells
    // nearest the receiver are seen almost edge-on and the midpoint rule is
    // 3.4% off.
    EXPECT_LT(r.worst_under, 0.015) << "h = " << h;
    EXPECT_LT(r.worst_beyond, h < 0.5 ? 0.04 : 0.015) << "h = " << h;
    EXPECT_LT(std::abs(r.centre), 0.01) << "h = " << h;
    std::printf(
        "1 m panel at %.1f m: centre %+.3f%%, worst under it %.3f%%, beyond its edge %.3f%%\n", h,
        100 * r.centre, 100 * r.worst_under, 100 * r.worst_beyond);
  }
}

TEST(DirectLightingTest, NearFieldPointApproximationIsBadlyWrong) {
  // The inverse-square law from the panel's centre is 8x too high at 0.2 m.
  const PanelResult point = PanelOverFloor(0.2, {.opening_grid = 1});
  EXPECT_GT(point.centre, 5.0);
  const PanelResult coarse = PanelOverFloor(0.2, {.opening_grid = 4});
  EXPECT_LT(std::abs(coarse.centre), 0.08);
  std::printf("1 m panel at 0.2 m: point source %+.1f%%, opening grid 4 %+.2f%%\n",
              100 * point.centre, 100 * coarse.centre);
}

TEST(DirectLightingTest, ScalesWithTheMultiplier) {
  const Mesh mesh = MeshOf(Floor(-1, -1, 1, 1), {.max_edge_m = 0.25});
  StatusOr<EmbreeDevice> device = EmbreeDevice::Create();
  ASSERT_TRUE(device.ok());
  StatusOr<EmbreeScene> rtc = EmbreeScene::BuildFromMesh(*device, mesh);
  ASSERT_TRUE(rtc.ok());
  const Photometry ph = Photometry::Isotropic(1000);
  StatusOr<std::vector<float>> one =
      DirectIlluminance(*rtc, mesh, ph, {.position_m = {0, 0, 1}}, 1);
  StatusOr<std::vector<float>> three =
      DirectIlluminance(*rtc, mesh, ph, {.position_m = {0, 0, 1}}, 3);
  StatusOr<std::vector<float>> zero =
      DirectIlluminance(*rtc, mesh, ph, {.position_m = {0, 0, 1}}, 0);
  ASSERT_TRUE(one.ok() && three.ok() && zero.ok());
  for (std::size_t i = 0; i < one->size(); ++i) {
    EXPECT_FLOAT_EQ((*three)[i], 3 * (*one)[i]);
    EXPECT_EQ((*zero)[i], 0);
  }
}

TEST(DirectLightingTest, BackOfAPatchReceivesNothing) {
  const Lit lit = Light(Floor(-1, -1, 1, 1), {.max_edge_m = 0.5}, Photometry::Isotropic(1000),
                        {.position_m = {0, 0, -1}});
  for (float e : lit.e) EXPECT_EQ(e, 0);
  EXPECT_EQ(lit.stats.shadow_rays, 0u);
}

TEST(DirectLightingTest, BadInputsAreInvalidArgumentsNamingTheField) {
  const Mesh mesh = MeshOf(Floor(-1, -1, 1, 1), {.max_edge_m = 0.5});
  StatusOr<EmbreeDevice> device = EmbreeDevice::Create();
  ASSERT_TRUE(device.ok());
  StatusOr<EmbreeScene> rtc = EmbreeScene::BuildFromMesh(*device, mesh);
  ASSERT_TRUE(rtc.ok());
  const Photometry ph = Photometry::Isotropic(1000);
  const double nan = std::nan(""), inf = INFINITY;
  struct Case {
    LuminairePose pose;
    double multiplier;
    DirectOptions options;
    const char* field;
  };
  const Case cases[] = {
      {{.position_m = {nan, 0, 1}}, 1, {}, "position_m"},
      {{.position_m = {0, inf, 1}}, 1, {}, "position_m"},
      {{.position_m = {0, 0, 1}, .aim = {0, 0, 0}}, 1, {}, "aim"},
      {{.position_m = {0, 0, 1}, .aim = {0, nan, -1}}, 1, {}, "aim"},
      {{.position_m = {0, 0, 1}, .spin_deg = inf}, 1, {}, "spin_deg"},
      {{.position_m = {0, 0, 1}}, -1, {}, "multiplier"},
      {{.position_m = {0, 0, 1}}, nan, {}, "multiplier"},
      {{.position_m = {0, 0, 1}}, inf, {}, "multiplier"},
      {{.position_m = {0, 0, 1}}, 1, {.max_receiver_grid = 0}, "max_receiver_grid"},
      {{.position_m = {0, 0, 1}}, 1, {.opening_grid = 0}, "opening_grid"},
      {{.position_m = {0, 0, 1}}, 1, {.near_field_factor = nan}, "near_field_factor"},
  };
  for (const Case& c : cases) {
    StatusOr<std::vector<float>> e =
        DirectIlluminance(*rtc, mesh, ph, c.pose, c.multiplier, c.options);
    ASSERT_FALSE(e.ok()) << c.field;
    EXPECT_EQ(e.status().code(), StatusCode::kInvalidArgument) << e.status().ToString();
    EXPECT_NE(e.status().message().find(c.field), std::string::npos) << e.status().ToString();
  }
  EmbreeScene moved = std::move(*rtc);
  StatusOr<std::vector<float>> e = DirectIlluminance(*rtc, mesh, ph, {.position_m = {0, 0, 1}}, 1);
  EXPECT_EQ(e.status().code(), StatusCode::kInvalidArgument) << e.status().ToString();
}

TEST(DirectLightingTest, CancelledBeforeStartReturnsCancelled) {
  const Mesh mesh = MeshOf(Floor(-1, -1, 1, 1), {.max_edge_m = 0.1});
  StatusOr<EmbreeDevice> device = EmbreeDevice::Create();
  ASSERT_TRUE(device.ok());
  StatusOr<EmbreeScene> rtc = EmbreeScene::BuildFromMesh(*device, mesh);
  ASSERT_TRUE(rtc.ok());
  CancellationToken token;
  token.Cancel();
  JobHooks hooks;
  hooks.cancel = &token;
  StatusOr<std::vector<float>> e = DirectIlluminance(*rtc, mesh, Photometry::Isotropic(1000),
                                                     {.position_m = {0, 0, 1}}, 1, {}, hooks);
  EXPECT_EQ(e.status().code(), StatusCode::kCancelled) << e.status().ToString();
}

TEST(DirectLightingTest, ProgressRisesToOne) {
  const Mesh mesh = MeshOf(Floor(-1, -1, 1, 1), {.max_edge_m = 0.05});
  StatusOr<EmbreeDevice> device = EmbreeDevice::Create();
  ASSERT_TRUE(device.ok());
  StatusOr<EmbreeScene> rtc = EmbreeScene::BuildFromMesh(*device, mesh);
  ASSERT_TRUE(rtc.ok());
  std::vector<double> seen;
  JobHooks hooks;
  hooks.progress = [&](double f) { seen.push_back(f); };
  ASSERT_TRUE(DirectIlluminance(*rtc, mesh, Photometry::Isotropic(1000), {.position_m = {0, 0, 1}},
                                1, {}, hooks)
                  .ok());
  ASSERT_FALSE(seen.empty());
  for (std::size_t k = 1; k < seen.size(); ++k) EXPECT_GE(seen[k], seen[k - 1]);
  EXPECT_EQ(seen.back(), 1.0);
}

TEST(EmbreeSceneTest, BuildFromMeshRejectsABadVertexIndex) {
  Mesh mesh = MeshOf(Floor(-1, -1, 1, 1), {.max_edge_m = 1});
  StatusOr<EmbreeDevice> device = EmbreeDevice::Create();
  ASSERT_TRUE(device.ok());
  mesh.patches[2].vertex[1] = static_cast<int32_t>(mesh.vertices_m.size());
  StatusOr<EmbreeScene> rtc = EmbreeScene::BuildFromMesh(*device, mesh);
  EXPECT_EQ(rtc.status().code(), StatusCode::kInvalidArgument) << rtc.status().ToString();
}

// Calculation points (DirectIlluminanceAtPoints): one receiver point each,
// so the closed forms hold at the point itself.
std::vector<float> AtPoints(const Scene& scene, const std::vector<CalcPoint>& points,
                            const Photometry& ph, const LuminairePose& pose,
                            const DirectOptions& options = {}) {
  const Mesh mesh = MeshOf(scene, {.max_edge_m = 1});
  StatusOr<EmbreeDevice> device = EmbreeDevice::Create();
  EXPECT_TRUE(device.ok());
  StatusOr<EmbreeScene> rtc = EmbreeScene::BuildFromMesh(*device, mesh);
  EXPECT_TRUE(rtc.ok());
  StatusOr<std::vector<float>> e = DirectIlluminanceAtPoints(*rtc, points, ph, pose, 1.0, options);
  EXPECT_TRUE(e.ok()) << e.status().ToString();
  return std::move(*e);
}

std::vector<CalcPoint> DozenPointsOnTheFloor() {
  std::vector<CalcPoint> points;
  for (int k = 0; k < 12; ++k) {
    // On the floor itself (the ray lift keeps the floor from shadowing
    // them), one tilted to check the cosine is taken on the point's normal.
    points.push_back({{-3.5 + 0.61 * k, 2.7 - 0.47 * k, 0}, {0, 0, 1}});
  }
  points[5].normal = Normalize({0.3, -0.2, 1});
  return points;
}

TEST(DirectAtPointsTest, IsotropicAndLambertianSourcesFollowTheClosedForms) {
  const Vec3 pos{-0.2, 0.3, 1.5};
  const std::vector<CalcPoint> points = DozenPointsOnTheFloor();
  const double intensity = 250;
  const std::vector<float> iso = AtPoints(
      Floor(-4, -4, 4, 4), points, Photometry::Isotropic(4 * kPi * intensity), {.position_m = pos});
  StatusOr<Photometry> cosine = Photometry::FromTable(CosineTable(800));
  ASSERT_TRUE(cosine.ok());
  const std::vector<float> lam =
      AtPoints(Floor(-4, -4, 4, 4), points, *cosine, {.position_m = pos});
  double worst = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Vec3 to = pos - points[i].position_m;
    const double d = Length(to);
    const double cos_r = Dot(points[i].normal, to) / d;
    const double cos_l = to.z / d;  // the downlight's gamma
    const double want_iso = intensity * cos_r / (d * d);
    const double want_lam = 800 * cos_l * cos_r / (d * d);
    EXPECT_NEAR(iso[i], want_iso, 1e-3 * want_iso) << "point " << i;
    EXPECT_NEAR(lam[i], want_lam, 1e-3 * want_lam) << "point " << i;
    worst = std::max({worst, std::abs(iso[i] / want_iso - 1), std::abs(lam[i] / want_lam - 1)});
  }
  std::printf("points: isotropic and Lambertian sources, worst of 24 values %.2e\n", worst);
}

TEST(DirectAtPointsTest, AgreesWithDirectIlluminanceOnASmallPatch) {
  // A 2 cm patch 1.2 m from the source: the patch mean is the value at its
  // centre to (2 cm / 1.2 m)^2 / 24, far below 1e-4.
  const Scene scene = Floor(0.49, 0.29, 0.51, 0.31);
  const LuminairePose pose{.position_m = {-0.1, 0.2, 1.2}};
  StatusOr<Photometry> cosine = Photometry::FromTable(CosineTable(800));
  ASSERT_TRUE(cosine.ok());
  const Lit lit = Light(scene, {.max_edge_m = 1}, *cosine, pose);
  ASSERT_EQ(lit.e.size(), 1u);
  const std::vector<float> at =
      AtPoints(scene, {{lit.mesh.patches[0].centroid_m, {0, 0, 1}}}, *cosine, pose);
  EXPECT_NEAR(at[0], lit.e[0], 1e-4 * lit.e[0]);
  std::printf("point %.6f lx against patch %.6f lx\n", at[0], lit.e[0]);
}

TEST(DirectAtPointsTest, NearFieldPanelMatchesTheRectangleFactor) {
  // The 1 m Lambertian panel 0.5 m over points: the opening is spread as for
  // patches, E = pi L F(point -> rectangle).
  const double lum = 1000, h = 0.5;
  PhotometricTable t = CosineTable(lum);
  t.opening = {.length_m = 1, .width_m = 1};
  StatusOr<Photometry> ph = Photometry::FromTable(std::move(t));
  ASSERT_TRUE(ph.ok());
  const std::vector<CalcPoint> points = {
      {{0, 0, 0}, {0, 0, 1}}, {{0.3, 0.1, 0}, {0, 0, 1}}, {{0.8, 0, 0}, {0, 0, 1}}};
  const std::vector<float> e =
      AtPoints(Floor(-1, -1, 1, 1), points, *ph, {.position_m = {0, 0, h}});
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Vec3 x = points[i].position_m;
    const double want = kPi * lum * RectangleFactor(-0.5, 0.5, -0.5, 0.5, x.x, x.y, h);
    EXPECT_NEAR(e[i], want, 0.015 * want) << "point " << i;
    std::printf("panel at 0.5 m, point %zu: %+.3f%%\n", i, 100 * (e[i] / want - 1));
  }
}

TEST(DirectAtPointsTest, BadPointsAreInvalidArguments) {
  const Mesh mesh = MeshOf(Floor(-1, -1, 1, 1), {.max_edge_m = 1});
  StatusOr<EmbreeDevice> device = EmbreeDevice::Create();
  ASSERT_TRUE(device.ok());
  StatusOr<EmbreeScene> rtc = EmbreeScene::BuildFromMesh(*device, mesh);
  ASSERT_TRUE(rtc.ok());
  const std::vector<CalcPoint> bad = {{{0, 0, 0}, {0, 0, 1}}, {{0, 0, 0}, {0, 0, 0}}};
  StatusOr<std::vector<float>> e = DirectIlluminanceAtPoints(*rtc, bad, Photometry::Isotropic(1000),
                                                             {.position_m = {0, 0, 1}}, 1.0);
  ASSERT_FALSE(e.ok());
  EXPECT_NE(e.status().message().find("points[1]"), std::string::npos);
}

// The performance case of the brief (and a figure for relight-bench): a
// 10 x 8 x 3 m room of about 8000 patches, 48 diffuse 0.6 m downlights just
// under the ceiling. Checks that the room receives every luminaire's flux
// (a closed room) and prints the time and Embree's ray rate; no timing
// assertion (the machine is shared).
TEST(DirectLightingTest, RoomWith48Downlights) {
  SceneBuilder b;
  b.FaceToward({5, 4, 1.5});
  const double X = 10, Y = 8, Z = 3;
  b.Quad("floor", {0, 0, 0}, {X, 0, 0}, {X, Y, 0}, {0, Y, 0});
  b.Quad("ceiling", {0, 0, Z}, {X, 0, Z}, {X, Y, Z}, {0, Y, Z});
  b.Quad("wall", {0, 0, 0}, {X, 0, 0}, {X, 0, Z}, {0, 0, Z});
  b.Quad("wall", {0, Y, 0}, {X, Y, 0}, {X, Y, Z}, {0, Y, Z});
  b.Quad("wall", {0, 0, 0}, {0, Y, 0}, {0, Y, Z}, {0, 0, Z});
  b.Quad("wall", {X, 0, 0}, {X, Y, 0}, {X, Y, Z}, {X, 0, Z});
  const Mesh mesh = MeshOf(b.Build(), {.target_patches = 8000});
  StatusOr<EmbreeDevice> device = EmbreeDevice::Create();
  ASSERT_TRUE(device.ok());
  StatusOr<EmbreeScene> rtc = EmbreeScene::BuildFromMesh(*device, mesh);
  ASSERT_TRUE(rtc.ok());
  PhotometricTable t = CosineTable(1000 / kPi);  // 1000 lm
  t.opening = {.length_m = 0.6, .width_m = 0.6};
  StatusOr<Photometry> ph = Photometry::FromTable(std::move(t));
  ASSERT_TRUE(ph.ok());

  std::vector<double> total(static_cast<std::size_t>(mesh.num_patches()), 0.0);
  DirectStats sum;
  for (int ix = 0; ix < 8; ++ix) {
    for (int iy = 0; iy < 6; ++iy) {
      DirectStats s;
      StatusOr<std::vector<float>> e = DirectIlluminance(
          *rtc, mesh, *ph, {.position_m = {0.625 + 1.25 * ix, 0.667 + 1.333 * iy, Z - 0.01}}, 1, {},
          {}, &s);
      ASSERT_TRUE(e.ok()) << e.status().ToString();
      for (std::size_t i = 0; i < total.size(); ++i) total[i] += (*e)[i];
      sum.shadow_rays += s.shadow_rays;
      sum.receiver_points += s.receiver_points;
      sum.seconds += s.seconds;
      sum.trace_seconds += s.trace_seconds;
    }
  }
  double flux = 0;
  for (std::size_t i = 0; i < total.size(); ++i) flux += mesh.patches[i].area_m2 * total[i];
  const double want = 48 * ph->flux_lm();
  EXPECT_NEAR(flux, want, 0.01 * want);
  std::printf("room, %d patches, 48 downlights: %s; %.2f Mrays/s wall; flux %+.3f%%\n",
              mesh.num_patches(), sum.ToString().c_str(),
              double(sum.shadow_rays) / sum.seconds * 1e-6, 100 * (flux / want - 1));
}

}  // namespace
}  // namespace relight::engine
