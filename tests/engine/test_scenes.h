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
  // Later faces keep the winding they are given.
  SceneBuilder& AsGiven() {
    has_target_ = false;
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

// An axis-aligned box [lo, hi] seen from outside: five or six faces facing
// outwards on `surface` (without its bottom, z = lo.z, when `bottom` is
// false: a box standing on a floor), the top on `top_surface` if given.
// Turns b's FaceToward off (AsGiven).
inline void BoxOutside(SceneBuilder& b, const std::string& surface, Vec3 lo, Vec3 hi,
                       bool bottom = true, const std::string& top_surface = "") {
  b.AsGiven();
  const Vec3 c = 0.5 * (lo + hi);
  auto face = [&](std::vector<Vec3> q, const std::string& on) {
    Vec3 m;
    for (const Vec3& p : q) m += 0.25 * p;
    if (Dot(NewellNormal(q, 4), m - c) < 0) std::reverse(q.begin(), q.end());
    b.Poly(on, q);
  };
  face({{lo.x, lo.y, hi.z}, {hi.x, lo.y, hi.z}, {hi.x, hi.y, hi.z}, {lo.x, hi.y, hi.z}},
       top_surface.empty() ? surface : top_surface);
  if (bottom)
    face({{lo.x, lo.y, lo.z}, {hi.x, lo.y, lo.z}, {hi.x, hi.y, lo.z}, {lo.x, hi.y, lo.z}}, surface);
  face({{lo.x, lo.y, lo.z}, {hi.x, lo.y, lo.z}, {hi.x, lo.y, hi.z}, {lo.x, lo.y, hi.z}}, surface);
  face({{lo.x, hi.y, lo.z}, {hi.x, hi.y, lo.z}, {hi.x, hi.y, hi.z}, {lo.x, hi.y, hi.z}}, surface);
  face({{lo.x, lo.y, lo.z}, {lo.x, hi.y, lo.z}, {lo.x, hi.y, hi.z}, {lo.x, lo.y, hi.z}}, surface);
  face({{hi.x, lo.y, lo.z}, {hi.x, hi.y, lo.z}, {hi.x, hi.y, hi.z}, {hi.x, lo.y, hi.z}}, surface);
}

// The inside of the room [0, size.x] x [0, size.y] x [0, size.z], z up: a
// floor, a ceiling and four walls facing inwards, one surface each, with
// reflectances 0.3, 0.8, 0.6 (every one > 0, so an energy balance sees
// every patch).
inline void RoomInside(SceneBuilder& b, Vec3 size) {
  b.Surface("floor", 0.3f);
  b.Surface("ceiling", 0.8f);
  b.Surface("walls", 0.6f);
  b.FaceToward(0.5 * size);
  const double x = size.x, y = size.y, z = size.z;
  b.Quad("floor", {0, 0, 0}, {x, 0, 0}, {x, y, 0}, {0, y, 0});
  b.Quad("ceiling", {0, 0, z}, {x, 0, z}, {x, y, z}, {0, y, z});
  b.Quad("walls", {0, 0, 0}, {x, 0, 0}, {x, 0, z}, {0, 0, z});
  b.Quad("walls", {0, y, 0}, {x, y, 0}, {x, y, z}, {0, y, z});
  b.Quad("walls", {0, 0, 0}, {0, y, 0}, {0, y, z}, {0, 0, z});
  b.Quad("walls", {x, 0, 0}, {x, y, 0}, {x, y, z}, {x, 0, z});
}

}  // namespace relight::engine::testing
