#include "tests/service/service_fixture.h"

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "server/common/log.h"
#include "server/engine/form_factors.h"
#include "server/engine/mesher.h"
#include "server/service/relight_plan.h"
#include "server/service/upload_assembler.h"

namespace relight::testing {

namespace {
v1::Surface MakeSurface(const std::string& name, std::array<float, 3> rho, std::array<float, 3> e,
                        const std::string& group) {
  v1::Surface s;
  s.set_name(name);
  s.mutable_reflectance()->set_r(rho[0]);
  s.mutable_reflectance()->set_g(rho[1]);
  s.mutable_reflectance()->set_b(rho[2]);
  s.mutable_emission()->set_r(e[0]);
  s.mutable_emission()->set_g(e[1]);
  s.mutable_emission()->set_b(e[2]);
  s.set_emitter_group(group);
  return s;
}
}  // namespace

client::SceneData BoxScene() {
  client::SceneData s;
  s.surfaces = {MakeSurface("floor", {0.7f, 0.7f, 0.7f}, {0, 0, 0}, ""),
                MakeSurface("ceiling", {0.6f, 0.6f, 0.6f}, {5, 5, 5}, "ceiling"),
                MakeSurface("back", {0.5f, 0.5f, 0.5f}, {0, 0, 0}, ""),
                MakeSurface("front", {0.5f, 0.5f, 0.5f}, {1, 0.5f, 0.2f}, "front"),
                MakeSurface("left", {0.6f, 0.1f, 0.1f}, {0, 0, 0}, ""),
                MakeSurface("right", {0.1f, 0.6f, 0.1f}, {0, 0, 0}, "")};
  for (int z = 0; z < 2; ++z)
    for (int y = 0; y < 2; ++y)
      for (int x = 0; x < 2; ++x) {
        s.vertices.push_back(float(x));
        s.vertices.push_back(float(y));
        s.vertices.push_back(float(z));
      }
  auto v = [](int x, int y, int z) { return static_cast<uint32_t>(x + 2 * y + 4 * z); };
  // Counter-clockwise seen from inside the box (normals point inward).
  const uint32_t faces[6][5] = {
      {0, v(0, 0, 0), v(0, 0, 1), v(1, 0, 1), v(1, 0, 0)},  // floor, +y
      {1, v(0, 1, 0), v(1, 1, 0), v(1, 1, 1), v(0, 1, 1)},  // ceiling, -y
      {2, v(0, 0, 1), v(0, 1, 1), v(1, 1, 1), v(1, 0, 1)},  // back, -z
      {3, v(0, 0, 0), v(1, 0, 0), v(1, 1, 0), v(0, 1, 0)},  // front, +z
      {4, v(0, 0, 0), v(0, 1, 0), v(0, 1, 1), v(0, 0, 1)},  // left, +x
      {5, v(1, 0, 0), v(1, 0, 1), v(1, 1, 1), v(1, 1, 0)},  // right, -x
  };
  for (const auto& f : faces) s.faces.insert(s.faces.end(), f, f + 5);
  return s;
}

client::UploadOptions BoxUploadOptions(double max_edge_m) {
  client::UploadOptions o;
  o.name = "box";
  o.meshing.set_max_edge_m(static_cast<float>(max_edge_m));
  return o;
}

DirectSolver::DirectSolver(const client::SceneData& scene, const client::UploadOptions& options) {
  service::UploadAssembler assembler({});
  v1::UploadSceneRequest msg;
  v1::SceneHeader* h = msg.mutable_header();
  h->set_name(options.name);
  *h->mutable_meshing() = options.meshing;
  *h->mutable_quality() = options.quality;
  for (const v1::Surface& s : scene.surfaces) *h->add_surfaces() = s;
  h->set_num_vertices(scene.vertices.size() / 3);
  h->set_num_faces(scene.faces.size() / 5);
  h->set_total_bytes(4 * (scene.vertices.size() + scene.faces.size()));
  EXPECT_TRUE(assembler.OnMessage(msg).ok());
  msg.Clear();
  msg.mutable_chunk()->set_sequence(0);
  msg.mutable_chunk()->mutable_vertices()->Add(scene.vertices.begin(), scene.vertices.end());
  msg.mutable_chunk()->mutable_faces()->Add(scene.faces.begin(), scene.faces.end());
  EXPECT_TRUE(assembler.OnMessage(msg).ok());
  StatusOr<service::UploadedScene> up = assembler.Finish();
  EXPECT_TRUE(up.ok()) << up.status().ToString();
  StatusOr<engine::Mesh> mesh = engine::MeshScene(up->scene, up->mesh_options);
  EXPECT_TRUE(mesh.ok()) << mesh.status().ToString();
  StatusOr<engine::SymmetricCoupling> g =
      engine::ComputeCoupling(up->scene, *mesh, up->form_factor_options);
  EXPECT_TRUE(g.ok()) << g.status().ToString();
  const int n = mesh->num_patches();
  std::vector<double> area(static_cast<std::size_t>(n));
  std::vector<engine::Rgb> rho(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    area[static_cast<std::size_t>(i)] = mesh->patches[static_cast<std::size_t>(i)].area_m2;
    rho[static_cast<std::size_t>(i)] =
        up->scene
            .surfaces[static_cast<std::size_t>(mesh->patches[static_cast<std::size_t>(i)].surface)]
            .reflectance;
  }
  auto system = engine::RadiositySystem::Build({area, rho, &*g}, up->solver_options);
  EXPECT_TRUE(system.ok()) << system.status().ToString();
  served_.id = "direct";
  served_.system = std::make_shared<const engine::RadiositySystem>(std::move(*system));
  served_.mesh = std::move(*mesh);
  served_.surfaces = up->scene.surfaces;
  service::DeriveEmitters(&served_);
}

std::vector<float> DirectSolver::Solve(const std::vector<float>& emission) const {
  std::vector<float> b(emission.size());
  EXPECT_TRUE(served_.system->Solve(emission, b).ok());
  return b;
}

std::vector<float> DirectSolver::EmissionOf(const v1::RelightRequest& request) const {
  StatusOr<service::RelightPlan> plan = service::PlanRelight(served_, nullptr, request);
  EXPECT_TRUE(plan.ok()) << plan.status().ToString();
  if (plan->path == service::RelightPlan::Path::kTriangularSolve) {
    return std::vector<float>(plan->emission.begin(), plan->emission.end());
  }
  std::vector<float> e(served_.own_emission.size(), 0.0f);
  for (int p = 0; p < served_.num_patches(); ++p) {
    const int g = served_.surface_group[static_cast<std::size_t>(
        served_.mesh.patches[static_cast<std::size_t>(p)].surface)];
    if (g < 0) continue;
    for (int c = 0; c < 3; ++c) {
      e[3 * static_cast<std::size_t>(p) + c] =
          served_.own_emission[3 * static_cast<std::size_t>(p) + c] *
          plan->group_scales[static_cast<std::size_t>(g)][static_cast<std::size_t>(c)];
    }
  }
  return e;
}

ServerFixture::ServerFixture(Transport transport, service::ServerOptions options)
    : transport_(transport), options_(std::move(options)) {
  SetLogEnabled(false);
  options_.listen_address = "127.0.0.1:0";
  options_.db_path = dir_.File("relight.db");
  options_.store_sync = false;  // tests do not need power-loss durability
  Restart();
}

ServerFixture::~ServerFixture() { Stop(); }

void ServerFixture::Stop() {
  client_.reset();
  server_.reset();
}

void ServerFixture::Restart() {
  Stop();
  auto s = service::RelightServer::Create(options_);
  if (!s.ok()) {
    ADD_FAILURE() << s.status().ToString();
    std::abort();
  }
  server_ = std::move(*s);
  client_ = NewClient(options_.token);
}

std::unique_ptr<client::Client> ServerFixture::NewClient(const std::string& token) const {
  if (transport_ == Transport::kInProcess) {
    return std::make_unique<client::Client>(server_->InProcessChannel(), token);
  }
  client::ConnectOptions o;
  o.address = "127.0.0.1:" + std::to_string(server_->port());
  o.token = token;
  return client::Client::Connect(o);
}

}  // namespace relight::testing
