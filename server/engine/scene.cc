#include "server/engine/scene.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <set>
#include <string>
#include <vector>

namespace relight::engine {

namespace {

// Collects problems; the message is capped so a hostile upload cannot make a
// multi-megabyte status, but the count of the rest is kept.
class Problems {
 public:
  void Add(std::string problem) {
    if (static_cast<int>(shown_.size()) < kMaxShown) {
      shown_.push_back(std::move(problem));
    } else {
      ++hidden_;
    }
  }
  bool empty() const { return shown_.empty(); }
  Status ToStatus() const {
    if (shown_.empty()) return OkStatus();
    std::string msg = "invalid scene: " + std::to_string(shown_.size() + hidden_) + " problem(s): ";
    for (std::size_t k = 0; k < shown_.size(); ++k) {
      if (k > 0) msg += "; ";
      msg += shown_[k];
    }
    if (hidden_ > 0) msg += "; and " + std::to_string(hidden_) + " more";
    return InvalidArgumentError(std::move(msg));
  }

 private:
  static constexpr int kMaxShown = 64;
  std::vector<std::string> shown_;
  int64_t hidden_ = 0;
};

std::string Fmt(const char* format, double a, double b) {
  char buf[128];
  std::snprintf(buf, sizeof(buf), format, a, b);
  return buf;
}

std::string RgbString(const Rgb& v) {
  char buf[96];
  std::snprintf(buf, sizeof(buf), "(%.9g, %.9g, %.9g)", v[0], v[1], v[2]);
  return buf;
}

std::string SurfaceLabel(const Scene& scene, int32_t s) {
  if (s < 0 || s >= static_cast<int32_t>(scene.surfaces.size())) {
    return "surface index " + std::to_string(s) + " (out of range)";
  }
  return "surface '" + scene.surfaces[static_cast<std::size_t>(s)].name + "'";
}

void CheckSurfaces(const Scene& scene, Problems& p) {
  std::set<std::string> names;
  for (std::size_t s = 0; s < scene.surfaces.size(); ++s) {
    const Surface& sf = scene.surfaces[s];
    const std::string label = "surface " + std::to_string(s) + " '" + sf.name + "'";
    if (sf.name.empty()) p.Add(label + ": empty name");
    if (!names.insert(sf.name).second) p.Add(label + ": duplicate name");
    for (int c = 0; c < kNumChannels; ++c) {
      const float r = sf.reflectance[static_cast<std::size_t>(c)];
      if (!(r >= 0.0f && r < 1.0f)) {  // also catches NaN
        p.Add(label + ": reflectance " + RgbString(sf.reflectance) + " is not in [0, 1)");
        break;
      }
    }
    for (int c = 0; c < kNumChannels; ++c) {
      const float e = sf.emission_w_m2[static_cast<std::size_t>(c)];
      if (!(e >= 0.0f) || !std::isfinite(e)) {
        p.Add(label + ": emission " + RgbString(sf.emission_w_m2) +
              " lm/m^2 is negative or not finite");
        break;
      }
    }
  }
}

void CheckFace(const Scene& scene, std::size_t f, double min_area_m2, double planarity,
               std::vector<int32_t>& first_user, Problems& p) {
  const Face& face = scene.faces[f];
  const std::string label =
      "face " + std::to_string(f) + " of " + SurfaceLabel(scene, face.surface);
  bool surface_ok = face.surface >= 0 && face.surface < static_cast<int32_t>(scene.surfaces.size());
  if (!surface_ok) p.Add(label + ": no such surface");
  if (face.num_vertices != 3 && face.num_vertices != 4) {
    p.Add(label + ": has " + std::to_string(face.num_vertices) + " vertices (need 3 or 4)");
    return;
  }
  const int m = face.num_vertices;
  const int64_t nv = static_cast<int64_t>(scene.vertices_m.size());
  bool indices_ok = true;
  for (int k = 0; k < m; ++k) {
    const int32_t v = face.vertex[static_cast<std::size_t>(k)];
    if (v < 0 || v >= nv) {
      p.Add(label + ": vertex index " + std::to_string(v) + " out of range [0, " +
            std::to_string(nv) + ")");
      indices_ok = false;
    } else if (first_user[static_cast<std::size_t>(v)] < 0) {
      first_user[static_cast<std::size_t>(v)] = static_cast<int32_t>(f);
    }
  }
  if (!indices_ok) return;
  Vec3 q[4];
  for (int k = 0; k < m; ++k) {
    q[k] = scene.vertices_m[static_cast<std::size_t>(face.vertex[static_cast<std::size_t>(k)])];
    if (!IsFinite(q[k])) return;  // reported with the vertex
  }
  for (int a = 0; a < m; ++a) {
    for (int b = a + 1; b < m; ++b) {
      if (face.vertex[static_cast<std::size_t>(a)] == face.vertex[static_cast<std::size_t>(b)]) {
        p.Add(label + ": vertex " + std::to_string(face.vertex[static_cast<std::size_t>(a)]) +
              " repeated");
        return;
      }
    }
  }
  const Vec3 n = NewellNormal(q, m);
  const double area = 0.5 * Length(n);
  if (!(area > min_area_m2)) {
    p.Add(label + Fmt(": degenerate, area %.3g m^2 (minimum %.3g m^2)", area, min_area_m2));
    return;
  }
  if (m == 4) {
    const Vec3 u = Normalize(n);
    const Vec3 c = 0.25 * (q[0] + q[1] + q[2] + q[3]);
    double off = 0;
    for (int k = 0; k < 4; ++k) off = std::max(off, std::abs(Dot(u, q[k] - c)));
    const double diag = std::max(Length(q[2] - q[0]), Length(q[3] - q[1]));
    if (off > planarity * diag) {
      p.Add(label + Fmt(": quad non-planar, a vertex is %.3g m off its plane (tolerance %.3g m)",
                        off, planarity * diag));
      return;
    }
    for (int k = 0; k < 4; ++k) {
      const Vec3 turn = Cross(q[(k + 1) % 4] - q[k], q[(k + 2) % 4] - q[(k + 1) % 4]);
      if (Dot(turn, u) <= 0) {
        p.Add(label + ": quad not convex at vertex " +
              std::to_string(face.vertex[static_cast<std::size_t>((k + 1) % 4)]));
        return;
      }
    }
  }
}

}  // namespace

Status ValidateScene(const Scene& scene, const SceneLimits& limits) {
  Problems p;
  auto limit = [&](const char* what, std::size_t count, int64_t max) {
    if (static_cast<int64_t>(count) > max) {
      p.Add(std::string("scene: ") + std::to_string(count) + " " + what + " exceed the limit of " +
            std::to_string(max));
    }
  };
  limit("vertices", scene.vertices_m.size(), limits.max_vertices);
  limit("faces", scene.faces.size(), limits.max_faces);
  limit("surfaces", scene.surfaces.size(), limits.max_surfaces);
  if (!p.empty()) return p.ToStatus();  // do not walk a hostile-sized scene
  if (scene.faces.empty()) p.Add("scene: no faces");

  CheckSurfaces(scene, p);

  Vec3 lo{INFINITY, INFINITY, INFINITY}, hi{-INFINITY, -INFINITY, -INFINITY};
  for (const Vec3& v : scene.vertices_m) {
    if (!IsFinite(v)) continue;
    lo = {std::min(lo.x, v.x), std::min(lo.y, v.y), std::min(lo.z, v.z)};
    hi = {std::max(hi.x, v.x), std::max(hi.y, v.y), std::max(hi.z, v.z)};
  }
  const double diag = scene.vertices_m.empty() ? 0.0 : Length(hi - lo);
  const double min_area = limits.min_face_area_rel * diag * diag;

  std::vector<int32_t> first_user(scene.vertices_m.size(), -1);
  for (std::size_t f = 0; f < scene.faces.size(); ++f) {
    CheckFace(scene, f, min_area, limits.max_quad_nonplanarity_rel, first_user, p);
  }
  for (std::size_t v = 0; v < scene.vertices_m.size(); ++v) {
    if (IsFinite(scene.vertices_m[v])) continue;
    std::string label = "vertex " + std::to_string(v);
    if (first_user[v] >= 0) {
      const Face& face = scene.faces[static_cast<std::size_t>(first_user[v])];
      label += " (used by face " + std::to_string(first_user[v]) + " of " +
               SurfaceLabel(scene, face.surface) + ")";
    }
    p.Add(label + ": non-finite coordinates " + scene.vertices_m[v].ToString());
  }
  return p.ToStatus();
}

}  // namespace relight::engine
