#include "tests/bench/lighting_section.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <filesystem>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "client/client.h"
#include "server/common/log.h"
#include "server/engine/direct_lighting.h"
#include "server/engine/embree_scene.h"
#include "server/engine/mesher.h"
#include "server/engine/parallel.h"
#include "server/engine/photometry.h"
#include "server/service/server.h"

namespace relight::bench {
namespace {

constexpr int kLuminaires = 48;  // 8 x 6, each on its own circuit

[[noreturn]] void Die(const std::string& stage, const Status& s) {
  std::fprintf(stderr, "relight-bench: lighting: %s: %s\n", stage.c_str(), s.ToString().c_str());
  std::exit(1);
}

template <typename T>
T OrDie(StatusOr<T> v, const std::string& stage) {
  if (!v.ok()) Die(stage, v.status());
  return std::move(v).value();
}

// A 12 x 10 x 3 m office, z up, with six desks standing on the floor (which
// shadow it): every face planar and facing the room.
engine::Scene Office() {
  engine::Scene s;
  auto surface = [&](const char* name, float rho) {
    s.surfaces.push_back({name, {rho, rho, rho}, {0, 0, 0}, ""});
    return static_cast<int32_t>(s.surfaces.size() - 1);
  };
  const int32_t floor = surface("floor", 0.3f), ceiling = surface("ceiling", 0.8f),
                wall = surface("walls", 0.5f), desk = surface("desks", 0.4f);
  // A box [lo, hi]; `inward`: faces towards its inside (the room), else out.
  auto box = [&](Vec3 lo, Vec3 hi, int32_t bottom_top, int32_t top, int32_t sides, bool inward,
                 bool with_bottom) {
    const int32_t base = static_cast<int32_t>(s.vertices_m.size());
    for (int z = 0; z < 2; ++z)
      for (int y = 0; y < 2; ++y)
        for (int x = 0; x < 2; ++x) {
          s.vertices_m.push_back({x ? hi.x : lo.x, y ? hi.y : lo.y, z ? hi.z : lo.z});
        }
    auto v = [&](int x, int y, int z) { return base + x + 2 * y + 4 * z; };
    // Counter-clockwise seen from outside the box.
    std::vector<std::pair<std::array<int32_t, 4>, int32_t>> faces = {
        {{v(0, 0, 1), v(1, 0, 1), v(1, 1, 1), v(0, 1, 1)}, top},    // +z
        {{v(0, 0, 0), v(0, 0, 1), v(0, 1, 1), v(0, 1, 0)}, sides},  // -x
        {{v(1, 0, 0), v(1, 1, 0), v(1, 1, 1), v(1, 0, 1)}, sides},  // +x
        {{v(0, 0, 0), v(1, 0, 0), v(1, 0, 1), v(0, 0, 1)}, sides},  // -y
        {{v(0, 1, 0), v(0, 1, 1), v(1, 1, 1), v(1, 1, 0)}, sides},  // +y
    };
    if (with_bottom) {
      faces.push_back({{v(0, 0, 0), v(0, 1, 0), v(1, 1, 0), v(1, 0, 0)}, bottom_top});  // -z
    }
    for (auto [f, surf] : faces) {
      if (inward) std::swap(f[1], f[3]);
      s.faces.push_back({f, 4, surf});
    }
  };
  box({0, 0, 0}, {12, 10, 3}, floor, ceiling, wall, /*inward=*/true, /*with_bottom=*/true);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 2; ++j) {
      const Vec3 lo{1.5 + 3.5 * i, 2.0 + 4.5 * j, 0};
      box(lo, lo + Vec3{1.6, 0.8, 0.75}, desk, desk, desk, false, false);
    }
  }
  return s;
}

client::SceneData ToWire(const engine::Scene& s) {
  client::SceneData d;
  for (const engine::Surface& surf : s.surfaces) {
    v1::Surface w;
    w.set_name(surf.name);
    w.mutable_reflectance()->set_r(surf.reflectance[0]);
    w.mutable_reflectance()->set_g(surf.reflectance[1]);
    w.mutable_reflectance()->set_b(surf.reflectance[2]);
    w.mutable_emission();
    d.surfaces.push_back(w);
  }
  for (const Vec3& v : s.vertices_m) {
    d.vertices.insert(d.vertices.end(), {float(v.x), float(v.y), float(v.z)});
  }
  for (const engine::Face& f : s.faces) {
    d.faces.push_back(static_cast<uint32_t>(f.surface));
    for (int k = 0; k < 4; ++k) {
      d.faces.push_back(k < f.num_vertices ? static_cast<uint32_t>(f.vertex[k])
                                           : client::SceneData::kTriangle);
    }
  }
  return d;
}

// An asymmetric office downlight as an IES LM-63-2002 file: 5000 lm of lamps (light output ratio
// 0.85), C planes every 15 degrees over the full circle, gamma every 5 degrees to 90, a batwing
// wider along C0 than along C90, and a 0.6 x 0.6 m opening.
std::string OfficeIes() {
  std::string t = "IESNA:LM-63-2002\n[TEST] relight-bench office downlight\nTILT=NONE\n";
  const int nv = 19, nh = 25;
  t += "1 5000 1 " + std::to_string(nv) + " " + std::to_string(nh) + " 1 2 0.6 0.6 0\n1 1 36\n";
  for (int g = 0; g < nv; ++g) t += std::to_string(5 * g) + " ";
  t += "\n";
  for (int c = 0; c < nh; ++c) t += std::to_string(15 * c) + " ";
  t += "\n";
  for (int c = 0; c < nh; ++c) {
    const double cr = 15 * c * std::numbers::pi / 180;
    const double spread = 1.0 + 0.5 * std::cos(cr) * std::cos(cr);  // wider along C0
    for (int g = 0; g < nv; ++g) {
      const double gr = 5 * g * std::numbers::pi / 180;
      const double cd = 900 * std::cos(gr) * (1 + 0.8 * spread * std::sin(gr) * std::sin(gr));
      char buf[32];
      std::snprintf(buf, sizeof buf, "%.2f ", std::max(0.0, cd));
      t += buf;
    }
    t += "\n";
  }
  return t;
}

v1::Luminaire Downlight(int k, const std::string& ies, double dx = 0) {
  v1::Luminaire l;
  l.set_name("L" + std::to_string(k));
  l.set_circuit("c" + std::to_string(k));
  l.mutable_photometry()->set_ies(ies);
  l.mutable_photometry()->set_file_name("office.ies");
  const int i = k % 8, j = k / 8;
  l.mutable_position_m()->set_x(0.75 + 1.5 * i + dx);
  l.mutable_position_m()->set_y(0.8333 + 1.6667 * j);
  l.mutable_position_m()->set_z(2.99);
  l.set_spin_deg(90.0 * (k % 2));
  return l;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

struct Relights {
  double per_s = 0, p50_ms = 0, p99_ms = 0, server_ms = 0;
  uint64_t errors = 0;
};

// What a relight phase asks for besides the radiosity.
struct Ask {
  bool incident = false;
  std::vector<std::string> calculations;
  int dense_patches = 0;  // > 0: dense random emission on that many patches, no luminaires
};

// One stream, `window` requests in flight, for `seconds`: random levels for
// the 48 circuits (or a random dense emission).
Relights RelightPhase(client::Client& c, const std::string& id, int window, const Ask& ask,
                      double seconds) {
  auto stream = c.OpenRelightStream();
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> level(0, 1);
  auto make = [&](uint64_t k) {
    v1::RelightRequest r;
    r.set_scene_id(id);
    r.set_request_id(k);
    r.set_encoding(v1::FLOAT_LE_BYTES);
    r.set_incident(ask.incident);
    for (const std::string& name : ask.calculations) r.add_calculations(name);
    if (ask.dense_patches > 0) {
      auto* rgb = r.mutable_dense()->mutable_rgb();
      rgb->Resize(3 * ask.dense_patches, 0.0f);
      for (float& v : *rgb) v = level(rng);
      return r;
    }
    for (int l = 0; l < kLuminaires; ++l) {
      v1::Rgb& s = (*r.mutable_groups()->mutable_scales())["c" + std::to_string(l)];
      const float v = level(rng);
      s.set_r(v);
      s.set_g(v);
      s.set_b(v);
    }
    return r;
  };
  std::deque<Clock::time_point> sent;
  std::vector<double> latency, server;
  Relights out;
  uint64_t next = 0;
  const Clock::time_point t0 = Clock::now();
  const auto end =
      t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
  while (true) {
    while (sent.size() < static_cast<std::size_t>(window) && Clock::now() < end) {
      if (!stream->Write(make(next++))) break;
      sent.push_back(Clock::now());
    }
    if (sent.empty()) break;
    v1::RelightResponse resp;
    if (!stream->Read(&resp)) {
      ++out.errors;
      break;
    }
    latency.push_back(
        std::chrono::duration<double, std::milli>(Clock::now() - sent.front()).count());
    server.push_back(resp.server_ms());
    sent.pop_front();
    if (resp.error().code() != 0) ++out.errors;
  }
  const double s = Seconds(t0);
  if (!stream->Close().ok()) ++out.errors;
  out.per_s = double(latency.size()) / s;
  out.p50_ms = Median(latency);
  std::sort(latency.begin(), latency.end());
  out.p99_ms =
      latency.empty() ? 0 : latency[std::min(latency.size() - 1, latency.size() * 99 / 100)];
  out.server_ms = Median(server);
  return out;
}

}  // namespace

void RunLightingSection(const LightingBenchOptions& options, const Machine& machine, Json& root) {
  (void)machine;
  Json& j = root.Set("lighting", Json());
  const engine::Scene scene = Office();
  const std::string ies = OfficeIes();

  // The direct pass on this machine, alone: the shadow-ray rate next to the
  // time Embree itself spends on the same rays.
  const engine::MeshOptions mesh_options{.target_patches = options.patches};
  const engine::Mesh mesh = OrDie(engine::MeshScene(scene, mesh_options), "mesh");
  const engine::Photometry photometry =
      OrDie(engine::Photometry::ParseIes(ies, "office.ies"), "ies");
  const engine::EmbreeDevice device = OrDie(engine::EmbreeDevice::Create(), "embree");
  const engine::EmbreeScene occluders =
      OrDie(engine::EmbreeScene::BuildFromMesh(device, mesh), "embree scene");
  engine::DirectStats total;
  Clock::time_point t0 = Clock::now();
  for (int k = 0; k < kLuminaires; ++k) {
    const v1::Luminaire l = Downlight(k, ies);
    engine::LuminairePose pose;
    pose.position_m = {l.position_m().x(), l.position_m().y(), l.position_m().z()};
    pose.spin_deg = l.spin_deg();
    engine::DirectStats st;
    (void)OrDie(engine::DirectIlluminance(occluders, mesh, photometry, pose, 1.0, {}, {}, &st),
                "direct");
    total.shadow_rays += st.shadow_rays;
    total.trace_seconds += st.trace_seconds;
  }
  const double direct_s = Seconds(t0);
  const double pass_rate = double(total.shadow_rays) / direct_s;
  const double embree_rate = double(total.shadow_rays) / total.trace_seconds;  // per core
  std::printf("lighting: office, %d patches, %d luminaires (office.ies, flux %.0f lm)\n",
              mesh.num_patches(), kLuminaires, photometry.flux_lm());
  std::printf(
      "  direct pass  %.3f s for all, %.3g shadow rays/s (Embree alone: %.3g rays/s per "
      "core, %.1f%% of the pass's core time)\n",
      direct_s, pass_rate, embree_rate,
      100 * total.trace_seconds / (direct_s * engine::HardwareThreads()));
  j.Set("patches", mesh.num_patches());
  j.Set("luminaires", kLuminaires);
  j.Set("shadow_rays", static_cast<std::size_t>(total.shadow_rays));
  j.Set("direct_all_s", direct_s);
  j.Set("direct_rays_per_s", pass_rate);
  j.Set("embree_rays_per_s_per_core", embree_rate);

  // The server.
  char tmpl[] = "/tmp/relight-bench-lighting-XXXXXX";
  const std::filesystem::path dir = mkdtemp(tmpl);
  service::ServerOptions so;
  so.listen_address = "127.0.0.1:0";
  so.db_path = (dir / "relight.db").string();
  SetLogEnabled(false);
  std::unique_ptr<service::RelightServer> server =
      OrDie(service::RelightServer::Create(so), "server");
  client::ConnectOptions co;
  co.address = "127.0.0.1:" + std::to_string(server->port());
  std::unique_ptr<client::Client> c = client::Client::Connect(co);
  client::UploadOptions uo;
  uo.name = "office";
  uo.meshing.set_target_patches(static_cast<uint32_t>(options.patches));
  t0 = Clock::now();
  const v1::UploadSceneResponse up = OrDie(c->Upload(ToWire(scene), uo), "upload");
  const v1::SceneStatus ready = OrDie(c->WaitReady(up.scene_id()), "ready");
  if (ready.state() != v1::READY) Die("ready", InternalError(ready.failure()));
  const double ready_s = Seconds(t0);
  const double factoring_s = ready.timings().factoring_s();
  const std::string id = up.scene_id();

  v1::UpdateLayoutRequest req;
  req.set_scene_id(id);
  req.set_replace(true);
  for (int k = 0; k < kLuminaires; ++k) *req.add_luminaires() = Downlight(k, ies);
  t0 = Clock::now();
  const v1::LayoutStatus layout = OrDie(c->UpdateLayout(req), "layout");
  const double layout_s = Seconds(t0);
  std::printf(
      "  READY in %.1f s (factoring %.2f s); layout of %d ready %.3f s later (server: "
      "direct %.3f s, solves %.3f s) = %.3fx the factoring it avoids  [target <= 2 s]\n",
      ready_s, factoring_s, kLuminaires, layout_s, layout.direct_s(), layout.solve_s(),
      layout_s / factoring_s);
  j.Set("ready_s", ready_s);
  j.Set("factoring_s", factoring_s);
  j.Set("layout_s", layout_s);
  j.Set("layout_direct_s", layout.direct_s());
  j.Set("layout_solve_s", layout.solve_s());
  j.Set("layout_over_factoring", layout_s / factoring_s);

  std::vector<double> moves;
  for (int m = 0; m < 9; ++m) {
    v1::UpdateLayoutRequest move;
    move.set_scene_id(id);
    *move.add_luminaires() = Downlight(m, ies, 0.1 * (m + 1));
    t0 = Clock::now();
    const v1::LayoutStatus moved = OrDie(c->UpdateLayout(move), "move");
    moves.push_back(Seconds(t0));
    if (moved.recomputed() != 1) Die("move", InternalError("recomputed more than one"));
  }
  const double move_s = Median(moves);
  std::printf(
      "  one luminaire moved: %.1f ms (median of %zu) = %.4fx the factoring  "
      "[target <= 150 ms]\n",
      1e3 * move_s, moves.size(), move_s / factoring_s);
  j.Set("move_s", move_s);
  j.Set("move_over_factoring", move_s / factoring_s);

  Json& phases = j.Set("relight", Json::Array());
  for (bool incident : {false, true}) {
    for (int window : {1, 8}) {
      Ask ask;
      ask.incident = incident;
      const Relights r = RelightPhase(*c, id, window, ask, options.seconds);
      std::printf(
          "  relight, 48 circuit levels%s, %d in flight: %8.0f /s  p50 %.3f ms  p99 %.3f "
          "ms  server %.3f ms  (%llu errors)%s\n",
          incident ? " + incident" : "", window, r.per_s, r.p50_ms, r.p99_ms, r.server_ms,
          static_cast<unsigned long long>(r.errors),
          !incident && window == 8 ? "  [target >= 5000/s]" : "");
      Json& p = phases.Push(Json());
      p.Set("incident", incident);
      p.Set("in_flight", window);
      p.Set("relights_per_s", r.per_s);
      p.Set("p50_ms", r.p50_ms);
      p.Set("p99_ms", r.p99_ms);
      p.Set("server_ms", r.server_ms);
      p.Set("errors", static_cast<std::size_t>(r.errors));
    }
  }

  // A work-plane grid of 10,000 points at 0.8 m: its gather against the
  // form-factor stage's pair rate, then relights that answer it.
  Json& calc = j.Set("grid", Json());
  v1::UpdateCalculationsRequest grid;
  grid.set_scene_id(id);
  v1::CalcObject* wp = grid.add_put();
  wp->set_name("workplane");
  wp->set_spacing_m(0.11);  // 110 x 91 cells over 12 x 10 m
  wp->mutable_workplane()->set_height_m(0.8);
  t0 = Clock::now();
  const v1::CalculationsStatus cs = OrDie(c->UpdateCalculations(grid), "calculations");
  const double grid_s = Seconds(t0);
  const v1::CalcObjectStatus& g = cs.objects(0);
  const double n = ready.num_patches();
  const double ff_pairs_per_s = n * (n - 1) / 2 / ready.timings().form_factors_s();
  const double gather_pairs_per_s = double(g.pairs()) / g.gather_s();
  std::printf(
      "  grid of %u points (%u x %u, %.2f m): ready in %.2f s (factors %.2f s, %.3g "
      "point-patch pairs/s; form factors %.3g pairs/s), sees %u of %d patches  [target <= 15 "
      "s]\n",
      g.num_points(), g.nu(), g.nv(), g.spacing_m(), grid_s, g.gather_s(), gather_pairs_per_s,
      ff_pairs_per_s, g.patches_seen(), static_cast<int>(n));
  calc.Set("points", static_cast<std::size_t>(g.num_points()));
  calc.Set("ready_s", grid_s);
  calc.Set("gather_s", g.gather_s());
  calc.Set("gather_pairs_per_s", gather_pairs_per_s);
  calc.Set("form_factor_pairs_per_s", ff_pairs_per_s);
  calc.Set("patches_seen", static_cast<std::size_t>(g.patches_seen()));
  Json& grid_phases = calc.Set("relight", Json::Array());
  auto phase = [&](const char* what, int window, const Ask& ask, const char* target) {
    const Relights r = RelightPhase(*c, id, window, ask, options.seconds);
    std::printf(
        "  relight, %s, %d in flight: %8.0f /s  p50 %.3f ms  p99 %.3f ms  server %.3f ms  "
        "(%llu errors)%s\n",
        what, window, r.per_s, r.p50_ms, r.p99_ms, r.server_ms,
        static_cast<unsigned long long>(r.errors), target);
    Json& p = grid_phases.Push(Json());
    p.Set("what", std::string(what));
    p.Set("in_flight", window);
    p.Set("relights_per_s", r.per_s);
    p.Set("p50_ms", r.p50_ms);
    p.Set("server_ms", r.server_ms);
    p.Set("errors", static_cast<std::size_t>(r.errors));
    return r;
  };
  Ask levels_grid;
  levels_grid.calculations = {"workplane"};
  phase("48 circuit levels + grid", 1, levels_grid, "");
  phase("48 circuit levels + grid", 8, levels_grid, "  [target >= 2000/s]");
  Ask dense_alone;
  dense_alone.dense_patches = static_cast<int>(n);
  Ask dense_with_grid = dense_alone;
  dense_with_grid.calculations = {"workplane"};
  const Relights dense = phase("dense emission", 1, dense_alone, "");
  const Relights dense_grid = phase("dense emission + grid", 1, dense_with_grid, "");
  const double ratio = dense_grid.server_ms / dense.server_ms;
  std::printf("  dense relight with the grid / alone (server time): %.2fx  [target <= 2x]\n",
              ratio);
  calc.Set("dense_grid_over_dense", ratio);
  c.reset();
  server.reset();
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
  std::printf("\n");
}

}  // namespace relight::bench
