// relight-bench's lighting section (--lighting): luminaire layouts served by
// an in-process relightd over loopback TCP, each figure next to what it
// should be judged against in the same run (docs/benchmark.md, JSON object
// "lighting"):
//   - an office of about 8000 patches with 48 luminaires from an IES file,
//     each on its own circuit: the layout ready after READY (direct passes
//     and 48 back-substitutions), against the factorization it avoids;
//   - one luminaire moved, against the same;
//   - the direct pass's shadow-ray rate next to Embree's own rate on the
//     same rays (time inside rtcOccluded);
//   - relights with 48 circuit levels on one stream, with and without the
//     per-patch incident illuminance;
//   - a 10,000-point work-plane grid: its gather (point-patch pairs per
//     second, next to the form-factor stage's pair rate), relights with 48
//     circuit levels answering it, and a dense-emission relight with the
//     grid against the dense relight alone.
#pragma once

#include "tests/bench/json_writer.h"
#include "tests/bench/solver_figures.h"

namespace relight::bench {

struct LightingBenchOptions {
  int patches = 8000;
  double seconds = 3;  // per relight phase
};

// Exits the process with a message if a stage fails.
void RunLightingSection(const LightingBenchOptions& options, const Machine& machine, Json& root);

}  // namespace relight::bench
