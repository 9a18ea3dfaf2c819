#include "server/service/served_scene.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <map>

namespace relight::service {
namespace {

constexpr uint32_t kStoredMeshVersion = 1;

}  // namespace

std::size_t ServedScene::resident_bytes() const {
  std::size_t bytes = 0;
  if (system) {
    for (int k = 0; k < system->report().num_factors; ++k) bytes += system->factor_bytes(k);
  }
  for (const auto& r : group_responses) bytes += r.size() * sizeof(float);
  bytes += mesh.patches.size() * sizeof(engine::Patch) + own_emission.size() * sizeof(float);
  return bytes;
}


void DeriveEmitters(ServedScene* s) {
  std::map<std::string, int> groups;
  for (const engine::Surface& surf : s->surfaces) {
    if (!surf.emitter_group.empty()) groups.emplace(surf.emitter_group, 0);
  }
  s->group_names.clear();
  for (auto& [name, index] : groups) {
    index = static_cast<int>(s->group_names.size());
    s->group_names.push_back(name);
  }
  s->surface_group.assign(s->surfaces.size(), -1);
  for (std::size_t i = 0; i < s->surfaces.size(); ++i) {
    const std::string& g = s->surfaces[i].emitter_group;
    if (!g.empty()) s->surface_group[i] = groups.at(g);
  }
  const int n = s->num_patches();
  s->own_emission.assign(static_cast<std::size_t>(n) * 3, 0.0f);
  for (int p = 0; p < n; ++p) {
    const engine::Rgb& e = s->surfaces[static_cast<std::size_t>(s->mesh.patches[static_cast<std::size_t>(p)].surface)].emission_w_m2;
    std::copy(e.begin(), e.end(), s->own_emission.begin() + 3 * p);
  }
}

std::vector<float> GroupEmissions(const ServedScene& s) {
  const std::size_t stride = s.own_emission.size();
  std::vector<float> out(stride * s.group_names.size(), 0.0f);
  for (int p = 0; p < s.num_patches(); ++p) {
    const int g = s.surface_group[static_cast<std::size_t>(s.mesh.patches[static_cast<std::size_t>(p)].surface)];
    if (g < 0) continue;
    for (int c = 0; c < 3; ++c) {
      out[static_cast<std::size_t>(g) * stride + 3 * static_cast<std::size_t>(p) + c] =
          s.own_emission[3 * static_cast<std::size_t>(p) + c];
    }
  }
  return out;
}

internal::StoredMesh MeshToStored(const engine::Mesh& mesh) {
  internal::StoredMesh m;
  m.set_format_version(kStoredMeshVersion);
  for (const engine::Patch& p : mesh.patches) {
    m.add_surface(p.surface);
    m.add_face(p.face);
    m.add_area_m2(p.area_m2);
    for (double v : {p.centroid_m.x, p.centroid_m.y, p.centroid_m.z}) m.add_centroid_m(v);
    for (double v : {p.normal.x, p.normal.y, p.normal.z}) m.add_normal(v);
    for (const Vec3& c : p.corners_m) {
      for (double v : {c.x, c.y, c.z}) m.add_corners_m(v);
    }
    m.add_num_corners(p.num_corners);
    for (int32_t v : p.vertex) m.add_vertex(v);
  }
  for (const Vec3& v : mesh.vertices_m) {
    for (double x : {v.x, v.y, v.z}) m.add_vertices_m(x);
  }
  for (int32_t s : mesh.vertex_surface) m.add_vertex_surface(s);
  return m;
}

StatusOr<engine::Mesh> MeshFromStored(const internal::StoredMesh& m, int num_surfaces) {
  if (m.format_version() != kStoredMeshVersion) {
    return DataLossError("stored mesh format version " + std::to_string(m.format_version()));
  }
  const int n = m.surface_size();
  const int nv = m.vertex_surface_size();
  if (m.face_size() != n || m.area_m2_size() != n || m.centroid_m_size() != 3 * n ||
      m.normal_size() != 3 * n || m.corners_m_size() != 12 * n || m.num_corners_size() != n ||
      m.vertex_size() != 4 * n || m.vertices_m_size() != 3 * nv) {
    return DataLossError("stored mesh arrays disagree on the patch count " + std::to_string(n));
  }
  engine::Mesh mesh;
  mesh.patches.resize(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    engine::Patch& p = mesh.patches[static_cast<std::size_t>(i)];
    p.surface = m.surface(i);
    p.face = m.face(i);
    p.area_m2 = m.area_m2(i);
    p.centroid_m = {m.centroid_m(3 * i), m.centroid_m(3 * i + 1), m.centroid_m(3 * i + 2)};
    p.normal = {m.normal(3 * i), m.normal(3 * i + 1), m.normal(3 * i + 2)};
    for (int c = 0; c < 4; ++c) {
      p.corners_m[static_cast<std::size_t>(c)] = {m.corners_m(12 * i + 3 * c), m.corners_m(12 * i + 3 * c + 1),
                                                  m.corners_m(12 * i + 3 * c + 2)};
      p.vertex[static_cast<std::size_t>(c)] = m.vertex(4 * i + c);
      if (p.vertex[static_cast<std::size_t>(c)] < 0 || p.vertex[static_cast<std::size_t>(c)] >= nv) {
        return DataLossError("stored mesh patch " + std::to_string(i) + " has vertex index out of range");
      }
    }
    p.num_corners = m.num_corners(i);
    if (p.surface < 0 || p.surface >= num_surfaces) {
      return DataLossError("stored mesh patch " + std::to_string(i) + " has surface " +
                           std::to_string(p.surface) + " of " + std::to_string(num_surfaces));
    }
  }
  mesh.vertices_m.resize(static_cast<std::size_t>(nv));
  for (int v = 0; v < nv; ++v) {
    mesh.vertices_m[static_cast<std::size_t>(v)] = {m.vertices_m(3 * v), m.vertices_m(3 * v + 1), m.vertices_m(3 * v + 2)};
  }
  mesh.vertex_surface.assign(m.vertex_surface().begin(), m.vertex_surface().end());
  return mesh;
}

v1::PatchChunk MakePatchChunk(const ServedScene& s, int first, int count) {
  v1::PatchChunk chunk;
  chunk.set_first_patch(static_cast<uint32_t>(first));
  chunk.set_count(static_cast<uint32_t>(count));
  chunk.set_total_patches(static_cast<uint32_t>(s.num_patches()));
  for (int i = first; i < first + count; ++i) {
    const engine::Patch& p = s.mesh.patches[static_cast<std::size_t>(i)];
    for (const Vec3& c : p.corners_m) {
      chunk.add_corners(static_cast<float>(c.x));
      chunk.add_corners(static_cast<float>(c.y));
      chunk.add_corners(static_cast<float>(c.z));
    }
    for (double v : {p.normal.x, p.normal.y, p.normal.z}) chunk.add_normals(static_cast<float>(v));
    for (double v : {p.centroid_m.x, p.centroid_m.y, p.centroid_m.z}) chunk.add_centroids(static_cast<float>(v));
    chunk.add_areas_m2(static_cast<float>(p.area_m2));
    chunk.add_surface_ids(static_cast<uint32_t>(p.surface));
  }
  if (first == 0) {
    for (const Vec3& v : s.mesh.vertices_m) {
      for (double x : {v.x, v.y, v.z}) chunk.add_vertex_positions(static_cast<float>(x));
    }
    for (const engine::Patch& p : s.mesh.patches) {
      for (int32_t v : p.vertex) chunk.add_patch_vertices(static_cast<uint32_t>(v));
    }
    for (const engine::Surface& surf : s.surfaces) chunk.add_surface_names(surf.name);
  }
  return chunk;
}

}  // namespace relight::service
