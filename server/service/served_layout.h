// ServedLayout: one version of a READY scene's luminaire layout, with every
// luminaire's precomputed responses, as the service serves it
// (docs/lighting.md, "Layouts").
//
// A luminaire's light reaches the radiosity system as a first-bounce
// emission: its direct illuminance H_l (engine/direct_lighting.h) times the
// patch reflectance, rho .* H_l, back-substituted once on the cached factor.
// The responses are kept at unit level (multiplier 1, white), so a relight
// that dims, colours or scales a luminaire, and a layout edit that changes
// only its multiplier, colour or circuit, costs no new pass: only its
// photometry or its pose (position, aim, spin) change the responses.
//
// A ServedLayout is immutable once made and shared (shared_ptr<const>) by
// the requests that use it; an edit makes a new version that shares the
// unchanged luminaires' responses with the old one, so requests in flight
// keep answering from the version they started with.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "relight/v1/relight.pb.h"
#include "server/common/status.h"
#include "server/engine/direct_lighting.h"
#include "server/engine/embree_scene.h"
#include "server/engine/photometry.h"
#include "server/service/served_scene.h"

namespace relight::service {

// What one luminaire at unit level (multiplier 1, white) puts on the scene:
// n = the scene's patch count. `direct` and `radiosity` are what is stored;
// the rest is derived from them (MakeLuminaireResponse), laid out as the
// relight combination reads it (n x 3, like the radiosity).
struct LuminaireResponse {
  std::vector<float> direct;      // n: direct illuminance, lux
  std::vector<float> radiosity;   // n x 3: B of the first-bounce emission rho .* direct
  std::vector<float> direct_rgb;  // n x 3: `direct` in every channel
  std::vector<float> incident;    // n x 3: total incident illuminance (direct + from the patches)
  double direct_flux_lm = 0;      // sum of A_i direct_i
  std::size_t bytes() const {
    return (direct.size() + radiosity.size() + direct_rgb.size() + incident.size()) * sizeof(float);
  }
};

// The response of a luminaire whose direct illuminance on `scene` is
// `direct` and whose first-bounce emission rho .* direct solved to
// `radiosity`. REQUIRES: n and n x 3 values (CHECKed).
std::shared_ptr<const LuminaireResponse> MakeLuminaireResponse(const ServedScene& scene,
                                                               std::vector<float> direct,
                                                               std::vector<float> radiosity);

struct ServedLuminaire {
  v1::Luminaire spec;  // as given (photometry text included), defaults not filled in
  std::shared_ptr<const engine::Photometry> photometry;
  engine::LuminairePose pose;
  double multiplier = 1;
  engine::Rgb color{1, 1, 1};
  std::string circuit;  // spec.circuit, or the name when that is empty
  std::shared_ptr<const LuminaireResponse> response;

  // The per-channel factor its unit response is scaled by at level 1.
  engine::Rgb nominal() const {
    return {static_cast<float>(multiplier * color[0]), static_cast<float>(multiplier * color[1]),
            static_cast<float>(multiplier * color[2])};
  }
};

struct ServedLayout {
  uint64_t version = 0;
  std::vector<ServedLuminaire> luminaires;  // sorted by name, unique
  std::vector<std::string> circuits;        // sorted, unique
  std::vector<int> circuit_of;              // per luminaire: index into circuits

  // Index of the luminaire called `name`, or -1.
  int Find(const std::string& name) const;
  std::size_t resident_bytes() const;
};

// Limits on what a layout may hold (UpdateLayout checks them).
struct LayoutLimits {
  int max_luminaires = 4096;
  std::size_t max_photometry_bytes = 4 << 20;  // one file's text
};

// Parses and validates one luminaire (no responses). INVALID_ARGUMENT naming
// luminaire `index` ("luminaires[3] \"desk-2\": position_m.x: ...") and the
// field, or the photometric file's line and field.
StatusOr<ServedLuminaire> ResolveLuminaire(const v1::Luminaire& spec, int index,
                                           const LayoutLimits& limits);

// Whether two resolved luminaires have the same responses: the same
// photometry (the file text byte for byte, or the same isotropic flux) and
// the same pose as resolved (an unset aim equals an explicit (0, 0, -1)).
// Responses are reused by name: a renamed luminaire is a new one.
bool SameResponses(const ServedLuminaire& a, const ServedLuminaire& b);

// How long an edit took and what it did (LayoutStatus's figures).
struct LayoutEditReport {
  uint32_t recomputed = 0, reused = 0;
  double direct_s = 0, solve_s = 0;
  uint64_t shadow_rays = 0;
};

// Computes the responses of `todo` (luminaires of one layout, no response
// yet) on `scene`: one direct pass each on `occluders` (the scene's
// geometry) and one multi-right-hand-side solve for all of them.
Status ComputeResponses(const ServedScene& scene, const engine::EmbreeScene& occluders,
                        std::span<ServedLuminaire* const> todo, LayoutEditReport* report);

// The layout `request` makes of `current` (nullptr: none yet) as version
// current->version + 1: luminaires are resolved, unchanged ones keep their
// responses, the others are listed in *todo (pointers into the result) for
// ComputeResponses. Errors: INVALID_ARGUMENT (bad luminaire, duplicate name,
// remove together with replace, too many luminaires), NOT_FOUND (a removed
// name not in the layout), ABORTED (expected_version mismatch).
StatusOr<std::shared_ptr<ServedLayout>> EditLayout(const ServedLayout* current,
                                                   const v1::UpdateLayoutRequest& request,
                                                   const LayoutLimits& limits,
                                                   std::vector<std::size_t>* todo,
                                                   LayoutEditReport* report);

// Fills circuits and circuit_of from the luminaires (sorted by name).
void DeriveCircuits(ServedLayout* layout);

// The status the API reports: every luminaire with its flux.
v1::LayoutStatus ToLayoutStatus(const std::string& scene_id, const ServedLayout* layout,
                                bool include_photometry);

}  // namespace relight::service
