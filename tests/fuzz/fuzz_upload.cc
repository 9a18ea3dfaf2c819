// relight_fuzz_upload: upload decoding and validation. The input is a
// sequence of length-prefixed UploadSceneRequest messages (fuzz_support.h)
// fed to UploadAssembler as the UploadScene handler does, then Finish and,
// for an accepted scene, the mesher (what SceneManager::Submit runs before
// storing). Invariants: no crash or sanitizer report; every error is
// INVALID_ARGUMENT or RESOURCE_EXHAUSTED with a message; an accepted scene
// passes ValidateScene and meshes into finite patches within the limits.
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "server/engine/mesher.h"
#include "tests/fuzz/fuzz_support.h"

namespace relight::fuzz {
namespace {

void Run(std::string_view input) {
  const service::UploadLimits limits = FuzzLimits();
  service::UploadAssembler assembler(limits);
  for (std::string_view record : SplitRecords(input)) {
    v1::UploadSceneRequest message;
    // gRPC would refuse an undecodable message before the handler sees it.
    if (!message.ParseFromArray(record.data(), static_cast<int>(record.size()))) return;
    const Status s = assembler.OnMessage(message);
    CheckError(s, "OnMessage", StatusCode::kResourceExhausted);
    if (!s.ok()) return;  // the handler finishes the call at the first error
  }
  StatusOr<service::UploadedScene> up = assembler.Finish();
  CheckError(up.status(), "Finish", StatusCode::kResourceExhausted);
  if (!up.ok()) return;
  if (Status v = engine::ValidateScene(up->scene, limits.scene); !v.ok()) {
    Fail("accepted scene fails validation: " + v.ToString());
  }
  StatusOr<engine::Mesh> mesh = engine::MeshScene(up->scene, up->mesh_options, limits.scene);
  CheckError(mesh.status(), "MeshScene", StatusCode::kResourceExhausted);
  if (!mesh.ok()) return;
  if (mesh->num_patches() > limits.scene.max_patches) Fail("mesh above max_patches");
  for (const engine::Patch& p : mesh->patches) {
    if (!(p.area_m2 > 0) || !std::isfinite(p.area_m2) || !IsFinite(p.normal) ||
        !IsFinite(p.centroid_m)) {
      Fail("mesh has a degenerate or non-finite patch of face " + std::to_string(p.face));
    }
  }
}

}  // namespace
}  // namespace relight::fuzz

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  relight::fuzz::QuietProtobuf();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  relight::fuzz::Run(std::string_view(reinterpret_cast<const char*>(data), size));
  return 0;
}
