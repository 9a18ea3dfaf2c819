#include "server/engine/embree_scene.h"

#include <string>
#include <utility>

namespace relight::engine {

void EmbreeDevice::OnError(void* user, RTCError code, const char* message) {
  auto* state = static_cast<ErrorState*>(user);
  MutexLock lock(&state->mu);
  if (state->code != RTC_ERROR_NONE) return;  // keep the first: later ones are usually fallout
  state->code = code;
  state->message = message != nullptr ? message : "";
}

EmbreeDevice::EmbreeDevice(RTCDevice device, std::unique_ptr<ErrorState> errors)
    : device_(device), errors_(std::move(errors)) {}

StatusOr<EmbreeDevice> EmbreeDevice::Create(const std::string& config) {
  RTCDevice device = rtcNewDevice(config.empty() ? nullptr : config.c_str());
  if (device == nullptr) {
    return InternalError("embree: rtcNewDevice failed (error " +
                         std::to_string(static_cast<int>(rtcGetDeviceError(nullptr))) + ")");
  }
  auto errors = std::make_unique<ErrorState>();
  rtcSetDeviceErrorFunction(device, &EmbreeDevice::OnError, errors.get());
  return EmbreeDevice(device, std::move(errors));
}

EmbreeDevice::EmbreeDevice(EmbreeDevice&& other) noexcept
    : device_(std::exchange(other.device_, nullptr)), errors_(std::move(other.errors_)) {}

EmbreeDevice& EmbreeDevice::operator=(EmbreeDevice&& other) noexcept {
  if (this != &other) {
    if (device_ != nullptr) rtcReleaseDevice(device_);
    device_ = std::exchange(other.device_, nullptr);
    errors_ = std::move(other.errors_);
  }
  return *this;
}

EmbreeDevice::~EmbreeDevice() {
  if (device_ != nullptr) {
    // Scenes may still retain the device; they must not call into a dead
    // error state, so unhook the callback before releasing our reference.
    rtcSetDeviceErrorFunction(device_, nullptr, nullptr);
    rtcReleaseDevice(device_);
  }
}

Status EmbreeDevice::TakeError() const {
  if (errors_ == nullptr) return InternalError("embree: moved-from device");
  MutexLock lock(&errors_->mu);
  const RTCError code = std::exchange(errors_->code, RTC_ERROR_NONE);
  if (code == RTC_ERROR_NONE) return OkStatus();
  const std::string msg = "embree error " + std::to_string(static_cast<int>(code)) + ": " +
                          std::exchange(errors_->message, std::string());
  return code == RTC_ERROR_OUT_OF_MEMORY ? ResourceExhaustedError(msg) : InternalError(msg);
}

// Builds and commits one triangle geometry of `num_vertices` vertices and
// `num_triangles` triangles; fill(vb, ib) writes the float3 vertices and the
// uint3 indices into Embree's buffers.
template <typename Fill>
StatusOr<EmbreeScene> EmbreeScene::BuildTriangles(const EmbreeDevice& device,
                                                  std::size_t num_vertices,
                                                  std::size_t num_triangles, Fill&& fill) {
  RELIGHT_RETURN_IF_ERROR(device.TakeError());
  RTCDevice dev = device.get();
  RTCScene rs = rtcNewScene(dev);
  if (rs == nullptr) {
    Status s = device.TakeError();
    return s.ok() ? InternalError("embree: rtcNewScene failed") : s;
  }
  rtcRetainDevice(dev);
  EmbreeScene owner(dev, rs);  // releases on every early return below
  // Robust: rays between sample points graze shared edges (adjacent patches
  // of a box corner); the robust mode avoids leaking through those edges.
  rtcSetSceneFlags(rs, RTC_SCENE_FLAG_ROBUST);
  rtcSetSceneBuildQuality(rs, RTC_BUILD_QUALITY_HIGH);

  RTCGeometry geom = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
  if (geom == nullptr) {
    Status s = device.TakeError();
    return s.ok() ? InternalError("embree: rtcNewGeometry failed") : s;
  }
  auto* vb = static_cast<float*>(rtcSetNewGeometryBuffer(
      geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), num_vertices));
  auto* ib = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
      geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), num_triangles));
  if (vb == nullptr || ib == nullptr) {
    rtcReleaseGeometry(geom);
    Status s = device.TakeError();
    return s.ok() ? ResourceExhaustedError("embree: cannot allocate geometry buffers") : s;
  }
  fill(vb, ib);
  rtcCommitGeometry(geom);
  rtcAttachGeometry(rs, geom);
  rtcReleaseGeometry(geom);  // the scene holds it now
  rtcCommitScene(rs);
  RELIGHT_RETURN_IF_ERROR(device.TakeError());
  return owner;
}

StatusOr<EmbreeScene> EmbreeScene::Build(const EmbreeDevice& device, const Scene& scene) {
  std::size_t num_triangles = 0;
  for (const Face& f : scene.faces) num_triangles += f.num_vertices == 4 ? 2 : 1;
  return BuildTriangles(device, scene.vertices_m.size(), num_triangles,
                        [&](float* vb, unsigned* ib) {
                          for (std::size_t v = 0; v < scene.vertices_m.size(); ++v) {
                            vb[3 * v + 0] = static_cast<float>(scene.vertices_m[v].x);
                            vb[3 * v + 1] = static_cast<float>(scene.vertices_m[v].y);
                            vb[3 * v + 2] = static_cast<float>(scene.vertices_m[v].z);
                          }
                          std::size_t t = 0;
                          for (const Face& f : scene.faces) {
                            auto id = [&](int k) {
                              return static_cast<unsigned>(f.vertex[static_cast<std::size_t>(k)]);
                            };
                            ib[3 * t + 0] = id(0);
                            ib[3 * t + 1] = id(1);
                            ib[3 * t + 2] = id(2);
                            ++t;
                            if (f.num_vertices == 4) {
                              ib[3 * t + 0] = id(0);
                              ib[3 * t + 1] = id(2);
                              ib[3 * t + 2] = id(3);
                              ++t;
                            }
                          }
                        });
}

StatusOr<EmbreeScene> EmbreeScene::BuildFromMesh(const EmbreeDevice& device, const Mesh& mesh) {
  const std::size_t num_vertices = mesh.vertices_m.size();
  std::size_t num_triangles = 0;
  for (std::size_t i = 0; i < mesh.patches.size(); ++i) {
    const Patch& p = mesh.patches[i];
    if (p.num_corners != 3 && p.num_corners != 4) {
      return InvalidArgumentError("embree: patch " + std::to_string(i) + " has " +
                                  std::to_string(p.num_corners) + " corners");
    }
    for (int k = 0; k < p.num_corners; ++k) {
      const int32_t v = p.vertex[static_cast<std::size_t>(k)];
      if (v < 0 || static_cast<std::size_t>(v) >= num_vertices) {
        return InvalidArgumentError("embree: patch " + std::to_string(i) + " corner " +
                                    std::to_string(k) + ": vertex " + std::to_string(v) +
                                    " is not in the mesh's " + std::to_string(num_vertices) +
                                    " vertices");
      }
    }
    num_triangles += p.num_corners == 4 ? 2 : 1;
  }
  return BuildTriangles(device, num_vertices, num_triangles, [&](float* vb, unsigned* ib) {
    // The vertex map's shared corners: neighbouring patches of a surface then
    // share bit-identical edges, which Embree's robust mode keeps watertight.
    for (std::size_t v = 0; v < num_vertices; ++v) {
      vb[3 * v + 0] = static_cast<float>(mesh.vertices_m[v].x);
      vb[3 * v + 1] = static_cast<float>(mesh.vertices_m[v].y);
      vb[3 * v + 2] = static_cast<float>(mesh.vertices_m[v].z);
    }
    std::size_t t = 0;
    for (const Patch& p : mesh.patches) {
      auto id = [&](int k) { return static_cast<unsigned>(p.vertex[static_cast<std::size_t>(k)]); };
      ib[3 * t + 0] = id(0);
      ib[3 * t + 1] = id(1);
      ib[3 * t + 2] = id(2);
      ++t;
      if (p.num_corners == 4) {
        ib[3 * t + 0] = id(0);
        ib[3 * t + 1] = id(2);
        ib[3 * t + 2] = id(3);
        ++t;
      }
    }
  });
}

void EmbreeScene::Reset() {
  if (scene_ != nullptr) rtcReleaseScene(scene_);
  if (device_ != nullptr) rtcReleaseDevice(device_);
  scene_ = nullptr;
  device_ = nullptr;
}

EmbreeScene::EmbreeScene(EmbreeScene&& other) noexcept
    : device_(std::exchange(other.device_, nullptr)),
      scene_(std::exchange(other.scene_, nullptr)) {}

EmbreeScene& EmbreeScene::operator=(EmbreeScene&& other) noexcept {
  if (this != &other) {
    Reset();
    device_ = std::exchange(other.device_, nullptr);
    scene_ = std::exchange(other.scene_, nullptr);
  }
  return *this;
}

EmbreeScene::~EmbreeScene() { Reset(); }

}  // namespace relight::engine
