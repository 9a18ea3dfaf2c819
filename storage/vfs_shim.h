// Internal to storage/: the SQLite VFS shim every store connection uses, over
// the default VFS or the one Options::vfs names (tests wrap one for fault
// injection).
//
// Everything passes through unchanged, except that a write failing with
// EDQUOT or EFBIG (a quota, a file size limit) is reported as SQLITE_FULL,
// like ENOSPC: SQLite's unix VFS reports only ENOSPC as SQLITE_FULL and the
// other two as SQLITE_IOERR_WRITE, which the store would map to UNAVAILABLE
// ("retry"). With the shim every "no room" reads as RESOURCE_EXHAUSTED
// (docs/storage.md, "Transactions and crash safety").
#pragma once

#include <string>

#include "server/common/status.h"

namespace relight::storage::internal {

// The name of the shim over the VFS named `base` ("" = SQLite's default),
// registered on first use (thread-safe). NOT_FOUND if `base` is unknown.
StatusOr<std::string> ShimVfs(const std::string& base);

}  // namespace relight::storage::internal
