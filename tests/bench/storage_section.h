// relight-bench's storage section (--storage): the SQLite scene cache's
// factor write and read throughput next to the sequential throughput of the
// same disk measured in the same run, and the time to open a cache and list
// its scenes (docs/storage.md, "Benchmark"; JSON object "storage").
#pragma once

#include <cstdint>
#include <string>

#include "tests/bench/json_writer.h"

namespace relight::bench {

struct StorageBenchOptions {
  std::string dir;                     // a directory on the disk to measure ("" = $TMPDIR or /tmp)
  int64_t factor_bytes = 500'000'000;  // one float factor of about this size
  int small_scenes = 1000;             // extra scene records for the open + list timing
  double cache_gb = 0;                 // > 0: also open + list a cache of this many GB
};

// Sets root["storage"]. Exits the process with a message if a step fails.
void RunStorageSection(const StorageBenchOptions& options, Json& root);

}  // namespace relight::bench
