// Scenes, requests and answer snapshots shared by the fault tests.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "client/client.h"
#include "server/common/status.h"

namespace relight::faults {

// The service tests' closed box (tests/service/service_fixture.h: coloured
// walls, so three channel factors; groups "ceiling" and "front") meshed at
// `max_edge_m`: 6 / max_edge_m^2 patches.
client::SceneData Box();
client::UploadOptions BoxOptions(double max_edge_m, const std::string& name = "box");

// A few requests that cover both solve paths: a dense emission (batched
// triangular solve), a sparse one, and an emitter-group one (group fast path).
std::vector<v1::RelightRequest> ProbeRequests(const std::string& scene_id, int num_patches);

// The radiosity each request gets (unary Solve); the first error otherwise.
StatusOr<std::vector<std::vector<float>>> Answers(client::Client& client,
                                                  const std::vector<v1::RelightRequest>& requests);

// Uploads and waits until READY; the scene id.
StatusOr<std::string> UploadReady(client::Client& client, const client::SceneData& scene,
                                  const client::UploadOptions& options);

}  // namespace relight::faults
