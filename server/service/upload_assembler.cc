#include "server/service/upload_assembler.h"

#include <cmath>
#include <limits>

namespace relight::service {
namespace {

constexpr uint32_t kTriangleMarker = 0xFFFFFFFFu;
constexpr int kFaceValues = 5;
constexpr uint32_t kStoredSceneVersion = 1;
// Default patch size when the client names none: a quarter metre keeps a
// typical room in the low thousands of patches.
constexpr double kDefaultMaxEdgeM = 0.25;

engine::Rgb ToRgb(const v1::Rgb& c) { return {c.r(), c.g(), c.b()}; }

}  // namespace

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
  for (const v1::Surface& s : stored.surfaces()) {
    scene.surfaces.push_back({s.name(), ToRgb(s.reflectance()), ToRgb(s.emission()), s.emitter_group()});
  }
  scene.vertices_m.reserve(static_cast<std::size_t>(stored.vertices_size() / 3));
  for (int v = 0; v + 2 < stored.vertices_size(); v += 3) {
    scene.vertices_m.push_back({stored.vertices(v), stored.vertices(v + 1), stored.vertices(v + 2)});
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

Status UploadAssembler::OnMessage(const v1::UploadSceneRequest& message) {
  switch (message.kind_case()) {
    case v1::UploadSceneRequest::kHeader: return OnHeader(message.header());
    case v1::UploadSceneRequest::kChunk: return OnChunk(message.chunk());
    case v1::UploadSceneRequest::KIND_NOT_SET: break;
  }
  return InvalidArgumentError("upload message " + std::to_string(next_sequence_) +
                              " has neither header nor chunk");
}

Status UploadAssembler::OnHeader(const v1::SceneHeader& h) {
  if (has_header_) return InvalidArgumentError("second SceneHeader in one upload");
  has_header_ = true;
  const engine::SceneLimits& l = limits_.scene;
  if (h.num_vertices() > static_cast<uint64_t>(l.max_vertices)) {
    return ResourceExhaustedError("header declares " + std::to_string(h.num_vertices()) +
                                  " vertices, limit " + std::to_string(l.max_vertices));
  }
  if (h.num_faces() > static_cast<uint64_t>(l.max_faces)) {
    return ResourceExhaustedError("header declares " + std::to_string(h.num_faces()) +
                                  " faces, limit " + std::to_string(l.max_faces));
  }
  if (static_cast<uint64_t>(h.surfaces_size()) > static_cast<uint64_t>(l.max_surfaces)) {
    return ResourceExhaustedError("header has " + std::to_string(h.surfaces_size()) +
                                  " surfaces, limit " + std::to_string(l.max_surfaces));
  }
  if (h.total_bytes() > limits_.max_upload_bytes) {
    return ResourceExhaustedError("header declares " + std::to_string(h.total_bytes()) +
                                  " bytes, limit " + std::to_string(limits_.max_upload_bytes));
  }
  const uint64_t expected = 12 * h.num_vertices() + 4 * kFaceValues * h.num_faces();
  if (h.total_bytes() != expected) {
    return InvalidArgumentError("header declares " + std::to_string(h.total_bytes()) +
                                " bytes, but " + std::to_string(h.num_vertices()) + " vertices and " +
                                std::to_string(h.num_faces()) + " faces are " +
                                std::to_string(expected) + " bytes");
  }
  declared_vertices_ = h.num_vertices();
  declared_faces_ = h.num_faces();
  declared_bytes_ = h.total_bytes();
  stored_.set_format_version(kStoredSceneVersion);
  stored_.set_name(h.name());
  *stored_.mutable_meshing() = h.meshing();
  *stored_.mutable_quality() = h.quality();
  *stored_.mutable_surfaces() = h.surfaces();
  // Safe now: bounded by the limits above.
  stored_.mutable_vertices()->Reserve(static_cast<int>(3 * declared_vertices_));
  stored_.mutable_faces()->Reserve(static_cast<int>(kFaceValues * declared_faces_));
  UploadedScene probe;
  return ConvertOptions(h.meshing(), h.quality(), &probe);
}

Status UploadAssembler::OnChunk(const v1::SceneChunk& c) {
  const std::string where = "chunk " + std::to_string(c.sequence());
  if (!has_header_) return InvalidArgumentError(where + " arrived before the SceneHeader");
  if (c.sequence() != next_sequence_) {
    return InvalidArgumentError(where + " is out of order: expected sequence " +
                                std::to_string(next_sequence_));
  }
  ++next_sequence_;
  if (c.vertices_size() % 3 != 0) {
    return InvalidArgumentError(where + " has " + std::to_string(c.vertices_size()) +
                                " vertex floats, not a multiple of 3");
  }
  if (c.faces_size() % kFaceValues != 0) {
    return InvalidArgumentError(where + " has " + std::to_string(c.faces_size()) +
                                " face values, not a multiple of 5");
  }
  const uint64_t vertices = static_cast<uint64_t>(stored_.vertices_size() + c.vertices_size()) / 3;
  const uint64_t faces = static_cast<uint64_t>(stored_.faces_size() + c.faces_size()) / kFaceValues;
  if (vertices > declared_vertices_) {
    return InvalidArgumentError(where + " brings the vertex count to " + std::to_string(vertices) +
                                ", header declared " + std::to_string(declared_vertices_));
  }
  if (faces > declared_faces_) {
    return InvalidArgumentError(where + " brings the face count to " + std::to_string(faces) +
                                ", header declared " + std::to_string(declared_faces_));
  }
  received_bytes_ += 4 * static_cast<uint64_t>(c.vertices_size() + c.faces_size());
  stored_.mutable_vertices()->Add(c.vertices().begin(), c.vertices().end());
  stored_.mutable_faces()->Add(c.faces().begin(), c.faces().end());
  return OkStatus();
}

StatusOr<UploadedScene> UploadAssembler::Finish() {
  if (!has_header_) return InvalidArgumentError("upload ended without a SceneHeader");
  const uint64_t vertices = static_cast<uint64_t>(stored_.vertices_size()) / 3;
  const uint64_t faces = static_cast<uint64_t>(stored_.faces_size()) / kFaceValues;
  if (vertices != declared_vertices_ || faces != declared_faces_) {
    return InvalidArgumentError("upload ended with " + std::to_string(vertices) + " vertices and " +
                                std::to_string(faces) + " faces, header declared " +
                                std::to_string(declared_vertices_) + " and " +
                                std::to_string(declared_faces_));
  }
  if (received_bytes_ != declared_bytes_) {
    return InvalidArgumentError("upload sent " + std::to_string(received_bytes_) +
                                " bytes, header declared " + std::to_string(declared_bytes_));
  }
  return SceneFromStored(stored_, limits_);
}

}  // namespace relight::service
