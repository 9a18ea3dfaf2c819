// Small hand-built scenes for the engine tests: quads given by their corners,
// each face on its own or a shared surface.
#pragma once

#include <algorithm>
#include <array>
#include <string>
#include <vector>

#include "server/engine/scene.h"

namespace relight::engine::testing {

class SceneBuilder {
 public:
  // Adds (or reuses, by name) a surface.
  int Surface(const std::string& name, float rho = 0.5f, float emission = 0.0f,
              const std::string& group = "") {
    for (std::size_t s = 0; s < scene_.surfaces.size(); ++s) {
      if (scene_.surfaces[s].name == name) return static_cast<int>(s);
    }
    engine::Surface s;
    s.name = name;
    s.reflectance = {rho, rho, rho};
    s.emission_w_m2 = {emission, emission, emission};
    s.emitter_group = group;
    scene_.surfaces.push_back(s);
    return static_cast<int>(scene_.surfaces.size()) - 1;
  }
  // A face with the given corners (counter-clockwise seen from the front).
  SceneBuilder& Quad(const std::string& surface, Vec3 a, Vec3 b, Vec3 c, Vec3 d) {
    return Poly(surface, {a, b, c, d});
  }
  SceneBuilder& Triangle(const std::string& surface, Vec3 a, Vec3 b, Vec3 c) {
    return Poly(surface, {a, b, c});
  }
  // Later faces are reoriented, if needed, to face `target` (e.g. a room's
  // centre), so callers need not get the winding right by hand.
  SceneBuilder& FaceToward(Vec3 target) {
    target_ = target;
    has_target_ = true;
    return *this;
  }
  SceneBuilder& Poly(const std::string& surface, std::vector<Vec3> corners) {
    if (has_target_) {
      Vec3 c;
      for (const Vec3& p : corners) c += (1.0 / double(corners.size())) * p;
      if (Dot(NewellNormal(corners, static_cast<int>(corners.size())), target_ - c) < 0) {
        std::reverse(corners.begin(), corners.end());
      }
    }
    Face f;
    f.surface = Surface(surface);
    f.num_vertices = static_cast<int32_t>(corners.size());
    for (std::size_t k = 0; k < corners.size() && k < 4; ++k) {
      f.vertex[k] = static_cast<int32_t>(scene_.vertices_m.size());
      scene_.vertices_m.push_back(corners[k]);
    }
    scene_.faces.push_back(f);
    return *this;
  }
  Scene Build() const { return scene_; }

 private:
  Scene scene_;
  Vec3 target_;
  bool has_target_ = false;
};

// The inside of the unit cube [0,1]^3: six faces facing inwards, one surface
// each ("x0", "x1", "y0", ...), all with reflectance rho.
inline Scene UnitCubeInside(float rho = 0.5f) {
  SceneBuilder b;
  b.FaceToward({0.5, 0.5, 0.5});
  for (const char* n : {"x0", "x1", "y0", "y1", "z0", "z1"}) b.Surface(n, rho);
  b.Quad("z0", {0, 0, 0}, {0, 1, 0}, {1, 1, 0}, {1, 0, 0});
  b.Quad("z1", {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1});
  b.Quad("y0", {0, 0, 0}, {1, 0, 0}, {1, 0, 1}, {0, 0, 1});
  b.Quad("y1", {0, 1, 0}, {0, 1, 1}, {1, 1, 1}, {1, 1, 0});
  b.Quad("x0", {0, 0, 0}, {0, 0, 1}, {0, 1, 1}, {0, 1, 0});
  b.Quad("x1", {1, 0, 0}, {1, 1, 0}, {1, 1, 1}, {1, 0, 1});
  return b.Build();
}

}  // namespace relight::engine::testing
