#include "storage/chunked_stream.h"

#include <xxhash.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <system_error>
#include <thread>
#include <vector>

#include "storage/sqlite_db.h"

namespace relight::storage::internal {
namespace {

// Checksums are unsigned 64-bit; SQLite integers are signed: store the bits.
int64_t ToSql(uint64_t v) { return std::bit_cast<int64_t>(v); }
uint64_t FromSql(int64_t v) { return std::bit_cast<uint64_t>(v); }

// The SQL condition that selects one half's stream rows of a key. The scene
// and factor halves are selected by kind alone (valid from schema 4 on; a
// stream of a resource never has their kinds), a resource by its name
// (bound to ?2, schema 6), whatever kind its rows say: a row of a wrong kind
// is then seen, and refused, by the reader.
const char* HalfCondition(Half half) {
  switch (half) {
    case Half::kScene:
      return "kind IN (0, 1)";
    case Half::kFactor:
      return "kind IN (2, 3)";
    case Half::kResource:
      return "resource = ?2";
  }
  return "0";  // unreachable: every Half is listed
}

std::string Describe(std::string_view what, const StreamInfo& info, int64_t seq) {
  return std::string(what) + " (stream " + std::to_string(info.id) + ", chunk " +
         std::to_string(seq) + ")";
}

}  // namespace

uint64_t StreamChecksum(std::span<const uint64_t> chunk_sums) {
  static_assert(std::endian::native == std::endian::little);  // the bytes are the LE values
  return XXH3_64bits(chunk_sums.data(), chunk_sums.size_bytes());
}

StatusOr<uint64_t> WriteStream(sqlite3* db, std::string_view key, std::string_view role,
                               const void* data, std::size_t bytes, int64_t chunk_bytes,
                               const ChunkObserver& after_chunk, int kind,
                               std::string_view resource) {
  const auto* p = static_cast<const unsigned char*>(data);
  const auto chunk = static_cast<std::size_t>(chunk_bytes);
  const int64_t num_chunks = static_cast<int64_t>((bytes + chunk - 1) / chunk);
  {
    RELIGHT_ASSIGN_OR_RETURN(
        Stmt s, Stmt::Prepare(db, kind < 0 ? "INSERT INTO streams(scene_key, role, size_bytes, "
                                             "chunk_bytes, num_chunks, xxh3) "
                                             "VALUES(?, ?, ?, ?, ?, ?)"
                                           : "INSERT INTO streams(scene_key, role, size_bytes, "
                                             "chunk_bytes, num_chunks, xxh3, kind, resource) "
                                             "VALUES(?, ?, ?, ?, ?, ?, ?, ?)"));
    s.Bind(1, key).Bind(2, role).Bind(3, static_cast<int64_t>(bytes)).Bind(4, chunk_bytes);
    s.Bind(5, num_chunks).Bind(6, int64_t{0});  // set below, once hashed
    if (kind >= 0) s.Bind(7, int64_t{kind}).Bind(8, resource);
    RELIGHT_RETURN_IF_ERROR(s.Run("insert stream " + std::string(role)));
  }
  const int64_t stream_id = sqlite3_last_insert_rowid(db);
  RELIGHT_ASSIGN_OR_RETURN(
      Stmt ins,
      Stmt::Prepare(db, "INSERT INTO chunks(stream_id, seq, xxh3, data) VALUES(?, ?, ?, ?)"));
  // One hash pass over the source: the stream checksum is made of the
  // chunks' checksums.
  std::vector<uint64_t> sums(static_cast<std::size_t>(num_chunks));
  for (int64_t seq = 0; seq < num_chunks; ++seq) {
    const std::size_t off = static_cast<std::size_t>(seq) * chunk;
    const std::size_t len = std::min(chunk, bytes - off);
    const uint64_t sum = XXH3_64bits(p + off, len);
    sums[static_cast<std::size_t>(seq)] = sum;
    ins.Bind(1, stream_id).Bind(2, seq).Bind(3, ToSql(sum));
    ins.BindBlobStatic(4, p + off, len);
    RELIGHT_RETURN_IF_ERROR(ins.Run("insert chunk of " + std::string(role)));
    ins.Reset();
    if (after_chunk) after_chunk(seq);
  }
  const uint64_t sum = StreamChecksum(sums);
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
                            "WHERE scene_key = ? AND role = ? AND kind != 4"));
  s.Bind(1, key).Bind(2, role);
  RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step("find stream"));
  if (!row) return std::optional<StreamInfo>();
  StreamInfo info{s.Int(0), s.Int(1), s.Int(2), s.Int(3), FromSql(s.Int(4)), std::string(role), 0};
  return std::optional<StreamInfo>(info);
}

StatusOr<std::vector<StreamInfo>> ListStreams(sqlite3* db, std::string_view key, Half half,
                                              std::string_view resource) {
  RELIGHT_ASSIGN_OR_RETURN(
      Stmt s, Stmt::Prepare(db, std::string("SELECT id, size_bytes, chunk_bytes, num_chunks, xxh3, "
                                            "role, kind FROM streams WHERE scene_key = ?1 AND ") +
                                    HalfCondition(half) + " ORDER BY role"));
  s.Bind(1, key);
  if (half == Half::kResource) s.Bind(2, resource);
  std::vector<StreamInfo> out;
  for (;;) {
    RELIGHT_ASSIGN_OR_RETURN(const bool row, s.Step("list streams"));
    if (!row) break;
    out.push_back({s.Int(0), s.Int(1), s.Int(2), s.Int(3), FromSql(s.Int(4)), s.Text(5),
                   static_cast<int>(s.Int(6))});
  }
  return out;
}

uint64_t ManifestChecksum(std::span<const StreamInfo> streams) {
  static_assert(std::endian::native == std::endian::little);  // the bytes are the LE values
  std::string bytes;  // a few dozen bytes per stream: hashed in one call
  auto put = [&bytes](const void* p, std::size_t n) {
    bytes.append(static_cast<const char*>(p), n);
  };
  for (const StreamInfo& s : streams) {
    const auto kind = static_cast<uint32_t>(s.kind);
    const auto size = static_cast<uint64_t>(s.size_bytes);
    put(s.role.c_str(), s.role.size() + 1);  // the NUL ends the role
    put(&kind, sizeof kind);
    put(&size, sizeof size);
    put(&s.xxh3, sizeof s.xxh3);
  }
  return XXH3_64bits(bytes.data(), bytes.size());
}

namespace {

// An I/O or memory failure stays what it is (the caller may retry); anything
// else that goes wrong reading a stream means the stored bytes are damaged.
Status AsDataLoss(const Status& st) {
  return st.code() == StatusCode::kResourceExhausted || st.code() == StatusCode::kUnavailable
             ? st
             : DataLossError(st.message());
}

// Reads and verifies chunk rows on one connection, reusing one blob handle.
class ChunkReader {
 public:
  ChunkReader(sqlite3* db, const StreamInfo& info) : db_(db), info_(info) {}
  ~ChunkReader() { Close(); }
  ChunkReader(const ChunkReader&) = delete;
  ChunkReader& operator=(const ChunkReader&) = delete;

  // Chunk `seq` (row `rowid`, checksum `sum`) into its place in `out`.
  Status Read(int64_t seq, int64_t rowid, uint64_t sum, unsigned char* out) {
    const int64_t off = seq * info_.chunk_bytes;
    const int64_t len = std::min(info_.chunk_bytes, info_.size_bytes - off);
    int rc = blob_ == nullptr ? sqlite3_blob_open(db_, "main", "chunks", "data", rowid, 0, &blob_)
                              : sqlite3_blob_reopen(blob_, rowid);
    if (rc == SQLITE_OK && sqlite3_blob_bytes(blob_) != len) {
      const int got = sqlite3_blob_bytes(blob_);
      return DataLossError(
          Describe("chunk has " + std::to_string(got) + " bytes, expected " + std::to_string(len),
                   info_, seq));
    }
    if (rc == SQLITE_OK) rc = sqlite3_blob_read(blob_, out + off, static_cast<int>(len), 0);
    if (rc != SQLITE_OK) {
      Status st = AsDataLoss(SqlStatus(db_, rc, Describe("unreadable chunk", info_, seq)));
      Close();  // a failed handle is aborted: open a new one next time
      return st;
    }
    if (XXH3_64bits(out + off, static_cast<std::size_t>(len)) != sum) {
      return DataLossError(Describe("chunk checksum mismatch", info_, seq));
    }
    return OkStatus();
  }

 private:
  void Close() {
    if (blob_ != nullptr) sqlite3_blob_close(blob_);
    blob_ = nullptr;
  }
  sqlite3* db_;
  const StreamInfo& info_;
  sqlite3_blob* blob_ = nullptr;
};

// Chunks are handed out this many at a time: large enough for sequential
// runs on each connection, small enough that a descheduled thread (2 shared
// cores) holds up little of the read.
constexpr int64_t kClaimChunks = 8;

}  // namespace

Status ReadStream(sqlite3* db, const StreamInfo& info, void* dest, const ChunkObserver& after_chunk,
                  std::span<sqlite3* const> helpers) {
  auto* out = static_cast<unsigned char*>(dest);
  if (info.size_bytes < 0 || info.chunk_bytes <= 0 || info.num_chunks < 0 ||
      info.num_chunks != (info.size_bytes + info.chunk_bytes - 1) / info.chunk_bytes) {
    return DataLossError(Describe("inconsistent stream row", info, -1));
  }
  // The chunk list first (a few leaf pages, before any overflow page), checked
  // against the stream checksum before any data is read.
  std::vector<int64_t> rowids;
  std::vector<uint64_t> sums;
  {
    RELIGHT_ASSIGN_OR_RETURN(
        Stmt s,
        Stmt::Prepare(db, "SELECT rowid, seq, xxh3 FROM chunks WHERE stream_id = ? ORDER BY seq"));
    s.Bind(1, info.id);
    for (int64_t seq = 0;; ++seq) {
      StatusOr<bool> row = s.Step("read chunk list");
      if (!row.ok()) return AsDataLoss(row.status());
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
  if (StreamChecksum(sums) != info.xxh3) {
    return DataLossError(Describe("stream checksum mismatch", info, num_chunks));
  }
  auto read_on = [&](ChunkReader& reader, int64_t seq) {
    const auto i = static_cast<std::size_t>(seq);
    Status st = reader.Read(seq, rowids[i], sums[i], out);
    if (st.ok() && after_chunk) after_chunk(seq);
    return st;
  };
  ChunkReader own(db, info);
  if (helpers.empty() || num_chunks < kParallelReadMinChunks) {
    for (int64_t seq = 0; seq < num_chunks; ++seq) RELIGHT_RETURN_IF_ERROR(read_on(own, seq));
    return OkStatus();
  }

  std::atomic<int64_t> next{0};
  std::atomic<bool> failed{false};
  // Chunks a helper could not read or verify, for `db` to read again.
  std::vector<std::vector<int64_t>> redo(helpers.size());
  std::vector<std::thread> threads;
  threads.reserve(helpers.size());
  for (std::size_t h = 0; h < helpers.size(); ++h) {
    try {
      threads.emplace_back([&, h] {
        ChunkReader reader(helpers[h], info);
        while (!failed.load(std::memory_order_relaxed)) {
          const int64_t first = next.fetch_add(kClaimChunks);
          if (first >= num_chunks) break;
          for (int64_t seq = first; seq < std::min(first + kClaimChunks, num_chunks); ++seq) {
            if (!read_on(reader, seq).ok()) redo[h].push_back(seq);
          }
        }
      });
    } catch (const std::system_error&) {
      break;  // no thread to be had: fewer helpers
    }
  }
  Status st;
  while (st.ok()) {
    const int64_t first = next.fetch_add(kClaimChunks);
    if (first >= num_chunks) break;
    for (int64_t seq = first; st.ok() && seq < std::min(first + kClaimChunks, num_chunks); ++seq) {
      st = read_on(own, seq);
    }
  }
  if (!st.ok()) failed.store(true);
  for (std::thread& t : threads) t.join();
  RELIGHT_RETURN_IF_ERROR(st);
  for (const std::vector<int64_t>& chunks : redo) {
    for (const int64_t seq : chunks) RELIGHT_RETURN_IF_ERROR(read_on(own, seq));
  }
  return OkStatus();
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

Status DeleteHalfStreams(sqlite3* db, std::string_view key, Half half, std::string_view resource) {
  {
    RELIGHT_ASSIGN_OR_RETURN(
        Stmt s,
        Stmt::Prepare(db, std::string("DELETE FROM chunks WHERE stream_id IN (SELECT id FROM "
                                      "streams WHERE scene_key = ?1 AND ") +
                              HalfCondition(half) + ")"));
    s.Bind(1, key);
    if (half == Half::kResource) s.Bind(2, resource);
    RELIGHT_RETURN_IF_ERROR(s.Run("delete half chunks"));
  }
  RELIGHT_ASSIGN_OR_RETURN(
      Stmt s, Stmt::Prepare(db, std::string("DELETE FROM streams WHERE scene_key = ?1 AND ") +
                                    HalfCondition(half)));
  s.Bind(1, key);
  if (half == Half::kResource) s.Bind(2, resource);
  return s.Run("delete half streams");
}

}  // namespace relight::storage::internal
