// Move-only RAII owners of an Embree 3 device and of a committed triangle
// scene built from a validated relight Scene or from a Mesh, for occlusion
// queries.
//
// Errors: the device registers an error callback once; Embree's errors
// (out of memory, invalid arguments, unsupported CPU) are recorded there and
// come back from the factories as a Status instead of being lost on stderr.
//
// Thread safety: construction and destruction are single-threaded. After
// EmbreeScene::Build returns, rtcOccluded* on scene() may be called from many
// threads at once (Embree's own guarantee for committed scenes).
// Ownership: EmbreeScene retains its device, so the EmbreeDevice object may
// be destroyed first.
#pragma once

#include <embree3/rtcore.h>

#include <memory>
#include <string>

#include "server/common/mutex.h"
#include "server/common/status.h"
#include "server/engine/mesher.h"
#include "server/engine/scene.h"

namespace relight::engine {

class EmbreeDevice {
 public:
  // Creates a device with `config` (Embree's config string, e.g. "threads=2";
  // empty: Embree's defaults). INTERNAL with Embree's message if creation
  // fails (e.g. the CPU lacks SSE2).
  static StatusOr<EmbreeDevice> Create(const std::string& config = "");

  EmbreeDevice(EmbreeDevice&& other) noexcept;
  EmbreeDevice& operator=(EmbreeDevice&& other) noexcept;
  EmbreeDevice(const EmbreeDevice&) = delete;
  EmbreeDevice& operator=(const EmbreeDevice&) = delete;
  ~EmbreeDevice();

  RTCDevice get() const { return device_; }

  // OK if no Embree error happened since the last call; otherwise the first
  // one as a Status (RESOURCE_EXHAUSTED for out-of-memory, INTERNAL for the
  // rest), and the record is cleared. Thread-safe.
  Status TakeError() const;

 private:
  struct ErrorState {
    Mutex mu;
    RTCError code GUARDED_BY(mu) = RTC_ERROR_NONE;
    std::string message GUARDED_BY(mu);
  };
  static void OnError(void* user, RTCError code, const char* message);
  EmbreeDevice(RTCDevice device, std::unique_ptr<ErrorState> errors);

  RTCDevice device_ = nullptr;
  // Heap-allocated so its address (Embree's user pointer) survives moves.
  std::unique_ptr<ErrorState> errors_;
};

class EmbreeScene {
 public:
  // Builds and commits one triangle geometry holding every face of `scene`
  // (quads split along the diagonal 0-2), in float coordinates. Triangle t's
  // primitive id maps back to face face_of_triangle(t).
  // REQUIRES: ValidateScene(scene) is OK.
  // On failure returns the device's error (see EmbreeDevice::TakeError).
  static StatusOr<EmbreeScene> Build(const EmbreeDevice& device, const Scene& scene);
  // Builds and commits one triangle geometry holding every patch of `mesh`:
  // two triangles per quad patch (split along the diagonal 0-2), one per
  // triangular patch, in patch order, on the vertex map's shared vertices (so
  // the patches of a surface stay watertight). Triangle ids therefore map to
  // patches as for Build on faces. This is what a served scene, which keeps
  // only its Mesh, traces against.
  // REQUIRES: mesh came from MeshScene. INVALID_ARGUMENT when a patch has
  // other than 3 or 4 corners or names a vertex outside mesh.vertices_m;
  // otherwise errors as Build.
  static StatusOr<EmbreeScene> BuildFromMesh(const EmbreeDevice& device, const Mesh& mesh);

  EmbreeScene(EmbreeScene&& other) noexcept;
  EmbreeScene& operator=(EmbreeScene&& other) noexcept;
  EmbreeScene(const EmbreeScene&) = delete;
  EmbreeScene& operator=(const EmbreeScene&) = delete;
  ~EmbreeScene();

  RTCScene get() const { return scene_; }

 private:
  EmbreeScene(RTCDevice device, RTCScene scene) : device_(device), scene_(scene) {}
  template <typename Fill>
  static StatusOr<EmbreeScene> BuildTriangles(const EmbreeDevice& device, std::size_t num_vertices,
                                              std::size_t num_triangles, Fill&& fill);
  void Reset();

  RTCDevice device_ = nullptr;  // retained
  RTCScene scene_ = nullptr;
};

}  // namespace relight::engine
