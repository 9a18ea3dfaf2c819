// Internal to storage/: the SQLite schema, its version history and the
// forward migrations (docs/storage.md, "Schema").
//
//   user_version 0: an empty file; the current schema is created.
//   user_version 1: historical (relight 0.0): one `scenes` table with the
//                   scene, patches and factor as single unchecksummed blobs.
//   user_version 2: scenes + streams + chunks + quarantine; a stream's
//                   checksum is the XXH3-64 of the whole blob.
//   user_version 3: the same tables; a stream's checksum is the XXH3-64 of
//                   its chunks' checksums (chunked_stream.h).
//   user_version 4: storage is generic. Each stream row has a kind
//                   (StreamKind, which also names its half); each scenes row
//                   has a manifest checksum per half and the factor half's
//                   summary (codec format version, patch count, kind label).
//   user_version 5: the optional layout half. Stream rows of kind 4 have a
//                   role namespace of their own (a unique index on
//                   scene_key, role, kind = 4 replaces UNIQUE(scene_key,
//                   role)); each scenes row has the layout half's byte
//                   count, summary and manifest.
//   user_version 6: current: named resource halves. A `resources` table
//                   (scene_key, name, format, version, manifest, bytes) and
//                   streams.resource (the resource's name; '' for the scene
//                   and factor halves), with the unique index on
//                   (scene_key, resource, role); the layout half is resource
//                   "layout" and the scenes row's layout columns are gone.
#pragma once

#include <sqlite3.h>

#include <cstdint>

#include "server/common/status.h"

namespace relight::storage::internal {

inline constexpr int kCurrentSchemaVersion = 6;

// The factor format the v3 -> v4 migration records for factor halves
// written before schema 4 (SqliteSceneStore::kLegacyFactorFormat).
inline constexpr uint32_t kLegacyFactorFormat = 2;

// Brings the database to kCurrentSchemaVersion in one transaction (BEGIN
// IMMEDIATE): creates it if empty, else runs each migration in turn.
// `chunk_bytes` is used for blobs rewritten by a migration.
// Errors: FAILED_PRECONDITION if the version is newer than this binary's (the
// file is untouched); SQLite's errors otherwise (the file is untouched too).
Status CreateOrMigrate(sqlite3* db, int64_t chunk_bytes);

}  // namespace relight::storage::internal
