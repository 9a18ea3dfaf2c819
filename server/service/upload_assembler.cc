#include "server/service/upload_assembler.h"

namespace relight::service {
namespace {

constexpr int kFaceValues = 5;  // values per face in a SceneChunk

}  // namespace

Status UploadAssembler::OnMessage(const v1::UploadSceneRequest& message) {
  switch (message.kind_case()) {
    case v1::UploadSceneRequest::kHeader:
      return OnHeader(message.header());
    case v1::UploadSceneRequest::kChunk:
      return OnChunk(message.chunk());
    case v1::UploadSceneRequest::KIND_NOT_SET:
      break;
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
                                " bytes, but " + std::to_string(h.num_vertices()) +
                                " vertices and " + std::to_string(h.num_faces()) + " faces are " +
                                std::to_string(expected) + " bytes");
  }
  declared_vertices_ = h.num_vertices();
  declared_faces_ = h.num_faces();
  declared_bytes_ = h.total_bytes();
  stored_.set_format_version(record::kStoredSceneVersion);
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
