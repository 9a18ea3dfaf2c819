// relight_fuzz_request: request decoding and planning. The input is one
// serialized RelightRequest, planned by PlanRelight against a small fixed
// ServedScene (fuzz_support.h) and written out by RadiosityOutput and
// FinishRadiosity, as the Relight and Solve handlers do (with stand-in
// radiosity: no solve).
// Invariants: no crash or sanitizer report; errors are INVALID_ARGUMENT or
// NOT_FOUND with a message; an accepted plan has the right size and only
// finite, non-negative emission; the response has what the request asked for.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "server/service/relight_plan.h"
#include "tests/fuzz/fuzz_support.h"

namespace relight::fuzz {
namespace {

bool Valid(float v) { return v >= 0.0f && std::isfinite(v); }

void Run(const uint8_t* data, size_t size) {
  v1::RelightRequest request;
  if (!request.ParseFromArray(data, static_cast<int>(size))) return;
  const service::ServedScene& scene = FuzzServedScene();
  const std::size_t stride = 3 * static_cast<std::size_t>(scene.num_patches());
  StatusOr<service::RelightPlan> plan = service::PlanRelight(scene, nullptr, request);
  CheckError(plan.status(), "PlanRelight", StatusCode::kNotFound);
  if (!plan.ok()) return;
  v1::RelightResponse response;
  std::vector<float> scratch;
  const std::span<float> radiosity = service::RadiosityOutput(*plan, scene, &response, &scratch);
  if (radiosity.size() != stride) {
    Fail("radiosity output of " + std::to_string(radiosity.size()) + " values");
  }
  if (plan->path == service::RelightPlan::Path::kGroupResponses) {
    if (plan->group_scales.size() != scene.group_names.size())
      Fail("group scales of the wrong size");
    for (const engine::Rgb& k : plan->group_scales) {
      for (float v : k) {
        if (!Valid(v)) Fail("accepted group scale " + std::to_string(v));
      }
    }
    service::CombineGroupResponses(*plan, scene, radiosity);
  } else {
    if (plan->emission.size() != stride)
      Fail("dense plan of " + std::to_string(plan->emission.size()) + " values");
    for (float v : plan->emission) {
      if (!Valid(v)) Fail("accepted emission " + std::to_string(v));
    }
    std::copy(plan->emission.begin(), plan->emission.end(), radiosity.begin());
    // The stand-in scene has no factor to gather incident light with.
    plan->incident = false;
  }
  if (!service::FinishRadiosity(*plan, scene, radiosity, &response).ok()) Fail("finish failed");
  const std::size_t want = request.patch_subset().empty()
                               ? static_cast<std::size_t>(scene.num_patches())
                               : static_cast<std::size_t>(request.patch_subset_size());
  if (response.num_patches() != want)
    Fail("response has " + std::to_string(response.num_patches()) + " patches");
  const std::size_t values = request.encoding() == v1::FLOAT_LE_BYTES
                                 ? response.radiosity_le().size() / 4
                                 : static_cast<std::size_t>(response.radiosity_size());
  if (values != 3 * want) Fail("response has " + std::to_string(values) + " values");
  if (plan->incident) {
    if (static_cast<std::size_t>(response.incident_size()) != 3 * want ||
        static_cast<std::size_t>(response.incident_direct_size()) != 3 * want ||
        static_cast<std::size_t>(response.incident_lux_size()) != want ||
        static_cast<std::size_t>(response.incident_lux_direct_size()) != want) {
      Fail("incident arrays of the wrong size");
    }
  } else if (response.incident_size() != 0) {
    Fail("incident values nobody asked for");
  }
}

}  // namespace
}  // namespace relight::fuzz

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  relight::fuzz::QuietProtobuf();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  relight::fuzz::Run(data, size);
  return 0;
}
