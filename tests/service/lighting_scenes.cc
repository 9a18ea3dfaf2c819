#include "tests/service/lighting_scenes.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <utility>

namespace relight::testing {
namespace {

constexpr double kPi = std::numbers::pi;

}  // namespace

v1::Surface Surf(const std::string& name, float rho, float emission, const std::string& group) {
  v1::Surface s;
  s.set_name(name);
  s.mutable_reflectance()->set_r(rho);
  s.mutable_reflectance()->set_g(rho);
  s.mutable_reflectance()->set_b(rho);
  s.mutable_emission()->set_r(emission);
  s.mutable_emission()->set_g(emission);
  s.mutable_emission()->set_b(emission);
  s.set_emitter_group(group);
  return s;
}

// A closed room [0, w] x [0, d] x [0, h], z up, every face facing inward:
// floor, ceiling, and four walls, with the given surfaces (6 entries, in
// that order).
client::SceneData Room(double w, double d, double h, std::vector<v1::Surface> surfaces) {
  client::SceneData s;
  s.surfaces = std::move(surfaces);
  for (int z = 0; z < 2; ++z)
    for (int y = 0; y < 2; ++y)
      for (int x = 0; x < 2; ++x) {
        s.vertices.push_back(static_cast<float>(x * w));
        s.vertices.push_back(static_cast<float>(y * d));
        s.vertices.push_back(static_cast<float>(z * h));
      }
  auto v = [](int x, int y, int z) { return static_cast<uint32_t>(x + 2 * y + 4 * z); };
  const uint32_t faces[6][5] = {
      {0, v(0, 0, 0), v(1, 0, 0), v(1, 1, 0), v(0, 1, 0)},  // floor, +z
      {1, v(0, 0, 1), v(0, 1, 1), v(1, 1, 1), v(1, 0, 1)},  // ceiling, -z
      {2, v(0, 0, 0), v(0, 0, 1), v(1, 0, 1), v(1, 0, 0)},  // y = 0 wall, +y
      {3, v(0, 1, 0), v(1, 1, 0), v(1, 1, 1), v(0, 1, 1)},  // y = d wall, -y
      {4, v(0, 0, 0), v(0, 1, 0), v(0, 1, 1), v(0, 0, 1)},  // x = 0 wall, +x
      {5, v(1, 0, 0), v(1, 0, 1), v(1, 1, 1), v(1, 1, 0)},  // x = w wall, -x
  };
  for (const auto& f : faces) s.faces.insert(s.faces.end(), f, f + 5);
  return s;
}

client::SceneData UniformRoom(double size, float rho) {
  std::vector<v1::Surface> s;
  for (const char* n : {"floor", "ceiling", "wall_s", "wall_n", "wall_w", "wall_e"}) {
    s.push_back(Surf(n, rho));
  }
  return Room(size, size, size, s);
}

v1::Luminaire Isotropic(const std::string& name, double lumens, Vec3 p,
                        const std::string& circuit) {
  v1::Luminaire l;
  l.set_name(name);
  l.set_circuit(circuit);
  l.mutable_photometry()->set_isotropic_lm(lumens);
  l.mutable_position_m()->set_x(p.x);
  l.mutable_position_m()->set_y(p.y);
  l.mutable_position_m()->set_z(p.z);
  return l;
}

// A cosine (Lambertian) downlight of normal intensity i0 cd, as an IES
// LM-63-2002 file: I(gamma) = i0 cos(gamma) up to 90 degrees, rotationally
// symmetric, tabulated every 5 degrees.
std::string LambertianIes(double i0) {
  std::string t = "IESNA:LM-63-2002\n[TEST] relight lighting_test\nTILT=NONE\n";
  t += "1 -1 1 19 1 1 2 0 0 0\n1 1 10\n";
  for (int k = 0; k <= 90; k += 5) t += std::to_string(k) + " ";
  t += "\n0\n";
  for (int k = 0; k <= 90; k += 5) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.9g ", i0 * std::cos(k * kPi / 180));
    t += buf;
  }
  return t + "\n";
}

std::string UploadReady(client::Client& c, const client::SceneData& scene, double max_edge,
                        const std::string& name) {
  client::UploadOptions o;
  o.name = name;
  o.meshing.set_max_edge_m(static_cast<float>(max_edge));
  StatusOr<v1::UploadSceneResponse> up = c.Upload(scene, o);
  EXPECT_TRUE(up.ok()) << up.status().ToString();
  if (!up.ok()) return "";
  StatusOr<v1::SceneStatus> ready = c.WaitReady(up->scene_id());
  EXPECT_TRUE(ready.ok()) << ready.status().ToString();
  if (ready.ok()) {
    EXPECT_EQ(ready->state(), v1::READY) << ready->failure();
  }
  return up->scene_id();
}

StatusOr<v1::LayoutStatus> SetLayout(client::Client& c, const std::string& id,
                                     std::vector<v1::Luminaire> luminaires, bool replace) {
  v1::UpdateLayoutRequest req;
  req.set_scene_id(id);
  req.set_replace(replace);
  for (v1::Luminaire& l : luminaires) *req.add_luminaires() = std::move(l);
  return c.UpdateLayout(req);
}

}  // namespace relight::testing
