// Helpers for the storage tests and the crash-writer helper: temporary
// directories, deterministic systems to store, and bit-exact comparison.
#pragma once

#include <cstdint>
#include <string>

#include "server/engine/radiosity_system.h"
#include "server/record/record_codec.h"
#include "storage/scene_store.h"
#include "tests/support/temp_dir.h"

namespace relight::storage::testing {

using relight::testing::TempDir;  // tests/support/temp_dir.h

// A consistent system with random (not physically meaningful) contents that
// FromParts accepts: `num_factors` channel factors over `num_patches`
// patches, of which the last `num_passive` are passive. Deterministic in
// `seed`; fast at any size (no factorization), so multi-chunk factors of
// > 64 MiB cost only their memory.
template <typename T>
engine::RadiositySystem FabricatedSystem(int num_patches, int num_passive, int num_factors,
                                         uint64_t seed);

// A real factored system of a synthetic room (tests/support), n patches.
engine::RadiositySystem RealSystem(int n, engine::Scalar scalar, uint64_t seed);

// A scene half of two opaque streams, as the record codec writes it: "scene"
// (StreamKind::kScene) and "patches" (StreamKind::kPatches).
struct SceneRecord {
  std::string key;
  std::string name;
  std::string scene_blob;
  std::string patch_blob;
};
// The same as read back, with the row.
struct StoredRecord {
  SceneInfo info;
  std::string scene_blob;
  std::string patch_blob;
};

// Deterministic scene half for `key`.
SceneRecord MakeRecord(const std::string& key, std::size_t scene_bytes, std::size_t patch_bytes,
                       uint64_t seed);

// store.PutScene / GetScene of such a record (GetRecord: DATA_LOSS if a
// stream is missing).
Status PutRecord(SceneStore& store, const SceneRecord& record);
StatusOr<StoredRecord> GetRecord(SceneStore& store, std::string_view key);

// True if every stored part of a and b is bit-identical; else false with the
// first difference in *why.
bool SameSystem(const engine::RadiositySystem& a, const engine::RadiositySystem& b,
                std::string* why);

// XXH3-64 of every factor array of s (to compare without keeping a copy).
uint64_t SystemFingerprint(const engine::RadiositySystem& s);

}  // namespace relight::storage::testing
