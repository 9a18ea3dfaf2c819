// Luminaires through the whole server: layouts uploaded over gRPC, stored,
// served and relit. Every figure is checked against an analytic value or a
// conservation law (the analytical cases of CIE 171:2006: point source,
// flux conservation, inter-reflection in a closed room), never against the
// server's own earlier output, except where the claim itself is "the same
// answer" (a moved luminaire equals one placed there from the start, a
// restart answers bit-identically).
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <numbers>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "tests/service/lighting_scenes.h"
#include "tests/service/service_fixture.h"

namespace relight::testing {
namespace {

constexpr double kPi = std::numbers::pi;

class LightingTest : public ::testing::Test {
 protected:
  LightingTest() : fx_(Transport::kInProcess) {}

  std::string UploadReady(const client::SceneData& scene, double max_edge,
                          const std::string& name) {
    return testing::UploadReady(fx_.client(), scene, max_edge, name);
  }

  StatusOr<v1::LayoutStatus> SetLayout(const std::string& id, std::vector<v1::Luminaire> ls,
                                       bool replace = true) {
    return testing::SetLayout(fx_.client(), id, std::move(ls), replace);
  }

  v1::RelightResponse Relight(v1::RelightRequest req) {
    req.set_incident(true);
    StatusOr<v1::RelightResponse> r = fx_.client().Solve(req);
    EXPECT_TRUE(r.ok()) << r.status().ToString();
    return r.ok() ? *r : v1::RelightResponse();
  }

  v1::RelightResponse RelightOwn(const std::string& id) {
    v1::RelightRequest req;
    req.set_scene_id(id);
    req.mutable_own();
    return Relight(req);
  }

  client::Patches Patches(const std::string& id) {
    StatusOr<client::Patches> p = fx_.client().FetchPatches(id);
    EXPECT_TRUE(p.ok()) << p.status().ToString();
    return *p;
  }

  ServerFixture fx_;
};

// sum_i A_i v_i over a per-patch array (one value per patch).
double AreaSum(const client::Patches& p, const google::protobuf::RepeatedField<float>& v) {
  double s = 0;
  for (int i = 0; i < p.num_patches; ++i) s += p.areas_m2[static_cast<std::size_t>(i)] * v[i];
  return s;
}

// CIE 171:2006 5.x, flux conservation: a source of Phi lm in a closed black
// room puts Phi lm on its surfaces. The black room becomes READY without a
// factor (nothing reflects) and still answers incident illuminance.
TEST_F(LightingTest, BlackRoomReceivesTheWholeFluxWithoutAFactor) {
  const std::string id = UploadReady(UniformRoom(3, 0), 0.25, "black room");
  StatusOr<v1::SceneStatus> st = fx_.client().GetScene(id);
  ASSERT_TRUE(st.ok());
  EXPECT_EQ(st->factor_bytes(), 0u) << "a black scene needs no factor";
  StatusOr<v1::LayoutStatus> layout =
      SetLayout(id, {Isotropic("a", 1000, {1.1, 1.7, 2.3}), Isotropic("b", 500, {0.4, 0.6, 0.5})});
  ASSERT_TRUE(layout.ok()) << layout.status().ToString();
  EXPECT_EQ(layout->version(), 1u);
  EXPECT_EQ(layout->recomputed(), 2u);
  ASSERT_EQ(layout->luminaires_size(), 2);
  for (const v1::LuminaireStatus& l : layout->luminaires()) {
    EXPECT_NEAR(l.direct_flux_lm(), l.flux_lm(), 0.005 * l.flux_lm()) << l.luminaire().name();
  }
  const client::Patches p = Patches(id);
  const v1::RelightResponse r = RelightOwn(id);
  ASSERT_EQ(r.incident_lux_size(), p.num_patches);
  EXPECT_NEAR(AreaSum(p, r.incident_lux_direct()), 1500, 0.005 * 1500);
  EXPECT_NEAR(AreaSum(p, r.incident_lux()), 1500, 0.005 * 1500) << "a black room reflects nothing";
  for (float b : client::Radiosity(r)) EXPECT_EQ(b, 0.0f);
  EXPECT_EQ(r.layout_version(), 1u);
  // The factorless record and its layout come back after a restart.
  fx_.Restart();
  const v1::RelightResponse again = RelightOwn(id);
  EXPECT_EQ(again.layout_version(), 1u);
  ASSERT_EQ(again.incident_lux_size(), r.incident_lux_size());
  for (int k = 0; k < r.incident_lux_size(); ++k) {
    EXPECT_EQ(again.incident_lux(k), r.incident_lux(k));
  }
}

// CIE 171:2006, point source over a plane: E = I cos(theta) / d^2, here
// for a cosine source aimed down, E = I0 h^2 / d^4, at patches of a black
// floor small against their distance (the patch mean is the point value to
// (s / d)^2).
TEST_F(LightingTest, LambertianPointSourceOverABlackFloor) {
  const double h = 2.0, i0 = 800;
  const std::string id = UploadReady(UniformRoom(4, 0), 0.1, "black floor");
  v1::Luminaire l = Isotropic("down", 0, {2, 2, h});
  l.mutable_photometry()->set_ies(LambertianIes(i0));
  l.mutable_photometry()->set_file_name("lambertian.ies");
  StatusOr<v1::LayoutStatus> layout = SetLayout(id, {l});
  ASSERT_TRUE(layout.ok()) << layout.status().ToString();
  EXPECT_NEAR(layout->luminaires(0).flux_lm(), kPi * i0, 0.005 * kPi * i0);
  const client::Patches p = Patches(id);
  const v1::RelightResponse r = RelightOwn(id);
  int checked = 0;
  for (int i = 0; i < p.num_patches && checked < 40; i += 7) {
    const float* c = &p.centroids[3 * static_cast<std::size_t>(i)];
    if (std::abs(c[2]) > 1e-6 || std::abs(c[0] - 2) > 1.5 || std::abs(c[1] - 2) > 1.5) continue;
    const double d2 = (c[0] - 2) * (c[0] - 2) + (c[1] - 2) * (c[1] - 2) + h * h;
    const double e = i0 * h * h / (d2 * d2);
    EXPECT_NEAR(r.incident_lux_direct(i), e, 0.005 * e) << "patch " << i;
    ++checked;
  }
  EXPECT_GE(checked, 12);
}

// CIE 171:2006, inter-reflection in a closed room of uniform reflectance:
// the mean indirect illuminance is rho Phi / (S (1 - rho)) for any source,
// up to rho = 0.95, where iterative programs fall short.
TEST_F(LightingTest, MeanIndirectIlluminanceOfAClosedRoomMatchesTheSeries) {
  for (float rho : {0.05f, 0.5f, 0.8f, 0.95f}) {
    SCOPED_TRACE("rho " + std::to_string(rho));
    const double size = 3, phi = 1000;
    const std::string id =
        UploadReady(UniformRoom(size, rho), 0.5, "cube rho " + std::to_string(rho));
    ASSERT_TRUE(SetLayout(id, {Isotropic("lamp", phi, {1.0, 1.3, 2.2})}).ok());
    const client::Patches p = Patches(id);
    const v1::RelightResponse r = RelightOwn(id);
    const double s = 6 * size * size;
    const double direct = AreaSum(p, r.incident_lux_direct());
    const double indirect = AreaSum(p, r.incident_lux()) - direct;
    EXPECT_NEAR(direct, phi, 0.005 * phi);
    const double want = rho * phi / (1 - rho);
    EXPECT_NEAR(indirect / s, want / s, 0.005 * want / s);
    // Flux out equals flux in: what the surfaces absorb is what was emitted.
    const std::vector<float> b = client::Radiosity(r);
    double exitance = 0;
    for (int i = 0; i < p.num_patches; ++i) exitance += p.areas_m2[i] * b[3 * i + 1];
    EXPECT_NEAR(exitance, rho * (direct + indirect), 1e-3 * exitance);
  }
}

// Moving a luminaire costs a direct pass and a back-substitution, never a
// factorization, and gives the answer of a layout made with the luminaire in
// its new place from the start.
TEST_F(LightingTest, MovingALuminaireEqualsPlacingItThereWithoutRefactoring) {
  std::vector<v1::Surface> surfaces = {Surf("floor", 0.3f),  Surf("ceiling", 0.8f),
                                       Surf("wall_s", 0.5f), Surf("wall_n", 0.5f),
                                       Surf("wall_w", 0.6f), Surf("wall_e", 0.6f, 2.0f, "cove")};
  const client::SceneData scene = Room(4, 3, 2.7, surfaces);
  const std::string id = UploadReady(scene, 0.3, "office");
  ASSERT_TRUE(SetLayout(id, {Isotropic("a", 2000, {1, 1, 2.5}, "main"),
                             Isotropic("b", 1500, {3, 2, 2.5}, "main")})
                  .ok());
  StatusOr<v1::ServerStats> before = fx_.client().GetServerStats();
  ASSERT_TRUE(before.ok());
  // Move "b" (upsert by name).
  StatusOr<v1::LayoutStatus> moved = SetLayout(id, {Isotropic("b", 1500, {2, 1.5, 2.2}, "main")},
                                               /*replace=*/false);
  ASSERT_TRUE(moved.ok()) << moved.status().ToString();
  EXPECT_EQ(moved->version(), 2u);
  EXPECT_EQ(moved->recomputed(), 1u);
  EXPECT_EQ(moved->reused(), 1u);
  StatusOr<v1::ServerStats> after = fx_.client().GetServerStats();
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->factorizations(), before->factorizations()) << "a layout edit refactored";
  const v1::RelightResponse r_moved = RelightOwn(id);
  EXPECT_EQ(r_moved.layout_version(), 2u);

  // A second server, with the luminaire placed there from the start.
  ServerFixture other(Transport::kInProcess);
  client::UploadOptions o;
  o.name = "office";
  o.meshing.set_max_edge_m(0.3f);
  StatusOr<v1::UploadSceneResponse> up = other.client().Upload(scene, o);
  ASSERT_TRUE(up.ok());
  ASSERT_TRUE(other.client().WaitReady(up->scene_id()).ok());
  v1::UpdateLayoutRequest req;
  req.set_scene_id(up->scene_id());
  req.set_replace(true);
  *req.add_luminaires() = Isotropic("a", 2000, {1, 1, 2.5}, "main");
  *req.add_luminaires() = Isotropic("b", 1500, {2, 1.5, 2.2}, "main");
  ASSERT_TRUE(other.client().UpdateLayout(req).ok());
  v1::RelightRequest own;
  own.set_scene_id(up->scene_id());
  own.mutable_own();
  own.set_incident(true);
  StatusOr<v1::RelightResponse> r_fresh = other.client().Solve(own);
  ASSERT_TRUE(r_fresh.ok());
  const std::vector<float> a = client::Radiosity(r_moved), b = client::Radiosity(*r_fresh);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t k = 0; k < a.size(); ++k) EXPECT_NEAR(a[k], b[k], 1e-5f * (1 + b[k])) << k;
  for (int k = 0; k < r_fresh->incident_size(); ++k) {
    EXPECT_NEAR(r_moved.incident(k), r_fresh->incident(k), 1e-5f * (1 + r_fresh->incident(k)));
  }
}

// Circuit levels, per-luminaire levels and emitter groups share one
// namespace and combine linearly; unknown names are NOT_FOUND.
TEST_F(LightingTest, CircuitLevelsCombineLinearly) {
  std::vector<v1::Surface> surfaces = {Surf("floor", 0.4f),  Surf("ceiling", 0.7f, 3.0f, "main"),
                                       Surf("wall_s", 0.5f), Surf("wall_n", 0.5f),
                                       Surf("wall_w", 0.5f), Surf("wall_e", 0.5f)};
  const std::string id = UploadReady(Room(3, 3, 2.5, surfaces), 0.4, "circuits");
  ASSERT_TRUE(SetLayout(id, {Isotropic("a", 1000, {1, 1, 2}, "main"),
                             Isotropic("b", 800, {2, 2, 2}, "desk")})
                  .ok());
  auto groups = [&](std::map<std::string, float> scales, std::map<std::string, float> lums) {
    v1::RelightRequest req;
    req.set_scene_id(id);
    for (const auto& [n, k] : scales) {
      v1::Rgb& c = (*req.mutable_groups()->mutable_scales())[n];
      c.set_r(k);
      c.set_g(k);
      c.set_b(k);
    }
    for (const auto& [n, k] : lums) {
      v1::Rgb& c = (*req.mutable_groups()->mutable_luminaires())[n];
      c.set_r(k);
      c.set_g(k);
      c.set_b(k);
    }
    return Relight(req);
  };
  const v1::RelightResponse main = groups({{"main", 1}}, {});
  const v1::RelightResponse desk = groups({{"desk", 1}}, {});
  const v1::RelightResponse mix = groups({{"main", 0.5f}, {"desk", 2}}, {});
  const v1::RelightResponse own = RelightOwn(id);
  const v1::RelightResponse only_a = groups({}, {{"a", 1}});
  EXPECT_EQ(mix.path(), v1::GROUP_RESPONSES);
  const std::vector<float> bm = client::Radiosity(main), bd = client::Radiosity(desk),
                           bx = client::Radiosity(mix), bo = client::Radiosity(own);
  for (std::size_t k = 0; k < bm.size(); ++k) {
    EXPECT_NEAR(bx[k], 0.5f * bm[k] + 2 * bd[k], 1e-5f * (1 + bx[k]));
    EXPECT_NEAR(bo[k], bm[k] + bd[k], 1e-5f * (1 + bo[k]));
  }
  for (int k = 0; k < main.incident_size(); ++k) {
    EXPECT_NEAR(mix.incident(k), 0.5f * main.incident(k) + 2 * desk.incident(k),
                1e-4f * (1 + mix.incident(k)));
  }
  // Luminaire "a" alone: its direct light is all of main's direct light (the
  // ceiling of circuit "main" is an area emitter, not direct).
  for (int k = 0; k < main.incident_direct_size(); ++k) {
    EXPECT_NEAR(only_a.incident_direct(k), main.incident_direct(k), 1e-5f);
  }
  v1::RelightRequest bad;
  bad.set_scene_id(id);
  (*bad.mutable_groups()->mutable_scales())["nope"].set_r(1);
  StatusOr<v1::RelightResponse> r = fx_.client().Solve(bad);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kNotFound);
  EXPECT_NE(r.status().message().find("nope"), std::string::npos);
}

// Incident illuminance on a black patch is gathered, not recovered from B:
// a black floor receives what a floor of reflectance 0.001 receives (to the
// 0.1% its own reflection adds).
TEST_F(LightingTest, BlackPatchesGetTheirIncidentLightGathered) {
  auto scene = [](float floor_rho) {
    return Room(3, 3, 2.5,
                {Surf("floor", floor_rho), Surf("ceiling", 0.8f), Surf("wall_s", 0.6f),
                 Surf("wall_n", 0.6f), Surf("wall_w", 0.6f), Surf("wall_e", 0.6f)});
  };
  std::vector<float> floor_lux[2];
  int idx = 0;
  for (float rho : {0.0f, 0.001f}) {
    const std::string id = UploadReady(scene(rho), 0.3, "floor " + std::to_string(rho));
    ASSERT_TRUE(SetLayout(id, {Isotropic("up", 3000, {1.5, 1.5, 1.0})}).ok());
    const client::Patches p = Patches(id);
    const v1::RelightResponse r = RelightOwn(id);
    for (int i = 0; i < p.num_patches; ++i) {
      if (p.surface_name(i) == "floor") floor_lux[idx].push_back(r.incident_lux(i));
    }
    ++idx;
  }
  ASSERT_EQ(floor_lux[0].size(), floor_lux[1].size());
  ASSERT_FALSE(floor_lux[0].empty());
  for (std::size_t k = 0; k < floor_lux[0].size(); ++k) {
    EXPECT_NEAR(floor_lux[0][k], floor_lux[1][k], 2e-3 * floor_lux[1][k]) << k;
  }
}

// Dense emission answers incident illuminance too: the same emission as
// the scene's own, through a triangular solve, gives the same incident light
// as the group responses.
TEST_F(LightingTest, IncidentIlluminanceAgreesAcrossSolvePaths) {
  const std::string id =
      UploadReady(Room(2, 2, 2,
                       {Surf("floor", 0.3f), Surf("ceiling", 0.6f, 4.0f, "sky"), Surf("a", 0.5f),
                        Surf("b", 0.5f), Surf("c", 0.5f), Surf("d", 0.0f)}),
                  0.4, "paths");
  const client::Patches p = Patches(id);
  const v1::RelightResponse grouped = RelightOwn(id);
  EXPECT_EQ(grouped.path(), v1::GROUP_RESPONSES);
  v1::RelightRequest dense;
  dense.set_scene_id(id);
  for (int i = 0; i < p.num_patches; ++i) {
    const float e = p.surface_name(i) == "ceiling" ? 4.0f : 0.0f;
    for (int c = 0; c < 3; ++c) dense.mutable_dense()->add_rgb(e);
  }
  const v1::RelightResponse solved = Relight(dense);
  EXPECT_EQ(solved.path(), v1::TRIANGULAR_SOLVE);
  ASSERT_EQ(solved.incident_size(), grouped.incident_size());
  for (int k = 0; k < solved.incident_size(); ++k) {
    EXPECT_NEAR(solved.incident(k), grouped.incident(k), 1e-4f * (1 + grouped.incident(k)));
  }
  // The room is closed, so all light leaving its surfaces arrives on them:
  // sum A H = sum A B (the black wall's share gathered, not recovered).
  const std::vector<float> b = client::Radiosity(solved);
  double leaving = 0;
  for (int i = 0; i < p.num_patches; ++i) leaving += p.areas_m2[i] * b[3 * i + 1];
  EXPECT_NEAR(AreaSum(p, solved.incident_lux()), leaving, 0.005 * leaving);
}

// A layout is durable: after a restart the same version is served and
// answers bit-identically.
TEST_F(LightingTest, LayoutSurvivesRestartBitIdentically) {
  const std::string id = UploadReady(UniformRoom(3, 0.5f), 0.5, "durable");
  ASSERT_TRUE(
      SetLayout(id, {Isotropic("a", 1000, {1, 1, 2}, "c1"), Isotropic("b", 700, {2, 2, 1}, "c2")})
          .ok());
  const v1::RelightResponse before = RelightOwn(id);
  fx_.Restart();
  StatusOr<v1::LayoutStatus> layout = fx_.client().GetLayout(id, false);
  ASSERT_TRUE(layout.ok()) << layout.status().ToString();
  EXPECT_EQ(layout->version(), 1u);
  ASSERT_EQ(layout->luminaires_size(), 2);
  const v1::RelightResponse after = RelightOwn(id);
  EXPECT_EQ(after.layout_version(), 1u);
  EXPECT_EQ(client::Radiosity(after), client::Radiosity(before));
  ASSERT_EQ(after.incident_size(), before.incident_size());
  for (int k = 0; k < after.incident_size(); ++k) EXPECT_EQ(after.incident(k), before.incident(k));
}

// SceneStatus.energy_balance: absorbed over emitted for the scene's own
// emission, 1 in a closed room (to 0.5 %, the pipeline's promise), whether
// the emitter is in a group (from the group responses) or not (one solve);
// unset without emission; after a restart unset until the factor is loaded,
// then the same.
TEST_F(LightingTest, SceneStatusReportsTheEnergyBalance) {
  auto balance_of = [&](const std::string& id) -> std::optional<std::array<float, 3>> {
    StatusOr<v1::SceneStatus> s = fx_.client().GetScene(id);
    EXPECT_TRUE(s.ok()) << s.status().ToString();
    if (!s.ok() || !s->has_energy_balance()) return std::nullopt;
    return std::array<float, 3>{s->energy_balance().r(), s->energy_balance().g(),
                                s->energy_balance().b()};
  };
  const std::string grouped =
      UploadReady(Room(3, 3, 2.8,
                       {Surf("floor", 0.3f), Surf("ceiling", 0.8f, 100, "cove"), Surf("w1", 0.6f),
                        Surf("w2", 0.6f), Surf("w3", 0.5f), Surf("w4", 0.5f)}),
                  0.5, "grouped");
  const std::string ungrouped =
      UploadReady(Room(3, 3, 2.8,
                       {Surf("floor", 0.3f, 50), Surf("ceiling", 0.8f), Surf("w1", 0.6f),
                        Surf("w2", 0.6f), Surf("w3", 0.5f), Surf("w4", 0.5f)}),
                  0.5, "ungrouped");
  const std::string dark = UploadReady(UniformRoom(3, 0.5f), 0.5, "dark");
  for (const std::string& id : {grouped, ungrouped}) {
    const auto b = balance_of(id);
    ASSERT_TRUE(b.has_value()) << id;
    for (float r : *b) EXPECT_NEAR(r, 1.0, 0.005) << id;
  }
  EXPECT_FALSE(balance_of(dark).has_value());

  const auto before = balance_of(grouped);
  fx_.Restart();
  EXPECT_FALSE(balance_of(grouped).has_value()) << "not loaded yet after the restart";
  RelightOwn(grouped);  // loads the factor from the store
  EXPECT_EQ(balance_of(grouped), before);
}

// Bad layouts are INVALID_ARGUMENT naming the luminaire and field; the
// stored layout does not change.
TEST_F(LightingTest, BadLayoutsAreRefusedAndChangeNothing) {
  const std::string id = UploadReady(UniformRoom(2, 0.5f), 0.5, "bad");
  ASSERT_TRUE(SetLayout(id, {Isotropic("keep", 1000, {1, 1, 1})}).ok());
  struct Case {
    v1::Luminaire l;
    const char* want;
  };
  std::vector<Case> cases;
  cases.push_back({Isotropic("", 10, {1, 1, 1}), "name is empty"});
  cases.push_back({Isotropic("nan", 10, {std::nan(""), 1, 1}), "position_m.x"});
  cases.push_back({Isotropic("neg", -5, {1, 1, 1}), "isotropic_lm"});
  {
    v1::Luminaire l = Isotropic("mult", 10, {1, 1, 1});
    l.set_multiplier(-1);
    cases.push_back({l, "multiplier"});
  }
  {
    v1::Luminaire l = Isotropic("ies", 10, {1, 1, 1});
    l.mutable_photometry()->set_ies("IESNA:LM-63-2002\nTILT=NONE\n1 1000 1 3 1 3 2\n");
    l.mutable_photometry()->set_file_name("broken.ies");
    cases.push_back({l, "broken.ies"});
  }
  {
    v1::Luminaire l;
    l.set_name("nophotometry");
    cases.push_back({l, "photometry is missing"});
  }
  for (const Case& c : cases) {
    StatusOr<v1::LayoutStatus> r = SetLayout(id, {c.l});
    ASSERT_FALSE(r.ok()) << c.want;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << r.status().ToString();
    EXPECT_NE(r.status().message().find(c.want), std::string::npos) << r.status().ToString();
  }
  StatusOr<v1::LayoutStatus> dup =
      SetLayout(id, {Isotropic("x", 1, {1, 1, 1}), Isotropic("x", 1, {1, 1, 1})});
  EXPECT_EQ(dup.status().code(), StatusCode::kInvalidArgument);
  v1::UpdateLayoutRequest remove;
  remove.set_scene_id(id);
  remove.add_remove("ghost");
  EXPECT_EQ(fx_.client().UpdateLayout(remove).status().code(), StatusCode::kNotFound);
  v1::UpdateLayoutRequest stale;
  stale.set_scene_id(id);
  stale.set_expected_version(7);
  EXPECT_EQ(fx_.client().UpdateLayout(stale).status().code(), StatusCode::kAborted);
  fx_.Restart();
  StatusOr<v1::LayoutStatus> now = fx_.client().GetLayout(id, false);
  ASSERT_TRUE(now.ok());
  EXPECT_EQ(now->version(), 1u);
  ASSERT_EQ(now->luminaires_size(), 1);
  EXPECT_EQ(now->luminaires(0).luminaire().name(), "keep");
}

// Relights keep being answered while a layout changes: from the old
// version until the new one is served, then from the new one.
TEST_F(LightingTest, RelightsAreAnsweredDuringALayoutEdit) {
  const std::string id = UploadReady(UniformRoom(3, 0.5f), 0.25, "live");
  ASSERT_TRUE(SetLayout(id, {Isotropic("a", 1000, {1, 1, 2})}).ok());
  std::atomic<bool> stop{false};
  std::atomic<int> answered{0}, failed{0};
  std::vector<uint64_t> versions;
  std::thread relighter([&] {
    std::unique_ptr<client::Client> c = fx_.NewClient();
    v1::RelightRequest req;
    req.set_scene_id(id);
    req.mutable_own();
    while (!stop.load()) {
      StatusOr<v1::RelightResponse> r = c->Solve(req);
      if (!r.ok()) {
        ++failed;
        continue;
      }
      versions.push_back(r->layout_version());
      ++answered;
    }
  });
  std::vector<v1::Luminaire> many;
  for (int k = 0; k < 8; ++k)
    many.push_back(Isotropic("m" + std::to_string(k), 300, {0.3 + 0.3 * k, 1.5, 2}));
  StatusOr<v1::LayoutStatus> edit = SetLayout(id, many, /*replace=*/false);
  ASSERT_TRUE(edit.ok()) << edit.status().ToString();
  // A few answers after the edit (bounded: a relighter that only fails
  // must fail the test, not hang it).
  const int at_edit = answered.load();
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (answered.load() < at_edit + 5 && failed.load() == 0 &&
         std::chrono::steady_clock::now() < give_up) {
    std::this_thread::yield();
  }
  stop = true;
  relighter.join();
  EXPECT_EQ(failed.load(), 0);
  ASSERT_FALSE(versions.empty());
  EXPECT_TRUE(std::is_sorted(versions.begin(), versions.end()));
  EXPECT_EQ(versions.front(), 1u);
  EXPECT_EQ(versions.back(), 2u);
}

}  // namespace
}  // namespace relight::testing
