#include "server/engine/mesher.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <tuple>

namespace relight::engine {
namespace {

struct Grid {
  int64_t a = 1, b = 1;  // quads: a x b cells; triangles: a = b = k, k^2 cells
};

int64_t Cells(double length_m, double h) {
  // Saturate: a tiny h in the bisection must not overflow.
  return static_cast<int64_t>(std::min(1e9, std::max(1.0, std::ceil(length_m / h - 1e-9))));
}

Grid FaceGrid(const Scene& scene, const Face& f, double h) {
  auto p = [&](int k) {
    return scene.vertices_m[static_cast<std::size_t>(f.vertex[static_cast<std::size_t>(k)])];
  };
  Grid g;
  if (f.num_vertices == 4) {
    g.a = Cells(std::max(Length(p(1) - p(0)), Length(p(2) - p(3))), h);
    g.b = Cells(std::max(Length(p(3) - p(0)), Length(p(2) - p(1))), h);
  } else {
    const double e = std::max({Length(p(1) - p(0)), Length(p(2) - p(1)), Length(p(0) - p(2))});
    g.a = g.b = Cells(e, h);
  }
  return g;
}

int64_t CountPatches(const Scene& scene, double h) {
  int64_t total = 0;
  for (const Face& f : scene.faces) {
    const Grid g = FaceGrid(scene, f, h);
    total += g.a * g.b;
    if (total > (int64_t{1} << 40)) break;
  }
  return total;
}

class VertexMap {
 public:
  explicit VertexMap(double quantum_m) : quantum_m_(quantum_m) {}
  int32_t Get(Mesh& mesh, int32_t surface, Vec3 p) {
    const auto key =
        std::make_tuple(surface, std::llround(p.x / quantum_m_), std::llround(p.y / quantum_m_),
                        std::llround(p.z / quantum_m_));
    const auto [it, fresh] = index_.emplace(key, static_cast<int32_t>(mesh.vertices_m.size()));
    if (fresh) {
      mesh.vertices_m.push_back(p);
      mesh.vertex_surface.push_back(surface);
    }
    return it->second;
  }

 private:
  double quantum_m_;
  std::map<std::tuple<int32_t, long long, long long, long long>, int32_t> index_;
};

void AddPatch(Mesh& mesh, VertexMap& vmap, const Face& f, int32_t face_index, const Vec3* c,
              int m) {
  Patch p;
  p.surface = f.surface;
  p.face = face_index;
  p.num_corners = m;
  for (int k = 0; k < 4; ++k) p.corners_m[static_cast<std::size_t>(k)] = c[std::min(k, m - 1)];
  const Vec3 n = NewellNormal(c, m);
  p.area_m2 = 0.5 * Length(n);
  p.normal = Normalize(n);
  // Area centroid: the triangle fan from corner 0.
  Vec3 centroid;
  double wsum = 0;
  for (int k = 1; k + 1 < m; ++k) {
    const double w = Length(Cross(c[k] - c[0], c[k + 1] - c[0]));
    centroid += (w / 3.0) * (c[0] + c[k] + c[k + 1]);
    wsum += w;
  }
  p.centroid_m = (1.0 / wsum) * centroid;
  for (int k = 0; k < m; ++k) {
    p.vertex[static_cast<std::size_t>(k)] = vmap.Get(mesh, f.surface, c[k]);
  }
  if (m == 3) p.vertex[3] = p.vertex[2];
  mesh.patches.push_back(p);
}

}  // namespace

std::string Mesh::ToString() const {
  return std::to_string(patches.size()) + " patches, " + std::to_string(vertices_m.size()) +
         " vertices";
}

StatusOr<Mesh> MeshScene(const Scene& scene, const MeshOptions& options,
                         const SceneLimits& limits) {
  if ((options.max_edge_m > 0) == (options.target_patches > 0) ||
      !std::isfinite(options.max_edge_m)) {
    return InvalidArgumentError(
        "mesh options: exactly one of max_edge_m and target_patches must be > 0");
  }
  const int64_t num_faces = static_cast<int64_t>(scene.faces.size());
  Vec3 lo{INFINITY, INFINITY, INFINITY}, hi{-INFINITY, -INFINITY, -INFINITY};
  for (const Vec3& v : scene.vertices_m) {
    lo = {std::min(lo.x, v.x), std::min(lo.y, v.y), std::min(lo.z, v.z)};
    hi = {std::max(hi.x, v.x), std::max(hi.y, v.y), std::max(hi.z, v.z)};
  }
  const double diag = Length(hi - lo);
  double h = options.max_edge_m;
  if (options.target_patches > 0) {
    if (options.target_patches < num_faces) {
      return InvalidArgumentError("mesh options: target_patches " +
                                  std::to_string(options.target_patches) +
                                  " is below the scene's face count " + std::to_string(num_faces));
    }
    // count(h) falls as h grows; find the smallest h whose count fits.
    double fits = 2 * diag, too_many = diag * 1e-7;
    if (CountPatches(scene, too_many) <= options.target_patches) fits = too_many;
    for (int it = 0; it < 100 && fits > too_many; ++it) {
      const double mid = 0.5 * (fits + too_many);
      if (mid <= too_many || mid >= fits) break;
      (CountPatches(scene, mid) <= options.target_patches ? fits : too_many) = mid;
    }
    h = fits;
  }
  const int64_t count = CountPatches(scene, h);
  if (count > limits.max_patches) {
    return InvalidArgumentError(
        "mesh: " + std::to_string(count) + " patches exceed the limit of " +
        std::to_string(limits.max_patches) +
        (limits.max_patches_reason.empty() ? "" : " (" + limits.max_patches_reason + ")"));
  }

  Mesh mesh;
  mesh.patches.reserve(static_cast<std::size_t>(count));
  VertexMap vmap(std::max(diag, 1e-30) * 1e-9);
  for (int64_t fi = 0; fi < num_faces; ++fi) {
    const Face& f = scene.faces[static_cast<std::size_t>(fi)];
    auto p = [&](int k) {
      return scene.vertices_m[static_cast<std::size_t>(f.vertex[static_cast<std::size_t>(k)])];
    };
    const Grid g = FaceGrid(scene, f, h);
    if (f.num_vertices == 4) {
      const Vec3 q0 = p(0), q1 = p(1), q2 = p(2), q3 = p(3);
      auto at = [&](int64_t i, int64_t j) {
        const double u = double(i) / double(g.a), v = double(j) / double(g.b);
        return ((1 - u) * (1 - v)) * q0 + (u * (1 - v)) * q1 + (u * v) * q2 + ((1 - u) * v) * q3;
      };
      for (int64_t j = 0; j < g.b; ++j) {
        for (int64_t i = 0; i < g.a; ++i) {
          const Vec3 c[4] = {at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)};
          AddPatch(mesh, vmap, f, static_cast<int32_t>(fi), c, 4);
        }
      }
    } else {
      const Vec3 a = p(0), ab = p(1) - p(0), ac = p(2) - p(0);
      const int64_t k = g.a;
      auto at = [&](int64_t i, int64_t j) {
        return a + (double(i) / double(k)) * ab + (double(j) / double(k)) * ac;
      };
      for (int64_t j = 0; j < k; ++j) {
        for (int64_t i = 0; i + j < k; ++i) {
          const Vec3 up[3] = {at(i, j), at(i + 1, j), at(i, j + 1)};
          AddPatch(mesh, vmap, f, static_cast<int32_t>(fi), up, 3);
          if (i + j + 1 < k) {
            const Vec3 down[3] = {at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)};
            AddPatch(mesh, vmap, f, static_cast<int32_t>(fi), down, 3);
          }
        }
      }
    }
  }
  return mesh;
}

std::vector<float> PatchToVertexValues(const Mesh& mesh, std::span<const float> per_patch,
                                       int components) {
  const std::size_t nc = static_cast<std::size_t>(components);
  std::vector<double> sum(mesh.vertices_m.size() * nc, 0.0), weight(mesh.vertices_m.size(), 0.0);
  for (std::size_t i = 0; i < mesh.patches.size(); ++i) {
    const Patch& p = mesh.patches[i];
    for (int k = 0; k < p.num_corners; ++k) {
      const std::size_t v = static_cast<std::size_t>(p.vertex[static_cast<std::size_t>(k)]);
      weight[v] += p.area_m2;
      for (std::size_t c = 0; c < nc; ++c) sum[v * nc + c] += p.area_m2 * per_patch[i * nc + c];
    }
  }
  std::vector<float> out(sum.size(), 0.0f);
  for (std::size_t v = 0; v < weight.size(); ++v) {
    for (std::size_t c = 0; c < nc; ++c) {
      if (weight[v] > 0) out[v * nc + c] = static_cast<float>(sum[v * nc + c] / weight[v]);
    }
  }
  return out;
}

}  // namespace relight::engine
