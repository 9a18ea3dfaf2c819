// The solver figures of relight-bench (factorization, single and batched
// solves, the iterative solvers a user would otherwise run) measured on any
// radiosity system, so the synthetic section and the Cornell box section
// report the same keys from one implementation (docs/benchmark.md).
#pragma once

#include <algorithm>
#include <chrono>
#include <string>
#include <vector>

#include "server/common/status.h"
#include "server/engine/radiosity_system.h"
#include "tests/bench/json_writer.h"

namespace relight::bench {

using Clock = std::chrono::steady_clock;

inline double Seconds(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Median wall time of `repeats` calls after one warm-up call.
template <typename Fn>
double MedianSeconds(int repeats, Fn&& fn) {
  fn();
  std::vector<double> t;
  for (int r = 0; r < repeats; ++r) {
    const auto t0 = Clock::now();
    fn();
    t.push_back(Seconds(t0));
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

// Hardware limits measured earlier in the same run.
struct Machine {
  std::string blas_core;
  int blas_threads = 0;
  double sgemm_gflops = 0, dgemm_gflops = 0;
  double read_gbps = 0, read_gbps_1thread = 0;
};

// Builds the system of `input` with `scalar`, times it (medians of `repeats`)
// and writes the solver keys into the JSON object `j` ("n", "factor_s",
// "solve_1_ms", "jacobi_ms", ...); prints a block headed by `label`.
// Returns the Build error, if any (nothing is written then).
// REQUIRES: every reflectance > 0 (the iterative baselines divide by rho).
Status MeasureSolver(const engine::RadiosityInput& input, engine::Scalar scalar, int repeats,
                     const Machine& machine, const std::string& label, Json& j);

}  // namespace relight::bench
