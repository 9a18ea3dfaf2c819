// Internal to storage/: a SQLite VFS shim that keeps the kernel reading ahead
// of SQLite on the main database file.
//
// Why: SQLite reads a blob one 64 KiB page per pread, at queue depth 1, and
// the page order of a table with large blobs (leaf and index pages between
// the overflow runs) defeats the kernel's readahead heuristics: a cold factor
// read ran at ~15% of the disk's sequential throughput. The shim watches the
// read offsets of each main database file and, while they move forward,
// keeps posix_fadvise(POSIX_FADV_WILLNEED) a window ahead of them (on its
// own descriptor of the same file: the page cache is shared). Advisory only:
// every byte still comes through SQLite and is checksummed by the store.
//
// Writes pass through unchanged, except that a write failing with EDQUOT or
// EFBIG (a quota, a file size limit) is reported as SQLITE_FULL, like ENOSPC:
// every "no room" reads as RESOURCE_EXHAUSTED (docs/storage.md, "Disk full").
#pragma once

#include <string>

#include "server/common/status.h"

namespace relight::storage::internal {

// The name of the shim over the VFS named `base` ("" = SQLite's default),
// registered on first use (thread-safe). NOT_FOUND if `base` is unknown.
StatusOr<std::string> ReadaheadVfs(const std::string& base);

}  // namespace relight::storage::internal
