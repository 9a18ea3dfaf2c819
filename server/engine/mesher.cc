#include "server/engine/mesher.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <tuple>
#include <vector>

#include "server/engine/contact_lines.h"

namespace relight::engine {
namespace {

struct Grid {
  int64_t a = 1, b = 1;  // quads: a x b cells; triangles: a = b = k, k^2 cells
};

// Contact grading (docs/scene.md, "Meshing"): two levels of halving, so the
// patches along a contact line are a quarter of the normal edge; a cell is
// halved while the centre's distance to a line is below its own size, which
// leaves a band of quarter-size patches about h/2 wide on each side of the
// line and one of half-size patches beyond it.
constexpr int kContactLevels = 2;
constexpr double kContactReach = 1.0;
// Faces closer than this fraction of the scene's diagonal touch (the
// Cornell box's light hangs 0.5 mm under its ceiling, 5e-4 of the diagonal).
constexpr double kContactGapRel = 1e-3;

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

// A face's contact lines, as the mesher uses them.
struct FaceContacts {
  // Lines whose neighbourhood is refined by halving cells (quadtree): on a
  // quad those across its interior, on a triangle all of them.
  std::vector<const ContactLine*> refine;
  // Quads: bit k set when edge k (corners k -> k + 1) is graded by the
  // spacing of its rows or columns (tensor grading).
  unsigned graded_edges = 0;
  bool any() const { return graded_edges != 0 || !refine.empty(); }
};

std::vector<FaceContacts> ContactsByFace(const Scene& scene,
                                         const std::vector<ContactLine>& lines) {
  std::vector<FaceContacts> by_face(scene.faces.size());
  for (const ContactLine& l : lines) {
    FaceContacts& fc = by_face[static_cast<std::size_t>(l.face)];
    if (l.edge >= 0 && scene.faces[static_cast<std::size_t>(l.face)].num_vertices == 4) {
      fc.graded_edges |= 1u << l.edge;
    } else {
      fc.refine.push_back(&l);
    }
  }
  return by_face;
}

double SegmentDistance(Vec3 p, Vec3 a, Vec3 b) {
  const Vec3 d = b - a;
  const double dd = Dot(d, d);
  const double t = dd > 0 ? std::clamp(Dot(p - a, d) / dd, 0.0, 1.0) : 0.0;
  return Length(p - (a + t * d));
}

// Whether the cell with corners c[0..m) lies near enough to a line to be
// halved.
bool NearALine(const Vec3* c, int m, const FaceContacts& fc) {
  Vec3 centre;
  double size = 0;
  for (int k = 0; k < m; ++k) {
    centre += (1.0 / m) * c[k];
    size = std::max(size, Length(c[(k + 1) % m] - c[k]));
  }
  for (const ContactLine* l : fc.refine) {
    if (l->has_side) {
      bool in_front = false;
      for (int k = 0; k < m && !in_front; ++k) {
        in_front = Dot(l->side_normal, c[k]) - l->side_offset > 0;
      }
      if (!in_front) continue;  // covered by the touching solid
    }
    if (SegmentDistance(centre, l->a_m, l->b_m) < kContactReach * size) return true;
  }
  return false;
}

// Cell boundaries along one parameter of a quad, as fractions of 4 * cells
// (exact in double, so a face without contacts gets i / cells bit for bit):
// uniform, with the first (last) cell split into 1/4, 1/4, 1/2 of itself
// when the edge at parameter 0 (1) is graded.
std::vector<double> Breaks(int64_t cells, bool grade_lo, bool grade_hi) {
  std::vector<int64_t> k;
  for (int64_t i = 0; i <= cells; ++i) k.push_back(4 * i);
  if (grade_lo) k.insert(k.end(), {1, 2});
  if (grade_hi) k.insert(k.end(), {4 * cells - 1, 4 * cells - 2});
  std::sort(k.begin(), k.end());
  k.erase(std::unique(k.begin(), k.end()), k.end());
  std::vector<double> t(k.size());
  for (std::size_t i = 0; i < k.size(); ++i) t[i] = double(k[i]) / double(4 * cells);
  return t;
}

// Calls emit(corners, m) for each patch of face f at edge length h, in the
// mesher's order: rows, cells in a row, and a halved cell's quarters in
// their own order (depth first). `fc` null: the uniform grid.
template <typename Emit>
void MeshFace(const Scene& scene, const Face& f, double h, const FaceContacts* fc, Emit&& emit) {
  auto p = [&](int k) {
    return scene.vertices_m[static_cast<std::size_t>(f.vertex[static_cast<std::size_t>(k)])];
  };
  const Grid g = FaceGrid(scene, f, h);
  const bool refine = fc != nullptr && !fc->refine.empty();
  if (f.num_vertices == 4) {
    const Vec3 q0 = p(0), q1 = p(1), q2 = p(2), q3 = p(3);
    auto at = [&](double u, double v) {
      return ((1 - u) * (1 - v)) * q0 + (u * (1 - v)) * q1 + (u * v) * q2 + ((1 - u) * v) * q3;
    };
    const unsigned ge = fc != nullptr ? fc->graded_edges : 0u;
    // Edge 3 (corner 3 -> 0) is u = 0, edge 1 is u = 1, edge 0 is v = 0, edge 2 is v = 1.
    const std::vector<double> us = Breaks(g.a, (ge & 8u) != 0, (ge & 2u) != 0);
    const std::vector<double> vs = Breaks(g.b, (ge & 1u) != 0, (ge & 4u) != 0);
    auto cell = [&](auto&& self, double u0, double u1, double v0, double v1, int level) -> void {
      const Vec3 c[4] = {at(u0, v0), at(u1, v0), at(u1, v1), at(u0, v1)};
      if (refine && level < kContactLevels && NearALine(c, 4, *fc)) {
        const double um = 0.5 * (u0 + u1), vm = 0.5 * (v0 + v1);
        self(self, u0, um, v0, vm, level + 1);
        self(self, um, u1, v0, vm, level + 1);
        self(self, u0, um, vm, v1, level + 1);
        self(self, um, u1, vm, v1, level + 1);
        return;
      }
      emit(c, 4);
    };
    for (std::size_t j = 0; j + 1 < vs.size(); ++j) {
      for (std::size_t i = 0; i + 1 < us.size(); ++i)
        cell(cell, us[i], us[i + 1], vs[j], vs[j + 1], 0);
    }
  } else {
    const Vec3 a = p(0), ab = p(1) - p(0), ac = p(2) - p(0);
    const int64_t k = g.a;
    auto at = [&](int64_t i, int64_t j) {
      return a + (double(i) / double(k)) * ab + (double(j) / double(k)) * ac;
    };
    auto cell = [&](auto&& self, Vec3 c0, Vec3 c1, Vec3 c2, int level) -> void {
      const Vec3 c[3] = {c0, c1, c2};
      if (refine && level < kContactLevels && NearALine(c, 3, *fc)) {
        // Four similar triangles, each with the parent's orientation.
        const Vec3 m01 = 0.5 * (c0 + c1), m12 = 0.5 * (c1 + c2), m20 = 0.5 * (c2 + c0);
        self(self, c0, m01, m20, level + 1);
        self(self, m01, c1, m12, level + 1);
        self(self, m20, m12, c2, level + 1);
        self(self, m01, m12, m20, level + 1);
        return;
      }
      emit(c, 3);
    };
    for (int64_t j = 0; j < k; ++j) {
      for (int64_t i = 0; i + j < k; ++i) {
        cell(cell, at(i, j), at(i + 1, j), at(i, j + 1), 0);
        if (i + j + 1 < k) cell(cell, at(i + 1, j), at(i + 1, j + 1), at(i, j + 1), 0);
      }
    }
  }
}

struct PatchCount {
  int64_t count = 0;
  bool exact = true;  // false: count is only a lower bound, already above the cap
};

// The number of patches at edge length h. Faces with contacts are walked
// only while the total stays within `cap`: above it the count is a lower
// bound (exact = false), which is all the callers need.
PatchCount CountPatches(const Scene& scene, const std::vector<FaceContacts>& contacts, double h,
                        int64_t cap) {
  PatchCount total;
  for (const Face& f : scene.faces) {
    const Grid g = FaceGrid(scene, f, h);
    total.count += g.a * g.b;
    if (total.count > (int64_t{1} << 40)) break;
  }
  if (contacts.empty()) return total;
  for (std::size_t fi = 0; fi < scene.faces.size(); ++fi) {
    if (!contacts[fi].any()) continue;
    if (total.count > cap) {
      total.exact = false;
      return total;
    }
    const Face& f = scene.faces[fi];
    const Grid g = FaceGrid(scene, f, h);
    int64_t face_count = 0;
    MeshFace(scene, f, h, &contacts[fi], [&](const Vec3*, int) { ++face_count; });
    total.count += face_count - g.a * g.b;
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
  std::vector<ContactLine> lines;
  std::vector<FaceContacts> contacts;
  if (options.grade_contacts) {
    lines = FindContactLines(scene, kContactGapRel * diag);
    if (!lines.empty()) contacts = ContactsByFace(scene, lines);
  }
  double h = options.max_edge_m;
  if (options.target_patches > 0) {
    if (options.target_patches < num_faces) {
      return InvalidArgumentError("mesh options: target_patches " +
                                  std::to_string(options.target_patches) +
                                  " is below the scene's face count " + std::to_string(num_faces));
    }
    const int64_t target = options.target_patches;
    auto fits_target = [&](double edge) {
      return CountPatches(scene, contacts, edge, target).count <= target;
    };
    // One patch per face always fits; with its contacts graded it may not
    // (a target at about the face count): then the faces are not graded.
    if (!contacts.empty() && !fits_target(2 * diag)) contacts.clear();
    // count(h) falls as h grows (with grading not strictly: the bisection
    // still ends on an h whose count fits); find the smallest h that fits.
    double fits = 2 * diag, too_many = diag * 1e-7;
    if (fits_target(too_many)) fits = too_many;
    for (int it = 0; it < 100 && fits > too_many; ++it) {
      const double mid = 0.5 * (fits + too_many);
      if (mid <= too_many || mid >= fits) break;
      (fits_target(mid) ? fits : too_many) = mid;
    }
    h = fits;
  }
  const PatchCount count = CountPatches(scene, contacts, h, limits.max_patches);
  if (count.count > limits.max_patches) {
    return InvalidArgumentError(
        "mesh: " + std::string(count.exact ? "" : "more than ") + std::to_string(count.count) +
        " patches exceed the limit of " + std::to_string(limits.max_patches) +
        (limits.max_patches_reason.empty() ? "" : " (" + limits.max_patches_reason + ")"));
  }

  Mesh mesh;
  mesh.patches.reserve(static_cast<std::size_t>(count.count));
  VertexMap vmap(std::max(diag, 1e-30) * 1e-9);
  for (int64_t fi = 0; fi < num_faces; ++fi) {
    const Face& f = scene.faces[static_cast<std::size_t>(fi)];
    const FaceContacts* fc = contacts.empty() ? nullptr : &contacts[static_cast<std::size_t>(fi)];
    MeshFace(scene, f, h, fc != nullptr && fc->any() ? fc : nullptr, [&](const Vec3* c, int m) {
      AddPatch(mesh, vmap, f, static_cast<int32_t>(fi), c, m);
    });
  }
  FindHangingVertices(&mesh);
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
  for (std::size_t v = 0; v < weight.size(); ++v) {
    for (std::size_t c = 0; c < nc; ++c) {
      if (weight[v] > 0) sum[v * nc + c] /= weight[v];
    }
  }
  // A hanging vertex's edge ends may hang themselves (two levels of
  // halving: chains of at most a few), so repeat until every chain is
  // resolved; FindHangingVertices lists coarse edges before their halves.
  for (int pass = 0; pass < 4 && !mesh.hanging.empty(); ++pass) {
    for (const HangingVertex& h : mesh.hanging) {
      const auto v = static_cast<std::size_t>(h.vertex), a = static_cast<std::size_t>(h.a),
                 b = static_cast<std::size_t>(h.b);
      for (std::size_t c = 0; c < nc; ++c)
        sum[v * nc + c] = 0.5 * (sum[a * nc + c] + sum[b * nc + c]);
    }
  }
  std::vector<float> out(sum.size());
  for (std::size_t i = 0; i < sum.size(); ++i) out[i] = static_cast<float>(sum[i]);
  return out;
}

void FindHangingVertices(Mesh* mesh) {
  mesh->hanging.clear();
  if (mesh->vertices_m.empty()) return;
  Vec3 lo = mesh->vertices_m[0], hi = lo;
  for (const Vec3& v : mesh->vertices_m) {
    lo = {std::min(lo.x, v.x), std::min(lo.y, v.y), std::min(lo.z, v.z)};
    hi = {std::max(hi.x, v.x), std::max(hi.y, v.y), std::max(hi.z, v.z)};
  }
  // Positions are looked up on a grid far finer than any patch and
  // coarser than rounding, in the cell and its neighbours (a midpoint
  // computed two ways may round across a cell boundary).
  const double q = std::max(Length(hi - lo), 1e-30) * 1e-7;
  using Key = std::tuple<int32_t, long long, long long, long long>;
  auto key = [&](int32_t s, Vec3 p, int dx, int dy, int dz) {
    return Key{s, std::llround(p.x / q) + dx, std::llround(p.y / q) + dy,
               std::llround(p.z / q) + dz};
  };
  std::map<Key, int32_t> index;
  for (std::size_t v = 0; v < mesh->vertices_m.size(); ++v) {
    index.emplace(key(mesh->vertex_surface[v], mesh->vertices_m[v], 0, 0, 0),
                  static_cast<int32_t>(v));
  }
  auto find = [&](int32_t s, Vec3 p) -> int32_t {
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          auto it = index.find(key(s, p, dx, dy, dz));
          if (it != index.end() &&
              Length(mesh->vertices_m[static_cast<std::size_t>(it->second)] - p) <= 2 * q) {
            return it->second;
          }
        }
      }
    }
    return -1;
  };
  std::set<int32_t> seen;
  // Breadth first: the patches' edges, then the halves of the edges whose
  // midpoints hang, and so on (coarse before fine, as PatchToVertexValues
  // wants them; contact grading halves at most twice).
  std::vector<std::pair<int32_t, int32_t>> edges;
  for (const Patch& p : mesh->patches) {
    const int m = std::clamp(p.num_corners, 1, 4);
    for (int k = 0; k < m; ++k) {
      edges.push_back(
          {p.vertex[static_cast<std::size_t>(k)], p.vertex[static_cast<std::size_t>((k + 1) % m)]});
    }
  }
  for (int level = 0; level < 4 && !edges.empty(); ++level) {
    std::vector<std::pair<int32_t, int32_t>> halves;
    for (const auto& [a, b] : edges) {
      if (a == b) continue;
      const int32_t s = mesh->vertex_surface[static_cast<std::size_t>(a)];
      const Vec3 mid = 0.5 * (mesh->vertices_m[static_cast<std::size_t>(a)] +
                              mesh->vertices_m[static_cast<std::size_t>(b)]);
      const int32_t m = find(s, mid);
      if (m < 0 || m == a || m == b || !seen.insert(m).second) continue;
      mesh->hanging.push_back({m, a, b});
      halves.push_back({a, m});
      halves.push_back({m, b});
    }
    edges = std::move(halves);
  }
}

}  // namespace relight::engine
