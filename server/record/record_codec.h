// The record codec: the one serialization of a stored scene record, used by
// the pipeline (which writes records) and by the restart and load paths
// (which read them). It turns a scene (the uploaded scene and its options),
// its mesh, its factored system and its emitter-group responses, its
// luminaire layout and its calculation objects into the streams of a
// storage::SceneStore record, and back (docs/storage.md, "Stream roles" and
// "Factor formats").
//
// Structured data is protobuf (relight/internal/stored.proto): the scene,
// the mesh, the factor metadata with the responses index. The large payloads
// (RFP factor arrays, passive coupling, response floats) are raw
// little-endian streams that the metadata describes; they are written from
// the system's own memory and read straight into the HugeBuffers of the
// rebuilt system (no second full copy), on several threads where storage
// can.
//
// Reading verifies what storage cannot: that the streams are a consistent
// system (layout, calculation object) of a format this binary reads. A
// factor half or resource that storage read intact but that fails these
// checks is dropped from the store (with the reason in its quarantine log),
// so it is recomputed and never served.
//
// Thread safety: free functions without shared state; safe to call from
// many threads at once (the store is thread-safe).
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "relight/v1/relight.pb.h"
#include "server/common/status.h"
#include "server/engine/calc_grid.h"
#include "server/engine/mesher.h"
#include "server/engine/radiosity_system.h"
#include "server/record/conversions.h"
#include "storage/scene_store.h"

namespace relight::record {

// FactorSummary::format_version values. kFactorFormatLegacy: the layout
// storage wrote itself before schema 4 (binary metadata of format 1 or 2,
// binary responses list), read only. kFactorFormat: protobuf metadata, raw
// response floats; what this binary writes. Any other value reads as a
// cache miss.
inline constexpr uint32_t kFactorFormatLegacy = 2;
inline constexpr uint32_t kFactorFormat = 3;

// One named emitter group's precomputed response: n x 3 floats, patch-major
// (B_0r B_0g B_0b B_1r ...), n = the system's num_patches.
struct EmitterResponse {
  std::string name;
  std::vector<float> radiosity;
};

// A factor half as read back.
struct StoredFactor {
  engine::RadiositySystem system;  // solvable; rebuilt through FromParts
  std::vector<EmitterResponse> responses;
};

// A scene half as read back: the stored row and the scene and mesh.
struct StoredSceneRecord {
  storage::SceneInfo info;
  UploadedScene scene;
  engine::Mesh mesh;
};

// Writes the scene half of `key`: the scene as uploaded (scene.stored) and
// the mesh made from it. Errors: those of SceneStore::PutScene.
Status PutScene(storage::SceneStore& store, std::string_view key, const UploadedScene& scene,
                const engine::Mesh& mesh);

// Reads the scene half of `key` and rebuilds scene and mesh (the scene is
// validated against `limits`). Errors:
//   NOT_FOUND if absent;
//   DATA_LOSS if storage found damage (it dropped the record) or the
//     streams do not parse or validate (the record is then dropped here);
//   the store's other errors.
StatusOr<StoredSceneRecord> GetScene(storage::SceneStore& store, std::string_view key,
                                     const UploadLimits& limits);

// Writes the factor half of `key`: the system's parts and the responses,
// in kFactorFormat. Errors: INVALID_ARGUMENT if a response does not have
// system.num_patches() * 3 values; those of SceneStore::PutFactor.
Status PutFactor(storage::SceneStore& store, std::string_view key,
                 const engine::RadiositySystem& system, std::span<const EmitterResponse> responses);

// Reads the factor half of `key` and rebuilds the system. Errors (nothing
// is returned):
//   NOT_FOUND if the scene or its factor is absent, or the factor is of a
//     format this binary does not read (a cache miss: it is dropped so it
//     will be recomputed);
//   DATA_LOSS if storage found damage or the parts are inconsistent: the
//     factor half is dropped (the scene half stays, so the scene can be
//     refactored without a new upload);
//   RESOURCE_EXHAUSTED when the destination buffers cannot be allocated.
StatusOr<StoredFactor> GetFactor(storage::SceneStore& store, std::string_view key);

// The resource that holds a scene's luminaire layout and its responses
// (streams "layout/meta": StoredLayout; "layout/responses": the float32 LE
// responses).
inline constexpr std::string_view kLayoutResource = "layout";

// ResourceSummary::format_version of the layout resource this binary writes
// and reads (docs/storage.md, "Resources"); any other reads as absent.
inline constexpr uint32_t kLayoutFormat = 1;

// One luminaire of a layout and its unit responses (n direct illuminances,
// n x 3 radiosities), as written: views into the caller's memory.
struct LuminaireRecordRef {
  const v1::Luminaire* spec = nullptr;
  std::span<const float> direct;
  std::span<const float> radiosity;
};

// One luminaire as read back.
struct StoredLuminaire {
  v1::Luminaire spec;
  std::vector<float> direct;     // n
  std::vector<float> radiosity;  // n x 3
};

struct StoredLayout {
  uint64_t version = 0;
  std::vector<StoredLuminaire> luminaires;  // in the order written
};

// Writes the layout of `key` (version and luminaires with their responses)
// as resource kLayoutResource, replacing any stored layout, durably; the
// resource's version is `version`. Errors: INVALID_ARGUMENT if a response
// does not have num_patches (x 3) values; those of SceneStore::PutResource.
Status PutLayout(storage::SceneStore& store, std::string_view key, uint64_t version,
                 int num_patches, std::span<const LuminaireRecordRef> luminaires);

// Reads the layout of `key` for a scene of `num_patches` patches.
// Errors: NOT_FOUND if there is none (or it is of a format this binary does
// not read: dropped, like a factor of an unknown format); DATA_LOSS if
// storage found damage or the streams are inconsistent (the layout resource
// is dropped; the scene, its factor and its other resources stay).
StatusOr<StoredLayout> GetLayout(storage::SceneStore& store, std::string_view key, int num_patches);

// --- Calculation objects ---------------------------------------------------
//
// Resource "calc/<name>" (streams "calc/meta": StoredCalcObject; "calc/factors":
// the float32 LE factors), one per calculation object of a scene, so that
// adding or replacing one object never rewrites the others' (possibly
// hundreds of MB of) factors. The resource's version is always
// kCalcObjectVersion: an object is replaced as a whole and identified by its
// name and content (the object as given is stored with it), not by a
// revision.
inline constexpr uint32_t kCalcObjectFormat = 1;
inline constexpr uint64_t kCalcObjectVersion = 1;

struct CalcObjectRecord {
  v1::CalcObject object;         // as given by the client
  engine::CalcGrid grid;         // the resolved points (explicit point sets: area_m2 all 0, no
                                 // cells, nu = nv = 0)
  std::vector<int32_t> columns;  // ascending patch indices, each < num_patches
  std::vector<float> factors;    // grid.points.size() x columns.size(), point-major
};

// "calc/" + object_name.
std::string CalcObjectResource(std::string_view object_name);

// Writes the calculation object record.object.name() of `key` (of a scene
// of `num_patches` patches), replacing any stored object of that name as a
// whole, durably; the other objects are untouched. The factors are written
// from record.factors in place (no copy). Errors (nothing is written):
//   INVALID_ARGUMENT if the record is inconsistent (what GetCalcObject
//     checks: per-point sizes, columns ascending and below num_patches, the
//     factors' count, finite points, unit normals) or the name does not
//     make a valid resource name;
//   those of SceneStore::PutResource (NOT_FOUND without the scene half).
Status PutCalcObject(storage::SceneStore& store, std::string_view key, int num_patches,
                     const CalcObjectRecord& record);

// Reads the calculation object `object_name` of `key` for a scene of
// `num_patches` patches; the factors are read straight into the returned
// vector (no second copy). Errors (nothing is returned):
//   NOT_FOUND if the record or the object is absent, or the object is of a
//     format this binary does not read (a cache miss: it is dropped, with
//     the reason in the quarantine log, so it will be recomputed);
//   DATA_LOSS if storage found damage, or the streams are inconsistent: a
//     stream missing or extra, meta that does not parse, another format in
//     the meta than in the row, another object name or patch count, wrong
//     per-point sizes (3 positions and 3 normals, 1 area, 0 or 1 cell per
//     point; 9 frame values), columns not ascending or out of range,
//     factors not points x columns, a non-finite point or area, a normal
//     not unit within 1e-6. The message names what is wrong and the object
//     is dropped (the scene, its factor and the other resources stay);
//   RESOURCE_EXHAUSTED if the factors cannot be allocated.
StatusOr<CalcObjectRecord> GetCalcObject(storage::SceneStore& store, std::string_view key,
                                         std::string_view object_name, int num_patches);

// The names of the calculation objects stored for `key`, sorted. Reads no
// blob. NOT_FOUND if the record is absent.
StatusOr<std::vector<std::string>> ListCalcObjects(storage::SceneStore& store,
                                                   std::string_view key);

// Removes the calculation object `object_name` of `key` (the user removed
// it). NOT_FOUND if the record or the object is absent.
Status DeleteCalcObject(storage::SceneStore& store, std::string_view key,
                        std::string_view object_name);

// The scalar type of a stored factor, from its row (kFloat without one).
engine::Scalar ScalarOf(const storage::SceneInfo& info);

// Resident bytes of a system's factors: what the service counts against its
// memory budget and reports as a freshly factored scene's factor_bytes.
uint64_t ResidentFactorBytes(const engine::RadiositySystem& system);

// Writes the factor half as the storage of schemas 2 and 3 laid it out
// (kFactorFormatLegacy, metadata format 2 with zero checksum fields), for
// tests that build the files older binaries left behind.
Status PutLegacyFactorForTesting(storage::SceneStore& store, std::string_view key,
                                 const engine::RadiositySystem& system,
                                 std::span<const EmitterResponse> responses);

}  // namespace relight::record
