#include "storage/schema.h"

#include <bit>
#include <optional>
#include <string>
#include <vector>

#include "storage/chunked_stream.h"
#include "storage/sqlite_db.h"

namespace relight::storage::internal {
namespace {

// The tables of versions 2 and 3 (3 changed what streams.xxh3 holds, not the
// tables); versions 4 to 6 are made from them by MigrateV3ToV4,
// MigrateV4ToV5 and MigrateV5ToV6, also for a new file, so that a new and a
// migrated file have the same tables.
// Column order matters for speed: in `chunks` the blob is last so
// that seq and xxh3 sit in the leaf cell and listing a stream's chunks never
// touches overflow pages; `scenes` rows hold no blob at all, so List() reads
// only this small table.
constexpr const char* kSchemaV3 = R"sql(
CREATE TABLE scenes(
  key TEXT PRIMARY KEY NOT NULL,
  name TEXT NOT NULL,
  created_unix_ms INTEGER NOT NULL,
  last_used_unix_ms INTEGER NOT NULL,
  lru_seq INTEGER NOT NULL,
  scene_bytes INTEGER NOT NULL,
  patch_bytes INTEGER NOT NULL,
  factor_bytes INTEGER NOT NULL DEFAULT 0,
  response_bytes INTEGER NOT NULL DEFAULT 0,
  has_factor INTEGER NOT NULL DEFAULT 0,
  num_patches INTEGER NOT NULL DEFAULT 0,
  scalar INTEGER NOT NULL DEFAULT 0
);
CREATE INDEX scenes_by_lru ON scenes(lru_seq);
CREATE TABLE streams(
  id INTEGER PRIMARY KEY,
  scene_key TEXT NOT NULL,
  role TEXT NOT NULL,
  size_bytes INTEGER NOT NULL,
  chunk_bytes INTEGER NOT NULL,
  num_chunks INTEGER NOT NULL,
  xxh3 INTEGER NOT NULL,
  UNIQUE(scene_key, role)
);
CREATE TABLE chunks(
  stream_id INTEGER NOT NULL,
  seq INTEGER NOT NULL,
  xxh3 INTEGER NOT NULL,
  data BLOB NOT NULL,
  PRIMARY KEY(stream_id, seq)
);
CREATE TABLE quarantine(
  id INTEGER PRIMARY KEY,
  key TEXT NOT NULL,
  unix_ms INTEGER NOT NULL,
  reason TEXT NOT NULL
);
)sql";

// v1 -> v2: scene and patch blobs move into checksummed chunk streams. v1
// factors carried no checksum and no format version, so they cannot be
// trusted: they are dropped (a cache miss; the scene is refactored on use).
Status MigrateV1ToV2(sqlite3* db, int64_t chunk_bytes) {
  RELIGHT_RETURN_IF_ERROR(Exec(db, "ALTER TABLE scenes RENAME TO scenes_v1"));
  RELIGHT_RETURN_IF_ERROR(Exec(db, kSchemaV3));
  RELIGHT_ASSIGN_OR_RETURN(
      Stmt rows, Stmt::Prepare(db,
                               "SELECT key, name, created_unix_ms, last_used_unix_ms, scene, "
                               "patches FROM scenes_v1 ORDER BY last_used_unix_ms, key"));
  RELIGHT_ASSIGN_OR_RETURN(
      Stmt ins, Stmt::Prepare(db,
                              "INSERT INTO scenes(key, name, created_unix_ms, last_used_unix_ms, "
                              "lru_seq, scene_bytes, patch_bytes) VALUES(?, ?, ?, ?, ?, ?, ?)"));
  int64_t seq = 0;
  for (;;) {
    RELIGHT_ASSIGN_OR_RETURN(const bool row, rows.Step("read v1 scenes"));
    if (!row) break;
    const std::string key = rows.Text(0);
    // Column pointers stay valid until the next step (each column is
    // converted at most once: blob, then its byte count).
    const void* scene = sqlite3_column_blob(rows.get(), 4);
    const int64_t scene_bytes = sqlite3_column_bytes(rows.get(), 4);
    const void* patches = sqlite3_column_blob(rows.get(), 5);
    const int64_t patch_bytes = sqlite3_column_bytes(rows.get(), 5);
    ins.Bind(1, key).Bind(2, rows.Text(1)).Bind(3, rows.Int(2)).Bind(4, rows.Int(3));
    ins.Bind(5, ++seq).Bind(6, scene_bytes).Bind(7, patch_bytes);
    RELIGHT_RETURN_IF_ERROR(ins.Run("migrate scene row"));
    ins.Reset();
    RELIGHT_RETURN_IF_ERROR(
        WriteStream(db, key, "scene", scene, static_cast<std::size_t>(scene_bytes), chunk_bytes, {})
            .status());
    RELIGHT_RETURN_IF_ERROR(WriteStream(db, key, "patches", patches,
                                        static_cast<std::size_t>(patch_bytes), chunk_bytes, {})
                                .status());
  }
  return Exec(db, "DROP TABLE scenes_v1");
}

// v2 -> v3: a stream's checksum becomes the XXH3-64 of its chunks' checksums
// (StreamChecksum) instead of the XXH3-64 of the whole blob, so that chunks
// can be verified in any order, by several threads, in one hash pass. Only
// small rows are read (the chunk data and their checksums are unchanged, and
// every read still verifies them): 30 ms for a 500 MB cache with its page
// cache dropped. (Until schema 4 this step also rewrote the factor metadata
// records from format 1 to 2; storage no longer reads them, and the codec
// reads both.)
Status MigrateV2ToV3(sqlite3* db) {
  {
    RELIGHT_ASSIGN_OR_RETURN(
        Stmt chunks,
        Stmt::Prepare(db, "SELECT stream_id, xxh3 FROM chunks ORDER BY stream_id, seq"));
    RELIGHT_ASSIGN_OR_RETURN(Stmt up,
                             Stmt::Prepare(db, "UPDATE streams SET xxh3 = ? WHERE id = ?"));
    RELIGHT_ASSIGN_OR_RETURN(Stmt empty, Stmt::Prepare(db,
                                                       "UPDATE streams SET xxh3 = ? WHERE "
                                                       "id NOT IN (SELECT stream_id FROM chunks)"));
    int64_t stream = -1;
    std::vector<uint64_t> sums;
    auto flush = [&]() -> Status {
      if (stream < 0) return OkStatus();
      up.Bind(1, std::bit_cast<int64_t>(StreamChecksum(sums))).Bind(2, stream);
      Status st = up.Run("migrate stream checksum");
      up.Reset();
      sums.clear();
      return st;
    };
    for (;;) {
      RELIGHT_ASSIGN_OR_RETURN(const bool row, chunks.Step("read chunk checksums"));
      if (!row || chunks.Int(0) != stream) {
        RELIGHT_RETURN_IF_ERROR(flush());
        if (!row) break;
        stream = chunks.Int(0);
      }
      sums.push_back(std::bit_cast<uint64_t>(chunks.Int(1)));
    }
    empty.Bind(1, std::bit_cast<int64_t>(StreamChecksum({})));
    RELIGHT_RETURN_IF_ERROR(empty.Run("migrate empty stream checksums"));
  }
  return OkStatus();
}

// v3 -> v4: storage becomes generic. Stream rows get the kind their role
// had by convention until now; scenes rows get a manifest checksum per half,
// computed from the stream rows (no blob is read), and existing factor halves
// are marked with kLegacyFactorFormat, the layout they were written in, which
// the codec reads. The `scalar` column becomes the opaque `factor_kind`: its
// values (1 float, 2 double) are the codec's kind labels already.
Status MigrateV3ToV4(sqlite3* db) {
  RELIGHT_RETURN_IF_ERROR(Exec(db, R"sql(
ALTER TABLE scenes RENAME COLUMN scalar TO factor_kind;
ALTER TABLE scenes ADD COLUMN factor_format INTEGER NOT NULL DEFAULT 0;
ALTER TABLE scenes ADD COLUMN scene_manifest INTEGER NOT NULL DEFAULT 0;
ALTER TABLE scenes ADD COLUMN factor_manifest INTEGER NOT NULL DEFAULT 0;
ALTER TABLE streams ADD COLUMN kind INTEGER NOT NULL DEFAULT 0;
UPDATE streams SET kind = CASE
  WHEN role = 'patches' THEN 1
  WHEN role = 'responses' THEN 3
  WHEN substr(role, 1, 7) = 'factor/' THEN 2
  ELSE 0 END;
)sql"));
  RELIGHT_ASSIGN_OR_RETURN(Stmt legacy, Stmt::Prepare(db,
                                                      "UPDATE scenes SET factor_format = ? "
                                                      "WHERE has_factor != 0"));
  legacy.Bind(1, int64_t{kLegacyFactorFormat});
  RELIGHT_RETURN_IF_ERROR(legacy.Run("mark legacy factors"));
  std::vector<std::string> keys;
  {
    RELIGHT_ASSIGN_OR_RETURN(Stmt s, Stmt::Prepare(db, "SELECT key FROM scenes"));
    for (;;) {
      RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step("list scenes"));
      if (!row) break;
      keys.push_back(s.Text(0));
    }
  }
  RELIGHT_ASSIGN_OR_RETURN(
      Stmt up, Stmt::Prepare(db,
                             "UPDATE scenes SET scene_manifest = ?, factor_manifest = ? "
                             "WHERE key = ?"));
  for (const std::string& key : keys) {
    RELIGHT_ASSIGN_OR_RETURN(const std::vector<StreamInfo> scene,
                             ListStreams(db, key, Half::kScene));
    RELIGHT_ASSIGN_OR_RETURN(const std::vector<StreamInfo> factor,
                             ListStreams(db, key, Half::kFactor));
    up.Bind(1, std::bit_cast<int64_t>(ManifestChecksum(scene)));
    up.Bind(2, std::bit_cast<int64_t>(ManifestChecksum(factor)));
    up.Bind(3, key);
    RELIGHT_RETURN_IF_ERROR(up.Run("set manifests"));
    up.Reset();
  }
  return OkStatus();
}

// v4 -> v5: the optional layout half. Its streams (kind 4) get a role
// namespace of their own, so the streams table is rebuilt (SQLite cannot drop
// the UNIQUE(scene_key, role) constraint in place) with a unique index on
// (scene_key, role, kind = 4) instead; the rebuild copies the small stream
// rows only, keeping their ids, so the chunk rows that refer to them are not
// touched. Every record starts without a layout half.
Status MigrateV4ToV5(sqlite3* db) {
  return Exec(db, R"sql(
CREATE TABLE streams_v5(
  id INTEGER PRIMARY KEY,
  scene_key TEXT NOT NULL,
  role TEXT NOT NULL,
  size_bytes INTEGER NOT NULL,
  chunk_bytes INTEGER NOT NULL,
  num_chunks INTEGER NOT NULL,
  xxh3 INTEGER NOT NULL,
  kind INTEGER NOT NULL DEFAULT 0
);
INSERT INTO streams_v5(id, scene_key, role, size_bytes, chunk_bytes, num_chunks, xxh3, kind)
  SELECT id, scene_key, role, size_bytes, chunk_bytes, num_chunks, xxh3, kind FROM streams;
DROP TABLE streams;
ALTER TABLE streams_v5 RENAME TO streams;
CREATE UNIQUE INDEX streams_by_role ON streams(scene_key, role, kind = 4);
ALTER TABLE scenes ADD COLUMN layout_bytes INTEGER NOT NULL DEFAULT 0;
ALTER TABLE scenes ADD COLUMN has_layout INTEGER NOT NULL DEFAULT 0;
ALTER TABLE scenes ADD COLUMN layout_format INTEGER NOT NULL DEFAULT 0;
ALTER TABLE scenes ADD COLUMN layout_version INTEGER NOT NULL DEFAULT 0;
ALTER TABLE scenes ADD COLUMN layout_manifest INTEGER NOT NULL DEFAULT 0;
)sql");
}

// v5 -> v6: the layout half becomes one resource half among many. A
// `resources` table holds one row per resource (the summary, manifest and
// byte count the scenes row held for the layout), and each stream row names
// its resource ('' for the scene and factor halves), so the role namespace is
// per resource: the unique index becomes (scene_key, resource, role), which
// for the scene and factor halves (resource '') is the old shared namespace.
// Every stored layout half moves, in place, into resource "layout": its
// stream rows get resource = 'layout' (ids, checksums and chunks untouched)
// and its row its summary, manifest and bytes, so it reads back
// bit-identically; the manifest is over the same stream rows, so it is kept
// as it is. Then the layout columns of `scenes` are dropped. Only small rows
// are read; no chunk.
Status MigrateV5ToV6(sqlite3* db) {
  return Exec(db, R"sql(
CREATE TABLE resources(
  scene_key TEXT NOT NULL,
  name TEXT NOT NULL,
  format INTEGER NOT NULL,
  version INTEGER NOT NULL,
  manifest INTEGER NOT NULL,
  bytes INTEGER NOT NULL,
  PRIMARY KEY(scene_key, name)
);
INSERT INTO resources(scene_key, name, format, version, manifest, bytes)
  SELECT key, 'layout', layout_format, layout_version, layout_manifest, layout_bytes
  FROM scenes WHERE has_layout != 0;
ALTER TABLE streams ADD COLUMN resource TEXT NOT NULL DEFAULT '';
UPDATE streams SET resource = 'layout' WHERE kind = 4;
DROP INDEX streams_by_role;
CREATE UNIQUE INDEX streams_by_role ON streams(scene_key, resource, role);
ALTER TABLE scenes DROP COLUMN layout_bytes;
ALTER TABLE scenes DROP COLUMN has_layout;
ALTER TABLE scenes DROP COLUMN layout_format;
ALTER TABLE scenes DROP COLUMN layout_version;
ALTER TABLE scenes DROP COLUMN layout_manifest;
)sql");
}

}  // namespace

Status CreateOrMigrate(sqlite3* db, int64_t chunk_bytes) {
  RELIGHT_RETURN_IF_ERROR(Exec(db, "BEGIN IMMEDIATE"));
  auto body = [&]() -> Status {
    RELIGHT_ASSIGN_OR_RETURN(const int64_t version, QueryInt(db, "PRAGMA user_version"));
    if (version > kCurrentSchemaVersion) {
      return FailedPreconditionError(
          "cache schema version " + std::to_string(version) + " is newer than this binary's " +
          std::to_string(kCurrentSchemaVersion) + "; refusing to touch it");
    }
    if (version == kCurrentSchemaVersion) return OkStatus();
    if (version == 0) {
      RELIGHT_ASSIGN_OR_RETURN(const int64_t tables,
                               QueryInt(db, "SELECT count(*) FROM sqlite_schema"));
      if (tables != 0) {
        return FailedPreconditionError("file has tables but no relight schema version");
      }
      RELIGHT_RETURN_IF_ERROR(Exec(db, kSchemaV3));
      RELIGHT_RETURN_IF_ERROR(MigrateV3ToV4(db));
      RELIGHT_RETURN_IF_ERROR(MigrateV4ToV5(db));
      RELIGHT_RETURN_IF_ERROR(MigrateV5ToV6(db));
    } else {
      if (version == 1) RELIGHT_RETURN_IF_ERROR(MigrateV1ToV2(db, chunk_bytes));
      if (version <= 2) RELIGHT_RETURN_IF_ERROR(MigrateV2ToV3(db));
      if (version <= 3) RELIGHT_RETURN_IF_ERROR(MigrateV3ToV4(db));
      if (version <= 4) RELIGHT_RETURN_IF_ERROR(MigrateV4ToV5(db));
      RELIGHT_RETURN_IF_ERROR(MigrateV5ToV6(db));
    }
    return Exec(db, "PRAGMA user_version = " + std::to_string(kCurrentSchemaVersion));
  };
  Status st = body();
  if (!st.ok()) {
    (void)Exec(db, "ROLLBACK");
    return st;
  }
  st = Exec(db, "COMMIT");
  if (!st.ok()) (void)Exec(db, "ROLLBACK");
  return st;
}

}  // namespace relight::storage::internal
