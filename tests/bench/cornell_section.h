// relight-bench's Cornell box section: the whole pipeline on the published
// Cornell box (server/engine/data/cornell_box.scene) meshed to a chosen patch
// count, then the solver figures on that real matrix (docs/benchmark.md,
// JSON list "cornell").
#pragma once

#include <vector>

#include "tests/bench/json_writer.h"
#include "tests/bench/solver_figures.h"

namespace relight::bench {

// One entry of root["cornell"] per patch count, meshed with contact grading
// when grade_contacts (the default; off: as before grading existed). Exits the process with a
// message if the scene cannot be loaded or a stage fails (a benchmark has no
// caller to return an error to).
void RunCornellSection(const std::vector<int>& patch_counts, bool grade_contacts, int repeats,
                       const Machine& machine, Json& root);

}  // namespace relight::bench
