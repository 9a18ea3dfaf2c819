#include "tests/bench/solver_figures.h"

#include <lapacke.h>

#include <cstdio>
#include <type_traits>

#include "server/engine/rfp_cholesky.h"
#include "tests/support/iterative_solvers.h"
#include "tests/support/synthetic_system.h"

namespace relight::bench {

using engine::RadiositySystem;
using engine::Scalar;

namespace {

template <typename T>
const std::vector<engine::ChannelSystem<T>>& Systems(const RadiositySystem& s) {
  if constexpr (std::is_same_v<T, float>) {
    return *s.float_systems();
  } else {
    return *s.double_systems();
  }
}

// Time of LAPACK's own RFP solve (?pftrs) with one right-hand side on factor
// 0: the path a single request must not take.
template <typename T>
double PftrsSeconds(const RadiositySystem& s, int repeats) {
  const auto& f = Systems<T>(s)[0].factor;
  std::vector<T> b(static_cast<std::size_t>(f.n()), T(1));
  return MedianSeconds(repeats, [&] {
    if constexpr (std::is_same_v<T, float>) {
      LAPACKE_spftrs_work(LAPACK_COL_MAJOR, 'N', 'L', f.n(), 1, f.data().data(), b.data(), f.n());
    } else {
      LAPACKE_dpftrs_work(LAPACK_COL_MAJOR, 'N', 'L', f.n(), 1, f.data().data(), b.data(), f.n());
    }
  });
}

template <typename T>
double ChannelSolveSeconds(const RadiositySystem& s, int repeats) {
  const auto& f = Systems<T>(s)[0].factor;
  std::vector<T> b(static_cast<std::size_t>(f.n()), T(1));
  return MedianSeconds(repeats, [&] { f.Solve(b.data()); });
}

struct IterativeTotals {
  double seconds = 0;
  int max_iterations = 0;
  bool converged = true;
  double matrix_passes = 0;  // full reads of the dense n x n matrix, all channels
};

// The same request (all three channels) through the three iterative solvers.
template <typename T>
void RunIterative(const engine::RadiosityInput& input, const std::vector<float>& emission,
                  IterativeTotals totals[3]) {
  const int n = input.coupling->n();
  for (int c = 0; c < engine::kNumChannels; ++c) {
    const testing::DenseChannel<T> dense = testing::MakeDenseChannel<T>(input, c);
    std::vector<T> e(static_cast<std::size_t>(n)), b(e.size());
    for (int i = 0; i < n; ++i)
      e[static_cast<std::size_t>(i)] =
          static_cast<T>(emission[static_cast<std::size_t>(i) * 3 + static_cast<std::size_t>(c)]);
    const testing::IterativeResult r[3] = {testing::SolveJacobi<T>(dense, e, b, 1e-6, 20000),
                                           testing::SolveGaussSeidel<T>(dense, e, b, 1e-6, 20000),
                                           testing::SolvePcg<T>(dense, e, b, 1e-6, 20000)};
    for (int k = 0; k < 3; ++k) {
      totals[k].seconds += r[k].seconds;
      totals[k].max_iterations = std::max(totals[k].max_iterations, r[k].iterations);
      totals[k].converged = totals[k].converged && r[k].converged;
      totals[k].matrix_passes += r[k].matrix_passes;
    }
  }
}

}  // namespace

Status MeasureSolver(const engine::RadiosityInput& input, Scalar scalar, int repeats,
                     const Machine& machine, const std::string& label, Json& j) {
  const int n = input.coupling->n();
  auto t0 = Clock::now();
  auto built = RadiositySystem::Build(input, {.scalar = scalar});
  const double build_s = Seconds(t0);
  if (!built.ok()) return built.status();
  const RadiositySystem& solver = *built;
  const engine::AssemblyReport& rep = solver.report();
  const bool is_float = scalar == Scalar::kFloat;
  const double peak = is_float ? machine.sgemm_gflops : machine.dgemm_gflops;
  const double factor_s = rep.factor_s / rep.num_factors;  // per channel
  const double factor_gflops = double(n) * n * n / 3.0 / factor_s / 1e9;
  std::size_t factor_bytes_all = 0;
  for (int k = 0; k < rep.num_factors; ++k) factor_bytes_all += solver.factor_bytes(k);
  const std::size_t factor_bytes = solver.factor_bytes(0);
  const std::size_t packed_bytes = engine::RfpCholesky<float>::PackedSize(n) * (is_float ? 4 : 8);

  const std::vector<float> e1 = testing::RandomEmission(n, 0.05, 7);
  std::vector<float> b1(e1.size());
  const int reps = repeats;
  const double solve_1 = MedianSeconds(reps, [&] { (void)solver.Solve(e1, b1); });
  auto batch = [&](int count) {
    std::vector<float> e, b(static_cast<std::size_t>(count) * e1.size());
    for (int k = 0; k < count; ++k) {
      const std::vector<float> ek =
          testing::RandomEmission(n, 0.05, 100 + static_cast<uint64_t>(k));
      e.insert(e.end(), ek.begin(), ek.end());
    }
    return MedianSeconds(std::max(3, reps / 3), [&] { (void)solver.SolveBatch(count, e, b); }) /
           count;
  };
  const double solve_8 = batch(8);
  const double solve_16 = batch(16);
  const double solve_64 = batch(64);
  // Both triangular solves read the whole factor: 2 x bytes per channel.
  const double read_gbps = 2.0 * double(factor_bytes_all) / solve_1 / 1e9;
  const double channel_1 = is_float ? ChannelSolveSeconds<float>(solver, reps)
                                    : ChannelSolveSeconds<double>(solver, reps);
  const double pftrs_1 =
      is_float ? PftrsSeconds<float>(solver, reps) : PftrsSeconds<double>(solver, reps);

  IterativeTotals it[3];
  if (is_float) {
    RunIterative<float>(input, e1, it);
  } else {
    RunIterative<double>(input, e1, it);
  }

  j.Set("n", n);
  j.Set("scalar", std::string(engine::ScalarName(scalar)));
  j.Set("channels_factored", rep.num_factors);
  j.Set("build_s", build_s);
  j.Set("assembly_s", rep.assembly_s);
  j.Set("factor_s", factor_s);
  j.Set("factor_gflops", factor_gflops);
  j.Set("factor_peak_ratio", factor_gflops / peak);
  j.Set("rows_rescaled", rep.rows_rescaled);
  j.Set("max_row_excess", rep.max_row_excess);
  j.Set("solve_1_ms", solve_1 * 1e3);
  j.Set("solve_8_ms_per_rhs", solve_8 * 1e3);
  j.Set("solve_16_ms_per_rhs", solve_16 * 1e3);
  j.Set("solve_64_ms_per_rhs", solve_64 * 1e3);
  j.Set("solve_1_read_gbps", read_gbps);
  j.Set("solve_1_read_ratio", read_gbps / machine.read_gbps);
  j.Set("solve_1_channel_ms", channel_1 * 1e3);
  j.Set("pftrs_1_channel_ms", pftrs_1 * 1e3);
  const char* names[3] = {"jacobi", "gauss_seidel", "pcg"};
  for (int k = 0; k < 3; ++k) {
    j.Set(std::string(names[k]) + "_ms", it[k].seconds * 1e3);
    j.Set(std::string(names[k]) + "_iterations", it[k].max_iterations);
    j.Set(std::string(names[k]) + "_converged", it[k].converged);
    j.Set(std::string(names[k]) + "_ratio", it[k].seconds / solve_1);
  }
  // PCG reads the full-storage n x n M once per iteration, where each
  // triangular solve reads half of it: its ratio is bounded by iterations, not
  // by a slow kernel, when this is near the machine's read bandwidth.
  const double pcg_gbps =
      it[2].matrix_passes * double(n) * n * (is_float ? 4 : 8) / it[2].seconds / 1e9;
  j.Set("pcg_matrix_passes", it[2].matrix_passes);
  j.Set("pcg_read_gbps", pcg_gbps);
  j.Set("pcg_read_ratio", pcg_gbps / machine.read_gbps);
  j.Set("factor_bytes", factor_bytes);
  j.Set("packed_bytes", packed_bytes);
  j.Set("factor_bytes_over_n2", double(factor_bytes) / (double(n) * n * (is_float ? 4 : 8)));

  std::printf("n = %d, %s, %d channel factors (%s)\n", n,
              std::string(engine::ScalarName(scalar)).c_str(), rep.num_factors, label.c_str());
  std::printf("  factorization   %8.3f s/channel  %7.1f GFLOP/s  = %5.1f%% of peak %s\n", factor_s,
              factor_gflops, 100 * factor_gflops / peak, is_float ? "SGEMM" : "DGEMM");
  std::printf(
      "  solve, 1 request (RGB)   %8.3f ms   factor read %.1f GB/s = %5.1f%% of read bandwidth\n",
      solve_1 * 1e3, read_gbps, 100 * read_gbps / machine.read_gbps);
  std::printf("  solve, batch 8           %8.3f ms/request  (%.2fx of single)\n", solve_8 * 1e3,
              solve_8 / solve_1);
  std::printf("  solve, batch 16          %8.3f ms/request  (%.2fx of single)\n", solve_16 * 1e3,
              solve_16 / solve_1);
  std::printf("  solve, batch 64          %8.3f ms/request  (%.2fx of single)\n", solve_64 * 1e3,
              solve_64 / solve_1);
  std::printf("  one channel: relight %.3f ms vs LAPACK ?pftrs %.3f ms (%.1fx)\n", channel_1 * 1e3,
              pftrs_1 * 1e3, pftrs_1 / channel_1);
  for (int k = 0; k < 3; ++k) {
    std::printf("  %-13s to 1e-6: %8.1f ms, %5d iterations%s  = %6.1fx back-substitution\n",
                names[k], it[k].seconds * 1e3, it[k].max_iterations,
                it[k].converged ? "" : " (NOT CONVERGED)", it[k].seconds / solve_1);
  }
  std::printf(
      "  pcg reads the full n x n matrix: %.0f passes, %.1f GB/s = %5.1f%% of read bandwidth\n",
      it[2].matrix_passes, pcg_gbps, 100 * pcg_gbps / machine.read_gbps);
  std::printf("  resident factor %.1f MB/channel = %.4f n^2 scalars (n(n+1)/2 = %.1f MB)\n\n",
              double(factor_bytes) / 1e6,
              double(factor_bytes) / (double(n) * n * (is_float ? 4 : 8)),
              double(packed_bytes) / 1e6);
  return OkStatus();
}

}  // namespace relight::bench
