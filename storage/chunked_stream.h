// Internal to storage/: streams, the unit of blob storage. A stream is one
// byte string of a record ("scene", "patches", "factor/meta",
// "factor/0/rfp", ...) split into chunk rows of at most chunk_bytes, each row
// with the XXH3-64 of its bytes; the stream row holds the size, the chunk
// size and count, and the stream checksum: the XXH3-64 of the chunk rows'
// checksums in order (StreamChecksum). The two levels together cover every
// byte and the order of the rows, and let the chunks be hashed once each and
// in any order (by several reading threads).
//
// All functions run on the caller's connection and transaction.
#pragma once

#include <sqlite3.h>

#include <cstdint>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "server/common/status.h"

namespace relight::storage::internal {

struct StreamInfo {
  int64_t id = 0;
  int64_t size_bytes = 0;
  int64_t chunk_bytes = 0;
  int64_t num_chunks = 0;
  uint64_t xxh3 = 0;
  std::string role;  // filled by ListStreams
  int kind = 0;      // StreamKind; filled by ListStreams
};

using ChunkObserver = std::function<void(int64_t seq)>;

// The halves of a record, by the stream kinds (StreamKind) they hold.
enum class Half : int {
  kScene = 0,     // kinds 0-1 (streams.resource = '')
  kFactor = 1,    // kinds 2-3 (streams.resource = '')
  kResource = 2,  // kind 4, one half per streams.resource name (schema 6)
};

// The stream checksum of chunk rows whose checksums are `chunk_sums`, in seq
// order: XXH3-64 of those 64-bit values as little-endian bytes.
uint64_t StreamChecksum(std::span<const uint64_t> chunk_sums);

// Inserts the stream `role` of `key` with `bytes` bytes from `data` and
// returns its stream checksum. `kind` (a StreamKind) and `resource` (the
// resource half's name; "" for the scene and factor halves) go to the
// streams row; a negative kind is for the migrations to schemas before 4,
// whose rows have neither column (`resource` is then ignored).
// REQUIRES: inside a write transaction; no stream (key, resource, role)
// exists; schema 6 for a kind >= 0.
// Errors are SQLite's (SqlStatus); the caller rolls back.
StatusOr<uint64_t> WriteStream(sqlite3* db, std::string_view key, std::string_view role,
                               const void* data, std::size_t bytes, int64_t chunk_bytes,
                               const ChunkObserver& after_chunk, int kind = -1,
                               std::string_view resource = {});

// The stream rows of `key` of one half (with Half::kResource: of the
// resource `resource`), in role order. REQUIRES: schema 4 or later for the
// scene and factor halves (they are selected by kind alone, so the schema 4
// migration can list them), schema 6 for a resource.
StatusOr<std::vector<StreamInfo>> ListStreams(sqlite3* db, std::string_view key, Half half,
                                              std::string_view resource = {});

// The manifest checksum of a half whose streams are `streams` in role order:
// XXH3-64 over, per stream, its role and a NUL, its kind (u32), size (u64)
// and stream checksum (u64), little-endian. It pins which streams a half has
// and what each holds, so none can be swapped, dropped, added or truncated.
uint64_t ManifestChecksum(std::span<const StreamInfo> streams);

// The stream row of (key, role) of the scene or factor half, or nullopt if
// there is none. REQUIRES: schema 5 or later.
StatusOr<std::optional<StreamInfo>> FindStream(sqlite3* db, std::string_view key,
                                               std::string_view role);

// Streams of at least this many chunk rows are split among helpers.
inline constexpr int64_t kParallelReadMinChunks = 16;

// Reads the whole stream into dest[0, info.size_bytes), chunk row by chunk
// row (sqlite3_blob_read straight into dest), verifying the chunk list
// against the stream checksum first and then every chunk's checksum.
//
// `helpers` are other connections to the same database, each inside its own
// read transaction; with at least kParallelReadMinChunks chunks, each one
// reads chunks on a thread of its own alongside the caller's thread (claims
// of a few chunks at a time, so a descheduled thread holds up little). The
// caller's connection is the authority: a helper's snapshot may be newer, so
// every chunk a helper reads is checked against the checksum from `db`'s
// chunk list, and a chunk a helper cannot read or verify is read again on
// `db`, whose result is final. `after_chunk` runs on the thread that read
// the chunk, after it was verified.
//
// On DATA_LOSS (a mismatch, a missing, extra or wrongly sized chunk, an
// unreadable row) dest holds unspecified bytes that the caller must discard.
Status ReadStream(sqlite3* db, const StreamInfo& info, void* dest, const ChunkObserver& after_chunk,
                  std::span<sqlite3* const> helpers = {});

// FindStream + ReadStream into a string. DATA_LOSS if the stream is missing.
StatusOr<std::string> ReadStreamToString(sqlite3* db, std::string_view key, std::string_view role,
                                         const ChunkObserver& after_chunk);

// Deletes the streams of `key` whose role starts with `role_prefix` ("" =
// all) and their chunks.
Status DeleteStreams(sqlite3* db, std::string_view key, std::string_view role_prefix);

// Deletes the streams of one half of `key` (with Half::kResource: of the
// resource `resource`) and their chunks. REQUIRES: as ListStreams.
Status DeleteHalfStreams(sqlite3* db, std::string_view key, Half half,
                         std::string_view resource = {});

}  // namespace relight::storage::internal
