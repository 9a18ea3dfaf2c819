#include "storage/chunked_stream.h"

#include <xxhash.h>

#include <algorithm>
#include <bit>
#include <vector>

#include "storage/sqlite_db.h"

namespace relight::storage::internal {
namespace {

// Checksums are unsigned 64-bit; SQLite integers are signed: store the bits.
int64_t ToSql(uint64_t v) { return std::bit_cast<int64_t>(v); }
uint64_t FromSql(int64_t v) { return std::bit_cast<uint64_t>(v); }

std::string Describe(std::string_view what, const StreamInfo& info, int64_t seq) {
  return std::string(what) + " (stream " + std::to_string(info.id) + ", chunk " +
         std::to_string(seq) + ")";
}

}  // namespace

StatusOr<uint64_t> WriteStream(sqlite3* db, std::string_view key, std::string_view role,
                               const void* data, std::size_t bytes, int64_t chunk_bytes,
                               const ChunkObserver& after_chunk) {
  const auto* p = static_cast<const unsigned char*>(data);
  const auto chunk = static_cast<std::size_t>(chunk_bytes);
  const int64_t num_chunks = static_cast<int64_t>((bytes + chunk - 1) / chunk);
  {
    RELIGHT_ASSIGN_OR_RETURN(
        Stmt s, Stmt::Prepare(db,
                              "INSERT INTO streams(scene_key, role, size_bytes, chunk_bytes, "
                              "num_chunks, xxh3) VALUES(?, ?, ?, ?, ?, ?)"));
    s.Bind(1, key).Bind(2, role).Bind(3, static_cast<int64_t>(bytes)).Bind(4, chunk_bytes);
    s.Bind(5, num_chunks).Bind(6, int64_t{0});  // set below, once hashed
    RELIGHT_RETURN_IF_ERROR(s.Run("insert stream " + std::string(role)));
  }
  const int64_t stream_id = sqlite3_last_insert_rowid(db);
  RELIGHT_ASSIGN_OR_RETURN(
      Stmt ins,
      Stmt::Prepare(db, "INSERT INTO chunks(stream_id, seq, xxh3, data) VALUES(?, ?, ?, ?)"));
  // One pass over the source: each chunk is hashed while it is hot in cache,
  // for its own checksum and for the stream's.
  XXH3_state_t* state = XXH3_createState();
  if (state == nullptr) return ResourceExhaustedError("XXH3_createState");
  XXH3_64bits_reset(state);
  Status st;
  for (int64_t seq = 0; seq < num_chunks && st.ok(); ++seq) {
    const std::size_t off = static_cast<std::size_t>(seq) * chunk;
    const std::size_t len = std::min(chunk, bytes - off);
    XXH3_64bits_update(state, p + off, len);
    ins.Bind(1, stream_id).Bind(2, seq).Bind(3, ToSql(XXH3_64bits(p + off, len)));
    ins.BindBlobStatic(4, p + off, len);
    st = ins.Run("insert chunk of " + std::string(role));
    ins.Reset();
    if (st.ok() && after_chunk) after_chunk(seq);
  }
  const uint64_t sum = XXH3_64bits_digest(state);
  XXH3_freeState(state);
  RELIGHT_RETURN_IF_ERROR(st);
  RELIGHT_ASSIGN_OR_RETURN(Stmt up, Stmt::Prepare(db, "UPDATE streams SET xxh3 = ? WHERE id = ?"));
  up.Bind(1, ToSql(sum)).Bind(2, stream_id);
  RELIGHT_RETURN_IF_ERROR(up.Run("set stream checksum"));
  return sum;
}

StatusOr<std::optional<StreamInfo>> FindStream(sqlite3* db, std::string_view key,
                                               std::string_view role) {
  RELIGHT_ASSIGN_OR_RETURN(
      Stmt s, Stmt::Prepare(db,
                            "SELECT id, size_bytes, chunk_bytes, num_chunks, xxh3 FROM streams "
                            "WHERE scene_key = ? AND role = ?"));
  s.Bind(1, key).Bind(2, role);
  RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step("find stream"));
  if (!row) return std::optional<StreamInfo>();
  StreamInfo info{s.Int(0), s.Int(1), s.Int(2), s.Int(3), FromSql(s.Int(4))};
  return std::optional<StreamInfo>(info);
}

Status ReadStream(sqlite3* db, const StreamInfo& info, void* dest,
                  const ChunkObserver& after_chunk) {
  auto* out = static_cast<unsigned char*>(dest);
  if (info.size_bytes < 0 || info.chunk_bytes <= 0 || info.num_chunks < 0 ||
      info.num_chunks != (info.size_bytes + info.chunk_bytes - 1) / info.chunk_bytes) {
    return DataLossError(Describe("inconsistent stream row", info, -1));
  }
  auto as_data_loss = [](const Status& st) {
    return st.code() == StatusCode::kResourceExhausted || st.code() == StatusCode::kUnavailable
               ? st
               : DataLossError(st.message());
  };
  // The chunk list first: a few leaf pages, read before any overflow page.
  std::vector<int64_t> rowids;
  std::vector<uint64_t> sums;
  {
    RELIGHT_ASSIGN_OR_RETURN(
        Stmt s,
        Stmt::Prepare(db, "SELECT rowid, seq, xxh3 FROM chunks WHERE stream_id = ? ORDER BY seq"));
    s.Bind(1, info.id);
    for (int64_t seq = 0;; ++seq) {
      StatusOr<bool> row = s.Step("read chunk list");
      if (!row.ok()) return as_data_loss(row.status());
      if (!*row) break;
      if (s.Int(1) != seq || seq >= info.num_chunks) {
        return DataLossError(Describe("missing or extra chunk", info, seq));
      }
      rowids.push_back(s.Int(0));
      sums.push_back(FromSql(s.Int(2)));
    }
  }
  const auto num_chunks = static_cast<int64_t>(rowids.size());
  if (num_chunks != info.num_chunks) {
    return DataLossError(Describe("missing chunks", info, num_chunks));
  }
  XXH3_state_t* state = XXH3_createState();
  if (state == nullptr) return ResourceExhaustedError("XXH3_createState");
  XXH3_64bits_reset(state);
  sqlite3_blob* blob = nullptr;
  auto finish = [&](Status st) {
    if (blob != nullptr) sqlite3_blob_close(blob);
    XXH3_freeState(state);
    return st;
  };
  for (int64_t seq = 0; seq < num_chunks; ++seq) {
    const int64_t off = seq * info.chunk_bytes;
    const int64_t len = std::min(info.chunk_bytes, info.size_bytes - off);
    const int64_t rowid = rowids[static_cast<std::size_t>(seq)];
    int rc = blob == nullptr ? sqlite3_blob_open(db, "main", "chunks", "data", rowid, 0, &blob)
                             : sqlite3_blob_reopen(blob, rowid);
    if (rc == SQLITE_OK && sqlite3_blob_bytes(blob) != len) {
      return finish(DataLossError(Describe("chunk has " + std::to_string(sqlite3_blob_bytes(blob)) +
                                               " bytes, expected " + std::to_string(len),
                                           info, seq)));
    }
    if (rc == SQLITE_OK) rc = sqlite3_blob_read(blob, out + off, static_cast<int>(len), 0);
    if (rc != SQLITE_OK) {
      return finish(as_data_loss(SqlStatus(db, rc, Describe("unreadable chunk", info, seq))));
    }
    if (XXH3_64bits(out + off, static_cast<std::size_t>(len)) !=
        sums[static_cast<std::size_t>(seq)]) {
      return finish(DataLossError(Describe("chunk checksum mismatch", info, seq)));
    }
    XXH3_64bits_update(state, out + off, static_cast<std::size_t>(len));
    if (after_chunk) after_chunk(seq);
  }
  if (XXH3_64bits_digest(state) != info.xxh3) {
    return finish(DataLossError(Describe("stream checksum mismatch", info, num_chunks)));
  }
  return finish(OkStatus());
}

StatusOr<std::string> ReadStreamToString(sqlite3* db, std::string_view key, std::string_view role,
                                         const ChunkObserver& after_chunk) {
  RELIGHT_ASSIGN_OR_RETURN(const std::optional<StreamInfo> info, FindStream(db, key, role));
  if (!info) return DataLossError("stream " + std::string(role) + " is missing");
  std::string out(static_cast<std::size_t>(std::max<int64_t>(info->size_bytes, 0)), '\0');
  RELIGHT_RETURN_IF_ERROR(ReadStream(db, *info, out.data(), after_chunk));
  return out;
}

Status DeleteStreams(sqlite3* db, std::string_view key, std::string_view role_prefix) {
  constexpr std::string_view kMatch = "scene_key = ?1 AND substr(role, 1, length(?2)) = ?2";
  {
    RELIGHT_ASSIGN_OR_RETURN(
        Stmt s, Stmt::Prepare(db,
                              "DELETE FROM chunks WHERE stream_id IN (SELECT id FROM streams "
                              "WHERE " +
                                  std::string(kMatch) + ")"));
    s.Bind(1, key).Bind(2, role_prefix);
    RELIGHT_RETURN_IF_ERROR(s.Run("delete chunks"));
  }
  RELIGHT_ASSIGN_OR_RETURN(Stmt s,
                           Stmt::Prepare(db, "DELETE FROM streams WHERE " + std::string(kMatch)));
  s.Bind(1, key).Bind(2, role_prefix);
  return s.Run("delete streams");
}

}  // namespace relight::storage::internal
