// SceneStore: the persistent cache of scenes and their factored radiosity
// systems, keyed by the scene's content hash.
//
// A record has two halves that are written separately, because a scene is
// known (QUEUED) long before its factor exists:
//   - the scene half (PutScene): name, the opaque scene blob (validated scene
//     plus meshing/quality options, serialized by the engine) and the opaque
//     patch-data blob. Storage never interprets either blob.
//   - the factor half (PutFactor): a whole engine::RadiositySystem and the
//     emitter-group responses computed from it, if any.
// Every byte read back is verified against the checksums written with it; a
// mismatch is DATA_LOSS and the damaged half is dropped (quarantined) so the
// caller recomputes it. Corrupt bytes are never returned.
//
// Thread safety: every method of an implementation is safe to call from many
// threads at once. Reads run concurrently with each other and with one write;
// a reader sees either the old or the new version of a record, never a mix.
// Writes are serialized.
//
// Ownership: values are returned by value and owned by the caller; the store
// keeps no reference to arguments after a call returns.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "server/common/status.h"
#include "server/engine/radiosity_system.h"

namespace relight::storage {

// The scene half of a record, as written by PutScene.
struct SceneRecord {
  // The content hash computed by the caller: 1 to 256 characters from
  // [0-9A-Za-z._-] (a hex digest in practice). Storage treats it as opaque.
  std::string key;
  std::string name;        // display name, any UTF-8, may be empty
  std::string scene_blob;  // opaque; validated scene + meshing/quality options
  std::string patch_blob;  // opaque; areas, normals, centroids, corners, ...
};

// One named emitter group's precomputed response: n x 3 floats, patch-major
// (B_0r B_0g B_0b B_1r ...), n = the factor's num_patches.
struct EmitterResponse {
  std::string name;
  std::vector<float> radiosity;
};

// What List() and Stat() report about a record; read without touching blobs.
struct SceneInfo {
  std::string key;
  std::string name;
  int64_t created_unix_ms = 0;
  int64_t last_used_unix_ms = 0;  // PutScene, PutFactor, GetScene, GetFactor
  int64_t scene_bytes = 0;        // scene_blob size
  int64_t patch_bytes = 0;        // patch_blob size
  int64_t factor_bytes = 0;       // all factor streams (0 without a factor)
  int64_t response_bytes = 0;     // emitter responses stream (0 if none)
  int64_t total_bytes() const { return scene_bytes + patch_bytes + factor_bytes + response_bytes; }
  bool has_factor = false;
  int num_patches = 0;                             // of the factor; 0 without one
  engine::Scalar scalar = engine::Scalar::kFloat;  // of the factor, if any
  std::string ToString() const;
};

struct StoredScene {
  SceneInfo info;
  std::string scene_blob;
  std::string patch_blob;
};

struct StoredFactor {
  engine::RadiositySystem system;  // solvable; rebuilt through FromParts
  std::vector<EmitterResponse> responses;
};

class SceneStore {
 public:
  SceneStore() = default;
  virtual ~SceneStore() = default;
  SceneStore(const SceneStore&) = delete;
  SceneStore& operator=(const SceneStore&) = delete;

  // Writes the scene half of a record, durably, in one transaction.
  // If the key exists the stored blobs are kept (same key = same content) and
  // only the name and last-used time are updated; the factor is untouched.
  // May evict least-recently-used unpinned records to stay under the size
  // budget (never this key). Errors (nothing is written):
  //   INVALID_ARGUMENT for a malformed key;
  //   RESOURCE_EXHAUSTED when the disk (or the configured file limit) is full
  //     or the record alone exceeds the budget;
  //   UNAVAILABLE when another writer holds the database past the timeout.
  virtual Status PutScene(const SceneRecord& record) = 0;

  // Writes the factor half of `key`, replacing any stored factor, in one
  // transaction: after a crash it is either whole or absent. Returns once it
  // is durable (fsync'ed unless the store was opened with sync = false).
  // REQUIRES: each response has system.num_patches() * 3 values.
  // Errors (the previously stored factor, if any, stays):
  //   NOT_FOUND if the scene half of `key` is absent;
  //   INVALID_ARGUMENT for a malformed key or response size;
  //   RESOURCE_EXHAUSTED / UNAVAILABLE as PutScene.
  virtual Status PutFactor(std::string_view key, const engine::RadiositySystem& system,
                           std::span<const EmitterResponse> responses) = 0;

  // Reads the scene half. NOT_FOUND if absent. DATA_LOSS if a checksum does
  // not match or a row is unreadable: the whole record is then dropped.
  virtual StatusOr<StoredScene> GetScene(std::string_view key) = 0;

  // Reads the factor half and rebuilds the system. The record is pinned while
  // it is read, so eviction skips it. Errors (nothing is returned):
  //   NOT_FOUND if the scene or its factor is absent, or the stored factor
  //     has a format version this binary does not read (a cache miss: the
  //     factor is dropped so it will be recomputed);
  //   DATA_LOSS if a checksum does not match, a row is unreadable or the
  //     parts are inconsistent: the factor half is dropped (the scene half
  //     stays, so the scene can be refactored without a new upload);
  //   RESOURCE_EXHAUSTED when the destination buffers cannot be allocated.
  virtual StatusOr<StoredFactor> GetFactor(std::string_view key) = 0;

  // Metadata of one record / of every record, most recently used first.
  // Reads only the small metadata table (no blob is touched).
  virtual StatusOr<SceneInfo> Stat(std::string_view key) = 0;
  virtual StatusOr<std::vector<SceneInfo>> List() = 0;

  // Removes a record (both halves). NOT_FOUND if absent.
  virtual Status Delete(std::string_view key) = 0;

  // Sum of total_bytes() over all records (what the budget is compared with).
  virtual StatusOr<int64_t> TotalBytes() = 0;
};

}  // namespace relight::storage
