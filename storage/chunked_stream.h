// Internal to storage/: streams, the unit of blob storage. A stream is one
// byte string of a record ("scene", "patches", "factor/meta",
// "factor/0/rfp", ...) split into chunk rows of at most chunk_bytes, each row
// with the XXH3-64 of its bytes; the stream row holds the size, the chunk
// size and count, and the XXH3-64 of the whole byte string.
//
// All functions run on the caller's connection and transaction.
#pragma once

#include <sqlite3.h>

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>

#include "server/common/status.h"

namespace relight::storage::internal {

struct StreamInfo {
  int64_t id = 0;
  int64_t size_bytes = 0;
  int64_t chunk_bytes = 0;
  int64_t num_chunks = 0;
  uint64_t xxh3 = 0;
};

using ChunkObserver = std::function<void(int64_t seq)>;

// Inserts the stream `role` of `key` with `bytes` bytes from `data` and
// returns the XXH3-64 of the whole stream.
// REQUIRES: inside a write transaction; no stream (key, role) exists.
// Errors are SQLite's (SqlStatus); the caller rolls back.
StatusOr<uint64_t> WriteStream(sqlite3* db, std::string_view key, std::string_view role,
                               const void* data, std::size_t bytes, int64_t chunk_bytes,
                               const ChunkObserver& after_chunk);

// The stream row of (key, role), or nullopt if there is none.
StatusOr<std::optional<StreamInfo>> FindStream(sqlite3* db, std::string_view key,
                                               std::string_view role);

// Reads the whole stream into dest[0, info.size_bytes), one chunk row at a
// time (sqlite3_blob_read straight into dest), verifying every chunk's and
// the stream's checksum. On DATA_LOSS (a mismatch, a missing, extra or
// wrongly sized chunk, an unreadable row) dest holds unspecified bytes that
// the caller must discard.
Status ReadStream(sqlite3* db, const StreamInfo& info, void* dest,
                  const ChunkObserver& after_chunk);

// FindStream + ReadStream into a string. DATA_LOSS if the stream is missing.
StatusOr<std::string> ReadStreamToString(sqlite3* db, std::string_view key, std::string_view role,
                                         const ChunkObserver& after_chunk);

// Deletes the streams of `key` whose role starts with `role_prefix` ("" =
// all) and their chunks.
Status DeleteStreams(sqlite3* db, std::string_view key, std::string_view role_prefix);

}  // namespace relight::storage::internal
