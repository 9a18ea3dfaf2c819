// ServedScene: everything the service needs to answer relight requests for
// one READY scene (the requests themselves are planned in relight_plan.h).
//
// A ServedScene is immutable once built and shared (shared_ptr<const>) by
// every request that uses it; eviction from memory only drops the registry's
// reference, so a request in flight keeps its scene alive.
//
// Emitter groups: at factor time the response of each group (the radiosity
// when that group emits its surfaces' own emission and nothing else does) is
// computed in one multi-right-hand-side solve. A request that only sets group
// scales is then answered by B = sum_g scale_g * R_g, O(n * groups), without
// touching the factor (exact by linearity of B in E).
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "relight/v1/relight.pb.h"
#include "server/common/status.h"
#include "server/engine/mesher.h"
#include "server/engine/radiosity_system.h"
#include "server/engine/scene.h"
#include "server/record/record_codec.h"

namespace relight::service {

struct ServedScene {
  std::string id;
  std::string name;
  std::shared_ptr<const engine::RadiositySystem> system;
  engine::Mesh mesh;
  std::vector<engine::Surface> surfaces;
  std::vector<std::string> group_names;             // sorted, unique
  std::vector<int> surface_group;                   // per surface: index into group_names, or -1
  std::vector<std::vector<float>> group_responses;  // per group: n x 3 radiosity
  std::vector<float> own_emission;                  // n x 3: each patch's surface emission
  std::vector<double> patch_area;                   // n: m^2 (the system's input)
  std::vector<engine::Rgb> patch_rho;               // n: reflectance (the system's input)
  // Per group: the illuminance its response puts on every patch (n x 3,
  // lux; RadiositySystem::IncidentFromPatches of the group's emission and
  // response), so a group relight answers incident light by combination.
  std::vector<std::vector<float>> group_incident;
  // The energy balance of the scene's own emission (every emitting surface
  // at its emission, no luminaires): power absorbed over power emitted per
  // channel (engine::AbsorbedOverEmitted). 1 in a closed scene whose form
  // factors lose nothing; below 1 by what escapes an open one. Unset when no
  // surface emits.
  std::optional<std::array<double, 3>> energy_balance;

  int num_patches() const { return mesh.num_patches(); }
  // Resident bytes (factors as record::ResidentFactorBytes counts them,
  // responses, mesh), for the memory budget.
  std::size_t resident_bytes() const;
};

// Fills the derived fields (groups, surface_group, own_emission, patch_area,
// patch_rho) from surfaces and mesh. REQUIRES: mesh patches' surface ids index `surfaces`.
void DeriveEmitters(ServedScene* scene);

// The one way a ServedScene is made from a record's parts, after the
// pipeline factored it or after it was read back from the store: derives the
// emitter groups (DeriveEmitters), then takes each group's response from
// `stored_responses` by name, or, without them (nullopt), computes them all
// in one multi-right-hand-side solve. Errors: DATA_LOSS if mesh and system
// disagree on the patch count or a group's stored response is missing or of
// the wrong size; the solve's errors.
// REQUIRES: mesh patches' surface ids index `surfaces`; system non-null.
StatusOr<std::shared_ptr<const ServedScene>> BuildServedScene(
    std::string id, std::string name, std::vector<engine::Surface> surfaces, engine::Mesh mesh,
    std::shared_ptr<const engine::RadiositySystem> system,
    std::optional<std::vector<record::EmitterResponse>> stored_responses);

// The group's own emission (n x 3) for every group, stacked group-major:
// the right-hand sides of the group-response solve.
std::vector<float> GroupEmissions(const ServedScene& scene);

// Patches [first, first + count) as a PatchChunk; the first chunk (first ==
// 0) also carries the vertex map and surface names.
v1::PatchChunk MakePatchChunk(const ServedScene& scene, int first, int count);

}  // namespace relight::service
