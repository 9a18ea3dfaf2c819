#include "server/engine/content_hash.h"

#include <xxhash.h>

#include <bit>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>

namespace relight::engine {
namespace {

static_assert(std::endian::native == std::endian::little,
              "the canonical stream is little-endian; add byte swaps for big-endian hosts");

class Canonical {
 public:
  explicit Canonical(XXH3_state_t* state) : state_(state) {}
  template <typename T>
  void Put(T value) {
    static_assert(std::is_arithmetic_v<T>);
    (void)XXH3_128bits_update(state_, &value, sizeof(value));
  }
  void Put(const std::string& s) {
    Put(static_cast<uint64_t>(s.size()));
    (void)XXH3_128bits_update(state_, s.data(), s.size());
  }
  void Tag(const char* tag) { Put(std::string(tag)); }

 private:
  XXH3_state_t* state_;
};

}  // namespace

std::string ContentHash(const Scene& scene, const MeshOptions& mesh_options,
                        const FormFactorOptions& ff) {
  XXH3_state_t* state = XXH3_createState();
  (void)XXH3_128bits_reset(state);
  Canonical c(state);
  c.Tag("relight-content");
  c.Put(static_cast<int32_t>(kEngineFormatVersion));
  c.Tag("vertices");
  c.Put(static_cast<uint64_t>(scene.vertices_m.size()));
  for (const Vec3& v : scene.vertices_m) {
    c.Put(v.x);
    c.Put(v.y);
    c.Put(v.z);
  }
  c.Tag("faces");
  c.Put(static_cast<uint64_t>(scene.faces.size()));
  for (const Face& f : scene.faces) {
    c.Put(f.num_vertices);
    for (int k = 0; k < f.num_vertices; ++k) c.Put(f.vertex[static_cast<std::size_t>(k)]);
    c.Put(f.surface);
  }
  c.Tag("surfaces");
  c.Put(static_cast<uint64_t>(scene.surfaces.size()));
  for (const Surface& s : scene.surfaces) {
    c.Put(s.name);
    for (float r : s.reflectance) c.Put(r);
    for (float e : s.emission_w_m2) c.Put(e);
    c.Put(s.emitter_group);
  }
  c.Tag("mesh");
  c.Put(mesh_options.max_edge_m);
  c.Put(mesh_options.target_patches);
  c.Put(static_cast<uint8_t>(mesh_options.grade_contacts ? 1 : 0));
  c.Tag("form-factors");
  c.Put(ff.visibility_grid);
  c.Put(static_cast<uint8_t>(ff.refine_partial ? 1 : 0));
  c.Put(ff.near_points);
  c.Put(ff.near_ratio);
  c.Put(ff.far_ratio);
  const XXH128_hash_t h = XXH3_128bits_digest(state);
  XXH3_freeState(state);
  char hex[33];
  std::snprintf(hex, sizeof(hex), "%016llx%016llx", static_cast<unsigned long long>(h.high64),
                static_cast<unsigned long long>(h.low64));
  return hex;
}

}  // namespace relight::engine
