// Calculation points and grids through the whole server: objects uploaded
// over gRPC, stored, served and relit. Every illuminance is checked against
// an analytic value (point sources over a plane, the point-to-rectangle
// configuration factor, an independent quadrature of the second bounce) or
// against the patch solution where both are valid, never against the
// server's own earlier output, except where the claim itself is "the same
// answer" (a restart answers bit-identically; a moved luminaire equals one
// placed there from the start).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "tests/service/lighting_scenes.h"
#include "tests/service/service_fixture.h"

namespace relight::testing {
namespace {

constexpr double kPi = std::numbers::pi;

// The configuration factor from a point at height c above the corner of a
// parallel a x b rectangle, facing it (Howell's catalogue, B-3).
double CornerFactor(double a, double b, double c) {
  const double x = a / c, y = b / c;
  const double sx = std::sqrt(1 + x * x), sy = std::sqrt(1 + y * y);
  return (x / sx * std::atan(y / sx) + y / sy * std::atan(x / sy)) / (2 * kPi);
}

// The same for a point above (px, py) inside the rectangle [0, w] x [0, d]:
// the four rectangles that meet below it.
double ParallelFactor(double w, double d, double px, double py, double c) {
  return CornerFactor(px, py, c) + CornerFactor(w - px, py, c) + CornerFactor(px, d - py, c) +
         CornerFactor(w - px, d - py, c);
}

// integral over the floor [0, w] x [0, d] (z = 0, facing +z) of
// b(q) cos(theta_p) cos(theta_q) / (pi r^2) dA: the illuminance at p (normal
// n) from a floor of radiosity b, by the midpoint rule on k x k cells.
template <typename B>
double FloorQuadrature(double w, double d, Vec3 p, Vec3 n, B b, int k = 800) {
  double sum = 0;
  const double dx = w / k, dy = d / k;
  for (int i = 0; i < k; ++i) {
    for (int j = 0; j < k; ++j) {
      const Vec3 q{(i + 0.5) * dx, (j + 0.5) * dy, 0};
      const Vec3 r = q - p;
      const double r2 = Dot(r, r);
      const double cp = Dot(r, n), cq = p.z;  // cos x r at p and at q
      if (cp <= 0) continue;
      sum += b(q) * cp * cq / (kPi * r2 * r2);
    }
  }
  return sum * dx * dy;
}

v1::CalcObject Points(const std::string& name, const std::vector<std::pair<Vec3, Vec3>>& pts) {
  v1::CalcObject o;
  o.set_name(name);
  for (const auto& [p, n] : pts) {
    for (double v : {p.x, p.y, p.z}) o.mutable_points()->add_positions_m(v);
    for (double v : {n.x, n.y, n.z}) o.mutable_points()->add_normals(v);
  }
  return o;
}

v1::CalcObject WorkPlane(const std::string& name, double height, std::vector<double> area = {},
                         double spacing = 0) {
  v1::CalcObject o;
  o.set_name(name);
  o.set_spacing_m(spacing);
  o.mutable_workplane()->set_height_m(height);
  for (double v : area) o.mutable_workplane()->add_area(v);
  return o;
}

class CalculationsTest : public ::testing::Test {
 protected:
  CalculationsTest() : fx_(Transport::kInProcess) {}

  std::string UploadReady(const client::SceneData& scene, double max_edge,
                          const std::string& name) {
    return testing::UploadReady(fx_.client(), scene, max_edge, name);
  }

  StatusOr<v1::LayoutStatus> SetLayout(const std::string& id, std::vector<v1::Luminaire> ls) {
    return testing::SetLayout(fx_.client(), id, std::move(ls));
  }

  StatusOr<v1::CalculationsStatus> Put(const std::string& id, std::vector<v1::CalcObject> objs,
                                       std::vector<std::string> remove = {}) {
    v1::UpdateCalculationsRequest req;
    req.set_scene_id(id);
    for (v1::CalcObject& o : objs) *req.add_put() = std::move(o);
    for (const std::string& r : remove) req.add_remove(r);
    return fx_.client().UpdateCalculations(req);
  }

  // Every luminaire and emitting surface on, with the named objects.
  v1::RelightResponse Own(const std::string& id, std::vector<std::string> calcs) {
    v1::RelightRequest req;
    req.set_scene_id(id);
    req.mutable_own();
    for (const std::string& c : calcs) req.add_calculations(c);
    req.set_calculations_rgb(true);
    return Solve(req);
  }

  v1::RelightResponse Solve(const v1::RelightRequest& req) {
    StatusOr<v1::RelightResponse> r = fx_.client().Solve(req);
    EXPECT_TRUE(r.ok()) << r.status().ToString();
    return r.ok() ? *r : v1::RelightResponse();
  }

  ServerFixture fx_;
};

// CIE 171:2006, point sources over a plane: at every point of a work-plane
// grid in a black room, E = I cos(theta) / d^2 for an isotropic source and
// I0 h^2 / d^4 for a cosine downlight, direct only; the grid follows the
// EN 12464-1 rule and insets its points half a cell.
TEST_F(CalculationsTest, PointSourcesOverAWorkPlaneInABlackRoom) {
  const double w = 10, d = 8, h = 3, wp = 0.8;
  std::vector<v1::Surface> black;
  for (const char* n : {"floor", "ceiling", "s", "n", "w", "e"}) black.push_back(Surf(n, 0));
  const std::string id = UploadReady(Room(w, d, h, black), 1.0, "black office");
  const double phi = 2000, i0 = 600;
  v1::Luminaire cosine = Isotropic("down", 0, {7, 5, 2.8}, "c2");
  cosine.mutable_photometry()->set_ies(LambertianIes(i0));
  ASSERT_TRUE(SetLayout(id, {Isotropic("iso", phi, {3, 4, 2.8}, "c1"), cosine}).ok());

  StatusOr<v1::CalculationsStatus> st = Put(id, {WorkPlane("wp", wp)});
  ASSERT_TRUE(st.ok()) << st.status().ToString();
  ASSERT_EQ(st->objects_size(), 1);
  const v1::CalcObjectStatus& o = st->objects(0);
  // EN 12464-1: d = 10 m gives p = 0.2 x 5^1 = 1 m: 10 x 8 cells.
  EXPECT_DOUBLE_EQ(o.spacing_m(), 1.0);
  EXPECT_EQ(o.nu(), 10u);
  EXPECT_EQ(o.nv(), 8u);
  EXPECT_EQ(o.num_points(), 80u);
  EXPECT_NEAR(o.area_m2(), w * d, 1e-9);

  StatusOr<v1::CalculationsStatus> full = fx_.client().GetCalculations(id, true);
  ASSERT_TRUE(full.ok());
  const v1::CalcObjectStatus& g = full->objects(0);
  ASSERT_EQ(g.positions_m_size(), 3 * 80);
  EXPECT_NEAR(g.positions_m(0), 0.5, 1e-12);  // inset half a cell
  EXPECT_NEAR(g.positions_m(1), 0.5, 1e-12);
  EXPECT_NEAR(g.positions_m(2), wp, 1e-12);
  EXPECT_NEAR(g.positions_m(3 * 79), 9.5, 1e-12);
  EXPECT_NEAR(g.positions_m(3 * 79 + 1), 7.5, 1e-12);

  for (const char* circuit : {"c1", "c2"}) {
    SCOPED_TRACE(circuit);
    v1::RelightRequest req;
    req.set_scene_id(id);
    (*req.mutable_groups()->mutable_scales())[circuit].set_r(1);
    (*req.mutable_groups()->mutable_scales())[circuit].set_g(1);
    (*req.mutable_groups()->mutable_scales())[circuit].set_b(1);
    req.add_calculations("wp");
    const v1::RelightResponse r = Solve(req);
    ASSERT_EQ(r.calculations_size(), 1);
    const v1::CalcResult& c = r.calculations(0);
    ASSERT_EQ(c.lux_size(), 80);
    EXPECT_EQ(c.e_size(), 0) << "RGB only when asked for";
    double worst = 0;
    for (int i = 0; i < 80; ++i) {
      const Vec3 p{g.positions_m(3 * i), g.positions_m(3 * i + 1), g.positions_m(3 * i + 2)};
      double want = 0;
      if (std::string(circuit) == "c1") {
        const Vec3 r3 = Vec3{3, 4, 2.8} - p;
        const double dist = Length(r3);
        want = phi / (4 * kPi) * r3.z / (dist * dist * dist);
      } else {
        const Vec3 r3 = Vec3{7, 5, 2.8} - p;
        const double d2 = Dot(r3, r3);
        want = i0 * r3.z * r3.z / (d2 * d2);
      }
      worst = std::max(worst, std::abs(c.lux(i) - want) / want);
      EXPECT_NEAR(c.lux(i), want, 2e-3 * want) << "point " << i;
      EXPECT_EQ(c.lux_direct(i), c.lux(i)) << "a black room reflects nothing";
    }
    std::printf("%s over the work plane: worst of 80 points %.2e relative\n", circuit, worst);
    // The statistics, by hand: equal cells, so Em is the plain mean.
    double sum = 0, lo = INFINITY, hi = -INFINITY;
    for (float v : c.lux()) {
      sum += v;
      lo = std::min<double>(lo, v);
      hi = std::max<double>(hi, v);
    }
    EXPECT_NEAR(c.stats().em(), sum / 80, 1e-6 * sum / 80);
    EXPECT_EQ(c.stats().emin(), lo);
    EXPECT_EQ(c.stats().emax(), hi);
    EXPECT_NEAR(c.stats().u0(), lo / (sum / 80), 1e-6);
    EXPECT_NEAR(c.stats().emin_over_emax(), lo / hi, 1e-6);
    EXPECT_NEAR(c.stats().area_m2(), w * d, 1e-9);
  }
}

// A rectangle with the EN rule (d = 3 m: p = 0.2 x 5^log10(3)) and a
// polygon (an L: three of the four cells of a square) whose cells keep
// their areas.
TEST_F(CalculationsTest, AreasSpacingAndPolygons) {
  std::vector<v1::Surface> black;
  for (const char* n : {"floor", "ceiling", "s", "n", "w", "e"}) black.push_back(Surf(n, 0));
  const std::string id = UploadReady(Room(10, 8, 3, black), 1.0, "areas");
  v1::CalcObject l = WorkPlane("ell", 0.85, {0, 0, 4, 0, 4, 2, 2, 2, 2, 4, 0, 4}, 1.0);
  l.mutable_workplane()->set_polygon(true);
  StatusOr<v1::CalculationsStatus> st = Put(id, {WorkPlane("desk", 0.75, {1, 1, 4, 3}), l});
  ASSERT_TRUE(st.ok()) << st.status().ToString();
  ASSERT_EQ(st->objects_size(), 2);
  const v1::CalcObjectStatus& desk = st->objects(0);
  const double p = 0.2 * std::pow(5.0, std::log10(3.0));
  EXPECT_NEAR(desk.spacing_m(), p, 1e-12);
  EXPECT_EQ(desk.nu(), static_cast<uint32_t>(std::ceil(3 / p)));
  EXPECT_EQ(desk.nv(), static_cast<uint32_t>(std::ceil(2 / p)));
  EXPECT_NEAR(desk.area_m2(), 6, 1e-9);
  const v1::CalcObjectStatus& ell = st->objects(1);
  EXPECT_EQ(ell.num_points(), 12u);  // 16 cells of 1 m^2, 4 outside the L
  EXPECT_NEAR(ell.area_m2(), 12, 1e-9);
}

// The configuration factor from a point to a uniformly emitting floor (M
// lm/m^2, everything black): on the ceiling facing down E = M F with F the
// closed-form parallel-rectangle factor, on a wall against a quadrature; a
// point 10 mm from the floor sees nearly all of it. Answered alike on the
// group path and the solve path (dense emission).
TEST_F(CalculationsTest, PointsSeeAnEmittingFloorAsTheConfigurationFactorSays) {
  const double w = 4, d = 3, h = 2.5;
  const float m = 100;
  std::vector<v1::Surface> s = {Surf("floor", 0, m, "floor"),
                                Surf("ceiling", 0),
                                Surf("s", 0),
                                Surf("n", 0),
                                Surf("w", 0),
                                Surf("e", 0)};
  const std::string id = UploadReady(Room(w, d, h, s), 0.25, "emitting floor");
  const std::vector<std::pair<Vec3, Vec3>> pts = {
      {{2, 1.5, h}, {0, 0, -1}},            // ceiling centre
      {{0.7, 2.4, h - 0.001}, {0, 0, -1}},  // ceiling, off centre
      {{0.002, 1.2, 1.0}, {1, 0, 0}},       // west wall, facing the room
      {{2.5, 2.998, 0.3}, {0, -1, 0}},      // north wall, low
      {{1.3, 1.1, 0.01}, {0, 0, -1}},       // 10 mm above the floor, facing it
  };
  ASSERT_TRUE(Put(id, {Points("pts", pts)}).ok());
  const v1::RelightResponse own = Own(id, {"pts"});
  ASSERT_EQ(own.path(), v1::GROUP_RESPONSES);
  ASSERT_EQ(own.calculations_size(), 1);
  const v1::CalcResult& c = own.calculations(0);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const auto& [p, n] = pts[i];
    const double f = n.z < 0 ? ParallelFactor(w, d, p.x, p.y, p.z)
                             : FloorQuadrature(w, d, p, n, [](Vec3) { return 1.0; });
    EXPECT_NEAR(c.lux(static_cast<int>(i)), m * f, 2e-3 * m * f) << "point " << i;
    EXPECT_NEAR(c.lux_direct(static_cast<int>(i)), c.lux(static_cast<int>(i)),
                1e-5 * c.lux(static_cast<int>(i)))
        << "straight from the emitter";
  }
  EXPECT_GT(c.lux(4), 0.99 * m) << "10 mm above an emitting floor";

  // The solve path: the same emission, dense.
  StatusOr<client::Patches> patches = fx_.client().FetchPatches(id);
  ASSERT_TRUE(patches.ok());
  v1::RelightRequest dense;
  dense.set_scene_id(id);
  for (int i = 0; i < patches->num_patches; ++i) {
    const bool floor = patches->centroids[3 * i + 2] == 0.0f;
    for (int k = 0; k < 3; ++k) dense.mutable_dense()->add_rgb(floor ? m : 0);
  }
  dense.add_calculations("pts");
  const v1::RelightResponse solved = Solve(dense);
  ASSERT_EQ(solved.path(), v1::TRIANGULAR_SOLVE);
  ASSERT_EQ(solved.calculations_size(), 1);
  for (int i = 0; i < c.lux_size(); ++i) {
    EXPECT_NEAR(solved.calculations(0).lux(i), c.lux(i), 1e-4 * c.lux(i)) << "point " << i;
    EXPECT_NEAR(solved.calculations(0).lux_direct(i), c.lux_direct(i), 1e-4 * c.lux(i));
  }
}

// The second bounce: a grey floor (rho 0.5, the rest black) lit by an
// isotropic source; at a ceiling point the indirect illuminance is the
// floor's radiosity rho I cos / r^2 seen through the configuration factor,
// here by an independent quadrature of the analytic floor radiosity.
TEST_F(CalculationsTest, SecondBounceFromALitFloorMatchesAQuadrature) {
  const double w = 4, d = 4, h = 3, rho = 0.5, phi = 3000;
  const Vec3 lamp{2, 2, 2};
  std::vector<v1::Surface> s = {Surf("floor", static_cast<float>(rho)),
                                Surf("ceiling", 0),
                                Surf("s", 0),
                                Surf("n", 0),
                                Surf("w", 0),
                                Surf("e", 0)};
  const std::string id = UploadReady(Room(w, d, h, s), 0.2, "lit floor");
  ASSERT_TRUE(SetLayout(id, {Isotropic("lamp", phi, lamp)}).ok());
  const std::vector<std::pair<Vec3, Vec3>> pts = {{{2, 2, h}, {0, 0, -1}},
                                                  {{0.8, 3.1, h}, {0, 0, -1}}};
  ASSERT_TRUE(Put(id, {Points("ceiling", pts)}).ok());
  const v1::CalcResult c = Own(id, {"ceiling"}).calculations(0);
  const double intensity = phi / (4 * kPi);
  auto floor_b = [&](Vec3 q) {
    const Vec3 r = lamp - q;
    const double r2 = Dot(r, r);
    return rho * intensity * r.z / (r2 * std::sqrt(r2));
  };
  for (std::size_t i = 0; i < pts.size(); ++i) {
    const auto& [p, n] = pts[i];
    const Vec3 r = lamp - p;
    const double direct = intensity * Dot(Normalize(r), n) / Dot(r, r);
    const double indirect = FloorQuadrature(w, d, p, n, floor_b);
    const int k = static_cast<int>(i);
    EXPECT_NEAR(c.lux_direct(k), direct, 2e-3 * direct) << "point " << i;
    EXPECT_NEAR(c.lux(k) - c.lux_direct(k), indirect, 0.01 * indirect) << "point " << i;
    std::printf("ceiling point %zu: indirect %.4f lx, quadrature %.4f (%+.2e)\n", i,
                c.lux(k) - c.lux_direct(k), indirect, (c.lux(k) - c.lux_direct(k)) / indirect - 1);
  }
}

// Away from edges a point at a patch centroid and the patch itself agree
// (the patch averages what the point samples; the lamp is 2 m from both
// planes, 8 patch sides, where that average is the centre value to 0.3%):
// within 1%.
TEST_F(CalculationsTest, PointsAgreeWithPatchesAwayFromEdges) {
  const std::string id = UploadReady(UniformRoom(4, 0.5f), 0.25, "grey cube");
  ASSERT_TRUE(SetLayout(id, {Isotropic("lamp", 2000, {1.6, 2.3, 2.0})}).ok());
  StatusOr<client::Patches> patches = fx_.client().FetchPatches(id);
  ASSERT_TRUE(patches.ok());
  std::vector<std::pair<Vec3, Vec3>> pts;
  std::vector<int> which;
  for (int i = 0; i < patches->num_patches; ++i) {
    const float* c = &patches->centroids[3 * static_cast<std::size_t>(i)];
    const float* n = &patches->normals[3 * static_cast<std::size_t>(i)];
    const bool inner = c[0] > 0.9 && c[0] < 3.1 && c[1] > 0.9 && c[1] < 3.1;
    if (inner && (c[2] == 0.0f || c[2] == 4.0f)) {
      pts.push_back({{c[0], c[1], c[2]}, {n[0], n[1], n[2]}});
      which.push_back(i);
    }
  }
  ASSERT_GE(pts.size(), 40u);
  ASSERT_TRUE(Put(id, {Points("centroids", pts)}).ok());
  v1::RelightRequest req;
  req.set_scene_id(id);
  req.mutable_own();
  req.set_incident(true);
  req.add_calculations("centroids");
  const v1::RelightResponse r = Solve(req);
  double worst = 0;
  for (std::size_t k = 0; k < which.size(); ++k) {
    const double patch = r.incident_lux(which[k]);
    const double point = r.calculations(0).lux(static_cast<int>(k));
    worst = std::max(worst, std::abs(point - patch) / patch);
    EXPECT_NEAR(point, patch, 0.01 * patch) << "patch " << which[k];
  }
  std::printf("%zu centroids vs their patches: worst %.2e relative\n", which.size(), worst);
}

// Layout edits reach the points: a moved luminaire gives what an object
// computed with it there from the start gives, and circuit levels combine
// linearly.
TEST_F(CalculationsTest, LayoutEditsAndCircuitLevelsReachThePoints) {
  const std::string id = UploadReady(UniformRoom(3, 0.6f), 0.5, "edits");
  ASSERT_TRUE(SetLayout(id, {Isotropic("a", 1000, {1, 1, 2.5}, "c1"),
                             Isotropic("b", 600, {2, 2, 2.5}, "c2")})
                  .ok());
  ASSERT_TRUE(Put(id, {WorkPlane("wp", 0.8, {}, 0.5)}).ok());
  // Move b.
  v1::UpdateLayoutRequest move;
  move.set_scene_id(id);
  *move.add_luminaires() = Isotropic("b", 600, {0.7, 2.1, 2.0}, "c2");
  StatusOr<v1::LayoutStatus> moved = fx_.client().UpdateLayout(move);
  ASSERT_TRUE(moved.ok()) << moved.status().ToString();
  EXPECT_EQ(moved->recomputed(), 1u);
  const v1::CalcResult after_move = Own(id, {"wp"}).calculations(0);
  // The same object made afresh for the moved layout.
  ASSERT_TRUE(Put(id, {}, {"wp"}).ok());
  ASSERT_TRUE(Put(id, {WorkPlane("wp", 0.8, {}, 0.5)}).ok());
  const v1::CalcResult fresh = Own(id, {"wp"}).calculations(0);
  ASSERT_EQ(after_move.lux_size(), fresh.lux_size());
  for (int i = 0; i < fresh.lux_size(); ++i) {
    EXPECT_NEAR(after_move.lux(i), fresh.lux(i), 1e-5 * fresh.lux(i)) << "point " << i;
  }
  auto levels = [&](float c1, float c2) {
    v1::RelightRequest req;
    req.set_scene_id(id);
    for (auto [name, v] : {std::pair{"c1", c1}, std::pair{"c2", c2}}) {
      v1::Rgb& k = (*req.mutable_groups()->mutable_scales())[name];
      k.set_r(v);
      k.set_g(v);
      k.set_b(v);
    }
    req.add_calculations("wp");
    return Solve(req).calculations(0);
  };
  // The solve path answers the same: a surface override (here one that
  // changes nothing) takes it, the luminaires are added to its radiosity.
  v1::RelightRequest solve;
  solve.set_scene_id(id);
  for (const char* name : {"c1", "c2"}) {
    v1::Rgb& k = (*solve.mutable_groups()->mutable_scales())[name];
    k.set_r(1);
    k.set_g(1);
    k.set_b(1);
  }
  (*solve.mutable_groups()->mutable_surface_overrides())["floor"];
  solve.add_calculations("wp");
  const v1::RelightResponse solved = Solve(solve);
  ASSERT_EQ(solved.path(), v1::TRIANGULAR_SOLVE);
  for (int i = 0; i < fresh.lux_size(); ++i) {
    EXPECT_NEAR(solved.calculations(0).lux(i), fresh.lux(i), 1e-4 * fresh.lux(i)) << i;
    EXPECT_NEAR(solved.calculations(0).lux_direct(i), fresh.lux_direct(i), 1e-4 * fresh.lux(i));
  }
  const v1::CalcResult one = levels(1, 0), two = levels(0, 1), half = levels(0.5f, 1);
  for (int i = 0; i < fresh.lux_size(); ++i) {
    EXPECT_NEAR(one.lux(i) + two.lux(i), fresh.lux(i), 1e-5 * fresh.lux(i));
    EXPECT_NEAR(half.lux(i), 0.5 * one.lux(i) + two.lux(i), 1e-5 * fresh.lux(i));
    EXPECT_GT(fresh.lux(i), fresh.lux_direct(i)) << "a grey room reflects";
  }
}

// A coloured room (reflectance differs per channel, so every point response
// keeps three channels) answers alike on the group path and the solve path.
TEST_F(CalculationsTest, AColouredRoomAnswersAlikeOnBothPaths) {
  std::vector<v1::Surface> s;
  for (const char* n : {"floor", "ceiling", "s", "n", "w", "e"}) {
    v1::Surface x = Surf(n, 0.5f);
    x.mutable_reflectance()->set_r(0.7f);
    x.mutable_reflectance()->set_b(0.3f);
    s.push_back(x);
  }
  const std::string id = UploadReady(Room(3, 3, 3, s), 0.5, "coloured");
  ASSERT_TRUE(SetLayout(id, {Isotropic("a", 1000, {1, 1, 2.5}, "c1")}).ok());
  ASSERT_TRUE(Put(id, {WorkPlane("wp", 0.8, {}, 0.5)}).ok());
  const v1::CalcResult grouped = Own(id, {"wp"}).calculations(0);
  v1::RelightRequest overridden;
  overridden.set_scene_id(id);
  v1::Rgb& k = (*overridden.mutable_groups()->mutable_scales())["c1"];
  k.set_r(1);
  k.set_g(1);
  k.set_b(1);
  (*overridden.mutable_groups()->mutable_surface_overrides())["floor"];
  overridden.add_calculations("wp");
  overridden.set_calculations_rgb(true);
  const v1::RelightResponse r = Solve(overridden);
  ASSERT_EQ(r.path(), v1::TRIANGULAR_SOLVE);
  const v1::CalcResult& solved = r.calculations(0);
  ASSERT_EQ(solved.e_size(), grouped.e_size());
  for (int i = 0; i < grouped.e_size(); ++i) {
    EXPECT_NEAR(solved.e(i), grouped.e(i), 1e-4 * grouped.e(i)) << i;
    EXPECT_NEAR(solved.e_direct(i), grouped.e_direct(i), 1e-4 * grouped.e(i)) << i;
  }
  // The channels differ by the reflectance: red reflects most.
  for (int i = 0; i < grouped.lux_size(); ++i) {
    EXPECT_GT(grouped.e(3 * i), grouped.e(3 * i + 1));
    EXPECT_GT(grouped.e(3 * i + 1), grouped.e(3 * i + 2));
    EXPECT_EQ(grouped.e_direct(3 * i), grouped.e_direct(3 * i + 2)) << "white direct light";
  }
}

// Objects are durable: after a restart the same objects answer bit-identically.
TEST_F(CalculationsTest, ObjectsSurviveRestartBitIdentically) {
  const std::string id = UploadReady(UniformRoom(3, 0.5f), 0.5, "durable calcs");
  ASSERT_TRUE(SetLayout(id, {Isotropic("a", 1000, {1, 1, 2})}).ok());
  v1::CalcObject wall;
  wall.set_name("wall");
  wall.mutable_surface()->set_surface("wall_w");
  ASSERT_TRUE(
      Put(id, {WorkPlane("wp", 0.8), Points("p", {{{1.5, 1.5, 1}, {0, 1, 0}}}), wall}).ok());
  const v1::RelightResponse before = Own(id, {"wp", "p", "wall"});
  fx_.Restart();
  StatusOr<v1::CalculationsStatus> st = fx_.client().GetCalculations(id, false);
  ASSERT_TRUE(st.ok()) << st.status().ToString();
  ASSERT_EQ(st->objects_size(), 3);
  const v1::RelightResponse after = Own(id, {"wp", "p", "wall"});
  ASSERT_EQ(after.calculations_size(), 3);
  for (int k = 0; k < 3; ++k) {
    const v1::CalcResult &a = after.calculations(k), &b = before.calculations(k);
    EXPECT_EQ(a.name(), b.name());
    ASSERT_EQ(a.e_size(), b.e_size());
    for (int i = 0; i < a.e_size(); ++i) EXPECT_EQ(a.e(i), b.e(i)) << a.name() << " " << i;
    ASSERT_EQ(a.e_size(), 3 * a.lux_size());
    for (int i = 0; i < a.lux_size(); ++i) {
      const float y = 0.2126f * a.e(3 * i) + 0.7152f * a.e(3 * i + 1) + 0.0722f * a.e(3 * i + 2);
      EXPECT_FLOAT_EQ(a.lux(i), y) << "lux is the Y of e";
    }
    EXPECT_EQ(a.stats().em(), b.stats().em());
  }
}

// Bad objects are INVALID_ARGUMENT (or NOT_FOUND) naming the object and
// field; nothing stored changes.
TEST_F(CalculationsTest, BadObjectsAreRefusedAndChangeNothing) {
  const std::string id = UploadReady(UniformRoom(2, 0), 0.5, "bad calcs");
  ASSERT_TRUE(Put(id, {WorkPlane("keep", 0.8)}).ok());
  struct Case {
    v1::CalcObject o;
    StatusCode code;
    const char* want;
  };
  std::vector<Case> cases;
  cases.push_back({Points("nan", {{{std::nan(""), 1, 1}, {0, 0, 1}}}), StatusCode::kInvalidArgument,
                   "put[0] \"nan\": points[0]: position"});
  cases.push_back({Points("zero", {{{1, 1, 1}, {0, 0, 1}}, {{1, 1, 1}, {0, 0, 0}}}),
                   StatusCode::kInvalidArgument, "points[1]: normal"});
  cases.push_back(
      {WorkPlane("huge", 0.8, {}, 0.001), StatusCode::kInvalidArgument, "put[0] \"huge\""});
  cases.push_back({WorkPlane("high", 7), StatusCode::kInvalidArgument, "workplane.height_m"});
  cases.push_back({WorkPlane("bad area", 0.8, {1, 1, 0, 2}), StatusCode::kInvalidArgument, "name"});
  cases.push_back(
      {WorkPlane("area", 0.8, {1, 1, 0, 2}), StatusCode::kInvalidArgument, "workplane.area"});
  {
    v1::CalcObject o;
    o.set_name("ghost-wall");
    o.mutable_surface()->set_surface("no such surface");
    cases.push_back({o, StatusCode::kNotFound, "no such surface"});
  }
  {
    v1::CalcObject o;
    o.set_name("shapeless");
    cases.push_back({o, StatusCode::kInvalidArgument, "no shape"});
  }
  for (const Case& c : cases) {
    StatusOr<v1::CalculationsStatus> r = Put(id, {c.o});
    ASSERT_FALSE(r.ok()) << c.want;
    EXPECT_EQ(r.status().code(), c.code) << r.status().ToString();
    EXPECT_NE(r.status().message().find(c.want), std::string::npos) << r.status().ToString();
  }
  EXPECT_EQ(Put(id, {WorkPlane("x", 0.8), WorkPlane("x", 0.9)}).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(Put(id, {}, {"ghost"}).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(Put(id, {WorkPlane("keep", 0.5)}, {"keep"}).status().code(),
            StatusCode::kInvalidArgument);
  v1::RelightRequest req;
  req.set_scene_id(id);
  req.mutable_own();
  req.add_calculations("keep");
  req.add_calculations("nope");
  StatusOr<v1::RelightResponse> r = fx_.client().Solve(req);
  EXPECT_EQ(r.status().code(), StatusCode::kNotFound);
  EXPECT_NE(r.status().message().find("calculations[1]"), std::string::npos)
      << r.status().ToString();
  fx_.Restart();
  StatusOr<v1::CalculationsStatus> now = fx_.client().GetCalculations(id, false);
  ASSERT_TRUE(now.ok());
  ASSERT_EQ(now->objects_size(), 1);
  EXPECT_EQ(now->objects(0).object().name(), "keep");
  EXPECT_DOUBLE_EQ(now->objects(0).object().workplane().height_m(), 0.8);
}

}  // namespace
}  // namespace relight::testing
