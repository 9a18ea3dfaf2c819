// The baselines section of relight-bench (--baselines): the iterative
// methods a user or a commercial lighting program would run instead of the
// factor, on closed synthetic rooms of mean reflectance 0.5, 0.8 and 0.95,
// each timed and compared with the back-substitution answer of the same
// request (docs/benchmark.md, "baselines"; docs/performance.md).
#pragma once

#include <vector>

#include "server/engine/radiosity_system.h"
#include "tests/bench/json_writer.h"
#include "tests/bench/solver_figures.h"

namespace relight::bench {

struct BaselinesOptions {
  std::vector<int> sizes;  // patch counts
  std::vector<engine::Scalar> scalars;
  int repeats = 5;                      // of the back-substitution timing (median)
  double max_seconds_per_channel = 30;  // cap of each shooting solve
};

// Writes the list `baselines` into `json` and prints one table per room.
// Exits the process on a failed Build (a bug: the rooms are valid).
void RunBaselinesSection(const BaselinesOptions& options, const Machine& machine, Json& json);

}  // namespace relight::bench
