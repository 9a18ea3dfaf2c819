// Pieces shared by the fuzz targets, their corpus replay and the seed
// generator (docs/robustness.md, "Fuzzing").
//
// Input format of relight_fuzz_upload: a sequence of records, each a 2-byte
// little-endian length and that many bytes of a serialized
// UploadSceneRequest; a last record shorter than its length takes what is
// left. relight_fuzz_request: the whole input is one serialized
// RelightRequest.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "relight/v1/relight.pb.h"
#include "server/common/status.h"
#include "server/service/served_scene.h"
#include "server/service/upload_assembler.h"

namespace relight::fuzz {

// Limits small enough that the fuzzer never spends its time reserving or
// meshing for a legitimately large declared scene.
service::UploadLimits FuzzLimits();

// The unit box (six quads, two emitter groups) as upload messages, one
// chunk, meshed with `max_edge_m`.
std::vector<v1::UploadSceneRequest> BoxUpload(float max_edge_m);

// The records of a relight_fuzz_upload input, and back.
std::string FrameRecords(const std::vector<std::string>& records);
std::vector<std::string_view> SplitRecords(std::string_view input);

// The box meshed at 0.5 m (24 patches) with stand-in group responses: what
// PlanRelight and FinishRadiosity need, without a factorization. Built once.
const service::ServedScene& FuzzServedScene();

// Drops protobuf's log lines (invalid UTF-8 in a string field is logged on
// every such parse), which would drown the fuzzer's output.
void QuietProtobuf();

// Aborts with the message: a fuzz invariant does not hold.
[[noreturn]] void Fail(const std::string& what);

// The error invariant of both targets: `s` is OK, or INVALID_ARGUMENT or
// `also_allowed`, with a message; otherwise Fail, naming `where`.
void CheckError(const Status& s, const char* where, StatusCode also_allowed);

}  // namespace relight::fuzz
