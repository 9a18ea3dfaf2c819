// The one place where the wire and stored forms of a scene (relight.v1,
// relight.internal) and the engine's types are converted into each other:
// uploaded and stored scenes (with their options) into engine::Scene and the
// engine's options, v1::Surface into engine::Surface, engine::Mesh into its
// stored form and back.
//
// Thread safety: free functions without shared state.
#pragma once

#include <cstdint>
#include <string>

#include "relight/internal/stored.pb.h"
#include "relight/v1/relight.pb.h"
#include "server/common/status.h"
#include "server/engine/form_factors.h"
#include "server/engine/mesher.h"
#include "server/engine/radiosity_system.h"
#include "server/engine/scene.h"

namespace relight::record {

struct UploadLimits {
  engine::SceneLimits scene;
  uint64_t max_upload_bytes = 256ull << 20;
};

// A scene ready for the pipeline: the engine's view and the stored form.
struct UploadedScene {
  std::string name;
  engine::Scene scene;
  engine::MeshOptions mesh_options;
  engine::FormFactorOptions form_factor_options;
  engine::SolverOptions solver_options;
  internal::StoredScene stored;  // what goes to the cache, canonical
};

// The StoredScene format this binary writes (StoredScene.format_version).
inline constexpr uint32_t kStoredSceneVersion = 1;

// Builds the engine options from the wire options (defaults for 0 / unset).
// INVALID_ARGUMENT naming the field for out-of-range values.
Status ConvertOptions(const v1::MeshingOptions& meshing, const v1::QualityOptions& quality,
                      UploadedScene* out);

// The engine's surface for a wire surface. No validation (ValidateScene
// does that on the whole scene).
engine::Surface SurfaceFromV1(const v1::Surface& surface);

// Rebuilds an UploadedScene from its stored form (upload, restart,
// refactor): options, surfaces, vertices and faces, then ValidateScene.
// REQUIRES nothing of the bytes: a damaged record is INVALID_ARGUMENT (what
// validation reports) or DATA_LOSS (another format version).
StatusOr<UploadedScene> SceneFromStored(const internal::StoredScene& stored,
                                        const UploadLimits& limits);

// The mesh in its stored form and back. MeshFromStored: DATA_LOSS naming the
// inconsistency (array lengths, indices out of range, another format
// version); `num_surfaces` bounds the patches' surface ids.
internal::StoredMesh MeshToStored(const engine::Mesh& mesh);
StatusOr<engine::Mesh> MeshFromStored(const internal::StoredMesh& stored, int num_surfaces);

}  // namespace relight::record
