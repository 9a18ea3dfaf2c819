#include "storage/schema.h"

#include <bit>
#include <optional>
#include <string>
#include <tuple>
#include <vector>

#include "storage/chunked_stream.h"
#include "storage/factor_format.h"
#include "storage/sqlite_db.h"

namespace relight::storage::internal {
namespace {

// Versions 2 and 3 (3 changed what streams.xxh3 holds, not the tables).
// Column order matters for speed: in `chunks` the blob is last so
// that seq and xxh3 sit in the leaf cell and listing a stream's chunks never
// touches overflow pages; `scenes` rows hold no blob at all, so List() reads
// only this small table.
constexpr const char* kSchema = R"sql(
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
  RELIGHT_RETURN_IF_ERROR(Exec(db, kSchema));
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
    RELIGHT_RETURN_IF_ERROR(WriteStream(db, key, kSceneRole, scene,
                                        static_cast<std::size_t>(scene_bytes), chunk_bytes, {})
                                .status());
    RELIGHT_RETURN_IF_ERROR(WriteStream(db, key, kPatchesRole, patches,
                                        static_cast<std::size_t>(patch_bytes), chunk_bytes, {})
                                .status());
  }
  return Exec(db, "DROP TABLE scenes_v1");
}

// v2 -> v3: a stream's checksum becomes the XXH3-64 of its chunks' checksums
// (StreamChecksum) instead of the XXH3-64 of the whole blob, so that chunks
// can be verified in any order, by several threads, in one hash pass; factor
// metadata records repeat the large streams' checksums and move from format 1
// to 2. Only small rows and metadata records are read (the chunk data and
// their checksums are unchanged, and every read still verifies them): 30 ms
// for a 500 MB cache with its page cache dropped. A metadata record that cannot be
// converted (damaged, or not format 1) is left as it is: the first GetFactor
// then drops the factor through the usual quarantine path.
Status MigrateV2ToV3(sqlite3* db, int64_t chunk_bytes) {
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
  std::vector<std::string> keys;
  {
    RELIGHT_ASSIGN_OR_RETURN(Stmt s,
                             Stmt::Prepare(db, "SELECT scene_key FROM streams WHERE role = ?"));
    s.Bind(1, kMetaRole);
    for (;;) {
      RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step("list factor metadata"));
      if (!row) break;
      keys.push_back(s.Text(0));
    }
  }
  for (const std::string& key : keys) {
    StatusOr<std::string> bytes = ReadStreamToString(db, key, kMetaRole, {});
    if (!bytes.ok() && bytes.status().code() != StatusCode::kDataLoss) return bytes.status();
    if (!bytes.ok()) continue;  // damaged: left for the read to find
    StatusOr<FactorMeta> meta = DecodeFactorMeta(*bytes, /*version=*/1);
    if (!meta.ok()) continue;  // likewise
    bool complete = true;
    for (std::size_t k = 0; k < meta->factors.size() && complete; ++k) {
      FactorMetaEntry& e = meta->factors[k];
      for (const auto& [role, bytes_field, sum_field] :
           {std::tuple{RfpRole(static_cast<int>(k)), &e.rfp_bytes, &e.rfp_xxh3},
            std::tuple{CouplingRole(static_cast<int>(k)), &e.coupling_bytes, &e.coupling_xxh3}}) {
        RELIGHT_ASSIGN_OR_RETURN(const std::optional<StreamInfo> info, FindStream(db, key, role));
        if (!info || static_cast<uint64_t>(info->size_bytes) != *bytes_field) {
          complete = false;
          break;
        }
        *sum_field = info->xxh3;
      }
    }
    if (!complete) continue;
    const std::string record = EncodeFactorMeta(*meta);
    RELIGHT_RETURN_IF_ERROR(DeleteStreams(db, key, kMetaRole));
    RELIGHT_RETURN_IF_ERROR(
        WriteStream(db, key, kMetaRole, record.data(), record.size(), chunk_bytes, {}).status());
  }
  return OkStatus();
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
      RELIGHT_RETURN_IF_ERROR(Exec(db, kSchema));
    } else {
      if (version == 1) RELIGHT_RETURN_IF_ERROR(MigrateV1ToV2(db, chunk_bytes));
      RELIGHT_RETURN_IF_ERROR(MigrateV2ToV3(db, chunk_bytes));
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
