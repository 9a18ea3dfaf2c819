#include "server/record/conversions.h"

#include <cmath>
#include <limits>

namespace relight::record {
namespace {

constexpr uint32_t kTriangleMarker = 0xFFFFFFFFu;
constexpr int kFaceValues = 5;
constexpr uint32_t kStoredMeshVersion = 1;
// Default patch size when the client names none: a quarter metre keeps a
// typical room in the low thousands of patches.
constexpr double kDefaultMaxEdgeM = 0.25;

engine::Rgb ToRgb(const v1::Rgb& c) { return {c.r(), c.g(), c.b()}; }

}  // namespace

engine::Surface SurfaceFromV1(const v1::Surface& s) {
  return {s.name(), ToRgb(s.reflectance()), ToRgb(s.emission()), s.emitter_group()};
}

Status ConvertOptions(const v1::MeshingOptions& meshing, const v1::QualityOptions& quality,
                      UploadedScene* out) {
  switch (meshing.target_case()) {
    case v1::MeshingOptions::kMaxEdgeM:
      if (!(meshing.max_edge_m() > 0) || !std::isfinite(meshing.max_edge_m())) {
        return InvalidArgumentError("meshing.max_edge_m = " + std::to_string(meshing.max_edge_m()) +
                                    " must be positive and finite");
      }
      out->mesh_options.max_edge_m = meshing.max_edge_m();
      break;
    case v1::MeshingOptions::kTargetPatches:
      if (meshing.target_patches() == 0) {
        return InvalidArgumentError("meshing.target_patches must be positive");
      }
      out->mesh_options.target_patches = meshing.target_patches();
      break;
    case v1::MeshingOptions::TARGET_NOT_SET:
      out->mesh_options.max_edge_m = kDefaultMaxEdgeM;
      break;
  }
  if (quality.visibility_grid() > 16) {
    return InvalidArgumentError("quality.visibility_grid = " +
                                std::to_string(quality.visibility_grid()) + " is not in 1..16");
  }
  if (quality.near_points() > 8) {
    return InvalidArgumentError("quality.near_points = " + std::to_string(quality.near_points()) +
                                " is not in 1..8");
  }
  if (quality.visibility_grid() > 0) {
    out->form_factor_options.visibility_grid = static_cast<int>(quality.visibility_grid());
  }
  if (quality.near_points() > 0) {
    out->form_factor_options.near_points = static_cast<int>(quality.near_points());
  }
  out->solver_options.scalar =
      quality.double_precision() ? engine::Scalar::kDouble : engine::Scalar::kFloat;
  return OkStatus();
}

StatusOr<UploadedScene> SceneFromStored(const internal::StoredScene& stored,
                                        const UploadLimits& limits) {
  if (stored.format_version() != kStoredSceneVersion) {
    return DataLossError("stored scene format version " + std::to_string(stored.format_version()) +
                         " is not " + std::to_string(kStoredSceneVersion));
  }
  UploadedScene out;
  out.name = stored.name();
  RELIGHT_RETURN_IF_ERROR(ConvertOptions(stored.meshing(), stored.quality(), &out));
  engine::Scene& scene = out.scene;
  if (stored.vertices_size() % 3 != 0 || stored.faces_size() % kFaceValues != 0) {
    return InvalidArgumentError("scene arrays are not whole vertices and faces");
  }
  for (const v1::Surface& s : stored.surfaces()) scene.surfaces.push_back(SurfaceFromV1(s));
  scene.vertices_m.reserve(static_cast<std::size_t>(stored.vertices_size() / 3));
  for (int v = 0; v + 2 < stored.vertices_size(); v += 3) {
    scene.vertices_m.push_back(
        {stored.vertices(v), stored.vertices(v + 1), stored.vertices(v + 2)});
  }
  scene.faces.reserve(static_cast<std::size_t>(stored.faces_size() / kFaceValues));
  constexpr uint32_t kMaxIndex = static_cast<uint32_t>(std::numeric_limits<int32_t>::max());
  for (int f = 0; f + kFaceValues - 1 < stored.faces_size(); f += kFaceValues) {
    const int face = f / kFaceValues;
    engine::Face out_face;
    const uint32_t surface = stored.faces(f);
    if (surface > kMaxIndex) {
      return InvalidArgumentError("face " + std::to_string(face) + ": surface index " +
                                  std::to_string(surface) + " out of range");
    }
    out_face.surface = static_cast<int32_t>(surface);
    const bool triangle = stored.faces(f + 4) == kTriangleMarker;
    out_face.num_vertices = triangle ? 3 : 4;
    for (int k = 0; k < out_face.num_vertices; ++k) {
      const uint32_t v = stored.faces(f + 1 + k);
      if (v > kMaxIndex) {
        return InvalidArgumentError("face " + std::to_string(face) + ": vertex index " +
                                    std::to_string(v) + " out of range (" +
                                    std::to_string(scene.vertices_m.size()) + " vertices)");
      }
      out_face.vertex[static_cast<std::size_t>(k)] = static_cast<int32_t>(v);
    }
    scene.faces.push_back(out_face);
  }
  RELIGHT_RETURN_IF_ERROR(engine::ValidateScene(scene, limits.scene));
  out.stored = stored;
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
      p.corners_m[static_cast<std::size_t>(c)] = {m.corners_m(12 * i + 3 * c),
                                                  m.corners_m(12 * i + 3 * c + 1),
                                                  m.corners_m(12 * i + 3 * c + 2)};
      p.vertex[static_cast<std::size_t>(c)] = m.vertex(4 * i + c);
      if (p.vertex[static_cast<std::size_t>(c)] < 0 ||
          p.vertex[static_cast<std::size_t>(c)] >= nv) {
        return DataLossError("stored mesh patch " + std::to_string(i) +
                             " has vertex index out of range");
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
    mesh.vertices_m[static_cast<std::size_t>(v)] = {m.vertices_m(3 * v), m.vertices_m(3 * v + 1),
                                                    m.vertices_m(3 * v + 2)};
  }
  mesh.vertex_surface.assign(m.vertex_surface().begin(), m.vertex_surface().end());
  engine::FindHangingVertices(&mesh);
  return mesh;
}

}  // namespace relight::record
