// UploadAssembler: turns the UploadScene message stream (one SceneHeader,
// then SceneChunks) into a validated engine::Scene and its options.
//
// Every limit is checked against the header's declared counts before any
// buffer is reserved, and against what actually arrives as it arrives, so a
// client that declares or sends too much is stopped without the server
// allocating for it. Errors name the message and the element:
//   INVALID_ARGUMENT: a chunk before the header, a second header, a sequence
//     gap or repeat, a chunk whose arrays are not whole vertices/faces, more
//     data than declared, fewer at the end, declared bytes that do not match
//     the counts or what was sent, bad options, and every problem
//     engine::ValidateScene finds (all of them, naming face/vertex/surface);
//   RESOURCE_EXHAUSTED: declared counts or bytes above the limits.
// Not thread-safe: one assembler per upload stream.
#pragma once

#include <cstdint>
#include <string>

#include "relight/internal/stored.pb.h"
#include "relight/v1/relight.pb.h"
#include "server/common/status.h"
#include "server/record/conversions.h"

namespace relight::service {

// The scene types and conversions live with the record codec (one place for
// every v1 <-> engine conversion); these names keep the service's spelling.
using record::ConvertOptions;
using record::SceneFromStored;
using record::UploadedScene;
using record::UploadLimits;

class UploadAssembler {
 public:
  explicit UploadAssembler(const UploadLimits& limits) : limits_(limits) {}

  Status OnMessage(const v1::UploadSceneRequest& message);
  // After the last message: checks completeness, validates the scene.
  StatusOr<UploadedScene> Finish();

  bool has_header() const { return has_header_; }

 private:
  Status OnHeader(const v1::SceneHeader& header);
  Status OnChunk(const v1::SceneChunk& chunk);

  const UploadLimits limits_;
  bool has_header_ = false;
  uint64_t next_sequence_ = 0;
  uint64_t received_bytes_ = 0;
  internal::StoredScene stored_;
  uint64_t declared_vertices_ = 0, declared_faces_ = 0, declared_bytes_ = 0;
};

}  // namespace relight::service
